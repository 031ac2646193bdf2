"""Play position set-points into a MuJoCo scene as zero-order hold with whole substeps.

The control period (the plan's sampling time, e.g. 125 µs on the belt machine) must be a
whole multiple of the physics step (the dm_control rule); each command is held for that many
``mj_step`` substeps. At every control instant t_k the simulator records the state at t_k
(position and velocity, exact) and the acceleration just after command k is applied (the
right limit: a ZOH input makes the acceleration jump at each sample), then advances.
Any MuJoCo warning aborts the run with :class:`sim.scene.SimulationError`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import mujoco
import numpy as np

from models.errors import ParameterError
from models.validate import finite_array, non_negative, positive
from planners.plan import Plan, check_sample_count
from sim.run import JointTrace, Run
from sim.scene import Scene, SceneError, check_warnings

#: How often (control periods) the run checks MuJoCo's warning counters.
WARNING_CHECK_EVERY = 200


def _integrator(model: mujoco.MjModel) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
    """The integration half of ``mj_step`` for the model's integrator.

    ``mj_step`` is checkPos, checkVel, forward, checkAcc, then this. The simulator calls the
    first four itself at every command (it records the accelerations and forces they compute)
    and then this, so no forward pass is computed twice.
    """
    kind = int(model.opt.integrator)
    if kind == int(mujoco.mjtIntegrator.mjINT_EULER):
        return mujoco.mj_Euler
    if kind == int(mujoco.mjtIntegrator.mjINT_RK4):
        return lambda m, d: mujoco.mj_RungeKutta(m, d, 4)
    if kind in (int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        return mujoco.mj_implicit
    raise SceneError(f"unsupported integrator {mujoco.mjtIntegrator(kind).name}")


def _forward_checked(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """The first half of ``mj_step``: state checks and the forward pass."""
    mujoco.mj_checkPos(m, d)
    mujoco.mj_checkVel(m, d)
    mujoco.mj_forward(m, d)
    mujoco.mj_checkAcc(m, d)


def substeps_for(control_period: float, physics_dt: float) -> int:
    """Number of physics steps per control period; ParameterError unless it is whole."""
    control_period = positive("control_period", control_period, "s")
    n = control_period / physics_dt
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-6 * n:
        raise ParameterError(
            f"the control period {control_period:g} s must be a whole multiple of the physics "
            f"step {physics_dt:g} s (got {n:.6g} steps)")
    return k


@dataclass(frozen=True)
class SimState:
    """The rig's state at one instant.

    Attributes:
        t: time, s. q, qd: (n_joints,) positions and velocities in ``Scene.joint_names``
        order. qdd: (n_joints,) accelerations (right limit after the current command).
        force: (n_act,) actuator forces/torques, N or N·m.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    force: np.ndarray


class Simulator:
    """A scene stepped at a fixed control period with ZOH commands.

    Args:
        scene: the compiled scene.
        control_period: the command period, s (a whole multiple of the physics step).
    """

    def __init__(self, scene: Scene, control_period: float) -> None:
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(scene.model)
        self.control_period = positive("control_period", control_period, "s")
        self.substeps = substeps_for(control_period, scene.physics_dt)
        self._act_qadr = scene.qpos_adr[scene.actuator_joint]
        self._integrate = _integrator(scene.model)
        self._steps = 0
        self._fresh = False

    @property
    def n_actuators(self) -> int:
        return len(self.scene.actuator_names)

    def reset(self, command: np.ndarray | None = None,
              q: Mapping[str, float] | None = None) -> SimState:
        """Rest state: the ``home`` keyframe if the scene has one, then every actuated joint
        at ``command`` (so the run starts at rest on the first set-point), then ``q``."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for k in range(m.nkey):
            if m.key(k).name.split(".")[-1] == "home" or m.key(k).name == "home":
                mujoco.mj_resetDataKeyframe(m, d, k)
                break
        if command is not None:
            c = self._check_command(command)
            d.qpos[self._act_qadr] = c
            d.ctrl[:] = c
            # a passive joint coupled to an actuated one (the belt's load) starts aligned
            # with it, so the rig is at rest: the scene's keyframe defines the rest offsets.
            self._align_passive(c)
        if q is not None:
            for name, val in q.items():
                d.qpos[self.scene.qpos_adr[self.scene.joint_index(name)]] = val
        d.qvel[:] = 0.0
        d.time = 0.0
        self._steps = 0
        mujoco.mj_forward(m, d)
        self._fresh = False
        return self.state()

    def _align_passive(self, c: np.ndarray) -> None:
        """Joints not driven by an actuator but tied to one by a fixed tendon (the belt)
        start at the tendon's rest length relative to the driven joint."""
        m, d = self.model, self.data
        for t in range(m.ntendon):
            adr, num = m.tendon_adr[t], m.tendon_num[t]
            if num != 2 or int(m.wrap_type[adr]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                continue
            j0, j1 = m.wrap_objid[adr], m.wrap_objid[adr + 1]
            c0, c1 = m.wrap_prm[adr], m.wrap_prm[adr + 1]
            q0, q1 = m.jnt_qposadr[j0], m.jnt_qposadr[j1]
            rest = float(m.tendon_lengthspring[t, 0])
            if q0 in self._act_qadr and q1 not in self._act_qadr:
                d.qpos[q1] = (rest - c0 * d.qpos[q0]) / c1
            elif q1 in self._act_qadr and q0 not in self._act_qadr:
                d.qpos[q0] = (rest - c1 * d.qpos[q1]) / c0

    def _check_command(self, command: np.ndarray) -> np.ndarray:
        c = np.asarray(command, dtype=float).reshape(-1)
        if c.shape != (self.n_actuators,):
            raise ParameterError(f"command must have {self.n_actuators} values "
                                 f"({list(self.scene.actuator_names)}), got {c.shape[0]}")
        if not np.all(np.isfinite(c)):
            raise ParameterError(f"command must be finite, got {c.tolist()}")
        return c

    def state(self) -> SimState:
        d, sc = self.data, self.scene
        return SimState(float(d.time), d.qpos[sc.qpos_adr].copy(), d.qvel[sc.dof_adr].copy(),
                        d.qacc[sc.dof_adr].copy(), d.actuator_force.copy())

    def apply(self, command: np.ndarray) -> None:
        """Set the command held from now on and refresh accelerations/forces (mj_forward)."""
        self.data.ctrl[:] = self._check_command(command)
        _forward_checked(self.model, self.data)
        self._fresh = True

    def advance(self) -> None:
        """Advance one control period with the current command held."""
        m, d = self.model, self.data
        if not self._fresh:
            _forward_checked(m, d)
        self._integrate(m, d)
        if self.substeps > 1:
            mujoco.mj_step(m, d, self.substeps - 1)
        self._fresh = False
        self._steps += 1
        if self._steps % WARNING_CHECK_EVERY == 0:
            check_warnings(self.data, f"in scene {self.scene.name!r}")

    def step(self, command: np.ndarray) -> SimState:
        """Apply ``command``, record the state at this instant, advance one period."""
        self.apply(command)
        s = self.state()
        self.advance()
        return s

    def check(self) -> None:
        check_warnings(self.data, f"in scene {self.scene.name!r}")


def simulate(scene: Scene, plan: Plan, settle: float = 0.0,
             progress: Callable[[float], None] | None = None) -> Run:
    """Play ``plan`` into ``scene`` and return the :class:`Run`.

    The plan's ``joints`` columns go to the actuators of the same names, held for ``plan.ts``
    each; the rig starts at rest on the first command. After the plan the last command is
    held for ``settle`` seconds more. ``progress`` (optional) gets the fraction done.
    """
    settle = non_negative("settle", settle, "s")
    try:
        order = [scene.actuator_index(j) for j in plan.joints]
    except SceneError as e:
        raise SceneError(f"plan for rig {plan.rig!r} does not fit scene {scene.name!r}: {e}") from None
    if len(order) != len(scene.actuator_names):
        missing = set(scene.actuator_names) - set(plan.joints)
        raise SceneError(f"plan gives no command for actuators {sorted(missing)} of scene "
                         f"{scene.name!r}")
    cmds = np.empty((plan.n, len(order)))
    cmds[:, order] = plan.commands()
    check_sample_count("the run (plan + settle)", plan.duration + settle, plan.ts)
    n_settle = int(math.ceil(settle / plan.ts - 1e-9))
    if n_settle:
        cmds = np.vstack([cmds, np.repeat(cmds[-1:], n_settle, axis=0)])
    sim = Simulator(scene, plan.ts)
    n = cmds.shape[0]
    m = scene.model
    # The hot loop: whole rows are copied through views bound once (no fancy indexing, no
    # attribute look-ups), positions and velocities in one mj_getState call; the joints'
    # columns are picked out afterwards. Each command runs checkAcc + forward (whose
    # accelerations and forces are recorded) and then the integrator, i.e. exactly mj_step
    # without computing the forward pass twice. mj_step's checkPos/checkVel of the state at a
    # command instant are left to the next substep's mj_step (done here directly when a
    # command has a single substep).
    nq, nv = m.nq, m.nv
    S = np.empty((n, nq + nv))
    QDD = np.empty((n, nv))
    F = np.empty((n, m.nu))
    sim.reset(cmds[0])
    d = sim.data
    sub = sim.substeps
    state_spec = int(mujoco.mjtState.mjSTATE_QPOS) | int(mujoco.mjtState.mjSTATE_QVEL)
    forward, check_acc, get_state = mujoco.mj_forward, mujoco.mj_checkAcc, mujoco.mj_getState
    integrate, step = sim._integrate, mujoco.mj_step
    check_pos, check_vel = mujoco.mj_checkPos, mujoco.mj_checkVel
    ctrl, qacc, force = d.ctrl, d.qacc, d.actuator_force
    t0 = time.perf_counter()
    chunk = max(1, n // 20)
    for k in range(n):
        ctrl[:] = cmds[k]
        if sub == 1:
            check_pos(m, d)
            check_vel(m, d)
        forward(m, d)
        check_acc(m, d)
        get_state(m, d, S[k], state_spec)
        QDD[k] = qacc
        F[k] = force
        integrate(m, d)
        if sub > 1:
            step(m, d, sub - 1)
        if k % WARNING_CHECK_EVERY == 0:
            check_warnings(d, f"in scene {scene.name!r}")
        if progress is not None and k % chunk == 0:
            progress(k / n)
    check_warnings(d, f"in scene {scene.name!r}")
    Q, QD = S[:, :nq], S[:, nq:]
    Q, QD, QDD = Q[:, scene.qpos_adr], QD[:, scene.dof_adr], QDD[:, scene.dof_adr]
    wall = time.perf_counter() - t0
    t = np.arange(n) * plan.ts
    joints = {}
    act_joint_names = [scene.joint_names[i] for i in scene.actuator_joint]
    for i, name in enumerate(scene.joint_names):
        cmd = None
        if name in act_joint_names:
            cmd = cmds[:, act_joint_names.index(name)].copy()
        joints[name] = JointTrace(Q[:, i].copy(), QD[:, i].copy(), QDD[:, i].copy(), cmd)
    extra = {f"{a}.force": F[:, i].copy() for i, a in enumerate(scene.actuator_names)}
    meta = {"backend": "sim", "scene": scene.name, "physics_dt": scene.physics_dt,
            "substeps": sub, "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
            "control_period": plan.ts, "settle": settle, "wall_time": wall,
            "plan_planner": plan.planner}
    actuated = tuple(act_joint_names)
    return Run(plan.rig, t, joints, actuated, extra, {}, meta)
