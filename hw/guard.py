"""The rig side's own protection, shared by every backend that plays set-points into a rig.

A drive protects itself whatever its supervisor sends; these are the rules, independent of
the transport (the UDP emulator uses them; a CiA 402 drive emulation would too):

- :func:`check_start`: where the rig stands before anything moves. A run starts only when
  every joint's measured position is within its ``start_tolerance`` of the first set-point.
- :class:`SetpointGuard`: limits on every set-point before it is played, as a stream:
  position range, velocity (first difference at the period) and acceleration (second
  difference at the period), across batch boundaries, from the set-point the rig holds at
  rest when the run starts, and to rest at the last one.
- :class:`Latch`: after an emergency stop or a fault while moving, the rig refuses every run
  until an explicit reset that names what was latched.
- :class:`Lateness`: (realtime) how late each servo tick was played, in constant memory.
- :class:`TokenBucket`: a per-peer datagram rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hw.limits import REL_TOL, LimitViolation, _range_violation
from hw.rigs import Encoder, RigSpec
from models.errors import ParameterError
from models.validate import positive


class StartMismatch(LimitViolation):
    """The plan does not start where the rig stands (nothing moved)."""

    def __init__(self, joint: str, stands: float, starts: float, tolerance: float, what: str,
                 unit: str) -> None:
        super().__init__(joint, 0, "start_position", starts, tolerance, what=what, unit=unit)
        self.stands = stands
        prefix = {"plan": "plan refused", "emulator": "emulator refused the run"}.get(what, what)
        if not math.isfinite(stands):
            msg = (f"{prefix}: joint {joint!r}: the rig does not report where it stands, so "
                   f"no run may start")
        else:
            msg = (f"{prefix}: joint {joint!r} stands at {stands:.6g} {unit}, the plan starts "
                   f"at {starts:.6g} {unit}: {abs(starts - stands):.6g} {unit} apart, more "
                   f"than its start tolerance {tolerance:.6g} {unit} (`twinrig run --approach` "
                   f"moves it to the plan's start first)")
        Exception.__init__(self, msg)
        self.rule = f"|first set-point − position| must be <= {tolerance:.6g} {unit}"


def encoder_channels(spec: RigSpec) -> list[int]:
    """For each commanded joint, the index of the channel of its encoder."""
    idx = []
    for j in spec.joints:
        hit = [i for i, c in enumerate(spec.channels) if isinstance(c, Encoder) and c.joint == j]
        if not hit:
            raise ParameterError(f"rig {spec.name!r} has no encoder on joint {j!r}")
        idx.append(hit[0])
    return idx


def check_start(spec: RigSpec, measured: np.ndarray, valid: np.ndarray, u0: np.ndarray,
                what: str = "plan") -> None:
    """Refuse (:class:`StartMismatch`) a run whose first set-point ``u0`` (n_joints,) is
    farther than a joint's ``start_tolerance`` from where its encoder says it stands
    (``measured``, ``valid``: (n_channels,))."""
    for j, ch in enumerate(encoder_channels(spec)):
        lim = spec.limits[j]
        q, u = float(measured[ch]), float(u0[j])
        if not valid[ch] or not math.isfinite(q):
            raise StartMismatch(lim.name, math.nan, u, lim.start_tolerance, what, lim.unit)
        if not abs(u - q) <= lim.start_tolerance:
            raise StartMismatch(lim.name, q, u, lim.start_tolerance, what, lim.unit)


class SetpointGuard:
    """Limits on a stream of set-points, checked before each is played.

    Args:
        spec: the rig. held: (n_joints,) the set-point the rig holds at rest when the stream
            starts (sample −1 and −2 are taken to equal it). what: how a refusal is introduced
            (``set-point``, ``emulator``).

    :meth:`check` takes set-points in order, in batches of any size; a refusal raises
    :class:`LimitViolation` naming the joint, the sample, the value, the limit and the rule,
    and accepts nothing of the batch from that sample on (the guard's state stays at the
    last accepted set-point). The rule for sample k: position within range;
    |u[k] − u[k−1]|/T ≤ v_max; |u[k] − 2u[k−1] + u[k−2]|/T² ≤ a_max; and at the last sample
    of the run (``last`` = its index), holding there: |u[k] − u[k−1]|/T² ≤ a_max.
    """

    def __init__(self, spec: RigSpec, held: np.ndarray, what: str = "set-point") -> None:
        self.spec, self.what = spec, what
        self.T = spec.period
        self.lo = np.array([lim.lower for lim in spec.limits])
        self.hi = np.array([lim.upper for lim in spec.limits])
        self.v = np.array([lim.velocity for lim in spec.limits]) * (1 + REL_TOL)
        self.a = np.array([lim.acceleration for lim in spec.limits]) * (1 + REL_TOL)
        h = np.asarray(held, dtype=float).reshape(-1)
        if h.shape != (spec.n_joints,) or not np.all(np.isfinite(h)):
            raise ParameterError(f"held set-point must be {spec.n_joints} finite values, got {h}")
        self._p2, self._p1 = h.copy(), h.copy()
        self.next_index = 0

    @property
    def last_accepted(self) -> np.ndarray:
        return self._p1.copy()

    def _slack(self, x: np.ndarray) -> np.ndarray:
        # float rounding of second differences of positions of magnitude |x|
        return 8 * np.finfo(float).eps * (np.abs(x) + 1.0) / self.T**2

    def check(self, first: int, values: np.ndarray, last: int | None = None) -> None:
        values = np.asarray(values, dtype=float)
        if first != self.next_index:
            raise ParameterError(f"set-points must be checked in order: expected sample "
                                 f"{self.next_index}, got {first}")
        n = values.shape[0]
        if n == 0:
            return
        x = np.vstack([self._p2, self._p1, values])
        v = np.diff(x, axis=0)[1:] / self.T                     # (n, nj): v at each new sample
        a = np.diff(x, 2, axis=0) / self.T**2                   # (n, nj)
        bad_rng = ~((values >= self.lo) & (values <= self.hi))   # NaN fails
        bad_v = np.abs(v) > self.v
        bad_a = np.abs(a) > self.a + self._slack(values)
        bad_hold = np.zeros_like(bad_v)
        if last is not None and first <= last < first + n:
            i = last - first
            bad_hold[i] = np.abs(v[i]) / self.T > self.a + self._slack(values[i])
        bad = bad_rng | bad_v | bad_a | bad_hold
        if bad.any():
            i, j = (int(k) for k in np.argwhere(bad)[0])
            k = first + i
            lim = self.spec.limits[j]
            if i > 0:
                self._accept(values[:i], first)
            if bad_rng[i, j]:
                raise _range_violation(lim, k, float(values[i, j]), self.what, self.T)
            if bad_v[i, j]:
                raise LimitViolation(
                    lim.name, k, "velocity", float(v[i, j]), lim.velocity, what=self.what,
                    ts=self.T, unit=lim.unit,
                    rule=f"|velocity| (step from the previous set-point{' — the held one' if k == 0 else ''} "
                         f"over T = {self.T:g} s) must be <= {lim.velocity:.6g} {lim.unit}/s")
            if bad_a[i, j]:
                raise LimitViolation(
                    lim.name, k, "acceleration", float(a[i, j]), lim.acceleration,
                    what=self.what, ts=self.T, unit=lim.unit,
                    rule=f"|acceleration| (second difference (u[k] − 2u[k−1] + u[k−2])/T²"
                         f"{', from rest on the held set-point' if k < 2 else ''}) must be <= "
                         f"{lim.acceleration:.6g} {lim.unit}/s²")
            raise self._hold_violation(k, j, float(v[i, j]))
        self._accept(values, first)

    def check_hold(self) -> None:
        """The last set-point accepted is the run's last (its total became known after it
        was checked): holding there must be within the acceleration limit."""
        v = (self._p1 - self._p2) / self.T
        bad = np.flatnonzero(np.abs(v) / self.T > self.a + self._slack(self._p1))
        if bad.size:
            j = int(bad[0])
            raise self._hold_violation(self.next_index - 1, j, float(v[j]))

    def _hold_violation(self, k: int, j: int, v: float) -> LimitViolation:
        lim = self.spec.limits[j]
        return LimitViolation(
            lim.name, k, "acceleration", v / self.T, lim.acceleration, what=self.what,
            ts=self.T, unit=lim.unit,
            rule=f"holding the last set-point must be possible: |u[k] − u[k−1]|/T² must be "
                 f"<= {lim.acceleration:.6g} {lim.unit}/s²")

    def _accept(self, values: np.ndarray, first: int) -> None:
        if values.shape[0] >= 2:
            self._p2, self._p1 = values[-2].copy(), values[-1].copy()
        else:
            self._p2, self._p1 = self._p1, values[-1].copy()
        self.next_index = first + values.shape[0]


class Latch:
    """A latched fault: once tripped, only :meth:`reset` clears it."""

    def __init__(self) -> None:
        self.reason: int = 0
        self.text: str = ""
        self.trips = 0

    @property
    def latched(self) -> bool:
        return self.reason != 0

    def trip(self, reason: int, text: str) -> None:
        if not self.latched:
            self.reason, self.text = int(reason), text
            self.trips += 1

    def reset(self) -> tuple[int, str]:
        """Clear it; returns what was latched."""
        was = (self.reason, self.text)
        self.reason, self.text = 0, ""
        return was


#: The units of the lab runs' timing metrics (``twinrig.commands_hw.timing_metrics``, from a
#: :class:`Lateness` of the rig's ticks).
TIMING_UNITS = {"rig_ticks": "ticks", "rig_late_ticks": "ticks", "rig_late_p99_s": "s",
                "rig_late_worst_s": "s"}


class Lateness:
    """Servo-tick lateness in constant memory: a histogram of 10 µs bins up to 1 s
    (later ticks count in the last bin; the worst is kept exactly).

    ``add(late_s)`` records how late one tick was played (s, ≥ 0); ``late_ticks`` counts
    those later than one ``period``."""

    BINS = 100_000
    BIN = 1e-5

    def __init__(self, period: float) -> None:
        self.period = period
        self._hist = np.zeros(self.BINS + 1, np.int64)
        self.count = 0
        self.late_ticks = 0
        self.worst = 0.0

    def add(self, late: float) -> None:
        late = max(0.0, late)
        self._hist[min(self.BINS, int(late / self.BIN))] += 1
        self.count += 1
        if late > self.period:
            self.late_ticks += 1
        if late > self.worst:
            self.worst = late

    def quantile(self, q: float) -> float:
        """Lateness quantile, s (0 when nothing was recorded)."""
        if self.count == 0:
            return 0.0
        c = np.cumsum(self._hist)
        return min(float(np.searchsorted(c, q * self.count)) * self.BIN, self.worst)

    def as_dict(self) -> dict[str, float]:
        return {"ticks": self.count, "late_ticks": self.late_ticks,
                "late_p99_s": self.quantile(0.99), "late_worst_s": self.worst}


@dataclass
class TokenBucket:
    """``rate`` datagrams per second with bursts of ``burst``; :meth:`take` is False when
    over budget (the datagram is dropped unread)."""

    rate: float
    burst: float
    tokens: float = -1.0
    t: float = 0.0

    def __post_init__(self) -> None:
        self.rate = positive("rate", self.rate, "1/s")
        self.burst = positive("burst", self.burst)
        if self.tokens < 0:
            self.tokens = self.burst

    def take(self, now: float) -> bool:
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False
