"""Scenarios: a named plan + run + metrics, with golden values, for ``twinrig regress``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

from planners.plan import Plan


@dataclass(frozen=True)
class Tolerance:
    """A metric passes when ``|value - golden| <= abs_tol + rel_tol * |golden|``.

    Attributes:
        rel_tol: relative tolerance, dimensionless.
        abs_tol: absolute tolerance, in the metric's unit.
    """

    rel_tol: float = 1e-3
    abs_tol: float = 1e-9

    def passes(self, value: float, golden: float) -> bool:
        return abs(value - golden) <= self.abs_tol + self.rel_tol * abs(golden)


@dataclass(frozen=True)
class Scenario:
    """One regression case.

    Attributes:
        name: unique, dotted, e.g. ``belt.2pi_fast.comp``.
        rig: ``belt``, ``arms`` or ``gantry`` (selects the scene and the rig module).
        description: one line for the table.
        make_plan: builds the plan (the planner runs every time: nothing is cached on disk).
        evaluate: ``(plan, run) -> {metric: value}``; ``run`` is None when ``simulate`` is False.
        tolerances: per metric; a metric without an entry uses ``default_tolerance``.
        units: per metric, for the table.
        settle: extra simulated time after the plan ends, s.
        simulate: whether the scenario runs the plan through MuJoCo.
        group, variant: scenarios of one group are printed side by side, one column per
            variant (e.g. the same belt move compensated and uncompensated).
    """

    name: str
    rig: str
    description: str
    make_plan: Callable[[], Plan]
    evaluate: Callable[..., Mapping[str, float]]
    tolerances: Mapping[str, Tolerance] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    settle: float = 0.0
    simulate: bool = True
    default_tolerance: Tolerance = Tolerance()
    group: str = ""
    variant: str = ""

    def tolerance(self, metric: str) -> Tolerance:
        return self.tolerances.get(metric, self.default_tolerance)
