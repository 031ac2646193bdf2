"""Timing behaviour with the parties in separate processes (one process hides jitter and
reordering): the emulator, the relay and the adapter each in their own.

- jitter of 0.3 ms and 4 ms between the processes (so datagrams overtake each other): the
  run completes identically to the run without the relay;
- the adapter frozen (SIGSTOP) mid-run: the realtime rig stops at its supervision timeout,
  whatever its buffer holds, and plays no more than that much of it;
- the rig frozen while the adapter stops the run: the STOP is repeated until acknowledged,
  and the rig, on waking, plays nothing more of the plan;
- a plan started away from where the rig stands is refused by the adapter, in another
  process from the rig; `--approach` moves it there first.

Deadlines are generous (shared, noisy machines); the figures belong to bench/bench_hw.py.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from hw.adapter import AdapterOptions
from hw.relay import spawn_relay, stop_relay
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import RunStopped, run_plan
from hw.testing import (adapter, count_lines, spawn, spawn_emulator, wait_for,
                        write_test_key)
from planners.belt import BeltMoveSpec, plan_belt

SPEC = rig_spec("belt")
PLAN = plan_belt(BeltMoveSpec(q_to=2.0))


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGCONT)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except Exception:
            proc.kill()
            proc.wait(timeout=10)


def _run_through(tmp_path, jitter: float | None):
    """PLAN, unpaced, through an emulator process (and a relay process adding ``jitter``)."""
    key = write_test_key(tmp_path)
    emu, port = spawn_emulator("belt", "--max-wall", "120", key_file=key)
    relay = None
    try:
        addr = ("127.0.0.1", port)
        if jitter is not None:
            relay, addr = spawn_relay(addr, "--jitter", str(jitter), "--seed", "11",
                                      "--max-wall", "120")
        with adapter(SPEC, addr) as act:
            run = run_plan(PLAN, act)
            stats = dict(act.stats)
        rstats = stop_relay(relay) if relay is not None else None
        relay = None
    finally:
        if relay is not None:
            stop_relay(relay)
        _stop(emu)
    return run, stats, rstats


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    run, _, _ = _run_through(tmp_path_factory.mktemp("base"), None)
    return run


@pytest.mark.parametrize("jitter", [0.0003, 0.004])
def test_jitter_and_reordering_between_processes_give_an_identical_run(jitter, baseline,
                                                                       tmp_path):
    run, astats, rstats = _run_through(tmp_path, jitter)
    assert rstats["forwarded"] > 0
    assert astats["reordered"] > 0, "datagrams from the rig overtook each other"
    assert np.array_equal(run.position("belt.motor"), baseline.position("belt.motor"))
    assert np.array_equal(run.position("belt.load"), baseline.position("belt.load"))
    assert run.n == PLAN.n


def test_a_frozen_adapter_is_stopped_by_the_rigs_supervision(tmp_path):
    """Realtime rig at the gantry's 2 ms with half a second of set-points buffered: the
    adapter process is frozen mid-run; the rig stops about 0.1 s later (LINK_QUIET), not
    after its buffer, and plays at most that long of it."""
    from hw.approach import plan_approach
    spec = rig_spec("gantry")
    mid = np.array([0.5 * (lim.lower + lim.upper) for lim in spec.limits])
    plan = plan_approach(spec, mid, mid + np.array([0.1, 0.08, -0.1, -0.08]), fraction=0.05)
    plan.save(tmp_path / "plan")
    key = write_test_key(tmp_path)
    emu_log = tmp_path / "emu.jsonl"
    emu, port = spawn_emulator("gantry", "--realtime", "--log", str(emu_log),
                               "--supervision-timeout", "0.1", "--max-lateness", "1",
                               "--initial", str(tmp_path / "plan"), "--max-wall", "120",
                               key_file=key)
    adp = spawn(["-m", "twinrig.commands_hw", "run", "gantry", "--plan", str(tmp_path / "plan"),
                 "--backend", f"udp://127.0.0.1:{port}", "--out", str(tmp_path / "run"),
                 "--no-record", "--key", str(key)])
    try:
        assert wait_for(lambda: count_lines(emu_log) > 300, timeout=60), \
            adp.stderr.read() if adp.poll() is not None else "no samples"
        t_freeze = time.time()
        adp.send_signal(signal.SIGSTOP)
        assert wait_for(lambda: '"stop"' in emu_log.read_text(), timeout=10)
        time.sleep(0.3)
    finally:
        _stop(adp)
        _stop(emu)
    log = read_log(emu_log)
    stop = log.event("stop")
    assert stop["reason"] == "LINK_QUIET" and "supervision timeout 0.1 s" in stop["text"]
    latency = stop["wall"] - t_freeze
    assert 0.05 < latency < 2.0          # 0.1 s nominal; the figure is in bench_hw.py
    running = np.array([s == "RUNNING" for s in log.state])
    played_after = int(running[log.k >= stop["sample"]].sum())
    assert played_after == 0
    assert stop["sample"] < plan.n
    latched = log.event("latched")
    assert latched is not None and latched["reason"] == "LINK_QUIET"


def test_a_stop_sent_while_the_rig_is_frozen_is_repeated_and_nothing_more_is_played(tmp_path):
    """The realtime rig process is frozen for 1.5 s mid-run; the adapter's feedback watchdog
    (0.3 s) stops the run and repeats its STOP until acknowledged. On waking, the rig reads
    the STOPs that queued up (or sees how late it is) and plays no further sample of the
    plan."""
    key = write_test_key(tmp_path)
    emu_log = tmp_path / "emu.jsonl"
    long = plan_belt(BeltMoveSpec(q_to=20.0))
    emu, port = spawn_emulator("belt", "--realtime", "--log", str(emu_log), "--max-wall", "120",
                               "--supervision-timeout", "2", "--max-lateness", "1",
                               key_file=key)
    import threading
    state = {}

    def freeze():
        if wait_for(lambda: count_lines(emu_log) > 2000, timeout=60):
            emu.send_signal(signal.SIGSTOP)
            state["frozen_at"] = time.time()
            time.sleep(1.5)
            state["woke_at"] = time.time()
            emu.send_signal(signal.SIGCONT)
    th = threading.Thread(target=freeze, daemon=True)
    try:
        th.start()
        with adapter(SPEC, ("127.0.0.1", port),
                     AdapterOptions(feedback_timeout=0.3, stop_ack_timeout=5.0)) as act:
            with pytest.raises(RunStopped) as ei:
                run_plan(long, act)
            repeats = act.stats["stop_repeats"]
        th.join(10)
        assert wait_for(lambda: '"stop"' in emu_log.read_text(), timeout=10)
        time.sleep(0.2)
    finally:
        _stop(emu)
    assert ei.value.reason.name == "FEEDBACK"
    assert repeats >= 3, "the STOP was repeated while the rig did not answer"
    log = read_log(emu_log)
    stop = log.event("stop")
    assert stop["reason"] in ("REQUESTED", "OVERRUN")
    running = np.array([s == "RUNNING" for s in log.state])
    assert int(running[log.k >= stop["sample"]].sum()) == 0
    assert stop["wall"] >= state["woke_at"] - 0.05


def test_a_plan_away_from_the_rig_is_refused_across_processes_and_approach_fixes_it(tmp_path):
    from twinrig.commands_hw import main
    key = write_test_key(tmp_path)
    plan_belt(BeltMoveSpec(q_to=1.0)).save(tmp_path / "a")
    emu, port = spawn_emulator("belt", "--max-wall", "120", key_file=key)
    url = f"udp://127.0.0.1:{port}"
    try:
        common = ["run", "belt", "--backend", url, "--key", str(key), "--no-record"]
        assert main([*common, "--plan", str(tmp_path / "a"), "--out", str(tmp_path / "r1")]) == 0
        # the rig now stands at 1 rad: the same plan (from 0) is refused, nothing moves
        assert main([*common, "--plan", str(tmp_path / "a"), "--out", str(tmp_path / "r2")]) == 2
        assert main([*common, "--plan", str(tmp_path / "a"), "--out", str(tmp_path / "r3"),
                     "--approach", "--yes"]) == 0
    finally:
        _stop(emu)
    a = read_log(tmp_path / "r3" / "approach" / "run.log.jsonl")
    assert abs(a.cmd[0, 0] - plan_belt(BeltMoveSpec(q_to=1.0))["belt.motor"][-1]) < 1e-12
    assert a.cmd[-1, 0] == 0.0
    assert not (tmp_path / "r2" / "run.csv").exists()


FLOOD = """
import signal, socket, sys, time
stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
addr = ("127.0.0.1", int(sys.argv[1]))
junk = bytes.fromhex(sys.argv[2])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t_end = time.monotonic() + float(sys.argv[3])
n = 0
while time.monotonic() < t_end and not stop:
    for _ in range(500):
        try:
            s.sendto(junk, addr)
            n += 1
        except OSError:
            pass
print(n, flush=True)
"""


@pytest.mark.parametrize("junk", ["garbage", "hello"])
def test_a_flood_from_another_process_costs_the_run_nothing(junk, tmp_path):
    """Another local process floods the rig's port as fast as it can (garbage, or authentic
    HELLOs replayed from a capture) while a session runs: the peer's datagrams queue on the
    session's own socket, so the run completes and is identical to the run without it."""
    from hw import protocol as P
    from hw.testing import RawPeer
    import sys
    key = write_test_key(tmp_path)
    emu, port = spawn_emulator("belt", "--max-wall", "120", key_file=key)
    try:
        with adapter(SPEC, ("127.0.0.1", port)) as act:
            ref = run_plan(PLAN, act)
        back = plan_belt(BeltMoveSpec(q_from=float(PLAN["belt.motor"][-1]), q_to=0.0))
        with adapter(SPEC, ("127.0.0.1", port)) as act:
            run_plan(back, act)
        data = (b"\x00garbage" * 20 if junk == "garbage" else
                RawPeer(("127.0.0.1", port), spec=SPEC).datagram(
                    P.Hello("belt", 1, 2, P.period_ns(SPEC.period), b"\x07" * 16)))
        import subprocess
        flood = subprocess.Popen([sys.executable, "-c", FLOOD, str(port), data.hex(), "30"],
                                 stdout=subprocess.PIPE, text=True)
        try:
            # the session is made first: connecting through a flood is a denial of service
            # no userspace rig can fully prevent (the kernel drops what its queue cannot
            # hold); once in session, the peer's datagrams queue on a socket of their own
            with adapter(SPEC, ("127.0.0.1", port)) as act:
                act.configure()
                time.sleep(0.5)
                run = run_plan(PLAN, act)
        finally:
            flood.terminate()
            sent = int(flood.communicate(timeout=10)[0] or 0)
    finally:
        _stop(emu)
    assert sent > 10_000, "the flood really ran"
    assert run.n == PLAN.n
    pulse = 1.0 / SPEC.encoder("belt.motor").counts_per_unit
    assert np.abs(run.position("belt.motor") - ref.position("belt.motor")).max() <= pulse


HOSTILE = """
import signal, socket, sys, time
stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
addr = ("127.0.0.1", int(sys.argv[1]))
grams = [bytes.fromhex(h) for h in sys.argv[2:4]]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t_end = time.monotonic() + float(sys.argv[4])
n = 0
while time.monotonic() < t_end and not stop:
    for g in grams:
        s.sendto(g, addr)
        n += 1
    time.sleep(0.001)
print(n, flush=True)
"""


def test_all_at_once_rig_elsewhere_jitter_and_a_hostile_peer_in_separate_processes(tmp_path):
    """The rig (its own process) stands at 0.5 rad; the adapter reaches it through a relay
    process adding 4 ms of jitter (datagrams overtake each other); a third process sends the
    rig forged HELLOs and STOPs (wrong key) about 2 000 a second all along (a flood that fills
    the port's queue is a denial of service, tested on its own above). The plan from 0 is
    refused with nothing played; with --approach the rig is moved to 0 first and the plan
    runs to its end."""
    import subprocess
    import sys
    from hw import protocol as P
    from hw.testing import RawPeer
    from twinrig.commands_hw import main
    key = write_test_key(tmp_path)
    plan = plan_belt(BeltMoveSpec(q_to=1.0))
    plan.save(tmp_path / "plan")
    emu_log = tmp_path / "emu.jsonl"
    emu, port = spawn_emulator("belt", "--initial", "0.5", "--log", str(emu_log),
                               "--max-wall", "120", key_file=key)
    forger = RawPeer(("127.0.0.1", port), key=b"\x09" * 32, spec=SPEC, session=4242)
    forged = forger.datagram(P.Hello("belt", 1, 2, P.period_ns(SPEC.period), b"\x01" * 16))
    forger.skey = b"\x08" * 32
    stop = forger.datagram(P.Stop(P.Reason.REQUESTED, "forged"))
    hostile = subprocess.Popen([sys.executable, "-c", HOSTILE, str(port), forged.hex(),
                                stop.hex(), "60"], stdout=subprocess.PIPE, text=True)

    def run(out: str, *extra: str) -> tuple[int, dict]:
        # a relay per adapter: it answers the first address that sent it anything
        relay, raddr = spawn_relay(("127.0.0.1", port), "--jitter", "0.004", "--seed", "3",
                                   "--max-wall", "120")
        try:
            rc = main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend",
                       f"udp://{raddr[0]}:{raddr[1]}", "--key", str(key), "--no-record",
                       "--out", str(tmp_path / out), *extra])
        finally:
            stats = stop_relay(relay)
        return rc, stats
    try:
        rc, _ = run("refused")
        assert rc == 2
        assert count_lines(emu_log) == 0, "nothing was played"
        rc, stats = run("ok", "--approach", "--yes")
        assert rc == 0
    finally:
        hostile.terminate()
        sent = int(hostile.communicate(timeout=10)[0] or 0)
        forger.close()
        _stop(emu)
    assert stats["forwarded"] > 0 and sent > 1000
    a = read_log(tmp_path / "ok" / "approach" / "run.log.jsonl")
    assert a.cmd[0, 0] == 0.5 and a.cmd[-1, 0] == 0.0
    run_log = read_log(tmp_path / "ok" / "run.log.jsonl")
    assert run_log.event("end") is not None and run_log.event("stop") is None
    assert np.array_equal(run_log.cmd[:plan.n, 0], plan["belt.motor"])
