"""The two-stage cooperative planner (sec. 3.4): properties of its plan, its search and its errors.

Tolerances: at every knot P_A − P_B equals the objective within 1e-9 m (inverse kinematics is
exact; rounding is ~1e-16 m); knot-level accelerations within f·(1 + 1e-9).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from models.arm import DualArmParams
from models.errors import InfeasibleError, ParameterError
from planners.coop_trajectory import CoopTrajectory
from planners.locus import arc_chain, csv_locus, s_locus, v_locus
from planners.plan import Plan
from planners.two_stage import (JOINTS, SearchFailed, TwoStageSpec, backtracking_search, k_grid,
                                plan_two_stage)

KNOT_TOL = 1e-9  # m
F = 0.3


@pytest.fixture(scope="module")
def thesis():
    calls = []
    res = plan_two_stage(TwoStageSpec(), progress=lambda *a: calls.append(a))
    return res, calls


def _rest_padded_second_difference(q: np.ndarray, T: float) -> np.ndarray:
    qq = np.vstack([q[:1], q, q[-1:]])
    return np.diff(qq, n=2, axis=0) / T**2


# ------------------------------------------------------------------ the thesis case
def test_relative_position_equals_the_objective_at_every_knot(thesis):
    res, _ = thesis
    arms = DualArmParams()
    q = res.knot_q
    rx, ry = arms.relative((q[:, 0], q[:, 1]), (q[:, 2], q[:, 3]))
    # the objective, computed independently: the specified trajectory delayed by one segment
    traj = CoopTrajectory(s_locus(0.01))
    k = traj.knots(0.1)
    objective = np.vstack([[0.0, 0.0], k.position])
    assert res.knot_q.shape == (objective.shape[0], 4)
    np.testing.assert_allclose(np.stack([rx, ry], 1), objective, atol=KNOT_TOL, rtol=0)
    np.testing.assert_allclose(res.knot_rel, objective, atol=1e-15)


def test_knot_level_accelerations_within_f(thesis):
    res, _ = thesis
    acc = _rest_padded_second_difference(res.knot_q, 0.1)
    assert np.max(np.abs(acc)) <= F * (1 + 1e-9)
    # the stop condition: velocity 0 at the last knot within f
    assert np.all(np.abs(res.knot_q[-1] - res.knot_q[-2]) / 0.1 <= F * 0.1 * (1 + 1e-9))
    for j, name in enumerate(JOINTS):
        assert res.stats.peak_knot_acceleration[name] == pytest.approx(np.max(np.abs(acc[:, j])))


def test_interpolation_passes_the_knots_with_the_knot_velocities(thesis):
    res, _ = thesis
    plan, Ts, m = res.plan, 0.002, 50
    q = plan.commands()
    np.testing.assert_allclose(plan.t[::m], res.knot_t, atol=1e-12)
    np.testing.assert_allclose(q[::m], res.knot_q, atol=1e-12)
    # knot velocity = Euler forward difference, 0 at the last knot
    v = np.vstack([np.diff(res.knot_q, axis=0) / 0.1, np.zeros((1, 4))])
    np.testing.assert_allclose(res.knot_v, v, atol=1e-12)
    # the sampled positions have these velocities at the interior knots: central difference
    # of the 2 ms samples, whose error is at most (|a+| + |a-|)·Ts/4 <= 6f·Ts/4
    idx = np.arange(1, res.knot_q.shape[0] - 1) * m
    c = (q[idx + 1] - q[idx - 1]) / (2 * Ts)
    np.testing.assert_allclose(c, v[1:-1], atol=6 * F * Ts / 4 + 1e-12)


def test_sampled_acceleration_peaks_at_no_more_than_3f(thesis):
    res, _ = thesis
    q = res.plan.commands()
    sd = np.diff(q, n=2, axis=0) / 0.002**2
    assert np.max(np.abs(sd)) <= 3 * F * (1 + 1e-6)
    # and the quartic really uses its ±3f: the peak is close to 3 × the knot-level peak
    knot_peak = np.max(np.abs(res.knot_acc), axis=0)
    assert np.all(np.max(np.abs(sd), axis=0) >= 0.9 * 3 * knot_peak)
    for j, name in enumerate(JOINTS):
        assert res.stats.peak_sample_acceleration[name] == pytest.approx(np.max(np.abs(sd[:, j])))
        assert res.stats.peak_interp_acceleration[name] == pytest.approx(3 * knot_peak[j])


def test_start_and_end_at_rest(thesis):
    res, _ = thesis
    q = res.plan.commands()
    Ts = 0.002
    np.testing.assert_allclose(res.knot_v[0], 0.0, atol=0)
    np.testing.assert_allclose(res.knot_v[-1], 0.0, atol=0)
    # first and last sample steps are O(a·Ts²): velocity there is 0, acceleration <= 3f
    assert np.max(np.abs(q[1] - q[0])) <= 3 * F * Ts**2 / 2 * (1 + 1e-9)
    assert np.max(np.abs(q[-1] - q[-2])) <= 3 * F * Ts**2 / 2 * (1 + 1e-9)
    start = DualArmParams().start
    for r in ("A", "B"):
        assert res.plan[f"{r}.ee_x"][0] == pytest.approx(start[0], abs=1e-12)
        assert res.plan[f"{r}.ee_y"][0] == pytest.approx(start[1], abs=1e-12)


def test_plan_columns_objective_and_files(thesis, tmp_path):
    res, _ = thesis
    plan = res.plan
    assert plan.rig == "arms" and plan.planner == "two-stage"
    assert plan.joints == JOINTS
    for c in JOINTS + ("A.ee_x", "A.ee_y", "B.ee_x", "B.ee_y", "rel_x", "rel_y"):
        assert c in plan.columns
    traj = CoopTrajectory(s_locus(0.01))
    obj = traj.position(np.clip(plan.t - 0.1, 0, None))
    np.testing.assert_allclose(plan["rel_x"], obj[:, 0], atol=1e-15)
    np.testing.assert_allclose(plan["rel_y"], obj[:, 1], atol=1e-15)
    assert plan["rel_x"][0] == 0.0 and plan["rel_y"][0] == 0.0
    assert plan.duration == pytest.approx(0.1 + math.ceil(traj.duration / 0.1) * 0.1)
    # the achieved relative motion between knots stays close to the objective (measured)
    ach = np.stack([plan["A.ee_x"] - plan["B.ee_x"], plan["A.ee_y"] - plan["B.ee_y"]], 1)
    err = np.linalg.norm(ach - obj, axis=1)
    assert res.stats.max_interp_error == pytest.approx(err.max())
    assert res.stats.max_knot_error <= KNOT_TOL
    plan.save(tmp_path / "p")
    back = Plan.load(tmp_path / "p")
    np.testing.assert_allclose(back.commands(), plan.commands(), rtol=1e-15)
    meta = json.loads((tmp_path / "p" / "plan.json").read_text())
    p = meta["params"]
    assert p["T"] == 0.1 and p["T_s"] == 0.002 and p["f"] == 0.3 and p["grid"] == 21
    assert p["rig"]["A"]["l2"] == 0.27 and p["rig"]["B"]["l3"] == 0.215
    assert p["rig"]["base_B"] == [0.6, 0.0] and p["rig"]["axis_signs_B"] == [-1, 1]
    assert p["locus"]["name"] == "s" and p["v_max_c"] == 0.035
    for key in ("nodes_expanded", "deletions", "fold_backs", "fairness", "wall_time",
                "peak_knot_acceleration", "peak_sample_acceleration"):
        assert key in meta["metrics"]


def test_fairness_statistic_and_progress(thesis):
    res, calls = thesis
    v = res.knot_v
    a, b = np.max(np.abs(v[:, :2])), np.max(np.abs(v[:, 2:]))
    assert res.stats.fairness == pytest.approx(abs(a - b))
    assert res.stats.fairness_ratio == pytest.approx(min(a, b) / max(a, b))
    # the load is shared: B moves as much as A (neither robot idles)
    assert res.stats.fairness_ratio > 0.8
    nodes = [c[2] for c in calls]
    assert nodes == sorted(set(nodes)) and nodes[-1] == res.stats.nodes_expanded
    assert all(c[1] == res.stats.n_segments for c in calls)
    assert {c[0] for c in calls} == set(range(1, res.stats.n_segments))  # every segment shown


def test_progress_is_throttled_while_backtracking():
    calls = []
    # the V's corner at full speed with eq. 3.8's ranking alone (no restart from the seed)
    spec = TwoStageSpec(locus=v_locus(), node_budget=1000, seed="none")
    with pytest.raises(InfeasibleError):
        plan_two_stage(spec, progress=lambda *a: calls.append(a))
    assert 5 <= len(calls) <= 1000 // 200 + 30


def test_one_arm_alone_would_exceed_f_so_both_must_move(thesis):
    # docs/readings.md §1.2: A alone needs ~0.68 rad/s² at knot level; the plan keeps all joints <= f
    arms = DualArmParams()
    res, _ = thesis
    P = np.asarray(arms.start) + res.knot_rel
    a, b = arms.ik_global("A", P[:, 0], P[:, 1])
    alone = _rest_padded_second_difference(np.stack([a, b], 1), 0.1)
    assert np.max(np.abs(alone)) > 2 * F
    assert np.max(np.abs(res.knot_q[:, 2:] - res.knot_q[0, 2:])) > 0.01  # B really moves


# ------------------------------------------------------------- eq. 3.16 short-listing
def test_short_listing_band_holds_and_inf_switches_it_off():
    arms = DualArmParams()
    res0 = plan_two_stage(TwoStageSpec(allowance=0.0))
    res_inf = plan_two_stage(TwoStageSpec(allowance=math.inf))
    res_big = plan_two_stage(TwoStageSpec(allowance=100.0))
    np.testing.assert_array_equal(res_inf.knot_q, res_big.knot_q)
    assert not np.array_equal(res0.knot_q, res_inf.knot_q)  # the band changes the choice
    # independent single-robot references on the same knots
    single = []
    for robot, sign in (("A", 1.0), ("B", -1.0)):
        P = np.asarray(arms.start) + sign * res0.knot_rel
        a, b = arms.ik_global(robot, P[:, 0], P[:, 1])
        single.append(_rest_padded_second_difference(np.stack([a, b], 1), 0.1))
    single = np.hstack(single)
    dual = _rest_padded_second_difference(res0.knot_q, 0.1)
    # the band is checked at knots 1..N-1 (knot 0 is the rest segment, knot N the stop)
    assert np.all(np.abs(dual[1:-1]) <= np.abs(single[1:-1]) * (1 + 1e-9) + 1e-12)
    assert not np.all(np.abs(dual[1:-1]) <= np.abs(single[1:-1]) * 0.5)  # not vacuous


# --------------------------------------------------------------- search vs brute force
def _random_tree(rng, depth, width, p_dead):
    """Children lists keyed by path tuples; each node has up to ``width`` ordered children."""
    children = {}

    def grow(path):
        if len(path) == depth:
            return
        n = int(rng.integers(0, width + 1)) if rng.random() > p_dead else 0
        children[path] = [path + (j,) for j in range(n)]
        for c in children[path]:
            grow(c)
    grow(())
    return children


def _brute_force(children, depth):
    """Lexicographically first root-to-depth path, and the counts of a recursive DFS."""
    goals = [p for p in itertools.chain.from_iterable(children.values()) if len(p) == depth]
    first = min(goals) if goals else None
    counts = {"expanded": 0, "deletions": 0, "fold_backs": 0}

    def visit(path):  # returns True when a goal is found below (recursive, independent)
        if len(path) == depth:
            return True
        counts["expanded"] += 1
        kids = children.get(path, [])
        for c in kids:
            if visit(c):
                return True
        if kids:
            counts["fold_backs"] += 1
        if path:
            counts["deletions"] += 1
        return False
    visit(())
    return first, counts


@pytest.mark.parametrize("seed", range(40))
def test_backtracking_search_equals_brute_force_on_random_trees(seed):
    rng = np.random.default_rng(seed)
    depth = int(rng.integers(1, 6))
    children = _random_tree(rng, depth, width=3, p_dead=0.25)
    first, counts = _brute_force(children, depth)
    expand = lambda level, node: children.get(node, [])  # noqa: E731
    if first is None:
        with pytest.raises(SearchFailed) as e:
            backtracking_search((), depth, expand, node_budget=10**6)
        assert e.value.reason == "exhausted"
        st = e.value.stats
    else:
        res = backtracking_search((), depth, expand, node_budget=10**6)
        assert res.nodes[-1] == first
        assert res.ranks == first
        st = res.stats
    assert (st.nodes_expanded, st.deletions, st.fold_backs) == (
        counts["expanded"], counts["deletions"], counts["fold_backs"])


def test_backtracking_search_budget():
    children = {(): [(0,), (1,)], (0,): [], (1,): [(1, 0)]}
    with pytest.raises(SearchFailed) as e:
        backtracking_search((), 2, lambda lv, n: children.get(n, []), node_budget=2)
    assert e.value.reason == "budget" and e.value.stats.nodes_expanded == 2
    res = backtracking_search((), 2, lambda lv, n: children.get(n, []), node_budget=3)
    assert res.nodes[-1] == (1, 0) and res.stats.deletions == 1 and res.stats.fold_backs == 0


def _tiny_spec(f=0.08):
    line = arc_chain(math.pi / 4, [(0.0, 0.004)], name="line")
    return TwoStageSpec(locus=line, v_max=0.01, a_max=0.02, T=0.2, grid=3, f=f,
                        allowance=math.inf, node_budget=10**5)


def _brute_force_arms(spec):
    """Every complete k-sequence of the tiny case, evaluated with scalar kinematics; the
    lexicographic minimum of (Z, grid index) per level is what Fig. 3.4's search must pick."""
    arms, T, f = spec.arms, spec.T, spec.f
    k = CoopTrajectory(spec.locus, spec.v_max, spec.a_max).knots(T)
    rel = np.vstack([[0.0, 0.0], k.position])
    N = rel.shape[0] - 1
    grid = [np.array(p) for p in itertools.product(np.linspace(-1, 1, spec.grid), repeat=2)]
    q0 = arms.start_configuration()
    qa0 = np.array([q0["A.alpha"], q0["A.beta"]])
    qb0 = np.array([q0["B.alpha"], q0["B.beta"]])
    lim = f * (1 + 1e-12)
    found = []

    def rec(i, qa, va_prev, qb, qb_prev, key, path):
        if i == N:
            found.append((key, path))
            return
        eps = spec.motion_weight
        for gi, kk in enumerate(grid):
            va = va_prev + f * kk * T
            qa1 = qa + va * T
            X, Y = arms.fk_global("A", qa1[0], qa1[1])
            try:
                a, b = arms.ik_global("B", float(X) - rel[i + 1, 0], float(Y) - rel[i + 1, 1])
                arms.a.check_limits(qa1[0], qa1[1])
            except InfeasibleError:
                continue
            qb1 = np.array([float(a), float(b)])
            if np.any(np.abs((qb1 - 2 * qb + qb_prev) / T**2) > lim):
                continue
            vb = (qb1 - qb) / T
            if i + 1 == N and (np.any(np.abs(va) > lim * T) or np.any(np.abs(vb) > lim * T)):
                continue
            ma, mb = np.max(np.abs(va)), np.max(np.abs(vb))
            z = abs(ma - mb) + eps * (ma + mb)
            rec(i + 1, qa1, va, qb1, qb, key + ((z, gi),), path + (qa1,))
    rec(1, qa0, np.zeros(2), qb0, qb0, (), ())
    return found


def test_tiny_arms_case_equals_brute_force_and_needed_backtracking():
    spec = _tiny_spec()
    res = plan_two_stage(spec)
    found = _brute_force_arms(spec)
    assert len(found) > 1
    key, path = min(found, key=lambda kp: kp[0])
    np.testing.assert_allclose(res.knot_q[2:, :2], np.array(path), atol=1e-12)
    assert res.stats.fold_backs >= 1 and res.stats.deletions >= 1
    # the greedy path (best child at every level) dies, so the answer is not the greedy one
    assert res.stats.nodes_expanded > res.stats.n_segments - 1


def test_k_grid_is_the_equispaced_square():
    g = k_grid(5)
    assert g.shape == (25, 2)
    assert set(np.round(g[:, 0], 12)) == {-1.0, -0.5, 0.0, 0.5, 1.0}
    assert tuple(g[0]) == (-1.0, -1.0) and tuple(g[1]) == (-1.0, -0.5)


# ------------------------------------------------------------------------ failures
def test_no_solution_names_the_segment_and_time():
    # on the 3-point grid alone (no seed) the tiny case has no decomposition ...
    with pytest.raises(InfeasibleError, match=r"no decomposition.*segment \d+ \(t = [\d.]+\.\.[\d.]+ s\)"):
        plan_two_stage(dataclasses.replace(_tiny_spec(f=0.05), seed="none"))
    # ... but the initial solution's own continuation (k off the grid, within [-1, 1]²) is one
    spec = _tiny_spec(f=0.05)
    res = plan_two_stage(spec)
    _check_plan(res, spec)
    assert [a["outcome"] for a in res.stats.search_attempts] == ["exhausted", "found"]
    # far below what the S needs, the infeasibility certificate refuses it before any search:
    # the arms cannot even have moved far enough by then, with the numbers
    with pytest.raises(InfeasibleError, match=r"infeasible at this speed: at t = [\d.]+ s .* no "
                                              r"configuration .* within f = 0.001 rad/s² \(each "
                                              r"joint within [\d.e-]+ rad of its start"):
        plan_two_stage(TwoStageSpec(f=0.001))
    # and a little less below it, the locus point is reachable but its acceleration is not
    with pytest.raises(InfeasibleError, match=r"infeasible at this speed: at t = [\d.]+ s .* the "
                                              r"locus needs [\d.]+ m/s² of relative acceleration"):
        plan_two_stage(TwoStageSpec(f=0.1))


def test_node_budget_exhausted_is_a_clear_error():
    # the V at full speed: its corner (0.235 m/s² relative) is where the search gets stuck,
    # and the hint says so instead of blaming the speed in general or the stop condition
    spec = TwoStageSpec(locus=v_locus(), node_budget=200, seed="none")
    with pytest.raises(InfeasibleError, match=r"node budget of 200 .*segment 1[4-7] \(t = ") as e:
        plan_two_stage(spec)
    msg = str(e.value)
    assert "joint acceleration > f" in msg and "0.235 m/s²" in msg and "corner" in msg


@pytest.mark.parametrize("kw, match", [
    ({"grid": 4}, "odd"), ({"grid": 1}, "odd"), ({"T": 0.101}, "integer multiple"),
    ({"allowance": -0.1}, "allowance"), ({"f": 0.0}, "f "), ({"fairness": "max"}, "fairness"),
    ({"node_budget": 0}, "node_budget"), ({"v_max": -1.0}, "v_max"), ({"locus": "s"}, "Locus"),
])
def test_spec_validation(kw, match):
    with pytest.raises(ParameterError, match=match):
        TwoStageSpec(**kw)


def test_running_fairness_reading_also_satisfies_the_limits():
    res = plan_two_stage(TwoStageSpec(fairness="running", node_budget=20000))
    acc = _rest_padded_second_difference(res.knot_q, 0.1)
    assert np.max(np.abs(acc)) <= F * (1 + 1e-9)
    assert res.stats.max_knot_error <= KNOT_TOL


def test_end_effector_speed_bound_holds_at_knot_level():
    arms = DualArmParams()
    res = plan_two_stage(TwoStageSpec(ee_speed_max=0.02))
    q = res.knot_q
    for r, cols in (("A", (0, 1)), ("B", (2, 3))):
        X, Y = arms.fk_global(r, q[:, cols[0]], q[:, cols[1]])
        speed = np.hypot(np.diff(X), np.diff(Y)) / 0.1
        assert speed.max() <= 0.02 * (1 + 1e-9)
        assert res.stats.peak_ee_speed_knot[r] == pytest.approx(speed.max())
    # the relative speed is not bounded by it (up to v_max^c = 0.035)
    assert res.stats.peak_ee_speed_knot["rel"] > 0.03
    with pytest.raises(InfeasibleError, match="segment"):
        plan_two_stage(TwoStageSpec(ee_speed_max=0.01, node_budget=500))


# ------------------------------------------ beyond the thesis S (review: drift, stop)
def _check_plan(res, spec):
    """Every property the thesis-case tests check, against independent computations."""
    arms, T, f = spec.arms, spec.T, spec.f
    k = CoopTrajectory(spec.locus, spec.v_max, spec.a_max).knots(T)
    objective = np.vstack([[0.0, 0.0], k.position])
    q = res.knot_q
    assert q.shape == (objective.shape[0], 4)
    rx, ry = arms.relative((q[:, 0], q[:, 1]), (q[:, 2], q[:, 3]))
    np.testing.assert_allclose(np.stack([rx, ry], 1), objective, atol=KNOT_TOL, rtol=0)
    acc = _rest_padded_second_difference(q, T)  # rest before the first and after the last knot
    assert np.max(np.abs(acc)) <= f * (1 + 1e-9)
    np.testing.assert_allclose(res.knot_v[[0, -1]], 0.0, atol=0)
    samples = res.plan.commands()
    Ts = spec.Ts
    assert np.max(np.abs(samples[1] - samples[0])) <= 3 * f * Ts**2 / 2 * (1 + 1e-9)
    assert np.max(np.abs(samples[-1] - samples[-2])) <= 3 * f * Ts**2 / 2 * (1 + 1e-9)
    sd = np.diff(samples, n=2, axis=0) / Ts**2
    assert np.max(np.abs(sd)) <= 3 * f * (1 + 1e-6)
    for j, (lo, hi) in enumerate((arms.a.alpha_range, arms.a.beta_range,
                                  arms.b.alpha_range, arms.b.beta_range)):
        assert lo <= q[:, j].min() and q[:, j].max() <= hi


@pytest.mark.parametrize("factor", [0.25, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0])
def test_s_plans_at_every_speed_factor(factor):
    # 0.6 used to run out of budget at the stop segment (common-mode motion left at the end)
    spec = TwoStageSpec(v_max=0.035 * factor, a_max=0.08 * factor, node_budget=3000)
    _check_plan(plan_two_stage(spec), spec)


@pytest.mark.parametrize("kw", [
    {"v_max": 0.01}, {"v_max": 0.005}, {"v_max": 0.02},                   # S, v only
    {"locus": "v", "v_max": 0.01}, {"locus": "v", "v_max": 0.035 * 0.5, "a_max": 0.04},
    {"locus": "v", "v_max": 0.035 * 0.75, "a_max": 0.06},
])
def test_slow_s_and_v_plan_to_rest(kw):
    # the review's cases: S and V at v_max^c = 0.01 m/s died at their final stop segment
    kw = dict(kw)
    if kw.get("locus") == "v":
        kw["locus"] = v_locus()
    spec = TwoStageSpec(node_budget=3000, **kw)
    res = plan_two_stage(spec)
    _check_plan(res, spec)
    # bounded common-mode drift: no joint turns by 0.9 rad or more over the plan (the drifting
    # search turned A's alpha by ~1 rad on the slow S before it died; measured now: 0.09 rad
    # on the slow S, up to 0.83 rad on the V at half speed)
    assert np.max(np.ptp(res.knot_q, axis=0)) < 0.9


POLYLINE = "x,y\n0,0\n.01,0\n.01,.01\n.02,.01\n"


def test_csv_polyline_plans_where_it_is_feasible_and_says_why_where_not(tmp_path):
    path = tmp_path / "poly.csv"
    path.write_text(POLYLINE)
    spec = TwoStageSpec(locus=csv_locus(str(path), 0.005), v_max=0.02, node_budget=3000)
    _check_plan(plan_two_stage(spec), spec)
    # at full speed its 5 mm corners need 0.228 m/s² relative acceleration, more than the
    # arms can give there: proven before any search, naming the corner's time, the need and
    # the factor to try (not the stop condition, not the budget)
    with pytest.raises(InfeasibleError, match=r"infeasible at this speed: at t = 0\.[4-7] s .*"
                                              r"needs 0\.228 m/s² .*by a factor of about 0\.\d\d"):
        plan_two_stage(TwoStageSpec(locus=csv_locus(str(path), 0.005), node_budget=300))


def test_the_stop_bound_holds_at_every_knot_and_eq_3_8_alone_plans_the_thesis_case_alike(thesis):
    # the rest bound the pruning enforces, |v_j,i| <= f T (N - i), holds at every knot of the
    # plan; and ranking by eq. 3.8 alone (motion_weight 0) gives the same thesis knots. (The
    # search never backtracks on the thesis case, so the pruning cannot change it there; the
    # slow-speed, V and polyline cases above are where it acts.)
    res, _ = thesis
    N = res.knot_v.shape[0] - 1
    i = np.arange(N + 1)[:, None]
    assert np.all(np.abs(res.knot_v) <= F * 0.1 * (N - i) * (1 + 1e-9))
    # and with eq. 3.8 alone (motion_weight 0) the thesis case plans the same knots
    res0 = plan_two_stage(TwoStageSpec(motion_weight=0.0))
    np.testing.assert_array_equal(res0.knot_q, res.knot_q)


def test_motion_weight_validation():
    with pytest.raises(ParameterError, match="motion_weight"):
        TwoStageSpec(motion_weight=-0.1)


def test_between_knots_the_locus_error_is_within_the_stated_bound(thesis):
    # issue 10: the 0.11 mm between knots was reported, never bounded. P_A − P_B from forward
    # kinematics of the plan's joint columns against the (delayed) objective at every 2 ms
    # sample, within interp_error_bound (T²/8 × the largest relative acceleration the
    # quartics and the objective can have; planners.two_stage.interpolation_error_bound)
    res, _ = thesis
    plan, arms = res.plan, DualArmParams()
    xa, ya = arms.fk_global("A", np.asarray(plan["A.alpha"]), np.asarray(plan["A.beta"]))
    xb, yb = arms.fk_global("B", np.asarray(plan["B.alpha"]), np.asarray(plan["B.beta"]))
    traj = CoopTrajectory(s_locus(), 0.035, 0.08)
    obj = traj.position(np.clip(plan.t - 0.1, 0.0, None))
    err = np.hypot(xa - xb - obj[:, 0], ya - yb - obj[:, 1])
    assert 0.05e-3 < np.max(err) <= res.stats.interp_error_bound < 2e-3
    assert res.stats.max_interp_error == pytest.approx(np.max(err), rel=1e-9)
