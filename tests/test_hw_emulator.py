"""The rig emulator: measures like the rig, its watchdog, and hostile peers (loopback only)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from hw import protocol as P
from hw.adapter import UdpActuators
from hw.emulator import EmulatorOptions
from hw.rigs import rig_spec
from hw.runner import RunOptions, run_plan
from hw.testing import emulator_thread, wait_for
from planners.belt import BeltMoveSpec, plan_belt
from sim.scene import load_scene
from sim.simulator import simulate

SPEC = rig_spec("belt")
CF = SPEC.encoder("belt.motor").counts_per_unit


class RawClient:
    """A hand-driven peer, to send exactly what a test needs."""

    def __init__(self, addr, session=1234):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addr, self.session, self.seq = addr, session, 0
        self.got: list[P.Packet] = []

    def send(self, msg, session=None, seq=None):
        self.seq += 1
        self.sock.sendto(P.encode(msg, self.session if session is None else session,
                                  self.seq if seq is None else seq), self.addr)

    def pump(self, seconds):
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            try:
                data, _ = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            self.got.append(P.decode(data))

    def last_status(self):
        st = [p.msg for p in self.got if isinstance(p.msg, P.Status)]
        return st[-1] if st else None

    def close(self):
        self.sock.close()


def hello(c):
    c.send(P.Hello("belt", 1, 2, P.period_ns(SPEC.period)))
    c.pump(0.1)
    return [p.msg for p in c.got if isinstance(p.msg, P.HelloAck)]


def test_emulator_and_simulator_agree_within_half_a_pulse():
    """The emulator plays the same scene with the same ZOH; only encoder rounding differs,
    so |emulated − simulated| <= 1/(2·CF) = 3.8e-4 rad at every sample."""
    p = plan_belt(BeltMoveSpec(q_to=2.0))
    ref = simulate(load_scene(SPEC.scene), p)
    with emulator_thread(SPEC) as emu, UdpActuators(SPEC, *emu.address) as act:
        run = run_plan(p, act)
    err = np.abs(run.position("belt.motor") - ref.position("belt.motor"))
    assert err.max() <= 0.5 / CF + 1e-12
    # readings are whole pulses
    pulses = run.position("belt.motor") * CF
    assert np.allclose(pulses, np.round(pulses), atol=1e-6)


def test_laser_sees_the_load_only_near_the_target():
    p = plan_belt(BeltMoveSpec(q_to=2.0))
    ref = simulate(load_scene(SPEC.scene), p)
    with emulator_thread(SPEC) as emu, UdpActuators(SPEC, *emu.address) as act:
        run = run_plan(p, act)
    valid = run.extra["belt.load.valid"].astype(bool)
    true_load = ref.position("belt.load")
    near = np.abs(true_load - 2.0) <= SPEC.channels[1].half_range
    assert np.array_equal(valid, near)
    assert valid[-1] and not valid[0]
    assert np.abs(run.position("belt.load")[valid] - true_load[valid]).max() <= 0.5e-5 + 1e-12


def test_realtime_mode_completes():
    """Paced by the wall clock (Python cannot hold 125 µs; the emulator catches up in bursts);
    a short plan still completes, and the loop lateness is recorded for the benchmark."""
    p = plan_belt(BeltMoveSpec(q_to=0.2))
    with emulator_thread(SPEC, realtime=True) as emu, UdpActuators(SPEC, *emu.address) as act:
        run = run_plan(p, act)
        assert len(emu.jitter) == p.n
    assert run.n == p.n


def test_watchdog_stops_when_the_adapter_goes_quiet():
    opts = EmulatorOptions(link_timeout=0.3, dry_timeout=0.2)
    with emulator_thread(SPEC, options=opts) as emu:
        c = RawClient(emu.address)
        assert hello(c)
        c.send(P.Setpoints(0, np.zeros((50, 1))))
        c.send(P.Start(1000, (0.0,)))
        t0 = time.monotonic()
        assert wait_for(lambda: emu.state == P.RigState.STOPPED, timeout=10.0)
        elapsed = time.monotonic() - t0
        c.pump(0.1)
        st = c.last_status()
        c.close()
    assert st is not None and st.reason in (P.Reason.BUFFER_DRY, P.Reason.LINK_QUIET)
    assert "sample 50" in st.text or "adapter" in st.text
    assert emu.stats.samples_played >= 50
    assert elapsed < 10.0


def test_setpoint_beyond_limit_stops_the_rig():
    with emulator_thread(SPEC) as emu:
        c = RawClient(emu.address)
        assert hello(c)
        c.send(P.Setpoints(0, np.array([[0.0], [0.0], [150.0]])))
        c.pump(0.2)
        st = c.last_status()
        c.close()
    assert st.state == P.RigState.STOPPED and st.reason == P.Reason.LIMIT
    assert "belt.motor" in st.text and "sample 2" in st.text


def test_hostile_and_foreign_datagrams_are_dropped_without_a_crash():
    with emulator_thread(SPEC) as emu:
        c = RawClient(emu.address)
        assert hello(c)
        other = RawClient(emu.address, session=999)
        other.send(P.Stop(P.Reason.REQUESTED, "not your rig"))          # foreign address
        other.send(P.Hello("belt", 1, 2, P.period_ns(SPEC.period)))      # takeover attempt
        c.send(P.Stop(P.Reason.REQUESTED, "wrong session"), session=4321)
        c.sock.sendto(b"garbage" * 10, emu.address)
        c.sock.sendto(P.encode(P.Heartbeat(), c.session, 99)[:-1], emu.address)  # truncated
        c.sock.sendto(b"\0" * 2000, emu.address)                          # oversized
        c.send(P.Heartbeat(), seq=1)                                      # old sequence
        c.pump(0.2)
        assert emu.state == P.RigState.READY
        s = emu.stats
        assert s.rejected_foreign >= 2 and s.rejected_session >= 1
        assert s.rejected_decode >= 3 and s.rejected_old_seq >= 1
        # still serves its peer
        c.send(P.Setpoints(0, np.zeros((20, 1))))
        c.send(P.Start(20, (0.0,)))
        c.pump(0.3)
        assert emu.state == P.RigState.DONE
        c.close()
        other.close()


def test_wrong_rig_is_refused_with_a_reason():
    with emulator_thread(SPEC) as emu:
        c = RawClient(emu.address)
        c.send(P.Hello("arms", 4, 4, 2_000_000))
        c.pump(0.2)
        st = c.last_status()
        c.close()
    assert st.reason == P.Reason.PROTOCOL and "arms" in st.text


def test_sequence_gap_stops_the_rig():
    with emulator_thread(SPEC, options=EmulatorOptions(max_seq_gap=4)) as emu:
        c = RawClient(emu.address)
        assert hello(c)
        c.send(P.Heartbeat(), seq=c.seq + 10)
        c.pump(0.2)
        st = c.last_status()
        c.close()
    assert st.reason == P.Reason.SEQUENCE_GAP


@pytest.mark.parametrize("rig", ["arms", "gantry"])
def test_other_rigs_agree_with_the_simulator_within_half_a_pulse(rig):
    from planners.plan import Plan
    spec = rig_spec(rig)   # scenes/dual_arm.xml and scenes/dual_gantry.xml both exist: no skip
    if rig == "arms":
        from models.arm import DualArmParams
        p = DualArmParams()
        start = [*p.a.home_configuration(), *p.b.home_configuration()]
    else:
        start = [0.5 * (lim.lower + lim.upper) for lim in spec.limits]
    ts, n = spec.period, 400
    t = np.arange(n) * ts
    s = 0.5 * (1 - np.cos(np.pi * t / t[-1])) * 0.02
    cols = {j: start[i] + (s if i % 2 == 0 else -s) for i, j in enumerate(spec.joints)}
    plan = Plan(rig, "test", t, cols, tuple(cols), ts)
    ref = simulate(load_scene(spec.scene), plan)
    with emulator_thread(spec) as emu, UdpActuators(spec, *emu.address) as act:
        run = run_plan(plan, act)
    for ch in spec.channels:
        err = np.abs(run.position(ch.joint) - ref.position(ch.joint)).max()
        assert err <= 0.5 / ch.counts_per_unit + 1e-12, ch.name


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
        with emulator_thread(SPEC) as emu, UdpActuators(SPEC, *emu.address) as act:
            runs[filt] = run_plan(p, act, RunOptions(filter_velocity=filt))
    err = {f: np.abs(r.joints["belt.motor"].velocity - exact).max() for f, r in runs.items()}
    assert err[True] <= 0.1 * pulse_per_sample
    assert err[False] >= 0.25 * pulse_per_sample
    # the thesis's way, by a second route: central differences, then the 100 Hz Chebyshev
    from models.signal import ChebyshevLowPass
    x = runs[True].position("belt.motor")
    v2 = ChebyshevLowPass(100.0).apply(np.gradient(x, SPEC.period), SPEC.period)
    assert np.allclose(runs[True].joints["belt.motor"].velocity, v2, rtol=0, atol=1e-9)
    m = runs[True].meta
    assert m["filter_velocity"] is True and m["lowpass_hz"] == 100.0 and "on both" in m["derivatives"]
    assert "acceleration only" in runs[False].meta["derivatives"]
