"""The arms rig as a study sees it: Table 3.2's equal-time comparison (the specified
cooperative trajectory played by robot A alone and by the pair) against the actuators' force
margin.

The planners do not use the force margin (they plan against the joints' a_max); it is the
simulated actuators' torque range ``± force_margin · J · a_max`` (:attr:`models.arm.ArmParams.
force_limit`). A point compiles ``scenes/dual_arm.xml`` with every actuator's ``forcerange``
set from the plant's margin (an MjSpec edit, :func:`sim.scene.load_scene`), plays both plans
of Table 3.2 on it through :func:`twinrig.pipeline.play`, and measures them with the arms'
typed metrics (:func:`sim.arm_metrics.arm_metrics`, force use against the plant's limits).
The accuracy gain is the one arm's max error over the pair's, in X and in Y.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from models.errors import ParameterError

#: the default actuator force margin of :class:`models.arm.ArmParams` (dimensionless)
_DEFAULT_MARGIN = 1.5


@dataclass(frozen=True)
class ArmsStudyParams:
    """What an arms study varies (model and plant alike).

    Attributes:
        force_margin: every actuator's torque range as a multiple of J·a_max of its joint,
            dimensionless, 1 ≤ force_margin ≤ 100 (ArmParams' rule); applied to both arms.
    """

    force_margin: float = _DEFAULT_MARGIN

    def __post_init__(self) -> None:
        fm = self.force_margin
        if not isinstance(fm, (int, float)) or isinstance(fm, bool) or not 1.0 <= fm <= 100.0:
            raise ParameterError(f"force_margin must be in [1, 100] (dimensionless, a multiple "
                                 f"of J·a_max), got {fm!r}")
        object.__setattr__(self, "force_margin", float(fm))

    def dual(self) -> Any:
        """The :class:`models.arm.DualArmParams` of the rig with this margin on both arms."""
        from models.arm import DualArmParams

        d = DualArmParams()
        return dataclasses.replace(
            d, a=dataclasses.replace(d.a, force_margin=self.force_margin),
            b=dataclasses.replace(d.b, force_margin=self.force_margin))


@dataclass(frozen=True)
class ArmsStudySpec:
    """The arms study's request (checked by the study file parser at every axis's end).

    Attributes:
        params: the model's :class:`ArmsStudyParams` (the plans do not depend on it).
    """

    params: ArmsStudyParams = ArmsStudyParams()

    def __post_init__(self) -> None:
        if not isinstance(self.params, ArmsStudyParams):
            raise ParameterError(f"arms study params must be ArmsStudyParams, got "
                                 f"{type(self.params).__name__}")


#: metric → unit of an arms study point
ARMS_METRIC_UNITS = {
    "single.max_err_x": "m", "single.max_err_y": "m", "coop.max_err_x": "m",
    "coop.max_err_y": "m", "gain_x": "", "gain_y": "", "single.saturated_fraction": "",
    "coop.saturated_fraction": "", "single.peak_force_ratio": "", "coop.peak_force_ratio": "",
    "single.max_contour_error": "m", "coop.max_contour_error": "m"}

_PLANS: dict[str, Any] = {}


def equal_time_plans() -> dict[str, Any]:
    """Table 3.2's equal-time plans ``{"single": ..., "coop": ...}`` (the two-stage plan of the
    specified trajectory and one arm on it with the same lead-in), made once per process."""
    if not _PLANS:
        from planners.api import planner
        from planners.locus import s_locus
        from planners.specs import SingleSpecifiedSpec
        from twinrig.tables.table_3_2 import two_stage_plan

        coop = two_stage_plan(1.0).plan
        lead = float(coop.metrics.get("lead_in", 0.1))
        _PLANS["coop"] = coop
        _PLANS["single"] = planner("arms", "single-specified").plan(
            SingleSpecifiedSpec(s_locus(), lead_in=lead)).plan
    return _PLANS


def arms_scene(plant: ArmsStudyParams) -> Any:
    """``scenes/dual_arm.xml`` compiled with every actuator's forcerange ± the plant's
    ``force_limit`` of its joint (N·m)."""
    from sim.scene import load_scene

    dual = plant.dual()

    def edit(spec: Any) -> None:
        for act in spec.actuators:
            robot, joint = act.name.split(".")
            lim = dual.arm(robot).force_limit[0 if joint == "alpha" else 1]
            act.forcerange = [-lim, lim]

    return load_scene("dual_arm", edit=edit)


def arms_evaluate(planner_name: str, plan_kwargs: Mapping[str, Any], model: Any, plant: Any,
                  settle: float | None = None) -> dict[str, Any]:
    """One point: both equal-time plans on the plant's actuators, their errors and the gain.

    ``planner_name`` and ``plan_kwargs`` are the study's (the arms study has one comparison,
    Table 3.2's; no plan field is settable); ``model`` is unused by the plans."""
    from planners.locus import s_locus
    from sim.arm_metrics import arm_metrics
    from twinrig.pipeline import play
    from twinrig.study.rigs import _study_glue

    glue = _study_glue("arms")
    scene = arms_scene(plant)
    dual = plant.dual()
    out: dict[str, Any] = {}
    for key, plan in equal_time_plans().items():
        run = play(glue, plan, settle=settle, scene=scene)
        m = arm_metrics(plan, run, dual, s_locus()).as_dict()
        for x in ("max_err_x", "max_err_y", "saturated_fraction", "peak_force_ratio",
                  "max_contour_error"):
            out[f"{key}.{x}"] = m[x]
    out["gain_x"] = out["single.max_err_x"] / out["coop.max_err_x"]
    out["gain_y"] = out["single.max_err_y"] / out["coop.max_err_y"]
    return out
