"""The rig emulator: speaks the protocol (``hw/PROTOCOL.md``) and plays set-points into the
MuJoCo scene at the rig's period, measuring like the real rig.

- One peer at a time: the first valid HELLO makes its sender the peer; datagrams from any
  other address, with another session id, an old sequence number or that do not decode are
  dropped and counted (:attr:`Emulator.stats`).
- Set-points are buffered in order (a batch that would leave a gap is dropped; the adapter
  retransmits from the acknowledged end); every new set-point is checked against the rig's
  position range and velocity limit before it is buffered.
- ``realtime=False`` (default): unpaced, the servo loop plays buffered samples as fast as it
  can (virtual time); ``realtime=True`` paces it by the wall clock at the rig's period.
- Watchdog: the buffer running dry before the last set-point (realtime: at the tick it is
  needed; unpaced: nothing new for ``dry_timeout`` s), no valid datagram from the peer for
  ``link_timeout`` s, a sequence gap of more than ``max_seq_gap`` datagrams, a measured
  excursion (position range, velocity above ``velocity_margin`` × limit, following error),
  or a set-point beyond a limit: a controlled stop (:class:`hw.servo.StopRamp`), then
  STOPPED with the reason sent in STATUS messages.
- Sensors: encoders round to whole pulses, the belt's laser reads only near its aim point
  (the final set-point, sent in START: in the lab the sensor is placed at the target).
- On START the emulated rig is put at rest on set-point 0 (a real rig would have been homed
  there before the run).

Run ``python -m hw.emulator belt --port 0`` (or ``twinrig emulate belt``); it prints
``listening on 127.0.0.1:PORT`` once bound.
"""

from __future__ import annotations

import argparse
import select
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hw import protocol as P
from hw.limits import LimitViolation, check_feedback, check_setpoint
from hw.rigs import RigSpec, rig_spec
from hw.runlog import RunLogWriter
from hw.servo import ServoLoop, StopRamp
from models.errors import ParameterError, TwinrigError
from models.validate import positive, positive_int
from sim.scene import SimulationError


@dataclass(frozen=True)
class EmulatorOptions:
    """Watchdog and buffer settings (s unless stated).

    Attributes:
        capacity: set-points buffered ahead of the servo loop (default: 0.5 s of samples,
            at least 256).
        link_timeout: stop when nothing valid came from the peer for this long.
        dry_timeout: (unpaced) stop when the buffer stayed empty this long before the end.
        max_seq_gap: stop when this many datagrams in a row were lost.
        velocity_margin: measured |velocity| may exceed the limit by this factor.
        status_interval: STATUS heartbeat period to the peer.
        state_interval: (realtime) longest wait before a partial STATE batch is sent.
        linger: after a stop or the end, forget the session if the peer stays quiet this long.
    """

    capacity: int | None = None
    link_timeout: float = 0.5
    dry_timeout: float = 0.5
    max_seq_gap: int = 16
    velocity_margin: float = 1.25
    status_interval: float = 0.05
    state_interval: float = 0.002
    linger: float = 2.0

    def __post_init__(self) -> None:
        for k in ("link_timeout", "dry_timeout", "status_interval", "state_interval", "linger"):
            object.__setattr__(self, k, positive(k, getattr(self, k), "s"))
        object.__setattr__(self, "velocity_margin",
                           positive("velocity_margin", self.velocity_margin))


@dataclass
class EmulatorStats:
    """Counters of what the emulator received and did."""

    received: int = 0
    rejected_decode: int = 0
    rejected_foreign: int = 0
    rejected_session: int = 0
    rejected_old_seq: int = 0
    rejected_batch: int = 0
    sessions: int = 0
    samples_played: int = 0
    stops: list[tuple[str, str]] = field(default_factory=list)


class Emulator:
    """A rig emulator on a UDP socket.

    Args:
        spec: the rig. host, port: address to bind (loopback by default; port 0 = any free).
        realtime: pace the servo loop by the wall clock. options: watchdog settings.
        log: path of a run log (JSON lines) the emulator writes per session (suffix
            ``.<n>`` added from the second session on).
    """

    def __init__(self, spec: RigSpec, host: str = "127.0.0.1", port: int = 0,
                 realtime: bool = False, options: EmulatorOptions | None = None,
                 log: str | Path | None = None) -> None:
        self.spec = spec
        self.realtime = realtime
        self.opt = options or EmulatorOptions()
        cap = self.opt.capacity
        self.capacity = int(cap) if cap else max(256, int(round(0.5 / spec.period)))
        self.loop = ServoLoop(spec, measure=True)
        self.log_path = Path(log) if log else None
        port = check_port("port", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except (OSError, OverflowError) as e:
            self.sock.close()
            raise ParameterError(f"emulator cannot bind {host}:{port}: {e}") from None
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.stats = EmulatorStats()
        self._nc, self._nj = spec.n_channels, spec.n_joints
        self._batch_max = P.max_states(self._nc)
        self._closed = False
        self.jitter: list[float] = []   # realtime: tick lateness, s (for the benchmark)
        self._new_session_state()
        self.peer: tuple[str, int] | None = None

    # ------------------------------------------------------------------ session state
    def _new_session_state(self) -> None:
        self.state = P.RigState.IDLE
        self.reason, self.text = P.Reason.NONE, ""
        self.session = 0
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._buf: list[np.ndarray] = []
        self._total: int | None = None
        self._played = 0
        self._hist_v: list[np.ndarray] = []
        self._hist_ok: list[np.ndarray] = []
        self._pending_first = 0
        self._last_rx = time.monotonic()
        self._last_status = 0.0
        self._last_state_tx = time.monotonic()
        self._dry_since: float | None = None
        self._ramp: StopRamp | None = None
        self._t0 = 0.0
        self._ended_at: float | None = None
        self._log: RunLogWriter | None = None
        self._u_prev: np.ndarray | None = None
        self._u_last: np.ndarray | None = None

    # ------------------------------------------------------------------ sending
    def _send(self, msg: P.Message) -> None:
        if self.peer is None:
            return
        self._tx_seq = (self._tx_seq + 1) & 0xFFFFFFFF
        try:
            self.sock.sendto(P.encode(msg, self.session, self._tx_seq), self.peer)
        except OSError:
            pass  # a dead peer (ICMP unreachable) must not kill the rig

    def _send_status(self) -> None:
        self._send(P.Status(self.state, self.reason, len(self._buf), self._played, self.text))
        self._last_status = time.monotonic()

    def _flush_states(self) -> None:
        """Send the samples not yet sent (in as many STATE datagrams as needed)."""
        end = len(self._hist_v)
        while self._pending_first < end:
            n = min(self._batch_max, end - self._pending_first)
            self._send_state_range(self._pending_first, n)
            self._pending_first += n
        self._last_state_tx = time.monotonic()

    def _send_state_range(self, first: int, n: int) -> None:
        v = np.array(self._hist_v[first:first + n])
        ok = np.array(self._hist_ok[first:first + n])
        self._send(P.State(self.state, self.reason, len(self._buf), first, v, ok))

    # ------------------------------------------------------------------ stopping
    def _begin_stop(self, reason: P.Reason, text: str, emergency: bool = False) -> None:
        if self.state not in (P.RigState.READY, P.RigState.RUNNING):
            return
        self._flush_states()
        self.reason, self.text = reason, text
        self.stats.stops.append((reason.name, text))
        if self._log:
            self._log.event("stop", reason=reason.name, text=text, sample=self._played,
                            emergency=emergency)
        if emergency or self.state == P.RigState.READY or self._u_last is None:
            self.state = P.RigState.ESTOPPED if emergency else P.RigState.STOPPED
            self._ended_at = time.monotonic()
        else:
            self._ramp = StopRamp(self.spec, self._u_last, self._u_prev)
            self.state = P.RigState.STOPPING
        self._send_status()

    def _end_session(self) -> None:
        if self._log:
            self._log.event("end", state=self.state.name, reason=self.reason.name, text=self.text,
                            played=self._played)
            self._log.close()
        self._new_session_state()
        self.peer = None

    # ------------------------------------------------------------------ receiving
    def _handle(self, data: bytes, addr: tuple[str, int]) -> None:
        self.stats.received += 1
        try:
            pkt = P.decode(data)
        except P.ProtocolError:
            self.stats.rejected_decode += 1
            return
        if isinstance(pkt.msg, P.Hello):
            self._hello(pkt, addr)
            return
        if addr != self.peer:
            self.stats.rejected_foreign += 1
            return
        if pkt.session != self.session:
            self.stats.rejected_session += 1
            return
        if self._rx_seq is not None:
            if not P.seq_after(pkt.seq, self._rx_seq):
                self.stats.rejected_old_seq += 1
                return
            gap = P.seq_distance(pkt.seq, self._rx_seq) - 1
            self._rx_seq = pkt.seq
            self._last_rx = time.monotonic()
            if gap > self.opt.max_seq_gap:
                self._begin_stop(P.Reason.SEQUENCE_GAP, f"{gap} datagrams from the adapter lost "
                                 f"in a row (more than {self.opt.max_seq_gap})")
        else:
            self._rx_seq = pkt.seq
            self._last_rx = time.monotonic()
        m = pkt.msg
        if isinstance(m, P.Setpoints):
            self._setpoints(m)
        elif isinstance(m, P.Start):
            self._start(m)
        elif isinstance(m, P.Stop):
            self._begin_stop(P.Reason.REQUESTED, f"adapter: {m.text}")
        elif isinstance(m, P.EStop):
            self._begin_stop(P.Reason.ESTOP, f"adapter: {m.text}", emergency=True)
        elif isinstance(m, P.Resend):
            end = min(len(self._hist_v), m.first + m.count)
            k = m.first
            while k < end:
                n = min(self._batch_max, end - k)
                self._send_state_range(k, n)
                k += n
        elif isinstance(m, P.Bye):
            if self.state in (P.RigState.RUNNING, P.RigState.STOPPING):
                self._begin_stop(P.Reason.REQUESTED, "adapter said bye while running")
            self._finish_pending_stop()
            self._send_status()
            self.stats.sessions += 1
            self._end_session()

    def _hello(self, pkt: P.Packet, addr: tuple[str, int]) -> None:
        h: P.Hello = pkt.msg
        busy = self.peer is not None and self.state in (P.RigState.READY, P.RigState.RUNNING,
                                                        P.RigState.STOPPING)
        if busy and (addr != self.peer or pkt.session != self.session):
            self.stats.rejected_foreign += 1
            return
        if self.peer is not None and pkt.session == self.session and addr == self.peer:
            self._send_hello_ack()  # a retransmitted HELLO
            return
        if self.peer is not None:
            self.stats.sessions += 1
            self._end_session()
        mismatch = None
        if h.rig != self.spec.name:
            mismatch = f"this is the {self.spec.name!r} rig, HELLO asked for {h.rig!r}"
        elif (h.n_joints, h.n_channels) != (self._nj, self._nc):
            mismatch = (f"rig {self.spec.name!r} has {self._nj} joints and {self._nc} channels, "
                        f"HELLO says {h.n_joints} and {h.n_channels}")
        elif h.period_ns != P.period_ns(self.spec.period):
            mismatch = (f"rig period is {P.period_ns(self.spec.period)} ns, HELLO says "
                        f"{h.period_ns} ns")
        self.peer, self.session = addr, pkt.session
        self._rx_seq, self._last_rx = pkt.seq, time.monotonic()
        if mismatch:
            self.state, self.reason, self.text = P.RigState.STOPPED, P.Reason.PROTOCOL, mismatch
            self._ended_at = time.monotonic()
            self._send_status()
            return
        self.state = P.RigState.READY
        if self.log_path:
            n = self.stats.sessions
            path = self.log_path if n == 0 else self.log_path.with_name(f"{self.log_path.name}.{n}")
            self._log = RunLogWriter(path, {"role": "emulator", **self.spec.as_dict(),
                                            "session": self.session,
                                            "realtime": self.realtime, "peer": list(addr)})
        self._send_hello_ack()

    def _send_hello_ack(self) -> None:
        pos = self.loop.true_position()
        self._send(P.HelloAck(self.spec.name, self._nj, self._nc, P.period_ns(self.spec.period),
                              self.capacity, self.state, tuple(float(x) for x in pos)))

    def _setpoints(self, m: P.Setpoints) -> None:
        if m.values.shape[1] != self._nj:
            self.stats.rejected_batch += 1
            return
        if self.state not in (P.RigState.READY, P.RigState.RUNNING):
            return
        end = len(self._buf)
        if m.first > end:
            self.stats.rejected_batch += 1  # would leave a gap: wait for the retransmission
            return
        vals = m.values[end - m.first:]
        room = self._played + self.capacity - end
        if self._total is not None:
            room = min(room, self._total - end)
        vals = vals[:max(0, room)]
        prev = self._buf[-1] if self._buf else None
        for i, u in enumerate(vals):
            try:
                check_setpoint(self.spec, end + i, u, prev)
            except LimitViolation as e:
                self._begin_stop(P.Reason.LIMIT, str(e))
                return
            self._buf.append(np.array(u, float))
            prev = u
        self._dry_since = None

    def _start(self, m: P.Start) -> None:
        if self.state != P.RigState.READY:
            if self.state in (P.RigState.RUNNING, P.RigState.DONE):
                self._send_status()  # a retransmitted START
            return
        if len(m.aim) != self._nj or not self._buf or m.total < len(self._buf):
            self.stats.rejected_batch += 1
            self._send_status()
            return
        self._total = m.total
        self.loop.reset(self._buf[0], np.array(m.aim))
        self.state = P.RigState.RUNNING
        self._t0 = time.monotonic()
        if self._log:
            self._log.event("start", total=m.total, aim=list(m.aim))
        self._send_status()

    # ------------------------------------------------------------------ servo loop
    def _tick(self, u: np.ndarray, k: int) -> None:
        try:
            vals, valid, qd, _, _ = self.loop.tick(u)
        except SimulationError as e:
            self._u_last = None
            self._begin_stop(P.Reason.INTERNAL, str(e))
            return
        self._u_prev, self._u_last = self._u_last, u
        self._hist_v.append(vals)
        self._hist_ok.append(valid)
        self.stats.samples_played += 1
        if self._log:
            self._log.samples_batch(k, u[None, :], vals[None, :], valid[None, :], self.state.name)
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
        if self.state == P.RigState.RUNNING:
            if self.realtime:
                due = int((now - self._t0) / self.spec.period) + 1 - self._played
                due = min(due, 64)
            else:
                due = 256
            for _ in range(max(0, due)):
                if self.state != P.RigState.RUNNING:
                    break
                k = self._played
                if k >= self._total:
                    self.state = P.RigState.DONE
                    self._ended_at = now
                    self._flush_states()
                    if self._log:
                        self._log.event("done", played=k)
                    self._send_status()
                    break
                if k >= len(self._buf):
                    if self.realtime:
                        self._begin_stop(P.Reason.BUFFER_DRY,
                                         f"set-point buffer ran dry at sample {k} of {self._total}")
                    elif self._dry_since is None:
                        self._dry_since = now
                    elif now - self._dry_since > self.opt.dry_timeout:
                        self._begin_stop(P.Reason.BUFFER_DRY,
                                         f"set-point buffer ran dry at sample {k} of {self._total} "
                                         f"(nothing new for {self.opt.dry_timeout:g} s)")
                    break
                if self.realtime:
                    self.jitter.append(now - (self._t0 + k * self.spec.period))
                self._tick(self._buf[k], k)
                self._played += 1
        if self.state == P.RigState.STOPPING:
            n = 64 if self.realtime else StopRamp.max_length(self.spec)
            for _ in range(n):
                u = self._ramp.next()
                self._tick(u, len(self._hist_v))
                if self._ramp.done:
                    self._finish_pending_stop()
                    break

    def _finish_pending_stop(self) -> None:
        if self.state == P.RigState.STOPPING:
            self.state = P.RigState.STOPPED
            self._ended_at = time.monotonic()
            self._flush_states()
            self._send_status()

    def _watchdog(self, now: float) -> None:
        if self.peer is None:
            return
        quiet = now - self._last_rx
        if self.state in (P.RigState.READY, P.RigState.RUNNING) and quiet > self.opt.link_timeout:
            self._begin_stop(P.Reason.LINK_QUIET, f"nothing from the adapter for {quiet:.3g} s "
                             f"(link timeout {self.opt.link_timeout:g} s)")
        if (self.state in (P.RigState.STOPPED, P.RigState.ESTOPPED, P.RigState.DONE)
                and quiet > self.opt.linger):
            self.stats.sessions += 1
            self._end_session()

    # ------------------------------------------------------------------ main loop
    def poll(self, wait: float = 0.0) -> None:
        """One loop iteration: receive, run due ticks, send, watchdog."""
        busy = self.state in (P.RigState.RUNNING, P.RigState.STOPPING) and (
            self.realtime or self._played < len(self._buf) or self.state == P.RigState.STOPPING)
        timeout = 0.0 if busy else wait
        if self.realtime and self.state == P.RigState.RUNNING:
            timeout = min(wait, max(0.0, self._t0 + self._played * self.spec.period
                                    - time.monotonic()))
        r, _, _ = select.select([self.sock], [], [], timeout)
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self._handle(data, addr)
        now = time.monotonic()
        self._run_ticks(now)
        if self.state in (P.RigState.RUNNING, P.RigState.STOPPING):
            backlog = len(self._hist_v) - self._pending_first
            if backlog >= self._batch_max or not self.realtime or \
                    now - self._last_state_tx >= self.opt.state_interval:
                self._flush_states()
        if self.peer is not None and now - self._last_status >= self.opt.status_interval:
            self._send_status()
        self._watchdog(now)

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
        if self._log:
            self._log.event("end", state=self.state.name, reason=self.reason.name,
                            text=self.text or "emulator closed", played=self._played)
            self._log.close()
            self._log = None
        if not self._closed:
            self._closed = True
            self.sock.close()


def add_emulate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("rig", choices=["belt", "arms", "gantry"], help="the rig to emulate")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: loopback only)")
    p.add_argument("--port", type=int, default=47800,
                   help="UDP port to bind, 0–65535 (default 47800; 0 = any free port, printed)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the servo loop by the wall clock at the rig's period "
                        "(default: unpaced, as fast as set-points arrive)")
    p.add_argument("--log", type=Path, default=None,
                   help="write the emulator's run log (JSON lines) to this file")
    p.add_argument("--sessions", type=int, default=None,
                   help="exit after this many sessions (default: serve until interrupted)")
    p.add_argument("--max-wall", type=float, default=None,
                   help="exit after this many seconds (default: no limit)")
    p.add_argument("--link-timeout", type=float, default=0.5,
                   help="watchdog: stop when the adapter is quiet this long, s (default 0.5)")
    p.add_argument("--dry-timeout", type=float, default=0.5,
                   help="watchdog (unpaced): stop when the buffer stays empty this long, s "
                        "(default 0.5)")


def check_port(name: str, port: object) -> int:
    """A UDP port to bind: a whole number in 0–65535 (0: any free port); ParameterError."""
    if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 0 <= port <= 65535:
        raise ParameterError(f"{name} must be a whole number in 0–65535 (0: any free port), "
                             f"got {port!r}")
    return int(port)


def emulate_from_args(args: argparse.Namespace) -> int:
    """``twinrig emulate``: every option is checked (naming it, with unit and rule) first."""
    spec = rig_spec(args.rig)
    check_port("--port", args.port)
    sessions = None if args.sessions is None else positive_int("--sessions", args.sessions)
    max_wall = None if args.max_wall is None else positive("--max-wall", args.max_wall, "s")
    options = EmulatorOptions(link_timeout=positive("--link-timeout", args.link_timeout, "s"),
                              dry_timeout=positive("--dry-timeout", args.dry_timeout, "s"))
    emu = Emulator(spec, args.host, args.port, realtime=args.realtime, options=options,
                   log=args.log)
    host, port = emu.address
    print(f"listening on {host}:{port} (rig {spec.name}, period {spec.period:g} s, "
          f"{'realtime' if args.realtime else 'unpaced'})", flush=True)
    try:
        emu.serve(max_sessions=sessions, max_wall=max_wall)
    except KeyboardInterrupt:
        emu.close()
    for reason, text in emu.stats.stops:
        print(f"stop: {reason}: {text}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hw.emulator", description=__doc__.split("\n")[0])
    add_emulate_arguments(p)
    args = p.parse_args(argv)
    try:
        return emulate_from_args(args)
    except TwinrigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
