"""models.lti and models.servo against independent methods.

- the state-space realisation is the same input-output map as num/den (evaluated at random
  complex s, no shared code path);
- the exact ZOH discretisation equals scipy.signal.cont2discrete;
- simulate_zoh equals a tight adaptive integration (scipy.integrate.solve_ivp, piecewise over
  each hold interval so no step straddles an input jump) and the closed-form step responses of
  the first- and second-order servo models of Appendix D.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from models.errors import ParameterError
from models.lti import StateSpace, TransferFunction, simulate_zoh
from models.servo import first_order, second_order

RNG_SEEDS = range(8)


def random_stable_tf(rng: np.random.Generator, n: int, proper: bool) -> TransferFunction:
    """A random stable SISO TF of order n (poles with real parts in [-50, -1])."""
    poles = []
    while len(poles) < n:
        if n - len(poles) >= 2 and rng.random() < 0.5:
            re, im = -rng.uniform(1, 50), rng.uniform(1, 80)
            poles += [re + 1j * im, re - 1j * im]
        else:
            poles.append(-rng.uniform(1, 50))
    den = np.real(np.poly(poles)) * rng.uniform(0.5, 3.0)
    m = n if proper else n - 1
    num = rng.normal(size=m + 1) * 10.0
    return TransferFunction(num, den)


def ss_frequency_response(ss: StateSpace, s: complex) -> np.ndarray:
    n = ss.n_states
    return ss.C @ np.linalg.solve(s * np.eye(n) - ss.A, ss.B) + ss.D


@pytest.mark.parametrize("seed", RNG_SEEDS)
@pytest.mark.parametrize("proper", [True, False])
def test_state_space_realisation_is_the_same_map_as_num_over_den(seed, proper):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    tf = random_stable_tf(rng, n, proper)
    ss = tf.to_state_space()
    assert ss.n_states == n
    for _ in range(10):
        s = complex(rng.normal(0, 30), rng.normal(0, 30))
        expected = np.polyval(tf.num, s) / np.polyval(tf.den, s)
        got = ss_frequency_response(ss, s)[0, 0]
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert tf(s) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(np.sort_complex(ss.poles()), np.sort_complex(tf.poles()),
                               rtol=1e-7, atol=1e-9)


def test_static_gain_tf_has_no_states():
    ss = TransferFunction([3.0], [2.0]).to_state_space()
    assert ss.n_states == 0
    assert ss.D[0, 0] == pytest.approx(1.5)


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_zoh_discretisation_equals_scipy_cont2discrete(seed):
    rng = np.random.default_rng(100 + seed)
    tf = random_stable_tf(rng, int(rng.integers(1, 6)), proper=True)
    ss = tf.to_state_space()
    T = float(rng.uniform(1e-4, 0.05))
    Ad, Bd = ss.discretize_zoh(T)
    Ad_ref, Bd_ref, *_ = scipy.signal.cont2discrete((ss.A, ss.B, ss.C, ss.D), T, method="zoh")
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-10, atol=1e-13)


def solve_ivp_zoh(ss: StateSpace, u: np.ndarray, T: float, x0: np.ndarray) -> np.ndarray:
    """States at t = kT, k = 0..N, integrating each hold interval separately (DOP853)."""
    x = np.array(x0, float)
    X = [x.copy()]
    b = ss.B[:, 0]
    for uk in u:
        sol = scipy.integrate.solve_ivp(lambda t, x: ss.A @ x + b * uk, (0.0, T), x,
                                        method="DOP853", rtol=1e-12, atol=1e-14)
        x = sol.y[:, -1]
        X.append(x.copy())
    return np.array(X).T


@pytest.mark.parametrize("seed", range(4))
def test_simulate_zoh_equals_solve_ivp(seed):
    rng = np.random.default_rng(200 + seed)
    tf = random_stable_tf(rng, int(rng.integers(2, 5)), proper=bool(seed % 2))
    ss = tf.to_state_space()
    T = 0.01
    u = rng.normal(size=60)
    x0 = rng.normal(size=ss.n_states)
    resp = simulate_zoh(ss, u, T, x0=x0)
    X_ref = solve_ivp_zoh(ss, u, T, x0)
    assert resp.states.shape == X_ref.shape == (ss.n_states, u.size + 1)
    np.testing.assert_allclose(resp.time, np.arange(u.size + 1) * T, rtol=0, atol=1e-15)
    scale = np.max(np.abs(X_ref))
    np.testing.assert_allclose(resp.states, X_ref, rtol=1e-10, atol=1e-10 * scale)
    # the output uses the input held from each instant on (right limit)
    u_right = np.concatenate([u, u[-1:]])
    Y_ref = ss.C @ X_ref + ss.D @ u_right[None, :]
    np.testing.assert_allclose(resp.outputs, Y_ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(Y_ref)))


@pytest.mark.parametrize("K_p", [1.0, 15.0, 80.0])
def test_first_order_step_is_one_minus_exp(K_p):
    T = 1e-3
    u = np.ones(400)
    resp = simulate_zoh(first_order(K_p), u, T)
    t = resp.time
    np.testing.assert_allclose(resp.outputs[0], 1.0 - np.exp(-K_p * t), rtol=0, atol=1e-12)


@pytest.mark.parametrize("K_p, K_v", [(15.0, 150.0),   # overdamped (the arms' default gains)
                                      (100.0, 50.0),   # underdamped
                                      (25.0, 100.0)])  # critically damped: s² + 100 s + 2500
def test_second_order_step_matches_closed_form(K_p, K_v):
    T = 5e-4
    u = np.ones(800)
    resp = simulate_zoh(second_order(K_p, K_v), u, T)
    t = resp.time
    wn = np.sqrt(K_p * K_v)
    zeta = K_v / (2 * wn)
    if zeta > 1 + 1e-12:
        p1 = -zeta * wn + wn * np.sqrt(zeta**2 - 1)
        p2 = -zeta * wn - wn * np.sqrt(zeta**2 - 1)
        y = 1 - (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p2 - p1)
    elif zeta < 1 - 1e-12:
        wd = wn * np.sqrt(1 - zeta**2)
        y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    else:
        y = 1 - np.exp(-wn * t) * (1 + wn * t)
    np.testing.assert_allclose(resp.outputs[0], y, rtol=0, atol=1e-11)


@pytest.mark.parametrize("substeps", [2, 3, 7])
def test_substeps_give_the_same_values_at_the_samples(substeps):
    rng = np.random.default_rng(7)
    ss = random_stable_tf(rng, 4, proper=True).to_state_space()
    u = rng.normal(size=50)
    T = 0.004
    x0 = rng.normal(size=4)
    coarse = simulate_zoh(ss, u, T, x0=x0)
    fine = simulate_zoh(ss, u, T, x0=x0, substeps=substeps)
    assert fine.time.size == u.size * substeps + 1
    np.testing.assert_allclose(fine.time[::substeps], coarse.time, atol=1e-15)
    np.testing.assert_allclose(fine.states[:, ::substeps], coarse.states, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fine.outputs[:, ::substeps], coarse.outputs, rtol=1e-10, atol=1e-12)
    # and the in-between points are the exact solution too (against solve_ivp on T/substeps)
    X_ref = solve_ivp_zoh(ss, np.repeat(u, substeps)[:20], T / substeps, x0)
    np.testing.assert_allclose(fine.states[:, :21], X_ref, rtol=1e-10, atol=1e-11)


def test_response_output_by_name():
    ss = StateSpace(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0], [2.0]]),
                    np.zeros((2, 1)), output_names=("x", "twice_x"))
    resp = simulate_zoh(ss, np.ones(10), 0.1)
    np.testing.assert_allclose(resp.output("twice_x"), 2 * resp.output("x"))
    with pytest.raises(KeyError, match="no output 'y'"):
        resp.output("y")


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("num, den, match", [
    ([1.0, 2.0, 3.0], [1.0, 1.0], "proper"),
    ([1.0], [0.0, 0.0], "denominator"),
    ([1.0], [1.0, float("nan")], "den must be finite"),
    ([float("inf")], [1.0, 1.0], "num must be finite"),
])
def test_bad_transfer_functions_are_refused(num, den, match):
    with pytest.raises(ParameterError, match=match):
        TransferFunction(np.array(num), np.array(den))


def test_bad_simulation_inputs_are_refused():
    tf = first_order(15.0)
    with pytest.raises(ParameterError, match="T must be > 0 s"):
        simulate_zoh(tf, np.ones(3), 0.0)
    with pytest.raises(ParameterError, match="T must be finite"):
        simulate_zoh(tf, np.ones(3), float("nan"))
    with pytest.raises(ParameterError, match="u must be finite.*index 1"):
        simulate_zoh(tf, np.array([1.0, np.nan, 1.0]), 0.1)
    with pytest.raises(ParameterError, match="x0 must have shape"):
        simulate_zoh(tf, np.ones(3), 0.1, x0=np.zeros(2))
    with pytest.raises(ParameterError, match="substeps"):
        simulate_zoh(tf, np.ones(3), 0.1, substeps=0)
    with pytest.raises(ParameterError, match="A must be square|shape"):
        StateSpace(np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((1, 2)), np.zeros((1, 1)))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_servo_gains_must_be_positive_and_finite(bad):
    with pytest.raises(ParameterError, match="K_p must be .*1/s"):
        first_order(bad)
    with pytest.raises(ParameterError, match="K_v must be .*1/s"):
        second_order(15.0, bad)
