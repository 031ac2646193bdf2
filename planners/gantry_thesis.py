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

Reading of steps v–w as the fold-back scenario of steps o–r (fixed in issue 10): "recursively
go back to previous states using folding back scenario" is read literally, so the end's
fold-back obeys step r too — a re-planned deceleration that meets a no-solution *before* the
end while the robots are still faster than stoppage velocity ("inability to find successive
feasible solutions until surpassing the folding back point") means the degree grows, exactly
as when it overshoots. It was read as a "short" landing before, which made the fast knot where
the deceleration got stuck the restart point of a fresh hop: the hop's first step then had no
solution and nowhere to fold back to ("cannot fold back past its restart point"), which is
how a circle drawn as a dense polyline (a 5 mm arc at every vertex) and its semicircle failed.
A short landing is now only a deceleration that reaches stoppage velocity before the end.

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

Code: :class:`ThesisGantryPlanner` runs the flow of Fig. 4.5 (:meth:`~ThesisGantryPlanner.plan`)
over a :class:`_State` record (the knots planned so far, the two fold-back pointers and
degrees, the restart point, the counters), with one method per group of steps; the
vectorised feasibility of trial increments (steps c–j) and the choice among them (k–l) are
:class:`_IncrementSearch`. :func:`plan_thesis` is the entry point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from models.errors import InfeasibleError
from models.gantry import DualGantryParams
from models.validate import positive_int
from planners.gantry_common import FairnessBand, build_plan
from planners.locus import Locus, _eval_points
from planners.plan import Plan

_SCAN = 64
_REFINE = 16
_REFINE_LEVELS = 2
#: relative slack on the limits in the feasibility checks (float rounding only)
_TOL = 1e-12

PROGRESSIVE, FOLD_A, FOLD_B = 0, 1, 2

#: how a deceleration towards the end went (see :meth:`ThesisGantryPlanner._decelerate_to_end`)
#: and how the end's fold-back scenario ended (``"creep"``: the hop is re-planned at stoppage
#: velocity)
Outcome = Literal["landed", "over", "short", "stuck", "infeasible", "creep"]


@dataclass(frozen=True)
class FoldBackEvent:
    """One no-solution occurrence: where, which robot, and the resulting degree."""

    robot: str
    s: float
    knot: int
    degree: int
    at_end: bool


class _Knot(NamedTuple):
    """What a step from knot k starts from (step b)."""

    s: float            # locus parameter (arc length), m
    rel: np.ndarray     # relative position P_A − P_B = Q_k, (2,), m
    va: np.ndarray      # A's end-effector velocity over the last step, (2,), m/s
    vb: np.ndarray      # B's, (2,), m/s
    n_prev: float       # length of the last relative step |Q_k − Q_{k−1}|, m (0 at knot 0)


class _Trials(NamedTuple):
    """Steps c–j for K trial increments."""

    feasible_a: np.ndarray  # (K,) bool: A can move along d within a_A (and the band)
    feasible: np.ndarray    # (K,) bool: and B's complementary motion is within a_B
    da: np.ndarray          # δ_A, (K, 2), m
    db: np.ndarray          # δ_B, (K, 2), m


class _Step(NamedTuple):
    """One step knot k → k+1: the parameter increment and both robots' motions."""

    ds: float           # parameter increment, m
    da: np.ndarray      # δ_A, (2,), m
    db: np.ndarray      # δ_B, (2,), m


class _Choice(NamedTuple):
    """Steps k–l: the chosen step (None: no feasible increment) and whether the trial window
    was cut by the end of the locus."""

    step: _Step | None
    clipped: bool


class _VelocityRatios(NamedTuple):
    """Each robot's largest axis velocity over its stoppage velocity ``a·T`` (step u)."""

    a: float
    b: float            # 0 when B is stopped


class _Primitives(NamedTuple):
    """The locus's primitives as arrays, for :meth:`_IncrementSearch._point`."""

    breaks: np.ndarray
    sx: np.ndarray
    sy: np.ndarray
    heads: np.ndarray
    kap: np.ndarray
    last: int
    length: float


class _IncrementSearch:
    """Feasibility of trial increments from one knot (steps c–j), vectorised over ``ds``,
    and the choice of the increment (steps k–l)."""

    def __init__(self, locus: Locus, T: float, a_a: float, a_b: float,
                 fairness: FairnessBand | None, single: bool, W: float,
                 v_stop: tuple[float, float]) -> None:
        self.locus, self.T, self.a_a, self.a_b = locus, T, a_a, a_b
        self.fair = fairness
        self.single = single
        self.W = W                  # half-width of the trial window around n_prev, m
        self.L = locus.length
        self.v_stop = v_stop        # (A, B) stoppage velocities a·T, m/s
        starts, heads, kap, rate = locus._arrays()
        self._prims = _Primitives(locus.breaks, starts[:, 0], starts[:, 1], heads, kap,
                                  len(locus.primitives) - 1, locus.length)
        self._clothoid = (starts, rate) if locus.has_clothoids else None

    def _point(self, sq: np.ndarray) -> np.ndarray:
        """Locus points at ``sq`` (already within [0, L] up to rounding), (K, 2), m."""
        breaks, sx, sy, heads, kap, last, L = self._prims
        sq = np.minimum(sq, L)
        k = np.minimum(np.searchsorted(breaks, sq, side="right") - 1, last)
        u = sq - breaks[k]
        if self._clothoid is not None:              # a fitted locus: the general evaluation
            starts, rate = self._clothoid
            return _eval_points(starts[k], heads[k], kap[k], u, rate[k])
        half = 0.5 * kap[k] * u
        fac = np.sinc(half / np.pi)                     # sin(half)/half, exact at 0
        mid = heads[k] + half
        pts = np.empty((sq.shape[0], 2))                # filled in place: np.stack costs more
        pts[:, 0] = sx[k] + u * fac * np.cos(mid)
        pts[:, 1] = sy[k] + u * fac * np.sin(mid)
        return pts

    def evaluate(self, knot: _Knot, ds: np.ndarray, fold_a: bool,
                 capped: bool = False) -> _Trials:
        """Steps c–j for each trial ``ds`` (K,) from ``knot``.

        ``capped``: both robots must end the step within their stoppage velocity (every axis
        step ``≤ a·T²``), which bounds μ for A (``|μ d̂_j| ≤ a_A T²``) and for B
        (``|(μ − |d|) d̂_j| ≤ a_B T²``)."""
        T, aa, ab = self.T, self.a_a, self.a_b
        va, vb = knot.va, knot.vb
        q = self._point(knot.s + ds)                       # c) trial point, eq. 4.4
        d = q - knot.rel                                  # d) direction vector, eq. 4.8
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
            amax = np.abs(dh).max(axis=1)
            mu_lo = np.maximum(mu_lo, np.maximum(-aa * T * T / amax, n - ab * T * T / amax))
            mu_hi = np.minimum(mu_hi, np.minimum(aa * T * T / amax, n + ab * T * T / amax))
        # an axis d does not move along that cannot stop makes the interval empty (mu_lo =
        # +inf): the slack must stay finite, or inf <= x + inf would call it feasible
        slack = _TOL * (np.where(np.isfinite(mu_lo), np.abs(mu_lo), 0.0)
                        + np.where(np.isfinite(mu_hi), np.abs(mu_hi), 0.0) + n)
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
            mu = np.where(np.isfinite(mu), mu, 0.0)        # empty interval: infeasible anyway
        da = mu[:, None] * dh
        db = np.zeros_like(da) if self.single else da - d  # h) complementary motion, eq. 4.11
        acc_b = (db - vb * T) / (T * T)                    # i) B's acceleration
        feas_b = (np.abs(acc_b) <= ab * (1 + _TOL)).all(axis=1)  # j) (rounding only: a 1e-9
        # slack here let the sampled plan exceed B's limit by 1.0002e-9 of it)
        return _Trials(feas_a, feas_a & feas_b, da, db)

    def _slow(self, da: np.ndarray, db: np.ndarray) -> np.ndarray:
        """Both robots within their stoppage velocity after the step (every axis step
        ``≤ a·T²``)."""
        T = self.T
        return ((np.abs(da).max(axis=-1) <= self.v_stop[0] * T * (1 + 1e-9))
                & (np.abs(db).max(axis=-1) <= self.v_stop[1] * T * (1 + 1e-9)))

    def best_increment(self, knot: _Knot, fold_a: bool, fold_b: bool,
                       capped: bool = False) -> _Choice:
        """Steps k–l: the largest (or, folding back B, the smallest) feasible ``ds``.

        The window ``n_prev ± W`` is scanned with :data:`_SCAN` trials and the wanted end of
        the feasible range refined :data:`_REFINE_LEVELS` times by :data:`_REFINE`. When the
        end of the locus is within reach, landing on it exactly is preferred.
        ``capped``: only increments after which both robots are within their stoppage
        velocity (every axis step ``≤ a·T²``) are feasible (the hop after a short landing)."""
        rest = self.L - knot.s
        lo = max(knot.n_prev - self.W, 0.0)
        hi = (knot.n_prev + self.W) * 1.001 + 1e-15  # chord ≤ arc: a margin for the arc length
        clipped = hi >= rest
        if clipped:
            # the end is within reach: hitting it exactly is preferred in either mode
            fe = self.evaluate(knot, np.array([rest]), fold_a, capped)
            if fe.feasible[0] and ((not fold_b and not capped)
                                   or bool(self._slow(fe.da[0], fe.db[0]))):
                # decelerating, land only at stoppage velocity: a faster landing cannot be undone
                return _Choice(_Step(rest, fe.da[0], fe.db[0]), True)
            hi = rest
        lo = max(lo, hi * 1e-9)
        if hi <= lo:
            return _Choice(None, clipped)
        grid = np.linspace(lo, hi, _SCAN)
        _, ok, da, db = self.evaluate(knot, grid, fold_a, capped)
        if capped:
            ok = ok & self._slow(da, db)
        if not ok.any():
            return _Choice(None, clipped)
        idx = np.flatnonzero(ok)
        if fold_b:
            k = int(idx[0])
            a_in, b_out = grid[k], (grid[k - 1] if k > 0 else None)
        else:
            k = int(idx[-1])
            a_in, b_out = grid[k], (grid[k + 1] if k + 1 < grid.size else None)
        best = _Step(float(grid[k]), da[k], db[k])
        if b_out is None:
            return _Choice(best, clipped)
        for _ in range(_REFINE_LEVELS):
            sub = np.linspace(a_in, b_out, _REFINE + 1)[1:-1]
            _, ok, da, db = self.evaluate(knot, sub, fold_a, capped)
            if capped:
                ok = ok & self._slow(da, db)
            if not ok.any():
                b_out = sub[0]
                continue
            j = int(np.flatnonzero(ok)[-1])   # sub runs from the feasible end outwards
            best = _Step(float(sub[j]), da[j], db[j])
            a_in = sub[j]
            b_out = sub[j + 1] if j + 1 < sub.size else b_out
        return _Choice(best, clipped)


def _inf_per_robot() -> dict[str, float]:
    return {"A": -math.inf, "B": -math.inf}


@dataclass
class _State:
    """The planner's state (Fig. 4.5): the knots planned so far and the fold-back bookkeeping.

    Knot k's state is ``s[k]``, ``pa[k]``, ``pb[k]`` (both end effectors' displacement from
    the common start, global, (2,), m; velocities are their first differences) and
    ``mode[k]`` (the bits :data:`FOLD_A`, :data:`FOLD_B` of the step that reached it).
    """

    s: list[float] = field(default_factory=lambda: [0.0])
    pa: list[np.ndarray] = field(default_factory=lambda: [np.zeros(2)])
    pb: list[np.ndarray] = field(default_factory=lambda: [np.zeros(2)])
    mode: list[int] = field(default_factory=lambda: [PROGRESSIVE])
    #: the current knot (the segment counter of step m)
    i: int = 0
    #: o) each robot's fold-back pointer, m (−inf: none)
    pointer: dict[str, float] = field(default_factory=_inf_per_robot)
    #: o, r) each robot's fold-back degree, knots
    degree: dict[str, int] = field(default_factory=lambda: {"A": 0, "B": 0})
    #: the restart point: no fold-back steps back before it (0, or a short landing's knot)
    anchor: int = 0
    #: the hop after a short landing is planned at stoppage velocity
    creep: bool = False
    events: list[FoldBackEvent] = field(default_factory=list)
    #: knot evaluations (calls of the increment search), capped by ``max_steps``
    evaluated: int = 0
    landing_rollouts: int = 0
    short_landings: int = 0
    creeps: int = 0

    def truncate(self, k: int) -> None:
        """Forget the knots after knot ``k``."""
        del self.s[k + 1:], self.pa[k + 1:], self.pb[k + 1:], self.mode[k + 1:]

    def clear_pointers(self) -> None:
        for r in ("A", "B"):
            self.pointer[r], self.degree[r] = -math.inf, 0


def _velocity(p: list[np.ndarray], k: int, T: float) -> np.ndarray:
    """The velocity over the step into knot ``k`` (zero at knot 0), (2,), m/s."""
    return (p[k] - p[k - 1]) / T if k > 0 else np.zeros(2)


class ThesisGantryPlanner:
    """The planner of sec. 4.3.2 for one rig, locus and band; :meth:`plan` runs it.

    Step a) (the parameterisation) is the locus's arc length. One method per group of the
    thesis's steps: :meth:`_next_increment` (b–l), :meth:`_append_knot` (g, h, m),
    :meth:`_fold_modes` (q, s), :meth:`_no_solution` (n–r, and u's "near vicinity"),
    :meth:`_fold_back` (o, p, r), :meth:`_fold_back_at_end` (v, w) with
    :meth:`_decelerate_to_end` and :meth:`_resume_after_end`; the state is a :class:`_State`.
    """

    def __init__(self, rig: DualGantryParams, locus: Locus, fairness: FairnessBand | None,
                 single: bool = False, max_steps: int = 50_000) -> None:
        self.max_steps = positive_int("max_steps", max_steps)
        if single:
            fairness = None
        self.rig, self.locus, self.fairness, self.single = rig, locus, fairness, single
        self.T = T = rig.ts
        self.a_a = a_a = rig.a.a_max
        self.a_b = a_b = rig.b.a_max
        self.L = locus.length
        W = math.sqrt(2.0) * (a_a + (0.0 if single else a_b)) * T * T
        self.W = W
        self.v_stop = {"A": a_a * T, "B": a_b * T}
        self.end_tol = 1e-12 * self.L
        self.search = _IncrementSearch(locus, T, a_a, a_b, fairness, single, W,
                                       (self.v_stop["A"], self.v_stop["B"]))
        self.state = _State()

    # ------------------------------------------------------------------ the flow (Fig. 4.5)
    def plan(self, t_start: float | None = None) -> Plan:
        """Plan the locus from rest to rest (steps b–w) and return the plan.

        ``t_start``: the ``time.perf_counter()`` the metric ``wall_time_s`` counts from
        (default: now). Plans from a fresh state each call."""
        t_start = time.perf_counter() if t_start is None else t_start
        st = self.state = _State()
        L, end_tol = self.L, self.end_tol
        while True:
            s = st.s[st.i]
            if s >= L - end_tol:                               # t) the end is reached
                ratios = self._velocity_ratios(st.i)           # u) stoppage velocity
                if max(ratios) <= 1.0 + 1e-9:
                    break
                self._resume_after_end(self._fold_back_at_end(st.i, self._end_robots(ratios)))
                continue                                       # v, w)
            fold_a, fold_b = self._fold_modes(s)
            choice = self._next_increment(st.i, fold_a, fold_b, capped=st.creep)
            if choice.step is None:
                self._no_solution(fold_a, choice.clipped)
                continue
            self._append_knot(choice.step, self._mode(fold_a, fold_b))
            st.i += 1                                          # m) next segment
        return self._result(time.perf_counter() - t_start)

    # ------------------------------------------------------------------ knots (b, g, h, m)
    def _knot(self, k: int) -> _Knot:
        """b) the state a step from knot ``k`` starts from."""
        st, T = self.state, self.T
        va, vb = _velocity(st.pa, k, T), _velocity(st.pb, k, T)
        rel = st.pa[k] - st.pb[k]
        n_prev = float(np.hypot(*(rel - (st.pa[k - 1] - st.pb[k - 1])))) if k > 0 else 0.0
        return _Knot(st.s[k], rel, va, vb, n_prev)

    def _append_knot(self, step: _Step, mode: int) -> None:
        """g, h) the new knot after the last one: parameter and both robots' positions."""
        st = self.state
        k = len(st.s) - 1
        st.s.append(min(st.s[k] + step.ds, self.L))
        st.pa.append(st.pa[k] + step.da)
        st.pb.append(st.pb[k] + step.db)
        st.mode.append(mode)

    def _velocity_ratios(self, k: int) -> _VelocityRatios:
        """u) each robot's largest axis velocity at knot ``k`` over its stoppage velocity."""
        st, T = self.state, self.T
        ra = float(np.abs(_velocity(st.pa, k, T)).max()) / self.v_stop["A"]
        rb = 0.0 if self.single else float(np.abs(_velocity(st.pb, k, T)).max()) / self.v_stop["B"]
        return _VelocityRatios(ra, rb)

    def _at_stoppage_velocity(self, k: int) -> bool:
        ra, rb = self._velocity_ratios(k)
        return ra <= 1.0 and rb <= 1.0

    # ------------------------------------------------------------------ one step (b–l)
    def _count_evaluation(self) -> None:
        st = self.state
        st.evaluated += 1
        if st.evaluated > self.max_steps:
            k = len(st.s) - 1
            raise InfeasibleError(
                f"the thesis planner did not finish within {self.max_steps} knot evaluations "
                f"(--max-steps): stuck at s = {st.s[k]:.6g} m of {self.L:.6g} m, t = "
                f"{k * self.T:.6g} s ({len(st.events)} fold-backs)")

    def _next_increment(self, k: int, fold_a: bool, fold_b: bool, forced: float | None = None,
                        capped: bool = False) -> _Choice:
        """Steps b–l: plan knot k → k+1 (``forced``: take this ds if it is feasible)."""
        self._count_evaluation()
        knot = self._knot(k)
        if forced is not None:
            fe = self.search.evaluate(knot, np.array([forced]), fold_a)
            return _Choice(_Step(forced, fe.da[0], fe.db[0]) if fe.feasible[0] else None, False)
        return self.search.best_increment(knot, fold_a, fold_b, capped)

    def _mode(self, fold_a: bool, fold_b: bool) -> int:
        """The mode bits of a step (B stopped: its fold-back is A's)."""
        single = self.single
        return ((FOLD_A if fold_a else 0) | (FOLD_B if (fold_b and not single) else 0)
                | (FOLD_A if (single and fold_b) else 0))

    # ------------------------------------------------------------------ fold-back (n–s)
    def _fold_modes(self, s: float) -> tuple[bool, bool]:
        """q, s) whether A and B plan this step in fold-back mode: until the parameter
        passes their pointer.

        A mid-locus fold-back that has brought both robots to stoppage velocity before
        passing its pointer has nothing left to decelerate: this step is then planned
        progressively (the smallest ds from rest is ~0 and would crawl; module docstring)."""
        st = self.state
        slow = st.i > 0 and self._at_stoppage_velocity(st.i)
        fold_a = s <= st.pointer["A"] and not (slow and st.pointer["A"] < self.L)
        fold_b = s <= st.pointer["B"] and not (slow and st.pointer["B"] < self.L)
        if self.single:
            fold_b = fold_b or fold_a
        return fold_a, fold_b

    def _no_solution(self, fold_a: bool, clipped: bool) -> None:
        """n) no feasible increment at the current knot: fold back (o–r), or, near the end,
        the end's fold-back scenario (u–w)."""
        st = self.state
        i = st.i
        if i == st.anchor and i == 0:
            raise InfeasibleError("the thesis planner finds no feasible first step at "
                                  "s = 0 m, t = 0 s (from rest)")
        if clipped:
            # u) in the vicinity of the end every feasible step would overshoot it: the
            # robots are too fast to stop there — the end's fold-back scenario
            ratios = self._velocity_ratios(i)
            self._resume_after_end(self._fold_back_at_end(i, self._end_robots(ratios)))
            return
        self._fold_back(self._robot_without_solution(fold_a), st.s[i])
        if st.i < st.anchor:
            raise InfeasibleError(f"the thesis planner folded back past its restart "
                                  f"point at t = {st.anchor * self.T:.6g} s")

    def _robot_without_solution(self, fold_a: bool) -> str:
        """o) which robot has no solution: A if no trial increment even lets A move along d."""
        knot = self._knot(self.state.i)
        n_prev, W, rest = knot.n_prev, self.W, self.L - knot.s
        grid = np.linspace(max(n_prev - W, 1e-9 * (n_prev + W)), n_prev + W, _SCAN)
        grid = grid[grid <= rest] if np.any(grid <= rest) else grid[:1]
        feasible_a = self.search.evaluate(knot, grid, fold_a).feasible_a
        return "B" if (feasible_a.any() and not self.single) else "A"

    def _fold_back(self, robot: str, s_fail: float) -> None:
        """o, p, r) update ``robot``'s pointer and degree, step back ``degree`` knots."""
        st = self.state
        if s_fail > st.pointer[robot]:                    # o) new pointer, degree 1
            st.pointer[robot] = s_fail
            st.degree[robot] = 1
        else:                                             # r) failing again: deeper
            st.degree[robot] += 1
        st.events.append(FoldBackEvent(robot, s_fail, st.i, st.degree[robot], False))
        back = max(st.anchor, st.i - st.degree[robot])    # p) step back
        if back == st.i:
            # nothing to step back to: re-planning would repeat the same no-solution
            raise InfeasibleError(
                f"the thesis planner finds no solution at s = {s_fail:.6g} m, "
                f"t = {st.i * self.T:.6g} s, and cannot fold back past its restart point at "
                f"t = {st.anchor * self.T:.6g} s")
        st.i = back
        st.truncate(back)

    # ------------------------------------------------------------------ the end (t–w)
    def _end_robots(self, ratios: _VelocityRatios) -> list[str]:
        """v) the robot with the larger velocity ratio; the relative motion is only slowed by
        a smaller parameter increment, so B's rule (smallest ds) always applies at the end."""
        if self.single:
            return ["A"]
        return ["A", "B"] if ratios.a >= ratios.b else ["B"]

    def _decelerate_to_end(self, start: int, fold_a: bool, first: float | None) -> Outcome:
        """w) from knot ``start``, decelerate with the end's fold-back rules until the end.

        The first step takes the increment ``first`` when given.
        Leaves the knots in the state and returns ``"landed"`` (at the end, stoppage
        velocity met), ``"over"`` (too fast to stop at the end), ``"short"`` (the robots
        came to stoppage velocity before the end), ``"stuck"`` (a no-solution before the end
        while still faster than stoppage velocity: step r's "inability to find successive
        feasible solutions until surpassing the folding back point", so the degree must grow)
        or ``"infeasible"`` (the forced first increment is not feasible).
        """
        st = self.state
        st.truncate(start)
        st.landing_rollouts += 1
        mode = FOLD_B | (FOLD_A if fold_a else 0)
        k = start
        while True:
            if st.s[k] >= self.L - self.end_tol:
                return "landed" if max(self._velocity_ratios(k)) <= 1.0 + 1e-9 else "over"
            if k > start and self._at_stoppage_velocity(k):
                return "short"
            if k == start and first is not None:
                choice = self._next_increment(k, fold_a, True, first)
                if choice.step is None:
                    return "infeasible"
            else:
                choice = self._next_increment(k, fold_a, True)
            if choice.step is None:
                if choice.clipped:
                    return "over"
                return "short" if k > start and self._at_stoppage_velocity(k) else "stuck"
            self._append_knot(choice.step, mode)
            k += 1

    def _fold_back_at_end(self, ref: int, robots: list[str]) -> Outcome:
        """Steps v–w: the end's fold-back scenario, failing at knot ``ref``.

        The pointer is the end of the locus; the degree grows by one knot at a time, each
        time re-planning from ``ref − degree`` with maximum deceleration (smallest ``ds``,
        and A's shortest point if A has the larger velocity). The first degree whose
        deceleration stops short of the end brackets the answer with the previous one: the
        first trial increment of that knot (step k) is then adjusted by bisection between
        its smallest and its progressive value until the deceleration lands on the end at
        stoppage velocity. Returns ``"landed"``, ``"short"`` (no increment lands exactly;
        the robots are then at stoppage velocity short of the end and planning continues),
        ``"creep"`` (the fold-back would go back past the restart point of a short landing:
        the hop is re-planned from there at stoppage velocity) or, rarely, ``"over"``.
        """
        st, L = self.state, self.L
        fold_a = "A" in robots
        if fold_a:
            st.pointer["A"] = L
        st.pointer["B"] = L
        d = 0
        while True:
            d += 1
            for r in robots:
                st.degree[r] = d
                st.events.append(FoldBackEvent(r, L, ref, d, True))
            start = ref - d
            if start < st.anchor:
                if st.anchor == 0 or st.creep:
                    raise InfeasibleError(
                        f"the thesis planner cannot stop at the end of the locus (s = {L:.6g} "
                        f"m): folding back to t = {st.anchor * self.T:.6g} s does not help")
                # the hop after a short landing cannot stop at the end either: re-plan it
                # from its restart point at no more than stoppage velocity (module docstring)
                st.truncate(st.anchor)
                st.creep = True
                st.creeps += 1
                return "creep"
            out = self._decelerate_to_end(start, fold_a, None)
            if out == "landed":
                return out
            if out in ("over", "stuck"):   # step r: not past the pointer, deeper
                continue
            if len(st.s) <= start + 1:   # the deceleration found no step at all from here
                raise InfeasibleError(
                    f"the thesis planner cannot decelerate to the end of the locus (s = "
                    f"{L:.6g} m) from t = {start * self.T:.6g} s: no feasible step")
            lo_ds = st.s[start + 1] - st.s[start]               # smallest increment: short
            short_ds = None                                     # a verified "short" start
            hi = self._next_increment(start, fold_a, False).step  # largest increment
            if hi is None:
                return self._decelerate_to_end(start, fold_a, None)
            hi_ds = hi.ds
            out = self._decelerate_to_end(start, fold_a, hi_ds)
            if out == "landed":
                return out
            if out == "short":
                return out      # even the largest increment stops short: plan the hop
            for _ in range(40):
                mid = 0.5 * (lo_ds + hi_ds)
                out = self._decelerate_to_end(start, fold_a, mid)
                if out == "landed":
                    return out
                if out == "short":
                    lo_ds = short_ds = mid
                else:               # "over", "stuck" (too fast), "infeasible"
                    hi_ds = mid
                if hi_ds - lo_ds <= 1e-14 * L:
                    break
            return self._decelerate_to_end(start, fold_a, short_ds)

    def _resume_after_end(self, out: Outcome) -> None:
        """Continue planning from the last knot after the end's fold-back scenario; after a
        short landing (or a creep re-plan) the remaining hop is planned afresh from there
        (pointers cleared, the restart point moved)."""
        st = self.state
        st.i = len(st.s) - 1
        if out in ("short", "creep"):
            st.anchor = st.i
            st.clear_pointers()
        if out == "short":
            st.short_landings += 1

    # ------------------------------------------------------------------ the result
    def _result(self, wall: float) -> Plan:
        st, T, fairness, events = self.state, self.T, self.fairness, self.state.events
        s_arr = np.array(st.s)
        d_a = np.array(st.pa)
        d_b = np.array(st.pb)
        name = "thesis-single" if self.single else "thesis"
        params = {"planner": name, "fairness": None if fairness is None else fairness.as_list(),
                  "a_max_A": self.a_a, "a_max_B": self.a_b, "robot_B_stopped": self.single,
                  "parameter": "arc length (m)", "scan": _SCAN,
                  "refine": [_REFINE] * _REFINE_LEVELS, "stoppage_velocity_m_s": self.v_stop}
        metrics = {"completion_time": (s_arr.size - 1) * T,
                   "fold_backs": len(events),
                   "end_fold_backs": sum(e.at_end for e in events),
                   "max_fold_back_degree": max((e.degree for e in events), default=0),
                   "fold_backs_A": sum(e.robot == "A" for e in events),
                   "fold_backs_B": sum(e.robot == "B" for e in events),
                   "knots_evaluated": st.evaluated, "wall_time_s": wall,
                   "landing_rollouts": st.landing_rollouts,
                   "short_landings": st.short_landings,
                   "stoppage_velocity_hops": st.creeps,
                   "fold_back_events": [[e.robot, e.s, e.knot, e.degree, e.at_end]
                                        for e in events[:200]]}
        mode = np.array(st.mode, dtype=float)
        return build_plan(self.rig, self.locus, name, s_arr, d_a, d_b, params, metrics,
                          info={"mode": mode})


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
    try:
        return ThesisGantryPlanner(rig, locus, fairness, single, max_steps).plan(t_start)
    except InfeasibleError as e:
        # with no velocity limits every locus within the travel admits a plan: a refusal
        # here is the algorithm giving up, and says which planner plans it
        raise InfeasibleError(
            f"{e}; this is the thesis algorithm giving up, not a proof that the locus is "
            f"infeasible: the exact cooperative planner (--planner optimal"
            f"{', or single' if single else ''}) plans every locus within the travel"
        ) from None
