"""The fault-injecting relay in its own process (``python -m hw.relay``), against plain UDP
peers in the test process (127.0.0.1 only).

- it forwards both ways (to the rig, and back to the first address that sent it anything);
- with jitter J every datagram is delayed independently: a burst arrives out of order, none
  is lost, and each arrives no earlier than the delay the relay drew for it (replayed from
  the seed, see ``Relay._enqueue``) and within a generous bound above it; without jitter the
  order is kept;
- ``--drop 1`` delivers nothing; datagrams still held back at the end are counted as pending;
- every bad option exits 2 with one line ``python -m hw.relay: error: ...``; ``--max-wall`` ends it by itself;
  SIGTERM and SIGINT end it with its stats.
Every wait is bounded; no speed is asserted (the bounds are seconds, the measured precision is
a fraction of a millisecond).
"""

from __future__ import annotations

import json
import os
import random
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

from hw.relay import ROOT, spawn_relay, stop_relay

LOCAL = "127.0.0.1"
#: a datagram's payload in these tests: its number and the sender's time.monotonic_ns()
STAMP = struct.Struct("!Iq")
#: generous: the relay and the test share a noisy machine with other tests
SLACK = 0.5


class EchoPeer:
    """A UDP peer on 127.0.0.1 in a thread: records every datagram with its arrival time
    (time.monotonic_ns) and, if ``echo``, sends it back to its sender. Bounded by
    ``max_wall`` s."""

    def __init__(self, echo: bool = True, max_wall: float = 60.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind((LOCAL, 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.echo = echo
        self.received: list[tuple[bytes, int]] = []
        self._stop = threading.Event()
        self._t_end = time.monotonic() + max_wall
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        while not self._stop.is_set() and time.monotonic() < self._t_end:
            r, _, _ = select.select([self.sock], [], [], 0.05)
            while r:
                try:
                    data, addr = self.sock.recvfrom(65536)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                self.received.append((data, time.monotonic_ns()))
                if self.echo:
                    self.sock.sendto(data, addr)

    def __enter__(self) -> "EchoPeer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.sock.close()


def _client() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind((LOCAL, 0))
    return s


def _recv_all(sock: socket.socket, n: int, timeout: float) -> list[bytes]:
    """Up to ``n`` datagrams, waiting at most ``timeout`` s in all."""
    out: list[bytes] = []
    t_end = time.monotonic() + timeout
    while len(out) < n:
        left = t_end - time.monotonic()
        if left <= 0:
            break
        r, _, _ = select.select([sock], [], [], left)
        if r:
            out.append(sock.recv(65536))
    return out


def _wait_until(cond, timeout: float) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.01)
    return bool(cond())


@pytest.fixture
def relay_for():
    """``relay_for(peer_address, *options)`` spawns a relay process; all are stopped (and
    their stats read) at the end whatever happened."""
    procs: list[subprocess.Popen] = []

    def start(to, *args):
        proc, addr = spawn_relay(to, *args)
        procs.append(proc)
        return proc, addr

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=10.0)


def test_forwards_both_ways_and_only_to_the_first_sender(relay_for):
    with EchoPeer() as peer:
        proc, addr = relay_for(peer.address)
        assert addr[0] == LOCAL and addr[1] > 0
        a, other = _client(), _client()
        try:
            sent = [b"ping %d" % i for i in range(20)]
            for d in sent:
                a.sendto(d, addr)
            back = _recv_all(a, len(sent), timeout=10.0)
            assert sorted(back) == sorted(sent)
            assert sorted(d for d, _ in peer.received) == sorted(sent)
            # a second address is not the adapter: ignored, nothing reaches the rig
            other.sendto(b"intruder", addr)
            a.sendto(b"last", addr)
            assert _recv_all(a, 1, timeout=10.0) == [b"last"]
        finally:
            a.close()
            other.close()
        stats = stop_relay(proc)
    assert b"intruder" not in [d for d, _ in peer.received]
    assert stats["per_direction"] == {"to_rig": 21, "to_adapter": 21}
    assert stats["forwarded"] == 42 and stats["ignored"] == 1
    assert stats["dropped"] == 0 and stats["pending"] == 0 and stats["ended"] == "signal"


def _drawn_jitter(seed: int, jitter: float, n: int) -> list[float]:
    """The jitter the relay draws for its first ``n`` datagrams (no drop, corrupt, reorder
    or duplicate probability, jitter > 0): five draws per datagram, the third is jitter."""
    r = random.Random(seed)
    out = []
    for _ in range(n):
        r.random(), r.random()
        out.append(r.random() * jitter)
        r.random(), r.random()
    return out


def _overtaken(order: list[int]) -> int:
    """How many arrive after a datagram with a higher number."""
    top, n = -1, 0
    for k in order:
        if k < top:
            n += 1
        top = max(top, k)
    return n


@pytest.mark.parametrize("jitter", [0.0, 0.0003, 0.004])
def test_jitter_reorders_a_burst_without_loss(relay_for, jitter):
    n, seed = 500, 7
    with EchoPeer() as peer:
        proc, addr = relay_for(peer.address, "--jitter", str(jitter), "--directions", "to_rig",
                               "--seed", str(seed))
        c = _client()
        try:
            t_sent = []
            for k in range(n):
                t = time.monotonic_ns()
                c.sendto(STAMP.pack(k, t), addr)
                t_sent.append(t)
            echoes = _recv_all(c, n, timeout=20.0)
        finally:
            c.close()
        stats = stop_relay(proc)
    got = [(STAMP.unpack(d)[0], t) for d, t in peer.received]
    order = [k for k, _ in got]
    assert sorted(order) == list(range(n)), "every datagram arrives exactly once"
    assert sorted(STAMP.unpack(d)[0] for d in echoes) == list(range(n)), "and comes back"
    assert stats["forwarded"] == 2 * n and stats["dropped"] == 0 and stats["pending"] == 0
    if jitter == 0.0:
        assert order == list(range(n)), "without jitter the relay keeps the order"
        return
    assert _overtaken(order) >= 0.02 * n, f"only {_overtaken(order)} of {n} overtaken"
    drawn = _drawn_jitter(seed, jitter, n)
    for k, t_arr in got:
        delay = (t_arr - t_sent[k]) * 1e-9
        assert delay >= drawn[k] - 1e-6, (
            f"datagram {k} arrived after {delay * 1e3:.3f} ms, before its drawn "
            f"{drawn[k] * 1e3:.3f} ms")
        assert delay <= jitter + SLACK, f"datagram {k} took {delay:.3f} s"


def test_fixed_delay_is_a_lower_bound_and_held_datagrams_are_pending(relay_for):
    with EchoPeer(echo=False) as peer:
        proc, addr = relay_for(peer.address, "--delay", "0.05")
        c = _client()
        try:
            t0 = time.monotonic_ns()
            c.sendto(STAMP.pack(0, t0), addr)
            assert _wait_until(lambda: len(peer.received) == 1, timeout=10.0)
        finally:
            c.close()
        stats = stop_relay(proc)
    assert (peer.received[0][1] - t0) * 1e-9 >= 0.05
    assert stats["forwarded"] == 1 and stats["pending"] == 0
    with EchoPeer(echo=False) as peer:
        proc, addr = relay_for(peer.address, "--delay", "5")
        c = _client()
        try:
            for k in range(3):
                c.sendto(STAMP.pack(k, 0), addr)
            assert not _wait_until(lambda: len(peer.received) > 0, timeout=0.3)
        finally:
            c.close()
        stats = stop_relay(proc)
    assert peer.received == []
    assert stats["per_direction"]["to_rig"] == 3, "all three reached the relay"
    assert stats["pending"] == 3 and stats["forwarded"] == 0


@pytest.mark.parametrize("directions, to_rig, back", [("both", 0, 0), ("to_adapter", 30, 0)])
def test_drop_everything(relay_for, directions, to_rig, back):
    with EchoPeer() as peer:
        proc, addr = relay_for(peer.address, "--drop", "1", "--directions", directions)
        c = _client()
        try:
            for k in range(30):
                c.sendto(STAMP.pack(k, 0), addr)
            echoes = _recv_all(c, 1, timeout=1.0)
        finally:
            c.close()
        if to_rig:
            assert _wait_until(lambda: len(peer.received) == to_rig, timeout=10.0)
        stats = stop_relay(proc)
    assert len(peer.received) == to_rig and len(echoes) == back
    assert stats["dropped"] == 30 and stats["forwarded"] == to_rig


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "hw.relay", *args], cwd=str(ROOT), env=env,
                          capture_output=True, text=True, timeout=60.0)


@pytest.fixture(scope="module")
def busy_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOCAL, 0))
    yield s.getsockname()[1]
    s.close()


@pytest.mark.parametrize("args, message", [
    ([], "the following arguments are required: --to"),
    (["--to", "127.0.0.1"], "--to must be HOST:PORT, got '127.0.0.1'"),
    (["--to", "127.0.0.1:0"], "--to port must be a whole number in 1–65535, got '0'"),
    (["--to", "10.1.2.3:5"], "--to 10.1.2.3:5 is not a loopback address"),
    (["--host", "0.0.0.0"], "--host 0.0.0.0 is not a loopback address"),
    (["--port", "70000"], "--port must be a whole number in 0–65535"),
    (["--port", "BUSY"], "cannot relay from 127.0.0.1:"),
    (["--jitter", "-0.001"], "--jitter must lie in [0, 10] s, got -0.001"),
    (["--jitter", "nan"], "--jitter must be finite (s), got nan"),
    (["--delay", "abc"], "--delay must be a number s, got 'abc'"),
    (["--reorder-delay", "11"], "--reorder-delay must lie in [0, 10] s, got 11"),
    (["--drop", "1.5"], "--drop must lie in [0, 1], got 1.5"),
    (["--duplicate", "-1"], "--duplicate must lie in [0, 1], got -1"),
    (["--reorder", "2"], "--reorder must lie in [0, 1], got 2"),
    (["--corrupt", "x"], "--corrupt must be a number"),
    (["--burst-drop", "1.5"], "--burst-drop must be a whole number >= 0 (datagrams), got '1.5'"),
    (["--directions", "up"], "--directions must be 'both', 'to_rig' or 'to_adapter', got 'up'"),
    (["--seed", "-1"], "--seed must be a whole number >= 0, got '-1'"),
    (["--max-wall", "0"], "--max-wall must lie in (0, 86400] s, got 0"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
])
def test_bad_options_exit_2_with_one_line(args, message, busy_port):
    args = [str(busy_port) if a == "BUSY" else a for a in args]
    if args and args[0] != "--to":
        args = ["--to", f"{LOCAL}:9", *args]
    r = _run_cli(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("python -m hw.relay: error: "), r.stderr
    assert message in lines[0]
    assert r.stdout == "", "nothing was relayed"


def test_remote_bind_only_when_allowed():
    r = _run_cli("--to", f"{LOCAL}:9", "--host", "0.0.0.0", "--allow-remote", "--max-wall", "0.2")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("relaying on 0.0.0.0:")


def test_max_wall_ends_it_by_itself():
    with EchoPeer() as peer:
        t0 = time.monotonic()
        proc, _ = spawn_relay(peer.address, "--max-wall", "0.5")
        try:
            rc = proc.wait(timeout=30.0)
        finally:
            if proc.poll() is None:
                proc.kill()
        elapsed = time.monotonic() - t0
        stats = stop_relay(proc)
    assert rc == 0 and stats["ended"] == "max_wall"
    assert elapsed >= 0.5


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_it_with_its_stats(sig):
    with EchoPeer() as peer:
        proc, _ = spawn_relay(peer.address)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30.0)
    assert proc.returncode == 0, err
    line = out.decode().splitlines()[-1]
    assert line.startswith("stats ")
    assert json.loads(line[len("stats "):])["ended"] == "signal"
