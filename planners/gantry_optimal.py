"""The exact time-optimal cooperative planner for two XY gantries (not in the thesis).

Problem (eqs 4.12–4.14): move the relative position ``rel = P_A − P_B`` along a locus
``P(s)`` (arc length ``s``) from rest to rest in minimum time, with every axis of robot k
within ``|ẍ^k|, |ÿ^k| ≤ a_k``.

Why this is optimal
-------------------
*Upper bound.* ``rel¨ = P_A¨ − P_B¨``, and each robot's acceleration lies in its box
``[−a_k, a_k]²`` (the mirroring of B's x axis maps its box onto itself). So ``rel¨`` lies in
the Minkowski sum of the two boxes, the box ``[−(a_A + a_B), a_A + a_B]²``. Any cooperative
motion is therefore a motion of a single point along the locus under per-axis limits
``a_A + a_B``; its time is at least the time-optimal parameterisation (TOPP) of the locus
under those limits.

*Achieved.* Split the relative motion in constant shares: ``dP_A = w·rel``,
``dP_B = −(1 − w)·rel``. Then ``|P_A¨| = w|rel¨|`` and ``|P_B¨| = (1 − w)|rel¨|`` per axis,
so both robots are inside their boxes iff ``|rel¨| ≤ a_eff(w) = min(a_A/w, a_B/(1 − w))``.
With ``w = a_A/(a_A + a_B)`` (proportional split), ``a_eff = a_A + a_B``: the bound is met,
so TOPP under ``a_A + a_B`` *is* the cooperative optimum. For equal robots the relative limit
doubles and, since a TOPP time scales as ``1/√a``, the optimum is ``1/√2`` of the
single-robot time (robot B stopped, limit ``a_A``).

*Travel* (not a thesis constraint, but a plan must fit the gantries): with a constant split
every joint is affine in ``w`` and in one axis of ``rel``, so both robots stay within their
travel along the whole locus iff ``w`` lies in an interval ``[w_lo, w_hi]`` computed from the
locus's per-axis extremes (:func:`travel_split_range`). The split is chosen in that interval
(intersected with the band below); ``a_eff(w)`` is unimodal, so the best split is the
proportional one clipped to it. If the interval is empty no constant split fits and the locus
is refused as not fitting the gantries (a split varying along the locus might still fit; it is
not explored). So the plan is *optimal among the constant splits that respect the travel* —
and the true cooperative optimum whenever the proportional split is in that interval (and in
the band), as on the default S and V.

*Fairness band* (eq. 4.15, on by default): A's share of every step must lie in
``[lo, hi]`` (default [0.35, 0.65]). With a constant split the share is exactly ``w``, so the
band is ``w ∈ [lo, hi]``; ``a_eff(w)`` rises up to the proportional split and falls after it,
so the best constant split in the band is the proportional split clipped to the band. The
band costs time only when ``a_A/(a_A + a_B)`` lies outside it (``a_A/a_B`` outside
[0.54, 1.86] for the default band); then ``a_eff < a_A + a_B`` and the time grows by
``√((a_A + a_B)/a_eff)``. That the constant split is optimal *under the band* is claimed
only among constant splits: a share varying along the locus is not explored (docs/readings.md §2 asks
for the best constant split). The band and the travel interval together: the best split is the
proportional split clipped to their intersection; if they do not meet the locus is refused,
saying the range the travel allows.

The TOPP itself (written here, numpy only)
------------------------------------------
In the phase plane ``x = ṡ²``, ``u = s̈`` (so ``dx/ds = 2u``) the relative acceleration is
``P'(s) u + P''(s) x``, linear in ``(u, x)``: each axis gives ``|P'_j u + P''_j x| ≤ a_eff``.
The locus is split into short intervals (each primitive on its own, so no interval straddles
a curvature jump) with constant ``u`` per interval; the constraints are imposed at *both* ends
of every interval (at the far end with ``x + 2hu``), so the continuous acceleration is within
the limit at every interval end and off it only by O(h²) inside arcs (and exactly on lines).
The maximum velocity curve (the largest ``x`` with a feasible ``u``) is closed form per
interval (pairwise intersections of the constraint bands). A backward pass computes the
largest controllable ``x`` at every grid point (from which rest at the end is still reachable:
the reachability sets of TOPP-RA, here intervals ``[0, x̄_i]`` in closed form), and a forward
pass from rest takes the largest feasible ``u`` that stays controllable. This greedy forward
pass is the time-optimal solution of the discretised problem (it maximises ``x`` at every
grid point, and time is ``∫ ds/√x``); switching points (bang-bang, including touches of the
velocity limit at arc extremes where a tangent is axis-aligned) come out of it without being
searched for.

Time sampling (made exact)
--------------------------
The continuous profile has constant ``s̈`` per interval, so ``s(t)`` is piecewise quadratic
and ``rel(t) = P(s(t))`` is C¹. The plan samples it at ``T_s``: the duration is rounded *up*
to a whole number of samples by a uniform slow-down ``t → c·t`` (c ≥ 1, which scales every
acceleration by ``1/c²``), chosen also large enough to absorb the O(h²) excess measured at
interval midpoints. Because ``rel`` is C¹ and piecewise C², a sample's second difference is a
triangle-weighted average of the continuous acceleration over the two neighbouring samples,
so it cannot exceed the continuous peak — also at arc/line junctions, where the continuous
acceleration jumps but its average does not overshoot. The second differences are checked
after sampling anyway and the slow-down is increased (never the limits relaxed) if any
exceeds the limit; ``slowdown`` and ``continuous_time`` are reported in the metrics.

Entry points (:mod:`planners.api`): :func:`plan` (:class:`GantryOptimalSpec`, the cooperative
optimum ``optimal``) and :func:`plan_single` (:class:`GantrySingleSpec`, robot A alone,
``single``); :func:`plan_optimal` is the same planner with loose arguments.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from models.errors import InfeasibleError, ParameterError
from models.gantry import DualGantryParams
from models.validate import positive_int
from planners.api import PlanResult, Progress, result_from_plan
from planners.gantry_common import (FairnessBand, GantryTask, build_plan, check_fairness,
                                    second_differences)
from planners.locus import Locus, heading_at
from planners.plan import Plan

#: |coefficient of u| below this is treated as zero (the row bounds x alone)
_EPS = 1e-13


@dataclass(frozen=True)
class TimeParameterization:
    """A time-optimal profile along a locus under per-axis limits.

    Attributes:
        s: grid of arc lengths, shape (M+1,), m.
        x: ṡ² at the grid points, shape (M+1,), m²/s².
        u: s̈ on each interval, shape (M,), m/s².
        t: time at the grid points, shape (M+1,), s (``t[-1]`` is the duration).
        a_limit: per-axis limit (x, y) of the relative acceleration, m/s².
        peak_ratio_mid: largest |acceleration| / limit at interval midpoints (≥ ~1 − O(h²)).
    """

    s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t: np.ndarray
    a_limit: tuple[float, float]
    peak_ratio_mid: float

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length and speed ṡ at times ``tau`` (s, in [0, duration]); each (K,)."""
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, self.u.size - 1)
        d = tau - self.t[i]
        v0 = np.sqrt(self.x[i])
        s = self.s[i] + v0 * d + 0.5 * self.u[i] * d * d
        s = np.minimum(np.maximum(s, self.s[i]), self.s[i + 1])
        return s, v0 + self.u[i] * d


def _grid(locus: Locus, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Grid points (every primitive end included) and the primitive of each interval."""
    h_target = locus.length / n
    pts = [np.array([0.0])]
    piece = []
    for k, (a, b) in enumerate(zip(locus.breaks[:-1], locus.breaks[1:])):
        m = max(2, int(math.ceil((b - a) / h_target)))
        pts.append(np.linspace(a, b, m + 1)[1:])
        piece.append(np.full(m, k))
    s = np.concatenate(pts)
    s[-1] = locus.length
    return s, np.concatenate(piece)


def _tangent_terms(locus: Locus, piece: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """P' and P'' at ``s`` evaluated on the given primitive (left/right limits at junctions)."""
    _, heads, kap, rate = locus._arrays()
    u = s - locus.breaks[piece]
    th = heading_at(heads[piece], kap[piece], rate[piece], u)
    c, sn = np.cos(th), np.sin(th)
    k = kap[piece] + rate[piece] * u
    return c, sn, -k * sn, k * c  # P'_x, P'_y, P''_x, P''_y


def time_optimal(locus: Locus, a_limit: float | tuple[float, float],
                 n_grid: int = 3000) -> TimeParameterization:
    """Time-optimal rest-to-rest parameterisation of ``locus`` under per-axis limits.

    Args:
        locus: the path (arc length parameterised).
        a_limit: per-axis limit of the path point's acceleration, m/s² (scalar or (x, y)).
        n_grid: target number of grid intervals over the whole locus (each primitive gets
            at least 2).
    Returns:
        the profile; raises :class:`InfeasibleError` if the locus cannot be traversed.
    """
    if np.isscalar(a_limit):
        ax = ay = float(a_limit)  # type: ignore[arg-type]  # a scalar: np.isscalar said so
    else:
        ax, ay = (float(v) for v in a_limit)  # type: ignore[union-attr]
    if not (ax > 0 and ay > 0 and math.isfinite(ax) and math.isfinite(ay)):
        raise ParameterError(f"acceleration limit must be > 0 m/s² per axis, got ({ax}, {ay})")
    n_grid = positive_int("n_grid", n_grid)
    s, piece = _grid(locus, n_grid)
    h = np.diff(s)
    m = h.size
    px0, py0, qx0, qy0 = _tangent_terms(locus, piece, s[:-1])
    px1, py1, qx1, qy1 = _tangent_terms(locus, piece, s[1:])
    # rows |c u + d x_i| <= a : near end (x_i) and far end (x_{i+1} = x_i + 2 h u)
    c = np.stack([px0, py0, px1 + 2 * h * qx1, py1 + 2 * h * qy1], axis=1)
    d = np.stack([qx0, qy0, qx1, qy1], axis=1)
    a = np.array([ax, ay, ax, ay])[None, :] * np.ones((m, 1))
    tiny = np.abs(c) <= _EPS
    cs = np.where(tiny, 1.0, c)
    beta = np.where(tiny, 0.0, -d / cs)               # band centre slope: u ∈ βx ± γ
    gamma = np.where(tiny, np.inf, a / np.abs(cs))    # band half-width
    # maximum velocity curve: rows that bound x alone, and pairwise band intersections
    with np.errstate(divide="ignore", invalid="ignore"):
        x_only = np.where(tiny & (np.abs(d) > 0), a / np.abs(d), np.inf).min(axis=1)
        db = beta[:, :, None] - beta[:, None, :]
        gg = gamma[:, :, None] + gamma[:, None, :]
        pair = np.where(db > 1e-300, gg / np.where(db > 1e-300, db, 1.0), np.inf)
    pair = np.where(np.isnan(pair), np.inf, pair)
    mvc = np.minimum(x_only, pair.reshape(m, -1).min(axis=1))
    # backward pass (controllable sets [0, xbar_i]): lower band edge βx − γ <= (xbar − x)/2h
    B = 2 * h[:, None] * beta + 1.0
    A = 2 * h[:, None] * np.where(tiny, 0.0, gamma)
    use = ~tiny
    xbar = np.empty(m + 1)
    xbar[m] = 0.0
    mvc_l = mvc.tolist()
    rows = [[(float(A[i, j]), float(B[i, j])) for j in range(4) if use[i, j]] for i in range(m)]
    nxt = 0.0
    for i in range(m - 1, -1, -1):
        best = mvc_l[i]
        for Aj, Bj in rows[i]:
            if Bj > 0.0:
                v = (nxt + Aj) / Bj
                if v < best:
                    best = v
        if best < 0.0:
            best = 0.0
        xbar[i] = best
        nxt = best
    # forward pass from rest: the largest u that keeps x_{i+1} controllable
    x = np.empty(m + 1)
    u = np.empty(m)
    x[0] = 0.0
    up_rows = [[(float(beta[i, j]), float(gamma[i, j])) for j in range(4) if use[i, j]]
               for i in range(m)]
    h_l = h.tolist()
    xi = 0.0
    for i in range(m):
        hi = h_l[i]
        ui = (xbar[i + 1] - xi) / (2 * hi)
        for bj, gj in up_rows[i]:
            v = bj * xi + gj
            if v < ui:
                ui = v
        xn = xi + 2 * hi * ui
        if xn < 0.0:
            xn = 0.0
            ui = -xi / (2 * hi)
        u[i] = ui
        x[i + 1] = xn
        xi = xn
    x[m] = 0.0
    u[m - 1] = -x[m - 1] / (2 * h_l[m - 1])
    root = np.sqrt(x)
    denom = root[:-1] + root[1:]
    if np.any(denom <= 0.0):
        i = int(np.argmax(denom <= 0.0))
        raise InfeasibleError(f"the locus cannot be traversed: the speed is zero on both ends "
                              f"of the interval at s = {s[i]:.6g} m")
    t = np.concatenate([[0.0], np.cumsum(2 * h / denom)])
    # acceleration at interval midpoints (x is linear in s on an interval)
    smid = 0.5 * (s[:-1] + s[1:])
    pxm, pym, qxm, qym = _tangent_terms(locus, piece, smid)
    xm = 0.5 * (x[:-1] + x[1:])
    ratio = max(float(np.max(np.abs(pxm * u + qxm * xm)) / ax),
                float(np.max(np.abs(pym * u + qym * xm)) / ay))
    return TimeParameterization(s=s, x=x, u=u, t=t, a_limit=(ax, ay), peak_ratio_mid=ratio)


@dataclass(frozen=True)
class SplitChoice:
    """The share of the relative motion each robot takes (constant along the locus).

    Attributes:
        w: robot A's share (dP_A = w·rel, dP_B = −(1 − w)·rel).
        a_eff: per-axis limit of the relative acceleration this split allows, m/s².
        a_bound: the Minkowski bound a_A + a_B (or a_A alone for ``single``), m/s².
    """

    w: float
    a_eff: float
    a_bound: float


def choose_split(a_a: float, a_b: float, fairness: FairnessBand | None,
                 single: bool = False,
                 w_range: tuple[float, float] | None = None) -> SplitChoice:
    """The best constant split (see the module docstring); ``single``: B stopped, w = 1.

    ``w_range``: the splits whose motions stay within both robots' travel (see
    :func:`travel_split_range`), intersected with the band; None: no travel restriction.
    Raises :class:`InfeasibleError` if the band and the travel range do not meet.
    """
    if single:
        return SplitChoice(1.0, a_a, a_a)
    lo, hi = (0.0, 1.0) if fairness is None else (fairness.lo, fairness.hi)
    if w_range is not None:
        if max(lo, w_range[0]) > min(hi, w_range[1]):
            raise InfeasibleError(
                f"the locus does not fit the two gantries with a split in the fairness band "
                f"[{lo:g}, {hi:g}]: their travel allows A's share w only in "
                f"[{w_range[0]:.6g}, {w_range[1]:.6g}] (try --fairness off)")
        lo, hi = max(lo, w_range[0]), min(hi, w_range[1])
    w = min(max(a_a / (a_a + a_b), lo), hi)        # a_eff(w) peaks at the proportional split
    a_eff = min(a_a / w if w > 0 else math.inf, a_b / (1.0 - w) if w < 1 else math.inf)
    return SplitChoice(w, a_eff, a_a + a_b)


def travel_split_range(rig: DualGantryParams, locus: Locus) -> tuple[float, float]:
    """The constant splits ``w`` (A's share) for which both robots stay within their travel.

    With ``dP_A = w·rel`` and ``dP_B = −(1 − w)·rel`` every joint is affine in ``w`` and in one
    axis of ``rel``, so the travel holds along the whole locus iff it holds at the locus's
    per-axis extremes (:meth:`Locus.bounding_box`): each gives an interval of ``w``. Returns
    ``(w_lo, w_hi)`` within [0, 1]; raises :class:`InfeasibleError` (naming the robots and the
    bounds) if no split fits.
    """
    ext = locus.bounding_box()
    X0, Y0 = rig.start
    w_lo, w_hi = 0.0, 1.0
    why_lo, why_hi = "", ""
    for g in ("A", "B"):
        gp = rig.robot(g)
        for j, ax in enumerate(("x", "y")):
            lo, hi = gp.joint_range(ax)
            for r in ext[:, j]:
                q = []
                for w in (0.0, 1.0):
                    share = w if g == "A" else -(1.0 - w)
                    pt = [X0, Y0]
                    pt[j] += share * r
                    q.append(float(gp.to_local(*pt)[j]))
                q0, slope = q[0], q[1] - q[0]      # q(w) = q0 + slope·w
                for bound, sign in ((lo, -1.0), (hi, 1.0)):
                    # sign·(q0 + slope·w) <= sign·bound
                    a, c = sign * slope, sign * (bound - q0)
                    if abs(a) <= 1e-300:
                        if c < -1e-12:
                            w_lo, w_hi = 1.0, 0.0
                        continue
                    v = c / a
                    if a > 0 and v < w_hi:
                        w_hi, why_hi = v, f"robot {g}'s {ax} axis travel [{lo:g}, {hi:g}] m"
                    elif a < 0 and v > w_lo:
                        w_lo, why_lo = v, f"robot {g}'s {ax} axis travel [{lo:g}, {hi:g}] m"
    if w_lo > w_hi:
        raise InfeasibleError(
            f"the locus does not fit the two gantries with any constant split: "
            f"{why_lo or 'the travel'} needs A's share w >= {w_lo:.6g} and "
            f"{why_hi or 'the travel'} needs w <= {w_hi:.6g} (locus extent x "
            f"[{ext[0, 0]:.6g}, {ext[1, 0]:.6g}] m, y [{ext[0, 1]:.6g}, {ext[1, 1]:.6g}] m)")
    return w_lo, w_hi


def sample_profile(topp: TimeParameterization, ts: float, locus: Locus,
                   limit_ratio: float = 1.0, max_rounds: int = 8
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample a profile at ``ts`` so that every second difference is within the limit.

    Returns ``(s_samples, rel (K, 2), slowdown c)``; the last sample is the locus end.
    ``limit_ratio`` is the largest acceptable |second difference| / limit (1 by default).
    """
    T = topp.duration
    c = max(1.0, math.sqrt(max(topp.peak_ratio_mid, 1.0)))
    lim = np.array(topp.a_limit)
    for _ in range(max_rounds):
        n = max(2, int(math.ceil(c * T / ts - 1e-9)))
        c = n * ts / T
        tau = np.arange(n + 1) * ts / c
        s, _ = topp.evaluate(tau)
        s[-1] = locus.length
        rel = locus.point(s)
        relp = np.vstack([rel, rel[-1:]])  # at rest after the end
        acc = np.stack([second_differences(relp[:, j], ts) for j in range(2)], axis=1)
        worst = float(np.max(np.abs(acc) / lim))
        if worst <= limit_ratio * (1 + 1e-12):
            return s, rel, c
        c *= math.sqrt(worst / limit_ratio) * (1 + 1e-9)
    raise InfeasibleError(f"could not sample the profile at T_s = {ts:g} s within the limits "
                          f"after {max_rounds} slow-downs (worst ratio {worst:.6g})")


@dataclass(frozen=True)
class GantryOptimalSpec(GantryTask):
    """What the exact cooperative optimum (``optimal``) is asked.

    Attributes:
        rig, locus: see :class:`planners.gantry_common.GantryTask` (limits m/s², T_s s, m).
        fairness: the band of eq. 4.15 on A's share of every step (dimensionless), or None
            (off); default [0.35, 0.65].
        n_grid: TOPP grid intervals over the whole locus (:func:`time_optimal`), ≥ 1 (3000).
    """

    fairness: FairnessBand | None = field(default_factory=FairnessBand)
    n_grid: int = 3000

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "fairness", check_fairness(self.fairness))
        object.__setattr__(self, "n_grid", positive_int("n_grid", self.n_grid))


@dataclass(frozen=True)
class GantrySingleSpec(GantryTask):
    """What the exact optimum of robot A alone (``single``: B stopped, A's limits, no
    fairness band) is asked.

    Attributes:
        rig, locus: see :class:`planners.gantry_common.GantryTask` (limits m/s², T_s s, m).
        n_grid: TOPP grid intervals over the whole locus (:func:`time_optimal`), ≥ 1 (3000).
    """

    n_grid: int = 3000

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "n_grid", positive_int("n_grid", self.n_grid))


def plan(spec: GantryOptimalSpec, progress: Progress | None = None) -> PlanResult:
    """The exact cooperative optimum (table entry ``gantry/optimal``).

    ``progress`` is never called (the planner takes a fraction of a second). The statistics
    are the plan's metrics (completion and continuous time, slowdown, split, …, ``wall_time``
    = the metric ``wall_time_s``, s)."""
    return result_from_plan(plan_optimal(spec.rig, spec.locus, fairness=spec.fairness,
                                         n_grid=spec.n_grid))


def plan_single(spec: GantrySingleSpec, progress: Progress | None = None) -> PlanResult:
    """The exact optimum of robot A alone (table entry ``gantry/single``); as :func:`plan`."""
    return result_from_plan(plan_optimal(spec.rig, spec.locus, single=True, n_grid=spec.n_grid))


def plan_optimal(rig: DualGantryParams, locus: Locus,
                 fairness: FairnessBand | None = FairnessBand(), single: bool = False,
                 n_grid: int = 3000) -> Plan:
    """The exact cooperative optimum (``planner="optimal"``) or the one-robot optimum
    (``single=True``: robot B stopped, A's limits, ``planner="single"``), with loose
    arguments: :func:`plan` and :func:`plan_single` take a spec.

    Args:
        rig: the two gantries; their ``a_max`` are the per-axis limits, ``rig.ts`` the T_s.
        locus: the relative locus.
        fairness: the band of eq. 4.15 for the split, or None (ignored for ``single``).
        n_grid: TOPP grid intervals (see :func:`time_optimal`).
    """
    t0 = time.perf_counter()
    w_range = None if single else travel_split_range(rig, locus)
    split = choose_split(rig.a.a_max, rig.b.a_max, None if single else fairness, single,
                         w_range)
    topp = time_optimal(locus, split.a_eff, n_grid=n_grid)
    s, rel, c = sample_profile(topp, rig.ts, locus)
    d_a = split.w * rel
    d_b = -(1.0 - split.w) * rel
    wall = time.perf_counter() - t0
    name = "single" if single else "optimal"
    params = {"planner": name, "fairness": None if (single or fairness is None)
              else fairness.as_list(), "split_w": split.w, "a_max_A": rig.a.a_max,
              "a_max_B": rig.b.a_max, "a_rel_limit": split.a_eff, "n_grid": n_grid,
              "travel_split_range": None if w_range is None else list(w_range),
              "robot_B_stopped": single}
    metrics = {"completion_time": (s.size - 1) * rig.ts,
               "continuous_time": topp.duration, "slowdown": c,
               "minkowski_bound_m_s2": split.a_bound, "a_rel_limit": split.a_eff,
               "fairness_costs_time": bool(split.a_eff < split.a_bound * (1 - 1e-12)),
               "split_w": split.w, "grid_intervals": int(topp.u.size),
               "peak_ratio_mid_continuous": topp.peak_ratio_mid, "wall_time_s": wall,
               "peak_tangential_speed": float(np.max(np.sqrt(topp.x)))}
    return build_plan(rig, locus, name, s, d_a, d_b, params, metrics)
