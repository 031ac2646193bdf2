"""Every planner on loci beyond the thesis's S and V: circles, semicircles, ellipses,
figure-8s, rounded stars, pentagrams and random smooth curves (planners/loci_library.py), and
curvature-continuous loci made of clothoid pieces (random ones, and an ellipse fitted to points
as a user's CSV is).

Each plan is checked against computations of its own (not the planner's metrics):

- gantries: every axis's second difference within its limit (rest before and after),
  ``|a| ≤ a_max·(1 + 1e-9)``; the relative position on the analytic locus at every 2 ms sample
  within 1e-9 m (both planners put every sample on the locus); rest at both ends;
- two-stage arms: P_A − P_B from forward kinematics of the plan's joint columns equals the
  objective at every knot within 1e-9 m, and at *every* 2 ms sample is within the bound the
  planner states (``interp_error_bound``, its derivation in
  ``planners.two_stage.interpolation_error_bound``); knot-level accelerations within f;
  the samples' second differences within the quartics' 3f;
- single arm (Appendix E, exact optimum): joint second differences within f and the tip speed
  within v_max^c at every sample, recomputed from the joint columns; the tool on the locus.

The property tests (hypothesis: few examples, no deadline) draw random smooth curves; a
planner either plans and passes the checks above, or raises an InfeasibleError that an
independent check confirms (the gantries have no velocity limit, so a curve within their
travel always admits a plan and no refusal is accepted; for the arms: the objective's
relative acceleration beyond what both arms can produce at f).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from models.arm import DualArmParams
from models.errors import InfeasibleError
from models.gantry import DualGantryParams
from planners import loci_library as ll
from planners.arm_optimal import plan_single_optimal
from planners.arm_single import SingleArmSpec, plan_single_appendix_e
from planners.gantry_common import JOINTS as G_JOINTS
from planners.gantry_common import second_differences
from planners.gantry_optimal import plan_optimal
from planners.gantry_thesis import plan_thesis
from planners.locus import Locus, v_locus
from planners.locus_fit import points_locus
from planners.arm_coop_optimal import CoopOptimalSpec, plan_coop_optimal
from planners.two_stage import TwoStageSpec, objective_knots, plan_two_stage
from planners.two_stage_seed import seed_solution
from planners.two_stage_fastest import fastest_factor
from planners.two_stage_fastest import scaled as fastest_scaled

TS = 0.002
F = 0.3
KNOT_TOL = 1e-9


# ----------------------------------------------------------------------- the checks
def check_gantry_plan(rig: DualGantryParams, locus: Locus, plan) -> None:
    for j in G_JOINTS:
        acc = second_differences(plan[j], plan.ts)
        assert np.max(np.abs(acc)) <= rig.robot(j[0]).a_max * (1 + 1e-9), j
    rel = np.stack([plan["A.ee_x"] - plan["B.ee_x"], plan["A.ee_y"] - plan["B.ee_y"]], 1)
    assert np.max(locus.distance(rel)) <= 1e-9
    np.testing.assert_allclose(rel[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(rel[-1], locus.end_point, atol=1e-9)
    for j in G_JOINTS:
        assert plan[j][-1] == plan[j][-2]


def check_two_stage(res, spec: TwoStageSpec) -> None:
    arms, T = spec.arms, spec.T
    q = res.knot_q
    _, rel, traj = objective_knots(spec)
    rx, ry = arms.relative((q[:, 0], q[:, 1]), (q[:, 2], q[:, 3]))
    np.testing.assert_allclose(np.stack([rx, ry], 1), rel, atol=KNOT_TOL, rtol=0)
    qp = np.vstack([q[:1], q, q[-1:]])
    assert np.max(np.abs(np.diff(qp, 2, axis=0))) / T**2 <= spec.f * (1 + 1e-9)
    plan = res.plan
    cols = {j: np.asarray(plan[j]) for j in ("A.alpha", "A.beta", "B.alpha", "B.beta")}
    sd = np.diff(np.stack(list(cols.values()), 1), 2, axis=0) / spec.Ts**2
    assert np.max(np.abs(sd)) <= 3 * spec.f * (1 + 1e-6)
    # the relative motion at every 2 ms sample, within the bound the planner states
    xa, ya = arms.fk_global("A", cols["A.alpha"], cols["A.beta"])
    xb, yb = arms.fk_global("B", cols["B.alpha"], cols["B.beta"])
    objective = traj.position(np.clip(plan.t - T, 0.0, None))
    err = np.hypot(xa - xb - objective[:, 0], ya - yb - objective[:, 1])
    bound = res.stats.interp_error_bound
    assert np.max(err) <= bound, (np.max(err), bound)
    assert bound < 5e-3                      # and the bound says something (mm, not metres)


def check_single_arm(plan, spec: SingleArmSpec) -> None:
    for j in ("A.alpha", "A.beta"):
        q = np.asarray(plan[j])
        qp = np.concatenate([q[:1], q, q[-1:]])
        assert np.max(np.abs(np.diff(qp, 2))) / TS**2 <= F * (1 + 1e-9), j
    x, y = DualArmParams().fk_global("A", np.asarray(plan["A.alpha"]), np.asarray(plan["A.beta"]))
    assert np.max(np.hypot(np.diff(x), np.diff(y))) / TS <= spec.v_max * (1 + 1e-9)
    rel = np.stack([plan["rel_x"], plan["rel_y"]], 1)
    assert np.max(spec.locus.distance(rel)) <= 1e-9
    assert np.ptp(plan["B.alpha"]) == 0 and np.ptp(plan["B.beta"]) == 0


def arms_need_more_than_f(spec: TwoStageSpec) -> bool:
    """Independent necessary condition: at some knot the objective's relative acceleration
    exceeds what both arms' tips can produce with every joint within f, bounded by
    Σ_robots (l2 + l3)·2√2·f + (l2 + l3)·(2ω)² with ω the largest joint speed either could
    have (f·t from rest, and f·(t_end − t) to be at rest at the end): l2(|α̈| + α̇²) +
    l3(|α̈ + β̈| + (α̇ + β̇)²) is at most that. Crude: it confirms only gross infeasibility."""
    _, rel, _ = objective_knots(spec)
    acc_rel = np.linalg.norm(np.diff(rel, n=2, axis=0), axis=1) / spec.T**2
    t = np.arange(1, acc_rel.size + 1) * spec.T
    t_left = np.minimum(t, t[-1] + spec.T - t)      # from rest, and to rest by the end
    cap = 0.0
    for arm in (spec.arms.a, spec.arms.b):
        reach = arm.l2 + arm.l3
        cap = cap + reach * (2 * np.sqrt(2) * spec.f) + reach * (2 * spec.f * t_left) ** 2
    return bool(np.any(acc_rel > cap))


# ------------------------------------------------------------------- the named loci
GANTRY_LOCI = ["circle", "semicircle", "ellipse", "figure8", "rounded_star", "pentagram"]


@pytest.mark.parametrize("name", GANTRY_LOCI)
@pytest.mark.parametrize("planner", ["optimal", "thesis"])
def test_gantry_planners_on_every_locus(name, planner):
    rig = DualGantryParams().with_limits(1.0)
    locus = ll.named()[name]
    plan = plan_optimal(rig, locus) if planner == "optimal" else plan_thesis(rig, locus)
    check_gantry_plan(rig, locus, plan)


@pytest.mark.parametrize("name, factor", [
    ("circle", 1.0), ("semicircle", 1.0),
    ("ellipse", 0.69), ("figure8", 0.88),     # tighter curvature: below the default speed
])
def test_two_stage_on_every_locus_with_the_locus_error_bounded(name, factor):
    spec = TwoStageSpec(locus=ll.named()[name], v_max=0.035 * factor, a_max=0.08 * factor,
                        node_budget=4000)
    check_two_stage(plan_two_stage(spec), spec)


def test_two_stage_plans_the_thesis_v_at_the_full_default_speed():
    # the issue: node budget exhausted at segment 15 of 32; an offline fit found a
    # decomposition 2 % under f. The search now restarts from that initial solution.
    spec = TwoStageSpec(locus=v_locus())
    res = plan_two_stage(spec)
    check_two_stage(res, spec)
    st_ = res.stats
    assert st_.search_attempts[0]["outcome"] == "budget"
    assert st_.search_attempts[-1]["outcome"] == "found"
    assert st_.seed_peak_acceleration is not None and st_.seed_peak_acceleration <= F
    assert st_.nodes_expanded == sum(a["nodes_expanded"] for a in st_.search_attempts)
    assert st_.backtracks == sum(a["backtracks"] for a in st_.search_attempts) > 0
    assert res.plan.metrics["backtracks"] == st_.backtracks     # into plan.json


@pytest.mark.parametrize("name", ["pentagram", "rounded_star", "ellipse"])
def test_two_stage_refuses_proven_infeasible_with_a_speed_factor_that_plans(name):
    # at the default speed their corners (2–3 mm) and the ellipse's ends (4.3 mm) need more
    # relative acceleration than the arms can give within f in any configuration they can
    # have by then: proven before the search (tests/test_two_stage_certificate.py); the
    # refusal gives a factor, and at it the locus plans
    spec = TwoStageSpec(locus=ll.named()[name], node_budget=600)
    with pytest.raises(InfeasibleError, match=r"lower v_max\^c and a_max\^c by a factor of "
                                              r"about 0\.\d\d .*--fastest") as e:
        plan_two_stage(spec)
    msg = str(e.value)
    assert "infeasible at this speed: at t = " in msg
    assert "gives it with every joint within f = 0.3 rad/s²" in msg
    assert "not a proof" not in msg
    c = float(re.search(r"by a factor of about (0\.\d\d)", msg).group(1))
    slow = dataclasses.replace(spec, v_max=spec.v_max * c, a_max=spec.a_max * c,
                               node_budget=4000)
    check_two_stage(plan_two_stage(slow), slow)
    # the other planner it names plans the locus too (test_coop_optimal_plans_every_locus)
    assert "--planner coop-optimal" in msg


@pytest.mark.parametrize("name", sorted(ll.named()))
def test_coop_optimal_plans_every_locus(name):
    # the planner the two-stage refusals name; a reduced search (the best constant split)
    locus = ll.named()[name]
    coop = plan_coop_optimal(CoopOptimalSpec(locus, evaluations=0, n_grid=400))
    rel = np.stack([coop["rel_x"], coop["rel_y"]], 1)
    assert np.max(locus.distance(rel)) <= 1e-9
    np.testing.assert_allclose(rel[-1], locus.end_point, atol=1e-9)
    sd = np.diff(np.stack([coop[j] for j in ("A.alpha", "A.beta", "B.alpha", "B.beta")], 1),
                 2, axis=0) / TS**2
    assert np.max(np.abs(sd)) <= F * (1 + 1e-6)


def test_two_stage_plans_the_figure8_close_to_the_default_speed():
    # at 0.98 of the default speed the initial-solution fit converges to 0.2971 rad/s², within
    # f; stopped after 40 LP steps it had left 0.3015 and the planner refused a request that
    # has a decomposition
    spec = TwoStageSpec(locus=ll.named()["figure8"], v_max=0.035 * 0.98, a_max=0.08 * 0.98)
    res = plan_two_stage(spec)
    check_two_stage(res, spec)
    assert res.stats.seed_peak_acceleration is not None
    assert res.stats.seed_peak_acceleration <= F


def test_two_stage_plans_a_locus_only_the_pair_can_reach():
    # a 10 cm circle: robot A alone cannot follow it (out of its reach), so eq. 3.16 has no
    # single-robot anchor for A; it was refused as "not reachable" although the pair can do
    # it. Now A's joints get no band, and the initial solution starts from a split.
    spec = TwoStageSpec(locus=ll.circle(0.1), v_max=0.01, a_max=0.01)
    _, rel, _ = objective_knots(spec)
    P = np.asarray(spec.arms.start) + rel
    with pytest.raises(InfeasibleError, match="cannot reach"):
        spec.arms.ik_global("A", P[:, 0], P[:, 1])
    res = plan_two_stage(spec)
    check_two_stage(res, spec)
    assert res.plan.metrics["single_robot_missing"] == ["A"]
    seed = seed_solution(spec.arms, rel, spec.T, spec.f)
    assert seed.start_share < 1.0 and "A alone being out of reach" in seed.start_text()
    assert seed.peak_acceleration <= seed.single_peak_acceleration


def test_two_stage_plans_a_curve_whose_fit_from_a_alone_stops_above_f():
    # bench_two_stage_outcomes.py gave this request up: the initial-solution fit from A alone
    # converged to 1.0004 f, a local minimum; SLSQP from random starts found decompositions at
    # 0.980 f (bench_figure8_decomposition.Decomposition). The fit now also starts from splits
    # of the motion when A alone stops above its target, and keeps the lowest
    spec = TwoStageSpec(locus=ll.random_smooth(37859, n=4, r_min=0.006, size=0.05, length=0.06),
                        v_max=0.035 * 0.9, a_max=0.08 * 0.9, node_budget=4000)
    _, rel, _ = objective_knots(spec)
    alone = seed_solution(spec.arms, rel, spec.T, spec.f, every_split=False)
    assert alone.start_share == 1.0 and alone.peak_acceleration > F
    seed = seed_solution(spec.arms, rel, spec.T, spec.f)
    assert seed.shares_fitted[0] == 1.0 and seed.start_share < 1.0
    assert seed.peak_acceleration <= F and "the lowest of the fits" in seed.start_text()
    res = plan_two_stage(spec)
    check_two_stage(res, spec)
    assert res.stats.search_attempts[-1]["outcome"] == "found"


def test_two_stage_says_plainly_when_it_gives_up_unproven():
    # the figure-8 (8 mm) at the default speed: the initial-solution fit needs 0.307 rad/s²
    # against f = 0.3 and no knot is certified either way; the refusal must say so
    spec = TwoStageSpec(locus=ll.named()["figure8"], node_budget=300)
    said: list[str] = []
    with pytest.raises(InfeasibleError) as e:
        plan_two_stage(spec, status=said.append)
    msg = str(e.value)
    # the ~20 s after the search are not silent: each fit start, the certificate, the hint
    starts = [m for m in said if m.startswith("two-stage: fitting the initial solution")]
    assert starts[0].endswith("A taking 100% of the motion (start 1/5)") and len(starts) == 5
    assert said[-2:] == ["two-stage: the search gave up; looking for a proof of infeasibility "
                         "at every knot",
                         "two-stage: no proof; estimating the speed factor that would plan"]
    assert "rad/s² against f = 0.3" in msg and "by a factor of about 0.9" in msg
    assert "--planner coop-optimal" in msg     # which plans it (test_coop_optimal_plans_...)
    assert msg.endswith("the search gave up: this is not a proof that no decomposition "
                        "exists at this speed")


@pytest.mark.parametrize("name", sorted(ll.named()))
def test_single_arm_planners_on_every_locus(name):
    spec = SingleArmSpec(ll.named()[name])
    check_single_arm(plan_single_appendix_e(spec), spec)
    check_single_arm(plan_single_optimal(spec, n_grid=600), spec)


# ------------------------------------------------------------------- property tests
PROPERTY = settings(max_examples=3, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


@PROPERTY
@given(seed=st.integers(0, 10_000), a=st.sampled_from([0.5, 1.0]))
def test_gantry_planners_on_random_smooth_curves(seed, a):
    rig = DualGantryParams().with_limits(a)
    locus = ll.random_smooth(seed, n=5, r_min=0.006, size=0.03, length=0.05)
    # a 30 mm curve is far inside both gantries' travel and has no velocity limit to break:
    # it always admits a plan, so no refusal is acceptable
    for planner in (plan_optimal, plan_thesis):
        check_gantry_plan(rig, locus, planner(rig, locus))


@pytest.mark.parametrize("seed, n, a", [(420114, 6, 0.5), (387835, 8, 1.0)])
def test_gantry_planners_hold_the_limits_on_curves_found_by_a_wider_scan(seed, n, a):
    # a scan over 40 random curves found these two: the thesis planner's B check accepted
    # 1e-9 of slack, and the sampled B.y then exceeded its limit by 1.0002e-9 of it
    rig = DualGantryParams().with_limits(a)
    locus = ll.random_smooth(seed, n=n, r_min=0.006, size=0.05, length=0.06)
    for planner in (plan_optimal, plan_thesis):
        check_gantry_plan(rig, locus, planner(rig, locus))


@pytest.mark.parametrize("seed, n, r_min", [(868334, 3, 0.006), (720778, 6, 0.01),
                                             (857504, 3, 0.003), (923233, 3, 0.006)])
def test_appendix_e_plans_curves_its_slow_down_had_refused(seed, n, r_min):
    # a scan over 60 random curves found these: Appendix E's slow-down stretched by √ρ each
    # time, a kink of its resampled law falls only as 1/stretch, and it was refused at
    # 1.002–1.008x after 8 tries while the exact optimum planned them
    spec = SingleArmSpec(ll.random_smooth(seed, n=n, r_min=r_min, size=0.05, length=0.06))
    plan = plan_single_appendix_e(spec)
    check_single_arm(plan, spec)
    assert plan.t[-1] >= plan_single_optimal(spec, n_grid=600).t[-1] * (1 - 0.01)


def check_arm_planners(locus: Locus) -> None:
    """The two-stage planner (at 0.6 of the default speed) plans ``locus`` or refuses what the
    independent check confirms; Appendix E and the exact single-arm optimum plan it."""
    spec = TwoStageSpec(locus=locus, v_max=0.035 * 0.6, a_max=0.08 * 0.6, node_budget=4000)
    try:
        res = plan_two_stage(spec)
    except InfeasibleError:
        assert arms_need_more_than_f(spec), "a search that gave up is not infeasible"
    else:
        check_two_stage(res, spec)
    single = SingleArmSpec(locus)
    check_single_arm(plan_single_appendix_e(single), single)
    check_single_arm(plan_single_optimal(single, n_grid=600), single)


@PROPERTY
@given(seed=st.integers(0, 10_000))
def test_arm_planners_on_random_smooth_curves(seed):
    check_arm_planners(ll.random_smooth(seed, n=4, r_min=0.008, size=0.04, length=0.04))


def test_the_independent_arms_check_confirms_a_gross_infeasibility():
    # the check itself can fail: a 20 mm circle at 0.3 m/s needs ~4 m/s² of relative
    # acceleration, several times what both arms can produce at f (under 1 m/s² here)
    fast = TwoStageSpec(locus=ll.circle(0.02), v_max=0.3, a_max=3.0)
    assert arms_need_more_than_f(fast)
    assert not arms_need_more_than_f(dataclasses.replace(fast, v_max=0.035, a_max=0.08,
                                                         locus=ll.circle(0.01)))


def test_fastest_factor_bisects_to_a_factor_that_plans_below_one_that_does_not():
    # eq. 3.8's search alone (seed "none") keeps each attempt cheap; the semicircle plans at
    # the default speed, so the bracket is [1, 2]
    spec = TwoStageSpec(locus=ll.semicircle(), node_budget=300, seed="none")
    reports = []
    out = fastest_factor(spec, hi=2.0, iterations=4, progress=reports.append)
    planned = [c for c, ok in out.attempts if ok]
    failed = [c for c, ok in out.attempts if not ok]
    assert out.factor == max(planned) >= 1.0
    assert not failed or min(c for c in failed if c > out.factor) - out.factor <= 1.0 / 2**4 + 1e-12
    assert len(reports) == len(out.attempts)
    assert all("two-stage --fastest: factor" in r.message for r in reports)
    # the plan returned is the one at the factor, limits and locus error checked
    check_two_stage(out.result, fastest_scaled(spec, out.factor))
    assert out.result.plan.metrics["fastest_factor"] == out.factor


# --------------------------------------- curvature-continuous loci (clothoid pieces)
def fitted_ellipse() -> Locus:
    """The named ellipse (15 × 8 mm, from the bottom, heading +x) as a user gives it: 200
    points, fitted (a clothoid spline, curvature continuous)."""
    u = np.linspace(-0.5 * np.pi, 1.5 * np.pi, 201)
    return points_locus(np.c_[0.015 * np.cos(u), 0.008 * np.sin(u)], name="ellipse_points")


def test_a_fitted_ellipse_plans_in_the_time_of_the_ellipse():
    # two independent constructions of one curve: the clothoid spline fitted to points and the
    # library's chain of 1 024 arcs whose lengths are the ellipse's (Gauss–Legendre on its
    # parameter); the exact gantry optimum agrees within 1e-4
    fit = fitted_ellipse()
    assert {p.kind for p in fit.primitives} == {"clothoid"}
    rig = DualGantryParams().with_limits(1.0)
    t_fit = plan_optimal(rig, fit).metrics["continuous_time"]
    t_arcs = plan_optimal(rig, ll.ellipse(n=1024)).metrics["continuous_time"]
    assert t_fit == pytest.approx(t_arcs, rel=1e-4)


def test_every_planner_on_a_fitted_locus():
    locus = fitted_ellipse()
    rig = DualGantryParams().with_limits(1.0)
    for planner in (plan_optimal, plan_thesis):
        check_gantry_plan(rig, locus, planner(rig, locus))
    single = SingleArmSpec(locus)
    check_single_arm(plan_single_appendix_e(single), single)
    check_single_arm(plan_single_optimal(single, n_grid=600), single)
    coop = plan_coop_optimal(CoopOptimalSpec(locus, evaluations=0, n_grid=400))
    rel = np.stack([coop["rel_x"], coop["rel_y"]], 1)
    assert np.max(locus.distance(rel)) <= 1e-9
    # two-stage: as the arc ellipse, proven infeasible at the default speed, planned slower
    with pytest.raises(InfeasibleError, match="infeasible at this speed") as e:
        plan_two_stage(TwoStageSpec(locus=locus, node_budget=600))
    assert "not a proof" not in str(e.value)
    spec = TwoStageSpec(locus=locus, v_max=0.035 * 0.69, a_max=0.08 * 0.69, node_budget=4000)
    check_two_stage(plan_two_stage(spec), spec)


@PROPERTY
@given(seed=st.integers(0, 10_000), a=st.sampled_from([0.5, 1.0]))
def test_gantry_planners_on_random_curvature_continuous_curves(seed, a):
    rig = DualGantryParams().with_limits(a)
    locus = ll.random_clothoid(seed, n=5, r_min=0.006, size=0.03, length=0.05)
    assert "clothoid" in {p.kind for p in locus.primitives}
    for planner in (plan_optimal, plan_thesis):       # within travel: no refusal acceptable
        check_gantry_plan(rig, locus, planner(rig, locus))


@PROPERTY
@given(seed=st.integers(0, 10_000))
def test_arm_planners_on_random_curvature_continuous_curves(seed):
    check_arm_planners(ll.random_clothoid(seed, n=4, r_min=0.008, size=0.04, length=0.04))
