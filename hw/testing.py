"""Helpers to run an emulator in a thread or a subprocess (tests, benchmarks, rehearsals).

Everything binds 127.0.0.1 and every wait is bounded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from hw import protocol as P
from hw.emulator import Emulator, EmulatorOptions
from hw.rigs import RigSpec

ROOT = Path(__file__).resolve().parent.parent


#: The pre-shared key of the tests (never use a known key on a real rig).
TEST_KEY = bytes(range(32))


def write_test_key(folder: str | Path) -> Path:
    """Write :data:`TEST_KEY` as a key file (mode 0600) in ``folder``; returns its path."""
    p = Path(folder) / "test.key"
    if not p.exists():
        p.write_text(TEST_KEY.hex() + "\n")
    os.chmod(p, 0o600)
    return p


def adapter(spec: RigSpec, address: tuple[str, int], options=None, insecure: bool = False):
    """A :class:`hw.adapter.UdpActuators` for ``address`` with the test key (or none)."""
    from hw.adapter import UdpActuators
    return UdpActuators(spec, *address, options, key=None if insecure else TEST_KEY,
                        insecure_loopback=insecure)


@contextlib.contextmanager
def emulator_thread(spec: RigSpec, realtime: bool = False, options: EmulatorOptions | None = None,
                    log: str | Path | None = None, max_wall: float = 120.0,
                    insecure: bool = False, initial: np.ndarray | None = None,
                    key: bytes | None = None) -> Iterator[Emulator]:
    """An :class:`Emulator` serving on 127.0.0.1 in a daemon thread for the ``with`` body
    (with :data:`TEST_KEY`, or ``key``, or unauthenticated with ``insecure``).

    Without ``options`` the watchdogs get room (supervision 1 s, realtime lateness 1 s): a
    thread shares the GIL with the adapter under test, so on a loaded machine a 0.1 s stall
    is the test's, not the link's. The real defaults are tested with explicit options and
    with the parties in separate processes (tests/test_hw_processes.py)."""
    if options is None:
        options = EmulatorOptions(supervision_timeout=1.0, max_lateness=1.0)
    emu = Emulator(spec, "127.0.0.1", 0, realtime=realtime, options=options, log=log,
                   key=None if insecure else (key or TEST_KEY), insecure_loopback=insecure,
                   initial=initial)
    stop = threading.Event()
    th = threading.Thread(target=emu.serve, kwargs=dict(stop=stop, max_wall=max_wall), daemon=True)
    th.start()
    try:
        yield emu
    finally:
        stop.set()
        th.join(timeout=10.0)


def spawn(args: list[str], **kw) -> subprocess.Popen:
    """``python -m ...`` in the project root with the test interpreter."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen([sys.executable, *args], cwd=str(ROOT), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def spawn_emulator(rig: str, *extra: str, timeout: float = 30.0,
                   key_file: str | Path | None = None) -> tuple[subprocess.Popen, int]:
    """Start ``python -m hw.emulator RIG --port 0 ...`` and return (process, port); with
    ``key_file`` authenticated, else ``--insecure-loopback`` (unless ``extra`` says)."""
    auth = [] if ("--key" in extra or "--insecure-loopback" in extra) else (
        ["--key", str(key_file)] if key_file is not None else ["--insecure-loopback"])
    if "--supervision-timeout" not in extra:   # room on a loaded machine (see emulator_thread)
        auth += ["--supervision-timeout", "1"]
    proc = spawn(["-m", "hw.emulator", rig, "--host", "127.0.0.1", "--port", "0", *auth, *extra])
    assert proc.stdout is not None   # spawn() pipes it
    t_end = time.monotonic() + timeout
    line = ""
    import select as _select
    while time.monotonic() < t_end:
        r, _, _ = _select.select([proc.stdout], [], [], 0.1)
        if r:
            line = proc.stdout.readline()
            if line.startswith("listening on "):
                port = int(line.split()[2].rsplit(":", 1)[1])
                return proc, port
        if proc.poll() is not None:
            break
    proc.kill()
    err = proc.stderr.read() if proc.stderr else ""
    raise RuntimeError(f"emulator did not start: {line!r} {err}")


def wait_for(cond, timeout: float, interval: float = 0.01) -> bool:
    """Poll ``cond()`` until it is true or ``timeout`` s passed; returns the last value."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(interval)
    return bool(cond())


def count_lines(path: str | Path, word: str = '"sample"') -> int:
    p = Path(path)
    if not p.is_file():
        return 0
    with open(p, "rb") as f:
        return sum(1 for line in f if word.encode() in line)


class _Handshake:
    """What a relay's ``tamper`` learns from the handshakes it sees, as the rig itself would:
    the adapter's session and nonce from its HELLO, then the session key from the HELLO_ACK
    that answers it (both checked with the pre-shared key ``psk``)."""

    def __init__(self, psk: bytes) -> None:
        self.psk = psk
        self.session: int | None = None
        self.nonce: bytes | None = None
        self.key: bytes | None = None

    def see(self, h: P.Header, data: bytes) -> None:
        """A HELLO or HELLO_ACK datagram with header ``h``; ProtocolError if not authentic."""
        m = P.decode(data, self.psk).msg
        if isinstance(m, P.Hello):
            self.session, self.nonce = h.session, m.nonce
        elif isinstance(m, P.HelloAck) and self.nonce is not None and m.nonce == self.nonce:
            self.key = P.session_key(self.psk, m.nonce, m.rig_nonce, h.session)


def offset_feedback(channel: int, offset: float, from_sample: int,
                    psk: bytes = b"") -> Callable[[str, bytes], "bytes | None"]:
    """A ``tamper`` for :class:`hw.relay.Relay`: the STATE datagrams to the adapter read
    ``offset`` (rad or m) more on ``channel`` from sample ``from_sample`` on, re-tagged with
    their session and sequence number. A test double of a sensor fault that the rig itself
    does not see, so only the adapter's own checks can catch it. It holds the pre-shared
    key ``psk`` (default: none, an insecure-loopback session) and derives the session key
    from the handshake it sees, as the rig itself would."""
    def shift(m: P.Message) -> P.Message:
        if not isinstance(m, P.State):
            return m
        hit = np.arange(m.first, m.first + m.values.shape[0]) >= from_sample
        if not hit.any():
            return m
        vals = m.values.copy()
        vals[hit, channel] += offset
        return dataclasses.replace(m, values=vals)
    return rewrite_to_adapter(shift, psk)


class RawPeer:
    """A hand-driven adapter that speaks the protocol exactly as a test tells it: the
    handshake with a key (or a wrong one), datagrams with chosen session ids and sequence
    numbers, and a record of every authentic answer. Loopback only, every wait bounded."""

    def __init__(self, addr: tuple[str, int], key: bytes = TEST_KEY, session: int = 1234,
                 spec: RigSpec | None = None) -> None:
        import socket
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.02)
        self.addr, self.psk, self.session, self.seq = addr, key, session, 0
        self.spec = spec
        self.nonce = P.new_nonce()
        self.skey: bytes | None = None
        self.ack: P.HelloAck | None = None
        self.got: list[P.Packet] = []
        self.sent: list[bytes] = []

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def datagram(self, msg, session: int | None = None, seq: int | None = None,
                 key: bytes | None = None) -> bytes:
        if seq is None:
            self.seq += 1
            seq = self.seq
        if key is None:
            key = self.psk if isinstance(msg, P.Hello) else self.skey
        assert key is not None, "no session key yet: hello() first, or pass key="
        return P.encode(msg, self.session if session is None else session, seq, key)

    def send(self, msg, **kw) -> bytes:
        data = self.datagram(msg, **kw)
        self.sent.append(data)
        self.raw(data)
        return data

    def hello(self, rig: str | None = None, n_joints: int | None = None,
              n_channels: int | None = None, period_ns: int | None = None,
              wait: float = 5.0) -> P.HelloAck | None:
        """HELLO, then wait for the HELLO_ACK; derives the session key and proves it."""
        s = self.spec
        assert s is not None, "RawPeer.hello() needs the rig's spec"
        self.send(P.Hello(rig or s.name, n_joints or s.n_joints, n_channels or s.n_channels,
                          period_ns or P.period_ns(s.period), self.nonce))
        t_end = time.monotonic() + wait
        while time.monotonic() < t_end and self.ack is None:
            self.pump(0.02)
        if self.ack is not None and self.skey is not None:
            self.send(P.Heartbeat())
            self.pump(0.05)
        return self.ack

    def pump(self, seconds: float) -> None:
        import socket
        t_end = time.monotonic() + seconds
        while True:
            try:
                data, _ = self.sock.recvfrom(65536)
            except (socket.timeout, BlockingIOError):
                if time.monotonic() >= t_end:
                    return
                continue
            try:
                h = P.peek(data)
                if h.type == P.MsgType.HELLO_ACK:
                    pkt = P.decode(data, self.psk)
                    ack = pkt.msg
                    assert isinstance(ack, P.HelloAck)   # decoded from a HELLO_ACK datagram
                    if ack.nonce == self.nonce and self.ack is None:
                        self.ack = ack
                        if ack.state != P.RigState.STOPPED or ack.latched:
                            self.skey = P.session_key(self.psk, self.nonce, ack.rig_nonce,
                                                      self.session)
                elif self.skey is not None:
                    pkt = P.decode(data, self.skey)
                else:
                    continue
            except P.ProtocolError:
                continue
            self.got.append(pkt)
            if time.monotonic() >= t_end:
                return

    def pump_until(self, cond: Callable[["RawPeer"], bool], timeout: float = 10.0) -> bool:
        """Receive until ``cond(self)`` holds or ``timeout`` s passed (a loaded machine is
        slow, never wrong); returns the last value of ``cond``."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if cond(self):
                return True
            self.pump(0.02)
        return bool(cond(self))

    def statuses(self) -> list[P.Status]:
        return [p.msg for p in self.got if isinstance(p.msg, P.Status)]

    def last_status(self) -> P.Status | None:
        st = self.statuses()
        return st[-1] if st else None

    def close(self) -> None:
        self.sock.close()


def rewrite_to_adapter(fn: Callable[[P.Message], "P.Message | None"],
                       psk: bytes = b"") -> Callable[[str, bytes], "bytes | None"]:
    """A ``tamper`` for :class:`hw.relay.Relay` that plays a misbehaving rig: every message
    to the adapter goes through ``fn`` (return it changed, or None to drop it) and is
    re-tagged with the session key it derives from the handshake it sees (``psk``: the
    pre-shared key; default none, an insecure-loopback session)."""
    seen = _Handshake(psk)

    def tamper(direction: str, data: bytes) -> "bytes | None":
        try:
            h = P.peek(data)
            if h.type in P.HANDSHAKE_TYPES:
                seen.see(h, data)
                return data
            key = seen.key
            if direction != "to_adapter" or key is None:
                return data
            pkt = P.decode(data, key)
        except P.ProtocolError:
            return data
        out = fn(pkt.msg)
        if out is None:
            return None
        return P.encode(out, pkt.session, pkt.seq, key)
    return tamper
