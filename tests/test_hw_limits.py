"""Pre-flight refusal names joint, sample and limit; run-time checks; rig descriptions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hw.limits import LimitViolation, check_feedback, check_plan, check_setpoint
from hw.rigs import rig_spec
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan


def belt_plan(u: np.ndarray, ts: float = 125e-6) -> Plan:
    t = np.arange(u.size) * ts
    return Plan("belt", "test", t, {"belt.motor": u}, ("belt.motor",), ts)


def test_thesis_belt_plan_passes_and_peaks_are_the_differences():
    p = plan_belt(BeltMoveSpec(q_to=1.0))
    spec = rig_spec("belt")
    chk = check_plan(spec, p.joints, p.commands(), p.ts)
    u = p["belt.motor"]
    assert chk.peak_velocity["belt.motor"] == pytest.approx(np.max(np.abs(np.diff(u))) / p.ts)


@pytest.mark.parametrize("limit, make, sample", [
    ("position", lambda u: np.where(np.arange(u.size) >= 300, 150.0, u), 300),
    ("velocity", lambda u: u + np.where(np.arange(u.size) >= 400, 0.02, 0.0), 399),
    ("acceleration", lambda u: u + 0.0004 * np.maximum(0, np.arange(u.size) - 500) ** 1.0, 500),
])
def test_violating_plan_is_refused_naming_joint_sample_limit(limit, make, sample):
    """Velocity step of 0.02 rad in one 125 µs sample = 160 rad/s > 100; a ramp starting at
    sample 500 with slope 0.0004/T = 3.2 rad/s steps velocity by 3.2 in one sample:
    acceleration 3.2/T = 25600 rad/s² > 2e4."""
    u0 = np.zeros(1000)
    spec = rig_spec("belt")
    with pytest.raises(LimitViolation) as ei:
        check_plan(spec, ("belt.motor",), make(u0)[:, None], 125e-6)
    e = ei.value
    assert (e.joint, e.limit, e.sample) == ("belt.motor", limit, sample)
    assert "belt.motor" in str(e) and f"sample {sample}" in str(e) and limit in str(e)


def test_start_and_end_count_as_rest():
    """A plan that starts moving at once needs the acceleration v0/T from rest."""
    u = np.arange(100) * 0.002  # 16 rad/s from sample 0: a = 16 / 125e-6 = 128000 rad/s²
    with pytest.raises(LimitViolation) as ei:
        check_plan(rig_spec("belt"), ("belt.motor",), u[:, None], 125e-6)
    assert (ei.value.limit, ei.value.sample) == ("acceleration", 0)


def test_period_mismatch_and_joint_mismatch_are_refused():
    spec = rig_spec("belt")
    with pytest.raises(Exception, match="period"):
        check_plan(spec, ("belt.motor",), np.zeros((10, 1)), 2e-3)
    with pytest.raises(Exception, match="do not match"):
        check_plan(spec, ("A.alpha",), np.zeros((10, 1)), 125e-6)


def test_runtime_checks():
    spec = rig_spec("belt")
    check_setpoint(spec, 5, np.array([1.0]), np.array([1.0 - 100 * spec.period * 0.99]))
    with pytest.raises(LimitViolation, match="velocity"):
        check_setpoint(spec, 5, np.array([1.0]), np.array([1.0 - 100 * spec.period * 1.01]))
    ok = np.array([True, False])
    check_feedback(spec, 3, np.array([0.0]), np.array([4.9, 99.0]), ok)
    with pytest.raises(LimitViolation, match="following error") as ei:
        check_feedback(spec, 3, np.array([0.0]), np.array([5.1, 0.0]), ok)
    assert ei.value.limit == "following_error"
    with pytest.raises(LimitViolation, match="finite"):
        check_feedback(spec, 3, np.array([0.0]), np.array([math.nan, 0.0]), ok)


def test_encoder_factors_follow_table_c1():
    arms = rig_spec("arms")
    for ch in arms.channels:
        assert ch.counts_per_unit == pytest.approx(8192 * 160 / (2 * math.pi))
    belt = rig_spec("belt")
    assert belt.encoder("belt.motor").counts_per_unit == pytest.approx(8192 / (2 * math.pi))
    gantry = rig_spec("gantry")
    assert gantry.channels[0].counts_per_unit == pytest.approx(819200.0)
    assert arms.joints == ("A.alpha", "A.beta", "B.alpha", "B.beta")
    assert gantry.joints == ("A.x", "A.y", "B.x", "B.y")


def _gantry_sample(x: float) -> np.ndarray:
    g = rig_spec("gantry")
    mid = np.array([0.5 * (lim.lower + lim.upper) for lim in g.limits])
    mid[0] = x
    return mid


@pytest.mark.parametrize("rig, call, parts", [
    # the review's examples: a set-point velocity step on the belt, a gantry position
    ("belt", lambda s: check_setpoint(s, 7, np.array([1.0]), np.array([0.9])),
     ["set-point refused", "'belt.motor'", "sample 7", "t = 0.000875 s", "velocity 800 rad/s",
      "velocity limit", "<= 100 rad/s"]),
    ("gantry", lambda s: check_feedback(s, 12, _gantry_sample(0.4), _gantry_sample(0.400972),
                                        np.ones(4, bool)),
     ["run stopped", "'A.x'", "sample 12", "t = 0.024 s", "position 0.400972 m", "position limit",
      "[0, 0.4] m", "encoder pulse"]),
    ("gantry", lambda s: check_feedback(s, 3, _gantry_sample(0.2), _gantry_sample(0.25),
                                        np.ones(4, bool)),
     ["'A.x'", "sample 3", "following error (measured − commanded) 0.05 m",
      "following error limit", "<= 0.02 m"]),
    ("gantry", lambda s: check_plan(s, s.joints, np.vstack([_gantry_sample(0.2)] * 3 +
                                                           [_gantry_sample(0.2 + 0.002)] * 3),
                                    s.period),
     ["plan refused", "'A.x'", "sample 2", "velocity 1 m/s", "velocity limit", "<= 0.5 m/s",
      "forward difference"]),
    ("belt", lambda s: check_plan(s, ("belt.motor",), (np.arange(100) * 0.002)[:, None], s.period),
     ["plan refused", "sample 0", "acceleration 128000 rad/s²", "acceleration limit",
      "<= 20000 rad/s²", "from and to rest"]),
    ("belt", lambda s: check_plan(s, ("belt.motor",), np.array([[0.0], [np.nan], [0.0]]), s.period),
     ["plan refused", "'belt.motor'", "sample 1", "position nan", "finite"]),
])
def test_every_limit_message_names_joint_sample_value_unit_limit_and_rule(rig, call, parts):
    with pytest.raises(LimitViolation) as ei:
        call(rig_spec(rig))
    msg = str(ei.value)
    for part in parts:
        assert part in msg, f"{part!r} missing from {msg!r}"
    assert "/s/s" not in msg and " vs limit " not in msg


def test_joint_units_follow_the_rig():
    assert {lim.unit for lim in rig_spec("gantry").limits} == {"m"}
    assert {lim.unit for lim in rig_spec("arms").limits} == {"rad"}
    assert rig_spec("belt").limit("belt.motor").unit == "rad"
