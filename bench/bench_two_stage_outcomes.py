"""The two-stage planner's outcomes on random smooth curves: planned, proven infeasible, or
given up unproven — and how close the given-up ones are to f.

For ``--curves`` seeded random arc chains (``planners.loci_library.random_smooth``: 3–6
pieces, curvature radius at least ``r_min`` in {5, 6, 8, 10} mm, 60 mm long, in a 50 mm
square) at speed factors 0.8, 0.9 and 1.0 of the default v_max^c and a_max^c, prints each
request's outcome and wall time, then the counts:

- *planned*: the search found a decomposition (its limits are the planner's own checks);
- *proven*: refused by the knot-level certificate (``planners.two_stage_certificate``);
- *gave up*: neither; for these the initial-solution fit (the knot-level minimax problem
  solved locally, ``planners.two_stage_seed``) is run to convergence and its peak printed as
  a ratio to f: above 1 is evidence (not proof) that no decomposition exists; at or below 1
  the search failed a request that has one (a fault to fix).

Run: ``python bench/bench_two_stage_outcomes.py [--curves N] [--seed S]``. Numbers are
measured in this run; nothing here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from models.errors import InfeasibleError, ParameterError
from planners import loci_library as ll
from planners.two_stage import TwoStageSpec, objective_knots, plan_two_stage
from planners.two_stage_seed import seed_solution


def outcome(spec: TwoStageSpec) -> tuple[str, float | None]:
    """``("planned" | "proven" | "gave up", fitted peak / f for a give-up)``."""
    try:
        plan_two_stage(spec)
    except InfeasibleError as e:
        if "infeasible at this speed" in str(e):
            return "proven", None
        _, rel, _ = objective_knots(spec)
        try:
            fit = seed_solution(spec.arms, rel, spec.T, spec.f, target=0.0)
        except InfeasibleError:
            return "gave up", None
        return "gave up", fit.peak_acceleration / spec.f
    return "planned", None


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--curves", type=int, default=30, help="random requests (default 30)")
    ap.add_argument("--seed", type=int, default=5, help="generator seed (default 5)")
    args = ap.parse_args(argv)
    if args.curves < 1:
        raise ParameterError(f"--curves must be >= 1, got {args.curves}")
    rng = np.random.default_rng(args.seed)
    counts = {"planned": 0, "proven": 0, "gave up": 0}
    ratios: list[float] = []
    print(f"{'curve seed':>10s} {'pieces':>6s} {'r_min mm':>8s} {'factor':>6s} "
          f"{'outcome':>8s} {'fit/f':>7s} {'wall s':>7s}")
    done = 0
    while done < args.curves:
        seed = int(rng.integers(0, 10**6))
        factor = float(rng.choice([0.8, 0.9, 1.0]))
        r_min = float(rng.choice([0.005, 0.006, 0.008, 0.01]))
        n = int(rng.integers(3, 7))
        try:
            locus = ll.random_smooth(seed, n=n, r_min=r_min, size=0.05, length=0.06)
        except ParameterError:
            continue                                   # no such curve fits the square
        spec = TwoStageSpec(locus=locus, v_max=0.035 * factor, a_max=0.08 * factor,
                            node_budget=4000)
        t0 = time.perf_counter()
        what, ratio = outcome(spec)
        wall = time.perf_counter() - t0
        counts[what] += 1
        if ratio is not None:
            ratios.append(ratio)
        shown = f"{ratio:7.4f}" if ratio is not None else f"{'':7s}"
        print(f"{seed:10d} {n:6d} {r_min * 1e3:8.0f} {factor:6.1f} {what:>8s} {shown} "
              f"{wall:7.2f}", flush=True)
        done += 1
    print(f"\n{done} requests: {counts['planned']} planned, {counts['proven']} proven "
          f"infeasible, {counts['gave up']} gave up unproven", end="")
    if ratios:
        print(f" (fitted peak / f {min(ratios):.4f} to {max(ratios):.4f}; "
              f"{sum(r <= 1.0 for r in ratios)} at or below 1)")
    else:
        print()


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
