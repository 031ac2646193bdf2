"""Can one CAN bus carry a rig's cycle? The bus budget, checked before anything moves.

Every cycle of cyclic synchronous position mode puts on the bus: one SYNC, one RPDO per drive
(target position + controlword) and the TPDOs every drive answers with (statusword + position
actual, velocity actual). Heartbeats of the drives and the master come on top, amortised over
the cycles of one heartbeat period. A frame's length on the wire is taken at its worst case
of bit stuffing (a stuff bit after every four bits of the stuffed part):

    bits(n) = 8n + 47 + ⌊(34 + 8n − 1)/4⌋      (standard 11-bit identifier, n data bytes)

(34 stuffed bits of header and CRC besides the data, 13 bits of delimiters, ACK, end of
frame and the inter-frame space; Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN)
schedulability analysis", Real-Time Systems 35, 2007, eq. (1)): 55 bits for a SYNC, 135 for
8 data bytes. A plan whose period cannot carry its cycle within ``max_load`` of the bus
(default 0.8: room for SDO, EMCY and error frames) is refused, naming every frame, the bits
per cycle, the period and the bitrate. The belt at 125 µs needs 380 bits a cycle, 3 times
what 1 Mbit/s carries in 125 µs; four drives at 2 ms need about 1370 bits of 2000.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hw.cia402 import RX_PDO, TX_PDOS
from models.errors import InfeasibleError, ParameterError
from models.validate import in_range, positive

#: CiA 301 bit rates, bit/s.
STANDARD_BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)


class BusBudgetExceeded(InfeasibleError):
    """The period cannot carry the cycle's frames at the bitrate (nothing moved)."""


def frame_bits(n_data: int) -> int:
    """Worst-case length of a classic CAN data frame with an 11-bit identifier and ``n_data``
    bytes (0–8), bits, inter-frame space included."""
    if not 0 <= n_data <= 8:
        raise ParameterError(f"a classic CAN frame carries 0–8 data bytes, got {n_data}")
    stuffed = 34 + 8 * n_data
    return 8 * n_data + 47 + (stuffed - 1) // 4


@dataclass(frozen=True)
class FrameLoad:
    """Frames of one kind in one cycle: name, what they carry, data bytes, frames per cycle
    (fractional for amortised ones), worst-case bits of one frame."""

    name: str
    carries: str
    data_bytes: int
    per_cycle: float
    bits: int

    @property
    def bits_per_cycle(self) -> float:
        return self.per_cycle * self.bits


@dataclass(frozen=True)
class BusBudget:
    """The cycle's frames at a bitrate and period.

    Attributes:
        frames: every kind of frame. period: s. bitrate: bit/s. max_load: fraction of the bus
        the cycle may take.
    """

    frames: tuple[FrameLoad, ...]
    period: float
    bitrate: int
    max_load: float

    @property
    def bits_per_cycle(self) -> int:
        return int(math.ceil(sum(f.bits_per_cycle for f in self.frames)))

    @property
    def capacity_bits(self) -> float:
        """Bits the bus carries in one period."""
        return self.period * self.bitrate

    @property
    def load(self) -> float:
        """Fraction of the bus the cycle takes."""
        return self.bits_per_cycle / self.capacity_bits

    @property
    def fits(self) -> bool:
        return self.load <= self.max_load

    def describe(self) -> str:
        parts = [f"{f.name} ({f.carries}, {f.data_bytes} bytes) {f.per_cycle:.3g} × {f.bits} bits"
                 for f in self.frames]
        return (f"{self.bits_per_cycle} bits per {self.period * 1e6:g} µs cycle at "
                f"{self.bitrate / 1e3:g} kbit/s (worst-case bit stuffing): " + ", ".join(parts)
                + f"; {100 * self.load:.0f} % of the {self.capacity_bits:g} bits the bus carries "
                  f"in one period")

    def check(self) -> "BusBudget":
        """Self, or BusBudgetExceeded naming the frames, bits, period and bitrate."""
        if not self.fits:
            need = self.bits_per_cycle / (self.max_load * self.bitrate)
            raise BusBudgetExceeded(
                f"bus budget exceeded: {self.describe()}, more than the "
                f"{100 * self.max_load:.0f} % allowed (the rest is for SDO, EMCY and error "
                f"frames); this cycle needs a period of at least {need * 1e6:.0f} µs at "
                f"{self.bitrate / 1e3:g} kbit/s, or fewer drives on the bus, or a faster "
                f"fieldbus (EtherCAT: hw/CANOPEN.md); nothing was sent")
        return self


def cycle_budget(n_drives: int, period: float, bitrate: int, heartbeat_period: float = 0.05,
                 max_load: float = 0.8) -> BusBudget:
    """The bus load of ``n_drives`` CiA 402 drives in cyclic synchronous position mode at
    ``period`` s on a bus of ``bitrate`` bit/s (one of :data:`STANDARD_BITRATES`); every
    node (the drives and the master) sends a heartbeat every ``heartbeat_period`` s."""
    if isinstance(n_drives, bool) or not isinstance(n_drives, int) or not 1 <= n_drives <= 127:
        raise ParameterError(f"number of drives must be a whole number in 1–127, got {n_drives!r}")
    period = positive("period", period, "s")
    if bitrate not in STANDARD_BITRATES:
        raise ParameterError(f"bitrate must be one of {', '.join(str(b) for b in STANDARD_BITRATES)} "
                             f"bit/s (CiA 301), got {bitrate!r}")
    heartbeat_period = positive("heartbeat period", heartbeat_period, "s")
    max_load = in_range("max bus load", max_load, 0.0, 1.0, lo_open=True)
    frames = [FrameLoad("SYNC", "no data", 0, 1.0, frame_bits(0)),
              FrameLoad(RX_PDO.name, "0x607A target position + 0x6040 controlword",
                        RX_PDO.size, float(n_drives), frame_bits(RX_PDO.size))]
    for t in TX_PDOS:
        carries = " + ".join(f"0x{e.index:04X} {e.name}" for e in t.entries)
        frames.append(FrameLoad(t.name, carries, t.size, float(n_drives), frame_bits(t.size)))
    frames.append(FrameLoad("heartbeat", f"NMT state, {n_drives + 1} nodes every "
                            f"{heartbeat_period * 1e3:g} ms", 1,
                            (n_drives + 1) * period / heartbeat_period, frame_bits(1)))
    return BusBudget(tuple(frames), period, int(bitrate), max_load)
