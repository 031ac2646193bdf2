"""The rigs the CLI knows, each a module with the same small interface.

A rig module ``twinrig.rigs.<name>`` defines:

- ``NAME: str`` (``"belt"``), ``SCENE: str`` (scene file stem in ``scenes/``, e.g.
  ``"belt_drive"``), ``HELP: str`` (one line).
- ``add_plan_arguments(parser: argparse.ArgumentParser) -> None``: the rig's
  ``twinrig plan <rig>`` options, each with a help text that gives its unit and default.
- ``plan_from_args(args: argparse.Namespace) -> Plan``: validate and plan.
- ``settle_time(plan: Plan) -> float``: extra simulated time after the plan ends, s.
- ``run_metrics(plan: Plan, run: Run) -> dict[str, float]``: figures for metrics.json.
- ``record(plan: Plan, run: Run | None, path: Path | None, spawn: bool) -> None``: the
  Rerun recording (a ``.rrd`` file at ``path``, and/or the viewer when ``spawn``).
- ``scenarios() -> list[Scenario]``: the rig's cases for ``twinrig regress``.
- optionally ``add_compare_arguments(parser)`` and ``compare(args) -> int`` for
  ``twinrig compare <rig>``.

Modules are imported lazily so that a broken or slow rig never slows another one's command.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

RIG_MODULES: dict[str, str] = {
    "belt": "twinrig.rigs.belt",
    "arms": "twinrig.rigs.arms",
    "gantry": "twinrig.rigs.gantry",
}

#: One line per rig, for help texts that must not import the (heavy) rig modules.
RIG_HELP: dict[str, str] = {
    "belt": "belt-driven machine (thesis ch. 2): trapezoid + feed-forward compensator",
    "arms": "two Performer-style arms (thesis ch. 3): two-stage cooperative planner vs one arm",
    "gantry": "two XY gantries (thesis ch. 4): minimum-time cooperative planning, thesis vs optimum",
}

#: The rigs with a thesis comparison (``twinrig compare <rig>``) and what it reproduces.
RIG_COMPARE: dict[str, str] = {
    "arms": "Table 3.2: one arm vs the pair, minimum time and equal-time accuracy",
    "gantry": "Table 4.3: single gantry, thesis planner and exact optimum on the S and V",
}


def available() -> list[str]:
    """Names of the rigs whose module exists in this checkout."""
    out = []
    for name, mod in RIG_MODULES.items():
        if importlib.util.find_spec(mod) is not None:
            out.append(name)
    return out


def load(name: str) -> ModuleType:
    """Import the rig module ``name``; raises KeyError for an unknown rig."""
    return importlib.import_module(RIG_MODULES[name])
