"""The thesis's minimum-time cooperative planner for two XY gantries (sec. 4.3.2, steps a–w).

Every knot is a sample (segmentation time T = T_s, sec. 4.4.1). The state at knot i is the
locus parameter ``s_i`` (we use arc length as the parameter λ of eq. 4.4), both end
effectors' positions and velocities (global frame, displacement from the common start), and
the two robots' modes. One step (Fig. 4.6, "calculation of the optimum parameter
increment"):

c, d) a trial increment ``ds`` gives the trial point ``Q_{i+1} = P(s_i + ds)`` and the
   direction vector ``d = Q_{i+1} − Q_i`` of the inter-knot line segment (eqs 4.4, 4.8);
e) robot A may move along ``d`` only (eq. 4.18): ``δ_A = μ d̂``. Its per-axis acceleration
   ``(δ_A − v_A T)/T²`` (eq. 4.17; this "acceleration" is exactly the second difference of
   the sampled positions) must be within ``a_A`` (eqs 4.20–4.22), which bounds μ to an
   interval (empty: the no-solution condition of eqs 4.23–4.24 for A). With the fairness band
   on, also ``lo·|d| ≤ μ ≤ hi·|d|`` (eq. 4.15; B's share is then in the band too). With the
   band off, ``0 ≤ μ ≤ |d|`` (the band [0, 1]): sec. 4.4.2 has the end effectors move along
   the inter-knot vector "but opposite in direction", so neither robot moves with the other
   (an unlimited μ let B follow A, A's share per step reaching 2.9 on the V);
f) progressive mode takes the furthest point (largest μ); A's fold-back mode the shortest
   (smallest μ) — sec. 4.4.3;
g, h) B makes the complementary motion ``δ_B = δ_A − d`` so that ``rel_{i+1} = Q_{i+1}``
   (eq. 4.11; the printed formula of step h is garbled, this is what eq. 4.11 says);
i, j) B's per-axis acceleration ``(δ_B − v_B T)/T²`` is checked against ``a_B``;
k, l) the trial increment is adjusted to find the range of feasible ``ds``, and the largest
   is kept (B's fold-back mode keeps the smallest, step q).

Reading of the search for ``ds`` (the flow chart of Fig. 4.6 is lost): since
``d = (v_A − v_B)T + (acc_A − acc_B)T²``, a feasible ``|d|`` lies within
``W = √2 (a_A + a_B) T²`` of the previous relative step; the window is scanned with 64 trial
increments and the wanted end of the feasible range refined twice by 16 (resolution W/8000).
A feasible range narrower than one scan cell can be missed; that shows as a fold-back.

Fold-back (steps n–s): when no ``ds`` is feasible at knot i, the robot responsible is A if no
``ds`` even lets A move along ``d``, otherwise B. Its fold-back pointer stores ``s_i`` if that
is beyond the stored value, and then its fold-back degree is set to 1; otherwise (failing
again before passing the pointer) the degree grows by one. The planner steps back
``degree`` knots and re-plans with that robot in fold-back mode until the parameter passes
its pointer (step s), then returns to progressive mode. Two pointers, two degrees.

End (steps t–w): the end is reached when the increment ``L − s_i`` is feasible (it is
preferred so the end is hit exactly; while decelerating only if the landing itself meets the
stoppage condition, since a fast landing cannot be undone). Then the stoppage velocity
condition is checked: every axis velocity must be at most ``a·T`` (our reading of the
"allowable stoppage velocity": the robot can stop in one more sample within its limit, so the
plan's last second difference is within the limit too). A knot from which every feasible
increment would overshoot the end ("near vicinity of the final position", step u) counts as a
stoppage failure as well. On failure the end's fold-back scenario runs (steps v–w): the
pointer is the end; B's rule (smallest ``ds``) always applies there — the relative motion is
only slowed by a smaller increment — and A's (shortest point) too when A has the larger
velocity ratio. The degree grows one knot at a time; each degree re-plans from ``knot −
degree`` decelerating until the end.

Reading that makes the end converge (the thesis does not say how the last knot is placed):
with the deceleration starting on a knot, it generally either overshoots (degree too small)
or stops short by up to one step (degree one larger), and "smallest ds" from rest would then
crawl. So at the first degree that stops short, the first trial increment of that knot is
adjusted (step k) by bisection between its smallest and largest feasible value, each trial
followed by the same deceleration, until it lands on the end at stoppage velocity. If no
increment lands (a jump between "short" and "over"), the short one is kept and the remaining
short rest-to-rest hop is planned afresh from there (pointers cleared). If that hop cannot
stop at the end either — its end fold-back would have to go back past the hop's restart point
(the S with the band off did, and failed) — the hop is re-planned once from its restart point
with every step capped at stoppage velocity (each axis step ``≤ a·T²``, so μ is limited for
A and B alike); it then reaches the end at stoppage velocity by construction. A fold-back
that cannot step back at all (already at the restart point) would repeat the same
no-solution and raises at once. A planner that still does not finish within ``max_steps``
knot evaluations, or that fails at the start, raises :class:`InfeasibleError` saying where
(arc length, time).

Reading that keeps a mid-locus fold-back from crawling: when the deceleration has brought both
robots to their stoppage velocity before the parameter passed the pointer (a tight corner),
the next step is planned in progressive mode (the smallest ``ds`` from rest is ~0); a new
no-solution before the pointer then deepens the fold-back as usual.

Single-gantry baseline ``thesis-single`` ("ceasing the movement of one robot", sec. 4.5):
B is stopped (``δ_B = 0``, so ``μ = |d|``) and the fairness band is off; A's fold-back then
keeps the smallest feasible ``ds``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from models.errors import InfeasibleError, ParameterError
from models.gantry import DualGantryParams
from models.validate import positive_int
from planners.gantry_common import FairnessBand, build_plan
from planners.locus import Locus
from planners.plan import Plan

_SCAN = 64
_REFINE = 16
_REFINE_LEVELS = 2
#: relative slack on the limits in the feasibility checks (float rounding only)
_TOL = 1e-12

PROGRESSIVE, FOLD_A, FOLD_B = 0, 1, 2


@dataclass(frozen=True)
class FoldBackEvent:
    """One no-solution occurrence: where, which robot, and the resulting degree."""

    robot: str
    s: float
    knot: int
    degree: int
    at_end: bool


class _Search:
    """Feasibility of trial increments from one knot (steps c–j), vectorised over ``ds``."""

    def __init__(self, locus: Locus, T: float, a_a: float, a_b: float,
                 fairness: FairnessBand | None, single: bool) -> None:
        self.locus, self.T, self.a_a, self.a_b = locus, T, a_a, a_b
        self.fair = fairness
        self.single = single
        starts, heads, kap = locus._arrays()
        self._prims = (locus.breaks, starts[:, 0], starts[:, 1], heads, kap,
                       len(locus.primitives) - 1, locus.length)

    def _point(self, sq: np.ndarray) -> np.ndarray:
        """Locus points at ``sq`` (already within [0, L] up to rounding), (K, 2), m."""
        breaks, sx, sy, heads, kap, last, L = self._prims
        sq = np.minimum(sq, L)
        k = np.minimum(np.searchsorted(breaks, sq, side="right") - 1, last)
        u = sq - breaks[k]
        half = 0.5 * kap[k] * u
        fac = np.sinc(half / np.pi)                     # sin(half)/half, exact at 0
        mid = heads[k] + half
        return np.stack([sx[k] + u * fac * np.cos(mid), sy[k] + u * fac * np.sin(mid)], axis=1)

    def evaluate(self, s: float, rel: np.ndarray, va: np.ndarray, vb: np.ndarray,
                 ds: np.ndarray, fold_a: bool, capped: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For each trial ``ds``: (A feasible, both feasible, δ_A (K,2), δ_B (K,2)).

        ``capped``: both robots must end the step within their stoppage velocity (every axis
        step ``≤ a·T²``), which bounds μ for A (``|μ d̂_j| ≤ a_A T²``) and for B
        (``|(μ − |d|) d̂_j| ≤ a_B T²``)."""
        T, aa, ab = self.T, self.a_a, self.a_b
        q = self._point(s + ds)                            # c) trial point, eq. 4.4
        d = q - rel                                       # d) direction vector, eq. 4.8
        n = np.hypot(d[:, 0], d[:, 1])
        dh = d / n[:, None]
        lo_box = va * T - aa * T * T                      # e) A's reachable box, eq. 4.17
        hi_box = va * T + aa * T * T
        big = np.abs(dh) > 1e-15
        cs = np.where(big, dh, 1.0)
        m1 = lo_box / cs
        m2 = hi_box / cs
        # an axis the segment does not move along must be able to stop (eq. 4.21, m = 0)
        ok0 = big | ((lo_box <= 0.0) & (hi_box >= 0.0))
        lo_j = np.where(big, np.minimum(m1, m2), np.where(ok0, -np.inf, np.inf))
        hi_j = np.where(big, np.maximum(m1, m2), np.inf)
        mu_lo = lo_j.max(axis=1)
        mu_hi = hi_j.min(axis=1)
        if capped:
            amax = np.max(np.abs(dh), axis=1)
            mu_lo = np.maximum(mu_lo, np.maximum(-aa * T * T / amax, n - ab * T * T / amax))
            mu_hi = np.minimum(mu_hi, np.minimum(aa * T * T / amax, n + ab * T * T / amax))
        slack = _TOL * (np.abs(mu_lo) + np.abs(mu_hi) + n)
        if self.single:
            feas_a = (mu_lo <= n + slack) & (n <= mu_hi + slack)
            mu = n
        else:
            # eq. 4.15; band off = [0, 1]: the robots move along d in opposite directions
            lo_f, hi_f = (0.0, 1.0) if self.fair is None else (self.fair.lo, self.fair.hi)
            mu_lo = np.maximum(mu_lo, lo_f * n)
            mu_hi = np.minimum(mu_hi, hi_f * n)
            feas_a = mu_lo <= mu_hi + slack
            mu = np.where(fold_a, mu_lo, mu_hi)            # f) furthest / q) shortest
            mu = np.minimum(np.maximum(mu, mu_lo), np.maximum(mu_hi, mu_lo))
        da = mu[:, None] * dh
        db = np.zeros_like(da) if self.single else da - d  # h) complementary motion, eq. 4.11
        acc_b = (db - vb * T) / (T * T)                    # i) B's acceleration
        feas_b = np.all(np.abs(acc_b) <= ab * (1 + 1e-9), axis=1)  # j)
        return feas_a, feas_a & feas_b, da, db


def plan_thesis(rig: DualGantryParams, locus: Locus,
                fairness: FairnessBand | None = FairnessBand(), single: bool = False,
                max_steps: int = 50_000) -> Plan:
    """Plan with the thesis's algorithm (``planner="thesis"`` or ``"thesis-single"``).

    Args:
        rig: the two gantries; ``a_max`` of each is its per-axis limit, ``rig.ts`` is T.
        locus: the relative locus.
        fairness: eq. 4.15's band, or None (forced None for ``single``).
        single: robot B stopped (the single-gantry baseline of sec. 4.5).
        max_steps: cap on knot evaluations (a planner that does not finish raises
            :class:`InfeasibleError`).
    Returns:
        the plan; metrics include ``completion_time``, ``fold_backs``, ``max_fold_back_degree``,
        ``end_fold_backs``, ``short_landings``, ``stoppage_velocity_hops``,
        ``knots_evaluated`` and ``wall_time_s``; column ``mode`` is 0 in
        progressive mode and 1/2/3 when A/B/both are folding back.
    """
    t_start = time.perf_counter()
    max_steps = positive_int("max_steps", max_steps)
    if single:
        fairness = None
    T = rig.ts
    a_a = rig.a.a_max
    a_b = rig.b.a_max
    L = locus.length
    search = _Search(locus, T, a_a, a_b, fairness, single)
    W = math.sqrt(2.0) * (a_a + (0.0 if single else a_b)) * T * T
    v_stop = {"A": a_a * T, "B": a_b * T}
    end_tol = 1e-12 * L

    s_l = [0.0]
    pa_l = [np.zeros(2)]
    pb_l = [np.zeros(2)]
    mode_l = [PROGRESSIVE]
    pointer = {"A": -math.inf, "B": -math.inf}
    degree = {"A": 0, "B": 0}
    events: list[FoldBackEvent] = []
    counter = {"evaluated": 0, "landing_rollouts": 0, "short_landings": 0, "creeps": 0}
    i = 0

    def vel(lst: list[np.ndarray], k: int) -> np.ndarray:
        return (lst[k] - lst[k - 1]) / T if k > 0 else np.zeros(2)

    def tick() -> None:
        counter["evaluated"] += 1
        if counter["evaluated"] > max_steps:
            k = len(s_l) - 1
            raise InfeasibleError(
                f"the thesis planner did not finish within {max_steps} knot evaluations: "
                f"stuck at s = {s_l[k]:.6g} m of {L:.6g} m, t = {k * T:.6g} s "
                f"({len(events)} fold-backs)")

    def ratios(k: int) -> tuple[float, float]:
        ra = float(np.max(np.abs(vel(pa_l, k)))) / v_stop["A"]
        rb = 0.0 if single else float(np.max(np.abs(vel(pb_l, k)))) / v_stop["B"]
        return ra, rb

    def fold_back(robots: list[str], s_fail: float, at_end: bool) -> int:
        nonlocal i
        for robot in robots:
            if s_fail > pointer[robot]:                    # o) new pointer, degree 1
                pointer[robot] = s_fail
                degree[robot] = 1
            else:                                          # r) failing again: deeper
                degree[robot] += 1
            events.append(FoldBackEvent(robot, s_fail, i, degree[robot], at_end))
        back = max(anchor[0], i - max(degree[r] for r in robots))  # p) step back
        if back == i:
            # nothing to step back to: re-planning would repeat the same no-solution
            raise InfeasibleError(
                f"the thesis planner finds no solution at s = {s_fail:.6g} m, t = {i * T:.6g} "
                f"s, and cannot fold back past its restart point at t = {anchor[0] * T:.6g} s")
        i = back
        del s_l[i + 1:], pa_l[i + 1:], pb_l[i + 1:], mode_l[i + 1:]
        return i

    def end_robots(ra: float, rb: float) -> list[str]:
        # v) the robot with the larger velocity; the relative motion is only slowed by a
        # smaller parameter increment, so B's rule (smallest ds) always applies at the end
        if single:
            return ["A"]
        return ["A", "B"] if ra >= rb else ["B"]

    def step(k: int, fold_a: bool, fold_b: bool, forced: float | None = None,
             capped: bool = False) -> tuple[tuple[float, np.ndarray, np.ndarray] | None, bool]:
        """Plan knot k -> k+1 (steps b-l); ``forced``: take this ds if feasible."""
        tick()
        s = s_l[k]
        va, vb = vel(pa_l, k), vel(pb_l, k)
        rel = pa_l[k] - pb_l[k]
        n_prev = float(np.hypot(*(rel - (pa_l[k - 1] - pb_l[k - 1])))) if k > 0 else 0.0
        if forced is not None:
            fe = search.evaluate(s, rel, va, vb, np.array([forced]), fold_a)
            return ((forced, fe[2][0], fe[3][0]) if fe[1][0] else None), False
        return _choose(search, s, rel, va, vb, fold_a, fold_b, n_prev, W, L,
                       (v_stop["A"], v_stop["B"]), capped)

    def push(res: tuple[float, np.ndarray, np.ndarray], mode: int) -> None:
        ds, da, db = res
        k = len(s_l) - 1
        s_l.append(min(s_l[k] + ds, L))
        pa_l.append(pa_l[k] + da)
        pb_l.append(pb_l[k] + db)
        mode_l.append(mode)

    def is_slow(k: int) -> bool:
        ra, rb = ratios(k)
        return ra <= 1.0 and rb <= 1.0

    def end_rollout(start: int, fold_a: bool, first: float | None) -> str:
        """From knot ``start``, decelerate with the end's fold-back rules until the end.

        The first step takes the increment ``first`` when given.
        Leaves the knots in the lists and returns ``"landed"`` (at the end, stoppage
        velocity met), ``"over"`` (too fast to stop at the end), ``"short"`` (the robots
        came to stoppage velocity, or to a no-solution, before the end) or
        ``"infeasible"`` (the forced first increment is not feasible).
        """
        del s_l[start + 1:], pa_l[start + 1:], pb_l[start + 1:], mode_l[start + 1:]
        counter["landing_rollouts"] += 1
        mode = FOLD_B | (FOLD_A if fold_a else 0)
        k = start
        while True:
            if s_l[k] >= L - end_tol:
                ra, rb = ratios(k)
                return "landed" if max(ra, rb) <= 1.0 + 1e-9 else "over"
            if k > start and is_slow(k):
                return "short"
            if k == start and first is not None:
                res, clipped = step(k, fold_a, True, first)
                if res is None:
                    return "infeasible"
            else:
                res, clipped = step(k, fold_a, True)
            if res is None:
                return "over" if clipped else "short"
            push(res, mode)
            k += 1

    def finish(ref: int, robots: list[str]) -> str:
        """Steps v-w: the end's fold-back scenario.

        The pointer is the end of the locus; the degree grows by one knot at a time, each
        time re-planning from ``ref − degree`` with maximum deceleration (smallest ``ds``,
        and A's shortest point if A has the larger velocity). The first degree whose
        deceleration stops short of the end brackets the answer with the previous one: the
        first trial increment of that knot (step k) is then adjusted by bisection between
        its smallest and its progressive value until the deceleration lands on the end at
        stoppage velocity. Returns ``"landed"`` or ``"short"`` (no increment lands exactly;
        the robots are then at stoppage velocity short of the end and planning continues).
        """
        fold_a = "A" in robots
        for k in ("A", "B"):
            pointer[k] = L if k in robots or k == "B" else pointer[k]
        d = 0
        while True:
            d += 1
            for r in robots:
                degree[r] = d
                events.append(FoldBackEvent(r, L, ref, d, True))
            start = ref - d
            if start < anchor[0]:
                if anchor[0] == 0 or creep[0]:
                    raise InfeasibleError(
                        f"the thesis planner cannot stop at the end of the locus (s = {L:.6g} "
                        f"m): folding back to t = {anchor[0] * T:.6g} s does not help")
                # the hop after a short landing cannot stop at the end either: re-plan it
                # from its restart point at no more than stoppage velocity (module docstring)
                del s_l[anchor[0] + 1:], pa_l[anchor[0] + 1:], pb_l[anchor[0] + 1:]
                del mode_l[anchor[0] + 1:]
                creep[0] = True
                counter["creeps"] += 1
                return "creep"
            out = end_rollout(start, fold_a, None)
            if out == "landed":
                return out
            if out == "over":
                continue
            lo_ds = s_l[start + 1] - s_l[start]                 # smallest increment: short
            short_ds = None                                     # a verified "short" start
            hi_res, _ = step(start, fold_a, False)              # largest increment
            if hi_res is None:
                return end_rollout(start, fold_a, None)
            hi_ds = hi_res[0]
            out = end_rollout(start, fold_a, hi_ds)
            if out == "landed":
                return out
            if out == "short":
                return out      # even the largest increment stops short: plan the hop
            for _ in range(40):
                mid = 0.5 * (lo_ds + hi_ds)
                out = end_rollout(start, fold_a, mid)
                if out == "landed":
                    return out
                if out == "short":
                    lo_ds = short_ds = mid
                else:
                    hi_ds = mid
                if hi_ds - lo_ds <= 1e-14 * L:
                    break
            return end_rollout(start, fold_a, short_ds)

    anchor = [0]
    creep = [False]     # the hop after a short landing is planned at stoppage velocity

    def after_finish(out: str) -> None:
        nonlocal i
        i = len(s_l) - 1
        if out in ("short", "creep"):
            # the remaining hop is planned afresh from here (pointers cleared)
            anchor[0] = i
            for k in ("A", "B"):
                pointer[k], degree[k] = -math.inf, 0
        if out == "short":
            counter["short_landings"] += 1

    while True:
        s = s_l[i]
        if s >= L - end_tol:                               # t) the end is reached
            ra, rb = ratios(i)                             # u) stoppage velocity
            if max(ra, rb) <= 1.0 + 1e-9:
                break
            after_finish(finish(i, end_robots(ra, rb)))    # v, w)
            continue
        # a mid-locus fold-back that has brought both robots to stoppage velocity before
        # passing its pointer has nothing left to decelerate: plan this step progressively
        # (the smallest ds from rest is ~0 and would crawl; see the module docstring)
        slow = i > 0 and is_slow(i)
        fold_a = s <= pointer["A"] and not (slow and pointer["A"] < L)
        fold_b = s <= pointer["B"] and not (slow and pointer["B"] < L)
        if single:
            fold_b = fold_b or fold_a
        res, clipped = step(i, fold_a, fold_b, capped=creep[0])
        if res is None:
            if i == anchor[0] and i == 0:
                raise InfeasibleError(f"the thesis planner finds no feasible first step at "
                                      f"s = 0 m, t = 0 s (from rest)")
            if clipped:
                # u) in the vicinity of the end every feasible step would overshoot it: the
                # robots are too fast to stop there — the end's fold-back scenario
                ra, rb = ratios(i)
                after_finish(finish(i, end_robots(ra, rb)))
                continue
            # which robot has no solution: A if no trial increment even lets A move along d
            va, vb = vel(pa_l, i), vel(pb_l, i)
            rel = pa_l[i] - pb_l[i]
            n_prev = float(np.hypot(*(rel - (pa_l[i - 1] - pb_l[i - 1])))) if i > 0 else 0.0
            grid = np.linspace(max(n_prev - W, 1e-9 * (n_prev + W)), n_prev + W, _SCAN)
            grid = grid[grid <= L - s] if np.any(grid <= L - s) else grid[:1]
            fa, _, _, _ = search.evaluate(s, rel, va, vb, grid, fold_a)
            robot = "B" if (fa.any() and not single) else "A"
            fold_back([robot], s, at_end=False)
            if i < anchor[0]:
                raise InfeasibleError(f"the thesis planner folded back past its restart "
                                      f"point at t = {anchor[0] * T:.6g} s")
            continue
        push(res, (FOLD_A if fold_a else 0) | (FOLD_B if (fold_b and not single) else 0)
             | (FOLD_A if (single and fold_b) else 0))
        i += 1                                             # m) next segment
    evaluated = counter["evaluated"]

    wall = time.perf_counter() - t_start
    s_arr = np.array(s_l)
    d_a = np.array(pa_l)
    d_b = np.array(pb_l)
    name = "thesis-single" if single else "thesis"
    params = {"planner": name, "fairness": None if fairness is None else fairness.as_list(),
              "a_max_A": a_a, "a_max_B": a_b, "robot_B_stopped": single,
              "parameter": "arc length (m)", "scan": _SCAN, "refine": [_REFINE] * _REFINE_LEVELS,
              "stoppage_velocity_m_s": v_stop}
    metrics = {"completion_time": (s_arr.size - 1) * T,
               "fold_backs": len(events),
               "end_fold_backs": sum(e.at_end for e in events),
               "max_fold_back_degree": max((e.degree for e in events), default=0),
               "fold_backs_A": sum(e.robot == "A" for e in events),
               "fold_backs_B": sum(e.robot == "B" for e in events),
               "knots_evaluated": evaluated, "wall_time_s": wall,
               "landing_rollouts": counter["landing_rollouts"],
               "short_landings": counter["short_landings"],
               "stoppage_velocity_hops": counter["creeps"],
               "fold_back_events": [[e.robot, e.s, e.knot, e.degree, e.at_end]
                                    for e in events[:200]]}
    mode = np.array(mode_l, dtype=float)
    return build_plan(rig, locus, name, s_arr, d_a, d_b, params, metrics,
                      info={"mode": mode})


def _choose(search: _Search, s: float, rel: np.ndarray, va: np.ndarray, vb: np.ndarray,
            fold_a: bool, fold_b: bool, n_prev: float, W: float, L: float,
            v_stop: tuple[float, float] | None = None, capped: bool = False
            ) -> tuple[tuple[float, np.ndarray, np.ndarray] | None, bool]:
    """Steps k–l: the largest (or, folding back B, the smallest) feasible ``ds`` (None if
    there is none), and whether the trial window was cut by the end of the locus.

    ``capped``: only increments after which both robots are within their stoppage velocity
    (every axis step ``≤ a·T²``) are feasible (the hop after a short landing)."""
    T = search.T

    def slow(da: np.ndarray, db: np.ndarray) -> np.ndarray:
        return ((np.max(np.abs(da), axis=-1) <= v_stop[0] * T * (1 + 1e-9))
                & (np.max(np.abs(db), axis=-1) <= v_stop[1] * T * (1 + 1e-9)))

    rest = L - s
    lo = max(n_prev - W, 0.0)
    hi = (n_prev + W) * 1.001 + 1e-15   # chord ≤ arc: a small margin for the arc length
    clipped = hi >= rest
    if clipped:
        # the end is within reach: hitting it exactly is preferred in either mode
        fe = search.evaluate(s, rel, va, vb, np.array([rest]), fold_a, capped)
        if fe[1][0] and ((not fold_b and not capped) or v_stop is None
                         or bool(slow(fe[2][0], fe[3][0]))):
            # decelerating, land only at stoppage velocity: a faster landing cannot be undone
            return (rest, fe[2][0], fe[3][0]), True
        hi = rest
    lo = max(lo, hi * 1e-9)
    if hi <= lo:
        return None, clipped
    grid = np.linspace(lo, hi, _SCAN)
    _, ok, da, db = search.evaluate(s, rel, va, vb, grid, fold_a, capped)
    if capped:
        ok = ok & slow(da, db)
    if not ok.any():
        return None, clipped
    idx = np.flatnonzero(ok)
    if fold_b:
        k = int(idx[0])
        a_in, b_out = grid[k], (grid[k - 1] if k > 0 else None)
    else:
        k = int(idx[-1])
        a_in, b_out = grid[k], (grid[k + 1] if k + 1 < grid.size else None)
    best = (float(grid[k]), da[k], db[k])
    if b_out is None:
        return best, clipped
    for _ in range(_REFINE_LEVELS):
        sub = np.linspace(a_in, b_out, _REFINE + 1)[1:-1]
        _, ok, da, db = search.evaluate(s, rel, va, vb, sub, fold_a, capped)
        if capped:
            ok = ok & slow(da, db)
        if not ok.any():
            b_out = sub[0]
            continue
        j = int(np.flatnonzero(ok)[-1])   # sub runs from the feasible end outwards
        best = (float(sub[j]), da[j], db[j])
        a_in = sub[j]
        b_out = sub[j + 1] if j + 1 < sub.size else b_out
    return best, clipped
