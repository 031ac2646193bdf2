"""Planar 2-link arms (the Performer's joints 2 and 3) and the two-arm rig's frames.

Kinematics (eq. 3.12, docs/readings.md §1.2): angles are measured from the robot's y axis (its
vertical axis), so with link lengths ``l2``, ``l3``::

    x = l2 sin α + l3 sin(α+β)
    y = l2 cos α + l3 cos(α+β)

The rig (eq. 3.1): robot A's base is the global origin with A's axes; robot B's base is at
``(X_BO, 0)`` with A's frame turned 180° about the vertical axis, so that
``X = X_BO − x^B`` and ``Y = y^B``. The cooperative (relative) position is ``P_A − P_B`` in
the global frame (eqs 3.2, 3.13).

Inverse kinematics takes an explicit elbow branch: ``elbow = +1`` gives β > 0 (both robots'
start configuration), ``elbow = -1`` gives β < 0. A point out of reach, at (or within
``singular_tol`` of) a singularity (β = 0 or π) or outside the joint limits raises
:class:`~models.errors.InfeasibleError` naming the robot, the point (and the sample for
arrays) and the reason; the functions never return NaN.

Dynamic parameters (not in the thesis, our stated defaults): each link is a uniform rod of
mass ``m2``/``m3`` along its length, with a point mass ``m_tip`` (tool or workpiece plate) at
the tip; each joint is geared (Table C.1: 8192 pulse/rev encoders, gear 160 on joints 2 and
3) with a rotor inertia ``rotor_inertia`` reflected as ``armature = rotor_inertia · gear²``.
The servo of each joint is the 2nd-order model of eq. 3.9 with K_p = 15 1/s, K_v = 150 1/s
(docs/readings.md §1.2's default), realised in MuJoCo as a PD position actuator with
``kp = J·K_p·K_v`` and ``kv = J·K_v`` where J is the joint's effective inertia (link inertia
at the home configuration plus armature). Its force range is ``± force_margin · J · a_max``:
the torque that accelerates the joint's own inertia at the joint acceleration limit, with a
margin (default 1.5, our choice), so that a plan asking for much more than ``a_max`` saturates
("limited torque conditions", sec. 3.6). Gravity is compensated on top of that range (the
MuJoCo scene routes body gravcomp through the actuators, see ``scenes/dual_arm.xml``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from models import params_dict as pd
from models.errors import InfeasibleError, ParameterError
from models.validate import as_float, finite_array, in_range, non_negative, positive

#: default smallest |sin β| accepted by inverse kinematics; closer is a singularity.
SINGULAR_SIN_BETA = 1e-6


def _pair(name: str, value: Any, unit: str) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a pair (low, high) {unit}, got {value!r}") from None
    lo = as_float(f"{name}[0]", lo, unit)
    hi = as_float(f"{name}[1]", hi, unit)
    if not lo < hi:
        raise ParameterError(f"{name} must have low < high {unit}, got ({lo:g}, {hi:g})")
    return (lo, hi)


@dataclass(frozen=True)
class ArmParams:
    """One planar 2-link arm: geometry, limits, mass model, gearing and servo.

    Attributes:
        name: robot name used in messages (``"A"``, ``"B"``).
        model: mechanism name (``"Performer MK2"``).
        l2, l3: link lengths, m (Table 3.1).
        alpha_range, beta_range: joint limits (low, high), rad (our defaults).
        a_max: joint acceleration limit, rad/s² (Table 3.1's f = 0.3, docs/readings.md §1.2).
        m2, m3: link masses (uniform rods), kg; m_tip: point mass at the tip, kg.
        link_radius: radius of the links' drawn capsules, m (visual and rod inertia).
        rotor_inertia: motor rotor inertia, kg·m² (motor side).
        gear_alpha, gear_beta: gear ratios of joints 2 and 3 (Table C.1: 160, 160).
        encoder_pulses: encoder resolution, pulse/rev (Table C.1: 8192).
        k_p: servo position loop gain, 1/s; k_v: velocity loop gain, 1/s (eq. 3.9).
        force_margin: actuator force range as a multiple of J·a_max, dimensionless (> 1).
        home: tip position in the robot's own frame at the home configuration, m.
        home_elbow: elbow branch of the home configuration, +1 (β > 0) or -1.
    """

    name: str
    model: str
    l2: float
    l3: float
    alpha_range: tuple[float, float] = (-math.pi / 2, math.pi / 2)
    beta_range: tuple[float, float] = (-2.6, 2.6)
    a_max: float = 0.3
    m2: float = 1.0
    m3: float = 0.8
    m_tip: float = 0.2
    link_radius: float = 0.02
    rotor_inertia: float = 2.5e-5
    gear_alpha: float = 160.0
    gear_beta: float = 160.0
    encoder_pulses: int = 8192
    k_p: float = 15.0
    k_v: float = 150.0
    force_margin: float = 1.5
    home: tuple[float, float] = (0.30, 0.20)
    home_elbow: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"arm name must be a non-empty string, got {self.name!r}")
        s = object.__setattr__
        s(self, "l2", positive(f"{self.name}.l2", self.l2, "m"))
        s(self, "l3", positive(f"{self.name}.l3", self.l3, "m"))
        s(self, "alpha_range", _pair(f"{self.name}.alpha_range", self.alpha_range, "rad"))
        s(self, "beta_range", _pair(f"{self.name}.beta_range", self.beta_range, "rad"))
        s(self, "a_max", positive(f"{self.name}.a_max", self.a_max, "rad/s²"))
        for k in ("m2", "m3"):
            s(self, k, positive(f"{self.name}.{k}", getattr(self, k), "kg"))
        s(self, "m_tip", non_negative(f"{self.name}.m_tip", self.m_tip, "kg"))
        s(self, "link_radius", positive(f"{self.name}.link_radius", self.link_radius, "m"))
        s(self, "rotor_inertia", non_negative(f"{self.name}.rotor_inertia",
                                              self.rotor_inertia, "kg·m²"))
        for k in ("gear_alpha", "gear_beta"):
            s(self, k, positive(f"{self.name}.{k}", getattr(self, k)))
        s(self, "encoder_pulses", int(positive(f"{self.name}.encoder_pulses",
                                               self.encoder_pulses, "pulse/rev")))
        s(self, "k_p", positive(f"{self.name}.k_p", self.k_p, "1/s"))
        s(self, "k_v", positive(f"{self.name}.k_v", self.k_v, "1/s"))
        s(self, "force_margin", in_range(f"{self.name}.force_margin", self.force_margin,
                                         1.0, 100.0))
        s(self, "home", _point(f"{self.name}.home", self.home))
        if self.home_elbow not in (1, -1):
            raise ParameterError(f"{self.name}.home_elbow must be +1 or -1, got {self.home_elbow!r}")
        self.ik(*self.home, elbow=self.home_elbow)  # home must be reachable and within limits

    # ------------------------------------------------------------ kinematics
    @property
    def reach(self) -> float:
        """Outer radius of the workspace, m."""
        return self.l2 + self.l3

    @property
    def inner_reach(self) -> float:
        """Inner radius of the workspace, m."""
        return abs(self.l2 - self.l3)

    def fk(self, alpha: Any, beta: Any) -> tuple[np.ndarray, np.ndarray]:  # eq. 3.12
        """Tip position in the robot's frame; alpha, beta broadcastable arrays, rad → (x, y) m."""
        a = np.asarray(alpha, dtype=float)
        ab = a + np.asarray(beta, dtype=float)
        return (self.l2 * np.sin(a) + self.l3 * np.sin(ab),
                self.l2 * np.cos(a) + self.l3 * np.cos(ab))

    def jacobian(self, alpha: Any, beta: Any) -> np.ndarray:
        """d(x, y)/d(α, β), shape ``broadcast(alpha, beta).shape + (2, 2)``, m/rad.

        ``J[..., i, j] = d p_i / d q_j`` with p = (x, y), q = (α, β); det J = −l2 l3 sin β.
        """
        a = np.asarray(alpha, dtype=float)
        ab = a + np.asarray(beta, dtype=float)
        a, ab = np.broadcast_arrays(a, ab)
        j = np.empty(a.shape + (2, 2))
        j[..., 0, 0] = self.l2 * np.cos(a) + self.l3 * np.cos(ab)
        j[..., 0, 1] = self.l3 * np.cos(ab)
        j[..., 1, 0] = -self.l2 * np.sin(a) - self.l3 * np.sin(ab)
        j[..., 1, 1] = -self.l3 * np.sin(ab)
        return j

    def ik(self, x: Any, y: Any, elbow: int = 1, singular_tol: float = SINGULAR_SIN_BETA,
           check_limits: bool = True) -> tuple[np.ndarray, np.ndarray]:  # eq. 3.14
        """Joint angles (α, β) in rad reaching the robot-frame point(s) (x, y) in m.

        Closed form (eq. 3.14 written with atan2 so it holds in every quadrant):
        ``cos β = (x² + y² − l2² − l3²)/(2 l2 l3)``, ``β = elbow·acos(cos β)``,
        ``α = atan2(x, y) − atan2(l3 sin β, l2 + l3 cos β)`` wrapped to (−π, π].

        Raises:
            ParameterError: elbow not ±1, or non-finite input.
            InfeasibleError: a point out of reach, within ``singular_tol`` of a singularity
                (|sin β| < singular_tol), or (``check_limits``) outside the joint limits;
                the message names the robot, the point, the sample and the reason.
        """
        if elbow not in (1, -1):
            raise ParameterError(f"{self.name}: elbow must be +1 (β > 0) or -1 (β < 0), got {elbow!r}")
        xa = finite_array(f"{self.name}: x", x, "m")
        ya = finite_array(f"{self.name}: y", y, "m")
        xa, ya = np.broadcast_arrays(xa, ya)
        r2 = xa * xa + ya * ya
        c = (r2 - self.l2 ** 2 - self.l3 ** 2) / (2.0 * self.l2 * self.l3)
        far = np.abs(c) > 1.0
        if far.any():
            k = _first(far)
            r = math.sqrt(float(r2.flat[k]))
            why = (f"farther than the reach l2 + l3 = {self.reach:g} m" if c.flat[k] > 0 else
                   f"nearer the base than |l2 − l3| = {self.inner_reach:g} m")
            raise InfeasibleError(
                f"robot {self.name} ({self.model}) cannot reach point "
                f"({xa.flat[k]:.6g}, {ya.flat[k]:.6g}) m{_at(far, k)}: it is {r:.6g} m from the "
                f"base, {why}")
        sb = np.sqrt(np.maximum(0.0, 1.0 - c * c))
        sing = sb < singular_tol
        if sing.any():
            k = _first(sing)
            raise InfeasibleError(
                f"robot {self.name} ({self.model}) point ({xa.flat[k]:.6g}, {ya.flat[k]:.6g}) m"
                f"{_at(sing, k)} is at a singularity (arm stretched or folded, |sin β| = "
                f"{sb.flat[k]:.3g} < {singular_tol:g}): the elbow branch is undefined there")
        beta = elbow * np.arccos(np.clip(c, -1.0, 1.0))
        alpha = np.arctan2(xa, ya) - np.arctan2(self.l3 * np.sin(beta),
                                                self.l2 + self.l3 * np.cos(beta))
        alpha = np.where(alpha > math.pi, alpha - 2 * math.pi,
                         np.where(alpha <= -math.pi, alpha + 2 * math.pi, alpha))
        if check_limits:
            self.check_limits(alpha, beta, points=(xa, ya))
        return alpha, beta

    def ik1(self, x: float, y: float, elbow: int = 1,
            singular_tol: float = SINGULAR_SIN_BETA) -> tuple[float, float]:
        """Scalar fast path of :meth:`ik` (same formulas and errors, no joint-limit check).

        For planners that call inverse kinematics thousands of times per plan.
        """
        l2, l3 = self.l2, self.l3
        c = (x * x + y * y - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        if not (-1.0 <= c <= 1.0) or (1.0 - c * c) < singular_tol * singular_tol:
            self.ik(x, y, elbow=elbow, singular_tol=singular_tol, check_limits=False)
            raise InfeasibleError(  # pragma: no cover - ik raised above
                f"robot {self.name} cannot reach ({x:g}, {y:g}) m")
        sb = elbow * math.sqrt(1.0 - c * c)
        alpha = math.atan2(x, y) - math.atan2(l3 * sb, l2 + l3 * c)
        if alpha > math.pi:
            alpha -= 2 * math.pi
        elif alpha <= -math.pi:
            alpha += 2 * math.pi
        return alpha, math.atan2(sb, c)

    def path_derivatives(self, alpha: Any, beta: Any, dp: Any, ddp: Any
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Joint-path derivatives along a tip path p(s): q' = J⁻¹ p', q'' = J⁻¹ (p'' − J' q').

        Args:
            alpha, beta: joint angles on the path, shape (N,), rad.
            dp, ddp: dp/ds and d²p/ds² in the robot's frame, shape (N, 2) (1 and 1/m for an
                arc-length parameter).
        Returns:
            (dq/ds shape (N, 2) rad/m, d²q/ds² shape (N, 2) rad/m²).
        Raises InfeasibleError at a singular configuration (|sin β| < SINGULAR_SIN_BETA).
        """
        a = np.atleast_1d(np.asarray(alpha, float))
        b = np.atleast_1d(np.asarray(beta, float))
        dp = np.asarray(dp, float).reshape(-1, 2)
        ddp = np.asarray(ddp, float).reshape(-1, 2)
        if np.any(np.abs(np.sin(b)) < SINGULAR_SIN_BETA):
            k = int(np.argmax(np.abs(np.sin(b)) < SINGULAR_SIN_BETA))
            raise InfeasibleError(f"robot {self.name}: singular configuration at sample {k} "
                                  f"(β = {b[k]:.6g} rad), the joint path has no derivative")
        j = self.jacobian(a, b)
        dq = np.linalg.solve(j, dp[..., None])[..., 0]
        ab = a + b
        w = dq[:, 0] + dq[:, 1]
        jd = np.empty_like(j)
        jd[:, 0, 0] = -self.l2 * np.sin(a) * dq[:, 0] - self.l3 * np.sin(ab) * w
        jd[:, 0, 1] = -self.l3 * np.sin(ab) * w
        jd[:, 1, 0] = -self.l2 * np.cos(a) * dq[:, 0] - self.l3 * np.cos(ab) * w
        jd[:, 1, 1] = -self.l3 * np.cos(ab) * w
        rhs = ddp - np.einsum("nij,nj->ni", jd, dq)
        ddq = np.linalg.solve(j, rhs[..., None])[..., 0]
        return dq, ddq

    def check_limits(self, alpha: Any, beta: Any,
                     points: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Raise InfeasibleError naming the first sample whose α or β is outside its range."""
        a, b = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(beta, float))
        for nm, q, (lo, hi) in (("alpha", a, self.alpha_range), ("beta", b, self.beta_range)):
            bad = (q < lo) | (q > hi)
            if bad.any():
                k = _first(bad)
                where = ""
                if points is not None:
                    where = f" for point ({points[0].flat[k]:.6g}, {points[1].flat[k]:.6g}) m"
                raise InfeasibleError(
                    f"robot {self.name} ({self.model}) joint {nm} = {q.flat[k]:.6g} rad{where}"
                    f"{_at(bad, k)} is outside its limits [{lo:g}, {hi:g}] rad")

    # ------------------------------------------------------- mass and servo
    @property
    def armature(self) -> tuple[float, float]:
        """Reflected rotor inertia (rotor_inertia · gear²) of (α, β), kg·m²."""
        return (self.rotor_inertia * self.gear_alpha ** 2, self.rotor_inertia * self.gear_beta ** 2)

    @property
    def counts_per_rad(self) -> tuple[float, float]:  # eq. C.1
        """Encoder conversion factor CF = N·N_i/(2π) of (α, β), pulse/rad."""
        return (self.encoder_pulses * self.gear_alpha / (2 * math.pi),
                self.encoder_pulses * self.gear_beta / (2 * math.pi))

    def link_inertia(self) -> dict[str, tuple[float, float, float]]:
        """Per link: (mass kg, centre of mass along the link m, inertia about COM kg·m²).

        Uniform rods of length l (I = m l²/12); the tip mass is a point at l3 on link 3.
        """
        return {"link2": (self.m2, self.l2 / 2, self.m2 * self.l2 ** 2 / 12),
                "link3": (self.m3, self.l3 / 2, self.m3 * self.l3 ** 2 / 12),
                "tip": (self.m_tip, self.l3, 0.0)}

    def mass_matrix(self, alpha: Any, beta: Any, armature: bool = True) -> np.ndarray:
        """Joint-space inertia matrix, shape ``broadcast.shape + (2, 2)``, kg·m².

        Planar 2R arm with rods and a tip point mass; β enters through cos β only.
        """
        cb = np.cos(np.asarray(beta, dtype=float) + 0 * np.asarray(alpha, dtype=float))
        l2 = self.l2
        c3 = self.l3 / 2
        i2 = self.m2 * self.l2 ** 2 / 12
        i3 = self.m3 * self.l3 ** 2 / 12
        m22 = i3 + self.m3 * c3 ** 2 + self.m_tip * self.l3 ** 2
        m12 = m22 + (self.m3 * c3 + self.m_tip * self.l3) * l2 * cb
        m11 = (i2 + self.m2 * (l2 / 2) ** 2 + (self.m3 + self.m_tip) * l2 ** 2 + m22
               + 2 * (self.m3 * c3 + self.m_tip * self.l3) * l2 * cb)
        out = np.empty(cb.shape + (2, 2))
        out[..., 0, 0] = m11 + (self.armature[0] if armature else 0.0)
        out[..., 1, 1] = m22 + (self.armature[1] if armature else 0.0)
        out[..., 0, 1] = m12
        out[..., 1, 0] = m12
        return out

    def home_configuration(self) -> tuple[float, float]:
        """(α, β) at the home tip position, rad."""
        a, b = self.ik(*self.home, elbow=self.home_elbow)
        return (float(a), float(b))

    @property
    def effective_inertia(self) -> tuple[float, float]:
        """J of (α, β): diagonal of the mass matrix at home, incl. armature, kg·m²."""
        m = self.mass_matrix(*self.home_configuration())
        return (float(m[0, 0]), float(m[1, 1]))

    @property
    def servo_kp(self) -> tuple[float, float]:
        """PD position gain kp = J·K_p·K_v of (α, β), N·m/rad."""
        return tuple(j * self.k_p * self.k_v for j in self.effective_inertia)  # type: ignore

    @property
    def servo_kv(self) -> tuple[float, float]:
        """PD velocity gain kv = J·K_v of (α, β), N·m·s/rad."""
        return tuple(j * self.k_v for j in self.effective_inertia)  # type: ignore

    @property
    def force_limit(self) -> tuple[float, float]:
        """Actuator force range half-width force_margin·J·a_max of (α, β), N·m."""
        return tuple(self.force_margin * j * self.a_max for j in self.effective_inertia)  # type: ignore

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready (for plan.json), then the derived servo figures."""
        d = dataclasses.asdict(self)
        d.update(self._derived())
        return d

    def _derived(self) -> dict[str, Any]:
        """The figures :meth:`as_dict` adds to the fields (read back only as a check)."""
        return {"armature": list(self.armature),
                "effective_inertia": list(self.effective_inertia),
                "servo_kp": list(self.servo_kp), "servo_kv": list(self.servo_kv),
                "force_limit": list(self.force_limit)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        Every field is required: each one changes the geometry, the inertia or the servo, so
        a default would replay another arm. The derived figures (``armature``,
        ``effective_inertia``, ``servo_kp``, ``servo_kv``, ``force_limit``) may be absent;
        when present they must agree with the fields. Unknown keys, wrong types, values out
        of range and an unreachable ``home`` raise :class:`ParameterError` naming the key
        (rules: :mod:`models.params_dict`).
        """
        arm = cls._read(d, cls.__name__, "")
        pd.check_derived(cls.__name__, "", d, arm._derived())
        return arm

    @classmethod
    def _read(cls, d: Any, owner: str, prefix: str) -> Self:
        """The arm at key path ``prefix`` of ``owner``'s dict (derived figures not checked)."""
        d = pd.mapping(owner, prefix.rstrip("."), d, "ArmParams")
        names = pd.field_names(cls)
        pd.check_keys(owner, prefix, d, names, _ARM_DERIVED)
        return pd.build(owner, cls, pd.field_kwargs(cls, owner, prefix, d, names),
                        infeasible=f"{prefix}home, {prefix}home_elbow")


#: the keys :meth:`ArmParams.as_dict` adds to the fields.
_ARM_DERIVED = ("armature", "effective_inertia", "servo_kp", "servo_kv", "force_limit")


def performer_mk2(name: str = "A", **overrides: Any) -> ArmParams:
    """Robot A, Performer MK2 (holds the tool): l2 = 0.27 m, l3 = 0.23 m (Table 3.1)."""
    kw: dict[str, Any] = dict(name=name, model="Performer MK2", l2=0.27, l3=0.23,
                              m2=1.2, m3=0.9, m_tip=0.1)
    kw.update(overrides)
    return ArmParams(**kw)


def performer_mk3(name: str = "B", **overrides: Any) -> ArmParams:
    """Robot B, Performer MK3 (holds the workpiece): l2 = 0.25 m, l3 = 0.215 m (Table 3.1)."""
    kw: dict[str, Any] = dict(name=name, model="Performer MK3", l2=0.25, l3=0.215,
                              m2=1.0, m3=0.8, m_tip=0.3)
    kw.update(overrides)
    return ArmParams(**kw)


@dataclass(frozen=True)
class DualArmParams:
    """The two-arm rig: A (MK2, tool) at the origin, B (MK3, workpiece) at (x_bo, 0), turned.

    Attributes:
        a, b: the two arms (their ``home`` is set from ``start``).
        x_bo: X of B's base in the global frame, m (default 0.6).
        start: global point where both end effectors coincide at t = 0, m (0.30, 0.20).
        elbow_a, elbow_b: elbow branches (+1: β > 0, the thesis's start).
    """

    a: ArmParams = field(default_factory=performer_mk2)
    b: ArmParams = field(default_factory=performer_mk3)
    x_bo: float = 0.6
    start: tuple[float, float] = (0.30, 0.20)
    elbow_a: int = 1
    elbow_b: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.a, ArmParams) or not isinstance(self.b, ArmParams):
            raise ParameterError("DualArmParams.a and .b must be ArmParams")
        s = object.__setattr__
        s(self, "x_bo", positive("x_bo", self.x_bo, "m"))
        s(self, "start", _point("start", self.start))
        for nm in ("elbow_a", "elbow_b"):
            if getattr(self, nm) not in (1, -1):
                raise ParameterError(f"{nm} must be +1 or -1, got {getattr(self, nm)!r}")
        for robot, elbow in (("A", self.elbow_a), ("B", self.elbow_b)):
            arm = self.arm(robot)
            x, y = self.to_local(robot, *self.start)
            home = (float(x), float(y))
            if arm.home != home or arm.home_elbow != elbow:
                arm = dataclasses.replace(arm, home=home, home_elbow=elbow)
                s(self, "a" if robot == "A" else "b", arm)

    def arm(self, robot: str) -> ArmParams:
        """``"A"`` or ``"B"`` → its ArmParams."""
        if robot == "A":
            return self.a
        if robot == "B":
            return self.b
        raise ParameterError(f"robot must be 'A' or 'B', got {robot!r}")

    def elbow(self, robot: str) -> int:
        self.arm(robot)
        return self.elbow_a if robot == "A" else self.elbow_b

    # --------------------------------------------------------------- frames
    def to_global(self, robot: str, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:  # eq. 3.1
        """Robot-frame point(s) → global (X, Y), m."""
        self.arm(robot)
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if robot == "A":
            return x + 0.0, y + 0.0
        return self.x_bo - x, y + 0.0

    def to_local(self, robot: str, X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:  # eq. 3.1
        """Global point(s) (X, Y) → robot-frame (x, y), m (the inverse of :meth:`to_global`)."""
        self.arm(robot)
        X = np.asarray(X, dtype=float)
        Y = np.asarray(Y, dtype=float)
        if robot == "A":
            return X + 0.0, Y + 0.0
        return self.x_bo - X, Y + 0.0

    def to_global_velocity(self, robot: str, vx: Any, vy: Any) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame vector(s) → global frame (B's x axis is mirrored)."""
        self.arm(robot)
        vx = np.asarray(vx, dtype=float)
        return (vx + 0.0 if robot == "A" else -vx), np.asarray(vy, dtype=float) + 0.0

    def fk_global(self, robot: str, alpha: Any, beta: Any) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles of ``robot`` → its tip in the global frame (X, Y), m."""
        return self.to_global(robot, *self.arm(robot).fk(alpha, beta))

    def ik_global(self, robot: str, X: Any, Y: Any, **kw: Any) -> tuple[np.ndarray, np.ndarray]:
        """Global tip point(s) → (α, β) of ``robot`` on its elbow branch (see ArmParams.ik)."""
        return self.arm(robot).ik(*self.to_local(robot, X, Y), elbow=self.elbow(robot), **kw)

    def start_configuration(self) -> dict[str, float]:
        """Joint angles at the start point: ``{"A.alpha", "A.beta", "B.alpha", "B.beta"}``, rad."""
        out: dict[str, float] = {}
        for robot in ("A", "B"):
            a, b = self.ik_global(robot, *self.start)
            out[f"{robot}.alpha"] = float(a)
            out[f"{robot}.beta"] = float(b)
        return out

    def relative(self, qa: tuple[Any, Any], qb: tuple[Any, Any]) -> tuple[np.ndarray, np.ndarray]:
        """P_A − P_B in the global frame (eq. 3.2), m, from (α, β) of A and of B."""
        xa, ya = self.fk_global("A", *qa)
        xb, yb = self.fk_global("B", *qb)
        return xa - xb, ya - yb

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready, incl. the axis signs of each robot's frame."""
        return {"A": self.a.as_dict(), "B": self.b.as_dict(), "x_bo": self.x_bo,
                "start": list(self.start), "elbow_a": self.elbow_a, "elbow_b": self.elbow_b,
                **self._derived()}

    def _derived(self) -> dict[str, Any]:
        """The frame figures :meth:`as_dict` adds (read back only as a check)."""
        return {"base_A": [0.0, 0.0], "base_B": [self.x_bo, 0.0],
                "axis_signs_A": [1, 1], "axis_signs_B": [-1, 1]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        ``"A"`` and ``"B"`` are read as by :meth:`ArmParams.from_dict` (messages name
        ``A.l2``, …). Every field is required, the arms' ``home`` and ``home_elbow`` too: the
        constructor derives them from ``start``, ``x_bo`` and the elbows, and a dict whose
        ``home`` disagrees with those is refused rather than silently moved. The frame
        figures (``base_A``, ``base_B``, ``axis_signs_A``, ``axis_signs_B``) may be absent;
        when present they must agree. Errors are :class:`ParameterError` naming the key
        (rules: :mod:`models.params_dict`).
        """
        owner = cls.__name__
        d = pd.mapping(owner, "", d, "two-arm rig")
        own = ["x_bo", "start", "elbow_a", "elbow_b"]
        pd.check_keys(owner, "", d, ["A", "B", *own], _DUAL_ARM_DERIVED)
        a = ArmParams._read(d["A"], owner, "A.")
        b = ArmParams._read(d["B"], owner, "B.")
        rig = pd.build(owner, cls, {"a": a, "b": b, **pd.field_kwargs(cls, owner, "", d, own)},
                       infeasible="start")
        pd.check_derived(owner, "", d, rig._derived())
        for key, arm in (("A", rig.a), ("B", rig.b)):
            # home first: the arm's servo figures are computed at its home
            pd.check_derived(owner, f"{key}.", d[key],
                             {"home": list(arm.home), "home_elbow": arm.home_elbow},
                             source="start, x_bo and the elbows")
            pd.check_derived(owner, f"{key}.", d[key], arm._derived())
        return rig


#: the keys :meth:`DualArmParams.as_dict` adds to the fields.
_DUAL_ARM_DERIVED = ("base_A", "base_B", "axis_signs_A", "axis_signs_B")


def _point(name: str, value: Any) -> tuple[float, float]:
    try:
        x, y = value
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a point (x, y) m, got {value!r}") from None
    return (as_float(f"{name}[0]", x, "m"), as_float(f"{name}[1]", y, "m"))


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask.ravel())[0])


def _at(mask: np.ndarray, k: int) -> str:
    return f" (sample {k})" if mask.size > 1 else ""
