"""The network adapter: the actuator interface over the wire protocol (``hw/PROTOCOL.md``).

:class:`UdpActuators` talks to a rig controller (or :mod:`hw.emulator`) at ``host:port``.
Its socket binds loopback by default and is connected to the rig's address, so the kernel
drops datagrams from anyone else (and :meth:`_recv` checks the sender again).

- Set-points: :meth:`write` checks each set-point (position range, velocity step) and queues
  it; they go out in SETPOINTS batches as large as a datagram allows. The rig acknowledges
  the contiguous set-points it holds (``buffer_end`` in every STATE and STATUS); when that
  stops advancing for ``retransmit_after`` s, the adapter sends again from there
  (go-back-N). :meth:`space` keeps at most the rig's ``capacity`` set-points ahead of the
  samples it has played, so the buffer stays filled ahead of time.
- Feedback: STATE samples are stored by index; missing ones are requested again (RESEND)
  when they stay missing for ``resend_after`` s; :meth:`read` hands them over in order.
- Safety, adapter side: no new feedback for ``feedback_timeout`` s while running, or a
  sequence gap of more than ``max_seq_gap`` datagrams, or a stop reported by the rig ends the
  run: the adapter sends STOP (or keeps the rig's reason) and :meth:`status` says why.
"""

from __future__ import annotations

import secrets
import select
import socket
import time
from dataclasses import dataclass

import numpy as np

from hw import protocol as P
from hw.actuators import ActuatorStatus, Actuators, FeedbackBatch, LifecycleError
from hw.limits import check_setpoint
from hw.rigs import RigSpec
from models.errors import ParameterError, TwinrigError
from models.validate import positive, positive_int


class ConnectionFailed(TwinrigError):
    """The rig did not answer, or is not the rig the plan is for."""


@dataclass(frozen=True)
class AdapterOptions:
    """Timing of the adapter (s unless stated).

    Attributes:
        connect_timeout: give up configure()/activate() handshakes after this long.
        feedback_timeout: stop when no new feedback arrived for this long while running.
        retransmit_after: resend set-points from the acknowledged end after this long without
            acknowledgement progress.
        resend_after: ask again for a feedback hole this old.
        heartbeat_interval: send a HEARTBEAT when nothing else went out for this long.
        max_seq_gap: stop when this many datagrams from the rig were lost in a row.
        bind_host: local address to bind (loopback by default).
    """

    connect_timeout: float = 2.0
    feedback_timeout: float = 1.0
    retransmit_after: float = 0.02
    resend_after: float = 0.02
    heartbeat_interval: float = 0.05
    max_seq_gap: int = 16
    bind_host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        for k in ("connect_timeout", "feedback_timeout", "retransmit_after", "resend_after",
                  "heartbeat_interval"):
            object.__setattr__(self, k, positive(k, getattr(self, k), "s"))
        object.__setattr__(self, "max_seq_gap", positive_int("max_seq_gap", self.max_seq_gap))


def parse_udp_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` → (host, port); ParameterError naming the form otherwise."""
    if not url.startswith("udp://"):
        raise ParameterError(f"backend must be 'sim' or 'udp://HOST:PORT', got {url!r}")
    rest = url[len("udp://"):]
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise ParameterError(f"backend {url!r}: expected udp://HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise ParameterError(f"backend {url!r}: port {port!r} is not a number") from None
    if not 1 <= p <= 65535:
        raise ParameterError(f"backend {url!r}: port must be in [1, 65535], got {p}")
    return host, p


class UdpActuators(Actuators):
    """The rig at ``host:port`` as an :class:`Actuators` (see the module docstring)."""

    def __init__(self, spec: RigSpec, host: str = "127.0.0.1", port: int = 47800,
                 options: AdapterOptions | None = None) -> None:
        super().__init__(spec)
        self.opt = options or AdapterOptions()
        if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or \
                not 1 <= port <= 65535:
            raise ParameterError(f"rig port must be a whole number in 1–65535, got {port!r}")
        try:
            self.peer = (socket.gethostbyname(host), int(port))
        except (OSError, UnicodeError) as e:
            raise ParameterError(f"rig host {host!r} cannot be resolved: {e}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((self.opt.bind_host, 0))
            self.sock.connect(self.peer)
        except OSError as e:
            self.sock.close()
            raise ParameterError(f"adapter cannot bind {self.opt.bind_host!r} and reach "
                                 f"{self.peer[0]}:{self.peer[1]}: {e}") from None
        self.sock.setblocking(False)
        self.session = secrets.randbits(32) | 1
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._capacity = 0
        self.stats = {"sent": 0, "received": 0, "rejected": 0, "old_seq": 0, "retransmits": 0,
                      "resends": 0}
        self._reset_run()

    def _reset_run(self) -> None:
        self._sp: list[np.ndarray] = []      # every set-point written, by index
        self._send_ptr = 0                   # next set-point index to transmit
        self._acked = 0                      # rig's contiguous buffer end
        self._ack_progress = time.monotonic()
        self._total = 0
        self._fb: dict[int, tuple[np.ndarray, np.ndarray, P.RigState]] = {}
        self._delivered = 0
        self._last_fb = time.monotonic()
        self._hole_asked = 0.0
        self._rig_state = P.RigState.IDLE
        self._rig_reason, self._rig_text = P.Reason.NONE, ""
        self._played = 0
        self._local: tuple[P.Reason, str] | None = None   # adapter-side stop
        self._last_tx = 0.0
        self._aim: tuple[float, ...] = ()

    @property
    def capacity(self) -> int:
        return self._capacity

    @property
    def backend(self) -> str:
        return f"udp://{self.peer[0]}:{self.peer[1]}"

    # ------------------------------------------------------------------ wire
    def _send(self, msg: P.Message) -> None:
        self._tx_seq = (self._tx_seq + 1) & 0xFFFFFFFF
        try:
            self.sock.send(P.encode(msg, self.session, self._tx_seq))
        except OSError:
            pass  # rig unreachable: the feedback watchdog reports it
        self.stats["sent"] += 1
        self._last_tx = time.monotonic()

    def _recv(self, timeout: float) -> int:
        """Receive and handle datagrams for up to ``timeout`` s (at least one poll)."""
        got = 0
        t_end = time.monotonic() + timeout
        while True:
            left = t_end - time.monotonic()
            r, _, _ = select.select([self.sock], [], [], max(0.0, left))
            if not r:
                return got
            for _ in range(256):
                try:
                    data, addr = self.sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # ICMP port unreachable: the rig is gone
                    break
                if addr != self.peer:
                    self.stats["rejected"] += 1
                    continue
                got += self._handle(data)
            if got or time.monotonic() >= t_end:
                return got

    def _handle(self, data: bytes) -> int:
        self.stats["received"] += 1
        try:
            pkt = P.decode(data)
        except P.ProtocolError:
            self.stats["rejected"] += 1
            return 0
        if pkt.session != self.session:
            self.stats["rejected"] += 1
            return 0
        if self._rx_seq is not None:
            if not P.seq_after(pkt.seq, self._rx_seq):
                self.stats["old_seq"] += 1
                # a resent STATE has a new sequence number; an old one is a duplicate
                return 0
            gap = P.seq_distance(pkt.seq, self._rx_seq) - 1
            if gap > self.opt.max_seq_gap and self._life.value == "active":
                self._local_stop(P.Reason.SEQUENCE_GAP,
                                 f"{gap} datagrams from the rig lost in a row "
                                 f"(more than {self.opt.max_seq_gap})")
        self._rx_seq = pkt.seq
        m = pkt.msg
        if isinstance(m, P.HelloAck):
            self._ack = m
            return 1
        if isinstance(m, (P.State, P.Status)):
            self._rig_state, self._rig_reason = m.state, m.reason
            if m.buffer_end > self._acked:
                self._acked = m.buffer_end
                self._ack_progress = time.monotonic()
        if isinstance(m, P.Status):
            self._rig_text = m.text
            self._played = max(self._played, m.played_end)
            return 1
        if isinstance(m, P.State):
            if m.values.shape[1] != self.spec.n_channels:
                self.stats["rejected"] += 1
                return 0
            new = 0
            for i in range(m.values.shape[0]):
                k = m.first + i
                if k >= self._delivered and k not in self._fb:
                    self._fb[k] = (m.values[i], m.valid[i], m.state)
                    new += 1
            if new:
                self._last_fb = time.monotonic()
            self._played = max(self._played, m.first + m.values.shape[0])
            return 1
        return 0

    # ------------------------------------------------------------------ lifecycle
    def _configure(self) -> None:
        self._ack: P.HelloAck | None = None
        hello = P.Hello(self.spec.name, self.spec.n_joints, self.spec.n_channels,
                        P.period_ns(self.spec.period))
        t_end = time.monotonic() + self.opt.connect_timeout
        while time.monotonic() < t_end:
            self._send(hello)
            self._recv(0.1)
            if self._ack is not None:
                break
            if self._rig_state == P.RigState.STOPPED and self._rig_reason == P.Reason.PROTOCOL:
                raise ConnectionFailed(f"rig at {self.backend} refused the session: {self._rig_text}")
        if self._ack is None:
            raise ConnectionFailed(f"no answer from a rig at {self.backend} within "
                                   f"{self.opt.connect_timeout:g} s (is `twinrig emulate "
                                   f"{self.spec.name}` running there?)")
        a = self._ack
        if (a.rig, a.n_joints, a.n_channels, a.period_ns) != (
                self.spec.name, self.spec.n_joints, self.spec.n_channels,
                P.period_ns(self.spec.period)):
            raise ConnectionFailed(f"rig at {self.backend} is {a.rig!r} with {a.n_joints} joints, "
                                   f"{a.n_channels} channels, period {a.period_ns} ns; expected "
                                   f"{self.spec.name!r}")
        if a.capacity < 1:
            raise ConnectionFailed(f"rig at {self.backend} reports no set-point buffer")
        self._capacity = int(a.capacity)
        self._rig_state = a.state

    def _activate(self, total: int, prefill: np.ndarray, final: np.ndarray) -> None:
        self._reset_run()
        self._rig_state = P.RigState.READY
        self._total = total
        self._aim = tuple(float(x) for x in final)
        self._life_active_write(prefill)
        t_end = time.monotonic() + self.opt.connect_timeout
        while self._acked < len(self._sp):
            if time.monotonic() > t_end:
                raise ConnectionFailed(f"rig at {self.backend} did not take the first "
                                       f"{len(self._sp)} set-points within {self.opt.connect_timeout:g} s")
            self._service()
            self._recv(0.01)
            if self._rig_state in (P.RigState.STOPPED, P.RigState.ESTOPPED):
                raise ConnectionFailed(f"rig stopped before the start: {self._rig_reason.name}: "
                                       f"{self._rig_text}")
        while self._rig_state == P.RigState.READY:
            if time.monotonic() > t_end:
                raise ConnectionFailed(f"rig at {self.backend} did not start within "
                                       f"{self.opt.connect_timeout:g} s")
            self._send(P.Start(total, self._aim))
            self._recv(0.05)
        self._last_fb = time.monotonic()

    def _life_active_write(self, values: np.ndarray) -> int:
        prev = self._sp[-1] if self._sp else None
        for i, u in enumerate(values):
            check_setpoint(self.spec, len(self._sp), u, prev)
            prev = u
            self._sp.append(np.array(u, float))
        self._service()
        return values.shape[0]

    def _space(self) -> int:
        if self._stopped():
            return 0
        done = max(self._played, self._delivered)
        return max(0, min(self._capacity - (len(self._sp) - done), self._total - len(self._sp)))

    def _write(self, first: int, values: np.ndarray) -> int:
        if first != len(self._sp):
            raise LifecycleError(f"write() must continue at sample {len(self._sp)}, got {first}")
        n = min(values.shape[0], self._space())
        if n <= 0:
            self._service()
            return 0
        return self._life_active_write(values[:n])

    def _service(self) -> None:
        """Transmit set-points, retransmit on a stalled acknowledgement, ask for feedback
        holes, heartbeat."""
        now = time.monotonic()
        if self._stopped():
            if now - self._last_tx > self.opt.heartbeat_interval:
                self._send(P.Heartbeat())
            return
        if self._acked < self._send_ptr and now - self._ack_progress > self.opt.retransmit_after:
            self._send_ptr = self._acked
            self._ack_progress = now
            self.stats["retransmits"] += 1
        batch = P.max_setpoints(self.spec.n_joints)
        while self._send_ptr < len(self._sp):
            n = min(batch, len(self._sp) - self._send_ptr)
            vals = np.array(self._sp[self._send_ptr:self._send_ptr + n])
            self._send(P.Setpoints(self._send_ptr, vals))
            self._send_ptr += n
        if self._acked < len(self._sp) and now - self._ack_progress > self.opt.retransmit_after:
            self._send_ptr = self._acked  # nothing acknowledged lately: go back
        # feedback holes
        if now - self._hole_asked > self.opt.resend_after:
            # the rig has played up to _played (STATUS); anything below it not here is lost
            known_end = max(max(self._fb) + 1 if self._fb else 0, self._played)
            if known_end > self._delivered and self._delivered not in self._fb:
                k = self._delivered
                end = k
                while end < known_end and end not in self._fb:
                    end += 1
                self._send(P.Resend(k, end - k))
                self.stats["resends"] += 1
                self._hole_asked = now
        if now - self._last_tx > self.opt.heartbeat_interval:
            self._send(P.Heartbeat())

    def _read(self, timeout: float) -> FeedbackBatch | None:
        self._service()
        if self._contiguous() == self._delivered:
            self._recv(timeout)
            self._service()
        self._check_stale()
        end = self._contiguous()
        if end == self._delivered:
            return None
        first = self._delivered
        rows = [self._fb.pop(k) for k in range(first, end)]
        self._delivered = end
        vals = np.array([r[0] for r in rows])
        ok = np.array([r[1] for r in rows])
        return FeedbackBatch(first, vals, ok, state=np.array([int(r[2]) for r in rows]))

    def _contiguous(self) -> int:
        k = self._delivered
        while k in self._fb:
            k += 1
        return k

    def _check_stale(self) -> None:
        if self._stopped():
            return
        if self._rig_state in (P.RigState.RUNNING, P.RigState.STOPPING):
            quiet = time.monotonic() - self._last_fb
            if quiet > self.opt.feedback_timeout and self._delivered < self._total:
                self._local_stop(P.Reason.FEEDBACK,
                                 f"no feedback from the rig for {quiet:.3g} s (feedback timeout "
                                 f"{self.opt.feedback_timeout:g} s) at sample {self._delivered}")

    def _local_stop(self, reason: P.Reason, text: str) -> None:
        if self._local is None:
            self._local = (reason, text)
            for _ in range(3):
                self._send(P.Stop(reason, text))

    def _stopped(self) -> bool:
        return self._local is not None or self._rig_state in (
            P.RigState.STOPPING, P.RigState.STOPPED, P.RigState.ESTOPPED)

    def _status(self) -> ActuatorStatus:
        if self._local is not None:
            return ActuatorStatus(P.RigState.STOPPED, self._local[0], self._local[1],
                                  self._played, self._acked)
        st = self._rig_state
        if st == P.RigState.STOPPING:
            st = P.RigState.STOPPED  # the rig is bringing itself to rest
        return ActuatorStatus(st, self._rig_reason, self._rig_text, self._played, self._acked)

    def _stop(self, reason: P.Reason, text: str, emergency: bool) -> None:
        for _ in range(3):
            self._send(P.EStop(reason, text) if emergency else P.Stop(reason, text))
        if self._local is None:
            self._local = (reason, text)

    def _deactivate(self) -> ActuatorStatus:
        st = self._status()
        if self._rig_state in (P.RigState.RUNNING, P.RigState.READY) and self._local is None:
            self._stop(P.Reason.REQUESTED, "deactivated while running", emergency=False)
            st = self._status()
        for _ in range(3):
            self._send(P.Bye())
        return st

    def _close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
