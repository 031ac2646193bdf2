"""Identifying the belt drive's parameters from a measured run: least squares on the exact ZOH
response of the 4th-order model (:func:`models.belt.belt_state_space`).

The fitted parameters are taken in logarithms (all are positive, and a relative change is what
the data can speak of), so the Jacobian's columns are the residuals' sensitivity to a relative
change of each parameter. From the Jacobian J at the optimum:

- covariance of the log-parameters: C = s² (JᵀJ)⁻¹, with s² = SSR / (m − p) the residual
  variance per (weighted) sample, inflated by (1 + ρ)/(1 − ρ) for the residuals' lag-1
  autocorrelation ρ (quantisation of a slowly moving signal is far from white noise: its
  samples are not independent); 95 % intervals p·exp(±1.96 σ) (positive by construction);
- identifiability: the singular values of J (scaled by s). A parameter is *identified* when
  its relative 95 % half-width is below :data:`IDENTIFIED_REL`; a small singular value's right
  singular vector names the combination the run leaves open (a move slow beside the belt mode
  moves both pulleys together, so only J_M + J_L — the rigid-body inertia — is seen).

Quantisation of the measurements (encoder counts, a laser sensor's step) is taken as noise of
standard deviation quantum/√12 per sample; that only weights the two channels against each
other (the covariance is scaled by the residual variance actually found).

Quantisation error is bounded and deterministic, not white, so a statistical interval alone
does not hold on a quantised, noiseless run. Each reported interval is therefore the
statistical one widened by a worst-case quantisation bound: linearised at the optimum, the
estimate moves by Δz = J⁺ Δr for a change Δr of the weighted residuals, and a measurement
error |e_i| ≤ q_i/2 (q_i the channel's quantum: ``motor_resolution``, ``load_resolution``)
moves log-parameter k by at most b_k = Σ_i |J⁺_{k,i}| · q_i / (2 w_i) (w_i the channel's
weight). ``quant_bound`` holds each b_k and ``ci_worst`` the interval p·exp(±(1.96 σ_k + b_k))
(statistical plus worst-case quantisation), which holds on quantised, noiseless runs too.
``ci95``, ``rel_halfwidth`` and ``identified`` stay statistical: the worst case adds |J⁺_ki|
over every sample as if each rounding error had the worst sign, which real rounding never
does, so the bound is loose (a factor of several on a chirp) — rigorous, not tight.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal

from models.belt import BeltDriveParams, belt_state_space
from models.errors import InfeasibleError, ParameterError
from models.lti import simulate_zoh
from models.validate import finite_array, non_negative, positive

#: the parameters a fit may free, in this order
FITTABLE = ("J_M", "J_L", "K_L", "D_L", "K_p", "K_vg")
DEFAULT_FREE = ("J_M", "J_L", "K_L", "D_L")
#: a parameter whose 95 % interval's relative half-width is below this is "identified"
IDENTIFIED_REL = 0.10
#: z value of a two-sided 95 % interval
Z95 = 1.959963984540054


@dataclass(frozen=True)
class BeltMeasurement:
    """A measured (or simulated) belt run, sampled at the command period.

    Attributes:
        ts: the command period T, s.
        u: (N,) command, rad, u[k] held on [kT, (k+1)T); the drive rests at u[0] before t = 0.
        motor: (N,) motor position θ_M at kT, rad.
        load: (N,) load position θ_L at kT, rad (NaN where the sensor did not see it).
        motor_resolution: the motor encoder's quantum, rad (0: exact).
        load_resolution: the load sensor's quantum, rad (0: exact).
    """

    ts: float
    u: np.ndarray
    motor: np.ndarray
    load: np.ndarray
    motor_resolution: float = 0.0
    load_resolution: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "ts", positive("ts", self.ts, "s"))
        u = finite_array("u", self.u, "rad", ndim=1)
        m = finite_array("motor", self.motor, "rad", ndim=1)
        ld = np.asarray(self.load, float)
        if ld.ndim != 1:
            raise ParameterError(f"load must be one-dimensional, got shape {ld.shape}")
        if not (u.size == m.size == ld.size):
            raise ParameterError(f"u, motor and load must have one sample each per period, got "
                                 f"{u.size}, {m.size}, {ld.size}")
        if u.size < 10:
            raise ParameterError(f"a fit needs at least 10 samples, got {u.size}")
        if np.any(np.isinf(ld)):
            raise ParameterError("load must be finite or NaN (not seen), got an infinite value")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "motor", m)
        object.__setattr__(self, "load", ld)
        object.__setattr__(self, "motor_resolution",
                           non_negative("motor_resolution", self.motor_resolution, "rad"))
        object.__setattr__(self, "load_resolution",
                           non_negative("load_resolution", self.load_resolution, "rad"))

    @property
    def n(self) -> int:
        return int(self.u.size)


def belt_zoh_response(p: BeltDriveParams, u: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact θ_M and θ_L at t = kT (k = 0 … N−1) for the ZOH command u, from rest at u[0].

    In the model's modal coordinates (A = V diag(p_i) V⁻¹, distinct poles) the exact ZOH
    discretisation is w_{k+1} = e^{p_i T} w_k + (e^{p_i T} − 1)/p_i · (V⁻¹B) v_k — no
    integration error, no matrix exponential — and each mode's recursion runs in
    ``scipy.signal.lfilter``; v is the command's deviation from u[0], where the drive rests.
    With nearly repeated poles (V ill-conditioned) the plain recursion on
    ``StateSpace.discretize_zoh`` is used instead.

    Returns:
        (motor, load): each (N,), rad.
    """
    ss = belt_state_space(p)
    v = np.asarray(u, float) - float(u[0])
    poles, V = np.linalg.eig(ss.A)
    if np.linalg.cond(V) < 1e8 and np.all(np.abs(poles) > 0):
        z = np.exp(poles * ts)
        c = np.linalg.solve(V, ss.B[:, 0].astype(complex)) * (z - 1.0) / poles
        W = np.empty((poles.size, v.size), complex)
        for i in range(poles.size):
            W[i] = scipy.signal.lfilter([0.0, c[i]], [1.0, -z[i]], v)
        X = (V[[0, 2]] @ W).real
    else:   # a defective or singular A: the plain ZOH recursion
        X = simulate_zoh(ss, v, ts).states[[0, 2], :-1]
    return X[0] + u[0], X[1] + u[0]


@dataclass(frozen=True)
class BeltFit:
    """The result of :func:`fit_belt`.

    Attributes:
        params: the fitted parameter set (the fixed parameters as started).
        free: the fitted parameters' names.
        values: fitted value of each free parameter (SI units of :class:`BeltDriveParams`).
        ci95: each free parameter's 95 % interval (low, high).
        rel_halfwidth: each one's relative 95 % half-width (the log-σ times 1.96).
        identified: the free parameters the run pins down (rel. half-width < IDENTIFIED_REL).
        open: the others.
        inertia_sum: J_M + J_L and its 95 % interval (value, low, high), kg·m².
        singular_values: of the Jacobian w.r.t. the log-parameters, scaled by the residual
            σ, largest first: along singular direction k a relative change is known to
            ±1.96/σ_k (95 %).
        weakest: each direction the run leaves open (±1.96/σ_k ≥ IDENTIFIED_REL), as text
            (``"+0.71 J_M -0.71 J_L"``: the ratio J_M/J_L is free, the sum may not be).
        rms_motor, rms_load: residual RMS of each channel, rad.
        samples: residuals used (motor + load samples).
        cost: the final ½·Σ r², weighted.
        inflation: the variance factor for correlated residuals, (1 + ρ)/(1 − ρ) ≥ 1.
        nfev: model evaluations.
        quant_bound: each free parameter's worst-case relative (log) shift from the
            quantisation (not included in ``ci95`` or ``rel_halfwidth``).
        ci_worst: each free parameter's interval p·exp(±(1.96 σ + quant_bound)).
        inertia_sum_worst: J_M + J_L with the quantisation bound added (value, low, high).
    """

    params: BeltDriveParams
    free: tuple[str, ...]
    values: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    rel_halfwidth: dict[str, float]
    identified: tuple[str, ...]
    open: tuple[str, ...]
    inertia_sum: tuple[float, float, float]
    singular_values: tuple[float, ...]
    weakest: tuple[str, ...]
    rms_motor: float
    rms_load: float
    samples: int
    cost: float
    nfev: int
    inflation: float = 1.0
    quant_bound: dict[str, float] = dataclasses.field(default_factory=dict)
    ci_worst: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    inertia_sum_worst: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["params"] = self.params.as_dict()
        d["ci95"] = {k: list(v) for k, v in self.ci95.items()}
        d["inertia_sum"] = list(self.inertia_sum)
        d["ci_worst"] = {k: list(v) for k, v in self.ci_worst.items()}
        d["inertia_sum_worst"] = list(self.inertia_sum_worst)
        return d


def _check_free(free: tuple[str, ...]) -> tuple[str, ...]:
    out = tuple(free)
    if not out:
        raise ParameterError(f"the fit needs at least one free parameter of {', '.join(FITTABLE)}")
    for n in out:
        if n not in FITTABLE:
            raise ParameterError(f"fit parameter must be one of {', '.join(FITTABLE)}, got {n!r}")
    if len(set(out)) != len(out):
        raise ParameterError(f"fit parameters must not repeat, got {', '.join(out)}")
    return tuple(n for n in FITTABLE if n in out)


def fit_belt(meas: BeltMeasurement, start: BeltDriveParams | None = None,
             free: tuple[str, ...] = DEFAULT_FREE) -> BeltFit:
    """Fit the ``free`` parameters of the belt model to ``meas``, starting from ``start``.

    Raises InfeasibleError when the fit does not converge or the run holds no information on
    a parameter at all (a zero Jacobian column).
    """
    free = _check_free(free)
    p0 = start if start is not None else BeltDriveParams()
    z0 = np.log([getattr(p0, n) for n in free])
    seen = np.isfinite(meas.load)
    if seen.sum() < 2:
        raise InfeasibleError("the run's load sensor saw the load at fewer than 2 samples: "
                              "nothing to fit the belt to")
    ld = meas.load[seen]
    # weights: the measurement's quantum as uniform noise, and a floor so exact data stays finite
    spread = max(float(np.ptp(meas.u)), 1e-6)
    sm = max(meas.motor_resolution / math.sqrt(12.0), 1e-9 * spread)
    sl = max(meas.load_resolution / math.sqrt(12.0), 1e-9 * spread)

    def params_of(z: np.ndarray) -> BeltDriveParams:
        return dataclasses.replace(p0, **{n: float(math.exp(v)) for n, v in zip(free, z)})

    def residuals(z: np.ndarray) -> np.ndarray:
        if np.any(np.abs(z - z0) > 12.0):  # e^12: a parameter 10⁵ times off, no drive at all
            return np.full(meas.n + ld.size, 1e6)
        m, lo = belt_zoh_response(params_of(z), meas.u, meas.ts)
        return np.concatenate([(m - meas.motor) / sm, (lo[seen] - ld) / sl])

    try:
        sol = scipy.optimize.least_squares(residuals, z0, method="trf", x_scale=1.0,
                                           diff_step=1e-6, xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                           max_nfev=200 * (len(free) + 1))
    except (ValueError, np.linalg.LinAlgError) as e:
        raise InfeasibleError(f"the belt fit failed: {e}") from None
    if sol.status <= 0:
        raise InfeasibleError(f"the belt fit did not converge after {sol.nfev} evaluations "
                              f"({sol.message})")
    J = sol.jac
    m_res, p_n = J.shape[0], J.shape[1]
    ssr = float(sol.fun @ sol.fun)
    # correlated residuals (quantisation of a slow signal is a sawtooth, not white noise) carry
    # less information than their count says: inflate the variance by the AR(1) factor
    # (1 + ρ)/(1 − ρ) of the worse channel, ρ its lag-1 autocorrelation
    n_m = meas.n
    inflation = max(_ar1_factor(sol.fun[:n_m]), _ar1_factor(sol.fun[n_m:]))
    s2 = ssr / max(1, m_res - p_n) * inflation
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    if sv[0] <= 0:
        raise InfeasibleError("the run carries no information on the fitted parameters")
    # pseudo-inverse with a floor: an unidentifiable direction gets a huge, not infinite, variance
    inv = np.where(sv > sv[0] * 1e-13, 1.0 / np.maximum(sv, 1e-300) ** 2, 1e26 / sv[0] ** 2)
    C = s2 * (Vt.T * inv) @ Vt
    sig = np.sqrt(np.maximum(np.diag(C), 0.0))
    # worst-case quantisation bound: |Δz_k| ≤ Σ_i |J⁺_ki| q_i/(2 w_i), J⁺ = V diag(1/sv) Uᵀ
    pinv = (Vt.T * np.sqrt(inv)) @ U.T
    half_q = np.concatenate([np.full(n_m, meas.motor_resolution / (2.0 * sm)),
                             np.full(m_res - n_m, meas.load_resolution / (2.0 * sl))])
    qb = np.abs(pinv) @ half_q
    zf = sol.x
    pf = params_of(zf)
    values = {n: float(math.exp(v)) for n, v in zip(free, zf)}
    rel = {n: float(min(Z95 * s, 1e6)) for n, s in zip(free, sig)}
    ci = {n: (values[n] * math.exp(-min(Z95 * s, 700.0)), values[n] * math.exp(min(Z95 * s, 700.0)))
          for n, s in zip(free, sig)}
    worst = {n: float(min(Z95 * s + b, 700.0)) for n, s, b in zip(free, sig, qb)}
    ci_w = {n: (values[n] * math.exp(-h), values[n] * math.exp(h)) for n, h in worst.items()}
    identified = tuple(n for n in free if rel[n] < IDENTIFIED_REL)
    opened = tuple(n for n in free if n not in identified)
    # J_M + J_L: d(sum)/dz = (J_M, J_L) for the free ones
    jsum = pf.J_M + pf.J_L
    g = np.array([values[n] if n in ("J_M", "J_L") else 0.0 for n in free])
    var_sum = float(g @ C @ g) if g.any() else 0.0
    hw = Z95 * math.sqrt(max(var_sum, 0.0))
    hw_w = hw + float(np.abs(g @ pinv) @ half_q)
    sv_scaled = sv / math.sqrt(s2 if s2 > 0 else 1.0)
    weakest = []
    for k in range(sv.size):
        # along singular direction k a relative change has 95 % half-width Z95 / sv_k
        if Z95 / max(sv_scaled[k], 1e-300) >= IDENTIFIED_REL:
            terms = " ".join(f"{Vt[k, i]:+.2f} {free[i]}" for i in np.argsort(-np.abs(Vt[k]))
                             if abs(Vt[k, i]) >= 0.05)
            weakest.append(terms)
    m_fit, l_fit = belt_zoh_response(pf, meas.u, meas.ts)
    return BeltFit(
        params=pf, free=free, values=values, ci95=ci, rel_halfwidth=rel, identified=identified,
        open=opened, inertia_sum=(jsum, jsum - hw, jsum + hw),
        singular_values=tuple(float(x) for x in sv_scaled),
        weakest=tuple(weakest),
        rms_motor=float(np.sqrt(np.mean((m_fit - meas.motor) ** 2))),
        rms_load=float(np.sqrt(np.mean((l_fit[seen] - ld) ** 2))),
        samples=int(m_res), cost=float(sol.cost), nfev=int(sol.nfev),
        inflation=float(inflation),
        quant_bound={n: float(b) for n, b in zip(free, qb)}, ci_worst=ci_w,
        inertia_sum_worst=(jsum, jsum - hw_w, jsum + hw_w))


def _ar1_factor(r: np.ndarray) -> float:
    """(1 + ρ)/(1 − ρ) for the lag-1 autocorrelation ρ of ``r`` (clipped to [0, 0.999])."""
    if r.size < 3:
        return 1.0
    d = r - r.mean()
    den = float(d @ d)
    if den <= 0:
        return 1.0
    rho = min(max(float(d[1:] @ d[:-1]) / den, 0.0), 0.999)
    return (1.0 + rho) / (1.0 - rho)


def quantise(x: np.ndarray, quantum: float) -> np.ndarray:
    """x rounded to whole multiples of ``quantum`` (an encoder's counts), rad."""
    q = positive("quantum", quantum, "rad")
    return np.round(np.asarray(x, float) / q) * q


__all__ = ["BeltMeasurement", "BeltFit", "FITTABLE", "DEFAULT_FREE", "belt_zoh_response",
           "fit_belt", "quantise"]
