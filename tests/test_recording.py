"""The belt rig's Rerun recording, read back from the .rrd file."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from models.belt import BeltDriveParams
from planners.belt import BeltMoveSpec, plan_belt
from sim.belt_metrics import belt_run_signals
from sim.belt_scene import load_belt_scene
from sim.recording import RecordingError, list_entities, read_scalars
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
