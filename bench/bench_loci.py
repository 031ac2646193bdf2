"""Gantry planners on many loci: completion time as a ratio to the exact optimum, wall time,
and where the thesis planner loses its time.

For the circle (r = 10 mm), ellipse (15 × 8 mm), figure-8 (two 8 mm circles), rounded star
(5 tips, 15/7 mm, 3 mm corners), the thesis's S and V (``planners/loci_library.py``), at
1 m/s² per axis (both robots; ``--amax``), fairness band on, T_s = 2 ms, prints per locus:

- the exact cooperative optimum's completion time and wall time;
- the thesis planner's (sec. 4.3.2) completion time, its ratio to the optimum, its wall time,
  its fold-backs (all / at the end) and short landings;
- where its extra time goes: Δ(s) = t_thesis(s) − t_optimum(s) along the locus (both plans'
  time of arc length), split at the start of its final deceleration (the last peak of its
  tangential speed of at least half its maximum): "mid" is the loss accumulated before it
  (mid-locus fold-backs: the bang-bang knots fall short of the optimum's speed profile),
  "end" the loss of the final
  deceleration and landing (the end's fold-back scenario, steps u–w);
- the single-gantry optimum (B stopped) as a ratio to the cooperative one (1/√2 = 0.707 for
  equal robots inverted: 1.414).

Run: ``python bench/bench_loci.py [--amax A]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from models.gantry import DualGantryParams
from planners import loci_library as ll
from planners.gantry_optimal import plan_optimal
from planners.gantry_thesis import plan_thesis
from planners.locus import s_locus, v_locus
from planners.plan import Plan


def _time_of_s(plan: Plan, s: np.ndarray) -> np.ndarray:
    """Time at which ``plan`` reaches arc length ``s`` (its locus_s is monotonous), s."""
    ss = np.asarray(plan["locus_s"])
    keep = np.concatenate([[True], np.diff(ss) > 0])
    return np.interp(s, ss[keep], np.asarray(plan.t)[keep])


def where_the_time_goes(thesis: Plan, optimum: Plan) -> tuple[float, float, float]:
    """(loss before the final deceleration, loss in it, s where it starts), s, s, m."""
    ss = np.asarray(thesis["locus_s"])
    v = np.diff(ss) / thesis.ts
    k_peak = 0
    # the last local maximum of the tangential speed of at least half its peak (a short
    # landing's hop at stoppage velocity has peaks of its own, which belong to the end)
    peaks = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])
                           & (v[1:-1] >= 0.5 * v.max())) + 1
    if peaks.size:
        k_peak = int(peaks[-1])
    s_dec = float(ss[k_peak])
    L = float(ss[-1])
    grid = np.array([s_dec, L])
    loss = _time_of_s(thesis, grid) - _time_of_s(optimum, grid)
    mid = float(loss[0])
    end = float(thesis.duration - optimum.duration) - mid
    return mid, end, s_dec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--amax", type=float, default=1.0, help="per-axis limit, m/s² (default 1)")
    args = ap.parse_args()
    rig = DualGantryParams().with_limits(args.amax)
    loci = {"circle": ll.circle(), "ellipse": ll.ellipse(), "figure8": ll.figure8(),
            "rounded_star": ll.rounded_star(), "S": s_locus(), "V": v_locus()}
    print(f"gantry planners at {args.amax:g} m/s² per axis, fairness [0.35, 0.65], T_s = 2 ms")
    print(f"{'locus':13s} {'L mm':>6s} {'optimum s':>9s} {'wall s':>7s} {'thesis s':>9s} "
          f"{'ratio':>6s} {'wall s':>7s} {'fold-backs':>10s} {'end':>4s} {'short':>5s} "
          f"{'mid loss s':>10s} {'end loss s':>10s} {'single/opt':>10s}")
    for name, locus in loci.items():
        t0 = time.perf_counter()
        opt = plan_optimal(rig, locus)
        w_opt = time.perf_counter() - t0
        t0 = time.perf_counter()
        th = plan_thesis(rig, locus)
        w_th = time.perf_counter() - t0
        single = plan_optimal(rig, locus, single=True)
        mid, end, _ = where_the_time_goes(th, opt)
        m = th.metrics
        print(f"{name:13s} {locus.length * 1e3:6.1f} {opt.duration:9.3f} {w_opt:7.2f} "
              f"{th.duration:9.3f} {th.duration / opt.duration:6.3f} {w_th:7.2f} "
              f"{m['fold_backs']:10d} {m['end_fold_backs']:4d} {m['short_landings']:5d} "
              f"{mid:10.3f} {end:10.3f} {single.duration / opt.duration:10.3f}", flush=True)


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
