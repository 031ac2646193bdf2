"""The belt drive's feed-forward compensator: the "modified taught data" (eqs. 2.13–2.14).

F(s) = H(s) / G_L(s)                           # eq. 2.13
H(s) = γ⁴ / (s − γ)⁴, four poles at s = γ < 0    # eq. 2.14

Fed the planned reference r, F gives the servo input u = F·r; the load then follows
θ_L = G_L·u = H·r, a smooth, oscillation-free version of r (the belt mode is cancelled by the
zeros of 1/G_L). F is biproper (four zeros from 1/G_L, four poles from H).

Discretisation. The servo holds each input sample for T (zero-order hold), and r is known
only at its samples. We compute u[k] as the exact value at t = kT of F applied to the
piecewise-linear interpolation of the samples of r (first-order-hold, "triangle-hold"
equivalent of F): u = r[0] + (F(s)/s)·ṙ with ṙ held constant between samples, simulated with
the matrix exponential. The interpolation error of a C¹ trapezoid is at most a_max·T²/8
(8 µrad at the thesis limits), and nothing is integrated numerically.

The thesis warns (sec. 2.4.4) that poles placed too far out make very fast input sequences
that saturate the motor; :class:`CompensatorDemand` reports what the compensated input asks of
the motor (torque, speed, acceleration, input rate) on the exact 4th-order model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.belt import BeltDriveParams, belt_coefficients, belt_state_space, fastest_pole
from models.errors import ParameterError
from models.lti import StateSpace, TransferFunction, simulate_zoh
from models.validate import as_float, finite_array, positive

#: Fewest samples per period of the fastest model or filter pole that we accept.
MIN_SAMPLES_PER_PERIOD = 10.0


def desired_filter(gamma: float) -> TransferFunction:
    """H(s) = γ⁴ / (s − γ)⁴.  # eq. 2.14   γ: rad/s, must be < 0."""
    gamma = check_gamma(gamma)
    den = np.poly([gamma] * 4).real
    return TransferFunction(np.array([gamma**4]), den)


def compensator_transfer_function(params: BeltDriveParams, gamma: float) -> TransferFunction:
    """F(s) = H(s)/G_L(s) = γ⁴ (a4 s⁴ + a3 s³ + a2 s² + a1 s + a0) / (a0 (s − γ)⁴).  # eq. 2.13"""
    gamma = check_gamma(gamma)
    c = belt_coefficients(params)
    num = gamma**4 * c.denominator / c.a0
    den = np.poly([gamma] * 4).real
    return TransferFunction(num, den)


def check_gamma(gamma: float) -> float:
    """γ must be a finite negative real (four stable coincident poles)."""
    g = as_float("gamma", gamma, "rad/s")
    if not g < 0:
        raise ParameterError(
            f"gamma must be < 0 rad/s (the four poles of H(s) = γ⁴/(s−γ)⁴ must be stable), got {g:g}")
    return g


def check_sampling(params: BeltDriveParams, gamma: float, T: float) -> float:
    """Refuse a sampling time too coarse for the model or the filter.

    Rule: at least ``MIN_SAMPLES_PER_PERIOD`` samples per period of the fastest pole of G_L
    (the belt mode) and of H: T ≤ 2π / (10·|p|max). Returns T.
    """
    T = positive("ts", T, "s")
    w = max(fastest_pole(params), abs(check_gamma(gamma)))
    t_max = 2 * math.pi / (MIN_SAMPLES_PER_PERIOD * w)
    if T > t_max:
        raise ParameterError(
            f"ts = {T * 1e6:.4g} µs is too coarse for the belt model: its fastest pole "
            f"({w / (2 * math.pi):.4g} Hz) needs ts <= {t_max * 1e6:.4g} µs "
            f"(at least {MIN_SAMPLES_PER_PERIOD:g} samples per period)")
    return T


def _f_over_s(F: TransferFunction) -> StateSpace:
    """State space of F(s)/s (strictly proper: F is biproper)."""
    return TransferFunction(F.num, np.concatenate([F.den, [0.0]])).to_state_space()


def compensate(params: BeltDriveParams, gamma: float, r: np.ndarray, T: float) -> np.ndarray:
    """The modified taught data u = F·r at the sample instants (see module docstring).

    Args:
        params: the belt drive the compensator inverts.
        gamma: pole location of H, rad/s (< 0).
        r: (N,) planned reference samples at t = kT, rad; the system rests at r[0] before t = 0.
        T: sampling time, s.
    Returns:
        (N,) compensated servo input u, rad.
    """
    T = check_sampling(params, gamma, T)
    r = finite_array("reference", r, "rad", ndim=1)
    F = compensator_transfer_function(params, gamma)
    rdot = np.diff(r) / T                        # slope of the linear interpolant on [kT, (k+1)T)
    if rdot.size == 0:
        return r.copy()
    resp = simulate_zoh(_f_over_s(F), rdot, T)
    return r[0] + resp.outputs[0]


@dataclass(frozen=True)
class CompensatorDemand:
    """What an input sequence asks of the belt's motor, on the exact 4th-order model.

    Attributes:
        peak_torque: max |τ_M|, N·m (eq. 2.6), and ``t_peak_torque`` (s) where.
        peak_motor_speed: max |θ̇_M|, rad/s, and ``t_peak_motor_speed`` (s).
        peak_motor_acc: max |θ̈_M|, rad/s².
        peak_input_rate: max |Δu|/T, rad/s — how fast the command itself moves.
    """

    peak_torque: float
    t_peak_torque: float
    peak_motor_speed: float
    t_peak_motor_speed: float
    peak_motor_acc: float
    peak_input_rate: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def input_demand(params: BeltDriveParams, u: np.ndarray, T: float,
                 substeps: int = 4) -> CompensatorDemand:
    """Simulate the exact model under the ZOH input ``u`` and report its peak demands."""
    u = finite_array("u", u, "rad", ndim=1)
    T = positive("ts", T, "s")
    ss = belt_state_space(params)
    x0 = np.array([u[0], 0.0, u[0], 0.0])
    resp = simulate_zoh(ss, u, T, x0=x0, substeps=substeps)
    tau = resp.output("motor_torque")
    vel = resp.output("motor_vel")
    acc = resp.output("motor_acc")
    kt, kv = int(np.argmax(np.abs(tau))), int(np.argmax(np.abs(vel)))
    rate = np.max(np.abs(np.diff(u))) / T if u.size > 1 else 0.0
    return CompensatorDemand(float(abs(tau[kt])), float(resp.time[kt]), float(abs(vel[kv])),
                             float(resp.time[kv]), float(np.max(np.abs(acc))), float(rate))
