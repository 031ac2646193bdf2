"""The two Performer-style arms in the CLI (thesis ch. 3): planning, run metrics, Table 3.2.

``twinrig plan arms --locus {s,v,FILE.csv,FILE.svg,FILE.dxf} --planner {two-stage,
single-appendix-e,single-optimal,single-specified,coop-optimal}``; ``twinrig sim arms``;
``twinrig compare arms`` reproduces Table 3.2 as docs/readings.md §1.2 defines it
(:mod:`twinrig.tables.table_3_2`).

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
from twinrig.report import Progress, end_line
from twinrig.rigs.coop import CoopRig, print_progress
from twinrig.rigs.locus_args import add_locus_arguments, arms_room, check_locus_size, locus_from_args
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
            "mode": args.mode, "n_grid": args.n_grid, **coop_optimal_values(args)}


def coop_optimal_values(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``coop-optimal`` by its spec's field names (issue 11)."""
    return {"evaluations": args.coop_evaluations, "stages": args.coop_stages,
            "smoothing": args.coop_smoothing}


def _stages(text: str) -> tuple[int, ...]:
    """``--coop-stages 2,4,8,16`` → (2, 4, 8, 16) (checked by the spec)."""
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated interval counts such as "
                                         f"2,4,8,16, got {text!r}") from None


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
           f"knots {m['max_interp_error'] * 1e3:.3g} mm (bound "
           f"{m.get('interp_error_bound', float('nan')) * 1e3:.3g} mm)"]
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


#: the regression's setting of ``coop-optimal``: two stages of 150 evaluations (≈3 s of
#: planning instead of ≈15 s; the full search is ``twinrig plan arms --planner coop-optimal``)
COOP_OPTIMAL_STAGES, COOP_OPTIMAL_EVALUATIONS = (2, 4), 150


def coop_optimal_scenario(loc: Locus) -> Scenario:
    """The cooperative minimum time on ``loc`` (issue 11) in the regression's reduced
    setting, played in MuJoCo. The optimiser's path can depend on the last bits of floating
    point on another machine, so the figures that follow the plan's shape are held to 0.5 %
    (duration) and 2 % (errors, knot-level peak) instead of to rounding."""
    from planners.arm_coop_optimal import CoopOptimalSpec

    tol = {**_TOL, "duration": Tolerance(5e-3, 0.0), "peak_acc_knot": Tolerance(2e-2, 1e-6),
           "peak_acc_sample": Tolerance(2e-3, 1e-6), "model2.max_err_x": Tolerance(2e-2, 2e-6),
           "model2.max_err_y": Tolerance(2e-2, 2e-6)}
    return Scenario(name="arms.min_time.coop_optimal", rig=NAME,
                    description="S, cooperative minimum time of both arms (coop-optimal, "
                                "limits at every sample; 2 stages x 150 evaluations)",
                    make_plan=lambda: plan_with("coop-optimal",
                                                CoopOptimalSpec(loc, stages=COOP_OPTIMAL_STAGES,
                                                                evaluations=COOP_OPTIMAL_EVALUATIONS)),
                    evaluate=_evaluate, tolerances=tol, units=_UNITS, settle=SETTLE,
                    simulate=True, group="arms.min_time", variant="coop_optimal")


def coop_optimal_summary(plan: Plan) -> list[str]:
    """What ``twinrig plan`` prints of a coop-optimal plan besides the peaks: the split, the
    certificate, which limit is active where, the planning time (all from plan.json)."""
    m = plan.metrics
    act = ", ".join(f"{k[len('active.'):]} {v * 100:.0f} %" for k, v in m.items()
                    if k.startswith("active.") and v > 0)
    spans = plan.params.get("active_limits", [])
    return [f"split: best constant w = {m['constant_split_w']:.3f} ({m['constant_split_time']:.3f} s "
            f"on the search grid), optimised curve: A's mean share {m['mean_share_A']:.3f}",
            f"lower bound (relaxation) {m['lower_bound']:.3f} s: at most "
            f"{m['optimality_gap_max'] * 100:.1f} % above the optimum",
            f"at a limit (>= 97 %, share of samples): {act}",
            f"  {len(spans)} intervals in plan.json params.active_limits; slowdown after the "
            f"sample check {m['slowdown']:.5f}, worst ratio {m['limit_ratio']:.5f}",
            f"planning {m['planning_wall_time']:.1f} s wall, {m['evaluations']} TOPP "
            f"evaluations ({m['optimiser_stop']})"]


# ------------------------------------------------------------------------- the glue
class ArmsRig(CoopRig[DualArmParams, ArmRunMetrics]):
    """The arms rig's CLI glue."""

    NAME = NAME
    SETTLE = SETTLE
    signals_of = staticmethod(arm_run_signals)
    metrics_of = staticmethod(arm_metrics)
    METRICS = ArmRunMetrics
    RECORDER = "sim.recording_arms:record_arms"

    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None:
        add_locus_arguments(p)
        p.add_argument("--planner", choices=PLANNERS, default="two-stage",
                       help="two-stage cooperative planner (sec. 3.4), single-robot minimum time "
                            "(Appendix E), its exact optimum (toppra), robot A alone on the "
                            "specified trajectory, or both arms' cooperative minimum time "
                            "(coop-optimal) (default two-stage)")
        p.add_argument("--radius", type=float, default=0.01, metavar="M",
                       help="S-locus arc radius r_s, m (default 0.01)")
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
        g3 = p.add_argument_group("cooperative minimum time (coop-optimal, issue 11)")
        g3.add_argument("--coop-evaluations", type=int, default=700, metavar="N",
                        help="TOPP evaluations of the split optimiser per stage; 0 keeps the "
                             "best constant split (default 700)")
        g3.add_argument("--coop-stages", type=_stages, default=(2, 4, 8, 16), metavar="N,N,...",
                        help="spline intervals of the split curve per stage, each a multiple "
                             "of the one before (default 2,4,8,16)")
        g3.add_argument("--coop-smoothing", type=float, default=0.02, metavar="S",
                        help="soft-minimum temperature of the search's TOPP, relative to the "
                             "minimum; 0 searches on the exact time (default 0.02)")

    def plan_from_args(self, args: argparse.Namespace) -> Plan:
        loc = locus_from_args(args)
        info = planner(NAME, args.planner)
        rig = rig_with_limit(args.joint_amax)
        check_locus_size(loc, arms_room(rig), "what the two arms can reach together")
        spec = info.spec_from(spec_values(args, loc, rig))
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
        if "split" in plan.params:
            lines.extend(coop_optimal_summary(plan))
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
            coop_optimal_scenario(loc),
        ]

    def add_compare_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("--iterations", type=int, default=8,
                       help="bisection steps for the fastest cooperative trapezoid (default 8)")
        p.add_argument("--node-budget", type=int, default=4000,
                       help="node budget of each bisection attempt (default 4000)")
        p.add_argument("--cache", default=None, metavar="FILE.json",
                       help="cache the bisection result in this file (default: no cache)")
        p.add_argument("--json", default=None, metavar="FILE.json", help="also write the table as JSON")
        p.add_argument("--coop-evaluations", type=int, default=700, metavar="N",
                       help="the cooperative optimum's evaluations per stage in the "
                            "like-for-like rows (default 700, the planner's)")

    def compare(self, args: argparse.Namespace) -> int:
        """Table 3.2: task completion time (minimum time) and maximum X/Y error (equal time),
        one arm vs the pair, ours beside the thesis's."""
        with Progress("comparing") as prog:
            r = table_3_2(args.iterations, args.node_budget,
                          Path(args.cache) if args.cache else None, progress=prog,
                          coop_evaluations=args.coop_evaluations)
            prog.done()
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
