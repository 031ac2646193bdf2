"""The rigs the CLI knows: each registered in :mod:`models.rigs`, each with its CLI glue — a
module ``twinrig.rigs.<name>`` (its description's ``cli``) that defines ``RIG``, an instance
of a :class:`twinrig.rigs.base.Rig` subclass (the one interface, :class:`RigModule`).

Modules are imported lazily so that a broken or slow rig never slows another one's command.
"""

from __future__ import annotations

import importlib
import importlib.util

from models import rigs as registry
from models.errors import TwinrigError


def available() -> list[str]:
    """Names of the registered rigs whose CLI module exists in this checkout."""
    out = []
    for name in registry.names():
        try:
            if importlib.util.find_spec(registry.rig(name).cli) is not None:
                out.append(name)
        except (ImportError, ValueError):
            continue
    return out


def help_of(name: str) -> str:
    """The rig's one-line help (without importing its module)."""
    return registry.rig(name).help


def compare_of(name: str) -> str:
    """What ``twinrig compare <rig>`` reproduces, or "" (without importing the module)."""
    return registry.rig(name).compare


def load(name: str):
    """The :class:`twinrig.rigs.base.RigModule` of rig ``name``: its module's ``RIG``.

    Raises ParameterError for an unknown rig, TwinrigError when its module cannot be
    imported or defines no ``RIG`` (with the reason, never silently)."""
    from twinrig.rigs.base import RigModule

    desc = registry.rig(name)
    try:
        mod = importlib.import_module(desc.cli)
    except ImportError as e:
        raise TwinrigError(f"rig {name!r}: its CLI module {desc.cli!r} cannot be imported: "
                           f"{e}") from e
    rig = getattr(mod, "RIG", None)
    if not isinstance(rig, RigModule):
        raise TwinrigError(f"rig {name!r}: module {desc.cli!r} defines no RIG (an instance of "
                           f"a twinrig.rigs.base.Rig subclass)")
    return rig
