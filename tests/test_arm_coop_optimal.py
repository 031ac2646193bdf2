"""The cooperative minimum-time planner of the two arms (issue 11) and its grid TOPP.

The planner's limits are checked here from the plan's columns alone (second differences of
the commanded joints, the tips' chord speeds from forward kinematics), not from the
planner's own check; the grid TOPP against closed forms and against toppra. The searches
run with small budgets (the full search is the regression scenario's and the bench's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.arm import DualArmParams
from models.errors import InfeasibleError, ParameterError
from planners.api import planner
from planners.arm_coop_optimal import (CoopOptimalSpec, SplitCurve, active_limits,
                                       lower_bound, pair_path, plan_coop_optimal, speed_cap,
                                       toppra_profile)
from planners.arm_optimal import time_from_speed
from planners.arm_single import JOINTS
from planners.locus import polyline_locus, s_locus, v_locus
from planners.topp_grid import topp_on_grid

#: a small search: one stage of 2 intervals, few evaluations, coarse grids
SMALL = dict(stages=(2,), evaluations=40, search_grid=60, n_grid=400)


def _limits_hold(plan, rig: DualArmParams, v_max: float, tol: float = 1e-9) -> dict:
    """Every limit at every sample from the plan's columns; returns the worst ratios."""
    ts = plan.ts
    out = {}
    for j in JOINTS:
        q = plan[j]
        qp = np.concatenate([q[:1], q, q[-1:]])
        out[j] = float(np.max(np.abs(np.diff(qp, 2)))) / ts ** 2 / rig.arm(j[0]).a_max
    for r in "AB":
        X, Y = rig.fk_global(r, plan[f"{r}.alpha"], plan[f"{r}.beta"])
        out[f"{r}.speed"] = float(np.max(np.hypot(np.diff(X), np.diff(Y)))) / ts / v_max
    assert max(out.values()) <= 1.0 + tol, out
    return out


@pytest.fixture(scope="module")
def s_plan():
    return plan_coop_optimal(CoopOptimalSpec(s_locus(), **SMALL))


def test_grid_topp_matches_the_bang_bang_and_the_trapezoid():
    # one coordinate q = s: |s̈| ≤ a from rest to rest is 2·sqrt(L/a); with ṡ ≤ v it is L/v + v/a
    L, a, v = 0.05, 0.08, 0.035
    g = np.linspace(0.0, L, 2001)
    dq, ddq = np.ones((g.size, 1)), np.zeros((g.size, 1))
    assert topp_on_grid(g, dq, ddq, np.array([a])).duration == pytest.approx(
        2 * math.sqrt(L / a), rel=1e-3)
    assert topp_on_grid(g, dq, ddq, np.array([a]), np.full(g.size, v * v)).duration == \
        pytest.approx(L / v + v / a, rel=1e-3)


def test_grid_topp_agrees_with_toppra_on_the_pair():
    spec = CoopOptimalSpec(s_locus(), n_grid=400)
    split = SplitCurve.constant(0.6, spec.locus.length, 2)
    grid, sd = toppra_profile(spec, split)
    path = pair_path(spec, split, grid)
    mine = topp_on_grid(grid, path.dq, path.ddq, np.full(4, 0.3), speed_cap(spec, path))
    ref = float(time_from_speed(grid, sd)[-1])
    assert mine.duration == pytest.approx(ref, rel=2e-3)
    assert mine.duration == pytest.approx(2.78, abs=0.02)     # the constant split


def test_the_plan_holds_every_limit_at_every_sample_and_draws_the_locus(s_plan):
    rig, loc = DualArmParams(), s_locus()
    _limits_hold(s_plan, rig, 0.035)
    # P_A − P_B (forward kinematics of the commanded joints) is the locus point
    XA, YA = rig.fk_global("A", s_plan["A.alpha"], s_plan["A.beta"])
    XB, YB = rig.fk_global("B", s_plan["B.alpha"], s_plan["B.beta"])
    assert np.max(np.hypot(XA - XB - s_plan["rel_x"], YA - YB - s_plan["rel_y"])) < 1e-12
    assert np.max(loc.distance(np.column_stack([XA - XB, YA - YB]))) < 1e-9
    assert np.hypot(*(loc.end_point - [s_plan["rel_x"][-1], s_plan["rel_y"][-1]])) < 1e-12
    # both start at the common start point, at rest, elbows up and within range throughout
    assert (XA[0], YA[0]) == pytest.approx(rig.start, abs=1e-12)
    assert (XB[0], YB[0]) == pytest.approx(rig.start, abs=1e-12)
    for j in JOINTS:
        q = s_plan[j]
        assert abs(q[1] - q[0]) <= 0.3 * s_plan.ts ** 2 + 1e-15
        assert abs(q[-1] - q[-2]) <= 0.3 * s_plan.ts ** 2 + 1e-15
        lo, hi = getattr(rig.arm(j[0]), j.split(".")[1] + "_range")
        assert lo <= q.min() and q.max() <= hi
    assert s_plan["A.beta"].min() > 0 and s_plan["B.beta"].min() > 0


def test_the_search_improves_on_its_warm_start_and_the_bound_is_below(s_plan):
    m = s_plan.metrics
    assert m["optimised_grid_time"] < m["constant_split_time"]
    assert m["lower_bound"] < s_plan.duration
    assert 0.0 < m["optimality_gap_max"] == pytest.approx(s_plan.duration / m["lower_bound"] - 1)
    assert m["limit_ratio"] <= 1.0 + 1e-9 and m["slowdown"] >= 1.0
    # the active-limit report covers acceleration limits and names them
    assert any(v > 0.05 for k, v in m.items() if k.endswith("acceleration"))
    assert all(sp["t0"] <= sp["t1"] for sp in s_plan.params["active_limits"])


def test_no_evaluations_keeps_the_best_constant_split():
    spec = CoopOptimalSpec(s_locus(), stages=(2,), evaluations=0, search_grid=60, n_grid=400)
    p = plan_coop_optimal(spec)
    w = p.metrics["constant_split_w"]
    assert 0.5 < w < 0.7                                        # the issue: A does ~61 %
    rig = DualArmParams()
    XA, YA = rig.fk_global("A", p["A.alpha"], p["A.beta"])
    d = np.column_stack([XA - rig.start[0], YA - rig.start[1]])
    rel = np.column_stack([p["rel_x"], p["rel_y"]])
    assert np.max(np.abs(d - w * rel)) < 1e-12                  # A moves w of every step
    _limits_hold(p, rig, 0.035)


def test_the_v_and_a_polyline_plan_within_the_limits():
    rig = DualArmParams()
    for loc in (v_locus(), polyline_locus([[0, 0], [0.02, 0], [0.02, 0.015]], 0.005)):
        p = plan_coop_optimal(CoopOptimalSpec(loc, **SMALL))
        _limits_hold(p, rig, 0.035)
        assert p.metrics["optimised_grid_time"] <= p.metrics["constant_split_time"]


def test_lower_bound_is_a_relaxation_of_the_single_arm_too():
    # one arm alone is a feasible cooperative plan (B holds still), so the bound computed for
    # its duration must lie below the single-arm optimum (≈ 3.42 s)
    spec = CoopOptimalSpec(s_locus())
    lb = lower_bound(spec, 3.42, n_grid=500)
    assert 1.0 < lb.time < 3.42
    assert lb.radius == pytest.approx(0.035 * 3.42)


def test_active_limits_spans():
    t = np.arange(6) * 0.1
    r = np.zeros((6, 10))
    r[1:3, 0] = 1.0
    r[4, 9] = 0.99
    frac, spans = active_limits(t, r)
    assert frac["A.alpha acceleration"] == pytest.approx(2 / 6)
    assert spans == [{"t0": 0.1, "t1": 0.2, "limit": "A.alpha acceleration"},
                     {"t0": 0.4, "t1": 0.4, "limit": "B end-effector speed"}]


@pytest.mark.parametrize("kw, text", [
    ({"v_max": -1}, "v_max^c (each end effector's speed limit) must be > 0 m/s, got -1"),
    ({"stages": (4, 6)}, "each a multiple of the one before, got (4, 6)"),
    ({"stages": (4, 2)}, "stages must be increasing"),
    ({"evaluations": -3}, "evaluations must be an integer >= 0, got -3"),
    ({"search_grid": 5}, "search_grid must be >= 20 grid intervals, got 5"),
    ({"joint_v_max": 0}, "joint_v_max must be > 0 rad/s"),
])
def test_bad_input_is_one_clear_line(kw, text):
    with pytest.raises(ParameterError, match=None) as e:
        CoopOptimalSpec(s_locus(), **kw)
    assert text in str(e.value) and "\n" not in str(e.value)


def test_a_locus_out_of_reach_is_infeasible_with_the_reason():
    with pytest.raises(InfeasibleError) as e:
        plan_coop_optimal(CoopOptimalSpec(s_locus(0.3), **SMALL))
    msg = str(e.value)
    assert msg.startswith("no constant split of locus 's' between the arms is feasible")
    assert "outside its limits" in msg or "cannot reach" in msg


def test_registered_and_built_from_the_cli_options():
    info = planner("arms", "coop-optimal")
    spec = info.spec_from({"locus": s_locus(), "rig": DualArmParams(), "v_max": 0.03,
                           "evaluations": 5, "stages": (2, 4), "mode": "auto"})
    assert isinstance(spec, CoopOptimalSpec)
    assert (spec.v_max, spec.evaluations, spec.stages) == (0.03, 5, (2, 4))


def test_the_split_is_drawn_along_the_locus_in_rerun(s_plan, tmp_path):
    from sim.recording import list_entities
    from twinrig.rigs import arms

    path = tmp_path / "plan.rrd"
    arms.record(s_plan, None, path)
    ents = list_entities(path)
    for e in ("/arms/workpiece/split/A", "/arms/workpiece/split/B", "/arms/workpiece/split/pairs",
              "/arms/workpiece/objective"):
        assert e in ents


def test_regression_scenario_plans_the_reduced_search():
    from twinrig.rigs import arms

    sc = next(s for s in arms.scenarios() if s.name == "arms.min_time.coop_optimal")
    assert sc.simulate and sc.group == "arms.min_time"
    assert sc.tolerance("duration").rel_tol == 5e-3
    assert arms.COOP_OPTIMAL_STAGES == (2, 4) and arms.COOP_OPTIMAL_EVALUATIONS == 150


def test_lower_bound_rounds_only_tighten_and_stay_below_the_plan():
    spec = CoopOptimalSpec(s_locus())
    one = lower_bound(spec, 2.4, rounds=1, n_grid=500)
    three = lower_bound(spec, 2.4, rounds=3, n_grid=500)
    assert one.time <= three.time < 2.4
    # a longer upper bound can only widen the discs: a weaker (smaller) bound
    assert lower_bound(spec, 3.0, rounds=3, n_grid=500).time <= three.time


def test_twinrig_plan_reports_split_certificate_and_active_limits(s_plan):
    from twinrig.rigs import arms

    text = "\n".join(arms.summary(s_plan))
    m = s_plan.metrics
    assert f"best constant w = {m['constant_split_w']:.3f}" in text
    assert f"lower bound (relaxation) {m['lower_bound']:.3f} s" in text
    assert "acceleration" in text.split("at a limit")[1]
    assert f"{m['evaluations']} TOPP evaluations" in text


def test_a_split_the_fine_grid_refuses_falls_back_to_the_constant_split(monkeypatch):
    import planners.arm_coop_optimal as co

    real = co.toppra_profile

    def picky(spec, split):
        if any(c != (0.0, 0.0) for c in split.coeffs):
            raise InfeasibleError("stand-in: a narrow spot the search grid missed")
        return real(spec, split)

    monkeypatch.setattr(co, "toppra_profile", picky)
    p = plan_coop_optimal(CoopOptimalSpec(s_locus(), **SMALL))
    assert "best constant split kept" in p.metrics["optimiser_stop"]
    assert "stand-in" in p.metrics["optimiser_stop"]
    _limits_hold(p, DualArmParams(), 0.035)


def test_smoothed_grid_topp_is_slower_and_tends_to_the_exact_one():
    spec = CoopOptimalSpec(s_locus())
    split = SplitCurve.constant(0.6, spec.locus.length, 2)
    g = np.linspace(0.0, spec.locus.length, 201)
    path = pair_path(spec, split, g)
    args = (g, path.dq, path.ddq, np.full(4, 0.3), speed_cap(spec, path))
    exact = topp_on_grid(*args).duration
    rough = topp_on_grid(*args, smooth=0.02).duration
    fine = topp_on_grid(*args, smooth=1e-5).duration
    assert exact < fine < rough
    assert fine == pytest.approx(exact, rel=1e-4)
