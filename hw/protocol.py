"""The twinrig wire protocol, version 2: authenticated binary messages over UDP.

See ``hw/PROTOCOL.md`` for the session, the state machine of the rig side and the threat
model. Every datagram is ``header | payload | tag``:

- header ``!2sBBIIH`` (14 bytes, network byte order): magic ``b"TW"``, version (2), message
  type, session id (u32, chosen by the adapter, never 0), sequence number (u32, per sender and
  session, +1 per datagram), payload length (u16);
- payload, laid out per type below;
- tag: 16 bytes of keyed BLAKE2b over header + payload. HELLO and HELLO_ACK are keyed with
  the pre-shared key (:func:`handshake_tag`), every other message with the session key
  derived from the pre-shared key and both sides' nonces (:func:`session_key`). With no key
  (``b""``, insecure loopback mode) the tag is an unkeyed BLAKE2b: an integrity check only.

A datagram is at most :data:`MAX_DATAGRAM` bytes. :func:`decode` accepts only well-formed,
authentic datagrams and raises :class:`ProtocolError` (a TwinrigError) for anything else:
wrong magic, version, type, length or tag, counts that do not match the payload, non-finite
numbers. It never raises anything else on any input (fuzzed with hypothesis).

:class:`SeqWindow` is the receiver's sliding anti-replay window with loss detection that
tolerates reordering (a gap is loss only once it stayed open for ``reorder_timeout`` s).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import math
import os
import secrets
import socket
import stat
import struct
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Union

import numpy as np

from models.errors import ParameterError, TwinrigError

MAGIC = b"TW"
VERSION = 2
HEADER = struct.Struct("!2sBBIIH")
#: Authentication tag length, bytes (BLAKE2b-128).
TAG_LEN = 16
#: Largest datagram, bytes (fits an Ethernet MTU with IPv4 and UDP headers).
MAX_DATAGRAM = 1400
MAX_PAYLOAD = MAX_DATAGRAM - HEADER.size - TAG_LEN
#: Longest reason text, bytes (UTF-8).
MAX_TEXT = 480
MAX_JOINTS = 16
RIG_NAME_LEN = 16
NONCE_LEN = 16
#: Largest sample index / count a peer may name (the 2-million-sample budget, with room for
#: a stop ramp); anything larger is malformed.
MAX_INDEX = 4_000_000
#: A RESEND is padded to this many payload bytes so that its answer (one STATE datagram of at
#: most MAX_DATAGRAM bytes) is at most 4× the request: no amplification.
RESEND_PAYLOAD = 352
#: A HELLO is padded to this many payload bytes so that the HELLO_ACK it draws (at most
#: about 842 bytes with 16 joints, 16 channels and a full text) is at most 4× the request.
HELLO_PAYLOAD = 200
#: Pre-shared key length range, bytes (BLAKE2b takes keys up to 64 bytes).
KEY_MIN, KEY_MAX = 16, 64

_PERSON_HANDSHAKE = b"twinrig-hs-v2"
_PERSON_SESSION = b"twinrig-ss-v2"
_PERSON_KDF = b"twinrig-kdf-v2"


class ProtocolError(TwinrigError):
    """A datagram that is not a valid, authentic message of this protocol version."""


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
    RESET = 12


#: Messages keyed with the pre-shared key (everything else uses the session key).
HANDSHAKE_TYPES = frozenset({MsgType.HELLO, MsgType.HELLO_ACK})


class RigState(IntEnum):
    """The rig side's state machine (reported in HELLO_ACK, STATE and STATUS)."""

    IDLE = 0        # no session
    READY = 1       # configured, holding still, filling the buffer
    RUNNING = 2     # playing set-points at the period
    STOPPING = 3    # controlled stop in progress (decelerating)
    STOPPED = 4     # stopped after a fault or a STOP request; reason says why
    DONE = 5        # every set-point played; holding the last one
    ESTOPPED = 6    # emergency stop: holding where it was


class Reason(IntEnum):
    """Why the rig stopped, refused or is latched (or NONE)."""

    NONE = 0
    REQUESTED = 1       # the adapter asked (STOP)
    ESTOP = 2           # emergency stop
    BUFFER_DRY = 3      # the set-point buffer ran dry before the end
    LINK_QUIET = 4      # nothing authentic from the adapter for the supervision timeout
    SEQUENCE_GAP = 5    # too many datagrams lost in a row (past the reordering window)
    LIMIT = 6           # a measured excursion or a set-point beyond a limit
    FEEDBACK = 7        # (adapter side) stale or missing feedback
    PROTOCOL = 8        # a peer violated the protocol (mismatch, impossible field value)
    INTERNAL = 9        # the simulator failed (MuJoCo warning)
    POSITION = 10       # the plan does not start where the rig stands
    OVERRUN = 11        # (realtime) the servo loop fell further behind than the buffer absorbs
    LOG = 12            # the run log could not be written (disk full, I/O error)
    LATCHED = 13        # refused: a fault is latched until an explicit reset
    RATE = 14           # refused: too many sessions in a short time


@dataclass(frozen=True)
class Hello:
    rig: str
    n_joints: int
    n_channels: int
    period_ns: int
    nonce: bytes                  # the adapter's session nonce (NONCE_LEN bytes)


@dataclass(frozen=True)
class HelloAck:
    rig: str
    n_joints: int
    n_channels: int
    period_ns: int
    capacity: int                 # set-points buffered ahead of the servo loop
    state: RigState
    latched: Reason               # a latched fault (NONE if none): only RESET is accepted
    supervision_ns: int           # the rig stops this long after the last authentic datagram
    nonce: bytes                  # echo of the adapter's nonce (freshness)
    rig_nonce: bytes              # the rig's session nonce
    held: tuple[float, ...]       # the set-point the rig holds now (n_joints)
    position: tuple[float, ...]   # measured channels now (n_channels)
    valid: tuple[bool, ...]       # which channels measured (n_channels)
    text: str = ""                # the latched fault's text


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
    count: int                    # answered with at most one STATE datagram


@dataclass(frozen=True)
class Bye:
    pass


@dataclass(frozen=True)
class Reset:
    text: str                     # who asks and why (logged by the rig)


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
    latched: Reason = Reason.NONE
    paced: bool = False           # the rig's loop runs on the wall clock (realtime)
    late_ticks: int = 0           # (realtime) ticks played more than one period late
    late_p99_us: int = 0          # 99th percentile of tick lateness, µs
    late_worst_us: int = 0        # worst tick lateness, µs


Message = Union[Hello, HelloAck, Setpoints, Start, Stop, EStop, Heartbeat, Resend, Bye, Reset,
                State, Status]


@dataclass(frozen=True)
class Packet:
    """A decoded datagram: header fields and the message."""

    type: MsgType
    session: int
    seq: int
    msg: Message


@dataclass(frozen=True)
class Header:
    """The header of a datagram, read before its tag is checked (to choose the key)."""

    type: MsgType
    session: int
    seq: int


_HELLO = struct.Struct(f"!16sHHQ{NONCE_LEN}s")
_HELLO_ACK = struct.Struct(f"!16sHHQIBBQ{NONCE_LEN}s{NONCE_LEN}sH")
_SETP = struct.Struct("!IHH")
_START = struct.Struct("!IH")
_REASON = struct.Struct("!B")
_RESEND = struct.Struct("!IH")
_STATE = struct.Struct("!BBIIHH")
_STATUS = struct.Struct("!BBIIBBIII")

_TYPES = {Hello: MsgType.HELLO, HelloAck: MsgType.HELLO_ACK, Setpoints: MsgType.SETPOINTS,
          Start: MsgType.START, Stop: MsgType.STOP, EStop: MsgType.ESTOP,
          Heartbeat: MsgType.HEARTBEAT, Resend: MsgType.RESEND, Bye: MsgType.BYE,
          Reset: MsgType.RESET, State: MsgType.STATE, Status: MsgType.STATUS}

_U32 = 0xFFFFFFFF


def max_setpoints(n_joints: int) -> int:
    """Most set-point samples one SETPOINTS datagram carries for ``n_joints`` joints."""
    return (MAX_PAYLOAD - _SETP.size) // (8 * n_joints)


def max_states(n_channels: int) -> int:
    """Most samples one STATE datagram carries (8 bytes per value + 2 bytes valid mask)."""
    return (MAX_PAYLOAD - _STATE.size) // (8 * n_channels + 2)


# ---------------------------------------------------------------------- keys
def new_nonce() -> bytes:
    return secrets.token_bytes(NONCE_LEN)


def session_key(psk: bytes, nonce: bytes, rig_nonce: bytes, session: int) -> bytes:
    """The key of one session: keyed BLAKE2b of both nonces and the session id (32 bytes).

    Both sides contribute a fresh nonce, so datagrams captured in one session are never
    authentic in another."""
    return hashlib.blake2b(nonce + rig_nonce + struct.pack("!I", session), key=psk,
                           digest_size=32, person=_PERSON_KDF).digest()


def _tag(key: bytes, data: bytes, handshake: bool) -> bytes:
    return hashlib.blake2b(data, key=key, digest_size=TAG_LEN,
                           person=_PERSON_HANDSHAKE if handshake else _PERSON_SESSION).digest()


def handshake_tag(psk: bytes, data: bytes) -> bytes:
    """Tag of a HELLO / HELLO_ACK (keyed with the pre-shared key)."""
    return _tag(psk, data, True)


def load_key(path: str | Path) -> bytes:
    """Read a pre-shared key file: hex text of 16–64 bytes (``twinrig keygen`` writes one).

    Refused (ParameterError naming the file and the rule) when it is not a regular file, when
    group or others may read or write it (mode must be 0600 or stricter), or when its content
    is not hex of the right length."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as e:
        raise ParameterError(f"key file {str(p)!r} cannot be read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"key file {str(p)!r} is not a regular file")
    if st.st_mode & 0o077:
        raise ParameterError(f"key file {str(p)!r} has mode {stat.S_IMODE(st.st_mode):04o}: it "
                             f"must not be readable or writable by group or others "
                             f"(chmod 600 {p})")
    try:
        text = p.read_text(encoding="ascii").strip()
        key = bytes.fromhex(text)
    except (OSError, UnicodeDecodeError, ValueError):
        raise ParameterError(f"key file {str(p)!r} must hold the key as hex text "
                             f"({2 * KEY_MIN}–{2 * KEY_MAX} hex digits)") from None
    if not KEY_MIN <= len(key) <= KEY_MAX:
        raise ParameterError(f"key in {str(p)!r} must be {KEY_MIN}–{KEY_MAX} bytes, got "
                             f"{len(key)}")
    return key


def write_key(path: str | Path, nbytes: int = 32) -> Path:
    """Write a new random key (hex) to ``path`` with mode 0600; refuses to overwrite."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        if p.is_dir():
            raise ParameterError(f"key file {str(p)!r} is a folder: give the name of the key "
                                 f"file to create (e.g. {str(p / 'rig.key')!r})") from None
        raise ParameterError(f"key file {str(p)!r} exists; remove it first to replace the "
                             f"key") from None
    except OSError as e:
        raise ParameterError(f"cannot create key file {str(p)!r}: {e.strerror}") from None
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(secrets.token_bytes(nbytes).hex() + "\n")
    os.chmod(p, 0o600)
    return p


def is_loopback(host: str) -> bool:
    """True if ``host`` (a name or an address) resolves to a loopback address only."""
    try:
        addrs = {str(ai[4][0])   # the host address: a str for AF_INET and AF_INET6
                 for ai in socket.getaddrinfo(host, None, type=socket.SOCK_DGRAM)}
    except (OSError, UnicodeError):
        return False
    try:
        return bool(addrs) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback
                                   for a in addrs)
    except ValueError:
        return False


def authentication(key: bytes | None, insecure_loopback: bool, hosts: tuple[str, ...],
                   who: str) -> bytes:
    """The pre-shared key a side uses: ``key``, or ``b""`` in insecure mode, which is allowed
    only when asked for and only when every address in ``hosts`` is loopback.

    Raises ParameterError with the reason otherwise."""
    if key is not None:
        if insecure_loopback:
            raise ParameterError(f"{who}: give either a key or --insecure-loopback, not both")
        if not isinstance(key, (bytes, bytearray)) or not KEY_MIN <= len(key) <= KEY_MAX:
            raise ParameterError(f"{who}: key must be {KEY_MIN}–{KEY_MAX} bytes")
        return bytes(key)
    if not insecure_loopback:
        raise ParameterError(f"{who}: no key: give --key FILE (make one with `twinrig keygen "
                             f"FILE` and copy it to both sides) or, on loopback only, "
                             f"--insecure-loopback")
    far = [h for h in hosts if not is_loopback(h)]
    if far:
        raise ParameterError(f"{who}: --insecure-loopback is only allowed on loopback, but "
                             f"{far[0]!r} is not a loopback address: an unauthenticated rig "
                             f"must not be reachable from a network; use --key FILE")
    return b""


# ---------------------------------------------------------------------- encoding
def _name(s: str) -> bytes:
    b = s.encode("ascii")
    if len(b) > RIG_NAME_LEN:
        raise ProtocolError(f"rig name {s!r} is longer than {RIG_NAME_LEN} bytes")
    return b.ljust(RIG_NAME_LEN, b"\0")


def _text(s: str) -> bytes:
    """UTF-8, cut to MAX_TEXT bytes at a character boundary."""
    return s.encode("utf-8")[:MAX_TEXT].decode("utf-8", errors="ignore").encode("utf-8")


def _mask(bits) -> int:
    return sum(1 << i for i, b in enumerate(bits) if b)


def _nonce(b: bytes, what: str) -> bytes:
    if not isinstance(b, (bytes, bytearray)) or len(b) != NONCE_LEN:
        raise ProtocolError(f"{what} must be {NONCE_LEN} bytes")
    return bytes(b)


def _payload(msg: Message) -> bytes:
    if isinstance(msg, Hello):
        body = _HELLO.pack(_name(msg.rig), msg.n_joints, msg.n_channels, msg.period_ns,
                           _nonce(msg.nonce, "HELLO nonce"))
        return body + b"\0" * (HELLO_PAYLOAD - len(body))
    if isinstance(msg, HelloAck):
        if len(msg.held) != msg.n_joints or len(msg.position) != msg.n_channels or \
                len(msg.valid) != msg.n_channels:
            raise ProtocolError("HELLO_ACK held/position/valid must have n_joints/n_channels "
                                "values")
        return (_HELLO_ACK.pack(_name(msg.rig), msg.n_joints, msg.n_channels, msg.period_ns,
                                msg.capacity, int(msg.state), int(msg.latched),
                                msg.supervision_ns, _nonce(msg.nonce, "HELLO_ACK nonce"),
                                _nonce(msg.rig_nonce, "HELLO_ACK rig nonce"), _mask(msg.valid))
                + np.asarray(msg.held, ">f8").tobytes()
                + np.asarray(msg.position, ">f8").tobytes() + _text(msg.text))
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
    if isinstance(msg, Reset):
        return _text(msg.text)
    if isinstance(msg, Resend):
        body = _RESEND.pack(msg.first, msg.count)
        return body + b"\0" * (RESEND_PAYLOAD - len(body))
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
        return _STATUS.pack(int(msg.state), int(msg.reason), msg.buffer_end, msg.played_end,
                            int(msg.latched), int(bool(msg.paced)), msg.late_ticks,
                            msg.late_p99_us,
                            msg.late_worst_us) + _text(msg.text)
    raise ProtocolError(f"not a protocol message: {type(msg).__name__}")


def encode(msg: Message, session: int, seq: int, key: bytes) -> bytes:
    """One datagram for ``msg``, tagged with ``key`` (the pre-shared key for HELLO and
    HELLO_ACK, the session key for the rest); ProtocolError if it does not fit
    :data:`MAX_DATAGRAM`."""
    try:
        t = _TYPES[type(msg)]
        body = _payload(msg)
        head = HEADER.pack(MAGIC, VERSION, int(t), session, seq, len(body))
    except (struct.error, KeyError, OverflowError, ValueError) as e:  # incl. UnicodeError
        raise ProtocolError(f"cannot encode {type(msg).__name__}: {e}") from None
    if len(body) > MAX_PAYLOAD:
        raise ProtocolError(f"{type(msg).__name__} payload of {len(body)} bytes exceeds "
                            f"{MAX_PAYLOAD} bytes")
    data = head + body
    return data + _tag(key, data, t in HANDSHAKE_TYPES)


# ---------------------------------------------------------------------- decoding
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


def _index(v: int, what: str) -> int:
    if v > MAX_INDEX:
        raise ProtocolError(f"{what} = {v} exceeds {MAX_INDEX}")
    return v


def _decode_payload(t: MsgType, body: bytes) -> Message:
    if t == MsgType.HELLO:
        if len(body) != HELLO_PAYLOAD:
            raise ProtocolError(f"HELLO payload must be padded to {HELLO_PAYLOAD} bytes, got "
                                f"{len(body)}")
        (name, nj, nc, pns, nonce), pad = _exact(_HELLO, body, "HELLO", rest=True)
        if any(pad):
            raise ProtocolError("HELLO padding must be zero bytes")
        _check_dims(nj, nc)
        if pns == 0:
            raise ProtocolError("HELLO period must be > 0 ns")
        return Hello(_decode_name(name), nj, nc, pns, nonce)
    if t == MsgType.HELLO_ACK:
        (name, nj, nc, pns, cap, st, latched, sup, nonce, rnonce, mask), rest = _exact(
            _HELLO_ACK, body, "HELLO_ACK", rest=True)
        _check_dims(nj, nc)
        if pns == 0:
            raise ProtocolError("HELLO_ACK period must be > 0 ns")
        if len(rest) < 8 * (nj + nc):
            raise ProtocolError(f"HELLO_ACK: expected {8 * (nj + nc)} bytes of positions, got "
                                f"{len(rest)}")
        held = _doubles(rest[:8 * nj], nj, "HELLO_ACK held set-point")
        pos = _doubles(rest[8 * nj:8 * (nj + nc)], nc, "HELLO_ACK position")
        if mask >> nc:
            raise ProtocolError("HELLO_ACK valid mask has bits beyond the channel count")
        return HelloAck(_decode_name(name), nj, nc, pns, _index(cap, "HELLO_ACK capacity"),
                        _enum(RigState, st, "state"), _enum(Reason, latched, "latched reason"),
                        sup, nonce, rnonce, tuple(float(x) for x in held),
                        tuple(float(x) for x in pos),
                        tuple(bool(mask >> i & 1) for i in range(nc)),
                        _decode_text(rest[8 * (nj + nc):]))
    if t == MsgType.SETPOINTS:
        (first, count, nj), rest = _exact(_SETP, body, "SETPOINTS", rest=True)
        if not 1 <= nj <= MAX_JOINTS or count < 1:
            raise ProtocolError(f"SETPOINTS with {count} samples of {nj} joints")
        v = _doubles(rest, count * nj, "SETPOINTS values")
        return Setpoints(_index(first, "SETPOINTS first"), v.reshape(count, nj))
    if t == MsgType.START:
        (total, nj), rest = _exact(_START, body, "START", rest=True)
        if not 1 <= nj <= MAX_JOINTS or total < 1:
            raise ProtocolError(f"START with {total} samples of {nj} joints")
        return Start(_index(total, "START total"),
                     tuple(float(x) for x in _doubles(rest, nj, "START aim")))
    if t in (MsgType.STOP, MsgType.ESTOP):
        (r,), rest = _exact(_REASON, body, t.name, rest=True)
        cls = Stop if t == MsgType.STOP else EStop
        return cls(_enum(Reason, r, "reason"), _decode_text(rest))
    if t in (MsgType.HEARTBEAT, MsgType.BYE):
        if body:
            raise ProtocolError(f"{t.name} must have an empty payload, got {len(body)} bytes")
        return Heartbeat() if t == MsgType.HEARTBEAT else Bye()
    if t == MsgType.RESET:
        return Reset(_decode_text(body))
    if t == MsgType.RESEND:
        if len(body) != RESEND_PAYLOAD:
            raise ProtocolError(f"RESEND payload must be padded to {RESEND_PAYLOAD} bytes, got "
                                f"{len(body)}")
        (first, count), pad = _exact(_RESEND, body, "RESEND", rest=True)
        if any(pad):
            raise ProtocolError("RESEND padding must be zero bytes")
        if count < 1:
            raise ProtocolError("RESEND count must be >= 1")
        return Resend(_index(first, "RESEND first"), count)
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
        return State(_enum(RigState, st, "state"), _enum(Reason, r, "reason"),
                     _index(bend, "STATE buffer_end"), _index(first, "STATE first"), v, valid)
    if t == MsgType.STATUS:
        (st, r, bend, pend, latched, paced, late, p99, worst), rest = _exact(
            _STATUS, body, "STATUS", rest=True)
        if paced > 1:
            raise ProtocolError(f"STATUS paced flag must be 0 or 1, got {paced}")
        return Status(_enum(RigState, st, "state"), _enum(Reason, r, "reason"),
                      _index(bend, "STATUS buffer_end"), _index(pend, "STATUS played_end"),
                      _decode_text(rest), _enum(Reason, latched, "latched reason"), bool(paced),
                      late, p99, worst)
    raise ProtocolError(f"unknown message type {int(t)}")  # pragma: no cover


def _check_dims(nj: int, nc: int) -> None:
    if not (1 <= nj <= MAX_JOINTS and 1 <= nc <= MAX_JOINTS):
        raise ProtocolError(f"joint/channel counts must be in [1, {MAX_JOINTS}], got {nj}, {nc}")


def peek(data: bytes) -> Header:
    """The header of a datagram whose framing is right (magic, version, length, type,
    session ≠ 0), before its tag is checked; ProtocolError otherwise. The receiver uses it
    to choose the key (the pre-shared key for HELLO / HELLO_ACK, else its session's)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"datagram must be bytes, got {type(data).__name__}")
    if len(data) > MAX_DATAGRAM:
        raise ProtocolError(f"datagram of {len(data)} bytes exceeds {MAX_DATAGRAM} bytes")
    if len(data) >= 3:
        if bytes(data[:2]) != MAGIC:
            raise ProtocolError(f"bad magic {bytes(data[:2])!r}")
        if data[2] != VERSION:
            raise ProtocolError(f"unsupported protocol version {data[2]} (this is version "
                                f"{VERSION})")
    if len(data) < HEADER.size + TAG_LEN:
        raise ProtocolError(f"datagram of {len(data)} bytes is shorter than a header + tag")
    magic, ver, typ, session, seq, length = HEADER.unpack_from(data)
    if len(data) != HEADER.size + length + TAG_LEN:
        raise ProtocolError(f"length field says {length} payload bytes, datagram has "
                            f"{len(data) - HEADER.size - TAG_LEN}")
    if session == 0:
        raise ProtocolError("session id 0 is reserved")
    return Header(_enum(MsgType, typ, "message type"), session, seq)


def decode(data: bytes, key: bytes) -> Packet:
    """Decode one datagram whose tag verifies under ``key``; ProtocolError for anything
    malformed or not authentic."""
    h = peek(data)
    data = bytes(data)
    n = len(data) - TAG_LEN
    if not isinstance(key, (bytes, bytearray)):
        raise ProtocolError("no key to check the datagram with")
    if not hmac.compare_digest(data[n:], _tag(bytes(key), data[:n], h.type in HANDSHAKE_TYPES)):
        raise ProtocolError("authentication tag mismatch (wrong key, or altered in transit)")
    body = data[HEADER.size:n]
    try:
        msg = _decode_payload(h.type, body)
    except (struct.error, ValueError, OverflowError) as e:  # belt and braces
        raise ProtocolError(f"malformed {h.type.name}: {e}") from None
    return Packet(h.type, h.session, h.seq, msg)


def period_ns(period: float) -> int:
    """A period in s as whole nanoseconds."""
    return int(round(period * 1e9))


def seq_after(a: int, b: int) -> bool:
    """True if sequence number ``a`` is newer than ``b`` (u32 wrap-around, RFC 1982)."""
    return a != b and ((a - b) & _U32) < 0x80000000


def seq_distance(a: int, b: int) -> int:
    """How far ``a`` is ahead of ``b`` (mod 2^32)."""
    return (a - b) & _U32


def is_finite_tuple(x: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) for v in x)


# ---------------------------------------------------------------------- receive window
class SeqWindow:
    """A receiver's view of one peer's sequence numbers in one session.

    - Anti-replay (after RFC 4303 §3.4.3): a sliding window of ``size`` sequence numbers
      below the newest seen; a number seen before, or older than the window, is refused.
    - Loss that tolerates reordering: numbers skipped when a newer one arrives are *missing*;
      one that arrives later fills its hole. A hole is *lost* only when it stayed open for
      ``reorder_timeout`` s (or fell out of the window). :meth:`lost_run` is the longest run
      of consecutive lost numbers, which the caller compares with its gap limit.

    Work per datagram is bounded by ``max_holes`` (never by a number the peer chose): more
    open holes than that and the oldest is taken as lost.
    """

    def __init__(self, first: int, size: int = 1024, reorder_timeout: float = 0.05,
                 max_holes: int = 64) -> None:
        self.size, self.reorder_timeout, self.max_holes = size, reorder_timeout, max_holes
        self._top = 0                       # extended (unwrapped) number of the newest
        self._top_raw = first & _U32
        self._seen = 1                      # bit i: number top - i was received
        self._holes: list[list[float]] = []   # [lo, hi, t_opened] in extended numbers
        self.lost = 0                       # numbers declared lost so far
        self.longest_lost_run = 0
        self.replayed = 0
        self.reordered = 0                  # accepted after a newer one (overtaken)
        self._unreported = 0                # longest run declared lost since lost_run()

    def _ext(self, seq: int) -> int:
        d = (seq - self._top_raw) & _U32
        if d < 0x80000000:
            return self._top + d
        back = (self._top_raw - seq) & _U32
        return self._top - back

    def accept(self, seq: int, now: float) -> bool:
        """Record ``seq`` (an authentic datagram's number); False if it is a replay or too
        old (the caller drops the datagram)."""
        x = self._ext(seq)
        if x > self._top:
            shift = x - self._top
            if shift > 1:
                self._holes.append([self._top + 1, x - 1, now])
                self._bound_holes()
            self._seen = ((self._seen << shift) | 1) & ((1 << self.size) - 1) \
                if shift < self.size else 1
            self._top, self._top_raw = x, seq & _U32
            return True
        back = self._top - x
        if back >= self.size or (self._seen >> back) & 1:
            self.replayed += 1
            return False
        self._seen |= 1 << back
        self.reordered += 1
        for i, (lo, hi, t) in enumerate(self._holes):
            if lo <= x <= hi:
                parts = [p for p in ([lo, x - 1, t], [x + 1, hi, t]) if p[0] <= p[1]]
                self._holes[i:i + 1] = parts
                self._bound_holes()
                break
        return True

    def _bound_holes(self) -> None:
        while len(self._holes) > self.max_holes:
            lo, hi, _ = self._holes.pop(0)
            self._declare_lost(int(hi - lo + 1))

    def _declare_lost(self, n: int) -> None:
        self.lost += n
        self.longest_lost_run = max(self.longest_lost_run, n)
        self._unreported = max(self._unreported, n)

    def gap_report(self, now: float, max_gap: int, sender: str) -> str | None:
        """The stop text when more than ``max_gap`` consecutive datagrams from ``sender``
        were declared lost now (:meth:`lost_run`), else None."""
        gap = self.lost_run(now)
        if gap <= max_gap:
            return None
        return (f"{gap} datagrams from {sender} lost in a row (more than {max_gap}, none "
                f"arrived within the {self.reorder_timeout:g} s reordering window)")

    def lost_run(self, now: float) -> int:
        """Expire holes open longer than the reordering timeout (or out of the window) and
        return the longest run of consecutive lost numbers declared now (0 if none)."""
        keep = []
        for lo, hi, t in self._holes:
            if now - t > self.reorder_timeout or self._top - lo >= self.size:
                self._declare_lost(int(hi - lo + 1))
            else:
                keep.append([lo, hi, t])
        self._holes = keep
        longest, self._unreported = self._unreported, 0
        return longest
