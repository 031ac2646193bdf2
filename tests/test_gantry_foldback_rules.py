"""The thesis gantry planner's rules (sec. 4.3.2) checked one at a time on cases computed by
hand, and its bang-bang property on whole plans.

The hand cases: a straight locus along +x, both robots a = 1 m/s², T = 2 ms, so aT² = 4 µm.
At the knot the relative step was n_prev = 40 µm; A moves at +0.01 m/s (20 µm a step), B at
−0.01 m/s (−20 µm a step): each takes half of the relative step. Along x the numbers are

- A's reachable interval (step e, eq. 4.17): μ ∈ [vT − aT², vT + aT²] = [16, 24] µm;
- B's complementary step (h, eq. 4.11) δ_B = μ − n, its acceleration (i, j)
  (δ_B − v_B T)/T² = (μ − n + 20 µm)/4 µm must be in [−1, 1], i.e. n − μ ∈ [16, 24] µm;
- the band (eq. 4.15): 0.35 n ≤ μ ≤ 0.65 n.

So progressive mode (A furthest, largest ds; steps f, l) reaches n = 24 + 24 = 48 µm (both
accelerate at their limit); B folding back alone (q: smallest ds, A still progressive)
gives n = 40 µm (A's μ = 24 µm, B at its deceleration limit); both folding back (A shortest
point, B smallest ds) n = 16 + 16 = 32 µm. Tolerance: the increment search resolves ds to
W/8000 with W = √2·2aT² ≈ 11.3 µm, i.e. 1.4 nm; asserted within 2 nm.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.gantry import DualGantryParams
from planners import loci_library as ll
from planners.gantry_common import FairnessBand, second_differences
from planners.gantry_thesis import ThesisGantryPlanner, _Knot, plan_thesis
from planners.gantry_optimal import plan_optimal
from planners.locus import arc_chain, polyline_locus, s_locus, v_locus

UM = 1e-6
RES = 2e-9          # the increment search's resolution, with margin (module docstring)


def _line_planner(fairness: FairnessBand | None = FairnessBand()) -> ThesisGantryPlanner:
    rig = DualGantryParams().with_limits(1.0)
    line = arc_chain(0.0, [(0.0, 0.01)], name="line")
    return ThesisGantryPlanner(rig, line, fairness)


def _knot() -> _Knot:
    return _Knot(s=0.001, rel=np.array([0.001, 0.0]), va=np.array([0.01, 0.0]),
                 vb=np.array([-0.01, 0.0]), n_prev=40 * UM)


def test_step_e_a_moves_along_d_within_its_box_and_the_band():
    p = _line_planner()
    ds = np.array([40 * UM, 20 * UM, 60 * UM])
    far = p.search.evaluate(_knot(), ds, fold_a=False)
    near = p.search.evaluate(_knot(), ds, fold_a=True)
    # ds = 40 µm: box [16, 24] within the band [14, 26]: furthest 24, shortest 16 µm, along +x
    np.testing.assert_allclose(far.da[0], [24 * UM, 0.0], atol=1e-15)
    np.testing.assert_allclose(near.da[0], [16 * UM, 0.0], atol=1e-15)
    # h) B makes the rest: δ_B = δ_A − d
    np.testing.assert_allclose(far.db[0], [-16 * UM, 0.0], atol=1e-15)
    # ds = 20 µm: the band [7, 13] µm misses A's box [16, 24]: no solution for A (eq. 4.23)
    assert not far.feasible_a[1] and not far.feasible[1]
    # ds = 60 µm: μ = 24 µm, δ_B = −36 µm: B would need (−36 + 20)/4 = −4 m/s² (j fails)
    assert far.feasible_a[2] and not far.feasible[2]


def test_an_axis_the_segment_does_not_move_along_must_stop_eq_4_21():
    p = _line_planner()
    k = _knot()._replace(va=np.array([0.01, 0.003]))     # A drifts in y at 3 mm/s
    # |v_y T| = 6 µm > aT² = 4 µm: A cannot stop its y axis in one step, whatever ds
    out = p.search.evaluate(k, np.array([40 * UM]), fold_a=False)
    assert not out.feasible_a[0]
    k = k._replace(va=np.array([0.01, 0.0015]))           # 3 µm ≤ 4 µm: it can
    assert p.search.evaluate(k, np.array([40 * UM]), fold_a=False).feasible_a[0]


@pytest.mark.parametrize("fold_a, fold_b, expected", [
    (False, False, 48 * UM),   # f, l) progressive: both accelerate at their limit
    (False, True, 40 * UM),    # q) B folds back: smallest ds, A still takes its furthest point
    (True, True, 32 * UM),     # q) both fold back: both decelerate at their limit
])
def test_steps_f_l_q_the_increment_each_mode_chooses(fold_a, fold_b, expected):
    p = _line_planner()
    choice = p.search.best_increment(_knot(), fold_a=fold_a, fold_b=fold_b)
    assert choice.step is not None and not choice.clipped
    assert choice.step.ds == pytest.approx(expected, abs=RES)
    # and it is feasible, while a step beyond it (outwards) is not
    beyond = expected - 3 * RES if fold_b else expected + 3 * RES
    assert p.search.evaluate(_knot(), np.array([choice.step.ds]), fold_a).feasible[0]
    assert not p.search.evaluate(_knot(), np.array([beyond]), fold_a).feasible[0]


def _planner_with_knots(n: int) -> ThesisGantryPlanner:
    """A planner whose state holds ``n + 1`` knots of a slow start along the line."""
    p = _line_planner()
    st = p.state
    for k in range(1, n + 1):
        st.s.append(k * 10 * UM)
        st.pa.append(np.array([k * 5 * UM, 0.0]))
        st.pb.append(np.array([-k * 5 * UM, 0.0]))
        st.mode.append(0)
    st.i = n
    return p


def test_steps_o_p_r_pointer_degree_and_stepping_back():
    p = _planner_with_knots(10)
    st = p.state
    # o) first no-solution for B at knot 10: its pointer stores s, degree 1; p) back 1 knot
    p._fold_back("B", st.s[10])
    assert st.pointer["B"] == pytest.approx(100 * UM) and st.degree["B"] == 1
    assert st.pointer["A"] == -math.inf and st.degree["A"] == 0
    assert st.i == 9 and len(st.s) == 10                   # knots after 9 forgotten
    # r) failing again before passing the pointer: degree 2, back 2 knots from the failure
    p._fold_back("B", st.s[9])
    assert st.degree["B"] == 2 and st.pointer["B"] == pytest.approx(100 * UM)
    assert st.i == 7 and len(st.s) == 8
    # r) and again: 3
    p._fold_back("B", st.s[7])
    assert st.degree["B"] == 3 and st.i == 4
    # A's pointer is its own: a failure of A sets it, degree 1, B's untouched
    p._fold_back("A", st.s[4])
    assert st.pointer["A"] == pytest.approx(40 * UM) and st.degree["A"] == 1
    assert st.degree["B"] == 3 and st.i == 3
    # o) a failure beyond B's pointer: the pointer moves there and the degree is 1 again
    p2 = _planner_with_knots(12)
    p2.state.pointer["B"], p2.state.degree["B"] = 100 * UM, 3
    p2._fold_back("B", p2.state.s[12])
    assert p2.state.pointer["B"] == pytest.approx(120 * UM) and p2.state.degree["B"] == 1
    assert p2.state.i == 11


def test_step_s_fold_back_is_released_past_the_pointer():
    p = _planner_with_knots(10)
    st = p.state
    st.pointer["B"] = 55 * UM
    st.i = 3                                   # moving at 5 µm a step: above a·T = 2 mm/s
    assert p._fold_modes(50 * UM) == (False, True)      # before B's pointer: B folds back
    assert p._fold_modes(55 * UM) == (False, True)      # at it, still
    assert p._fold_modes(56 * UM) == (False, False)     # past it: progressive again
    st.pointer["A"] = 70 * UM
    assert p._fold_modes(60 * UM) == (True, False)


def test_a_fold_back_with_nowhere_to_go_is_infeasible_at_once():
    p = _planner_with_knots(3)
    p.state.anchor = 3
    with pytest.raises(Exception, match="cannot fold back past its restart point"):
        p._fold_back("A", p.state.s[3])


# ------------------------------------------------------------ the circle cases
def _polygon_circle(n: int, frac: float = 1.0, r: float = 0.02):
    th = np.linspace(0.0, 2 * math.pi * frac, n + 1)
    return polyline_locus(np.stack([r * np.sin(th), r * (1 - np.cos(th))], 1), 0.005)


@pytest.mark.parametrize("loc, a, band", [
    (_polygon_circle(200), 1.0, FairnessBand()),       # the circle.csv
    (_polygon_circle(200), 1.0, None),                 # --fairness off
    (_polygon_circle(100, 0.5), 1.0, FairnessBand()),  # the 20 mm semicircle
])
def test_the_dense_polygon_circle_now_folds_back_and_plans(loc, a, band):
    # the end's fold-back used to take a deceleration stuck mid-way for a short landing and
    # restart from a fast knot, which then had nowhere to fold back to
    rig = DualGantryParams().with_limits(a)
    plan = plan_thesis(rig, loc, fairness=band)
    for j in ("A.x", "A.y", "B.x", "B.y"):
        assert np.max(np.abs(second_differences(plan[j], plan.ts))) <= a * (1 + 1e-9)
    rel = np.stack([plan["rel_x"], plan["rel_y"]], 1)
    assert np.max(loc.distance(rel)) <= 1e-9
    np.testing.assert_allclose(rel[-1], loc.end_point, atol=1e-9)
    assert plan.metrics["end_fold_backs"] >= 1


# ------------------------------------------------------------------ bang-bang property
BANG_TOL = 1e-3     # the increment search's resolution relative to 2aT² is ~3e-4


@pytest.mark.parametrize("name, loc, a", [("s", s_locus(), 1.0), ("v", v_locus(), 0.5),
                                          ("circle", ll.circle(), 1.0)])
def test_thesis_plan_is_bang_bang_except_at_switches(name, loc, a):
    """Sec. 4.4.3: in either mode a robot moves with the largest acceleration or deceleration
    at one of its axes. At every sample some axis of A or B is at its limit within BANG_TOL,
    except at a mode switch (the sample before, at and after) and the last 8 samples (the
    landing increment bisected onto the end and the stop at stoppage velocity)."""
    rig = DualGantryParams().with_limits(a)
    plan = plan_thesis(rig, loc)
    acc = np.stack([second_differences(plan[j], plan.ts) for j in ("A.x", "A.y", "B.x", "B.y")],
                   axis=1)                            # sample k: centred on k, (N, 4)
    at_limit = np.max(np.abs(acc), axis=1) >= a * (1 - BANG_TOL)
    mode = np.asarray(plan["mode"])
    switch = np.flatnonzero(np.diff(mode) != 0) + 1
    allowed = np.zeros(acc.shape[0], bool)
    for k in switch:
        allowed[max(k - 1, 0):k + 2] = True
    allowed[-8:] = True
    bad = np.flatnonzero(~at_limit & ~allowed)
    assert bad.size == 0, (name, bad[:20])


@pytest.mark.parametrize("name, loc, a", [("s", s_locus(), 1.0), ("v", v_locus(), 0.5)])
def test_optimum_is_bang_bang_in_the_relative_acceleration(name, loc, a):
    """The exact optimum: the relative acceleration P̈_A − P̈_B has an axis at the summed limit
    2a within 2 % (the duration rounded up to whole samples is a uniform slow-down, ≤ 1 %
    here, and the samples of a continuous optimum) on every sample, except where the active
    axis or its sign changes (a switch: the sample before and after) and the first and last."""
    rig = DualGantryParams().with_limits(a)
    plan = plan_optimal(rig, loc)
    rel = np.stack([second_differences(plan["rel_x"], plan.ts),
                    second_differences(plan["rel_y"], plan.ts)], axis=1)
    at_limit = np.max(np.abs(rel), axis=1) >= 2 * a * 0.98
    axis = np.argmax(np.abs(rel), axis=1)
    sign = np.sign(rel[np.arange(rel.shape[0]), axis])
    key = axis * 2 + (sign > 0)
    change = np.flatnonzero(np.diff(key) != 0)
    allowed = np.zeros(rel.shape[0], bool)
    for k in change:
        allowed[max(k - 1, 0):k + 3] = True
    allowed[[0, -1]] = True
    bad = np.flatnonzero(~at_limit & ~allowed)
    assert bad.size == 0, (name, bad[:20])


def test_a_thesis_planner_that_gives_up_names_the_planner_that_plans():
    rig = DualGantryParams().with_limits(1.0)
    with pytest.raises(Exception, match=r"giving up, not a proof.*--planner optimal"):
        plan_thesis(rig, s_locus(), max_steps=50)
