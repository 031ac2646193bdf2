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
from hw.rigs import RigSpec

#: Relative slack on velocity/acceleration limits for rounding in the planners' own output.
REL_TOL = 1e-9


class LimitViolation(InfeasibleError):
    """A plan or a set-point breaks a rig limit; the message names joint, sample and limit.

    Attributes:
        joint: joint name. sample: sample index. limit: ``position``, ``velocity``,
        ``acceleration`` or ``following_error``. value: the offending value. bound: the limit.
    """

    def __init__(self, joint: str, sample: int, limit: str, value: float, bound: float,
                 what: str = "plan", ts: float | None = None) -> None:
        self.joint, self.sample, self.limit, self.value, self.bound = joint, sample, limit, value, bound
        units = {"position": "", "velocity": "/s", "acceleration": "/s²", "following_error": ""}
        at = f" (t = {sample * ts:.6g} s)" if ts is not None else ""
        super().__init__(
            f"{what} refused: joint {joint!r} at sample {sample}{at} breaks its {limit} limit: "
            f"{value:.6g}{units.get(limit, '')} vs limit {bound:.6g}{units.get(limit, '')}")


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
        raise LimitViolation(spec.joints[j], int(k), "position", float(u[k, j]), np.nan, ts=ts)
    pv, pa = {}, {}
    for j, lim in enumerate(spec.limits):
        x = u[:, j]
        bad = np.flatnonzero((x < lim.lower) | (x > lim.upper))
        if bad.size:
            k = int(bad[0])
            raise LimitViolation(lim.name, k, "position", float(x[k]),
                                 lim.upper if x[k] > lim.upper else lim.lower, ts=ts)
        v = np.diff(x) / ts
        a = np.diff(x, 2) / ts**2 if x.size > 2 else np.zeros(0)
        # first and last sample: from rest and to rest
        a = np.concatenate([[v[0] / ts], a, [-v[-1] / ts]]) if v.size else a
        for name, sig, bound in (("velocity", v, lim.velocity), ("acceleration", a, lim.acceleration)):
            if sig.size == 0:
                continue
            over = np.flatnonzero(np.abs(sig) > bound * (1 + REL_TOL))
            if over.size:
                k = int(over[0])
                raise LimitViolation(lim.name, k, name, float(sig[k]), bound, ts=ts)
        pv[lim.name] = float(np.max(np.abs(v))) if v.size else 0.0
        pa[lim.name] = float(np.max(np.abs(a))) if a.size else 0.0
    return PlanCheck(pv, pa)


def check_setpoint(spec: RigSpec, index: int, u: np.ndarray, u_prev: np.ndarray | None,
                   tol: float = 1e-6) -> None:
    """Run-time check of one set-point (position range, velocity step): LimitViolation."""
    for j, lim in enumerate(spec.limits):
        x = float(u[j])
        if not (lim.lower <= x <= lim.upper):
            raise LimitViolation(lim.name, index, "position", x,
                                 lim.upper if x > lim.upper else lim.lower, what="set-point")
        if u_prev is not None:
            v = (x - float(u_prev[j])) / spec.period
            if abs(v) > lim.velocity * (1 + tol):
                raise LimitViolation(lim.name, index, "velocity", v, lim.velocity, what="set-point")


def check_feedback(spec: RigSpec, index: int, command: np.ndarray, measured: np.ndarray,
                   valid: np.ndarray, what: str = "run") -> None:
    """Run-time check of a measured sample: position range (with one encoder pulse of
    slack) and following error against the command. Raises LimitViolation."""
    for j, lim in enumerate(spec.limits):
        if not valid[j]:
            continue
        q = float(measured[j])
        slack = spec.channels[j].resolution
        if q < lim.lower - slack or q > lim.upper + slack:
            raise LimitViolation(lim.name, index, "position", q,
                                 lim.upper if q > lim.upper else lim.lower, what=what)
        e = q - float(command[j])
        if abs(e) > lim.following_error:
            raise LimitViolation(lim.name, index, "following_error", e, lim.following_error,
                                 what=what)
