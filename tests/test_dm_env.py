"""The dm_control environments (sim/dm_env.py) and offscreen video (sim/video.py).

Independent yardsticks: :func:`sim.simulator.simulate` (a dm_env agent replaying the plan's
own references must reproduce its run), the arm kinematics of :mod:`models.arm` (the achieved
relative position and the contour-error reward), and plans rebuilt from a run so that the
tracking is perfect by construction (reward exactly 0) or off by a known amount.
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import dm_env
import numpy as np
import pytest

from models.arm import DualArmParams
from models.errors import ParameterError
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.dm_env import find_end_effector_sites, make_env, run_episode
from sim.scene import SceneError, list_scenes, load_scene
from sim.simulator import simulate

ROOT = Path(__file__).resolve().parent.parent
TIGHT = 1e-12  # the env and simulate take the same mj_step calls: agreement is to rounding
SETTLE = 0.01


@pytest.fixture(scope="module")
def belt_plan() -> Plan:
    return plan_belt(BeltMoveSpec(q_to=0.3))


@pytest.fixture(scope="module")
def arms_plan() -> Plan:
    from planners.two_stage import plan_two_stage

    return plan_two_stage().plan


def _replay_and_simulate(plan, scene, settle=0.0):
    env = make_env(plan, scene, settle=settle)
    ep = run_episode(env)
    run = simulate(env.task.scene, plan, settle=settle)
    return env, ep, run


# --------------------------------------------------------------------------- belt
def test_belt_replay_matches_simulate(belt_plan):
    env, ep, run = _replay_and_simulate(belt_plan, None, settle=SETTLE)
    assert ep["t"].shape == run.t.shape
    np.testing.assert_allclose(ep["t"], run.t, atol=1e-12)
    np.testing.assert_allclose(ep["position"][:, 0], run.position("belt.motor"), atol=TIGHT, rtol=0)
    np.testing.assert_allclose(ep["velocity"][:, 0], run.joints["belt.motor"].velocity,
                               atol=TIGHT * 1e3, rtol=0)
    np.testing.assert_allclose(ep["output"][:, 0], run.position("belt.load"), atol=TIGHT, rtol=0)
    # the observed next set-point is the command simulate held on [t_k, t_k+1)
    np.testing.assert_array_equal(ep["reference"][:, 0], run.command("belt.motor"))
    # reward = − |load − planned r| at every sample after the first
    r = np.concatenate([belt_plan["belt.reference"],
                        np.full(run.n - belt_plan.n, belt_plan["belt.reference"][-1])])
    np.testing.assert_allclose(ep["reward"][1:], -np.abs(run.position("belt.load") - r)[1:],
                               atol=TIGHT, rtol=0)
    assert env.task.kind == "tracking" and env.task.output_joint == "belt.load"


def test_belt_reward_zero_for_perfect_tracking_negative_otherwise(belt_plan):
    run = simulate(load_scene("belt_drive"), belt_plan)
    perfect = replace(belt_plan, columns={**belt_plan.columns,
                                          "belt.reference": run.position("belt.load")})
    ep = run_episode(make_env(perfect, "belt_drive"))
    assert np.all(ep["reward"][1:] == 0.0)
    eps = 2.5e-4
    off = replace(belt_plan, columns={**belt_plan.columns,
                                      "belt.reference": run.position("belt.load") + eps})
    ep = run_episode(make_env(off, "belt_drive"))
    np.testing.assert_allclose(ep["reward"][1:], -eps, rtol=0, atol=1e-15)
    ep = run_episode(make_env(belt_plan, "belt_drive"))
    moving = np.abs(np.diff(belt_plan["belt.reference"])) > 0
    assert np.all(ep["reward"][1:] <= 0.0)
    assert np.all(ep["reward"][1:][moving] < 0.0)


def test_step_types_and_episode_length(belt_plan):
    env = make_env(belt_plan, settle=SETTLE)
    n_settle = math.ceil(SETTLE / belt_plan.ts - 1e-9)
    assert env.task.n_steps == belt_plan.n - 1 + n_settle
    assert env.control_timestep() == pytest.approx(belt_plan.ts, rel=1e-12)
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST and ts.reward is None and ts.discount is None
    kinds = []
    while not ts.last():
        ts = env.step(ts.observation["reference"])
        kinds.append(ts.step_type)
        assert ts.discount == 1.0 and ts.reward is not None
    assert kinds[:-1] == [dm_env.StepType.MID] * (len(kinds) - 1)
    assert kinds[-1] == dm_env.StepType.LAST and len(kinds) == env.task.n_steps
    assert env.physics.data.time == pytest.approx(belt_plan.duration + n_settle * belt_plan.ts,
                                                  abs=1e-9)
    # dm_env: a step after LAST starts a new episode, at rest on the first command again
    ts = env.step(np.zeros(1))
    assert ts.step_type == dm_env.StepType.FIRST and env.physics.data.time == 0.0
    assert ts.observation["position"][0] == belt_plan["belt.motor"][0]


def test_specs_match_observations(belt_plan, arms_plan):
    for plan, n_act, extra in ((belt_plan, 1, {"output": 1, "output_reference": 1}),
                               (arms_plan, 4, {"relative": 2, "relative_reference": 2})):
        env = make_env(plan)
        a = env.action_spec()
        assert a.shape == (n_act,) and a.dtype == np.float64
        want = {"position": n_act, "velocity": n_act, "reference": n_act, **extra}
        spec = env.observation_spec()
        assert {k: s.shape for k, s in spec.items()} == {k: (v,) for k, v in want.items()}
        ts = env.reset()
        for k, s in spec.items():
            s.validate(ts.observation[k])
        a.validate(ts.observation["reference"])
        assert env.task.actuator_names == tuple(plan.joints)


def test_action_bounds_from_ctrlrange_and_bad_actions(belt_plan):
    def limit(spec):
        act = spec.actuator("belt.motor")
        act.ctrllimited = 1
        act.ctrlrange = np.array([-0.5, 0.5])

    env = make_env(belt_plan, load_scene("belt_drive", edit=limit))
    a = env.action_spec()
    assert a.minimum.tolist() == [-0.5] and a.maximum.tolist() == [0.5]
    env.reset()
    env.step([0.5])
    for bad, what in (([0.6], "belt.motor"), ([np.nan], "finite"), ([0.1, 0.2], "1 values"),
                      ("x", "numbers")):
        with pytest.raises(ParameterError, match=what):
            env.step(bad)
    # the belt's MJCF has no ctrlrange: the rig's command range bounds it (models.command_ranges)
    rig = make_env(belt_plan).action_spec()
    assert rig.minimum.tolist() == [-100.0] and rig.maximum.tolist() == [100.0]
    unlimited = make_env(belt_plan, limits={}).action_spec()
    assert unlimited.minimum[0] <= -1e10 and unlimited.maximum[0] >= 1e10


def test_control_timestep_must_be_whole_substeps(belt_plan):
    t = np.arange(50) * 1e-4  # 100 µs on a 62.5 µs physics step: 1.6 substeps
    plan = Plan("belt", "test", t, {"belt.motor": np.zeros(50)}, ("belt.motor",), 1e-4)
    with pytest.raises(ParameterError, match="whole multiple"):
        make_env(plan, "belt_drive")


def test_plan_must_fit_scene(belt_plan):
    with pytest.raises(SceneError, match="does not fit scene"):
        make_env(belt_plan, "dual_arm")


# --------------------------------------------------------------------------- arms
def test_arms_replay_matches_simulate_and_contour_reward(arms_plan):
    env, ep, run = _replay_and_simulate(arms_plan, "dual_arm")
    assert env.task.kind == "cooperative" and env.task.ee_sites == ("A.tip", "B.tip")
    for i, j in enumerate(env.task.actuator_names):
        np.testing.assert_allclose(ep["position"][:, i], run.position(j), atol=TIGHT, rtol=0)
        np.testing.assert_allclose(ep["velocity"][:, i], run.joints[j].velocity, atol=TIGHT,
                                   rtol=0)
    # achieved relative position from the thesis kinematics (eq. 3.12, 3.1) of the run
    arms = DualArmParams()
    rx, ry = arms.relative((run.position("A.alpha"), run.position("A.beta")),
                           (run.position("B.alpha"), run.position("B.beta")))
    rel = np.stack([rx - rx[0], ry - ry[0]], axis=1)
    np.testing.assert_allclose(ep["relative"], rel, atol=1e-12, rtol=0)
    obj = np.stack([arms_plan["rel_x"], arms_plan["rel_y"]], axis=1)
    np.testing.assert_array_equal(ep["relative_reference"], obj)
    contour = np.hypot(*(rel - obj).T)
    np.testing.assert_allclose(ep["reward"][1:], -contour[1:], atol=1e-12, rtol=0)
    assert np.all(ep["reward"][1:] <= 0) and np.min(ep["reward"][1:]) < -1e-4


def test_arms_reward_zero_for_perfect_tracking(arms_plan):
    ep = run_episode(make_env(arms_plan, "dual_arm"))
    perfect = replace(arms_plan, columns={**arms_plan.columns, "rel_x": ep["relative"][:, 0],
                                          "rel_y": ep["relative"][:, 1]})
    ep2 = run_episode(make_env(perfect, "dual_arm"))
    assert np.all(ep2["reward"][1:] == 0.0)
    d = np.array([3e-4, -4e-4])
    shifted = replace(arms_plan, columns={**arms_plan.columns,
                                          "rel_x": ep["relative"][:, 0] + d[0],
                                          "rel_y": ep["relative"][:, 1] + d[1]})
    ep3 = run_episode(make_env(shifted, "dual_arm"))
    np.testing.assert_allclose(ep3["reward"][1:], -5e-4, atol=1e-15, rtol=0)


def test_end_effector_sites_found_by_name():
    m = load_scene("dual_arm").model
    assert find_end_effector_sites(m, ["A", "B"]) == ("A.tip", "B.tip")
    with pytest.raises(SceneError, match="end-effector site"):
        find_end_effector_sites(m, ["C"])


# ------------------------------------------------------------ every scene, generically
def _synthetic_plan(scene_name: str) -> Plan:
    """A small smooth move of every actuator from the scene's home keyframe (a cooperative
    plan with a zero objective when the scene has two robots with end-effector sites)."""
    sc = load_scene(scene_name)
    m = sc.model
    home = np.zeros(m.nu)
    for k in range(m.nkey):
        if m.key(k).name.split(".")[-1] == "home":
            home = m.key(k).ctrl.copy()
    ts = 2 * sc.physics_dt
    n = 200
    t = np.arange(n) * ts
    bump = 0.01 * (1 - np.cos(np.pi * t / t[-1])) / 2
    cols = {a: home[i] + (i + 1) * bump for i, a in enumerate(sc.actuator_names)}
    robots = list(dict.fromkeys(a.split(".")[0] for a in sc.actuator_names))
    if len(robots) == 2:
        try:
            find_end_effector_sites(m, robots)
            cols.update(rel_x=np.zeros(n), rel_y=np.zeros(n))
        except SceneError:
            pass
    return Plan(scene_name, "synthetic", t, cols, tuple(sc.actuator_names), ts)


@pytest.mark.parametrize("scene_name", [p.stem for p in list_scenes()])
def test_every_scene_replay_matches_simulate(scene_name):
    plan = _synthetic_plan(scene_name)
    env, ep, run = _replay_and_simulate(plan, scene_name, settle=5 * plan.ts)
    for i, j in enumerate(env.task.actuator_names):
        np.testing.assert_allclose(ep["position"][:, i], run.position(j), atol=TIGHT, rtol=0)
    assert np.all(ep["reward"][1:] <= 0.0) and np.all(np.isfinite(ep["reward"][1:]))


def test_dual_gantry_reward_is_minus_the_relative_tracking_error_of_the_run():
    # a real gantry plan (the exact optimum on the S): replaying it reproduces simulate, and
    # the reward is minus the distance of the achieved P_A − P_B from the plan objective at the same instant,
    # computed independently from the run's joints by the gantry rig's own kinematics
    from twinrig.rigs import gantry

    plan = gantry.make_plan(gantry.make_locus("s"), "optimal", gantry.make_rig(1.0))
    env, ep, run = _replay_and_simulate(plan, "dual_gantry")
    assert env.task.kind == "cooperative", "dual_gantry: end-effector sites of A and B not found"
    for i, j in enumerate(env.task.actuator_names):
        np.testing.assert_allclose(ep["position"][:, i], run.position(j), atol=TIGHT, rtol=0)
    sig = gantry.run_signals(plan, run)
    err = np.hypot(sig["err_x"], sig["err_y"])
    np.testing.assert_allclose(-ep["reward"][1:], err[1:], atol=1e-9)


# --------------------------------------------------------------------------- video
def _need_gl():
    from sim.video import gl_backend, renderer_status

    why = renderer_status()
    if why is not None:
        pytest.skip(f"headless rendering test skipped: no offscreen OpenGL renderer here "
                    f"(MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}, backend "
                    f"{gl_backend()}): {why}")


def test_render_frames_and_log_into_existing_recording(tmp_path):
    _need_gl()
    from PIL import Image
    from rerun.chunk import RrdReader

    from sim.recording import open_recording, read_scalars, send_scalars
    from sim.video import log_video, read_frames, render_frames

    plan = plan_belt(BeltMoveSpec(q_to=math.pi / 2, v_max=24.0, a_max=4314.0))
    every = (plan.n - 1) // 3
    t, frames = render_frames(plan, "belt_drive", None, every, 64, 48)
    last = plan.n - 1
    assert t.tolist() == pytest.approx([k * plan.ts for k in sorted({*range(0, last, every), last})])
    assert frames.shape == (t.size, 48, 64, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 5  # a picture, not a blank buffer
    # the pulleys turned by 90°: the first and the last frame differ where the markers are
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 50

    path = tmp_path / "run.rrd"
    rec = open_recording("twinrig-test", path)
    send_scalars(rec, "belt/motor", plan.t, plan["belt.motor"])
    rec.flush()
    rec.disconnect()
    rec_id = RrdReader(path).recordings()[0].recording_id
    log_video(path, t, frames)
    assert RrdReader(path).recordings()[0].recording_id == rec_id
    ft, blobs = read_frames(path)
    np.testing.assert_allclose(ft, t, atol=1e-9)
    img = np.asarray(Image.open(io.BytesIO(blobs[-1])))
    assert img.shape == frames[-1].shape
    assert np.abs(img.astype(int) - frames[-1].astype(int)).mean() < 8  # JPEG, quality 85
    st, sv = read_scalars(path)["/belt/motor"]
    np.testing.assert_allclose(sv, plan["belt.motor"])


def test_log_video_raw_to_open_stream(tmp_path):
    import rerun as rr

    from sim.video import log_video, read_frames

    frames = np.random.default_rng(1).integers(0, 256, (3, 6, 8, 3), dtype=np.uint8)
    rec = rr.RecordingStream("twinrig-test")
    rec.save(str(tmp_path / "v.rrd"))
    log_video(rec, np.array([0.0, 0.1, 0.2]), frames, encoding="raw")
    rec.flush()
    rec.disconnect()
    t, blobs = read_frames(tmp_path / "v.rrd")
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2], atol=1e-9)
    for b, f in zip(blobs, frames):
        np.testing.assert_array_equal(np.frombuffer(b, np.uint8).reshape(f.shape), f)
    with pytest.raises(ParameterError, match="uint8"):
        log_video(rec, np.zeros(3), frames.astype(float))
    with pytest.raises(ParameterError, match="frame times"):
        log_video(rec, np.zeros(2), frames)


def test_no_renderer_is_reported_clearly():
    """With rendering switched off (MUJOCO_GL=disable) the status says why and rendering
    raises a RenderingError naming the backend setting, rather than crashing."""
    code = ("from sim.video import renderer_status, render_frames, RenderingError\n"
            "from planners.belt import BeltMoveSpec, plan_belt\n"
            "assert renderer_status() is not None\n"
            "try:\n"
            "    render_frames(plan_belt(BeltMoveSpec(q_to=0.1)), 'belt_drive')\n"
            "except RenderingError as e:\n"
            "    print('ERR', e)\n")
    env = {**os.environ, "MUJOCO_GL": "disable"}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "ERR no offscreen OpenGL renderer (MUJOCO_GL=disable" in r.stdout


# ------------------------------------------------------------------- action bounds
def test_action_bounds_of_every_rig_come_from_its_ranges():
    # independent of the MJCF: the parameter sets' travel and joint ranges, and the belt
    # rig's command range in its hardware description
    from hw.rigs import belt_rig
    from models.gantry import DualGantryParams
    from sim.dm_env import action_bounds, rig_limits

    g = DualGantryParams()
    b = action_bounds(load_scene("dual_gantry"), rig_limits("gantry"))
    want = {f"{r}.{ax}": getattr(p, f"{ax}_range") for r, p in (("A", g.a), ("B", g.b))
            for ax in ("x", "y")}
    for i, name in enumerate(b.names):
        assert (b.lower[i], b.upper[i]) == pytest.approx(want[name], abs=1e-12), name
        assert b.units[i] == "m" and b.sources[i] == "ctrlrange ∩ joint range ∩ rig limits"
    assert want["A.x"] == (0.0, 0.4)
    arms = DualArmParams()
    b = action_bounds(load_scene("dual_arm"), rig_limits("arms"))
    for i, name in enumerate(b.names):
        arm = arms.a if name.startswith("A.") else arms.b
        rng = arm.alpha_range if name.endswith("alpha") else arm.beta_range
        assert (b.lower[i], b.upper[i]) == pytest.approx(rng, abs=1e-9), name
        assert b.units[i] == "rad"
    lim = belt_rig().limits[0]
    b = action_bounds(load_scene("belt_drive"), rig_limits("belt"))
    assert (b.lower[0], b.upper[0]) == (lim.lower, lim.upper) and b.sources == ("rig limits",)
    assert action_bounds(load_scene("belt_drive")).sources == ("unbounded",)


def test_action_bounds_intersect_and_an_empty_one_is_refused():
    from sim.dm_env import action_bounds

    sc = load_scene("dual_gantry")
    b = action_bounds(sc, {"A.x": (0.1, 0.9), "B.y": (-1.0, 0.25)})
    i, k = b.names.index("A.x"), b.names.index("B.y")
    assert (b.lower[i], b.upper[i]) == (0.1, pytest.approx(0.4))
    assert (b.lower[k], b.upper[k]) == (pytest.approx(0.0), 0.25)
    with pytest.raises(SceneError, match=r"actuator 'A.y'.*leave no set-point"):
        action_bounds(sc, {"A.y": (0.5, 0.6)})


def test_an_action_outside_the_gantry_travel_is_refused_naming_the_bound():
    from twinrig.rigs import gantry

    plan = gantry.make_plan(gantry.make_locus("s"), "optimal", gantry.make_rig(1.0))
    env = make_env(plan)
    spec = env.action_spec()
    np.testing.assert_allclose(spec.minimum, 0.0, atol=1e-12)
    np.testing.assert_allclose(spec.maximum, 0.4, atol=1e-12)
    env.reset()
    bad = np.asarray(plan.commands()[0], float).copy()
    bad[0] = 0.41
    with pytest.raises(ParameterError, match=r"'A.x'.*\[0, 0.4\] m \(ctrlrange ∩ joint range ∩ "
                                             r"rig limits\), got 0.41"):
        env.step(bad)


def test_the_simulator_needs_nothing_of_hw_for_its_action_bounds():
    # layers point one way (models <- planners <- sim, hw): the bounds come from
    # models.command_ranges, the same ranges hw.rigs enforces; checked in a fresh process
    import subprocess
    import sys

    code = ("import sys; import sim.dm_env as d; "
            "r = {k: d.rig_limits(k) for k in ('belt', 'arms', 'gantry')}; "
            "assert all(r.values()), r; "
            "bad = [m for m in sys.modules if m == 'hw' or m.startswith('hw.')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
    from hw.rigs import rig_spec
    from sim.dm_env import rig_limits
    for rig in ("belt", "arms", "gantry"):
        spec = rig_spec(rig)
        assert rig_limits(rig) == {lim.name: (lim.lower, lim.upper) for lim in spec.limits}
