"""The belt rig's Rerun recording, read back from the .rrd file, and the planned derivatives
that the cooperative rigs' recordings draw."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from models.belt import BeltDriveParams
from planners.belt import BeltMoveSpec, plan_belt
from sim.belt_metrics import belt_run_signals
from sim.belt_scene import load_belt_scene
from sim.recording import RecordingError, list_entities, planned_derivatives, read_scalars
from sim.recording_belt import record_belt
from sim.simulator import simulate

#: Rerun stores the duration timeline in integer nanoseconds.
T_RES = 1e-9


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    run = simulate(load_belt_scene(), plan, settle=0.02)
    run = run.with_metrics({"final_error": 1.5e-9})
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    record_belt(plan, run, path)
    return plan, run, path, read_scalars(path)


def check_series(series, entity, t, values):
    assert entity in series, f"{entity} missing; have {sorted(series)}"
    ts, vs = series[entity]
    assert ts.shape == np.shape(t), entity
    np.testing.assert_allclose(ts, t, rtol=0, atol=T_RES)
    np.testing.assert_array_equal(vs, values)


def test_run_series_equal_the_run(recorded):
    plan, run, _, series = recorded
    m, ld = run.joints["belt.motor"], run.joints["belt.load"]
    sig = belt_run_signals(plan, run, BeltDriveParams())
    t = run.t
    check_series(series, "/belt/position/motor", t, m.position)
    check_series(series, "/belt/position/load", t, ld.position)
    check_series(series, "/belt/velocity/motor", t, m.velocity)
    check_series(series, "/belt/velocity/load", t, ld.velocity)
    check_series(series, "/belt/acceleration/motor", t, m.acceleration)
    check_series(series, "/belt/acceleration/load", t, ld.acceleration)
    check_series(series, "/belt/torque/motor", t, run.extra["belt.motor.force"])
    check_series(series, "/belt/load_error", t, ld.position - 0.1)
    check_series(series, "/belt/velocity/motor_derived", t, sig["belt.motor.vel_derived"])
    check_series(series, "/belt/velocity/motor_rigid", t, sig["belt.motor.vel_rigid"])
    check_series(series, "/belt/acceleration/motor_filtered", t, sig["belt.motor.acc_filtered"])


def test_plan_series_equal_the_plan(recorded):
    plan, run, _, series = recorded
    r, u, ts = plan["belt.reference"], plan["belt.motor"], plan.ts
    check_series(series, "/belt/position/reference", plan.t, r)
    check_series(series, "/belt/position/command", plan.t, u)
    check_series(series, "/belt/velocity/reference", plan.t[:-1], np.diff(r) / ts)
    check_series(series, "/belt/acceleration/reference", plan.t[1:-1], np.diff(r, 2) / ts**2)
    # the limits span the whole run
    check_series(series, "/belt/velocity/limit", [run.t[0], run.t[-1]], [24.0, 24.0])
    check_series(series, "/belt/acceleration/limit", [run.t[0], run.t[-1]], [4314.0, 4314.0])


def test_every_expected_entity_is_present(recorded):
    _, _, path, _ = recorded
    ents = set(list_entities(path))
    expected = {f"/belt/position/{k}" for k in ("reference", "command", "motor", "load")}
    expected |= {f"/belt/velocity/{k}" for k in ("reference", "motor", "motor_derived",
                                                 "motor_rigid", "load", "limit")}
    expected |= {f"/belt/acceleration/{k}" for k in ("reference", "motor", "motor_filtered",
                                                     "load", "limit")}
    expected |= {"/belt/load_error", "/belt/torque/motor", "/belt/info",
                 "/belt/world/belt.motor_pulley/belt.motor_pulley",
                 "/belt/world/belt.load_pulley/belt.load_marker", "/belt/world/belt.frame"}
    assert expected <= ents, sorted(expected - ents)


def view_origins(path) -> set[str]:
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert len(stores) == 1, stores
    assert stores[0].application_id == reader.recordings()[0].application_id == "twinrig_belt"
    origins = set()
    for ch in reader.stream(store=stores[0]):
        rb = ch.to_record_batch()
        if "ViewBlueprint:space_origin" in rb.schema.names:
            for v in rb.column("ViewBlueprint:space_origin").to_pylist():
                origins.update(v if isinstance(v, list) else [v])
    return origins


def test_a_blueprint_is_stored_with_a_view_per_quantity(recorded):
    _, _, path, _ = recorded
    origins = view_origins(path)
    assert {"/belt/position", "/belt/velocity", "/belt/acceleration", "/belt/load_error",
            "/belt/torque", "/belt/world", "/belt/info"} <= origins, origins


def test_plan_only_recording(tmp_path):
    plan = plan_belt(BeltMoveSpec(q_to=0.05, compensate=False))
    record_belt(plan, None, tmp_path / "plan.rrd")
    series = read_scalars(tmp_path / "plan.rrd")
    check_series(series, "/belt/position/command", plan.t, plan["belt.motor"])
    assert "/belt/position/motor" not in series      # nothing measured without a run
    assert view_origins(tmp_path / "plan.rrd")


def test_reading_a_missing_or_corrupt_recording(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        read_scalars(tmp_path / "none.rrd")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not an rrd file at all")
    with pytest.raises(RecordingError, match="cannot read the recording"):
        read_scalars(bad)


def test_planned_derivatives_are_the_derivative_at_the_plan_samples():
    # independent: an analytic motion. Central differences are exact for a parabola (v = a·t,
    # a constant) at every interior sample, and second-order on a sine, where a one-sided
    # difference drawn at t_k is off by about a·ts/2 (half a sample early or late)
    ts, acc = 0.002, 3.0
    t = np.arange(200) * ts
    v, a = planned_derivatives(0.5 * acc * t ** 2, ts)
    np.testing.assert_allclose(v[1:-1], acc * t[1:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1:-1], acc, rtol=1e-9)
    w = 2 * np.pi * 2.0
    v, a = planned_derivatives(np.sin(w * t), ts)
    err = np.abs(v[1:-1] - w * np.cos(w * t[1:-1])).max()
    assert err < (w * ts) ** 2 * w / 6 * 1.01
    assert err < 0.05 * np.abs(np.diff(np.sin(w * t)) / ts - w * np.cos(w * t[:-1])).max()
    np.testing.assert_allclose(a[1:-1], -w ** 2 * np.sin(w * t[1:-1]), atol=w ** 4 * ts ** 2 / 12 * 1.01)
    # rest before the first and after the last sample, as the simulator plays a plan
    q = np.array([1.0, 1.0, 1.5, 2.5, 3.0])
    v, a = planned_derivatives(q, 0.5)
    np.testing.assert_allclose(v, [0.0, 0.5, 1.5, 1.5, 0.5])
    np.testing.assert_allclose(a, [0.0, 2.0, 2.0, -2.0, -2.0])


@pytest.mark.parametrize("rig", ["arms", "gantry"])
def test_both_cooperative_rigs_draw_planned_motion_alike(tmp_path, rig):
    # one recorder: every joint's planned velocity and acceleration are at the plan's own
    # instants, the derivatives of the planned positions in the joint's unit/s and unit/s²
    from planners.arm_single import plan_single_specified
    from planners.locus import s_locus
    from twinrig.rigs import arms, gantry

    if rig == "arms":
        plan, group = plan_single_specified(s_locus(), lead_in=0.1), "joints"
        arms.record(plan, None, tmp_path / "plan.rrd")
    else:
        plan, group = gantry.make_plan(gantry.make_locus("s"), "single", gantry.make_rig(1.0)), "axes"
        gantry.record(plan, None, tmp_path / "plan.rrd")
    series = read_scalars(tmp_path / "plan.rrd")
    for j in plan.joints:
        v, a = planned_derivatives(plan[j], plan.ts)
        check_series(series, f"/{rig}/{group}/{j}/position/planned", plan.t, plan[j])
        check_series(series, f"/{rig}/{group}/{j}/velocity/planned", plan.t, v)
        check_series(series, f"/{rig}/{group}/{j}/acceleration/planned", plan.t, a)
