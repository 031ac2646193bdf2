"""Table 3.2 of the thesis, our reading (docs/readings.md §1.2): the two arms, one robot vs the pair.

Minimum time: the single-robot minimum time (Appendix E bisection; its exact optimum and the
literal Appendix E beside it) against the fastest cooperative trapezoid the two-stage planner
can decompose with each end effector within v_max^c (:func:`fastest_cooperative`). Equal
time: the specified cooperative trajectory played by robot A alone and by the pair, with the
maximum error in X and Y from MuJoCo and under the 2nd-order servo model.

:func:`table_3_2` computes every figure, :func:`render` gives the lines ``twinrig compare
arms`` prints beside the thesis's (:data:`THESIS`). :func:`two_stage_plan` and
:func:`fastest_cooperative` are also the arms scenarios' and ``bench/``'s plans. Every plan
is made by the arms' planners of the table (:data:`planners.api.PLANNERS`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from models.arm_servo import JOINTS
from models.errors import InfeasibleError
from planners.api import PlanResult, Progress, ProgressReport, planner
from planners.arm_optimal import SingleOptimalSpec
from planners.arm_single import SingleArmSpec
from planners.coop_trajectory import A_MAX_C, V_MAX_C, CoopTrajectory
from planners.locus import Locus, s_locus
from planners.plan import Plan
from planners.specs import SingleSpecifiedSpec

if TYPE_CHECKING:
    from planners.two_stage import TwoStageSpec

#: the thesis's Table 3.2: completion times, s, and maximum errors in X and Y, m
THESIS = {"mono_time": 2.67, "coop_time": 2.38, "mono_err_x": 6.1e-3, "mono_err_y": 5.6e-3,
          "coop_err_x": 2.7e-3, "coop_err_y": 1.3e-3}


def peaks(plan: Plan, knot_T: float = 0.1) -> dict[str, float]:
    """Largest joint acceleration over all four joints at knot level (second differences at
    ``knot_T``) and at sample level (at ``plan.ts``), rad/s², computed the same way for every
    planner (``planners.arm_single.joint_motion_metrics``)."""
    from planners.arm_single import joint_motion_metrics

    m = joint_motion_metrics(plan.t, {j: plan[j] for j in JOINTS}, plan.ts,
                             {j: 1.0 for j in JOINTS}, knot_T)
    return {"peak_acc_knot": max(m[f"{j}.peak_acc_knot"] for j in JOINTS),
            "peak_acc_sample": max(m[f"{j}.peak_acc_sample"] for j in JOINTS)}


def _plan(name: str, spec: Any) -> Plan:
    """The plan of ``spec`` by the table's arms planner ``name``."""
    return planner("arms", name).plan(spec).plan


def _run_metrics(plan: Plan) -> dict[str, float]:
    """The arms rig's run metrics of ``plan`` played in MuJoCo (the one pipeline, the rig's
    settle time)."""
    from twinrig.pipeline import measure, play
    from twinrig.rigs import load

    rig = load("arms")
    return dict(measure(rig, plan, play(rig, plan, settle=rig.settle_time(plan))).metrics)


def two_stage_spec(factor: float = 1.0, ee_speed_max: float | None = None,
                   node_budget: int = 20000, locus: Locus | None = None) -> TwoStageSpec:
    """The two-stage planner's request for the cooperative trapezoid scaled by ``factor``
    (v_max^c and a_max^c together) on ``locus`` (default the S), the default rig otherwise;
    ``ee_speed_max`` bounds each end effector's own knot-level speed, m/s."""
    from planners.two_stage import TwoStageSpec

    return TwoStageSpec(locus=locus or s_locus(), v_max=V_MAX_C * factor,
                        a_max=A_MAX_C * factor, ee_speed_max=ee_speed_max,
                        node_budget=node_budget)


def two_stage_plan(factor: float = 1.0, ee_speed_max: float | None = None,
                   node_budget: int = 20000, locus: Locus | None = None) -> PlanResult:
    """The two-stage plan of :func:`two_stage_spec` by the table's ``arms/two-stage`` (its
    ``.plan`` and ``.stats``, the search's statistics by name)."""
    return planner("arms", "two-stage").plan(two_stage_spec(factor, ee_speed_max, node_budget,
                                                            locus))


def fastest_cooperative(hi: float = 2.0, iterations: int = 8, node_budget: int = 4000,
                        cache: Path | None = None) -> dict[str, Any]:
    """Bisection on the factor scaling v_max^c and a_max^c together: the largest the two-stage
    planner can still decompose with each end effector's own speed ≤ v_max^c (knot level).

    Capped at ``iterations`` bisection steps with a reduced node budget per attempt (a budget
    exhausted counts as "cannot decompose"); the result is cached as JSON in ``cache`` if given.
    Returns ``{"factor", "duration" (specified trajectory, s), "plan_duration", "attempts"}``.
    """
    key = {"hi": hi, "iterations": iterations, "node_budget": node_budget, "v": V_MAX_C,
           "a": A_MAX_C}
    if cache is not None and cache.is_file():
        try:
            d = json.loads(cache.read_text())
            if d.get("key") == key:
                return d["result"]
        except (json.JSONDecodeError, KeyError):
            pass
    attempts = []

    def ok(f: float) -> bool:
        try:
            two_stage_plan(f, ee_speed_max=V_MAX_C, node_budget=node_budget)
            attempts.append((f, True))
            return True
        except InfeasibleError:
            attempts.append((f, False))
            return False

    lo = 1.0
    if not ok(lo):
        raise InfeasibleError("the two-stage planner cannot decompose even the specified "
                              "trajectory with each end effector within v_max^c")
    h = hi
    if ok(h):
        lo = h
    else:
        for _ in range(iterations):
            mid = 0.5 * (lo + h)
            if ok(mid):
                lo = mid
            else:
                h = mid
    res = two_stage_plan(lo, ee_speed_max=V_MAX_C, node_budget=node_budget)
    out = {"factor": lo, "duration": CoopTrajectory(s_locus(), V_MAX_C * lo, A_MAX_C * lo).duration,
           "plan_duration": res.plan.duration, "attempts": attempts}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "result": out}, indent=1))
    return out


def table_3_2(iterations: int = 8, node_budget: int = 4000, cache: Path | None = None,
              simulate_runs: bool = True, progress: Progress | None = None) -> dict[str, Any]:
    """Every figure of our Table 3.2 (docs/readings.md §1.2), as a JSON-ready dict (:func:`render`
    prints it).

    Rows: ``equal.single``, ``equal.coop`` (the specified trajectory, one arm vs the pair),
    ``min.single_appendix_e``, ``min.single_appendix_e_literal``, ``min.single_optimal``,
    ``min.coop`` (minimum time), each with ``duration``, ``spec_duration`` (s) and
    :func:`peaks` (rad/s²); the equal-time rows with their run metrics from MuJoCo when
    ``simulate_runs``; ``fastest_coop`` (:func:`fastest_cooperative` with ``iterations``,
    ``node_budget``, ``cache``) and ``wall_time`` (s). ``progress`` gets a report before
    each of its nine steps.
    """
    steps = iter(enumerate(("two-stage plan of the specified trajectory",
                            "one arm on the specified trajectory", "Appendix E",
                            "Appendix E literally", "exact single-arm optimum",
                            "fastest cooperative trapezoid (bisection)",
                            "the fastest cooperative plan", "MuJoCo run of one arm",
                            "MuJoCo run of the pair")))

    def step() -> None:
        k, what = next(steps)
        if progress is not None:
            progress(ProgressReport(k / 9, f"Table 3.2: {what}"))

    t0 = time.perf_counter()
    out: dict[str, Any] = {}
    loc = s_locus()
    step()
    coop = two_stage_plan(1.0).plan
    lead = float(coop.metrics.get("lead_in", 0.1))
    step()
    mono_eq = _plan("single-specified", SingleSpecifiedSpec(loc, lead_in=lead))
    plans = {"equal.single": mono_eq, "equal.coop": coop}
    step()
    plans["min.single_appendix_e"] = _plan("single-appendix-e", SingleArmSpec(loc))
    # Appendix E literally: no maximum-velocity-curve cap, forward on one arc, backward on the
    # other (see planners/arm_single.py): far slower, printed so the additions are visible
    step()
    plans["min.single_appendix_e_literal"] = _plan(
        "single-appendix-e", SingleArmSpec(loc, mvc_cap=False, mode="sections"))
    step()
    plans["min.single_optimal"] = _plan("single-optimal", SingleOptimalSpec(loc))
    step()
    fc = fastest_cooperative(iterations=iterations, node_budget=node_budget, cache=cache)
    step()
    plans["min.coop"] = two_stage_plan(fc["factor"], ee_speed_max=V_MAX_C,
                                       node_budget=node_budget).plan
    out["fastest_coop"] = fc
    for k, p in plans.items():
        m = p.metrics
        out[k] = {"duration": p.duration, "spec_duration": m.get("spec_duration"), **peaks(p)}
    if simulate_runs:
        for k in ("equal.single", "equal.coop"):
            step()
            rm = _run_metrics(plans[k])
            out[k].update({x: rm[x] for x in ("max_err_x", "max_err_y", "max_contour_error",
                                              "model2.max_err_x", "model2.max_err_y",
                                              "model2.max_contour_error", "saturated_fraction",
                                              "peak_force_ratio",
                                              "rigid_plate.max_contour_error")})
    out["wall_time"] = time.perf_counter() - t0
    return out


def render(r: dict[str, Any]) -> list[str]:
    """The lines of Table 3.2 for :func:`table_3_2`'s result ``r``: ours, the thesis's in
    parentheses (times in s, errors in mm, peak accelerations in rad/s²)."""
    out: list[str] = []
    mm = 1e3
    eqs, eqc = r["equal.single"], r["equal.coop"]
    out.append("Table 3.2 — ours (thesis)")
    out.append(f"{'':34s}{'mono-robot':>22s}{'cooperative':>22s}")
    ms = r["min.single_appendix_e"]
    mo = r["min.single_optimal"]
    mc = r["min.coop"]
    out.append(f"{'min. time: completion [s]':34s}{ms['duration']:>14.3f} ({THESIS['mono_time']:.2f})"
               f"{mc['spec_duration']:>14.3f} ({THESIS['coop_time']:.2f})")
    out.append(f"{'   exact single-arm optimum [s]':34s}{mo['duration']:>14.3f}")
    out.append(f"{'   App. E literally (no MVC cap) [s]':34s}"
               f"{r['min.single_appendix_e_literal']['duration']:>14.3f}")
    out.append(f"{'   cooperative plan incl. lead-in [s]':34s}{'':>22s}{mc['duration']:>14.3f}")
    out.append(f"{'   fastest factor on v,a':34s}{'':>22s}{r['fastest_coop']['factor']:>14.4f}")
    for axis in ("x", "y"):
        k, t = f"max_err_{axis}", axis.upper()
        out.append(f"{f'equal time: max err {t} [mm] MuJoCo':34s}{eqs[k] * mm:>14.2f} "
                   f"({THESIS[f'mono_err_{axis}'] * mm:.1f})"
                   f"{eqc[k] * mm:>14.2f} ({THESIS[f'coop_err_{axis}'] * mm:.1f})")
    for label, k, scale, fmt in (("   X [mm] 2nd-order model", "model2.max_err_x", mm, ".2f"),
                                 ("   Y [mm] 2nd-order model", "model2.max_err_y", mm, ".2f"),
                                 ("   contour error [mm] MuJoCo", "max_contour_error", mm, ".2f"),
                                 ("   time at force limit [%]", "saturated_fraction", 100, ".1f")):
        out.append(f"{label:34s}{eqs[k] * scale:>14{fmt}}{'':8s}{eqc[k] * scale:>14{fmt}}")
    out.append("peak joint acceleration [rad/s²] (knot level / sample level) and duration [s]:")
    for k in ("equal.single", "equal.coop", "min.single_appendix_e", "min.single_optimal", "min.coop"):
        v = r[k]
        out.append(f"  {k:24s} {v['peak_acc_knot']:.3f} / {v['peak_acc_sample']:.3f}   {v['duration']:.3f} s")
    return out
