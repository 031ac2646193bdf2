"""The trapezoidal minimum-time move (thesis eqs. 2.1–2.5).

Rest to rest from ``q0`` to ``q1`` under |ṙ| ≤ v_max (eq. 2.2) and |r̈| ≤ a_max (eq. 2.1):
full acceleration, cruise at v_max, full deceleration (eq. 2.3); when the distance is too
short to reach v_max the cruise vanishes and the profile is triangular. This bang-(coast)-bang
profile is the minimum-time one for a double integrator under these bounds.

Eq. 2.4 prints the accelerating branch as r_i + ṙ(t−t_i) + A(t−t_i)²; the kinematics of
constant acceleration is r_i + ṙ(t−t_i) + ½A(t−t_i)², which is what is used here.

Sampling (eq. 2.5): the continuous profile, with its exact (not rounded) duration, is
evaluated at t = iT for i = 0 … N with N = ⌈duration/T⌉; the last sample is the final
position. Because every sample is a sample of the continuous profile, first differences/T never
exceed v_max and second differences/T² never exceed a_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.errors import ParameterError
from models.validate import as_float, positive
from planners.plan import check_sample_count


@dataclass(frozen=True)
class TrapezoidProfile:
    """A rest-to-rest trapezoidal (or triangular) move.

    Attributes:
        q0, q1: start and end position, rad (or m).
        v_max: velocity limit, rad/s. a_max: acceleration limit, rad/s².
        t_acc: duration of the acceleration (and of the deceleration) phase, s.
        t_cruise: duration of the cruise phase, s (0 when triangular).
        v_peak: the peak speed reached, rad/s (= v_max unless triangular).
    """

    q0: float
    q1: float
    v_max: float
    a_max: float
    t_acc: float
    t_cruise: float
    v_peak: float

    @property
    def duration(self) -> float:
        """Total move time t_a + t_c + t_d, s."""
        return 2.0 * self.t_acc + self.t_cruise

    @property
    def triangular(self) -> bool:
        return self.t_cruise == 0.0

    @property
    def direction(self) -> float:
        return 1.0 if self.q1 >= self.q0 else -1.0

    def switch_times(self) -> np.ndarray:
        """Instants where the acceleration changes, s: start, end of acceleration, start of
        deceleration (same as the previous when triangular), end."""
        return np.array([0.0, self.t_acc, self.t_acc + self.t_cruise, self.duration])

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """r̈(t), rad/s² (eq. 2.3); zero outside the move."""
        t = np.asarray(t, float)
        a = self.direction * self.a_max
        t1, t2, tf = self.t_acc, self.t_acc + self.t_cruise, self.duration
        return np.where((t >= 0) & (t < t1), a, 0.0) + np.where((t >= t2) & (t < tf), -a, 0.0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """ṙ(t), rad/s."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        s = self.direction
        t1, t2, tf = self.t_acc, self.t_acc + self.t_cruise, self.duration
        v = np.where(t < t1, self.a_max * t,
                     np.where(t < t2, self.v_peak, self.a_max * (tf - t)))
        return s * np.minimum(v, self.v_peak)

    def position(self, t: np.ndarray) -> np.ndarray:
        """r(t), rad (eq. 2.4 with the ½); q0 before the move, q1 after it."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        s, a, v = self.direction, self.a_max, self.v_peak
        t1, t2, tf = self.t_acc, self.t_acc + self.t_cruise, self.duration
        d1 = 0.5 * a * t1**2
        dist = abs(self.q1 - self.q0)
        p = np.where(t < t1, 0.5 * a * t**2,
                     np.where(t < t2, d1 + v * (t - t1), dist - 0.5 * a * (tf - t) ** 2))
        return self.q0 + s * p

    def sample(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """Times t = iT, i = 0..⌈duration/T⌉, and positions there (eq. 2.5)."""
        T = positive("T", T, "s")
        check_sample_count("the move", self.duration, T)
        n = max(1, math.ceil(self.duration / T - 1e-9))
        t = np.arange(n + 1) * T
        r = self.position(t)
        r[-1] = self.q1
        return t, r


def trapezoid(q0: float, q1: float, v_max: float, a_max: float, unit: str = "rad") -> TrapezoidProfile:
    """Plan the minimum-time rest-to-rest move from ``q0`` to ``q1`` (eqs. 2.3–2.4).

    Args:
        q0, q1: start and end position (``unit``).
        v_max: > 0, ``unit``/s. a_max: > 0, ``unit``/s².
    Raises:
        ParameterError: a non-finite or non-positive limit, or q0 == q1 (nothing to plan).
    """
    q0 = as_float("q_from", q0, unit)
    q1 = as_float("q_to", q1, unit)
    v_max = positive("v_max", v_max, f"{unit}/s")
    a_max = positive("a_max", a_max, f"{unit}/s²")
    dist = abs(q1 - q0)
    if dist == 0.0:
        raise ParameterError(f"the move distance is 0 {unit} (q_from = q_to = {q0:g}): nothing to plan")
    if dist >= v_max**2 / a_max:      # v_max is reached: trapezoid
        t_acc = v_max / a_max
        t_cruise = max(0.0, dist / v_max - v_max / a_max)   # never −1e-18 at the boundary
        v_peak = v_max
    else:                              # too short: triangle
        t_acc = math.sqrt(dist / a_max)
        t_cruise = 0.0
        v_peak = a_max * t_acc
    return TrapezoidProfile(q0, q1, v_max, a_max, t_acc, t_cruise, v_peak)
