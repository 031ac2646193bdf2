"""The adapter is a supervisor that assumes nothing of the rig: a rig (here a relay playing
one, re-tagging what it rewrites) that claims impossible things is stopped promptly, and
nothing a rig says sizes a loop. Also: a full disk and churning sessions on the rig side.
Loopback only; deadlines generous."""

from __future__ import annotations

import dataclasses
import os
import time

import pytest

from hw import protocol as P
from hw.adapter import AdapterOptions, ConnectionFailed, UdpActuators
from hw.emulator import EmulatorOptions
from hw.relay import Faults, Relay
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import RunStopped, run_plan
from hw.testing import (TEST_KEY, RawPeer, adapter, count_lines, emulator_thread,
                        rewrite_to_adapter, wait_for)
from planners.belt import BeltMoveSpec, plan_belt

SPEC = rig_spec("belt")
PLAN = plan_belt(BeltMoveSpec(q_to=2.0))
ROOMY = EmulatorOptions(supervision_timeout=0.5)


def _through(fn, options: AdapterOptions | None = None):
    with emulator_thread(SPEC, insecure=True, options=ROOMY) as emu, \
            Relay(emu.address, Faults(), tamper=rewrite_to_adapter(fn)) as relay:
        t0 = time.monotonic()
        with adapter(SPEC, relay.address, options, insecure=True) as act:
            try:
                run = run_plan(PLAN, act)
                err = None
            except (RunStopped, ConnectionFailed) as e:
                run, err = None, e
            stats = dict(act.stats)
        return run, err, time.monotonic() - t0, stats, emu


def test_a_status_claiming_four_billion_samples_played_is_dropped_and_the_run_completes():
    """played_end = 2³² − 1 used to send the adapter into ~2³² Python steps."""
    done = []

    def lie(m):
        if isinstance(m, P.Status) and m.played_end > 100 and not done:
            done.append(1)
            return dataclasses.replace(m, played_end=0xFFFFFFFF)
        return m
    run, err, elapsed, stats, _ = _through(lie)
    assert done and err is None and run.n == PLAN.n
    assert elapsed < 20


def test_a_state_for_samples_near_two_to_the_32_is_dropped_and_its_samples_asked_again():
    done = []

    def lie(m):
        if isinstance(m, P.State) and m.first > 100 and not done:
            done.append(1)
            return dataclasses.replace(m, first=0xFFFFFF00)
        return m
    run, err, elapsed, stats, _ = _through(lie)
    assert done and err is None and run.n == PLAN.n
    assert stats["rejected_auth"] + stats["rejected"] >= 1 and stats["resends"] >= 1
    assert elapsed < 20


@pytest.mark.parametrize("what", ["played_end", "buffer_end", "state_index"])
def test_an_impossible_but_well_formed_field_stops_the_run_as_a_protocol_violation(what):
    n = PLAN.n

    def lie(m):
        if what == "played_end" and isinstance(m, P.Status) and m.played_end > 50:
            return dataclasses.replace(m, played_end=n + 1000, buffer_end=n + 1000)
        if what == "buffer_end" and isinstance(m, P.Status) and m.buffer_end > 50:
            return dataclasses.replace(m, buffer_end=3_000_000)
        if what == "state_index" and isinstance(m, P.State) and m.first > 50:
            return dataclasses.replace(m, first=3_000_000)
        return m
    run, err, elapsed, stats, emu = _through(lie)
    assert err is not None and "broke the protocol" in str(err), err
    assert isinstance(err, ConnectionFailed) or err.reason == P.Reason.PROTOCOL
    assert elapsed < 20
    assert emu.stats.stops and emu.stats.stops[0][0] == "REQUESTED"   # the rig was told


def test_done_followed_by_silence_is_a_feedback_stop_not_a_long_wait():
    """The rig says DONE with the last samples still missing, then goes quiet: the adapter's
    feedback watchdog (0.5 s) stops the run — not the run deadline of 30 s + 20× the plan."""
    said_done = []

    def lie(m):
        if said_done:
            return None
        if isinstance(m, P.State) and m.first + m.values.shape[0] > PLAN.n - 300:
            return None
        if isinstance(m, P.Status) and m.state == P.RigState.DONE:
            said_done.append(1)
        return m
    run, err, elapsed, stats, _ = _through(lie, AdapterOptions(feedback_timeout=0.5))
    assert said_done and err is not None and err.reason == P.Reason.FEEDBACK
    assert "the rig said DONE" in str(err) or "nothing authentic" in str(err)
    assert elapsed < 10


def test_a_rig_that_sends_nothing_authentic_is_stopped_by_the_adapter():
    """Authentic traffic stops entirely (a rig that hangs): FEEDBACK within the timeout."""
    started = []

    def lie(m):
        if isinstance(m, P.State) and m.first > 500:
            started.append(1)
        return None if started else m
    run, err, elapsed, stats, _ = _through(lie, AdapterOptions(feedback_timeout=0.3))
    assert err is not None and err.reason == P.Reason.FEEDBACK
    assert elapsed < 10


def test_the_adapter_reaches_a_rig_at_a_non_local_address_only_with_a_key():
    """No datagram is sent here (a UDP connect sends nothing): 192.0.2.1 is TEST-NET-1."""
    with UdpActuators(SPEC, "192.0.2.1", 47800, key=TEST_KEY) as act:
        assert act.backend == "udp://192.0.2.1:47800"
        assert not P.is_loopback(act.sock.getsockname()[0])
    with pytest.raises(Exception, match="only allowed on loopback"):
        UdpActuators(SPEC, "192.0.2.1", 47800, insecure_loopback=True)
    with pytest.raises(Exception, match="no key"):
        UdpActuators(SPEC, "127.0.0.1", 47800)


@pytest.mark.parametrize("kw,match", [
    (dict(feedback_timeout=1e9), "feedback_timeout must lie in"),
    (dict(feedback_timeout=1e-9), "feedback_timeout must lie in"),
    (dict(stop_ack_timeout=0.0), "stop_ack_timeout must lie in"),
])
def test_adapter_watchdog_timeouts_outside_a_sane_range_are_refused(kw, match):
    with pytest.raises(Exception, match=match):
        AdapterOptions(**kw)


def test_a_full_disk_mid_session_is_a_controlled_stop_that_names_the_log(tmp_path):
    """The rig's log starts failing (ENOSPC) mid-run: the rig stops with reason LOG naming the
    file, is latched (it moved), and serves again after a reset (a new log file)."""
    log = tmp_path / "emu.jsonl"
    long = plan_belt(BeltMoveSpec(q_to=10.0))
    with emulator_thread(SPEC, log=log, options=ROOMY) as emu:
        import threading

        def fill_disk():
            if wait_for(lambda: count_lines(log) > 500, timeout=30):
                full = os.open("/dev/full", os.O_WRONLY)
                os.dup2(full, emu.s.log._fd)
                os.close(full)
        th = threading.Thread(target=fill_disk, daemon=True)
        th.start()
        with adapter(SPEC, emu.address) as act, pytest.raises(RunStopped) as ei:
            run_plan(long, act)
        th.join(10)
        assert ei.value.reason == P.Reason.LOG
        assert str(log) in str(ei.value) and "No space left on device" in str(ei.value)
        assert emu.latch.latched and emu.latch.reason == P.Reason.LOG
        with adapter(SPEC, emu.address) as act:
            act.reset_latch("disk cleaned")
    assert read_log(log).k.size > 500           # what was written before reads back


def test_session_churn_cannot_create_unbounded_log_files(tmp_path):
    """HELLO/BYE churn: at most sessions_per_minute sessions (and log files) a minute; the
    one over is refused with RATE, saying why."""
    log = tmp_path / "emu.jsonl"
    opts = EmulatorOptions(sessions_per_minute=5, supervision_timeout=2.0)
    with emulator_thread(SPEC, log=log, options=opts) as emu:
        refused = None
        for i in range(8):
            c = RawPeer(emu.address, spec=SPEC, session=1000 + i)
            c.hello()
            c.pump(0.05)
            st = c.last_status()
            if st is not None and st.reason == P.Reason.RATE:
                refused = st
            c.send(P.Bye())
            c.pump(0.02)
            c.close()
        files = sorted(tmp_path.glob("emu.jsonl*"))
    assert refused is not None and "sessions in 60 s" in refused.text
    assert len(files) == 5
    assert emu.stats.sessions_refused >= 3
