"""The feed-forward compensator F = H/G_L (eqs. 2.13–2.14) and the belt planner around it.

The claim of sec. 2.4.4 is that the compensated input u = F·r makes the load follow H·r.
With a sampled, zero-order-held u that holds up to the half-sample delay of the hold:

    θ_L(t) ≈ (H r)(t − T/2)                                       (ZOH ≈ delay of T/2)
    |(H r)(t − T/2) − (H r)(t)| ≤ (T/2) sup|d(Hr)/dt| ≤ (T/2) v_max

because H's impulse response γ⁴τ³e^{γτ}/3! is non-negative with unit area, so H cannot raise
the peak of ṙ (≤ v_max) nor of r̈ (≤ a_max). The second-order remainder of the hold and the
linear interpolation of r between samples (≤ a_max T²/8) are bounded by a_max T²/8 each, by
the same positivity. So at every sample |θ_L − H·r| ≤ (T/2) v_max + 2·a_max T²/8, and
|θ_L(t) − (H r)(t − T/2)| ≤ 2·a_max T²/8 — both checked below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.belt import (BeltDriveParams, analytic_response, belt_state_space,
                         load_transfer_function, motor_transfer_function)
from models.errors import InfeasibleError, ParameterError
from models.lti import TransferFunction, simulate_zoh
from planners.belt import BeltMoveSpec, plan_belt
from planners.compensator import (check_sampling, compensate, compensator_transfer_function,
                                  desired_filter, input_demand)

P = BeltDriveParams()
TS = 125e-6
GAMMA = -130.0


@pytest.mark.parametrize("gamma", [-130.0, -40.0, -600.0])
@pytest.mark.parametrize("p", [P, BeltDriveParams(K_L=20.0, J_L=4e-5), BeltDriveParams(D_L=0.2, K_vg=0.2)],
                         ids=["default", "soft-heavy-load", "four-real-poles"])
def test_F_times_G_L_is_H_at_random_s(gamma, p):
    F = compensator_transfer_function(p, gamma)
    G = load_transfer_function(p)
    H = desired_filter(gamma)
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = complex(*rng.normal(0, 2000, 2))
        assert F(s) * G(s) == pytest.approx(H(s), rel=1e-9)
        assert H(s) == pytest.approx(gamma**4 / (s - gamma) ** 4, rel=1e-12)   # eq. 2.14
    assert F.dc_gain() == pytest.approx(1.0) and H.dc_gain() == pytest.approx(1.0)
    np.testing.assert_allclose(H.poles(), gamma, rtol=1e-3)      # four coincident poles


def H_of_r(r: np.ndarray, gamma: float, T: float, substeps: int) -> np.ndarray:
    """H applied to the linear interpolation of the samples r, exactly, on a T/substeps grid."""
    H = desired_filter(gamma)
    H_over_s = TransferFunction(H.num, np.concatenate([H.den, [0.0]])).to_state_space()
    return r[0] + simulate_zoh(H_over_s, np.diff(r) / T, T, substeps=substeps).outputs[0]


@pytest.mark.parametrize("q_to, v_max, a_max", [(2 * math.pi, 24.0, 4314.0),   # Table 2.1
                                                (0.1, 24.0, 4314.0),           # triangular
                                                (-1.0, 2.4, 431.4)])           # slow, negative
def test_compensated_input_makes_the_load_follow_H_r(q_to, v_max, a_max):
    plan = plan_belt(BeltMoveSpec(q_to=q_to, v_max=v_max, a_max=a_max))
    u, r = np.asarray(plan["belt.motor"]), np.asarray(plan["belt.reference"])
    # the exact model (matrix exponential) at T/2 resolution
    resp = simulate_zoh(belt_state_space(P), u, TS, x0=np.array([u[0], 0, u[0], 0]), substeps=2)
    theta = resp.output("load")
    hr = H_of_r(r, GAMMA, TS, substeps=2)
    n = hr.size
    err = theta[:n:2] - hr[::2]                      # at the sample instants
    bound = TS / 2 * v_max + 2 * a_max * TS**2 / 8
    assert np.max(np.abs(err)) <= bound
    # the error really is the half-sample delay: θ_L(t) vs (H r)(t − T/2)
    shifted = theta[1:n] - hr[: n - 1]
    assert np.max(np.abs(shifted)) <= 2 * a_max * TS**2 / 8
    # ... and it is not the bare tracking error of the uncompensated servo (which lags by
    # far more than half a sample): sanity that the test can tell them apart
    r_resp = simulate_zoh(belt_state_space(P), r, TS, x0=np.array([r[0], 0, r[0], 0]))
    assert np.max(np.abs(r_resp.output("load")[:r.size] - hr[::2][:r.size])) > 10 * bound
    # final position: the command ends at q_to, the load settles there exactly
    assert u[-1] == pytest.approx(q_to, abs=1e-8 * abs(q_to))
    settle = np.concatenate([u, np.full(int(0.5 / TS), u[-1])])
    t_end = np.array([settle.size * TS])
    final = analytic_response(load_transfer_function(P), settle, TS, t_end)[0]
    assert final == pytest.approx(q_to, abs=1e-8 * abs(q_to))


def test_compensate_is_F_applied_to_the_interpolated_reference():
    # second method, independent of our LTI code: scipy.signal.lsim with interp=True treats the
    # input as linear between samples (the first-order hold the compensator claims) and
    # integrates F itself (biproper, starting at rest at r[0]), at the sample instants
    import scipy.signal

    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    r = np.asarray(plan["belt.reference"])[:200]
    u = compensate(P, GAMMA, r, TS)
    F = compensator_transfer_function(P, GAMMA)
    t = np.arange(r.size) * TS
    _, y, _ = scipy.signal.lsim((F.num, F.den), r - r[0], t, interp=True)
    expected = r[0] + y
    # (agrees to ~4e-14 rad; a zero-order-hold reading of the same F would be 2e-3 rad off)
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-10)


def test_demand_report_equals_torque_of_the_simulated_model():
    plan = plan_belt(BeltMoveSpec(q_to=0.5))
    u = np.asarray(plan["belt.motor"])
    dem = input_demand(P, u, TS, substeps=4)
    # independent: θ_M and θ̇_M by residues (G_M and s·G_M), torque by eq. 2.6
    t = np.arange(4 * u.size + 1) * TS / 4
    GM = motor_transfer_function(P)
    sGM = TransferFunction(np.polymul(GM.num, [1.0, 0.0]), GM.den)
    th = analytic_response(GM, u, TS, t)
    om = analytic_response(sGM, u, TS, t)
    k = np.minimum(np.floor(t / TS + 1e-9).astype(int), u.size - 1)
    tau = P.K_p * P.K_vg * (u[k] - th) - P.K_vg * om
    j = int(np.argmax(np.abs(tau)))
    assert dem.peak_torque == pytest.approx(abs(tau[j]), rel=1e-9)
    assert dem.t_peak_torque == pytest.approx(t[j], abs=1e-12)
    assert dem.peak_motor_speed == pytest.approx(np.max(np.abs(om)), rel=1e-9)
    assert dem.peak_input_rate == pytest.approx(np.max(np.abs(np.diff(u))) / TS, rel=1e-12)
    assert plan.metrics["command_demand"]["peak_torque"] == pytest.approx(
        input_demand(P, u, TS).peak_torque, rel=1e-12)


def test_torque_limit_refusal_names_torque_and_time():
    free = plan_belt(BeltMoveSpec(q_to=2 * math.pi))
    dem = free.metrics["command_demand"]
    limit = 0.5 * dem["peak_torque"]
    with pytest.raises(InfeasibleError) as e:
        plan_belt(BeltMoveSpec(q_to=2 * math.pi, torque_limit=limit))
    msg = str(e.value)
    assert "N·m" in msg and "torque" in msg
    assert f"{dem['peak_torque']:.4g} N·m" in msg
    assert f"t = {dem['t_peak_torque']:.4g} s" in msg
    assert f"{limit:g}" in msg
    # a limit above the demand plans fine
    plan_belt(BeltMoveSpec(q_to=2 * math.pi, torque_limit=2 * dem["peak_torque"]))


def test_speed_limit_refusal_names_speed_and_time():
    with pytest.raises(InfeasibleError, match=r"rad/s of motor speed at t = .* s, above speed_limit = 10"):
        plan_belt(BeltMoveSpec(q_to=2 * math.pi, speed_limit=10.0))


@pytest.mark.parametrize("gamma, match", [
    (0.0, r"gamma must be < 0 rad/s.*got 0"),
    (5.0, r"gamma must be < 0 rad/s.*got 5"),
    (float("nan"), r"gamma must be finite \W*rad/s\W*, got nan"),
    (float("-inf"), r"gamma must be finite"),
])
def test_bad_gamma_is_refused(gamma, match):
    with pytest.raises(ParameterError, match=match):
        desired_filter(gamma)
    with pytest.raises(ParameterError, match=match):
        BeltMoveSpec(q_to=1.0, gamma=gamma)


@pytest.mark.parametrize("ts", [0.01, 1e-3, 2.2e-4])
def test_too_coarse_sampling_is_refused(ts):
    # the belt mode (465 Hz) needs >= 10 samples per period: ts <= ~214 µs
    with pytest.raises(ParameterError, match=r"ts = .* µs is too coarse.*465.*Hz.*ts <= 21\d\.?\d* µs"):
        BeltMoveSpec(q_to=1.0, ts=ts)
    with pytest.raises(ParameterError, match="too coarse"):
        compensate(P, GAMMA, np.zeros(10), ts)
    # without compensation the same sampling is allowed (nothing is inverted)
    BeltMoveSpec(q_to=1.0, ts=ts, compensate=False)


def test_sampling_rule_also_covers_fast_filter_poles():
    check_sampling(P, -130.0, 2e-4)
    with pytest.raises(ParameterError, match="too coarse"):
        check_sampling(P, -5000.0, 2e-4)   # |γ| = 5000 rad/s > the belt mode


def test_reference_must_be_finite():
    with pytest.raises(ParameterError, match="reference must be finite.*index 2"):
        compensate(P, GAMMA, np.array([0.0, 0.1, np.nan]), TS)


@pytest.mark.parametrize("gamma", [-130.0, -60.0])
def test_tail_settles_within_tolerance(gamma):
    spec = BeltMoveSpec(q_to=0.3, gamma=gamma)
    plan = plan_belt(spec)
    u, r = np.asarray(plan["belt.motor"]), np.asarray(plan["belt.reference"])
    n_move = int(math.ceil(plan.metrics["move_time"] / TS - 1e-9)) + 1
    assert r.size > n_move and np.all(r[n_move:] == spec.q_to)     # r held during the tail
    tol = spec.tail_tolerance * max(1.0, abs(spec.q_to))
    tail = u[-max(1, (u.size - n_move) // 10):]
    assert np.max(np.abs(tail - spec.q_to)) <= tol
    # independent check that it *stays* settled: compensate a much longer reference and
    # look beyond the plan's end
    longer = np.concatenate([r, np.full(4000, spec.q_to)])
    u_long = compensate(P, gamma, longer, TS)
    np.testing.assert_allclose(u_long[: u.size], u, rtol=0, atol=1e-12)
    assert np.max(np.abs(u_long[u.size:] - spec.q_to)) <= tol
    # the tail is not absurdly long either: within the doubling rule's first guess ×2
    assert (u.size - n_move) * TS <= 2 * 30.0 / abs(gamma) + TS
