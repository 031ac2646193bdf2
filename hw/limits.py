"""Pre-flight check of a plan against a rig's limits, and the run-time limit checks.

Before anything moves, :func:`check_plan` refuses a plan whose commands leave the position
range, or whose sampled velocity or acceleration exceeds the rig's limits, naming the joint,
the sample, the value and the limit. The velocity of sample k is the forward difference
(u[k+1] − u[k])/T, the acceleration the second difference (u[k+1] − 2u[k] + u[k−1])/T²; the
rig starts at rest on the first set-point and ends at rest on the last one (the plan is
held), so these are what the servo sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import InfeasibleError, ParameterError
from hw.rigs import JointLimits, RigSpec

#: Relative slack on velocity/acceleration limits for rounding in the planners' own output.
REL_TOL = 1e-9


#: How each kind of check introduces its refusal.
_WHAT = {"plan": "plan refused", "set-point": "set-point refused", "run": "run stopped",
         "emulator": "emulator stopped the run"}

#: The quantity each limit bounds, and its unit as a suffix of the joint's unit.
_QUANTITY = {"position": ("position", ""), "velocity": ("velocity", "/s"),
             "acceleration": ("acceleration", "/s²"),
             "following_error": ("following error (measured − commanded)", "")}


class LimitViolation(InfeasibleError):
    """A plan, a set-point or a measured sample breaks a rig limit.

    The message names the joint, the sample (and its time when known), the value with its
    unit, the limit with its unit and the rule, e.g. ``plan refused: joint 'belt.motor' at
    sample 399 (t = 0.049875 s): velocity 160 rad/s breaks its velocity limit: |velocity|
    (forward difference (u[k+1] − u[k])/T) must be <= 100 rad/s``.

    Attributes:
        joint: joint name. sample: sample index. limit: ``position``, ``velocity``,
        ``acceleration`` or ``following_error``. value: the offending value. bound: the limit
        (for a position: the end of the range it left). unit: the joint's position unit
        (``rad`` or ``m``). rule: the rule as stated in the message.
    """

    def __init__(self, joint: str, sample: int, limit: str, value: float, bound: float,
                 what: str = "plan", ts: float | None = None, unit: str = "",
                 rule: str | None = None) -> None:
        self.joint, self.sample, self.limit, self.value, self.bound = joint, sample, limit, value, bound
        self.unit = unit
        quantity, suffix = _QUANTITY.get(limit, (limit, ""))
        u = f" {unit}{suffix}" if unit else (f" unit{suffix}" if suffix else "")
        if rule is None:
            rule = f"|{limit}| must be <= {bound:.6g}{u}"
        self.rule = rule
        at = f" (t = {sample * ts:.6g} s)" if ts is not None else ""
        prefix = _WHAT.get(what, what)
        super().__init__(
            f"{prefix}: joint {joint!r} at sample {sample}{at}: {quantity} {value:.6g}{u} "
            f"breaks its {limit.replace('_', ' ')} limit: {rule}")


def _range_rule(lim: "JointLimits", slack: float = 0.0) -> str:
    u = f" {lim.unit}"
    s = (f" with one encoder pulse ({slack:.3g}{u}) of slack" if slack > 0 else "")
    return f"position must lie in [{lim.lower:.6g}, {lim.upper:.6g}]{u}{s}"


def _range_violation(lim: "JointLimits", k: int, x: float, what: str, ts: float | None,
                     slack: float = 0.0) -> LimitViolation:
    if not np.isfinite(x):
        return LimitViolation(lim.name, k, "position", x, np.nan, what=what, ts=ts,
                              unit=lim.unit, rule="position must be a finite number")
    return LimitViolation(lim.name, k, "position", x, lim.upper if x > lim.upper else lim.lower,
                          what=what, ts=ts, unit=lim.unit, rule=_range_rule(lim, slack))


@dataclass(frozen=True)
class PlanCheck:
    """What the pre-flight check measured (per joint peak |v|, |a| of the commands)."""

    peak_velocity: dict[str, float]
    peak_acceleration: dict[str, float]


def command_matrix(spec: RigSpec, joints: tuple[str, ...], commands: np.ndarray) -> np.ndarray:
    """Reorder plan ``commands`` (N, len(joints)) into the rig's joint order (N, n_joints)."""
    commands = np.asarray(commands, dtype=float)
    if set(joints) != set(spec.joints) or len(joints) != len(spec.joints):
        raise ParameterError(f"plan joints {list(joints)} do not match rig {spec.name!r} "
                             f"joints {list(spec.joints)}")
    order = [list(joints).index(j) for j in spec.joints]
    return commands[:, order]


def check_plan(spec: RigSpec, joints: tuple[str, ...], commands: np.ndarray,
               ts: float) -> PlanCheck:
    """Refuse (:class:`LimitViolation`) a plan that breaks any limit of ``spec``.

    Args:
        joints: the plan's commanded joints. commands: (N, len(joints)). ts: plan sampling, s
            (must equal the rig period).
    """
    if abs(ts - spec.period) > 1e-9 * spec.period:
        raise ParameterError(f"plan sampling time {ts:g} s does not match the {spec.name} rig's "
                             f"period {spec.period:g} s")
    u = command_matrix(spec, joints, commands)
    if not np.all(np.isfinite(u)):
        k, j = np.argwhere(~np.isfinite(u))[0]
        raise _range_violation(spec.limits[j], int(k), float(u[k, j]), "plan", ts)
    pv, pa = {}, {}
    for j, lim in enumerate(spec.limits):
        x = u[:, j]
        bad = np.flatnonzero((x < lim.lower) | (x > lim.upper))
        if bad.size:
            k = int(bad[0])
            raise _range_violation(lim, k, float(x[k]), "plan", ts)
        v = np.diff(x) / ts
        a = np.diff(x, 2) / ts**2 if x.size > 2 else np.zeros(0)
        # first and last sample: from rest and to rest
        a = np.concatenate([[v[0] / ts], a, [-v[-1] / ts]]) if v.size else a
        u_v, u_a = f"{lim.unit}/s", f"{lim.unit}/s²"
        checks = (("velocity", v, lim.velocity,
                   f"|velocity| (forward difference (u[k+1] − u[k])/T) must be <= "
                   f"{lim.velocity:.6g} {u_v}"),
                  ("acceleration", a, lim.acceleration,
                   f"|acceleration| (second difference (u[k+1] − 2u[k] + u[k−1])/T², from and "
                   f"to rest) must be <= {lim.acceleration:.6g} {u_a}"))
        for name, sig, bound, rule in checks:
            if sig.size == 0:
                continue
            over = np.flatnonzero(np.abs(sig) > bound * (1 + REL_TOL))
            if over.size:
                k = int(over[0])
                raise LimitViolation(lim.name, k, name, float(sig[k]), bound, ts=ts,
                                     unit=lim.unit, rule=rule)
        pv[lim.name] = float(np.max(np.abs(v))) if v.size else 0.0
        pa[lim.name] = float(np.max(np.abs(a))) if a.size else 0.0
    return PlanCheck(pv, pa)


def check_setpoint(spec: RigSpec, index: int, u: np.ndarray, u_prev: np.ndarray | None,
                   tol: float = 1e-6) -> None:
    """Run-time check of one set-point (position range, velocity step): LimitViolation."""
    ts = spec.period
    for j, lim in enumerate(spec.limits):
        x = float(u[j])
        if not (lim.lower <= x <= lim.upper):
            raise _range_violation(lim, index, x, "set-point", ts)
        if u_prev is not None:
            v = (x - float(u_prev[j])) / ts
            if abs(v) > lim.velocity * (1 + tol):
                raise LimitViolation(
                    lim.name, index, "velocity", v, lim.velocity, what="set-point", ts=ts,
                    unit=lim.unit, rule=f"|velocity| (step from the previous set-point over "
                                        f"T = {ts:g} s) must be <= {lim.velocity:.6g} {lim.unit}/s")


def check_feedback(spec: RigSpec, index: int, command: np.ndarray, measured: np.ndarray,
                   valid: np.ndarray, what: str = "run") -> None:
    """Run-time check of a measured sample: position range (with one encoder pulse of
    slack) and following error against the command. Raises LimitViolation."""
    ts = spec.period
    for j, lim in enumerate(spec.limits):
        if not valid[j]:
            continue
        q = float(measured[j])
        slack = spec.channels[j].resolution
        if not (lim.lower - slack <= q <= lim.upper + slack):  # NaN fails too
            raise _range_violation(lim, index, q, what, ts, slack)
        e = q - float(command[j])
        if abs(e) > lim.following_error:
            raise LimitViolation(
                lim.name, index, "following_error", e, lim.following_error, what=what, ts=ts,
                unit=lim.unit, rule=f"|measured − commanded position| must be <= "
                                    f"{lim.following_error:.6g} {lim.unit}")
