"""scenes/dual_arm.xml and scenes/performer/*.xml against models/arm.py."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from models.arm import DualArmParams

ROOT = Path(__file__).resolve().parents[1]
RIG = DualArmParams()
JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ROOT / "scenes" / "dual_arm.xml"))


def _set(model, data, q):
    for name, v in zip(JOINTS, q):
        data.qpos[model.joint(name).qposadr[0]] = v
    mujoco.mj_forward(model, data)


def test_sites_sit_where_the_kinematics_say(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-2.0, 2.0, 4)
        _set(model, data, q)
        for robot, (a, b) in (("A", q[:2]), ("B", q[2:])):
            X, Y = RIG.fk_global(robot, a, b)
            np.testing.assert_allclose(data.site(f"{robot}.tip").xpos, [X, Y, 0.0], atol=1e-12)


def test_home_keyframe_puts_both_tips_at_the_start(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    q = RIG.start_configuration()
    np.testing.assert_allclose([data.qpos[model.joint(j).qposadr[0]] for j in JOINTS],
                               [q[j] for j in JOINTS], atol=1e-9)
    np.testing.assert_allclose(data.ctrl[[model.actuator(j).id for j in JOINTS]],
                               [q[j] for j in JOINTS], atol=1e-9)
    for robot in "AB":
        np.testing.assert_allclose(data.site(f"{robot}.tip").xpos, [0.30, 0.20, 0.0], atol=1e-9)


def test_gains_armature_and_force_ranges_equal_the_params(model):
    for robot in "AB":
        arm = RIG.arm(robot)
        for k, jn in enumerate(("alpha", "beta")):
            name = f"{robot}.{jn}"
            act = model.actuator(name)
            jnt = model.joint(name)
            assert act.trnid[0] == jnt.id
            assert act.gainprm[0] == pytest.approx(arm.servo_kp[k], rel=1e-9)
            assert act.biasprm[1] == pytest.approx(-arm.servo_kp[k], rel=1e-9)
            assert act.biasprm[2] == pytest.approx(-arm.servo_kv[k], rel=1e-9)
            np.testing.assert_allclose(act.forcerange, [-arm.force_limit[k], arm.force_limit[k]],
                                       rtol=1e-9)
            assert model.dof_armature[jnt.dofadr[0]] == pytest.approx(arm.armature[k])
            assert model.jnt_actgravcomp[jnt.id]
            lo, hi = (arm.alpha_range, arm.beta_range)[k]
            np.testing.assert_allclose(jnt.range, [lo, hi], rtol=1e-9)


def test_mass_matrix_equals_the_params(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, 4)
        _set(model, data, q)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        for robot, (a, b), sl in (("A", q[:2], slice(0, 2)), ("B", q[2:], slice(2, 4))):
            np.testing.assert_allclose(full[sl, sl], RIG.arm(robot).mass_matrix(a, b),
                                       rtol=1e-6, atol=1e-8)
        assert np.all(full[0:2, 2:4] == 0)


def test_gravity_is_compensated_through_the_actuators(model):
    data = mujoco.MjData(model)
    q = np.array([0.8, 0.9, -0.5, 1.2])
    _set(model, data, q)
    data.ctrl[:] = q
    mujoco.mj_forward(model, data)
    assert np.max(np.abs(data.qfrc_bias)) > 0.5            # gravity acts ...
    np.testing.assert_allclose(data.qacc, 0.0, atol=1e-9)  # ... and is cancelled
    np.testing.assert_allclose(data.qfrc_passive, 0.0, atol=1e-12)  # not as a passive force


def test_no_contacts_between_the_arms(model):
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)


def test_mechanism_files_are_in_sync_with_the_generator():
    import importlib.util
    spec = importlib.util.spec_from_file_location("gen", ROOT / "scenes" / "performer" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for arm, stem in ((RIG.a, "mk2"), (RIG.b, "mk3")):
        assert (ROOT / "scenes" / "performer" / f"{stem}.xml").read_text() == \
            gen.mechanism_xml(arm, stem)


def test_scene_steps_without_warnings(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
