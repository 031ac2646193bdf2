"""Belt-drive benchmarks: simulator throughput vs raw MuJoCo, and planner wall time.

Prints, for the belt scene and the compensated thesis move (2π rad, 24 rad/s, 4314 rad/s²):
- physics steps per second of ``sim.simulator.simulate`` (ZOH commands, state recorded at every
  command) against a bare loop of ``mujoco.mj_step(m, d, nstep)`` with the same nstep
  (substeps per command) on the same model in the same process, as a ratio (goal ≥ 0.8);
  and, for information, against one single ``mj_step(m, d, N·nstep)`` call (no control at all);
- the wall time of the trapezoid planner + feed-forward compensator for that move.

Run: ``python bench/bench_belt.py [--repeat N]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import math
import time

import mujoco
import numpy as np

from planners.belt import BeltMoveSpec, plan_belt
from sim.belt_scene import load_belt_scene
from sim.simulator import Simulator, simulate


def best_of(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="take the best of this many runs")
    args = ap.parse_args()

    spec = BeltMoveSpec(q_to=2 * math.pi)
    t_plan = best_of(lambda: plan_belt(spec), args.repeat)
    spec_u = BeltMoveSpec(q_to=2 * math.pi, compensate=False)
    t_plan_u = best_of(lambda: plan_belt(spec_u), args.repeat)
    plan = plan_belt(spec)
    scene = load_belt_scene()
    nsub = Simulator(scene, plan.ts).substeps
    u = plan["belt.motor"]
    n = u.size
    m = scene.model
    d = mujoco.MjData(m)

    def raw_loop() -> None:
        mujoco.mj_resetData(m, d)
        for k in range(n):
            d.ctrl[0] = u[k]
            mujoco.mj_step(m, d, nsub)

    def raw_single() -> None:
        mujoco.mj_resetData(m, d)
        mujoco.mj_step(m, d, n * nsub)

    t_sim = best_of(lambda: simulate(scene, plan), args.repeat)
    t_raw = best_of(raw_loop, args.repeat)
    t_one = best_of(raw_single, args.repeat)
    steps = n * nsub
    print(f"belt scene: {n} commands at {plan.ts * 1e6:g} µs, {nsub} RK4 substeps of "
          f"{scene.physics_dt * 1e6:g} µs each ({steps} physics steps)")
    print(f"  simulate()                       {steps / t_sim:12.0f} steps/s  ({t_sim * 1e3:.1f} ms)")
    print(f"  raw mj_step(m, d, {nsub}) loop       {steps / t_raw:12.0f} steps/s  ({t_raw * 1e3:.1f} ms)")
    print(f"  raw mj_step(m, d, {steps}) once   {steps / t_one:12.0f} steps/s  ({t_one * 1e3:.1f} ms)")
    print(f"  ratio simulate / raw loop        {t_raw / t_sim:12.2f}   (goal >= 0.8)")
    print(f"  ratio simulate / single call     {t_one / t_sim:12.2f}   (information)")
    print(f"planner, 2π rad thesis move: trapezoid + compensator {t_plan * 1e3:.1f} ms, "
          f"trapezoid alone {t_plan_u * 1e3:.1f} ms (best of {args.repeat})")


if __name__ == "__main__":
    main()
