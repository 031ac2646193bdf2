"""The belt drive model of thesis ch. 2 (models.belt) against independent derivations.

Three independent ways to the same response are compared: the residue superposition of
eqs. 2.15–2.17 (:func:`analytic_response`), the matrix exponential (:func:`simulate_zoh` on
:func:`belt_state_space`), and an adaptive integration of the physical ODE of eqs. 2.9–2.10
written out here again (solve_ivp, DOP853, rtol 1e-12, integrated interval by interval so no
step straddles a jump of the held input).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from models.belt import (BELT_OUTPUTS, BeltDriveParams, analytic_response, belt_coefficients,
                         belt_mode, belt_state_space, load_transfer_function,
                         motor_transfer_function, step_superposition, thesis_step_form)
from models.errors import ParameterError
from models.lti import TransferFunction, simulate_zoh
from models.servo import fourth_order
from planners.belt import BeltMoveSpec, plan_belt

DEFAULT = BeltDriveParams()
#: Heavy damping: four real poles (-1.97e4, -1.31e4, -539, -7.4 rad/s).
HEAVY = BeltDriveParams(D_L=0.2, K_vg=0.2)
#: A soft belt: the belt pair slows to ~30 rad/s, still one real pair + one complex pair.
SOFT = BeltDriveParams(K_L=0.01)
TS = 125e-6


def random_params(rng: np.random.Generator) -> BeltDriveParams:
    """Parameters within a factor ~3 of the defaults (still 2 real poles + 1 complex pair)."""
    f = lambda: float(np.exp(rng.uniform(-1.0, 1.0)))  # noqa: E731
    d = DEFAULT
    return BeltDriveParams(K_p=d.K_p * f(), K_vg=d.K_vg * f(), K_L=d.K_L * f(),
                           D_L=d.D_L * f(), J_M=d.J_M * f(), J_L=d.J_L * f())


def eliminated(p: BeltDriveParams, s: complex) -> tuple[complex, complex]:
    """(G_M(s), G_L(s)) by solving eqs. 2.9–2.10 as a 2×2 linear system at s."""
    kpkv = p.K_p * p.K_vg
    M = np.array([[p.J_M * s**2 + p.K_vg * s + kpkv + p.K_L, -p.K_L],     # eq. 2.9
                  [-p.K_L, p.J_L * s**2 + p.D_L * s + p.K_L]])            # eq. 2.10
    th = np.linalg.solve(M, np.array([kpkv, 0.0], complex))
    return complex(th[0]), complex(th[1])


def closed_elimination(p: BeltDriveParams, s: complex) -> tuple[complex, complex]:
    """The same by hand: G_L = K_L·KpKvg / (M L − K_L²), G_M = KpKvg·L / (M L − K_L²)."""
    kpkv = p.K_p * p.K_vg
    Ms = p.J_M * s**2 + p.K_vg * s + kpkv + p.K_L
    Ls = p.J_L * s**2 + p.D_L * s + p.K_L
    det = Ms * Ls - p.K_L**2
    return kpkv * Ls / det, p.K_L * kpkv / det


def random_s(rng: np.random.Generator, n: int) -> list[complex]:
    # spread over the band of the model (0.1 .. 1e4 rad/s), both half planes
    mag = 10 ** rng.uniform(-1, 4, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    return list(mag * np.exp(1j * ang))


@pytest.mark.parametrize("seed", range(6))
def test_eq_2_11_2_12_coefficients_equal_elimination_of_theta_M(seed):
    rng = np.random.default_rng(seed)
    p = DEFAULT if seed == 0 else random_params(rng)
    GM, GL = motor_transfer_function(p), load_transfer_function(p)
    for s in random_s(rng, 20):
        gm, gl = eliminated(p, s)
        gm2, gl2 = closed_elimination(p, s)
        assert gl == pytest.approx(gl2, rel=1e-9)
        assert GL(s) == pytest.approx(gl, rel=1e-8)
        assert GM(s) == pytest.approx(gm, rel=1e-8)
    # both share the printed numerator b0 = a0 (so G_M(0) = G_L(0) = 1)
    c = belt_coefficients(p)
    assert c.b0 == c.a0
    assert GL.dc_gain() == pytest.approx(1.0) and GM.dc_gain() == pytest.approx(1.0)


def test_appendix_d_fourth_order_model_uses_eq_2_12_not_the_misprint():
    p = DEFAULT
    tf = fourth_order(p.K_p, p.K_vg, p.K_L, p.D_L, p.J_M, p.J_L)
    s = 300 + 2000j
    assert tf(s) == pytest.approx(eliminated(p, s)[1], rel=1e-9)
    # the misprinted a1 of D.3 (without K_L·D_L) gives a visibly different model
    c = belt_coefficients(p)
    wrong = TransferFunction([c.a0], [c.a4, c.a3, c.a2, c.a1 - p.K_L * p.D_L, c.a0])
    assert abs(wrong(s) - tf(s)) > 1e-3 * abs(tf(s))


@pytest.mark.parametrize("p", [DEFAULT, HEAVY, SOFT], ids=["default", "heavy", "soft"])
def test_state_space_transfer_functions_are_G_M_G_L_and_their_derivatives(p):
    ss = belt_state_space(p)
    assert ss.output_names == BELT_OUTPUTS
    rng = np.random.default_rng(3)
    for s in random_s(rng, 15):
        G = (ss.C @ np.linalg.solve(s * np.eye(4) - ss.A, ss.B) + ss.D)[:, 0]
        gm, gl = eliminated(p, s)
        expected = {
            "motor": gm, "motor_vel": s * gm, "load": gl, "load_vel": s * gl,
            "motor_acc": s**2 * gm, "load_acc": s**2 * gl,
            "motor_torque": p.K_p * p.K_vg * (1 - gm) - p.K_vg * s * gm,   # eq. 2.6
        }
        for i, name in enumerate(BELT_OUTPUTS):
            assert G[i] == pytest.approx(expected[name], rel=1e-7, abs=1e-12), name


def physical_ode(p: BeltDriveParams, u: float):
    """Eqs. 2.6, 2.8–2.10 in the time domain, x = [θ_M, θ̇_M, θ_L, θ̇_L]."""
    def f(t, x):
        tm = p.K_p * p.K_vg * (u - x[0]) - p.K_vg * x[1]          # eq. 2.6
        tr = p.K_L * (x[0] - x[2])                                  # eq. 2.8
        return [x[1], (tm - tr) / p.J_M, x[3], (tr - p.D_L * x[3]) / p.J_L]
    return f


def ivp_response(p: BeltDriveParams, u: np.ndarray, T: float, x0) -> np.ndarray:
    """States at t = kT, k = 0..N."""
    x = np.asarray(x0, float)
    X = [x]
    for uk in u:
        sol = scipy.integrate.solve_ivp(physical_ode(p, float(uk)), (0.0, T), x,
                                        method="DOP853", rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
        X.append(x)
    return np.array(X).T


def three_ways(p: BeltDriveParams, u: np.ndarray, T: float, n_ivp: int):
    t = np.arange(u.size + 1) * T
    u0 = float(u[0])
    ana_m = analytic_response(motor_transfer_function(p), u, T, t)
    ana_l = analytic_response(load_transfer_function(p), u, T, t)
    zoh = simulate_zoh(belt_state_space(p), u, T, x0=np.array([u0, 0.0, u0, 0.0]))
    ivp = ivp_response(p, u[:n_ivp], T, [u0, 0.0, u0, 0.0])
    return ana_m, ana_l, zoh, ivp


def test_three_solutions_agree_on_the_compensated_thesis_move():
    plan = plan_belt(BeltMoveSpec(q_to=2 * math.pi))        # Table 2.1 limits, γ = −130
    u = np.asarray(plan["belt.motor"])
    # solve_ivp over the first 60 ms: acceleration, cruise, the start of the input's spikes
    ana_m, ana_l, zoh, ivp = three_ways(DEFAULT, u, TS, n_ivp=480)
    # Tolerances (rad on a 2π move; measured errors in brackets): residues vs matrix
    # exponential 1e-11 [2.3e-12: round-off of the modal sums over 4000 steps of a 6 rad
    # signal]; matrix exponential vs adaptive integration 1e-12 [3e-14] in position and
    # 1e-10 rad/s [3e-12] in velocity.
    np.testing.assert_allclose(ana_l, zoh.output("load"), rtol=0, atol=1e-11)
    np.testing.assert_allclose(ana_m, zoh.output("motor"), rtol=0, atol=1e-11)
    k = ivp.shape[1]
    np.testing.assert_allclose(zoh.output("motor")[:k], ivp[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(zoh.output("load")[:k], ivp[2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(zoh.output("motor_vel")[:k], ivp[1], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ana_l[:k], ivp[2], rtol=0, atol=1e-11)
    # and the move does arrive
    assert ana_l[-1] == pytest.approx(2 * math.pi, abs=1e-7)


@pytest.mark.parametrize("p", [DEFAULT, HEAVY, SOFT, BeltDriveParams(D_L=0.0)],
                         ids=["default", "heavy-4-real", "soft", "undamped-load"])
def test_three_solutions_agree_on_random_zoh_inputs(p):
    rng = np.random.default_rng(11)
    u = np.cumsum(rng.normal(0, 0.01, 300))
    ana_m, ana_l, zoh, ivp = three_ways(p, u, TS, n_ivp=300)
    # |u| ≲ 0.2 rad; all three agree to ~1e-15 rad (measured): tolerance 1e-13 rad.
    tol = 1e-13
    np.testing.assert_allclose(ana_m, zoh.output("motor"), rtol=0, atol=tol)
    np.testing.assert_allclose(ana_l, zoh.output("load"), rtol=0, atol=tol)
    np.testing.assert_allclose(zoh.output("motor"), ivp[0], rtol=0, atol=tol)
    np.testing.assert_allclose(zoh.output("load"), ivp[2], rtol=0, atol=tol)
    np.testing.assert_allclose(ana_l, ivp[2], rtol=0, atol=tol)


def test_analytic_response_between_samples_and_after_the_input_ends():
    rng = np.random.default_rng(5)
    u = rng.normal(0, 0.1, 40)
    # reference: the matrix exponential on a grid of T/8, the input held at u[-1] afterwards
    uu = np.concatenate([u, np.full(40, u[-1])])
    fine = simulate_zoh(belt_state_space(DEFAULT), uu, TS, substeps=8,
                        x0=np.array([u[0], 0, u[0], 0]))
    idx = np.arange(0, fine.time.size, 3)         # mostly between samples, half after the end
    ana = analytic_response(load_transfer_function(DEFAULT), u, TS, fine.time[idx])
    np.testing.assert_allclose(ana, fine.output("load")[idx], rtol=0, atol=1e-12)
    assert fine.time[idx][-1] > 1.9 * u.size * TS


def test_analytic_response_starts_from_u_before():
    u = np.full(50, 0.3)
    t = np.arange(51) * TS
    ana = analytic_response(load_transfer_function(DEFAULT), u, TS, t, u_before=0.0)
    step = step_superposition(load_transfer_function(DEFAULT)).step(t)
    np.testing.assert_allclose(ana, 0.3 * step, rtol=0, atol=1e-13)
    assert ana[0] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("tf_of", [load_transfer_function, motor_transfer_function],
                         ids=["G_L", "G_M"])
@pytest.mark.parametrize("p", [DEFAULT, SOFT], ids=["default", "soft"])
def test_thesis_step_form_equals_residue_form(tf_of, p):
    tf = tf_of(p)
    sup = step_superposition(tf)
    form = thesis_step_form(tf)
    tau = np.linspace(0, 0.5, 2001)
    np.testing.assert_allclose(sup.dc * form.step(tau), sup.step(tau), rtol=0, atol=1e-12)
    # the step response starts at rest: g(0) = 0 (eq. 2.16 at τ = 0)
    assert 1 + form.A1 + form.A2 + form.A3 * np.sin(form.phi) == pytest.approx(0.0, abs=1e-12)
    assert 0 < form.xi < 1 and form.alpha1 > 0 and form.alpha2 > 0
    # an independent partial fraction for G_L = a0 / (a4 (s+α1)(s+α2)(s²+2ξω s+ω²)):
    # the coefficient of e^{−α1 τ} in the unit step response is Res(G/s, −α1)
    if tf_of is load_transfer_function:
        c = belt_coefficients(p)
        a1_, a2_, w, z = form.alpha1, form.alpha2, form.omega_L, form.xi
        A1 = c.a0 / (c.a4 * (-a1_) * (a2_ - a1_) * (a1_**2 - 2 * z * w * a1_ + w**2))
        assert form.A1 == pytest.approx(A1, rel=1e-8)
        # the exact step response through G's own definition: 2.12 at s → 0, τ → ∞
        assert form.step(np.array([50.0]))[0] == pytest.approx(1.0, abs=1e-12)


def test_heavy_damping_four_real_poles_still_solved_but_refused_by_thesis_form():
    tf = load_transfer_function(HEAVY)
    poles = tf.poles()
    assert np.all(np.abs(poles.imag) < 1e-9 * np.abs(poles))
    with pytest.raises(ParameterError, match="two real poles and one complex pair"):
        thesis_step_form(tf)
    with pytest.raises(ParameterError, match="poles"):
        thesis_step_form(motor_transfer_function(HEAVY))
    with pytest.raises(ParameterError, match="no oscillatory belt mode"):
        belt_mode(HEAVY)
    # analytic_response itself still works (checked against simulate_zoh in the test above)
    u = np.linspace(0, 1, 30)
    t = np.arange(31) * TS
    zoh = simulate_zoh(belt_state_space(HEAVY), u, TS)
    np.testing.assert_allclose(analytic_response(tf, u, TS, t, u_before=0.0), zoh.output("load"),
                               atol=1e-12)


def test_repeated_poles_are_refused_with_a_clear_message():
    double = TransferFunction([4.0], [1.0, 4.0, 4.0])    # (s + 2)²
    with pytest.raises(ParameterError, match="repeated pole.*distinct poles"):
        analytic_response(double, np.ones(5), 0.1, np.arange(5) * 0.1)
    with pytest.raises(ParameterError, match="repeated pole"):
        thesis_step_form(TransferFunction([16.0], np.poly([-2, -2, -1 + 1j, -1 - 1j]).real))


def test_analytic_response_refuses_improper_and_integrating_models_and_bad_times():
    with pytest.raises(ParameterError, match="strictly proper"):
        analytic_response(TransferFunction([1.0, 1.0], [1.0, 2.0]), np.ones(3), 0.1, [0.0])
    with pytest.raises(ParameterError, match="pole at s = 0"):
        analytic_response(TransferFunction([1.0], [1.0, 1.0, 0.0]), np.ones(3), 0.1, [0.0])
    with pytest.raises(ParameterError, match="t must be >= 0"):
        analytic_response(load_transfer_function(DEFAULT), np.ones(3), 0.1, [-0.1])


def test_default_belt_mode_near_465_hz_and_dominant_pole_near_minus_Kp():
    f, zeta = belt_mode(DEFAULT)
    assert f == pytest.approx(465.0, rel=0.01)
    assert 0 < zeta < 0.1        # lightly damped
    poles = load_transfer_function(DEFAULT).poles()
    slowest = poles[np.argmin(np.abs(poles))]
    assert abs(slowest.imag) < 1e-9
    assert slowest.real == pytest.approx(-DEFAULT.K_p, rel=0.1)   # docs/readings.md §1.1: "near −K_p"
    # and the pair of real poles + one complex pair that eqs. 2.16–2.17 assume
    assert int(np.sum(np.abs(poles.imag) < 1e-6)) == 2


# --------------------------------------------------------------------- parameters
UNITS = {"K_p": "1/s", "K_vg": "N·m·s/rad", "K_L": "N·m/rad", "D_L": "N·m·s/rad",
         "J_M": "kg·m²", "J_L": "kg·m²"}


@pytest.mark.parametrize("name", list(UNITS))
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), -1.0, 0.0])
def test_belt_params_reject_bad_values_naming_parameter_value_unit(name, bad):
    if name == "D_L" and bad == 0.0:
        # Reading: an undamped load is physical (D_L >= 0), so zero is accepted for D_L only.
        assert BeltDriveParams(D_L=0.0).D_L == 0.0
        return
    with pytest.raises(ParameterError) as e:
        BeltDriveParams(**{name: bad})
    msg = str(e.value)
    assert msg.startswith(name + " must be"), msg
    assert UNITS[name] in msg, msg
    assert f"got {bad:g}" in msg, msg


@pytest.mark.parametrize("bad", ["fast", None, True])
def test_belt_params_reject_non_numbers(bad):
    with pytest.raises(ParameterError, match="K_L must be a number"):
        BeltDriveParams(K_L=bad)


def test_gear_other_than_one_is_refused():
    with pytest.raises(ParameterError, match="gear must be 1"):
        BeltDriveParams(gear=2.0)
