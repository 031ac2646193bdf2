"""The MuJoCo belt scene played by sim.simulator against the exact linear model.

Tolerances. The scene integrates with RK4 at h = 62.5 µs (two substeps per 125 µs command).
Every command change falls on a step boundary, so the only error is RK4's truncation on the
smooth pieces: for the fastest mode (the belt, ω ≈ 2920 rad/s, ωh ≈ 0.18) the per-step
relative error is ≈ (ωh)⁵/120 ≈ 2e-6 *of that mode's own amplitude*, which is micro-radians —
so positions agree to ~1e-11 rad (measured 3e-11 on a 2π move), far below 1e-8 rad. Velocities
and accelerations carry the same error multiplied by ω and ω²: measured 1.5e-7 rad/s and
2.6e-4 rad/s² (1e-6 relative to the 250–700 rad/s² peaks); the torque is a combination
kp·(u − θ_M) − kv·θ̇_M, measured 4e-10 N·m. The bounds below keep ~10× margin on these.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from models.belt import BeltDriveParams, belt_state_space
from models.errors import ParameterError
from models.lti import simulate_zoh
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.belt_scene import belt_params_of, load_belt_scene
from sim.run import Run
from sim.scene import SceneError, SimulationError, load_scene
from sim.simulator import Simulator, simulate, substeps_for

TOL = {"position": 1e-9, "velocity": 2e-6, "acceleration": 3e-3, "torque": 5e-9}
DEFAULT = BeltDriveParams()


def exact(params: BeltDriveParams, u: np.ndarray, ts: float):
    return simulate_zoh(belt_state_space(params), u, ts, x0=np.array([u[0], 0.0, u[0], 0.0]))


def assert_matches_exact(run: Run, params: BeltDriveParams, ts: float) -> None:
    m, ld = run.joints["belt.motor"], run.joints["belt.load"]
    z = exact(params, m.command, ts)
    n = run.n
    pairs = [(m.position, "motor", "position"), (ld.position, "load", "position"),
             (m.velocity, "motor_vel", "velocity"), (ld.velocity, "load_vel", "velocity"),
             (m.acceleration, "motor_acc", "acceleration"),
             (ld.acceleration, "load_acc", "acceleration"),
             (run.extra["belt.motor.force"], "motor_torque", "torque")]
    for got, name, kind in pairs:
        err = float(np.max(np.abs(got - z.output(name)[:n])))
        assert err <= TOL[kind], f"{name}: max error {err:.3g} > {TOL[kind]:g}"


@pytest.fixture(scope="module")
def scene():
    return load_belt_scene()


@pytest.mark.parametrize("compensate", [True, False], ids=["compensated", "uncompensated"])
def test_thesis_move_matches_the_exact_model(scene, compensate):
    plan = plan_belt(BeltMoveSpec(q_to=2 * math.pi, compensate=compensate))
    run = simulate(scene, plan, settle=0.05)
    assert run.n == plan.n + int(round(0.05 / plan.ts))
    np.testing.assert_allclose(run.t, np.arange(run.n) * plan.ts, atol=1e-15)
    np.testing.assert_array_equal(run.command("belt.motor")[: plan.n], plan["belt.motor"])
    assert run.actuated == ("belt.motor",)
    assert run.meta["substeps"] == 2 and run.meta["integrator"] == "mjINT_RK4"
    assert_matches_exact(run, DEFAULT, plan.ts)


def test_non_default_params_written_into_the_scene_still_match(tmp_path):
    params = BeltDriveParams(K_p=25.0, K_vg=0.004, K_L=20.0, D_L=1e-3, J_M=2e-5, J_L=3e-5)
    scene = load_belt_scene(params)
    got = belt_params_of(scene.model)
    for k in ("K_p", "K_vg", "K_L", "D_L", "J_M", "J_L"):
        assert getattr(got, k) == pytest.approx(getattr(params, k), rel=1e-12), k
    plan = plan_belt(BeltMoveSpec(q_to=1.0, params=params))
    run = simulate(scene, plan, settle=0.02)
    assert_matches_exact(run, params, plan.ts)
    # and it is not the default model (the test can tell them apart)
    z = exact(DEFAULT, run.command("belt.motor"), plan.ts)
    assert np.max(np.abs(run.position("belt.load") - z.output("load")[: run.n])) > 1e-4


def test_control_period_must_be_a_whole_multiple_of_the_physics_step(scene):
    with pytest.raises(ParameterError, match=r"control period 0.0001 s must be a whole "
                                             r"multiple of the physics step 6.25e-05 s"):
        Simulator(scene, 1e-4)
    with pytest.raises(ParameterError, match="whole multiple"):
        substeps_for(3e-5, 6.25e-5)
    assert substeps_for(125e-6, 6.25e-5) == 2
    t = np.arange(10) * 1e-4
    plan = Plan("belt", "test", t, {"belt.motor": np.zeros(10)}, ("belt.motor",), ts=1e-4)
    with pytest.raises(ParameterError, match="whole multiple"):
        simulate(scene, plan)


def test_plan_whose_joints_do_not_fit_the_scene_is_refused(scene):
    t = np.arange(10) * 125e-6
    plan = Plan("arms", "test", t, {"A.alpha": np.zeros(10)}, ("A.alpha",), ts=125e-6)
    with pytest.raises(SceneError, match=r"does not fit scene 'belt_drive'.*no actuator 'A.alpha'"):
        simulate(scene, plan)
    no_cmd = Plan("belt", "test", t, {"belt.reference": np.zeros(10)}, (), ts=125e-6)
    with pytest.raises(SceneError, match=r"no command for actuators \['belt.motor'\]"):
        simulate(scene, no_cmd)


def test_unstable_model_raises_simulation_error_not_garbage():
    def absurd(spec: mujoco.MjSpec) -> None:
        spec.tendon("belt.belt").stiffness[0] = 1e12      # ω·h ≫ RK4's stability limit
    scene = load_scene("belt_drive", edit=absurd)
    plan = plan_belt(BeltMoveSpec(q_to=0.1, compensate=False))
    with pytest.raises(SimulationError, match=r"MuJoCo warned.*mjWARN_BADQACC.*not trustworthy"):
        simulate(scene, plan)


def test_bad_settle_and_command(scene):
    plan = plan_belt(BeltMoveSpec(q_to=0.01, compensate=False))
    with pytest.raises(ParameterError, match="settle must be >= 0 s"):
        simulate(scene, plan, settle=-1.0)
    sim = Simulator(scene, 125e-6)
    with pytest.raises(ParameterError, match=r"command must have 1 values"):
        sim.reset(np.zeros(2))
    with pytest.raises(ParameterError, match="command must be finite"):
        sim.reset(np.array([np.nan]))


def test_stepwise_simulator_equals_simulate(scene):
    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    run = simulate(scene, plan)
    sim = Simulator(scene, plan.ts)
    u = plan["belt.motor"]
    sim.reset(u[:1])
    states = [sim.step(u[k: k + 1]) for k in range(200)]
    q = np.array([s.q for s in states])
    j = scene.joint_index("belt.load")
    np.testing.assert_array_equal(q[:, j], run.position("belt.load")[:200])
    np.testing.assert_array_equal(np.array([s.force[0] for s in states]),
                                  run.extra["belt.motor.force"][:200])
    sim.check()


def test_starts_at_rest_on_the_first_command(scene):
    t = np.arange(400) * 125e-6
    plan = Plan("belt", "test", t, {"belt.motor": np.full(400, 0.7)}, ("belt.motor",), ts=125e-6)
    run = simulate(scene, plan)
    np.testing.assert_allclose(run.position("belt.motor"), 0.7, atol=1e-12)
    np.testing.assert_allclose(run.position("belt.load"), 0.7, atol=1e-12)
    np.testing.assert_allclose(run.joints["belt.load"].velocity, 0.0, atol=1e-12)


def test_run_save_load_round_trip(scene, tmp_path):
    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    run = simulate(scene, plan, settle=0.01)
    run = run.with_extra({"belt.reference": np.concatenate(
        [plan["belt.reference"], np.full(run.n - plan.n, plan["belt.reference"][-1])])})
    run = run.with_metrics({"final_error": 1e-9, "settling_time": None, "nested": {"a": [1, 2]}})
    run.save(tmp_path / "run")
    header = (tmp_path / "run" / "run.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "belt.motor", "belt.motor.ref", "belt.load"]
    assert {"belt.motor.vel", "belt.motor.acc", "belt.load.vel", "belt.load.acc",
            "belt.motor.force", "belt.reference"} <= set(header)
    back = Run.load(tmp_path / "run")
    assert back.rig == "belt" and back.actuated == run.actuated
    assert list(back.joints) == list(run.joints)
    np.testing.assert_array_equal(back.t, run.t)
    for name, jt in run.joints.items():
        b = back.joints[name]
        np.testing.assert_array_equal(b.position, jt.position)
        np.testing.assert_array_equal(b.velocity, jt.velocity)
        np.testing.assert_array_equal(b.acceleration, jt.acceleration)
        if jt.command is None:
            assert b.command is None
        else:
            np.testing.assert_array_equal(b.command, jt.command)
    assert set(back.extra) == set(run.extra)
    for k in run.extra:
        np.testing.assert_array_equal(back.extra[k], run.extra[k])
    assert back.metrics == {"final_error": 1e-9, "settling_time": None, "nested": {"a": [1, 2]}}
    assert back.meta["substeps"] == 2


def test_with_extra_refuses_wrong_length(scene):
    plan = plan_belt(BeltMoveSpec(q_to=0.01, compensate=False))
    run = simulate(scene, plan)
    with pytest.raises(ValueError, match="extra signal 'x' has shape"):
        run.with_extra({"x": np.zeros(3)})
