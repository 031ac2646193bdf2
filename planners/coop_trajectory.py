"""The cooperative specification: a locus travelled with a trapezoidal speed (eqs 3.3–3.6).

The relative motion P_A − P_B (eq. 3.2) must follow a locus (``planners.locus.Locus``,
relative to its start) with the minimum-time speed law under a bounded cooperative speed
``|v^c| ≤ v_max^c`` (eq. 3.5) and a bounded cooperative acceleration ``|a^c| ≤ a_max^c``
(eq. 3.6): the arc length ``s(t)`` is the rest-to-rest trapezoid of eqs 2.3–2.4
(``planners.trapezoid``) from 0 to the locus length, triangular if the locus is too short to
reach v_max^c.

Reading (docs/readings.md §1.2): a_max^c bounds the *tangential* acceleration s̈ only. On a curve the
relative acceleration also has the centripetal part κ ṡ² (0.1225 m/s² on the S at cruise),
which :meth:`CoopTrajectory.acceleration` includes; eq. 3.4's |a^c| is therefore not bounded
by a_max^c on curved pieces.

Sampling: ``position(t)`` etc. accept any time; before 0 the trajectory is at its start, after
its duration at its end (at rest). :meth:`CoopTrajectory.knots` gives the segment knots
``t_i = i·T``, i = 0 … ⌈duration/T⌉, with the last knot at the locus end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.errors import ParameterError
from models.validate import finite_array, positive
from planners.locus import Locus
from planners.trapezoid import TrapezoidProfile, trapezoid

#: docs/readings.md §1.2 defaults: 3.5 rad/s · r_s and 8 rad/s² · r_s with r_s = 0.01 m.
V_MAX_C = 0.035
A_MAX_C = 0.08


@dataclass(frozen=True)
class CoopKnots:
    """The cooperative trajectory at the segment knots.

    Attributes:
        t: knot times i·T, shape (N+1,), s.
        s: arc length at each knot, shape (N+1,), m (the last one is the locus length).
        position: relative position (locus point) at each knot, shape (N+1, 2), m.
        T: segment time, s.
    """

    t: np.ndarray
    s: np.ndarray
    position: np.ndarray
    T: float

    @property
    def n_segments(self) -> int:
        return int(self.t.size - 1)


@dataclass(frozen=True)
class CoopTrajectory:
    """A locus with the trapezoidal cooperative speed law (eqs 3.5, 3.6).

    Attributes:
        locus: the objective locus (relative to its start, m).
        v_max: cooperative speed limit v_max^c, m/s (default 0.035).
        a_max: cooperative (tangential) acceleration limit a_max^c, m/s² (default 0.08).
        profile: the arc-length time law s(t) (computed).
    """

    locus: Locus
    v_max: float = V_MAX_C
    a_max: float = A_MAX_C
    profile: TrapezoidProfile = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.locus, Locus):
            raise ParameterError(f"locus must be a planners.locus.Locus, got {type(self.locus).__name__}")
        object.__setattr__(self, "v_max", positive("v_max^c", self.v_max, "m/s"))
        object.__setattr__(self, "a_max", positive("a_max^c", self.a_max, "m/s²"))
        object.__setattr__(self, "profile",
                           trapezoid(0.0, self.locus.length, self.v_max, self.a_max, unit="m"))

    @property
    def duration(self) -> float:
        """Time to travel the whole locus, s (L/v + v/a when v_max^c is reached)."""
        return self.profile.duration

    @property
    def length(self) -> float:
        return self.locus.length

    def _t(self, t: Any) -> np.ndarray:
        return finite_array("t", t, "s")

    def arc_length(self, t: Any) -> np.ndarray:
        """s(t), m; shape like ``t``; 0 before the start, L after the end."""
        s = self.profile.position(self._t(t))
        return np.clip(s, 0.0, self.locus.length)

    def speed(self, t: Any) -> np.ndarray:
        """ṡ(t) = |v^c| (eq. 3.3), m/s; shape like ``t``."""
        t = self._t(t)
        return np.where((t > 0) & (t < self.duration), self.profile.velocity(t), 0.0)

    def tangential_acceleration(self, t: Any) -> np.ndarray:
        """s̈(t), m/s² (bounded by a_max^c, eq. 3.6); shape like ``t``."""
        return self.profile.acceleration(self._t(t))

    def position(self, t: Any) -> np.ndarray:
        """Relative position [X^in, Y^in] at ``t``, shape ``t.shape + (2,)``, m."""
        return self.locus.point(self.arc_length(t))

    def velocity(self, t: Any) -> np.ndarray:
        """d/dt of :meth:`position`: tangent · ṡ, shape ``t.shape + (2,)``, m/s."""
        s = self.arc_length(t)
        return self.locus.tangent(s) * self.speed(t)[..., None]

    def acceleration(self, t: Any) -> np.ndarray:
        """tangent · s̈ + (d²P/ds²) · ṡ², shape ``t.shape + (2,)``, m/s²."""
        s = self.arc_length(t)
        v = self.speed(t)[..., None]
        return (self.locus.tangent(s) * self.tangential_acceleration(t)[..., None]
                + self.locus.second_derivative(s) * v * v)

    def knots(self, T: float) -> CoopKnots:
        """Segment knots t_i = i·T, i = 0 … ⌈duration/T⌉ (the last one at the locus end)."""
        T = positive("T", T, "s")
        n = max(1, math.ceil(self.duration / T - 1e-9))
        t = np.arange(n + 1) * T
        s = self.arc_length(np.minimum(t, self.duration))
        s[-1] = self.locus.length
        p = self.locus.point(s)
        for a in (t, s, p):
            a.setflags(write=False)
        return CoopKnots(t=t, s=s, position=p, T=T)

    def as_dict(self) -> dict[str, Any]:
        """Parameters for plan.json."""
        return {"locus": self.locus.describe(), "v_max_c": self.v_max, "a_max_c": self.a_max,
                "duration": self.duration, "length": self.locus.length,
                "triangular": self.profile.triangular}

    def scaled(self, factor: float) -> "CoopTrajectory":
        """The same locus with v_max^c and a_max^c both multiplied by ``factor`` (> 0)."""
        factor = positive("factor", factor)
        return CoopTrajectory(self.locus, self.v_max * factor, self.a_max * factor)
