"""The thesis's planners and ours: specifications in, a Plan out (``planners.api``).

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from __future__ import annotations

import importlib
from typing import Any

#: name -> module it lives in
_PUBLIC: dict[str, str] = {
    "Plan": "planners.plan",
    "PlanResult": "planners.api",
    "ProgressReport": "planners.api",
    "PlannerInfo": "planners.api",
    "planner": "planners.api",
    "planners": "planners.api",
    "planner_names": "planners.api",
    "BeltMoveSpec": "planners.belt",
    "TwoStageSpec": "planners.two_stage",
    "SingleArmSpec": "planners.arm_single",
    "Locus": "planners.locus",
    "s_locus": "planners.locus",
    "v_locus": "planners.locus",
    "csv_locus": "planners.locus",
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
