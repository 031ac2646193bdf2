"""The belt-driven machine in the CLI: planning options, run metrics, recording, scenarios.

This module is the reference implementation of the rig-module interface described in
:mod:`twinrig.rigs`. Its one planner is the table's ``belt/trapezoid`` (:mod:`planners.api`),
for the command line and the scenarios alike.
"""

from __future__ import annotations

import argparse
import functools
import math
from pathlib import Path

from models.belt import BeltDriveParams
from planners.api import planner
from planners.belt import BeltMoveSpec
from planners.plan import Plan, rig_params
from sim.belt_metrics import (DEFAULT_BAND, MEASURED_ONLY, BeltRunMetrics, belt_metrics,
                              belt_run_signals)
from sim.belt_scene import scene_for_plan
from sim.recording_belt import record_belt
from sim.run import Run
from sim.scene import Scene
from models import rigs as registry
from twinrig.rigs.base import Rig
from twinrig.scenario import Scenario, Tolerance

NAME = "belt"
SCENE = registry.rig(NAME).scene
HELP = registry.rig(NAME).help

#: The belt's planner in :data:`planners.api.PLANNERS` (trapezoid or step, compensated or not).
PLANNER = "trapezoid"
#: Simulated time after every belt plan, s: long enough for the uncompensated load to settle.
SETTLE = 1.0


def plan_spec(spec: BeltMoveSpec) -> Plan:
    """The plan of ``spec`` by the table's belt planner (:data:`PLANNER`)."""
    return planner(NAME, PLANNER).plan(spec).plan


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    d = BeltMoveSpec(q_to=1.0)
    bp = BeltDriveParams()
    p.add_argument("--to", dest="q_to", type=float, required=True, metavar="RAD",
                   help="target motor/load position, rad")
    p.add_argument("--from", dest="q_from", type=float, default=d.q_from, metavar="RAD",
                   help=f"start position, rad (default {d.q_from:g})")
    p.add_argument("--vmax", type=float, default=d.v_max, metavar="RAD/S",
                   help=f"velocity limit, rad/s (default {d.v_max:g}, Table 2.1)")
    p.add_argument("--amax", type=float, default=d.a_max, metavar="RAD/S2",
                   help=f"acceleration limit, rad/s² (default {d.a_max:g}, Table 2.1)")
    p.add_argument("--gamma", type=float, default=d.gamma, metavar="RAD/S",
                   help=f"the 4 coincident poles of H(s), rad/s, < 0 (default {d.gamma:g}, Table 2.1)")
    p.add_argument("--ts", type=float, default=d.ts, metavar="S",
                   help=f"sampling time T, s (default {d.ts:g} = 125 µs, the COSMOS interface)")
    p.add_argument("--profile", choices=("trapezoid", "step", "chirp", "scurve"), default="trapezoid",
                   help="minimum-time trapezoid (eqs. 2.3-2.5), a step at t = ts, chirp: an "
                        "identification excitation about --from of amplitude up to |--to − --from| "
                        "within --vmax/--amax (with --no-compensation), or scurve: ruckig's "
                        "jerk-limited move (not from the thesis; default trapezoid)")
    add_identification_arguments(p, d)
    p.add_argument("--step-duration", type=float, default=d.step_duration, metavar="S",
                   help=f"length of a step plan, s (default {d.step_duration:g})")
    p.add_argument("--no-compensation", action="store_true",
                   help="send the planned reference itself instead of the modified taught data")
    p.add_argument("--torque-limit", type=float, default=None, metavar="NM",
                   help="refuse a plan whose command asks more motor torque, N·m (default: report only)")
    p.add_argument("--speed-limit", type=float, default=None, metavar="RAD/S",
                   help="refuse a plan whose command asks more motor speed, rad/s (default: report only)")
    g = p.add_argument_group("belt-drive parameters (Table 2.1; J_M, J_L are our defaults: "
                             "docs/readings.md §1.1)")
    for name, unit in (("K_p", "1/s"), ("K_vg", "N·m·s/rad"), ("K_L", "N·m/rad"),
                       ("D_L", "N·m·s/rad"), ("J_M", "kg·m²"), ("J_L", "kg·m²")):
        g.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float,
                       default=getattr(bp, name), metavar="VALUE",
                       help=f"{name}, {unit} (default {getattr(bp, name):g})")


def add_identification_arguments(p: argparse.ArgumentParser, d: BeltMoveSpec) -> None:
    """The chirp's, the shaper's and the S-curve's options, and ``--params FILE`` (issue 13:
    identify, then plan with the fit; what a user would pick instead of the compensator)."""
    p.add_argument("--chirp-f0", type=float, default=d.chirp_f0, metavar="HZ",
                   help=f"chirp start frequency, Hz (default {d.chirp_f0:g})")
    p.add_argument("--chirp-f1", type=float, default=d.chirp_f1, metavar="HZ",
                   help=f"chirp end frequency, Hz (default {d.chirp_f1:g}; above the belt mode)")
    p.add_argument("--chirp-duration", type=float, default=d.chirp_duration, metavar="S",
                   help=f"chirp length, s (default {d.chirp_duration:g})")
    p.add_argument("--shaper", choices=("none", "zv", "zvd", "ei"), default=d.shaper,
                   help="shape the reference with this input shaper tuned to the model's belt "
                        "mode (not from the thesis; default none)")
    p.add_argument("--jerk", type=float, default=d.jerk, metavar="RAD/S3",
                   help=f"jerk limit of --profile scurve, rad/s³ (default {d.jerk:g})")
    p.add_argument("--params", dest="params_file", default=None, metavar="FILE",
                   help="belt parameters from this file (twinrig identify belt writes one); "
                        "the parameter options below override single values")


def params_from_args(args: argparse.Namespace) -> BeltDriveParams:
    names = ("K_p", "K_vg", "K_L", "D_L", "J_M", "J_L")
    if getattr(args, "params_file", None):
        from dataclasses import replace

        from twinrig.study.identify_cmd import read_params_file

        base, default = read_params_file(args.params_file), BeltDriveParams()
        # an option left at its default keeps the file's value; one given differently wins
        return replace(base, **{n: getattr(args, n) for n in names
                                if getattr(args, n) != getattr(default, n)})
    return BeltDriveParams(K_p=args.K_p, K_vg=args.K_vg, K_L=args.K_L, D_L=args.D_L,
                           J_M=args.J_M, J_L=args.J_L)


def plan_from_args(args: argparse.Namespace) -> Plan:
    spec = BeltMoveSpec(q_to=args.q_to, q_from=args.q_from, v_max=args.vmax, a_max=args.amax,
                        ts=args.ts, gamma=args.gamma, compensate=not args.no_compensation,
                        profile=args.profile, step_duration=args.step_duration,
                        chirp_f0=args.chirp_f0, chirp_f1=args.chirp_f1,
                        chirp_duration=args.chirp_duration, shaper=args.shaper, jerk=args.jerk,
                        torque_limit=args.torque_limit, speed_limit=args.speed_limit,
                        params=params_from_args(args))
    return plan_spec(spec)


def params_of(plan: Plan) -> BeltDriveParams:
    """The belt parameters a plan was made for (``params["rig"]``, or ``"belt"`` in older
    folders; defaults for a plan that names none)."""
    return rig_params(plan, BeltDriveParams, BeltDriveParams())


def scene_for(plan: Plan) -> Scene:
    """The belt scene carrying the plan's parameter set (the registered scene_for)."""
    return scene_for_plan(plan)


def settle_time(plan: Plan) -> float:
    return SETTLE


def run_metrics(plan: Plan, run: Run) -> dict:
    return belt_metrics(plan, run, params_of(plan)).as_dict()


def metric_units(plan: Plan) -> dict[str, str]:
    """The unit of each :func:`run_metrics` name (:class:`BeltRunMetrics`' own)."""
    return BeltRunMetrics.units()


def run_signals(plan: Plan, run: Run) -> dict:
    """Extra columns for run.csv (reference, load error, derived velocity/acceleration)."""
    return belt_run_signals(plan, run, params_of(plan))


def record(plan: Plan, run: Run | None, path: Path | None, spawn: bool = False,
           camera: bool = False) -> None:
    record_belt(plan, run, path, spawn, params_of(plan), camera)


def summary(plan: Plan) -> list[str]:
    """Lines printed after planning."""
    m = plan.metrics
    dem = m.get("command_demand", {})
    lines = [f"move time {m.get('move_time', 0):.6g} s"
             + (" (triangular)" if m.get("triangular") else ""),
             f"command asks: peak motor torque {dem.get('peak_torque', float('nan')):.4g} N·m, "
             f"peak motor speed {dem.get('peak_motor_speed', float('nan')):.4g} rad/s, "
             f"peak command rate {dem.get('peak_input_rate', float('nan')):.4g} rad/s"]
    return lines


# --------------------------------------------------------------------- scenarios
_TOL = {
    "move_time": Tolerance(1e-9, 1e-12),
    "velocity_spike": Tolerance(2e-2, 1e-6),
    "spike_time": Tolerance(0.0, 2e-3),
    "velocity_spike_derived": Tolerance(2e-2, 1e-6),
    "peak_motor_velocity": Tolerance(1e-3, 1e-6),
    "peak_motor_acc_filtered": Tolerance(1e-2, 1e-3),
    "peak_tracking_error": Tolerance(1e-3, 1e-7),
    "error_at_move_end": Tolerance(1e-3, 1e-7),
    # the thesis's claims live in these three: tolerances well below the compensated values
    # (1e-11 … 3e-6 rad), so a compensator that starts to leave vibration or error fails
    "final_error": Tolerance(0.05, 1e-9),
    "residual_vibration": Tolerance(0.05, 1e-12),
    "belt_mode_peak": Tolerance(0.05, 1e-9),
    "overshoot": Tolerance(0.05, 1e-9),
    "settling_time": Tolerance(0.0, 2e-3),
    "peak_motor_torque": Tolerance(1e-3, 1e-7),
}
_UNITS = BeltRunMetrics.units()       # the typed metrics declare them
_MOVES = (
    ("2pi_fast", "2π rad at the thesis limits, 24 rad/s, 4314 rad/s²",
     dict(q_to=2 * math.pi, v_max=24.0, a_max=4314.0)),
    ("short", "0.1 rad, short enough to be triangular",
     dict(q_to=0.1, v_max=24.0, a_max=4314.0)),
    ("2pi_slow", "2π rad at low speed, 2.4 rad/s, 431.4 rad/s²",
     dict(q_to=2 * math.pi, v_max=2.4, a_max=431.4)),
    ("step", "0.1 rad step", dict(q_to=0.1, profile="step")),
)


def _evaluate(plan: Plan, run: Run) -> dict:
    m = run_metrics(plan, run)
    m.pop("band", None)
    for k in MEASURED_ONLY:                        # measured runs only; regress simulates
        m.pop(k, None)
    return m


def scenarios() -> list[Scenario]:
    out = []
    for key, desc, kw in _MOVES:
        for comp in (True, False):
            variant = "comp" if comp else "uncomp"
            spec = BeltMoveSpec(compensate=comp, **kw)
            out.append(Scenario(
                name=f"belt.{key}.{variant}", rig=NAME,
                description=f"{desc} — {'compensated' if comp else 'uncompensated'} "
                            f"(settling band ±{DEFAULT_BAND:g} rad)",
                make_plan=functools.partial(plan_spec, spec),
                evaluate=_evaluate, tolerances=_TOL, units=_UNITS, settle=SETTLE,
                group=f"belt.{key}", variant=variant))
    return out


class BeltRig(Rig):
    """The belt rig's CLI glue (the module functions above)."""

    NAME = NAME
    add_plan_arguments = staticmethod(add_plan_arguments)
    plan_from_args = staticmethod(plan_from_args)
    settle_time = staticmethod(settle_time)
    run_metrics = staticmethod(run_metrics)
    metric_units = staticmethod(metric_units)
    record = staticmethod(record)
    scenarios = staticmethod(scenarios)
    run_signals = staticmethod(run_signals)
    summary = staticmethod(summary)


RIG = BeltRig()
