"""The CANopen backend end to end: the gantry's four CiA 402 drives emulated in another process
on python-can's udp_multicast bus (loopback), driven by the master in this one.

- a run agrees with the simulator: every reading is the whole encoder count the simulator
  reads when it plays the set-points the drives receive (targets in whole increments, App. C),
  i.e. within half a count of its exact position at every sample; and within one count of
  the simulator playing the unrounded plan;
- the CLI: ``twinrig run gantry --backend canopen://...`` writes the run folder and the log;
- the contract of every backend (lifecycle, a set-point beyond a limit refused before it is
  sent, a stop mid-run with its reason);
- a plan the bus cannot carry (the belt at 125 µs) is refused before the bus is opened.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from hw.actuators import LifecycleError
from hw.canopen_backend import CanopenActuators, CanopenOptions
from hw.canopen_testing import quantised, smooth_plan, spawn_drives, stop_drives, unique_bus
from hw.can_budget import BusBudgetExceeded
from hw.limits import LimitViolation
from hw.protocol import Reason, RigState
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import run_plan
from hw.testing import spawn
from sim.scene import load_scene
from sim.simulator import simulate

pytest.importorskip("canopen")
SPEC = rig_spec("gantry")
PLAN = smooth_plan(SPEC, n=200)
START = ",".join(f"{x:.17g}" for x in PLAN.commands()[0])
CF = np.array([SPEC.encoder(j).counts_per_unit for j in SPEC.joints])
#: Room for the watchdogs on a loaded shared machine (their defaults are tested in the faults).
ROOMY = CanopenOptions(consumer_ms=1000, feedback_timeout=2.0)


@pytest.fixture(scope="module")
def bus():
    url = unique_bus()
    proc = spawn_drives("gantry", url, "--initial", START, "--max-wall", "120")
    yield url
    out, err = stop_drives(proc)
    assert "Traceback" not in err, err


def test_a_run_over_the_emulated_bus_agrees_with_the_simulator(bus, tmp_path):
    # the start (the middle of each range, 0.2 m) is on whole counts: the emulated rig and the
    # simulator of the rounded targets start from the same rest state
    assert np.array_equal(PLAN.commands()[0] * CF, np.round(PLAN.commands()[0] * CF))
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        run = run_plan(PLAN, act, log=tmp_path / "run.log.jsonl")
    ref_q = simulate(load_scene(SPEC.scene), quantised(PLAN, SPEC))
    ref = simulate(load_scene(SPEC.scene), PLAN)
    for i, j in enumerate(SPEC.joints):
        q = run.position(j)
        counts = q * CF[i]
        assert np.array_equal(counts, np.round(counts)), "readings are whole encoder increments"
        assert np.abs(q - ref_q.position(j)).max() <= 0.5 / CF[i] + 1e-12
        assert np.array_equal(np.round(counts), np.round(ref_q.position(j) * CF[i]))
        # the targets' rounding moves the servo by at most half a count, the reading by half
        assert np.abs(ref_q.position(j) - ref.position(j)).max() <= 0.5 / CF[i]
        assert np.abs(q - ref.position(j)).max() <= 1.0 / CF[i]
    log = read_log(tmp_path / "run.log.jsonl")
    assert np.array_equal(log.k, np.arange(PLAN.n)) and log.event("end") is not None
    assert log.header["backend"] == act.backend and log.header["backend"].startswith(bus[:30])


def test_the_arms_agree_with_the_simulator_too():
    """The arms: rad through gear 160 (CF = 8192·160/2π pulse/rad), coupled dynamics. The
    start is put on whole counts, so that the emulated rig and the simulator of the rounded
    targets start from the same rest state."""
    from models.arm import DualArmParams
    spec = rig_spec("arms")
    p = DualArmParams()
    cf = np.array([spec.encoder(j).counts_per_unit for j in spec.joints])
    start = np.round(np.array([*p.a.home_configuration(), *p.b.home_configuration()]) * cf) / cf
    plan = smooth_plan(spec, n=150, start=start)
    url = unique_bus()
    proc = spawn_drives("arms", url, "--initial", ",".join(f"{x:.17g}" for x in start),
                        "--max-wall", "60")
    try:
        with CanopenActuators(spec, url, options=ROOMY) as act:
            run = run_plan(plan, act)
    finally:
        out, err = stop_drives(proc)
    assert "Traceback" not in err, err
    ref_q = simulate(load_scene(spec.scene), quantised(plan, spec))
    ref = simulate(load_scene(spec.scene), plan)
    for i, j in enumerate(spec.joints):
        q = run.position(j)
        assert np.array_equal(np.round(q * cf[i]), np.round(ref_q.position(j) * cf[i])), j
        assert np.abs(q - ref_q.position(j)).max() <= 0.5 / cf[i] + 1e-12
        assert np.abs(q - ref.position(j)).max() <= 1.0 / cf[i]


def test_twinrig_run_over_canopen_writes_the_run_folder(bus, tmp_path):
    PLAN.save(tmp_path / "plan")
    p = spawn(["-m", "twinrig", "run", "gantry", "--plan", str(tmp_path / "plan"), "--backend", bus,
               "--out", str(tmp_path / "run"), "--no-record", "--settle", "0.02",
               "--node-ids", "A.x=1,A.y=2,B.x=3,B.y=4"])
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "gantry run on canopen://udp_multicast/" in out
    log = read_log(tmp_path / "run" / "run.log.jsonl")
    assert log.k.size == PLAN.n + 10 and log.event("end") is not None
    assert (tmp_path / "run" / "run.csv").is_file()


def test_description_and_lifecycle(bus):
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        assert act.joint_names == SPEC.joints and act.period == 0.002
        with pytest.raises(LifecycleError):
            act.write(0, np.zeros((5, 4)))
        act.configure()
        assert act.capacity >= 256
        held, meas, valid = act.rig_position()
        assert np.abs(meas - PLAN.commands()[0]).max() <= 1 / CF.min()
        with pytest.raises(LifecycleError):
            act.read()
        with pytest.raises(LifecycleError):
            act.activate(5, np.zeros((5, 2)))


def test_a_setpoint_beyond_a_limit_is_refused_before_it_is_sent_and_a_stop_says_why(bus):
    u0 = PLAN.commands()[0]
    hold = np.repeat(u0[None, :], 400, axis=0)
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        act.configure()
        act.activate(400, hold[:10])
        bad = np.repeat(u0[None, :] + [0.01, 0, 0, 0], 5, axis=0)   # 5 m/s in one period
        with pytest.raises(LimitViolation, match=r"A\.x.*sample 10.*velocity"):
            act.write(10, bad)
        assert act.status().buffered == 10   # nothing of it was taken
        act.write(10, hold[10:200])
        got = 0
        t_end = time.monotonic() + 30
        while got < 50 and time.monotonic() < t_end:
            fb = act.read(timeout=0.01)
            got += fb.count if fb else 0
        act.stop("operator pressed stop")
        t_end = time.monotonic() + 30
        while not act.status().stopped and time.monotonic() < t_end:
            act.read(timeout=0.01)
        st = act.status()
        assert st.state == RigState.STOPPED and st.reason == Reason.REQUESTED
        assert "operator pressed stop" in st.text and act.space() == 0
        act.deactivate()


def test_the_belt_at_125_us_does_not_fit_the_bus_and_nothing_is_opened():
    with pytest.raises(BusBudgetExceeded, match=r"381 bits per 125 µs cycle at 1000 kbit/s.*SYNC"
                                                 r".*RPDO1.*TPDO1.*TPDO2"):
        CanopenActuators(rig_spec("belt"), "canopen://socketcan/can_does_not_exist?bitrate=1000000")


def test_an_acceleration_beyond_the_limit_is_refused_across_writes(bus):
    """Each write alone is smooth; together they reverse 0.1 m/s in one period (100 m/s², ten
    times the limit): refused by the master before it is sent. (Last: it moves the rig.)"""
    T, a, v = SPEC.period, 9.5, 0.1
    n_acc = int(v / (a * T))
    u0 = PLAN.commands()[0]
    up = u0[None, :] + (0.5 * a * (np.arange(n_acc + 1) * T) ** 2)[:, None] * [1, 0, 0, 0]
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        act.configure()
        act.activate(400, up)
        back = up[-1] - (up[-1] - up[-2]) * np.arange(1, 6)[:, None]
        with pytest.raises(LimitViolation, match=rf"A\.x.*sample {n_acc + 1}\b.*acceleration"):
            act.write(n_acc + 1, back)
        act.stop("test over")   # before any cycle was sent: a stop where it holds
        st = act.deactivate()
        assert st.state == RigState.STOPPED and st.reason == Reason.REQUESTED
        from hw import cia402 as C
        for link in act._links:   # no drive was sent anything it had to refuse
            assert C.decode_statusword(link.sdo_read(C.OD["statusword"])) is C.State.SWITCHED_ON


def test_an_emergency_stop_is_the_cia402_quick_stop(bus):
    """estop(): controlword quick stop; each drive ramps itself to rest at its quick-stop
    deceleration and ends SWITCH ON DISABLED; the run reports ESTOPPED with the text."""
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        act.configure()
        plan = smooth_plan(SPEC, n=300, start=act.rig_position()[0])
        u = plan.commands()
        act.activate(u.shape[0], u)
        got = 0
        t_end = time.monotonic() + 30
        while got < 75 and time.monotonic() < t_end:   # a quarter in: moving fast
            fb = act.read(timeout=0.01)
            got += fb.count if fb else 0
        act.estop("operator hit the e-stop")
        t_end = time.monotonic() + 30
        while not act.status().stopped and time.monotonic() < t_end:
            act.read(timeout=0.01)
        st = act.status()
        assert st.state == RigState.ESTOPPED and st.reason == Reason.ESTOP
        assert "operator hit the e-stop" in st.text
        from hw import cia402 as C
        for link in act._links:
            assert C.decode_statusword(link.sdo_read(C.OD["statusword"])) is C.State.SWITCH_ON_DISABLED
        act.deactivate()


def test_paced_syncs_are_never_closer_than_the_period_allows(bus):
    """Paced at the rig's 2 ms by the wall clock (a real bus's mode): whatever this machine's
    load does to the schedule, no two SYNCs go out closer than 0.9 periods (each SYNC is a
    step of every drive), and the run either completes or stops as OVERRUN, saying so."""
    from hw.runner import RunStopped
    with CanopenActuators(SPEC, bus, options=CanopenOptions(consumer_ms=1000, paced=True)) as act:
        act.configure()
        plan = smooth_plan(SPEC, n=300, start=act.rig_position()[0])
        try:
            run_plan(plan, act)
        except RunStopped as e:
            assert e.reason == Reason.OVERRUN, str(e)
        sent = act._t_sent[:act._sent]
    assert sent.size >= 10
    assert np.diff(sent).min() >= 0.9 * SPEC.period - 1e-4   # 0.1 ms: the clock read after send
