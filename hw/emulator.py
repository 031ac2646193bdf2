"""The rig emulator: the rig side of the protocol (``hw/PROTOCOL.md``), playing set-points
into the MuJoCo scene at the rig's period and measuring like the real rig.

It behaves as a drive that must protect itself, whatever its adapter does:

- **It is somewhere.** The emulated rig starts at rest in the scene's ``home`` keyframe (or
  at ``initial``) and stays where each run leaves it, across sessions; HELLO_ACK reports the
  set-point it holds and what its encoders read. A run whose first set-point is farther than
  a joint's start tolerance from where it stands is refused (POSITION); nothing teleports.
- **Authenticated sessions.** HELLO and HELLO_ACK carry a nonce from each side and are
  tagged with the pre-shared key; every other datagram with the session key derived from
  both nonces, so captured datagrams are worthless in another session. A sliding window
  refuses replays. A session counts only once the adapter proved it holds the key (its first
  session-keyed datagram); until then it is pending, one per source (a replayed HELLO cannot
  push out the real adapter's), each on a socket connected to its source, so that a flood of
  the rig's port does not crowd the session's datagrams out of their queue. Unauthenticated mode
  (``key = b""``) exists for loopback only (:func:`hw.protocol.authentication`).
- **Limits on every set-point** (:class:`hw.guard.SetpointGuard`): range, velocity and
  acceleration at the period, across batches, from the held set-point, to rest at the end.
  A violation is a controlled stop with the reason, never a played sample.
- **Stops.** Supervision: nothing authentic from the adapter for ``supervision_timeout`` s
  (measured on kernel arrival times, :mod:`hw.udp`) stops the rig whatever its buffer holds.
  Buffer dry, a sequence gap past the reordering window, a measured excursion, a simulator
  failure, a realtime lateness beyond ``max_lateness`` (OVERRUN), a log that cannot be
  written (LOG): controlled stop (:class:`hw.servo.StopRamp`). ESTOP holds at once.
- **Latch** (:class:`hw.guard.Latch`): an ESTOP, or any fault while moving, is latched; the
  rig then refuses every run (LATCHED) until a RESET in an authenticated session
  (``twinrig reset``), which names what was latched. A requested STOP is not a fault.
- **Bounded work.** Datagrams over a per-peer rate are dropped unread; a RESEND is answered
  with at most one STATE datagram; history for RESEND, the set-point buffer and the lateness
  statistics have fixed sizes, and the run log streams to disk, so memory is flat with run
  length. Sessions (and so log files) per minute are bounded.
- ``realtime=False`` (default): unpaced, playing buffered samples as fast as it can (virtual
  time); ``realtime=True`` paces by the wall clock and counts every late tick.
- Sensors: encoders round to whole pulses, the belt's laser reads only near its aim point
  (the final set-point, sent in START: in the lab the sensor is placed at the target).

Run ``python -m hw.emulator belt --port 0 --key FILE`` (or ``twinrig emulate``); it prints
``listening on 127.0.0.1:PORT`` once bound.
"""

from __future__ import annotations

import argparse
import select
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hw import protocol as P
from hw.guard import Latch, Lateness, SetpointGuard, StartMismatch, TokenBucket, check_start
from hw.limits import LimitViolation, check_feedback
from hw.rigs import RigSpec, rig_names, rig_spec
from hw.runlog import (LogBudget, LogWriteError, RunLogWriter, check_log_file, check_log_path,
                       log_header)
from hw.servo import ServoLoop, StopRamp
from hw.udp import open_socket, receive, session_socket
from models.entry_point import run_program
from models.errors import ParameterError
from models.provenance import software_versions
from models.validate import in_range, positive, positive_int
from sim.scene import SimulationError

#: Faults that latch when they happen while the rig moves (a requested STOP does not).
_LATCHING = frozenset({P.Reason.ESTOP, P.Reason.BUFFER_DRY, P.Reason.LINK_QUIET,
                       P.Reason.SEQUENCE_GAP, P.Reason.LIMIT, P.Reason.INTERNAL,
                       P.Reason.OVERRUN, P.Reason.LOG, P.Reason.PROTOCOL})
_ACTIVE = (P.RigState.READY, P.RigState.RUNNING, P.RigState.STOPPING)
#: Answered HELLOs kept at once, waiting for their sender to prove the key.
MAX_PENDING = 8
#: The console's line budget (:class:`Emulator`'s ``console``): burst, then lines per second.
CONSOLE_BURST = 50
CONSOLE_RATE = 1.0


@dataclass(frozen=True)
class EmulatorOptions:
    """Watchdog, buffer and rate settings (s unless stated); each bounded to a sane range.

    Attributes:
        capacity: set-points buffered ahead of the servo loop (default: 0.5 s of samples,
            at least 256).
        supervision_timeout: stop when nothing authentic came from the adapter for this
            long, whatever the buffer holds; [0.005, 2] s.
        dry_timeout: (unpaced) stop when the buffer stayed empty this long before the end;
            [0.01, 10] s.
        max_seq_gap: stop when more than this many datagrams in a row were lost.
        reorder_timeout: a missing datagram counts as lost only after this long; [1 ms, 1 s].
        velocity_margin: measured |velocity| may exceed the limit by this factor.
        status_interval: STATUS heartbeat period to the peer.
        state_interval: (realtime) longest wait before a partial STATE batch is sent.
        linger: after a stop or the end, forget the session if the peer stays quiet this long.
        max_lateness: (realtime) a servo tick played later than this is an OVERRUN stop;
            [1 ms, 1 s].
        history: samples kept for RESEND.
        peer_rate, peer_burst: datagrams/s (and burst) accepted from the session's peer.
        hello_rate: HELLO datagrams/s accepted from any one other source (ten times that
            from all of them together).
        sessions_per_minute: most sessions (and so log files) begun in any 60 s.
        idle_settle: after a session that moved, virtual time the rig holds still before the
            next (the servos settle onto the held set-point), s; [0, 10].
    """

    capacity: int | None = None
    supervision_timeout: float = 0.1
    dry_timeout: float = 0.5
    max_seq_gap: int = 16
    reorder_timeout: float = 0.05
    velocity_margin: float = 1.25
    status_interval: float = 0.05
    state_interval: float = 0.002
    linger: float = 2.0
    max_lateness: float = 0.05
    history: int = 65536
    peer_rate: float = 50_000.0
    peer_burst: float = 5_000.0
    hello_rate: float = 50.0
    sessions_per_minute: int = 30
    idle_settle: float = 0.5

    def __post_init__(self) -> None:
        b = object.__setattr__
        b(self, "supervision_timeout",
          in_range("supervision_timeout", self.supervision_timeout, 0.005, 2.0, "s"))
        b(self, "dry_timeout", in_range("dry_timeout", self.dry_timeout, 0.01, 10.0, "s"))
        b(self, "reorder_timeout",
          in_range("reorder_timeout", self.reorder_timeout, 0.001, 1.0, "s"))
        b(self, "max_lateness", in_range("max_lateness", self.max_lateness, 0.001, 1.0, "s"))
        b(self, "linger", in_range("linger", self.linger, 0.01, 60.0, "s"))
        b(self, "idle_settle", in_range("idle_settle", self.idle_settle, 0.0, 10.0, "s"))
        for k in ("status_interval", "state_interval"):
            b(self, k, in_range(k, getattr(self, k), 1e-4, 1.0, "s"))
        b(self, "velocity_margin", in_range("velocity_margin", self.velocity_margin, 1.0, 10.0))
        b(self, "max_seq_gap", positive_int("max_seq_gap", self.max_seq_gap))
        b(self, "history", positive_int("history", self.history))
        b(self, "sessions_per_minute", positive_int("sessions_per_minute",
                                                    self.sessions_per_minute))
        for k in ("peer_rate", "peer_burst", "hello_rate"):
            b(self, k, positive(k, getattr(self, k), "1/s" if "rate" in k else ""))
        if self.capacity is not None:
            b(self, "capacity", positive_int("capacity", self.capacity))


@dataclass
class EmulatorStats:
    """Counters of what the emulator received and did."""

    received: int = 0
    rejected_decode: int = 0
    rejected_auth: int = 0
    rejected_foreign: int = 0
    rejected_busy: int = 0
    rejected_session: int = 0
    rejected_old_seq: int = 0
    rejected_batch: int = 0
    rate_limited: int = 0
    sessions: int = 0
    sessions_refused: int = 0
    samples_played: int = 0
    resends_answered: int = 0
    resend_bytes_in: int = 0
    resend_bytes_out: int = 0
    stops: list[tuple[str, str]] = field(default_factory=list)


class _Session:
    """What one adapter session holds (everything the rig forgets at its end)."""

    def __init__(self, spec: RigSpec, peer: tuple[str, int], sid: int, nonce: bytes,
                 key: bytes, first_seq: int, opt: EmulatorOptions, capacity: int) -> None:
        self.peer, self.id, self.nonce = peer, sid, nonce
        self.rig_nonce = P.new_nonce()
        self.key = P.session_key(key, nonce, self.rig_nonce, sid)
        self.confirmed = False
        self.window = P.SeqWindow(first_seq, reorder_timeout=opt.reorder_timeout)
        self.tx_seq = 0
        self._shape = (capacity + 2, spec.n_joints, opt.history, spec.n_channels)
        self.ring = np.empty((0, spec.n_joints))     # set-points [played, end), at confirm
        self.end = 0
        self.stash: dict[int, np.ndarray] = {}        # early batches, by first sample
        self.guard: SetpointGuard | None = None
        self.total: int | None = None
        self.played = 0
        self.hv = np.empty((0, spec.n_channels))      # measurements, ring (for RESEND)
        self.hok = np.empty((0, spec.n_channels), bool)
        self.hn = 0                                   # measurements produced
        self.pending_first = 0                        # first measurement not yet sent
        self.last_rx = time.monotonic()
        self.last_state_tx = time.monotonic()
        self.dry_since: float | None = None
        self.t0 = 0.0
        self.ended_at: float | None = None
        self.log: RunLogWriter | None = None
        self.bucket = TokenBucket(opt.peer_rate, opt.peer_burst, t=time.monotonic())
        self.sock: socket.socket | None = None       # connected to the peer (flood-proof)
        self.reset_text = ""                          # what a RESET in this session cleared

    def allocate(self) -> None:
        """The buffers, once the session is confirmed (a pending one costs next to nothing,
        so replayed HELLOs cannot make the rig allocate)."""
        r, nj, h, nc = self._shape
        self.ring = np.empty((r, nj))
        self.hv = np.empty((h, nc))
        self.hok = np.empty((h, nc), bool)


class Emulator:
    """A rig emulator on a UDP socket.

    Args:
        spec: the rig. host, port: address to bind (loopback by default; port 0 = any free).
        key: the pre-shared key (16–64 bytes); None only with ``insecure_loopback``.
        insecure_loopback: no authentication (integrity only); refused unless ``host`` is
            a loopback address.
        realtime: pace the servo loop by the wall clock. options: watchdog settings.
        log: path of a run log (JSON lines) written per session (suffix ``.<n>`` from the
            second session on); checked writable now.
        initial: (n_joints,) where the rig stands at rest at start-up (default: the scene's
            ``home`` keyframe).
        console: called with one line of text per event an operator must see — a session
            begun or refused, a run started, done, stopped (with its reason), latched or reset
            — whether or not there is a log. Every stop and latch is said; the other lines
            at most :data:`CONSOLE_BURST` at once and :data:`CONSOLE_RATE` a second after that
            (the rest are counted and said), so a console nobody reads cannot stall the servo
            loop for long.
    """

    def __init__(self, spec: RigSpec, host: str = "127.0.0.1", port: int = 0,
                 realtime: bool = False, options: EmulatorOptions | None = None,
                 log: str | Path | None = None, key: bytes | None = None,
                 insecure_loopback: bool = False, initial: np.ndarray | None = None,
                 console: Callable[[str], None] | None = None) -> None:
        self.spec = spec
        self._console = console
        self._console_bucket = TokenBucket(CONSOLE_RATE, CONSOLE_BURST, t=time.monotonic())
        self._console_dropped = 0
        software_versions()    # read now (a git call, then cached), never in the loop
        self.realtime = realtime
        self.opt = options or EmulatorOptions()
        self._psk = P.authentication(key, insecure_loopback, (host,), "emulator")
        cap = self.opt.capacity
        self.capacity = int(cap) if cap else max(256, int(round(0.5 / spec.period)))
        self.log_path = check_log_path(log) if log else None
        self._log_budget = LogBudget(self.opt.sessions_per_minute, 60.0)
        self.loop = ServoLoop(spec, measure=True)
        if initial is None:
            self.held = self.loop.reset_home()
        else:
            u0 = np.asarray(initial, float).reshape(-1)
            if u0.shape != (spec.n_joints,):
                raise ParameterError(f"initial position must have {spec.n_joints} values "
                                     f"({', '.join(spec.joints)}), got {u0.size}")
            for j, lim in enumerate(spec.limits):
                if not lim.lower <= u0[j] <= lim.upper:
                    raise ParameterError(f"initial {lim.name} = {u0[j]:.6g} {lim.unit} must lie "
                                         f"in [{lim.lower:.6g}, {lim.upper:.6g}] {lim.unit}")
            self.loop.reset(u0)
            self.held = u0.copy()
        port = check_port("port", port)
        try:
            self.sock = open_socket(host, port, reuse_port=True)
        except (OSError, OverflowError) as e:
            raise ParameterError(f"emulator cannot bind {host}:{port}: {e}") from None
        self.address: tuple[str, int] = self.sock.getsockname()
        self.stats = EmulatorStats()
        self._nc, self._nj = spec.n_channels, spec.n_joints
        self._batch_max = P.max_states(self._nc)
        self._closed = False
        self.latch = Latch()
        self.lateness = Lateness(spec.period)
        self._hello_bucket = TokenBucket(10 * self.opt.hello_rate, 10 * self.opt.hello_rate,
                                         t=time.monotonic())
        self._hello_buckets: dict[tuple[str, int], TokenBucket] = {}
        self.state = P.RigState.IDLE
        self.reason, self.text = P.Reason.NONE, ""
        self.s: _Session | None = None                   # the (confirmed) session
        self.pending: dict[tuple[str, int], _Session] = {}  # answered HELLOs, by source
        self._ramp: StopRamp | None = None
        self._u_prev: np.ndarray | None = None
        self._u_last: np.ndarray | None = None
        self._last_status = 0.0
        self._log_n = 0

    # ------------------------------------------------------------------ compatibility
    @property
    def peer(self) -> tuple[str, int] | None:
        return self.s.peer if self.s is not None else None

    @property
    def jitter(self) -> Lateness:
        return self.lateness

    def _session(self) -> _Session:
        """The (confirmed) session, for the steps that run only within one: a datagram of
        the session, its servo ticks, its stop ramp."""
        s = self.s
        assert s is not None, "a session step ran without a session"
        return s

    def _stop_ramp(self) -> StopRamp:
        """The stop ramp, which exists whenever the rig is STOPPING."""
        r = self._ramp
        assert r is not None, "STOPPING without a stop ramp"
        return r

    # ------------------------------------------------------------------ sending
    def _send(self, msg: P.Message, sess: "_Session | None" = None,
              key: bytes | None = None) -> None:
        """Send ``msg`` in session ``sess`` (default: the session), tagged with its key (or
        ``key``), from its own socket when it has one."""
        s = sess if sess is not None else self.s
        if s is None:
            return
        s.tx_seq = (s.tx_seq + 1) & 0xFFFFFFFF
        try:
            data = P.encode(msg, s.id, s.tx_seq, key if key is not None else s.key)
            if s.sock is not None:
                s.sock.send(data)
            else:
                self.sock.sendto(data, s.peer)
        except OSError:
            pass  # a dead peer (ICMP unreachable) must not kill the rig

    def _status_msg(self) -> P.Status:
        s = self.s
        lt = self.lateness
        return P.Status(self.state, self.reason, s.end if s else 0, s.played if s else 0,
                        self.text, P.Reason(self.latch.reason), self.realtime,
                        min(lt.late_ticks, 0xFFFFFFFF),
                        min(int(lt.quantile(0.99) * 1e6), 0xFFFFFFFF) if lt.count else 0,
                        min(int(lt.worst * 1e6), 0xFFFFFFFF))

    def _send_status(self) -> None:
        if self.s is not None and self.s.confirmed:
            self._send(self._status_msg())
        self._last_status = time.monotonic()

    def _flush_states(self) -> None:
        """Send the samples not yet sent (in as many STATE datagrams as needed)."""
        s = self.s
        if s is None:
            return
        while s.pending_first < s.hn:
            n = min(self._batch_max, s.hn - s.pending_first)
            self._send_state_range(s.pending_first, n)
            s.pending_first += n
        s.last_state_tx = time.monotonic()

    def _send_state_range(self, first: int, n: int) -> int:
        """One STATE datagram for samples ``first ..`` (at most ``n``, still in history);
        returns its size in bytes (0 if nothing was sent)."""
        s = self._session()
        H = self.opt.history
        first = max(first, s.hn - H)
        n = min(n, s.hn - first, self._batch_max)
        if n <= 0:
            return 0
        idx = np.arange(first, first + n) % H
        msg = P.State(self.state, self.reason, s.end, first, s.hv[idx], s.hok[idx])
        self._send(msg)
        return P.HEADER.size + P.TAG_LEN + 14 + n * (8 * self._nc + 2)

    # ------------------------------------------------------------------ stopping
    def _begin_stop(self, reason: P.Reason, text: str, emergency: bool = False) -> None:
        if self.state not in (P.RigState.READY, P.RigState.RUNNING):
            if emergency and self.state == P.RigState.STOPPING:
                self._ramp = None
                self.state = P.RigState.ESTOPPED
                self.latch.trip(P.Reason.ESTOP, text)
                self._say(f"e-stop while stopping: {text} — latched ESTOP, every run is refused "
                          f"until `twinrig reset {self.spec.name}`", always=True)
                self._send_status()
            return
        moving = self.state == P.RigState.RUNNING
        self._flush_states()
        self.reason, self.text = reason, text
        self.stats.stops.append((reason.name, text))
        self._log_event("stop", reason=reason.name, text=text,
                        sample=self.s.played if self.s else 0, emergency=emergency)
        if emergency or (moving and reason in _LATCHING):
            self.latch.trip(reason, text)
            self._log_event("latched", reason=reason.name, text=text)
        if emergency or not moving or self._u_last is None:
            self.state = P.RigState.ESTOPPED if emergency else P.RigState.STOPPED
            if self.s:
                self.s.ended_at = time.monotonic()
        else:
            self._ramp = StopRamp(self.spec, self._u_last, self._u_prev)
            self.state = P.RigState.STOPPING
        self._send_status()

    def _settle_idle(self) -> None:
        """Between sessions a real rig goes on holding its set-point; the emulated one is
        stepped for ``idle_settle`` s of virtual time so that the next session finds it at
        rest where it holds (not frozen mid-transient)."""
        n = int(round(self.opt.idle_settle / self.spec.period))
        try:
            for _ in range(n):
                self.loop.tick(self.held)
        except SimulationError:
            pass

    def _end_session(self) -> None:
        s = self.s
        if s is None:
            return
        if s.hn:
            self._settle_idle()
        if s.confirmed:
            self.stats.sessions += 1
        self._log_event("end", state=self.state.name, reason=self.reason.name, text=self.text,
                        played=s.played, **self.lateness.as_dict())
        if s.log:
            try:
                s.log.close()
            except LogWriteError:
                pass
        if s.sock is not None:
            s.sock.close()
        self.s = None
        self.state = P.RigState.IDLE
        self.reason, self.text = P.Reason.NONE, ""
        self._ramp = None

    # ------------------------------------------------------------------ console
    def _say(self, text: str, always: bool = False) -> None:
        """One line for the operator (``console``), rate-bounded unless ``always`` (stops and
        latches: at most a few per session, and sessions are bounded per minute)."""
        if self._console is None:
            return
        if not self._console_bucket.take(time.monotonic()) and not always:
            self._console_dropped += 1
            return
        if self._console_dropped:
            self._console(f"({self._console_dropped} console lines left out: over "
                          f"{CONSOLE_RATE:g} a second)")
            self._console_dropped = 0
        self._console(text)

    def _say_event(self, what: str, fields: dict) -> None:
        """The console line of a logged event (the log has every field)."""
        s = self.s
        who = f"session {s.id:#010x}" if s is not None else "rig"
        if what == "start":
            self._say(f"{who}: run started, {fields.get('total')} set-points")
        elif what == "stop":
            self._say(f"{who}: stop: {fields.get('reason')}: {fields.get('text')} (after "
                      f"{fields.get('sample')} set-points"
                      f"{', emergency' if fields.get('emergency') else ''})", always=True)
        elif what == "latched":
            self._say(f"{who}: latched {fields.get('reason')}: {fields.get('text')} — every "
                      f"run is refused until `twinrig reset {self.spec.name}`", always=True)
        elif what == "reset":
            self._say(f"{who}: reset by {fields.get('by')!r}: cleared {fields.get('cleared')}")
        elif what == "done":
            self._say(f"{who}: done, {fields.get('played')} set-points played")
        elif what == "end":
            why = f" ({fields.get('reason')}: {fields.get('text')})" \
                if fields.get("reason") not in (None, "NONE") else ""
            self._say(f"{who}: ended in state {fields.get('state')}{why}, "
                      f"{fields.get('played')} set-points played")

    # ------------------------------------------------------------------ log
    def _log_event(self, what: str, **fields) -> None:
        self._say_event(what, fields)
        s = self.s
        if s is None or s.log is None:
            return
        try:
            s.log.event(what, **fields)
        except LogWriteError as e:
            self._log_failed(e)

    def _log_failed(self, e: LogWriteError) -> None:
        s = self.s
        if s is not None:
            s.log = None
        self._begin_stop(P.Reason.LOG, f"run log cannot be written: {e}")

    # ------------------------------------------------------------------ receiving
    def _handle(self, data: bytes, addr: tuple[str, int], arrival: float | None = None) -> None:
        now = time.monotonic()
        arrival = now if arrival is None else arrival
        self.stats.received += 1
        try:
            h = P.peek(data)
        except P.ProtocolError:
            self.stats.rejected_decode += 1
            return
        s = self.s
        if h.type == P.MsgType.HELLO:
            known = (s is not None and addr == s.peer and h.session == s.id) or (
                addr in self.pending and h.session == self.pending[addr].id)
            if known:
                ok = (s if s is not None and addr == s.peer else self.pending[addr]).bucket.take(now)
            else:   # per source, and all sources together
                ok = self._hello_bucket_of(addr, now).take(now) and self._hello_bucket.take(now)
            if not ok:
                self.stats.rate_limited += 1
                return
            try:
                pkt = P.decode(data, self._psk)
            except P.ProtocolError:
                self.stats.rejected_auth += 1
                return
            self._hello(pkt, addr, arrival)
            return
        sess = s if s is not None and addr == s.peer else self.pending.get(addr)
        if sess is None:
            self.stats.rejected_foreign += 1
            return
        if h.session != sess.id:
            self.stats.rejected_session += 1
            return
        if not sess.bucket.take(now):
            self.stats.rate_limited += 1
            return
        try:
            pkt = P.decode(data, sess.key)
        except P.ProtocolError:
            self.stats.rejected_auth += 1
            return
        if not sess.window.accept(pkt.seq, now):
            self.stats.rejected_old_seq += 1
            return
        sess.last_rx = max(sess.last_rx, arrival)
        if sess is not s:
            # a pending session proved it holds the key: it becomes the session
            if s is not None and self.state in _ACTIVE:
                self.stats.rejected_busy += 1
                return
            if s is not None:
                self._end_session()
            del self.pending[addr]
            self._drop_pending()
            self.s = s = sess
            if self.latch.latched:
                self.state = (P.RigState.ESTOPPED if self.latch.reason == P.Reason.ESTOP
                              else P.RigState.STOPPED)
                self.reason, self.text = P.Reason.LATCHED, self._latched_text()
            else:
                self.state, self.reason, self.text = P.RigState.READY, P.Reason.NONE, ""
            if not self._confirm():
                return
        m = pkt.msg
        if isinstance(m, P.Setpoints):
            self._setpoints(m)
        elif isinstance(m, P.Start):
            self._start(m)
        elif isinstance(m, P.Stop):
            if self.state in (P.RigState.READY, P.RigState.RUNNING):
                self._begin_stop(P.Reason.REQUESTED, f"adapter: {m.text}")
            else:
                self._send_status()   # acknowledge a retransmitted STOP
        elif isinstance(m, P.EStop):
            if self.state in _ACTIVE:
                self._begin_stop(P.Reason.ESTOP, f"adapter: {m.text}", emergency=True)
            elif not self.latch.latched:
                self.latch.trip(P.Reason.ESTOP, f"adapter: {m.text}")
                self._log_event("latched", reason="ESTOP", text=m.text)
                if self.state in (P.RigState.DONE, P.RigState.STOPPED):
                    self.state, self.reason, self.text = (P.RigState.ESTOPPED, P.Reason.ESTOP,
                                                          f"adapter: {m.text}")
            self._send_status()
        elif isinstance(m, P.Resend):
            self._resend(m)
        elif isinstance(m, P.Reset):
            self._reset(m)
        elif isinstance(m, P.Bye):
            if self.state in (P.RigState.RUNNING, P.RigState.STOPPING):
                self._begin_stop(P.Reason.REQUESTED, "adapter said bye while running")
                self._finish_ramp()
            self._send_status()
            self._end_session()

    def _hello_bucket_of(self, addr: tuple[str, int], now: float) -> TokenBucket:
        b = self._hello_buckets.pop(addr, None)
        if b is None:
            b = TokenBucket(self.opt.hello_rate, max(2.0, self.opt.hello_rate / 5), t=now)
            if len(self._hello_buckets) >= 256:     # bounded: forget the oldest source
                self._hello_buckets.pop(next(iter(self._hello_buckets)))
        self._hello_buckets[addr] = b
        return b

    def _drop_pending(self, addr: tuple[str, int] | None = None) -> None:
        """Forget one pending session (or all of them) and close its socket."""
        for a in ([addr] if addr is not None else list(self.pending)):
            p = self.pending.pop(a, None)
            if p is not None and p.sock is not None:
                p.sock.close()

    def _hello(self, pkt: P.Packet, addr: tuple[str, int], arrival: float) -> None:
        """An authentic HELLO: answer it with a fresh rig nonce and keep it *pending* until the
        sender proves it holds the key. Several may be pending at once (one per source, at
        most :data:`MAX_PENDING`), so a replayed HELLO cannot push out the real adapter's."""
        h = pkt.msg
        assert isinstance(h, P.Hello)   # decoded from a HELLO datagram (see _handle)
        s = self.s
        if s is not None and (addr, pkt.session, h.nonce) == (s.peer, s.id, s.nonce):
            self._send_hello_ack(s)  # a retransmitted HELLO
            return
        p = self.pending.get(addr)
        if p is not None and (pkt.session, h.nonce) == (p.id, p.nonce):
            p.last_rx = max(p.last_rx, arrival)
            self._send_hello_ack(p)
            return
        if s is not None and self.state in _ACTIVE:
            self.stats.rejected_busy += 1
            return
        mismatch = None
        if h.rig != self.spec.name:
            mismatch = f"this is the {self.spec.name!r} rig, HELLO asked for {h.rig!r}"
        elif (h.n_joints, h.n_channels) != (self._nj, self._nc):
            mismatch = (f"rig {self.spec.name!r} has {self._nj} joints and {self._nc} channels, "
                        f"HELLO says {h.n_joints} and {h.n_channels}")
        elif h.period_ns != P.period_ns(self.spec.period):
            mismatch = (f"rig period is {P.period_ns(self.spec.period)} ns, HELLO says "
                        f"{h.period_ns} ns")
        new = _Session(self.spec, addr, pkt.session, h.nonce, self._psk, pkt.seq, self.opt,
                       self.capacity)
        new.last_rx = arrival
        if mismatch:
            self._say(f"HELLO from {addr[0]}:{addr[1]} refused: {mismatch}")
            self._send_hello_ack(new, refusal=mismatch)
            return
        self._drop_pending(addr)
        while len(self.pending) >= MAX_PENDING:
            self._drop_pending(next(iter(self.pending)))
        # the sender's datagrams queue on their own socket from now on (flood-proof)
        new.sock = session_socket(self.sock, addr)
        self.pending[addr] = new
        self._send_hello_ack(new)

    def _latched_text(self) -> str:
        return (f"latched {P.Reason(self.latch.reason).name}: {self.latch.text} — the rig "
                f"refuses every run until `twinrig reset {self.spec.name}`")

    def _send_hello_ack(self, sess: "_Session", refusal: str | None = None) -> None:
        vals, valid = self.loop.read_now()
        if refusal:
            state = P.RigState.STOPPED
        elif self.latch.latched:
            state = (P.RigState.ESTOPPED if self.latch.reason == P.Reason.ESTOP
                     else P.RigState.STOPPED)
        elif sess is self.s:
            state = self.state
        else:
            state = P.RigState.READY
        text = refusal if refusal else (self.latch.text if self.latch.latched else "")
        msg = P.HelloAck(self.spec.name, self._nj, self._nc, P.period_ns(self.spec.period),
                         self.capacity, state, P.Reason(self.latch.reason),
                         P.period_ns(self.opt.supervision_timeout), sess.nonce, sess.rig_nonce,
                         tuple(float(x) for x in self.held), tuple(float(x) for x in vals),
                         tuple(bool(x) for x in valid), text)
        self._send(msg, sess, key=self._psk)

    def _confirm(self) -> bool:
        """The adapter proved it holds the session key: the session begins (and its log)."""
        s = self._session()
        now = time.monotonic()
        if not self._log_budget.allow(now):
            self.stats.sessions_refused += 1
            s.confirmed = True
            self.state, self.reason = P.RigState.STOPPED, P.Reason.RATE
            self.text = (f"more than {self.opt.sessions_per_minute} sessions in 60 s: refused "
                         f"(try again later)")
            self._say(f"session {s.id:#010x} from {s.peer[0]}:{s.peer[1]}: {self.text}")
            self._send_status()
            self._end_session()
            return False
        s.confirmed = True
        s.allocate()
        self._say(f"session {s.id:#010x} from {s.peer[0]}:{s.peer[1]} begun"
                  f"{' (unauthenticated)' if not self._psk else ''}"
                  + (f"; refusing runs: {self._latched_text()}" if self.latch.latched else ""))
        if self.log_path:
            n = self._log_n
            self._log_n += 1
            path = self.log_path if n == 0 else self.log_path.with_name(f"{self.log_path.name}.{n}")
            try:
                s.log = RunLogWriter(path, log_header(
                    "emulator", self.spec.as_dict(), session=s.id, realtime=self.realtime,
                    peer=list(s.peer), held=[float(x) for x in self.held],
                    latched=P.Reason(self.latch.reason).name))
            except (LogWriteError, ParameterError) as e:
                s.log = None
                self.state, self.reason = P.RigState.STOPPED, P.Reason.LOG
                self.text = f"run log cannot be written: {e}"
                self.stats.stops.append((self.reason.name, self.text))
                self._say(f"session {s.id:#010x}: stop: LOG: {self.text}", always=True)
        self._send_status()
        return True

    def _reset(self, m: P.Reset) -> None:
        if self.state in (P.RigState.RUNNING, P.RigState.STOPPING):
            self._send_status()
            return
        sess = self._session()
        if self.latch.latched:
            reason, text = self.latch.reset()
            self._log_event("reset", cleared=P.Reason(reason).name, text=text, by=m.text)
            sess.reset_text = f"reset: cleared latched {P.Reason(reason).name}: {text}"
        elif not sess.reset_text:
            sess.reset_text = "reset: nothing was latched"
        # a RESET repeated in the same session (its answer was slow) gets the same answer
        self.text = sess.reset_text
        self.state, self.reason = P.RigState.READY, P.Reason.NONE
        self._send_status()

    def _resend(self, m: P.Resend) -> None:
        s = self._session()
        self.stats.resend_bytes_in += P.HEADER.size + P.TAG_LEN + P.RESEND_PAYLOAD
        if m.first >= s.hn:
            return
        sent = self._send_state_range(m.first, min(m.count, self._batch_max))
        if sent:
            self.stats.resends_answered += 1
            self.stats.resend_bytes_out += sent

    def _setpoints(self, m: P.Setpoints) -> None:
        s = self._session()
        if m.values.shape[1] != self._nj:
            self.stats.rejected_batch += 1
            return
        if self.state not in (P.RigState.READY, P.RigState.RUNNING):
            return
        if m.first > s.end:
            # early (reordered): keep it for when the gap is filled, within the window
            if m.first < s.played + self.capacity and len(s.stash) < 64:
                s.stash[m.first] = m.values
            else:
                self.stats.rejected_batch += 1
            return
        self._append(m.first, m.values)
        while s.stash and self.state in (P.RigState.READY, P.RigState.RUNNING):
            ready = [k for k in s.stash if k <= s.end]
            if not ready:
                break
            for k in sorted(ready):
                v = s.stash.pop(k)
                if k + v.shape[0] > s.end:
                    self._append(k, v)

    def _append(self, first: int, values: np.ndarray) -> None:
        s = self._session()
        vals = values[s.end - first:]
        room = s.played + self.capacity - s.end
        if s.total is not None:
            room = min(room, s.total - s.end)
        vals = vals[:max(0, room)]
        if vals.shape[0] == 0:
            return
        try:
            if s.end == 0:
                if self.latch.latched:
                    return
                meas, valid = self.loop.read_now()
                check_start(self.spec, meas, valid, vals[0], what="emulator")
                s.guard = SetpointGuard(self.spec, self.held, what="emulator")
            guard = s.guard
            assert guard is not None   # made with the first set-point (end == 0)
            guard.check(s.end, vals, last=None if s.total is None else s.total - 1)
        except StartMismatch as e:
            self._begin_stop(P.Reason.POSITION, str(e))
            return
        except LimitViolation as e:
            self._begin_stop(P.Reason.LIMIT, str(e))
            return
        R = s.ring.shape[0]
        idx = np.arange(s.end, s.end + vals.shape[0]) % R
        s.ring[idx] = vals
        s.end += vals.shape[0]
        s.dry_since = None

    def _start(self, m: P.Start) -> None:
        s = self._session()
        if self.state != P.RigState.READY:
            self._send_status()  # a retransmitted START, or refused (state and reason say)
            return
        if self.latch.latched:
            self.reason, self.text = P.Reason.LATCHED, self._latched_text()
            self.state = P.RigState.STOPPED
            self._send_status()
            return
        if len(m.aim) != self._nj or s.end == 0 or m.total < s.end or \
                m.total > P.MAX_INDEX // 2:
            self.stats.rejected_batch += 1
            self._send_status()
            return
        s.total = m.total
        if s.end == s.total:
            guard = s.guard
            assert guard is not None   # made with the first set-point (end > 0)
            try:
                guard.check_hold()
            except LimitViolation as e:
                self._begin_stop(P.Reason.LIMIT, str(e))
                return
        self.loop.set_aim(np.array(m.aim))
        self.lateness = Lateness(self.spec.period)
        self.state = P.RigState.RUNNING
        s.t0 = time.monotonic()
        self._u_prev = self._u_last = None
        self._log_event("start", total=m.total, aim=list(m.aim))
        self._send_status()

    # ------------------------------------------------------------------ servo loop
    def _tick(self, u: np.ndarray) -> None:
        s = self._session()
        k = s.hn
        try:
            vals, valid, qd, _, _ = self.loop.tick(u)
        except SimulationError as e:
            self._u_last = None
            self._begin_stop(P.Reason.INTERNAL, str(e))
            return
        self._u_prev, self._u_last = self._u_last, u
        self.held = np.array(u, float)
        H = self.opt.history
        s.hv[k % H], s.hok[k % H] = vals, valid
        s.hn += 1
        self.stats.samples_played += 1
        if s.log is not None:
            try:
                s.log.samples_batch(k, u[None, :], vals[None, :], valid[None, :],
                                    self.state.name)
            except LogWriteError as e:
                self._log_failed(e)
                return
        if self.state == P.RigState.RUNNING:
            try:
                check_feedback(self.spec, k, u, vals, valid, what="emulator")
                for j, lim in enumerate(self.spec.limits):
                    ch = self.spec.channels[j]
                    vj = qd[j]
                    bound = lim.velocity * self.opt.velocity_margin
                    if abs(vj) > bound:
                        raise LimitViolation(
                            ch.name, k, "velocity", float(vj), bound, what="emulator",
                            ts=self.spec.period, unit=lim.unit,
                            rule=f"|measured velocity| must be <= {self.opt.velocity_margin:g} × "
                                 f"{lim.velocity:.6g} {lim.unit}/s = {bound:.6g} {lim.unit}/s")
            except LimitViolation as e:
                self._begin_stop(P.Reason.LIMIT, str(e))

    def _run_ticks(self, now: float) -> None:
        s = self._session()
        if self.state == P.RigState.RUNNING:
            T = self.spec.period
            total = s.total
            assert total is not None   # START set it before the rig ran
            if self.realtime:
                due = int((now - s.t0) / T) + 1 - s.played
                due = min(due, 64)
            else:
                due = 256
            for _ in range(max(0, due)):
                if self.state != P.RigState.RUNNING:
                    break
                k = s.played
                if k >= total:
                    self._done(now)
                    break
                if k >= s.end:
                    if self.realtime:
                        self._begin_stop(P.Reason.BUFFER_DRY,
                                         f"set-point buffer ran dry at sample {k} of {total}")
                    elif s.dry_since is None:
                        s.dry_since = now
                    elif now - s.dry_since > self.opt.dry_timeout:
                        self._begin_stop(P.Reason.BUFFER_DRY,
                                         f"set-point buffer ran dry at sample {k} of {total} "
                                         f"(nothing new for {self.opt.dry_timeout:g} s)")
                    break
                if self.realtime:
                    late = now - (s.t0 + k * T)
                    self.lateness.add(late)
                    if late > self.opt.max_lateness:
                        self._begin_stop(
                            P.Reason.OVERRUN,
                            f"servo tick {k} played {late * 1e3:.3g} ms late, more than the "
                            f"{self.opt.max_lateness * 1e3:g} ms the rig tolerates (the "
                            f"emulator's loop stalled; {self.lateness.late_ticks} ticks late "
                            f"by more than one period so far)")
                        break
                self._tick(s.ring[k % s.ring.shape[0]])
                s.played += 1
                if s.played >= total and self.state == P.RigState.RUNNING:
                    self._done(now)   # at once: the adapter has the last sample now
                    break
        if self.state == P.RigState.STOPPING:
            n = 64 if self.realtime else StopRamp.max_length(self.spec)
            for _ in range(n):
                self._tick(self._stop_ramp().next())
                if self.state != P.RigState.STOPPING:
                    break
                if self._stop_ramp().done:
                    self._finish_ramp()
                    break

    def _done(self, now: float) -> None:
        """Every set-point played: DONE, holding the last one."""
        s = self._session()
        self.state = P.RigState.DONE
        s.ended_at = now
        self._flush_states()
        self._log_event("done", played=s.played, **self.lateness.as_dict())
        self._send_status()

    def _finish_ramp(self) -> None:
        """Play what is left of a stop ramp at once (the adapter is leaving) and hold."""
        if self.state != P.RigState.STOPPING:
            return
        for _ in range(StopRamp.max_length(self.spec)):
            if self._stop_ramp().done:
                break
            self._tick(self._stop_ramp().next())
            if self.state != P.RigState.STOPPING:
                return
        self.state = P.RigState.STOPPED
        if self.s:
            self.s.ended_at = time.monotonic()
        self._flush_states()
        self._send_status()

    def _watchdog(self, now: float) -> None:
        for a, p in list(self.pending.items()):
            if now - p.last_rx > self.opt.linger:
                self._drop_pending(a)
        s = self.s
        if s is None:
            return
        quiet = now - s.last_rx
        if self.state in (P.RigState.READY, P.RigState.RUNNING):
            if quiet > self.opt.supervision_timeout and s.sock is not None:
                # the rig itself may have paused since it last read: what queued meanwhile
                # proves the link (its kernel arrival time is what counts)
                for data, addr, arrival in receive(s.sock, 1024):
                    self._handle(data, addr, arrival)
                if self.s is not s:
                    return
                quiet = now - s.last_rx
            if quiet > self.opt.supervision_timeout:
                self._begin_stop(P.Reason.LINK_QUIET,
                                 f"nothing authentic from the adapter for {quiet:.3g} s "
                                 f"(supervision timeout {self.opt.supervision_timeout:g} s)")
            else:
                gap = s.window.gap_report(now, self.opt.max_seq_gap, "the adapter")
                if gap is not None:
                    self._begin_stop(P.Reason.SEQUENCE_GAP, gap)
        if (self.state in (P.RigState.STOPPED, P.RigState.ESTOPPED, P.RigState.DONE)
                and quiet > self.opt.linger):
            self._end_session()

    # ------------------------------------------------------------------ main loop
    def poll(self, wait: float = 0.0) -> None:
        """One loop iteration: receive, watchdog, run due ticks, send."""
        s = self.s
        busy = s is not None and self.state in (P.RigState.RUNNING, P.RigState.STOPPING) and (
            self.realtime or s.played < s.end or self.state == P.RigState.STOPPING)
        timeout = 0.0 if busy else wait
        if self.realtime and self.state == P.RigState.RUNNING and s is not None:
            timeout = min(wait, max(0.0, s.t0 + s.played * self.spec.period - time.monotonic()))
        own = [x.sock for x in ([s] if s is not None else []) + list(self.pending.values())
               if x.sock is not None]
        select.select(own + [self.sock], [], [], timeout)
        for i, sock in enumerate(own):   # the peer first, all of it; then pending ones
            for data, addr, arrival in receive(sock, 1024 if i == 0 and s is not None else 16):
                self._handle(data, addr, arrival)
        s = self.s
        busy = s is not None
        for data, addr, arrival in receive(self.sock, 64 if busy else 512):  # everyone else
            self._handle(data, addr, arrival)
        now = time.monotonic()
        self._watchdog(now)
        s = self.s
        if s is None:
            return
        self._run_ticks(now)
        s = self.s
        if s is None:
            return
        if self.state in (P.RigState.RUNNING, P.RigState.STOPPING):
            backlog = s.hn - s.pending_first
            if backlog >= self._batch_max or not self.realtime or \
                    now - s.last_state_tx >= self.opt.state_interval:
                self._flush_states()
        starving = self.state == P.RigState.RUNNING and s.played >= s.end
        if now - self._last_status >= (min(self.opt.status_interval, 0.005) if starving
                                       else self.opt.status_interval):
            self._send_status()   # more often while the buffer is dry: the adapter must know

    def serve(self, stop=None, max_sessions: int | None = None,
              max_wall: float | None = None) -> None:
        """Serve until ``stop`` (a threading.Event) is set, ``max_sessions`` sessions ended,
        or ``max_wall`` s passed."""
        t_end = None if max_wall is None else time.monotonic() + max_wall
        while not self._closed:
            if stop is not None and stop.is_set():
                break
            if max_sessions is not None and self.stats.sessions >= max_sessions:
                break
            if t_end is not None and time.monotonic() > t_end:
                break
            self.poll(wait=0.01)
        self.close()

    def close(self) -> None:
        self._drop_pending()
        if self.s is not None:
            if self.state in (P.RigState.RUNNING, P.RigState.READY):
                self._begin_stop(P.Reason.REQUESTED, "emulator closed")
            self._finish_ramp()
            self._end_session()
        if not self._closed:
            self._closed = True
            self.sock.close()


def add_emulate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("rig", choices=list(rig_names()), help="the rig to emulate")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: loopback only; any other address "
                        "needs --key)")
    p.add_argument("--port", type=int, default=47800,
                   help="UDP port to bind, 0–65535 (default 47800; 0 = any free port, printed)")
    p.add_argument("--key", type=Path, default=None,
                   help="pre-shared key file (hex, mode 0600; `twinrig keygen FILE` makes one); "
                        "the adapter needs the same file")
    p.add_argument("--insecure-loopback", action="store_true",
                   help="no authentication (integrity check only): allowed on a loopback "
                        "address only")
    p.add_argument("--realtime", action="store_true",
                   help="pace the servo loop by the wall clock at the rig's period "
                        "(default: unpaced, as fast as set-points arrive)")
    p.add_argument("--initial", default=None, metavar="home|PLAN_DIR|V1,V2,...",
                   help="where the emulated rig stands at start-up: 'home' (the scene's home "
                        "keyframe, default), a plan folder (its first set-point), or one value "
                        "per joint (rad or m)")
    p.add_argument("--log", type=Path, default=None,
                   help="write the emulator's run log (JSON lines) to this file (checked "
                        "writable at start; one file per session, at most 30 a minute)")
    p.add_argument("--sessions", type=int, default=None,
                   help="exit after this many sessions (default: serve until interrupted)")
    p.add_argument("--max-wall", type=float, default=None,
                   help="exit after this many seconds (default: no limit)")
    p.add_argument("--supervision-timeout", type=float, default=0.1,
                   help="stop the rig when nothing authentic came from the adapter this long, "
                        "whatever its buffer holds, s, in [0.005, 2] (default 0.1)")
    p.add_argument("--dry-timeout", type=float, default=0.5,
                   help="watchdog (unpaced): stop when the buffer stays empty this long, s, "
                        "in [0.01, 10] (default 0.5)")
    p.add_argument("--max-lateness", type=float, default=0.05,
                   help="(--realtime) a servo tick later than this is an OVERRUN stop, s, in "
                        "[0.001, 1] (default 0.05)")


def check_port(name: str, port: object) -> int:
    """A UDP port to bind: a whole number in 0–65535 (0: any free port); ParameterError."""
    if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 0 <= port <= 65535:
        raise ParameterError(f"{name} must be a whole number in 0–65535 (0: any free port), "
                             f"got {port!r}")
    return int(port)


def parse_initial(spec: RigSpec, text: str | None) -> np.ndarray | None:
    """``--initial``: None/'home' → None; a plan folder → its first set-point; else one
    comma-separated value per joint."""
    if text is None or text == "home":
        return None
    p = Path(text)
    if p.is_file():
        from planners.plan import not_a_plan_folder
        raise ParameterError(f"--initial {not_a_plan_folder(p)}")
    if p.is_dir():
        from planners.plan import Plan
        from hw.limits import command_matrix
        plan = Plan.load(p)
        return command_matrix(spec, plan.joints, plan.commands())[0]
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError(f"--initial must be 'home', a plan folder or {spec.n_joints} "
                             f"comma-separated numbers ({', '.join(spec.joints)}), got "
                             f"{text!r}") from None
    if len(vals) != spec.n_joints:
        raise ParameterError(f"--initial needs {spec.n_joints} values ({', '.join(spec.joints)}),"
                             f" got {len(vals)}")
    return np.array(vals)


def emulate_from_args(args: argparse.Namespace) -> int:
    """``twinrig emulate``: every option is checked (naming it, with unit and rule) first."""
    spec = rig_spec(args.rig)
    check_port("--port", args.port)
    sessions = None if args.sessions is None else positive_int("--sessions", args.sessions)
    max_wall = None if args.max_wall is None else positive("--max-wall", args.max_wall, "s")
    options = EmulatorOptions(
        supervision_timeout=in_range("--supervision-timeout", args.supervision_timeout,
                                     0.005, 2.0, "s"),
        dry_timeout=in_range("--dry-timeout", args.dry_timeout, 0.01, 10.0, "s"),
        max_lateness=in_range("--max-lateness", args.max_lateness, 0.001, 1.0, "s"))
    key = P.load_key(args.key) if args.key is not None else None
    initial = parse_initial(spec, args.initial)
    if args.log is not None:
        check_log_file(args.log, "--log")    # never a file not a log; writable, before any work
    emu = Emulator(spec, args.host, args.port, realtime=args.realtime, options=options,
                   log=args.log, key=key, insecure_loopback=args.insecure_loopback,
                   initial=initial, console=lambda line: print(line, flush=True))
    for line in startup_lines(emu, args):
        print(line, flush=True)
    try:
        emu.serve(max_sessions=sessions, max_wall=max_wall)
    except KeyboardInterrupt:
        emu.close()
    print(f"emulator closed: {emu.stats.sessions} sessions, {len(emu.stats.stops)} stops"
          + (f"; latched {P.Reason(emu.latch.reason).name}: {emu.latch.text} (the rig refuses "
             f"every run until `twinrig reset {spec.name}`)" if emu.latch.latched else ""),
          flush=True)
    return 0


def startup_lines(emu: Emulator, args: argparse.Namespace) -> list[str]:
    """What ``twinrig emulate`` prints when it starts: where it listens (the first line,
    ``listening on HOST:PORT (...)``, which scripts parse), the rig, the authentication, the
    watchdogs, where it logs and where it stands."""
    spec = emu.spec
    host, port = emu.address
    auth = (f"authenticated with the key in {str(args.key)!r}" if args.key is not None
            else "UNAUTHENTICATED (--insecure-loopback: anyone on this machine can send it "
                 "datagrams)")
    joints = ", ".join(f"{lim.name} [{lim.lower:.6g}, {lim.upper:.6g}] {lim.unit}"
                       for lim in spec.limits)
    return [
        f"listening on {host}:{port} (UDP, rig {spec.name}, twinrig protocol "
        f"{P.VERSION}; loopback only: {'yes' if P.is_loopback(host) else 'NO'})",
        f"  rig: {spec.name}, period {spec.period:g} s, "
        f"{'realtime (paced by the wall clock)' if args.realtime else 'unpaced'}; joints {joints}",
        f"  link: {auth}",
        f"  watchdogs: supervision {emu.opt.supervision_timeout:g} s, dry buffer "
        f"{emu.opt.dry_timeout:g} s" + (f", lateness {emu.opt.max_lateness:g} s"
                                         if args.realtime else ""),
        f"  log: {str(emu.log_path)!r} (one file per session)" if emu.log_path is not None
        else "  log: none (--log FILE to keep one); sessions and stops are printed here",
        "  holding " + ", ".join(f"{j} = {v:.6g}" for j, v in zip(spec.joints, emu.held))
        + (f"; latched {P.Reason(emu.latch.reason).name}" if emu.latch.latched else ""),
    ]


#: How a user starts this module (its errors' prefix, :mod:`models.entry_point`).
PROG = "python -m hw.emulator"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    add_emulate_arguments(p)
    args = p.parse_args(argv)
    return run_program(PROG, lambda: emulate_from_args(args))


if __name__ == "__main__":
    sys.exit(main())
