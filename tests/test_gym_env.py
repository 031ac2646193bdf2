"""The Gymnasium environments (sim/gym_env.py): Gymnasium's own checker on every registered
id, spaces equal to the dm_control specs, a replaying agent reproduces the simulator's run
(an independent implementation of the same playback), the reward is minus the tracking
error, and a missing gymnasium is one line naming the extra."""

from __future__ import annotations

import importlib
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from models.errors import ParameterError  # noqa: E402
from sim.gym_env import ENV_IDS, TwinrigEnv  # noqa: E402
from sim.scene import load_scene  # noqa: E402
from sim.simulator import simulate  # noqa: E402


@pytest.fixture(scope="module")
def gantry_plan():
    from twinrig.rigs import gantry

    return gantry.make_plan(gantry.make_locus("s"), "optimal", gantry.make_rig(1.0))


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_every_registered_env_passes_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # the checker's advice on boxes (not normalised; unbounded observations: positions and
    # velocities have no bound) is no error; nothing else may be said
    advice = ("normalized", "symmetric", "infinity")
    said = [str(w.message) for w in caught if not any(a in str(w.message) for a in advice)]
    assert not said, said
    inner = env.unwrapped
    assert isinstance(inner, TwinrigEnv) and inner.plan.rig == ENV_IDS[env_id]
    # the spaces are the dm_control environment's specs
    a = inner.dm_env.action_spec()
    np.testing.assert_array_equal(inner.action_space.low, a.minimum)
    np.testing.assert_array_equal(inner.action_space.high, a.maximum)
    assert set(inner.observation_space.spaces) == set(inner.dm_env.observation_spec())
    env.close()


def test_replaying_the_reference_reproduces_the_simulator(gantry_plan):
    env = TwinrigEnv(gantry_plan, rig="gantry", settle=0.02)
    obs, info = env.reset(seed=3)
    assert info["t"] == 0.0 and info["step"] == 0
    positions, rewards, errors = [obs["position"]], [], []
    truncated = False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(obs["reference"])
        assert not terminated
        assert env.observation_space.contains(obs)
        positions.append(obs["position"])
        rewards.append(reward)
        errors.append(info["tracking_error"])
    run = simulate(load_scene("dual_gantry"), gantry_plan, settle=0.02)
    q = np.array(positions)
    assert q.shape[0] == run.n
    for i, j in enumerate(env.task.actuator_names):
        np.testing.assert_allclose(q[:, i], run.position(j), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rewards, -np.asarray(errors), rtol=0, atol=0)
    # the reward is minus the distance of the achieved P_A − P_B from the objective point
    from twinrig.rigs import gantry

    sig = gantry.run_signals(gantry_plan, run)
    dist = np.hypot(sig["rel_x"] - sig["rel_x.ref"], sig["rel_y"] - sig["rel_y.ref"])[1:]
    np.testing.assert_allclose(-np.asarray(rewards), dist, rtol=0, atol=1e-9)
    assert max(errors) > 1e-4                      # the servo lags: the reward is not trivial
    with pytest.raises(ParameterError, match="episode is over"):
        env.step(obs["reference"])
    obs2, _ = env.reset(seed=3)                    # deterministic
    np.testing.assert_array_equal(obs2["position"], positions[0])


def test_actions_outside_the_space_are_refused_not_clipped(gantry_plan):
    env = TwinrigEnv(gantry_plan)
    obs, _ = env.reset()
    a = obs["reference"].copy()
    a[2] = env.action_space.high[2] + 1e-3
    assert not env.action_space.contains(a)
    with pytest.raises(ParameterError, match=r"'B.x'.*rig limits"):
        env.step(a)
    with pytest.raises(ParameterError, match="render_mode must be None"):
        TwinrigEnv(gantry_plan, render_mode="human")
    with pytest.raises(ParameterError, match="plan is for rig 'gantry'"):
        TwinrigEnv(gantry_plan, rig="belt")


def test_a_plan_folder_loads(gantry_plan, tmp_path):
    gantry_plan.save(tmp_path / "p")
    env = gymnasium.make("sim.gym_env:twinrig/Gantry-v0", plan=str(tmp_path / "p"))
    assert env.unwrapped.plan.n == gantry_plan.n
    env.close()


def test_missing_gymnasium_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)   # import gymnasium now fails
    monkeypatch.delitem(sys.modules, "sim.gym_env")
    with pytest.raises(ImportError, match=r"pip install 'twinrig\[gym\]'"):
        importlib.import_module("sim.gym_env")
