"""Points → smooth locus: the fit's wall time, and what the fit does to a planned time.

Prints
- the wall time of :func:`planners.locus_fit.points_locus` (C² spline, clothoid spline, the
  deviation report and the self-intersection search) on a smooth closed curve — a 20 mm
  circle with a 3-lobed wobble, r(θ) = 20 mm (1 + 0.2 cos 3θ) — given as 10³, 10⁴ and 10⁵
  points (best of ``--repeat``), with the pieces it took and the deviations it reported; the
  self-intersection search's share is printed apart;
- the exact cooperative gantry optimum (``planners/gantry_optimal.py``, 1 m/s² per axis) on a
  20 mm circle given as 50, 200 and 4 000 points, as a ratio of its continuous time to the
  optimum on the analytic circle (``arc_chain``), and the same points read as a polyline with
  a 5 mm arc at every vertex (the reading before the fit) for comparison.

Run: ``python bench/bench_locus_fit.py [--repeat N]``. Every number is measured in this run;
nothing here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from typing import Callable, TypeVar

import numpy as np

from planners.gantry_optimal import plan_optimal
from planners.locus import arc_chain, polyline_locus
from planners.locus_fit import points_locus, self_intersections
from twinrig.rigs.gantry import make_rig

R = 0.02
T = TypeVar("T")


def wobble(n: int) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    r = R * (1 + 0.2 * np.cos(3 * th))
    return np.c_[r * np.cos(th), r * np.sin(th)]


def circle(n: int) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.c_[R * np.cos(th), R * np.sin(th)]


def best(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """The shortest wall time of ``repeat`` calls (s) and the last result."""
    t_best = math.inf
    out = fn()          # warm call, not timed
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    points_locus(wobble(100))                     # warm-up: scipy's import, caches
    print("fit of a smooth closed curve (20 mm wobbled circle), best of", a.repeat)
    print(f"{'points':>8} {'wall ms':>9} {'of it: crossings ms':>20} {'pieces':>6} "
          f"{'from points µm':>15} {'from polyline µm':>17}")
    for n in (1_000, 10_000, 100_000):
        pts = wobble(n)
        t, loc = best(functools.partial(points_locus, pts), a.repeat)
        tx, _ = best(functools.partial(self_intersections, loc), a.repeat)
        f = loc.params["fit"]
        print(f"{n:>8,} {t * 1e3:9.1f} {tx * 1e3:20.1f} {f['n_pieces']:6d} "
              f"{f['max_point_deviation_m'] * 1e6:15.3g} {f['max_polyline_deviation_m'] * 1e6:17.3g}")
    rig = make_rig(1.0)
    t_ref = plan_optimal(rig, arc_chain(math.pi / 2, [(1 / R, 2 * math.pi * R)])).metrics[
        "continuous_time"]
    print(f"\nexact cooperative optimum, 1 m/s², 20 mm circle: analytic {t_ref:.5f} s")
    print(f"{'points':>8} {'fitted ratio':>13} {'polyline ratio':>15} {'fit ms':>8}")
    for n in (50, 200, 4000):
        t_fit, loc = best(functools.partial(points_locus, circle(n)), 1)
        r_fit = plan_optimal(rig, loc).metrics["continuous_time"] / t_ref
        r_poly = plan_optimal(rig, polyline_locus(circle(n), 0.005)).metrics[
            "continuous_time"] / t_ref
        print(f"{n:>8,} {r_fit:13.5f} {r_poly:15.4f} {t_fit * 1e3:8.1f}")


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
