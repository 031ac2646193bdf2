"""The cooperative specification (eqs 3.3–3.6) against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.errors import ParameterError
from planners.coop_trajectory import CoopTrajectory
from planners.locus import arc_chain, s_locus


def test_s_locus_default_duration_matches_L_over_v_plus_v_over_a():
    c = CoopTrajectory(s_locus(0.01))
    L = 2.5 * math.pi * 0.01
    assert c.length == pytest.approx(L)
    assert c.duration == pytest.approx(L / 0.035 + 0.035 / 0.08, rel=1e-12)
    assert c.duration == pytest.approx(2.68, abs=0.005)  # docs/readings.md §1.2


def test_speed_and_tangential_acceleration_respect_eqs_3_5_3_6_and_integrate_to_the_length():
    c = CoopTrajectory(s_locus(0.01))
    t = np.linspace(-0.2, c.duration + 0.2, 20001)
    v = c.speed(t)
    a = c.tangential_acceleration(t)
    assert v.max() <= 0.035 + 1e-12 and v.min() >= 0.0
    assert np.abs(a).max() <= 0.08 + 1e-12
    # trapezoid integral of speed == arc length travelled
    s_int = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    np.testing.assert_allclose(s_int[-1], c.length, rtol=1e-6)
    np.testing.assert_allclose(c.arc_length(t), s_int, atol=1e-8)


def test_position_velocity_acceleration_are_consistent_by_finite_differences():
    c = CoopTrajectory(s_locus(0.01))
    t = np.linspace(0.05, c.duration - 0.05, 97)
    h = 1e-5
    v_fd = (c.position(t + h) - c.position(t - h)) / (2 * h)
    np.testing.assert_allclose(v_fd, c.velocity(t), atol=2e-6)  # O(κv²h) at the S junction
    a_fd = (c.velocity(t + h) - c.velocity(t - h)) / (2 * h)
    # skip the instants where s̈ or the curvature jumps
    t1, t2 = c.profile.t_acc, c.profile.t_acc + c.profile.t_cruise
    s_mid = c.length / 2
    smooth = (np.abs(t - t1) > 2 * h) & (np.abs(t - t2) > 2 * h) & (np.abs(c.arc_length(t) - s_mid) > 1e-6)
    np.testing.assert_allclose(a_fd[smooth], c.acceleration(t)[smooth], atol=1e-5)
    # at cruise on an arc the relative acceleration is the centripetal v²/r (docs/readings.md §1.2)
    tc = np.array([1.0])
    assert np.linalg.norm(c.acceleration(tc)) == pytest.approx(0.035**2 / 0.01, rel=1e-9)


def test_start_and_end_at_rest_and_held_outside():
    c = CoopTrajectory(s_locus(0.01))
    np.testing.assert_allclose(c.position(np.array([-1.0, 0.0])), 0.0, atol=1e-15)
    end = c.locus.end_point
    np.testing.assert_allclose(c.position(np.array([c.duration, c.duration + 5])), [end, end],
                               atol=1e-12)
    np.testing.assert_allclose(c.velocity(np.array([0.0, c.duration, 9.0])), 0.0, atol=1e-15)


def test_knots_at_T_with_the_last_at_the_end():
    c = CoopTrajectory(s_locus(0.01))
    k = c.knots(0.1)
    assert k.n_segments == math.ceil(c.duration / 0.1)
    np.testing.assert_allclose(k.t, np.arange(k.n_segments + 1) * 0.1)
    np.testing.assert_allclose(k.position[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(k.position[-1], c.locus.end_point, atol=1e-15)
    np.testing.assert_allclose(k.position[1:-1], c.position(k.t[1:-1]), atol=1e-15)
    assert np.all(np.diff(k.s) > 0)


def test_short_straight_locus_is_triangular():
    line = arc_chain(0.0, [(0.0, 0.01)], name="line")
    c = CoopTrajectory(line, v_max=0.035, a_max=0.08)  # v²/a = 0.0153 > 0.01: no cruise
    assert c.profile.triangular
    assert c.duration == pytest.approx(2 * math.sqrt(0.01 / 0.08))
    t = np.linspace(0, c.duration, 1001)
    np.testing.assert_allclose(c.position(t)[:, 1], 0.0, atol=1e-15)
    assert c.speed(t).max() == pytest.approx(math.sqrt(0.01 * 0.08), rel=1e-3)


def test_scaled_multiplies_both_limits():
    c = CoopTrajectory(s_locus(0.01)).scaled(1.2)
    assert (c.v_max, c.a_max) == pytest.approx((0.042, 0.096))


@pytest.mark.parametrize("kw, match", [({"v_max": 0.0}, "v_max"), ({"a_max": -1.0}, "a_max"),
                                       ({"v_max": float("nan")}, "v_max")])
def test_bad_limits(kw, match):
    with pytest.raises(ParameterError, match=match):
        CoopTrajectory(s_locus(0.01), **kw)


def test_bad_locus_and_times():
    with pytest.raises(ParameterError, match="Locus"):
        CoopTrajectory("s")  # type: ignore[arg-type]
    c = CoopTrajectory(s_locus(0.01))
    with pytest.raises(ParameterError, match="t must be finite"):
        c.position(np.array([0.0, np.inf]))
    with pytest.raises(ParameterError, match="T must be > 0"):
        c.knots(0.0)
