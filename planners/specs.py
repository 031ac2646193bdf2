"""Specs and uniform entry points of the planners whose own modules do not take a spec yet.

The one planner API (:mod:`planners.api`) asks every planner for ``plan(spec, progress=None)
-> PlanResult``. Two modules are being refactored and are adapted here instead, without
touching them:

- :mod:`planners.gantry_thesis` (``plan_thesis(rig, locus, fairness, single, max_steps)``):
  :class:`GantryThesisSpec` (``thesis``) and :class:`GantryThesisSingleSpec`
  (``thesis-single``), planned by :func:`plan_gantry_thesis` and
  :func:`plan_gantry_thesis_single`;
- :mod:`planners.arm_single`: its Appendix E planner already takes a
  :class:`planners.arm_single.SingleArmSpec` (:func:`plan_appendix_e` turns its
  ``progress(message)`` into reports); ``plan_single_specified(locus, rig, v_max_c, a_max_c,
  ts, knot_T, lead_in)`` gets :class:`SingleSpecifiedSpec` and :func:`plan_specified`.

When those modules take their specs themselves, the specs move there and the table's entries
point at them; nothing else changes. The planner modules are imported only when a plan is
made, so importing a spec stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from models.arm import DualArmParams
from models.validate import instance_of, non_negative, positive, positive_int
from planners.api import PlanResult, Progress, message_progress, result_from_plan
from planners.coop_trajectory import A_MAX_C, V_MAX_C
from planners.gantry_common import FairnessBand, GantryTask, check_fairness
from planners.locus import Locus

if TYPE_CHECKING:
    from planners.arm_single import SingleArmSpec

#: ``planners.gantry_thesis.plan_thesis``'s default cap on knot evaluations
THESIS_MAX_STEPS = 50_000


# ============================================================================ gantry
@dataclass(frozen=True)
class GantryThesisSpec(GantryTask):
    """What the thesis's fold-back planner (sec. 4.3.2, ``thesis``) is asked.

    Attributes:
        rig, locus: see :class:`planners.gantry_common.GantryTask` (limits m/s², T = T_s s, m).
        fairness: the band of eq. 4.15 on A's share of every step (dimensionless), or None
            (off); default [0.35, 0.65].
        max_steps: cap on knot evaluations, ≥ 1 (50 000); a planner that does not finish
            within it raises InfeasibleError.
    """

    fairness: FairnessBand | None = field(default_factory=FairnessBand)
    max_steps: int = THESIS_MAX_STEPS

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "fairness", check_fairness(self.fairness))
        object.__setattr__(self, "max_steps", positive_int("max_steps", self.max_steps))


@dataclass(frozen=True)
class GantryThesisSingleSpec(GantryTask):
    """What the single-gantry baseline (``thesis-single``, sec. 4.5: the thesis planner with
    robot B stopped and the fairness band off) is asked.

    Attributes:
        rig, locus: see :class:`planners.gantry_common.GantryTask` (A's limits m/s², T s, m).
        max_steps: cap on knot evaluations, ≥ 1 (50 000).
    """

    max_steps: int = THESIS_MAX_STEPS

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "max_steps", positive_int("max_steps", self.max_steps))


def plan_gantry_thesis(spec: GantryThesisSpec, progress: Progress | None = None) -> PlanResult:
    """``planners.gantry_thesis.plan_thesis`` on ``spec`` (table entry ``gantry/thesis``).

    ``progress`` is not called: ``plan_thesis`` has no progress hook yet. The statistics are
    the plan's metrics (fold-backs, their degree, knots evaluated, landing roll-outs, …,
    ``wall_time`` = the metric ``wall_time_s``, s)."""
    from planners.gantry_thesis import plan_thesis

    return result_from_plan(plan_thesis(spec.rig, spec.locus, fairness=spec.fairness,
                                        max_steps=spec.max_steps))


def plan_gantry_thesis_single(spec: GantryThesisSingleSpec, progress: Progress | None = None
                              ) -> PlanResult:
    """``plan_thesis(..., single=True)`` on ``spec`` (table entry ``gantry/thesis-single``);
    as :func:`plan_gantry_thesis`."""
    from planners.gantry_thesis import plan_thesis

    return result_from_plan(plan_thesis(spec.rig, spec.locus, fairness=None, single=True,
                                        max_steps=spec.max_steps))


# ============================================================================ arms
@dataclass(frozen=True)
class SingleSpecifiedSpec:
    """What ``single-specified`` is asked: robot A alone (B holds still) on the *specified*
    cooperative trajectory (eqs 3.5–3.6), the equal-time row of Table 3.2 (docs/readings.md §1.2). It
    ignores the joint acceleration limit (the plan's metrics show by how much it exceeds it).

    Attributes:
        locus: the objective locus (relative to its start), m.
        rig: the two arms (``models.arm.DualArmParams``); A moves, B holds still.
        v_max: cooperative speed limit v_max^c, m/s (0.035).
        a_max: cooperative tangential acceleration limit a_max^c, m/s² (0.08).
        ts: sampling time T_s, s (0.002).
        knot_T: segment time for the knot-level metrics, s (0.1).
        lead_in: time the start is held first, s, ≥ 0 (0; rounded to whole samples), e.g.
            the two-stage plan's rest segment, so that both plans share one time axis.
    """

    locus: Locus
    rig: DualArmParams = field(default_factory=DualArmParams)
    v_max: float = V_MAX_C
    a_max: float = A_MAX_C
    ts: float = 0.002
    knot_T: float = 0.1
    lead_in: float = 0.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        instance_of("locus", self.locus, Locus, "planners.locus.Locus")
        instance_of("rig", self.rig, DualArmParams, "models.arm.DualArmParams")
        s(self, "v_max", positive("v_max^c", self.v_max, "m/s"))
        s(self, "a_max", positive("a_max^c", self.a_max, "m/s²"))
        s(self, "ts", positive("ts", self.ts, "s"))
        s(self, "knot_T", positive("knot_T", self.knot_T, "s"))
        s(self, "lead_in", non_negative("lead_in", self.lead_in, "s"))


def plan_specified(spec: SingleSpecifiedSpec, progress: Progress | None = None) -> PlanResult:
    """``planners.arm_single.plan_single_specified`` on ``spec`` (table entry
    ``arms/single-specified``). ``progress`` is not called (nothing to search); the
    statistics are the plan's metrics (``spec_duration``, ``wall_time`` s, joint figures)."""
    from planners.arm_single import plan_single_specified

    return result_from_plan(plan_single_specified(spec.locus, spec.rig, spec.v_max, spec.a_max,
                                                  spec.ts, spec.knot_T, spec.lead_in))


def plan_appendix_e(spec: SingleArmSpec, progress: Progress | None = None) -> PlanResult:
    """``planners.arm_single.plan_single_appendix_e`` (table entry ``arms/single-appendix-e``):
    one report (no fraction, stage ``"passes"``) when its passes are done; the statistics are
    the plan's metrics (passes' samples, index evaluations, stuck samples, slowdown,
    ``wall_time`` s, joint figures)."""
    from planners.arm_single import plan_single_appendix_e

    return result_from_plan(plan_single_appendix_e(spec, progress=message_progress(progress,
                                                                                    "passes")))


__all__ = ["GantryThesisSingleSpec", "GantryThesisSpec", "SingleSpecifiedSpec",
           "THESIS_MAX_STEPS", "plan_appendix_e", "plan_gantry_thesis",
           "plan_gantry_thesis_single", "plan_specified"]
