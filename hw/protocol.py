"""The twinrig wire protocol: versioned binary messages over UDP (see ``hw/PROTOCOL.md``).

Every datagram is ``header | payload | crc``:

- header ``!2sBBIIH`` (14 bytes, network byte order): magic ``b"TW"``, version (1), message
  type, session id (u32, chosen by the adapter, never 0), sequence number (u32, per sender and
  session, +1 per datagram), payload length (u16);
- payload, laid out per type below;
- CRC-32 (``zlib.crc32``) of header + payload, u32.

A datagram is at most :data:`MAX_DATAGRAM` bytes. :func:`decode` accepts only well-formed
datagrams and raises :class:`ProtocolError` (a TwinrigError) for anything else: wrong magic,
version, type, length or CRC, counts that do not match the payload, non-finite numbers. It
never raises anything else on any input (fuzzed with hypothesis).
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum
from typing import Union

import numpy as np

from models.errors import TwinrigError

MAGIC = b"TW"
VERSION = 1
HEADER = struct.Struct("!2sBBIIH")
CRC = struct.Struct("!I")
#: Largest datagram, bytes (fits an Ethernet MTU with IPv4 and UDP headers).
MAX_DATAGRAM = 1400
MAX_PAYLOAD = MAX_DATAGRAM - HEADER.size - CRC.size
#: Longest reason text, bytes (UTF-8).
MAX_TEXT = 480
MAX_JOINTS = 16
RIG_NAME_LEN = 16


class ProtocolError(TwinrigError):
    """A datagram that is not a valid message of this protocol version."""


class MsgType(IntEnum):
    HELLO = 1
    HELLO_ACK = 2
    SETPOINTS = 3
    START = 4
    STOP = 5
    ESTOP = 6
    HEARTBEAT = 7
    RESEND = 8
    BYE = 9
    STATE = 10
    STATUS = 11


class RigState(IntEnum):
    """The rig side's state machine (reported in STATE and STATUS)."""

    IDLE = 0        # no session
    READY = 1       # configured, holding still, filling the buffer
    RUNNING = 2     # playing set-points at the period
    STOPPING = 3    # controlled stop in progress (decelerating)
    STOPPED = 4     # stopped after a fault or a STOP request; reason says why
    DONE = 5        # every set-point played; holding the last one
    ESTOPPED = 6    # emergency stop: holding where it was


class Reason(IntEnum):
    """Why the rig stopped (or NONE)."""

    NONE = 0
    REQUESTED = 1       # the adapter asked (STOP)
    ESTOP = 2           # emergency stop
    BUFFER_DRY = 3      # the set-point buffer ran dry before the end
    LINK_QUIET = 4      # nothing from the adapter for the link timeout
    SEQUENCE_GAP = 5    # too many datagrams lost in a row
    LIMIT = 6           # a measured excursion or a set-point beyond a limit
    FEEDBACK = 7        # (adapter side) stale or missing feedback
    PROTOCOL = 8        # a peer violated the protocol (wrong session, bad sample index)
    INTERNAL = 9        # the simulator failed (MuJoCo warning)


@dataclass(frozen=True)
class Hello:
    rig: str
    n_joints: int
    n_channels: int
    period_ns: int


@dataclass(frozen=True)
class HelloAck:
    rig: str
    n_joints: int
    n_channels: int
    period_ns: int
    capacity: int
    state: RigState
    position: tuple[float, ...]   # current measured channels (n_channels)


@dataclass(frozen=True)
class Setpoints:
    first: int
    values: np.ndarray            # (count, n_joints) float64

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Setpoints) and self.first == other.first
                and self.values.shape == other.values.shape
                and bool(np.array_equal(self.values, other.values)))


@dataclass(frozen=True)
class Start:
    total: int                    # number of set-points in the run
    aim: tuple[float, ...]        # final set-point per joint (where sensors are aimed)


@dataclass(frozen=True)
class Stop:
    reason: Reason
    text: str


@dataclass(frozen=True)
class EStop:
    reason: Reason
    text: str


@dataclass(frozen=True)
class Heartbeat:
    pass


@dataclass(frozen=True)
class Resend:
    first: int
    count: int


@dataclass(frozen=True)
class Bye:
    pass


@dataclass(frozen=True)
class State:
    state: RigState
    reason: Reason
    buffer_end: int               # contiguous set-points received: [0, buffer_end)
    first: int                    # sample index of values[0]
    values: np.ndarray            # (count, n_channels) float64
    valid: np.ndarray             # (count, n_channels) bool

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, State) and (self.state, self.reason, self.buffer_end, self.first)
                == (other.state, other.reason, other.buffer_end, other.first)
                and bool(np.array_equal(self.values, other.values))
                and bool(np.array_equal(self.valid, other.valid)))


@dataclass(frozen=True)
class Status:
    state: RigState
    reason: Reason
    buffer_end: int
    played_end: int               # samples played: [0, played_end)
    text: str


Message = Union[Hello, HelloAck, Setpoints, Start, Stop, EStop, Heartbeat, Resend, Bye, State,
                Status]


@dataclass(frozen=True)
class Packet:
    """A decoded datagram: header fields and the message."""

    type: MsgType
    session: int
    seq: int
    msg: Message


_HELLO = struct.Struct("!16sHHQ")
_HELLO_ACK = struct.Struct("!16sHHQIB")
_SETP = struct.Struct("!IHH")
_START = struct.Struct("!IH")
_REASON = struct.Struct("!B")
_RESEND = struct.Struct("!II")
_STATE = struct.Struct("!BBIIHH")
_STATUS = struct.Struct("!BBII")

_TYPES = {Hello: MsgType.HELLO, HelloAck: MsgType.HELLO_ACK, Setpoints: MsgType.SETPOINTS,
          Start: MsgType.START, Stop: MsgType.STOP, EStop: MsgType.ESTOP,
          Heartbeat: MsgType.HEARTBEAT, Resend: MsgType.RESEND, Bye: MsgType.BYE,
          State: MsgType.STATE, Status: MsgType.STATUS}


def max_setpoints(n_joints: int) -> int:
    """Most set-point samples one SETPOINTS datagram carries for ``n_joints`` joints."""
    return (MAX_PAYLOAD - _SETP.size) // (8 * n_joints)


def max_states(n_channels: int) -> int:
    """Most samples one STATE datagram carries (8 bytes per value + 2 bytes valid mask)."""
    return (MAX_PAYLOAD - _STATE.size) // (8 * n_channels + 2)


def _name(s: str) -> bytes:
    b = s.encode("ascii")
    if len(b) > RIG_NAME_LEN:
        raise ProtocolError(f"rig name {s!r} is longer than {RIG_NAME_LEN} bytes")
    return b.ljust(RIG_NAME_LEN, b"\0")


def _text(s: str) -> bytes:
    """UTF-8, cut to MAX_TEXT bytes at a character boundary."""
    return s.encode("utf-8")[:MAX_TEXT].decode("utf-8", errors="ignore").encode("utf-8")


def _payload(msg: Message) -> bytes:
    if isinstance(msg, Hello):
        return _HELLO.pack(_name(msg.rig), msg.n_joints, msg.n_channels, msg.period_ns)
    if isinstance(msg, HelloAck):
        return (_HELLO_ACK.pack(_name(msg.rig), msg.n_joints, msg.n_channels, msg.period_ns,
                                msg.capacity, int(msg.state))
                + np.asarray(msg.position, ">f8").tobytes())
    if isinstance(msg, Setpoints):
        v = np.asarray(msg.values, dtype=float)
        if v.ndim != 2:
            raise ProtocolError(f"set-points must be (count, n_joints), got shape {v.shape}")
        return _SETP.pack(msg.first, v.shape[0], v.shape[1]) + v.astype(">f8").tobytes()
    if isinstance(msg, Start):
        return _START.pack(msg.total, len(msg.aim)) + np.asarray(msg.aim, ">f8").tobytes()
    if isinstance(msg, (Stop, EStop)):
        return _REASON.pack(int(msg.reason)) + _text(msg.text)
    if isinstance(msg, (Heartbeat, Bye)):
        return b""
    if isinstance(msg, Resend):
        return _RESEND.pack(msg.first, msg.count)
    if isinstance(msg, State):
        v = np.asarray(msg.values, dtype=float)
        ok = np.asarray(msg.valid, dtype=bool)
        if v.ndim != 2 or ok.shape != v.shape:
            raise ProtocolError(f"state values/valid must be equal (count, n_channels), got "
                                f"{v.shape} and {ok.shape}")
        masks = (ok.astype(np.uint16) << np.arange(v.shape[1], dtype=np.uint16)).sum(axis=1)
        return (_STATE.pack(int(msg.state), int(msg.reason), msg.buffer_end, msg.first,
                            v.shape[0], v.shape[1])
                + v.astype(">f8").tobytes() + masks.astype(">u2").tobytes())
    if isinstance(msg, Status):
        return _STATUS.pack(int(msg.state), int(msg.reason), msg.buffer_end,
                            msg.played_end) + _text(msg.text)
    raise ProtocolError(f"not a protocol message: {type(msg).__name__}")


def encode(msg: Message, session: int, seq: int) -> bytes:
    """One datagram for ``msg``; ProtocolError if it does not fit :data:`MAX_DATAGRAM`."""
    try:
        body = _payload(msg)
        head = HEADER.pack(MAGIC, VERSION, int(_TYPES[type(msg)]), session, seq, len(body))
    except struct.error as e:
        raise ProtocolError(f"cannot encode {type(msg).__name__}: {e}") from None
    if len(body) > MAX_PAYLOAD:
        raise ProtocolError(f"{type(msg).__name__} payload of {len(body)} bytes exceeds "
                            f"{MAX_PAYLOAD} bytes")
    data = head + body
    return data + CRC.pack(zlib.crc32(data))


def _finite(a: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(a)):
        raise ProtocolError(f"{what} contains NaN or infinite values")
    return a


def _doubles(b: bytes, n: int, what: str) -> np.ndarray:
    if len(b) != 8 * n:
        raise ProtocolError(f"{what}: expected {8 * n} bytes, got {len(b)}")
    return _finite(np.frombuffer(b, ">f8").astype(float), what)


def _decode_name(b: bytes) -> str:
    raw = b.rstrip(b"\0")
    try:
        s = raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("rig name is not ASCII") from None
    if not s.isprintable():
        raise ProtocolError("rig name has unprintable characters")
    return s


def _decode_text(b: bytes) -> str:
    if len(b) > MAX_TEXT:
        raise ProtocolError(f"text longer than {MAX_TEXT} bytes")
    try:
        return b.decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError("text is not valid UTF-8") from None


def _enum(cls, v: int, what: str):
    try:
        return cls(v)
    except ValueError:
        raise ProtocolError(f"unknown {what} {v}") from None


def _exact(s: struct.Struct, body: bytes, what: str, rest: bool = False):
    if len(body) < s.size or (not rest and len(body) != s.size):
        raise ProtocolError(f"{what} payload has {len(body)} bytes, expected "
                            f"{'at least ' if rest else ''}{s.size}")
    return s.unpack_from(body), body[s.size:]


def _decode_payload(t: MsgType, body: bytes) -> Message:
    if t == MsgType.HELLO:
        (name, nj, nc, pns), _ = _exact(_HELLO, body, "HELLO")
        _check_dims(nj, nc)
        if pns == 0:
            raise ProtocolError("HELLO period must be > 0 ns")
        return Hello(_decode_name(name), nj, nc, pns)
    if t == MsgType.HELLO_ACK:
        (name, nj, nc, pns, cap, st), rest = _exact(_HELLO_ACK, body, "HELLO_ACK", rest=True)
        _check_dims(nj, nc)
        pos = _doubles(rest, nc, "HELLO_ACK position")
        return HelloAck(_decode_name(name), nj, nc, pns, cap, _enum(RigState, st, "state"),
                        tuple(float(x) for x in pos))
    if t == MsgType.SETPOINTS:
        (first, count, nj), rest = _exact(_SETP, body, "SETPOINTS", rest=True)
        if not 1 <= nj <= MAX_JOINTS or count < 1:
            raise ProtocolError(f"SETPOINTS with {count} samples of {nj} joints")
        v = _doubles(rest, count * nj, "SETPOINTS values")
        return Setpoints(first, v.reshape(count, nj))
    if t == MsgType.START:
        (total, nj), rest = _exact(_START, body, "START", rest=True)
        if not 1 <= nj <= MAX_JOINTS or total < 1:
            raise ProtocolError(f"START with {total} samples of {nj} joints")
        return Start(total, tuple(float(x) for x in _doubles(rest, nj, "START aim")))
    if t in (MsgType.STOP, MsgType.ESTOP):
        (r,), rest = _exact(_REASON, body, t.name, rest=True)
        cls = Stop if t == MsgType.STOP else EStop
        return cls(_enum(Reason, r, "reason"), _decode_text(rest))
    if t in (MsgType.HEARTBEAT, MsgType.BYE):
        if body:
            raise ProtocolError(f"{t.name} must have an empty payload, got {len(body)} bytes")
        return Heartbeat() if t == MsgType.HEARTBEAT else Bye()
    if t == MsgType.RESEND:
        (first, count), _ = _exact(_RESEND, body, "RESEND")
        if count < 1:
            raise ProtocolError("RESEND count must be >= 1")
        return Resend(first, count)
    if t == MsgType.STATE:
        (st, r, bend, first, count, nc), rest = _exact(_STATE, body, "STATE", rest=True)
        if not 1 <= nc <= MAX_JOINTS or count < 1:
            raise ProtocolError(f"STATE with {count} samples of {nc} channels")
        if len(rest) != count * (8 * nc + 2):
            raise ProtocolError(f"STATE: expected {count * (8 * nc + 2)} bytes of samples, got "
                                f"{len(rest)}")
        v = _doubles(rest[:8 * count * nc], count * nc, "STATE values").reshape(count, nc)
        masks = np.frombuffer(rest[8 * count * nc:], ">u2").astype(np.uint16)
        if np.any(masks >> np.uint16(nc)):
            raise ProtocolError("STATE valid mask has bits beyond the channel count")
        valid = ((masks[:, None] >> np.arange(nc, dtype=np.uint16)) & 1).astype(bool)
        return State(_enum(RigState, st, "state"), _enum(Reason, r, "reason"), bend, first, v,
                     valid)
    if t == MsgType.STATUS:
        (st, r, bend, pend), rest = _exact(_STATUS, body, "STATUS", rest=True)
        return Status(_enum(RigState, st, "state"), _enum(Reason, r, "reason"), bend, pend,
                      _decode_text(rest))
    raise ProtocolError(f"unknown message type {int(t)}")  # pragma: no cover


def _check_dims(nj: int, nc: int) -> None:
    if not (1 <= nj <= MAX_JOINTS and 1 <= nc <= MAX_JOINTS):
        raise ProtocolError(f"joint/channel counts must be in [1, {MAX_JOINTS}], got {nj}, {nc}")


def decode(data: bytes) -> Packet:
    """Decode one datagram; :class:`ProtocolError` for anything malformed."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"datagram must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) > MAX_DATAGRAM:
        raise ProtocolError(f"datagram of {len(data)} bytes exceeds {MAX_DATAGRAM} bytes")
    if len(data) < HEADER.size + CRC.size:
        raise ProtocolError(f"datagram of {len(data)} bytes is shorter than a header + CRC")
    magic, ver, typ, session, seq, length = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {magic!r}")
    if ver != VERSION:
        raise ProtocolError(f"unsupported protocol version {ver} (this is version {VERSION})")
    if len(data) != HEADER.size + length + CRC.size:
        raise ProtocolError(f"length field says {length} payload bytes, datagram has "
                            f"{len(data) - HEADER.size - CRC.size}")
    (crc,) = CRC.unpack_from(data, HEADER.size + length)
    if crc != zlib.crc32(data[:HEADER.size + length]):
        raise ProtocolError("CRC mismatch")
    if session == 0:
        raise ProtocolError("session id 0 is reserved")
    t = _enum(MsgType, typ, "message type")
    body = data[HEADER.size:HEADER.size + length]
    try:
        msg = _decode_payload(t, body)
    except (struct.error, ValueError, OverflowError) as e:  # belt and braces
        raise ProtocolError(f"malformed {t.name}: {e}") from None
    return Packet(t, session, seq, msg)


def period_ns(period: float) -> int:
    """A period in s as whole nanoseconds."""
    return int(round(period * 1e9))


def seq_after(a: int, b: int) -> bool:
    """True if sequence number ``a`` is newer than ``b`` (u32 wrap-around, RFC 1982)."""
    return a != b and ((a - b) & 0xFFFFFFFF) < 0x80000000


def seq_distance(a: int, b: int) -> int:
    """How far ``a`` is ahead of ``b`` (mod 2^32)."""
    return (a - b) & 0xFFFFFFFF


def is_finite_tuple(x: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) for v in x)
