"""Two-arm benchmarks: simulator throughput on the dual-arm scene vs raw MuJoCo, planner times.

Prints, for ``scenes/dual_arm.xml`` and the thesis's cooperative plan (two-stage, S locus):
- physics steps per second of ``sim.simulator.simulate`` (ZOH commands at 2 ms, state recorded
  at every command) against a bare loop of ``mujoco.mj_step(m, d, nstep)`` with the same nstep
  from the same rest state on the same model in the same process, as a ratio (goal ≥ 0.9),
  best of interleaved rounds (``--repeat`` or more, for about 3 s); and against one single
  ``mj_step(m, d, N·nstep)`` call (no control at all), for information;
- the wall time of each arm planner on the S: two-stage, Appendix E, the toppra optimum,
  the specified-trajectory single-arm plan, and the capped bisection for the fastest
  cooperative trapezoid (Table 3.2's minimum-time row);
- the cooperative optimum (``coop-optimal``, issue 11): its planning wall time (goal < 60 s)
  and its completion time as a ratio to the single-arm optimum and to the best constant
  split (both plans verified at every sample, made in this run); and, to see where the time
  comes from, the same staged search with A's tip held to move *along* the locus
  (d' = w(s)·P', only its share varying), on the search grid.

Run: ``python bench/bench_arms.py [--repeat N]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of, simulator_throughput  # noqa: E402

from planners.arm_optimal import plan_single_optimal
from planners.arm_single import SingleArmSpec, plan_single_appendix_e, plan_single_specified
from planners.locus import Locus, s_locus
from sim.scene import load_scene
from twinrig.rigs.arms import SETTLE, fastest_cooperative, two_stage_plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="take the best of this many runs")
    args = ap.parse_args()
    scene = load_scene("dual_arm")
    plan = two_stage_plan(1.0).plan
    tp = simulator_throughput(scene, plan, settle=SETTLE, repeat=args.repeat)
    print(tp.report("dual_arm scene", scene.physics_dt, plan.ts))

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
    coop_optimal(loc)


def coop_optimal(loc: Locus) -> None:
    """The cooperative optimum's wall time and its completion time against the single-arm
    optimum and the best constant split (issue 11), each planned once here."""
    from planners.arm_coop_optimal import CoopOptimalSpec, plan_coop_optimal

    t0, c0 = time.perf_counter(), time.process_time()
    opt = plan_coop_optimal(CoopOptimalSpec(loc))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    const = plan_coop_optimal(CoopOptimalSpec(loc, evaluations=0))
    single = plan_single_optimal(SingleArmSpec(loc), n_grid=2000)
    m = opt.metrics
    print(f"cooperative optimum (coop-optimal) on the S: {opt.duration:.3f} s, planned in "
          f"{wall:.1f} s wall, {cpu:.1f} s CPU (goal < 60 s; {m['evaluations']} TOPP "
          f"evaluations, {m['optimiser_stop']})")
    print(f"  / single-arm optimum ({single.duration:.3f} s)   {opt.duration / single.duration:.4f}")
    print(f"  / best constant split ({const.duration:.3f} s, w = {const.metrics['constant_split_w']:.3f})"
          f"   {opt.duration / const.duration:.4f}")
    print(f"  / lower bound of the relaxation ({m['lower_bound']:.3f} s)   "
          f"{opt.duration / m['lower_bound']:.4f}")
    along = split_along_the_locus_only(loc)
    print(f"  split along the locus only (d' = w(s) P', search grid): {along:.3f} s; "
          f"constant split {m['constant_split_time']:.3f} s, free split "
          f"{m['optimised_grid_time']:.3f} s on the same grid")


def split_along_the_locus_only(loc: Locus, stages: tuple[int, ...] = (2, 4, 8, 16),
                               evaluations: int = 700) -> float:
    """The cooperative minimum time on the search grid (s) when A's tip may only move along
    the locus: d'(s) = w(s)·P'(s) with w a cubic spline, B's tip (w − 1)·P'. The same staged
    L-BFGS-B on the same smoothed TOPP as coop-optimal; the exact grid time is returned."""
    import numpy as np
    from scipy.interpolate import BSpline
    from scipy.optimize import minimize

    from models.errors import InfeasibleError
    from planners.arm_coop_optimal import CoopOptimalSpec, PairPath, locus_grid, speed_cap
    from planners.topp_grid import topp_on_grid

    spec = CoopOptimalSpec(loc)
    rig, L = spec.rig, loc.length
    g = locus_grid(loc, spec.search_grid)
    P0, P1, P2 = loc.point(g), loc.tangent(g), loc.second_derivative(g)
    h = np.diff(g)[:, None]
    mirror = np.array([-1.0, 1.0])

    def duration(cw: np.ndarray, B: list[np.ndarray], smooth: float) -> float:
        w, wd = B[0] @ cw, B[1] @ cw
        d1 = w[:, None] * P1
        d2 = wd[:, None] * P1 + w[:, None] * P2
        d0 = np.vstack([[0.0, 0.0], np.cumsum(h / 2 * (d1[1:] + d1[:-1])
                                              + h * h / 12 * (d2[:-1] - d2[1:]), axis=0)])
        XA, YA = rig.start[0] + d0[:, 0], rig.start[1] + d0[:, 1]
        try:
            aA, bA = rig.ik_global("A", XA, YA)
            aB, bB = rig.ik_global("B", XA - P0[:, 0], YA - P0[:, 1])
            dqA, ddqA = rig.a.path_derivatives(aA, bA, d1, d2)
            dqB, ddqB = rig.b.path_derivatives(aB, bB, (d1 - P1) * mirror, (d2 - P2) * mirror)
            rate = np.column_stack([np.hypot(*d1.T), np.hypot(*(d1 - P1).T)])
            p = PairPath(g, np.zeros((g.size, 4)), np.column_stack([dqA, dqB]),
                         np.column_stack([ddqA, ddqB]), rate, np.zeros((g.size, 4)))
            return topp_on_grid(g, p.dq, p.ddq, np.full(4, rig.a.a_max), speed_cap(spec, p),
                                smooth=smooth).duration
        except InfeasibleError:
            return 1e3

    cw: np.ndarray | None = None
    old: BSpline | None = None
    best = math.inf
    for n in stages:
        tk = np.concatenate([[0.0] * 3, np.linspace(0.0, L, n + 1), [L] * 3])
        spl = BSpline(tk, np.eye(tk.size - 4), 3, extrapolate=False)
        B = [np.nan_to_num(spl(g)), np.nan_to_num(spl(g, 1))]
        if cw is None or old is None:
            x0 = np.full(tk.size - 4, 0.606)
        else:
            ss = np.linspace(0.0, L, 400)
            x0 = np.linalg.lstsq(np.nan_to_num(spl(ss)), np.nan_to_num(old(ss)) @ cw,
                                 rcond=None)[0]
        r = minimize(lambda x, B=B: duration(x, B, spec.smoothing), x0, method="L-BFGS-B",
                     options={"maxfun": evaluations, "eps": 1e-3})
        cw, old = r.x, spl
        best = duration(cw, B, 0.0)
    return best


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
