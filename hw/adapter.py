"""The network adapter: the actuator interface over the wire protocol (``hw/PROTOCOL.md``).

:class:`UdpActuators` supervises a rig controller (or :mod:`hw.emulator`) at ``host:port``.
It is a supervisor that can fail, so it assumes the rig protects itself, and it checks
everything the rig says:

- **Session**: HELLO with the adapter's nonce, HELLO_ACK with the rig's, both tagged with the
  pre-shared key; every later datagram with the session key derived from both nonces
  (:func:`hw.protocol.session_key`). A sliding window refuses replays; reordering within
  ``reorder_timeout`` is not loss. Unauthenticated mode only on loopback and only when asked.
- **Where the rig is**: HELLO_ACK reports the set-point the rig holds and what its encoders
  read (:meth:`rig_position`); :meth:`activate` refuses a run whose first set-point is not
  where the rig stands (:func:`hw.guard.check_start`), and checks every set-point as a
  stream from the held one (:class:`hw.guard.SetpointGuard`), before anything is sent.
- **Set-points** go out in SETPOINTS batches; the rig acknowledges the contiguous set-points
  it holds (``buffer_end``); without progress for ``retransmit_after`` s the adapter sends
  again from there (go-back-N). :meth:`space` keeps at most the rig's ``capacity`` ahead.
- **Feedback**: STATE samples are stored by index in arrays sized to the run; holes are
  asked for again (RESEND, one STATE datagram's worth each, a bounded number at a time).
  Every field the rig sends is range-checked before use (a sample index beyond the run, an
  acknowledgement beyond what was sent); an impossible one stops the run (PROTOCOL).
- **Watchdogs**: no new feedback for ``feedback_timeout`` s before the last sample arrived
  (whatever the rig claims, DONE included) or nothing authentic at all for that long →
  FEEDBACK stop; more than ``max_seq_gap`` datagrams lost past the reordering window →
  SEQUENCE_GAP; a stop reported by the rig ends the run with its reason and text.
- **Stops** (STOP, ESTOP) are sent again every ``retransmit_after`` s until the rig
  acknowledges them (its state says stopping, stopped, e-stopped or done), for at most
  ``stop_ack_timeout`` s; then the adapter falls silent so that the rig's own supervision
  timeout stops it, and says so.
- :meth:`reset_latch`: clear a latched fault on the rig (``twinrig reset``).
"""

from __future__ import annotations

import select
import secrets
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hw import protocol as P
from hw.actuators import ActuatorStatus, Actuators, FeedbackBatch, LifecycleError
from hw.guard import SetpointGuard, check_start
from hw.rigs import RigSpec
from hw.servo import StopRamp
from hw.udp import open_socket, receive
from models.errors import ParameterError, TwinrigError
from models.validate import in_range, positive_int


class ConnectionFailed(TwinrigError):
    """The rig did not answer, refused the session, or is not the rig the plan is for."""


class RigLatched(ConnectionFailed):
    """The rig has a latched fault and refuses every run until it is reset."""


@dataclass(frozen=True)
class AdapterOptions:
    """Timing of the adapter (s unless stated), each bounded to a sane range.

    Attributes:
        connect_timeout: give up configure()/activate() handshakes after this long; [0.1, 60].
        feedback_timeout: stop when no new feedback arrived for this long while samples are
            outstanding; [0.01, 60].
        retransmit_after: resend set-points from the acknowledged end (and STOP/ESTOP until
            acknowledged) after this long without progress; [1 ms, 1 s].
        resend_after: ask again for a feedback hole this old; [1 ms, 1 s].
        heartbeat_interval: longest silence towards the rig (also at most a quarter of the
            rig's supervision timeout); [1 ms, 1 s].
        max_seq_gap: stop when more than this many datagrams from the rig were lost in a row.
        reorder_timeout: a missing datagram counts as lost only after this long; [1 ms, 1 s].
        stop_ack_timeout: how long STOP/ESTOP are repeated without acknowledgement; [0.05, 10].
        bind_host: local address to bind (None: loopback for a loopback rig, else any).
    """

    connect_timeout: float = 2.0
    feedback_timeout: float = 1.0
    retransmit_after: float = 0.02
    resend_after: float = 0.02
    heartbeat_interval: float = 0.02
    max_seq_gap: int = 16
    reorder_timeout: float = 0.05
    stop_ack_timeout: float = 1.0
    bind_host: str | None = None

    def __post_init__(self) -> None:
        ranges = {"connect_timeout": (0.1, 60.0), "feedback_timeout": (0.01, 60.0),
                  "retransmit_after": (1e-3, 1.0), "resend_after": (1e-3, 1.0),
                  "heartbeat_interval": (1e-3, 1.0), "reorder_timeout": (1e-3, 1.0),
                  "stop_ack_timeout": (0.05, 10.0)}
        for k, (lo, hi) in ranges.items():
            object.__setattr__(self, k, in_range(k, getattr(self, k), lo, hi, "s"))
        object.__setattr__(self, "max_seq_gap", positive_int("max_seq_gap", self.max_seq_gap))


def parse_udp_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` → (host, port); ParameterError naming the form otherwise."""
    if not url.startswith("udp://"):
        raise ParameterError(f"backend must be 'sim', 'udp://HOST:PORT' or "
                             f"'canopen://INTERFACE/CHANNEL?bitrate=BIT_PER_S', got {url!r}")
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


_STOP_ACK = (P.RigState.STOPPING, P.RigState.STOPPED, P.RigState.ESTOPPED, P.RigState.DONE)


class UdpActuators(Actuators):
    """The rig at ``host:port`` as an :class:`Actuators` (see the module docstring).

    Args:
        spec: the rig. host, port: the rig's address. options: timing.
        key: the pre-shared key (16–64 bytes, :func:`hw.protocol.load_key`); None only with
            ``insecure_loopback``, which is refused unless the rig and the bind address are
            loopback.
    """

    def __init__(self, spec: RigSpec, host: str = "127.0.0.1", port: int = 47800,
                 options: AdapterOptions | None = None, key: bytes | None = None,
                 insecure_loopback: bool = False) -> None:
        super().__init__(spec)
        self.opt = options or AdapterOptions()
        if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or \
                not 1 <= port <= 65535:
            raise ParameterError(f"rig port must be a whole number in 1–65535, got {port!r}")
        try:
            self.peer = (socket.gethostbyname(host), int(port))
        except (OSError, UnicodeError) as e:
            raise ParameterError(f"rig host {host!r} cannot be resolved: {e}") from None
        bind = self.opt.bind_host
        if bind is None:
            bind = "127.0.0.1" if P.is_loopback(self.peer[0]) else "0.0.0.0"
        hosts = (self.peer[0],) if bind == "0.0.0.0" else (self.peer[0], bind)
        self._psk = P.authentication(key, insecure_loopback, hosts, "adapter")
        try:
            self.sock = open_socket(bind, 0)
        except (OSError, OverflowError) as e:
            raise ParameterError(f"adapter cannot bind {bind!r}: {e}") from None
        try:
            self.sock.connect(self.peer)
        except OSError as e:
            self.sock.close()
            raise ParameterError(f"adapter bound to {bind!r} cannot reach "
                                 f"{self.peer[0]}:{self.peer[1]}: {e} (use --bind with an "
                                 f"address of the interface towards the rig)") from None
        self._capacity = 0
        self._skey: bytes | None = None
        self._window: P.SeqWindow | None = None
        self.session = 0
        self._tx_seq = 0
        self._ack: P.HelloAck | None = None
        self._heartbeat = self.opt.heartbeat_interval
        self._last_rx_any = time.monotonic()
        self.stats = {"sent": 0, "received": 0, "rejected": 0, "rejected_auth": 0, "old_seq": 0,
                      "retransmits": 0, "resends": 0, "stop_repeats": 0, "protocol": 0,
                      "reordered": 0}
        self.realtime: dict[str, int] = {}
        self._reset_run()

    def _reset_run(self, total: int = 0) -> None:
        nj, nc = self.spec.n_joints, self.spec.n_channels
        self._total = total
        self._room = total + StopRamp.max_length(self.spec) + 1   # samples the rig may report
        self._sp = np.empty((max(total, 1), nj))                  # set-points written
        self._n_sp = 0
        self._send_ptr = 0                   # next set-point index to transmit
        self._acked = 0                      # rig's contiguous buffer end
        self._ack_progress = time.monotonic()
        self._fb_v = np.empty((self._room, nc))
        self._fb_ok = np.zeros((self._room, nc), bool)
        self._fb_st = np.zeros(self._room, np.uint8)
        self._have = np.zeros(self._room + 1, bool)
        self._known_end = 0                  # one past the highest sample index reported
        self._delivered = 0
        self._last_fb = time.monotonic()
        self._hole_asked = 0.0
        self._rig_state = P.RigState.IDLE
        self._rig_reason, self._rig_text = P.Reason.NONE, ""
        self._played = 0
        self._local: tuple[P.Reason, str] | None = None   # adapter-side stop
        self._violation: str | None = None                 # what the rig said it cannot mean
        self._stop_msg: P.Stop | P.EStop | None = None     # a stop not yet acknowledged
        self._stop_since = 0.0
        self._stop_last = 0.0
        self._silent = False                 # gave up on an unacknowledged stop
        self._last_tx = 0.0
        self._aim: tuple[float, ...] = ()
        self._guard: SetpointGuard | None = None

    @property
    def capacity(self) -> int:
        return self._capacity

    @property
    def backend(self) -> str:
        return f"udp://{self.peer[0]}:{self.peer[1]}"

    @property
    def authenticated(self) -> bool:
        return self._psk != b""

    def link(self) -> dict[str, Any]:
        """The rig's address, the local one the datagrams leave from, and the link's
        authentication (run log header)."""
        local = self.sock.getsockname()
        return {"peer": f"{self.peer[0]}:{self.peer[1]}", "local": f"{local[0]}:{local[1]}",
                "transport": "udp", "authenticated": self.authenticated,
                "protocol_version": P.VERSION}

    def timing(self) -> dict[str, float]:
        r = self.realtime
        if not r:
            return {}
        return {"late_ticks": int(r["late_ticks"]), "late_p99_s": r["late_p99_us"] * 1e-6,
                "late_worst_s": r["late_worst_us"] * 1e-6}

    def rig_position(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(held set-point (n_joints,), measured channels (n_channels,), valid) as the rig
        reported them in its handshake, or None before :meth:`configure`."""
        a = self._ack
        if a is None:
            return None
        return np.array(a.held), np.array(a.position), np.array(a.valid, bool)

    # ------------------------------------------------------------------ wire
    def _send(self, msg: P.Message) -> None:
        if self._silent:
            return
        key = self._psk if type(msg) in (P.Hello,) else self._skey
        if key is None:
            return
        self._tx_seq = (self._tx_seq + 1) & 0xFFFFFFFF
        try:
            self.sock.send(P.encode(msg, self.session, self._tx_seq, key))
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
            for data, addr, _arrival in receive(self.sock, 256):
                if addr != self.peer:
                    self.stats["rejected"] += 1
                    continue
                got += self._handle(data)
            if got or time.monotonic() >= t_end:
                return got

    def _protocol_stop(self, text: str) -> int:
        self.stats["protocol"] += 1
        self._violation = f"the rig broke the protocol: {text}"
        if self._life.value == "active":
            self._local_stop(P.Reason.PROTOCOL, self._violation)
        return 0

    def _handle(self, data: bytes) -> int:
        self.stats["received"] += 1
        try:
            h = P.peek(data)
        except P.ProtocolError:
            self.stats["rejected"] += 1
            return 0
        if h.session != self.session or self.session == 0:
            self.stats["rejected"] += 1
            return 0
        if h.type == P.MsgType.HELLO_ACK:
            try:
                pkt = P.decode(data, self._psk)
            except P.ProtocolError:
                self.stats["rejected_auth"] += 1
                return 0
            m = pkt.msg
            assert isinstance(m, P.HelloAck)   # decoded from a HELLO_ACK datagram
            if m.nonce != self._nonce or self._ack is not None:
                self.stats["rejected"] += 1   # a stale or replayed answer
                return 0
            self._ack = m
            self._skey = P.session_key(self._psk, self._nonce, m.rig_nonce, self.session)
            self._window = P.SeqWindow(pkt.seq, reorder_timeout=self.opt.reorder_timeout)
            self._last_rx_any = time.monotonic()
            return 1
        if self._skey is None or h.type in P.HANDSHAKE_TYPES:
            self.stats["rejected"] += 1
            return 0
        try:
            pkt = P.decode(data, self._skey)
        except P.ProtocolError:
            self.stats["rejected_auth"] += 1
            return 0
        now = time.monotonic()
        window = self._window
        assert window is not None   # made with the session key, from the same HELLO_ACK
        if not window.accept(pkt.seq, now):
            self.stats["old_seq"] += 1
            return 0
        self.stats["reordered"] = window.reordered
        self._last_rx_any = now
        m = pkt.msg
        if isinstance(m, (P.State, P.Status)):
            if m.buffer_end > max(self._n_sp, self._acked):
                return self._protocol_stop(f"{type(m).__name__.upper()} acknowledges "
                                           f"buffer_end = {m.buffer_end} set-points, only "
                                           f"{self._n_sp} were sent")
            self._rig_state, self._rig_reason = m.state, m.reason
            if m.buffer_end > self._acked:
                self._acked = m.buffer_end
                self._ack_progress = now
        if isinstance(m, P.Status):
            if self._total and m.played_end > self._total:
                return self._protocol_stop(f"STATUS says played_end = {m.played_end}, the run "
                                           f"has {self._total} samples")
            if m.played_end > max(m.buffer_end, self._acked):
                return self._protocol_stop(f"STATUS says played_end = {m.played_end} beyond "
                                           f"buffer_end = {m.buffer_end}")
            self._rig_text = m.text
            self._played = max(self._played, m.played_end)
            if m.paced:
                self.realtime = {"late_ticks": m.late_ticks, "late_p99_us": m.late_p99_us,
                                 "late_worst_us": m.late_worst_us}
            return 1
        if isinstance(m, P.State):
            if m.values.shape[1] != self.spec.n_channels:
                return self._protocol_stop(f"STATE has {m.values.shape[1]} channels, the rig "
                                           f"has {self.spec.n_channels}")
            n = m.values.shape[0]
            if self._total == 0 or m.first + n > self._room:
                return self._protocol_stop(f"STATE for samples {m.first}..{m.first + n - 1}, "
                                           f"the run has {self._total} (+ a stop ramp of at most "
                                           f"{self._room - self._total - 1})")
            lo = max(m.first, self._delivered)
            hi = m.first + n
            if hi > lo:
                sl = slice(lo - m.first, n)
                new = ~self._have[lo:hi]
                if new.any():
                    idx = np.arange(lo, hi)[new]
                    rows = np.arange(sl.start, n)[new]
                    self._fb_v[idx] = m.values[rows]
                    self._fb_ok[idx] = m.valid[rows]
                    self._fb_st[idx] = int(m.state)
                    self._have[idx] = True
                    self._last_fb = now
            self._known_end = max(self._known_end, hi)
            self._played = max(self._played, min(hi, self._total))
            return 1
        return 0

    # ------------------------------------------------------------------ lifecycle
    def _configure(self) -> None:
        self._ack, self._skey = None, None
        self.session = secrets.randbits(32) | 1
        self._nonce = P.new_nonce()
        self._tx_seq = 0
        self._silent = False
        hello = P.Hello(self.spec.name, self.spec.n_joints, self.spec.n_channels,
                        P.period_ns(self.spec.period), self._nonce)
        t_end = time.monotonic() + self.opt.connect_timeout
        while time.monotonic() < t_end and self._ack is None:
            self._send(hello)
            self._recv(0.1)
        if self._ack is None:
            hint = ("; is `twinrig emulate " + self.spec.name + "` running there, and does it "
                    "use the same key?" if self.authenticated else
                    "; is it running with --insecure-loopback?")
            raise ConnectionFailed(f"no authentic answer from a rig at {self.backend} within "
                                   f"{self.opt.connect_timeout:g} s{hint}")
        a = self._ack
        if (a.rig, a.n_joints, a.n_channels, a.period_ns) != (
                self.spec.name, self.spec.n_joints, self.spec.n_channels,
                P.period_ns(self.spec.period)):
            raise ConnectionFailed(f"rig at {self.backend} is {a.rig!r} with {a.n_joints} joints, "
                                   f"{a.n_channels} channels, period {a.period_ns} ns; expected "
                                   f"{self.spec.name!r} with {self.spec.n_joints} joints, "
                                   f"{self.spec.n_channels} channels, period "
                                   f"{P.period_ns(self.spec.period)} ns"
                                   + (f" ({a.text})" if a.text else ""))
        if a.capacity < 1:
            raise ConnectionFailed(f"rig at {self.backend} reports no set-point buffer")
        self._capacity = int(a.capacity)
        self._rig_state = a.state
        sup = a.supervision_ns * 1e-9
        self._heartbeat = min(self.opt.heartbeat_interval, max(1e-3, sup / 4))
        self._send(P.Heartbeat())   # proves the session key: the session begins
        if a.state == P.RigState.STOPPED and a.latched == P.Reason.NONE:
            # refused (e.g. too many sessions): the rig says why in its next STATUS
            self._recv(0.1)
            raise ConnectionFailed(f"rig at {self.backend} refused the session: "
                                   f"{self._rig_text or a.text or self._rig_reason.name}")

    def _check_latched(self) -> None:
        a = self._ack
        if a is not None and a.latched != P.Reason.NONE:
            raise RigLatched(f"rig at {self.backend} has a latched {a.latched.name}: {a.text}; "
                             f"it refuses every run until reset: twinrig reset {self.spec.name} "
                             f"--backend {self.backend} (after making sure it is safe)")

    def _activate(self, total: int, prefill: np.ndarray, final: np.ndarray) -> None:
        self._check_latched()
        pos = self.rig_position()
        assert pos is not None   # configured (Lifecycle): the rig's HELLO_ACK is in
        held, meas, valid = pos
        check_start(self.spec, meas, valid, prefill[0], what="plan")
        self._reset_run(total)
        self._guard = SetpointGuard(self.spec, held, what="set-point")
        self._rig_state = P.RigState.READY
        self._aim = tuple(float(x) for x in final)
        self._queue(prefill)
        t_end = time.monotonic() + self.opt.connect_timeout
        while self._acked < self._n_sp:
            if time.monotonic() > t_end:
                raise ConnectionFailed(f"rig at {self.backend} did not take the first "
                                       f"{self._n_sp} set-points within {self.opt.connect_timeout:g} s")
            self._service()
            self._recv(0.01)
            if self._violation:
                self._stop(P.Reason.PROTOCOL, self._violation, emergency=False)
                raise ConnectionFailed(self._violation)
            if self._rig_state in (P.RigState.STOPPED, P.RigState.ESTOPPED):
                raise ConnectionFailed(f"rig stopped before the start: {self._rig_reason.name}: "
                                       f"{self._rig_text}")
        while self._rig_state == P.RigState.READY:
            if time.monotonic() > t_end:
                raise ConnectionFailed(f"rig at {self.backend} did not start within "
                                       f"{self.opt.connect_timeout:g} s")
            self._send(P.Start(total, self._aim))
            self._recv(0.05)
        if self._rig_state in (P.RigState.STOPPED, P.RigState.ESTOPPED):
            raise ConnectionFailed(f"rig refused the start: {self._rig_reason.name}: "
                                   f"{self._rig_text}")
        self._last_fb = time.monotonic()

    def _queue(self, values: np.ndarray) -> int:
        n = values.shape[0]
        guard = self._guard
        assert guard is not None   # made in _activate, before the first set-point is queued
        guard.check(self._n_sp, values, last=self._total - 1)
        self._sp[self._n_sp:self._n_sp + n] = values
        self._n_sp += n
        self._service()
        return n

    def _space(self) -> int:
        if self._stopped():
            return 0
        done = max(self._played, self._delivered)
        return max(0, min(self._capacity - (self._n_sp - done), self._total - self._n_sp))

    def _write(self, first: int, values: np.ndarray) -> int:
        if first != self._n_sp:
            raise LifecycleError(f"write() must continue at sample {self._n_sp}, got {first}")
        n = min(values.shape[0], self._space())
        if n <= 0:
            self._service()
            return 0
        return self._queue(values[:n])

    def _service(self) -> None:
        """Transmit set-points, retransmit on a stalled acknowledgement, repeat an
        unacknowledged stop, ask for feedback holes, heartbeat, and check the loss window."""
        now = time.monotonic()
        if self._window is not None and self._life.value == "active" and self._local is None:
            gap = self._window.gap_report(now, self.opt.max_seq_gap, "the rig")
            if gap is not None:
                self._local_stop(P.Reason.SEQUENCE_GAP, gap)
        if self._stop_msg is not None:
            self._repeat_stop(now)
        if self._stopped():
            self._ask_holes(now)
            if now - self._last_tx > self._heartbeat:
                self._send(P.Heartbeat())
            return
        if self._acked < self._send_ptr and now - self._ack_progress > self.opt.retransmit_after:
            self._send_ptr = self._acked
            self._ack_progress = now
            self.stats["retransmits"] += 1
        batch = P.max_setpoints(self.spec.n_joints)
        while self._send_ptr < self._n_sp:
            n = min(batch, self._n_sp - self._send_ptr)
            self._send(P.Setpoints(self._send_ptr, self._sp[self._send_ptr:self._send_ptr + n]))
            self._send_ptr += n
        if self._acked < self._n_sp and now - self._ack_progress > self.opt.retransmit_after:
            self._send_ptr = self._acked  # nothing acknowledged lately: go back
        self._ask_holes(now)
        if now - self._last_tx > self._heartbeat:
            self._send(P.Heartbeat())

    def _ask_holes(self, now: float) -> None:
        """RESEND the first holes below what the rig has reported (at most 8 datagrams' worth
        per ``resend_after``)."""
        if now - self._hole_asked <= self.opt.resend_after:
            return
        end = min(max(self._known_end, self._played), self._room)
        if end <= self._delivered:
            return
        miss = np.flatnonzero(~self._have[self._delivered:end])
        if miss.size == 0:
            return
        per = P.max_states(self.spec.n_channels)
        k, asked = int(miss[0]) + self._delivered, 0
        while asked < 8 and k < end:
            n = min(per, end - k)
            self._send(P.Resend(k, n))
            self.stats["resends"] += 1
            asked += 1
            nxt = np.flatnonzero(~self._have[k + n:end])
            if nxt.size == 0:
                break
            k = k + n + int(nxt[0])
        self._hole_asked = now

    def _read(self, timeout: float) -> FeedbackBatch | None:
        self._service()
        if not self._have[self._delivered]:
            self._recv(timeout)
            self._service()
        self._check_stale()
        first = self._delivered
        # _have[_known_end] is False (nothing at or past it arrived): a bounded scan
        end = first + int(np.argmin(self._have[first:self._known_end + 1]))
        if end == first:
            return None
        self._delivered = end
        return FeedbackBatch(first, self._fb_v[first:end].copy(), self._fb_ok[first:end].copy(),
                             state=self._fb_st[first:end].astype(int))

    def _check_stale(self) -> None:
        if self._local is not None or self._life.value != "active":
            return
        now = time.monotonic()
        if self._rig_state in (P.RigState.STOPPED, P.RigState.ESTOPPED):
            return   # the rig stopped itself and said so; the caller ends the run
        if self._delivered < self._total:
            quiet = now - self._last_fb
            if quiet > self.opt.feedback_timeout:
                said = (f"; the rig said {self._rig_state.name}" if self._rig_state in (
                    P.RigState.DONE, P.RigState.STOPPING) else "")
                self._local_stop(P.Reason.FEEDBACK,
                                 f"no new feedback from the rig for {quiet:.3g} s (feedback "
                                 f"timeout {self.opt.feedback_timeout:g} s) at sample "
                                 f"{self._delivered} of {self._total}{said}")
                return
        quiet = now - self._last_rx_any
        if quiet > self.opt.feedback_timeout:
            self._local_stop(P.Reason.FEEDBACK,
                             f"nothing authentic from the rig for {quiet:.3g} s (feedback "
                             f"timeout {self.opt.feedback_timeout:g} s)")

    def _local_stop(self, reason: P.Reason, text: str) -> None:
        if self._local is None:
            self._local = (reason, text)
            self._begin_stop_msg(P.Stop(reason, text))

    def _begin_stop_msg(self, msg: P.Stop | P.EStop) -> None:
        if self._stop_msg is not None and isinstance(self._stop_msg, P.EStop):
            return   # an e-stop is not downgraded
        self._stop_msg = msg
        self._stop_since = time.monotonic()
        self._stop_last = 0.0
        self._repeat_stop(self._stop_since)

    def _repeat_stop(self, now: float) -> None:
        """Send the pending STOP/ESTOP again until the rig acknowledges it."""
        m = self._stop_msg
        assert m is not None   # called only with a stop pending
        acked = (self._rig_state == P.RigState.ESTOPPED if isinstance(m, P.EStop)
                 else self._rig_state in _STOP_ACK)
        if acked or self._rig_state == P.RigState.IDLE and self._ack is None:
            self._stop_msg = None
            return
        if now - self._stop_since > self.opt.stop_ack_timeout:
            self._stop_msg = None
            sup = self._ack.supervision_ns * 1e-9 if self._ack else 0.0
            note = (f"; the rig did not acknowledge the {type(m).__name__.upper()} within "
                    f"{self.opt.stop_ack_timeout:g} s: the adapter fell silent, so the rig's "
                    f"supervision ({sup:g} s) stops it")
            if self._local is not None:
                self._local = (self._local[0], self._local[1] + note)
            else:
                self._local = (m.reason, m.text + note)
            self._silent = True
            return
        if now - self._stop_last >= self.opt.retransmit_after:
            self._send(m)
            if self._stop_last:
                self.stats["stop_repeats"] += 1
            self._stop_last = now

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
        self._begin_stop_msg(P.EStop(reason, text) if emergency else P.Stop(reason, text))
        if self._local is None:
            self._local = (reason, text)

    def _await_stop_ack(self) -> None:
        t_end = time.monotonic() + self.opt.stop_ack_timeout + 0.1
        while self._stop_msg is not None and time.monotonic() < t_end:
            self._recv(0.01)
            self._service()

    def _deactivate(self) -> ActuatorStatus:
        st = self._status()
        if self._rig_state in (P.RigState.RUNNING, P.RigState.READY) and self._local is None:
            self._stop(P.Reason.REQUESTED, "deactivated while running", emergency=False)
            st = self._status()
        self._await_stop_ack()
        st = self._status()
        self._bye()
        return st

    def _bye(self) -> None:
        for _ in range(3):
            self._send(P.Bye())
        self._skey = None

    def reset_latch(self, text: str = "reset requested") -> str:
        """Clear a latched fault on the rig; returns what the rig says it cleared.

        Connects if needed; ConnectionFailed if the rig does not confirm within the connect
        timeout."""
        if self._skey is None:
            self.configure()
        self._rig_text = ""
        t_end = time.monotonic() + self.opt.connect_timeout
        while time.monotonic() < t_end:
            self._send(P.Reset(text))
            self._recv(0.05)
            if self._rig_text.startswith("reset:"):
                break
        else:
            raise ConnectionFailed(f"rig at {self.backend} did not confirm the reset within "
                                   f"{self.opt.connect_timeout:g} s")
        said = self._rig_text
        self._bye()
        self._ack = None
        return said

    def _close(self) -> None:
        try:
            if self._skey is not None:
                self._bye()
            self.sock.close()
        except OSError:
            pass
