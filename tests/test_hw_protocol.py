"""The wire protocol, version 2: round trips, authentication, hostile datagrams refused, the
decoder fuzzed, the amplification bound, the anti-replay / loss window, key files.

Independent facts used here: datagrams are built by hand (``struct`` + ``hashlib``) from the
documented layout ``header !2sBBIIH | payload | BLAKE2b-128 tag`` and compared with what
``encode`` writes; the tag is recomputed with ``hashlib`` directly; sample budgets are
computed from the byte counts. Everything is a pure function: no socket is opened (name
resolution is limited to IP literals and ``localhost``, enforced by a fixture).
"""

from __future__ import annotations

import hashlib
import os
import random
import socket
import stat
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from hw import protocol as P
from models.errors import ParameterError

# ---------------------------------------------------------------------- wire format by hand
HEAD = struct.Struct("!2sBBIIH")          # magic, version, type, session, seq, length
TAG = 16
PERSON_HS, PERSON_SS, PERSON_KDF = b"twinrig-hs-v2", b"twinrig-ss-v2", b"twinrig-kdf-v2"
HANDSHAKE = {1, 2}                        # HELLO, HELLO_ACK: keyed with the pre-shared key
U32 = 2**32 - 1

PSK = bytes(range(100, 132))              # 32-byte pre-shared key
NONCE = bytes(range(16))                  # the adapter's nonce
RIG_NONCE = bytes(range(16, 32))          # the rig's nonce
SID = 0xDEADBEEF
SKEY = P.session_key(PSK, NONCE, RIG_NONCE, SID)


def ref_tag(key: bytes, data: bytes, typ: int) -> bytes:
    """The tag, computed without the module: keyed BLAKE2b-128, personalised per key kind."""
    return hashlib.blake2b(data, key=key, digest_size=TAG,
                           person=PERSON_HS if typ in HANDSHAKE else PERSON_SS).digest()


def key_for(typ: int) -> bytes:
    return PSK if typ in HANDSHAKE else SKEY


def frame(typ: int, body: bytes, key: bytes | None = None, *, session: int = SID,
          seq: int = 7, magic: bytes = b"TW", ver: int = 2, length: int | None = None) -> bytes:
    """A datagram built by hand and tagged correctly with ``key`` (default: the right key for
    the type), so that only the intended fault remains."""
    head = HEAD.pack(magic, ver, int(typ), session, seq, len(body) if length is None else length)
    k = key_for(int(typ)) if key is None else key
    return head + body + ref_tag(k, head + body, int(typ))


def retag(data: bytes | bytearray, key: bytes) -> bytes:
    """Recompute the tag of ``data`` (header + payload + tag) under ``key`` for its type byte."""
    data = bytes(data)
    n = len(data) - TAG
    return data[:n] + ref_tag(key, data[:n], data[3])


def f64(*xs: float) -> bytes:
    return struct.pack(f">{len(xs)}d", *xs)


def name16(s: bytes) -> bytes:
    return s.ljust(16, b"\0")


HELLO_PAD = 200                           # a HELLO's payload is zero-padded to 200 bytes


def hello_body(name=b"belt", nj=1, nc=2, period=125_000, nonce=NONCE, pad=None) -> bytes:
    body = struct.pack("!16sHHQ16s", name16(name), nj, nc, period, nonce)     # 44 bytes
    return body + (b"\0" * (HELLO_PAD - len(body)) if pad is None else pad)


def hello_ack_body(nj=1, nc=2, held=(0.25,), pos=(0.5, -1.0), mask=0b01, text=b"",
                   capacity=250, state=1, latched=0, period=125_000) -> bytes:
    return (struct.pack("!16sHHQIBBQ16s16sH", name16(b"belt"), nj, nc, period, capacity, state,
                        latched, 500_000_000, NONCE, RIG_NONCE, mask)
            + f64(*held) + f64(*pos) + text)


def setpoints_body(first=0, values=((1.0,), (2.0,)), count=None, nj=None) -> bytes:
    count = len(values) if count is None else count
    nj = len(values[0]) if nj is None else nj
    return struct.pack("!IHH", first, count, nj) + b"".join(f64(*row) for row in values)


def state_body(first=0, bend=10, values=((0.5, 1.0),), masks=(0b11,), count=None, nc=None,
               st_=2, reason=0) -> bytes:
    count = len(values) if count is None else count
    nc = len(values[0]) if nc is None else nc
    return (struct.pack("!BBIIHH", st_, reason, bend, first, count, nc)
            + b"".join(f64(*row) for row in values)
            + b"".join(struct.pack("!H", m) for m in masks))


def status_body(st_=2, reason=0, bend=10, pend=5, latched=0, paced=0, late=0, p99=0, worst=0,
                text=b"") -> bytes:
    return struct.pack("!BBIIBBIII", st_, reason, bend, pend, latched, paced, late, p99,
                       worst) + text


def resend_body(first=0, count=1, pad=None) -> bytes:
    body = struct.pack("!IH", first, count)
    return body + (b"\0" * (352 - len(body)) if pad is None else pad)


# ---------------------------------------------------------------------- no network
@pytest.fixture(autouse=True)
def _no_name_lookups(monkeypatch):
    """Resolve only IP literals and ``localhost`` (from /etc/hosts): no DNS traffic."""
    real = socket.getaddrinfo

    def guarded(host, *args, **kwargs):
        if host != "localhost":
            import ipaddress
            try:
                ipaddress.ip_address(host)
            except ValueError:
                pytest.fail(f"the test would resolve {host!r} over the network")
        return real(host, *args, **kwargs)

    monkeypatch.setattr(P.socket, "getaddrinfo", guarded)


# ---------------------------------------------------------------------- messages
HELLO = P.Hello("belt", 1, 2, 125_000, NONCE)
HELLO_ACK = P.HelloAck("arms", 4, 3, 2_000_000, 250, P.RigState.STOPPED, P.Reason.LIMIT,
                       500_000_000, NONCE, RIG_NONCE, (0.1, -0.2, 0.3, 0.4), (1.5, -2.5, 0.0),
                       (True, False, True), "A.alpha left its range at sample 17 ✋")
MESSAGES = [
    HELLO,
    HELLO_ACK,
    P.HelloAck("belt", 1, 2, 125_000, 1, P.RigState.READY, P.Reason.NONE, 1, NONCE, RIG_NONCE,
               (0.0,), (0.0, 0.0), (False, False)),
    P.Setpoints(17, np.arange(12.0).reshape(3, 4) * 0.1 - 0.5),
    P.Start(2226, (1.0, -0.25)),
    P.Stop(P.Reason.REQUESTED, "operator"),
    P.EStop(P.Reason.ESTOP, "big red button ✋"),
    P.Heartbeat(),
    P.Resend(100, 40),
    P.Bye(),
    P.Reset("operator jo: limit switch checked"),
    P.Reset(""),
    P.State(P.RigState.RUNNING, P.Reason.NONE, 300, 120,
            np.array([[0.5, 0.0], [0.6, 1.25]]), np.array([[True, False], [True, True]])),
    P.Status(P.RigState.STOPPED, P.Reason.LINK_QUIET, 10, 9, "nothing for 0.5 s",
             latched=P.Reason.LIMIT, paced=True, late_ticks=3, late_p99_us=250,
             late_worst_us=4_000_000_000),
    P.Status(P.RigState.IDLE, P.Reason.NONE, 0, 0, ""),
]
TYPE_OF = {P.Hello: 1, P.HelloAck: 2, P.Setpoints: 3, P.Start: 4, P.Stop: 5, P.EStop: 6,
           P.Heartbeat: 7, P.Resend: 8, P.Bye: 9, P.State: 10, P.Status: 11, P.Reset: 12}


def enc(msg, session: int = SID, seq: int = 42) -> bytes:
    return P.encode(msg, session, seq, key_for(TYPE_OF[type(msg)]))


def test_every_message_type_is_covered():
    assert {TYPE_OF[type(m)] for m in MESSAGES} == {int(t) for t in P.MsgType} == set(range(1, 13))
    assert P.HANDSHAKE_TYPES == {P.MsgType.HELLO, P.MsgType.HELLO_ACK}


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    t = TYPE_OF[type(msg)]
    data = enc(msg, seq=0xFFFFFFFF)
    pkt = P.decode(data, key_for(t))
    assert (pkt.type, pkt.session, pkt.seq) == (t, SID, 0xFFFFFFFF)
    assert pkt.msg == msg
    assert len(data) <= P.MAX_DATAGRAM
    # framing and tag, checked without the module
    magic, ver, typ, session, seq, length = HEAD.unpack_from(data)
    assert (magic, ver, typ, session, seq) == (b"TW", 2, t, SID, 0xFFFFFFFF)
    assert len(data) == HEAD.size + length + TAG
    assert data[-TAG:] == ref_tag(key_for(t), data[:-TAG], t)
    assert P.peek(data) == P.Header(P.MsgType(t), SID, 0xFFFFFFFF)


def test_decoded_fields_have_plain_types():
    ack = P.decode(enc(HELLO_ACK), PSK).msg
    assert ack.held == (0.1, -0.2, 0.3, 0.4) and ack.valid == (True, False, True)
    assert ack.text == "A.alpha left its range at sample 17 ✋" and ack.latched is P.Reason.LIMIT
    st_ = P.decode(enc(MESSAGES[-2]), SKEY).msg
    assert st_.paced is True and st_.latched is P.Reason.LIMIT
    assert (st_.late_ticks, st_.late_p99_us, st_.late_worst_us) == (3, 250, 4_000_000_000)


@pytest.mark.parametrize("msg, body", [
    (HELLO, hello_body()),
    (P.HelloAck("belt", 1, 2, 125_000, 250, P.RigState.READY, P.Reason.NONE, 500_000_000, NONCE,
                RIG_NONCE, (0.25,), (0.5, -1.0), (True, False), "x"),
     hello_ack_body(text=b"x")),
    (P.Setpoints(3, np.array([[1.0], [2.0]])), setpoints_body(3)),
    (P.Start(9, (1.0, 2.0)), struct.pack("!IH", 9, 2) + f64(1.0, 2.0)),
    (P.Stop(P.Reason.LIMIT, "é"), bytes([6]) + "é".encode()),
    (P.EStop(P.Reason.ESTOP, ""), bytes([2])),
    (P.Heartbeat(), b""),
    (P.Bye(), b""),
    (P.Reset("why"), b"why"),
    (P.Resend(5, 3), resend_body(5, 3)),
    (P.State(P.RigState.RUNNING, P.Reason.NONE, 10, 0, np.array([[0.5, 1.0]]),
             np.array([[True, True]])), state_body()),
    (P.Status(P.RigState.RUNNING, P.Reason.NONE, 10, 5, "t", P.Reason.LOG, True, 1, 2, 3),
     status_body(latched=12, paced=1, late=1, p99=2, worst=3, text=b"t")),
], ids=lambda x: type(x).__name__ if not isinstance(x, bytes) else "")
def test_encoding_matches_the_layout_built_by_hand(msg, body):
    t = TYPE_OF[type(msg)]
    assert P.encode(msg, SID, 7, key_for(t)) == frame(t, body)


def test_text_is_cut_at_a_character_boundary():
    for text, kept in [("✋" * 200, "✋" * 160), ("a" + "✋" * 200, "a" + "✋" * 159),
                       ("x" * 1000, "x" * 480)]:
        for msg in (P.Stop(P.Reason.REQUESTED, text), P.Reset(text),
                    P.Status(P.RigState.STOPPED, P.Reason.LIMIT, 0, 0, text)):
            out = P.decode(enc(msg), SKEY).msg
            assert out.text == kept and len(out.text.encode()) <= P.MAX_TEXT


def test_largest_messages_fit_a_datagram():
    nj = nc = P.MAX_JOINTS
    ack = P.HelloAck("x" * 16, nj, nc, 1, 4_000_000, P.RigState.ESTOPPED, P.Reason.RATE, 2**64 - 1,
                     NONCE, RIG_NONCE, tuple(np.linspace(-1, 1, nj)), tuple(np.ones(nc)),
                     (True,) * nc, "✋" * 200)
    state = P.State(P.RigState.RUNNING, P.Reason.NONE, 0, 0, np.zeros((1, nc)),
                    np.ones((1, nc), bool))           # mask 0xFFFF: all 16 channels
    status = P.Status(P.RigState.STOPPED, P.Reason.RATE, P.MAX_INDEX, P.MAX_INDEX, "y" * 999,
                      P.Reason.RATE, True, U32, U32, U32)
    for msg in (ack, state, status, P.Stop(P.Reason.NONE, "z" * 999), P.Reset("z" * 999)):
        data = enc(msg)
        assert len(data) <= P.MAX_DATAGRAM
        pkt = P.decode(data, key_for(TYPE_OF[type(msg)]))
        assert P.encode(pkt.msg, SID, 42, key_for(TYPE_OF[type(msg)])) == data
    assert P.decode(enc(state), SKEY).msg.valid.all()


@pytest.mark.parametrize("n", range(1, P.MAX_JOINTS + 1))
def test_batches_fill_a_datagram_exactly(n):
    budget = 1400 - 14 - 16                            # payload bytes of one datagram
    assert P.max_setpoints(n) == (budget - 8) // (8 * n)
    assert P.max_states(n) == (budget - 14) // (8 * n + 2)
    rng = np.random.default_rng(n)
    k = P.max_setpoints(n)
    full = enc(P.Setpoints(0, rng.normal(size=(k, n))))
    assert len(full) <= P.MAX_DATAGRAM < len(full) + 8 * n    # one more sample would not fit
    assert P.decode(full, SKEY).msg.values.shape == (k, n)
    with pytest.raises(P.ProtocolError, match="exceeds"):
        enc(P.Setpoints(0, np.zeros((k + 1, n))))
    k = P.max_states(n)
    mk = lambda m: P.State(P.RigState.RUNNING, P.Reason.NONE, 0, 0, rng.normal(size=(m, n)),  # noqa: E731
                           rng.random((m, n)) < 0.5)
    full = enc(mk(k))
    assert len(full) <= P.MAX_DATAGRAM < len(full) + 8 * n + 2
    assert P.decode(full, SKEY).msg.values.shape == (k, n)
    with pytest.raises(P.ProtocolError, match="exceeds"):
        enc(mk(k + 1))


@pytest.mark.parametrize("msg, match", [
    (P.Hello("x" * 17, 1, 1, 1, NONCE), "longer than 16"),
    (P.Hello("belt", 1, 1, 1, b"short"), "nonce must be 16 bytes"),
    (P.HelloAck("belt", 1, 2, 1, 1, P.RigState.READY, P.Reason.NONE, 1, NONCE, RIG_NONCE, (0.0,),
                (0.0,), (True, True)), "held/position/valid"),
    (P.HelloAck("belt", 1, 1, 1, 1, P.RigState.READY, P.Reason.NONE, 1, NONCE, b"", (0.0,),
                (0.0,), (True,)), "rig nonce"),
    (P.Setpoints(0, np.zeros(3)), "count, n_joints"),
    (P.Setpoints(2**32, np.zeros((1, 1))), "cannot encode"),
    (P.State(P.RigState.RUNNING, P.Reason.NONE, 0, 0, np.zeros((2, 2)), np.ones((2, 3), bool)),
     "values/valid"),
    (P.Status(P.RigState.RUNNING, P.Reason.NONE, 0, 0, "", late_ticks=-1), "cannot encode"),
    ("not a message", "cannot encode"),
])
def test_encode_refuses_what_it_cannot_write(msg, match):
    with pytest.raises(P.ProtocolError, match=match):
        P.encode(msg, SID, 1, SKEY)


@pytest.mark.parametrize("msg", [
    P.Hello("bélt", 1, 1, 1, NONCE),
    P.HelloAck("✋", 1, 1, 1, 1, P.RigState.READY, P.Reason.NONE, 1, NONCE, RIG_NONCE, (0.0,),
               (0.0,), (True,)),
], ids=["hello", "hello_ack"])
def test_encode_refuses_a_non_ascii_rig_name_with_a_protocol_error(msg):
    with pytest.raises(P.ProtocolError, match=f"cannot encode {type(msg).__name__}.*ascii"):
        P.encode(msg, SID, 1, PSK)


# ---------------------------------------------------------------------- authentication
STATE_DG = enc(MESSAGES[12])
HELLO_DG = enc(HELLO)
ACK_DG = enc(HELLO_ACK)


@pytest.mark.parametrize("data, key", [
    (STATE_DG, bytes(32)),                  # wrong session key
    (STATE_DG, SKEY[:-1] + bytes([SKEY[-1] ^ 1])),
    (STATE_DG, b""),                        # the unkeyed tag is not the keyed one
    (HELLO_DG, PSK[::-1]),                  # wrong pre-shared key
    (ACK_DG, b""),
    (HELLO_DG, SKEY),                       # right secret, wrong kind: HELLO with session key
    (ACK_DG, SKEY),
    (STATE_DG, PSK),                        # STATE checked with the pre-shared key
    (enc(P.Heartbeat()), PSK),
])
def test_wrong_key_or_wrong_kind_of_key_is_refused(data, key):
    with pytest.raises(P.ProtocolError, match="authentication tag mismatch"):
        P.decode(data, key)


def test_the_two_kinds_of_tag_differ_even_under_one_key():
    """A session-keyed datagram re-typed as HELLO cannot borrow its tag: the personalisation
    separates the kinds, so a tag is never valid for both."""
    head_body = STATE_DG[:-TAG]
    assert ref_tag(SKEY, head_body, 10) != ref_tag(SKEY, head_body, 1)


@pytest.mark.parametrize("data, key", [(STATE_DG, SKEY), (HELLO_DG, PSK), (ACK_DG, PSK),
                                       (enc(P.Heartbeat()), SKEY), (STATE_DG, None)],
                         ids=["state", "hello", "hello_ack", "heartbeat", "state-unkeyed"])
def test_every_single_bit_flip_is_refused(data, key):
    if key is None:                        # unkeyed mode still detects corruption
        data, key = retag(data, b""), b""
    assert P.decode(data, key).seq == 42
    for i in range(len(data)):             # every bit of header, payload and tag
        for b in range(8):
            bad = bytearray(data)
            bad[i] ^= 1 << b
            with pytest.raises(P.ProtocolError):
                P.decode(bytes(bad), key)


@pytest.mark.parametrize("other", [
    dict(nonce=bytes(16)), dict(rig_nonce=bytes(16)), dict(session=SID + 1),
    dict(nonce=RIG_NONCE, rig_nonce=NONCE),  # the nonces' roles are not interchangeable
])
def test_a_session_datagram_is_not_authentic_in_another_session(other):
    a = dict(nonce=NONCE, rig_nonce=RIG_NONCE, session=SID)
    b = {**a, **other}
    key_a = P.session_key(PSK, a["nonce"], a["rig_nonce"], a["session"])
    key_b = P.session_key(PSK, b["nonce"], b["rig_nonce"], b["session"])
    for msg in (P.Stop(P.Reason.REQUESTED, "x"), P.Heartbeat(), P.Bye()):
        # captured in session A, replayed into session B (also with B's id in the header)
        for sid in {a["session"], b["session"]}:
            data = P.encode(msg, sid, 3, key_a)
            assert P.decode(data, key_a).msg == msg
            with pytest.raises(P.ProtocolError, match="authentication tag mismatch"):
                P.decode(data, key_b)


def test_unkeyed_mode_is_integrity_only_so_it_is_loopback_only():
    """With key b"" anyone can forge: the tag is an unkeyed hash of public bytes, and the
    session key derives from the nonces sent in clear in HELLO / HELLO_ACK. That is why
    ``authentication`` allows it only when every address is loopback."""
    # an attacker who never saw a key forges a STOP and an ESTOP with hashlib alone ...
    for typ, body in [(5, bytes([1]) + b"forged"), (6, bytes([2]))]:
        head = HEAD.pack(b"TW", 2, typ, SID, 99, len(body))
        forged = head + body + hashlib.blake2b(head + body, digest_size=16,
                                               person=PERSON_SS).digest()
        assert P.decode(forged, b"").msg.text in ("forged", "")
        with pytest.raises(P.ProtocolError, match="authentication"):
            P.decode(forged, SKEY)             # ... which a keyed receiver refuses
    # ... and, having seen the handshake, derives the insecure session's key itself
    hello = P.decode(P.encode(P.Hello("belt", 1, 2, 1, NONCE), SID, 1, b""), b"").msg
    ack = P.decode(P.encode(P.HelloAck("belt", 1, 2, 1, 1, P.RigState.READY, P.Reason.NONE, 1,
                                       hello.nonce, RIG_NONCE, (0.0,), (0.0, 0.0),
                                       (True, True)), SID, 1, b""), b"").msg
    stolen = hashlib.blake2b(hello.nonce + ack.rig_nonce + struct.pack("!I", SID),
                             digest_size=32, person=PERSON_KDF).digest()
    assert stolen == P.session_key(b"", NONCE, RIG_NONCE, SID)
    assert P.decode(frame(7, b"", stolen), P.session_key(b"", NONCE, RIG_NONCE, SID)).msg \
        == P.Heartbeat()


def test_decode_needs_a_key():
    with pytest.raises(P.ProtocolError, match="no key"):
        P.decode(STATE_DG, None)


# ---------------------------------------------------------------------- session key
def test_session_key_is_keyed_blake2b_of_both_nonces_and_the_session():
    k = P.session_key(PSK, NONCE, RIG_NONCE, SID)
    assert k == P.session_key(PSK, NONCE, RIG_NONCE, SID) and len(k) == 32
    assert k == hashlib.blake2b(NONCE + RIG_NONCE + struct.pack("!I", SID), key=PSK,
                                digest_size=32, person=PERSON_KDF).digest()
    variants = [P.session_key(bytes(32), NONCE, RIG_NONCE, SID),
                P.session_key(PSK[:16], NONCE, RIG_NONCE, SID),
                P.session_key(PSK, bytes(16), RIG_NONCE, SID),
                P.session_key(PSK, NONCE, bytes(16), SID),
                P.session_key(PSK, RIG_NONCE, NONCE, SID),
                P.session_key(PSK, NONCE, RIG_NONCE, SID ^ 1),
                P.session_key(PSK, NONCE, RIG_NONCE, 1)]
    assert len({k, *variants}) == len(variants) + 1
    assert k not in (PSK, NONCE + RIG_NONCE)


def test_handshake_tag_and_nonces():
    data = HELLO_DG[:-TAG]
    assert P.handshake_tag(PSK, data) == ref_tag(PSK, data, 1) == HELLO_DG[-TAG:]
    nonces = {P.new_nonce() for _ in range(50)}
    assert len(nonces) == 50 and all(len(n) == P.NONCE_LEN == 16 for n in nonces)


# ---------------------------------------------------------------------- malformed framing
GOOD = frame(3, setpoints_body())


def v1(typ: int, body: bytes, session: int = SID) -> bytes:
    """A version-1 datagram: the same header with version 1 and a CRC-32 trailer."""
    head = HEAD.pack(b"TW", 1, typ, session, 1, len(body))
    return head + body + struct.pack("!I", zlib.crc32(head + body))


def test_hand_built_datagram_is_valid():
    assert P.decode(GOOD, SKEY).msg == P.Setpoints(0, np.array([[1.0], [2.0]]))


@pytest.mark.parametrize("data, match", [
    (frame(3, setpoints_body(), magic=b"XX"), "bad magic b'XX'"),
    (frame(3, setpoints_body(), ver=1), "unsupported protocol version 1"),
    (frame(3, setpoints_body(), ver=3), "unsupported protocol version 3"),
    (frame(3, setpoints_body(), ver=0), "unsupported protocol version 0"),
    (v1(3, setpoints_body()), "unsupported protocol version 1"),
    (v1(1, struct.pack("!16sHHQ", name16(b"belt"), 1, 2, 125_000)),
     "unsupported protocol version 1"),
    (v1(11, struct.pack("!BBII", 2, 0, 0, 0) + b"running"), "unsupported protocol version 1"),
    (frame(3, setpoints_body(), length=len(setpoints_body()) + 1), "length field says 25"),
    (frame(3, setpoints_body(), length=len(setpoints_body()) - 1), "length field says 23"),
    (frame(3, setpoints_body(), length=0), "length field says 0"),
    (GOOD[:-1], "length field"),
    (GOOD + b"\0", "length field"),
    (GOOD[:HEAD.size + TAG - 1], "shorter than a header"),
    (GOOD[:10], "shorter than a header"),
    (b"", "shorter than a header"),
    (frame(3, setpoints_body(values=((0.0,),) * 171)), "exceeds 1400 bytes"),
    (frame(7, b"\0" * 5000), "exceeds 1400 bytes"),
    (frame(3, setpoints_body(), session=0), "session id 0"),
    (frame(0, b""), "unknown message type 0"),
    (frame(13, b""), "unknown message type 13"),
    (frame(255, b"abc"), "unknown message type 255"),
])
def test_malformed_framing_is_refused(data, match):
    with pytest.raises(P.ProtocolError, match=match):
        P.peek(data)
    with pytest.raises(P.ProtocolError, match=match):
        P.decode(data, SKEY)


@pytest.mark.parametrize("data", [v1(7, b""), v1(9, b""), v1(7, b"")[:3], b"TW\x01"],
                         ids=["heartbeat", "bye", "3-bytes", "bare"])
def test_a_short_version_1_datagram_is_named_as_version_1(data):
    """Magic and version are checked before the length: an 18-byte v1 HEARTBEAT / BYE is
    shorter than a v2 header + tag, and is still named as version 1."""
    assert len(data) < HEAD.size + TAG
    for f in (P.peek, lambda d: P.decode(d, SKEY)):
        with pytest.raises(P.ProtocolError, match="unsupported protocol version 1"):
            f(data)


@pytest.mark.parametrize("data, match", [
    (b"XX\x02\x07", "bad magic b'XX'"),
    (b"TX\x01", "bad magic b'TX'"),                 # magic before version
    (b"TW\x03" + b"\0" * 15, "unsupported protocol version 3"),
    (b"TW\x02", "shorter than a header"),
    (b"TW", "shorter than a header"),
])
def test_a_short_datagram_is_named_by_its_first_fault(data, match):
    for f in (P.peek, lambda d: P.decode(d, SKEY)):
        with pytest.raises(P.ProtocolError, match=match):
            f(data)


def test_peek_reads_the_header_without_authenticating():
    bad = GOOD[:-1] + bytes([GOOD[-1] ^ 0xFF])
    assert P.peek(bad) == P.Header(P.MsgType.SETPOINTS, SID, 7)
    assert P.peek(bytearray(GOOD)) == P.peek(memoryview(GOOD)) == P.peek(GOOD)
    assert P.decode(bytearray(GOOD), SKEY) == P.decode(GOOD, SKEY)
    with pytest.raises(P.ProtocolError, match="authentication"):
        P.decode(bad, SKEY)
    for junk in (None, "TW", 42, [1, 2]):
        with pytest.raises(P.ProtocolError, match="must be bytes"):
            P.peek(junk)
        with pytest.raises(P.ProtocolError, match="must be bytes"):
            P.decode(junk, SKEY)


NAN, INF = float("nan"), float("inf")
BIG = 2**32 - 1

MALFORMED_PAYLOADS = [
    # non-finite numbers
    (3, setpoints_body(values=((1.0,), (NAN,))), "SETPOINTS values contains NaN or infinite"),
    (3, setpoints_body(values=((INF, 0.0),)), "NaN or infinite"),
    (3, setpoints_body(values=((-INF,),)), "NaN or infinite"),
    (4, struct.pack("!IH", 5, 2) + f64(1.0, NAN), "START aim contains NaN"),
    (10, state_body(values=((0.5, INF),)), "STATE values contains NaN"),
    (2, hello_ack_body(held=(NAN,)), "held set-point contains NaN"),
    (2, hello_ack_body(pos=(0.0, -INF)), "HELLO_ACK position contains NaN"),
    # counts that do not match the payload
    (3, setpoints_body(count=5), "expected 40 bytes, got 16"),
    (3, setpoints_body(count=1), "expected 8 bytes, got 16"),
    (3, setpoints_body(values=((1.0, 2.0),), nj=1, count=1), "expected 8 bytes, got 16"),
    (3, setpoints_body(values=((0.0,) * 17,)), "SETPOINTS with 1 samples of 17 joints"),
    (3, setpoints_body(values=((0.0,),), nj=0), "of 0 joints"),
    (3, struct.pack("!IHH", 0, 0, 1), "SETPOINTS with 0 samples"),
    (3, b"\0" * 7, "SETPOINTS payload has 7 bytes, expected at least 8"),
    (4, struct.pack("!IH", 5, 2) + f64(1.0), "START aim: expected 16 bytes, got 8"),
    (4, struct.pack("!IH", 0, 1) + f64(1.0), "START with 0 samples"),
    (4, struct.pack("!IH", 5, 0), "START with 5 samples of 0 joints"),
    (10, state_body(count=2), "STATE: expected 36 bytes of samples, got 18"),
    (10, state_body(masks=()), "STATE: expected 18 bytes of samples, got 16"),
    (10, state_body(count=0, values=(), masks=(), nc=2), "STATE with 0 samples"),
    (10, state_body(values=((0.0,) * 17,), masks=(0,)), "of 17 channels"),
    (10, state_body(masks=(0b100,)), "STATE valid mask has bits beyond the channel count"),
    (10, state_body(values=((0.0,),) * 2, masks=(1, 0x8000)), "mask has bits beyond"),
    (10, b"\0" * 13, "STATE payload has 13 bytes"),
    (1, hello_body(pad=b""), "HELLO payload must be padded to 200 bytes, got 44"),  # unpadded
    (1, hello_body() + b"\0", "HELLO payload must be padded to 200 bytes, got 201"),
    (1, hello_body()[:-1], "padded to 200 bytes, got 199"),
    (1, hello_body()[:43], "padded to 200 bytes, got 43"),
    (1, hello_body(pad=b"\0" * 155 + b"\x01"), "HELLO padding must be zero bytes"),
    (1, hello_body(pad=b"\x80" + b"\0" * 155), "HELLO padding must be zero bytes"),
    (1, hello_body(period=0, pad=b"\xff" * 156), "HELLO padding must be zero"),
    (1, hello_body(period=0), "HELLO period must be > 0"),
    (1, hello_body(nj=0), "joint/channel counts must be in \\[1, 16\\], got 0, 2"),
    (1, hello_body(nc=17), "got 1, 17"),
    (1, hello_body(name=b"\xffbelt"), "rig name is not ASCII"),
    (1, hello_body(name=b"be\x07lt"), "rig name has unprintable"),
    (1, hello_body(name=b"be\0lt"), "rig name has unprintable"),
    (2, hello_ack_body()[:70], "HELLO_ACK payload has 70 bytes, expected at least 76"),
    (2, hello_ack_body(period=0), "HELLO_ACK period must be > 0 ns"),
    (2, hello_ack_body(pos=(0.0,)), "HELLO_ACK: expected 24 bytes of positions, got 16"),
    (2, hello_ack_body(mask=0b100), "HELLO_ACK valid mask has bits beyond"),
    (2, hello_ack_body(state=7), "unknown state 7"),
    (2, hello_ack_body(latched=15), "unknown latched reason 15"),
    (2, hello_ack_body(text=b"\xc3("), "text is not valid UTF-8"),
    (2, hello_ack_body(text=b"x" * 481), "text longer than 480"),
    # enums, flags, texts
    (11, status_body(st_=77), "unknown state 77"),
    (11, status_body(reason=99), "unknown reason 99"),
    (11, status_body(latched=200), "unknown latched reason 200"),
    (11, status_body(paced=2), "STATUS paced flag must be 0 or 1, got 2"),
    (11, status_body()[:-1], "STATUS payload has 23 bytes, expected at least 24"),
    (11, status_body(text=b"\xff"), "not valid UTF-8"),
    (10, state_body(st_=9), "unknown state 9"),
    (10, state_body(reason=15), "unknown reason 15"),
    (5, bytes([99]) + b"x", "unknown reason 99"),
    (6, b"", "ESTOP payload has 0 bytes"),
    (5, bytes([1]) + b"\xed\xa0\x80", "not valid UTF-8"),          # an encoded surrogate
    (5, bytes([1]) + b"y" * 481, "text longer than 480"),
    (12, b"\xc0\x80", "not valid UTF-8"),                          # overlong NUL
    (12, b"r" * 481, "text longer than 480"),
    (7, b"x", "HEARTBEAT must have an empty payload, got 1 bytes"),
    (9, b"\0\0", "BYE must have an empty payload, got 2 bytes"),
    # RESEND padding
    (8, struct.pack("!IH", 0, 5), "RESEND payload must be padded to 352 bytes, got 6"),
    (8, resend_body() + b"\0", "padded to 352 bytes, got 353"),
    (8, resend_body(pad=b"\0" * 345 + b"\x01"), "RESEND padding must be zero"),
    (8, resend_body(pad=b"\x80" + b"\0" * 345), "RESEND padding must be zero"),
    (8, resend_body(count=0), "RESEND count must be >= 1"),
    # fields beyond MAX_INDEX
    (11, status_body(pend=BIG), "STATUS played_end = 4294967295 exceeds 4000000"),
    (11, status_body(bend=P.MAX_INDEX + 1), "STATUS buffer_end = 4000001 exceeds"),
    (10, state_body(first=BIG), "STATE first = 4294967295 exceeds"),
    (10, state_body(first=2**32 - 2), "STATE first"),
    (10, state_body(bend=2**31), "STATE buffer_end"),
    (3, setpoints_body(first=BIG), "SETPOINTS first = 4294967295 exceeds"),
    (4, struct.pack("!IH", BIG, 1) + f64(0.0), "START total = 4294967295 exceeds"),
    (8, resend_body(first=P.MAX_INDEX + 1), "RESEND first = 4000001 exceeds"),
    (2, hello_ack_body(capacity=BIG), "HELLO_ACK capacity = 4294967295 exceeds"),
]


@pytest.mark.parametrize("typ, body, match", MALFORMED_PAYLOADS,
                         ids=[f"{P.MsgType(t).name}-{i}" for i, (t, _, _) in
                              enumerate(MALFORMED_PAYLOADS)])
def test_malformed_payload_is_refused_for_the_stated_reason(typ, body, match):
    data = frame(typ, body)
    if len(body) <= P.MAX_PAYLOAD:
        assert P.peek(data).type == typ        # the framing is right, the tag is right ...
    with pytest.raises(P.ProtocolError, match=match) as e:
        P.decode(data, key_for(typ))           # ... so the payload is what is refused
    assert "authentication" not in str(e.value)


@pytest.mark.parametrize("typ, body", [
    (11, status_body(pend=P.MAX_INDEX, bend=P.MAX_INDEX)),
    (10, state_body(first=P.MAX_INDEX, bend=P.MAX_INDEX)),
    (3, setpoints_body(first=P.MAX_INDEX)),
    (4, struct.pack("!IH", P.MAX_INDEX, 1) + f64(0.0)),
    (8, resend_body(first=P.MAX_INDEX, count=0xFFFF)),
    (2, hello_ack_body(capacity=P.MAX_INDEX)),
    (10, state_body(values=((0.0,) * 16,), masks=(0xFFFF,))),
    (1, hello_body(name=b"x" * 16, nj=16, nc=16)),
    (1, hello_body(period=1)),
    (1, hello_body(period=2**64 - 1)),
    (2, hello_ack_body(period=1)),
    (11, status_body(late=BIG, p99=BIG, worst=BIG, paced=1)),
])
def test_boundary_values_are_accepted(typ, body):
    data = frame(typ, body)
    pkt = P.decode(data, key_for(typ))
    assert P.encode(pkt.msg, pkt.session, pkt.seq, key_for(typ)) == data


# ---------------------------------------------------------------------- fuzzing
def _accepted_is_canonical(data: bytes, key: bytes) -> None:
    """decode() raises only ProtocolError; what it accepts re-encodes to the same bytes."""
    try:
        pkt = P.decode(data, key)
    except P.ProtocolError:
        return
    assert P.encode(pkt.msg, pkt.session, pkt.seq, key) == bytes(data)


def _peek_only_protocol_error(data) -> None:
    try:
        h = P.peek(data)
    except P.ProtocolError:
        return
    assert isinstance(h, P.Header) and h.session != 0


FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(st.binary(max_size=1600))
def test_fuzz_arbitrary_bytes(data):
    _peek_only_protocol_error(data)
    for key in (PSK, SKEY, b""):
        _accepted_is_canonical(data, key)


@FUZZ
@given(st.integers(0, 255), st.binary(max_size=P.MAX_PAYLOAD), st.integers(0, U32),
       st.sampled_from([PSK, SKEY, b""]))
def test_fuzz_well_framed_and_tagged_payloads(typ, body, seq, key):
    """Right header and right tag around arbitrary payloads: the payload parser itself."""
    data = frame(typ, body, key, seq=seq)
    _peek_only_protocol_error(data)
    _accepted_is_canonical(data, key)


VALID_PAYLOADS = [(TYPE_OF[type(m)], enc(m)[HEAD.size:-TAG]) for m in MESSAGES] + [
    (t, b) for t, b, _ in MALFORMED_PAYLOADS if len(b) <= P.MAX_PAYLOAD]


def _mutate(draw, raw: bytearray, ops: int) -> bytearray:
    for _ in range(ops):
        op = draw(st.sampled_from(["xor", "set", "int", "int16", "insert", "delete", "cut"]))
        i = draw(st.integers(0, max(len(raw) - 1, 0)))
        if op == "xor" and raw:
            raw[i] ^= draw(st.integers(1, 255))
        elif op == "set" and raw:
            raw[i] = draw(st.sampled_from([0, 1, 2, 15, 16, 17, 0x7F, 0x80, 0xFF]))
        elif op == "int" and len(raw) >= i + 4:     # a boundary value in a u32 field
            raw[i:i + 4] = struct.pack("!I", draw(st.sampled_from(
                [0, 1, P.MAX_INDEX, P.MAX_INDEX + 1, 2**16, 2**31, U32])))
        elif op == "int16" and len(raw) >= i + 2:   # a count in a u16 field
            raw[i:i + 2] = struct.pack("!H", draw(st.sampled_from([0, 1, 2, 16, 17, 0xFFFF])))
        elif op == "insert":
            raw[i:i] = draw(st.binary(min_size=1, max_size=24))
        elif op == "delete":
            del raw[i:i + draw(st.integers(1, 8))]
        elif op == "cut":
            del raw[max(len(raw) - draw(st.integers(1, 8)), 0):]
    return raw


@st.composite
def mutated_payloads(draw):
    typ, body = draw(st.sampled_from(VALID_PAYLOADS))
    if draw(st.integers(0, 9)) == 0:
        typ = draw(st.integers(1, 12))           # a valid payload under another type
    body = _mutate(draw, bytearray(body), draw(st.integers(0, 4)))
    return typ, bytes(body[:P.MAX_PAYLOAD + 1])


@FUZZ
@given(mutated_payloads(), st.sampled_from([PSK, SKEY, b""]))
def test_fuzz_mutated_payloads_reframed_and_retagged(typ_body, key):
    """Valid payloads, mutated, with a right header and tag: the mutations reach the parser."""
    typ, body = typ_body
    data = frame(typ, body, key)
    _peek_only_protocol_error(data)
    _accepted_is_canonical(data, key)


@st.composite
def mutated_datagrams(draw):
    m = draw(st.sampled_from(MESSAGES))
    return bytes(_mutate(draw, bytearray(enc(m)), draw(st.integers(1, 4))))


@FUZZ
@given(mutated_datagrams(), st.booleans(), st.booleans(), st.sampled_from([PSK, SKEY, b""]))
def test_fuzz_mutated_datagrams(raw, fix_length, fix_tag, key):
    """Mutations anywhere (header too); some re-framed (length field) and re-tagged."""
    data = bytearray(raw)
    if fix_length and len(data) >= HEAD.size + TAG:
        data[12:14] = struct.pack("!H", len(data) - HEAD.size - TAG)
    if fix_tag and len(data) >= HEAD.size + TAG:
        data = bytearray(retag(data, key))
    _peek_only_protocol_error(bytes(data))
    _accepted_is_canonical(bytes(data), key)


# ---------------------------------------------------------------------- amplification
def test_a_resend_is_at_least_a_quarter_of_its_largest_answer():
    for r in (P.Resend(0, 1), P.Resend(P.MAX_INDEX, 0xFFFF)):
        request = enc(r)
        assert len(request) == 14 + 352 + 16 == 382
        assert 4 * len(request) >= P.MAX_DATAGRAM
        largest_state = max(
            len(enc(P.State(P.RigState.RUNNING, P.Reason.NONE, 0, 0, np.zeros((P.max_states(n), n)),
                            np.ones((P.max_states(n), n), bool))))
            for n in range(1, P.MAX_JOINTS + 1))
        assert largest_state <= 4 * len(request)


def test_a_hello_is_at_least_a_quarter_of_its_largest_answer():
    nj = nc = P.MAX_JOINTS
    largest_ack = P.HelloAck("x" * 16, nj, nc, 1, P.MAX_INDEX, P.RigState.ESTOPPED,
                             P.Reason.RATE, 2**64 - 1, NONCE, RIG_NONCE, (1.0,) * nj,
                             (1.0,) * nc, (True,) * nc, "z" * 999)      # text cut to 480
    answer = enc(largest_ack)
    # header + fixed part + held + position + text + tag, counted by hand
    assert len(answer) == 14 + struct.calcsize("!16sHHQIBBQ16s16sH") + 8 * (nj + nc) + 480 + 16
    assert len(answer) == 842
    for h in (HELLO, P.Hello("", 1, 1, 1, NONCE),
              P.Hello("x" * 16, nj, nc, 2**64 - 1, bytes([255]) * 16)):
        request = enc(h)
        assert len(request) == 14 + 200 + 16 == 230
        assert request[14 + 44:-TAG] == bytes(200 - 44)           # the padding is zeros
        assert len(answer) <= 4 * len(request)


# ---------------------------------------------------------------------- SeqWindow
def test_sequence_comparison_wraps():
    assert P.seq_after(1, 0) and not P.seq_after(0, 1) and not P.seq_after(5, 5)
    assert P.seq_after(0, U32) and P.seq_distance(2, U32) == 3
    assert P.seq_after(2**31 - 1, 0) and not P.seq_after(2**31, 0)


def test_window_accepts_in_order():
    w = P.SeqWindow(500)
    assert not w.accept(500, 0.0)          # the datagram that opened the window is counted
    assert all(w.accept(500 + i, i * 1e-3) for i in range(1, 3001))
    assert w.lost_run(10.0) == 0 and (w.lost, w.replayed) == (0, 1)


def test_window_refuses_duplicates():
    w = P.SeqWindow(0)
    for s in (1, 2, 3):
        assert w.accept(s, 0.0)
    assert not w.accept(3, 0.0) and not w.accept(2, 0.0) and not w.accept(3, 0.0)
    assert w.replayed == 3
    assert w.accept(4, 0.0) and w.replayed == 3


def test_window_accepts_reordered_once_and_refuses_too_old():
    w = P.SeqWindow(0, size=64)
    assert w.accept(10, 0.0)
    assert w.accept(5, 0.0) and not w.accept(5, 0.0)
    assert w.accept(1, 0.0) and w.accept(9, 0.0)
    assert w.accept(100, 0.001)            # window now covers [37, 100]
    assert w.accept(100 - 63, 0.001)       # the oldest number still inside
    assert not w.accept(100 - 64, 0.001)   # one older: outside, refused
    assert not w.accept(11, 0.001)
    assert w.replayed == 3
    assert not w.accept(100 + 2**31, 0.001)  # half the number space ahead is "behind"


def test_window_wraps_at_2_32():
    start = 0xFFFFFFF0
    w = P.SeqWindow(start)
    order = [(start + i) & U32 for i in range(1, 40)]
    held = [0xFFFFFFFF, 0x0]               # the two around the wrap, delivered late
    for s in order:
        if s not in held:
            assert w.accept(s, 0.0), hex(s)
    for s in held:
        assert w.accept(s, 0.01), hex(s)
    assert not w.accept(0xFFFFFFFE, 0.01) and not w.accept(0x5, 0.01)
    assert w.lost_run(1.0) == 0 and w.lost == 0 and w.replayed == 2


def test_a_hole_filled_before_the_timeout_is_not_lost():
    w = P.SeqWindow(0, reorder_timeout=0.05)
    for s in (1, 2, 4, 5):
        assert w.accept(s, 0.0)
    assert w.accept(3, 0.01)
    assert w.lost_run(0.1) == 0 and w.lost == 0


def test_a_hole_of_20_is_lost_after_the_timeout_and_not_before():
    w = P.SeqWindow(0, reorder_timeout=0.05)
    assert w.accept(1, 0.0) and w.accept(22, 0.0)   # 2..21 missing
    assert w.lost_run(0.0) == 0 and w.lost_run(0.04) == 0 and w.lost == 0
    assert w.lost_run(0.06) == 20
    assert w.lost == 20 and w.longest_lost_run == 20
    assert w.lost_run(0.5) == 0                      # declared once


def test_partly_filled_hole_loses_only_the_rest():
    w = P.SeqWindow(0, reorder_timeout=0.05)
    assert w.accept(30, 0.0)                         # 1..29 missing
    for s in range(1, 11):
        assert w.accept(s, 0.01)
    assert w.accept(20, 0.02)                        # 11..19 and 21..29 still missing
    assert w.lost_run(0.04) == 0
    assert w.lost_run(0.06) == 9 and w.lost == 18


def test_filling_the_middle_of_a_hole_leaves_two_single_holes():
    w = P.SeqWindow(0, reorder_timeout=0.05)
    assert w.accept(4, 0.0) and w.accept(2, 0.01)   # 1 and 3 still missing
    assert w.lost_run(0.06) == 1 and w.lost == 2
    assert w.accept(1, 0.07) and w.accept(3, 0.07)   # late, inside the window: accepted once
    assert not w.accept(1, 0.07)


def test_a_jump_of_a_billion_is_one_lost_run_in_constant_time():
    w = P.SeqWindow(7, reorder_timeout=0.05)
    assert w.accept(7 + 10**9, 0.0)                  # a loop over the gap would never end
    # the gap lies out of the window (no number in it can be accepted any more) ...
    assert not w.accept(8, 0.0)
    # ... and is one run of lost numbers
    assert w.lost_run(0.06) == 10**9 - 1
    assert w.lost == 10**9 - 1 and w.longest_lost_run == 10**9 - 1
    assert w.accept(8 + 10**9, 0.06) and w.lost_run(1.0) == 0


def test_more_than_max_holes_declares_the_oldest_lost():
    w = P.SeqWindow(0, reorder_timeout=0.05, max_holes=4)
    for s in range(2, 13, 2):                        # holes at 1, 3, 5, 7, 9, 11
        assert w.accept(s, 0.0)
    assert w.lost == 2 and w.longest_lost_run == 1   # 1 and 3, at once
    assert w.accept(5, 0.01)                         # the others are still open holes
    assert w.lost_run(0.02) == 1 and w.lost == 2     # the evicted ones, reported once
    assert w.lost_run(0.03) == 0 and w.lost == 2
    assert w.lost_run(0.1) == 1 and w.lost == 5


def test_a_long_run_evicted_by_max_holes_is_still_reported_by_lost_run():
    """What the adapter and the emulator compare with max_seq_gap is lost_run(): a run evicted
    by max_holes in accept() must reach it, at the next call, before any timeout."""
    w = P.SeqWindow(0, reorder_timeout=0.05, max_holes=4)
    assert w.accept(31, 0.0)                         # 1..30 missing: a gap of 30
    for s in range(33, 42, 2):                       # five single holes evict it (and 32)
        assert w.accept(s, 0.001)
    assert w.lost == 31 and w.longest_lost_run == 30
    assert w.lost_run(0.002) == 30                   # reported although no hole timed out
    assert w.lost_run(0.003) == 0                    # once
    assert w.lost_run(1.0) == 1 and w.lost == 35     # the four single holes left


def test_a_run_evicted_between_two_calls_is_not_masked_by_a_shorter_one():
    w = P.SeqWindow(0, reorder_timeout=0.05, max_holes=1)
    assert w.accept(11, 0.0)                         # 1..10 missing
    assert w.accept(13, 0.0)                         # 12 missing: evicts 1..10
    assert w.accept(15, 0.0)                         # 14 missing: evicts 12
    assert w.lost_run(0.001) == 10 and w.lost == 11


def test_holes_made_by_splitting_are_bounded_by_max_holes():
    w = P.SeqWindow(0, reorder_timeout=10.0, max_holes=4)
    assert w.accept(10, 0.0)                         # one hole: 1..9
    for s in (2, 4, 6):                              # four holes: 1, 3, 5, 7..9
        assert w.accept(s, 0.0)
    assert w.lost == 0
    assert w.accept(8, 0.0)                          # five holes: 1, 3, 5, 7, 9
    assert w.lost == 1 and w.longest_lost_run == 1   # the oldest (1) taken as lost
    assert w.lost_run(0.0) == 1                      # and reported, long before the timeout
    assert w.lost_run(0.0) == 0
    assert w.lost_run(20.0) == 1 and w.lost == 5     # 3, 5, 7, 9: at most max_holes were open


def test_splitting_one_wide_hole_never_keeps_more_than_max_holes_open():
    """Work per datagram stays bounded: a peer filling every other number of a wide gap makes
    a new hole per datagram, and each one past max_holes evicts the oldest."""
    w = P.SeqWindow(0, size=1024, reorder_timeout=10.0, max_holes=8)
    assert w.accept(1001, 0.0)                       # 1..1000 missing
    for s in range(2, 1000, 2):                      # 499 fills: holes 1, 3, ..., 997, 999..1000
        assert w.accept(s, 0.0)
    # 500 holes were made; all but the newest 8 were evicted as lost (492 single numbers)
    assert w.lost == 492 and w.lost_run(0.0) == 1
    assert w.lost_run(20.0) == 2 and w.lost == 1000 - 499   # 985, ..., 997 and 999..1000


@st.composite
def displaced_permutation(draw):
    n = draw(st.integers(1, 300))
    w = draw(st.integers(0, 16))
    keys = [i + draw(st.integers(0, w)) for i in range(n)] if w else list(range(n))
    order = [i + 1 for _, i in sorted(zip(keys, range(n)))]
    dups = draw(st.lists(st.integers(0, n - 1), max_size=20))
    start = draw(st.one_of(st.integers(0, U32), st.integers(U32 - 400, U32)))
    return start, w, order, dups


@settings(max_examples=150, deadline=None)
@given(displaced_permutation())
def test_window_property_small_displacement(case):
    start, w, order, dups = case
    assert all(abs(pos + 1 - s) <= w for pos, s in enumerate(order))   # the generator's claim
    win = P.SeqWindow(start, reorder_timeout=0.05)
    now, dt = 0.0, 1e-3                     # a hole lasts at most w·dt = 16 ms < 50 ms
    accepted = []
    dup_at = {}
    for pos in dups:
        dup_at.setdefault(pos, []).append(order[pos])
    for pos, s in enumerate(order):
        now += dt
        assert win.accept((start + s) & U32, now)
        accepted.append(s)
        for d in dup_at.get(pos, []):       # a copy of one already delivered, replayed later
            assert not win.accept((start + d) & U32, now)
            assert not win.accept((start + s) & U32, now)
        assert win.lost_run(now) == 0
    assert sorted(accepted) == list(range(1, len(order) + 1))
    assert win.lost_run(now + 1.0) == 0 and win.lost == 0
    assert win.replayed == 2 * len(dups)
    for s in random.Random(len(order)).sample(order, min(10, len(order))):
        assert not win.accept((start + s) & U32, now + 1.0)


# ---------------------------------------------------------------------- keys
def test_write_key_then_load_key(tmp_path):
    p = P.write_key(tmp_path / "rig.key")
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600
    text = p.read_text()
    assert len(text.strip()) == 64 and text.endswith("\n")
    assert P.load_key(p) == bytes.fromhex(text) and len(P.load_key(str(p))) == 32
    for n in (P.KEY_MIN, P.KEY_MAX):
        assert len(P.load_key(P.write_key(tmp_path / f"k{n}", n))) == n
    assert P.load_key(P.write_key(tmp_path / "a")) != P.load_key(P.write_key(tmp_path / "b"))


def test_write_key_refuses_to_overwrite(tmp_path):
    p = P.write_key(tmp_path / "rig.key")
    before = p.read_bytes()
    with pytest.raises(ParameterError, match=r"rig\.key.*exists"):
        P.write_key(p)
    assert p.read_bytes() == before
    with pytest.raises(ParameterError, match="cannot create key file"):
        P.write_key(tmp_path / "no" / "such" / "dir" / "k")


def test_write_key_ignores_a_permissive_umask(tmp_path):
    old = os.umask(0)
    try:
        p = P.write_key(tmp_path / "k")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600


def _key_file(tmp_path, content: str, mode: int = 0o600, name: str = "k.key"):
    p = tmp_path / name
    p.write_text(content)
    os.chmod(p, mode)
    return p


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620, 0o602, 0o660, 0o666])
def test_load_key_refuses_files_others_may_read_or_write(tmp_path, mode):
    p = _key_file(tmp_path, "ab" * 32, mode)
    with pytest.raises(ParameterError, match=rf"{p.name}.*mode {mode:04o}.*group or others"):
        P.load_key(p)


def test_load_key_accepts_stricter_modes(tmp_path):
    assert P.load_key(_key_file(tmp_path, "CD" * 16 + "\n", 0o400)) == b"\xcd" * 16


@pytest.mark.parametrize("content, match", [
    ("not hex at all", "must hold the key as hex text"),
    ("abc", "must hold the key as hex text"),              # odd number of digits
    ("zz" * 32, "must hold the key as hex text"),
    ("", "must be 16–64 bytes, got 0"),
    ("ab" * 15, "must be 16–64 bytes, got 15"),
    ("ab" * 65, "must be 16–64 bytes, got 65"),
])
def test_load_key_refuses_bad_content(tmp_path, content, match):
    p = _key_file(tmp_path, content)
    with pytest.raises(ParameterError, match=match) as e:
        P.load_key(p)
    assert str(p) in str(e.value)


def test_load_key_refuses_non_ascii_bytes(tmp_path):
    p = tmp_path / "k"
    p.write_bytes(b"\xff" * 32)
    os.chmod(p, 0o600)
    with pytest.raises(ParameterError, match="hex text"):
        P.load_key(p)


def test_load_key_refuses_a_directory_and_a_missing_file(tmp_path):
    d = tmp_path / "keys"
    d.mkdir(mode=0o700)
    with pytest.raises(ParameterError, match=r"keys.*not a regular file"):
        P.load_key(d)
    with pytest.raises(ParameterError, match=r"missing\.key.*cannot be read"):
        P.load_key(tmp_path / "missing.key")


# ---------------------------------------------------------------------- authentication()
KEY = bytes(32)


def test_a_key_is_used_whatever_the_hosts():
    assert P.authentication(KEY, False, ("192.0.2.1", "127.0.0.1"), "adapter") == KEY
    assert P.authentication(bytearray(KEY), False, (), "adapter") == KEY
    with pytest.raises(ParameterError, match="either a key or --insecure-loopback"):
        P.authentication(KEY, True, ("127.0.0.1",), "adapter")
    for bad in (b"short", bytes(65)):
        with pytest.raises(ParameterError, match="adapter: key must be 16–64 bytes"):
            P.authentication(bad, False, ("127.0.0.1",), "adapter")


def test_no_key_and_no_flag_says_what_to_do():
    with pytest.raises(ParameterError, match="emulator: no key") as e:
        P.authentication(None, False, ("127.0.0.1",), "emulator")
    assert "--key" in str(e.value) and "--insecure-loopback" in str(e.value)


@pytest.mark.parametrize("hosts, far", [
    (("192.0.2.1",), "192.0.2.1"),                      # TEST-NET-1: never contacted
    (("127.0.0.1", "198.51.100.7"), "198.51.100.7"),
    (("0.0.0.0",), "0.0.0.0"),
    (("2001:db8::1",), "2001:db8::1"),
])
def test_insecure_mode_is_refused_off_loopback(hosts, far):
    with pytest.raises(ParameterError, match="only allowed on loopback") as e:
        P.authentication(None, True, hosts, "adapter")
    assert repr(far) in str(e.value)


@pytest.mark.parametrize("hosts", [("127.0.0.1",), ("localhost",), ("::1",),
                                   ("127.3.2.1", "localhost"), ()])
def test_insecure_mode_on_loopback_is_unkeyed(hosts):
    assert P.authentication(None, True, hosts, "adapter") == b""


def test_is_loopback():
    for h in ("127.0.0.1", "127.255.0.9", "::1", "localhost"):
        assert P.is_loopback(h), h
    for h in ("192.0.2.1", "0.0.0.0", "::", "10.0.0.1", "2001:db8::1"):
        assert not P.is_loopback(h), h


def test_is_loopback_needs_every_address_loopback(monkeypatch):
    """A name is loopback only if all its addresses are (a fake resolver: no lookups)."""
    table = {"lo.test": ["127.0.0.1", "::1"], "mixed.test": ["127.0.0.1", "192.0.2.1"],
             "scoped.test": ["::1%lo"], "far.test": ["192.0.2.1"], "none.test": []}

    def fake(host, *args, **kwargs):
        if host not in table:
            raise socket.gaierror(socket.EAI_NONAME, "unknown")
        return [(socket.AF_INET, socket.SOCK_DGRAM, 17, "", (a, 0)) for a in table[host]]

    monkeypatch.setattr(P.socket, "getaddrinfo", fake)
    assert P.is_loopback("lo.test") and P.is_loopback("scoped.test")
    for h in ("mixed.test", "far.test", "none.test", "unknown.test"):
        assert not P.is_loopback(h), h
    with pytest.raises(ParameterError, match="'mixed.test' is not a loopback"):
        P.authentication(None, True, ("lo.test", "mixed.test"), "emulator")


def test_period_and_finite_helpers():
    assert P.period_ns(0.000125) == 125_000 and P.period_ns(0.002) == 2_000_000
    assert P.is_finite_tuple((0.0, -1e300)) and not P.is_finite_tuple((0.0, NAN))
