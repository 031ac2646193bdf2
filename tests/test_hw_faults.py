"""Faults between the adapter and the emulator (all on 127.0.0.1): what must happen.

- dropped, delayed, duplicated, reordered, corrupted datagrams: the run completes and is
  identical to the run without faults (retransmission, RESEND, CRC, sequence numbers);
- the link going dead mid-run: both sides stop safely within their watchdog times;
- the emulator killed mid-run: the adapter stops (stale feedback) and its log is intact;
- the adapter killed mid-run: the emulator stops (link quiet / buffer dry) and both logs read;
- adapter-side safety end to end: a sequence gap in the feedback, a measured position-limit
  excursion and a following-error excursion each stop the run from the adapter, with the
  reason in the RunStopped message, the log intact and the rig told to stop.
Deadlines are generous (noisy shared machine); no speed is asserted.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest

from hw.adapter import AdapterOptions
from hw.protocol import Reason
from hw.relay import Faults, Relay
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import RunStopped, run_plan
from hw.emulator import EmulatorOptions
from hw.testing import (adapter, count_lines, emulator_thread, offset_feedback, spawn,
                        spawn_emulator, wait_for)
from planners.belt import BeltMoveSpec, plan_belt

SPEC = rig_spec("belt")
PLAN = plan_belt(BeltMoveSpec(q_to=1.0))
LONG = plan_belt(BeltMoveSpec(q_to=10.0))
#: In-process rigs share the GIL with the adapter: give the watchdogs not under test room.
ROOMY = EmulatorOptions(supervision_timeout=0.5, max_lateness=1.0)


def _run_via_relay(faults, plan=PLAN, log=None):
    with emulator_thread(SPEC, options=ROOMY) as emu, Relay(emu.address, faults) as relay:
        with adapter(SPEC, relay.address) as act:
            run = run_plan(plan, act, log=log)
        return run, relay.stats, act.stats, emu.stats


@pytest.fixture(scope="module")
def baseline():
    run, _, _, _ = _run_via_relay(Faults())
    return run


def _assert_log_intact(path, plan, upto=None):
    log = read_log(path)
    assert log.header["rig"] == "belt" and log.header["joints"] == ["belt.motor"]
    n = len(log.k) if upto is None else upto
    k = log.k[:n]
    assert np.array_equal(k, np.arange(k.size)), "samples logged in order, none missing"
    plan_u = plan["belt.motor"]
    inplan = k < plan_u.size
    assert np.array_equal(log.cmd[:n, 0][inplan], plan_u[k[inplan]])
    return log


@pytest.mark.parametrize("name, faults", [
    ("drop", Faults(drop=0.15, seed=3)),
    ("delay", Faults(delay=0.004, jitter=0.004, seed=4)),
    ("duplicate", Faults(duplicate=0.4, seed=5)),
    ("reorder", Faults(reorder=0.3, reorder_delay=0.004, seed=6)),
    ("corrupt", Faults(corrupt=0.15, seed=7)),
])
def test_run_completes_identically_through_faults(name, faults, baseline, tmp_path):
    run, rstats, astats, estats = _run_via_relay(faults, log=tmp_path / "log.jsonl")
    hits = {"drop": rstats.dropped, "delay": rstats.forwarded, "duplicate": rstats.duplicated,
            "reorder": rstats.reordered, "corrupt": rstats.corrupted}[name]
    assert hits > 0, "the fault was injected"
    assert np.array_equal(run.position("belt.motor"), baseline.position("belt.motor"))
    assert np.array_equal(run.position("belt.load"), baseline.position("belt.load"))
    log = _assert_log_intact(tmp_path / "log.jsonl", PLAN)
    assert log.event("end") is not None and len(log.k) == PLAN.n
    if name == "corrupt":
        # corrupted datagrams were rejected (framing or tag) on the side they reached, and
        # nothing else
        # was (the relay is the only source of bad datagrams here); a datagram corrupted at
        # the very end may still be in flight when the run is over, hence <= not ==
        to_adapter = rstats.corrupted_by_direction["to_adapter"]
        to_rig = rstats.corrupted_by_direction["to_rig"]
        assert to_adapter > 0 and to_rig > 0
        a_rej = astats["rejected"] + astats["rejected_auth"]
        e_rej = estats.rejected_decode + estats.rejected_auth
        assert 0 < a_rej <= to_adapter
        assert 0 < e_rej <= to_rig
        assert a_rej + e_rej >= 0.5 * rstats.corrupted


def test_dead_link_mid_run_stops_both_sides(tmp_path):
    """The relay starts dropping everything mid-run: the emulator stops on its watchdog and
    the adapter on stale feedback (timeout 1 s); the log is intact up to the cut."""
    faults = Faults(drop=1.0)
    log_path = tmp_path / "log.jsonl"
    with emulator_thread(SPEC, realtime=True, options=ROOMY) as emu, \
            Relay(emu.address, faults) as relay:
        relay.faults_on.clear()
        cut = threading.Thread(target=lambda: wait_for(
            lambda: count_lines(log_path) > 800, timeout=30) and relay.faults_on.set(), daemon=True)
        cut.start()
        t0 = time.monotonic()
        with adapter(SPEC, relay.address, AdapterOptions(feedback_timeout=1.0)) as act:
            with pytest.raises(RunStopped) as ei:
                run_plan(LONG, act, log=log_path)
        elapsed = time.monotonic() - t0
        assert wait_for(lambda: emu.stats.stops, timeout=10)
    assert ei.value.reason in (Reason.FEEDBACK, Reason.SEQUENCE_GAP)
    assert emu.stats.stops[0][0] in ("LINK_QUIET", "BUFFER_DRY")
    assert elapsed < 30
    log = _assert_log_intact(log_path, LONG)
    assert 800 <= len(log.k) < LONG.n
    assert log.event("stop")["reason"] == ei.value.reason.name


def test_emulator_killed_mid_run(tmp_path):
    proc, port = spawn_emulator("belt", "--realtime", "--max-wall", "60", "--max-lateness", "1")
    log_path = tmp_path / "log.jsonl"
    killer = threading.Thread(target=lambda: wait_for(
        lambda: count_lines(log_path) > 1000, timeout=30) and proc.send_signal(signal.SIGKILL),
        daemon=True)
    try:
        killer.start()
        t0 = time.monotonic()
        with adapter(SPEC, ("127.0.0.1", port), AdapterOptions(feedback_timeout=1.0),
                     insecure=True) as act:
            with pytest.raises(RunStopped) as ei:
                run_plan(LONG, act, log=log_path)
        elapsed = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert ei.value.reason == Reason.FEEDBACK and "feedback" in str(ei.value)
    assert elapsed < 30
    log = _assert_log_intact(log_path, LONG)
    assert 1000 <= len(log.k) < LONG.n


def test_adapter_killed_mid_run(tmp_path):
    plan_dir = tmp_path / "plan"
    LONG.save(plan_dir)
    emu_log = tmp_path / "emu.jsonl"
    emu, port = spawn_emulator("belt", "--realtime", "--log", str(emu_log), "--sessions", "1",
                               "--max-wall", "60", "--max-lateness", "1")
    out = tmp_path / "run"
    adp = spawn(["-m", "twinrig.commands_hw", "run", "belt", "--plan", str(plan_dir),
                 "--backend", f"udp://127.0.0.1:{port}", "--out", str(out), "--no-record",
                 "--settle", "0", "--insecure-loopback"])
    try:
        assert wait_for(lambda: count_lines(emu_log) > 1000, timeout=60), \
            adp.stderr.read() if adp.poll() is not None else "no samples"
        adp.send_signal(signal.SIGKILL)
        adp.wait(timeout=10)
        emu.wait(timeout=30)  # one session: it ends after the stop and exits
    finally:
        for p in (adp, emu):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    elog = read_log(emu_log)
    stop = elog.event("stop")
    assert stop is not None and stop["reason"] in ("LINK_QUIET", "BUFFER_DRY")
    assert elog.event("end") is not None
    played = elog.k[[s == "RUNNING" for s in elog.state]]
    assert np.array_equal(played, np.arange(played.size)) and played.size < LONG.n
    assert np.array_equal(elog.cmd[:played.size, 0], LONG["belt.motor"][:played.size])
    # the adapter's own log reads up to the kill
    alog = _assert_log_intact(out / "run.log.jsonl", LONG)
    assert alog.event("end") is None and len(alog.k) > 0


# ---------------------------------------------------------------- adapter-side safety, e2e
#: The emulator buffers at most this many set-points ahead (unpaced, it cannot run far
#: ahead of what the adapter has checked, so the adapter's stop finds it still running).
SMALL_BUFFER = EmulatorOptions(capacity=256, supervision_timeout=0.5)
#: Sample from which the test double's sensor fault shows (LONG has 5226 samples).
FAULT_AT = 2000


def _adapter_stops(tmp_path, faults=None, tamper=None, spec=SPEC):
    """Run LONG through the relay until the adapter stops it; returns what the test checks."""
    log_path, emu_log = tmp_path / "log.jsonl", tmp_path / "emu.jsonl"
    with emulator_thread(SPEC, options=SMALL_BUFFER, log=emu_log, insecure=True) as emu, \
            Relay(emu.address, faults, tamper=tamper) as relay:
        with adapter(spec, relay.address, AdapterOptions(feedback_timeout=5.0),
                     insecure=True) as act:
            with pytest.raises(RunStopped) as ei:
                run_plan(LONG, act, log=log_path)
            t_stopped = time.monotonic()
        assert wait_for(lambda: emu.stats.stops, timeout=10), "the rig was told to stop"
        stops = list(emu.stats.stops)
    return ei.value, t_stopped, relay.stats, stops, read_log(log_path), read_log(emu_log)


def _assert_adapter_stop(err, stops, log, elog, reason):
    assert err.reason == reason and reason.name in str(err)
    assert err.received < LONG.n
    # the adapter logged every sample it got, in order, then the stop with its reason
    assert np.array_equal(log.k, np.arange(log.k.size)) and 0 < log.k.size < LONG.n
    played = np.isfinite(log.cmd[:, 0])           # after the stop: the rig's ramp, no command
    n = int(played.sum())
    assert played[:n].all() and n >= err.received - 1
    assert np.array_equal(log.cmd[:n, 0], LONG["belt.motor"][:n])
    ev = log.event("stop")
    assert ev["reason"] == reason.name and ev["text"] == err.status.text
    assert log.event("end") is None
    # the rig was told to stop by the adapter, with the adapter's reason, before its end
    assert stops[0] == ("REQUESTED", f"adapter: {err.status.text}"[:480])
    assert elog.event("stop")["reason"] == "REQUESTED" and elog.event("done") is None
    return ev


def test_sequence_gap_in_feedback_stops_the_run_from_the_adapter(tmp_path):
    """40 datagrams from the rig lost in a row (the relay's burst, > max_seq_gap = 16)."""
    faults = Faults(burst_drop=40, burst_after=30, directions="to_adapter")
    err, t_stopped, rstats, stops, log, elog = _adapter_stops(tmp_path, faults=faults)
    assert rstats.burst_dropped == 40
    _assert_adapter_stop(err, stops, log, elog, Reason.SEQUENCE_GAP)
    assert "40 datagrams from the rig lost in a row (more than 16" in str(err)
    assert t_stopped - rstats.burst_at < 10.0


@pytest.mark.parametrize("what, offset, rule", [
    ("position", 200.0, "position must lie in [-100, 100] rad"),
    ("following error", -5.5, "|measured − commanded position| must be <= 5 rad"),
])
def test_measured_excursion_stops_the_run_from_the_adapter(what, offset, rule, tmp_path):
    """From sample FAULT_AT on the adapter reads the motor encoder ``offset`` rad off (a
    sensor fault the emulated rig does not see): +200 rad leaves the ±100 rad range; −5.5 rad
    is a following error beyond 5 rad (the motor already lags the leading compensated command
    while it moves forward, and 0 − 5.5 > −100 stays within the range)."""
    err, t_stopped, rstats, stops, log, elog = _adapter_stops(
        tmp_path, tamper=offset_feedback(0, offset, FAULT_AT))
    assert rstats.tampered > 0
    _assert_adapter_stop(err, stops, log, elog, Reason.LIMIT)
    msg = str(err)
    assert f"joint 'belt.motor' at sample {FAULT_AT} " in msg and f"{what} " in msg and rule in msg
    assert log.k[-1] >= FAULT_AT
    assert abs(log.meas[FAULT_AT, 0] - LONG["belt.motor"][FAULT_AT]) > 5   # logged as read
    assert t_stopped - rstats.first_tampered_at < 10.0


def test_real_following_error_beyond_a_tighter_adapter_limit_stops_the_run(tmp_path):
    """No double: the adapter's rig description allows 0.5 rad of following error, the
    emulated rig 5 rad; the compensated belt command leads the motor by about 2 rad, so the
    adapter (only) sees a real excursion and stops the run."""
    from hw.rigs import belt_rig
    tight = belt_rig(following_error=0.5)
    err, t_stopped, rstats, stops, log, elog = _adapter_stops(tmp_path, spec=tight)
    _assert_adapter_stop(err, stops, log, elog, Reason.LIMIT)
    k = int(str(err).split("at sample ")[1].split()[0])
    e = log.meas[k, 0] - LONG["belt.motor"][k]
    assert abs(e) > 0.5 and np.all(np.abs(log.meas[:k, 0] - LONG["belt.motor"][:k]) <= 0.5)
    assert "following error" in str(err) and "<= 0.5 rad" in str(err)
