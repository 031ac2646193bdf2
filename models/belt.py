"""The belt-driven machine of thesis ch. 2: parameters, transfer functions, exact response.

Physical model (eqs. 2.6–2.10), with u the servo's position input:

    J_M θ̈_M = K_p K_vg (u − θ_M) − K_vg θ̇_M − K_L (θ_M − θ_L)     motor pulley
    J_L θ̈_L = K_L (θ_M − θ_L) − D_L θ̇_L                          load pulley

Eliminating θ_M gives G_M(s) = θ_M/U (eq. 2.11) and G_L(s) = θ_L/U (eq. 2.12). The thesis's
analytic solution (eqs. 2.15–2.17) writes the response to a zero-order-hold input as a
superposition of time-shifted step responses; :func:`analytic_response` computes exactly that
superposition from the poles and residues of the actual transfer function, so it holds for
any pole pattern with distinct poles (the printed closed form assumes two real poles and one
complex pair; :func:`thesis_step_form` gives its named terms when that is the case).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from models import params_dict as pd
from models.errors import ParameterError
from models.lti import StateSpace, TransferFunction
from models.validate import finite_array, non_negative, positive


@dataclass(frozen=True)
class BeltDriveParams:
    """Parameters of the servo-driven belt drive (Table 2.1 and docs/readings.md §1.1).

    Attributes:
        K_p: position loop gain, 1/s (Table 2.1: 15).
        K_vg: servo amplifier velocity gain, N·m·s/rad (Table 2.1: 0.0023).
        K_L: belt angular stiffness, N·m/rad (Table 2.1: 0.0513 kN/rad = 51.3).
        D_L: viscous damping of the load, N·m·s/rad (Table 2.1: 5.24e-4).
        J_M: rotor + motor pulley inertia, kg·m² (not in the thesis: docs/readings.md default 1.0e-5).
        J_L: load + load pulley inertia, kg·m² (not in the thesis: docs/readings.md default 1.5e-5).
        gear: motor-to-load gear ratio (1:1 on the thesis machine; only 1 is modelled).
    """

    K_p: float = 15.0
    K_vg: float = 0.0023
    K_L: float = 51.3
    D_L: float = 5.24e-4
    J_M: float = 1.0e-5
    J_L: float = 1.5e-5
    gear: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "K_p", positive("K_p", self.K_p, "1/s"))
        object.__setattr__(self, "K_vg", positive("K_vg", self.K_vg, "N·m·s/rad"))
        object.__setattr__(self, "K_L", positive("K_L", self.K_L, "N·m/rad"))
        object.__setattr__(self, "D_L", non_negative("D_L", self.D_L, "N·m·s/rad"))
        object.__setattr__(self, "J_M", positive("J_M", self.J_M, "kg·m²"))
        object.__setattr__(self, "J_L", positive("J_L", self.J_L, "kg·m²"))
        gear = positive("gear", self.gear, "")
        if gear != 1.0:
            raise ParameterError(f"gear must be 1 (the 1:1 belt of ch. 2 is modelled), got {gear:g}")

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready: exactly the fields (what plan.json holds as ``"belt"``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        Every key is required except ``gear``, which defaults to 1: the only value the model
        accepts, so a dict without it cannot mean anything else. Unknown keys, wrong types
        and out-of-range values raise :class:`ParameterError` naming the key
        (rules: :mod:`models.params_dict`).
        """
        owner = cls.__name__
        d = pd.mapping(owner, "", d, "belt-drive")
        names = pd.field_names(cls)
        pd.check_keys(owner, "", d, [n for n in names if n != "gear"], ["gear"])
        return pd.build(owner, cls, pd.field_kwargs(cls, owner, "", d, names))

    @property
    def servo_kp(self) -> float:
        """Actuator position gain K_p·K_vg, N·m/rad (MuJoCo position actuator ``kp``)."""
        return self.K_p * self.K_vg

    @property
    def servo_kv(self) -> float:
        """Actuator velocity gain K_vg, N·m·s/rad (MuJoCo position actuator ``kv``)."""
        return self.K_vg


@dataclass(frozen=True)
class BeltCoefficients:
    """Polynomial coefficients of eqs. 2.11–2.12 (SI units of the products)."""

    a0: float
    a1: float
    a2: float
    a3: float
    a4: float
    b0: float
    b1: float
    b2: float

    @property
    def denominator(self) -> np.ndarray:
        """[a4, a3, a2, a1, a0], highest power first."""
        return np.array([self.a4, self.a3, self.a2, self.a1, self.a0])


def belt_coefficients(p: BeltDriveParams) -> BeltCoefficients:
    """The coefficients of G_M and G_L.  # eqs. 2.11–2.12"""
    KpKv = p.K_p * p.K_vg
    return BeltCoefficients(
        a0=KpKv * p.K_L,
        a1=p.K_L * p.K_vg + KpKv * p.D_L + p.K_L * p.D_L,
        a2=p.K_L * p.J_M + p.D_L * p.K_vg + KpKv * p.J_L + p.K_L * p.J_L,
        a3=p.D_L * p.J_M + p.K_vg * p.J_L,
        a4=p.J_L * p.J_M,
        b0=KpKv * p.K_L,
        b1=KpKv * p.D_L,
        b2=KpKv * p.J_L,
    )


def motor_transfer_function(p: BeltDriveParams) -> TransferFunction:
    """G_M(s) = θ_M(s)/U(s) = (b2 s² + b1 s + b0) / (a4 s⁴ + … + a0)  # eq. 2.11"""
    c = belt_coefficients(p)
    return TransferFunction(np.array([c.b2, c.b1, c.b0]), c.denominator)


def load_transfer_function(p: BeltDriveParams) -> TransferFunction:
    """G_L(s) = θ_L(s)/U(s) = a0 / (a4 s⁴ + … + a0)  # eq. 2.12"""
    c = belt_coefficients(p)
    return TransferFunction(np.array([c.a0]), c.denominator)


def rigid_belt_transfer_function(p: BeltDriveParams) -> TransferFunction:
    """The same servo with the belt taken as rigid (K_L → ∞): a 2nd-order model.

    (J_M + J_L) θ̈ = K_p K_vg (u − θ) − (K_vg + D_L) θ̇. It is the model that cannot show the
    velocity spike of sec. 2.3; the spike is the difference between it and G_M.
    """
    J = p.J_M + p.J_L
    return TransferFunction(np.array([p.servo_kp]), np.array([J, p.K_vg + p.D_L, p.servo_kp]))


# Output order of :func:`belt_state_space`.
BELT_OUTPUTS = ("motor", "motor_vel", "load", "load_vel", "motor_acc", "load_acc", "motor_torque")


def belt_state_space(p: BeltDriveParams) -> StateSpace:
    """The physical model as state space, x = [θ_M, θ̇_M, θ_L, θ̇_L] (rad, rad/s).

    Outputs (``BELT_OUTPUTS``): θ_M, θ̇_M, θ_L, θ̇_L (rad, rad/s), θ̈_M, θ̈_L (rad/s²), and the
    motor torque τ_M = K_p K_vg (u − θ_M) − K_vg θ̇_M (N·m, eq. 2.6).
    """
    kp, kv = p.servo_kp, p.K_vg
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-(kp + p.K_L) / p.J_M, -kv / p.J_M, p.K_L / p.J_M, 0.0],  # eq. 2.9
        [0.0, 0.0, 0.0, 1.0],
        [p.K_L / p.J_L, 0.0, -p.K_L / p.J_L, -p.D_L / p.J_L],      # eq. 2.10
    ])
    B = np.array([[0.0], [kp / p.J_M], [0.0], [0.0]])
    C = np.vstack([np.eye(4), A[1], A[3], [-kp, -kv, 0.0, 0.0]])
    D = np.array([[0.0], [0.0], [0.0], [0.0], [kp / p.J_M], [0.0], [kp]])
    return StateSpace(A, B, C, D, BELT_OUTPUTS)


def belt_mode(p: BeltDriveParams) -> tuple[float, float]:
    """Natural frequency (Hz) and damping ratio of the belt's lightly damped mode.

    Taken as the complex pole pair of G_L with the largest natural frequency; raises
    :class:`ParameterError` when the parameters give no oscillatory mode.
    """
    poles = load_transfer_function(p).poles()
    cplx = poles[np.abs(poles.imag) > 1e-9 * np.abs(poles)]
    if cplx.size == 0:
        raise ParameterError("these belt parameters give no oscillatory belt mode (all poles real)")
    k = int(np.argmax(np.abs(cplx)))
    wn = float(np.abs(cplx[k]))
    return wn / (2 * np.pi), float(-cplx[k].real / wn)


def fastest_pole(p: BeltDriveParams) -> float:
    """Largest pole magnitude of the belt model, rad/s (sets how fine sampling must be)."""
    return float(np.max(np.abs(load_transfer_function(p).poles())))


# --------------------------------------------------------------------- analytic solution
@dataclass(frozen=True)
class StepSuperposition:
    """Step response of a strictly proper G with distinct poles, as residue terms.

    g(τ) = dc + Σ_k c_k e^{p_k τ}, τ ≥ 0, with c_k = Res(G, p_k)/p_k.

    Attributes:
        dc: G(0).
        poles: (n,) complex, rad/s.
        coeffs: (n,) complex c_k (conjugate pairs for conjugate poles).
    """

    dc: float
    poles: np.ndarray
    coeffs: np.ndarray

    def step(self, tau: np.ndarray) -> np.ndarray:
        """Unit step response g(τ) (zero for τ < 0)."""
        tau = np.asarray(tau, float)
        val = self.dc + (self.coeffs[None, :] * np.exp(np.multiply.outer(tau, self.poles))).sum(-1)
        return np.where(tau >= 0, val.real, 0.0)


def step_superposition(tf: TransferFunction) -> StepSuperposition:
    """Residue form of the step response of ``tf`` (strictly proper, distinct poles)."""
    if tf.num.size > tf.order:
        raise ParameterError("the step-superposition solution needs a strictly proper G(s)")
    poles = tf.poles()
    if np.any(np.abs(poles) < 1e-12):
        raise ParameterError("G(s) has a pole at s = 0: no finite step response")
    scale = np.max(np.abs(poles))
    for i in range(poles.size):
        for j in range(i + 1, poles.size):
            if abs(poles[i] - poles[j]) < 1e-7 * scale:
                raise ParameterError(
                    f"the model has a repeated pole near s = {poles[i]:.6g}; the "
                    "step-superposition solution (eqs. 2.15–2.17) needs distinct poles — "
                    "use models.lti.simulate_zoh for this parameter set")
    dden = np.polyder(tf.den)
    residues = np.polyval(tf.num, poles) / np.polyval(dden, poles)
    return StepSuperposition(tf.dc_gain(), poles, residues / poles)


@dataclass(frozen=True)
class ThesisStepForm:
    """The named terms of eqs. 2.16–2.17 for two real poles and one complex pair.

    g(τ) = G(0)·[1 + A1 e^{−α1 τ} + A2 e^{−α2 τ} + A3 e^{−ξ ω_L τ} sin(ω_L √(1−ξ²) τ + φ)]

    Attributes: alpha1, alpha2 (1/s), omega_L (rad/s), xi (–), A1, A2, A3 (–), phi (rad).
    """

    alpha1: float
    alpha2: float
    omega_L: float
    xi: float
    A1: float
    A2: float
    A3: float
    phi: float

    def step(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, float)
        wd = self.omega_L * np.sqrt(1 - self.xi**2)
        g = (1 + self.A1 * np.exp(-self.alpha1 * tau) + self.A2 * np.exp(-self.alpha2 * tau)
             + self.A3 * np.exp(-self.xi * self.omega_L * tau) * np.sin(wd * tau + self.phi))
        return np.where(tau >= 0, g, 0.0)


def thesis_step_form(tf: TransferFunction) -> ThesisStepForm:
    """Express the step response in the thesis's printed form (eqs. 2.16–2.17).

    Raises :class:`ParameterError` unless the poles are two real ones and one complex pair.
    """
    sup = step_superposition(tf)
    real = np.abs(sup.poles.imag) <= 1e-9 * np.abs(sup.poles)
    if real.sum() != 2 or (~real).sum() != 2:
        raise ParameterError(
            "the thesis's closed form (eqs. 2.16–2.17) needs two real poles and one complex "
            f"pair; these parameters give poles {np.round(sup.poles, 3).tolist()}")
    rp, rc = sup.poles[real].real, sup.coeffs[real].real / sup.dc
    ip = np.flatnonzero(~real & (sup.poles.imag > 0))[0]
    p, c = sup.poles[ip], sup.coeffs[ip] / sup.dc
    wn = abs(p)
    # 2 Re(c e^{pτ}) = 2|c| e^{σ τ} cos(ω_d τ + arg c) = 2|c| e^{σ τ} sin(ω_d τ + arg c + π/2)
    return ThesisStepForm(alpha1=-rp[0], alpha2=-rp[1], omega_L=wn, xi=-p.real / wn,
                          A1=rc[0], A2=rc[1], A3=2 * abs(c), phi=float(np.angle(c) + np.pi / 2))


def analytic_response(tf: TransferFunction, u: np.ndarray, T: float, t: np.ndarray,
                      u_before: float | None = None) -> np.ndarray:
    """Exact response to the ZOH input u as a sum of shifted steps.  # eqs. 2.15–2.17

    θ(t) = y_rest + Σ_{i : iT ≤ t} Δu_i g(t − iT), Δu_i = u_i − u_{i−1}  (eq. 2.15), with g the
    residue-form step response. The system starts at rest at the equilibrium of ``u_before``
    (default u[0]). Each mode's sum is accumulated over the steps with the exact factor
    e^{pT} per sample (the same superposition, evaluated in O(N)); it never integrates.

    Args:
        tf: strictly proper model with distinct poles (G_M or G_L).
        u: (N,) input, u[k] held on [kT, (k+1)T).
        T: sampling time, s.
        t: (M,) evaluation times, s, in [0, ∞) (after N·T the input stays at u[-1]).
        u_before: the input the system rested at before t = 0.
    Returns:
        (M,) response at ``t``.
    """
    u = finite_array("u", u, ndim=1)
    t = finite_array("t", t, ndim=1)
    T = positive("T", T, "s")
    if np.any(t < 0):
        raise ParameterError("evaluation times t must be >= 0 s")
    sup = step_superposition(tf)
    u0 = u[0] if u_before is None else float(u_before)
    du = np.diff(np.concatenate([[u0], u]))
    N = u.size
    k = np.minimum(np.floor(t / T + 1e-12).astype(int), N - 1)   # last step applied at or before t
    z = np.exp(sup.poles * T)
    S = np.empty((N, sup.poles.size), complex)                  # S[n] = Σ_{i≤n} du_i z^{n−i}
    acc = np.zeros(sup.poles.size, complex)
    for n in range(N):
        acc = acc * z + du[n]
        S[n] = acc
    cum = np.cumsum(du)
    modal = (S[k] * np.exp(np.multiply.outer(t - k * T, sup.poles)) * sup.coeffs).sum(-1).real
    return sup.dc * u0 + sup.dc * cum[k] + modal
