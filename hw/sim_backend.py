"""The MuJoCo simulator behind the actuator interface.

:class:`SimActuators` runs the cycles in virtual time: :meth:`read` plays every queued
set-point (at most ``capacity`` per call) through :class:`hw.servo.ServoLoop` and returns
their exact measurements (positions, velocities, accelerations and actuator forces), so a
plan run through it gives the same samples as :func:`sim.simulator.simulate`.
A controlled stop plays the :class:`hw.servo.StopRamp` to rest (its samples are not
reported); an emergency stop just stops. Every set-point passes the rig-side
:class:`hw.guard.SetpointGuard` (range, velocity, acceleration, from rest on the first one),
as on a rig. The simulated rig is a fresh one per run, at rest on the plan's first set-point
(as ``twinrig sim``), so it has no "where it stands" of its own and no latch to reset.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hw.actuators import ActuatorStatus, Actuators, FeedbackBatch, LifecycleError
from hw.guard import SetpointGuard
from hw.protocol import Reason, RigState
from hw.rigs import RigSpec
from hw.servo import ServoLoop, StopRamp
from models.validate import positive_int
from sim.scene import Scene, SimulationError


class SimActuators(Actuators):
    """The simulator as an :class:`Actuators`.

    Args:
        spec: the rig. scene: an already compiled scene (default: load ``spec.scene``).
        capacity: set-points buffered ahead (and played per :meth:`read`).
    """

    def __init__(self, spec: RigSpec, scene: Scene | None = None, capacity: int = 4096) -> None:
        super().__init__(spec)
        self._scene = scene
        self._capacity = positive_int("capacity", capacity)
        self._loop: ServoLoop | None = None
        self._reset_run()

    def _reset_run(self) -> None:
        self._buf: list[np.ndarray] = []
        self._played = 0
        self._total = 0
        self._state = RigState.IDLE
        self._reason, self._text = Reason.NONE, ""

    @property
    def capacity(self) -> int:
        return self._capacity

    @property
    def backend(self) -> str:
        return "sim"

    @property
    def exact_derivatives(self) -> bool:
        return True

    def link(self) -> dict[str, Any]:
        """The simulated rig: its scene (run log header)."""
        scene = self._scene.name if self._scene is not None else self.spec.scene
        return {"peer": f"the MuJoCo simulator, scene {scene}", "scene": str(scene)}

    def _configure(self) -> None:
        if self._loop is None:
            self._loop = ServoLoop(self.spec, self._scene, measure=False)
        self._state = RigState.READY

    def _servo(self) -> ServoLoop:
        """The servo loop, which :meth:`_configure` made (every later step needs it)."""
        loop = self._loop
        assert loop is not None, "the simulated rig was not configured"
        return loop

    def _activate(self, total: int, prefill: np.ndarray, final: np.ndarray) -> None:
        self._reset_run()
        self._total = total
        self._guard = SetpointGuard(self.spec, prefill[0])
        self._state = RigState.RUNNING
        self._servo().reset(prefill[0])
        self._write(0, prefill)

    def _space(self) -> int:
        if self._state != RigState.RUNNING:
            return 0
        return max(0, min(self._capacity - (len(self._buf) - self._played),
                          self._total - len(self._buf)))

    def _write(self, first: int, values: np.ndarray) -> int:
        if first != len(self._buf):
            raise LifecycleError(f"write() must continue at sample {len(self._buf)}, got {first}")
        n = min(values.shape[0], self._space()) if self._state == RigState.RUNNING else 0
        self._guard.check(first, values[:n], last=self._total - 1)
        self._buf.extend(np.array(values[:n], float))
        return n

    def _read(self, timeout: float) -> FeedbackBatch | None:
        if self._state != RigState.RUNNING:
            return None
        n = len(self._buf) - self._played
        if n <= 0:
            return None
        nc = self.spec.n_channels
        vals, valid = np.empty((n, nc)), np.empty((n, nc), bool)
        qd, qdd = np.empty((n, nc)), np.empty((n, nc))
        force = np.empty((n, self.spec.n_joints))
        first = self._played
        loop = self._servo()
        try:
            for i in range(n):
                vals[i], valid[i], qd[i], qdd[i], force[i] = loop.tick(self._buf[first + i])
        except SimulationError as e:
            self._state, self._reason, self._text = RigState.STOPPED, Reason.INTERNAL, str(e)
            return None
        self._played += n
        if self._played >= self._total:
            self._state = RigState.DONE
        extra = {f"{j}.force": force[:, i] for i, j in enumerate(self.spec.joints)}
        return FeedbackBatch(first, vals, valid, qd, qdd, extra)

    def _status(self) -> ActuatorStatus:
        return ActuatorStatus(self._state, self._reason, self._text, self._played, len(self._buf))

    def _stop(self, reason: Reason, text: str, emergency: bool) -> None:
        if self._state not in (RigState.RUNNING, RigState.READY):
            return
        if not emergency and self._played > 0:
            buf = self._buf
            ramp = StopRamp(self.spec, buf[self._played - 1],
                            buf[self._played - 2] if self._played > 1 else None)
            loop = self._servo()
            for _ in range(StopRamp.max_length(self.spec)):
                loop.tick(ramp.next())
                if ramp.done:
                    break
        self._state = RigState.ESTOPPED if emergency else RigState.STOPPED
        self._reason, self._text = reason, text

    def _deactivate(self) -> ActuatorStatus:
        st = self._status()
        if self._state == RigState.RUNNING:
            self._stop(Reason.REQUESTED, "deactivated while running", emergency=False)
            st = self._status()
        return st
