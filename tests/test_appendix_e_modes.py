"""Appendix E (planners/arm_single.py): its literal mode, its uniform slow-down and its stuck
samples, each against an independent computation (inverse kinematics and second differences
at every sample), and the refusal that names the limit.

Tolerances: a limit holds when |value| ≤ limit · (1 + 1e-9) (float rounding); a duration is
compared to one sample (2 ms).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.arm import DualArmParams
from models.errors import InfeasibleError
from planners.arm_single import (SingleArmSpec, check_limits, plan_single_appendix_e, resample,
                                 slow_down_within_limits)
from planners.locus import arc_chain, s_locus

TS = 0.002
F = 0.3


def _independent_ratio(plan, spec: SingleArmSpec) -> float:
    """Worst ratio to the limits of a plan, recomputed from its joint columns alone."""
    worst = 0.0
    for j in ("A.alpha", "A.beta"):
        q = np.asarray(plan[j])
        qp = np.concatenate([q[:1], q, q[-1:]])
        worst = max(worst, float(np.max(np.abs(np.diff(qp, 2)))) / TS**2 / F)
    rig = DualArmParams()
    x, y = rig.fk_global("A", np.asarray(plan["A.alpha"]), np.asarray(plan["A.beta"]))
    v = np.hypot(np.diff(x), np.diff(y)) / TS
    return max(worst, float(v.max()) / spec.v_max)


@pytest.fixture(scope="module")
def literal():
    spec = SingleArmSpec(s_locus(), mode="sections", mvc_cap=False)
    return spec, plan_single_appendix_e(spec)


def test_literal_mode_splits_the_s_and_holds_every_limit(literal):
    spec, plan = literal
    assert plan.params["mode"] == "sections" and plan.params["mvc_cap"] is False
    assert _independent_ratio(plan, spec) <= 1 + 1e-9
    # B holds still, A's tip is on the locus at every sample
    assert np.ptp(plan["B.alpha"]) == 0 and np.ptp(plan["B.beta"]) == 0
    rel = np.stack([plan["rel_x"], plan["rel_y"]], 1)
    assert np.max(spec.locus.distance(rel)) <= 1e-9
    # the literal reading does not work on these arms (README): a slow plan of ≈12.9 s
    assert 12.0 < plan.duration < 14.0


def test_literal_mode_gets_stuck_and_the_slow_down_is_what_cures_it(literal):
    spec, plan = literal
    m = plan.metrics
    # stuck samples: the greedy passes could not meet the index there ...
    assert m["stuck_samples"] > 100
    # ... so the raw time law breaks a limit and the plan is slowed uniformly: the reported
    # factor is the ratio of the durations (to one sample) ...
    assert m["slowdown"] > 2.0
    assert plan.duration == pytest.approx(m["raw_duration"] * m["slowdown"], abs=TS)
    # ... and our default mode (maximum-velocity-curve cap, switch points) does not get stuck
    # over a stretch: its slow-down is a few per cent
    default = plan_single_appendix_e(SingleArmSpec(s_locus()))
    assert default.metrics["uncovered_intervals"] == 0
    assert default.metrics["slowdown"] < 1.1
    assert _independent_ratio(default, SingleArmSpec(s_locus())) <= 1 + 1e-9
    assert default.duration < plan.duration / 3


def test_slow_down_is_no_more_than_a_bisection_says_is_needed():
    # a straight line travelled with constant tip acceleration then braking, made too fast:
    # the √ρ slow-down (accelerations scale as 1/scale²) must end within the limits and no
    # more than 2 % slower than the least uniform stretch that a bisection on the stretch
    # finds (an independent search over the same resampling)
    line = arc_chain(math.pi / 2, [(0.0, 0.01)], name="line")
    spec = SingleArmSpec(line, v_max=1.0)
    L = line.length
    s_grid = np.linspace(0.0, L, 2001)
    a = 0.02
    t_half = math.sqrt(L / a)                       # accelerate over L/2, brake over L/2
    t_of_s = np.where(s_grid <= L / 2, np.sqrt(2 * s_grid / a),
                      2 * t_half - np.sqrt(2 * np.maximum(L - s_grid, 0.0) / a))
    base = check_limits(spec, resample(spec, t_of_s, s_grid).s).ratio
    fast = t_of_s * 0.5 * math.sqrt(base)
    assert check_limits(spec, resample(spec, fast, s_grid).s).ratio > 2.0

    def ratio(sc: float) -> float:
        return check_limits(spec, resample(spec, fast, s_grid, sc).s).ratio

    lo, hi = 1.0, 10.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ratio(mid) <= 1 + 1e-9 else (mid, hi)
    law = slow_down_within_limits(spec, lambda sc: resample(spec, fast, s_grid, sc), "law", 8)
    assert law.ratio <= 1 + 1e-9
    needed = resample(spec, fast, s_grid, hi).t[-1]
    assert needed - TS <= law.t[-1] <= needed * 1.02 + TS


def test_a_refusal_names_the_limit_the_joint_the_time_and_the_value():
    line = arc_chain(math.pi / 2, [(0.0, 0.01)], name="line")
    spec = SingleArmSpec(line, v_max=1.0)
    s_grid = np.linspace(0.0, line.length, 201)
    fast = np.sqrt(s_grid / line.length) * 0.05     # far too fast, and one try only
    with pytest.raises(InfeasibleError) as e:
        slow_down_within_limits(spec, lambda sc: resample(spec, fast, s_grid, sc), "the law", 1)
    msg = str(e.value)
    assert "exceeds a limit by" in msg
    assert ("A.alpha acceleration" in msg or "A.beta acceleration" in msg
            or "tip speed" in msg)
    assert "rad/s² > 0.3 rad/s²" in msg or "m/s > 1 m/s" in msg
    assert " at t = " in msg and "s = " in msg and "--planner single-appendix-e" in msg
    # the planner named is never the one that refused
    with pytest.raises(InfeasibleError, match="try --planner single-optimal"):
        slow_down_within_limits(spec, lambda sc: resample(spec, fast, s_grid, sc),
                                "Appendix E plan", 1)


def test_an_excess_smaller_than_one_sample_of_stretch_is_cured(tmp_path):
    """A smooth spline drawing (fit points) whose time-optimal law breaks a limit by 8e-5 at
    a kink of the resampling: each try stretched it by less than one sample, the resampling
    rounded to the same samples, and single-optimal refused it after ten identical tries
    ("exceeds a limit by 1x ... try --planner single-optimal"). Each try now changes the
    samples; the plan holds the limits at every sample (independent check) and is at most a
    few samples longer than the raw optimum."""
    ezdxf = pytest.importorskip("ezdxf")
    from planners.arm_optimal import plan_single_optimal
    from planners.locus_cad import cad_locus

    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_spline([(0, 0), (5, 4), (10, -2), (15, 3), (20, 0)])
    f = tmp_path / "spline.dxf"
    doc.saveas(f)
    spec = SingleArmSpec(cad_locus(f))
    plan = plan_single_optimal(spec)
    assert _independent_ratio(plan, spec) <= 1 + 1e-9
    assert plan.duration <= plan.metrics["raw_duration"] + 5 * TS
