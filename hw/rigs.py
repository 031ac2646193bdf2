"""Rig descriptions for the hardware layer: joints, period, limits and sensors of each rig.

A :class:`RigSpec` is everything the actuator interface, the pre-flight check, the network
protocol and the emulator need to know about a rig, so the code above it is rig-agnostic:

- ``joints``: the commanded joints in actuator order (the plan's ``joints``), each with its
  :class:`JointLimits` (position range, velocity, acceleration, following error).
- ``channels``: what the rig measures, in stream order: one :class:`Encoder` per actuated
  joint, plus extra sensors (the belt machine's :class:`LaserSensor` on the load).
- ``period``: the servo/reference period, s (belt 125 µs, arms and gantries 2 ms).

Readings and defaults not in the thesis (stated, all parameters):

- Belt: one motor encoder of 8192 pulse/rev at gear 1 (Table C.1's encoder; the belt is 1:1);
  the laser sensor (sec. 2.1.2, 2.5) sees the load only within ±0.05 rad of the target (about
  ±2 mm at a 40 mm pulley) with a resolution of 1e-5 rad. Command limits: ±100 rad,
  100 rad/s, 2e4 rad/s² (the compensated command of a 24 rad/s, 4314 rad/s² trapezoid peaks
  near 75 rad/s and 8.4e3 rad/s²: the compensator leads), following error 5 rad (the
  compensated command leads the motor by about 2 rad), start tolerance 0.01 rad (13 pulses).
- Arms: encoders 8192 pulse/rev through gear 160 on joints 2 and 3 of both robots
  (Table C.1, MK3; the MK2's gears are not given and default to the same); joint ranges
  from :class:`models.arm.ArmParams`; velocity 2 rad/s, acceleration 5 rad/s² (servo
  capability, our default, well above the planners' 0.3 rad/s² knot-level limit and the
  ±3f sample-level peaks of the quartic), following error 0.2 rad, start tolerance 0.005 rad.
- Gantries: a rotary encoder of 8192 pulse/rev on a ball screw of 10 mm lead per axis
  (819 200 pulse/m); axis ranges from :class:`models.gantry.GantryParams`; velocity
  0.5 m/s, acceleration 10 m/s², following error 0.02 m, start tolerance 1 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from models import command_ranges
from models import rigs as registry
from models.errors import ParameterError
from models.validate import as_float, positive

def rig_names() -> tuple[str, ...]:
    """The registered rigs (:mod:`models.rigs`)."""
    return registry.names()

#: Table C.1: shaft encoder resolution, pulse/rev.
ENCODER_PULSES_PER_REV = 8192


@dataclass(frozen=True)
class JointLimits:
    """Limits of one commanded joint (rad or m; per second and per second squared).

    Attributes:
        name: joint name (``belt.motor``, ``A.alpha``, ``B.x``).
        lower, upper: position range.
        velocity: largest |velocity| of the command (and of the measured joint, with the
            emulator's margin), unit/s.
        acceleration: largest |acceleration| of the command, unit/s².
        following_error: largest |measured − commanded| position during a run.
        unit: the joint's position unit, ``rad`` (revolute) or ``m`` (prismatic); limit
            messages name it.
        start_tolerance: largest |measured position − first set-point| at which a run may
            start (both the rig and the adapter refuse beyond it; ``twinrig run --approach``
            moves the rig to the plan's start first).
    """

    name: str
    lower: float
    upper: float
    velocity: float
    acceleration: float
    following_error: float
    unit: str = "rad"
    start_tolerance: float = 0.01

    def __post_init__(self) -> None:
        if self.unit not in ("rad", "m"):
            raise ParameterError(f"{self.name}.unit must be 'rad' or 'm', got {self.unit!r}")
        u = self.unit
        for k in ("lower", "upper"):
            object.__setattr__(self, k, as_float(f"{self.name}.{k}", getattr(self, k), u))
        if not self.lower < self.upper:
            raise ParameterError(f"{self.name}: lower limit {self.lower:g} {u} must be < upper "
                                 f"limit {self.upper:g} {u}")
        for k, unit in (("velocity", f"{u}/s"), ("acceleration", f"{u}/s²"),
                        ("following_error", u), ("start_tolerance", u)):
            object.__setattr__(self, k, positive(f"{self.name}.{k}", getattr(self, k), unit))


@dataclass(frozen=True)
class Encoder:
    """A position encoder on joint ``joint``: reads round(q·counts_per_unit) pulses.

    Attributes:
        name: channel name (equals the joint name).
        joint: the scene joint it reads.
        counts_per_unit: conversion factor CF, pulse/rad or pulse/m.  # eq. C.1
    """

    name: str
    joint: str
    counts_per_unit: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "counts_per_unit",
                           positive(f"{self.name}.counts_per_unit", self.counts_per_unit,
                                    "pulse/unit"))

    @property
    def resolution(self) -> float:
        """One pulse, rad or m."""
        return 1.0 / self.counts_per_unit

    def measure(self, q: float, aim: float | None = None) -> tuple[float, bool]:
        """(reading, valid): the position rounded to whole pulses; always valid."""
        return round(q * self.counts_per_unit) / self.counts_per_unit, True


@dataclass(frozen=True)
class LaserSensor:
    """A laser displacement sensor with a limited range around the target (sec. 2.5).

    Attributes:
        name: channel name (``belt.load``). joint: the scene joint it sees.
        half_range: it sees the joint within ±half_range of the aim point, rad.
        resolution: reading quantum, rad.
    """

    name: str
    joint: str
    half_range: float = 0.05
    resolution: float = 1e-5

    def __post_init__(self) -> None:
        object.__setattr__(self, "half_range", positive(f"{self.name}.half_range",
                                                        self.half_range, "rad"))
        object.__setattr__(self, "resolution", positive(f"{self.name}.resolution",
                                                        self.resolution, "rad"))

    def measure(self, q: float, aim: float | None = None) -> tuple[float, bool]:
        """(reading, valid): valid only within ±half_range of ``aim`` (0 when invalid)."""
        if aim is None or abs(q - aim) > self.half_range:
            return 0.0, False
        return aim + round((q - aim) / self.resolution) * self.resolution, True


Channel = Encoder | LaserSensor


@dataclass(frozen=True)
class RigSpec:
    """One rig as the hardware layer sees it.

    Attributes:
        name: ``belt``, ``arms`` or ``gantry``. scene: scene stem in ``scenes/``.
        period: servo/reference period, s.
        limits: per commanded joint, in actuator order.
        channels: measured channels, in stream order (encoders first, one per joint).
        laser_aim: for each laser channel, the index of the commanded joint whose final
            set-point is the laser's aim point (the sensor is placed at the target).
        lowpass_hz: cut-off of the Chebyshev low-pass for derived accelerations, Hz
            (thesis: 100 for the belt, 20 for the arms; 20 for the gantries, our default).
    """

    name: str
    scene: str
    period: float
    limits: tuple[JointLimits, ...]
    channels: tuple[Channel, ...]
    laser_aim: dict[str, int] = field(default_factory=dict)
    lowpass_hz: float = 20.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "period", positive("period", self.period, "s"))
        object.__setattr__(self, "limits", tuple(self.limits))
        object.__setattr__(self, "channels", tuple(self.channels))
        if not self.limits:
            raise ParameterError(f"rig {self.name!r} needs at least one joint")
        names = [c.name for c in self.channels]
        if len(set(names)) != len(names):
            raise ParameterError(f"rig {self.name!r}: duplicate channel names {names}")

    @property
    def joints(self) -> tuple[str, ...]:
        """Commanded joint names in actuator order."""
        return tuple(lim.name for lim in self.limits)

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    @property
    def n_joints(self) -> int:
        return len(self.limits)

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    def limit(self, joint: str) -> JointLimits:
        for lim in self.limits:
            if lim.name == joint:
                return lim
        raise ParameterError(f"rig {self.name!r} has no joint {joint!r}; joints: {list(self.joints)}")

    def encoder(self, joint: str) -> Encoder:
        for c in self.channels:
            if isinstance(c, Encoder) and c.joint == joint:
                return c
        raise ParameterError(f"rig {self.name!r} has no encoder on joint {joint!r}")

    def with_period(self, period: float) -> "RigSpec":
        return replace(self, period=period)

    def as_dict(self) -> dict[str, Any]:
        return {"rig": self.name, "scene": self.scene, "period": self.period,
                "joints": list(self.joints), "channels": list(self.channel_names),
                "limits": {lim.name: {"lower": lim.lower, "upper": lim.upper,
                                      "velocity": lim.velocity,
                                      "acceleration": lim.acceleration,
                                      "following_error": lim.following_error,
                                      "start_tolerance": lim.start_tolerance,
                                      "unit": lim.unit}
                           for lim in self.limits},
                "resolution": {c.name: c.resolution for c in self.channels}}


def rotary_counts_per_rad(pulses_per_rev: float = ENCODER_PULSES_PER_REV,
                          gear: float = 1.0) -> float:
    """CF = N·N_i/(2π), pulse/rad.  # eq. C.1"""
    return positive("pulses_per_rev", pulses_per_rev, "pulse/rev") * positive("gear", gear) / (2 * math.pi)


def screw_counts_per_m(pulses_per_rev: float = ENCODER_PULSES_PER_REV, lead: float = 0.01) -> float:
    """Counts per metre of a rotary encoder on a ball screw of ``lead`` m/rev."""
    return positive("pulses_per_rev", pulses_per_rev, "pulse/rev") / positive("lead", lead, "m/rev")


def belt_rig(period: float = registry.rig("belt").period,
             position_range: float = command_ranges.BELT_POSITION_RANGE,
             velocity: float = 100.0, acceleration: float = 2e4, following_error: float = 5.0,
             laser_half_range: float = 0.05, laser_resolution: float = 1e-5,
             start_tolerance: float = 0.01) -> RigSpec:
    """The belt-driven machine (ch. 2); defaults in the module docstring."""
    lo, hi = command_ranges.belt(position_range)["belt.motor"]
    lim = JointLimits("belt.motor", lo, hi, velocity, acceleration, following_error,
                      start_tolerance=start_tolerance)
    d = registry.rig("belt")
    return RigSpec(d.name, d.scene, period, (lim,),
                   (Encoder("belt.motor", "belt.motor", rotary_counts_per_rad()),
                    LaserSensor("belt.load", "belt.load", laser_half_range, laser_resolution)),
                   laser_aim={"belt.load": 0}, lowpass_hz=d.lowpass_hz)


def arms_rig(period: float = registry.rig("arms").period, velocity: float = 2.0, acceleration: float = 5.0,
             following_error: float = 0.2, params: Any = None,
             start_tolerance: float = 0.005) -> RigSpec:
    """The two Performer arms (ch. 3); joint ranges and encoders from ``models.arm``."""
    from models.arm import DualArmParams
    p = params if params is not None else DualArmParams()
    ranges = command_ranges.arms(p)
    limits, chans = [], []
    for robot, arm in (("A", p.a), ("B", p.b)):
        cf = arm.counts_per_rad
        for i, j in enumerate(("alpha", "beta")):
            name = f"{robot}.{j}"
            rng = ranges[name]
            limits.append(JointLimits(name, rng[0], rng[1], velocity, acceleration, following_error,
                                      start_tolerance=start_tolerance))
            chans.append(Encoder(name, name, cf[i]))
    d = registry.rig("arms")
    return RigSpec(d.name, d.scene, period, tuple(limits), tuple(chans), lowpass_hz=d.lowpass_hz)


def gantry_rig(period: float = registry.rig("gantry").period, velocity: float = 0.5,
               acceleration: float = 10.0, following_error: float = 0.02, screw_lead: float = 0.01,
               params: Any = None, start_tolerance: float = 0.001) -> RigSpec:
    """The two XY gantries (ch. 4); axis ranges from ``models.gantry``."""
    from models.gantry import DualGantryParams
    p = params if params is not None else DualGantryParams()
    cf = screw_counts_per_m(lead=screw_lead)
    ranges = command_ranges.gantry(p)
    limits, chans = [], []
    for robot in ("A", "B"):
        for ax in ("x", "y"):
            name = f"{robot}.{ax}"
            rng = ranges[name]
            limits.append(JointLimits(name, rng[0], rng[1], velocity, acceleration, following_error,
                                      unit="m", start_tolerance=start_tolerance))
            chans.append(Encoder(name, name, cf))
    d = registry.rig("gantry")
    return RigSpec(d.name, d.scene, period, tuple(limits), tuple(chans), lowpass_hz=d.lowpass_hz)


def rig_spec(name: str, **overrides: Any) -> RigSpec:
    """The :class:`RigSpec` of registered rig ``name`` (its ``hw_spec`` maker, with
    ``overrides`` as keyword arguments); ParameterError naming the known rigs otherwise."""
    desc = registry.rig(name)
    spec = registry.resolve(desc.hw_spec)(**overrides)
    if spec.joints != desc.joints or spec.scene != desc.scene:
        raise ParameterError(f"rig {name!r}: its hw spec (joints {list(spec.joints)}, scene "
                             f"{spec.scene!r}) does not match its registration (joints "
                             f"{list(desc.joints)}, scene {desc.scene!r})")
    return spec


def quantum(spec: RigSpec) -> np.ndarray:
    """(n_channels,) reading quantum of every channel, rad or m."""
    return np.array([c.resolution for c in spec.channels])


#: CANopen node id of each joint's CiA 402 drive (``twinrig run --backend canopen://...``;
#: ``--node-ids JOINT=ID,...`` overrides). A rig not listed numbers its joints 1, 2, ...
CANOPEN_NODE_IDS: dict[str, dict[str, int]] = {
    "belt": {"belt.motor": 1},
    "arms": {"A.alpha": 1, "A.beta": 2, "B.alpha": 3, "B.beta": 4},
    "gantry": {"A.x": 1, "A.y": 2, "B.x": 3, "B.y": 4},
}


def canopen_node_ids(spec: RigSpec) -> dict[str, int]:
    """Joint → CANopen node id of ``spec``'s drives (:data:`CANOPEN_NODE_IDS`)."""
    table = CANOPEN_NODE_IDS.get(spec.name, {})
    return {j: table.get(j, i + 1) for i, j in enumerate(spec.joints)}
