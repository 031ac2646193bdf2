"""UDP helpers both ends of the protocol use: sockets, and receiving with the kernel's
arrival time.

A watchdog must judge the *link*, not its own process: if the receiving process was paused
(scheduled out, a garbage collection, SIGSTOP), the datagrams that arrived meanwhile are
still in the socket queue and prove the peer was alive. :func:`receive` returns each
datagram with the time the kernel received it (``SO_TIMESTAMPNS``) on the monotonic clock,
so the supervision timeout is measured on arrivals. Where the platform has no such
timestamp, the time of reading is used (the stricter choice).
"""

from __future__ import annotations

import socket
import struct
import time

_TS = getattr(socket, "SO_TIMESTAMPNS", None)
_TIMESPEC = struct.Struct("@qq")
_CMSG = socket.CMSG_SPACE(_TIMESPEC.size) if hasattr(socket, "CMSG_SPACE") else 0
#: Receive buffer asked for: room for bursts (a flood still cannot starve the rig of CPU,
#: see the rate limits of the emulator).
RCVBUF = 4 * 1024 * 1024


def open_socket(host: str, port: int, reuse_port: bool = False,
                connect: tuple[str, int] | None = None) -> socket.socket:
    """A non-blocking UDP socket bound to ``host:port`` with kernel receive timestamps.

    ``reuse_port``: let a second socket bind the same port (:func:`session_socket`).
    ``connect``: receive only from this peer."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if reuse_port and hasattr(socket, "SO_REUSEPORT"):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
    except OSError:
        pass
    if _TS is not None:
        try:
            s.setsockopt(socket.SOL_SOCKET, _TS, 1)
        except OSError:
            pass
    try:
        s.bind((host, port))
        if connect is not None:
            s.connect(connect)
    except (OSError, OverflowError):
        s.close()
        raise
    s.setblocking(False)
    return s


def session_socket(listening: socket.socket, peer: tuple[str, int]) -> socket.socket | None:
    """A socket on the listening socket's address, connected to ``peer``: the kernel then
    queues the peer's datagrams there and everyone else's on the listening socket, so a
    flood of the rig's port cannot crowd the session's datagrams out of their queue. None
    where the platform cannot (the listening socket then carries everything)."""
    if not hasattr(socket, "SO_REUSEPORT"):
        return None
    host, port = listening.getsockname()[:2]
    try:
        return open_socket(host, port, reuse_port=True, connect=peer)
    except OSError:
        return None


def receive(sock: socket.socket, max_n: int) -> list[tuple[bytes, tuple[str, int], float]]:
    """Up to ``max_n`` queued datagrams as (data, sender, arrival time on time.monotonic)."""
    out = []
    for _ in range(max_n):
        try:
            if _TS is not None and _CMSG:
                data, anc, _flags, addr = sock.recvmsg(65536, _CMSG)
            else:
                data, addr = sock.recvfrom(65536)
                anc = []
        except (BlockingIOError, InterruptedError):
            break
        except OSError:   # ICMP port unreachable from a dead peer, and the like
            break
        mono = time.monotonic()
        arrival = mono
        for level, typ, cdata in anc:
            if level == socket.SOL_SOCKET and typ == _TS and len(cdata) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(cdata)
                age = time.time() - (sec + nsec * 1e-9)
                arrival = mono - max(0.0, age)
        out.append((data, addr, arrival))
    return out
