"""Points that share a plan and a model structure, simulated together by MuJoCo's threaded
rollout (``mujoco.rollout.rollout``): a robustness study plays one plan on many plants.

The rollout runs ``mj_step`` at every substep from each plant's rest state — the same calls,
in the same order, as :func:`sim.simulator.simulate`'s loop (forward pass, then the RK4
integration) — so positions and velocities at the command instants are the simulator's, bit
for bit (tested). What a rollout of ``mj_step`` does not give back is the forward pass at a
command instant: the accelerations are left out of the Run (NaN; no belt metric reads them)
and the motor torque is the position servo's law on the recorded state,
τ = gain·u + bias₁·q + bias₂·q̇ (the actuator's own parameters, as MuJoCo computes it).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from planners.plan import Plan, check_sample_count
from sim.run import JointTrace, Run
from sim.scene import Scene, SimulationError
from sim.simulator import Simulator, substeps_for

_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_DATAS: dict[tuple[int, int], list[mujoco.MjData]] = {}


def rollout_threads() -> int:
    """Threads of one rollout: every core in a process of its own, one inside a Dask worker
    (there the cluster's processes are the parallelism; more threads would only contend)."""
    try:
        from distributed import get_worker

        get_worker()
        return 1
    except (ImportError, ValueError):
        return max(1, os.cpu_count() or 1)


def simulate_batch(scenes: Sequence[Scene], plan: Plan, settle: float) -> list[Run]:
    """``plan`` played on every scene (same model structure), ``settle`` s held after it.

    Raises SimulationError for a plant whose state leaves the finite numbers."""
    m0 = scenes[0].model
    sub = substeps_for(plan.ts, scenes[0].physics_dt)
    check_sample_count("the run (plan + settle)", plan.duration + settle, plan.ts)
    n_settle = int(math.ceil(settle / plan.ts - 1e-9))
    order = [scenes[0].actuator_index(j) for j in plan.joints]
    cmds = np.empty((plan.n + n_settle, len(order)))
    cmds[:plan.n, order] = plan.commands()
    cmds[plan.n:] = cmds[plan.n - 1]
    n = cmds.shape[0]
    nstate = mujoco.mj_stateSize(m0, _FULL)
    init = np.empty((len(scenes), nstate))
    for i, sc in enumerate(scenes):
        sim = Simulator(sc, plan.ts)
        sim.reset(cmds[0])
        mujoco.mj_getState(sc.model, sim.data, init[i], _FULL)
    nthread = rollout_threads()
    key = (id(m0), nthread)
    datas = _DATAS.get(key)
    if datas is None:
        _DATAS.clear()
        datas = _DATAS[key] = [mujoco.MjData(m0) for _ in range(nthread)]
    ctrl = np.repeat(cmds, sub, axis=0)[None]
    ctrl = np.broadcast_to(ctrl, (len(scenes),) + ctrl.shape[1:])
    state, _ = mujoco.rollout.rollout([sc.model for sc in scenes], datas, init,
                                      np.ascontiguousarray(ctrl))
    nq, nv = m0.nq, m0.nv
    runs = []
    t = np.arange(n) * plan.ts
    for i, sc in enumerate(scenes):
        # the state at command instant k: after k·sub steps (row k·sub − 1), the rest state at 0
        at = np.vstack([init[i][None], state[i, sub - 1:(n - 1) * sub:sub]])
        q, qd = at[:, 1:1 + nq], at[:, 1 + nq:1 + nq + nv]
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise SimulationError(f"the simulation of scene {sc.name!r} diverged (non-finite "
                                  "state) in the batched rollout")
        runs.append(_run(sc, plan, t, q, qd, cmds, sub, settle))
    return runs


def _run(sc: Scene, plan: Plan, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
         cmds: np.ndarray, sub: int, settle: float) -> Run:
    m = sc.model
    act_joints = [sc.joint_names[i] for i in sc.actuator_joint]
    joints = {}
    nan = np.full(t.size, np.nan)
    for j, name in enumerate(sc.joint_names):
        cmd = cmds[:, act_joints.index(name)].copy() if name in act_joints else None
        joints[name] = JointTrace(q[:, sc.qpos_adr[j]].copy(), qd[:, sc.dof_adr[j]].copy(),
                                  nan, cmd)
    extra: dict[str, Any] = {}
    for a, name in enumerate(sc.actuator_names):
        jn = sc.actuator_joint[a]
        gain, b1, b2 = m.actuator_gainprm[a, 0], m.actuator_biasprm[a, 1], m.actuator_biasprm[a, 2]
        extra[f"{name}.force"] = (gain * cmds[:, a] + b1 * q[:, sc.qpos_adr[jn]]
                                  + b2 * qd[:, sc.dof_adr[jn]])
    meta = {"backend": "sim-rollout", "scene": sc.name, "physics_dt": sc.physics_dt,
            "substeps": sub, "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
            "control_period": plan.ts, "settle": settle, "plan_planner": plan.planner,
            "acceleration": "not recorded (batched rollout)"}
    return Run(plan.rig, t, joints, tuple(act_joints), extra, {}, meta)
