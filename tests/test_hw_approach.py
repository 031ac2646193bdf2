"""The approach move (issue 8, item 1): from the rig's held set-point to a plan's first
set-point, one trapezoid per joint, synchronised, at the rig's limits.

Checked against independent facts: the run's pre-flight check and our own first/second
differences at every sample (against fraction × the limits), exact ends, rest at both ends
(a move from rest under |a| <= a_max covers at most ½·a_max·T² in its first period), every
moving joint leaving its start at sample 1 and reaching its target at the same last sample, and
the duration against the closed-form minimum time of the slowest joint (d/v + v/a, or
2·sqrt(d/a) when v is never reached) rounded up to whole periods.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hw.approach import describe_approach, plan_approach
from hw.limits import check_plan
from hw.rigs import Encoder, JointLimits, RigSpec, rig_spec
from models.errors import ParameterError
from planners.plan import Plan

TOL = 1e-9
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def min_time(d: float, v: float, a: float) -> float:
    """Closed-form minimum time of a rest-to-rest move of length d under v, a."""
    return d / v + v / a if d >= v * v / a else 2.0 * math.sqrt(d / a)


def expected_periods(spec: RigSpec, q0: np.ndarray, q1: np.ndarray, f: float) -> float:
    """The slowest joint's minimum time, in periods (not rounded)."""
    return max(min_time(abs(b - a), f * lim.velocity, f * lim.acceleration)
               for a, b, lim in zip(q0, q1, spec.limits) if a != b) / spec.period


def assert_duration(plan: Plan, x: float) -> None:
    """N = ⌈x⌉; when x is a whole number up to float rounding, rounding may not tell ⌈x⌉ from
    x, and a move with no slack at all may need one period more (module docstring, step 4)."""
    n = plan.n - 1
    if abs(x - round(x)) <= 1e-9 * x:
        assert n in (max(1, round(x)), round(x) + 1), (n, x)
    else:
        assert n == max(1, math.ceil(x)), (n, x)
    assert plan.duration == pytest.approx(n * plan.ts, rel=1e-12)


def assert_sound(plan: Plan, spec: RigSpec, q0: np.ndarray, q1: np.ndarray, f: float) -> None:
    """Every property of a correct approach move that does not depend on how it was made."""
    T = spec.period
    assert plan.rig == spec.name and plan.planner == "approach"
    assert plan.joints == spec.joints and plan.ts == T
    u = plan.commands()
    assert u.shape == (plan.n, spec.n_joints)
    np.testing.assert_array_equal(u[0], q0)                    # exact ends
    np.testing.assert_array_equal(u[-1], q1)
    check_plan(spec, spec.joints, u, T)                         # the run's pre-flight check
    held = np.vstack([u[:1], u, u[-1:]])                        # at rest before and after
    v = np.diff(u, axis=0) / T
    a = np.diff(held, 2, axis=0) / T**2
    for j, lim in enumerate(spec.limits):
        vmax, amax = f * lim.velocity, f * lim.acceleration
        assert np.all(np.abs(v[:, j]) <= vmax * (1 + TOL)), (lim.name, np.max(np.abs(v[:, j])))
        assert np.all(np.abs(a[:, j]) <= amax * (1 + TOL)), (lim.name, np.max(np.abs(a[:, j])))
        # rest at both ends: at most ½·a·T² in the first and in the last period
        assert abs(u[1, j] - u[0, j]) <= 0.5 * amax * T**2 * (1 + TOL) + 1e-15 * abs(q0[j])
        assert abs(u[-1, j] - u[-2, j]) <= 0.5 * amax * T**2 * (1 + TOL) + 1e-15 * abs(q1[j])
        lo, hi = min(q0[j], q1[j]), max(q0[j], q1[j])
        assert lo <= u[:, j].min() and u[:, j].max() <= hi      # never beyond start or target
        assert lim.lower <= u[:, j].min() and u[:, j].max() <= lim.upper
        if q0[j] == q1[j]:
            assert np.all(u[:, j] == q0[j])                     # a joint already there holds


def assert_synchronised(plan: Plan, q0: np.ndarray, q1: np.ndarray) -> None:
    """Every joint that moves leaves its start at sample 1 and arrives at the last sample."""
    u = plan.commands()
    for j in np.flatnonzero(q0 != q1):
        assert u[1, j] != q0[j], plan.joints[j]
        assert u[-2, j] != q1[j], plan.joints[j]


def positions(spec: RigSpec) -> st.SearchStrategy:
    return st.tuples(*[st.floats(lim.lower, lim.upper) for lim in spec.limits]).map(np.array)


# --------------------------------------------------------------------------- closed cases
def test_belt_full_range_at_the_limits_is_the_thesis_trapezoid():
    """-100 → 100 rad at 100 rad/s, 2e4 rad/s²: 2 s + 5 ms = 16 040 periods of 125 µs exactly;
    the move cruises at the velocity limit and accelerates at the acceleration limit."""
    spec = rig_spec("belt")
    q0, q1 = np.array([-100.0]), np.array([100.0])
    p = plan_approach(spec, q0, q1)
    assert p is not None
    assert_sound(p, spec, q0, q1, 1.0)
    assert p.n - 1 == 16040 and p.duration == pytest.approx(2.005, rel=1e-12)
    u = p["belt.motor"]
    assert np.max(np.diff(u)) / spec.period == pytest.approx(100.0, rel=1e-9)
    assert np.max(np.abs(np.diff(u, 2))) / spec.period**2 == pytest.approx(2e4, rel=1e-6)
    # at t = 1 s it is on the cruise: -100 + ½·a·t_a² + v·(1 − t_a) with t_a = 5 ms
    assert u[8000] == pytest.approx(-100 + 0.5 * 2e4 * 0.005**2 + 100 * (1 - 0.005), abs=1e-9)


def test_belt_short_move_is_a_triangle_at_half_the_limits():
    """0.16 rad at 50 rad/s, 1e4 rad/s² is a triangle (0.16 < v²/a = 0.25 rad):
    2·sqrt(0.16/1e4) = 8 ms = 64 periods, peak speed a·4 ms = 40 rad/s at half time, halfway."""
    spec = rig_spec("belt")
    q0, q1 = np.array([3.0]), np.array([2.84])
    p = plan_approach(spec, q0, q1, fraction=0.5)
    assert_sound(p, spec, q0, q1, 0.5)
    assert_synchronised(p, q0, q1)
    assert p.n - 1 == 64
    u = p["belt.motor"]
    assert u[32] == pytest.approx(2.92, abs=1e-12)
    # the largest forward difference averages the peak's period: 40 − a·T/2 = 39.375 rad/s
    assert np.max(np.abs(np.diff(u))) / spec.period == pytest.approx(39.375, rel=1e-9)
    assert p.metrics["slowest_joint"] == "belt.motor"
    assert p.metrics["min_time"] == pytest.approx(0.008, rel=1e-12)


@pytest.mark.parametrize("rig, q0, q1", [
    ("arms", [0.0, 0.0, 0.0, 0.0], [1.0, -2.0, 0.3, 1e-4]),
    ("arms", [-1.5, 2.6, 1.2, -0.7], [1.5, -2.6, 1.2, -0.2]),     # B.alpha holds
    ("gantry", [0.0, 0.1, 0.4, 0.2], [0.4, 0.1, 0.0, 0.25]),       # A.y holds
    ("gantry", [0.05, 0.05, 0.35, 0.35], [0.35, 0.3, 0.05, 0.1]),
])
@pytest.mark.parametrize("f", [1.0, 0.37])
def test_four_joint_moves_finish_together_on_a_straight_line(rig, q0, q1, f):
    """The arms' and gantries' joints share their limits, so every joint keeps the slowest
    joint's time fractions: (u − start)/(target − start) is the same for every moving joint
    at every sample, a straight line in joint space; the slowest joint runs at its limits."""
    spec = rig_spec(rig)
    q0, q1 = np.array(q0), np.array(q1)
    p = plan_approach(spec, q0, q1, fraction=f)
    assert_sound(p, spec, q0, q1, f)
    assert_synchronised(p, q0, q1)
    assert_duration(p, expected_periods(spec, q0, q1, f))
    u = p.commands()
    moving = np.flatnonzero(q0 != q1)
    s = (u[:, moving] - q0[moving]) / (q1[moving] - q0[moving])
    np.testing.assert_allclose(s, s[:, :1].repeat(moving.size, axis=1), atol=1e-9)
    slow = int(np.argmax(np.abs(q1 - q0)))
    assert p.metrics["slowest_joint"] == spec.joints[slow]
    peak_a = np.max(np.abs(np.diff(u[:, slow], 2))) / spec.period**2
    assert peak_a == pytest.approx(f * spec.limits[slow].acceleration, rel=0.02)


def test_joints_with_different_limits_each_stay_within_their_own():
    """A rig whose joints differ: A.alpha (1 rad at 10 rad/s, 1 rad/s²) is a 2 s triangle,
    accelerating half the time; A.beta (1.9 rad at 1 rad/s, 100 rad/s², 1.91 s alone) would
    need 1.9 rad/s with the same time fractions, twice its limit. Using both of its limits in
    the same proportion it accelerates for v/a = 10 ms and cruises at 1.9/(2 − 0.01) rad/s."""
    spec = custom_rig([(-5, 5, 10.0, 1.0), (-5, 5, 1.0, 100.0), (-5, 5, 3.0, 7.0)], 1e-3)
    q0, q1 = np.array([0.0, 0.0, 1.0]), np.array([1.0, 1.9, -1.0])
    p = plan_approach(spec, q0, q1)
    assert_sound(p, spec, q0, q1, 1.0)
    assert_synchronised(p, q0, q1)
    assert p.n - 1 == 2000
    v = np.diff(p["A.beta"]) / spec.period
    assert np.max(v) == pytest.approx(1.9 / 1.99, rel=1e-9)
    a = np.diff(p["A.beta"], 2) / spec.period**2
    assert np.max(a) == pytest.approx(1.9 / 1.99 / 0.01, rel=1e-9)
    assert p.metrics["slowest_joint"] == "A.alpha"


def custom_rig(limits: list[tuple[float, float, float, float]], period: float) -> RigSpec:
    """A rig of 2–4 revolute joints with the given (lower, upper, velocity, acceleration)."""
    names = ("A.alpha", "A.beta", "B.alpha", "B.beta")[:len(limits)]
    lims = tuple(JointLimits(n, lo, hi, v, a, 1.0) for n, (lo, hi, v, a) in zip(names, limits))
    return RigSpec("custom", "none", period, lims, tuple(Encoder(n, n, 1e4) for n in names))


# --------------------------------------------------------------------------- properties
@pytest.mark.parametrize("rig", ["belt", "arms", "gantry"])
def test_random_moves_hold_every_limit_and_finish_together(rig):
    spec = rig_spec(rig)
    lo = np.array([lim.lower for lim in spec.limits])
    hi = np.array([lim.upper for lim in spec.limits])

    @FAST
    @given(q0=positions(spec), q1=positions(spec), f=st.floats(0.2, 1.0))
    @example(q0=lo, q1=hi, f=1.0)
    @example(q0=hi, q1=lo, f=0.2)
    @example(q0=lo, q1=lo + 5e-324, f=1.0)       # the smallest move there is
    def check(q0, q1, f):
        p = plan_approach(spec, q0, q1, fraction=f)
        if np.array_equal(q0, q1):
            assert p is None
            return
        assert_sound(p, spec, q0, q1, f)
        assert_duration(p, expected_periods(spec, q0, q1, f))
        d = np.abs(q1 - q0)
        if np.all((d == 0) | (d > 1e-6 * (hi - lo))):   # above rounding: visibly moving
            assert_synchronised(p, q0, q1)

    check()


@FAST
@given(lims=st.lists(st.tuples(st.floats(0.1, 10.0), st.floats(0.5, 50.0)), min_size=2,
                     max_size=4),
       data=st.data())
def test_random_limits_per_joint_hold_and_the_slowest_sets_the_duration(lims, data):
    spec = custom_rig([(-2.0, 2.0, v, a) for v, a in lims], 2e-3)
    q0 = data.draw(positions(spec))
    q1 = data.draw(positions(spec))
    f = data.draw(st.floats(0.3, 1.0))
    p = plan_approach(spec, q0, q1, fraction=f)
    if np.array_equal(q0, q1):
        assert p is None
        return
    assert_sound(p, spec, q0, q1, f)
    assert_duration(p, expected_periods(spec, q0, q1, f))


@FAST
@given(q0=st.floats(-100.0, 100.0), delta=st.floats(-1.0, 1.0), f=st.floats(0.002, 0.2))
@example(q0=99.0, delta=1.0, f=0.05)                 # 1 rad at 5 rad/s, 1000 rad/s²: 1605 periods
def test_small_fractions_far_from_zero_hold_the_limits(q0, delta, f):
    """Far from 0 (up to 100 rad) at a small fraction, float rounding of the positions is
    largest against the limits; they must hold at every sample all the same."""
    spec = rig_spec("belt")
    a, b = np.array([q0]), np.array([min(100.0, max(-100.0, q0 + delta))])
    p = plan_approach(spec, a, b, fraction=f)
    if a[0] == b[0]:
        assert p is None
        return
    assert_sound(p, spec, a, b, f)
    assert_duration(p, expected_periods(spec, a, b, f))


def test_small_fraction_on_a_move_of_whole_periods_still_holds_the_limits():
    """At 5 % of the belt's limits the 200 rad move takes 200/5 s + 5/1000 s = 320 040 periods
    exactly: no slack at all, where float rounding of the positions (≈ 2 ulp(100 rad)/T²) is
    near 1e-9 of the 1000 rad/s² limit; the limits must still hold, at the cost of at most
    one period."""
    spec = rig_spec("belt")
    q0, q1 = np.array([100.0]), np.array([-100.0])
    p = plan_approach(spec, q0, q1, fraction=0.05)
    assert_sound(p, spec, q0, q1, 0.05)
    assert p.n - 1 in (320040, 320041)


# --------------------------------------------------------------------------- no move, bad input
@pytest.mark.parametrize("rig", ["belt", "arms", "gantry"])
def test_no_move_needed_returns_none(rig):
    spec = rig_spec(rig)
    q = np.array([0.5 * (lim.lower + lim.upper) + 0.01 for lim in spec.limits])
    assert plan_approach(spec, q, q.copy()) is None
    assert plan_approach(spec, q, list(q), fraction=0.3) is None
    z = np.zeros(spec.n_joints) if rig != "gantry" else np.full(4, 0.1)
    assert plan_approach(spec, z, z) is None


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan"), float("inf"), "half"])
def test_fraction_outside_zero_to_one_is_refused_naming_value_and_rule(bad):
    with pytest.raises(ParameterError) as ei:
        plan_approach(rig_spec("belt"), np.array([0.0]), np.array([1.0]), fraction=bad)
    msg = str(ei.value)
    assert "fraction" in msg
    if isinstance(bad, float) and math.isfinite(bad):
        assert f"{bad:g}" in msg and "(0, 1]" in msg


def test_positions_outside_the_range_are_refused_naming_joint_value_unit_range():
    spec = rig_spec("gantry")
    ok = np.full(4, 0.2)
    with pytest.raises(ParameterError) as ei:
        plan_approach(spec, ok, np.array([0.2, 0.45, 0.2, 0.2]))
    msg = str(ei.value)
    assert "target" in msg and "'A.y'" in msg and "0.45 m" in msg and "[0, 0.4] m" in msg
    with pytest.raises(ParameterError) as ei:
        plan_approach(rig_spec("arms"), np.array([0.0, 0.0, -1.6, 0.0]), np.zeros(4))
    msg = str(ei.value)
    assert "start" in msg and "'B.alpha'" in msg and "-1.6 rad" in msg and "1.5708" in msg


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_positions_are_refused_naming_joint_and_value(bad):
    spec = rig_spec("arms")
    with pytest.raises(ParameterError) as ei:
        plan_approach(spec, np.zeros(4), np.array([0.0, bad, 0.0, 0.0]))
    msg = str(ei.value)
    assert "'A.beta'" in msg and "finite" in msg and str(bad) in msg


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros(5), np.zeros((4, 1)), 0.0, ["a"] * 4])
def test_wrongly_shaped_positions_are_refused_naming_the_shape(bad):
    spec = rig_spec("arms")
    with pytest.raises(ParameterError) as ei:
        plan_approach(spec, bad, np.zeros(4))
    msg = str(ei.value)
    assert "start" in msg and "A.alpha" in msg
    if not isinstance(bad, list):
        assert str(np.shape(bad)) in msg and "(4,)" in msg


def test_a_move_beyond_the_sample_budget_is_refused():
    """200 rad at 0.01 % of 100 rad/s is 20 000 s: 160 M belt samples, over the 2 M budget."""
    with pytest.raises(ParameterError, match="samples"):
        plan_approach(rig_spec("belt"), np.array([-100.0]), np.array([100.0]), fraction=1e-4)


# --------------------------------------------------------------------------- description, files
def test_description_names_duration_joints_ends_and_peaks_against_limits():
    spec = rig_spec("gantry")
    q0, q1 = np.array([0.0, 0.1, 0.4, 0.2]), np.array([0.4, 0.1, 0.0, 0.25])
    p = plan_approach(spec, q0, q1, fraction=0.5)
    text = describe_approach(p, spec)
    lines = text.splitlines()
    assert len(lines) == 2 + spec.n_joints
    # 0.4 m at 0.25 m/s, 5 m/s²: 0.4/0.25 + 0.25/5 = 1.65 s = 825 periods
    assert "1.65 s" in lines[0] and "826 samples" in lines[0] and "50 %" in lines[1]
    a_x = next(ln for ln in lines if "A.x" in ln)
    assert "0 m → 0.4 m" in a_x and "distance 0.4 m" in a_x
    assert "peak velocity 0.25 of 0.5 m/s (50 %)" in a_x
    assert "peak acceleration 5 of 10 m/s² (50 %)" in a_x
    assert "holds at 0.1 m" in next(ln for ln in lines if "A.y" in ln)
    belt = rig_spec("belt")
    text = describe_approach(plan_approach(belt, np.array([-100.0]), np.array([100.0])), belt)
    assert "-100 rad → 100 rad" in text and "of 100 rad/s (100 %)" in text
    assert "of 20000 rad/s² (100 %)" in text and "2.005 s" in text


def test_plan_records_its_parameters_and_saves(tmp_path):
    spec = rig_spec("arms")
    q0, q1 = np.zeros(4), np.array([1.0, -2.0, 0.0, 0.5])
    p = plan_approach(spec, q0, q1, fraction=0.8)
    assert p.params["fraction"] == 0.8
    assert p.params["start"] == dict(zip(spec.joints, q0.tolist()))
    assert p.params["target"] == dict(zip(spec.joints, q1.tolist()))
    assert p.params["limits"]["A.beta"] == {"velocity": 1.6, "acceleration": 4.0, "unit": "rad"}
    assert p.metrics["duration"] == pytest.approx(p.duration, rel=1e-12)
    assert p.metrics["peak_velocity"]["B.alpha"] == 0.0
    loaded = Plan.load(p.save(tmp_path / "approach"))
    np.testing.assert_array_equal(loaded.commands(), p.commands())
    assert loaded.planner == "approach" and loaded.joints == spec.joints


def test_a_rig_with_another_period_is_sampled_at_it():
    spec = rig_spec("gantry", period=1e-3)
    q0, q1 = np.full(4, 0.1), np.array([0.3, 0.1, 0.1, 0.1])
    p = plan_approach(spec, q0, q1)
    assert p.ts == 1e-3
    assert_sound(p, spec, q0, q1, 1.0)
    assert_duration(p, expected_periods(spec, q0, q1, 1.0))


def test_description_refuses_a_plan_of_another_rig():
    arms = rig_spec("arms")
    p = plan_approach(arms, np.zeros(4), np.ones(4))
    with pytest.raises(ParameterError, match="do not match"):
        describe_approach(p, rig_spec("gantry"))

