"""The minimum-acceleration quartic (eqs 3.17–3.25) against independent derivations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.errors import ParameterError
from planners.quartic import (euler_knot_velocities, interpolate_knots, optimal_quartic_alpha,
                              quartic_acceleration, quartic_coefficients, quartic_peak_over_alpha,
                              quartic_position, quartic_velocity, samples_per_segment)

T = 0.1
TS = 0.002

finite = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(d0=finite, v0=finite, v1=finite)
def test_closed_form_equals_linear_solve_of_the_four_boundary_conditions(d0, v0, v1):
    # Second method: solve p(0)=d0, p'(0)=v0, p(T)=d0+v0 T, p'(T)=v1 for a0..a3 with α fixed
    # at eq. 3.23, then compare with eq. 3.25 and the coefficient formulas.
    f = (v1 - v0) / T
    alpha = float(optimal_quartic_alpha(f, T))
    A = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [1, T, T**2, T**3], [0, 1, 2 * T, 3 * T**2]])
    b = np.array([d0, v0, d0 + v0 * T - alpha * T**4, v1 - 4 * alpha * T**3])
    a = np.linalg.solve(A, b)
    coeffs = quartic_coefficients(d0, v0, f, T)
    np.testing.assert_allclose(coeffs[:4], a, rtol=1e-9, atol=1e-9)
    tau = np.linspace(0, T, 11)
    poly = a[0] + a[1] * tau + a[2] * tau**2 + a[3] * tau**3 + alpha * tau**4
    np.testing.assert_allclose(quartic_position(d0, v0, f, T, tau), poly, atol=1e-12)
    np.testing.assert_allclose(quartic_velocity(v0, f, T, T), v1, atol=1e-9)
    np.testing.assert_allclose(quartic_acceleration(f, T, np.array([0.0, T])), [-3 * f, 3 * f],
                               atol=1e-9)


@pytest.mark.parametrize("f", [0.3, -0.17, 2.0])
def test_eq_3_23_minimises_the_peak_acceleration_over_alpha(f):
    # Brute force over α: no α does better than α* = −f/(2T²) and its peak is 3|f|.
    a_star = -f / (2 * T * T)
    peak_star = quartic_peak_over_alpha(f, T, a_star)
    assert peak_star == pytest.approx(3 * abs(f), rel=1e-9)
    scan = a_star + np.linspace(-3, 3, 601) * abs(a_star)
    peaks = np.array([quartic_peak_over_alpha(f, T, a) for a in scan])
    assert peaks.min() >= peak_star - 1e-9
    assert abs(scan[np.argmin(peaks)] - a_star) <= 0.011 * abs(a_star)
    # the cubic (α = 0) peaks at 4|f|
    assert quartic_peak_over_alpha(f, T, 0.0) == pytest.approx(4 * abs(f), rel=1e-9)


def test_derivatives_are_consistent_with_finite_differences():
    d0, v0, f = 0.3, -0.2, 0.25
    h = 1e-6
    tau = np.linspace(0.01, 0.09, 9)
    dp = (quartic_position(d0, v0, f, T, tau + h) - quartic_position(d0, v0, f, T, tau - h)) / (2 * h)
    np.testing.assert_allclose(dp, quartic_velocity(v0, f, T, tau), atol=1e-7)
    dv = (quartic_velocity(v0, f, T, tau + h) - quartic_velocity(v0, f, T, tau - h)) / (2 * h)
    np.testing.assert_allclose(dv, quartic_acceleration(f, T, tau), atol=1e-6)


def _random_knots(rng, half=6, joints=3, f_lim=0.3):
    # Euler knots whose apparent accelerations are within f_lim, at rest at both ends: the
    # velocity walks away from 0 in steps <= f_lim·T and walks back the same way.
    steps = rng.uniform(-1, 1, (half, joints)) * f_lim * T
    w = np.cumsum(steps, axis=0)
    v = np.vstack([np.zeros((1, joints)), w, w[::-1], np.zeros((1, joints))])
    d = np.zeros_like(v)
    d[0] = rng.uniform(-1, 1, joints)
    for i in range(len(v) - 1):
        d[i + 1] = d[i] + v[i] * T
    return d, v


def test_interpolation_passes_knots_with_knot_velocities_and_peaks_at_3f():
    rng = np.random.default_rng(3)
    d, v = _random_knots(rng)
    s = interpolate_knots(d, v, T, TS)
    m = samples_per_segment(T, TS)
    assert m == 50
    n = len(d) - 1
    assert s.t.shape == (n * 50 + 1,)
    np.testing.assert_allclose(s.t[::m], np.arange(n + 1) * T, atol=1e-12)
    np.testing.assert_allclose(s.position[::m], d, atol=1e-12)
    np.testing.assert_allclose(s.velocity[::m], v, atol=1e-12)
    f = np.diff(v, axis=0) / T
    np.testing.assert_allclose(s.f, f)
    assert np.all(s.peak_acceleration <= 3 * np.max(np.abs(f), axis=0) + 1e-12)
    assert np.all(s.peak_acceleration <= 3 * 0.3 + 1e-12)
    # at rest at both ends
    np.testing.assert_allclose(s.velocity[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(s.velocity[-1], 0.0, atol=1e-15)
    # independent check of the sampled velocity/acceleration: finite differences of position
    vel_fd = np.gradient(s.position, TS, axis=0)
    assert np.max(np.abs(vel_fd[1:-1] - s.velocity[1:-1])) < 3 * 0.3 * TS
    # continuity of position and velocity across knots (C1), using one-sided limits
    left = quartic_velocity(v[:-1], f, T, T)
    np.testing.assert_allclose(left, v[1:], atol=1e-12)


def test_euler_knot_velocities_roundtrip():
    rng = np.random.default_rng(5)
    d, v = _random_knots(rng, half=3, joints=2)
    np.testing.assert_allclose(euler_knot_velocities(d, T, v_end=0.0), v, atol=1e-12)


def test_non_euler_knots_are_refused_naming_the_segment():
    d = np.array([0.0, 0.01, 0.03])
    v = np.array([0.1, 0.1, 0.0])  # segment 1 moves 0.02 but v·T = 0.01
    with pytest.raises(ParameterError, match="segment 1"):
        interpolate_knots(d, v, T, TS)


@pytest.mark.parametrize("T_bad, Ts_bad", [(0.1, 0.003), (0.1, 0.0), (-0.1, 0.002)])
def test_bad_timing_is_a_parameter_error(T_bad, Ts_bad):
    d = np.array([0.0, 0.0])
    with pytest.raises(ParameterError):
        interpolate_knots(d, np.zeros(2), T_bad, Ts_bad)


def test_bad_shapes_and_values():
    with pytest.raises(ParameterError, match="shape"):
        interpolate_knots(np.zeros(3), np.zeros(4), T, TS)
    with pytest.raises(ParameterError, match="finite"):
        interpolate_knots(np.array([0.0, np.nan]), np.zeros(2), T, TS)
    with pytest.raises(ParameterError, match="N >= 1"):
        interpolate_knots(np.zeros(1), np.zeros(1), T, TS)
