"""What the CANopen master and the emulated drives share: the bus address, the EDS, the node
ids of a rig's drives.

A bus is named ``canopen://<interface>/<channel>?bitrate=<bit/s>[&port=<udp port>]``:
``interface`` is any python-can interface (``socketcan``, ``pcan``, ``kvaser``, ...,
``udp_multicast`` for the emulated drives across processes on one machine, ``virtual`` in one
process), ``channel`` its channel (``can0``, ``PCAN_USBBUS1``, a multicast group such as
``239.74.0.1``). The bitrate defaults to 1 Mbit/s; it is what the bus budget
(:mod:`hw.can_budget`) is computed at (the udp_multicast and virtual buses have none of their
own).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from hw.can_budget import STANDARD_BITRATES
from hw.rigs import RigSpec
from models.errors import ParameterError, TwinrigError

#: The EDS of the generic CiA 402 servo the emulated drives implement and the master's SDO
#: client reads objects with (the standard objects sit at the same indices on any CiA 402
#: drive).
EDS = Path(__file__).resolve().parent / "cia402_servo.eds"

#: Node id of the master (the twinrig adapter) on the bus: its heartbeat's COB-ID is 0x700+id.
MASTER_NODE_ID = 127

_INTERFACE = re.compile(r"^[a-z][a-z0-9_]*$")


class BusError(TwinrigError):
    """The CAN bus could not be opened or failed (bus-off, interface gone)."""


@dataclass(frozen=True)
class BusAddress:
    """A parsed ``canopen://`` URL.

    Attributes:
        interface: python-can interface name. channel: its channel. bitrate: bit/s.
        port: UDP port (udp_multicast only; None: python-can's default).
    """

    interface: str
    channel: str
    bitrate: int = 1_000_000
    port: int | None = None

    @property
    def url(self) -> str:
        q = f"?bitrate={self.bitrate}" + (f"&port={self.port}" if self.port is not None else "")
        return f"canopen://{self.interface}/{self.channel}{q}"

    def bus_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``can.Bus`` for this address."""
        kw: dict[str, Any] = {"interface": self.interface, "channel": self.channel}
        if self.interface == "udp_multicast":
            kw["fd"] = False
            if self.port is not None:
                kw["port"] = self.port
        elif self.interface not in ("virtual",):
            kw["bitrate"] = self.bitrate
        return kw


def parse_canopen_url(url: str) -> BusAddress:
    """``canopen://INTERFACE/CHANNEL?bitrate=N&port=P`` → :class:`BusAddress`; ParameterError
    naming the form and the rule otherwise."""
    form = "canopen://INTERFACE/CHANNEL?bitrate=BIT_PER_S (e.g. canopen://socketcan/can0?bitrate=1000000)"
    if not isinstance(url, str) or not url.startswith("canopen://"):
        raise ParameterError(f"backend {url!r} is not a CANopen bus: expected {form}")
    parts = urlsplit(url)
    interface = parts.netloc
    channel = parts.path.lstrip("/")
    if not _INTERFACE.match(interface or ""):
        raise ParameterError(f"backend {url!r}: interface {interface!r} must be a python-can "
                             f"interface name (socketcan, pcan, kvaser, udp_multicast, ...); "
                             f"expected {form}")
    if not channel:
        raise ParameterError(f"backend {url!r}: no channel; expected {form}")
    bitrate, port = 1_000_000, None
    for k, v in parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False):
        if k == "bitrate":
            try:
                bitrate = int(v)
            except ValueError:
                raise ParameterError(f"backend {url!r}: bitrate {v!r} is not a whole number of "
                                     f"bit/s") from None
            if bitrate not in STANDARD_BITRATES:
                raise ParameterError(f"backend {url!r}: bitrate must be one of "
                                     f"{', '.join(str(b) for b in STANDARD_BITRATES)} bit/s "
                                     f"(CiA 301), got {bitrate}")
        elif k == "port" and interface == "udp_multicast":
            try:
                port = int(v)
            except ValueError:
                port = -1
            if not 1 <= port <= 65535:
                raise ParameterError(f"backend {url!r}: port must be a whole number in "
                                     f"1–65535, got {v!r}")
        else:
            raise ParameterError(f"backend {url!r}: unknown option {k!r} (bitrate"
                                 f"{', port' if interface == 'udp_multicast' else ''} only)")
    return BusAddress(interface, channel, bitrate, port)


def open_bus(addr: BusAddress):
    """A python-can bus for ``addr``; BusError with python-can's reason if it cannot open."""
    import logging
    # canopen logs SDO aborts it handles itself as warnings; the errors raised here say it all
    logging.getLogger("canopen").addHandler(logging.NullHandler())
    try:
        import can
    except ImportError:
        raise BusError("the CANopen backend needs the 'canopen' extra: pip install "
                       "'twinrig[canopen]'") from None
    try:
        return can.Bus(**addr.bus_kwargs())
    except (can.CanError, OSError, ValueError, ImportError, RuntimeError) as e:
        raise BusError(f"cannot open CAN bus {addr.url}: {type(e).__name__}: {e}") from None


def arrival(timestamp: float) -> float:
    """A received frame's arrival time on ``time.monotonic``'s clock, from python-can's
    timestamp (the kernel's, on the epoch clock, where the interface has one): a watchdog
    judges the link by when frames arrived, not by when a busy process got round to them."""
    import time
    mono, wall = time.monotonic(), time.time()
    age = wall - float(timestamp) if timestamp else 0.0
    return mono - min(max(0.0, age), 10.0)


def default_node_ids(spec: RigSpec) -> dict[str, int]:
    """The node id of each joint's drive: the rig's map in :mod:`hw.rigs`, else 1, 2, ... in
    joint order."""
    from hw.rigs import canopen_node_ids
    return canopen_node_ids(spec)


def parse_node_ids(spec: RigSpec, text: str | None) -> dict[str, int]:
    """``--node-ids A.x=1,A.y=2``: overrides of the default map, every joint checked; the
    result maps every joint of ``spec`` to a distinct node id in 1–126 (127 is the master)."""
    ids = dict(default_node_ids(spec))
    if text:
        for item in text.split(","):
            name, sep, val = item.strip().partition("=")
            if not sep:
                raise ParameterError(f"--node-ids must be JOINT=ID,... (e.g. "
                                     f"{spec.joints[0]}=1), got {item!r}")
            if name not in spec.joints:
                raise ParameterError(f"--node-ids: rig {spec.name!r} has no joint {name!r}; "
                                     f"joints: {', '.join(spec.joints)}")
            try:
                ids[name] = int(val, 0)
            except ValueError:
                raise ParameterError(f"--node-ids: node id of {name} must be a whole number, "
                                     f"got {val!r}") from None
    return check_node_ids(spec, ids)


def check_node_ids(spec: RigSpec, ids: dict[str, int]) -> dict[str, int]:
    missing = [j for j in spec.joints if j not in ids]
    if missing:
        raise ParameterError(f"node ids missing for joint(s) {', '.join(missing)}")
    for j in spec.joints:
        n = ids[j]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 126:
            raise ParameterError(f"node id of {j} must be in 1–126 (127 is the master), got {n!r}")
    seen: dict[int, str] = {}
    for j in spec.joints:
        if ids[j] in seen:
            raise ParameterError(f"joints {seen[ids[j]]} and {j} have the same node id {ids[j]}")
        seen[ids[j]] = j
    return {j: ids[j] for j in spec.joints}


def encoder_only(spec: RigSpec) -> None:
    """The CANopen backend measures through the drives' encoders only: ParameterError for a
    rig with another channel (the belt's laser)."""
    from hw.rigs import Encoder
    other = [c.name for c in spec.channels if not isinstance(c, Encoder)]
    if other or spec.n_channels != spec.n_joints:
        raise ParameterError(f"rig {spec.name!r} measures {', '.join(other) or 'channels'} besides "
                             f"its drives' encoders; the CANopen backend reads the drives only")
