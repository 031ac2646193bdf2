"""Wall time and peak memory of the two-stage cooperative planner (thesis sec. 3.4).

Goals (issue 3): under 2 s on the thesis case on this 2-core machine, under 500 MB peak.
Prints measured numbers only; nothing here passes or fails.

    python bench/bench_two_stage.py [--repeat 5] [--hard]

``--hard`` also runs the cooperative trapezoid scaled by 1.2 (beyond the fastest one the
planner can decompose), where the depth-first search of Fig. 3.4 backtracks a lot, and the
review's cases beyond the thesis S (slow S and V, V at 0.75 of the default speed). The scaled
cases are Table 3.2's (``twinrig.tables.table_3_2.two_stage_spec``: v_max^c and a_max^c
scaled together).
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

from models.errors import InfeasibleError
from planners.two_stage import TwoStageSpec, plan_two_stage
from twinrig.tables.table_3_2 import two_stage_spec


def _run(spec: TwoStageSpec, repeat: int) -> None:
    times = []
    res = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            res = plan_two_stage(spec)
        except InfeasibleError as e:
            print(f"  infeasible: {e}")
            return
        times.append(time.perf_counter() - t0)
    assert res is not None
    tracemalloc.start()
    plan_two_stage(spec)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    s = res.stats
    per = 1e6 * statistics.median(times) / max(1, s.nodes_expanded)
    print(f"  wall time: median {statistics.median(times):.4f} s, min {min(times):.4f} s "
          f"over {repeat} runs (goal < 2 s: {statistics.median(times) / 2.0:.3%} of it)")
    print(f"  peak traced memory: {peak / 2**20:.2f} MB (goal < 500 MB)")
    print(f"  nodes expanded {s.nodes_expanded}, deletions {s.deletions}, fold-backs "
          f"{s.fold_backs}, {per:.0f} µs per expansion (incl. interpolation)")
    print(f"  fairness |max|q̇_A| − max|q̇_B|| = {s.fairness:.4g} rad/s (ratio {s.fairness_ratio:.3f})")
    print("  peak |q̈| knot / 2 ms samples, rad/s²: " + ", ".join(
        f"{j} {s.peak_knot_acceleration[j]:.3f}/{s.peak_sample_acceleration[j]:.3f}"
        for j in s.peak_knot_acceleration))
    print(f"  plan {res.plan.duration:.3f} s ({s.n_segments} segments), max contour error "
          f"between knots {1e3 * s.max_interp_error:.3f} mm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--hard", action="store_true")
    args = ap.parse_args()
    print("thesis case (S, r = 1 cm, v = 0.035 m/s, a = 0.08 m/s², T = 0.1 s, grid 21):")
    _run(two_stage_spec(1.0), args.repeat)
    print("grid 41:")
    _run(TwoStageSpec(grid=41), args.repeat)
    if args.hard:
        from planners.locus import v_locus

        print("S at v_max^c = 0.01 m/s (used to die at its stop segment):")
        _run(TwoStageSpec(v_max=0.01), args.repeat)
        print("V at v_max^c = 0.01 m/s:")
        _run(TwoStageSpec(locus=v_locus(), v_max=0.01), args.repeat)
        print("V at 0.75 of v_max^c, a_max^c:")
        _run(two_stage_spec(0.75, locus=v_locus()), args.repeat)
        print("scaled ×1.2 (hard), node budget 20000:")
        _run(two_stage_spec(1.2), 1)


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
