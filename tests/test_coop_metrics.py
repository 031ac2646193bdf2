"""sim/coop_metrics.py, sim/arm_metrics.py, sim/gantry_metrics.py: the cooperative rigs' typed
run metrics, checked against hand-computed figures and against the MuJoCo scenes' own force
ranges; their ``as_dict()`` are exactly the metric names runs, metrics.json and the golden
values use."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planners.arm_single import plan_single_specified
from planners.gantry_common import JOINTS as GANTRY_JOINTS
from planners.locus import s_locus
from sim.arm_metrics import ArmRunMetrics, arm_metrics, arm_run_signals
from sim.coop_metrics import ContourErrors, ForceUse
from sim.gantry_metrics import GantryRunMetrics, gantry_metrics, gantry_run_signals
from sim.run import JointTrace, Run
from sim.scene import load_scene
from sim.simulator import simulate
from twinrig.rigs import arms, gantry

ARM_NAMES = ("max_err_x", "max_err_y", "max_contour_error", "rms_contour_error", "final_error",
             "rigid_plate.max_contour_error", "rigid_plate.max_angle_deg", "peak_force_ratio",
             "saturated_fraction", "model2.max_err_x", "model2.max_err_y",
             "model2.max_contour_error", "model2.rms_contour_error", "model2.final_error",
             "plan_duration")
GANTRY_NAMES = ("max_err_x", "max_err_y", "max_contour_error", "rms_contour_error",
                "final_error", "plan_duration", "peak_force_ratio", "saturated_fraction",
                "scene_a_max_A", "plan_a_max_A")


def _scene_force_limits(scene_name: str) -> dict[str, float]:
    """Each actuator's force range half-width as the compiled MuJoCo scene holds it."""
    m = load_scene(scene_name).model
    return {m.actuator(i).name: float(m.actuator_forcerange[i, 1]) for i in range(m.nu)}


def _run_with_forces(forces: dict[str, list[float]]) -> Run:
    n = len(next(iter(forces.values())))
    z = np.zeros(n)
    return Run("test", np.arange(n) * 0.1, {j: JointTrace(z, z, z, z) for j in forces},
               tuple(forces), extra={f"{j}.force": np.asarray(f, float) for j, f in forces.items()})


# ------------------------------------------------------------------ the shared figures
def test_contour_errors_by_hand():
    sig = {"err_x": np.array([0.0, 3.0, -4.0]), "err_y": np.array([0.0, -1.0, 2.0]),
           "contour_error": np.array([0.0, 1.0, 2.0])}
    e = ContourErrors.of(sig)
    assert (e.max_err_x, e.max_err_y, e.max_contour_error) == (4.0, 2.0, 2.0)
    assert e.rms_contour_error == pytest.approx(math.sqrt(5 / 3), rel=1e-15)
    assert e.final_error == pytest.approx(math.sqrt(20.0), rel=1e-15)
    # the rms over the chosen samples only; the maxima stay over all
    m = ContourErrors.of(sig, rms_mask=np.array([True, True, False]))
    assert m.rms_contour_error == pytest.approx(math.sqrt(0.5), rel=1e-15)
    assert m.max_contour_error == 2.0
    assert list(e.as_dict("model2.")) == ["model2.max_err_x", "model2.max_err_y",
                                          "model2.max_contour_error",
                                          "model2.rms_contour_error", "model2.final_error"]


def test_force_use_by_hand():
    run = _run_with_forces({"A.x": [0.0, 2.0, -4.0, 1.0], "A.y": [1.0, 0.0, 0.0, -3.0],
                            "B.x": [0.0, 0.0, 0.0, 0.0]})
    limits = {"A.x": 4.0, "A.y": 2.0, "B.x": 1.0}
    f = ForceUse.of(run, ("A.x", "A.y", "B.x", "B.y"), limits.__getitem__)   # B.y: no force
    assert f.peak_force_ratio == 1.5                         # A.y: 3 / 2
    assert f.saturated_fraction == 0.5                       # samples 2 (A.x) and 3 (A.y)
    assert f.as_dict() == {"peak_force_ratio": 1.5, "saturated_fraction": 0.5}
    assert ForceUse.of(run, ("B.y",), limits.__getitem__) == ForceUse(0.0, 0.0)


# ------------------------------------------------------------------ the arms on a real run
@pytest.fixture(scope="module")
def arm_single_run():
    plan = plan_single_specified(s_locus(), lead_in=0.1)     # saturates: force use is tested
    run = simulate(load_scene("dual_arm"), plan, settle=arms.SETTLE)
    return plan, run


def test_arm_metrics_names_values_and_the_rig_glue(arm_single_run):
    plan, run = arm_single_run
    m = arm_metrics(plan, run, arms.rig_of(plan), arms.locus_of(plan))
    assert isinstance(m, ArmRunMetrics)
    d = m.as_dict()
    assert tuple(d) == ARM_NAMES
    assert arms.run_metrics(plan, run) == d
    assert all(isinstance(v, float) for v in d.values())
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.plan_duration = 0.0  # type: ignore[misc]
    # the figures are those of the run's signals
    sig = arm_run_signals(plan, run, arms.rig_of(plan), arms.locus_of(plan))
    assert d["max_err_x"] == np.max(np.abs(sig["err_x"]))
    assert d["final_error"] == math.hypot(sig["err_x"][-1], sig["err_y"][-1])
    assert d["rigid_plate.max_angle_deg"] == pytest.approx(0.0, abs=1e-12)   # B holds still
    assert d["plan_duration"] == plan.duration


def test_arm_force_use_is_against_the_scenes_own_ranges(arm_single_run):
    plan, run = arm_single_run
    lim = _scene_force_limits("dual_arm")
    ratio = np.stack([np.abs(run.extra[f"{j}.force"]) / lim[j] for j in arms.JOINTS])
    m = arms.RIG.metrics(plan, run)
    assert m.force.peak_force_ratio == pytest.approx(ratio.max(), rel=1e-12)
    assert m.force.saturated_fraction == np.mean(ratio.max(axis=0) >= 1 - 1e-9)
    assert m.force.saturated_fraction > 0.5                  # A alone saturates (Table 3.2)


# ------------------------------------------------------------------ the gantries on a real run
@pytest.fixture(scope="module")
def gantry_v_run():
    # the V planned for 0.5 m/s² per axis, played on the scene built for the default 1 m/s²
    plan = gantry.make_plan(gantry.make_locus("v"), "optimal", gantry.make_rig(0.5))
    run = simulate(load_scene(gantry.SCENE), plan, settle=gantry.settle_time(plan))
    return plan, run


def test_gantry_metrics_names_values_and_the_rig_glue(gantry_v_run):
    plan, run = gantry_v_run
    m = gantry_metrics(plan, run, gantry.rig_of(plan), gantry.locus_of(plan))
    assert isinstance(m, GantryRunMetrics)
    d = m.as_dict()
    assert tuple(d) == GANTRY_NAMES
    assert gantry.run_metrics(plan, run) == d
    assert (d["scene_a_max_A"], d["plan_a_max_A"]) == (1.0, 0.5)
    # the rms contour error is over the plan's duration, not the settling after it
    sig = gantry_run_signals(plan, run, gantry.rig_of(plan), gantry.locus_of(plan))
    c = sig["contour_error"][run.t <= plan.duration + 1e-12]
    assert run.t[-1] > plan.duration + 0.1 and c.size < run.n
    assert d["rms_contour_error"] == pytest.approx(np.sqrt(np.mean(c ** 2)), rel=1e-12)
    lim = _scene_force_limits(gantry.SCENE)
    peak = max(np.max(np.abs(run.extra[f"{j}.force"])) / lim[j] for j in GANTRY_JOINTS)
    assert d["peak_force_ratio"] == pytest.approx(peak, rel=1e-12)
    assert 0 < d["peak_force_ratio"] < 1 and d["saturated_fraction"] == 0.0
