"""The one interface of a rig's CLI glue: :class:`RigModule` (what the commands call) and
:class:`Rig` (a base class supplying every optional part), so nothing probes with
``hasattr``.

A rig's module ``twinrig.rigs.<name>`` (named in its :class:`models.rigs.RigDescription`)
defines a subclass of :class:`Rig` and an instance of it called ``RIG``. What it must
provide: ``add_plan_arguments``, ``plan_from_args``, ``run_metrics``, ``record`` and
``scenarios``. What it may provide (the defaults here): ``summary`` (lines printed after
``twinrig plan``), ``settle_time`` (0 s), ``scene_for`` (the registered scene,
:func:`sim.scene.scene_for_plan`), ``run_signals`` (the plan's information columns held after
its end, docs/readings.md §3) and a thesis comparison (``has_compare``, ``add_compare_arguments``,
``compare``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from models import rigs as registry
from models.errors import TwinrigError
from models.rigs import RigDescription
from planners.plan import Plan
from sim.run import Run
from sim.scene import Scene
from twinrig.scenario import Scenario


@runtime_checkable
class RigModule(Protocol):
    """What the CLI, the regression and the pipeline call on a rig."""

    @property
    def description(self) -> RigDescription: ...

    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None: ...

    def plan_from_args(self, args: argparse.Namespace) -> Plan: ...

    def summary(self, plan: Plan) -> list[str]: ...

    def settle_time(self, plan: Plan) -> float: ...

    def scene_for(self, plan: Plan) -> Scene: ...

    def run_signals(self, plan: Plan, run: Run) -> Mapping[str, np.ndarray]: ...

    def run_metrics(self, plan: Plan, run: Run) -> Mapping[str, Any]: ...

    def metric_units(self, plan: Plan) -> Mapping[str, str]: ...

    def record(self, plan: Plan, run: Run | None, path: Path | None,
               spawn: bool = False, camera: bool = False) -> None: ...

    def scenarios(self) -> list[Scenario]: ...

    @property
    def has_compare(self) -> bool: ...

    def add_compare_arguments(self, p: argparse.ArgumentParser) -> None: ...

    def compare(self, args: argparse.Namespace) -> int: ...


class Rig:
    """Base class of a rig's CLI glue: the defaults of every optional part.

    Subclasses set ``NAME`` (the registered rig) and override what they have."""

    NAME: str = ""

    @property
    def description(self) -> RigDescription:
        return registry.rig(self.NAME)

    @property
    def name(self) -> str:
        return self.NAME

    @property
    def scene(self) -> str:
        return self.description.scene

    @property
    def help(self) -> str:
        return self.description.help

    # ----------------------------------------------------------------- required
    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None:
        raise NotImplementedError(f"rig {self.NAME!r} defines no planning options")

    def plan_from_args(self, args: argparse.Namespace) -> Plan:
        raise NotImplementedError(f"rig {self.NAME!r} has no planner")

    def run_metrics(self, plan: Plan, run: Run) -> Mapping[str, Any]:
        """Per commanded joint: the largest |measured − commanded| position over the run
        (``<joint>.max_following_error``) and at its end (``<joint>.final_error``), in the
        joint's unit — what every rig can say of any plan."""
        out: dict[str, float] = {}
        for j in run.actuated:
            e = np.abs(run.position(j) - run.command(j))
            out[f"{j}.max_following_error"] = float(np.max(e)) if e.size else 0.0
            out[f"{j}.final_error"] = float(e[-1]) if e.size else 0.0
        return out

    def metric_units(self, plan: Plan) -> Mapping[str, str]:
        """The unit of each of :meth:`run_metrics`' names (``"-"``: dimensionless): here the
        joints' position units from the rig registry. A rig with metrics of its own
        overrides this with its typed metrics' units."""
        units = dict(zip(self.description.joints, self.description.units))
        out: dict[str, str] = {}
        for j in plan.joints:
            u = units.get(j) or plan.units.get(j, "")
            out[f"{j}.max_following_error"] = out[f"{j}.final_error"] = u
        return out

    def record(self, plan: Plan, run: Run | None, path: Path | None,
               spawn: bool = False, camera: bool = False) -> None:
        """Write the Rerun recording to ``path`` (``spawn``: then open it in the viewer;
        ``camera``: lay out a panel for ``--video``'s frames); none by default."""
        return None

    def scenarios(self) -> list[Scenario]:
        return []

    # ----------------------------------------------------------------- optional
    def summary(self, plan: Plan) -> list[str]:
        return []

    def settle_time(self, plan: Plan) -> float:
        return 0.0

    def scene_for(self, plan: Plan) -> Scene:
        from sim.scene import scene_for_plan

        return scene_for_plan(plan)

    def run_signals(self, plan: Plan, run: Run) -> Mapping[str, np.ndarray]:
        """The plan's information columns (every column that is not a commanded joint) for
        run.csv, held at their last value after the plan ends: ``<name>.reference`` keeps
        its name, any other ``<name>`` becomes ``<name>.ref`` (docs/readings.md §3)."""
        out = {}
        for name, col in plan.columns.items():
            if name in plan.joints or col.shape[0] == 0:
                continue
            key = name if name.endswith("reference") else f"{name}.ref"
            full = np.full(run.n, col[-1])
            full[:min(run.n, col.size)] = col[:run.n]
            out[key] = full
        return out

    @property
    def has_compare(self) -> bool:
        return bool(self.description.compare)

    def add_compare_arguments(self, p: argparse.ArgumentParser) -> None:
        return None

    def compare(self, args: argparse.Namespace) -> int:
        raise TwinrigError(f"rig {self.NAME!r} has no thesis comparison")
