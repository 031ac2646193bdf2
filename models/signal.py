"""Velocity and acceleration from sampled positions, the way the thesis derived them.

Thesis sec. 2.5 and 3.6: velocities and accelerations come from encoder (or laser) positions
by numerical differentiation; the acceleration is then filtered by a 4th-order Chebyshev
(type I) IIR low-pass — 100 Hz on the belt machine, 20 Hz on the arms. The thesis does not
give the pass-band ripple; we use 0.5 dB (a parameter). It does not say whether the filter ran
forward only; for offline analysis we default to forward–backward filtering (zero phase, so
derived curves line up in time with exact ones) and offer the causal filter as an option.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

import numpy as np
import scipy.signal

from models import params_dict as pd
from models.errors import ParameterError
from models.validate import finite_array, positive, positive_int


@dataclass(frozen=True)
class ChebyshevLowPass:
    """A Chebyshev type-I low-pass filter.

    Attributes:
        cutoff_hz: pass-band edge, Hz (100 for the belt, 20 for the arms).
        order: filter order (thesis: 4).
        ripple_db: pass-band ripple of the filter as applied, dB (not in the thesis: 0.5). The
            gain is normalised to 1 at DC (a constant acceleration reads exactly), so the
            pass band lies within [1, 10^(ripple/20)].
        zero_phase: filter forward and backward (no delay) instead of forward only. The two
            passes square the gain, so each pass is designed with half the ripple and the
            applied filter keeps ``ripple_db``.
    """

    cutoff_hz: float
    order: int = 4
    ripple_db: float = 0.5
    zero_phase: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "cutoff_hz", positive("cutoff_hz", self.cutoff_hz, "Hz"))
        object.__setattr__(self, "order", positive_int("order", self.order))
        object.__setattr__(self, "ripple_db", positive("ripple_db", self.ripple_db, "dB"))

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready (the fields)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The inverse of :meth:`as_dict`, validated like the constructor.

        Every key is required (order, ripple and zero_phase have defaults, but a filter read
        back with another one filters differently); unknown keys and wrong types raise
        :class:`ParameterError` naming the key (rules: :mod:`models.params_dict`).
        """
        owner = cls.__name__
        d = pd.mapping(owner, "", d, "low-pass filter")
        names = pd.field_names(cls)
        pd.check_keys(owner, "", d, names)
        return pd.build(owner, cls, pd.field_kwargs(cls, owner, "", d, names))

    def apply(self, x: np.ndarray, ts: float) -> np.ndarray:
        """Filter samples ``x`` (N,) taken every ``ts`` s."""
        ts = positive("ts", ts, "s")
        x = finite_array("x", x, ndim=1)
        nyq = 0.5 / ts
        if self.cutoff_hz >= nyq:
            raise ParameterError(
                f"cutoff_hz must be < the Nyquist frequency {nyq:g} Hz for ts = {ts:g} s, "
                f"got {self.cutoff_hz:g}")
        rp = self.ripple_db / 2.0 if self.zero_phase else self.ripple_db
        sos = scipy.signal.cheby1(self.order, rp, self.cutoff_hz, fs=1.0 / ts, output="sos")
        # unit DC gain: an even-order Chebyshev-I sits at the bottom of its ripple at DC, which
        # would read a constant acceleration 5.6 % low (0.5 dB); scale it to exactly 1.
        _, h0 = scipy.signal.sosfreqz(sos, worN=[0.0])
        sos[0, :3] /= abs(h0[0])
        if self.zero_phase:
            if x.size <= 3 * (2 * sos.shape[0] + 1):
                raise ParameterError(
                    f"zero-phase filtering needs more than {3 * (2 * sos.shape[0] + 1)} samples, "
                    f"got {x.size}")
            # pad with the edge values: runs start and end at rest, so the signal held its first
            # value before and keeps its last after (odd padding would invent a transient)
            return scipy.signal.sosfiltfilt(sos, x, padtype="constant")
        zi = scipy.signal.sosfilt_zi(sos) * x[0]
        return scipy.signal.sosfilt(sos, x, zi=zi)[0]


@dataclass(frozen=True)
class Derivatives:
    """Velocity and acceleration derived from sampled positions.

    Attributes:
        velocity: (N,) by central differences (one-sided at the ends), unit/s.
        acceleration: (N,) second difference, then the low-pass if one was given, unit/s².
        acceleration_raw: (N,) the unfiltered second difference.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    acceleration_raw: np.ndarray


def differentiate(x: np.ndarray, ts: float, lowpass: ChebyshevLowPass | None = None,
                  filter_velocity: bool = False) -> Derivatives:
    """Numerical differentiation of positions ``x`` (N,) sampled every ``ts`` s.

    The acceleration is filtered by ``lowpass`` when given (the thesis's procedure); the
    velocity too when ``filter_velocity``.
    """
    ts = positive("ts", ts, "s")
    x = finite_array("x", x, ndim=1)
    if x.size < 3:
        raise ParameterError(f"differentiation needs at least 3 samples, got {x.size}")
    v = np.gradient(x, ts)
    a_raw = np.empty_like(x)
    a_raw[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / ts**2
    a_raw[0], a_raw[-1] = a_raw[1], a_raw[-2]
    a = lowpass.apply(a_raw, ts) if lowpass is not None else a_raw
    if filter_velocity and lowpass is not None:
        v = lowpass.apply(v, ts)
    return Derivatives(v, a, a_raw)
