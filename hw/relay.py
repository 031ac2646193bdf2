"""A fault-injecting UDP relay between the adapter and the rig (for tests and rehearsals).

The adapter talks to the relay's address as if it were the rig; the relay forwards every
datagram to the rig from its own socket, and the rig's answers back to the adapter (the first
address that sent it anything). On the way, each datagram may be dropped, delayed,
duplicated, held back to be reordered, or have a byte corrupted, with the probabilities of
:class:`Faults` and a seeded random generator, so a test is repeatable. A deterministic burst
(``burst_drop`` datagrams in a row after ``burst_after``) makes a sequence gap, and a
``tamper`` function (a test double of a faulty sensor or rig) may rewrite datagrams in
flight. Both sockets bind loopback.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from models.errors import ParameterError
from models.validate import in_range, non_negative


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
    per_direction: dict = field(default_factory=lambda: {"to_rig": 0, "to_adapter": 0})
    corrupted_by_direction: dict = field(default_factory=lambda: {"to_rig": 0, "to_adapter": 0})
    #: wall time (time.monotonic) of the first tampered datagram and of the burst's start
    first_tampered_at: float | None = None
    burst_at: float | None = None


class Relay:
    """Relay between an adapter and the rig at ``rig_addr``; run :meth:`start` / :meth:`stop`.

    Attributes:
        address: where the adapter should send (``127.0.0.1``, a free port).
    """

    def __init__(self, rig_addr: tuple[str, int], faults: Faults | None = None,
                 host: str = "127.0.0.1",
                 tamper: Callable[[str, bytes], bytes] | None = None) -> None:
        """``tamper(direction, datagram) -> datagram`` (when given) sees every datagram
        before the faults and may return it changed (counted in ``stats.tampered``)."""
        self.rig_addr = rig_addr
        self.faults = faults or Faults()
        self.tamper = tamper
        self._rng = random.Random(self.faults.seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((host, 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind((host, 0))
        self.back.connect(rig_addr)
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
        f = self.faults
        self.stats.per_direction[direction] += 1
        if self.tamper is not None:
            new = self.tamper(direction, data)
            if new != data:
                self.stats.tampered += 1
                if self.stats.first_tampered_at is None:
                    self.stats.first_tampered_at = now
                data = new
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
                self.stats.forwarded += 1
            except OSError:
                pass

    def run(self, max_wall: float = 120.0) -> None:
        """Relay until :meth:`stop` or ``max_wall`` s (a bound: nothing runs forever)."""
        t_end = time.monotonic() + max_wall
        while not self._stop.is_set() and time.monotonic() < t_end:
            now = time.monotonic()
            wait = 0.005
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            r, _, _ = select.select([self.front, self.back], [], [], wait)
            now = time.monotonic()
            for s in r:
                for _ in range(256):
                    try:
                        data, addr = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if s is self.front:
                        if self.adapter_addr is None:
                            self.adapter_addr = addr
                        elif addr != self.adapter_addr:
                            continue
                        self._enqueue("to_rig", data, now)
                    else:
                        self._enqueue("to_adapter", data, now)
            self._release(time.monotonic())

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
