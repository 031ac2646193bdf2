"""Two-arm benchmarks: simulator throughput on the dual-arm scene vs raw MuJoCo, planner times.

Prints, for ``scenes/dual_arm.xml`` and the thesis's cooperative plan (two-stage, S locus):
- physics steps per second of ``sim.simulator.simulate`` (ZOH commands at 2 ms, state recorded
  at every command) against a bare loop of ``mujoco.mj_step(m, d, nstep)`` with the same nstep
  on the same model in the same process, as a ratio; and against one single
  ``mj_step(m, d, N·nstep)`` call (no control at all), for information;
- the wall time of each arm planner on the S: two-stage, Appendix E, the toppra optimum,
  the specified-trajectory single-arm plan, and the capped bisection for the fastest
  cooperative trapezoid (Table 3.2's minimum-time row).

Run: ``python bench/bench_arms.py [--repeat N]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import math
import time

import mujoco

from planners.arm_optimal import plan_single_optimal
from planners.arm_single import SingleArmSpec, plan_single_appendix_e, plan_single_specified
from planners.locus import s_locus
from sim.scene import load_scene
from sim.simulator import Simulator, simulate
from twinrig.rigs.arms import SETTLE, fastest_cooperative, two_stage_plan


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
    scene = load_scene("dual_arm")
    plan = two_stage_plan(1.0).plan
    nstep = Simulator(scene, plan.ts).substeps
    n_cmd = plan.n + int(math.ceil(SETTLE / plan.ts))
    steps = n_cmd * nstep

    t_sim = best_of(lambda: simulate(scene, plan, settle=SETTLE), args.repeat)
    m = scene.model
    d = mujoco.MjData(m)

    def raw_loop() -> None:
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        for _ in range(n_cmd):
            mujoco.mj_step(m, d, nstep)

    def raw_one() -> None:
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        mujoco.mj_step(m, d, steps)

    t_loop = best_of(raw_loop, args.repeat)
    t_one = best_of(raw_one, args.repeat)
    print(f"dual_arm scene: {steps} physics steps ({n_cmd} commands × {nstep} substeps of "
          f"{scene.physics_dt:g} s)")
    print(f"  simulate()              {steps / t_sim:12.0f} steps/s")
    print(f"  raw mj_step(nstep) loop {steps / t_loop:12.0f} steps/s   ratio simulate/raw = "
          f"{t_loop / t_sim:.3f}")
    print(f"  one mj_step(N·nstep)    {steps / t_one:12.0f} steps/s   ratio simulate/raw = "
          f"{t_one / t_sim:.3f}")
    print(f"  real-time factor of simulate(): {n_cmd * plan.ts / t_sim:.0f}×")

    loc = s_locus()
    spec = SingleArmSpec(loc)
    rows = [
        ("two-stage (thesis case)", lambda: two_stage_plan(1.0)),
        ("single-appendix-e", lambda: plan_single_appendix_e(spec)),
        ("single-optimal (toppra, 2000 grid)", lambda: plan_single_optimal(spec, n_grid=2000)),
        ("single-specified", lambda: plan_single_specified(loc, lead_in=0.1)),
    ]
    print("planner wall times on the S (best of "
          f"{args.repeat}):")
    for name, fn in rows:
        print(f"  {name:38s} {best_of(fn, args.repeat) * 1e3:9.1f} ms")
    t0 = time.perf_counter()
    fc = fastest_cooperative(iterations=8, node_budget=4000)
    print(f"  {'fastest cooperative bisection (8 steps)':38s} {(time.perf_counter() - t0) * 1e3:9.1f} ms"
          f"  (factor {fc['factor']:.4f}, {len(fc['attempts'])} attempts)")


if __name__ == "__main__":
    main()
