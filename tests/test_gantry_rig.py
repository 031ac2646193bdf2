"""The gantry rig's CLI glue, run metrics from MuJoCo and its Rerun recording."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pytest

from models.errors import FileFormatError, ParameterError
from planners.plan import Plan
from sim.recording import list_entities, read_scalars
from sim.scene import load_scene
from sim.simulator import simulate
from twinrig.rigs import gantry


def _args(**kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    gantry.add_plan_arguments(p)
    argv = []
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return p.parse_args(argv)


@pytest.fixture(scope="module")
def optimal_run():
    plan = gantry.plan_from_args(_args(locus="s", planner="optimal"))
    run = simulate(load_scene(gantry.SCENE), plan, settle=gantry.settle_time(plan))
    run = run.with_extra(gantry.run_signals(plan, run))
    return plan, run.with_metrics(gantry.run_metrics(plan, run))


def test_plan_args_defaults_and_limits(tmp_path):
    p = gantry.plan_from_args(_args(locus="v", planner="single"))
    assert p.params["a_max_A"] == 0.5            # the V's default limit (docs/readings.md §1.3)
    p2 = gantry.plan_from_args(_args(locus="s", planner="optimal", amax=1.0, amax_b=0.5,
                                     fairness="off"))
    assert p2.params["a_max_B"] == 0.5 and p2.params["fairness"] is None
    assert p2.metrics["split_w"] == pytest.approx(2 / 3)
    f = tmp_path / "l.csv"
    f.write_text("x,y\n0,0\n0.02,0\n0.02,0.02\n")
    p3 = gantry.plan_from_args(_args(locus=str(f), planner="optimal", ts=0.001))
    assert p3.ts == 0.001 and p3.params["locus"]["name"] == "l"
    with pytest.raises(ParameterError, match="fairness"):
        gantry.plan_from_args(_args(locus="s", planner="optimal", fairness="0.2"))
    with pytest.raises(FileFormatError):
        gantry.plan_from_args(_args(locus=str(tmp_path / "missing.csv"), planner="optimal"))


def test_plan_folder_round_trip_keeps_the_locus(tmp_path, optimal_run):
    plan, _ = optimal_run
    plan.save(tmp_path / "p")
    back = Plan.load(tmp_path / "p")
    loc = gantry.locus_of(back)
    assert loc.length == pytest.approx(gantry.make_locus("s").length, rel=1e-12)
    assert gantry.rig_of(back).a.a_max == plan.params["a_max_A"]
    for key in ("base_A", "base_B", "axis_signs_A", "axis_signs_B", "T_s"):
        assert key in back.params["rig"] or key in back.params


def test_rig_of_reads_the_rig_whole_and_checks_its_sampling_time(optimal_run):
    plan, _ = optimal_run
    assert gantry.rig_of(plan) == gantry.make_rig(1.0, 1.0, 0.002)
    rig = gantry.make_rig(1.0, 0.25, 0.002)     # B's own limit is read, not A's copied
    other = dataclasses.replace(plan, params={**plan.params, "rig": rig.as_dict()})
    assert gantry.rig_of(other) == rig
    slow = dataclasses.replace(plan, params={**plan.params,
                                             "rig": {**rig.as_dict(), "ts": 0.001}})
    with pytest.raises(ParameterError, match=r"params\['rig'\] has ts = 0.001 s.*ts = 0.002 s"):
        gantry.rig_of(slow)


def test_run_metrics_against_the_plan(optimal_run):
    plan, run = optimal_run
    sig = {k: run.extra[k] for k in ("rel_x", "rel_y", "rel_x.ref", "rel_y.ref",
                                     "contour_error", "tangential_speed")}
    # at rest at the start and after settling at the end of the locus
    assert abs(sig["rel_x"][0]) < 1e-12 and abs(sig["rel_y"][0]) < 1e-12
    assert run.metrics["final_error"] < 1e-4
    # the servo lags: the achieved locus is off the objective, but by less than 1 cm
    assert 1e-5 < run.metrics["max_contour_error"] < 1e-2
    # the achieved relative position equals the one from the measured end-effector joints
    a_x = plan.params["rig"]["base_A"][0] + run.position("A.x")
    b_x = plan.params["rig"]["base_B"][0] - run.position("B.x")
    np.testing.assert_allclose(sig["rel_x"], a_x - b_x, atol=1e-12)
    # the objective column is the plan's rel held after its end
    np.testing.assert_allclose(sig["rel_x.ref"][:plan.n], plan["rel_x"], atol=0)
    assert run.metrics["peak_force_ratio"] < 1.0 and run.metrics["saturated_fraction"] == 0


def test_recording_has_the_blueprint_quantities(tmp_path, optimal_run):
    plan, run = optimal_run
    path = tmp_path / "run.rrd"
    gantry.record(plan, run, path, spawn=False)
    series = read_scalars(path)
    t, v = series["/gantry/axes/A.x/position/planned"]
    np.testing.assert_allclose(t, plan.t, atol=1e-9)
    np.testing.assert_allclose(v, plan["A.x"], atol=1e-12)
    t, v = series["/gantry/contribution/A"]
    assert np.nanmax(np.abs(v[1:] - 0.5)) < 1e-9   # equal robots, w = 0.5
    for ent in ("/gantry/speed/planned", "/gantry/speed/achieved", "/gantry/error/contour",
                "/gantry/axes/B.y/acceleration/measured", "/gantry/axes/B.y/acceleration/limit_hi"):
        assert ent in series, ent
    ents = set(list_entities(path))
    for ent in ("/gantry/locus/objective", "/gantry/locus/planned", "/gantry/locus/achieved",
                "/gantry/world/A/beam", "/gantry/world/B/stage", "/gantry/world/paths/A.planned",
                "/gantry/world/paths/B.achieved"):
        assert ent in ents, ent


def test_thesis_plan_recording_has_the_mode(tmp_path):
    plan = gantry.make_plan(gantry.make_locus("s"), "thesis", gantry.make_rig(1.0))
    gantry.record(plan, None, tmp_path / "plan.rrd", spawn=False)
    t, v = read_scalars(tmp_path / "plan.rrd")["/gantry/mode"]
    np.testing.assert_allclose(v, plan["mode"])
    assert set(np.unique(v)) - {0.0} and 0.0 in v


def test_scenarios_are_named_and_planners_all_present():
    scs = gantry.scenarios()
    names = {s.name for s in scs}
    assert names == {f"gantry.{c}.{p}" for c in ("s", "v")
                     for p in ("thesis", "optimal", "single", "thesis_single")}
    assert all(s.rig == "gantry" for s in scs)


def _tool_marks(path) -> np.ndarray:
    from rerun.chunk import RrdReader

    pos = []
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/gantry/world/B/stage/tool" and not ch.is_static:
            pos += [p[0] for p in ch.to_record_batch().column("Points3D:positions").to_pylist()]
    return np.asarray(pos)[:, :2]


def test_the_tool_mark_on_the_plate_lies_on_the_locus(tmp_path, optimal_run):
    # the 3-D view draws the workpiece plate translating with B's stage (world axes) and the
    # tool's mark on it, P_A − P_B from MuJoCo's own body frames: for the plan it lies on the
    # objective locus drawn on the plate (not on its mirror image); for the run it is off by
    # the run's contour error
    plan, run = optimal_run
    loc = gantry.locus_of(plan)
    gantry.record(plan, None, tmp_path / "plan.rrd", spawn=False)
    pts = _tool_marks(tmp_path / "plan.rrd")
    assert pts.shape[0] > 10
    assert loc.distance(pts).max() < 1e-7                     # Rerun stores float32 points
    assert loc.distance(pts * [-1.0, 1.0]).max() > 1e-3       # the mirror image is far off
    gantry.record(plan, run, tmp_path / "run.rrd", spawn=False)
    d = loc.distance(_tool_marks(tmp_path / "run.rrd")).max()
    assert d <= run.metrics["max_contour_error"] + 1e-9
    assert d > 0.5 * run.metrics["max_contour_error"]
