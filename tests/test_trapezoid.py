"""The trapezoidal minimum-time move (eqs. 2.1–2.5): properties at every sample, and the
duration against two independent oracles (a closed form and Ruckig with an infinite jerk
limit, which then solves the same second-order minimum-time problem)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ruckig
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from models.errors import ParameterError
from planners.trapezoid import trapezoid

SLACK = 1e-9

positions = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
v_maxes = st.floats(0.05, 60.0)
a_maxes = st.floats(0.5, 2e4)
samples = st.integers(3, 3000)            # samples per move (keeps every example fast)
fractions = st.floats(0.0, 0.999)


def ruckig_duration(q0: float, q1: float, v: float, a: float) -> float:
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [q0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [q1], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [math.inf]
    traj = ruckig.Trajectory(1)
    res = ruckig.Ruckig(1).calculate(inp, traj)
    assert res in (ruckig.Result.Working, ruckig.Result.Finished), res
    return float(traj.duration)


def closed_form_duration(d: float, v: float, a: float) -> float:
    return d / v + v / a if d >= v * v / a else 2.0 * math.sqrt(d / a)


@settings(max_examples=150, deadline=None)
@given(q0=positions, q1=positions, v=v_maxes, a=a_maxes, n=samples, frac=fractions)
@example(q0=0.0, q1=2 * math.pi, v=24.0, a=4314.0, n=2139, frac=0.0)     # Table 2.1
@example(q0=0.0, q1=-0.1, v=24.0, a=4314.0, n=77, frac=0.5)             # short, negative
def test_every_sample_respects_the_limits_and_the_boundaries(q0, q1, v, a, n, frac):
    assume(abs(q1 - q0) > 1e-6)
    prof = trapezoid(q0, q1, v, a)
    T = prof.duration / (n + frac)
    t, r = prof.sample(T)
    # eq. 2.5: t = iT, i = 0..⌈duration/T⌉ (the ceiling ignores 1e-9 T of excess, so the
    # last instant may fall that much short); first and last samples are exactly the ends
    assert t[0] == 0.0 and t[-1] >= prof.duration - 1.001e-9 * T
    assert t[-1] < prof.duration + T
    np.testing.assert_allclose(np.diff(t), T, rtol=1e-12)
    assert r[0] == q0 and r[-1] == q1
    # eqs. 2.1–2.2 at every sample (first and second differences). Besides the relative
    # slack, allow the round-off of the differences themselves: each sample carries up to
    # ½ ulp of max|r|, so Δr is off by ≤ 2 eps max|r| and Δ²r by ≤ 4 eps max|r|.
    roff = np.finfo(float).eps * max(np.max(np.abs(r)), 1e-300)
    vel = np.diff(r) / T
    acc = np.diff(r, 2) / T**2
    assert np.max(np.abs(vel)) <= v * (1 + SLACK) + 2 * roff / T
    assert np.max(np.abs(acc)) <= a * (1 + SLACK) + 4 * roff / T**2
    # rest to rest: the analytic velocity is 0 at both ends, and the motion is monotone
    assert prof.velocity(np.array([0.0, prof.duration])) == pytest.approx([0.0, 0.0], abs=1e-12 * v)
    s = np.sign(q1 - q0)
    assert np.all(s * np.diff(r) >= -1e-12 * abs(q1 - q0))
    # the duration: Ruckig (jerk = ∞) and the closed form
    d = abs(q1 - q0)
    assert prof.duration == pytest.approx(closed_form_duration(d, v, a), rel=1e-12)
    assert prof.duration == pytest.approx(ruckig_duration(q0, q1, v, a), rel=1e-9)


@settings(max_examples=150, deadline=None)
@given(q0=positions, q1=positions, v=v_maxes, a=a_maxes)
def test_triangular_exactly_when_the_distance_is_too_short(q0, q1, v, a):
    d = abs(q1 - q0)
    assume(d > 1e-9)
    assume(abs(d - v * v / a) > 1e-9 * d)   # away from the boundary (tested below)
    prof = trapezoid(q0, q1, v, a)
    assert prof.triangular == (d < v * v / a)
    assert prof.t_cruise >= 0.0
    if prof.triangular:
        assert prof.v_peak == pytest.approx(math.sqrt(a * d), rel=1e-12)
        assert prof.v_peak < v
    else:
        assert prof.v_peak == v
        assert prof.t_cruise == pytest.approx(d / v - v / a, rel=1e-9, abs=1e-15)
    # the analytic acceleration is ±a_max or 0 (eq. 2.3), integrating to the velocity
    tt = np.linspace(0, prof.duration, 4001)
    acc = prof.acceleration(tt[:-1])
    assert set(np.unique(np.abs(acc))) <= {0.0, a}
    vel = prof.velocity(tt)
    assert np.max(np.abs(vel)) <= prof.v_peak * (1 + 1e-12)
    # position is the integral of velocity (trapezoid rule, error O(h²·a))
    h = tt[1] - tt[0]
    integ = prof.q0 + np.concatenate([[0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * h)])
    np.testing.assert_allclose(prof.position(tt), integ, rtol=0, atol=a * h**2 + 1e-12 * d)


@settings(max_examples=200, deadline=None)
@given(v=v_maxes, a=a_maxes, sign=st.sampled_from([1.0, -1.0]))
@example(v=47.365793729388905, a=4393.475344061835, sign=1.0)
def test_at_the_boundary_distance_the_cruise_is_never_negative(v, a, sign):
    # d = v²/a exactly: triangle and trapezoid coincide; the cruise time must be 0, not
    # a negative round-off (which would make the phases overlap).
    d = v * v / a
    prof = trapezoid(0.0, sign * d, v, a)
    assert prof.t_cruise >= 0.0, f"t_cruise = {prof.t_cruise!r} < 0"
    assert prof.v_peak == pytest.approx(v, rel=1e-12)
    assert prof.duration == pytest.approx(2 * v / a, rel=1e-12)


def test_negative_move_mirrors_the_positive_one():
    up = trapezoid(1.0, 4.0, 2.0, 3.0)
    down = trapezoid(4.0, 1.0, 2.0, 3.0)
    assert down.duration == up.duration and down.direction == -1.0
    t = np.linspace(0, up.duration, 101)
    np.testing.assert_allclose(down.position(t), 5.0 - up.position(t), atol=1e-12)
    np.testing.assert_allclose(down.velocity(t), -up.velocity(t), atol=1e-12)
    np.testing.assert_allclose(down.acceleration(t), -up.acceleration(t), atol=1e-12)
    # outside the move: q0 before, q1 after
    assert down.position(np.array([-1.0, up.duration + 1]))[0] == 4.0
    assert down.position(np.array([up.duration + 1]))[0] == 1.0


def test_thesis_move_numbers():
    prof = trapezoid(0.0, 2 * math.pi, 24.0, 4314.0)
    assert not prof.triangular
    assert prof.t_acc == pytest.approx(24.0 / 4314.0)
    assert prof.duration == pytest.approx(2 * math.pi / 24 + 24 / 4314, rel=1e-14)
    np.testing.assert_allclose(prof.switch_times(),
                               [0, prof.t_acc, prof.duration - prof.t_acc, prof.duration])


@pytest.mark.parametrize("kwargs, match", [
    (dict(v_max=0.0), r"v_max must be > 0 rad/s, got 0"),
    (dict(v_max=-1.0), r"v_max must be > 0 rad/s, got -1"),
    (dict(v_max=float("nan")), r"v_max must be finite \W*rad/s\W*, got nan"),
    (dict(a_max=-4314.0), r"a_max must be > 0 rad/s², got -4314"),
    (dict(a_max=float("inf")), r"a_max must be finite \W*rad/s²\W*, got inf"),
    (dict(q1=float("nan")), r"q_to must be finite \W*rad\W*, got nan"),
    (dict(q0=float("-inf")), r"q_from must be finite \W*rad\W*, got -inf"),
    (dict(q1=0.0), r"move distance is 0 rad"),
    (dict(q1="far"), r"q_to must be a number"),
])
def test_bad_input_names_parameter_unit_and_rule(kwargs, match):
    args = dict(q0=0.0, q1=1.0, v_max=24.0, a_max=4314.0) | kwargs
    with pytest.raises(ParameterError, match=match):
        trapezoid(**args)


def test_unit_appears_in_messages_for_linear_axes():
    with pytest.raises(ParameterError, match=r"a_max must be > 0 m/s²"):
        trapezoid(0.0, 1.0, 1.0, 0.0, unit="m")


@pytest.mark.parametrize("T, match", [(0.0, "T must be > 0 s"), (-1e-3, "T must be > 0 s"),
                                      (float("nan"), r"T must be finite \W*s\W*, got nan")])
def test_bad_sampling_time(T, match):
    with pytest.raises(ParameterError, match=match):
        trapezoid(0.0, 1.0, 1.0, 1.0).sample(T)
