"""An identification excitation for the belt drive: a tapered logarithmic chirp.

A move slow beside the belt mode turns both pulleys together, so a fit to it sees only the
rigid-body inertia J_M + J_L (:mod:`models.belt_identify`). To tell J_M, J_L, K_L and D_L
apart the command has to put energy near the belt mode, within the rig's limits:

    r(t) = q0 + s · w(t) · A(f(t)) · sin φ(t),   f(t) = f0 (f1/f0)^{t/T_c},
    φ(t) = 2π f0 T_c (e^{t ln(f1/f0)/T_c} − 1) / ln(f1/f0)

with A(f) the smooth minimum (p = 4: A = (a⁻ᵖ + b⁻ᵖ + c⁻ᵖ)^(−1/p)) of the amplitude asked
for, v_max / (2π f) and a_max / (2π f)² — nearly the largest sine the velocity and
acceleration limits allow at that frequency, without a kink, w a raised-cosine taper over the first and last
10 % (r starts and ends at q0 at rest), and s ≤ 1 the one factor that makes the *sampled*
command's finite-difference velocity and acceleration stay within v_max and a_max at every
sample (the taper and the sweep add a little to the pure sine's peaks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.validate import positive
from planners.plan import check_sample_count

#: fraction of the chirp tapered in at its start and out at its end
TAPER = 0.1
#: exponent of the smooth minimum of the amplitude limits
SMOOTH = 4.0


@dataclass(frozen=True)
class Chirp:
    """A sampled chirp.

    Attributes:
        r: (N,) the command, rad, at t = k·ts.
        duration: its length, s.
        peak_amplitude: max |r − q0|, rad.
        scale: the factor s applied for the limits (1: the amplitude law alone kept them).
        peak_velocity, peak_acceleration: of the sampled r by finite differences, rad/s, rad/s².
    """

    r: np.ndarray
    duration: float
    peak_amplitude: float
    scale: float
    peak_velocity: float
    peak_acceleration: float


def chirp(q0: float, amplitude: float, f0: float, f1: float, duration: float, v_max: float,
          a_max: float, ts: float) -> Chirp:
    """The chirp about ``q0`` (rad) from ``f0`` to ``f1`` (Hz) over ``duration`` (s), of
    amplitude at most ``amplitude`` (rad), within ``v_max`` (rad/s) and ``a_max`` (rad/s²)."""
    amplitude = positive("amplitude", amplitude, "rad")
    f0, f1 = positive("chirp_f0", f0, "Hz"), positive("chirp_f1", f1, "Hz")
    duration = positive("chirp_duration", duration, "s")
    ts = positive("ts", ts, "s")
    check_sample_count("the chirp", duration, ts)
    n = int(math.ceil(duration / ts)) + 1
    t = np.arange(n) * ts
    k = math.log(f1 / f0) / duration
    f = f0 * np.exp(k * t)
    phase = 2 * math.pi * f0 * (np.exp(k * t) - 1.0) / k
    w = 2 * math.pi * f
    # a smooth minimum of the three limits (a kink in the amplitude would step the velocity and
    # put a one-sample spike in the acceleration)
    amp = (amplitude ** -SMOOTH + (w / v_max) ** SMOOTH + (w**2 / a_max) ** SMOOTH) ** (-1 / SMOOTH)
    x = np.clip(np.minimum(t, t[-1] - t) / (TAPER * t[-1]), 0.0, 1.0)
    taper = 0.5 - 0.5 * np.cos(math.pi * x)
    shape = taper * amp * np.sin(phase)
    shape[0] = shape[-1] = 0.0
    v = np.diff(shape) / ts
    a = np.diff(shape, 2) / ts**2
    vp, ap = float(np.max(np.abs(v))), float(np.max(np.abs(a)))
    s = min(1.0, v_max / vp, a_max / ap) * (1 - 1e-9)
    r = q0 + s * shape
    return Chirp(r, float(t[-1]), float(np.max(np.abs(r - q0))), s, s * vp, s * ap)
