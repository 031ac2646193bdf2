"""A fault-injecting UDP relay between the adapter and the rig (for tests and rehearsals).

The adapter talks to the relay's address as if it were the rig; the relay forwards every
datagram to the rig from its own socket, and the rig's answers back to the adapter (the first
address that sent it anything). On the way, each datagram may be dropped, delayed,
duplicated, held back to be reordered, or have a byte corrupted, with the probabilities of
:class:`Faults` and a seeded random generator, so a test is repeatable. A deterministic burst
(``burst_drop`` datagrams in a row after ``burst_after``) makes a sequence gap, and a
``tamper`` function (a test double of a faulty sensor or rig) may rewrite datagrams in
flight (in-process use only: the relay itself never decodes a datagram). Both sockets bind
loopback.

In its own process (so that its delays and reordering reach the other parties as they would
on a network, not through one interpreter's threads)::

    python -m hw.relay --to HOST:PORT [--host 127.0.0.1] [--port 0] [--jitter S] [--delay S]
        [--drop P] [--duplicate P] [--reorder P] [--reorder-delay S] [--corrupt P]
        [--burst-drop N] [--burst-after N] [--directions both|to_rig|to_adapter] [--seed N]
        [--max-wall S] [--allow-remote]

prints ``relaying on HOST:PORT -> HOST:PORT`` once bound, serves until SIGTERM/SIGINT or
``--max-wall`` s (default 600), and on exit prints one line ``stats {...}`` (JSON: the
:class:`RelayStats` fields plus ``pending``, datagrams still held back when it stopped, and
``ended``: ``"signal"`` or ``"max_wall"``). Tests start and stop it with :func:`spawn_relay` and
:func:`stop_relay`. Bad options: exit 2 with one line ``python -m hw.relay: error: ...``
(:mod:`models.entry_point`).

Timing: every datagram gets its own release time (arrival + ``delay`` + uniform [0, ``jitter``]
+ ``reorder_delay`` when picked), kept in a heap; the loop sleeps in ``select`` until the
earliest release (microsecond timeout) or the next arrival, so with jitter later datagrams
overtake earlier ones; nothing is quantised to a tick. A release is late only by the
platform's wake-up latency and the relay's own work (measured on a shared 2-vCPU VM: median
0.06–0.2 ms, p90 well under 1 ms; a back-to-back burst queues ~3 µs per datagram). In its own
process the relay lowers its Linux timer slack from 50 µs to 1 µs. It forwards bytes and never
decodes them.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import ipaddress
import json
import os
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NoReturn

from models.entry_point import EXIT_ERROR, error_line, run_program
from models.errors import ParameterError
from models.validate import in_range, non_negative

ROOT = Path(__file__).resolve().parent.parent
#: receive buffer asked for on both sockets, bytes
RCVBUF = 1 << 22


@dataclass(frozen=True)
class Faults:
    """Per-datagram fault probabilities (each in [0, 1]) and delays (s).

    Attributes:
        drop: lose it. duplicate: send it twice. corrupt: flip one byte.
        reorder: hold it back by ``reorder_delay`` so later ones overtake it.
        delay: fixed extra latency of every datagram. jitter: uniform extra latency in
            [0, jitter].
        directions: ``"both"``, ``"to_rig"`` or ``"to_adapter"``.
        seed: random seed.
        burst_drop: lose this many datagrams in a row (in each direction the faults apply
            to), starting after the first ``burst_after`` datagrams of that direction.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0
    reorder: float = 0.0
    reorder_delay: float = 0.003
    delay: float = 0.0
    jitter: float = 0.0
    directions: str = "both"
    seed: int = 1
    burst_drop: int = 0
    burst_after: int = 0

    def __post_init__(self) -> None:
        if self.directions not in ("both", "to_rig", "to_adapter"):
            raise ParameterError(f"directions must be 'both', 'to_rig' or 'to_adapter', got "
                                 f"{self.directions!r}")
        for k in ("burst_drop", "burst_after"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(f"{k} must be a whole number >= 0 (datagrams), got {v!r}")
        for k in ("drop", "duplicate", "corrupt", "reorder"):
            object.__setattr__(self, k, in_range(k, getattr(self, k), 0.0, 1.0))
        for k in ("reorder_delay", "delay", "jitter"):
            object.__setattr__(self, k, non_negative(k, getattr(self, k), "s"))


@dataclass
class RelayStats:
    forwarded: int = 0
    dropped: int = 0
    duplicated: int = 0
    corrupted: int = 0
    reordered: int = 0
    burst_dropped: int = 0
    tampered: int = 0
    #: datagrams not forwarded: on the front socket from an address other than the adapter's,
    #: or from the rig before the adapter sent anything (nowhere to send them)
    ignored: int = 0
    #: datagrams the operating system refused to send (counted neither forwarded nor dropped)
    send_errors: int = 0
    per_direction: dict = field(default_factory=lambda: {"to_rig": 0, "to_adapter": 0})
    corrupted_by_direction: dict = field(default_factory=lambda: {"to_rig": 0, "to_adapter": 0})
    #: wall time (time.monotonic) of the first tampered datagram and of the burst's start
    first_tampered_at: float | None = None
    burst_at: float | None = None


class Relay:
    """Relay between an adapter and the rig at ``rig_addr``; run :meth:`start` / :meth:`stop`.

    Attributes:
        address: where the adapter should send (``host``, ``port``; port 0: a free one).
    """

    def __init__(self, rig_addr: tuple[str, int], faults: Faults | None = None,
                 host: str = "127.0.0.1",
                 tamper: Callable[[str, bytes], bytes] | None = None,
                 port: int = 0, back_host: str | None = None) -> None:
        """``tamper(direction, datagram) -> datagram`` (when given) sees every datagram
        before the faults and may return it changed (counted in ``stats.tampered``), or None
        to drop it.
        ``back_host``: address the socket towards the rig binds (default ``host``)."""
        self.rig_addr = rig_addr
        self.faults = faults or Faults()
        self.tamper = tamper
        self._rng = random.Random(self.faults.seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for sock in (self.front, self.back):
            # room for a burst: a test relay should lose only what it is asked to (the kernel
            # caps this at net.core.rmem_max)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        try:
            self.front.bind((host, port))
            self.back.bind((host if back_host is None else back_host, 0))
            self.back.connect(rig_addr)
        except OSError:
            self.front.close()
            self.back.close()
            raise
        for s in (self.front, self.back):
            s.setblocking(False)
        self.address = self.front.getsockname()
        self.adapter_addr: tuple[str, int] | None = None
        self.stats = RelayStats()
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._n = 0
        self._seen = {"to_rig": 0, "to_adapter": 0}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.faults_on = threading.Event()
        self.faults_on.set()

    def _applies(self, direction: str) -> bool:
        return self.faults_on.is_set() and self.faults.directions in ("both", direction)

    def _enqueue(self, direction: str, data: bytes, now: float) -> None:
        """Schedule ``data`` (arrived at ``now``, time.monotonic s). Where the faults apply
        and outside a burst, each datagram takes from the seeded generator, in this order:
        drop, corrupt (then the byte and bit when corrupted), jitter (only when jitter > 0:
        ``random() * jitter``), reorder, duplicate; release at ``now + delay + jitter
        (+ reorder_delay)``. Tests replay this to know each datagram's drawn delay."""
        f = self.faults
        self.stats.per_direction[direction] += 1
        if self.tamper is not None:
            new = self.tamper(direction, data)
            if new != data:
                self.stats.tampered += 1
                if self.stats.first_tampered_at is None:
                    self.stats.first_tampered_at = now
                data = new
            if data is None:          # the tamper dropped it
                self.stats.dropped += 1
                return
        if self._applies(direction):
            r = self._rng
            if f.burst_drop:
                self._seen[direction] += 1
                if f.burst_after < self._seen[direction] <= f.burst_after + f.burst_drop:
                    if self.stats.burst_at is None:
                        self.stats.burst_at = now
                    self.stats.dropped += 1
                    self.stats.burst_dropped += 1
                    return
            if r.random() < f.drop:
                self.stats.dropped += 1
                return
            if r.random() < f.corrupt and data:
                b = bytearray(data)
                i = r.randrange(len(b))
                b[i] ^= 1 << r.randrange(8)
                data = bytes(b)
                self.stats.corrupted += 1
                self.stats.corrupted_by_direction[direction] += 1
            t = now + f.delay + (r.random() * f.jitter if f.jitter else 0.0)
            if r.random() < f.reorder:
                t += f.reorder_delay
                self.stats.reordered += 1
            copies = 2 if r.random() < f.duplicate else 1
            if copies == 2:
                self.stats.duplicated += 1
        else:
            t, copies = now, 1
        for _ in range(copies):
            self._n += 1
            heapq.heappush(self._queue, (t, self._n, direction, data))

    def _release(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "to_rig":
                    self.back.send(data)
                elif self.adapter_addr is not None:
                    self.front.sendto(data, self.adapter_addr)
                else:
                    self.stats.ignored += 1
                    continue
                self.stats.forwarded += 1
            except OSError:  # e.g. the rig's port refused an earlier datagram (ICMP)
                self.stats.send_errors += 1

    def run(self, max_wall: float = 120.0) -> str:
        """Relay until :meth:`stop` / :meth:`request_stop` or ``max_wall`` s (a bound:
        nothing runs forever); returns ``"stopped"`` or ``"max_wall"``."""
        t_end = time.monotonic() + max_wall
        socks = [self.front, self.back]
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= t_end:
                return "max_wall"
            wait = min(0.005, t_end - now)
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            r, _, _ = select.select(socks, [], [], wait)
            for s in r:
                for _ in range(256):
                    try:
                        data, addr = s.recvfrom(65536)
                    except OSError:  # nothing left (BlockingIOError), or ICMP refused
                        break
                    now = time.monotonic()  # each datagram's own arrival time
                    if s is self.front:
                        if self.adapter_addr is None:
                            self.adapter_addr = addr
                        elif addr != self.adapter_addr:
                            self.stats.ignored += 1
                            continue
                        self._enqueue("to_rig", data, now)
                    else:
                        self._enqueue("to_adapter", data, now)
                    self._release(now)  # a burst does not hold back what is already due
            self._release(time.monotonic())
        return "stopped"

    def request_stop(self) -> None:
        """Make :meth:`run` return within a few ms (safe from a signal handler)."""
        self._stop.set()

    @property
    def pending(self) -> int:
        """Datagrams held back (delay, jitter, reorder) and not yet sent."""
        return len(self._queue)

    def start(self, max_wall: float = 120.0) -> "Relay":
        self._thread = threading.Thread(target=self.run, args=(max_wall,), daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.front.close()
        self.back.close()

    def __enter__(self) -> "Relay":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# --- its own process ----------------------------------------------------------------------

MAX_WALL_DEFAULT = 600.0
MAX_WALL_LIMIT = 86400.0
MAX_DELAY = 10.0


#: How a user starts the relay (its errors' prefix, :mod:`models.entry_point`).
PROG = "python -m hw.relay"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse prints usage too)
        print(error_line(self.prog, message), file=sys.stderr)
        sys.exit(EXIT_ERROR)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG,
                description="A fault-injecting UDP relay in its own process (a test tool).")
    a = p.add_argument
    a("--to", required=True, metavar="HOST:PORT", help="the rig (emulator) to forward to")
    a("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1, loopback)")
    a("--port", default="0", help="UDP port to bind, 0–65535 (default 0: any free, printed)")
    a("--delay", default="0", metavar="S", help="fixed extra latency of every datagram, s")
    a("--jitter", default="0", metavar="S",
      help="extra latency uniform in [0, S] per datagram, independently, s (reorders)")
    a("--drop", default="0", metavar="P", help="probability of losing a datagram")
    a("--duplicate", default="0", metavar="P", help="probability of sending it twice")
    a("--reorder", default="0", metavar="P",
      help="probability of holding it back by --reorder-delay")
    a("--reorder-delay", default="0.003", metavar="S", help="hold-back of --reorder, s")
    a("--corrupt", default="0", metavar="P", help="probability of flipping one bit")
    a("--burst-drop", default="0", metavar="N", help="lose N datagrams in a row ...")
    a("--burst-after", default="0", metavar="N", help="... after the first N (per direction)")
    a("--directions", default="both", help="both, to_rig or to_adapter (default both)")
    a("--seed", default="1", metavar="N", help="random seed, a whole number >= 0")
    a("--max-wall", default=str(MAX_WALL_DEFAULT), metavar="S",
      help=f"exit after this many s (default {MAX_WALL_DEFAULT:g}, at most "
           f"{MAX_WALL_LIMIT:g})")
    a("--allow-remote", action="store_true",
      help="allow a non-loopback --host or --to (it is a test tool: loopback by default)")
    return p


def _whole(name: str, text: str, lo: int, hi: int | None = None, note: str = "") -> int:
    try:
        v = int(text, 10)
    except (TypeError, ValueError):
        v = None
    if v is None or v < lo or (hi is not None and v > hi):
        rule = f"a whole number >= {lo}" if hi is None else f"a whole number in {lo}–{hi}"
        raise ParameterError(f"{name} must be {rule}{note}, got {text!r}")
    return v


def _ipv4(name: str, host: str) -> str:
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as e:
        raise ParameterError(f"{name} must be an IPv4 address or a name that resolves to "
                             f"one, got {host!r} ({e})") from None
    return str(infos[0][4][0])   # AF_INET: (address, port), the address a str


def _is_loopback(ip: str) -> bool:
    return ipaddress.ip_address(ip).is_loopback


def _check_delay(name: str, text: str) -> float:
    return in_range(name, text, 0.0, MAX_DELAY, "s")


def options_from_args(args: argparse.Namespace) -> dict:
    """Every option checked, naming it with its value, unit and rule (ParameterError)."""
    to = args.to
    host, sep, port_text = to.rpartition(":")
    if not sep or not host:
        raise ParameterError(f"--to must be HOST:PORT, got {to!r}")
    to_port = _whole("--to port", port_text, 1, 65535)
    to_ip = _ipv4("--to", host)
    bind_ip = _ipv4("--host", args.host)
    port = _whole("--port", args.port, 0, 65535, " (0: any free port)")
    if not args.allow_remote:
        if not _is_loopback(bind_ip):
            raise ParameterError(f"--host {args.host} is not a loopback address: the relay is a "
                                 f"test tool that injects faults, so it binds loopback only "
                                 f"unless --allow-remote is given")
        if not _is_loopback(to_ip):
            raise ParameterError(f"--to {to} is not a loopback address: forwarding to another "
                                 f"host needs --allow-remote")
    if args.directions not in ("both", "to_rig", "to_adapter"):
        raise ParameterError(f"--directions must be 'both', 'to_rig' or 'to_adapter', got "
                             f"{args.directions!r}")
    faults = dict(
        drop=in_range("--drop", args.drop, 0.0, 1.0),
        duplicate=in_range("--duplicate", args.duplicate, 0.0, 1.0),
        corrupt=in_range("--corrupt", args.corrupt, 0.0, 1.0),
        reorder=in_range("--reorder", args.reorder, 0.0, 1.0),
        reorder_delay=_check_delay("--reorder-delay", args.reorder_delay),
        delay=_check_delay("--delay", args.delay),
        jitter=_check_delay("--jitter", args.jitter),
        directions=args.directions,
        seed=_whole("--seed", args.seed, 0),
        burst_drop=_whole("--burst-drop", args.burst_drop, 0, note=" (datagrams)"),
        burst_after=_whole("--burst-after", args.burst_after, 0, note=" (datagrams)"),
    )
    max_wall = in_range("--max-wall", args.max_wall, 0.0, MAX_WALL_LIMIT, "s", lo_open=True)
    return dict(to=(to_ip, to_port), host=bind_ip, port=port, faults=Faults(**faults),
                max_wall=max_wall,
                back_host=None if _is_loopback(to_ip) == _is_loopback(bind_ip) else "0.0.0.0")


def _low_timer_slack() -> None:
    """Linux: wake from ``select`` within ~1 µs of the timeout instead of the default 50 µs
    slack (best effort; nothing happens elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK, ns
    except (OSError, AttributeError):
        pass


def stats_dict(relay: Relay) -> dict:
    """The relay's counters as a JSON-ready dict (plus ``pending``)."""
    d = dataclasses.asdict(relay.stats)
    d["pending"] = relay.pending
    return d


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_program(PROG, lambda: _relay_main(args))


def _relay_main(args: argparse.Namespace) -> int:
    o = options_from_args(args)
    try:
        relay = Relay(o["to"], o["faults"], host=o["host"], port=o["port"],
                      back_host=o["back_host"])
    except OSError as e:
        raise ParameterError(f"--host/--port: cannot relay from {o['host']}:{o['port']} to "
                             f"{o['to'][0]}:{o['to'][1]}: {e.strerror or e}") from None
    signal.signal(signal.SIGTERM, lambda *_: relay.request_stop())
    signal.signal(signal.SIGINT, lambda *_: relay.request_stop())
    _low_timer_slack()
    h, p = relay.address
    print(f"relaying on {h}:{p} -> {o['to'][0]}:{o['to'][1]}", flush=True)
    try:
        how = relay.run(max_wall=o["max_wall"])
    finally:
        relay.front.close()
        relay.back.close()
    d = stats_dict(relay)
    d["ended"] = "signal" if how == "stopped" else "max_wall"
    print("stats " + json.dumps(d, sort_keys=True), flush=True)
    return 0


# --- helpers for tests --------------------------------------------------------------------

def spawn_relay(to: tuple[str, int], *extra_args: str,
                timeout: float = 30.0) -> tuple[subprocess.Popen, tuple[str, int]]:
    """Start ``python -m hw.relay --to HOST:PORT EXTRA...`` (the current interpreter, the
    project root as cwd and on PYTHONPATH) and return (process, the relay's address) once it
    says it is bound; waits at most ``timeout`` s (RuntimeError, with its stderr, otherwise).
    Stop it with :func:`stop_relay`."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-m", "hw.relay", "--to", f"{to[0]}:{to[1]}",
                             *extra_args], cwd=str(ROOT), env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    assert proc.stdout is not None   # piped above
    fd = proc.stdout.fileno()
    buf = b""
    t_end = time.monotonic() + timeout
    while b"\n" not in buf:
        left = t_end - time.monotonic()
        if left <= 0:
            break
        r, _, _ = select.select([fd], [], [], min(left, 0.5))
        if r:
            chunk = os.read(fd, 4096)
            if not chunk:  # exited
                break
            buf += chunk
        elif proc.poll() is not None and not select.select([fd], [], [], 0)[0]:
            break
    line, _, rest = buf.partition(b"\n")
    text = line.decode(errors="replace")
    if text.startswith("relaying on ") and b"\n" in buf:
        proc._relay_rest = rest  # type: ignore[attr-defined]  # for stop_relay
        host, port = text.split()[2].rsplit(":", 1)
        return proc, (host, int(port))
    if proc.poll() is None:
        proc.kill()
    try:
        _, err = proc.communicate(timeout=10.0)
    except subprocess.TimeoutExpired:
        err = b""
    raise RuntimeError(f"relay did not start (exit {proc.returncode}): {text!r} "
                       f"{(err or b'').decode(errors='replace').strip()}")


def stop_relay(proc: subprocess.Popen, timeout: float = 10.0) -> dict:
    """SIGTERM the relay of :func:`spawn_relay` (if it still runs), wait at most ``timeout``
    s (then kill it: RuntimeError) and return its ``stats`` line as a dict."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate(timeout=10.0)
        raise RuntimeError(f"relay did not stop within {timeout:g} s of SIGTERM") from None
    text = (getattr(proc, "_relay_rest", b"") + (out or b"")).decode(errors="replace")
    for line in text.splitlines():
        if line.startswith("stats "):
            return json.loads(line[len("stats "):])
    raise RuntimeError(f"relay printed no stats (exit {proc.returncode}): {text.strip()!r} "
                       f"{(err or b'').decode(errors='replace').strip()}")


if __name__ == "__main__":
    sys.exit(main())
