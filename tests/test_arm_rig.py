"""twinrig/rigs/arms.py + sim/recording_arms.py: run metrics, Table 3.2 parts, CLI glue."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from planners.arm_optimal import plan_single_optimal
from planners.arm_single import SingleArmSpec, plan_single_specified
from planners.locus import s_locus
from planners.plan import Plan
from sim.scene import load_scene
from sim.simulator import simulate
from twinrig.rigs import arms

K_P = 15.0


@pytest.fixture(scope="module")
def coop():
    plan = arms.two_stage_plan(1.0).plan
    run = simulate(load_scene("dual_arm"), plan, settle=arms.SETTLE)
    return plan, run


@pytest.fixture(scope="module")
def single():
    plan = plan_single_specified(s_locus(), lead_in=0.1)
    run = simulate(load_scene("dual_arm"), plan, settle=arms.SETTLE)
    return plan, run


def test_second_order_model_lags_by_v_over_kp(coop):
    # Analytic: a type-1 servo following a ramp lags by v/K_p; on the relative motion the lag
    # of both robots adds up to the relative speed over K_p (0.035/15 = 2.33 mm at cruise).
    plan, run = coop
    m = arms.run_metrics(plan, run)
    lag = 0.035 / K_P
    assert m["model2.max_err_x"] == pytest.approx(lag, rel=0.06)
    assert m["model2.max_err_y"] == pytest.approx(lag, rel=0.06)
    # MuJoCo's geared, gravity-compensated arms behave close to that model when they are not
    # driven into their force limits for long
    assert abs(m["max_err_x"] - m["model2.max_err_x"]) < 3e-4
    assert abs(m["max_err_y"] - m["model2.max_err_y"]) < 3e-4
    assert m["final_error"] < 1e-5


def test_one_arm_alone_saturates_and_loses_the_contour(coop, single):
    mc = arms.run_metrics(*coop)
    ms = arms.run_metrics(*single)
    # the single arm needs ~0.68 rad/s² (knot level) with force for 1.5 x 0.3 rad/s²
    assert arms.peaks(single[0])["peak_acc_knot"] > 0.6
    assert ms["saturated_fraction"] > 0.5 > mc["saturated_fraction"]
    assert ms["max_err_x"] > 2 * mc["max_err_x"]
    assert ms["max_err_y"] > 2 * mc["max_err_y"]
    # without a torque limit (2nd-order model) the two are about equal (docs/readings.md §1.2)
    assert ms["model2.max_err_x"] == pytest.approx(mc["model2.max_err_x"], rel=0.05)


def test_run_signals_relative_position_matches_mujoco_sites(coop):
    import mujoco

    plan, run = coop
    sig = arms.run_signals(plan, run)
    scene = load_scene("dual_arm")
    m, d = scene.model, mujoco.MjData(scene.model)
    for k in (0, 500, 1000, run.n - 1):
        for j in arms.JOINTS:
            d.qpos[m.joint(j).qposadr[0]] = run.position(j)[k]
        mujoco.mj_kinematics(m, d)
        rel = d.site("A.tip").xpos - d.site("B.tip").xpos
        np.testing.assert_allclose([sig["rel_x"][k], sig["rel_y"][k]], rel[:2], atol=1e-12)
    np.testing.assert_allclose(sig["err_x"], sig["rel_x"] - sig["rel_x.ref"])


def test_rigid_plate_turns_only_when_b_moves(coop, single):
    mc = arms.run_metrics(*coop)
    ms = arms.run_metrics(*single)
    assert ms["rigid_plate.max_angle_deg"] == pytest.approx(0.0, abs=1e-9)
    assert ms["rigid_plate.max_contour_error"] == pytest.approx(ms["max_contour_error"])
    assert mc["rigid_plate.max_angle_deg"] > 1.0
    assert mc["rigid_plate.max_contour_error"] > mc["max_contour_error"]


def test_locus_survives_the_plan_folder(coop, tmp_path):
    plan, _ = coop
    back = Plan.load(plan.save(tmp_path / "p"))
    loc = arms.locus_of(back)
    ref = s_locus()
    assert loc.length == pytest.approx(ref.length)
    s = np.linspace(0, ref.length, 50)
    np.testing.assert_allclose(loc.point(s), ref.point(s), atol=1e-12)


def test_plan_from_args_for_every_planner(tmp_path):
    ap = argparse.ArgumentParser()
    arms.add_plan_arguments(ap)
    for planner in arms.PLANNERS:
        args = ap.parse_args(["--planner", planner, "--n-grid", "400", "--coop-stages", "2",
                              "--coop-evaluations", "10"])
        plan = arms.plan_from_args(args)
        assert plan.rig == "arms" and plan.joints == arms.JOINTS
        assert plan.planner == planner
        assert arms.summary(plan)[0].startswith("duration")


def test_recording_carries_the_error_series(coop, tmp_path):
    from sim.recording import list_entities, read_scalars

    plan, run = coop
    run = run.with_metrics(arms.run_metrics(plan, run))
    path = tmp_path / "run.rrd"
    arms.record(plan, run, path)
    ents = list_entities(path)
    for e in ("/arms/world/A/links", "/arms/world/B/links", "/arms/workpiece/objective",
              "/arms/workpiece/achieved", "/arms/world/paths/A.planned"):
        assert e in ents
    sc = read_scalars(path)
    sig = arms.run_signals(plan, run)
    t, ex = sc["/arms/error/x"]
    assert t.size == run.n
    np.testing.assert_allclose(ex, sig["err_x"], rtol=1e-6, atol=1e-12)
    assert "/arms/joints/A.alpha/acceleration/limit_hi" in sc


def test_optimal_plan_runs_in_mujoco_close_to_the_model():
    plan = plan_single_optimal(SingleArmSpec(s_locus()), n_grid=500)
    run = simulate(load_scene("dual_arm"), plan, settle=arms.SETTLE)
    m = arms.run_metrics(plan, run)
    assert m["max_contour_error"] < 5e-4
    assert abs(m["max_err_x"] - m["model2.max_err_x"]) < 3e-4


def test_scenarios_are_named_and_grouped():
    scs = arms.scenarios()
    names = [s.name for s in scs]
    assert len(set(names)) == len(names)
    assert all(n.startswith("arms.") for n in names)
    assert {"arms.equal_time.coop", "arms.equal_time.single", "arms.min_time.coop"} <= set(names)
