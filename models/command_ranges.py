"""Each rig's command range: the position range (lower, upper) every set-point of a joint
must be within, rad or m, one source for the layers above.

The hardware description (:mod:`hw.rigs`: its ``JointLimits``, which the pre-flight check and
the emulator enforce) and the simulator's dm_control/gymnasium action bounds
(:func:`sim.dm_env.rig_limits`) both read these, through the registry's ``command_ranges``
path (:mod:`models.rigs`), so ``sim`` needs nothing from ``hw``:

- belt: ±:data:`BELT_POSITION_RANGE` on the motor (our default, not in the thesis);
- arms: every joint's range of :class:`models.arm.ArmParams`;
- gantries: every axis's travel of :class:`models.gantry.GantryParams`.
"""

from __future__ import annotations

from typing import Any

from models.validate import positive

#: rad: the belt motor's command range, ± (a 2π move and the compensator's lead fit well inside)
BELT_POSITION_RANGE = 100.0

#: joint → (lower, upper), rad or m
Ranges = dict[str, tuple[float, float]]


def belt(position_range: float = BELT_POSITION_RANGE) -> Ranges:
    """``{"belt.motor": (−r, r)}``, rad."""
    r = positive("belt position_range", position_range, "rad")
    return {"belt.motor": (-r, r)}


def arms(params: Any = None) -> Ranges:
    """``A.alpha … B.beta`` → their ranges in ``params`` (default :class:`DualArmParams`), rad."""
    from models.arm import DualArmParams
    p = params if params is not None else DualArmParams()
    return {f"{robot}.{j}": (float(rng[0]), float(rng[1]))
            for robot, arm in (("A", p.a), ("B", p.b))
            for j, rng in (("alpha", arm.alpha_range), ("beta", arm.beta_range))}


def gantry(params: Any = None) -> Ranges:
    """``A.x … B.y`` → their travel in ``params`` (default :class:`DualGantryParams`), m."""
    from models.gantry import DualGantryParams
    p = params if params is not None else DualGantryParams()
    return {f"{robot}.{ax}": (float(rng[0]), float(rng[1]))
            for robot, g in (("A", p.a), ("B", p.b))
            for ax, rng in (("x", g.x_range), ("y", g.y_range))}
