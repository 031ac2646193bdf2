"""The rig registry: one record per rig that every layer reads (issue 9).

A rig is one registered thing. Its :class:`RigDescription` says what the lower layers need
to know without importing the upper ones: its name, the scene file (``scenes/<scene>.xml``),
its commanded joints in actuator order with their units, its servo period, the cut-off of the
derivative filter for measured runs, a one-line help text, and where its other parts live as
dotted paths (imported only when wanted, so the layers keep pointing one way):

- ``cli``: the rig's CLI glue (``twinrig.rigs.<name>``: planning options, metrics, recording,
  scenarios — a :class:`twinrig.rigs.base.Rig`);
- ``hw_spec``: a function returning its :class:`hw.rigs.RigSpec` (limits, sensors);
- ``command_ranges``: a function in ``models`` returning each joint's command range
  (:mod:`models.command_ranges`), which ``hw_spec`` and the simulator's action bounds share;
- ``scene_for``: optionally, a function ``plan -> Scene`` when a plan's own parameters must be
  written into the scene (the belt's); otherwise the scene file as it is.

``twinrig``, ``hw``, ``sim`` (the dm_control environments) and the emulator all read
:func:`rig` and :func:`names`; adding a rig is its own files plus one :func:`register` call
(``CONTRIBUTING.md``, "Adding a rig").
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any

from models.errors import ParameterError

#: Units a commanded joint may have.
JOINT_UNITS = ("rad", "m")


@dataclass(frozen=True)
class RigDescription:
    """One rig as every layer sees it.

    Attributes:
        name: the rig's name on the command line and in plan.json (``belt``).
        scene: scene file stem in ``scenes/`` (``belt_drive``).
        joints: commanded joints in actuator order (``belt.motor``), the plan's ``joints``.
        units: each joint's position unit, ``rad`` or ``m`` (same order as ``joints``).
        period: servo / reference period of the rig, s.
        lowpass_hz: cut-off of the Chebyshev low-pass for derivatives of measured runs, Hz.
        help: one line for help texts.
        cli: dotted module path of the rig's CLI glue.
        hw_spec: ``module:function`` returning the rig's ``hw.rigs.RigSpec``.
        command_ranges: ``module:function`` (a module of ``models``) returning
            ``{joint: (lower, upper)}``, rad or m; "" when the rig states none.
        scene_for: ``module:function`` ``plan -> Scene``, or "" for the scene file as it is.
        compare: one line saying what ``twinrig compare <rig>`` reproduces, or "" if none.
    """

    name: str
    scene: str
    joints: tuple[str, ...]
    units: tuple[str, ...]
    period: float
    lowpass_hz: float
    help: str
    cli: str
    hw_spec: str
    scene_for: str = ""
    compare: str = ""
    command_ranges: str = ""

    def __post_init__(self) -> None:
        if not self.name or not self.name.isidentifier():
            raise ParameterError(f"rig name must be an identifier, got {self.name!r}")
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "units", tuple(self.units))
        if not self.joints or len(set(self.joints)) != len(self.joints):
            raise ParameterError(f"rig {self.name!r}: joints must be distinct and at least one, "
                                 f"got {list(self.joints)}")
        if len(self.units) != len(self.joints) or any(u not in JOINT_UNITS for u in self.units):
            raise ParameterError(f"rig {self.name!r}: one unit per joint, each one of "
                                 f"{JOINT_UNITS}, got {list(self.units)}")
        for k in ("period", "lowpass_hz"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"rig {self.name!r}: {k} must be > 0, got {v!r}")
        for k in ("hw_spec", "scene_for", "command_ranges"):
            v = getattr(self, k)
            if v and ":" not in v:
                raise ParameterError(f"rig {self.name!r}: {k} must be 'module:function', "
                                     f"got {v!r}")

    def unit(self, joint: str) -> str:
        """The position unit of ``joint``."""
        try:
            return self.units[self.joints.index(joint)]
        except ValueError:
            raise ParameterError(f"rig {self.name!r} has no joint {joint!r}; joints: "
                                 f"{list(self.joints)}") from None


_REGISTRY: dict[str, RigDescription] = {}


def register(desc: RigDescription, replace: bool = False) -> RigDescription:
    """Add a rig to the registry (a second one of the same name only with ``replace``)."""
    if desc.name in _REGISTRY and not replace and _REGISTRY[desc.name] != desc:
        raise ParameterError(f"rig {desc.name!r} is registered already")
    _REGISTRY[desc.name] = desc
    return desc


def unregister(name: str) -> None:
    """Remove a rig (tests that register one of their own)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """The registered rigs, in registration order."""
    return tuple(_REGISTRY)


def rig(name: str) -> RigDescription:
    """The description of rig ``name``; ParameterError naming the known rigs otherwise."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ParameterError(f"rig must be one of {list(_REGISTRY)}, got {name!r}") from None


def resolve(path: str) -> Any:
    """Import ``module:attribute`` (or ``module`` alone)."""
    mod, _, attr = path.partition(":")
    m = importlib.import_module(mod)
    return getattr(m, attr) if attr else m


# ---------------------------------------------------------------------- the thesis's rigs
register(RigDescription(
    name="belt", scene="belt_drive", joints=("belt.motor",), units=("rad",), period=125e-6,
    lowpass_hz=100.0,
    help="belt-driven machine (thesis ch. 2): trapezoid + feed-forward compensator",
    cli="twinrig.rigs.belt", hw_spec="hw.rigs:belt_rig",
    command_ranges="models.command_ranges:belt",
    scene_for="sim.belt_scene:scene_for_plan"))
register(RigDescription(
    name="arms", scene="dual_arm", joints=("A.alpha", "A.beta", "B.alpha", "B.beta"),
    units=("rad",) * 4, period=2e-3, lowpass_hz=20.0,
    help="two Performer-style arms (thesis ch. 3): two-stage cooperative planner vs one arm",
    cli="twinrig.rigs.arms", hw_spec="hw.rigs:arms_rig",
    command_ranges="models.command_ranges:arms",
    compare="Table 3.2: one arm vs the pair, minimum time and equal-time accuracy"))
register(RigDescription(
    name="gantry", scene="dual_gantry", joints=("A.x", "A.y", "B.x", "B.y"), units=("m",) * 4,
    period=2e-3, lowpass_hz=20.0,
    help="two XY gantries (thesis ch. 4): minimum-time cooperative planning, thesis vs optimum",
    cli="twinrig.rigs.gantry", hw_spec="hw.rigs:gantry_rig",
    command_ranges="models.command_ranges:gantry",
    compare="Table 4.3: single gantry, thesis planner and exact optimum on the S and V"))
