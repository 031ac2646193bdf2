"""planners/arm_single.py (Appendix E) and planners/arm_optimal.py: properties at every sample."""

from __future__ import annotations

import numpy as np
import pytest

from models.errors import ParameterError
from planners.arm_optimal import plan_single_optimal
from planners.arm_single import SingleArmSpec, joint_motion_metrics, plan_single_appendix_e
from planners.locus import s_locus, v_locus
from planners.plan import Plan

TS = 0.002


@pytest.fixture(scope="module")
def plans():
    out = {}
    for loc in (s_locus(), v_locus()):
        spec = SingleArmSpec(loc)
        out[(loc.name, "e")] = plan_single_appendix_e(spec)
        out[(loc.name, "opt")] = plan_single_optimal(spec, n_grid=800)
    return out


KEYS = [("s", "e"), ("s", "opt"), ("v", "e"), ("v", "opt")]


@pytest.mark.parametrize("key", KEYS)
def test_joint_acceleration_and_tip_speed_within_limits_at_every_sample(plans, key):
    plan = plans[key]
    for j in ("A.alpha", "A.beta"):
        q = plan[j]
        qp = np.concatenate([q[:1], q, q[-1:]])           # at rest before and after
        acc = np.diff(qp, 2) / TS ** 2
        assert np.max(np.abs(acc)) <= 0.3 * (1 + 1e-9), j
    v = np.hypot(np.diff(plan["A.ee_x"]), np.diff(plan["A.ee_y"])) / TS
    assert v.max() <= 0.035 * (1 + 1e-9)


@pytest.mark.parametrize("key", KEYS)
def test_tool_stays_on_the_locus_and_b_holds_still(plans, key):
    plan = plans[key]
    loc = s_locus() if key[0] == "s" else v_locus()
    rel = np.stack([plan["A.ee_x"] - plan["B.ee_x"], plan["A.ee_y"] - plan["B.ee_y"]], axis=1)
    assert np.max(loc.distance(rel)) < 1e-9
    np.testing.assert_allclose(rel, np.stack([plan["rel_x"], plan["rel_y"]], axis=1), atol=1e-12)
    for j in ("B.alpha", "B.beta"):
        assert np.ptp(plan[j]) == 0.0
    np.testing.assert_allclose([plan["B.ee_x"][0], plan["B.ee_y"][0]], [0.30, 0.20], atol=1e-12)
    # starts at the start point, ends at the locus end
    assert np.hypot(plan["rel_x"][0], plan["rel_y"][0]) < 1e-12
    np.testing.assert_allclose([plan["rel_x"][-1], plan["rel_y"][-1]], loc.end_point, atol=1e-12)


@pytest.mark.parametrize("key", KEYS)
def test_rest_at_start_and_end(plans, key):
    plan = plans[key]
    for j in ("A.alpha", "A.beta"):
        q = plan[j]
        # from rest, one sample can move at most a·Ts² (second difference with q[-1] = q[0])
        assert abs(q[1] - q[0]) <= 0.3 * TS ** 2 * (1 + 1e-9)
        assert abs(q[-1] - q[-2]) <= 0.3 * TS ** 2 * (1 + 1e-9)


@pytest.mark.parametrize("name", ["s", "v"])
def test_optimum_is_no_slower_than_appendix_e(plans, name):
    e, opt = plans[(name, "e")], plans[(name, "opt")]
    assert opt.duration <= e.duration
    # and it is near-tight: some joint reaches its limit at sample level
    assert opt.metrics["peak_acc_ratio_sample"] > 0.98


def test_plan_metadata_and_round_trip(plans, tmp_path):
    plan = plans[("s", "e")]
    assert plan.joints == ("A.alpha", "A.beta", "B.alpha", "B.beta")
    for k in ("wall_time", "A.alpha.peak_acc_sample", "A.alpha.peak_acc_knot",
              "A.beta.acc_ratio_sample", "A.alpha.peak_vel", "slowdown"):
        assert k in plan.metrics
    assert plan.params["rig"]["A"]["l2"] == 0.27
    back = Plan.load(plan.save(tmp_path / "p"))
    np.testing.assert_allclose(back["A.alpha"], plan["A.alpha"])
    assert back.metrics["duration"] == pytest.approx(plan.duration)


def test_joint_metrics_of_a_known_parabola():
    t = np.arange(0, 1.0 + 1e-12, TS)
    q = 0.5 * 0.2 * t ** 2
    m = joint_motion_metrics(t, {"j": q}, TS, {"j": 0.4}, knot_T=0.1)
    # interior accelerations are exactly 0.2; the end (stop from 0.2 rad/s in one sample) dominates
    assert m["j.peak_vel"] == pytest.approx(0.2 * t[-1], rel=1e-2)
    qk = q[::50]
    assert m["j.peak_acc_knot"] == pytest.approx(np.max(np.abs(np.diff(np.r_[qk[0], qk, qk[-1]], 2))) / 0.01)


def test_bad_specs_are_named():
    with pytest.raises(ParameterError, match="v_max must be > 0"):
        SingleArmSpec(s_locus(), v_max=0)
    with pytest.raises(ParameterError, match="mode"):
        SingleArmSpec(s_locus(), mode="fast")
    with pytest.raises(ParameterError, match="locus"):
        SingleArmSpec("s")
