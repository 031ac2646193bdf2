"""The two XY gantries in the CLI (thesis ch. 4): minimum-time cooperative planning.

``twinrig plan gantry --locus {s,v,FILE.csv,FILE.svg,FILE.dxf} --planner {thesis,optimal,single,thesis-single}
[--amax A [--amax-b B]] [--fairness LO:HI|off] [--ts ...] --out DIR``; ``twinrig sim gantry``;
``twinrig compare gantry`` (Table 4.3 as the issue defines it, :mod:`twinrig.tables.table_4_3`).

Planners: ``thesis`` is the fold-back planner of sec. 4.3.2 (``planners.gantry_thesis``),
``optimal`` the exact cooperative optimum (``planners.gantry_optimal``), ``single`` the exact
optimum of robot A alone (B stopped), ``thesis-single`` the thesis planner with B stopped and
the fairness band off (the thesis's "ceasing the movement of one robot"). They are the table's
(:data:`planners.api.PLANNERS` ``["gantry"]``): ``--planner`` offers its names and
:func:`make_plan` (the command line, the scenarios, Table 4.3) builds the chosen planner's spec
and plans through it.

Run metrics are :class:`sim.gantry_metrics.GantryRunMetrics` (the achieved relative position
against the objective, the contour error, force use). The glue is :class:`GantryRig`; the
module-level ``plan_from_args``, ``run_metrics``, ``record``, … are its instance's methods,
kept for scripts and tests.
"""

from __future__ import annotations

import argparse
import functools
import dataclasses
import math

from models import rigs as registry
from models.errors import ParameterError
from models.gantry import DualGantryParams
from planners import api
from planners.api import Progress
from planners.gantry_common import JOINTS, FairnessBand
from planners.locus import Locus
from planners.plan import Plan, rig_params
from planners.specs import THESIS_MAX_STEPS
from sim.gantry_metrics import GantryRunMetrics, gantry_metrics, gantry_run_signals
from sim.run import Run
from twinrig.report import Progress as ProgressDisplay
from twinrig.report import end_line
from twinrig.rigs.coop import CoopRig, make_locus, print_progress
from twinrig.rigs.locus_args import (add_locus_arguments, check_locus_size, gantry_room,
                                     locus_from_args)
from twinrig.scenario import Scenario, Tolerance
from twinrig.tables import write_json
from twinrig.tables.table_4_3 import CASES, render, table_4_3

NAME = "gantry"
SCENE = registry.rig(NAME).scene
HELP = registry.rig(NAME).help

#: the gantries' planners, in table order (:data:`planners.api.PLANNERS`)
PLANNERS = api.planner_names(NAME)
#: simulated time after every plan, s (the servo lag 1/K_p ≈ 67 ms decays well within it)
SETTLE = 0.4
#: default per-axis acceleration limit per locus, m/s² (docs/readings.md §1.3)
DEFAULT_AMAX = {"s": 1.0, "v": 0.5}


# ------------------------------------------------------------------------- planning
def make_rig(a_max: float, a_max_b: float | None = None, ts: float = 0.002) -> DualGantryParams:
    """The default rig with the given per-axis limits (m/s²) and sampling time (s)."""
    rig = DualGantryParams().with_limits(a_max, a_max_b)
    return dataclasses.replace(rig, ts=ts)


def make_plan(locus: Locus, planner: str, rig: DualGantryParams,
              fairness: FairnessBand | None = FairnessBand(), n_grid: int = 3000,
              progress: Progress | None = None, max_steps: int = THESIS_MAX_STEPS) -> Plan:
    """Plan ``locus`` with one of :data:`PLANNERS`: its spec takes those of ``rig``,
    ``locus``, ``fairness`` (the cooperative planners), ``n_grid`` (the optimal ones) and
    ``max_steps`` (the thesis ones) that are its fields."""
    info = api.planner(NAME, planner)
    spec = info.spec_from({"rig": rig, "locus": locus, "fairness": fairness, "n_grid": n_grid,
                           "max_steps": max_steps})
    return info.plan(spec, progress=progress).plan


# ------------------------------------------------------------------------- scenarios
_UNITS = {"completion_time": "s", "peak_acceleration_ratio": "-", "fairness_min": "-",
          "fairness_max": "-", "max_contour_error": "m", "final_error": "m",
          "ratio_to_optimum": "-"}
_TOL = {"completion_time": Tolerance(0.0, 1e-9), "peak_acceleration_ratio": Tolerance(0.0, 1e-6),
        "fairness_min": Tolerance(0.0, 1e-6), "fairness_max": Tolerance(0.0, 1e-6),
        "max_contour_error": Tolerance(2e-2, 1e-7), "final_error": Tolerance(0.0, 1e-5),
        "ratio_to_optimum": Tolerance(0.0, 1e-6)}


def _optimum_time(loc_name: str, a: float) -> float:
    return make_plan(make_locus(loc_name), "optimal", make_rig(a)).duration


def _evaluator(loc_name: str, a: float):
    def evaluate(plan: Plan, run: Run | None) -> dict[str, float]:
        m = plan.metrics
        out = {"completion_time": plan.duration,
               "peak_acceleration_ratio": float(m["peak_acceleration_ratio"]),
               "fairness_min": float(m["fairness_min"]), "fairness_max": float(m["fairness_max"]),
               "ratio_to_optimum": plan.duration / _optimum_time(loc_name, a)}
        if run is not None:
            rm = run_metrics(plan, run)
            out["max_contour_error"] = rm["max_contour_error"]
            out["final_error"] = rm["final_error"]
        return out
    return evaluate


# ------------------------------------------------------------------------- the glue
def _scenario_plan(locus_name: str, planner: str, a_max: float) -> Plan:
    """A gantry scenario's plan: ``planner`` on the named locus at ``a_max`` m/s² per axis."""
    return make_plan(make_locus(locus_name), planner, make_rig(a_max))


class GantryRig(CoopRig[DualGantryParams, GantryRunMetrics]):
    """The gantry rig's CLI glue."""

    NAME = NAME
    SETTLE = SETTLE
    signals_of = staticmethod(gantry_run_signals)
    metrics_of = staticmethod(gantry_metrics)
    METRICS = GantryRunMetrics
    RECORDER = "sim.recording_gantry:record_gantry"

    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None:
        add_locus_arguments(p)
        p.add_argument("--planner", choices=PLANNERS, default="thesis",
                       help="thesis: fold-back planner of sec. 4.3.2; optimal: exact cooperative "
                            "optimum; single: exact optimum of robot A alone; thesis-single: the "
                            "thesis planner with B stopped (default thesis)")
        p.add_argument("--amax", type=float, default=None, metavar="M/S2",
                       help="per-axis acceleration limit of robot A, m/s² (default 1.0 for the S "
                            "and CSV loci, 0.5 for the V)")
        p.add_argument("--amax-b", type=float, default=None, metavar="M/S2",
                       help="per-axis acceleration limit of robot B, m/s² (default: A's)")
        p.add_argument("--fairness", default="0.35:0.65", metavar="LO:HI|off",
                       help="fairness band of eq. 4.15 on each robot's share of every step, or "
                            "'off' (default 0.35:0.65; ignored by single and thesis-single)")
        p.add_argument("--ts", type=float, default=0.002, metavar="S",
                       help="sampling (= segmentation) time T_s, s (default 0.002)")
        p.add_argument("--radius", type=float, default=0.01, metavar="M",
                       help="S-locus arc radius r, m (default 0.01)")
        p.add_argument("--n-grid", type=int, default=3000, metavar="N",
                       help="optimal/single: phase-plane grid intervals (default 3000)")
        p.add_argument("--max-steps", type=int, default=THESIS_MAX_STEPS, metavar="N",
                       help=f"thesis/thesis-single: knot evaluations before the planner gives "
                            f"up (default {THESIS_MAX_STEPS})")

    def plan_from_args(self, args: argparse.Namespace) -> Plan:
        loc = locus_from_args(args)
        a = args.amax if args.amax is not None else DEFAULT_AMAX.get(args.locus, 1.0)
        rig = make_rig(a, args.amax_b, args.ts)
        check_locus_size(loc, gantry_room(rig), "what the two gantries' travels allow together")
        try:
            return make_plan(loc, args.planner, rig, FairnessBand.parse(args.fairness),
                             args.n_grid, progress=print_progress, max_steps=args.max_steps)
        finally:
            end_line()       # the last progress line, if the planner reported any

    def summary(self, plan: Plan) -> list[str]:
        m = plan.metrics
        lines = [f"completion time {plan.duration:.4f} s ({plan.planner}), planned in "
                 f"{m.get('wall_time_s', float('nan')) * 1e3:.1f} ms"]
        for j in JOINTS:
            lines.append(f"{j:4s} peak |acc| {m[f'{j}.peak_acceleration']:.4f} m/s² "
                         f"({m[f'{j}.acceleration_ratio'] * 100:.2f} % of the limit), peak |vel| "
                         f"{m[f'{j}.peak_velocity']:.4f} m/s")
        lines.append(f"fairness (A's share per step) {m['fairness_min']:.3f} … {m['fairness_max']:.3f},"
                     f" overall {m['fairness_overall']:.3f}")
        if "fold_backs" in m:
            lines.append(f"fold-backs {m['fold_backs']} (at the end {m['end_fold_backs']}), deepest "
                         f"{m['max_fold_back_degree']}")
        return lines

    def rig_of(self, plan: Plan) -> DualGantryParams:
        """The rig a plan was made for, read back whole from ``params["rig"]`` (for a plan that
        names none, the default rig with the plan's ``a_max_A``, ``a_max_B`` and T_s). Its
        sampling time must be the plan's: ParameterError otherwise."""
        p = plan.params
        a = float(p.get("a_max_A", 1.0))
        rig = rig_params(plan, DualGantryParams, make_rig(a, float(p.get("a_max_B", a)), plan.ts))
        if not math.isclose(rig.ts, plan.ts, rel_tol=1e-12):
            raise ParameterError(f"gantry plan ({plan.planner}): plan.json params['rig'] has "
                                 f"ts = {rig.ts!r} s but the plan is sampled at ts = {plan.ts!r} s")
        return rig

    def scenarios(self) -> list[Scenario]:
        out = []
        for key, (title, loc_name, a) in CASES.items():
            for planner in PLANNERS:
                variant = planner.replace("-", "_")
                out.append(Scenario(
                    name=f"gantry.{key}.{variant}", rig=NAME,
                    description=f"{title} — {planner}", group=f"gantry.{key}", variant=variant,
                    make_plan=functools.partial(_scenario_plan, loc_name, planner, a),
                    evaluate=_evaluator(loc_name, a), tolerances=_TOL, units=_UNITS, settle=SETTLE))
        return out

    def add_compare_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("--fairness", default="0.35:0.65", metavar="LO:HI|off",
                       help="fairness band for the cooperative planners (default 0.35:0.65)")
        p.add_argument("--json", default=None, metavar="FILE.json", help="also write the table as JSON")

    def compare(self, args: argparse.Namespace) -> int:
        """Table 4.3 (its numbers are lost from the extracted thesis): single-gantry minimum time,
        the thesis cooperative planner and the exact cooperative optimum on the S (1 m/s²) and the
        V (0.5 m/s²), each as a ratio to the single-gantry time and to the optimum."""
        with ProgressDisplay("comparing") as prog:
            r = table_4_3(FairnessBand.parse(args.fairness), progress=prog)
            prog.done()
        print("\n".join(render(r)))
        if args.json:
            write_json(args.json, r)
        return 0


RIG = GantryRig()

# the module-level names scripts and tests call: RIG's methods
add_plan_arguments, plan_from_args, summary, settle_time = (
    RIG.add_plan_arguments, RIG.plan_from_args, RIG.summary, RIG.settle_time)
rig_of, locus_of, run_signals, run_metrics, record, scenarios = (
    RIG.rig_of, RIG.locus_of, RIG.run_signals, RIG.run_metrics, RIG.record, RIG.scenarios)
