"""The CiA 402 drive profile, independent of the fieldbus that carries it.

CiA 402 ("CANopen device profile for drives and motion control") is spoken over CANopen
(:mod:`hw.canopen_backend`) and, with the same objects, over EtherCAT as CoE (``hw/CANOPEN.md``).
This module holds what both share, and imports no bus library:

- the object dictionary entries the rigs use (:data:`OD`), with their data types;
- the power state machine: :func:`decode_statusword` (statusword 0x6041 → :class:`State`),
  the controlword commands (:class:`Command`, :func:`decode_controlword`), the drive-side
  transitions (:class:`DriveStateMachine`, used by the emulated drives) and the master-side
  path to *operation enabled* (:func:`enable_path`, :func:`drive_to`), every transition
  checked against a timeout;
- unit conversion (App. C): SI ↔ position units, one position unit = one encoder increment at
  the joint, through the gear ratio: CF = N·N_i/(2π) pulse/rad (eq. C.1), taken from the
  rig's encoder (:class:`hw.rigs.Encoder.counts_per_unit`, the same factor ``twinrig export
  --units pulses`` uses) — :class:`DriveUnits`;
- the configuration every drive gets before anything moves (:func:`drive_configuration`):
  cyclic synchronous position mode, interpolation period = the plan's period, software
  position limits, maximum profile velocity, following-error window, quick-stop ramp, all
  from the rig's limits;
- the process data exchanged every cycle (:data:`RX_PDO`, :data:`TX_PDOS`) and
  :class:`PdoLayout`, which packs and unpacks it.

The transport is anything with :class:`SdoLink`'s two methods (an SDO client over CAN, a CoE
mailbox over EtherCAT, a test double).
"""

from __future__ import annotations

import enum
import math
import struct
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from hw.rigs import JointLimits, RigSpec
from models.errors import ParameterError, TwinrigError


class DriveError(TwinrigError):
    """A drive did not do what the CiA 402 profile says it must (a transition timed out, it
    is in FAULT, it refused a configuration value); the message names the node and joint."""


# --------------------------------------------------------------------------- data types
@dataclass(frozen=True)
class DataType:
    """A CANopen basic data type: name, EDS code, struct format (little-endian)."""

    name: str
    code: int
    fmt: str

    @property
    def size(self) -> int:
        """Bytes."""
        return struct.calcsize("<" + self.fmt)

    def pack(self, value: int) -> bytes:
        try:
            return struct.pack("<" + self.fmt, int(value))
        except struct.error:
            raise ParameterError(f"{value} does not fit a CANopen {self.name}") from None

    def unpack(self, data: bytes) -> int:
        return int(struct.unpack_from("<" + self.fmt, data)[0])


INT8 = DataType("INTEGER8", 0x02, "b")
INT16 = DataType("INTEGER16", 0x03, "h")
INT32 = DataType("INTEGER32", 0x04, "i")
UINT8 = DataType("UNSIGNED8", 0x05, "B")
UINT16 = DataType("UNSIGNED16", 0x06, "H")
UINT32 = DataType("UNSIGNED32", 0x07, "I")


@dataclass(frozen=True)
class Entry:
    """One object dictionary entry: index, sub-index, data type, name."""

    index: int
    sub: int
    type: DataType
    name: str

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.sub:02X} ({self.name})"


def _e(index: int, sub: int, t: DataType, name: str) -> Entry:
    return Entry(index, sub, t, name)


#: The objects the rigs use (CiA 301 communication objects and CiA 402 drive objects).
OD: dict[str, Entry] = {e.name: e for e in (
    _e(0x1000, 0, UINT32, "device type"),
    _e(0x1001, 0, UINT8, "error register"),
    _e(0x1006, 0, UINT32, "communication cycle period"),      # µs
    _e(0x1016, 1, UINT32, "consumer heartbeat time"),         # node id << 16 | ms
    _e(0x1017, 0, UINT16, "producer heartbeat time"),         # ms
    _e(0x603F, 0, UINT16, "error code"),
    _e(0x6007, 0, INT16, "abort connection option code"),
    _e(0x6040, 0, UINT16, "controlword"),
    _e(0x6041, 0, UINT16, "statusword"),
    _e(0x605A, 0, INT16, "quick stop option code"),
    _e(0x6060, 0, INT8, "modes of operation"),
    _e(0x6061, 0, INT8, "modes of operation display"),
    _e(0x6064, 0, INT32, "position actual value"),            # position units
    _e(0x6065, 0, UINT32, "following error window"),          # position units
    _e(0x6066, 0, UINT16, "following error time out"),        # ms
    _e(0x606C, 0, INT32, "velocity actual value"),            # position units/s
    _e(0x607A, 0, INT32, "target position"),                  # position units
    _e(0x607D, 1, INT32, "min position limit"),
    _e(0x607D, 2, INT32, "max position limit"),
    _e(0x607F, 0, UINT32, "max profile velocity"),            # position units/s
    _e(0x6085, 0, UINT32, "quick stop deceleration"),         # position units/s²
    _e(0x60C2, 1, UINT8, "interpolation time period value"),
    _e(0x60C2, 2, INT8, "interpolation time index"),          # period = value·10^index s
    _e(0x6502, 0, UINT32, "supported drive modes"),
)}

#: 0x6060 value of cyclic synchronous position mode.
MODE_CSP = 8
#: 0x6502 bit of cyclic synchronous position mode.
SUPPORTS_CSP = 1 << 7
#: 0x1000 low word of a CiA 402 device.
PROFILE_402 = 402
#: 0x605A: slow down on the quick-stop ramp (0x6085), then switch on disabled.
QUICK_STOP_RAMP = 2
#: 0x6007: on a lost connection (heartbeat, bus-off) the drive goes to FAULT (ramp stop).
ABORT_FAULT = 1


# --------------------------------------------------------------------------- state machine
class State(enum.Enum):
    """The CiA 402 power state machine's states."""

    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


#: Statusword (mask, value) of each state (CiA 402, statusword bits 0–3, 5, 6).
_SW = ((0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON), (0x4F, 0x40, State.SWITCH_ON_DISABLED),
       (0x6F, 0x21, State.READY_TO_SWITCH_ON), (0x6F, 0x23, State.SWITCHED_ON),
       (0x6F, 0x27, State.OPERATION_ENABLED), (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
       (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE), (0x4F, 0x08, State.FAULT))
#: The statusword bits 0–6 a drive reports in each state (voltage enabled, bit 4, set where
#: the power stage is on).
STATUS_BITS = {State.NOT_READY_TO_SWITCH_ON: 0x00, State.SWITCH_ON_DISABLED: 0x40,
               State.READY_TO_SWITCH_ON: 0x31, State.SWITCHED_ON: 0x33,
               State.OPERATION_ENABLED: 0x37, State.QUICK_STOP_ACTIVE: 0x17,
               State.FAULT_REACTION_ACTIVE: 0x1F, State.FAULT: 0x08}
#: Statusword bit 13 in CSP mode: following error.
SW_FOLLOWING_ERROR = 1 << 13
#: Statusword bit 9: remote (the drive takes commands from the bus).
SW_REMOTE = 1 << 9


def decode_statusword(sw: int) -> State:
    """The state a statusword says (CiA 402 table of statusword patterns)."""
    for mask, value, state in _SW:
        if sw & mask == value:
            return state
    raise DriveError(f"statusword 0x{sw:04X} is no CiA 402 state")


class Command(enum.Enum):
    """Controlword commands and the controlword a master writes for each."""

    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007          # also "disable operation" from operation enabled
    ENABLE_OPERATION = 0x000F
    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    FAULT_RESET = 0x0080        # acts on the rising edge of bit 7


def decode_controlword(cw: int) -> Command:
    """The command a controlword means (CiA 402 device control commands; bit 7 first)."""
    if cw & 0x80:
        return Command.FAULT_RESET
    if not cw & 0x02:
        return Command.DISABLE_VOLTAGE
    if not cw & 0x04:
        return Command.QUICK_STOP
    if not cw & 0x01:
        return Command.SHUTDOWN
    if not cw & 0x08:
        return Command.SWITCH_ON
    return Command.ENABLE_OPERATION


#: Drive-side transitions (CiA 402 numbers in the comments): (state, command) → state.
_TRANSITIONS: dict[tuple[State, Command], State] = {
    (State.SWITCH_ON_DISABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,            # 2
    (State.READY_TO_SWITCH_ON, Command.SWITCH_ON): State.SWITCHED_ON,                  # 3
    (State.SWITCHED_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,            # 4
    (State.OPERATION_ENABLED, Command.SWITCH_ON): State.SWITCHED_ON,                   # 5
    (State.SWITCHED_ON, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,                   # 6
    (State.READY_TO_SWITCH_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,          # 7
    (State.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,     # 7
    (State.OPERATION_ENABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,             # 8
    (State.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,      # 9
    (State.SWITCHED_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,            # 10
    (State.SWITCHED_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,                 # 10
    (State.OPERATION_ENABLED, Command.QUICK_STOP): State.QUICK_STOP_ACTIVE,            # 11
    (State.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,      # 12
}


class DriveStateMachine:
    """The drive side of the power state machine (what an emulated drive runs).

    :meth:`controlword` applies a master's controlword; :meth:`fault` is a fault event
    (transition 13, to FAULT REACTION ACTIVE); :meth:`reaction_done` and :meth:`quick_stop_done`
    end the drive's own ramps (transitions 14 and 12). :attr:`statusword` reports the state.
    A controlword that has no transition in the current state leaves it unchanged, as the
    profile says.
    """

    def __init__(self) -> None:
        self.state = State.SWITCH_ON_DISABLED      # transition 1 happened at power-on
        self._cw = 0
        self.following_error = False

    @property
    def statusword(self) -> int:
        sw = STATUS_BITS[self.state] | SW_REMOTE
        if self.following_error:
            sw |= SW_FOLLOWING_ERROR
        return sw

    def controlword(self, cw: int) -> State:
        rising_reset = bool(cw & 0x80) and not self._cw & 0x80
        self._cw = cw
        cmd = decode_controlword(cw)
        if cmd is Command.FAULT_RESET:
            if rising_reset and self.state is State.FAULT:                              # 15
                self.state = State.SWITCH_ON_DISABLED
                self.following_error = False
            return self.state
        if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return self.state
        self.state = _TRANSITIONS.get((self.state, cmd), self.state)
        return self.state

    def fault(self) -> None:
        if self.state not in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            self.state = State.FAULT_REACTION_ACTIVE                                    # 13

    def reaction_done(self) -> None:
        if self.state is State.FAULT_REACTION_ACTIVE:
            self.state = State.FAULT                                                    # 14

    def quick_stop_done(self) -> None:
        if self.state is State.QUICK_STOP_ACTIVE:
            self.state = State.SWITCH_ON_DISABLED                                       # 12

    @property
    def moving(self) -> bool:
        """Whether the drive controls the motor (set-points or its own ramps)."""
        return self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                              State.FAULT_REACTION_ACTIVE)


def enable_path(state: State) -> Command | None:
    """The next command on the way to OPERATION ENABLED from ``state`` (None: there);
    DriveError from FAULT (a fault is cleared only by an explicit reset)."""
    step = {State.SWITCH_ON_DISABLED: Command.SHUTDOWN,
            State.READY_TO_SWITCH_ON: Command.SWITCH_ON,
            State.SWITCHED_ON: Command.ENABLE_OPERATION,
            State.QUICK_STOP_ACTIVE: Command.DISABLE_VOLTAGE,
            State.OPERATION_ENABLED: None}
    if state not in step:
        raise DriveError(f"the drive is in {state.value.upper()}: it cannot be enabled "
                         f"(a fault needs `twinrig reset`; a drive not ready to switch on "
                         f"needs its power stage)")
    return step[state]


class SdoLink(Protocol):
    """What the CiA 402 layer needs from a transport: acyclic object access (SDO on CANopen,
    the CoE mailbox on EtherCAT). Errors are the transport's (a TwinrigError naming node,
    object and cause)."""

    def sdo_read(self, entry: Entry) -> int: ...

    def sdo_write(self, entry: Entry, value: int) -> None: ...


def drive_to(link: SdoLink, target: State, who: str, timeout: float = 0.5,
             poll: float = 0.002, clock: Callable[[], float] = time.monotonic,
             sleep: Callable[[float], None] = time.sleep) -> int:
    """Walk drive ``link`` through the state machine to ``target`` (OPERATION_ENABLED or
    SWITCHED_ON / SWITCH_ON_DISABLED on the way down), each transition checked: after each
    controlword the statusword must show the expected state within ``timeout`` s, else
    DriveError naming ``who``, the command, the state expected and the statusword seen.
    Returns the final statusword."""
    sw = link.sdo_read(OD["statusword"])
    for _ in range(8):
        state = decode_statusword(sw)
        if state is target:
            return sw
        if target is State.OPERATION_ENABLED:
            try:
                cmd = enable_path(state)
            except DriveError as e:
                raise DriveError(f"{who}: {e}") from None
            assert cmd is not None   # None only when already there
        else:
            cmd = {State.SWITCHED_ON: Command.SWITCH_ON,
                   State.READY_TO_SWITCH_ON: Command.SHUTDOWN,
                   State.SWITCH_ON_DISABLED: Command.DISABLE_VOLTAGE}[target]
        expect = _TRANSITIONS.get((state, cmd))
        if expect is None:
            raise DriveError(f"{who}: no transition from {state.value.upper()} to "
                             f"{target.value.upper()} by {cmd.name}")
        link.sdo_write(OD["controlword"], cmd.value)
        t_end = clock() + timeout
        while True:
            sw = link.sdo_read(OD["statusword"])
            if decode_statusword(sw) is expect:
                break
            if clock() > t_end:
                raise DriveError(
                    f"{who}: {cmd.name} (controlword 0x{cmd.value:04X}) should take the drive "
                    f"from {state.value.upper()} to {expect.value.upper()} within {timeout:g} s; "
                    f"statusword 0x{sw:04X} says {decode_statusword(sw).value.upper()}")
            sleep(poll)
    raise DriveError(f"{who}: did not reach {target.value.upper()} (statusword 0x{sw:04X})")


def fault_reset(link: SdoLink, who: str, timeout: float = 0.5,
                clock: Callable[[], float] = time.monotonic,
                sleep: Callable[[float], None] = time.sleep) -> int:
    """Clear a FAULT (transition 15: a rising edge of controlword bit 7); returns the error
    code 0x603F that was latched. DriveError if the drive stays in FAULT."""
    code = link.sdo_read(OD["error code"])
    link.sdo_write(OD["controlword"], Command.DISABLE_VOLTAGE.value)
    link.sdo_write(OD["controlword"], Command.FAULT_RESET.value)
    t_end = clock() + timeout
    while True:
        sw = link.sdo_read(OD["statusword"])
        if decode_statusword(sw) is not State.FAULT:
            return code
        if clock() > t_end:
            raise DriveError(f"{who}: still in FAULT {timeout:g} s after a fault reset "
                             f"(statusword 0x{sw:04X}, error code 0x{code:04X})")
        sleep(0.002)


# --------------------------------------------------------------------------- units
@dataclass(frozen=True)
class DriveUnits:
    """SI ↔ drive position units of one joint: one position unit = one encoder increment at
    the joint, so CF = counts_per_unit pulse/rad (eq. C.1: N·N_i/2π) or pulse/m.

    Attributes:
        joint: joint name. cf: position units per rad or m. unit: ``rad`` or ``m``.
    """

    joint: str
    cf: float
    unit: str = "rad"

    def to_counts(self, x: float, what: str = "position") -> int:
        """round(x·CF) (to nearest, ties to even, as ``twinrig export --units pulses``);
        ParameterError when it does not fit INTEGER32 or is not finite."""
        v = float(x) * self.cf
        if not math.isfinite(v) or not -2**31 <= round(v) < 2**31:
            raise ParameterError(f"{self.joint}: {what} {x:.6g} {self.unit} is {v:.6g} position "
                                 f"units, which must be a finite INTEGER32")
        return int(round(v))

    def to_counts_rate(self, x: float, what: str) -> int:
        """A non-negative rate (velocity, acceleration) or window as UNSIGNED32, rounded down
        (the drive's bound is never looser than the rig's)."""
        v = math.floor(float(x) * self.cf)
        if not 0 < v < 2**32:
            raise ParameterError(f"{self.joint}: {what} {x:.6g} is {v} position units, which "
                                 f"must be in [1, 2^32)")
        return int(v)

    def from_counts(self, n: float) -> float:
        return float(n) / self.cf


def joint_units(spec: RigSpec) -> tuple[DriveUnits, ...]:
    """The :class:`DriveUnits` of every commanded joint, from its encoder (App. C)."""
    return tuple(DriveUnits(lim.name, spec.encoder(lim.name).counts_per_unit, lim.unit)
                 for lim in spec.limits)


def interpolation_period(period: float) -> tuple[int, int]:
    """0x60C2 (value, index) with value·10^index = ``period`` s exactly, value in 1–255 and
    index in −9…0; ParameterError when the period has no such form."""
    for index in range(0, -10, -1):
        v = period / 10.0**index
        r = round(v)
        if 1 <= r <= 255 and abs(v - r) <= 1e-9 * r:
            return r, index
    raise ParameterError(f"interpolation period {period:g} s cannot be written as value·10^index "
                         f"with value in 1–255 (CiA 402 object 0x60C2)")


@dataclass(frozen=True)
class ConfigWrite:
    """One SDO write of the configuration: the entry, the value (raw, position units) and
    what it is in SI, for messages."""

    entry: Entry
    value: int
    meaning: str


def drive_configuration(lim: JointLimits, units: DriveUnits, period: float, master_id: int,
                        consumer_ms: int, producer_ms: int) -> tuple[ConfigWrite, ...]:
    """The SDO writes that configure one drive before anything moves, in order:
    cyclic synchronous position mode; interpolation period = the plan's ``period``;
    communication cycle period; software position limits, max profile velocity, following
    error window, quick-stop ramp and option code from the joint's limits ``lim``; heartbeat
    consumer of the master (``master_id``, ``consumer_ms``) and producer (``producer_ms``);
    on a lost connection the drive faults (ramp stop)."""
    val, idx = interpolation_period(period)
    u = lim.unit
    out = [
        ConfigWrite(OD["modes of operation"], MODE_CSP, "cyclic synchronous position"),
        ConfigWrite(OD["interpolation time period value"], val, f"{period:g} s"),
        ConfigWrite(OD["interpolation time index"], idx, f"10^{idx}"),
        ConfigWrite(OD["communication cycle period"], int(round(period * 1e6)), f"{period:g} s"),
        ConfigWrite(OD["min position limit"], units.to_counts(lim.lower, "lower limit"),
                    f"{lim.lower:.6g} {u}"),
        ConfigWrite(OD["max position limit"], units.to_counts(lim.upper, "upper limit"),
                    f"{lim.upper:.6g} {u}"),
        ConfigWrite(OD["max profile velocity"], units.to_counts_rate(lim.velocity, "velocity limit"),
                    f"{lim.velocity:.6g} {u}/s"),
        ConfigWrite(OD["following error window"],
                    units.to_counts_rate(lim.following_error, "following error limit"),
                    f"{lim.following_error:.6g} {u}"),
        ConfigWrite(OD["following error time out"], 0, "at once"),
        ConfigWrite(OD["quick stop deceleration"],
                    units.to_counts_rate(lim.acceleration, "acceleration limit"),
                    f"{lim.acceleration:.6g} {u}/s²"),
        ConfigWrite(OD["quick stop option code"], QUICK_STOP_RAMP, "ramp, then disabled"),
        ConfigWrite(OD["abort connection option code"], ABORT_FAULT, "fault on a lost link"),
        ConfigWrite(OD["consumer heartbeat time"], (master_id << 16) | consumer_ms,
                    f"master node {master_id} within {consumer_ms} ms"),
        ConfigWrite(OD["producer heartbeat time"], producer_ms, f"every {producer_ms} ms"),
    ]
    return tuple(out)


# --------------------------------------------------------------------------- process data
@dataclass(frozen=True)
class PdoLayout:
    """One PDO: its name, its COB-ID offset from the node id (0x200 + id for RPDO1, ...), its
    mapping index (0x1600, 0x1A00, ...) and the entries it maps, in order."""

    name: str
    cob_base: int
    comm_index: int
    map_index: int
    entries: tuple[Entry, ...]

    @property
    def size(self) -> int:
        """Data bytes (at most 8 on classic CAN)."""
        return sum(e.type.size for e in self.entries)

    @property
    def fmt(self) -> str:
        return "<" + "".join(e.type.fmt for e in self.entries)

    def pack(self, *values: int) -> bytes:
        return struct.pack(self.fmt, *values)

    def unpack(self, data: bytes) -> tuple[int, ...]:
        if len(data) != self.size:
            raise ValueError(f"{self.name}: {len(data)} data bytes, expected {self.size}")
        return struct.unpack(self.fmt, data)

    def mapping_words(self) -> tuple[int, ...]:
        """The mapping entries as written to ``map_index`` sub 1.. (index << 16 | sub << 8 |
        bits)."""
        return tuple((e.index << 16) | (e.sub << 8) | (8 * e.type.size) for e in self.entries)


#: Sent by the master every cycle, one per drive: target position + controlword (6 bytes).
RX_PDO = PdoLayout("RPDO1", 0x200, 0x1400, 0x1600, (OD["target position"], OD["controlword"]))
#: Sent by every drive at SYNC: statusword + position actual (6 bytes) and velocity actual
#: (4 bytes) — the three objects do not fit one classic CAN frame (10 > 8 bytes).
TX_PDOS = (PdoLayout("TPDO1", 0x180, 0x1800, 0x1A00, (OD["statusword"], OD["position actual value"])),
           PdoLayout("TPDO2", 0x280, 0x1801, 0x1A01, (OD["velocity actual value"],)))


#: EMCY error codes the emulated drives send (CiA 301 / CiA 402), with their meaning.
EMCY_CODES: dict[int, str] = {
    0x0000: "error reset or no error",
    0x2310: "continuous over-current (output side)",
    0x8130: "life guard or heartbeat error",
    0x8140: "recovered from bus-off",
    0x8200: "protocol error (a PDO configuration the drive does not support)",
    0x8400: "velocity speed controller (measured velocity beyond the limit)",
    0x8611: "following error",
    0x8612: "reference limit (a set-point beyond the drive's limits)",
    0x8700: "sync controller (SYNC lost)",
}


def emcy_meaning(code: int) -> str:
    """What an EMCY error code means (CiA 301 / 402 classes for codes not in the table)."""
    if code in EMCY_CODES:
        return EMCY_CODES[code]
    classes = {0x1: "generic", 0x2: "current", 0x3: "voltage", 0x4: "temperature",
               0x5: "device hardware", 0x6: "device software", 0x7: "additional modules",
               0x8: "monitoring / communication", 0x9: "external", 0xF: "additional functions",
               0xFF: "manufacturer specific"}
    if code >> 8 == 0xFF:
        return "manufacturer specific"
    return f"{classes.get(code >> 12, 'unknown')} error"
