"""What a study needs to know of a rig: its planner spec's and parameter set's fields with
units, its typed metrics with units, and how one point is planned, simulated and measured.

A point goes through the one pipeline (:func:`twinrig.pipeline.play`) on a scene compiled with
the *plant*'s parameters, while the planner (the compensator) is given the *model*'s: the
two are separate so that a study can ask how a plan made for one drive behaves on another.
The metrics are the rig's typed run metrics (:class:`sim.belt_metrics.BeltRunMetrics`),
computed against the plant (the belt mode that vibrates is the plant's, not the model's).
The arms (:mod:`twinrig.study.arms`) vary the actuators' force margin under Table 3.2's
equal-time comparison.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Callable

from models.errors import ParameterError


@dataclass(frozen=True)
class Field:
    """One settable number (or flag) of a study: its name, unit and type.

    Attributes:
        name: the dataclass field.
        unit: its SI unit as the docstrings write it (``kg·m²``), "" for a pure number,
            ``"bool"`` / ``"str"`` for a flag or a choice.
        kind: ``float``, ``bool`` or ``str``.
    """

    name: str
    unit: str
    kind: type


@dataclass(frozen=True)
class StudyRig:
    """A rig as the study layer sees it.

    Attributes:
        name: the registered rig.
        planner: the default planner name of :mod:`planners.api`.
        plan_fields: the planner spec's settable fields.
        param_fields: the parameter set's fields (model and plant alike).
        metrics: metric name → unit.
        param_type: the parameter set's class (``BeltDriveParams``).
        evaluate: ``evaluate(planner, plan_kwargs, model, plant, settle) -> {metric: value}``
            — one point: plan, simulate (``settle`` s after the plan; None: the rig's own),
            measure, through :func:`twinrig.pipeline.play`.
        evaluate_batch: ``evaluate_batch(planner, plan_kwargs, model, plants, settle) ->
            [{metric: value}, ...]`` — one plan on several plants of one model structure,
            simulated together (:mod:`twinrig.study.batch`); None if the rig has none.
    """

    name: str
    planner: str
    plan_fields: Mapping[str, Field]
    param_fields: Mapping[str, Field]
    metrics: Mapping[str, str]
    param_type: type
    evaluate: Callable[[str, Mapping[str, Any], Any, Any, float | None], dict[str, Any]]
    evaluate_batch: Callable[[str, Mapping[str, Any], Any, Sequence[Any], float | None],
                             list[dict[str, Any]]] | None = None
    #: the request the parser checks at every axis's end (None: the planner's spec type)
    spec_type: type | None = None


# ------------------------------------------------------------------------------ belt
_BELT_PARAM_UNITS = {"K_p": "1/s", "K_vg": "N·m·s/rad", "K_L": "N·m/rad", "D_L": "N·m·s/rad",
                     "J_M": "kg·m²", "J_L": "kg·m²"}
_BELT_PLAN_UNITS = {"q_to": "rad", "q_from": "rad", "v_max": "rad/s", "a_max": "rad/s²",
                    "ts": "s", "gamma": "rad/s", "compensate": "bool", "profile": "str",
                    "step_duration": "s", "tail_tolerance": "rad",
                    "shaper": "str", "jerk": "rad/s³"}
#: the belt run metrics a study reports (their units: :func:`_belt_metric_units`)
_BELT_METRICS = ("move_time", "velocity_spike", "spike_time", "velocity_spike_derived",
                 "peak_motor_velocity", "peak_motor_acc_filtered", "peak_tracking_error",
                 "error_at_move_end", "final_error", "residual_vibration", "belt_mode_peak",
                 "overshoot", "settling_time", "peak_motor_torque")


def _belt_metric_units() -> dict[str, str]:
    """The units of :data:`_BELT_METRICS` from the typed metrics (one source), and the plant's
    belt mode, Hz (imported when wanted: ``sim`` loads MuJoCo)."""
    from sim.belt_metrics import BeltRunMetrics

    units = BeltRunMetrics.units()
    return {**{k: units[k] for k in _BELT_METRICS}, "belt_mode_hz": "Hz"}


def _fields_of(cls: type, units: Mapping[str, str]) -> dict[str, Field]:
    """The fields of dataclass ``cls`` that ``units`` names (only those may be set by a study)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in units:
            unit = units[f.name]
            kind = bool if unit == "bool" else str if unit == "str" else float
            out[f.name] = Field(f.name, unit, kind)
    return out


def _belt_evaluate(planner_name: str, plan_kwargs: Mapping[str, Any], model: Any,
                   plant: Any, settle: float | None = None) -> dict[str, Any]:
    """Plan with the compensator on ``model``, play on a scene with ``plant``, measure."""
    from models.belt import belt_mode
    from sim.belt_metrics import belt_metrics
    from sim.belt_scene import load_belt_scene
    from twinrig.pipeline import play

    plan = _plan(planner_name, "belt", plan_kwargs, model)
    run = play(_study_glue("belt"), plan, settle=settle, scene=_scene(load_belt_scene, plant))
    m = belt_metrics(plan, run, plant).as_dict()
    m.pop("band", None)
    m["belt_mode_hz"] = belt_mode(plant)[0]
    return m


def _belt_evaluate_batch(planner_name: str, plan_kwargs: Mapping[str, Any], model: Any,
                         plants: Sequence[Any], settle: float | None = None
                         ) -> list[dict[str, Any]]:
    """One plan (the compensator on ``model``) on every plant, by one batched rollout."""
    from models.belt import belt_mode
    from sim.belt_metrics import belt_metrics
    from sim.belt_scene import load_belt_scene
    from twinrig.study.batch import simulate_batch

    plan = _plan(planner_name, "belt", plan_kwargs, model)
    s = _study_glue("belt").settle_time(plan) if settle is None else settle
    runs = simulate_batch([_scene(load_belt_scene, p) for p in plants], plan, s)
    out = []
    for plant, run in zip(plants, runs):
        m = belt_metrics(plan, run, plant).as_dict()
        m.pop("band", None)
        m["belt_mode_hz"] = belt_mode(plant)[0]
        out.append(m)
    return out


_PLANS: dict[Any, Any] = {}


def _plan(planner_name: str, rig: str, plan_kwargs: Mapping[str, Any], model: Any) -> Any:
    """The plan of one point, through the planner table; the same spec is planned once per
    process (a robustness study plays one plan, made on the nominal model, on many plants)."""
    from planners.api import planner

    info = planner(rig, planner_name)
    spec = info.spec_type(params=model, **plan_kwargs)
    plan = _PLANS.get(spec)
    if plan is None:
        if len(_PLANS) > 16:
            _PLANS.clear()
        plan = _PLANS[spec] = info.plan(spec).plan
    return plan


def _study_glue(rig: str) -> Any:
    """The rig's CLI glue without its run signals: a study keeps metrics, not run.csv
    columns, so the derived signals ``play`` would add are not computed."""
    from twinrig import rigs

    base = rigs.load(rig)

    class StudyGlue(type(base)):  # type: ignore[misc]
        def run_signals(self, plan: Any, run: Any) -> dict[str, Any]:
            return {}

    return StudyGlue()


_SCENES: dict[Any, Any] = {}


def _scene(load: Callable[[Any], Any], plant: Any) -> Any:
    """The compiled belt scene for ``plant`` (a study replays a plant many times: compile it
    once per process; a few dozen kept)."""
    sc = _SCENES.get(plant)
    if sc is None:
        if len(_SCENES) > 64:
            _SCENES.clear()
        sc = _SCENES[plant] = load(plant)
    return sc


def _belt() -> StudyRig:
    from models.belt import BeltDriveParams
    from planners.belt import BeltMoveSpec

    return StudyRig("belt", "trapezoid", _fields_of(BeltMoveSpec, _BELT_PLAN_UNITS),
                    _fields_of(BeltDriveParams, _BELT_PARAM_UNITS), _belt_metric_units(),
                    BeltDriveParams, _belt_evaluate, _belt_evaluate_batch)


def _arms() -> StudyRig:
    from twinrig.study.arms import (ARMS_METRIC_UNITS, ArmsStudyParams, ArmsStudySpec,
                                    arms_evaluate)

    return StudyRig("arms", "two-stage", {}, _fields_of(ArmsStudyParams, {"force_margin": ""}),
                    dict(ARMS_METRIC_UNITS), ArmsStudyParams, arms_evaluate,
                    spec_type=ArmsStudySpec)


_RIGS: dict[str, Callable[[], StudyRig]] = {"belt": _belt, "arms": _arms}


def study_rig(name: str) -> StudyRig:
    """The study description of rig ``name``; ParameterError naming the rigs that have one."""
    try:
        make = _RIGS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"study.rig must be one of {', '.join(_RIGS)} (the rigs studies "
                             f"know), got {name!r}") from None
    return make()
