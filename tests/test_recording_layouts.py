"""The Rerun layouts, read back from the .rrd files: every recorded entity is in a view of the
stored blueprint, every time-series view holds one unit (the one of the quantity it plots),
no camera panel without camera frames, the loci keep the true sign of y, and the gantry's
per-axis errors are recorded beside the contour error."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from models import rigs as registry
from planners.arm_single import plan_single_specified
from planners.belt import BeltMoveSpec, plan_belt
from planners.locus import s_locus
from sim.belt_scene import load_belt_scene
from sim.recording import (ViewInfo, label_unit, list_entities, read_scalars, read_views,
                           series_labels)
from sim.recording_belt import record_belt
from sim.scene import load_scene
from sim.simulator import simulate
from twinrig.rigs import arms, gantry

#: Entities Rerun itself writes (the recording's properties), in no view by design.
INTERNAL = ("/__properties",)
#: The unit of each joint quantity, from the joint's position unit (independent of the
#: recorders: the rig registry's units and SI).
QUANTITY_UNIT = {"position": "{u}", "velocity": "{u}/s", "acceleration": "{u}/s²"}
FORCE_UNIT = {"rad": "N·m", "m": "N"}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """{rig: (plan, run, path)} for a recorded plan and run of every thesis rig."""
    d = tmp_path_factory.mktemp("layouts")
    out = {}
    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    run = simulate(load_belt_scene(), plan, settle=0.02)
    record_belt(plan, run, d / "belt.rrd")
    out["belt"] = (plan, run, d / "belt.rrd")
    plan = plan_single_specified(s_locus(), lead_in=0.1)
    run = simulate(load_scene("dual_arm"), plan, settle=0.1)
    run = run.with_metrics(arms.run_metrics(plan, run))
    arms.record(plan, run, d / "arms.rrd")
    out["arms"] = (plan, run, d / "arms.rrd")
    plan = gantry.make_plan(gantry.make_locus("s"), "optimal", gantry.make_rig(1.0))
    run = simulate(load_scene("dual_gantry"), plan, settle=0.05)
    run = run.with_metrics(gantry.run_metrics(plan, run))
    gantry.record(plan, run, d / "gantry.rrd")
    out["gantry"] = (plan, run, d / "gantry.rrd")
    return out


RIGS = ["belt", "arms", "gantry"]


@pytest.mark.parametrize("rig", RIGS)
def test_every_recorded_entity_is_in_some_view(recordings, rig):
    _, _, path = recordings[rig]
    views = read_views(path)
    ents = [e for e in list_entities(path) if not e.startswith(INTERNAL)]
    assert len(ents) > 10
    orphans = [e for e in ents if not any(v.contains(e) for v in views)]
    assert not orphans, f"{rig}: recorded but in no view: {orphans}"


@pytest.mark.parametrize("rig", RIGS)
def test_each_time_series_view_holds_one_unit(recordings, rig):
    _, _, path = recordings[rig]
    views = [v for v in read_views(path) if v.kind == "TimeSeries"]
    labels = series_labels(path)
    scalars = read_scalars(path)
    # every scalar series names its unit in its legend
    assert set(scalars) <= set(labels), sorted(set(scalars) - set(labels))
    unitless = [e for e in scalars if label_unit(labels[e]) is None]
    assert not unitless, unitless
    for v in views:
        units = {label_unit(labels[e]) for e in scalars if v.contains(e)}
        assert units, f"{rig}: view {v.name!r} shows no series"
        assert len(units) == 1, f"{rig}: view {v.name!r} mixes units {units}"
        assert label_unit(v.name) == units.pop(), v.name


@pytest.mark.parametrize("rig", ["arms", "gantry"])
def test_joint_quantities_are_plotted_apart_in_their_si_units(recordings, rig):
    plan, _, path = recordings[rig]
    desc = registry.rig(rig)
    group = {"arms": "joints", "gantry": "axes"}[rig]
    labels = series_labels(path)
    views = [v for v in read_views(path) if v.kind == "TimeSeries"]
    for j in desc.joints:
        u = desc.unit(j)
        want = {q: f.format(u=u) for q, f in QUANTITY_UNIT.items()}
        want["torque" if u == "rad" else "force"] = FORCE_UNIT[u]
        for q, unit in want.items():
            ents = [e for e in labels if e.startswith(f"/{rig}/{group}/{j}/{q}/")]
            assert ents, (j, q)
            assert {label_unit(labels[e]) for e in ents} == {unit}, (j, q)
            # one view per joint and quantity, and no view shows two quantities of a joint
            showing = [v for v in views if any(v.contains(e) for e in ents)]
            assert len(showing) == 1, (j, q, [v.name for v in showing])
            others = [e for e in labels if e.startswith(f"/{rig}/{group}/{j}/")
                      and not e.startswith(f"/{rig}/{group}/{j}/{q}/")]
            assert not any(showing[0].contains(e) for e in others), (j, q)


def test_no_camera_panel_without_camera_frames(recordings, tmp_path):
    for rig in RIGS:
        views = read_views(recordings[rig][2])
        assert not [v for v in views if v.origin.startswith("/camera")], rig
    plan, run, _ = recordings["gantry"]
    gantry.record(plan, run, tmp_path / "cam.rrd", camera=True)
    cams = [v for v in read_views(tmp_path / "cam.rrd") if v.origin == "/camera"]
    assert len(cams) == 1 and cams[0].kind == "2D"
    plan, run, _ = recordings["belt"]
    record_belt(plan, run, tmp_path / "belt_cam.rrd", camera=True)
    assert [v for v in read_views(tmp_path / "belt_cam.rrd") if v.origin == "/camera"]


def _strip(path, entity: str) -> np.ndarray:
    for ch in RrdReader(path).stream():
        if ch.entity_path == entity:
            rb = ch.to_record_batch()
            if "LineStrips3D:strips" in rb.schema.names:
                return np.asarray(rb.column("LineStrips3D:strips").to_pylist()[-1][0])
    raise AssertionError(f"no strip at {entity}")


@pytest.mark.parametrize("rig,group", [("arms", "workpiece"), ("gantry", "locus")])
def test_loci_keep_the_true_sign_of_y(recordings, rig, group):
    plan, run, path = recordings[rig]
    pts = _strip(path, f"/{rig}/{group}/planned")
    # the strip's points are plan samples (first and last kept): each lies on the plan's
    # (rel_x, rel_y), and its mirror image in x does not
    rel = np.column_stack([plan["rel_x"], plan["rel_y"]])
    assert np.allclose(pts[0, :2], rel[0], atol=1e-7)
    assert np.allclose(pts[-1, :2], rel[-1], atol=1e-7)
    d = np.min(np.linalg.norm(pts[:, None, :2] - rel[None, ::5], axis=2), axis=1)
    assert d.max() < 1e-3
    flipped = np.min(np.linalg.norm(pts[:, None, :2] * [1, -1] - rel[None, ::5], axis=2), axis=1)
    assert flipped.max() > 5e-3
    np.testing.assert_array_equal(pts[:, 2], 0.0)
    # the objective locus is the planner's locus, with its true coordinates
    obj = _strip(path, f"/{rig}/{group}/objective")
    loc = s_locus() if rig == "arms" else gantry.locus_of(plan)
    assert loc.distance(obj[:, :2]).max() < 1e-7
    # the view looks down the z axis with the world's y up on the screen
    view = next(v for v in read_views(path) if v.origin == f"/{rig}/{group}")
    assert view.kind == "3D"
    eye = _eye(path, view)
    assert eye["EyeControls3D:eye_up"] == [0.0, 1.0, 0.0]
    pos, target = np.array(eye["EyeControls3D:position"]), np.array(eye["EyeControls3D:look_target"])
    assert pos[2] > target[2] and np.allclose(pos[:2], target[:2])


def _eye(path, view: ViewInfo) -> dict:
    reader = RrdReader(path)
    found: dict[str, dict] = {}
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb = ch.to_record_batch()
        names = rb.schema.names
        if "ViewBlueprint:space_origin" in names and \
                rb.column("ViewBlueprint:space_origin").to_pylist()[-1] == [view.origin]:
            found["view"] = {"path": ch.entity_path}
        if "EyeControls3D:eye_up" in names:
            found[ch.entity_path.rsplit("/", 1)[0]] = {
                n: rb.column(n).to_pylist()[-1][0] for n in names if n.startswith("EyeControls3D:")}
    return found[found["view"]["path"]]


def test_gantry_records_per_axis_errors_beside_the_contour_error(recordings):
    plan, run, path = recordings["gantry"]
    sc = read_scalars(path)
    sig = gantry.run_signals(plan, run)
    # independent: the achieved relative position from the measured joints and the rig's
    # frames (eq. 4.6: B's x mirrored), minus the objective at the same instants
    rig = gantry.rig_of(plan)
    ax, ay = rig.robot("A").to_global(run.position("A.x"), run.position("A.y"))
    bx, by = rig.robot("B").to_global(run.position("B.x"), run.position("B.y"))
    rel_x, rel_y = (ax - bx) - (ax[0] - bx[0]), (ay - by) - (ay[0] - by[0])
    for axis, rel in (("x", rel_x), ("y", rel_y)):
        t, e = sc[f"/gantry/error/{axis}"]
        np.testing.assert_allclose(t, run.t, atol=1e-9)
        np.testing.assert_allclose(e, rel - sig[f"rel_{axis}.ref"], atol=1e-9)
        assert np.max(np.abs(e)) == pytest.approx(run.metrics[f"max_err_{axis}"], rel=1e-12)
    err_view = next(v for v in read_views(path) if v.origin == "/gantry/error")
    assert all(err_view.contains(f"/gantry/error/{k}") for k in ("x", "y", "contour"))


def test_arms_world_is_drawn_with_y_up(recordings):
    import rerun as rr

    _, _, path = recordings["arms"]
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/arms/world" and "ViewCoordinates:xyz" in ch.to_record_batch().schema.names:
            xyz = ch.to_record_batch().column("ViewCoordinates:xyz").to_pylist()[-1][0]
            assert list(xyz) == list(rr.ViewCoordinates.RIGHT_HAND_Y_UP.as_arrow_array()[0].as_py())
            return
    raise AssertionError("no view coordinates at /arms/world")


def test_view_contents_rules():
    v = ViewInfo("TimeSeries", "x (m)", "/g/a", ("$origin/**", "+ /g/share/**", "- /g/a/skip"))
    assert v.contains("/g/a") and v.contains("/g/a/b/c") and v.contains("/g/share/A")
    assert not v.contains("/g/ab") and not v.contains("/g/a/skip") and not v.contains("/g")
    exact = ViewInfo("TimeSeries", "y (m)", "/", ("/g/mode",))
    assert exact.contains("/g/mode") and not exact.contains("/g/mode/x")


@pytest.mark.parametrize("rig", RIGS)
def test_a_plan_alone_gets_no_empty_plot(recordings, rig, tmp_path):
    plan, _, _ = recordings[rig]
    path = tmp_path / "plan.rrd"
    if rig == "belt":
        record_belt(plan, None, path)
    else:
        (arms if rig == "arms" else gantry).record(plan, None, path)
    labels, scalars = series_labels(path), read_scalars(path)
    for v in read_views(path):
        if v.kind == "TimeSeries":
            units = {label_unit(labels[e]) for e in scalars if v.contains(e)}
            assert len(units) == 1, (rig, v.name, units)


def test_sim_video_lays_out_the_camera_panel_it_fills(tmp_path, capsys):
    from sim.video import renderer_status

    why = renderer_status()
    if why is not None:
        pytest.skip(f"no offscreen renderer here: {why}")
    from twinrig.cli import main

    plan_belt(BeltMoveSpec(q_to=0.05)).save(tmp_path / "plan")
    assert main(["sim", "belt", "--plan", str(tmp_path / "plan"), "--out", str(tmp_path / "run"),
                 "--settle", "0.01", "--video"]) == 0
    path = tmp_path / "run" / "run.rrd"
    cams = [v for v in read_views(path) if v.origin == "/camera"]
    assert len(cams) == 1 and cams[0].contains("/camera")
    ents = [e for e in list_entities(path) if not e.startswith(INTERNAL)]
    assert "/camera" in ents
    assert all(any(v.contains(e) for v in read_views(path)) for e in ents)


def test_a_run_without_actuator_forces_gets_no_force_plot(recordings, tmp_path):
    # a rig's run over the network reports positions, not forces: no empty torque plot
    from dataclasses import replace

    for rig in RIGS:
        plan, run, _ = recordings[rig]
        bare = replace(run, extra={k: v for k, v in run.extra.items() if not k.endswith(".force")})
        path = tmp_path / f"{rig}.rrd"
        if rig == "belt":
            record_belt(plan, bare, path)
        else:
            (arms if rig == "arms" else gantry).record(plan, bare, path)
        labels, scalars = series_labels(path), read_scalars(path)
        for v in read_views(path):
            if v.kind == "TimeSeries":
                assert {label_unit(labels[e]) for e in scalars if v.contains(e)}, (rig, v.name)


def test_user_locus_and_coop_split_entities_are_in_views(tmp_path):
    """The entities other features add to the arms' recording — the given points of a fitted
    user locus and the split a coop-optimal plan found — land in the planar view too, with
    the true sign of y."""
    from planners.arm_coop_optimal import CoopOptimalSpec, plan_coop_optimal
    from planners.locus_fit import points_locus

    th = np.linspace(0.0, np.pi, 40)
    pts = np.column_stack([0.01 * (1 - np.cos(th)), -0.01 * np.sin(th)])   # y < 0 everywhere
    loc = points_locus(pts)
    plan = plan_coop_optimal(CoopOptimalSpec(loc, stages=(2,), evaluations=20, search_grid=60,
                                             n_grid=400))
    path = tmp_path / "coop.rrd"
    arms.record(plan, None, path)
    views = read_views(path)
    ents = [e for e in list_entities(path) if not e.startswith(INTERNAL)]
    for e in ("/arms/workpiece/given", "/arms/workpiece/split/A", "/arms/workpiece/split/pairs"):
        assert e in ents
    orphans = [e for e in ents if not any(v.contains(e) for v in views)]
    assert not orphans, orphans
    split_b = _strip(path, "/arms/workpiece/split/B")
    assert split_b.shape[1] == 3 and np.allclose(split_b[:, 2], 0.0)
    given = None
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/arms/workpiece/given":
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith(":positions")][0]
            given = np.asarray(rb.column(col).to_pylist()[-1])
    assert given is not None and given.shape == (40, 3)
    assert np.allclose(given[:, :2], pts - pts[0], atol=1e-12)   # true coordinates, y < 0
