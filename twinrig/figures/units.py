"""The unit of a metric, for the report's tables: declared where the code declares it, else
read from the metric's name by rules that hold for every metric twinrig writes; "" when
neither says (the table then shows no unit rather than a guess).

Sources, in order:

1. units given with the metrics (``metrics.json``'s ``"metric_units"``, written from each typed
   metrics class's ``units()``; ``"units"`` in older folders; a regression scenario's units);
2. the rigs' metric definitions: the belt's :class:`sim.belt_metrics.BeltRunMetrics`
   (documented in its module), the cooperative rigs' errors (m), force use (1), and the plan
   metrics the planners write (listed in :data:`EXACT`);
3. name rules (:data:`SUFFIX`): ``*_time``/``*duration`` s, ``*_deg`` deg, ``*ratio*`` and
   ``*fraction*`` 1, ``<joint>.peak_velocity`` the joint's unit per second, … with the
   joint's unit from the rig's registered description (:mod:`models.rigs`).
"""

from __future__ import annotations

from typing import Mapping

from hw.guard import TIMING_UNITS

def _run_metric_units() -> dict[str, str]:
    """The run metrics' units as their typed classes declare them (``units()`` of
    :mod:`sim.belt_metrics`, :mod:`sim.arm_metrics`, :mod:`sim.gantry_metrics`; "-" read as
    "1"), except ``final_error``, whose unit is the rig's (rad or m; :func:`metric_unit`)."""
    from sim.arm_metrics import ArmRunMetrics
    from sim.belt_metrics import BeltRunMetrics
    from sim.gantry_metrics import GantryRunMetrics

    out: dict[str, str] = {}
    for cls in (BeltRunMetrics, ArmRunMetrics, GantryRunMetrics):
        out.update({k: "1" if u == "-" else u for k, u in cls.units().items()})
    out.pop("final_error", None)
    return out


#: Metrics whose unit is fixed by definition, whatever the rig (SI; "1" dimensionless): the
#: run metrics from their classes, the plan and lab metrics no class declares listed here.
EXACT: Mapping[str, str] = {
    **_run_metric_units(),
    # belt plan (planners/belt.py)
    "band": "rad",
    "peak_reference_velocity": "rad/s", "peak_reference_acceleration": "rad/s²",
    "t_acc": "s", "t_cruise": "s", "v_peak": "rad/s", "triangular": "",
    "command_demand.peak_torque": "N·m", "command_demand.t_peak_torque": "s",
    "command_demand.peak_motor_speed": "rad/s", "command_demand.t_peak_motor_speed": "s",
    "command_demand.peak_motor_acc": "rad/s²", "command_demand.peak_input_rate": "rad/s",
    "acceleration_switch_times": "s",
    # arms plans (planners/two_stage.py, arm_single.py, arm_optimal.py) and scenarios
    "peak_acc_knot": "rad/s²", "peak_acc_sample": "rad/s²", "acceleration_limit": "rad/s²",
    "spec_duration": "s", "lead_in": "s", "max_knot_error": "m", "max_interp_error": "m",
    "fairness": "rad/s", "fairness_ratio": "1",
    "nodes_expanded": "1", "deletions": "1", "deepest_segment": "1", "n_segments": "1",
    "grid_points": "1", "slowdown": "1", "limit_ratio": "1", "raw_duration": "s",
    "peak_rel_speed": "m/s", "A.peak_ee_speed": "m/s", "B.peak_ee_speed": "m/s",
    # gantry plans (planners/gantry_*.py) and scenarios
    "completion_time": "s", "fold_backs": "1", "end_fold_backs": "1",
    "max_fold_back_degree": "1", "fold_backs_A": "1", "fold_backs_B": "1",
    "knots_evaluated": "1", "landing_rollouts": "1", "short_landings": "1",
    "stoppage_velocity_hops": "1", "peak_acceleration_ratio": "1", "fairness_min": "1",
    "fairness_max": "1", "fairness_overall": "1", "ratio_to_optimum": "1",
    # lab runs (twinrig/commands_hw.py)
    **TIMING_UNITS,
}

#: Nested metrics (a dict by joint or robot, flattened as ``<name>.<key>``) and their unit.
PREFIX: tuple[tuple[str, str], ...] = (
    ("peak_knot_acceleration_ratio.", "1"), ("peak_sample_acceleration_ratio.", "1"),
    ("peak_knot_acceleration.", "rad/s²"), ("peak_sample_acceleration.", "rad/s²"),
    ("peak_interp_acceleration.", "rad/s²"), ("peak_ee_speed_knot.", "m/s"),
    ("peak_ee_speed_sample.", "m/s"), ("stoppage_velocity_m_s.", "m/s"),
)

#: Name endings and the unit they mean; ``{u}`` is the joint's position unit (rad or m).
SUFFIX: tuple[tuple[str, str], ...] = (
    ("wall_time_s", "s"), ("wall_time", "s"), ("_duration", "s"), ("duration", "s"),
    ("_time", "s"), ("_deg", "deg"), ("_ratio", "1"), ("_ratio_to_limit", "1"),
    ("ratio_sample", "1"),
    ("ratio_knot", "1"), ("_fraction", "1"),
    (".max_following_error", "{u}"), (".final_error", "{u}"),
    (".peak_velocity", "{u}/s"), (".peak_vel", "{u}/s"),
    (".peak_acceleration", "{u}/s²"), (".peak_acc_sample", "{u}/s²"),
    (".peak_acc_knot", "{u}/s²"),
)


def _joint_unit(rig: str, name: str) -> str | None:
    from models import rigs

    if rig not in rigs.names():
        return None
    d = rigs.rig(rig)
    for j in d.joints:
        if name.startswith(j + "."):
            return d.unit(j)
    return None


def metric_unit(rig: str, name: str, declared: Mapping[str, str] | None = None) -> str:
    """The unit of metric ``name`` of a ``rig`` plan or run ("" when nothing says).

    ``declared`` (a writer's own units) wins. ``final_error`` is m on the cooperative rigs
    (the relative position's) and rad on the belt (the load's)."""
    if declared and declared.get(name):
        return "1" if declared[name] == "-" else str(declared[name])
    base = name.removeprefix("model2.")
    if base == "final_error":
        return "rad" if rig == "belt" else ("m" if rig in ("arms", "gantry") else "")
    if base in EXACT:
        return EXACT[base]
    for prefix, unit in PREFIX:
        if base.startswith(prefix):
            return unit
    if base.startswith("peak_velocity."):       # the arms' plans: by joint
        ju = _joint_unit(rig, base.removeprefix("peak_velocity.") + ".")
        return f"{ju}/s" if ju else ""
    for suffix, unit in SUFFIX:
        if base.endswith(suffix):
            if "{u}" in unit:
                ju = _joint_unit(rig, base)
                return unit.replace("{u}", ju) if ju else ""
            return unit
    return ""
