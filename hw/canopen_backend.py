"""CiA 402 servo drives over CANopen as an :class:`hw.actuators.Actuators`.

``twinrig run <rig> --backend canopen://<interface>/<channel>?bitrate=...`` drives one CiA 402
drive per joint (node ids: :func:`hw.rigs.canopen_node_ids`, ``--node-ids``) on any bus
python-can opens. This end is the CANopen master and the cycle's clock:

1. **Bus budget** (:mod:`hw.can_budget`), when the backend is made, before the bus is opened:
   a period that cannot carry SYNC + one RPDO per drive + the TPDOs at the bitrate is refused.
2. **configure()**: the master's heartbeat producer starts; every drive must answer an SDO
   read of its device type (0x1000, a CiA 402 device) within the SDO timeout, else nothing is
   configured (a missing node is named); NMT pre-operational; SDO configuration
   (:func:`hw.cia402.drive_configuration`: CSP mode, interpolation period = the plan's,
   software limits, max profile velocity, following-error window, quick-stop ramp, heartbeat
   consumer and producer) and the PDO mapping (RPDO1 0x607A + 0x6040, TPDO1 0x6041 + 0x6064,
   TPDO2 0x606C, all synchronous); the mode is read back (0x6061 must say 8); NMT start. An
   SDO abort names node, joint, object, value and abort code; nothing was enabled.
3. **activate()**: a drive in FAULT is refused (``twinrig reset``); the first set-point must
   be within each joint's start tolerance of its position actual (:func:`hw.guard.check_start`);
   every set-point is checked as a stream (:class:`hw.guard.SetpointGuard`) before it is
   sent; each drive is taken to OPERATION ENABLED, every transition checked with a timeout.
4. **Cycles** (run by :meth:`read`): one RPDO per drive (target in position units = encoder
   increments, App. C; controlword), then SYNC; the drives answer with their TPDOs, counted per
   drive to give sample k. ``paced``: SYNC at the plan's period by the wall clock (lateness
   and round trips recorded); otherwise lockstep (the next cycle once every drive answered the
   last: the emulated drives run unpaced, in virtual time).
5. **Watchdogs and faults**: EMCY from a drive → controlled stop of the others, the reason
   with the error code and its meaning; a drive's statusword leaving OPERATION ENABLED; no
   heartbeat of a drive within the consumer time; no TPDO for ``feedback_timeout``; a send
   that fails (bus-off) → the master falls silent (heartbeat stopped) so that the drives'
   heartbeat consumers stop them. A controlled stop streams :class:`hw.servo.StopRamp`
   set-points to rest, then disables operation; an emergency stop is the CiA 402 quick stop
   (the drives ramp at their quick-stop deceleration 0x6085 = the joint's acceleration limit).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hw import cia402 as C
from hw.actuators import ActuatorStatus, Actuators, FeedbackBatch, LifecycleError
from hw.can_budget import BusBudget, cycle_budget
from hw.canopen_bus import (EDS, MASTER_NODE_ID, BusAddress, BusError, arrival, check_node_ids,
                            default_node_ids, encoder_only, open_bus, parse_canopen_url)
from hw.guard import Lateness, SetpointGuard, check_start
from hw.protocol import Reason, RigState
from hw.rigs import RigSpec
from hw.servo import StopRamp
from models.errors import ParameterError
from models.validate import in_range, positive_int


class DriveMissing(C.DriveError):
    """A drive of the rig does not answer on the bus (nothing was configured or moved)."""


class DriveLatched(C.DriveError):
    """A drive is in FAULT: no run starts until ``twinrig reset`` cleared it."""


@dataclass(frozen=True)
class CanopenOptions:
    """Timing of the CANopen master (s unless stated), each bounded to a sane range.

    Attributes:
        sdo_timeout: one SDO request's answer; [0.01, 5].
        state_timeout: one CiA 402 transition (statusword after a controlword); [0.01, 5].
        heartbeat_ms: producer heartbeat period of the master and of every drive, ms.
        consumer_ms: a heartbeat missing this long is a lost node (both ways), ms; at least
            twice ``heartbeat_ms``.
        feedback_timeout: no TPDO of a drive for this long while samples are outstanding →
            FEEDBACK stop; [0.01, 60].
        paced: SYNC by the wall clock at the rig's period (a real bus); else lockstep.
        capacity: set-points the master buffers ahead of the bus; >= 256.
        max_load: fraction of the bus the cycle may take (:mod:`hw.can_budget`).
        stop_timeout: longest a stop (ramp or quick stop) is driven before giving up; [0.05, 10].
        max_lag: (paced) SYNCs sent but not yet answered by every drive beyond which the run
            stops (OVERRUN): the drives cannot keep the cycle.
        max_lateness: (paced) a SYNC later than this stops the run (OVERRUN); a late one is
            never caught up with a burst (SYNCs at least 0.9 periods apart); [1 ms, 1 s].
    """

    sdo_timeout: float = 0.3
    state_timeout: float = 0.5
    heartbeat_ms: int = 50
    consumer_ms: int = 300
    feedback_timeout: float = 1.0
    paced: bool = False
    capacity: int = 4096
    max_load: float = 0.8
    stop_timeout: float = 2.0
    max_lag: int = 10
    max_lateness: float = 0.05

    def __post_init__(self) -> None:
        b = object.__setattr__
        for k, lo, hi in (("sdo_timeout", 0.01, 5.0), ("state_timeout", 0.01, 5.0),
                          ("feedback_timeout", 0.01, 60.0), ("stop_timeout", 0.05, 10.0),
                          ("max_lateness", 0.001, 1.0)):
            b(self, k, in_range(k, getattr(self, k), lo, hi, "s"))
        b(self, "heartbeat_ms", int(in_range("heartbeat_ms", self.heartbeat_ms, 5, 10_000, "ms")))
        b(self, "consumer_ms", int(in_range("consumer_ms", self.consumer_ms, 2 * self.heartbeat_ms,
                                            60_000, "ms")))
        b(self, "capacity", positive_int("capacity", self.capacity))
        b(self, "max_lag", positive_int("max_lag", self.max_lag))
        if self.capacity < 256:
            raise ParameterError(f"capacity must be >= 256 set-points, got {self.capacity}")


def _state_of(sw: int) -> C.State | None:
    """The CiA 402 state of a statusword a drive sent, None if it means none."""
    try:
        return C.decode_statusword(sw)
    except C.DriveError:
        return None


class _NodeLink:
    """:class:`hw.cia402.SdoLink` over a ``canopen.RemoteNode``'s SDO client: every failure
    a DriveError naming the node, the joint, the object and the cause."""

    def __init__(self, node, who: str, timeout: float) -> None:
        self.node, self.who = node, who
        node.sdo.RESPONSE_TIMEOUT = timeout
        node.sdo.MAX_RETRIES = 1

    def sdo_read(self, entry: C.Entry) -> int:
        from canopen.sdo import SdoAbortedError, SdoCommunicationError
        try:
            return entry.type.unpack(self.node.sdo.upload(entry.index, entry.sub))
        except SdoAbortedError as e:
            raise C.DriveError(f"{self.who}: SDO read of {entry} aborted: {e}") from None
        except (SdoCommunicationError, OSError) as e:
            raise C.DriveError(f"{self.who}: SDO read of {entry} failed: {e}") from None
        except Exception as e:   # noqa: BLE001 - python-can's bus errors (bus-off) and the like
            raise C.DriveError(f"{self.who}: SDO read of {entry} failed: {type(e).__name__}: {e}") from None

    def sdo_write(self, entry: C.Entry, value: int, meaning: str = "") -> None:
        from canopen.sdo import SdoAbortedError, SdoCommunicationError
        what = f"{entry} = {value}" + (f" ({meaning})" if meaning else "")
        try:
            self.node.sdo.download(entry.index, entry.sub, entry.type.pack(value))
        except SdoAbortedError as e:
            raise C.DriveError(f"{self.who} refused the SDO write {what}: abort {e}") from None
        except (SdoCommunicationError, OSError) as e:
            raise C.DriveError(f"{self.who}: SDO write {what} failed: {e}") from None
        except C.DriveError:
            raise
        except Exception as e:   # noqa: BLE001 - python-can's bus errors
            raise C.DriveError(f"{self.who}: SDO write {what} failed: {type(e).__name__}: {e}") from None


class _Heartbeat(threading.Thread):
    """The master's heartbeat producer: a Python thread (it stops with the process, so a
    frozen or dead master is seen by the drives' consumers)."""

    def __init__(self, network, period: float) -> None:
        super().__init__(daemon=True, name="canopen-heartbeat")
        self.network, self.period = network, period
        self.halt = threading.Event()
        self.failed: str | None = None

    def run(self) -> None:
        while not self.halt.wait(self.period):
            try:
                self.network.send_message(0x700 + MASTER_NODE_ID, b"\x05")
            except Exception as e:   # noqa: BLE001 - the cycle reports a dead bus
                self.failed = f"{type(e).__name__}: {e}"


class CanopenActuators(Actuators):
    """The rig's CiA 402 drives on a CAN bus (see the module docstring).

    Args:
        spec: the rig (every channel an encoder of a commanded joint). bus: the
            ``canopen://`` URL or a :class:`BusAddress`. node_ids: joint → node id (default:
            :func:`hw.rigs.canopen_node_ids`). options: timing.

    Raises:
        BusBudgetExceeded: the rig's period cannot carry the cycle at the bitrate.
        ParameterError: bad URL, node ids, or a rig the drives cannot measure.
    """

    def __init__(self, spec: RigSpec, bus: str | BusAddress, node_ids: dict[str, int] | None = None,
                 options: CanopenOptions | None = None) -> None:
        super().__init__(spec)
        self.opt = options or CanopenOptions()
        self.addr = bus if isinstance(bus, BusAddress) else parse_canopen_url(bus)
        self.budget: BusBudget = cycle_budget(spec.n_joints, spec.period, self.addr.bitrate,
                                              self.opt.heartbeat_ms / 1000.0,
                                              self.opt.max_load).check()
        encoder_only(spec)
        self.node_ids = check_node_ids(spec, dict(node_ids) if node_ids else default_node_ids(spec))
        self.units = C.joint_units(spec)
        self._cf = np.array([u.cf for u in self.units])
        self._ids = [self.node_ids[j] for j in spec.joints]
        self._slot = {nid: i for i, nid in enumerate(self._ids)}
        self.network: Any = None
        self._links: list[_NodeLink] = []
        self._hb: _Heartbeat | None = None
        self._cond = threading.Condition()
        self._emcy: list[tuple[int, int, int, bytes]] = []
        self._last_hb = np.full(spec.n_joints, np.nan)
        self._suspect: float | None = None
        self._nmt = np.full(spec.n_joints, 0x05)   # NMT state in each drive's heartbeat
        self._nmt_since = float("inf")
        self._left_nmt = np.full(spec.n_joints, -1)   # first non-operational state seen in a run
        self._position: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.lateness = Lateness(spec.period)
        self.round_trip: list[float] = []
        self.slip = 0.0   # (paced) how far the SYNC schedule slipped behind k·T, s
        self.cycle_times: list[float] = []
        self._state = RigState.IDLE
        self._reason, self._text = Reason.NONE, ""
        self._total = 0
        self._played = 0
        self._alloc(1)

    # ------------------------------------------------------------------ description
    @property
    def capacity(self) -> int:
        return self.opt.capacity

    @property
    def backend(self) -> str:
        return self.addr.url

    def link(self) -> dict[str, Any]:
        """The bus and the drives' node ids (run log header)."""
        return {"peer": "CiA 402 drives " + ", ".join(f"{j}=node {n}" for j, n in
                                                     self.node_ids.items())
                + f" on {self.addr.url}", "bus": self.addr.url, "bitrate": self.addr.bitrate,
                "nodes": dict(self.node_ids)}

    def who(self, i: int) -> str:
        return f"node {self._ids[i]} (joint {self.spec.joints[i]})"

    def rig_position(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(held target (n_joints,), position actual (n_channels,), valid), as read from the
        drives by SDO (0x607A, 0x6064) at configure/activate; None before."""
        return self._position

    def timing(self) -> dict[str, float]:
        if not self.opt.paced or self.lateness.count == 0:
            return {}
        return {"late_ticks": int(self.lateness.late_ticks),
                "late_p99_s": self.lateness.quantile(0.99), "late_worst_s": self.lateness.worst}

    # ------------------------------------------------------------------ bus callbacks
    def _alloc(self, rows: int) -> None:
        nj = self.spec.n_joints
        self._pos = np.zeros((rows, nj), np.int64)
        self._sw = np.zeros((rows, nj), np.int64)
        self._vel = np.zeros((rows, nj), np.int64)
        self._n1 = np.zeros(nj, np.int64)       # TPDO1 received per drive (this run)
        self._n2 = np.zeros(nj, np.int64)
        self._rows = rows
        self._t_sent = np.zeros(rows)
        self._t_done = np.zeros(rows)
        self._collecting = False

    def _tpdo1(self, i: int):
        t1 = C.TX_PDOS[0]

        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            try:
                sw, pos = t1.unpack(bytes(data))
            except ValueError:
                return
            with self._cond:
                if not self._collecting:
                    self._sw_now[i], self._pos_now[i] = sw, pos
                    return
                k = int(self._n1[i])
                if k < self._rows:
                    self._pos[k, i], self._sw[k, i] = pos, sw
                    self._n1[i] = k + 1
                    if int(self._n1.min()) == k + 1:
                        self._t_done[k] = time.monotonic()
                self._sw_now[i], self._pos_now[i] = sw, pos
                self._cond.notify_all()
        return cb

    def _tpdo2(self, i: int):
        t2 = C.TX_PDOS[1]

        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            try:
                (vel,) = t2.unpack(bytes(data))
            except ValueError:
                return
            with self._cond:
                if self._collecting:
                    k = int(self._n2[i])
                    if k < self._rows:
                        self._vel[k, i] = vel
                        self._n2[i] = k + 1
        return cb

    def _on_emcy(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) < 3:
                return
            code = int.from_bytes(bytes(data[0:2]), "little")
            with self._cond:
                if code != 0 and len(self._emcy) < 64:   # a flood is one stop, not a backlog
                    self._emcy.append((i, code, int(data[2]), bytes(data[3:8])))
                self._cond.notify_all()
        return cb

    def _on_heartbeat(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            self._last_hb[i] = max(self._last_hb[i], arrival(timestamp)) \
                if np.isfinite(self._last_hb[i]) else arrival(timestamp)
            if arrival(timestamp) >= self._nmt_since:   # not one sent before our NMT start
                st = int(data[0]) & 0x7F if len(data) >= 1 else -1
                self._nmt[i] = st
                if st != 0x05 and self._left_nmt[i] < 0:
                    self._left_nmt[i] = st   # kept: the next heartbeat may say 0x05 again
        return cb

    # ------------------------------------------------------------------ configure
    def _configure(self) -> None:
        import canopen
        if self.network is None:
            net = canopen.Network(open_bus(self.addr))
            self._sw_now = np.zeros(self.spec.n_joints, np.int64)
            self._pos_now = np.zeros(self.spec.n_joints, np.int64)
            for i, nid in enumerate(self._ids):
                node = canopen.RemoteNode(nid, canopen.import_od(str(EDS), nid))
                net.add_node(node)
                self._links.append(_NodeLink(node, self.who(i), self.opt.sdo_timeout))
                net.subscribe(C.TX_PDOS[0].cob_base + nid, self._tpdo1(i))
                net.subscribe(C.TX_PDOS[1].cob_base + nid, self._tpdo2(i))
                net.subscribe(0x80 + nid, self._on_emcy(i))
                net.subscribe(0x700 + nid, self._on_heartbeat(i))
            try:
                net.connect()
            except Exception as e:   # noqa: BLE001 - python-can's notifier on a bad bus
                raise BusError(f"cannot start the CAN notifier on {self.addr.url}: {e}") from None
            self.network = net
            self._hb = _Heartbeat(net, self.opt.heartbeat_ms / 1000.0)
            self._hb.start()
        for i, link in enumerate(self._links):
            try:
                dev = link.sdo_read(C.OD["device type"])
            except C.DriveError as e:
                raise DriveMissing(f"{self.who(i)} does not answer on {self.addr.url}: {e}; "
                                   f"nothing was configured or moved (is the drive powered, "
                                   f"its node id {self._ids[i]}, the bitrate "
                                   f"{self.addr.bitrate} bit/s, the bus terminated?)") from None
            if dev & 0xFFFF != C.PROFILE_402:
                raise C.DriveError(f"{self.who(i)} is not a CiA 402 drive: device type "
                                   f"0x{dev:08X} (low word must be 402 = 0x0192)")
        for link in self._links:
            link.node.nmt.send_command(0x80)                  # enter pre-operational
        for i, link in enumerate(self._links):
            self._configure_drive(i, link)
        for link in self._links:
            link.node.nmt.send_command(0x01)                  # start: operational
        self._nmt[:] = -1
        self._nmt_since = time.monotonic() + 1.5 * self.opt.heartbeat_ms / 1000.0
        t_end = self._nmt_since + self.opt.consumer_ms / 1000.0
        while time.monotonic() < t_end and not np.all(self._nmt == 0x05):
            time.sleep(0.005)
        for i in range(self.spec.n_joints):
            if self._nmt[i] != 0x05:
                with self._cond:
                    emcy = [f"EMCY 0x{c:04X} ({C.emcy_meaning(c)})" for j, c, _, _ in self._emcy if j == i]
                raise C.DriveError(f"{self.who(i)} did not enter NMT operational within "
                                   f"{self.opt.consumer_ms} ms of the start command (its heartbeat "
                                   f"says {'nothing' if self._nmt[i] < 0 else hex(int(self._nmt[i]))}"
                                   f"{'; ' + ', '.join(emcy) if emcy else ''}); nothing was enabled")
        with self._cond:
            self._emcy.clear()
        self._read_positions()
        self._state = RigState.READY

    def _configure_drive(self, i: int, link: _NodeLink) -> None:
        lim = self.spec.limits[i]
        sup = link.sdo_read(C.OD["supported drive modes"])
        if not sup & C.SUPPORTS_CSP:
            raise C.DriveError(f"{self.who(i)} does not support cyclic synchronous position "
                               f"mode (0x6502 = 0x{sup:08X}, bit 7 clear)")
        for w in C.drive_configuration(lim, self.units[i], self.spec.period, MASTER_NODE_ID,
                                       self.opt.consumer_ms, self.opt.heartbeat_ms):
            link.sdo_write(w.entry, w.value, w.meaning)
        nid = self._ids[i]
        for pdo in (C.RX_PDO, *C.TX_PDOS):
            cob = pdo.cob_base + nid
            comm_cob = C.Entry(pdo.comm_index, 1, C.UINT32, f"{pdo.name} COB-ID")
            link.sdo_write(comm_cob, 0x80000000 | cob, "disabled while mapped")
            n_map = C.Entry(pdo.map_index, 0, C.UINT8, f"{pdo.name} number of mapped objects")
            link.sdo_write(n_map, 0)
            for s, word in enumerate(pdo.mapping_words(), start=1):
                link.sdo_write(C.Entry(pdo.map_index, s, C.UINT32, f"{pdo.name} mapped object {s}"),
                               word)
            link.sdo_write(n_map, len(pdo.entries))
            link.sdo_write(C.Entry(pdo.comm_index, 2, C.UINT8, f"{pdo.name} transmission type"),
                           1, "synchronous, every SYNC")
            link.sdo_write(comm_cob, cob, "valid")
        mode = link.sdo_read(C.OD["modes of operation display"])
        if mode != C.MODE_CSP:
            raise C.DriveError(f"{self.who(i)}: modes of operation display 0x6061 says {mode} "
                               f"after 0x6060 = {C.MODE_CSP} was written")

    def _read_positions(self) -> None:
        held = np.empty(self.spec.n_joints)
        meas = np.empty(self.spec.n_joints)
        for i, link in enumerate(self._links):
            meas[i] = self.units[i].from_counts(link.sdo_read(C.OD["position actual value"]))
            held[i] = self.units[i].from_counts(link.sdo_read(C.OD["target position"]))
        self._position = (held, meas, np.ones(self.spec.n_joints, bool))

    # ------------------------------------------------------------------ activate
    def _activate(self, total: int, prefill: np.ndarray, final: np.ndarray) -> None:
        for i, link in enumerate(self._links):
            sw = link.sdo_read(C.OD["statusword"])
            st = C.decode_statusword(sw)
            if st in (C.State.FAULT, C.State.FAULT_REACTION_ACTIVE):
                code = link.sdo_read(C.OD["error code"])
                raise DriveLatched(f"{self.who(i)} is in FAULT (error code 0x{code:04X}: "
                                   f"{C.emcy_meaning(code)}); no run starts until "
                                   f"`twinrig reset {self.spec.name} --backend {self.addr.url}` "
                                   f"cleared it (check the rig first); nothing moved")
        self._read_positions()
        pos = self._position
        assert pos is not None   # just read
        held, meas, valid = pos
        check_start(self.spec, meas, valid, prefill[0], what="plan")
        for j, lim in enumerate(self.spec.limits):   # hold where it stands if the target is stale
            if not abs(held[j] - meas[j]) <= lim.start_tolerance:
                held[j] = meas[j]
        self._held = held.copy()
        self._guard = SetpointGuard(self.spec, held)
        self._guard.check(0, prefill, last=total - 1)
        n_ramp = StopRamp.max_length(self.spec) + 2
        self._alloc(total + n_ramp + 8)
        self._sp = np.empty((total + n_ramp + 8, self.spec.n_joints))
        self._sp[:prefill.shape[0]] = prefill
        self._written = prefill.shape[0]
        self._total, self._played, self._sent, self._delivered = total, 0, 0, 0
        self._ramp: StopRamp | None = None
        self._quick_stop = False
        self._stop_since = 0.0
        self._emcy.clear()
        self._held_counts = self._counts(held)
        self._state, self._reason, self._text = RigState.READY, Reason.NONE, ""
        for i, link in enumerate(self._links):
            link.sdo_write(C.OD["target position"], int(self._held_counts[i]), "hold where it is")
        try:
            for i, link in enumerate(self._links):
                C.drive_to(link, C.State.OPERATION_ENABLED, self.who(i), self.opt.state_timeout)
        except C.DriveError:
            self._disable("another drive could not be enabled")   # none is left enabled
            raise
        now = time.monotonic()
        self._last_hb[np.isnan(self._last_hb)] = now
        with self._cond:
            self._collecting = True
        self._left_nmt[:] = [-1 if n == 0x05 else n for n in self._nmt]
        self._t0 = time.monotonic()
        self._t_last_sync = -np.inf
        self._state = RigState.RUNNING

    # ------------------------------------------------------------------ cyclic part
    def _space(self) -> int:
        if self._state != RigState.RUNNING:
            return 0
        return max(0, min(self.opt.capacity - (self._written - self._played),
                          self._total - self._written))

    def _write(self, first: int, values: np.ndarray) -> int:
        if first != self._written:
            raise LifecycleError(f"write() must continue at sample {self._written}, got {first}")
        n = min(values.shape[0], self._space())
        if n <= 0:
            return 0
        self._guard.check(first, values[:n], last=self._total - 1)
        self._sp[first:first + n] = values[:n]
        self._written += n
        return n

    def _send_cycle(self, k: int, targets: np.ndarray, cw: int) -> bool:
        """RPDO per drive + SYNC for cycle k; False when the bus refused (bus-off)."""
        net = self.network
        assert net is not None   # configured
        try:
            for i, nid in enumerate(self._ids):
                net.send_message(C.RX_PDO.cob_base + nid, C.RX_PDO.pack(int(targets[i]), cw))
            net.send_message(0x80, b"")
        except Exception as e:   # noqa: BLE001 - python-can raises CanError subclasses
            self._fall_silent(f"the CAN bus refused a frame ({type(e).__name__}: {e}; bus-off?)")
            return False
        if k < self._rows:
            self._t_sent[k] = time.monotonic()
        return True

    def _fall_silent(self, text: str) -> None:
        """The bus is gone: stop the heartbeat so the drives' consumers stop them."""
        if self._hb is not None:
            self._hb.halt.set()
        self._state = RigState.STOPPED
        if self._reason not in (Reason.PROTOCOL,):
            self._reason = Reason.LINK_QUIET
        self._text = (f"{text}; the master fell silent so that the drives' heartbeat "
                      f"consumers ({self.opt.consumer_ms} ms) stop them")

    def _counts(self, x: np.ndarray) -> np.ndarray:
        """Joint positions (n_joints,), SI, as drive position units: round(x·CF) per joint, ties
        to even (:meth:`hw.cia402.DriveUnits.to_counts`, vectorised for the per-cycle path),
        with its rule: ParameterError naming the joint when one is not a finite INTEGER32."""
        v = np.asarray(x, dtype=float) * self._cf
        n = np.rint(v)
        bad = ~(np.isfinite(v) & (n >= -2.0**31) & (n < 2.0**31))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            self.units[i].to_counts(float(x[i]))   # raises with the joint, value and rule
        return n.astype(np.int64)

    def _next_targets(self, k: int) -> tuple[np.ndarray, int] | None:
        """The set-points (position units) and controlword of cycle k, or None when there is
        nothing to send yet."""
        if self._state == RigState.RUNNING:
            if k >= self._written:
                return None
            return self._counts(self._sp[k]), \
                C.Command.ENABLE_OPERATION.value
        if self._state == RigState.STOPPING:
            if self._quick_stop:
                return self._held_counts, C.Command.QUICK_STOP.value
            ramp = self._ramp
            assert ramp is not None   # made by _local_stop
            if ramp.done and k > 0:
                return None   # at rest: nothing more to send; the drives are then disabled
            x = ramp.next()
            if k < self._sp.shape[0]:
                self._sp[k] = x
            return self._counts(x), \
                C.Command.ENABLE_OPERATION.value
        return None

    def _complete(self) -> int:
        return int(self._n1.min())

    def _read(self, timeout: float) -> FeedbackBatch | None:
        if self.network is None:
            return None
        t_end = time.monotonic() + timeout
        T = self.spec.period
        while True:
            self._cycle_once(T)
            if time.monotonic() >= t_end or \
                    self._state in (RigState.STOPPED, RigState.ESTOPPED, RigState.DONE):
                break
            idle = self._state == RigState.RUNNING and self._sent >= self._written and \
                self._complete() >= self._sent
            if idle and self._complete() > self._delivered:
                break   # everything written was played: hand it over for more
        return self._batch()

    def _cycle_once(self, T: float) -> None:
        now = time.monotonic()
        moving = self._state in (RigState.RUNNING, RigState.STOPPING)
        if moving:
            k = self._sent
            if self.opt.paced:
                # never faster than the period: a late cycle is not caught up with a burst of
                # SYNCs (each one a step of the drives), the schedule slips instead
                t_due = self._t0 + k * T
                if k > 0 and t_due < self._t_last_sync + 0.9 * T:
                    self.slip += self._t_last_sync + 0.9 * T - t_due
                    self._t0 += self._t_last_sync + 0.9 * T - t_due
                    t_due = self._t0 + k * T
                due = now >= t_due
                late = now - t_due
                if due and late > self.opt.max_lateness and self._state == RigState.RUNNING:
                    self._local_stop(Reason.OVERRUN, f"SYNC {k} would go out {late * 1e3:.3g} ms "
                                                     f"late, more than the {self.opt.max_lateness * 1e3:g}"
                                                     f" ms allowed (this process stalled)")
            else:
                due = self._complete() >= k
            if due:
                nxt = self._next_targets(k)
                if nxt is None and self._state == RigState.RUNNING and self.opt.paced and \
                        k < self._total:
                    self._local_stop(Reason.BUFFER_DRY, f"set-point buffer ran dry at sample {k} "
                                                        f"of {self._total}")
                elif nxt is not None:
                    if self.opt.paced:
                        self.lateness.add(now - (self._t0 + k * T))
                    if self._send_cycle(k, *nxt):
                        self._sent = k + 1
                        self._t_last_sync = time.monotonic()
        with self._cond:   # never spin: the receive thread needs the GIL to take the TPDOs
            if self.opt.paced and moving:
                wait = min(max(0.0, self._t0 + self._sent * T - time.monotonic()), 0.002)
                if wait > 0:
                    self._cond.wait(wait)
            elif self._complete() < self._sent:
                self._cond.wait(0.002)
        self._supervise()

    def _supervise(self) -> None:
        now = time.monotonic()
        done = self._complete()
        if self._state == RigState.RUNNING and done >= self._total:
            self._played = self._total
            self._state = RigState.DONE
            self._disable("run complete")
            return
        if self._state not in (RigState.RUNNING, RigState.STOPPING):
            return
        self._played = min(done, self._total)
        with self._cond:
            emcy = list(self._emcy)
            self._emcy.clear()
        for i, code, reg, data in emcy:
            sample = int.from_bytes(data[:4], "little") if len(data) >= 4 else -1
            reason = (Reason.LIMIT if code in (0x8611, 0x8612, 0x8400) else
                      Reason.LINK_QUIET if code in (0x8130, 0x8140, 0x8700) else Reason.INTERNAL)
            self._local_stop(reason, f"{self.who(i)} sent EMCY 0x{code:04X} ({C.emcy_meaning(code)}), "
                                     f"error register 0x{reg:02X}, at its sample {sample}")
        if self._state == RigState.RUNNING and done > 0:
            bad = [i for i in range(self.spec.n_joints)
                   if _state_of(int(self._sw[done - 1, i])) is not C.State.OPERATION_ENABLED]
            if bad:
                i = bad[0]
                sw = int(self._sw[done - 1, i])
                st = _state_of(sw)
                self._local_stop(Reason.INTERNAL, f"{self.who(i)} left OPERATION ENABLED at sample "
                                                  f"{done - 1}: statusword 0x{sw:04X} says "
                                                  f"{st.value.upper() if st else 'no CiA 402 state'}")
        extra = [i for i in range(self.spec.n_joints) if self._n1[i] > self._sent]
        if extra and self._state in (RigState.RUNNING, RigState.STOPPING):
            i = extra[0]
            self._reason = Reason.PROTOCOL
            self._fall_silent(f"{self.who(i)} sent {int(self._n1[i])} TPDO1 for {self._sent} SYNCs "
                              f"(a second node with id {self._ids[i]} on the bus, or a forged "
                              f"frame): its samples can no longer be told apart")
            return
        nmt = [i for i in range(self.spec.n_joints) if self._left_nmt[i] >= 0]
        if self._state == RigState.RUNNING and nmt:
            i = nmt[0]
            nmt_state = int(self._left_nmt[i])
            what = {0x00: "boot-up: it restarted", 0x04: "stopped", 0x7F: "pre-operational"}
            self._local_stop(Reason.INTERNAL, f"{self.who(i)} left NMT operational: its heartbeat "
                                              f"says state 0x{nmt_state:02X} "
                                              f"({what.get(nmt_state, 'unknown')})")
        quiet = now - self._last_hb
        lost = [i for i in range(self.spec.n_joints) if quiet[i] > self.opt.consumer_ms / 1000.0]
        if not lost:
            self._suspect = None
        elif self._suspect is None or now - self._suspect < 0.02:
            # confirmed on a later pass, once the receive thread has run
            self._suspect = now if self._suspect is None else self._suspect
            lost = []
        if lost:
            overdue = now - self._t_sent[min(done, self._rows - 1)] if self._sent > done else 0.0
            silent = overdue > 2 * self.opt.heartbeat_ms / 1000.0
            names = ", ".join(self.who(i) for i in lost)
            if silent:
                text = (f"every drive fell silent: no TPDO for {overdue:.3g} s since SYNC {done}, "
                        f"no heartbeat from {names} for {float(np.max(quiet[lost])):.3g} s "
                        f"(consumer time {self.opt.consumer_ms} ms): bus-off, cable or power lost?")
            else:
                text = (f"no heartbeat from {names} for {float(np.max(quiet[lost])):.3g} s "
                        f"(consumer time {self.opt.consumer_ms} ms)")
            if self._state == RigState.STOPPING:
                self._fall_silent(text)
            else:
                self._local_stop(Reason.LINK_QUIET, text)
        if self.opt.paced and self._state == RigState.RUNNING and \
                self._sent - done > self.opt.max_lag:
            self._local_stop(Reason.OVERRUN, f"the drives fell {self._sent - done} cycles behind the "
                                             f"SYNCs (more than {self.opt.max_lag}): sample {done} "
                                             f"not answered {now - self._t_sent[done]:.3g} s after "
                                             f"its SYNC; the bus or the drives cannot keep this "
                                             f"{self.spec.period * 1e3:g} ms cycle")
        if self._sent > done and now - self._t_sent[min(done, self._rows - 1)] > \
                self.opt.feedback_timeout:
            late = [self.who(i) for i in range(self.spec.n_joints) if self._n1[i] == done]
            text = (f"no TPDO from {', '.join(late)} for sample {done} within "
                    f"{self.opt.feedback_timeout:g} s")
            if self._state == RigState.STOPPING:
                self._fall_silent(text)
            else:
                self._local_stop(Reason.FEEDBACK, text)
        if self._hb is not None and self._hb.failed and self._state == RigState.RUNNING:
            self._fall_silent(f"the master's heartbeat could not be sent ({self._hb.failed})")
        if self._state == RigState.STOPPING:
            ramp_done = self._ramp is not None and self._ramp.done
            qs_done = self._quick_stop and done > 0 and all(
                _state_of(int(self._sw[done - 1, i])) in
                (C.State.SWITCH_ON_DISABLED, C.State.FAULT) for i in range(self.spec.n_joints))
            if (ramp_done or qs_done) and done >= self._sent:
                self._state = RigState.ESTOPPED if self._reason == Reason.ESTOP else RigState.STOPPED
                self._disable("stopped")
            elif now - self._stop_since > self.opt.stop_timeout:
                self._state = RigState.STOPPED
                self._text += f" (the stop was not confirmed within {self.opt.stop_timeout:g} s)"
                self._disable("stop timed out")

    def _local_stop(self, reason: Reason, text: str, emergency: bool = False) -> None:
        if self._state not in (RigState.RUNNING, RigState.READY):
            return
        self._reason, self._text = reason, text
        self._stop_since = time.monotonic()
        if self._state == RigState.READY:
            self._state = RigState.ESTOPPED if emergency else RigState.STOPPED
            return
        self._state = RigState.STOPPING
        k = self._sent
        self._quick_stop = emergency
        u_last = self._sp[k - 1] if k >= 1 else self._held   # the last sent, or where it holds
        u_prev = self._sp[k - 2] if k >= 2 else None
        self._ramp = StopRamp(self.spec, u_last, u_prev)
        self._held_counts = self._counts(u_last)

    def _disable(self, why: str) -> None:
        """Disable operation on every drive still enabled (they hold where they are)."""
        for link in self._links:
            try:
                sw = link.sdo_read(C.OD["statusword"])
                if C.decode_statusword(sw) is C.State.OPERATION_ENABLED:
                    link.sdo_write(C.OD["controlword"], C.Command.SWITCH_ON.value, why)
            except C.DriveError:
                pass   # a drive that does not answer is being stopped by its own watchdogs
        with self._cond:
            self._collecting = False

    def _batch(self) -> FeedbackBatch | None:
        done = self._complete()
        lo = self._delivered
        if done <= lo:
            return None
        self._delivered = done
        vals = self._pos[lo:done] / self._cf
        valid = np.ones(vals.shape, bool)
        st = np.where(np.arange(lo, done) < self._total, int(RigState.RUNNING),
                      int(RigState.STOPPING)).astype(np.uint8)
        if self.opt.paced:
            for k in range(lo, done):
                self.round_trip.append(float(self._t_done[k] - self._t_sent[k]))
        return FeedbackBatch(lo, vals, valid, state=st,
                             extra={f"{j}.velocity_actual": self._vel[lo:done, i] / self._cf[i]
                                    for i, j in enumerate(self.spec.joints)})

    def _status(self) -> ActuatorStatus:
        return ActuatorStatus(self._state, self._reason, self._text, self._played, self._written)

    def _stop(self, reason: Reason, text: str, emergency: bool) -> None:
        self._local_stop(reason, text, emergency)

    def _deactivate(self) -> ActuatorStatus:
        if self._state == RigState.RUNNING:
            self._local_stop(Reason.REQUESTED, "deactivated while running")
        t_end = time.monotonic() + self.opt.stop_timeout + 0.5
        while self._state == RigState.STOPPING and time.monotonic() < t_end:
            self._cycle_once(self.spec.period)
        if self._state == RigState.STOPPING:
            self._state = RigState.STOPPED
        if self._collecting:
            self._disable("deactivated")
        st = self._status()
        return st

    def reset_latch(self, text: str = "reset by operator") -> str:
        """Clear every drive's FAULT (fault reset, transition 15); returns what was cleared."""
        if self.lifecycle.value == "unconfigured":
            self.configure()
        cleared = []
        for i, link in enumerate(self._links):
            if C.decode_statusword(link.sdo_read(C.OD["statusword"])) is C.State.FAULT:
                code = C.fault_reset(link, self.who(i), self.opt.state_timeout)
                cleared.append(f"{self.who(i)}: 0x{code:04X} ({C.emcy_meaning(code)})")
        return ("cleared " + "; ".join(cleared)) if cleared else "no drive was in FAULT"

    def _close(self) -> None:
        if self._hb is not None:
            self._hb.halt.set()
            self._hb.join(timeout=1.0)
        if self.network is not None:
            try:
                self.network.disconnect()
            except Exception:   # noqa: BLE001 - closing a bus that already failed
                pass
            self.network = None
