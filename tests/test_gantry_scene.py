"""scenes/dual_gantry.xml and scenes/gantry/*.xml against models/gantry.py, and the servo."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np
import pytest

from models.gantry import DualGantryParams
from models.servo import second_order
from models.lti import simulate_zoh

ROOT = Path(__file__).resolve().parents[1]
RIG = DualGantryParams()
JOINTS = ("A.x", "A.y", "B.x", "B.y")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ROOT / "scenes" / "dual_gantry.xml"))


def _set(model, data, q):
    for name, v in zip(JOINTS, q):
        data.qpos[model.joint(name).qposadr[0]] = v
    mujoco.mj_forward(model, data)


def test_gains_masses_and_force_ranges_equal_the_params(model):
    data = mujoco.MjData(model)
    _set(model, data, [0.1, 0.2, 0.3, 0.1])
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    for j in JOINTS:
        g = RIG.robot(j[0])
        ax = j[-1]
        jnt = model.joint(j)
        act = model.actuator(j)
        assert int(jnt.type[0]) == int(mujoco.mjtJoint.mjJNT_SLIDE)
        assert act.trnid[0] == jnt.id
        dof = jnt.dofadr[0]
        # the x joint moves the carriage and the whole y stage: mass_x; the y joint mass_y
        assert full[dof, dof] == pytest.approx(g.mass(ax), rel=1e-12)
        assert act.gainprm[0] == pytest.approx(g.servo_kp(ax), rel=1e-12)
        assert act.biasprm[1] == pytest.approx(-g.servo_kp(ax), rel=1e-12)
        assert act.biasprm[2] == pytest.approx(-g.servo_kv(ax), rel=1e-12)
        np.testing.assert_allclose(act.forcerange, [-g.force_limit(ax), g.force_limit(ax)],
                                   rtol=1e-12)
        np.testing.assert_allclose(jnt.range, g.joint_range(ax), rtol=1e-12)
        assert model.dof_damping[dof] == 0 and model.dof_armature[dof] == 0


def test_sites_follow_the_frames_of_eqs_4_1_and_4_6(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(0.0, 0.4, 4)
        _set(model, data, q)
        for r, (x, y) in (("A", q[:2]), ("B", q[2:])):
            X, Y = RIG.robot(r).to_global(x, y)
            np.testing.assert_allclose(data.site(f"{r}.ee").xpos[:2], [X, Y], atol=1e-12)
            assert data.site(f"{r}.ee").xpos[2] == pytest.approx(0.0, abs=1e-12)


def test_home_keyframe_puts_both_end_effectors_at_the_start(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    q = RIG.start_joints()
    np.testing.assert_allclose([data.qpos[model.joint(j).qposadr[0]] for j in JOINTS],
                               [q[j] for j in JOINTS], atol=1e-12)
    np.testing.assert_allclose(data.ctrl[[model.actuator(j).id for j in JOINTS]],
                               [q[j] for j in JOINTS], atol=1e-12)
    for r in "AB":
        np.testing.assert_allclose(data.site(f"{r}.ee").xpos[:2], RIG.start, atol=1e-12)


def test_no_contacts(model):
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)


def test_each_axis_is_the_second_order_servo_of_eq_D2(model):
    """A small step on each axis (no saturation) follows G(s) = KpKv/(s² + Kv s + KpKv)."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    q0 = RIG.start_joints()
    step = 0.0005
    n = 300
    ctrl = np.array([q0[j] for j in JOINTS]) + step
    out = np.empty((n, 4))
    for k in range(n):
        data.ctrl[[model.actuator(j).id for j in JOINTS]] = ctrl
        mujoco.mj_step(model, data)
        out[k] = [data.qpos[model.joint(j).qposadr[0]] for j in JOINTS]
    assert np.max(np.abs(data.actuator_force) /
                  [RIG.robot(j[0]).force_limit(j[-1]) for j in JOINTS]) < 1
    dt = model.opt.timestep
    g = RIG.a
    ref = simulate_zoh(second_order(g.k_p, g.k_v), np.full(n, step), dt)
    ref = ref.outputs[0][1:n + 1]          # MuJoCo's state after step k is at (k+1)·dt
    for i, j in enumerate(JOINTS):
        y = out[:, i] - q0[j]
        # implicit integration at 1 ms vs the exact ZOH response: within 3 % of the step
        assert np.max(np.abs(y - ref)) < 0.03 * step, j
        assert y[-1] == pytest.approx(step, rel=0.02)


def test_mechanism_files_are_in_sync_with_the_generator():
    spec = importlib.util.spec_from_file_location("gen", ROOT / "scenes" / "gantry" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    q = RIG.start_joints()
    assert (ROOT / "scenes" / "gantry" / "gantry.xml").read_text() == \
        gen.mechanism_xml(RIG.a, "gantry", True, (q["A.x"], q["A.y"]))
    assert (ROOT / "scenes" / "gantry" / "gantry_plate.xml").read_text() == \
        gen.mechanism_xml(RIG.b, "gantry_plate", False, (q["B.x"], q["B.y"]))
    assert (ROOT / "scenes" / "dual_gantry.xml").read_text() == gen.scene_xml(RIG)
