"""The rig emulator: it measures like the rig, and it protects itself as a drive does —
where it stands, limits on every set-point, its supervision, its latch — against a careless
or hostile peer (loopback only; deadlines generous, no speed asserted)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from hw import protocol as P
from hw.emulator import Emulator, EmulatorOptions
from hw.rigs import rig_spec
from hw.runner import RunOptions, run_plan
from hw.testing import TEST_KEY, RawPeer, adapter, emulator_thread, wait_for
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.scene import load_scene
from sim.simulator import simulate

SPEC = rig_spec("belt")
CF = SPEC.encoder("belt.motor").counts_per_unit
T = SPEC.period


#: For tests that drive the rig by hand (a RawPeer sends no heartbeats of its own).
PATIENT = EmulatorOptions(supervision_timeout=2.0)


def peer(emu, **kw) -> RawPeer:
    return RawPeer(emu.address, spec=SPEC, **kw)


def _ramp(n: int, to: float) -> np.ndarray:
    """n set-points from 0 to ``to`` with a smooth (cosine) profile: within every limit for a
    small ``to``."""
    s = 0.5 * (1 - np.cos(np.pi * np.arange(n) / (n - 1)))
    return (to * s)[:, None]


def test_emulator_and_simulator_agree_within_half_a_pulse():
    """The emulator plays the same scene with the same ZOH; only encoder rounding differs,
    so |emulated − simulated| <= 1/(2·CF) = 3.8e-4 rad at every sample."""
    p = plan_belt(BeltMoveSpec(q_to=2.0))
    ref = simulate(load_scene(SPEC.scene), p)
    with emulator_thread(SPEC) as emu, adapter(SPEC, emu.address) as act:
        run = run_plan(p, act)
    err = np.abs(run.position("belt.motor") - ref.position("belt.motor"))
    assert err.max() <= 0.5 / CF + 1e-12
    pulses = run.position("belt.motor") * CF
    assert np.allclose(pulses, np.round(pulses), atol=1e-6)


def test_laser_sees_the_load_only_near_the_target():
    p = plan_belt(BeltMoveSpec(q_to=2.0))
    ref = simulate(load_scene(SPEC.scene), p)
    with emulator_thread(SPEC) as emu, adapter(SPEC, emu.address) as act:
        run = run_plan(p, act)
    valid = run.extra["belt.load.valid"].astype(bool)
    true_load = ref.position("belt.load")
    near = np.abs(true_load - 2.0) <= SPEC.channels[1].half_range
    assert np.array_equal(valid, near)
    assert valid[-1] and not valid[0]
    assert np.abs(run.position("belt.load")[valid] - true_load[valid]).max() <= 0.5e-5 + 1e-12


def test_realtime_mode_completes_and_counts_every_tick():
    """Paced by the wall clock (Python cannot hold 125 µs; the emulator catches up in bursts);
    every tick's lateness is recorded and the adapter gets the rig's figures."""
    p = plan_belt(BeltMoveSpec(q_to=0.2))
    opts = EmulatorOptions(max_lateness=1.0)
    with emulator_thread(SPEC, realtime=True, options=opts) as emu, \
            adapter(SPEC, emu.address) as act:
        run = run_plan(p, act)
        assert emu.lateness.count == p.n
        assert wait_for(lambda: emu.state in (P.RigState.DONE, P.RigState.IDLE), timeout=5)
    assert run.n == p.n
    assert emu.stats.stops == [], "a completed run ends DONE, not in a stop"
    timing = run.meta["rig_timing"]
    assert set(timing) == {"late_ticks", "late_p99_s", "late_worst_s"}
    assert 0 <= timing["late_ticks"] <= p.n and timing["late_worst_s"] >= timing["late_p99_s"]


def test_the_rig_stays_where_a_run_leaves_it_and_refuses_a_plan_that_starts_elsewhere():
    """The 2π move twice: the second starts at 0 but the rig stands at 2π, so both the adapter
    (before sending anything) and the rig (when a raw peer sends it anyway) refuse it."""
    p = plan_belt(BeltMoveSpec(q_to=1.0))
    with emulator_thread(SPEC, options=PATIENT) as emu:
        with adapter(SPEC, emu.address) as act:
            run_plan(p, act)
        end = p["belt.motor"][-1]
        assert emu.held[0] == end
        with adapter(SPEC, emu.address) as act:
            act.configure()
            held, meas, valid = act.rig_position()
            assert held[0] == end and abs(meas[0] - end) <= 0.5 / CF + 1e-6
            from hw.guard import StartMismatch
            with pytest.raises(StartMismatch, match=r"belt.motor.*stands at 1(\.000\d*)? rad.*--approach"):
                run_plan(p, act)
        played = emu.stats.samples_played
        c = peer(emu)
        assert c.hello() is not None
        c.send(P.Setpoints(0, _ramp(50, 0.001)))
        c.pump_until(lambda c: c.last_status() and c.last_status().reason == P.Reason.POSITION)
        st = c.last_status()
        c.close()
        assert st.state == P.RigState.STOPPED and st.reason == P.Reason.POSITION
        assert "stands at 1.000" in st.text
        assert emu.stats.samples_played == played and not emu.latch.latched


def test_a_plan_starting_at_50_rad_never_jumps_the_rig():
    plan50 = Plan("belt", "test", np.arange(100) * T, {"belt.motor": np.full(100, 50.0)},
                  ("belt.motor",), T)
    with emulator_thread(SPEC) as emu:
        with adapter(SPEC, emu.address) as act, pytest.raises(Exception, match="start"):
            run_plan(plan50, act)
        assert emu.stats.samples_played == 0 and emu.held[0] == 0.0


@pytest.mark.parametrize("what,values,sample,limit", [
    ("range", np.array([[0.0], [0.0], [150.0]]), 2, "position"),
    # a velocity reversal at 76 rad/s after a legal start: 1.5e6 rad/s², 76× the limit
    ("acceleration", np.concatenate([0.5 * 1.9e4 * (np.arange(41) * T) ** 2,
                                     [0.5 * 1.9e4 * (39 * T) ** 2]])[:, None], 41,
     "acceleration"),
    # from the held set-point at rest: the very first sample already accelerates too hard
    ("from rest", np.array([[3e4 * T * T], [2 * 3e4 * T * T]]), 0, "acceleration"),
])
def test_every_setpoint_is_checked_before_it_is_played(what, values, sample, limit):
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        assert c.hello() is not None
        c.send(P.Setpoints(0, values))
        c.send(P.Start(len(values), (0.0,)))
        c.pump_until(lambda c: c.last_status() and c.last_status().reason == P.Reason.LIMIT)
        st = c.last_status()
        c.close()
        assert st.state == P.RigState.STOPPED and st.reason == P.Reason.LIMIT, st
        assert f"sample {sample}" in st.text and limit in st.text and "belt.motor" in st.text
        assert emu.stats.samples_played == 0


def test_acceleration_is_checked_across_batch_boundaries():
    """Each batch alone is smooth; the jump is between the last set-point of one batch and
    the first of the next."""
    ok = _ramp(100, 0.0005)
    bad = ok[-1] + 2e4 * 5 * T * T * (np.arange(1, 11)[:, None] ** 1)  # a velocity step
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        c.hello()
        c.send(P.Setpoints(0, ok))
        c.send(P.Setpoints(100, bad))
        c.pump_until(lambda c: c.last_status() and c.last_status().reason == P.Reason.LIMIT)
        st = c.last_status()
        c.close()
    assert st.reason == P.Reason.LIMIT and "sample 100" in st.text and "acceleration" in st.text


def test_the_supervision_timeout_stops_the_rig_whatever_its_buffer_holds():
    """Half a second of set-points buffered (4 000 on the belt), then the adapter falls
    silent: the realtime rig stops at its 0.1 s supervision timeout, not after the buffer."""
    opts = EmulatorOptions(supervision_timeout=0.1, max_lateness=1.0)
    n = 4000
    with emulator_thread(SPEC, realtime=True, options=opts) as emu:
        c = peer(emu)
        c.hello()
        u = _ramp(n, 0.5)
        for k in range(0, n, 150):
            c.send(P.Setpoints(k, u[k:k + 150]))
        c.send(P.Start(n, (0.5,)))
        t0 = time.monotonic()
        assert wait_for(lambda: emu.state in (P.RigState.STOPPING, P.RigState.STOPPED),
                        timeout=5.0)
        elapsed = time.monotonic() - t0
        c.pump(0.1)
        c.close()
        assert emu.reason == P.Reason.LINK_QUIET and "supervision timeout 0.1 s" in emu.text
        assert elapsed < 2.0                       # generous: 0.1 s nominal (figure in bench)
        assert emu.stats.samples_played < n / 2    # the buffered tail was not played
        assert emu.latch.latched and emu.latch.reason == P.Reason.LINK_QUIET


def test_a_pause_of_the_rig_right_after_it_read_is_not_taken_for_a_quiet_adapter(monkeypatch):
    """The rig stalls 0.3 s just after emptying its socket while its peer keeps sending:
    what queued meanwhile proves the link, so there is no LINK_QUIET stop."""
    import hw.emulator as emulator_mod
    real = emulator_mod.receive
    stalled = []

    def receive(sock, n):
        out = real(sock, n)
        if out and not stalled and emu.s is not None and emu.s.confirmed:
            stalled.append(1)
            time.sleep(0.3)
        return out
    with emulator_thread(SPEC, options=EmulatorOptions(supervision_timeout=0.1)) as emu:
        monkeypatch.setattr(emulator_mod, "receive", receive)
        c = peer(emu)
        c.hello()
        for _ in range(60):
            c.send(P.Heartbeat())
            time.sleep(0.01)
        c.close()
        assert stalled and emu.state == P.RigState.READY, (emu.reason, emu.text)


def test_estop_is_latched_until_an_explicit_reset_that_names_it():
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        c.hello()
        c.send(P.Setpoints(0, np.zeros((50, 1))))
        c.send(P.Start(5000, (0.0,)))
        c.send(P.EStop(P.Reason.ESTOP, "big red button"))
        c.pump_until(lambda c: c.last_status() and c.last_status().state == P.RigState.ESTOPPED)
        c.send(P.Bye())
        c.close()
        assert emu.latch.latched
        # the adapter's own refusal names the latch and the way out
        with adapter(SPEC, emu.address) as act:
            from hw.adapter import RigLatched
            with pytest.raises(RigLatched, match=r"latched ESTOP.*twinrig reset belt"):
                run_plan(plan_belt(BeltMoveSpec(q_to=0.1)), act)
        # a new client: told it is latched, and START is refused, nothing moves
        played = emu.stats.samples_played
        c2 = peer(emu, session=777)
        ack = c2.hello()
        assert ack.latched == P.Reason.ESTOP and "big red button" in ack.text
        c2.send(P.Setpoints(0, np.zeros((50, 1))))
        c2.send(P.Start(50, (0.0,)))
        assert c2.pump_until(lambda c: c.last_status() is not None
                             and c.last_status().reason == P.Reason.LATCHED)
        assert emu.stats.samples_played == played
        c2.send(P.Reset("operator checked the rig"))
        assert c2.pump_until(lambda c: "cleared latched ESTOP" in (c.last_status().text or ""))
        c2.send(P.Bye())
        c2.close()
        assert not emu.latch.latched
        with adapter(SPEC, emu.address) as act:
            run = run_plan(plan_belt(BeltMoveSpec(q_to=0.1)), act)
        assert run.n > 0


def test_adapter_reset_latch_clears_it():
    with emulator_thread(SPEC) as emu:
        emu.latch.trip(P.Reason.LIMIT, "following error 6 rad")
        with adapter(SPEC, emu.address) as act:
            said = act.reset_latch("test")
        assert "cleared latched LIMIT: following error 6 rad" in said
        assert not emu.latch.latched


def test_forged_spoofed_and_replayed_datagrams_are_refused():
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        assert c.hello() is not None
        # the right session id from another address (a spoofed source that guessed it)
        other = RawPeer(emu.address, spec=SPEC, session=c.session)
        other.skey = c.skey
        other.send(P.Stop(P.Reason.REQUESTED, "not your rig"), seq=1000)
        # the right address and session, but no key: forged tags
        c.send(P.Stop(P.Reason.REQUESTED, "forged"), key=b"\x01" * 32)
        c.send(P.Stop(P.Reason.REQUESTED, "forged with the psk"), key=TEST_KEY)
        # wrong session id
        c.send(P.Stop(P.Reason.REQUESTED, "wrong session"), session=4321)
        # garbage, truncated, oversized, version 1
        c.raw(b"garbage" * 10)
        c.raw(c.datagram(P.Heartbeat())[:-1])
        c.raw(b"\0" * 2000)
        v1 = bytearray(c.datagram(P.Heartbeat()))
        v1[2] = 1
        c.raw(bytes(v1))
        # a replay of an authentic datagram
        c.raw(c.sent[1])
        s = emu.stats
        c.pump_until(lambda c: s.rejected_old_seq >= 1 and s.rejected_decode >= 3
                     and s.rejected_auth >= 2 and s.rejected_session >= 1
                     and s.rejected_foreign >= 1)
        assert emu.state == P.RigState.READY, emu.text
        assert s.rejected_foreign >= 1 and s.rejected_session >= 1
        assert s.rejected_auth >= 2 and s.rejected_decode >= 3 and s.rejected_old_seq >= 1
        # a takeover attempt while the session is active is refused
        thief = RawPeer(emu.address, spec=SPEC, session=999)
        assert thief.hello(wait=0.2) is None
        assert wait_for(lambda: s.rejected_busy >= 1, timeout=10)
        # a HELLO with a wrong key gets no answer at all
        wrong = RawPeer(emu.address, key=b"\x02" * 32, spec=SPEC, session=555)
        assert wrong.hello(wait=0.2) is None
        # still serves its peer
        c.send(P.Setpoints(0, np.zeros((20, 1))))
        c.send(P.Start(20, (0.0,)))
        c.pump_until(lambda c: emu.state == P.RigState.DONE)
        assert emu.state == P.RigState.DONE
        for x in (c, other, thief, wrong):
            x.close()


def test_a_captured_session_replayed_from_another_port_moves_nothing():
    """Record a whole run's datagrams, then replay them all from a new socket: the HELLO is
    answered with a fresh rig nonce, so every replayed datagram after it fails the tag."""
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        c.hello()
        u = _ramp(200, 0.001)
        c.send(P.Setpoints(0, u[:150]))
        c.send(P.Setpoints(150, u[150:]))
        c.send(P.Start(200, (0.001,)))
        c.pump_until(lambda c: emu.state == P.RigState.DONE)
        assert emu.state == P.RigState.DONE
        c.send(P.Bye())
        c.pump(0.05)
        captured = list(c.sent)
        c.close()
        played = emu.stats.samples_played
        auth0, rx0 = emu.stats.rejected_auth, emu.stats.received
        replay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        replay.bind(("127.0.0.1", 0))
        for d in captured:
            replay.sendto(d, emu.address)
        assert wait_for(lambda: emu.stats.received - rx0 >= len(captured), timeout=10)
        time.sleep(0.1)
        replay.close()
        assert emu.stats.samples_played == played
        assert emu.stats.rejected_auth - auth0 >= len(captured) - 2


def test_wrong_rig_is_refused_with_a_reason():
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        ack = c.hello(rig="arms", n_joints=4, n_channels=4, period_ns=2_000_000)
        c.close()
    assert ack.state == P.RigState.STOPPED and "arms" in ack.text and ack.rig == "belt"


def test_a_burst_of_lost_datagrams_past_the_reordering_window_stops_the_rig():
    with emulator_thread(SPEC, options=EmulatorOptions(max_seq_gap=4,
                                                       reorder_timeout=0.05)) as emu:
        c = peer(emu)
        c.hello()
        c.send(P.Heartbeat(), seq=c.seq + 10)
        c.seq += 10
        for _ in range(10):
            c.send(P.Heartbeat())
            c.pump(0.02)
        c.pump_until(lambda c: c.last_status() is not None
                     and c.last_status().reason == P.Reason.SEQUENCE_GAP)
        st = c.last_status()
        c.close()
    assert st.reason == P.Reason.SEQUENCE_GAP and "reordering window" in st.text


def test_reordered_datagrams_are_not_loss():
    """Datagrams 20 ahead arrive first, the missing ones 10 ms later: within the 50 ms
    window, so no stop, and the set-point batches sent out of order are all used."""
    with emulator_thread(SPEC, options=EmulatorOptions(max_seq_gap=4)) as emu:
        c = peer(emu)
        c.hello()
        u = _ramp(400, 0.002)
        batches = [c.datagram(P.Setpoints(k, u[k:k + 20])) for k in range(0, 400, 20)]
        for d in reversed(batches):
            c.raw(d)
            time.sleep(0.0005)
        c.send(P.Start(400, (0.002,)))
        c.pump_until(lambda c: emu.state != P.RigState.READY and emu.state != P.RigState.RUNNING)
        c.pump(0.05)
        st = c.last_status()
        c.close()
    assert st.state == P.RigState.DONE, st
    assert emu.stats.samples_played == 400


def test_resend_answers_are_bounded():
    """A RESEND for 60 000 samples is answered with one STATE datagram, at most 4× the
    request's size."""
    with emulator_thread(SPEC, options=PATIENT) as emu:
        c = peer(emu)
        c.hello()
        c.send(P.Setpoints(0, np.zeros((150, 1))))
        c.send(P.Setpoints(150, np.zeros((150, 1))))
        c.send(P.Start(300, (0.0,)))
        c.pump_until(lambda c: emu.state == P.RigState.DONE)
        c.pump(0.1)
        n0 = len(c.got)
        c.send(P.Resend(0, 60_000))
        c.pump_until(lambda c: emu.stats.resends_answered >= 1)
        c.pump(0.2)
        c.close()
    new = [p.msg for p in c.got[n0:] if isinstance(p.msg, P.State)]
    assert len(new) == 1
    s = emu.stats
    assert s.resend_bytes_out <= 4 * s.resend_bytes_in


@pytest.mark.parametrize("rig", ["arms", "gantry"])
def test_other_rigs_agree_with_the_simulator_within_half_a_pulse(rig):
    spec = rig_spec(rig)
    if rig == "arms":
        from models.arm import DualArmParams
        p = DualArmParams()
        start = np.array([*p.a.home_configuration(), *p.b.home_configuration()])
    else:
        start = np.array([0.5 * (lim.lower + lim.upper) for lim in spec.limits])
    ts, n = spec.period, 400
    t = np.arange(n) * ts
    s = 0.5 * (1 - np.cos(np.pi * t / t[-1])) * 0.02
    cols = {j: start[i] + (s if i % 2 == 0 else -s) for i, j in enumerate(spec.joints)}
    plan = Plan(rig, "test", t, cols, tuple(cols), ts)
    ref = simulate(load_scene(spec.scene), plan)
    with emulator_thread(spec, initial=start) as emu, adapter(spec, emu.address) as act:
        run = run_plan(plan, act)
    for ch in spec.channels:
        err = np.abs(run.position(ch.joint) - ref.position(ch.joint)).max()
        assert err <= 0.5 / ch.counts_per_unit + 1e-12, ch.name


def test_the_emulator_starts_at_home_unless_told():
    for rig in ("belt", "arms", "gantry"):
        spec = rig_spec(rig)
        emu = Emulator(spec, key=TEST_KEY)
        try:
            for j, lim in enumerate(spec.limits):
                assert lim.lower <= emu.held[j] <= lim.upper
        finally:
            emu.close()
    with pytest.raises(Exception, match=r"initial belt.motor = 500 rad must lie in"):
        Emulator(SPEC, key=TEST_KEY, initial=np.array([500.0]))


@pytest.mark.parametrize("kw,match", [
    (dict(supervision_timeout=1e9), "supervision_timeout must lie in"),
    (dict(supervision_timeout=1e-9), "supervision_timeout must lie in"),
    (dict(dry_timeout=0.0), "dry_timeout must lie in"),
    (dict(max_lateness=100.0), "max_lateness must lie in"),
])
def test_watchdog_timeouts_outside_a_sane_range_are_refused(kw, match):
    with pytest.raises(Exception, match=match):
        EmulatorOptions(**kw)


def test_no_key_is_refused_and_insecure_mode_is_loopback_only():
    with pytest.raises(Exception, match="no key"):
        Emulator(SPEC)
    with pytest.raises(Exception, match="only allowed on loopback"):
        Emulator(SPEC, "0.0.0.0", insecure_loopback=True)
    emu = Emulator(SPEC, insecure_loopback=True)
    emu.close()


def test_measured_velocity_is_low_pass_filtered_like_the_acceleration():
    """One encoder pulse per sample is 2π/8192/125 µs = 6.1 rad/s of velocity, so the raw
    central difference of whole-pulse readings is off the true velocity by up to half of
    that. Filtered (the default), the emulated run's velocity stays within a tenth of a pulse
    per sample of the simulator's exact velocity at every sample; raw, it does not."""
    p = plan_belt(BeltMoveSpec(q_to=1.0))
    exact = simulate(load_scene(SPEC.scene), p).joints["belt.motor"].velocity
    pulse_per_sample = 1.0 / CF / SPEC.period
    runs = {}
    for filt in (True, False):
        with emulator_thread(SPEC) as emu, adapter(SPEC, emu.address) as act:
            runs[filt] = run_plan(p, act, RunOptions(filter_velocity=filt))
    err = {f: np.abs(r.joints["belt.motor"].velocity - exact).max() for f, r in runs.items()}
    assert err[True] <= 0.1 * pulse_per_sample
    assert err[False] >= 0.25 * pulse_per_sample
    from models.signal import ChebyshevLowPass
    x = runs[True].position("belt.motor")
    v2 = ChebyshevLowPass(100.0).apply(np.gradient(x, SPEC.period), SPEC.period)
    assert np.allclose(runs[True].joints["belt.motor"].velocity, v2, rtol=0, atol=1e-9)
    m = runs[True].meta
    assert m["filter_velocity"] is True and m["lowpass_hz"] == 100.0 and "on both" in m["derivatives"]
    assert "acceleration only" in runs[False].meta["derivatives"]


# ---------------------------------------------------------------- authenticated fuzzing
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

_small = st.floats(-1e-4, 1e-4, allow_nan=False)
_any = st.floats(-300.0, 300.0, allow_nan=False)


@st.composite
def _setpoints(draw):
    n = draw(st.integers(1, 150))
    first = draw(st.sampled_from([0, 0, 1, 50, 149, 150, 300, 10_000, P.MAX_INDEX]))
    if draw(st.booleans()):   # a smooth small move: mostly within every limit
        v = np.cumsum(np.array(draw(st.lists(_small, min_size=n, max_size=n))))
    else:
        v = np.array(draw(st.lists(_any, min_size=n, max_size=n)))
    return P.Setpoints(first, v[:, None])


_messages = st.one_of(
    _setpoints(),
    st.builds(P.Start, st.sampled_from([1, 20, 150, 300, 2_000_000]),
              st.tuples(_any)),
    st.builds(P.Stop, st.sampled_from(list(P.Reason)), st.text(max_size=20)),
    st.builds(P.Resend, st.integers(0, 10_000), st.integers(1, 65535)),
    st.just(P.Heartbeat()), st.just(P.Bye()),
    st.builds(P.Reset, st.text(max_size=10)),
)


@st.composite
def _a_run(draw):
    """A well-formed start (so that the hostile messages hit a moving rig too)."""
    n = draw(st.integers(2, 150))
    v = np.cumsum(np.array(draw(st.lists(_small, min_size=n, max_size=n))))
    return [(P.Setpoints(0, v[:, None]), 0), (P.Start(draw(st.sampled_from([n, 5 * n])),
                                                      (float(v[-1]),)), 2)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.just([]), _a_run()),
       st.lists(st.tuples(_messages, st.integers(0, 3)), min_size=1, max_size=25))
def test_authentic_but_hostile_messages_never_crash_the_rig_or_break_a_limit(prefix, script):
    """A peer that holds the key sends any sequence of well-formed messages (wild set-points,
    impossible totals and indices, stops, resets, byes): the rig never raises, and every
    set-point it plays keeps the limits at every sample — range, velocity, acceleration —
    across every session."""
    emu = Emulator(SPEC, key=TEST_KEY, options=PATIENT)
    played: list[float] = [float(emu.held[0])] * 2
    tick = emu.loop.tick

    def recording_tick(u):
        played.append(float(u[0]))
        return tick(u)
    emu.loop.tick = recording_tick
    c = RawPeer(emu.address, spec=SPEC)
    try:
        def handshake():
            c.nonce = P.new_nonce()
            c.ack, c.skey = None, None
            emu._handle(c.datagram(P.Hello("belt", 1, 2, P.period_ns(T), c.nonce)),
                        c.sock.getsockname())
            emu.poll(0)
            c.pump(0.01)
            if c.ack is not None and c.skey is not None:
                emu._handle(c.datagram(P.Heartbeat()), c.sock.getsockname())
        handshake()
        for msg, polls in prefix + script:
            if emu.s is None:
                handshake()
            if c.skey is not None:
                emu._handle(c.datagram(msg), c.sock.getsockname())
            for _ in range(polls):
                emu.poll(0)
    finally:
        emu.close()
        c.close()
    lim = SPEC.limits[0]
    u = np.array(played)
    from hypothesis import event
    event(f"played {'nothing' if u.size <= 2 else 'some' if u.size < 500 else 'many'}")
    assert np.all(np.abs(u) <= lim.upper)
    v = np.diff(u) / T
    a = np.diff(u, 2) / T**2
    assert np.all(np.abs(v) <= lim.velocity * (1 + 1e-9))
    assert np.all(np.abs(a) <= lim.acceleration * (1 + 1e-6) + 1e-6)
