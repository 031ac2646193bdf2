"""Every rig scene in scenes/*.xml compiles, steps cleanly and is well named; the belt
scene's numbers are exactly BeltDriveParams() (docs/readings.md §1.1).

Scenes are discovered with sim.scene.list_scenes(), so a new scene is tested automatically.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from models.belt import BeltDriveParams
from sim.belt_scene import belt_params_of, load_belt_scene
from sim.scene import SceneError, list_scenes, load_scene

SCENES = list_scenes()
STEPS = 500
#: Command range used around the home keyframe for actuators without a ctrlrange.
HINGE_RANGE = 0.5     # rad
SLIDE_RANGE = 0.05    # m
TORQUE_RANGE = 0.01   # N·m or N, for non-servo actuators without ctrlrange


def test_there_are_scenes():
    names = {p.stem for p in SCENES}
    assert "belt_drive" in names, names


def home_key(model: mujoco.MjModel) -> int | None:
    for k in range(model.nkey):
        name = model.key(k).name
        if name == "home" or name.split(".")[-1] == "home":
            return k
    return None


def command_ranges(model: mujoco.MjModel, ctrl0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.empty(model.nu), np.empty(model.nu)
    for a in range(model.nu):
        if model.actuator_ctrllimited[a]:
            lo[a], hi[a] = model.actuator_ctrlrange[a]
            continue
        servo = model.actuator_biasprm[a, 1] < 0          # position servo: ctrl is a set-point
        j = model.actuator_trnid[a, 0]
        slide = int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE)
        half = (SLIDE_RANGE if slide else HINGE_RANGE) if servo else TORQUE_RANGE
        lo[a], hi[a] = ctrl0[a] - half, ctrl0[a] + half
    return lo, hi


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_compiles_and_steps_without_warnings(path):
    scene = load_scene(path)
    m = scene.model
    d = mujoco.MjData(m)
    k = home_key(m)
    assert k is not None, (f"{path.name}: no 'home' keyframe (named 'home' or '<prefix>home'); "
                           f"keys: {[m.key(i).name for i in range(m.nkey)]}")
    mujoco.mj_resetDataKeyframe(m, d, k)
    mujoco.mj_forward(m, d)
    lo, hi = command_ranges(m, d.ctrl.copy())
    rng = np.random.default_rng(1234)
    for _ in range(STEPS):
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d)
    warned = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(d.warning)
              if w.number > 0}
    assert not warned, f"{path.name}: MuJoCo warnings after {STEPS} steps: {warned}"
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_joints_and_actuators_are_named(path):
    scene = load_scene(path)
    m = scene.model
    assert m.njnt > 0 and m.nu > 0, f"{path.name}: no joints or no actuators"
    for j in range(m.njnt):
        assert m.joint(j).name, f"{path.name}: joint {j} has no name"
    for a in range(m.nu):
        assert m.actuator(a).name, f"{path.name}: actuator {a} has no name"
    assert len(set(scene.joint_names)) == len(scene.joint_names)
    # every actuator drives a named joint (the plan's joint names, docs/readings.md §3)
    for a, j in zip(scene.actuator_names, scene.actuator_joint):
        assert scene.joint_names[j], a


def test_belt_scene_numbers_equal_the_default_parameters():
    scene = load_belt_scene()
    got = belt_params_of(scene.model)
    want = BeltDriveParams()
    for k in ("K_p", "K_vg", "K_L", "D_L", "J_M", "J_L"):
        assert getattr(got, k) == pytest.approx(getattr(want, k), rel=1e-12), k
    m = scene.model
    # the reading of docs/readings.md §1.1 in the raw model too
    t = m.tendon("belt.belt")
    assert m.tendon_stiffness[t.id] == pytest.approx(want.K_L, rel=1e-12)
    assert float(m.tendon_damping[t.id]) == 0.0
    a = m.actuator("belt.motor")
    assert a.gainprm[0] == pytest.approx(want.servo_kp, rel=1e-12)
    assert -a.biasprm[1] == pytest.approx(want.servo_kp, rel=1e-12)
    assert -a.biasprm[2] == pytest.approx(want.servo_kv, rel=1e-12)
    assert m.joint("belt.load").damping[0] == pytest.approx(want.D_L, rel=1e-12)
    assert float(m.joint("belt.motor").damping[0]) == 0.0
    for j in ("belt.motor", "belt.load"):
        assert float(m.joint(j).armature[0]) == 0.0 and float(m.joint(j).frictionloss[0]) == 0.0
    assert m.body("belt.motor_pulley").inertia[2] == pytest.approx(want.J_M, rel=1e-12)
    assert m.body("belt.load_pulley").inertia[2] == pytest.approx(want.J_L, rel=1e-12)
    # physics step divides the 125 µs command period; RK4 (see the scene's comment)
    assert 125e-6 / m.opt.timestep == pytest.approx(round(125e-6 / m.opt.timestep), abs=1e-9)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_missing_scene_names_the_available_ones():
    with pytest.raises(SceneError, match=r"scene 'no_such_scene' not found.*available: .*belt_drive"):
        load_scene("no_such_scene")


def test_malformed_scene_is_a_scene_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='hinge'/></body></worldbody>")
    with pytest.raises(SceneError, match="bad.xml"):
        load_scene(bad)
