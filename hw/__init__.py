"""The actuator interface and its backends: the simulator, and a rig over the UDP protocol.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from __future__ import annotations

import importlib
from typing import Any

#: name -> module it lives in
_PUBLIC: dict[str, str] = {
    "Actuators": "hw.actuators",
    "SimActuators": "hw.sim_backend",
    "UdpActuators": "hw.adapter",
    "AdapterOptions": "hw.adapter",
    "Emulator": "hw.emulator",
    "EmulatorOptions": "hw.emulator",
    "RigSpec": "hw.rigs",
    "JointLimits": "hw.rigs",
    "rig_spec": "hw.rigs",
    "run_plan": "hw.runner",
    "RunOptions": "hw.runner",
    "RunStopped": "hw.runner",
    "plan_approach": "hw.approach",
    "load_key": "hw.protocol",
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
