"""Single-robot minimum-time contouring (thesis Appendix E), and the arm plans' common parts.

Robot A alone draws the locus on the workpiece while robot B holds still at the start, so
A's tip follows ``start + locus.point(s)`` in the global frame (the relative position
P_A − P_B equals the locus point). Appendix E, as read here (docs/readings.md §2):

- The locus is parameterised by arc length ``s`` instead of the arc angle λ (on a circle of
  radius r_s, ds = r_s dλ, so the search is the same); this also covers the V and CSV loci.
- For every 2 ms sample, a trial increment ``ds`` is bisected until
  ``index = max(|θ̈_1|/θ̈_max, |θ̈_2|/θ̈_max, |v|/v_max)`` lies in ``[1 − δ, 1]`` (the
  thesis's ``[1 − δ, 1 + δ]`` would let a limit be exceeded by δ). The joint accelerations
  are second differences of the inverse-kinematics joint positions (steps e–f, i.e. the limit
  holds at every sample) and v is the chord speed |P_new − P_old|/T_s. The bisection keeps
  the largest feasible increment: it brackets between a feasible increment (the previous one,
  or else the least-violating one found by a golden-section search) and one that breaks the
  speed limit. If no increment is feasible (the greedy pass cannot brake in time), the
  least-violating increment is taken and counted in ``metrics["stuck_samples"]``.
- **Two additions of ours, on by default (``mvc_cap=True``), without which Appendix E does not
  produce a usable plan on these arms.** (1) The speed index of step g is
  ``|v| / min(v_max, v_mvc(s))`` instead of ``|v|/v_max``, where ``v_mvc`` is the path's
  maximum-velocity curve (the highest tip speed at which the joints can hold the path at
  constant speed within θ̈_max, computed analytically from the inverse kinematics); (2) besides
  the forward and backward passes from the ends, passes start at the local minima of that curve
  (at 0.98·v_mvc, ``switch_points``) — the switching points of a time-optimal
  parameterisation. Measured on the S: with both 3.54 s; with neither and the literal split
  (``mvc_cap=False, mode="sections"``) the greedy passes get stuck for 437 samples and the plan
  needs a 4.2× slow-down (12.9 s); with neither and the forward/backward minimum, 2186 s. So the
  "Appendix E" figures we report are Appendix E's per-sample bisection *plus* these two
  safeguards, which borrow from time-optimal path parameterisation; ``twinrig compare arms``
  prints the literal variant beside it.
- The S (two arcs) is planned forward from its start over the first arc and backward from its
  end over the second, both starting at rest, and the two are joined at the arcs' junction
  (step 4). Any other locus is planned forward and backward over its whole length and the
  lower speed is kept at every point (docs/readings.md §2). Measured on our arms, the S split does not
  work: each arc's maximum-velocity curve dips inside the arc (e.g. from 0.035 to 0.023 m/s
  at s ≈ 0.014 m), the greedy forward pass cannot brake along it and gets stuck (~250
  samples), and nothing in the split covers that stretch, so the literal split needs a 4×
  slowdown. ``mode="auto"`` therefore uses the forward/backward minimum for the S too, where
  the backward pass covers what the forward pass cannot (``mode="sections"`` keeps the
  literal reading). Either way the join is done on the passes'
  time-of-arc-length functions t(s) (so no sample is duplicated or lost at the junction) and
  the result is resampled at T_s; its duration is rounded up to whole samples by stretching
  time (which only lowers accelerations).
- The resampled plan is then checked at every sample (second differences, with rest before
  the first and after the last sample). Where the join or the resampling makes it exceed a
  limit by a ratio ρ > 1, time is stretched uniformly by √ρ (accelerations scale with the
  inverse square of a time scaling) and the check repeated, then by ρ^(1/p) with p measured
  from the last two tries (a kink of the resampled law falls only as the inverse of the
  stretch, :func:`stretch_exponent`); the factor is reported as
  ``metrics["slowdown"]`` (1.0 when none was needed).

The plan's columns follow docs/readings.md §3: ``A.alpha, A.beta, B.alpha, B.beta`` (commanded),
``A.ee_x, A.ee_y, B.ee_x, B.ee_y`` (global), ``rel_x, rel_y`` (objective P_A − P_B).
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np
from scipy.interpolate import PchipInterpolator

from models.arm import ArmParams, DualArmParams
from models.errors import InfeasibleError, ParameterError
from models.validate import in_range, positive
from planners.locus import _GL_W, _GL_X, Locus
from planners.plan import Plan

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")
#: default end-effector speed limit v_max^c = 3.5 rad/s · r_s (docs/readings.md §1.2), m/s
V_MAX = 0.035
#: a plan counts as within a limit when its ratio is below 1 + LIMIT_TOL
LIMIT_TOL = 1e-9


# ===================================================================== shared plan helpers
def joint_motion_metrics(t: np.ndarray, q: Mapping[str, np.ndarray], ts: float,
                         a_limits: Mapping[str, float], knot_T: float = 0.1) -> dict[str, Any]:
    """Peak joint velocity and acceleration per joint, at sample and at knot level.

    Sample level: differences at ``ts`` with rest assumed before the first and after the last
    sample (so a plan that does not start or end at rest shows it). Knot level: the same at
    the segment time ``knot_T`` on the samples nearest to t = i·knot_T (the level at which
    the two-stage planner applies its limit), so every plan is compared on the same footing.

    Returns a flat dict ``{"<joint>.peak_vel": rad/s, "<joint>.peak_acc_sample": rad/s²,
    "<joint>.peak_acc_knot": rad/s², "<joint>.acc_ratio_sample": -, "<joint>.acc_ratio_knot":
    -}`` plus ``"peak_acc_ratio_sample"``/``"peak_acc_ratio_knot"`` over all joints.
    """
    out: dict[str, Any] = {}
    step = max(1, int(round(knot_T / ts)))
    rs, rk = 0.0, 0.0
    for name, x in q.items():
        x = np.asarray(x, float)
        xp = np.concatenate([x[:1], x, x[-1:]])
        vel = np.diff(xp) / ts
        acc = np.diff(xp, 2) / ts ** 2
        idx = np.arange(0, x.size, step)
        if idx[-1] != x.size - 1:
            idx = np.append(idx, x.size - 1)
        xk = x[idx]
        xkp = np.concatenate([xk[:1], xk, xk[-1:]])
        acck = np.diff(xkp, 2) / knot_T ** 2
        lim = float(a_limits[name])
        out[f"{name}.peak_vel"] = float(np.max(np.abs(vel)))
        out[f"{name}.peak_acc_sample"] = float(np.max(np.abs(acc)))
        out[f"{name}.peak_acc_knot"] = float(np.max(np.abs(acck)))
        out[f"{name}.acc_ratio_sample"] = out[f"{name}.peak_acc_sample"] / lim
        out[f"{name}.acc_ratio_knot"] = out[f"{name}.peak_acc_knot"] / lim
        rs = max(rs, out[f"{name}.acc_ratio_sample"])
        rk = max(rk, out[f"{name}.acc_ratio_knot"])
    out["peak_acc_ratio_sample"] = rs
    out["peak_acc_ratio_knot"] = rk
    return out


def arm_plan(planner: str, rig: DualArmParams, t: np.ndarray, q: Mapping[str, np.ndarray],
             rel_ref: tuple[np.ndarray, np.ndarray], ts: float, params: Mapping[str, Any],
             metrics: Mapping[str, Any], knot_T: float = 0.1) -> Plan:
    """Assemble an arms :class:`Plan` with the docs/readings.md §3 columns and the joint metrics.

    Args:
        q: joint positions for ``A.alpha, A.beta, B.alpha, B.beta``, shape (N,), rad.
        rel_ref: the objective relative position (x, y) relative to the start, (N,) each, m.
        params: the planner's parameters (the rig's are added under ``"rig"``).
        metrics: the planner's own figures (joint metrics are added).
    """
    cols: dict[str, np.ndarray] = {j: np.asarray(q[j], float) for j in JOINTS}
    for robot in "AB":
        X, Y = rig.fk_global(robot, cols[f"{robot}.alpha"], cols[f"{robot}.beta"])
        cols[f"{robot}.ee_x"], cols[f"{robot}.ee_y"] = X, Y
    cols["rel_x"] = np.asarray(rel_ref[0], float)
    cols["rel_y"] = np.asarray(rel_ref[1], float)
    limits = {j: rig.arm(j[0]).a_max for j in JOINTS}
    m = dict(metrics)
    m.update(joint_motion_metrics(t, {j: cols[j] for j in JOINTS}, ts, limits, knot_T))
    ee_speed = {}
    for robot in "AB":
        v = np.hypot(np.diff(cols[f"{robot}.ee_x"]), np.diff(cols[f"{robot}.ee_y"])) / ts
        ee_speed[robot] = float(v.max()) if v.size else 0.0
    m["A.peak_ee_speed"] = ee_speed["A"]
    m["B.peak_ee_speed"] = ee_speed["B"]
    m["peak_rel_speed"] = float(np.max(np.hypot(np.diff(cols["rel_x"]), np.diff(cols["rel_y"]))) / ts)
    m["duration"] = float(t[-1])
    p = {"rig": rig.as_dict(), "ts": ts, "knot_T": knot_T, **dict(params)}
    return Plan(rig="arms", planner=planner, t=t, columns=cols, joints=JOINTS, ts=ts,
                params=p, metrics=m, units={k: "rad" if k in JOINTS else "m" for k in cols})


_GL_XS, _GL_WS = [float(v) for v in _GL_X], [float(v) for v in _GL_W]


class _FastLocus:
    """Scalar point evaluation of a :class:`Locus` (lines, arcs, clothoid pieces) placed at
    ``origin``, for per-sample loops."""

    def __init__(self, locus: Locus, origin: tuple[float, float]) -> None:
        self.length = locus.length
        self.breaks = [float(b) for b in locus.breaks]
        self.pieces = [(p.start[0], p.start[1], p.heading, p.curvature) for p in locus.primitives]
        self.rates = [p.curvature_rate for p in locus.primitives]
        self.origin = origin

    def point(self, s: float) -> tuple[float, float]:
        """``origin + locus.point(s)``, m."""
        # the last piece starting at or before s (bisection: a fitted locus has many pieces)
        k = min(max(bisect.bisect_right(self.breaks, s) - 1, 0), len(self.pieces) - 1)
        x0, y0, th, kap = self.pieces[k]
        ox, oy = self.origin
        u = s - self.breaks[k]
        rate = self.rates[k]
        if rate != 0.0:     # a clothoid piece: the quadrature of planners.locus, in scalars
            cx = cy = 0.0
            for xg, wg in zip(_GL_XS, _GL_WS):
                w = u * xg
                th_w = th + w * (kap + 0.5 * rate * w)
                cx += wg * math.cos(th_w)
                cy += wg * math.sin(th_w)
            return ox + x0 + u * cx, oy + y0 + u * cy
        if kap == 0.0:
            return ox + (x0 + u * math.cos(th)), oy + (y0 + u * math.sin(th))
        return (ox + (x0 + (math.sin(th + kap * u) - math.sin(th)) / kap),
                oy + (y0 - (math.cos(th + kap * u) - math.cos(th)) / kap))


# ===================================================================== the planner
@dataclass(frozen=True)
class SingleArmSpec:
    """What the single-robot planners are asked.

    Attributes:
        locus: the objective locus (relative to its start), m.
        rig: the two arms (A moves, B holds still at the start), their limits a_max, rad/s².
        v_max: end-effector speed limit v_max^c, m/s (0.035).
        ts: sampling time T_s, s (0.002).
        delta: bisection tolerance δ on the index, dimensionless (0.01).
        mode: ``"sections"`` (the literal S split: forward over the first arc, backward over
            the second), ``"min"`` (forward and backward over the whole locus, lower speed
            kept) or ``"auto"`` (= ``"min"`` for every locus, see the module doc).
        knot_T: segment time for the knot-level metrics, s (0.1).
        mvc_cap: our two additions (see module doc): bound the speed index by the path's
            maximum-velocity curve, and start extra passes at that curve's local minima.
    """

    locus: Locus
    rig: DualArmParams = field(default_factory=DualArmParams)
    v_max: float = V_MAX
    ts: float = 0.002
    delta: float = 0.01
    mode: str = "auto"
    knot_T: float = 0.1
    mvc_cap: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.locus, Locus):
            raise ParameterError(f"locus must be a planners.locus.Locus, got {type(self.locus).__name__}")
        if not isinstance(self.rig, DualArmParams):
            raise ParameterError("rig must be a models.arm.DualArmParams")
        object.__setattr__(self, "v_max", positive("v_max", self.v_max, "m/s"))
        object.__setattr__(self, "ts", positive("ts", self.ts, "s"))
        object.__setattr__(self, "delta", in_range("delta", self.delta, 0.0, 0.5, lo_open=True))
        object.__setattr__(self, "knot_T", positive("knot_T", self.knot_T, "s"))
        if self.mode not in ("auto", "sections", "min"):
            raise ParameterError(f"mode must be 'auto', 'sections' or 'min', got {self.mode!r}")

    @property
    def resolved_mode(self) -> str:
        if self.mode != "auto":
            return self.mode
        return "min"

    def tip_path(self) -> Callable[[float], tuple[float, float]]:
        """s (m) → robot A's tip in its own (= global) frame, m."""
        x0, y0 = self.rig.to_local("A", *self.rig.start)
        return _FastLocus(self.locus, (float(x0), float(y0))).point


class VelocityCurve(NamedTuple):
    """The path's maximum-velocity curve on an arc-length grid (:func:`max_velocity_curve`)."""

    s: np.ndarray  #: arc length grid (n,), m
    v: np.ndarray  #: v_mvc(s) (n,), m/s, at most v_max


def max_velocity_curve(spec: SingleArmSpec, n: int = 4001) -> VelocityCurve:
    """(s grid m, v_mvc m/s): min(v_max, min_j sqrt(a_max/|θ_j''(s)|)) for robot A's joints,
    evaluated analytically (``ArmParams.path_derivatives``) on both sides of each junction."""
    loc = spec.locus
    eps = 1e-9 * loc.length
    s = np.unique(np.concatenate([np.linspace(0, loc.length, n),
                                  np.clip(loc.breaks[1:-1] - eps, 0, None), loc.breaks]))
    x0, y0 = (float(v) for v in spec.rig.to_local("A", *spec.rig.start))
    pts = loc.point(s)
    qa, qb = spec.rig.a.ik(x0 + pts[:, 0], y0 + pts[:, 1], elbow=spec.rig.elbow_a)
    _, ddq = spec.rig.a.path_derivatives(qa, qb, loc.tangent(s), loc.second_derivative(s))
    with np.errstate(divide="ignore"):
        v = np.sqrt(spec.rig.a.a_max / np.max(np.abs(ddq), axis=1))
    return VelocityCurve(s, np.minimum(v, spec.v_max))


#: passes from a switch point start at this fraction of the maximum-velocity curve's speed
SWITCH_SPEED = 0.98


class SwitchPoint(NamedTuple):
    """A local minimum of the maximum-velocity curve (:func:`switch_points`)."""

    s: float  #: arc length, m
    v: float  #: the curve's speed there, m/s


def switch_points(spec: SingleArmSpec) -> list[SwitchPoint]:
    """Local minima (s m, v m/s) of the maximum-velocity curve below v_max, ends excluded.

    A minimum at a jump of the curve (a curvature jump at a junction) is placed on its low
    side. These are the points the greedy passes from the ends cannot brake into.
    """
    curve = max_velocity_curve(spec)
    sg, v = curve.s, curve.v
    out = []
    for k in range(1, v.size - 1):
        if v[k] < spec.v_max * (1 - 1e-9) and v[k] <= v[k - 1] and v[k] < v[k + 1]:
            out.append(SwitchPoint(float(sg[k]), float(v[k])))
    return out


# ===================================================================== one greedy pass (step 3)
@dataclass
class _PassStats:
    """What the passes of one direction count: samples, index evaluations, stuck samples and
    the worst index kept."""

    samples: int = 0
    evaluations: int = 0
    stuck: int = 0
    worst_index: float = 0.0


class Pass(NamedTuple):
    """One greedy pass of Appendix E step 3, as :func:`time_of_arc_length` takes it."""

    samples: np.ndarray  #: arc lengths of its samples (M,), T_s apart, m
    valid: np.ndarray    #: (M−1,) bool: the step into each sample kept every index ≤ 1
    forward: bool        #: planned forward (s increasing) or backward


class _PassStart(NamedTuple):
    """Where a pass starts (step 2): its first sample and the joints one sample before it."""

    s: float                      #: λ_old (arc length here), m
    p: tuple[float, float]        #: tip (x_old, y_old), m
    q: tuple[float, float]        #: joints [θ_1, θ_2] at s, rad
    q_prev: tuple[float, float]   #: joints one sample earlier, rad
    ds: float                     #: the increment into s: the first trial increment, m


class _Trial(NamedTuple):
    """One trial increment and its outcome (steps a–g)."""

    ds: float                     #: the trial increment dλ (of arc length here), m (step a)
    limit_index: float            #: index = max(index1, index2, index3) (step g)
    s: float                      #: λ_new, m (step b)
    p: tuple[float, float]        #: tip (x_new, y_new), m (step c)
    q: tuple[float, float]        #: joints [θ_1, θ_2]^new, rad (step d)


_IndexFn = Callable[[float], _Trial]
#: builds a :class:`_Trial` without NamedTuple's Python-level ``__new__``: the index is
#: evaluated tens of thousands of times per plan
_new_tuple = tuple.__new__


def _speed_limit(spec: SingleArmSpec, curve: VelocityCurve | None = None
                 ) -> Callable[[float], float] | None:
    """The bound in step g's speed index as a function of s (m → m/s): ``None`` without
    ``mvc_cap`` (the bound is v_max, as in the thesis); with it (our addition (1))
    min(v_max, v_mvc(s)), linear between the points of the maximum-velocity curve ``curve``
    (computed if not given)."""
    if not spec.mvc_cap:
        return None
    curve = max_velocity_curve(spec) if curve is None else curve
    mvc_s, mvc_v = curve.s.tolist(), curve.v.tolist()

    def vlim(x: float) -> float:
        k = min(max(bisect.bisect_right(mvc_s, x) - 1, 0), len(mvc_s) - 2)
        u = (x - mvc_s[k]) / (mvc_s[k + 1] - mvc_s[k])
        return mvc_v[k] + u * (mvc_v[k + 1] - mvc_v[k])
    return vlim


def _start_sample(spec: SingleArmSpec, forward: bool, s_start: float, v_start: float) -> _PassStart:
    """Step 2: a pass's first sample at ``s_start`` (m), moving at ``v_start`` (m/s; 0 = at
    rest: the sample before it is the same point)."""
    arm, elbow = spec.rig.a, spec.rig.elbow_a
    P = spec.tip_path()
    sgn = 1.0 if forward else -1.0
    s = s_start
    p = P(s)
    q = arm.ik1(*p, elbow=elbow)
    ds_prev = v_start * spec.ts
    if ds_prev:
        q_prev = arm.ik1(*P(min(max(s - sgn * ds_prev, 0.0), spec.locus.length)), elbow=elbow)
    else:
        q_prev = q
    return _PassStart(s, p, q, q_prev, ds_prev)


def _index_functions(spec: SingleArmSpec, forward: bool, stats: _PassStats,
                     vlim: Callable[[float], float] | None
                     ) -> Callable[[float, tuple[float, float], tuple[float, float],
                                    tuple[float, float]], _IndexFn]:
    """Steps b–g of one pass. ``_index_functions(...)(s, p, q, q_prev)`` is the index
    function of the sample at ``s`` (tip ``p``, joints ``q``, joints one sample earlier
    ``q_prev``): trial increment ds (m, ≥ 0) → its :class:`_Trial` (counted in ``stats``).

    The joint accelerations are second differences over ``q_prev``, ``q`` and the new joints
    (steps e–f); the speed is the chord from ``p`` over T_s, bounded by ``vlim`` (see
    :func:`_speed_limit`; step e, g).
    """
    arm: ArmParams = spec.rig.a
    ik1, elbow = arm.ik1, spec.rig.elbow_a
    P = spec.tip_path()
    L = spec.locus.length
    ts = spec.ts
    a1 = a2 = arm.a_max
    ts2 = ts * ts
    sgn = 1.0 if forward else -1.0
    vmax = spec.v_max

    def index_from(s: float, p: tuple[float, float], q: tuple[float, float],
                   q_prev: tuple[float, float]) -> _IndexFn:
        def index(ds: float) -> _Trial:
            stats.evaluations += 1
            s_new = min(max(s + sgn * ds, 0.0), L)                 # step b
            pn = P(s_new)                                           # step c
            qn = ik1(*pn, elbow=elbow)                              # step d
            i1 = abs(qn[0] - 2 * q[0] + q_prev[0]) / ts2 / a1       # step f, g
            i2 = abs(qn[1] - 2 * q[1] + q_prev[1]) / ts2 / a2
            v_bound = vmax if vlim is None else vlim(s_new)
            i3 = math.hypot(pn[0] - p[0], pn[1] - p[1]) / ts / v_bound      # step e, g
            return _new_tuple(_Trial, (ds, max(i1, i2, i3), s_new, pn, qn))
        return index
    return index_from


def _low_end(index: _IndexFn, ds_prev: float, hi0: float) -> _Trial:
    """Step a, and the bisection's low end: the previous increment if it keeps every index
    ≤ 1, else the least-violating increment in [0, max(hi0, ds_prev)] (golden section). When
    that breaks a limit too, no increment is feasible: the pass is stuck."""
    f_prev = index(ds_prev)
    if f_prev.limit_index <= 1.0:
        return f_prev
    return _golden_min(index, 0.0, max(hi0, ds_prev))


def _largest_feasible(index: _IndexFn, low: _Trial, hi0: float, delta: float) -> _Trial:
    """Step h: bisect the increment between ``low`` and one that breaks the speed limit until
    the index lies in [1 − δ, 1], keeping the largest feasible increment found. A ``low`` that
    breaks a limit (stuck) or already lies in [1 − δ, 1] is kept."""
    lo = low.ds
    hi = max(hi0, lo * 1.05 + 1e-15)
    f_hi = index(hi)
    if low.limit_index > 1.0 or (1.0 - delta <= low.limit_index <= 1.0):
        return low
    if f_hi.limit_index <= 1.0:       # only when the end of the locus clamps the step
        return f_hi
    best = low
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f_mid = index(mid)
        if f_mid.limit_index <= 1.0:
            lo, best = mid, f_mid
            if f_mid.limit_index >= 1.0 - delta:
                break
        else:
            hi = mid
        if hi - lo <= 1e-13 * max(1.0, hi):
            break
    return best


def _golden_min(f: _IndexFn, a: float, b: float, iters: int = 40) -> _Trial:
    """The trial at the minimiser of the (unimodal) index over increments [a, b], by
    golden-section search."""
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc.limit_index < fd.limit_index:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return fc if fc.limit_index < fd.limit_index else fd


def _pass(spec: SingleArmSpec, forward: bool, s_stop: float, stats: _PassStats,
          max_samples: int, s_start: float | None = None, v_start: float = 0.0,
          stop_when_stuck: bool = False, curve: VelocityCurve | None = None) -> Pass:
    """One greedy pass of Appendix E step 3.

    Returns its samples' arc lengths (M,) m and validity (M−1,) bool (the step into each sample
    kept every index ≤ 1) as a :class:`Pass`.

    Forward: from ``s_start`` (default 0) with speed ``v_start`` (default rest), increasing,
    until s ≥ s_stop. Backward: from ``s_start`` (default L), decreasing, until s ≤ s_stop.
    Each sample's increment is bisected (steps a–h). With ``stop_when_stuck`` the pass ends
    at the first sample where no increment is feasible. ``curve``: the spec's
    maximum-velocity curve, if already computed (passes of one plan share it).
    """
    s0 = (0.0 if forward else spec.locus.length) if s_start is None else float(s_start)
    start = _start_sample(spec, forward, s0, v_start)                    # step 2
    s, p, q, q_prev, ds_prev = start.s, start.p, start.q, start.q_prev, start.ds
    index_from = _index_functions(spec, forward, stats, _speed_limit(spec, curve))
    hi0 = 1.05 * spec.v_max * spec.ts     # an increment above the speed limit
    out = [s]
    valid: list[bool] = []
    while (forward and s < s_stop) or (not forward and s > s_stop):
        if len(out) > max_samples:
            raise InfeasibleError(
                f"Appendix E pass ({'forward' if forward else 'backward'}) did not reach "
                f"s = {s_stop:.6g} m within {max_samples} samples (stopped at s = {s:.6g} m)")
        index = index_from(s, p, q, q_prev)
        low = _low_end(index, ds_prev, hi0)                                # step a
        stuck = low.limit_index > 1.0
        if stuck:
            stats.stuck += 1
            if stop_when_stuck:
                break
            # no feasible increment: brake as hard as the least violation allows
            low = _golden_min(index, 0.0, ds_prev)
        best = _largest_feasible(index, low, hi0, spec.delta)              # step h
        stats.worst_index = max(stats.worst_index, best.limit_index)
        ds_prev = abs(best.s - s)
        if ds_prev == 0.0 and best.limit_index > 1.0:
            raise InfeasibleError(
                f"Appendix E pass stalled at s = {s:.6g} m: no increment keeps the joint "
                f"accelerations within {spec.rig.a.a_max:g} rad/s²")
        q_prev, q, p, s = q, best.q, best.p, best.s                        # step i
        out.append(s)
        valid.append(not stuck and best.limit_index <= 1.0)
        stats.samples += 1
    return Pass(np.asarray(out), np.asarray(valid, dtype=bool), forward)


# ===================================================================== joining the passes (step 4)
class ArcTime(NamedTuple):
    """t(s) joined from the passes (:func:`time_of_arc_length`)."""

    t: np.ndarray    #: time at each grid point, s, t[0] = 0
    uncovered: int   #: grid intervals where no pass was valid


def time_of_arc_length(s_grid: np.ndarray,
                       passes: Sequence[tuple[np.ndarray, np.ndarray, bool]], ts: float,
                       rule: Callable[[np.ndarray], np.ndarray] | None = None
                       ) -> ArcTime:
    """t(s) on ``s_grid`` from passes' samples, keeping the slower valid pass on every interval.

    Each pass is (its samples' arc lengths, per-step validity, forward?) (a :class:`Pass`) with
    samples ``ts`` apart; its t(s) (forward) or time-to-go τ(s) (backward) is piecewise linear
    between samples; on each grid interval the slope dt/ds of each pass is computed and the
    largest (the lower speed) among the valid ones kept (a stuck pass's steps are invalid: above
    the maximum-velocity curve its speed is no bound), unless ``rule(mid_s)`` gives the pass to
    use. Returns (t on the grid, number of grid intervals where no pass was valid).
    """
    slopes, valids = [], []
    mid = 0.5 * (s_grid[1:] + s_grid[:-1])
    for sam, ok, fwd in passes:
        tt = np.arange(sam.size) * ts
        if sam.size < 2:
            slopes.append(np.full(mid.size, np.inf))
            valids.append(np.zeros(mid.size, bool))
            continue
        inside = (mid >= sam.min()) & (mid <= sam.max())
        if fwd:
            tg = np.interp(s_grid, sam, tt)
            slopes.append(np.diff(tg) / np.diff(s_grid))
            k = np.clip(np.searchsorted(sam, mid) - 1, 0, ok.size - 1)
        else:
            tg = np.interp(s_grid, sam[::-1], tt[::-1])
            slopes.append(-np.diff(tg) / np.diff(s_grid))
            k = np.clip(np.searchsorted(-sam, -mid) - 1, 0, ok.size - 1)
        valids.append(ok[k] & inside)
    sl = np.stack(slopes)
    sl = np.where(np.isfinite(sl), sl, np.inf)
    va = np.stack(valids) & np.isfinite(sl)
    n_invalid = 0
    if rule is None:
        masked = np.where(va, sl, -np.inf)
        g = masked.max(axis=0)
        none = ~va.any(axis=0)
        n_invalid = int(none.sum())
        g = np.where(none, np.where(np.isfinite(sl), sl, -np.inf).max(axis=0), g)
    else:
        pick = rule(mid)
        g = sl[pick, np.arange(mid.size)]
        n_invalid = int((~va[pick, np.arange(mid.size)]).sum())
    if not np.all(np.isfinite(g)):
        raise InfeasibleError("Appendix E passes do not cover the whole locus")
    return ArcTime(np.concatenate([[0.0], np.cumsum(g * np.diff(s_grid))]), n_invalid)


class Samples(NamedTuple):
    """A time law sampled at T_s."""

    t: np.ndarray  #: k·T_s (N,), s
    s: np.ndarray  #: arc length at each sample (N,), m, from 0 to L


def resample(spec: SingleArmSpec, t_of_s: np.ndarray, s_grid: np.ndarray, scale: float = 1.0
             ) -> Samples:
    """Sample s(t) at k·T_s for t(s) given on a grid, time stretched by ``scale`` and rounded
    up to whole samples; returns (t (N,), s (N,)) with s[0] = 0 and s[-1] = L."""
    T = float(t_of_s[-1]) * scale
    n = int(math.ceil(T / spec.ts - 1e-9))
    stretch = n * spec.ts / float(t_of_s[-1])
    tt = t_of_s * stretch
    keep = np.concatenate([[True], np.diff(tt) > 1e-15])
    f = PchipInterpolator(tt[keep], s_grid[keep])
    t = np.arange(n + 1) * spec.ts
    s = np.clip(f(t), 0.0, spec.locus.length)
    s[0], s[-1] = 0.0, spec.locus.length
    return Samples(t, s)


class LimitCheck(NamedTuple):
    """:func:`check_limits`' answer: the worst ratio and where it is."""

    ratio: float                #: worst ratio to a limit over every sample (≤ 1 is within)
    q: dict[str, np.ndarray]    #: robot A's joints ``A.alpha``, ``A.beta`` (N,), rad
    limit: str = ""             #: which limit: ``"A.alpha acceleration"`` … or ``"tip speed"``
    value: float = 0.0          #: the value there, rad/s² or m/s
    bound: float = 0.0          #: the limit, same unit
    sample: int = 0             #: the sample index (second difference centred on it)

    def where(self, spec: "SingleArmSpec", t: np.ndarray, s: np.ndarray) -> str:
        """``"A.beta acceleration 0.3006 rad/s² > 0.3 rad/s² at t = 1.234 s (s = 0.0123 m of
        0.08 m)"``: the limit, the value against it, the time and the place on the locus."""
        unit = "m/s" if self.limit == "tip speed" else "rad/s²"
        k = min(max(self.sample, 0), t.size - 1)
        return (f"{self.limit} {self.value:.5g} {unit} > {self.bound:.5g} {unit} at t = "
                f"{t[k]:.4g} s (s = {s[k]:.4g} m of {spec.locus.length:.4g} m)")


def check_limits(spec: SingleArmSpec, s: np.ndarray) -> LimitCheck:
    """Worst ratio to the limits over every sample (joint accel by second differences with
    rest at both ends, chord speed), and A's joint positions for the samples ``s``."""
    rig = spec.rig
    pts = spec.locus.point(s)
    x0, y0 = (float(v) for v in rig.to_local("A", *rig.start))
    qa, qb = rig.a.ik(x0 + pts[:, 0], y0 + pts[:, 1], elbow=rig.elbow_a)
    worst = (0.0, "", 0.0, 0.0, 0)
    for name, q in (("A.alpha", qa), ("A.beta", qb)):
        qp = np.concatenate([q[:1], q, q[-1:]])
        acc = np.abs(np.diff(qp, 2)) / spec.ts ** 2      # centred on sample k
        k = int(np.argmax(acc))
        if acc[k] / rig.a.a_max > worst[0]:
            worst = (float(acc[k]) / rig.a.a_max, f"{name} acceleration", float(acc[k]),
                     rig.a.a_max, k)
    v = np.hypot(*np.diff(pts, axis=0).T) / spec.ts
    k = int(np.argmax(v)) if v.size else 0
    if v.size and v[k] / spec.v_max > worst[0]:
        worst = (float(v[k]) / spec.v_max, "tip speed", float(v[k]), spec.v_max, k + 1)
    return LimitCheck(worst[0], {"A.alpha": qa, "A.beta": qb}, worst[1], worst[2], worst[3],
                      worst[4])


# ===================================================================== the plans
def plan_single_appendix_e(spec: SingleArmSpec, progress: Callable[[str], None] | None = None) -> Plan:
    """Appendix E minimum-time plan for robot A alone (B holds still); see the module doc."""
    t0 = time.perf_counter()
    L = spec.locus.length
    mode = spec.resolved_mode
    max_samples = int(50 * (L / (spec.v_max * spec.ts) + 2 * math.sqrt(2 * L / (1e-3 * spec.ts))) + 1000)
    stats_f, stats_b = _PassStats(), _PassStats()
    n_switch = 0
    curve = max_velocity_curve(spec) if spec.mvc_cap else None
    passes: list[Pass]
    if mode == "sections":
        s_j = float(spec.locus.breaks[1])
        passes = [_pass(spec, True, s_j, stats_f, max_samples, curve=curve),
                  _pass(spec, False, s_j, stats_b, max_samples, curve=curve)]
        rule = lambda mid: (mid >= s_j).astype(int)  # noqa: E731
        extra = [s_j]
    else:
        passes = []
        for fwd in (True, False):
            st = stats_f if fwd else stats_b
            passes.append(_pass(spec, fwd, L if fwd else 0.0, st, max_samples,
                                stop_when_stuck=True, curve=curve))
        if spec.mvc_cap:
            for sp in switch_points(spec):
                n_switch += 1
                for fwd in (True, False):
                    st = stats_f if fwd else stats_b
                    passes.append(_pass(spec, fwd, L if fwd else 0.0, st, max_samples,
                                        s_start=sp.s, v_start=SWITCH_SPEED * sp.v,
                                        stop_when_stuck=True, curve=curve))
        rule = None
        extra = []
    if progress:
        progress(f"appendix-e: {len(passes)} passes, forward {stats_f.samples} samples, "
                 f"backward {stats_b.samples}")
    grid = np.unique(np.clip(np.concatenate([p_.samples for p_ in passes] + [[0.0, L], extra]), 0, L))
    joined = time_of_arc_length(grid, passes, spec.ts, rule)
    raw_T = float(joined.t[-1])
    law = slow_down_within_limits(
        spec, lambda scale: resample(spec, joined.t, grid, scale), "Appendix E plan", 8)
    t = law.t
    pts = spec.locus.point(law.s)
    metrics = {"wall_time": time.perf_counter() - t0, "mode": mode,
               "raw_duration": raw_T, "slowdown": t[-1] / raw_T,
               "forward_samples": stats_f.samples, "backward_samples": stats_b.samples,
               "index_evaluations": stats_f.evaluations + stats_b.evaluations,
               "stuck_samples": stats_f.stuck + stats_b.stuck,
               "uncovered_intervals": joined.uncovered, "switch_points": n_switch,
               "worst_pass_index": max(stats_f.worst_index, stats_b.worst_index),
               "limit_ratio": law.ratio}
    params = {"locus": spec.locus.describe(), "v_max": spec.v_max, "delta": spec.delta,
              "mode": mode, "moving_robot": "A", "mvc_cap": spec.mvc_cap}
    return arm_plan("single-appendix-e", spec.rig, t, law.q, (pts[:, 0], pts[:, 1]), spec.ts,
                    params, metrics, spec.knot_T)


class TimedPoses(NamedTuple):
    """A single-arm time law within the limits, with the four joints posed on it
    (:func:`slow_down_within_limits`)."""

    t: np.ndarray               #: sample times (N,), s
    s: np.ndarray               #: arc length at each sample (N,), m
    ratio: float                #: worst ratio to a limit (≤ 1 + LIMIT_TOL)
    q: dict[str, np.ndarray]    #: commanded positions of ``JOINTS`` by name (N,), rad


def stretch_exponent(before: tuple[float, float] | None, now: tuple[float, float]) -> float:
    """How the worst ratio falls with the time stretch, ρ ∝ scale^−p, p in [1, 2].

    A smooth time law's accelerations fall as 1/scale² (p = 2, the first try); a kink of the
    resampled law (a velocity step between two samples) gives a second difference that falls
    only as 1/scale (p = 1): stretching by √ρ then leaves √ρ, and never reaches 1 (a random
    arc chain was refused at 1.006x after 8 tries). From the second try on, p is measured from
    the two last tries ``(scale, ratio)`` and clamped to [1, 2] (1 when the ratio did not fall).
    """
    if before is None:
        return 2.0
    (s0, r0), (s1, r1) = before, now
    if s1 <= s0 or r1 >= r0:
        return 1.0
    return min(2.0, max(1.0, math.log(r0 / r1) / math.log(s1 / s0)))


#: slow-down tries by √ρ before the stretch exponent is measured (:func:`stretch_exponent`)
_SQRT_TRIES = 3


def _least_stretch(spec: SingleArmSpec,
                   resample_at: Callable[[float], tuple[np.ndarray, np.ndarray]],
                   lo: float, hi: float, at_hi: tuple[np.ndarray, np.ndarray, LimitCheck],
                   rel_tol: float = 1e-4) -> tuple[np.ndarray, np.ndarray, LimitCheck]:
    """Bisect the stretch between ``lo`` (breaks a limit) and ``hi`` (within, its samples
    ``at_hi``) down to ``rel_tol``: a step by ρ^(1/p) with p < 2 may stretch more than needed.
    Returns the samples and check of the least stretch found within the limits."""
    best = at_hi
    while hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        t, s = resample_at(mid)
        check = check_limits(spec, s)
        if check.ratio <= 1.0 + LIMIT_TOL:
            hi, best = mid, (t, s, check)
        else:
            lo = mid
    return best


def slow_down_within_limits(spec: SingleArmSpec,
                            resample_at: Callable[[float], tuple[np.ndarray, np.ndarray]],
                            what: str, max_tries: int
                            ) -> TimedPoses:
    """Resample a single-arm time law, stretching time uniformly until every sample is within
    the limits, and pose robot A on it with B holding still at the start.

    ``resample_at(scale) -> (t, s)`` gives the samples for a time stretch ``scale``; a limit
    exceeded by a ratio ρ is cured by stretching ρ^(1/p) more, p = 2 at first (accelerations
    scale as 1/scale²) and then as measured (:func:`stretch_exponent`).
    Returns ``(t, s, ratio, q)`` with ``q`` the four joints' commanded positions by name.
    """
    scale = 1.0
    before: tuple[float, float] | None = None      # (scale, ratio) of the try before
    last_end: float | None = None
    for k in range(max_tries):
        t, s = resample_at(scale)
        if last_end is not None and float(t[-1]) <= last_end * (1 + 1e-12):
            # a stretch under one sample rounds to the same samples (a 0.007 % excess was
            # "cured" ten times over without a change, then refused): one sample more
            scale *= (last_end + spec.ts) / last_end
            t, s = resample_at(scale)
        last_end = float(t[-1])
        check = check_limits(spec, s)
        ratio = check.ratio
        if ratio <= 1.0 + LIMIT_TOL:
            if k > _SQRT_TRIES and before is not None:
                t, s, check = _least_stretch(spec, resample_at, before[0], scale, (t, s, check))
            ratio = check.ratio
            break
        # √ρ while that converges (the thesis's loci need one or two); then ρ^(1/p), p as
        # measured, and a bisection back to the least stretch within the limits
        p = 2.0 if k < _SQRT_TRIES else stretch_exponent(before, (scale, ratio))
        before = (scale, ratio)
        scale *= ratio ** (1.0 / p) * (1 + 1e-6)
    else:
        other = ("--planner single-optimal" if "Appendix E" in what
                 else "a finer grid (--n-grid), or --planner single-appendix-e")
        raise InfeasibleError(
            f"{what} still exceeds a limit by {ratio:.6g}x after {max_tries} uniform "
            f"slow-downs (total {scale:.6g}x): {check.where(spec, t, s)}; the time law "
            f"resampled at T_s keeps a kink there (a sharp corner of the locus, a joint of "
            f"two passes or of two grid intervals): try {other}, or widen the corner")
    q0 = spec.rig.start_configuration()
    n = t.size
    q = {"A.alpha": check.q["A.alpha"], "A.beta": check.q["A.beta"],
         "B.alpha": np.full(n, q0["B.alpha"]), "B.beta": np.full(n, q0["B.beta"])}
    return TimedPoses(t, s, ratio, q)


def plan_single_specified(locus: Locus, rig: DualArmParams | None = None, v_max_c: float = V_MAX,
                          a_max_c: float = 0.08, ts: float = 0.002, knot_T: float = 0.1,
                          lead_in: float = 0.0) -> Plan:
    """Robot A alone (B holds still) following the *specified* cooperative trajectory.

    The equal-time row of Table 3.2 (docs/readings.md §1.2): the same trapezoidal speed law along the
    locus (eqs 3.5–3.6, ``planners.coop_trajectory``) that the pair follows, drawn by A alone;
    it ignores the joint acceleration limit (the plan's metrics show how far it exceeds it:
    about 0.68 rad/s² at knot level on the S). ``lead_in`` (s) holds the start first, e.g. the
    two-stage plan's rest segment, so that both plans share one time axis.
    """
    from planners.coop_trajectory import CoopTrajectory

    t0 = time.perf_counter()
    rig = rig if rig is not None else DualArmParams()
    ts = positive("ts", ts, "s")
    traj = CoopTrajectory(locus, v_max_c, a_max_c)
    n_lead = int(round(lead_in / ts))
    n = n_lead + int(math.ceil(traj.duration / ts - 1e-9)) + 1
    t = np.arange(n) * ts
    pts = traj.position(np.clip(t - n_lead * ts, 0.0, traj.duration))
    x0, y0 = (float(v) for v in rig.to_local("A", *rig.start))
    qa, qb = rig.a.ik(x0 + pts[:, 0], y0 + pts[:, 1], elbow=rig.elbow_a)
    q0 = rig.start_configuration()
    q = {"A.alpha": qa, "A.beta": qb, "B.alpha": np.full(n, q0["B.alpha"]),
         "B.beta": np.full(n, q0["B.beta"])}
    params = {"locus": locus.describe(), "v_max_c": v_max_c, "a_max_c": a_max_c,
              "moving_robot": "A", "lead_in": n_lead * ts}
    metrics = {"wall_time": time.perf_counter() - t0, "spec_duration": traj.duration}
    return arm_plan("single-specified", rig, t, q, (pts[:, 0], pts[:, 1]), ts, params, metrics,
                    knot_T)
