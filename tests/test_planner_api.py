"""planners/api.py: the one planner API and the table of every rig's planners.

Every table entry plans a small case through the uniform call ``planner(rig, name).plan(spec,
progress)`` and must return a PlanResult whose plan is, bit for bit, the plan of the planner's
old entry point on the same inputs (every column's bytes, the parameters, the metrics but the
wall times). Progress reports are ProgressReports with a fraction in [0, 1] or None; unknown
rigs, planners and spec types are refused with one line naming what is known. The CLI glue
offers exactly the table's planners and builds the same specs the old glue built.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from types import MappingProxyType

import numpy as np
import pytest

from models.errors import ParameterError
from models.gantry import DualGantryParams
from planners import api
from planners.api import PlannerInfo, PlanResult, ProgressReport
from planners.arm_coop_optimal import CoopOptimalSpec, plan_coop_optimal
from planners.arm_optimal import SingleOptimalSpec, plan_single_optimal
from planners.arm_single import SingleArmSpec, plan_single_appendix_e, plan_single_specified
from planners.belt import BeltMoveSpec, plan_belt
from planners.gantry_common import FairnessBand, GantryTask
from planners.gantry_optimal import GantryOptimalSpec, GantrySingleSpec, plan_optimal
from planners.gantry_thesis import plan_thesis
from planners.locus import Locus, arc_chain
from planners.plan import Plan
from planners.specs import GantryThesisSingleSpec, GantryThesisSpec, SingleSpecifiedSpec
from planners.two_stage import TwoStageSpec, plan_two_stage

#: metrics that measure the planner's wall time (differ between two runs of the same plan)
WALL_TIME_KEYS = {"wall_time", "planning_wall_time", "wall_time_s"}

# ----------------------------------------------------------------------- small cases
ARM_LINE = arc_chain(0.0, [(0.0, 0.02)], name="line")            # 2 cm, A alone can do it
COOP_LINE = arc_chain(math.pi / 4, [(0.0, 0.004)], name="line")  # the two-stage tiny case
BEND = arc_chain(0.0, [(0.0, 0.01), (0.005, math.pi / 2 * 0.005), (0.0, 0.01)], name="bend")
GANTRY = DualGantryParams().with_limits(1.0)
GANTRY_UNEVEN = DualGantryParams().with_limits(1.0, 0.6)
TWO_STAGE = TwoStageSpec(locus=COOP_LINE, v_max=0.01, a_max=0.02, T=0.2, grid=3, f=0.08,
                         allowance=math.inf, node_budget=10**5)

COOP_OPTIMAL = CoopOptimalSpec(ARM_LINE, stages=(2,), evaluations=10, search_grid=40,
                               n_grid=200)
#: (rig, planner) -> [(spec, the old entry point on the same inputs)], a few variants each
CASES = {
    ("belt", "trapezoid"): [
        (BeltMoveSpec(q_to=0.1), lambda: plan_belt(BeltMoveSpec(q_to=0.1))),
        (BeltMoveSpec(q_to=0.05, profile="step", compensate=False),
         lambda: plan_belt(BeltMoveSpec(q_to=0.05, profile="step", compensate=False))),
    ],
    ("arms", "two-stage"): [
        (TWO_STAGE, lambda: plan_two_stage(TWO_STAGE).plan),
    ],
    ("arms", "single-appendix-e"): [
        (SingleArmSpec(ARM_LINE), lambda: plan_single_appendix_e(SingleArmSpec(ARM_LINE))),
        (SingleArmSpec(ARM_LINE, v_max=0.02, delta=0.05),
         lambda: plan_single_appendix_e(SingleArmSpec(ARM_LINE, v_max=0.02, delta=0.05))),
    ],
    ("arms", "single-optimal"): [
        (SingleOptimalSpec(ARM_LINE, n_grid=200),
         lambda: plan_single_optimal(SingleArmSpec(ARM_LINE), n_grid=200)),
        (SingleOptimalSpec(ARM_LINE, v_max=0.02, ts=0.001, n_grid=150),
         lambda: plan_single_optimal(SingleArmSpec(ARM_LINE, v_max=0.02, ts=0.001), n_grid=150)),
    ],
    ("arms", "single-specified"): [
        (SingleSpecifiedSpec(ARM_LINE), lambda: plan_single_specified(ARM_LINE)),
        (SingleSpecifiedSpec(ARM_LINE, v_max=0.02, a_max=0.05, ts=0.001, knot_T=0.05,
                             lead_in=0.1),
         lambda: plan_single_specified(ARM_LINE, None, 0.02, 0.05, 0.001, 0.05, 0.1)),
    ],
    ("arms", "coop-optimal"): [
        (COOP_OPTIMAL, lambda: plan_coop_optimal(COOP_OPTIMAL)),
    ],
    ("gantry", "thesis"): [
        (GantryThesisSpec(GANTRY, BEND), lambda: plan_thesis(GANTRY, BEND)),
        (GantryThesisSpec(GANTRY_UNEVEN, BEND, fairness=None),
         lambda: plan_thesis(GANTRY_UNEVEN, BEND, fairness=None)),
    ],
    ("gantry", "optimal"): [
        (GantryOptimalSpec(GANTRY, BEND), lambda: plan_optimal(GANTRY, BEND)),
        (GantryOptimalSpec(GANTRY_UNEVEN, BEND, fairness=FairnessBand(0.4, 0.6), n_grid=400),
         lambda: plan_optimal(GANTRY_UNEVEN, BEND, fairness=FairnessBand(0.4, 0.6), n_grid=400)),
    ],
    ("gantry", "single"): [
        (GantrySingleSpec(GANTRY, BEND), lambda: plan_optimal(GANTRY, BEND, single=True)),
        (GantrySingleSpec(GANTRY_UNEVEN, BEND, n_grid=500),
         lambda: plan_optimal(GANTRY_UNEVEN, BEND, single=True, n_grid=500)),
    ],
    ("gantry", "thesis-single"): [
        (GantryThesisSingleSpec(GANTRY, BEND), lambda: plan_thesis(GANTRY, BEND, single=True)),
    ],
}
ENTRIES = [(rig, name) for rig, table in api.PLANNERS.items() for name in table]
VARIANTS = [(rig, name, k) for (rig, name), cases in CASES.items() for k in range(len(cases))]


def _json(x) -> str:
    return json.dumps(x, sort_keys=True, default=repr)


def assert_same_spec(a, b) -> None:
    """Same spec type and every field equal (a locus by its description: a Locus holds
    arrays and has no ``==``)."""
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, Locus):
            assert x.describe() == y.describe(), f.name
        else:
            assert type(x) is type(y) and x == y, f.name


def assert_same_plan(a: Plan, b: Plan) -> None:
    """Bit for bit: every column's dtype and bytes, the times, joints, units, parameters and
    metrics (but the wall times, which differ between two runs of the same planner)."""
    assert (a.rig, a.planner, a.joints, a.ts) == (b.rig, b.planner, b.joints, b.ts)
    assert a.t.dtype == b.t.dtype and a.t.tobytes() == b.t.tobytes()
    assert list(a.columns) == list(b.columns)
    for k in a.columns:
        x, y = np.asarray(a.columns[k]), np.asarray(b.columns[k])
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k
    assert dict(a.units) == dict(b.units)
    assert _json(a.params) == _json(b.params)
    drop = lambda m: {k: v for k, v in m.items() if k not in WALL_TIME_KEYS}  # noqa: E731
    assert _json(drop(a.metrics)) == _json(drop(b.metrics))


# ----------------------------------------------------------------------- the table
def test_every_table_entry_has_a_case_here():
    assert sorted(ENTRIES) == sorted(CASES)
    assert list(api.PLANNERS) == ["belt", "arms", "gantry"]


@pytest.mark.parametrize("rig,name", ENTRIES, ids=[f"{r}/{n}" for r, n in ENTRIES])
def test_table_entries_name_frozen_spec_dataclasses_and_their_entry_points(rig, name):
    info = api.planner(rig, name)
    assert (info.rig, info.name) == (rig, name)
    assert info.help.strip() and "\n" not in info.help
    st = info.spec_type
    assert dataclasses.is_dataclass(st) and st.__dataclass_params__.frozen
    assert st.__doc__ and "Attributes" in st.__doc__            # the units are stated there
    assert callable(info.function)
    spec = CASES[(rig, name)][0][0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(spec, dataclasses.fields(spec)[0].name, None)


@pytest.mark.parametrize("rig,name,k", VARIANTS, ids=[f"{r}/{n}/{k}" for r, n, k in VARIANTS])
def test_uniform_call_returns_the_old_entry_points_plan_bit_for_bit(rig, name, k):
    spec, old = CASES[(rig, name)][k]
    reports: list = []
    res = api.planner(rig, name).plan(spec, progress=reports.append)
    assert isinstance(res, PlanResult) and isinstance(res.plan, Plan)
    assert_same_plan(res.plan, old())
    assert res.plan.rig == rig
    if rig != "belt":                                   # the belt's names its profile
        assert res.plan.planner == name
    # the planner's own statistics, read-only, with its wall time under one name
    assert isinstance(res.stats, MappingProxyType)
    assert isinstance(res.stats["wall_time"], float) and 0.0 <= res.stats["wall_time"] < 60.0
    with pytest.raises(TypeError):
        res.stats["wall_time"] = 0.0                    # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.plan = res.plan                             # type: ignore[misc]
    # progress: ProgressReports only, each one line, fraction in [0, 1] or None
    for r in reports:
        assert isinstance(r, ProgressReport)
        assert r.fraction is None or 0.0 <= r.fraction <= 1.0
        assert r.message and "\n" not in r.message
        assert r.message.split(":")[0] in (name, name.removeprefix("single-"))


def test_statistics_are_the_planners_own():
    res = api.planner("arms", "two-stage").plan(TWO_STAGE)
    old = plan_two_stage(TWO_STAGE).stats
    stats = dict(res.stats)
    assert set(stats) == set(old.as_dict())
    for k in ("nodes_expanded", "deletions", "fold_backs", "deepest_segment", "n_segments"):
        assert stats[k] == getattr(old, k)
    th = api.planner("gantry", "thesis").plan(GantryThesisSpec(GANTRY, BEND))
    assert th.stats["fold_backs"] == th.plan.metrics["fold_backs"]
    assert th.stats["wall_time"] == th.plan.metrics["wall_time_s"]
    belt = api.planner("belt", "trapezoid").plan(BeltMoveSpec(q_to=0.1))
    assert belt.stats["wall_time"] == belt.plan.metrics["planning_wall_time"]


def test_progress_of_the_search_and_of_the_stages():
    reports: list[ProgressReport] = []
    api.planner("arms", "two-stage").plan(TWO_STAGE, progress=reports.append)
    calls: list = []
    res = plan_two_stage(TWO_STAGE, progress=lambda *a: calls.append(a))
    # one report per old callback, with the same figures and fraction = segment / segments
    assert [(r.fraction, r.message, r.stage) for r in reports] == [
        (seg / n, f"two-stage: segment {seg}/{n}, {nodes} nodes expanded", "search")
        for seg, n, nodes in calls]
    assert reports and reports[-1].message.endswith(
        f"{res.stats.nodes_expanded} nodes expanded")
    # a planner with stage messages: no fraction
    msgs: list[ProgressReport] = []
    api.planner("arms", "single-optimal").plan(SingleOptimalSpec(ARM_LINE, n_grid=200),
                                               progress=msgs.append)
    assert [(r.fraction, r.stage) for r in msgs] == [(None, "profile")]
    assert msgs[0].message.startswith("single-optimal: toppra profile")


def test_progress_report_is_validated():
    assert ProgressReport(1, "x").fraction == 1.0
    for bad in (1.5, -0.1, math.nan, math.inf, True, "0.5"):
        with pytest.raises(ParameterError, match="fraction must lie in"):
            ProgressReport(bad, "x")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="one line"):
        ProgressReport(0.5, "two\nlines")
    seen: list[ProgressReport] = []
    cb = api.fraction_progress(seen.append, "sim: playing", "play")
    cb(0.5)
    cb(1.0 + 1e-16)
    assert [(r.fraction, r.message, r.stage) for r in seen] == [
        (0.5, "sim: playing", "play"), (1.0, "sim: playing", "play")]
    assert api.fraction_progress(None, "x") is None and api.message_progress(None) is None


def test_plan_result_needs_a_plan_and_a_wall_time():
    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    with pytest.raises(ParameterError, match="wall_time"):
        PlanResult(plan, {})
    with pytest.raises(ParameterError, match="planners.plan.Plan"):
        PlanResult("plan", {"wall_time": 0.0})  # type: ignore[arg-type]


# ----------------------------------------------------------------------- refusals
def _one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_unknown_rig_planner_and_spec_type_refused_with_one_line():
    with pytest.raises(ParameterError) as e:
        api.planner("arms", "three-stage")
    msg = _one_line(e)
    assert "'three-stage'" in msg and "'arms'" in msg
    assert all(n in msg for n in api.planner_names("arms"))
    with pytest.raises(ParameterError) as e:
        api.planners("crane")
    msg = _one_line(e)
    assert "'crane'" in msg and all(r in msg for r in ("belt", "arms", "gantry"))
    with pytest.raises(ParameterError) as e:
        api.planner("gantry", "optimal").plan(GantryThesisSpec())
    assert "GantryOptimalSpec" in _one_line(e) and "GantryThesisSpec" in str(e.value)
    from twinrig.rigs import gantry

    with pytest.raises(ParameterError) as e:
        gantry.make_plan(BEND, "fastest", GANTRY)
    assert all(n in _one_line(e) for n in gantry.PLANNERS)


def test_specs_are_validated():
    with pytest.raises(ParameterError, match="n_grid"):
        GantryOptimalSpec(n_grid=0)
    with pytest.raises(ParameterError, match="fairness"):
        GantryThesisSpec(fairness="0.35:0.65")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="max_steps"):
        GantryThesisSingleSpec(max_steps=-3)
    with pytest.raises(ParameterError, match="DualGantryParams"):
        GantrySingleSpec(rig="gantry")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="Locus"):
        GantryTask(locus=[(0, 0), (1, 1)])  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="lead_in"):
        SingleSpecifiedSpec(ARM_LINE, lead_in=-0.1)
    with pytest.raises(ParameterError, match=r"v_max\^c"):
        SingleSpecifiedSpec(ARM_LINE, v_max=0.0)
    with pytest.raises(ParameterError, match="v_max"):
        SingleOptimalSpec(ARM_LINE, v_max=-1.0)
    assert_same_spec(SingleOptimalSpec(ARM_LINE).task, SingleArmSpec(ARM_LINE))


def test_register_a_planner_of_another_rig():
    info = PlannerInfo("again", "belt_copy", BeltMoveSpec, "the belt planner again",
                       lambda spec, progress=None: api.planner("belt", "trapezoid").plan(spec))
    api.register(info)
    try:
        assert api.planner_names("belt_copy") == ("again",)
        with pytest.raises(ParameterError, match="registered already"):
            api.register(dataclasses.replace(info, help="another"))
        assert_same_plan(api.planner("belt_copy", "again").plan(BeltMoveSpec(q_to=0.1)).plan,
                         plan_belt(BeltMoveSpec(q_to=0.1)))
    finally:
        api.unregister("belt_copy", "again")
    assert "belt_copy" not in api.PLANNERS
    with pytest.raises(ParameterError, match="module:attribute"):
        PlannerInfo("x", "belt", "planners.belt.BeltMoveSpec", "x", "planners.belt:plan")


# ----------------------------------------------------------------------- the CLI uses it
def _parser(mod) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    mod.add_plan_arguments(p)
    return p


def _choices(p: argparse.ArgumentParser, dest: str) -> tuple:
    return tuple(next(a for a in p._actions if a.dest == dest).choices)


def test_cli_planner_choices_are_the_table():
    from twinrig.rigs import arms, belt, gantry

    assert arms.PLANNERS == api.planner_names("arms") == _choices(_parser(arms), "planner")
    assert gantry.PLANNERS == api.planner_names("gantry") == _choices(_parser(gantry), "planner")
    assert belt.PLANNER in api.planner_names("belt")
    assert gantry.PLANNERS == ("thesis", "optimal", "single", "thesis-single")  # scenario order
    assert arms.PLANNERS == ("two-stage", "single-appendix-e", "single-optimal",
                             "single-specified", "coop-optimal")


def test_arms_options_make_the_specs_the_old_glue_made():
    from twinrig.rigs import arms
    from twinrig.rigs.coop import make_locus

    p = _parser(arms)
    for argv in ([], ["--locus", "v", "--vmax", "0.03", "--amax", "0.07", "--joint-amax", "0.25",
                      "--ts", "0.001", "--segment-time", "0.05", "--grid", "5", "--allowance",
                      "inf", "--fairness", "running", "--node-budget", "99", "--ee-speed-max",
                      "0.03", "--delta", "0.02", "--mode", "sections", "--n-grid", "300"]):
        a = p.parse_args(argv)
        loc = make_locus(a.locus, a.radius, a.corner_radius)
        rig = arms.rig_with_limit(a.joint_amax)
        old = {
            "two-stage": TwoStageSpec(arms=rig, locus=loc, v_max=a.vmax, a_max=a.amax,
                                      T=a.segment_time, Ts=a.ts, f=a.joint_amax, grid=a.grid,
                                      allowance=a.allowance, node_budget=a.node_budget,
                                      fairness=a.fairness, ee_speed_max=a.ee_speed_max),
            "single-appendix-e": SingleArmSpec(loc, rig, v_max=a.vmax, ts=a.ts, delta=a.delta,
                                               mode=a.mode),
            "single-optimal": SingleOptimalSpec(loc, rig, v_max=a.vmax, ts=a.ts,
                                                n_grid=a.n_grid),
            "single-specified": SingleSpecifiedSpec(loc, rig, a.vmax, a.amax, a.ts),
            "coop-optimal": CoopOptimalSpec(loc, rig, v_max=a.vmax, ts=a.ts, n_grid=a.n_grid),
        }
        for name in arms.PLANNERS:
            new = api.planner("arms", name).spec_from(arms.spec_values(a, loc, rig))
            assert_same_spec(new, old[name])


def test_gantry_make_plan_builds_each_planners_spec():
    from twinrig.rigs import gantry

    seen = {}
    for name in gantry.PLANNERS:
        info = api.planner("gantry", name)
        seen[name] = info.spec_from({"rig": GANTRY, "locus": BEND, "fairness": None,
                                     "n_grid": 700})
    assert_same_spec(seen["optimal"], GantryOptimalSpec(GANTRY, BEND, fairness=None, n_grid=700))
    assert_same_spec(seen["single"], GantrySingleSpec(GANTRY, BEND, n_grid=700))
    assert_same_spec(seen["thesis"], GantryThesisSpec(GANTRY, BEND, fairness=None))
    assert_same_spec(seen["thesis-single"], GantryThesisSingleSpec(GANTRY, BEND))
    assert_same_plan(gantry.make_plan(BEND, "single", GANTRY, n_grid=700),
                     plan_optimal(GANTRY, BEND, single=True, n_grid=700))


def test_cli_prints_the_reports_and_ends_the_line(capsys):
    from twinrig import report
    from twinrig.rigs import arms

    a = _parser(arms).parse_args(["--planner", "single-optimal", "--n-grid", "200"])
    plan = arms.plan_from_args(a)
    assert plan.planner == "single-optimal"
    err = capsys.readouterr().err
    # not a terminal: plain lines, each ended by a newline, no carriage return
    assert err.startswith("  planning  single-optimal: toppra profile") and err.endswith("\n")
    assert "\r" not in err
    assert not report.line_open()
