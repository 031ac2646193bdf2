"""Gantry planners: properties at every 2 ms sample, and the optimum against independent times.

Tolerances (stated once):
- accelerations are second differences of the sampled joint positions (with the robot at
  rest before t = 0 and after the last sample) and must be within the limit up to float
  rounding: ``|a| <= a_max * (1 + 1e-9)``;
- the relative position must lie on the analytic locus within ``LOCUS_TOL = 1e-9`` m (both
  planners put every sample exactly on the locus; the slack is float rounding);
- fairness per step within the band up to 1e-9.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.errors import InfeasibleError, ParameterError
from models.gantry import DualGantryParams
from planners.gantry_common import JOINTS, FairnessBand, second_differences, step_fairness
from planners.gantry_optimal import choose_split, plan_optimal, time_optimal
from planners.gantry_thesis import plan_thesis
from planners.locus import polyline_locus, s_locus, v_locus

LOCUS_TOL = 1e-9
ACC_TOL = 1e-9
TS = 0.002

CASES = {"s": (s_locus, 1.0), "v": (v_locus, 0.5)}
PLANNERS = ("optimal", "single", "thesis", "thesis-single")


def _make(name: str, planner: str):
    make_locus, a = CASES[name]
    rig = DualGantryParams().with_limits(a)
    locus = make_locus()
    if planner == "optimal":
        return rig, locus, plan_optimal(rig, locus)
    if planner == "single":
        return rig, locus, plan_optimal(rig, locus, single=True)
    if planner == "thesis":
        return rig, locus, plan_thesis(rig, locus)
    return rig, locus, plan_thesis(rig, locus, single=True)


@pytest.fixture(scope="module")
def plans():
    return {(c, p): _make(c, p) for c in CASES for p in PLANNERS}


ALL = [(c, p) for c in CASES for p in PLANNERS]


@pytest.mark.parametrize("case", ALL, ids=[f"{c}-{p}" for c, p in ALL])
def test_every_sample_within_the_axis_limits(plans, case):
    rig, _, plan = plans[case]
    assert plan.ts == TS
    for j in JOINTS:
        acc = second_differences(plan[j], plan.ts)
        lim = rig.robot(j[0]).a_max
        assert np.max(np.abs(acc)) <= lim * (1 + ACC_TOL), j
    # that the limits are *used* (bang-bang at every sample but the switches) is
    # tests/test_gantry_foldback_rules.py's


@pytest.mark.parametrize("case", ALL, ids=[f"{c}-{p}" for c, p in ALL])
def test_relative_position_on_the_locus_and_frames(plans, case):
    rig, locus, plan = plans[case]
    rel = np.stack([plan["rel_x"], plan["rel_y"]], axis=1)
    assert np.max(locus.distance(rel)) <= LOCUS_TOL
    np.testing.assert_allclose(rel, locus.point(plan["locus_s"]), atol=LOCUS_TOL)
    np.testing.assert_allclose(plan["rel_x"], plan["A.ee_x"] - plan["B.ee_x"], atol=1e-15)
    np.testing.assert_allclose(plan["rel_y"], plan["A.ee_y"] - plan["B.ee_y"], atol=1e-15)
    # joints → global (eqs 4.1, 4.6): B's x mirrored about its base
    np.testing.assert_allclose(plan["A.ee_x"], rig.a.base[0] + plan["A.x"], atol=1e-15)
    np.testing.assert_allclose(plan["B.ee_x"], rig.b.base[0] - plan["B.x"], atol=1e-15)
    np.testing.assert_allclose(plan["B.ee_y"], rig.b.base[1] + plan["B.y"], atol=1e-15)
    assert np.all(np.diff(plan["locus_s"]) >= 0)  # monotonous parameter (eq. 4.12)


@pytest.mark.parametrize("case", ALL, ids=[f"{c}-{p}" for c, p in ALL])
def test_rest_at_start_and_end(plans, case):
    rig, locus, plan = plans[case]
    start = rig.start_joints()
    for j in JOINTS:
        assert plan[j][0] == pytest.approx(start[j], abs=1e-15)
        assert plan[j][-1] == plan[j][-2]          # zero velocity at the end (eq. 4.14)
    np.testing.assert_allclose([plan["rel_x"][0], plan["rel_y"][0]], 0.0, atol=1e-15)
    np.testing.assert_allclose([plan["rel_x"][-1], plan["rel_y"][-1]], locus.end_point,
                               atol=LOCUS_TOL)
    assert plan["locus_s"][-1] == pytest.approx(locus.length, rel=1e-12)


@pytest.mark.parametrize("case", ALL, ids=[f"{c}-{p}" for c, p in ALL])
def test_fairness(plans, case):
    _, _, plan = plans[case]
    d_a = np.stack([plan["A.ee_x"], plan["A.ee_y"]], axis=1) - [plan["A.ee_x"][0],
                                                               plan["A.ee_y"][0]]
    d_b = np.stack([plan["B.ee_x"], plan["B.ee_y"]], axis=1) - [plan["B.ee_x"][0],
                                                               plan["B.ee_y"][0]]
    f = step_fairness(d_a, d_b)
    f = f[np.isfinite(f)]
    if case[1] in ("single", "thesis-single"):
        assert np.all(d_b == 0.0)                  # robot B stopped
        np.testing.assert_allclose(f, 1.0, rtol=1e-12)
    else:
        assert f.min() >= 0.35 - 1e-9 and f.max() <= 0.65 + 1e-9
        assert plan.metrics["fairness_min"] >= 0.35 - 1e-9


def _toppra_time(locus, a_lim: float, n: int = 2000) -> float:
    toppra = pytest.importorskip("toppra")
    from toppra.interpolator import AbstractGeometricPath

    class LocusPath(AbstractGeometricPath):
        def __call__(self, s, order=0):
            s = np.clip(np.asarray(s, dtype=float), 0.0, locus.length)
            return (locus.point, locus.tangent, locus.second_derivative)[order](s)

        @property
        def dof(self):
            return 2

        @property
        def path_interval(self):
            return np.array([0.0, locus.length])

    toppra.setup_logging("WARNING")
    con = toppra.constraint.JointAccelerationConstraint(np.array([[-a_lim, a_lim]] * 2))
    grid = np.union1d(np.linspace(0, locus.length, n + 1), locus.breaks)
    algo = toppra.algorithm.TOPPRA([con], LocusPath(), gridpoints=grid,
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0, 0)
    return float(traj.duration)


def test_optimum_matches_toppra_on_the_s_locus():
    # equal robots of 1 m/s²: the relative limit is the Minkowski sum, 2 m/s² per axis
    locus = s_locus()
    ours = time_optimal(locus, 2.0).duration
    ref = _toppra_time(locus, 2.0)
    assert ours == pytest.approx(ref, rel=3e-3)


def test_optimum_closed_form_on_straight_lines():
    L, a = 0.08, 1.5
    line = polyline_locus([[0, 0], [L, 0]], 0.01)
    assert time_optimal(line, a).duration == pytest.approx(2 * math.sqrt(L / a), rel=1e-6)
    # the same length on a diagonal: both axes work, a√2 along the line
    diag = polyline_locus([[0, 0], [L / math.sqrt(2), L / math.sqrt(2)]], 0.01)
    t_diag = time_optimal(diag, a).duration
    assert t_diag == pytest.approx(2 * math.sqrt(L / (a * math.sqrt(2))), rel=1e-6)
    assert t_diag < time_optimal(line, a).duration


def test_equal_robots_optimum_is_single_over_sqrt2():
    rig = DualGantryParams().with_limits(1.0)
    for locus in (s_locus(), v_locus()):
        coop = plan_optimal(rig, locus)
        single = plan_optimal(rig, locus, single=True)
        assert coop.metrics["continuous_time"] == pytest.approx(
            single.metrics["continuous_time"] / math.sqrt(2), rel=1e-9)
        assert coop.metrics["split_w"] == 0.5


def test_ordering_optimal_thesis_single(plans):
    # The optimum is the continuous-time optimum sampled at T_s (duration rounded up to a
    # whole sample, plus the hold sample); a discrete planner whose first step already uses
    # the full second difference can be up to ~2 samples faster, so allow 2 T_s.
    for c in CASES:
        opt = plans[(c, "optimal")][2].duration
        th = plans[(c, "thesis")][2].duration
        sing = plans[(c, "single")][2].duration
        th_s = plans[(c, "thesis-single")][2].duration
        assert opt <= th + 2 * TS
        assert th <= sing
        assert sing <= th_s + 2 * TS
        assert opt < sing


def test_unequal_robots_and_the_fairness_band():
    locus = s_locus()
    rig = DualGantryParams().with_limits(1.0, 0.5)
    on = plan_optimal(rig, locus)
    off = plan_optimal(rig, locus, fairness=None)
    # proportional split 2/3 is outside [0.35, 0.65]: the band clips it to 0.65
    assert off.metrics["split_w"] == pytest.approx(2 / 3)
    assert on.metrics["split_w"] == pytest.approx(0.65)
    assert on.metrics["fairness_costs_time"] and not off.metrics["fairness_costs_time"]
    a_on = min(1.0 / 0.65, 0.5 / 0.35)
    assert on.metrics["continuous_time"] == pytest.approx(
        off.metrics["continuous_time"] * math.sqrt(1.5 / a_on), rel=1e-9)
    for plan in (on, off):
        for j in JOINTS:
            lim = rig.robot(j[0]).a_max
            assert np.max(np.abs(second_differences(plan[j], TS))) <= lim * (1 + ACC_TOL)
    # the thesis planner with unequal robots also respects each robot's own limit
    th = plan_thesis(rig, locus)
    for j in JOINTS:
        lim = rig.robot(j[0]).a_max
        assert np.max(np.abs(second_differences(th[j], TS))) <= lim * (1 + ACC_TOL)
    assert th.duration >= on.duration - 2 * TS


def test_best_constant_split_in_band():
    band = FairnessBand()
    for a_a, a_b in [(1.0, 1.0), (1.0, 0.5), (0.3, 1.0), (1.0, 0.6)]:
        sp = choose_split(a_a, a_b, band)
        ws = np.linspace(band.lo, band.hi, 2001)
        best = np.max(np.minimum(a_a / ws, a_b / (1 - ws)))
        # no split on a fine grid of the band beats it, and it is (nearly) attained there
        assert sp.a_eff >= best * (1 - 1e-12)
        assert sp.a_eff <= best * (1 + 1e-3)
        assert sp.a_eff == pytest.approx(min(a_a / sp.w, a_b / (1 - sp.w)), rel=1e-12)
        assert band.lo <= sp.w <= band.hi


def test_thesis_reports_fold_backs_and_where_it_fails(plans):
    m = plans[("s", "thesis")][2].metrics
    for key in ("completion_time", "fold_backs", "max_fold_back_degree", "fairness_min",
                "fairness_max", "fairness_overall", "wall_time_s", "knots_evaluated"):
        assert key in m
    assert m["fold_backs"] > 0 and m["max_fold_back_degree"] >= 1
    plan = plans[("s", "thesis")][2]
    assert set(np.unique(plan["mode"])) <= {0.0, 1.0, 2.0, 3.0}
    assert np.any(plan["mode"] > 0) and np.any(plan["mode"] == 0)
    rig = DualGantryParams()
    with pytest.raises(InfeasibleError, match=r"s = .* m.*t = .* s"):
        plan_thesis(rig, s_locus(), max_steps=50)


def test_bad_inputs():
    with pytest.raises(ParameterError, match="symmetric"):
        FairnessBand(0.3, 0.6)
    with pytest.raises(ParameterError, match="LO:HI"):
        FairnessBand.parse("half")
    assert FairnessBand.parse("off") is None
    assert FairnessBand.parse("0.4:0.6") == FairnessBand(0.4, 0.6)
    with pytest.raises(ParameterError, match="acceleration limit"):
        time_optimal(s_locus(), -1.0)
    with pytest.raises(ParameterError, match="a_max must be > 0"):
        DualGantryParams().with_limits(0.0)


@pytest.mark.parametrize("seed", range(6))
def test_optimal_on_random_polylines(seed):
    """Random CSV-like loci (tangent-arc corners, some clipped): the same per-sample
    properties hold, for equal and unequal robots."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.uniform(-0.02, 0.02, (int(rng.integers(2, 6)), 2)), axis=0)
    # keep_shape=False: the planners on every chain, also where a clipped corner loses the
    # polyline's shape (a user's CSV like that is refused)
    locus = polyline_locus(np.vstack([[0, 0], pts]), float(rng.uniform(0.001, 0.01)),
                           keep_shape=False)
    a_a, a_b = float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.3, 2.0))
    rig = DualGantryParams().with_limits(a_a, a_b)
    plan = plan_optimal(rig, locus)
    for j in JOINTS:
        acc = second_differences(plan[j], TS)
        assert np.max(np.abs(acc)) <= rig.robot(j[0]).a_max * (1 + ACC_TOL)
        assert plan[j][-1] == plan[j][-2]
    rel = np.stack([plan["rel_x"], plan["rel_y"]], axis=1)
    assert np.max(locus.distance(rel)) <= LOCUS_TOL
    np.testing.assert_allclose(rel[-1], locus.end_point, atol=LOCUS_TOL)
    w = plan.metrics["split_w"]
    assert 0.35 <= w <= 0.65
    # never faster than the Minkowski bound allows: compare with TOPP under a_A + a_B
    bound = time_optimal(locus, a_a + a_b).duration
    assert plan.metrics["continuous_time"] >= bound * (1 - 1e-9)


@pytest.mark.parametrize("seed", [0, 7])
def test_thesis_on_random_polylines(seed):
    """The thesis planner finishes on random loci (seed 7 has a tight corner on which an
    earlier reading crawled for 50 000 knots) with every per-sample property intact."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.uniform(-0.02, 0.02, (int(rng.integers(2, 5)), 2)), axis=0)
    locus = polyline_locus(np.vstack([[0, 0], pts]), float(rng.uniform(0.002, 0.01)),
                           keep_shape=False)
    rig = DualGantryParams().with_limits(1.0)
    plan = plan_thesis(rig, locus)
    for j in JOINTS:
        assert np.max(np.abs(second_differences(plan[j], TS))) <= 1.0 * (1 + ACC_TOL)
        assert plan[j][-1] == plan[j][-2]
    rel = np.stack([plan["rel_x"], plan["rel_y"]], axis=1)
    assert np.max(locus.distance(rel)) <= LOCUS_TOL
    np.testing.assert_allclose(rel[-1], locus.end_point, atol=LOCUS_TOL)
    assert 0.35 - 1e-9 <= plan.metrics["fairness_min"] <= plan.metrics["fairness_max"] <= 0.65 + 1e-9
    assert plan.duration >= plan_optimal(rig, locus).duration - 2 * TS


def test_a_locus_beyond_the_travel_is_infeasible_with_where():
    # a 1 m straight line cannot fit gantries with 0.4 m of travel: refused, naming the robot,
    # the axis, its travel and the time (or, for the optimum, the splits the travel allows),
    # never a plan whose axes would sit at their stops
    loc = polyline_locus(np.array([[0.0, 0.0], [1.0, 0.0]]), corner_radius=0.005)
    with pytest.raises(InfeasibleError, match=r"robot A's x axis would leave its travel \[0, 0.4\] m.*t = "):
        plan_thesis(DualGantryParams(), loc)
    with pytest.raises(InfeasibleError, match=r"any constant split: robot B's x axis travel "
                       r"\[0, 0.4\] m needs A's share w >= 0.8 and robot A's x axis travel "
                       r"\[0, 0.4\] m needs w <= 0.2"):
        plan_optimal(DualGantryParams(), loc)


def test_optimal_split_respects_the_travel():
    # review: robots at 1.0 and 0.5 m/s², band off, a 0.35 m line in x: the proportional
    # split 2/3 takes A to 0.2 + 0.233 m > 0.4 m, but other splits fit:
    # A needs 0.35 w <= 0.2, B needs 0.35 (1 - w) <= 0.2, so w in [3/7, 4/7]
    rig = DualGantryParams().with_limits(1.0, 0.5)
    line = polyline_locus(np.array([[0.0, 0.0], [0.35, 0.0]]), 0.005)
    plan = plan_optimal(rig, line, fairness=None)
    w = plan.metrics["split_w"]
    assert w == pytest.approx(4 / 7, rel=1e-12)          # the best a_eff in [3/7, 4/7]
    assert plan.params["travel_split_range"] == pytest.approx([3 / 7, 4 / 7], rel=1e-12)
    a_eff = min(1.0 / w, 0.5 / (1 - w))
    assert plan.metrics["a_rel_limit"] == pytest.approx(a_eff, rel=1e-12)
    # closed form on an axis-aligned line under the relative limit a_eff
    assert plan.metrics["continuous_time"] == pytest.approx(2 * math.sqrt(0.35 / a_eff),
                                                            rel=1e-6)
    for g in ("A", "B"):
        for ax in ("x", "y"):
            lo, hi = rig.robot(g).joint_range(ax)
            q = plan[f"{g}.{ax}"]
            assert q.min() >= lo - 1e-12 and q.max() <= hi + 1e-12
    for j in JOINTS:
        assert np.max(np.abs(second_differences(plan[j], TS))) <= rig.robot(j[0]).a_max * (1 + ACC_TOL)
    # the travel range and a band that do not meet: said so
    band = FairnessBand(0.05, 0.95)
    assert plan_optimal(rig, line, fairness=band).metrics["split_w"] == pytest.approx(4 / 7)
    long_line = polyline_locus(np.array([[0.0, 0.0], [0.39, 0.0]]), 0.005)  # w in [0.487, 0.513]
    # start near the top of the y travel, 0.35 m down: B's y needs 0.35 (1 - w) <= 0.01
    with pytest.raises(InfeasibleError, match=r"fairness band \[0.4, 0.6\].*w only in"):
        plan_optimal(DualGantryParams(start=(0.2, 0.39)).with_limits(1.0, 0.5),
                     polyline_locus(np.array([[0.0, 0.0], [0.0, -0.35]]), 0.005),
                     fairness=FairnessBand(0.4, 0.6))
    assert plan_optimal(rig, long_line, fairness=None).metrics["split_w"] == pytest.approx(
        0.2 / 0.39, rel=1e-12)


def _assert_thesis_plan_valid(rig, locus, plan, band=(0.35, 0.65)):
    for j in JOINTS:
        acc = second_differences(plan[j], TS)
        assert np.max(np.abs(acc)) <= rig.robot(j[0]).a_max * (1 + ACC_TOL), j
        assert plan[j][-1] == plan[j][-2]
    rel = np.stack([plan["rel_x"], plan["rel_y"]], axis=1)
    assert np.max(locus.distance(rel)) <= LOCUS_TOL
    np.testing.assert_allclose(rel[-1], locus.end_point, atol=LOCUS_TOL)
    assert band[0] - 1e-9 <= plan.metrics["fairness_min"]
    assert plan.metrics["fairness_max"] <= band[1] + 1e-9


def test_thesis_stops_at_the_end_of_the_s_with_the_band_off():
    # review: the end's fold-back could not go back past the restart point of a short
    # landing and failed ("folding back to t = 0.612 s does not help"); the optimum plans it
    rig = DualGantryParams().with_limits(1.0)
    locus = s_locus()
    plan = plan_thesis(rig, locus, fairness=None)
    _assert_thesis_plan_valid(rig, locus, plan, band=(0.0, 1.0))
    assert plan.duration >= plan_optimal(rig, locus, fairness=None).duration - 2 * TS


def test_thesis_band_off_keeps_the_robots_moving_opposite():
    # sec. 4.4.2: the end effectors move along the inter-knot vector "but opposite in
    # direction"; with the band off the share is limited to [0, 1] (before: up to 2.9 on the V,
    # B following A)
    rig = DualGantryParams().with_limits(0.5)
    locus = v_locus()
    plan = plan_thesis(rig, locus, fairness=None)
    _assert_thesis_plan_valid(rig, locus, plan, band=(0.0, 1.0))
    d_a = np.stack([plan["A.ee_x"], plan["A.ee_y"]], axis=1)
    d_b = np.stack([plan["B.ee_x"], plan["B.ee_y"]], axis=1)
    f = step_fairness(d_a, d_b)
    f = f[np.isfinite(f)]
    assert f.min() >= -1e-9 and f.max() <= 1.0 + 1e-9
    sa, sb = np.diff(d_a, axis=0), np.diff(d_b, axis=0)
    dot = np.sum(sa * sb, axis=1)
    scale = np.hypot(sa[:, 0], sa[:, 1]) * np.hypot(sb[:, 0], sb[:, 1])
    assert np.all(dot <= 1e-9 * scale + 1e-18)   # never the same way
    assert plan.params["fairness"] is None
