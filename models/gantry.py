"""XY gantries (thesis ch. 4): parameters of one Cartesian robot and of the two-gantry rig.

Each gantry has two prismatic axes: ``x`` (a carriage that carries the whole ``y`` stage) and
``y`` (the stage carrying the tool or the workpiece plate). Kinematics are linear
(sec. 4.1.2); the only thing to get right is the frames:

- Robot A's frame is the global frame shifted to its base ``(OX_A, OY_A)``:
  ``X = OX_A + x^A``, ``Y = OY_A + y^A``  (eq. 4.1).
- Robot B faces A: its x axis is mirrored, ``X = OX_B − x^B``, ``Y = OY_B + y^B``
  (eq. 4.6; eq. 4.2 prints B unmirrored, docs/readings.md §1.3 follows 4.6). ``x_sign`` carries this.
- The cooperative (relative) position is ``P_A − P_B`` in the global frame (eq. 4.5), zero
  at the start where both end effectors coincide (the point ``start`` of
  :class:`DualGantryParams`).

Dynamic parameters (not in the thesis, our stated defaults): the x axis moves ``mass_x`` kg
(its carriage plus the whole y stage), the y axis moves ``mass_y`` kg. Each axis' servo is
the 2nd-order model of eq. D.2 (eq. 3.9) with K_p = 15 1/s, K_v = 150 1/s as for the arms,
realised in MuJoCo as a PD position actuator with ``kp = m·K_p·K_v`` (N/m) and
``kv = m·K_v`` (N·s/m), so that ``m q̈ = kp (u − q) − kv q̇`` is exactly that transfer function.
Each actuator's force range is ``± force_margin · m · a_max`` (default margin 2, our choice):
a plan that asks for much more than ``a_max`` saturates. ``a_max`` is the acceleration limit
that applies to each axis of the robot (eq. 4.13), m/s² (docs/readings.md §1.3: 1.0 for the S-locus,
0.5 for the V-locus).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from models import params_dict as pd
from models.errors import ParameterError
from models.validate import as_float, in_range, positive

AXES = ("x", "y")


def _pair(name: str, value: Any, unit: str, ordered: bool = False) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a pair of numbers {unit}, got {value!r}") from None
    a = as_float(f"{name}[0]", a, unit)
    b = as_float(f"{name}[1]", b, unit)
    if ordered and not a < b:
        raise ParameterError(f"{name} must have low < high {unit}, got ({a:g}, {b:g})")
    return (a, b)


@dataclass(frozen=True)
class GantryParams:
    """One XY gantry: masses, servo, force range, acceleration limit, travel, frame.

    Attributes:
        name: robot name in messages and MuJoCo prefixes (``"A"``, ``"B"``).
        mass_x: mass moved by the x axis (x carriage + y stage + payload), kg.
        mass_y: mass moved by the y axis (y stage + tool or plate), kg; < mass_x.
        a_max: acceleration limit of each axis, m/s² (eq. 4.13).
        k_p: servo position loop gain, 1/s; k_v: velocity loop gain, 1/s (eq. D.2).
        force_margin: force range as a multiple of m·a_max, dimensionless, in [1, 100].
        x_range, y_range: joint travel (low, high), m.
        x_sign: +1 (A) or −1 (B, mirrored x axis, eq. 4.6).
        base: the robot's origin (OX, OY) in the global frame, m.
    """

    name: str = "A"
    mass_x: float = 8.0
    mass_y: float = 3.0
    a_max: float = 1.0
    k_p: float = 15.0
    k_v: float = 150.0
    force_margin: float = 2.0
    x_range: tuple[float, float] = (0.0, 0.4)
    y_range: tuple[float, float] = (0.0, 0.4)
    x_sign: int = 1
    base: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"gantry name must be a non-empty string, got {self.name!r}")
        n = self.name
        s = object.__setattr__
        s(self, "mass_x", positive(f"{n}.mass_x", self.mass_x, "kg"))
        s(self, "mass_y", positive(f"{n}.mass_y", self.mass_y, "kg"))
        if not self.mass_y < self.mass_x:
            raise ParameterError(f"{n}.mass_y must be < {n}.mass_x (the x axis carries the y "
                                 f"stage), got {self.mass_y:g} kg >= {self.mass_x:g} kg")
        s(self, "a_max", positive(f"{n}.a_max", self.a_max, "m/s²"))
        s(self, "k_p", positive(f"{n}.k_p", self.k_p, "1/s"))
        s(self, "k_v", positive(f"{n}.k_v", self.k_v, "1/s"))
        s(self, "force_margin", in_range(f"{n}.force_margin", self.force_margin, 1.0, 100.0))
        s(self, "x_range", _pair(f"{n}.x_range", self.x_range, "m", ordered=True))
        s(self, "y_range", _pair(f"{n}.y_range", self.y_range, "m", ordered=True))
        if self.x_sign not in (1, -1) or isinstance(self.x_sign, bool):
            raise ParameterError(f"{n}.x_sign must be +1 or -1, got {self.x_sign!r}")
        s(self, "base", _pair(f"{n}.base", self.base, "m"))

    # -------------------------------------------------------------- servo
    def mass(self, axis: str) -> float:
        """Mass moved by ``axis`` (``"x"`` or ``"y"``), kg."""
        if axis == "x":
            return self.mass_x
        if axis == "y":
            return self.mass_y
        raise ParameterError(f"gantry axis must be 'x' or 'y', got {axis!r}")

    def servo_kp(self, axis: str) -> float:
        """PD position gain kp = m·K_p·K_v of ``axis``, N/m."""
        return self.mass(axis) * self.k_p * self.k_v

    def servo_kv(self, axis: str) -> float:
        """PD velocity gain kv = m·K_v of ``axis``, N·s/m."""
        return self.mass(axis) * self.k_v

    def force_limit(self, axis: str) -> float:
        """Actuator force range half-width force_margin·m·a_max of ``axis``, N."""
        return self.force_margin * self.mass(axis) * self.a_max

    def joint_range(self, axis: str) -> tuple[float, float]:
        """Travel (low, high) of ``axis``, m."""
        self.mass(axis)
        return self.x_range if axis == "x" else self.y_range

    # -------------------------------------------------------------- frames
    def to_global(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:  # eqs 4.1, 4.6
        """Joint positions → end-effector point in the global frame (X, Y), m."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return self.base[0] + self.x_sign * x, self.base[1] + y

    def to_local(self, X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Global point(s) → joint positions (x, y), m (inverse of :meth:`to_global`)."""
        X = np.asarray(X, dtype=float)
        Y = np.asarray(Y, dtype=float)
        return self.x_sign * (X - self.base[0]), Y - self.base[1]

    def as_dict(self) -> dict[str, Any]:
        """Every parameter and the derived servo figures, JSON-ready."""
        d = dataclasses.asdict(self)
        d.update(self._derived())
        return d

    def _derived(self) -> dict[str, Any]:
        """The figures :meth:`as_dict` adds to the fields (read back only as a check)."""
        d: dict[str, Any] = {}
        for ax in AXES:
            d[f"servo_kp_{ax}"] = self.servo_kp(ax)
            d[f"servo_kv_{ax}"] = self.servo_kv(ax)
            d[f"force_limit_{ax}"] = self.force_limit(ax)
        d["axis_signs"] = [self.x_sign, 1]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        Every field is required, ``name`` too (its default ``"A"`` would turn robot B into
        a second A). The derived figures (``servo_kp_x`` … ``force_limit_y``,
        ``axis_signs``) may be absent; when present they must agree with the fields.
        Unknown keys, wrong types and values out of range raise :class:`ParameterError`
        naming the key (rules: :mod:`models.params_dict`).
        """
        return cls._read(d, cls.__name__, "")

    @classmethod
    def _read(cls, d: Any, owner: str, prefix: str) -> Self:
        """The gantry at key path ``prefix`` of ``owner``'s dict."""
        d = pd.mapping(owner, prefix.rstrip("."), d, "GantryParams")
        names = pd.field_names(cls)
        pd.check_keys(owner, prefix, d, names, _GANTRY_DERIVED)
        g = pd.build(owner, cls, pd.field_kwargs(cls, owner, prefix, d, names))
        pd.check_derived(owner, prefix, d, g._derived())
        return g


#: the keys :meth:`GantryParams.as_dict` adds to the fields.
_GANTRY_DERIVED = tuple(f"{fig}_{ax}" for ax in AXES
                        for fig in ("servo_kp", "servo_kv", "force_limit")) + ("axis_signs",)


def gantry_a(**overrides: Any) -> GantryParams:
    """Robot A (holds the tool) at the global origin, x not mirrored."""
    kw: dict[str, Any] = dict(name="A", mass_x=8.0, mass_y=3.0, x_sign=1, base=(0.0, 0.0))
    kw.update(overrides)
    return GantryParams(**kw)


def gantry_b(base_x: float = 0.4, **overrides: Any) -> GantryParams:
    """Robot B (holds the workpiece plate) at (base_x, 0), x mirrored (eq. 4.6)."""
    kw: dict[str, Any] = dict(name="B", mass_x=10.0, mass_y=4.0, x_sign=-1, base=(base_x, 0.0))
    kw.update(overrides)
    return GantryParams(**kw)


@dataclass(frozen=True)
class DualGantryParams:
    """The two-gantry rig.

    Attributes:
        a, b: the two gantries; ``a.x_sign`` must be +1 and ``b.x_sign`` −1 (eq. 4.6).
        start: global point where both end effectors coincide at t = 0, m (default
            (0.2, 0.2): mid-travel of both robots with the default bases).
        ts: sampling time (= segmentation time T of the thesis), s (default 2 ms, Table 4.2;
            docs/readings.md reads Table 4.1's "21 ms" as 2 ms).
    """

    a: GantryParams = field(default_factory=gantry_a)
    b: GantryParams = field(default_factory=gantry_b)
    start: tuple[float, float] = (0.2, 0.2)
    ts: float = 0.002

    def __post_init__(self) -> None:
        if not isinstance(self.a, GantryParams) or not isinstance(self.b, GantryParams):
            raise ParameterError("DualGantryParams.a and .b must be GantryParams")
        if self.a.name != "A" or self.b.name != "B":
            raise ParameterError(f"the gantries must be named 'A' and 'B', got "
                                 f"{self.a.name!r}, {self.b.name!r}")
        if self.a.x_sign != 1 or self.b.x_sign != -1:
            raise ParameterError("robot A's x axis must have x_sign +1 and robot B's −1 "
                                 f"(eq. 4.6), got {self.a.x_sign}, {self.b.x_sign}")
        object.__setattr__(self, "start", _pair("start", self.start, "m"))
        object.__setattr__(self, "ts", in_range("ts", self.ts, 1e-5, 0.1, "s"))
        for g in (self.a, self.b):
            x, y = g.to_local(*self.start)
            for ax, v in (("x", float(x)), ("y", float(y))):
                lo, hi = g.joint_range(ax)
                if not lo <= v <= hi:
                    raise ParameterError(
                        f"start {self.start} m puts {g.name}.{ax} at {v:g} m, outside its "
                        f"travel [{lo:g}, {hi:g}] m")

    @property
    def base_offset_b(self) -> float:
        """X of B's base in the global frame, m."""
        return self.b.base[0]

    def robot(self, name: str) -> GantryParams:
        """``"A"`` or ``"B"`` → its GantryParams."""
        if name == "A":
            return self.a
        if name == "B":
            return self.b
        raise ParameterError(f"robot must be 'A' or 'B', got {name!r}")

    def start_joints(self) -> dict[str, float]:
        """Joint positions at the start: ``{"A.x", "A.y", "B.x", "B.y"}``, m."""
        out = {}
        for g in (self.a, self.b):
            x, y = g.to_local(*self.start)
            out[f"{g.name}.x"] = float(x)
            out[f"{g.name}.y"] = float(y)
        return out

    def with_limits(self, a_max_a: float, a_max_b: float | None = None) -> "DualGantryParams":
        """The same rig with A's (and B's; default: A's) per-axis acceleration limit, m/s²."""
        a_max_b = a_max_a if a_max_b is None else a_max_b
        return dataclasses.replace(self, a=dataclasses.replace(self.a, a_max=a_max_a),
                                   b=dataclasses.replace(self.b, a_max=a_max_b))

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready, incl. base positions and axis signs (docs/readings.md §3)."""
        return {"A": self.a.as_dict(), "B": self.b.as_dict(), "start": list(self.start),
                "ts": self.ts, **self._derived()}

    def _derived(self) -> dict[str, Any]:
        """The frame figures :meth:`as_dict` adds (copies of the gantries' own fields)."""
        return {"base_A": list(self.a.base), "base_B": list(self.b.base),
                "axis_signs_A": [self.a.x_sign, 1], "axis_signs_B": [self.b.x_sign, 1]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        ``"A"`` and ``"B"`` are read as by :meth:`GantryParams.from_dict` (messages name
        ``A.mass_x``, …). Every field is required, ``ts`` too (a plan's samples are ``ts``
        apart, so a default would replay them at another rate). The frame figures
        (``base_A``, ``base_B``, ``axis_signs_A``, ``axis_signs_B``) may be absent; when
        present they must agree with the gantries'. Errors are :class:`ParameterError`
        naming the key (rules: :mod:`models.params_dict`).
        """
        owner = cls.__name__
        d = pd.mapping(owner, "", d, "two-gantry rig")
        own = ["start", "ts"]
        pd.check_keys(owner, "", d, ["A", "B", *own],
                      ("base_A", "base_B", "axis_signs_A", "axis_signs_B"))
        a = GantryParams._read(d["A"], owner, "A.")
        b = GantryParams._read(d["B"], owner, "B.")
        rig = pd.build(owner, cls, {"a": a, "b": b, **pd.field_kwargs(cls, owner, "", d, own)})
        pd.check_derived(owner, "", d, rig._derived())
        return rig
