"""Minimum-acceleration quartic interpolation between knots (thesis sec. 3.4.7, eqs 3.17–3.25).

The segment-level planner gives, for every joint, knot positions ``d_i`` at ``t_i = i·T`` and
knot velocities ``v_i`` obtained with Euler's forward formula (eq. 3.11)::

    d_{i+1} = d_i + v_i·T

so the knot-level velocity is piecewise constant and its jump across knot ``i+1`` is the
*apparent numerical acceleration* (eq. 3.20)::

    f_i = (v_{i+1} − v_i) / T

On segment ``i`` (local time τ ∈ [0, T]) each joint follows the quartic (eq. 3.17)
``p(τ) = a0 + a1 τ + a2 τ² + a3 τ³ + α τ⁴`` with ``p(0) = d_i``, ``p'(0) = v_i``,
``p(T) = d_{i+1}``, ``p'(T) = v_{i+1}``. The free coefficient α that minimises the peak
``max |p''(τ)|`` over the segment is α = −f/(2T²) (eq. 3.23); then (eqs 3.24, 3.25)::

    p''(τ) = −3f + 12 f τ/T − 6 f τ²/T²                 (−3f at τ = 0, +3f at τ = T, monotone)
    p(τ)   = d0 + v0 τ − 3fτ²/2 + 2fτ³/T − fτ⁴/(2T²)

What the thesis leaves implicit and this module states:

- The closed form 3.25 fixes ``p(T) − p(0) = v0·T``: it is only valid for knots produced by the
  Euler step 3.11. :func:`interpolate_knots` checks that every segment satisfies it (within
  ``1e-9`` of the segment's span) and refuses other knots with a ParameterError instead of
  silently drawing a curve that misses them.
- The knot velocity at the last knot, ``v_N``, has no following segment in the Euler scheme;
  it is an input (``v_end``, default 0: the joint ends at rest). The velocity at the first
  knot is ``v_0 = (d_1 − d_0)/T`` (Euler), so a trajectory starts at rest exactly when its first
  segment has zero displacement. Resting at both ends is therefore a property of the knots,
  which the two-stage planner arranges (see ``planners.two_stage``).
- Peak sampled acceleration: on segment ``i`` the acceleration runs monotonically from
  ``−3 f_i`` to ``+3 f_i``, so ``max |p''| = 3·max |f_i|`` (attained at the knots); across a knot
  the acceleration jumps from ``+3 f_{i−1}`` to ``−3 f_i``.
- Samples are taken at ``t = j·T_s`` with ``T`` an integer multiple of ``T_s`` (the thesis
  requires it, sec. 3.4.3 i); the sample at each knot belongs to the segment it starts, and the
  last sample is the last knot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from models.errors import ParameterError
from models.validate import as_float, finite_array, positive

#: relative tolerance on "T is an integer multiple of T_s"
_MULTIPLE_TOL = 1e-9


def optimal_quartic_alpha(f: Any, T: float) -> np.ndarray:  # eq. 3.23
    """The fourth-order coefficient that minimises the peak acceleration, α = −f/(2T²).

    Args:
        f: apparent numerical acceleration(s) (eq. 3.20), rad/s², any shape.
        T: segment time, s.
    Returns:
        α, same shape as ``f``, rad/s⁴.
    """
    return -np.asarray(f, dtype=float) / (2.0 * T * T)


def quartic_coefficients(d0: Any, v0: Any, f: Any, T: float) -> np.ndarray:
    """Coefficients (a0, a1, a2, a3, α) of the optimal segment quartic (eqs 3.17, 3.23).

    ``a0 = d0``, ``a1 = v0``, ``a2 = αT² − f``, ``a3 = f/T − 2αT`` with α = −f/(2T²).

    Args:
        d0: start position(s), rad; v0: start velocity(ies), rad/s; f: (v1 − v0)/T, rad/s².
        T: segment time, s.
    Returns:
        array of shape ``broadcast(d0, v0, f).shape + (5,)``, ascending powers of τ.
    """
    d0, v0, f = np.broadcast_arrays(np.asarray(d0, float), np.asarray(v0, float),
                                    np.asarray(f, float))
    alpha = optimal_quartic_alpha(f, T)
    return np.stack([d0, v0, alpha * T * T - f, f / T - 2.0 * alpha * T, alpha], axis=-1)


def quartic_position(d0: Any, v0: Any, f: Any, T: float, tau: Any) -> np.ndarray:  # eq. 3.25
    """p(τ) = d0 + v0 τ − 3fτ²/2 + 2fτ³/T − fτ⁴/(2T²), rad; inputs broadcast together."""
    d0, v0, f, tau = (np.asarray(x, float) for x in (d0, v0, f, tau))
    u = tau / T
    return d0 + v0 * tau + f * T * T * (-1.5 * u**2 + 2.0 * u**3 - 0.5 * u**4)


def quartic_velocity(v0: Any, f: Any, T: float, tau: Any) -> np.ndarray:  # eq. 3.18 at α*
    """p'(τ) = v0 − 3fτ + 6fτ²/T − 2fτ³/T², rad/s."""
    v0, f, tau = (np.asarray(x, float) for x in (v0, f, tau))
    u = tau / T
    return v0 + f * T * (-3.0 * u + 6.0 * u**2 - 2.0 * u**3)


def quartic_acceleration(f: Any, T: float, tau: Any) -> np.ndarray:  # eq. 3.24
    """p''(τ) = −3f + 12fτ/T − 6fτ²/T², rad/s²."""
    f, tau = np.asarray(f, float), np.asarray(tau, float)
    u = tau / T
    return f * (-3.0 + 12.0 * u - 6.0 * u**2)


def euler_knot_velocities(knots: Any, T: float, v_end: Any = 0.0) -> np.ndarray:  # eq. 3.11
    """Knot velocities of Euler knots: ``v_i = (d_{i+1} − d_i)/T`` for i < N, ``v_N = v_end``.

    Args:
        knots: knot positions, shape (N+1,) or (N+1, J), rad.
        T: segment time, s.
        v_end: velocity at the last knot, rad/s, scalar or shape (J,) (default 0: at rest).
    Returns:
        velocities, same shape as ``knots``, rad/s.
    """
    d = finite_array("knots", knots, "rad")
    T = positive("T", T, "s")
    if d.ndim not in (1, 2) or d.shape[0] < 2:
        raise ParameterError(f"knots must have shape (N+1,) or (N+1, J) with N >= 1, got {d.shape}")
    v = np.empty_like(d)
    v[:-1] = np.diff(d, axis=0) / T
    v[-1] = finite_array("v_end", v_end, "rad/s")
    return v


@dataclass(frozen=True)
class QuarticSamples:
    """A knot trajectory interpolated at T_s.

    Attributes:
        t: sample times j·T_s, shape (M,), s; ``t[-1]`` is the last knot time N·T.
        position: shape (M, J), rad. velocity: (M, J), rad/s. acceleration: (M, J), rad/s²
            (analytic derivatives of the quartics; at a knot, the value of the segment the
            knot starts, and at the last sample the end value of the last segment).
        f: apparent numerical accelerations per segment (eq. 3.20), shape (N, J), rad/s².
        T: segment time, s. Ts: sampling time, s.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    f: np.ndarray
    T: float
    Ts: float

    @property
    def peak_acceleration(self) -> np.ndarray:
        """Largest |acceleration| over the samples per joint, shape (J,), rad/s²."""
        return np.max(np.abs(self.acceleration), axis=0)

    @property
    def peak_acceleration_exact(self) -> np.ndarray:
        """Largest |acceleration| of the continuous interpolant per joint, 3·max|f|, rad/s²."""
        return 3.0 * np.max(np.abs(self.f), axis=0)


def samples_per_segment(T: float, Ts: float) -> int:
    """``T / T_s`` as a whole number; ParameterError if T is not an integer multiple of T_s."""
    T = positive("T", T, "s")
    Ts = positive("T_s", Ts, "s")
    ratio = T / Ts
    m = int(round(ratio))
    if m < 1 or abs(ratio - m) > _MULTIPLE_TOL * max(1.0, ratio):
        raise ParameterError(
            f"segment time T = {T:g} s must be an integer multiple of the sampling time "
            f"T_s = {Ts:g} s (ratio {ratio:.9g})")
    return m


def interpolate_knots(knots: Any, velocities: Any, T: float, Ts: float) -> QuarticSamples:
    """Interpolate Euler knots at T_s with the optimal quartic of each segment (eq. 3.25).

    Args:
        knots: knot positions d_i at t_i = i·T, shape (N+1,) or (N+1, J), rad.
        velocities: knot velocities v_i, same shape, rad/s; must satisfy
            ``d_{i+1} − d_i = v_i·T`` on every segment (see the module docstring;
            :func:`euler_knot_velocities` builds them).
        T: segment time, s. Ts: sampling time, s (T must be an integer multiple of it).
    Returns:
        :class:`QuarticSamples` with (N·T/T_s + 1) samples.
    Raises:
        ParameterError: shapes, non-finite values, T not a multiple of T_s, or knots whose
            displacement is not v_i·T (names the segment and joint).
    """
    d = finite_array("knots", knots, "rad")
    v = finite_array("velocities", velocities, "rad/s")
    if d.ndim not in (1, 2) or d.shape[0] < 2:
        raise ParameterError(f"knots must have shape (N+1,) or (N+1, J) with N >= 1, got {d.shape}")
    if v.shape != d.shape:
        raise ParameterError(f"velocities must have the shape of knots {d.shape}, got {v.shape}")
    m = samples_per_segment(T, Ts)
    T = float(T)
    Ts = float(Ts)
    squeeze = d.ndim == 1
    if squeeze:
        d, v = d[:, None], v[:, None]
    disp = np.diff(d, axis=0)
    err = np.abs(disp - v[:-1] * T)
    span = np.maximum(np.abs(disp), np.abs(v[:-1] * T))
    bad = err > 1e-9 * np.maximum(span, 1e-6)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise ParameterError(
            f"knot segment {i} (t = {i * T:g}..{(i + 1) * T:g} s), joint {j}: displacement "
            f"{disp[i, j]:.9g} rad differs from v0·T = {v[i, j] * T:.9g} rad; the quartic of "
            f"eq. 3.25 interpolates Euler knots (d_(i+1) = d_i + v_i·T) only")
    n_seg = d.shape[0] - 1
    f = np.diff(v, axis=0) / T  # eq. 3.20, (N, J)
    tau = np.arange(m) * Ts  # (m,)
    # (N, m, J) blocks, then flattened to (N·m, J), plus the final knot.
    d0, v0, ff = d[:-1, None, :], v[:-1, None, :], f[:, None, :]
    tt = tau[None, :, None]
    pos = quartic_position(d0, v0, ff, T, tt).reshape(n_seg * m, -1)
    vel = quartic_velocity(v0, ff, T, tt).reshape(n_seg * m, -1)
    acc = quartic_acceleration(ff, T, tt).reshape(n_seg * m, -1)
    pos = np.vstack([pos, d[-1:]])
    vel = np.vstack([vel, v[-1:]])
    acc = np.vstack([acc, 3.0 * f[-1:]])
    t = np.arange(n_seg * m + 1) * Ts
    if squeeze:
        pos, vel, acc, f = pos[:, :1], vel[:, :1], acc[:, :1], f[:, :1]
    for a in (t, pos, vel, acc, f):
        a.setflags(write=False)
    return QuarticSamples(t=t, position=pos, velocity=vel, acceleration=acc, f=f, T=T, Ts=Ts)


def quartic_peak_over_alpha(f: float, T: float, alpha: float, n: int = 2001) -> float:
    """max_τ |p''(τ)| for a segment with given f and an arbitrary α (eq. 3.21), rad/s².

    A diagnostic for the optimality of eq. 3.23: evaluates
    ``2(αT² − f) + 6(f/T − 2αT)τ + 12ατ²`` on ``n`` points of [0, T] and at its vertex.
    """
    f = as_float("f", f, "rad/s²")
    T = positive("T", T, "s")
    alpha = as_float("alpha", alpha, "rad/s⁴")
    tau = np.linspace(0.0, T, n)
    if alpha != 0.0:
        vertex = -(6.0 * (f / T - 2.0 * alpha * T)) / (24.0 * alpha)
        if 0.0 <= vertex <= T:
            tau = np.append(tau, vertex)
    a = 2.0 * (alpha * T * T - f) + 6.0 * (f / T - 2.0 * alpha * T) * tau + 12.0 * alpha * tau**2
    return float(np.max(np.abs(a)))


__all__ = [
    "QuarticSamples", "euler_knot_velocities", "interpolate_knots", "optimal_quartic_alpha",
    "quartic_acceleration", "quartic_coefficients", "quartic_peak_over_alpha",
    "quartic_position", "quartic_velocity", "samples_per_segment",
]

