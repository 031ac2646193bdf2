"""One planner API (issue 9, item 3): a spec in, a :class:`PlanResult` out, one progress type,
and one table of every rig's planners.

Every planner is reachable as ``plan(spec, progress=None) -> PlanResult``:

- ``spec`` is the planner's own frozen, validated dataclass (units in its docstring):
  :class:`planners.belt.BeltMoveSpec`, :class:`planners.two_stage.TwoStageSpec`,
  :class:`planners.arm_single.SingleArmSpec`, :class:`planners.arm_optimal.SingleOptimalSpec`,
  :class:`planners.gantry_optimal.GantryOptimalSpec` and ``GantrySingleSpec``, and, for the
  planners whose modules do not take a spec yet, :class:`planners.specs.SingleSpecifiedSpec`,
  :class:`planners.specs.GantryThesisSpec` and ``GantryThesisSingleSpec``;
- ``progress`` is a :data:`Progress`, called with a :class:`ProgressReport` (how far, when the
  planner can say, and one line of what it is doing); a planner never prints;
- :class:`PlanResult` holds the :class:`planners.plan.Plan` and the planner's own statistics
  (nodes expanded, fold-backs, wall time, …) as a read-only mapping.

:data:`PLANNERS` is the table ``{rig: {planner name: PlannerInfo}}`` that the CLI (``--planner``
choices, ``plan_from_args``), the scenarios and the tests all read; :func:`planners`,
:func:`planner` and :func:`planner_names` look it up and refuse an unknown rig or planner with
one line naming the known ones. The table names each planner's spec class and entry point by
dotted path and imports them only when they are used, so that looking up the belt's planner
does not import toppra (the arms' optimum) and no planner module imports this table at import
time. A rig outside this repository adds its planners with :func:`register`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from models.errors import ParameterError
from models.rigs import resolve

if TYPE_CHECKING:
    from planners.plan import Plan


# ======================================================================= progress
@dataclass(frozen=True)
class ProgressReport:
    """What a planner says about itself while it plans.

    Attributes:
        fraction: how far the planner is, in [0, 1], or None when it cannot say (a message
            about a stage that has no measure of the whole). A search's fraction may fall when
            it backs up (the two-stage planner's fold-backs).
        message: one line, no line break, starting with the planner's name
            (``"two-stage: segment 12/28, 340 nodes expanded"``).
        stage: a short name of the part of the planner that reports (``"search"``), or "".
    """

    fraction: float | None
    message: str
    stage: str = ""

    def __post_init__(self) -> None:
        if self.fraction is not None:
            f = self.fraction
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) \
                    or not 0.0 <= f <= 1.0:
                raise ParameterError(f"progress fraction must lie in [0, 1] or be None, "
                                     f"got {f!r}")
            object.__setattr__(self, "fraction", float(f))
        if not isinstance(self.message, str) or "\n" in self.message or "\r" in self.message:
            raise ParameterError(f"progress message must be one line of text, "
                                 f"got {self.message!r}")
        if not isinstance(self.stage, str):
            raise ParameterError(f"progress stage must be a string, got {self.stage!r}")


#: The one progress callback type: called with each :class:`ProgressReport`.
Progress = Callable[[ProgressReport], None]


def message_progress(progress: Progress | None, stage: str = ""
                     ) -> Callable[[str], None] | None:
    """An old-style ``progress(message)`` callback (``planners.arm_single``,
    ``planners.arm_optimal``) that forwards each message as a report without a fraction."""
    if progress is None:
        return None

    def report(message: str) -> None:
        progress(ProgressReport(None, message, stage))
    return report


def fraction_progress(progress: Progress | None, message: str, stage: str = ""
                      ) -> Callable[[float], None] | None:
    """An old-style ``progress(fraction)`` callback (the simulator's, the hardware runner's)
    that forwards each fraction as a report with ``message``. Fractions are clipped to
    [0, 1] (a caller rounding k/n may give 1 + 1e-16)."""
    if progress is None:
        return None

    def report(fraction: float) -> None:
        progress(ProgressReport(min(1.0, max(0.0, float(fraction))), message, stage))
    return report


# ======================================================================= result
@dataclass(frozen=True)
class PlanResult:
    """What every planner returns.

    Attributes:
        plan: the :class:`planners.plan.Plan`.
        stats: the planner's own statistics, read-only, JSON-ready: what its result or its
            plan's metrics say about the planning (nodes expanded, fold-backs, knots
            evaluated, …). Every planner's has ``wall_time``, the planning time in s.
    """

    plan: Plan
    stats: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from planners.plan import Plan

        if not isinstance(self.plan, Plan):
            raise ParameterError(f"PlanResult.plan must be a planners.plan.Plan, got "
                                 f"{type(self.plan).__name__}")
        stats = dict(self.stats)
        if "wall_time" not in stats:
            raise ParameterError("PlanResult.stats must have 'wall_time' (planning time, s)")
        object.__setattr__(self, "stats", MappingProxyType(stats))


#: the keys under which the planners' metrics record their wall time, s
_WALL_TIME_KEYS = ("wall_time", "planning_wall_time", "wall_time_s")


def result_from_plan(plan: Plan, t_start: float | None = None) -> PlanResult:
    """A :class:`PlanResult` for a planner whose statistics are its plan's metrics: the
    metrics as they are, plus ``wall_time`` (s) under that one name — the planner's own figure
    (``wall_time``, ``planning_wall_time`` or ``wall_time_s``), or else the time since the
    ``time.perf_counter()`` value ``t_start``."""
    stats = dict(plan.metrics)
    if "wall_time" not in stats:
        own = next((stats[k] for k in _WALL_TIME_KEYS if k in stats), None)
        if own is None:
            own = time.perf_counter() - t_start if t_start is not None else math.nan
        stats["wall_time"] = float(own)
    return PlanResult(plan, stats)


# ======================================================================= the table
@dataclass(frozen=True)
class PlannerInfo:
    """One planner of one rig, as the table holds it.

    Attributes:
        name: the planner's name (``--planner`` on the command line, ``plan.planner``).
        rig: the rig it plans for (a name registered in :mod:`models.rigs`).
        spec: its spec class, or ``"module:Class"`` (imported when first used).
        help: one line for help texts.
        entry: its entry point ``plan(spec, progress=None) -> PlanResult``, or
            ``"module:function"`` (imported when first used).
    """

    name: str
    rig: str
    spec: type | str
    help: str
    entry: Callable[..., PlanResult] | str

    def __post_init__(self) -> None:
        for k in ("name", "rig", "help"):
            v = getattr(self, k)
            if not isinstance(v, str) or not v.strip():
                raise ParameterError(f"planner {k} must be a non-empty string, got {v!r}")
        if "\n" in self.help:
            raise ParameterError(f"planner {self.name!r}: help must be one line")
        for k in ("spec", "entry"):
            v = getattr(self, k)
            if isinstance(v, str) and ":" not in v:
                raise ParameterError(f"planner {self.name!r}: {k} must be 'module:attribute', "
                                     f"got {v!r}")

    @property
    def spec_type(self) -> type:
        """The planner's spec class."""
        return resolve(self.spec) if isinstance(self.spec, str) else self.spec

    @property
    def function(self) -> Callable[..., PlanResult]:
        """The planner's entry point ``plan(spec, progress=None) -> PlanResult``."""
        return resolve(self.entry) if isinstance(self.entry, str) else self.entry

    def plan(self, spec: Any, progress: Progress | None = None) -> PlanResult:
        """Plan ``spec`` (an instance of :attr:`spec_type`); ParameterError for another type."""
        st = self.spec_type
        if not isinstance(spec, st):
            raise ParameterError(f"planner {self.rig}/{self.name} takes a {st.__module__}."
                                 f"{st.__qualname__}, got {type(spec).__name__}")
        return self.function(spec, progress=progress)

    def spec_from(self, values: Mapping[str, Any]) -> Any:
        """The spec built from those of ``values`` whose names are the spec's fields (the
        others are some other planner's parameters and are left out; a field not given keeps
        its default). For CLI glue that maps one set of options onto several planners."""
        names = {f.name for f in dataclasses.fields(self.spec_type) if f.init}
        return self.spec_type(**{k: v for k, v in values.items() if k in names})


#: ``{rig: {planner name: PlannerInfo}}``, in registration order (the CLI's choice order).
#: Read it through :func:`planners`, :func:`planner`, :func:`planner_names`; add to it with
#: :func:`register`.
PLANNERS: dict[str, dict[str, PlannerInfo]] = {}


def register(info: PlannerInfo, replace: bool = False) -> PlannerInfo:
    """Add a planner to :data:`PLANNERS` (a second one of the same rig and name only with
    ``replace``)."""
    table = PLANNERS.setdefault(info.rig, {})
    if info.name in table and not replace and table[info.name] != info:
        raise ParameterError(f"planner {info.name!r} of rig {info.rig!r} is registered already")
    table[info.name] = info
    return info


def unregister(rig: str, name: str | None = None) -> None:
    """Remove one planner of ``rig`` (or all of them with ``name=None``; tests)."""
    if name is None:
        PLANNERS.pop(rig, None)
        return
    table = PLANNERS.get(rig, {})
    table.pop(name, None)
    if not table:
        PLANNERS.pop(rig, None)


def planners(rig: str) -> Mapping[str, PlannerInfo]:
    """The planners of ``rig`` by name (read-only); ParameterError naming the rigs that have
    planners otherwise."""
    try:
        return MappingProxyType(PLANNERS[rig])
    except (KeyError, TypeError):
        raise ParameterError(f"rig must be one of {list(PLANNERS)} (the rigs with planners), "
                             f"got {rig!r}") from None


def planner_names(rig: str) -> tuple[str, ...]:
    """The names of ``rig``'s planners, in table order."""
    return tuple(planners(rig))


def planner(rig: str, name: str) -> PlannerInfo:
    """Planner ``name`` of ``rig``; ParameterError naming that rig's planners otherwise."""
    table = planners(rig)
    try:
        return table[name]
    except (KeyError, TypeError):
        raise ParameterError(f"planner must be one of {', '.join(table)} for rig {rig!r}, "
                             f"got {name!r}") from None


# ---------------------------------------------------------------------- the thesis's planners
register(PlannerInfo(
    "trapezoid", "belt", "planners.belt:BeltMoveSpec",
    "minimum-time trapezoid (eqs. 2.3-2.5) or a step, with the feed-forward compensator "
    "(eqs. 2.13-2.14) unless it is switched off", "planners.belt:plan"))
register(PlannerInfo(
    "two-stage", "arms", "planners.two_stage:TwoStageSpec",
    "two-stage cooperative planner (sec. 3.4): state-tree decomposition, quartic interpolation",
    "planners.two_stage:plan"))
register(PlannerInfo(
    "single-appendix-e", "arms", "planners.arm_single:SingleArmSpec",
    "robot A alone, minimum time by the Appendix E bisection (B holds still)",
    "planners.specs:plan_appendix_e"))
register(PlannerInfo(
    "single-optimal", "arms", "planners.arm_optimal:SingleOptimalSpec",
    "robot A alone, exact time optimum (toppra) of the same task", "planners.arm_optimal:plan"))
register(PlannerInfo(
    "single-specified", "arms", "planners.specs:SingleSpecifiedSpec",
    "robot A alone on the specified cooperative trajectory (B holds still)",
    "planners.specs:plan_specified"))
register(PlannerInfo(
    "coop-optimal", "arms", "planners.arm_coop_optimal:CoopOptimalSpec",
    "both arms, cooperative minimum time: split curve optimised over TOPP, limits at every "
    "sample (issue 11)", "planners.arm_coop_optimal:plan"))
register(PlannerInfo(
    "thesis", "gantry", "planners.specs:GantryThesisSpec",
    "the fold-back planner of sec. 4.3.2, both gantries moving", "planners.specs:plan_gantry_thesis"))
register(PlannerInfo(
    "optimal", "gantry", "planners.gantry_optimal:GantryOptimalSpec",
    "exact cooperative optimum (TOPP under the Minkowski bound, best constant split)",
    "planners.gantry_optimal:plan"))
register(PlannerInfo(
    "single", "gantry", "planners.gantry_optimal:GantrySingleSpec",
    "exact optimum of robot A alone (B stopped)", "planners.gantry_optimal:plan_single"))
register(PlannerInfo(
    "thesis-single", "gantry", "planners.specs:GantryThesisSingleSpec",
    "the thesis planner with B stopped and the fairness band off (sec. 4.5)",
    "planners.specs:plan_gantry_thesis_single"))


__all__ = ["PLANNERS", "PlanResult", "PlannerInfo", "Progress", "ProgressReport",
           "fraction_progress", "message_progress", "planner", "planner_names", "planners",
           "register", "result_from_plan", "unregister"]
