"""One contract for every Actuators implementation: the simulator backend and the network
adapter talking to the emulator on loopback."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from hw.actuators import LifecycleError
from hw.limits import LimitViolation
from hw.protocol import Reason, RigState
from hw.rigs import rig_spec
from hw.runner import run_plan
from hw.sim_backend import SimActuators
from hw.testing import adapter, emulator_thread
from planners.belt import BeltMoveSpec, plan_belt
from sim.scene import load_scene
from sim.simulator import simulate

SPEC = rig_spec("belt")
PLAN = plan_belt(BeltMoveSpec(q_to=0.5))
HALF_PULSE = 0.5 / SPEC.encoder("belt.motor").counts_per_unit


@contextlib.contextmanager
def make(kind: str):
    if kind == "sim":
        with SimActuators(SPEC) as act:
            yield act
    else:
        with emulator_thread(SPEC, max_wall=60) as emu:
            with adapter(SPEC, emu.address) as act:
                yield act


KINDS = ["sim", "udp+emulator"]


@pytest.fixture(scope="module")
def reference():
    return simulate(load_scene(SPEC.scene), PLAN)


def _play(act, u, budget=20.0):
    """Drive the cyclic part by hand; returns (indices seen, values)."""
    import time
    act.activate(u.shape[0], u[:10], final=u[-1])
    nxt, seen, vals = 10, [], []
    t_end = time.monotonic() + budget
    while len(seen) < u.shape[0] and time.monotonic() < t_end:
        if nxt < u.shape[0]:
            nxt += act.write(nxt, u[nxt:nxt + act.space()])
        fb = act.read(timeout=0.01)
        if fb is not None:
            seen.extend(range(fb.first, fb.first + fb.count))
            vals.append(fb.values)
    return seen, np.vstack(vals) if vals else np.zeros((0, SPEC.n_channels))


@pytest.mark.parametrize("kind", KINDS)
def test_description(kind):
    with make(kind) as act:
        assert act.joint_names == ("belt.motor",)
        assert act.channel_names == ("belt.motor", "belt.load")
        assert act.period == 125e-6
        assert act.limits[0].velocity == 100.0


@pytest.mark.parametrize("kind", KINDS)
def test_lifecycle_order_is_enforced(kind):
    with make(kind) as act:
        u = np.zeros((5, 1))
        with pytest.raises(LifecycleError):
            act.write(0, u)
        with pytest.raises(LifecycleError):
            act.activate(5, u)
        act.configure()
        assert act.capacity >= 256
        with pytest.raises(LifecycleError):
            act.read()
        with pytest.raises(LifecycleError):
            act.activate(5, np.zeros((5, 2)))


@pytest.mark.parametrize("kind", KINDS)
def test_every_sample_once_in_order_and_tracking_like_the_simulator(kind, reference):
    u = PLAN.commands()
    with make(kind) as act:
        act.configure()
        seen, vals = _play(act, u)
        st = act.deactivate()
    assert seen == list(range(u.shape[0]))
    assert st.state == RigState.DONE and st.reason == Reason.NONE
    err = np.abs(vals[:, 0] - reference.position("belt.motor"))
    tol = 1e-12 if kind == "sim" else HALF_PULSE + 1e-12
    assert err.max() <= tol


@pytest.mark.parametrize("kind", KINDS)
def test_setpoint_beyond_a_limit_is_refused_before_it_is_sent(kind):
    u = np.zeros((2000, 1))
    with make(kind) as act:
        act.configure()
        act.activate(2000, u[:10])
        bad = np.full((5, 1), 0.5)  # 0.5 rad in one 125 µs step: 4000 rad/s
        with pytest.raises(LimitViolation, match="velocity"):
            act.write(10, bad)
        act.stop("test over")
        st = act.deactivate()
        assert st.state in (RigState.STOPPED, RigState.DONE)


@pytest.mark.parametrize("kind", KINDS)
def test_an_acceleration_beyond_the_limit_is_refused_across_writes(kind):
    """Each write alone is smooth; together they reverse a 50 rad/s velocity in one period
    (8e5 rad/s², 40× the 2e4 limit): refused by the interface, on every backend."""
    T = SPEC.period
    v = 50.0
    a = 1.9e4
    n_acc = int(v / (a * T))
    up = 0.5 * a * (np.arange(n_acc + 1) * T) ** 2
    with make(kind) as act:
        act.configure()
        act.activate(5000, up[:, None])
        back = up[-1] - (up[-1] - up[-2]) * np.arange(1, 6)
        with pytest.raises(LimitViolation, match=rf"sample {n_acc + 1}\b.*acceleration"):
            act.write(n_acc + 1, back[:, None])
        act.stop("test over")
        act.deactivate()


@pytest.mark.parametrize("kind", KINDS)
def test_stop_mid_run_reports_reason_and_ends_feedback(kind):
    import time
    u = PLAN.commands()
    n = u.shape[0]
    with make(kind) as act:
        act.configure()
        act.activate(n, u[:200], final=u[-1])
        got = 0
        t_end = time.monotonic() + 10
        while got < 100 and time.monotonic() < t_end:
            fb = act.read(timeout=0.01)
            got += fb.count if fb else 0
        act.stop("operator pressed stop")
        t_end = time.monotonic() + 10
        while not act.status().stopped and time.monotonic() < t_end:
            act.read(timeout=0.01)
        st = act.status()
        assert st.stopped and st.reason == Reason.REQUESTED
        assert "operator pressed stop" in st.text
        assert act.space() == 0
        act.deactivate()


@pytest.mark.parametrize("kind", KINDS)
def test_run_plan_gives_a_run_like_simulate(kind, reference, tmp_path):
    with make(kind) as act:
        run = run_plan(PLAN, act, log=tmp_path / "log.jsonl")
    assert run.actuated == ("belt.motor",) and run.n == PLAN.n
    assert np.array_equal(run.command("belt.motor"), PLAN["belt.motor"])
    err = np.abs(run.position("belt.motor") - reference.position("belt.motor")).max()
    assert err <= (1e-12 if kind == "sim" else HALF_PULSE + 1e-12)
    if kind == "sim":  # exact derivatives and forces, same as simulate
        assert np.array_equal(run.joints["belt.motor"].acceleration,
                              reference.joints["belt.motor"].acceleration)
        assert np.array_equal(run.extra["belt.motor.force"], reference.extra["belt.motor.force"])
    else:
        assert run.meta["measured"] is True
        assert math.isfinite(float(np.max(np.abs(run.joints["belt.motor"].acceleration))))
