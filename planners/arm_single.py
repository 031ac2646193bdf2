"""Single-robot minimum-time contouring (thesis Appendix E), and the arm plans' common parts.

Robot A alone draws the locus on the workpiece while robot B holds still at the start, so
A's tip follows ``start + locus.point(s)`` in the global frame (the relative position
P_A − P_B equals the locus point). Appendix E, as read here (SPEC.md §2):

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
  lower speed is kept at every point (SPEC.md §2). Measured on our arms, the S split does not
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
  inverse square of a time scaling) and the check repeated; the factor is reported as
  ``metrics["slowdown"]`` (1.0 when none was needed).

The plan's columns follow SPEC.md §3: ``A.alpha, A.beta, B.alpha, B.beta`` (commanded),
``A.ee_x, A.ee_y, B.ee_x, B.ee_y`` (global), ``rel_x, rel_y`` (objective P_A − P_B).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.interpolate import PchipInterpolator

from models.arm import ArmParams, DualArmParams
from models.errors import InfeasibleError, ParameterError
from models.validate import in_range, positive
from planners.locus import Locus
from planners.plan import Plan

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")
#: default end-effector speed limit v_max^c = 3.5 rad/s · r_s (SPEC.md §1.2), m/s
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
    """Assemble an arms :class:`Plan` with the SPEC.md §3 columns and the joint metrics.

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


class _FastLocus:
    """Scalar point evaluation of a :class:`Locus` (lines and arcs), for per-sample loops."""

    def __init__(self, locus: Locus) -> None:
        self.length = locus.length
        self.breaks = [float(b) for b in locus.breaks]
        self.pieces = [(p.start[0], p.start[1], p.heading, p.curvature) for p in locus.primitives]

    def point(self, s: float) -> tuple[float, float]:
        k = len(self.pieces) - 1
        while k > 0 and s < self.breaks[k]:
            k -= 1
        x0, y0, th, kap = self.pieces[k]
        u = s - self.breaks[k]
        if kap == 0.0:
            return x0 + u * math.cos(th), y0 + u * math.sin(th)
        return (x0 + (math.sin(th + kap * u) - math.sin(th)) / kap,
                y0 - (math.cos(th + kap * u) - math.cos(th)) / kap)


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
        fl = _FastLocus(self.locus)
        x0, y0 = self.rig.to_local("A", *self.rig.start)
        x0, y0 = float(x0), float(y0)

        def p(s: float) -> tuple[float, float]:
            px, py = fl.point(s)
            return x0 + px, y0 + py
        return p


def max_velocity_curve(spec: SingleArmSpec, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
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
    return s, np.minimum(v, spec.v_max)


#: passes from a switch point start at this fraction of the maximum-velocity curve's speed
SWITCH_SPEED = 0.98


def switch_points(spec: SingleArmSpec) -> list[tuple[float, float]]:
    """Local minima (s m, v m/s) of the maximum-velocity curve below v_max, ends excluded.

    A minimum at a jump of the curve (a curvature jump at a junction) is placed on its low
    side. These are the points the greedy passes from the ends cannot brake into.
    """
    sg, v = max_velocity_curve(spec)
    out = []
    for k in range(1, v.size - 1):
        if v[k] < spec.v_max * (1 - 1e-9) and v[k] <= v[k - 1] and v[k] < v[k + 1]:
            out.append((float(sg[k]), float(v[k])))
    return out


@dataclass
class _PassStats:
    samples: int = 0
    evaluations: int = 0
    stuck: int = 0
    worst_index: float = 0.0


def _pass(spec: SingleArmSpec, forward: bool, s_stop: float, stats: _PassStats,
          max_samples: int, s_start: float | None = None, v_start: float = 0.0,
          stop_when_stuck: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """One greedy pass of Appendix E step 3.

    Returns (arc lengths of its samples (M,) m, valid (M−1,) bool: the step into each sample
    kept every index ≤ 1).

    Forward: from ``s_start`` (default 0) with speed ``v_start`` (default rest), increasing,
    until s ≥ s_stop. Backward: from ``s_start`` (default L), decreasing, until s ≤ s_stop.
    Each sample's increment is bisected (steps a–h). With ``stop_when_stuck`` the pass ends
    at the first sample where no increment is feasible.
    """
    arm: ArmParams = spec.rig.a
    elbow = spec.rig.elbow_a
    P = spec.tip_path()
    L = spec.locus.length
    ts, vmax, delta = spec.ts, spec.v_max, spec.delta
    a1 = a2 = arm.a_max
    ts2 = ts * ts
    sgn = 1.0 if forward else -1.0
    s = (0.0 if forward else L) if s_start is None else float(s_start)
    p = P(s)
    q = arm.ik1(*p, elbow=elbow)
    ds_prev = v_start * ts
    q_prev = arm.ik1(*P(min(max(s - sgn * ds_prev, 0.0), L)), elbow=elbow) if ds_prev else q
    out = [s]
    valid: list[bool] = []
    if spec.mvc_cap:
        mvc_s, mvc_v = max_velocity_curve(spec)
        mvc_s, mvc_v = mvc_s.tolist(), mvc_v.tolist()
        import bisect

        def vlim(x: float) -> float:
            k = min(max(bisect.bisect_right(mvc_s, x) - 1, 0), len(mvc_s) - 2)
            u = (x - mvc_s[k]) / (mvc_s[k + 1] - mvc_s[k])
            return mvc_v[k] + u * (mvc_v[k + 1] - mvc_v[k])
    else:
        def vlim(x: float) -> float:
            return vmax

    def index(ds: float) -> tuple[float, float, tuple[float, float], tuple[float, float]]:
        stats.evaluations += 1
        s_new = min(max(s + sgn * ds, 0.0), L)
        pn = P(s_new)
        qn = arm.ik1(*pn, elbow=elbow)
        i1 = abs(qn[0] - 2 * q[0] + q_prev[0]) / ts2 / a1       # step f, g
        i2 = abs(qn[1] - 2 * q[1] + q_prev[1]) / ts2 / a2
        i3 = math.hypot(pn[0] - p[0], pn[1] - p[1]) / ts / vlim(s_new)  # step e, g
        return max(i1, i2, i3), s_new, pn, qn

    hi0 = 1.05 * vmax * ts
    while (forward and s < s_stop) or (not forward and s > s_stop):
        if len(out) > max_samples:
            raise InfeasibleError(
                f"Appendix E pass ({'forward' if forward else 'backward'}) did not reach "
                f"s = {s_stop:.6g} m within {max_samples} samples (stopped at s = {s:.6g} m)")
        f_prev = index(ds_prev)
        stuck = False
        if f_prev[0] <= 1.0:
            lo, f_lo = ds_prev, f_prev
        else:
            lo, f_lo = _golden_min(index, 0.0, max(hi0, ds_prev))
            if f_lo[0] > 1.0:
                # no feasible increment: brake as hard as the least violation allows
                stuck = True
                stats.stuck += 1
                if stop_when_stuck:
                    break
                lo, f_lo = _golden_min(index, 0.0, ds_prev)
        hi = max(hi0, lo * 1.05 + 1e-15)
        f_hi = index(hi)
        best = f_lo
        if f_lo[0] > 1.0 or (1.0 - delta <= f_lo[0] <= 1.0):
            best = f_lo
        elif f_hi[0] <= 1.0:       # only when the end of the locus clamps the step
            best = f_hi
            lo = hi
        else:
            for _ in range(80):    # step h: bisection on ds
                mid = 0.5 * (lo + hi)
                f_mid = index(mid)
                if f_mid[0] <= 1.0:
                    lo, best = mid, f_mid
                    if f_mid[0] >= 1.0 - delta:
                        break
                else:
                    hi = mid
                if hi - lo <= 1e-13 * max(1.0, hi):
                    break
        stats.worst_index = max(stats.worst_index, best[0])
        s_new, p_new, q_new = best[1], best[2], best[3]
        ds_prev = abs(s_new - s)
        if ds_prev == 0.0 and best[0] > 1.0:
            raise InfeasibleError(
                f"Appendix E pass stalled at s = {s:.6g} m: no increment keeps the joint "
                f"accelerations within {arm.a_max:g} rad/s²")
        q_prev, q, p, s = q, q_new, p_new, s_new   # step i
        out.append(s)
        valid.append(not stuck and best[0] <= 1.0)
        stats.samples += 1
    return np.asarray(out), np.asarray(valid, dtype=bool)


def _golden_min(f: Callable[[float], tuple], a: float, b: float, iters: int = 40) -> tuple[float, tuple]:
    """Minimiser of the (unimodal) index over [a, b] by golden-section search."""
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc[0] < fd[0]:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return (c, fc) if fc[0] < fd[0] else (d, fd)


def time_of_arc_length(s_grid: np.ndarray,
                       passes: Sequence[tuple[np.ndarray, np.ndarray, bool]], ts: float,
                       rule: Callable[[np.ndarray], np.ndarray] | None = None
                       ) -> tuple[np.ndarray, int]:
    """t(s) on ``s_grid`` from passes' samples, keeping the slower valid pass on every interval.

    Each pass is (its samples' arc lengths, per-step validity, forward?) with samples ``ts``
    apart; its t(s) (forward) or time-to-go τ(s) (backward) is piecewise linear between
    samples; on each grid interval the slope dt/ds of each pass is computed and the largest
    (the lower speed) among the valid ones kept (a stuck pass's steps are invalid: above the
    maximum-velocity curve its speed is no bound), unless ``rule(mid_s)`` gives the pass to use.
    Returns (t on the grid, number of grid intervals where no pass was valid).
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
    return np.concatenate([[0.0], np.cumsum(g * np.diff(s_grid))]), n_invalid


def resample(spec: SingleArmSpec, t_of_s: np.ndarray, s_grid: np.ndarray, scale: float = 1.0
             ) -> tuple[np.ndarray, np.ndarray]:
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
    return t, s


def check_limits(spec: SingleArmSpec, s: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
    """Worst ratio to the limits over every sample (joint accel by second differences with
    rest at both ends, chord speed), and A's joint positions for the samples ``s``."""
    rig = spec.rig
    pts = spec.locus.point(s)
    x0, y0 = (float(v) for v in rig.to_local("A", *rig.start))
    qa, qb = rig.a.ik(x0 + pts[:, 0], y0 + pts[:, 1], elbow=rig.elbow_a)
    ratio = 0.0
    for q in (qa, qb):
        qp = np.concatenate([q[:1], q, q[-1:]])
        ratio = max(ratio, float(np.max(np.abs(np.diff(qp, 2)))) / spec.ts ** 2 / rig.a.a_max)
    v = np.hypot(*np.diff(pts, axis=0).T) / spec.ts
    ratio = max(ratio, float(v.max()) / spec.v_max)
    return ratio, {"A.alpha": qa, "A.beta": qb}


def plan_single_appendix_e(spec: SingleArmSpec, progress: Callable[[str], None] | None = None) -> Plan:
    """Appendix E minimum-time plan for robot A alone (B holds still); see the module doc."""
    t0 = time.perf_counter()
    L = spec.locus.length
    mode = spec.resolved_mode
    max_samples = int(50 * (L / (spec.v_max * spec.ts) + 2 * math.sqrt(2 * L / (1e-3 * spec.ts))) + 1000)
    stats_f, stats_b = _PassStats(), _PassStats()
    n_switch = 0
    if mode == "sections":
        s_j = float(spec.locus.breaks[1])
        sf, vf = _pass(spec, True, s_j, stats_f, max_samples)
        sb, vb = _pass(spec, False, s_j, stats_b, max_samples)
        passes = [(sf, vf, True), (sb, vb, False)]
        rule = lambda mid: (mid >= s_j).astype(int)  # noqa: E731
        extra = [s_j]
    else:
        passes = []
        for fwd in (True, False):
            st = stats_f if fwd else stats_b
            sam, ok = _pass(spec, fwd, L if fwd else 0.0, st, max_samples, stop_when_stuck=True)
            passes.append((sam, ok, fwd))
        if spec.mvc_cap:
            for sm, vm in switch_points(spec):
                n_switch += 1
                for fwd in (True, False):
                    st = stats_f if fwd else stats_b
                    sam, ok = _pass(spec, fwd, L if fwd else 0.0, st, max_samples, s_start=sm,
                                    v_start=SWITCH_SPEED * vm, stop_when_stuck=True)
                    passes.append((sam, ok, fwd))
        rule = None
        extra = []
    if progress:
        progress(f"appendix-e: {len(passes)} passes, forward {stats_f.samples} samples, "
                 f"backward {stats_b.samples}")
    grid = np.unique(np.clip(np.concatenate([p_[0] for p_ in passes] + [[0.0, L], extra]), 0, L))
    t_of_s, n_invalid = time_of_arc_length(grid, passes, spec.ts, rule)
    raw_T = float(t_of_s[-1])
    t, s, ratio, q = slow_down_within_limits(
        spec, lambda scale: resample(spec, t_of_s, grid, scale), "Appendix E plan", 8)
    pts = spec.locus.point(s)
    metrics = {"wall_time": time.perf_counter() - t0, "mode": mode,
               "raw_duration": raw_T, "slowdown": t[-1] / raw_T,
               "forward_samples": stats_f.samples, "backward_samples": stats_b.samples,
               "index_evaluations": stats_f.evaluations + stats_b.evaluations,
               "stuck_samples": stats_f.stuck + stats_b.stuck,
               "uncovered_intervals": n_invalid, "switch_points": n_switch,
               "worst_pass_index": max(stats_f.worst_index, stats_b.worst_index),
               "limit_ratio": ratio}
    params = {"locus": spec.locus.describe(), "v_max": spec.v_max, "delta": spec.delta,
              "mode": mode, "moving_robot": "A", "mvc_cap": spec.mvc_cap}
    return arm_plan("single-appendix-e", spec.rig, t, q, (pts[:, 0], pts[:, 1]), spec.ts, params,
                    metrics, spec.knot_T)


def slow_down_within_limits(spec: SingleArmSpec,
                            resample_at: Callable[[float], tuple[np.ndarray, np.ndarray]],
                            what: str, max_tries: int
                            ) -> tuple[np.ndarray, np.ndarray, float, dict[str, np.ndarray]]:
    """Resample a single-arm time law, stretching time uniformly until every sample is within
    the limits, and pose robot A on it with B holding still at the start.

    ``resample_at(scale) -> (t, s)`` gives the samples for a time stretch ``scale``; a limit
    exceeded by a ratio ρ is cured by stretching √ρ more (accelerations scale as 1/scale²).
    Returns ``(t, s, ratio, q)`` with ``q`` the four joints' commanded positions by name.
    """
    scale = 1.0
    for _ in range(max_tries):
        t, s = resample_at(scale)
        ratio, qa = check_limits(spec, s)
        if ratio <= 1.0 + LIMIT_TOL:
            break
        scale *= math.sqrt(ratio) * (1 + 1e-6)
    else:
        raise InfeasibleError(f"{what} still exceeds a limit by {ratio:.4g}x after slowing down")
    q0 = spec.rig.start_configuration()
    n = t.size
    q = {"A.alpha": qa["A.alpha"], "A.beta": qa["A.beta"],
         "B.alpha": np.full(n, q0["B.alpha"]), "B.beta": np.full(n, q0["B.beta"])}
    return t, s, ratio, q


def plan_single_specified(locus: Locus, rig: DualArmParams | None = None, v_max_c: float = V_MAX,
                          a_max_c: float = 0.08, ts: float = 0.002, knot_T: float = 0.1,
                          lead_in: float = 0.0) -> Plan:
    """Robot A alone (B holds still) following the *specified* cooperative trajectory.

    The equal-time row of Table 3.2 (SPEC.md §1.2): the same trapezoidal speed law along the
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
