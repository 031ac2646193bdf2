"""The one actuator interface every backend implements (after ros2_control's lifecycle).

Lifecycle::

    UNCONFIGURED --configure()--> INACTIVE --activate(total, prefill)--> ACTIVE
    ACTIVE --write()/read() at the rig's period--> ... --deactivate()--> INACTIVE --close()

- :meth:`Actuators.configure` connects to the rig (or builds the simulator) and checks that
  it is the rig of :attr:`spec` (joints, channels, period).
- :meth:`Actuators.activate` hands over the first set-points (``prefill``, at least one), the
  total number of set-points of the run, and starts the servo loop. A real (or emulated) rig
  must already stand at ``prefill[0]``, within each joint's start tolerance: it is never
  moved there (``twinrig run --approach`` plans that move); the simulator backend is a fresh
  simulated rig per run, at rest on ``prefill[0]``.
- The cyclic part is a buffer ahead of the servo loop: :meth:`write` queues set-points for
  future cycles (at most :meth:`space` more now), :meth:`read` returns the measured samples
  of the cycles completed since the last read, in sample order. A simulator runs the cycles
  in virtual time when read; a real rig (through the network adapter) runs them at its own
  period, so Python's timing jitter never reaches the servo loop.
- :meth:`stop` asks for a controlled stop, :meth:`estop` for an emergency stop;
  :meth:`status` reports the rig's state and, after a stop, the reason.
- :meth:`deactivate` ends the run (a controlled stop first if the rig is still moving).

Sample k's measurement is the state at t_k = k·period, taken after set-point k has been
applied (the simulator's convention: position and velocity at t_k, acceleration the right
limit).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.errors import TwinrigError
from hw.protocol import Reason, RigState
from hw.rigs import RigSpec


class LifecycleError(TwinrigError):
    """A lifecycle method was called in the wrong state (e.g. write before activate)."""


class Lifecycle(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


@dataclass(frozen=True)
class FeedbackBatch:
    """Measured samples ``first .. first + count - 1``.

    Attributes:
        first: sample index of row 0.
        values: (count, n_channels) measured channels in ``spec.channels`` order, rad or m.
        valid: (count, n_channels) whether each reading is a measurement (a laser out of range
            is not).
        velocity, acceleration: (count, n_channels) exact derivatives when the backend has
            them (the simulator), else None (hardware: derived after the run).
        extra: further named per-sample signals (count,) (the simulator's actuator forces).
        state: (count,) the rig state (``RigState`` values) reported with each sample, or None.
    """

    first: int
    values: np.ndarray
    valid: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    state: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int(self.values.shape[0])


@dataclass(frozen=True)
class ActuatorStatus:
    """The rig's state as last known.

    Attributes:
        state: the rig's state machine. reason: why it stopped (NONE while fine).
        text: human-readable detail of the reason. played: samples played so far.
        buffered: set-points the rig has received (contiguous from 0).
    """

    state: RigState
    reason: Reason = Reason.NONE
    text: str = ""
    played: int = 0
    buffered: int = 0

    @property
    def stopped(self) -> bool:
        return self.state in (RigState.STOPPED, RigState.ESTOPPED)


class Actuators(ABC):
    """Named joints at a fixed period with limits; see the module docstring for the lifecycle.

    Subclasses implement the ``_`` hooks; this base class enforces the lifecycle order.
    """

    def __init__(self, spec: RigSpec) -> None:
        self.spec = spec
        self._life = Lifecycle.UNCONFIGURED

    # ------------------------------------------------------------- description
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.spec.joints

    @property
    def channel_names(self) -> tuple[str, ...]:
        return self.spec.channel_names

    @property
    def period(self) -> float:
        return self.spec.period

    @property
    def limits(self):
        return self.spec.limits

    @property
    def lifecycle(self) -> Lifecycle:
        return self._life

    @property
    @abstractmethod
    def capacity(self) -> int:
        """Set-points the rig buffers ahead of its servo loop (known after configure)."""

    @property
    def backend(self) -> str:
        return type(self).__name__

    def link(self) -> dict[str, Any]:
        """What this backend talks to, for the run log's header before anything is sent:
        ``{"peer": a description of the far end, ...}`` plus the backend's own details
        (address, bus, node ids, authentication). JSON-ready."""
        return {"peer": self.backend}

    @property
    def exact_derivatives(self) -> bool:
        """Whether :meth:`read` returns exact velocities and accelerations (a simulator).
        False for a measuring rig: the run derives them from the positions afterwards, with
        the low-pass filter checked before anything moves (:func:`hw.runner.preflight`)."""
        return False

    def timing(self) -> dict[str, float]:
        """The rig's own servo-loop timing as it last reported it (a realtime rig: ticks late
        by more than one period, p99 and worst lateness in s); empty when not applicable."""
        return {}

    def _require(self, *states: Lifecycle, what: str) -> None:
        if self._life not in states:
            raise LifecycleError(f"{what} needs the actuators {' or '.join(s.value for s in states)}, "
                                 f"they are {self._life.value}")

    # ------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        self._require(Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE, what="configure()")
        self._configure()
        self._life = Lifecycle.INACTIVE

    def activate(self, total: int, prefill: np.ndarray, final: np.ndarray | None = None) -> None:
        """Start a run of ``total`` set-points with the first ones ``prefill`` (m, n_joints);
        ``final`` is the run's last set-point (where sensors are aimed; default: the last of
        ``prefill``). Raises :class:`hw.guard.StartMismatch` if the rig does not stand at
        ``prefill[0]``, :class:`hw.limits.LimitViolation` for a set-point beyond a limit."""
        self._require(Lifecycle.INACTIVE, what="activate()")
        prefill = np.asarray(prefill, dtype=float)
        if prefill.ndim != 2 or prefill.shape[1] != self.spec.n_joints or prefill.shape[0] < 1:
            raise LifecycleError(f"activate() needs a prefill of shape (m >= 1, "
                                 f"{self.spec.n_joints}), got {prefill.shape}")
        if not 1 <= prefill.shape[0] <= total:
            raise LifecycleError(f"prefill of {prefill.shape[0]} set-points for a run of {total}")
        final = prefill[-1] if final is None else np.asarray(final, dtype=float).reshape(-1)
        if final.shape != (self.spec.n_joints,):
            raise LifecycleError(f"activate() final set-point must have {self.spec.n_joints} values")
        self._activate(int(total), prefill, final)
        self._life = Lifecycle.ACTIVE

    def write(self, first: int, values: np.ndarray) -> int:
        """Queue set-points ``values`` (m, n_joints) for samples ``first ..``; returns how
        many were accepted (at most :meth:`space`). Raises LimitViolation for a set-point
        beyond a limit (nothing of it is sent)."""
        self._require(Lifecycle.ACTIVE, what="write()")
        values = np.asarray(values, dtype=float)
        if values.ndim != 2 or values.shape[1] != self.spec.n_joints:
            raise LifecycleError(f"write() needs set-points of shape (m, {self.spec.n_joints}), "
                                 f"got {values.shape}")
        return self._write(int(first), values)

    def read(self, timeout: float = 0.0) -> FeedbackBatch | None:
        """New measured samples (in order), waiting up to ``timeout`` s; None if none."""
        self._require(Lifecycle.ACTIVE, what="read()")
        return self._read(float(timeout))

    def space(self) -> int:
        """How many more set-points :meth:`write` accepts now."""
        self._require(Lifecycle.ACTIVE, what="space()")
        return self._space()

    def status(self) -> ActuatorStatus:
        return self._status()

    def stop(self, text: str = "stop requested", reason: Reason = Reason.REQUESTED) -> None:
        """Ask for a controlled stop (decelerate within the limits, then hold)."""
        if self._life == Lifecycle.ACTIVE:
            self._stop(reason, text, emergency=False)

    def estop(self, text: str = "emergency stop") -> None:
        """Emergency stop: hold where the rig is, now."""
        if self._life == Lifecycle.ACTIVE:
            self._stop(Reason.ESTOP, text, emergency=True)

    def deactivate(self) -> ActuatorStatus:
        self._require(Lifecycle.ACTIVE, what="deactivate()")
        try:
            st = self._deactivate()
        finally:
            self._life = Lifecycle.INACTIVE
        return st

    def close(self) -> None:
        """Release everything (sockets); safe to call in any state."""
        if self._life == Lifecycle.ACTIVE:
            try:
                self.stop("closed while active")
                self._deactivate()
            except TwinrigError:
                pass
        self._close()
        self._life = Lifecycle.FINALIZED

    def __enter__(self) -> "Actuators":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------- hooks
    @abstractmethod
    def _configure(self) -> None: ...

    @abstractmethod
    def _activate(self, total: int, prefill: np.ndarray, final: np.ndarray) -> None: ...

    @abstractmethod
    def _write(self, first: int, values: np.ndarray) -> int: ...

    @abstractmethod
    def _read(self, timeout: float) -> FeedbackBatch | None: ...

    @abstractmethod
    def _space(self) -> int: ...

    @abstractmethod
    def _status(self) -> ActuatorStatus: ...

    @abstractmethod
    def _stop(self, reason: Reason, text: str, emergency: bool) -> None: ...

    @abstractmethod
    def _deactivate(self) -> ActuatorStatus: ...

    def _close(self) -> None:  # noqa: B027 - an optional hook: a backend with nothing to release
        pass
