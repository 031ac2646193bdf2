"""The twinrig command line, the rigs' CLI glue and the one pipeline.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from __future__ import annotations

import importlib
from typing import Any

#: name -> module it lives in
_PUBLIC: dict[str, str] = {
    "play": "twinrig.pipeline",
    "measure": "twinrig.pipeline",
    "main": "twinrig.cli",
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
