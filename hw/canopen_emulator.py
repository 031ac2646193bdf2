"""Emulated CiA 402 drives on a CAN bus: one ``canopen.LocalNode`` per joint, playing the
set-points into the rig's MuJoCo scene at SYNC.

``twinrig emulate <rig> --bus canopen://udp_multicast/<group>`` (or ``python -m
hw.canopen_emulator``) runs, in its own process, one drive per commanded joint with the object
dictionary of ``hw/cia402_servo.eds`` (a generic CiA 402 servo). They behave as drives that
protect themselves, with the encoder quantisation, following error and limits of the UDP
emulator (:mod:`hw.emulator`):

- NMT (boot-up, pre-operational, operational) and SDO access by ``canopen``; the power state
  machine is :class:`hw.cia402.DriveStateMachine`, through the controlword (SDO or RPDO);
  modes other than cyclic synchronous position (8) are refused with an SDO abort.
- At each SYNC every drive in OPERATION ENABLED takes the target of its last RPDO (position
  units = encoder increments, App. C), checked as a stream (:class:`hw.guard.SetpointGuard`:
  range, velocity, acceleration, from the target it held at enable; the first one within the
  joint's start tolerance of where it stands); then the scene advances one period with every
  joint's set-point, and each drive answers with TPDO1 (statusword, position actual: whole
  encoder increments) and TPDO2 (velocity actual).
- Faults: a refused set-point (EMCY 0x8612), a following error beyond the window (0x8611), a
  measured velocity beyond 1.25 × the limit (0x8400), no heartbeat of the master within the
  consumer time 0x1016 (0x8130), no SYNC for ``sync_timeout`` s while enabled (0x8700). A
  faulting drive sends EMCY, goes to FAULT REACTION ACTIVE, decelerates at the joint's
  acceleration limit to rest (:class:`hw.servo.StopRamp`; on its own clock when the SYNCs
  stop) and latches FAULT until a fault reset. Quick stop ramps the same way.
- Injected faults (``--fault``, repeatable): ``emcy:JOINT@K`` (that drive faults at its K-th
  enabled SYNC, EMCY 0x2310), ``heartbeat:JOINT@K`` (that drive's heartbeat stops, the drive
  goes on), ``missing:JOINT`` (no node for that joint), ``sdo-abort:JOINT:0xINDEX`` (an SDO
  write of that object is aborted, 0x06090030), ``bus-off@K`` (at the K-th SYNC the bus
  controller goes bus-off: nothing more is sent or received; every moving drive ramps to rest
  on its own and faults, 0x8140).

Between runs the drives hold where they stopped. The process prints ``drives on URL ...``
once its nodes are on the bus and serves until interrupted or ``--max-wall``.
"""

from __future__ import annotations

import argparse
import re
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hw import cia402 as C
from hw.canopen_bus import (EDS, MASTER_NODE_ID, BusAddress, arrival, encoder_only, open_bus,
                            parse_canopen_url, parse_node_ids)
from hw.guard import SetpointGuard, check_start
from hw.limits import LimitViolation, check_feedback
from hw.rigs import RigSpec, rig_names, rig_spec
from hw.runlog import LogWriteError, RunLogWriter, check_log_file, check_log_path, log_header
from hw.servo import ServoLoop, StopRamp
from models.entry_point import run_program
from models.errors import ParameterError, TwinrigError
from models.validate import in_range, positive

#: SDO abort code of an injected configuration refusal: value range of parameter exceeded.
ABORT_VALUE_RANGE = 0x06090030

_FAULT_FORMS = ("emcy:JOINT@K", "heartbeat:JOINT@K", "missing:JOINT", "sdo-abort:JOINT:0xINDEX",
                "bus-off@K")


@dataclass(frozen=True)
class InjectedFault:
    """A fault to inject: ``kind`` (emcy, heartbeat, missing, sdo-abort, bus-off), the joint
    (None for bus-off), the enabled SYNC it happens at (emcy, heartbeat, bus-off) or the
    object index whose SDO write is aborted (sdo-abort)."""

    kind: str
    joint: str | None = None
    at: int | None = None
    index: int | None = None


def parse_fault(spec: RigSpec, text: str) -> InjectedFault:
    """One ``--fault`` value (see the module docstring); ParameterError naming the forms."""
    forms = ", ".join(_FAULT_FORMS)
    m = re.fullmatch(r"(emcy|heartbeat):([^@]+)@(\d+)|missing:(.+)|sdo-abort:([^:]+):(0x[0-9a-fA-F]+)"
                     r"|bus-off@(\d+)", text or "")
    if m is None:
        raise ParameterError(f"--fault must be one of {forms}, got {text!r}")
    joint = m.group(2) or m.group(4) or m.group(5)
    if joint is not None and joint not in spec.joints:
        raise ParameterError(f"--fault {text!r}: rig {spec.name!r} has no joint {joint!r}; joints: "
                             f"{', '.join(spec.joints)}")
    if m.group(1):
        return InjectedFault(m.group(1), joint, at=int(m.group(3)))
    if m.group(4):
        return InjectedFault("missing", joint)
    if m.group(5):
        return InjectedFault("sdo-abort", joint, index=int(m.group(6), 16))
    return InjectedFault("bus-off", None, at=int(m.group(7)))


class _Drive:
    """One emulated drive: its node, the joint it moves, its state machine and guards."""

    def __init__(self, spec: RigSpec, j: int, node, units: C.DriveUnits) -> None:
        self.j, self.node, self.units = j, node, units
        lim = spec.limits[j]
        self.name = lim.name
        # the drive checks its targets in whole increments: a difference of rounded values is
        # off by up to one increment per rounding (range ½, velocity 1, acceleration 2
        # increments per period^k), which the limits admit on top of the rig's
        q, T = 1.0 / units.cf, spec.period
        own = replace(lim, lower=lim.lower - 0.5 * q, upper=lim.upper + 0.5 * q,
                      velocity=lim.velocity + q / T, acceleration=lim.acceleration + 2 * q / T**2)
        self.sub = replace(spec, limits=(own,), channels=(spec.encoder(lim.name),), laser_aim={})
        self.sm = C.DriveStateMachine()
        self.target = 0                    # position units, last RPDO / SDO
        self.mode = 0
        self.error_code = 0
        self.error_register = 0
        self.counts = 0                    # position actual, position units
        self.vel_counts = 0
        self.guard: SetpointGuard | None = None
        self.ramp: StopRamp | None = None
        self.k = 0                         # enabled SYNCs played
        self.u_last: float | None = None
        self.u_prev: float | None = None
        self.heartbeat_dead = False
        self.abort_index: int | None = None
        self.fault_at: int | None = None
        self.hb_fault_at: int | None = None
        self.enabled_at = 0.0

    @property
    def id(self) -> int:
        return int(self.node.id)

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"


class EmulatedDrives:
    """The drives of ``spec`` on the bus at ``addr`` (see the module docstring).

    Args:
        spec: the rig. addr: the bus. node_ids: joint → node id. faults: injected faults.
        initial: (n_joints,) where the rig stands at start-up (default: the scene's home).
        log: path of the drives' run log (JSON lines, samples at every SYNC, events).
        sync_timeout: an enabled drive without SYNC this long faults (0x8700), s.
    """

    def __init__(self, spec: RigSpec, addr: BusAddress, node_ids: dict[str, int],
                 faults: tuple[InjectedFault, ...] = (), initial: np.ndarray | None = None,
                 log: str | Path | None = None, sync_timeout: float = 0.5) -> None:
        import canopen
        encoder_only(spec)
        self.spec, self.addr = spec, addr
        self.sync_timeout = in_range("sync timeout", sync_timeout, 0.01, 10.0, "s")
        self.lock = threading.RLock()
        self.loop = ServoLoop(spec, measure=True)
        if initial is None:
            self.held = self.loop.reset_home()
        else:
            self.held = np.asarray(initial, float).reshape(-1).copy()
            if self.held.shape != (spec.n_joints,):
                raise ParameterError(f"initial position must have {spec.n_joints} values")
            self.loop.reset(self.held)
        self.log_path = check_log_path(log) if log else None
        self.log: RunLogWriter | None = None
        self._log_failed = False
        self.events: list[tuple[str, str]] = []
        self.bus_off_at = next((f.at for f in faults if f.kind == "bus-off"), None)
        self.bus_off = False
        self.sync_count = 0
        self.last_sync = time.monotonic()
        self.master_hb: float | None = None
        self.idle_settle = 0.5
        self._settle_pending = False
        self.units = C.joint_units(spec)
        missing = {f.joint for f in faults if f.kind == "missing"}
        self.network = canopen.Network(open_bus(addr))
        self.drives: list[_Drive] = []
        for j, name in enumerate(spec.joints):
            if name in missing:
                continue
            nid = node_ids[name]
            node = canopen.LocalNode(nid, canopen.import_od(str(EDS), nid))
            d = _Drive(spec, j, node, self.units[j])
            for f in faults:
                if f.joint == name and f.kind == "sdo-abort":
                    d.abort_index = f.index
                elif f.joint == name and f.kind == "emcy":
                    d.fault_at = f.at
                elif f.joint == name and f.kind == "heartbeat":
                    d.hb_fault_at = f.at
            d.counts = d.target = self.units[j].to_counts(self.held[j])
            node.add_read_callback(self._reader(d))
            node.add_write_callback(self._writer(d))
            self.network.add_node(node)
            self.network.subscribe(C.RX_PDO.cob_base + nid, self._rpdo_handler(d))
            self.drives.append(d)
        self.network.subscribe(0, self._on_nmt)   # after each node's own NMT handler
        self.network.subscribe(0x80, self._on_sync)
        self.network.subscribe(0x700 + MASTER_NODE_ID, self._on_master_heartbeat)
        self.network.connect()
        for d in self.drives:
            d.node.nmt.state = "PRE-OPERATIONAL"   # boot-up message, then pre-operational
        self._measure_now()

    # ------------------------------------------------------------------ object access
    def _reader(self, d: _Drive):
        def read(index: int, subindex: int, od) -> int | None:
            with self.lock:
                # a drive not in OPERATION ENABLED holds (and reports as its target) the
                # set-point it stands on, whatever RPDOs it was sent meanwhile
                target = d.target if d.sm.state is C.State.OPERATION_ENABLED else \
                    self.units[d.j].to_counts(self.held[d.j])
                live = {0x6041: d.sm.statusword, 0x6064: d.counts, 0x606C: d.vel_counts,
                        0x607A: target, 0x603F: d.error_code, 0x1001: d.error_register,
                        0x6061: d.mode}
                return live.get(index)
        return read

    def _writer(self, d: _Drive):
        from canopen.sdo import SdoAbortedError

        def write(index: int, subindex: int, od, data: bytes) -> None:
            if self.bus_off:
                raise SdoAbortedError(0x08000020)
            if d.abort_index == index:
                self._event("sdo-abort", f"node {d.id} ({d.name}): SDO write of 0x{index:04X}:"
                                         f"{subindex:02X} aborted (injected, 0x{ABORT_VALUE_RANGE:08X})")
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            with self.lock:
                if index == 0x6060:
                    mode = struct.unpack("<b", data)[0]
                    if mode != C.MODE_CSP:
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                    d.mode = mode
                elif index == 0x6040:
                    self._controlword(d, struct.unpack("<H", data)[0])
                elif index == 0x607A:
                    d.target = struct.unpack("<i", data)[0]
                elif index == 0x60C2 and subindex == 2:
                    # the emulated scene advances one rig period per SYNC: no other period
                    raw = d.node.data_store.get(0x60C2, {}).get(1)
                    value = raw[0] if raw else 0
                    period = value * 10.0 ** struct.unpack("<b", data)[0]
                    if abs(period - self.spec.period) > 1e-9 * self.spec.period:
                        self._event("sdo-abort", f"node {d.id} ({d.name}): interpolation period "
                                                 f"{period:g} s refused: this drive runs at the "
                                                 f"rig's {self.spec.period:g} s")
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
        return write

    def _rpdo_handler(self, d: _Drive):
        def on_rpdo(can_id: int, data: bytearray, timestamp: float) -> None:
            if self.bus_off or not d.operational:
                return
            try:
                target, cw = C.RX_PDO.unpack(bytes(data))
            except (ValueError, struct.error):
                return   # a malformed RPDO is not processed (a real drive: EMCY 0x8210)
            with self.lock:
                d.target = target
                self._controlword(d, cw)
        return on_rpdo

    def _controlword(self, d: _Drive, cw: int) -> None:
        before = d.sm.state
        after = d.sm.controlword(cw)
        if after is before:
            return
        self._event("state", f"node {d.id} ({d.name}): {before.value} -> {after.value}")
        if before is C.State.OPERATION_ENABLED:
            self._settle_pending = True
        if after is C.State.OPERATION_ENABLED:
            d.guard = SetpointGuard(d.sub, self.held[d.j:d.j + 1], what="emulator")
            d.k = 0
            d.enabled_at = time.monotonic()
            d.u_last = d.u_prev = None
            d.ramp = None
            self._open_log()
        elif after is C.State.QUICK_STOP_ACTIVE:
            self._begin_ramp(d)

    def _mapping_error(self, d: _Drive) -> str | None:
        """What is wrong with the PDO configuration the master wrote (None: the drive
        supports it): the drive implements the layer's RPDO1, TPDO1 and TPDO2, synchronous."""
        store = d.node.data_store
        for pdo in (C.RX_PDO, *C.TX_PDOS):
            def word(index: int, sub: int, fmt: str = "<I") -> int | None:
                raw = store.get(index, {}).get(sub)
                return None if raw is None else int(struct.unpack(fmt, raw)[0])
            n = word(pdo.map_index, 0, "<B")
            got = tuple(word(pdo.map_index, s) for s in range(1, (n or 0) + 1))
            if got != pdo.mapping_words():
                return (f"{pdo.name} mapping {[hex(w or 0) for w in got]} is not "
                        f"{[hex(w) for w in pdo.mapping_words()]}")
            if word(pdo.comm_index, 1) != pdo.cob_base + d.id or word(pdo.comm_index, 2, "<B") != 1:
                return f"{pdo.name} is not enabled on COB-ID 0x{pdo.cob_base + d.id:03X}, synchronous"
        return None

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """A drive asked to go operational with a PDO configuration it does not support stays
        pre-operational and says why (EMCY 0x8200, protocol error)."""
        for d in self.drives:
            if d.operational:
                err = self._mapping_error(d)
                if err is not None:
                    d.node.nmt.state = "PRE-OPERATIONAL"
                    self._event("nmt", f"node {d.id} ({d.name}) stays pre-operational: {err}")
                    if not self.bus_off:
                        d.node.emcy.send(0x8200, 0x11, b"\0" * 5)

    def _on_master_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not self.bus_off:
            self.master_hb = max(self.master_hb or 0.0, arrival(timestamp))

    # ------------------------------------------------------------------ faults
    def _event(self, what: str, text: str, **fields) -> None:
        self.events.append((what, text))
        if self.log is not None:
            try:
                self.log.event(what, text=text, **fields)
            except LogWriteError as e:
                self._lost_log(e)

    def _begin_ramp(self, d: _Drive) -> None:
        u_last = self.held[d.j] if d.u_last is None else d.u_last
        d.ramp = StopRamp(d.sub, np.array([u_last]),
                          None if d.u_prev is None else np.array([d.u_prev]))

    def _fault(self, d: _Drive, code: int, text: str) -> None:
        if d.sm.state in (C.State.FAULT, C.State.FAULT_REACTION_ACTIVE):
            return
        moving = d.sm.moving
        d.sm.fault()
        d.error_code = code
        # CiA 301 error register: generic, current, communication (0x81xx), profile (0x8xxx)
        d.error_register = 0x01 | (0x02 if code >> 12 == 0x2 else 0) | \
            (0x10 if code >> 8 == 0x81 else 0x20 if code >> 12 == 0x8 else 0)
        if code == 0x8611:
            d.sm.following_error = True
        self._event("fault", f"node {d.id} ({d.name}): EMCY 0x{code:04X} "
                             f"({C.emcy_meaning(code)}): {text}", code=code, node=d.id)
        if not self.bus_off:
            try:
                d.node.emcy.send(code, d.error_register, struct.pack("<I", d.k) + b"\0")
            except Exception:   # noqa: BLE001 - a failed send is what bus-off means
                pass
        if moving:
            self._begin_ramp(d)
        else:
            d.sm.reaction_done()

    # ------------------------------------------------------------------ the cycle
    def _measure_now(self) -> None:
        vals, _ = self.loop.read_now()
        for d in self.drives:
            d.counts = int(round(vals[d.j] * self.units[d.j].cf))

    def _setpoint(self, d: _Drive) -> float:
        """Joint ``d``'s set-point for this tick (SI)."""
        st = d.sm.state
        if st is C.State.OPERATION_ENABLED:
            x = self.units[d.j].from_counts(d.target)
            guard = d.guard
            assert guard is not None   # made on the transition to OPERATION ENABLED
            try:
                if d.k == 0:   # the first set-point: where the joint stands (its one encoder)
                    q = self.units[d.j].from_counts(d.counts)
                    check_start(d.sub, np.array([q]), np.array([True]), np.array([x]),
                                what="emulator")
                guard.check(d.k, np.array([[x]]))
            except LimitViolation as e:
                self._fault(d, 0x8612, str(e))
                return self._setpoint(d)
            if d.fault_at is not None and d.k >= d.fault_at:
                d.fault_at = None
                self._fault(d, 0x2310, f"injected drive fault at enabled SYNC {d.k}")
                return self._setpoint(d)
            d.k += 1
            return x
        if st in (C.State.QUICK_STOP_ACTIVE, C.State.FAULT_REACTION_ACTIVE) and d.ramp is not None:
            x = float(d.ramp.next()[0])
            if d.ramp.done:
                d.ramp = None
                self._settle_pending = True
                d.sm.reaction_done()
                d.sm.quick_stop_done()
            return x
        if st is C.State.FAULT_REACTION_ACTIVE:
            d.sm.reaction_done()
        return float(self.held[d.j])

    def _tick(self) -> None:
        """One period of the scene with every drive's set-point; then the drives' checks."""
        u = self.held.copy()
        for d in self.drives:
            u[d.j] = self._setpoint(d)
        try:
            vals, valid, qd, _, _ = self.loop.tick(u)
        except Exception as e:   # noqa: BLE001 - a simulator failure is every drive's fault
            for d in self.drives:
                self._fault(d, 0x6100, f"simulator failed: {e}")
            return
        for d in self.drives:
            d.u_prev, d.u_last = d.u_last, float(u[d.j])
            cf = self.units[d.j].cf
            d.counts = int(round(vals[d.j] * cf))
            d.vel_counts = int(round(qd[d.j] * cf))
            if d.sm.state is C.State.OPERATION_ENABLED:
                lim = d.sub.limits[0]
                try:
                    check_feedback(d.sub, d.k - 1, u[d.j:d.j + 1], vals[d.j:d.j + 1],
                                   valid[d.j:d.j + 1], what="emulator")
                except LimitViolation as e:
                    self._fault(d, 0x8611 if e.limit == "following_error" else 0x8612, str(e))
                    continue
                bound = 1.25 * lim.velocity
                if abs(qd[d.j]) > bound:
                    self._fault(d, 0x8400, f"measured velocity {qd[d.j]:.6g} {lim.unit}/s beyond "
                                           f"1.25 × {lim.velocity:.6g} {lim.unit}/s")
        self.held = u
        if self.log is not None:
            st = ",".join(d.sm.state.name for d in self.drives)
            try:
                self.log.samples_batch(self.sync_count - 1, u[None, :], vals[None, :],
                                       valid[None, :], st)
            except LogWriteError as e:
                self._lost_log(e)

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            if self.bus_off:
                return
            self.sync_count += 1
            self.last_sync = max(self.last_sync, arrival(timestamp))
            if self.bus_off_at is not None and self.sync_count > self.bus_off_at and \
                    any(d.sm.moving for d in self.drives):
                self._go_bus_off()
                return
            for d in self.drives:
                if d.hb_fault_at is not None and d.k >= d.hb_fault_at and not d.heartbeat_dead:
                    d.heartbeat_dead = True
                    d.node.nmt.stop_heartbeat()
                    self._event("heartbeat", f"node {d.id} ({d.name}): heartbeat stopped "
                                             f"(injected) at enabled SYNC {d.k}")
            self._tick()
            for d in self.drives:
                if d.operational:
                    self._send_tpdos(d)

    def _send_tpdos(self, d: _Drive) -> None:
        t1, t2 = C.TX_PDOS
        try:
            self.network.send_message(t1.cob_base + d.id, t1.pack(d.sm.statusword, d.counts))
            self.network.send_message(t2.cob_base + d.id, t2.pack(d.vel_counts))
        except Exception as e:   # noqa: BLE001 - python-can's errors on a dead bus
            self._event("bus", f"TPDO of node {d.id} not sent: {type(e).__name__}: {e}")

    def _go_bus_off(self) -> None:
        self.bus_off = True
        for d in self.drives:
            d.node.nmt.stop_heartbeat()
        self._event("bus-off", f"bus controller bus-off (injected) at SYNC {self.sync_count}: "
                               f"nothing more is sent or received")
        for d in self.drives:
            self._fault(d, 0x8140, "bus-off: the drive stops on its own")

    # ------------------------------------------------------------------ supervision
    def _overdue(self, d: _Drive, now: float) -> tuple[int, str] | None:
        """(EMCY code, text) when enabled drive ``d`` misses the master's heartbeat within its
        consumer time (0x1016) or SYNC within the sync timeout; None when all is well."""
        if d.sm.state is not C.State.OPERATION_ENABLED or self.bus_off:
            return None
        word = self._consumer_word(d)
        ms = word & 0xFFFF
        if ms and (word >> 16) & 0x7F == MASTER_NODE_ID and self.master_hb is not None \
                and now - self.master_hb > ms / 1000.0:
            return 0x8130, (f"no heartbeat from the master (node {MASTER_NODE_ID}) for "
                            f"{now - self.master_hb:.3g} s (consumer time {ms} ms)")
        if now - max(self.last_sync, d.enabled_at) > self.sync_timeout:
            return 0x8700, (f"no SYNC for {now - self.last_sync:.3g} s while enabled (sync "
                            f"timeout {self.sync_timeout:g} s)")
        return None

    def watchdog(self) -> None:
        """The drives' own supervision (call every few ms): the master's heartbeat within
        each drive's consumer time, SYNC while enabled; and the stop ramps on the drive's own
        clock once the SYNCs have stopped. Overdue is judged on arrival times, and confirmed
        after the bus's receive thread had 20 ms to handle what queued while this process was
        not running."""
        if any(self._overdue(d, time.monotonic()) for d in self.drives):
            time.sleep(0.02)
        now = time.monotonic()
        with self.lock:
            for d in self.drives:
                late = self._overdue(d, now)
                if late is not None:
                    self._fault(d, *late)
            if self._settle_pending and not any(d.sm.moving for d in self.drives) and \
                    now - self.last_sync > 0.02:
                self._settle_idle()
            ramping = any(d.ramp is not None for d in self.drives)
            if ramping and (self.bus_off or now - self.last_sync > 4 * self.spec.period + 0.02):
                for _ in range(StopRamp.max_length(self.spec) + 1):   # the drive's own clock
                    if not any(d.ramp is not None for d in self.drives):
                        break
                    self._tick()

    def _settle_idle(self) -> None:
        """After a run, the scene goes on holding the last set-point for ``idle_settle`` s of
        virtual time (as the UDP emulator between sessions), so the next run finds the rig at
        rest where it stopped."""
        self._settle_pending = False
        for _ in range(int(round(self.idle_settle / self.spec.period))):
            self.loop.tick(self.held)
        self._measure_now()

    def _consumer_word(self, d: _Drive) -> int:
        try:
            return struct.unpack("<I", d.node.data_store[0x1016][1])[0]
        except KeyError:
            return 0

    def _open_log(self) -> None:
        if self.log_path is None or self.log is not None or self._log_failed:
            return
        try:
            self.log = RunLogWriter(self.log_path, log_header(
                "canopen drives", self.spec.as_dict(), bus=self.addr.url,
                peer=f"the CANopen master on {self.addr.url}",
                nodes={d.name: d.id for d in self.drives}))
        except (TwinrigError, OSError) as e:
            self._lost_log(e)

    def _lost_log(self, e: BaseException) -> None:
        """The log cannot be written (any more): said once, as an event printed at exit, and
        the drives go on (a drive does not fault on its log)."""
        self.log = None
        self._log_failed = True
        self.events.append(("log", f"run log {str(self.log_path)!r} cannot be written, nothing "
                                   f"more is logged: {e}"))

    def serve(self, max_wall: float | None = None, stop: threading.Event | None = None) -> None:
        t_end = None if max_wall is None else time.monotonic() + max_wall
        while (stop is None or not stop.is_set()) and (t_end is None or time.monotonic() < t_end):
            self.watchdog()
            time.sleep(0.002)

    def close(self) -> None:
        for d in self.drives:
            d.node.nmt.stop_heartbeat()
        try:
            self.network.disconnect()
        except Exception:   # noqa: BLE001 - closing a bus that already failed
            pass
        if self.log is not None:
            try:
                self.log.close()
            except LogWriteError:
                pass


def add_arguments(p: argparse.ArgumentParser, with_rig: bool = True) -> None:
    """The options of the emulated drives (``--bus`` and what only it uses)."""
    if with_rig:
        p.add_argument("rig", choices=list(rig_names()), help="the rig whose drives to emulate")
        p.add_argument("--initial", default=None, metavar="home|PLAN_DIR|V1,V2,...",
                       help="where the rig stands at start-up (default: the scene's home)")
        p.add_argument("--log", type=Path, default=None, help="the drives' run log (JSON lines)")
        p.add_argument("--max-wall", type=float, default=None, help="exit after this long, s")
    p.add_argument("--bus", default=None, metavar="canopen://INTERFACE/CHANNEL",
                   help="emulate the rig's CiA 402 drives on this CAN bus instead of the UDP "
                        "protocol, e.g. canopen://udp_multicast/239.74.0.1 (across processes "
                        "on this machine); one drive per joint")
    p.add_argument("--node-ids", default=None, metavar="JOINT=ID,...",
                   help="(--bus) node ids of the drives (default: the rig's map in hw/rigs.py)")
    p.add_argument("--fault", action="append", default=None, metavar="FAULT",
                   help="(--bus) inject a fault: " + ", ".join(_FAULT_FORMS) + " (repeatable)")
    p.add_argument("--sync-timeout", type=float, default=0.5,
                   help="(--bus) an enabled drive without SYNC this long faults, s (default 0.5)")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def emulate_drives_from_args(args: argparse.Namespace) -> int:
    """``twinrig emulate <rig> --bus canopen://...``: every option checked first."""
    from hw.emulator import parse_initial
    udp_only = [f"--{k.replace('_', '-')}" for k in ("key", "insecure_loopback", "realtime",
                                                     "sessions")
                if getattr(args, k, None) not in (None, False)]
    if udp_only:
        verb = "apply" if len(udp_only) > 1 else "applies"
        raise ParameterError(f"{', '.join(udp_only)} {verb} to the UDP emulator, not to --bus "
                             f"(a CAN bus has no keys; the drives run at the master's SYNC)")
    spec = rig_spec(args.rig)
    addr = parse_canopen_url(args.bus)
    ids = parse_node_ids(spec, args.node_ids)
    faults = tuple(parse_fault(spec, f) for f in (args.fault or []))
    max_wall = None if args.max_wall is None else positive("--max-wall", args.max_wall, "s")
    in_range("--sync-timeout", args.sync_timeout, 0.01, 10.0, "s")
    initial = parse_initial(spec, args.initial)
    if args.log is not None:
        check_log_file(args.log, "--log")    # never a file not a log; writable, before any work
    drives = EmulatedDrives(spec, addr, ids, faults, initial=initial, log=args.log,
                            sync_timeout=args.sync_timeout)
    signal.signal(signal.SIGTERM, _interrupt)
    nodes = ", ".join(f"{d.name}={d.id}" for d in drives.drives)
    print(f"drives on {addr.url} (rig {spec.name}, CiA 402, nodes {nodes or 'none'}; holding "
          f"{', '.join(f'{j} = {v:.6g}' for j, v in zip(spec.joints, drives.held))})", flush=True)
    try:
        drives.serve(max_wall=max_wall)
    except KeyboardInterrupt:
        pass
    finally:
        drives.close()
    for what, text in drives.events:
        if what in ("fault", "bus-off", "heartbeat", "sdo-abort", "log"):
            print(f"{what}: {text}", flush=True)
    return 0


#: How a user starts this module (its errors' prefix, :mod:`models.entry_point`).
PROG = "python -m hw.canopen_emulator"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    add_arguments(p)
    args = p.parse_args(argv)
    if args.bus is None:
        p.error("--bus is required")
    return run_program(PROG, lambda: emulate_drives_from_args(args))


if __name__ == "__main__":
    sys.exit(main())
