"""The servo loop both the simulator backend and the emulator run: one MuJoCo scene, one
set-point per period, measurements of the rig's channels, and the controlled stop.

:class:`ServoLoop` plays set-points into a :class:`sim.simulator.Simulator` exactly as
:func:`sim.simulator.simulate` does (command k applied, state recorded at t_k, then one period
of whole physics substeps), so a backend built on it reproduces ``simulate`` sample for
sample. With ``measure=True`` (the emulator) channels read like the real rig's sensors
(encoders quantised to whole pulses, the laser only near its aim point); otherwise exactly.

:class:`StopRamp` is the controlled stop: from the commanded velocity of the last two
set-points, decelerate each joint at its acceleration limit to rest, then hold.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hw.rigs import Encoder, LaserSensor, RigSpec
from sim.scene import Scene, check_warnings, load_scene
from sim.simulator import WARNING_CHECK_EVERY, Simulator


class StopRamp:
    """Set-points that bring every joint from velocity v0 to rest at its acceleration limit.

    Args:
        spec: the rig. u_last, u_prev: (n_joints,) the last two set-points played.
    """

    def __init__(self, spec: RigSpec, u_last: np.ndarray, u_prev: np.ndarray | None) -> None:
        self.T = spec.period
        self.a = np.array([lim.acceleration for lim in spec.limits])
        self.lo = np.array([lim.lower for lim in spec.limits])
        self.hi = np.array([lim.upper for lim in spec.limits])
        self.u = np.asarray(u_last, float).copy()
        prev = self.u if u_prev is None else np.asarray(u_prev, float)
        self.v = (self.u - prev) / self.T

    @property
    def done(self) -> bool:
        return bool(np.all(self.v == 0.0))

    def next(self) -> np.ndarray:
        """The next set-point (held once at rest)."""
        dv = self.a * self.T
        shrink = np.minimum(np.abs(self.v), dv)
        self.v = self.v - np.sign(self.v) * shrink
        self.v[np.abs(self.v) < 1e-15] = 0.0
        self.u = np.clip(self.u + self.v * self.T, self.lo, self.hi)
        return self.u.copy()

    @staticmethod
    def max_length(spec: RigSpec) -> int:
        """Longest ramp, samples (from the velocity limit)."""
        return max(int(math.ceil(lim.velocity / (lim.acceleration * spec.period))) + 2
                   for lim in spec.limits)


class ServoLoop:
    """One rig scene stepped at the rig's period.

    Args:
        spec: the rig. scene: compiled scene (default: ``load_scene(spec.scene)``).
        measure: read channels like the real sensors (quantised, limited laser).
    """

    def __init__(self, spec: RigSpec, scene: Scene | None = None, measure: bool = False) -> None:
        self.spec = spec
        self.scene = scene if scene is not None else load_scene(spec.scene)
        self.sim = Simulator(self.scene, spec.period)
        self.measure = measure
        sc = self.scene
        self._act_order = np.array([sc.actuator_index(j) for j in spec.joints], int)
        self._ch_joint = np.array([sc.joint_index(c.joint) for c in spec.channels], int)
        self._qadr = sc.qpos_adr[self._ch_joint]
        self._dadr = sc.dof_adr[self._ch_joint]
        self.aim: np.ndarray | None = None
        self.ticks = 0
        self.ctrl = np.zeros(len(sc.actuator_names))

    def reset(self, u0: np.ndarray, aim: np.ndarray | None = None) -> None:
        """At rest on set-point ``u0`` (n_joints,); sensors aimed at ``aim`` (n_joints,)."""
        self.ctrl[self._act_order] = u0
        self.sim.reset(self.ctrl.copy())
        self.aim = None if aim is None else np.asarray(aim, float)
        self.ticks = 0

    def reset_home(self) -> np.ndarray:
        """At rest in the scene's ``home`` keyframe, holding it; returns the held set-point
        (n_joints,) in ``spec.joints`` order, rad or m."""
        self.sim.reset(None)
        sc = self.scene
        held = np.array([self.sim.data.qpos[sc.qpos_adr[sc.joint_index(j)]]
                         for j in self.spec.joints], float)
        self.reset(held)
        return held

    def set_aim(self, aim: np.ndarray | None) -> None:
        """Aim the limited-range sensors at ``aim`` (n_joints,) without moving anything."""
        self.aim = None if aim is None else np.asarray(aim, float)

    def _read(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.measure:
            return q, np.ones(q.shape, bool)
        vals = np.empty_like(q)
        valid = np.empty(q.shape, bool)
        for i, ch in enumerate(self.spec.channels):
            aim = None
            if isinstance(ch, LaserSensor) and self.aim is not None:
                aim = float(self.aim[self.spec.laser_aim.get(ch.name, 0)])
            vals[i], valid[i] = ch.measure(float(q[i]), aim)
        return vals, valid

    def read_now(self) -> tuple[np.ndarray, np.ndarray]:
        """The channels' readings now, without stepping: (values, valid), (n_channels,)."""
        return self._read(self.sim.data.qpos[self._qadr].copy())

    def tick(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply set-point ``u`` (n_joints,), measure at this instant, advance one period.

        Returns (values, valid, qd, qdd, force): channel readings (n_channels,), their
        validity, the exact velocity and acceleration of the channels' joints, the actuator
        forces (in ``spec.joints`` order).
        """
        d, m = self.sim.data, self.sim.model
        self.ctrl[self._act_order] = u
        d.ctrl[:] = self.ctrl
        mujoco.mj_forward(m, d)
        q = d.qpos[self._qadr].copy()
        qd = d.qvel[self._dadr].copy()
        qdd = d.qacc[self._dadr].copy()
        force = d.actuator_force[self._act_order].copy()
        mujoco.mj_step(m, d, self.sim.substeps)
        self.ticks += 1
        if self.ticks % WARNING_CHECK_EVERY == 0:
            check_warnings(d, f"in scene {self.scene.name!r}")
        vals, valid = self._read(q)
        return vals, valid, qd, qdd, force

    def true_position(self) -> np.ndarray:
        """Exact positions of the channels' joints now, rad or m."""
        return self.sim.data.qpos[self._qadr].copy()

    def encoder_mask(self) -> np.ndarray:
        return np.array([isinstance(c, Encoder) for c in self.spec.channels])


def servo_force_estimate(scene: Scene, actuator: str, u: np.ndarray, q: np.ndarray,
                         qd: np.ndarray) -> np.ndarray:
    """The force a position servo exerts from its command and the measured state, N or N·m.

    For a measured run (no force sensor) this applies the actuator's own law,
    ``gain·u + bias₁·q + bias₂·q̇`` (MuJoCo's position actuator: kp·(u − q) − kv·q̇; the
    belt's eq. 2.6), clamped to the actuator's force range when it has one. It is an
    estimate: q̇ comes from differentiated encoder readings.
    """
    m = scene.model
    a = scene.actuator_index(actuator)
    f = m.actuator_gainprm[a, 0] * u + m.actuator_biasprm[a, 1] * q + m.actuator_biasprm[a, 2] * qd
    if m.actuator_forcelimited[a]:
        lo, hi = m.actuator_forcerange[a]
        f = np.clip(f, lo, hi)
    return np.asarray(f, float)
