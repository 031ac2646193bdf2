"""The approach move: from where the rig holds to a plan's first set-point (issue 8, item 1).

Before a plan runs, the rig may hold elsewhere than the plan's first set-point.
``twinrig run ... --approach`` first plays the move this module plans: rest to rest, one
trapezoid per joint (thesis eqs. 2.1–2.5, :mod:`planners.trapezoid`) under ``fraction`` × each
joint's velocity and acceleration limit, all joints synchronised (they start and finish
together), sampled at the rig's period.

How the move is made (our reading; the thesis has no approach move):

1. Every joint that moves gets its minimum-time trapezoid (:func:`planners.trapezoid.trapezoid`
   under the scaled limits); the slowest one sets the duration ``T_min``.
2. The duration is rounded up to a whole number of periods, ``D = N·T`` with
   ``N = ⌈T_min/T⌉`` (a quotient within 1e-12 of a whole number counts as that number), so
   that every joint reaches its target exactly at sample N.
3. Each joint is re-planned as a rest-to-rest trapezoid of duration exactly ``D`` that uses
   its velocity and acceleration limits in the same proportion: acceleration (and
   deceleration) phase ``t_a = min(v_max/a_max, D/2)``, peak velocity ``v = d/(D − t_a)``,
   acceleration ``a = v/t_a``. This ``t_a`` is the one that minimises the larger of
   ``v/v_max`` and ``a/a_max`` among trapezoids of duration ``D`` (``v`` grows with ``t_a``,
   ``a`` shrinks with it up to ``D/2``), so the profile is within both limits whenever ``D`` is
   at least the joint's own minimum time, strictly within them when ``D`` is longer, and it
   is the joint's own minimum-time trapezoid when ``D`` equals that time. Joints that share
   their limits (the arms, the gantries) share ``t_a``: their profiles are scaled copies of
   each other and the move is a straight line in joint space.
4. The profile is sampled at ``t = kT`` (the second half from the mirrored profile at the
   time to go, which spares the rounding of ``D − t``); the first sample is exactly
   ``start``, the last exactly ``target``. A C¹ profile sampled this way keeps every forward
   difference/T within its peak velocity and every second difference/T², from and to rest
   included, within its peak acceleration (each is an average of the continuous one). What
   can still break a limit is floating-point rounding of the positions (about
   2 ulp(|q|)/T², which matters relative to the limit only at a small ``fraction``) on a move
   with no slack at all, when ``T_min`` is a whole number of periods; so the sampled
   differences are checked and, should one exceed its limit by more than half of
   :data:`hw.limits.REL_TOL`, the move is lengthened by one period (which gives every joint
   slack) and re-planned. The result is finally put through :func:`hw.limits.check_plan`, the
   run's own pre-flight check.
"""

from __future__ import annotations

import math

import numpy as np

from hw.limits import REL_TOL, check_plan, command_matrix
from hw.rigs import JointLimits, RigSpec
from models.errors import InfeasibleError, ParameterError
from models.validate import as_float
from planners.plan import MAX_SAMPLES, Plan, check_sample_count
from planners.trapezoid import TrapezoidProfile, trapezoid

PLANNER = "approach"

#: Times the move may be lengthened by one period when rounding breaks a limit.
_MAX_EXTRA_PERIODS = 4


def plan_approach(spec: RigSpec, start: np.ndarray, target: np.ndarray,
                  fraction: float = 1.0) -> Plan | None:
    """Plan the synchronised rest-to-rest move from ``start`` to ``target`` on rig ``spec``.

    Args:
        spec: the rig (joints, period, limits).
        start: (n_joints,) the rig's held set-point, in ``spec.joints`` order, rad or m.
        target: (n_joints,) the plan's first set-point, same order and units.
        fraction: in (0, 1]: the share of each joint's velocity and acceleration limit used.
    Returns:
        None when ``start == target`` exactly (no move needed); otherwise a :class:`Plan`
        with one column per joint (``spec.joints``), ``ts = spec.period``, starting exactly at
        ``start`` and ending exactly at ``target`` at the same sample for every joint, that
        passes :func:`hw.limits.check_plan`. ``params``: start, target, fraction, the limits
        used; ``metrics``: duration, samples, the slowest joint and its minimum time, each
        joint's profile and its sampled peak velocity and acceleration.
    Raises:
        ParameterError: a wrongly shaped or non-finite start/target, a position outside its
            joint's range, a fraction outside (0, 1], a move beyond the sample budget.
    """
    f = _fraction(fraction)
    q0 = _positions(spec, "start", start)
    q1 = _positions(spec, "target", target)
    if np.array_equal(q0, q1):
        return None
    T = spec.period
    vmax = np.array([f * lim.velocity for lim in spec.limits])
    amax = np.array([f * lim.acceleration for lim in spec.limits])
    for lim, v, a in zip(spec.limits, vmax, amax):
        if not (v > 0.0 and a > 0.0):
            raise ParameterError(f"fraction {f:g} leaves joint {lim.name!r} no velocity or "
                                 f"acceleration to move with ({v:g} {lim.unit}/s, "
                                 f"{a:g} {lim.unit}/s²): fraction must be larger")
    moving = [j for j in range(spec.n_joints) if q0[j] != q1[j]]
    fastest = {j: trapezoid(q0[j], q1[j], vmax[j], amax[j], spec.limits[j].unit) for j in moving}
    slow = max(moving, key=lambda j: fastest[j].duration)
    t_min = fastest[slow].duration
    if not math.isfinite(t_min) or t_min / T > MAX_SAMPLES:
        raise ParameterError(
            f"the approach move of joint {spec.limits[slow].name!r} from {q0[slow]:.6g} to "
            f"{q1[slow]:.6g} {spec.limits[slow].unit} at fraction {f:g} of its limits takes "
            f"{t_min:.6g} s: {t_min / T:.3g} samples at {T:g} s, more than the "
            f"{MAX_SAMPLES:,} allowed; use a larger fraction")
    n = whole_periods(t_min, T)
    for _ in range(_MAX_EXTRA_PERIODS + 1):
        check_sample_count("the approach move", n * T, T)
        profiles = {j: _profile_of_duration(q0[j], q1[j], vmax[j], amax[j], n * T)
                    for j in moving}
        u = _sample(q0, q1, profiles, n, T)
        pv, pa = sampled_peaks(u, T)
        if np.all(pv <= vmax * (1 + REL_TOL / 2)) and np.all(pa <= amax * (1 + REL_TOL / 2)):
            break
        n += 1
    else:  # pragma: no cover - rounding would have to beat 4 periods of slack
        raise InfeasibleError(
            f"approach move: the sampled profile exceeds the limits after {_MAX_EXTRA_PERIODS} "
            f"extra periods (fraction {f:g}); report this with the start and target")
    check_plan(spec, spec.joints, u, T)

    names = spec.joints
    unit_of = {lim.name: lim.unit for lim in spec.limits}
    params = {
        "start": {nm: float(x) for nm, x in zip(names, q0)},
        "target": {nm: float(x) for nm, x in zip(names, q1)},
        "fraction": f,
        "limits": {nm: {"velocity": float(v), "acceleration": float(a), "unit": unit_of[nm]}
                   for nm, v, a in zip(names, vmax, amax)},
    }
    metrics = {
        "duration": n * T,
        "n_samples": n + 1,
        "min_time": t_min,
        "slowest_joint": names[slow],
        "distance": {nm: float(abs(b - a)) for nm, a, b in zip(names, q0, q1)},
        "peak_velocity": {nm: float(x) for nm, x in zip(names, pv)},
        "peak_acceleration": {nm: float(x) for nm, x in zip(names, pa)},
        "profile": {names[j]: {"t_acc": float(p.t_acc), "t_cruise": float(p.t_cruise),
                               "v_peak": float(p.v_peak), "a_peak": float(p.a_max)}
                    for j, p in profiles.items()},
    }
    return Plan(rig=spec.name, planner=PLANNER, t=np.arange(n + 1) * T,
                columns={nm: u[:, j] for j, nm in enumerate(names)}, joints=names, ts=T,
                params=params, metrics=metrics)


def describe_approach(plan: Plan, spec: RigSpec) -> str:
    """A few lines to show before the approach move runs: its duration, and per joint where it
    goes from and to, how far, and its sampled peak velocity and acceleration (the forward and
    second differences, from and to rest, as :func:`hw.limits.check_plan` measures them)
    against the rig's limits. Computed from the plan's samples, not from its metrics."""
    u = command_matrix(spec, plan.joints, plan.commands())
    pv, pa = sampled_peaks(u, plan.ts)
    frac = plan.params.get("fraction")
    at = (f" at {_num(100 * frac)} % of each joint's velocity and acceleration limit"
          if isinstance(frac, (int, float)) else "")
    lines = [f"approach move on the {spec.name} rig: {_num(plan.duration)} s, {plan.n} samples "
             f"at {_num(plan.ts)} s",
             f"  rest to rest{at}; all joints start and finish together"]
    width = max(len(nm) for nm in spec.joints)
    for j, lim in enumerate(spec.limits):
        a, b, un = float(u[0, j]), float(u[-1, j]), lim.unit
        head = f"  {lim.name:<{width}}  "
        if a == b:
            lines.append(f"{head}holds at {_num(a, 6)} {un}")
            continue
        lines.append(
            f"{head}{_num(a, 6)} {un} → {_num(b, 6)} {un} (distance {_num(abs(b - a))} {un}); "
            f"peak velocity {_num(pv[j])} of {_num(lim.velocity)} {un}/s "
            f"({_num(100 * pv[j] / lim.velocity, 3)} %), peak acceleration {_num(pa[j])} of "
            f"{_num(lim.acceleration)} {un}/s² ({_num(100 * pa[j] / lim.acceleration, 3)} %)")
    return "\n".join(lines)


def whole_periods(duration: float, T: float) -> int:
    """⌈duration/T⌉, at least 1; a quotient within 1e-12 (relative) of a whole number counts as
    that number, so that float noise in ``duration`` never adds a period."""
    return max(1, math.ceil(duration / T * (1.0 - 1e-12)))


def sampled_peaks(u: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``u`` (N, n): the largest |forward difference|/T and the largest |second
    difference|/T², the rig resting on the first sample before and on the last one after (the
    definitions of :func:`hw.limits.check_plan`). Shapes (n,), unit/s and unit/s²."""
    u = np.asarray(u, dtype=float)
    held = np.concatenate([u[:1], u, u[-1:]])
    v = np.diff(u, axis=0) / T
    a = np.diff(held, 2, axis=0) / T**2
    return np.max(np.abs(v), axis=0), np.max(np.abs(a), axis=0)


# --------------------------------------------------------------------------- helpers
def _num(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, positional unless very large or small."""
    if x != 0.0 and not 1e-4 <= abs(x) < 1e7:
        return f"{x:.{digits}g}"
    return np.format_float_positional(x, precision=digits, unique=False, fractional=False,
                                      trim="-")


def _fraction(fraction: float) -> float:
    f = as_float("fraction", fraction)
    if not 0.0 < f <= 1.0:
        raise ParameterError(f"fraction (the share of each joint's velocity and acceleration "
                             f"limit the approach move uses) must lie in (0, 1], got {f:g}")
    return f


def _positions(spec: RigSpec, what: str, values: np.ndarray) -> np.ndarray:
    """``values`` as (n_joints,) floats: finite and within every joint's range."""
    joints = list(spec.joints)
    try:
        q = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be {spec.n_joints} numbers (rad or m) in joint order "
                             f"{joints}, got {values!r}") from None
    if q.shape != (spec.n_joints,):
        raise ParameterError(f"{what} must have shape ({spec.n_joints},), one position per joint "
                             f"of {joints}, got shape {q.shape}")
    for x, lim in zip(q, spec.limits):
        _in_range(what, float(x), lim)
    return q


def _in_range(what: str, x: float, lim: JointLimits) -> None:
    u = lim.unit
    if not math.isfinite(x):
        raise ParameterError(f"{what} of joint {lim.name!r} must be a finite number ({u}), "
                             f"got {x}")
    if not lim.lower <= x <= lim.upper:
        raise ParameterError(f"{what} of joint {lim.name!r} is {x:.6g} {u}, outside its range: "
                             f"it must lie in [{lim.lower:.6g}, {lim.upper:.6g}] {u}")


def _profile_of_duration(q0: float, q1: float, v_max: float, a_max: float,
                         duration: float) -> TrapezoidProfile:
    """The rest-to-rest trapezoid from q0 to q1 lasting exactly ``duration`` (s) that uses
    v_max and a_max in the same proportion: acceleration phase t_a = min(v_max/a_max, D/2)
    (module docstring, step 3). Within both limits when ``duration`` is at least the move's
    minimum time, and strictly within them when it is longer."""
    d, D = abs(q1 - q0), duration
    t_acc = min(v_max / a_max, 0.5 * D)
    v = d / (D - t_acc)
    # the minimum-time trapezoid under the limits (v, v/t_a): its duration is D
    return TrapezoidProfile(q0, q1, v_max=v, a_max=v / t_acc, t_acc=t_acc,
                            t_cruise=max(0.0, D - 2.0 * t_acc), v_peak=v)


def _sample(q0: np.ndarray, q1: np.ndarray, profiles: dict[int, TrapezoidProfile], n: int,
            T: float) -> np.ndarray:
    """(n+1, n_joints) positions at t = kT, k = 0..n: exactly q0 at k = 0 and q1 at k = n,
    never outside [min(q0, q1), max(q0, q1)] per joint."""
    k = np.arange(n + 1)
    first = k <= n // 2
    u = np.repeat(q0[None, :], n + 1, axis=0)
    for j, p in profiles.items():
        # the second half is read off the mirrored profile (q1 → q0) at the time to go, (n − k)T:
        # the same positions by symmetry, without the rounding of D − t that grows with D
        back = TrapezoidProfile(p.q1, p.q0, p.v_max, p.a_max, p.t_acc, p.t_cruise, p.v_peak)
        x = np.where(first, p.position(k * T), back.position((n - k) * T))
        x = np.clip(x, min(q0[j], q1[j]), max(q0[j], q1[j]))
        x[0], x[-1] = q0[j], q1[j]
        u[:, j] = x
    return u
