"""Package ``__init__`` exports imported on first use (PEP 562): a package lists its public
names once and importing it stays cheap (``twinrig --help`` imports no rig, no MuJoCo)."""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def exports(package: str, public: Mapping[str, str]
            ) -> tuple[list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for ``package`` whose public names are the keys of
    ``public`` (each mapped to the module it lives in)."""
    names = dict(public)

    def getattr_(name: str) -> Any:
        try:
            module = names[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(module), name)

    def dir_() -> list[str]:
        return sorted(set(vars(importlib.import_module(package))) | set(names))

    return sorted(names), getattr_, dir_
