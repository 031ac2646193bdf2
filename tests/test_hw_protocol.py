"""The wire protocol: round trips, hostile datagrams rejected, the decoder fuzzed."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hw import protocol as P

MESSAGES = [
    P.Hello("belt", 1, 2, 125_000),
    P.HelloAck("arms", 4, 4, 2_000_000, 250, P.RigState.READY, (0.1, -0.2, 0.3, 0.4)),
    P.Setpoints(17, np.arange(12.0).reshape(3, 4) * 0.1),
    P.Start(2226, (1.0,)),
    P.Stop(P.Reason.REQUESTED, "operator"),
    P.EStop(P.Reason.ESTOP, "big red button ✋"),
    P.Heartbeat(),
    P.Resend(100, 40),
    P.Bye(),
    P.State(P.RigState.RUNNING, P.Reason.NONE, 300, 120,
            np.array([[0.5, 0.0], [0.6, 1.25]]), np.array([[True, False], [True, True]])),
    P.Status(P.RigState.STOPPED, P.Reason.LINK_QUIET, 10, 9, "nothing for 0.5 s"),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    data = P.encode(msg, session=0xDEADBEEF, seq=42)
    pkt = P.decode(data)
    assert pkt.session == 0xDEADBEEF and pkt.seq == 42 and pkt.msg == msg
    assert len(data) <= P.MAX_DATAGRAM


def test_batches_fill_but_fit_a_datagram():
    for nj in (1, 2, 4):
        n = P.max_setpoints(nj)
        full = P.encode(P.Setpoints(0, np.zeros((n, nj))), 1, 1)
        assert len(full) <= P.MAX_DATAGRAM
        with pytest.raises(P.ProtocolError, match="exceeds"):
            P.encode(P.Setpoints(0, np.zeros((n + 1, nj))), 1, 1)
        n = P.max_states(nj)
        ok = np.ones((n, nj), bool)
        assert len(P.encode(P.State(P.RigState.RUNNING, P.Reason.NONE, 0, 0,
                                    np.zeros((n, nj)), ok), 1, 1)) <= P.MAX_DATAGRAM


def _reframe(data: bytes, **changes) -> bytes:
    """Rewrite header fields and fix the CRC, so only the intended fault remains."""
    magic, ver, typ, session, seq, length = P.HEADER.unpack_from(data)
    f = dict(magic=magic, ver=ver, typ=typ, session=session, seq=seq, length=length)
    f.update(changes)
    body = data[P.HEADER.size:-4]
    head = P.HEADER.pack(f["magic"], f["ver"], f["typ"], f["session"], f["seq"], f["length"])
    return head + body + struct.pack("!I", zlib.crc32(head + body))


GOOD = P.encode(P.Setpoints(0, np.array([[1.0], [2.0]])), 7, 1)


@pytest.mark.parametrize("data, match", [
    (_reframe(GOOD, ver=2), "version 2"),
    (_reframe(GOOD, magic=b"XX"), "magic"),
    (_reframe(GOOD, session=0), "session id 0"),
    (_reframe(GOOD, typ=99), "message type 99"),
    (_reframe(GOOD, length=3), "length field"),
    (GOOD[:-1], "length field"),
    (GOOD[:10], "shorter"),
    (GOOD[:-1] + bytes([GOOD[-1] ^ 1]), "CRC"),
    (GOOD + b"\0" * P.MAX_DATAGRAM, "exceeds"),
    (b"", "shorter"),
])
def test_hostile_datagrams_are_rejected(data, match):
    with pytest.raises(P.ProtocolError, match=match):
        P.decode(data)


def _frame(typ: P.MsgType, body: bytes, session: int = 7) -> bytes:
    head = P.HEADER.pack(P.MAGIC, P.VERSION, int(typ), session, 1, len(body))
    return head + body + struct.pack("!I", zlib.crc32(head + body))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_values_are_rejected(value):
    body = struct.pack("!IHH", 0, 1, 1) + struct.pack(">d", value)
    with pytest.raises(P.ProtocolError, match="NaN or infinite"):
        P.decode(_frame(P.MsgType.SETPOINTS, body))


@pytest.mark.parametrize("typ, body, match", [
    (P.MsgType.SETPOINTS, struct.pack("!IHH", 0, 5, 1) + b"\0" * 8, "expected 40 bytes"),
    (P.MsgType.SETPOINTS, struct.pack("!IHH", 0, 1, 20) + b"\0" * 160, "joints"),
    (P.MsgType.SETPOINTS, struct.pack("!IHH", 0, 0, 1), "0 samples"),
    (P.MsgType.HELLO, struct.pack("!16sHHQ", b"belt", 1, 2, 0), "period"),
    (P.MsgType.HELLO, struct.pack("!16sHHQ", b"\xffbelt", 1, 2, 5), "ASCII"),
    (P.MsgType.HEARTBEAT, b"x", "empty"),
    (P.MsgType.STATUS, struct.pack("!BBII", 77, 0, 0, 0), "unknown state 77"),
    (P.MsgType.STATE, struct.pack("!BBIIHH", 2, 0, 0, 0, 1, 1) + b"\0" * 8 + b"\xff\xff",
     "mask"),
    (P.MsgType.RESEND, struct.pack("!II", 0, 0), "count"),
])
def test_out_of_range_fields_are_rejected(typ, body, match):
    with pytest.raises(P.ProtocolError, match=match):
        P.decode(_frame(typ, body))


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=1600))
def test_fuzz_random_bytes_never_crash(data):
    try:
        pkt = P.decode(data)
    except P.ProtocolError:
        return
    # anything accepted re-encodes to the very same datagram
    assert P.encode(pkt.msg, pkt.session, pkt.seq) == data


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(MESSAGES), st.data())
def test_fuzz_mutated_valid_datagrams(msg, data):
    raw = bytearray(P.encode(msg, 99, 5))
    n_flips = data.draw(st.integers(1, 4))
    for _ in range(n_flips):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    cut = data.draw(st.integers(0, len(raw)))
    for candidate in (bytes(raw), bytes(raw[:cut])):
        try:
            P.decode(candidate)
        except P.ProtocolError:
            pass


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(list(P.MsgType)), st.binary(max_size=P.MAX_PAYLOAD))
def test_fuzz_well_framed_payloads(typ, body):
    """Valid header and CRC around arbitrary payloads: only ProtocolError, or a message that
    re-encodes to the same bytes."""
    data = _frame(typ, body)
    try:
        pkt = P.decode(data)
    except P.ProtocolError:
        return
    assert P.encode(pkt.msg, pkt.session, pkt.seq) == data


def test_sequence_comparison_wraps():
    assert P.seq_after(1, 0) and not P.seq_after(0, 1)
    assert P.seq_after(0, 0xFFFFFFFF) and P.seq_distance(2, 0xFFFFFFFF) == 3
    assert not P.seq_after(5, 5)
