"""What the benchmarks share: best-of timing and the simulator-vs-raw-MuJoCo comparison."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import mujoco
import numpy as np

from planners.plan import Plan
from sim.scene import Scene
from sim.simulator import Simulator, simulate

#: The goal for ``simulate`` against the bare loop (issue 9 item 7), as a ratio of throughputs.
THROUGHPUT_GOAL = 0.9


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """The shortest wall time of ``repeat`` calls, s."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_of_interleaved(fns: Mapping[str, Callable[[], object]], repeat: int,
                        budget: float = 0.0) -> tuple[dict[str, float], int]:
    """The shortest wall time (s) of each function, and the number of rounds taken.

    Each round calls every function once, in turn, so a change in the (shared) machine's load
    during the measurement hits all of them alike; one untimed round first warms them up
    (caches, lazily made objects). At least ``repeat`` rounds, and more until ``budget``
    seconds have passed (a short function gets many chances at an undisturbed run).
    """
    for fn in fns.values():
        fn()
    best = {name: math.inf for name in fns}
    rounds, start = 0, time.perf_counter()
    while rounds < repeat or time.perf_counter() - start < budget:
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
        rounds += 1
    return best, rounds


@dataclass(frozen=True)
class Throughput:
    """Physics steps and best wall times (s) of the simulator and of bare ``mj_step``."""

    steps: int
    substeps: int
    commands: int
    t_simulate: float
    t_raw_loop: float
    t_raw_once: float
    rounds: int = 0

    @property
    def ratio(self) -> float:
        """Throughput of ``simulate`` over that of the bare loop."""
        return self.t_raw_loop / self.t_simulate

    def report(self, name: str, physics_dt: float, control_period: float) -> str:
        s = self.steps
        return "\n".join([
            f"{name}: {self.commands} commands at {control_period * 1e3:g} ms, {self.substeps} "
            f"substeps of {physics_dt * 1e6:g} µs each ({s} physics steps), best of "
            f"{self.rounds} interleaved rounds",
            f"  simulate()                          {s / self.t_simulate:12.0f} steps/s  "
            f"({self.t_simulate * 1e3:.1f} ms)",
            f"  raw mj_step(m, d, {self.substeps}) loop, ZOH ctrl  {s / self.t_raw_loop:12.0f} steps/s  "
            f"({self.t_raw_loop * 1e3:.1f} ms)",
            f"  raw mj_step(m, d, {s}) once         {s / self.t_raw_once:12.0f} steps/s  "
            f"({self.t_raw_once * 1e3:.1f} ms)",
            f"  ratio simulate / raw loop           {self.ratio:12.2f}   (goal >= {THROUGHPUT_GOAL:g})",
            f"  ratio simulate / single call        "
            f"{self.t_raw_once / self.t_simulate:12.2f}   (information)",
            f"  real-time factor of simulate()      "
            f"{self.commands * control_period / self.t_simulate:12.0f}×",
        ])


def simulator_throughput(scene: Scene, plan: Plan, settle: float, repeat: int,
                         budget: float = 3.0) -> Throughput:
    """Time :func:`sim.simulator.simulate` against a bare loop of ``mj_step(m, d, nstep)``
    feeding the same commands (same model, same process), and one ``mj_step`` call.

    Same work on both sides: the bare loop starts from the rest state ``simulate`` starts from
    (at rest on the first command), so it computes the very same trajectory; what it leaves
    out is what the simulator adds: recording every sample, the warning checks and building
    the Run (and ``simulate`` makes its own data; the bare loop reuses one MjData). The three
    are timed in interleaved rounds (:func:`best_of_interleaved`), at least ``repeat`` of them
    and as many as fit in ``budget`` seconds.
    """
    sim = Simulator(scene, plan.ts)
    nsub = sim.substeps
    cmds = plan.commands()
    n_settle = int(math.ceil(settle / plan.ts - 1e-9))
    if n_settle:
        cmds = np.vstack([cmds, np.repeat(cmds[-1:], n_settle, axis=0)])
    order = [scene.actuator_index(j) for j in plan.joints]
    u = np.empty_like(cmds)
    u[:, order] = cmds
    n = u.shape[0]
    m = scene.model
    spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    sim.reset(u[0])
    rest = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, sim.data, rest, spec)
    d = mujoco.MjData(m)

    def raw_loop() -> None:
        mujoco.mj_setState(m, d, rest, spec)
        for k in range(n):
            d.ctrl[:] = u[k]
            mujoco.mj_step(m, d, nsub)

    def raw_once() -> None:
        mujoco.mj_setState(m, d, rest, spec)
        mujoco.mj_step(m, d, n * nsub)

    best, rounds = best_of_interleaved({"simulate": lambda: simulate(scene, plan, settle=settle),
                                        "raw_loop": raw_loop, "raw_once": raw_once}, repeat, budget)
    return Throughput(n * nsub, nsub, n, best["simulate"], best["raw_loop"], best["raw_once"],
                      rounds)
