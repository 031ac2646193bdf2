"""The two Performer-style arms in the CLI (thesis ch. 3): planning, run metrics, Table 3.2.

``twinrig plan arms --locus {s,v,FILE.csv} --planner {two-stage,single-appendix-e,
single-optimal,single-specified}``; ``twinrig sim arms``; ``twinrig compare arms`` reproduces
Table 3.2 as SPEC.md §1.2 defines it (:mod:`twinrig.tables.table_3_2`).

The planners are the table's (:data:`planners.api.PLANNERS` ``["arms"]``): ``--planner``
offers its names, ``plan_from_args`` builds the chosen planner's spec from the options (each
spec takes the options that are its fields) and the scenarios plan through it too.

Run metrics are :class:`sim.arm_metrics.ArmRunMetrics` (the errors in X and Y and the contour
error from MuJoCo and under the 2nd-order servo model, the rigid plate, force use). The glue
is :class:`ArmsRig`; the module-level ``plan_from_args``, ``run_metrics``, ``record``, … are
its instance's methods, kept for scripts and tests, as are ``two_stage_plan`` and
``fastest_cooperative`` (from :mod:`twinrig.tables.table_3_2`; ``bench/bench_arms.py`` imports
them from here).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

from models import rigs as registry
from models.arm import DualArmParams
from planners.api import planner, planner_names
from planners.arm_optimal import SingleOptimalSpec
from planners.arm_single import SingleArmSpec
from planners.coop_trajectory import A_MAX_C, V_MAX_C
from planners.locus import Locus, s_locus
from planners.plan import Plan, rig_params
from planners.specs import SingleSpecifiedSpec
from sim.arm_metrics import ArmRunMetrics, arm_metrics, arm_run_signals
from sim.run import Run
from twinrig.report import end_line
from twinrig.rigs.coop import CoopRig, make_locus, print_progress
from twinrig.scenario import Scenario, Tolerance
from twinrig.tables import write_json
from twinrig.tables.table_3_2 import fastest_cooperative, peaks, render, table_3_2, two_stage_plan

NAME = "arms"
SCENE = registry.rig(NAME).scene
HELP = registry.rig(NAME).help

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")
#: the arms' planners, in table order (:data:`planners.api.PLANNERS`)
PLANNERS = planner_names(NAME)
#: simulated time after every arm plan, s (the servo lag 1/K_p ≈ 67 ms decays well within it)
SETTLE = 0.5


# ------------------------------------------------------------------------- planning
def rig_with_limit(joint_amax: float) -> DualArmParams:
    """The default rig with every joint's acceleration limit set to ``joint_amax`` (rad/s²)."""
    import dataclasses

    d = DualArmParams()
    return DualArmParams(a=dataclasses.replace(d.a, a_max=joint_amax),
                         b=dataclasses.replace(d.b, a_max=joint_amax))


def spec_values(args: argparse.Namespace, locus: Locus, rig: DualArmParams) -> dict[str, Any]:
    """The planning options by the spec field names the arms' planners use (each spec takes
    the ones that are its fields, :meth:`planners.api.PlannerInfo.spec_from`)."""
    return {"arms": rig, "rig": rig, "locus": locus, "v_max": args.vmax, "a_max": args.amax,
            "T": args.segment_time, "Ts": args.ts, "ts": args.ts, "f": args.joint_amax,
            "grid": args.grid, "allowance": args.allowance, "node_budget": args.node_budget,
            "fairness": args.fairness, "ee_speed_max": args.ee_speed_max, "delta": args.delta,
            "mode": args.mode, "n_grid": args.n_grid}


def _plan_fastest(args: argparse.Namespace, spec: Any) -> Plan:
    """``--fastest``: the two-stage plan at the largest speed factor that plans."""
    from models.errors import ParameterError
    from planners.two_stage_fastest import fastest_factor

    if args.planner != "two-stage":
        raise ParameterError(f"--fastest needs --planner two-stage, got --planner {args.planner}")
    try:
        return fastest_factor(spec, progress=print_progress).result.plan
    finally:
        end_line()


def _search_lines(plan: Plan) -> list[str]:
    """The two-stage search's statistics and the speed factor, when the plan has them."""
    m = plan.metrics
    if "nodes_expanded" not in m:
        return []
    out = [f"search: {m['nodes_expanded']} nodes expanded, {m.get('backtracks', 0)} "
           f"backtracks, {len(m.get('search_attempts', ()))} attempt(s); locus error between "
           f"knots {m['max_interp_error'] * 1e3:.3f} mm (bound "
           f"{m.get('interp_error_bound', float('nan')) * 1e3:.3f} mm)"]
    if "fastest_factor" in m:
        out.append(f"fastest speed factor {m['fastest_factor']:.4f} (v_max^c "
                   f"{plan.params['v_max_c']:.4g} m/s, a_max^c {plan.params['a_max_c']:.4g} m/s²)")
    return out


def plan_with(name: str, spec: Any) -> Plan:
    """The plan of ``spec`` by the table's arms planner ``name``."""
    return planner(NAME, name).plan(spec).plan


# ------------------------------------------------------------------------- scenarios
_UNITS = {"coop_trajectory_duration": "s", "duration": "s", "max_err_x": "m", "max_err_y": "m",
          "max_contour_error": "m",
          "model2.max_err_x": "m", "model2.max_err_y": "m", "peak_acc_knot": "rad/s²",
          "peak_acc_sample": "rad/s²", "saturated_fraction": "-", "final_error": "m"}
_TOL = {"coop_trajectory_duration": Tolerance(0.0, 1e-6), "duration": Tolerance(0.0, 1e-9),
        "max_err_x": Tolerance(2e-2, 2e-6),
        "max_err_y": Tolerance(2e-2, 2e-6), "max_contour_error": Tolerance(2e-2, 2e-6),
        "model2.max_err_x": Tolerance(1e-6, 1e-9), "model2.max_err_y": Tolerance(1e-6, 1e-9),
        "peak_acc_knot": Tolerance(1e-3, 1e-6), "peak_acc_sample": Tolerance(1e-3, 1e-6),
        "saturated_fraction": Tolerance(0.0, 0.02), "final_error": Tolerance(0.0, 1e-5)}


def _evaluate(plan: Plan, run: Run | None) -> dict[str, float]:
    out = {"duration": plan.duration, **peaks(plan)}
    if plan.planner == "two-stage":
        out["coop_trajectory_duration"] = float(plan.metrics["spec_duration"])
    if run is not None:
        rm = run_metrics(plan, run)
        for k in ("max_err_x", "max_err_y", "max_contour_error", "model2.max_err_x",
                  "model2.max_err_y", "saturated_fraction", "final_error"):
            out[k] = rm[k]
    return out


# ------------------------------------------------------------------------- the glue
class ArmsRig(CoopRig[DualArmParams, ArmRunMetrics]):
    """The arms rig's CLI glue."""

    NAME = NAME
    SETTLE = SETTLE
    signals_of = staticmethod(arm_run_signals)
    metrics_of = staticmethod(arm_metrics)
    RECORDER = "sim.recording_arms:record_arms"

    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("--locus", default="s", metavar="{s,v,FILE.csv}",
                       help="objective locus: the S (SPEC §1.4), the V (§1.3) or a CSV of points "
                            "(header x,y, metres; taken relative to its first point) (default s)")
        p.add_argument("--planner", choices=PLANNERS, default="two-stage",
                       help="two-stage cooperative planner (sec. 3.4), single-robot minimum time "
                            "(Appendix E), its exact optimum (toppra), or robot A alone on the "
                            "specified trajectory (default two-stage)")
        p.add_argument("--radius", type=float, default=0.01, metavar="M",
                       help="S-locus arc radius r_s, m (default 0.01)")
        p.add_argument("--corner-radius", type=float, default=0.005, metavar="M",
                       help="CSV locus: radius of the arc that replaces each corner, m (default 0.005)")
        p.add_argument("--vmax", type=float, default=V_MAX_C, metavar="M/S",
                       help=f"cooperative speed limit v_max^c (and the single arm's end-effector "
                            f"speed limit), m/s (default {V_MAX_C:g})")
        p.add_argument("--amax", type=float, default=A_MAX_C, metavar="M/S2",
                       help=f"cooperative tangential acceleration limit a_max^c, m/s² (default {A_MAX_C:g})")
        p.add_argument("--joint-amax", type=float, default=0.3, metavar="RAD/S2",
                       help="joint acceleration limit f of every joint, rad/s² (default 0.3)")
        p.add_argument("--ts", type=float, default=0.002, metavar="S",
                       help="sampling time T_s, s (default 0.002)")
        g = p.add_argument_group("two-stage planner (sec. 3.4)")
        g.add_argument("--segment-time", type=float, default=0.1, metavar="S",
                       help="segmentation time T, s, a multiple of T_s (default 0.1)")
        g.add_argument("--grid", type=int, default=21, metavar="N",
                       help="points per axis of robot A's k1, k2 grid (eq. 3.10), odd (default 21)")
        g.add_argument("--allowance", type=float, default=0.2, metavar="RAD/S2",
                       help="short-listing allowance of eq. 3.16, rad/s²; 'inf' switches it off "
                            "(default 0.2)")
        g.add_argument("--fairness", choices=("knot", "running"), default="knot",
                       help="what eq. 3.8 is evaluated on (default knot)")
        g.add_argument("--node-budget", type=int, default=20000, metavar="N",
                       help="most node expansions of the tree search (default 20000)")
        g.add_argument("--ee-speed-max", type=float, default=None, metavar="M/S",
                       help="bound each end effector's own knot-level speed, m/s (default none)")
        g.add_argument("--fastest", action="store_true",
                       help="plan at the largest factor on --vmax and --amax together that the "
                            "two-stage planner decomposes (bisection, as 'compare arms' does)")
        g2 = p.add_argument_group("single-robot planners (Appendix E and the optimum)")
        g2.add_argument("--delta", type=float, default=0.01,
                        help="Appendix E bisection tolerance δ on the index (default 0.01)")
        g2.add_argument("--mode", choices=("auto", "sections", "min"), default="auto",
                        help="Appendix E: literal S split ('sections') or forward/backward minimum "
                             "with switch points ('min', = 'auto') (default auto)")
        g2.add_argument("--n-grid", type=int, default=2000, metavar="N",
                        help="toppra grid intervals for single-optimal (default 2000)")

    def plan_from_args(self, args: argparse.Namespace) -> Plan:
        loc = make_locus(args.locus, args.radius, args.corner_radius)
        info = planner(NAME, args.planner)
        spec = info.spec_from(spec_values(args, loc, rig_with_limit(args.joint_amax)))
        if getattr(args, "fastest", False):
            return _plan_fastest(args, spec)
        try:
            return info.plan(spec, progress=print_progress).plan
        finally:
            end_line()       # the last progress line, if the planner reported any

    def summary(self, plan: Plan) -> list[str]:
        from planners.arm_single import joint_motion_metrics

        m = joint_motion_metrics(plan.t, {j: plan[j] for j in JOINTS}, plan.ts,
                                 {j: 1.0 for j in JOINTS}, 0.1)
        lines = [f"duration {plan.duration:.4f} s ({plan.planner})"] + _search_lines(plan)
        for j in JOINTS:
            lines.append(f"{j:8s} peak acc {m[f'{j}.peak_acc_knot']:.3f} rad/s² knot level, "
                         f"{m[f'{j}.peak_acc_sample']:.3f} rad/s² sample level")
        return lines

    def rig_of(self, plan: Plan) -> DualArmParams:
        """The rig a plan was made for, read back whole (``params["rig"]``, or ``"arms"`` in
        older folders; the default rig for a plan that names none)."""
        return rig_params(plan, DualArmParams, DualArmParams())

    def scenarios(self) -> list[Scenario]:
        loc = s_locus()

        def sc(name: str, description: str, variant: str, make_plan: Callable[[], Plan],
               simulate: bool = True) -> Scenario:
            return Scenario(name=name, rig=NAME, description=description, make_plan=make_plan,
                            evaluate=_evaluate, tolerances=_TOL, units=_UNITS,
                            settle=SETTLE if simulate else 0.0, simulate=simulate,
                            group=name.rsplit(".", 1)[0], variant=variant)
        return [
            sc("arms.equal_time.coop", "S, specified trajectory (2.68 s), two-stage "
               "decomposition between both arms", "coop",
               lambda: two_stage_plan(1.0).plan),
            sc("arms.equal_time.single", "S, specified trajectory (2.68 s), robot A alone "
               "(B holds still)", "single",
               lambda: plan_with("single-specified", SingleSpecifiedSpec(loc, lead_in=0.1))),
            sc("arms.min_time.appendix_e", "S, single-robot minimum time, Appendix E "
               "bisection", "appendix_e",
               lambda: plan_with("single-appendix-e", SingleArmSpec(loc))),
            sc("arms.min_time.coop", "S, fastest cooperative trapezoid the two-stage planner "
               "decomposes with each end effector within v_max^c (bisection on v_max^c, "
               "a_max^c together, 6 steps, 3000 nodes each)", "coop",
               lambda: two_stage_plan(
                   fastest_cooperative(iterations=6, node_budget=3000)["factor"],
                   ee_speed_max=V_MAX_C, node_budget=3000).plan),
            sc("arms.min_time.optimal", "S, single-robot exact time optimum (toppra)",
               "optimal", lambda: plan_with("single-optimal", SingleOptimalSpec(loc, n_grid=1000)),
               simulate=False),
        ]

    def add_compare_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("--iterations", type=int, default=8,
                       help="bisection steps for the fastest cooperative trapezoid (default 8)")
        p.add_argument("--node-budget", type=int, default=4000,
                       help="node budget of each bisection attempt (default 4000)")
        p.add_argument("--cache", default=None, metavar="FILE.json",
                       help="cache the bisection result in this file (default: no cache)")
        p.add_argument("--json", default=None, metavar="FILE.json", help="also write the table as JSON")

    def compare(self, args: argparse.Namespace) -> int:
        """Table 3.2: task completion time (minimum time) and maximum X/Y error (equal time),
        one arm vs the pair, ours beside the thesis's."""
        r = table_3_2(args.iterations, args.node_budget, Path(args.cache) if args.cache else None)
        print("\n".join(render(r)))
        if args.json:
            write_json(args.json, r)
        return 0


RIG = ArmsRig()

# the module-level names scripts and tests call: RIG's methods
add_plan_arguments, plan_from_args, summary, settle_time = (
    RIG.add_plan_arguments, RIG.plan_from_args, RIG.summary, RIG.settle_time)
rig_of, locus_of, run_signals, run_metrics, record, scenarios = (
    RIG.rig_of, RIG.locus_of, RIG.run_signals, RIG.run_metrics, RIG.record, RIG.scenarios)
