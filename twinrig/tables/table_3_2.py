"""Table 3.2 of the thesis, our reading (docs/readings.md §1.2): the two arms, one robot vs the pair.

Minimum time: the single-robot minimum time (Appendix E bisection; its exact optimum and the
literal Appendix E beside it) against the fastest cooperative trapezoid the two-stage planner
can decompose with each end effector within v_max^c (:func:`fastest_cooperative`). Equal
time: the specified cooperative trajectory played by robot A alone and by the pair, with the
maximum error in X and Y from MuJoCo and under the 2nd-order servo model.

Like for like (issue 11, :func:`like_for_like`): the above is the thesis's reading (a), in
which the pair's quartics hold f only at the knots; (b) sets every plan with f at every
sample side by side (one arm's exact optimum, the pair's cooperative optimum and best
constant split, the two-stage plan slowed exactly until its samples hold f), and (c) repeats
the equal-time comparison with the specified trapezoid slowed until one arm holds f at every
sample. Every duration printed is a plan duration from rest to rest (a lead-in, the
two-stage plan's rest segment, is not counted).

:func:`table_3_2` computes every figure, :func:`render` gives the lines ``twinrig compare
arms`` prints beside the thesis's (:data:`THESIS`). :func:`two_stage_plan` and
:func:`fastest_cooperative` are also the arms scenarios' and ``bench/``'s plans. Every plan
is made by the arms' planners of the table (:data:`planners.api.PLANNERS`).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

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
    # the same bisection as `twinrig plan arms --fastest` (planners.two_stage_fastest): 1 must
    # plan, then hi, then `iterations` halvings of [1, hi]; the plan at the factor is kept
    from planners.two_stage_fastest import fastest_factor

    try:
        found = fastest_factor(two_stage_spec(1.0, ee_speed_max=V_MAX_C, node_budget=node_budget),
                               hi=hi, iterations=iterations, halvings=0)
    except InfeasibleError:
        raise InfeasibleError("the two-stage planner cannot decompose even the specified "
                              "trajectory with each end effector within v_max^c") from None
    lo = found.factor
    out = {"factor": lo, "duration": CoopTrajectory(s_locus(), V_MAX_C * lo, A_MAX_C * lo).duration,
           "plan_duration": found.result.plan.duration,
           "attempts": [list(a) for a in found.attempts]}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "result": out}, indent=1))
    return out


def table_3_2(iterations: int = 8, node_budget: int = 4000, cache: Path | None = None,
              simulate_runs: bool = True, like_for_like_rows: bool = True,
              coop_evaluations: int = 700, progress: Progress | None = None) -> dict[str, Any]:
    """Every figure of our Table 3.2 (docs/readings.md §1.2), as a JSON-ready dict (:func:`render`
    prints it).

    Rows: ``equal.single``, ``equal.coop`` (the specified trajectory, one arm vs the pair),
    ``min.single_appendix_e``, ``min.single_appendix_e_literal``, ``min.single_optimal``,
    ``min.coop`` (minimum time), each with ``duration``, ``spec_duration`` (s) and
    :func:`peaks` (rad/s²); the equal-time rows with their run metrics from MuJoCo when
    ``simulate_runs``; ``fastest_coop`` (:func:`fastest_cooperative` with ``iterations``,
    ``node_budget``, ``cache``), ``like_for_like`` (:func:`like_for_like`, with
    ``like_for_like_rows``; the cooperative optimum searched with ``coop_evaluations`` per
    stage) and ``wall_time`` (s). ``progress`` gets a report before each of its steps.
    """
    steps = iter(enumerate(("two-stage plan of the specified trajectory",
                            "one arm on the specified trajectory", "Appendix E",
                            "Appendix E literally", "exact single-arm optimum",
                            "fastest cooperative trapezoid (bisection)",
                            "the fastest cooperative plan", "MuJoCo run of one arm",
                            "MuJoCo run of the pair",
                            "like-for-like rows (cooperative optimum, slowed plans, runs)")))
    n_steps = 10

    def step() -> None:
        k, what = next(steps)
        if progress is not None:
            progress(ProgressReport(k / n_steps, f"Table 3.2: {what}"))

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
        out[k] = {"duration": p.duration, "spec_duration": m.get("spec_duration"),
                  "lead_in": float(m.get("lead_in", 0.0)), **peaks(p)}
    if simulate_runs:
        for k in ("equal.single", "equal.coop"):
            step()
            rm = _run_metrics(plans[k])
            out[k].update({x: rm[x] for x in ("max_err_x", "max_err_y", "max_contour_error",
                                              "model2.max_err_x", "model2.max_err_y",
                                              "model2.max_contour_error", "saturated_fraction",
                                              "peak_force_ratio",
                                              "rigid_plate.max_contour_error")})
    if like_for_like_rows:
        step()
        out["like_for_like"] = like_for_like(plans["min.coop"], out, simulate_runs,
                                             coop_evaluations)
    out["wall_time"] = time.perf_counter() - t0
    return out


def render(r: dict[str, Any]) -> list[str]:
    """The lines of Table 3.2 for :func:`table_3_2`'s result ``r``: ours, the thesis's in
    parentheses (times in s, errors in mm, peak accelerations in rad/s²)."""
    out: list[str] = []
    mm = 1e3
    eqs, eqc = r["equal.single"], r["equal.coop"]
    out.append("Table 3.2 — ours (thesis)")
    out.append("(a) the thesis's reading: the pair's quartics hold f at the knots only (3f at "
               "the samples), one arm holds f at every sample; plan durations from rest to rest")
    out.append(f"{'':34s}{'mono-robot':>22s}{'cooperative':>22s}")
    ms = r["min.single_appendix_e"]
    mo = r["min.single_optimal"]
    mc = r["min.coop"]
    out.append(f"{'min. time: completion [s]':34s}{_motion(ms):>14.3f} ({THESIS['mono_time']:.2f})"
               f"{_motion(mc):>14.3f} ({THESIS['coop_time']:.2f})")
    out.append(f"{'   specified trapezoid [s]':34s}{'':>22s}{mc['spec_duration']:>14.3f}")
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
    if "like_for_like" in r:
        out.extend(render_like_for_like(r["like_for_like"]))
    return out


def _motion(row: dict[str, Any]) -> float:
    """A row's plan duration from rest to rest: the plan without its lead-in (the two-stage
    plan's rest segment), s."""
    return float(row["duration"]) - float(row.get("lead_in") or 0.0)


# ============================================================== like for like (issue 11)
#: the joint acceleration limit f of Table 3.1, rad/s², held at every sample in (b) and (c)
F_SAMPLE = 0.3


def time_scaled(plan: Plan, factor: float) -> Plan:
    """The two-stage ``plan`` played ``factor`` (≥ 1) times slower, exactly: its knots (every
    T/T_s-th sample, t_i = i·T) kept, the segment time stretched to factor·T, the Euler knot
    velocities divided by ``factor`` (eq. 3.11, last knot at rest) and each segment's quartic
    (eq. 3.25) evaluated at the samples k·T_s of the stretched segments — the same position
    function of time as the plan's, stretched, so every acceleration is divided by factor²
    and every speed by factor. The objective (rel_x, rel_y) is stretched the same way
    (linear interpolation between its samples); the end effectors by forward kinematics."""
    from models.arm import DualArmParams
    from planners.arm_single import arm_plan
    from planners.plan import rig_params
    from planners.quartic import euler_knot_velocities, quartic_position, samples_per_segment

    if not factor >= 1.0:
        raise InfeasibleError(f"time_scaled: factor must be >= 1, got {factor!r}")
    rig = rig_params(plan, DualArmParams, DualArmParams())
    T = float(plan.params["T"])
    m = samples_per_segment(T, plan.ts)
    knots = np.column_stack([plan[j][::m] for j in JOINTS])
    T2 = T * factor
    v = euler_knot_velocities(knots, T2, v_end=np.zeros(len(JOINTS)))
    f = np.diff(v, axis=0) / T2                                    # eq. 3.20
    n = int(math.ceil((knots.shape[0] - 1) * T2 / plan.ts - 1e-9))
    t = np.arange(n + 1) * plan.ts
    seg = np.minimum((t // T2).astype(int), knots.shape[0] - 2)
    tau = np.minimum(t - seg * T2, T2)
    pos = quartic_position(knots[seg], v[seg], f[seg], T2, tau[:, None])
    pos[-1] = knots[-1]
    tau0 = np.minimum(t / factor, plan.duration)
    rel = (np.interp(tau0, plan.t, plan["rel_x"]), np.interp(tau0, plan.t, plan["rel_y"]))
    params = {k: v for k, v in plan.params.items() if k not in ("rig", "ts", "knot_T")}
    params.update({"slowed_from": plan.planner, "slowed_by": float(factor), "T": T2})
    metrics = {k: float(plan.metrics[k]) * factor for k in ("lead_in", "spec_duration")
               if k in plan.metrics}
    return arm_plan(f"{plan.planner} (slowed)", rig, t,
                    {j: pos[:, c] for c, j in enumerate(JOINTS)}, rel, plan.ts, params,
                    metrics, float(plan.params.get("knot_T", 0.1)))


def slowed_until_samples_hold(plan: Plan, f: float = F_SAMPLE, tries: int = 12) -> Plan:
    """:func:`time_scaled` by the least factor (to a sample) at which every joint's
    acceleration at every sample is within ``f`` (rad/s²): √(peak/f), checked on the
    resampled plan and repeated while the resampling leaves it above."""
    factor = 1.0
    for _ in range(tries):
        p = time_scaled(plan, factor) if factor > 1.0 else plan
        ratio = peaks(p)["peak_acc_sample"] / f
        if ratio <= 1.0 + 1e-9:
            return p
        factor *= math.sqrt(ratio) * (1 + 1e-6)
    raise InfeasibleError(f"{plan.planner}: still {ratio:.4g}x over f = {f:g} rad/s² at the "
                          f"samples after slowing down by {factor:.4g}")


def specified_at_sample_limit(f: float = F_SAMPLE, locus: Locus | None = None,
                              iterations: int = 30) -> tuple[float, Plan]:
    """The specified cooperative trapezoid slowed (v_max^c and a_max^c scaled by k ≤ 1
    together) until robot A alone holds ``f`` at every sample: (k, its single-arm plan),
    by bisection on k."""
    loc = locus or s_locus()

    def single(k: float) -> Plan:
        return _plan("single-specified", SingleSpecifiedSpec(loc, v_max=V_MAX_C * k,
                                                             a_max=A_MAX_C * k))
    lo, hi = 0.05, 1.0
    if peaks(single(hi))["peak_acc_sample"] <= f:
        return hi, single(hi)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if peaks(single(mid))["peak_acc_sample"] <= f:
            lo = mid
        else:
            hi = mid
    return lo, single(lo)


def like_for_like(coop_fastest: Plan, rows: dict[str, Any], simulate_runs: bool = True,
                  coop_evaluations: int = 700) -> dict[str, Any]:
    """(b) every plan with f at every sample, and (c) the equal-time accuracy comparison
    at the same sample-level limit, for one arm and the pair (issue 11).

    (b): one arm's exact optimum and Appendix E (``rows``' ``min.single_*``), the pair's
    cooperative optimum (``coop-optimal``), the pair's best constant split (the same planner
    with no search), and ``coop_fastest`` (the fastest two-stage plan) slowed until its
    samples hold f. (c): the specified trapezoid slowed until one arm holds f at every
    sample (:func:`specified_at_sample_limit`), played by one arm and by the pair on the
    same timing with the best constant split, both in MuJoCo. Durations are plan durations
    from rest to rest (lead-in not counted).
    """
    from planners.arm_coop_optimal import CoopOptimalSpec, SplitCurve, pair_plan_on_timing

    loc = s_locus()
    t0 = time.perf_counter()
    opt = planner("arms", "coop-optimal").plan(CoopOptimalSpec(loc, evaluations=coop_evaluations))
    const = _plan("coop-optimal", CoopOptimalSpec(loc, evaluations=0))
    slowed = slowed_until_samples_hold(coop_fastest)
    out: dict[str, Any] = {}
    for key, p in (("coop_optimal", opt.plan), ("coop_constant", const),
                   ("two_stage_slowed", slowed)):
        out[key] = {"duration": p.duration, "lead_in": float(p.metrics.get("lead_in", 0.0)),
                    **peaks(p)}
    out["coop_optimal"].update({k: opt.plan.metrics[k] for k in
                                ("lower_bound", "constant_split_w", "wall_time",
                                 "A.peak_ee_speed", "B.peak_ee_speed")})
    out["coop_constant"]["w"] = const.metrics["constant_split_w"]
    out["two_stage_slowed"]["slowed_by"] = slowed.params["slowed_by"]
    for key in ("min.single_optimal", "min.single_appendix_e"):
        out[key] = dict(rows[key])
    k, mono = specified_at_sample_limit()
    w = float(const.metrics["constant_split_w"])
    spec = CoopOptimalSpec(loc)
    traj = CoopTrajectory(loc, V_MAX_C * k, A_MAX_C * k)
    pair = pair_plan_on_timing(spec, SplitCurve.constant(w, loc.length, 2), mono.t,
                               traj.arc_length(mono.t), params={"speed_factor": k})
    eq: dict[str, Any] = {"factor": k, "duration": mono.duration, "w": w}
    for key, p in (("single", mono), ("coop", pair)):
        eq[key] = {"duration": p.duration, **peaks(p)}
        if simulate_runs:
            rm = _run_metrics(p)
            eq[key].update({x: rm[x] for x in ("max_err_x", "max_err_y", "max_contour_error",
                                               "model2.max_err_x", "model2.max_err_y",
                                               "saturated_fraction")})
    out["equal_time"] = eq
    out["wall_time"] = time.perf_counter() - t0
    return out


def render_like_for_like(r: dict[str, Any]) -> list[str]:
    """The lines of :func:`like_for_like`'s result ``r`` (times s, errors mm, rad/s²)."""
    mm = 1e3
    out = ["", f"(b) like for like: f = {F_SAMPLE:g} rad/s² at every sample, each end effector "
               f"≤ {V_MAX_C:g} m/s; plan durations from rest to rest"]
    so, co = r["min.single_optimal"], r["coop_optimal"]
    rows = [("one arm, exact optimum (toppra)", so),
            ("one arm, Appendix E (our safeguards)", r["min.single_appendix_e"]),
            ("pair, cooperative optimum", co),
            (f"pair, best constant split (w = {r['coop_constant']['w']:.3f})", r["coop_constant"]),
            (f"pair, two-stage slowed x{r['two_stage_slowed']['slowed_by']:.3f}",
             r["two_stage_slowed"])]
    out.append(f"  {'plan':44s}{'time [s]':>10s}{'peak acc knot / sample':>26s}")
    for label, v in rows:
        out.append(f"  {label:44s}{_motion(v):>10.3f}"
                   f"{v['peak_acc_knot']:>17.3f} / {v['peak_acc_sample']:.3f}")
    t1, t2 = _motion(so), _motion(co)
    out.append(f"  cooperative optimum vs one arm's optimum: {t2:.3f} / {t1:.3f} s, "
               f"{(1 - t2 / t1) * 100:.1f} % faster (thesis, knot level: "
               f"{(1 - THESIS['coop_time'] / THESIS['mono_time']) * 100:.1f} %)")
    out.append(f"  lower bound on the cooperative optimum (relaxation): {co['lower_bound']:.3f} s; "
               f"planning {co['wall_time']:.1f} s")
    eq = r["equal_time"]
    out.append("")
    out.append(f"(c) equal time at the sample-level limit: the specified trapezoid x{eq['factor']:.4f} "
               f"({eq['duration']:.3f} s), one arm holds f at every sample")
    out.append(f"  {'':34s}{'mono-robot':>14s}{'pair (w = ' + format(eq['w'], '.3f') + ')':>22s}")
    es, ec = eq["single"], eq["coop"]
    for label, key, scale, fmt in (("max err X [mm] MuJoCo", "max_err_x", mm, ".2f"),
                                   ("max err Y [mm] MuJoCo", "max_err_y", mm, ".2f"),
                                   ("X [mm] 2nd-order model", "model2.max_err_x", mm, ".2f"),
                                   ("Y [mm] 2nd-order model", "model2.max_err_y", mm, ".2f"),
                                   ("contour error [mm] MuJoCo", "max_contour_error", mm, ".3f"),
                                   ("time at force limit [%]", "saturated_fraction", 100, ".1f"),
                                   ("peak acc sample [rad/s²]", "peak_acc_sample", 1, ".3f")):
        if key in es:
            out.append(f"  {label:34s}{es[key] * scale:>14{fmt}}{ec[key] * scale:>22{fmt}}")
    return out
