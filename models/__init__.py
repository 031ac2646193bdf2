"""Plant models, parameter sets, the rig registry and the errors every layer raises.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from __future__ import annotations

import importlib
from typing import Any

#: name -> module it lives in
_PUBLIC: dict[str, str] = {
    "TwinrigError": "models.errors",
    "ParameterError": "models.errors",
    "InfeasibleError": "models.errors",
    "FileFormatError": "models.errors",
    "RigDescription": "models.rigs",
    "register": "models.rigs",
    "rig": "models.rigs",
    "BeltDriveParams": "models.belt",
    "ArmParams": "models.arm",
    "DualArmParams": "models.arm",
    "GantryParams": "models.gantry",
    "DualGantryParams": "models.gantry",
    "ChebyshevLowPass": "models.signal",
    "differentiate": "models.signal",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    try:
        module = _PUBLIC[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
