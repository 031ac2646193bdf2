"""models/arm_servo.py: the 2nd-order servo model against closed-form responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.arm import DualArmParams
from models.arm_servo import (contour_distance, relative_position, simulate_second_order,
                              tracking_errors)
from models.errors import ParameterError

KP, KV, TS = 15.0, 150.0, 0.002


def test_step_matches_the_closed_form_of_two_real_poles():
    n = 1500
    u = np.full(n, 1.0)
    u[0] = 0.0                                      # step held from t = TS on
    r = simulate_second_order({"j": u}, TS, KP, KV)
    p1, p2 = np.roots([1.0, KV, KP * KV])           # both real for these gains
    t = np.clip(r.t - TS, 0, None)
    y = 1 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)
    np.testing.assert_allclose(r.position["j"], y, atol=1e-10)
    dy = (p1 * p2 * (np.exp(p1 * t) - np.exp(p2 * t))) / (p1 - p2)
    np.testing.assert_allclose(r.velocity["j"][1:], dy[1:], atol=1e-8)


def test_ramp_lags_by_v_over_kp():
    t = np.arange(4000) * TS
    u = 0.3 + 0.1 * t
    r = simulate_second_order({"j": u}, TS, KP, KV)
    # exact ZOH of a ramp lags the continuous ramp by v/K_p plus half a sample of hold
    lag = u[-1] - r.position["j"][-1]
    assert lag == pytest.approx(0.1 / KP + 0.1 * TS / 2, rel=1e-4)


def test_starts_at_rest_at_the_first_command_and_settles():
    u = np.full(10, 0.7)
    r = simulate_second_order({"a": u, "b": u * 2}, TS, KP, KV, settle=0.1)
    assert r.t.size == 10 + 50
    np.testing.assert_allclose(r.position["a"], 0.7)
    np.testing.assert_allclose(r.position["b"], 1.4)
    np.testing.assert_allclose(r.velocity["a"], 0.0, atol=1e-15)


def test_relative_position_is_zero_at_start_and_errors_are_differences():
    rig = DualArmParams()
    q = rig.start_configuration()
    rx, ry = relative_position(rig, {k: np.array([v]) for k, v in q.items()})
    assert abs(rx[0]) < 1e-12 and abs(ry[0]) < 1e-12
    ex, ey = tracking_errors((np.array([1.0, 2.0]), np.array([0.0, 1.0])),
                             (np.array([0.5, 2.0]), np.array([0.0, 0.0])))
    np.testing.assert_allclose(ex, [0.5, 0.0])
    np.testing.assert_allclose(ey, [0.0, 1.0])


def test_contour_distance_to_a_circle():
    th = np.linspace(0, 2 * math.pi, 20001)
    circle = (np.cos(th), np.sin(th))
    d = contour_distance((np.array([0.0, 2.0, 0.5]), np.array([0.0, 0.0, 0.0])), circle)
    np.testing.assert_allclose(d, [1.0, 1.0, 0.5], atol=1e-7)


def test_bad_input_is_named():
    with pytest.raises(ParameterError, match="ts must be > 0"):
        simulate_second_order({"j": np.zeros(3)}, 0.0, KP, KV)
    with pytest.raises(ParameterError, match="command 'j'"):
        simulate_second_order({"j": np.array([0.0, np.nan])}, TS, KP, KV)
    with pytest.raises(ParameterError, match="samples"):
        simulate_second_order({"a": np.zeros(3), "b": np.zeros(4)}, TS, KP, KV)
