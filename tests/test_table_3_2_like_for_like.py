"""Table 3.2 like for like (issue 11): every plan of rows (b) and (c) holds f at every sample,
the durations are plan durations from rest to rest, and the two-stage plan is slowed exactly
(its quartics stretched, not re-fitted)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.arm_single import JOINTS
from twinrig.tables import table_3_2 as t32


@pytest.fixture(scope="module")
def two_stage():
    return t32.two_stage_plan(1.0).plan


def test_time_scaled_is_the_same_motion_stretched(two_stage):
    same = t32.time_scaled(two_stage, 1.0)
    for j in JOINTS:
        assert np.max(np.abs(same[j] - two_stage[j])) < 1e-12
    slow = t32.time_scaled(two_stage, 2.0)
    assert slow.duration == pytest.approx(2 * two_stage.duration, abs=1e-12)
    for j in JOINTS:       # at twice the time, the sample 2k is the plan's sample k
        assert np.max(np.abs(slow[j][::2] - two_stage[j])) < 1e-12
    # accelerations divide by factor² (the quartic's own peak 3f at the knots)
    assert t32.peaks(slow)["peak_acc_sample"] == pytest.approx(
        t32.peaks(two_stage)["peak_acc_sample"] / 4, rel=2e-3)
    assert slow.metrics["lead_in"] == pytest.approx(2 * two_stage.metrics["lead_in"])


def test_slowed_until_samples_hold_is_the_least_such_slow_down(two_stage):
    slow = t32.slowed_until_samples_hold(two_stage, 0.3)
    c = slow.params["slowed_by"]
    assert t32.peaks(slow)["peak_acc_sample"] <= 0.3 * (1 + 1e-9)
    assert c == pytest.approx(math.sqrt(t32.peaks(two_stage)["peak_acc_sample"] / 0.3), rel=1e-3)
    assert t32.peaks(t32.time_scaled(two_stage, c * 0.995))["peak_acc_sample"] > 0.3


def test_like_for_like_rows_hold_f_at_every_sample_and_compare_motion_times(two_stage):
    rows = {"min.single_optimal": {"duration": 3.424, "lead_in": 0.0, "peak_acc_knot": 0.3,
                                   "peak_acc_sample": 0.2997},
            "min.single_appendix_e": {"duration": 3.536, "lead_in": 0.0, "peak_acc_knot": 0.28,
                                      "peak_acc_sample": 0.296}}
    r = t32.like_for_like(two_stage, rows, simulate_runs=False, coop_evaluations=20)
    for key in ("coop_optimal", "coop_constant", "two_stage_slowed"):
        assert r[key]["peak_acc_sample"] <= t32.F_SAMPLE * (1 + 1e-9), key
    # from rest to rest: the slowed two-stage plan's rest segment (stretched too) is not counted
    ts = r["two_stage_slowed"]
    assert ts["lead_in"] == pytest.approx(0.1 * ts["slowed_by"])
    assert t32._motion(ts) == pytest.approx(ts["duration"] - ts["lead_in"])
    co = r["coop_optimal"]
    assert co["lower_bound"] < t32._motion(co) <= t32._motion(r["coop_constant"]) + 1e-9
    assert max(co["A.peak_ee_speed"], co["B.peak_ee_speed"]) <= 0.035 * (1 + 1e-9)
    eq = r["equal_time"]          # (c): the same time axis, both within f at every sample
    assert eq["single"]["duration"] == eq["coop"]["duration"] == eq["duration"]
    assert 0.3 < eq["factor"] < 1.0
    assert eq["single"]["peak_acc_sample"] <= 0.3 * (1 + 1e-9)
    assert eq["coop"]["peak_acc_sample"] <= 0.3 * (1 + 1e-9)
    lines = t32.render_like_for_like(r)
    assert any(ln.startswith("(b) like for like") for ln in lines)
    assert any(ln.startswith("(c) equal time at the sample-level limit") for ln in lines)
    faster = next(ln for ln in lines if "faster" in ln)
    assert f"{(1 - t32._motion(co) / 3.424) * 100:.1f} % faster" in faster
