"""Faults between the adapter and the emulator (all on 127.0.0.1): what must happen.

- dropped, delayed, duplicated, reordered, corrupted datagrams: the run completes and is
  identical to the run without faults (retransmission, RESEND, CRC, sequence numbers);
- the link going dead mid-run: both sides stop safely within their watchdog times;
- the emulator killed mid-run: the adapter stops (stale feedback) and its log is intact;
- the adapter killed mid-run: the emulator stops (link quiet / buffer dry) and both logs read.
Deadlines are generous (noisy shared machine); no speed is asserted.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest

from hw.adapter import AdapterOptions, UdpActuators
from hw.protocol import Reason
from hw.relay import Faults, Relay
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import RunStopped, run_plan
from hw.testing import count_lines, emulator_thread, spawn, spawn_emulator, wait_for
from planners.belt import BeltMoveSpec, plan_belt

SPEC = rig_spec("belt")
PLAN = plan_belt(BeltMoveSpec(q_to=1.0))
LONG = plan_belt(BeltMoveSpec(q_to=10.0))


def _run_via_relay(faults, plan=PLAN, log=None):
    with emulator_thread(SPEC) as emu, Relay(emu.address, faults) as relay:
        with UdpActuators(SPEC, *relay.address) as act:
            run = run_plan(plan, act, log=log)
        return run, relay.stats, act.stats


@pytest.fixture(scope="module")
def baseline():
    run, _, _ = _run_via_relay(Faults())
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
    run, rstats, astats = _run_via_relay(faults, log=tmp_path / "log.jsonl")
    hits = {"drop": rstats.dropped, "delay": rstats.forwarded, "duplicate": rstats.duplicated,
            "reorder": rstats.reordered, "corrupt": rstats.corrupted}[name]
    assert hits > 0, "the fault was injected"
    assert np.array_equal(run.position("belt.motor"), baseline.position("belt.motor"))
    assert np.array_equal(run.position("belt.load"), baseline.position("belt.load"))
    log = _assert_log_intact(tmp_path / "log.jsonl", PLAN)
    assert log.event("end") is not None and len(log.k) == PLAN.n
    if name == "corrupt":
        assert astats["rejected"] > 0 or rstats.corrupted > 0


def test_dead_link_mid_run_stops_both_sides(tmp_path):
    """The relay starts dropping everything mid-run: the emulator stops on its watchdog and
    the adapter on stale feedback (timeout 1 s); the log is intact up to the cut."""
    faults = Faults(drop=1.0)
    log_path = tmp_path / "log.jsonl"
    with emulator_thread(SPEC, realtime=True) as emu, Relay(emu.address, faults) as relay:
        relay.faults_on.clear()
        cut = threading.Thread(target=lambda: wait_for(
            lambda: count_lines(log_path) > 800, timeout=30) and relay.faults_on.set(), daemon=True)
        cut.start()
        t0 = time.monotonic()
        with UdpActuators(SPEC, *relay.address, AdapterOptions(feedback_timeout=1.0)) as act:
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
    proc, port = spawn_emulator("belt", "--realtime", "--max-wall", "60")
    log_path = tmp_path / "log.jsonl"
    killer = threading.Thread(target=lambda: wait_for(
        lambda: count_lines(log_path) > 1000, timeout=30) and proc.send_signal(signal.SIGKILL),
        daemon=True)
    try:
        killer.start()
        t0 = time.monotonic()
        with UdpActuators(SPEC, "127.0.0.1", port, AdapterOptions(feedback_timeout=1.0)) as act:
            with pytest.raises(RunStopped) as ei:
                run_plan(LONG, act, log=log_path)
        elapsed = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert ei.value.reason == Reason.FEEDBACK and "no feedback" in str(ei.value)
    assert elapsed < 30
    log = _assert_log_intact(log_path, LONG)
    assert 1000 <= len(log.k) < LONG.n


def test_adapter_killed_mid_run(tmp_path):
    plan_dir = tmp_path / "plan"
    LONG.save(plan_dir)
    emu_log = tmp_path / "emu.jsonl"
    emu, port = spawn_emulator("belt", "--realtime", "--log", str(emu_log), "--sessions", "1",
                               "--max-wall", "60")
    out = tmp_path / "run"
    adapter = spawn(["-m", "twinrig.commands_hw", "run", "belt", "--plan", str(plan_dir),
                     "--backend", f"udp://127.0.0.1:{port}", "--out", str(out), "--no-record",
                     "--settle", "0"])
    try:
        assert wait_for(lambda: count_lines(emu_log) > 1000, timeout=60), adapter.stderr.read() if adapter.poll() is not None else "no samples"
        adapter.send_signal(signal.SIGKILL)
        adapter.wait(timeout=10)
        emu.wait(timeout=30)  # one session: it ends after the stop and exits
    finally:
        for p in (adapter, emu):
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
