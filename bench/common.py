"""What the benchmarks share: best-of timing and the simulator-vs-raw-MuJoCo comparison."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from planners.plan import Plan
from sim.scene import Scene
from sim.simulator import Simulator, simulate


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """The shortest wall time of ``repeat`` calls, s."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@dataclass(frozen=True)
class Throughput:
    """Physics steps and best wall times (s) of the simulator and of bare ``mj_step``."""

    steps: int
    substeps: int
    commands: int
    t_simulate: float
    t_raw_loop: float
    t_raw_once: float

    def report(self, name: str, physics_dt: float, control_period: float) -> str:
        s = self.steps
        return "\n".join([
            f"{name}: {self.commands} commands at {control_period * 1e3:g} ms, {self.substeps} "
            f"substeps of {physics_dt * 1e6:g} µs each ({s} physics steps)",
            f"  simulate()                          {s / self.t_simulate:12.0f} steps/s  "
            f"({self.t_simulate * 1e3:.1f} ms)",
            f"  raw mj_step(m, d, {self.substeps}) loop, ZOH ctrl  {s / self.t_raw_loop:12.0f} steps/s  "
            f"({self.t_raw_loop * 1e3:.1f} ms)",
            f"  raw mj_step(m, d, {s}) once         {s / self.t_raw_once:12.0f} steps/s  "
            f"({self.t_raw_once * 1e3:.1f} ms)",
            f"  ratio simulate / raw loop           {self.t_raw_loop / self.t_simulate:12.2f}   (goal >= 0.8)",
            f"  ratio simulate / single call        {self.t_raw_once / self.t_simulate:12.2f}   (information)",
            f"  real-time factor of simulate()      {self.commands * control_period / self.t_simulate:12.0f}×",
        ])


def simulator_throughput(scene: Scene, plan: Plan, settle: float, repeat: int) -> Throughput:
    """Time :func:`sim.simulator.simulate` against a bare loop of ``mj_step(m, d, nstep)``
    feeding the same commands (same model, same process), and one ``mj_step`` call."""
    nsub = Simulator(scene, plan.ts).substeps
    cmds = plan.commands()
    n_settle = int(math.ceil(settle / plan.ts - 1e-9))
    if n_settle:
        cmds = np.vstack([cmds, np.repeat(cmds[-1:], n_settle, axis=0)])
    order = [scene.actuator_index(j) for j in plan.joints]
    u = np.empty_like(cmds)
    u[:, order] = cmds
    n = u.shape[0]
    m = scene.model
    d = mujoco.MjData(m)

    def raw_loop() -> None:
        mujoco.mj_resetData(m, d)
        for k in range(n):
            d.ctrl[:] = u[k]
            mujoco.mj_step(m, d, nsub)

    def raw_once() -> None:
        mujoco.mj_resetData(m, d)
        mujoco.mj_step(m, d, n * nsub)

    return Throughput(n * nsub, nsub, n,
                      best_of(lambda: simulate(scene, plan, settle=settle), repeat),
                      best_of(raw_loop, repeat), best_of(raw_once, repeat))
