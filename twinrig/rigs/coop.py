"""What the two cooperative rigs (arms, gantries) share in the CLI: loci and one glue class.

:class:`CoopRig` is the part of their CLI glue that is the same for both: the settle time, the
rig and the locus a plan was made for, run metrics as the typed result's ``as_dict()`` and
the Rerun recording of a plan and its run. A rig states only what differs (its options and
planners, the rig read back from a plan, which ``sim`` functions give its signals and
metrics, which recorder draws it).

:func:`print_progress` is the CLI's printer of a planner's :class:`planners.api.ProgressReport`
(both rigs pass it to whichever planner of the table they call).

The signals and figures themselves are computed in ``sim`` (:mod:`sim.coop_metrics`,
:mod:`sim.arm_metrics`, :mod:`sim.gantry_metrics`); ``extend``, ``relative_signals`` and
``error_figures`` are re-exported from there for older callers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Generic, Protocol, TypeVar

import numpy as np

from models import rigs as registry
from models.errors import FileFormatError
from planners.api import ProgressReport
from planners.locus import Locus, csv_locus, locus_from_description, s_locus, v_locus
from planners.plan import Plan
from sim.coop_metrics import error_figures, extend, relative_signals
from sim.run import Run
from twinrig.rigs.base import Rig

__all__ = ["CoopRig", "error_figures", "extend", "locus_of", "make_locus", "print_progress",
           "relative_signals"]

R = TypeVar("R")
M = TypeVar("M", bound="RunMetrics")

#: ``record_<rig>(plan, run, path, spawn, rig, locus, signals, camera)`` of
#: ``sim.recording_<rig>``.
Recorder = Callable[[Plan, Run | None, Path | None, bool, R, Locus,
                     Mapping[str, np.ndarray] | None, bool], None]


class RunMetrics(Protocol):
    """A rig's typed run metrics (``sim.arm_metrics.ArmRunMetrics``, …)."""

    def as_dict(self) -> dict[str, float]: ...

    @classmethod
    def units(cls) -> dict[str, str]: ...


def make_locus(name: str, radius: float = 0.01, corner_radius: float = 0.005) -> Locus:
    """``"s"``, ``"v"`` or a CSV file path (header ``x,y``) → the locus."""
    if name == "s":
        return s_locus(radius)
    if name == "v":
        return v_locus()
    return csv_locus(name, corner_radius)


def print_progress(report: ProgressReport) -> None:
    """A planner's progress report on stderr (:func:`twinrig.report.planning_progress`: a bar
    on a terminal, plain lines otherwise; the caller ends it with
    ``twinrig.report.end_line`` when planning is over)."""
    from twinrig.report import planning_progress

    planning_progress(report)


def locus_of(plan: Plan) -> Locus:
    """Rebuild the plan's locus from ``params["locus"]`` (its primitives)."""
    try:
        return locus_from_description(plan.params.get("locus") or {})
    except FileFormatError as e:
        raise FileFormatError(f"plan ({plan.planner}): {e}") from None


class CoopRig(Rig, Generic[R, M]):
    """The CLI glue of a cooperative rig whose parameter set is ``R`` and run metrics ``M``.

    A subclass sets ``NAME``, ``SETTLE`` (simulated time after every plan, s), the rig's
    ``sim`` functions :attr:`signals_of` and :attr:`metrics_of` (as staticmethods) and
    :attr:`RECORDER`, and defines the parts that differ: ``add_plan_arguments``,
    ``plan_from_args``, ``summary``, :meth:`rig_of`, ``scenarios`` and the comparison.
    """

    SETTLE: float = 0.0
    #: ``(plan, run, rig, locus) -> {name: (N,) array}``: the run's signals (run.csv columns).
    signals_of: Callable[[Plan, Run, R, Locus], dict[str, np.ndarray]]
    #: ``(plan, run, rig, locus) -> M``: the run's typed metrics.
    metrics_of: Callable[[Plan, Run, R, Locus], M]
    #: The class of the typed metrics ``metrics_of`` returns (for their units).
    METRICS: type[M]
    #: ``"module:function"`` of the rig's recorder, a :data:`Recorder` (imported when used).
    RECORDER: str = ""

    def settle_time(self, plan: Plan) -> float:
        return self.SETTLE

    def rig_of(self, plan: Plan) -> R:
        """The rig's parameter set the plan was made for (from plan.json's ``"rig"``)."""
        raise NotImplementedError

    def locus_of(self, plan: Plan) -> Locus:
        """The plan's objective locus (:func:`locus_of`)."""
        return locus_of(plan)

    @staticmethod
    def has_locus(plan: Plan) -> bool:
        """Whether the plan names the locus it follows (a cooperative planner's plan does; a
        joint-space plan such as an approach move does not)."""
        loc = plan.params.get("locus")
        return isinstance(loc, dict) and bool(loc.get("primitives"))

    def run_signals(self, plan: Plan, run: Run) -> dict[str, np.ndarray]:
        """Extra columns for run.csv: the achieved relative position, objective, errors (a
        plan without a locus: its information columns, as any rig's)."""
        if not self.has_locus(plan):
            return dict(super().run_signals(plan, run))
        return self.signals_of(plan, run, self.rig_of(plan), self.locus_of(plan))

    def metric_units(self, plan: Plan) -> dict[str, str]:
        """The unit of each :meth:`run_metrics` name: the typed metrics' own
        (:attr:`METRICS`), or the joints' for a plan without a locus."""
        if not self.has_locus(plan):
            return dict(super().metric_units(plan))
        return self.METRICS.units()

    def metrics(self, plan: Plan, run: Run) -> M:
        """The typed metrics of ``run`` (which played ``plan``)."""
        return self.metrics_of(plan, run, self.rig_of(plan), self.locus_of(plan))

    def run_metrics(self, plan: Plan, run: Run) -> dict[str, float]:
        """:meth:`metrics` by name, as ``run.metrics`` and metrics.json hold them (a plan
        without a locus: the joints' following errors, as any rig's)."""
        if not self.has_locus(plan):
            return dict(super().run_metrics(plan, run))
        return self.metrics(plan, run).as_dict()

    def record(self, plan: Plan, run: Run | None, path: Path | None,
               spawn: bool = False, camera: bool = False) -> None:
        """The Rerun recording of ``plan`` (and ``run`` with its signals, if given; ``camera``:
        with the camera panel of ``--video``); a plan
        without a locus has nothing for the cooperative views to draw (said, not an error:
        the run folder is written already)."""
        if not self.has_locus(plan):
            import sys
            print(f"twinrig: warning: no recording: the {self.NAME} recording draws the plan's "
                  f"locus and this {plan.planner!r} plan names none", file=sys.stderr)
            return
        recorder: Recorder[R] = registry.resolve(self.RECORDER)
        sig = self.run_signals(plan, run) if run is not None else None
        recorder(plan, run, path, spawn, self.rig_of(plan), self.locus_of(plan), sig, camera)
