"""One rig description per rig, read by every layer (models.rigs): a contract over the
registry, and a new rig (tests/rigs/linear.py: one linear axis) that needs only its own files
plus one registration to run through plan, sim, run over the emulator, regress and the
dm_control environment."""

from __future__ import annotations

import contextlib
import json

import mujoco
import numpy as np
import pytest

from hw.rigs import rig_names, rig_spec
from models import rigs as registry
from models.errors import ParameterError
from planners.plan import Plan
from sim.scene import load_scene
from tests.rigs import linear
from twinrig import rigs
from twinrig.rigs.base import RigModule


@contextlib.contextmanager
def linear_registered():
    linear.register()
    try:
        yield
    finally:
        linear.unregister()


@pytest.fixture()
def with_linear():
    with linear_registered():
        yield


BUILT_IN = ("belt", "arms", "gantry")


@pytest.mark.parametrize("name", [*BUILT_IN, "linear"])
def test_every_layer_agrees_with_the_registered_description(name):
    with linear_registered():
        d = registry.rig(name)
        # hardware: same joints, scene, period and filter as registered
        spec = rig_spec(name)
        assert spec.joints == d.joints and spec.scene == d.scene
        assert spec.period == d.period and spec.lowpass_hz == d.lowpass_hz
        assert d.lowpass_hz < 0.5 / d.period
        assert tuple(lim.unit for lim in spec.limits) == d.units
        # the scene: one actuator per joint, same names, joint kinds matching the units
        sc = load_scene(d.scene)
        m = sc.model
        for j, unit in zip(d.joints, d.units):
            assert m.actuator(j) is not None
            kind = m.jnt_type[m.joint(j).id]
            assert (kind == mujoco.mjtJoint.mjJNT_SLIDE) == (unit == "m"), j
        # the CLI glue: one interface
        mod = rigs.load(name)
        assert isinstance(mod, RigModule) and mod.description == d and mod.help == d.help
        assert mod.has_compare == bool(d.compare)
        assert name in rigs.available() and name in rig_names()


def test_unknown_rigs_and_bad_descriptions_are_refused_with_one_line():
    with pytest.raises(ParameterError, match=r"rig must be one of \['belt', 'arms', 'gantry'"):
        registry.rig("crane")
    with pytest.raises(ParameterError, match="one unit per joint"):
        registry.RigDescription("x", "s", ("a",), ("deg",), 0.001, 10, "", "m", "m:f")
    with pytest.raises(ParameterError, match="period must be > 0"):
        registry.RigDescription("x", "s", ("a",), ("m",), 0.0, 10, "", "m", "m:f")
    with pytest.raises(ParameterError, match="registered already"):
        registry.register(registry.RigDescription("belt", "other", ("a",), ("m",), 0.001, 10,
                                                  "", "m", "m:f"))


def test_a_new_rig_runs_through_plan_sim_run_regress_and_dm_control(with_linear, tmp_path,
                                                                   monkeypatch, capsys):
    from hw.testing import emulator_thread, write_test_key
    from sim.dm_env import make_env
    from twinrig import regress
    from twinrig.cli import main

    # plan and sim, from the command line
    assert main(["plan", "linear", "--to", "0.3", "--out", str(tmp_path / "plan")]) == 0
    plan = Plan.load(tmp_path / "plan")
    assert plan.units["axis.x"] == "m" and plan.duration > 1.0
    assert main(["sim", "linear", "--plan", str(tmp_path / "plan"), "--out",
                 str(tmp_path / "sim"), "--no-rerun"]) == 0
    sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())["metrics"]
    assert sim["final_error"] < 1e-3
    # run over the emulator (the emulated axis stands at home, 0.1 m, where the plan starts)
    key = write_test_key(tmp_path)
    with emulator_thread(rig_spec("linear")) as emu:
        url = f"udp://{emu.address[0]}:{emu.address[1]}"
        assert main(["run", "linear", "--plan", str(tmp_path / "plan"), "--backend", url,
                     "--key", str(key), "--out", str(tmp_path / "run"), "--no-record"]) == 0
        assert abs(emu.held[0] - 0.3) < 1e-12
    run = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    assert abs(run["peak_following_error"] - sim["peak_following_error"]) < 2e-5  # a pulse
    # regress: its scenario with golden values of its own
    monkeypatch.setattr(regress, "GOLDEN_DIR", tmp_path / "golden")
    assert regress.regress(["linear.*"], update_golden=True) == 0
    assert regress.regress(["linear.*"]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    # the dm_control environment: its scene from the registry, the plan replayed
    env = make_env(plan)
    ts = env.reset()
    steps = 0
    while not ts.last():
        ts = env.step(ts.observation["reference"])
        steps += 1
    assert steps == plan.n - 1
    from sim.scene import scene_for_plan
    from sim.simulator import simulate
    ref = simulate(scene_for_plan(plan), plan)          # the same steps, the same numbers
    assert float(ts.observation["position"][0]) == pytest.approx(ref.position("axis.x")[-1],
                                                                 abs=1e-12)


@pytest.mark.parametrize("rig", ["arms", "gantry"])
def test_a_joint_space_plan_on_a_cooperative_rig_runs_and_gets_the_joints_metrics(rig, tmp_path,
                                                                                 capsys):
    """An approach move names no locus: the run is written with every joint's following
    error (what any rig can say), and the recording is skipped with a warning, not an error
    after the rig moved."""
    from hw.approach import plan_approach
    from twinrig.cli import main
    spec = rig_spec(rig)
    mid = np.array([0.5 * (lim.lower + lim.upper) for lim in spec.limits])
    plan_approach(spec, mid, mid + 0.02, fraction=0.2).save(tmp_path / "plan")
    assert main(["sim", rig, "--plan", str(tmp_path / "plan"), "--out", str(tmp_path / "run")]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    for j in spec.joints:
        assert m[f"{j}.max_following_error"] > 0 and f"{j}.final_error" in m
    err = capsys.readouterr().err
    assert "no recording" in err and not (tmp_path / "run" / "run.rrd").exists()
