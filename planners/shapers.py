"""Input shapers: what a user would try instead of the compensator (issue 13).

Not from the thesis: the textbook shapers of Singer and Seering (ZV, ZVD) and the extra-
insensitive shaper (EI), tuned to one mode of natural frequency ω_n and damping ratio ζ. The
reference is convolved with a few impulses: r_s(t) = Σ_i A_i r(t − t_i), Σ A_i = 1, so the
shaped move ends where r does, ``span`` seconds later. With ω_d = ω_n √(1 − ζ²),
K = exp(−ζπ/√(1 − ζ²)) and T_d = 2π/ω_d:

- ZV:  A = [1, K] / (1 + K),              t = [0, T_d/2]
- ZVD: A = [1, 2K, K²] / (1 + K)²,        t = [0, T_d/2, T_d]
- EI (5 % vibration allowed, the undamped design): A = [(1+V)/4, (1−V)/2, (1+V)/4],
  t = [0, T_d/2, T_d] with V = 0.05.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.errors import ParameterError
from models.validate import finite_array, in_range, positive

SHAPERS = ("none", "zv", "zvd", "ei")
#: the vibration an EI shaper tolerates at the design frequency (5 %)
EI_VIBRATION = 0.05


@dataclass(frozen=True)
class Shaper:
    """Impulses of an input shaper. amplitudes: (n,) summing to 1; times: (n,) s, from 0."""

    name: str
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]

    @property
    def span(self) -> float:
        """How much longer the shaped move is, s."""
        return self.times[-1]


def shaper(name: str, f_hz: float, zeta: float) -> Shaper:
    """The shaper ``name`` (one of :data:`SHAPERS`) for a mode at ``f_hz`` with damping ``zeta``."""
    if name not in SHAPERS:
        raise ParameterError(f"shaper must be one of {', '.join(SHAPERS)}, got {name!r}")
    if name == "none":
        return Shaper(name, (1.0,), (0.0,))
    f_hz = positive("mode frequency", f_hz, "Hz")
    zeta = in_range("mode damping ratio", zeta, 0.0, 0.999, "")
    wd = 2 * math.pi * f_hz * math.sqrt(1 - zeta**2)
    td = 2 * math.pi / wd
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    if name == "zv":
        return Shaper(name, (1 / (1 + K), K / (1 + K)), (0.0, td / 2))
    if name == "zvd":
        d = (1 + K) ** 2
        return Shaper(name, (1 / d, 2 * K / d, K**2 / d), (0.0, td / 2, td))
    V = EI_VIBRATION
    return Shaper(name, ((1 + V) / 4, (1 - V) / 2, (1 + V) / 4), (0.0, td / 2, td))


def shape(r: np.ndarray, ts: float, s: Shaper) -> np.ndarray:
    """r convolved with the shaper's impulses, sampled at k·ts; r (N,) rests at r[0] before
    t = 0 and at r[-1] after; returns (N + ceil(span/ts),) samples. Delays that are not whole
    samples are taken by linear interpolation between samples."""
    r = finite_array("reference", r, "rad", ndim=1)
    ts = positive("ts", ts, "s")
    n_extra = int(math.ceil(s.span / ts - 1e-9))
    n = r.size + n_extra
    t = np.arange(n) * ts
    grid = np.arange(r.size) * ts
    out = np.zeros(n)
    for a, ti in zip(s.amplitudes, s.times):
        out += a * np.interp(t - ti, grid, r, left=r[0], right=r[-1])
    return out
