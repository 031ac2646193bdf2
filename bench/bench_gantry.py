"""Gantry planner benchmarks: wall times and completion times against the exact optimum.

Prints, for the S-locus (1 m/s² per axis) and the V-locus (0.5 m/s² per axis) at T_s = 2 ms:
- the wall time of the exact cooperative planner (best of ``--repeat`` runs; goal for the S:
  under 50 ms) and of the thesis planner (one run each; it is much slower by design: it
  re-plans knots when it folds back);
- every planner's completion time and its ratio to the exact cooperative optimum (goal for a
  planner we call good: within 1 %), and to the single-gantry optimum;
- the phase-plane grid's effect: the optimum's continuous time at grid sizes 1000–12000, so
  the sampled duration's independence from the grid can be read off;
- physics steps per second of ``sim.simulator.simulate`` on ``scenes/dual_gantry.xml`` (the exact
  optimum on the S, ZOH commands at 2 ms, plus the rig's settle time) against a bare loop of
  ``mujoco.mj_step(m, d, nstep)`` from the same rest state, as a ratio (goal ≥ 0.9), best of
  interleaved rounds (``--repeat`` or more, for about 3 s); and against one single ``mj_step``
  call.

Run: ``python bench/bench_gantry.py [--repeat N]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import simulator_throughput  # noqa: E402
from planners.gantry_optimal import plan_optimal, time_optimal
from planners.gantry_thesis import plan_thesis
from sim.scene import load_scene
from twinrig.rigs.gantry import SETTLE, make_locus, make_rig
from twinrig.tables.table_4_3 import CASES


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of the exact planner (default 5)")
    args = ap.parse_args()
    for title, name, a in CASES.values():
        loc, rig = make_locus(name), make_rig(a)
        w_opt, opt = best_of(lambda rig=rig, loc=loc: plan_optimal(rig, loc), args.repeat)
        w_sing, sing = best_of(lambda rig=rig, loc=loc: plan_optimal(rig, loc, single=True),
                               args.repeat)
        t0 = time.perf_counter()
        th = plan_thesis(rig, loc)
        w_th = time.perf_counter() - t0
        t0 = time.perf_counter()
        ths = plan_thesis(rig, loc, single=True)
        w_ths = time.perf_counter() - t0
        print(f"\n{title} (T_s = {rig.ts * 1e3:g} ms, locus {loc.length * 1e3:.2f} mm)")
        print(f"  {'planner':30s}{'time [s]':>10s}{'/ optimum':>11s}{'/ single':>10s}"
              f"{'wall [ms]':>11s}")
        for label, p, w in (("exact cooperative optimum", opt, w_opt),
                            ("thesis planner (cooperative)", th, w_th),
                            ("exact single-gantry optimum", sing, w_sing),
                            ("thesis planner, B stopped", ths, w_ths)):
            print(f"  {label:30s}{p.duration:>10.3f}{p.duration / opt.duration:>11.4f}"
                  f"{p.duration / sing.duration:>10.4f}{w * 1e3:>11.1f}")
        print(f"  exact optimum: continuous {opt.metrics['continuous_time']:.5f} s, uniform "
              f"slow-down {opt.metrics['slowdown']:.6f} to whole samples; thesis planner: "
              f"{th.metrics['fold_backs']} fold-backs ({th.metrics['end_fold_backs']} at the "
              f"end), {th.metrics['knots_evaluated']} knot evaluations")
        grid = []
        for n in (1000, 3000, 6000, 12000):
            t0 = time.perf_counter()
            tp = time_optimal(loc, opt.metrics["a_rel_limit"], n_grid=n)
            grid.append(f"{n}: {tp.duration:.6f} s ({(time.perf_counter() - t0) * 1e3:.0f} ms)")
        print("  grid intervals → continuous optimum: " + ", ".join(grid))
    plan = plan_optimal(make_rig(1.0), make_locus("s"))
    scene = load_scene("dual_gantry")
    tp = simulator_throughput(scene, plan, settle=SETTLE, repeat=args.repeat)
    print()
    print(tp.report("dual_gantry scene, exact optimum on the S", scene.physics_dt, plan.ts))


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
