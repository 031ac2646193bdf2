"""The two-stage cooperative planner of thesis sec. 3.4 for the two planar arms.

Stage 1 (segment level, sec. 3.4.4–3.4.5, Fig. 3.4): the cooperative trajectory P_A − P_B
(``planners.coop_trajectory``) is cut into segments of time T. At every knot the planner
grows the state tree of Fig. 3.4:

1. robot A's joint velocities on the grid k1, k2 ∈ [−1, 1] (eq. 3.10, ``grid`` points per
   axis): ``q̇_A,i = q̇_A,i−1 + f·k·T``;
2. A's next knot by Euler's formula (eq. 3.11) ``q_A,i+1 = q_A,i + q̇_A,i·T`` and its tip by
   forward kinematics (eq. 3.12);
3. B's tip by complementary motion (eq. 3.13) so that P_A − P_B equals the objective at the
   knot, and B's joints by inverse kinematics on its elbow branch (eq. 3.14);
4. B's joint accelerations by the second difference (eq. 3.15); a candidate is feasible when
   all four knot-level joint accelerations are within f (A's are f·k by construction), B's
   point is reachable away from singularities and all joints are within their ranges;
5. the short-listing criterion (eq. 3.16) keeps the *refined* candidates;
6. the objective (eq. 3.8) ranks them, best first;
7. depth-first backtracking: only the best remaining child is expanded; a node whose
   expansion yields no refined child is deleted and its next sibling tried; when no sibling
   is left the parent is deleted too and the search backs up one level (fold-back).

Stage 2 (sec. 3.4.7): the knots of all four joints are interpolated at T_s with the
minimum-acceleration quartic (eqs 3.17–3.25, ``planners.quartic``).

Readings where the thesis is open (docs/readings.md §2 asks us to choose and state them):

- **Rest at both ends (boundary conditions).** The quartic of eq. 3.25 forces each segment's
  displacement to v0·T, where v0 is the knot velocity at the segment's start (Euler); a joint
  is at rest at t = 0 only if its first segment does not move. The planner therefore puts one
  *rest segment* before the specified trajectory: knots t_i = i·T with the objective
  rel_0 = rel_1 = 0 and rel_i = spec((i−1)·T) for i ≥ 1, i.e. the plan's objective is the
  specified trajectory delayed by T (the ``rel_x, rel_y`` columns are that delayed objective,
  so they still start at zero). At the end the velocity at the last knot is set to 0 (the
  joints come to rest at the last knot); this adds the *stop condition* to the last segment:
  every joint's knot-level acceleration (0 − q̇_N−1)/T at the last knot must be within f.
  Thus every plan starts and ends at rest and the quartic's ±3f bound holds on every segment.
  The plan lasts N·T = T + ⌈duration/T⌉·T (2.8 s for the thesis case whose specified trajectory
  lasts 2.68 s); ``metrics["spec_duration"]`` and ``metrics["lead_in"]`` report both.
- **B's knot velocities** are the forward differences (q_B,i+1 − q_B,i)/T, the same Euler
  relation (eq. 3.11) that defines A's, so the quartic's displacement condition holds for B
  too; the velocity at the last knot is 0 as for A.
- **Eq. 3.8 is evaluated on the candidate's own knot velocities** (``fairness="knot"``):
  Z = |max(|α̇_A,i|, |β̇_A,i|) − max(|α̇_B,i|, |β̇_B,i|)| for the segment being planned, and the
  smallest Z is best (the thesis prints "Max" but means the smallest difference, docs/readings.md §2).
  ``fairness="running"`` evaluates it on the running maxima over the path so far instead.
  Ties are broken by grid order (k1 then k2, from −1 to +1), so the search is deterministic.
- **Motion weight (not in the thesis).** Eq. 3.8 only compares the two robots' speeds, so it
  is indifferent to a *common-mode* motion: with complementary motion (eq. 3.13) both tips
  can move together with zero relative velocity, and Z is as small for both robots moving
  fast as for both moving little. The best-first search therefore drifts: on the S at
  v_max^c = 0.01 m/s the greedy path turned A's α by 1 rad and drove B's β to its range
  while the relative speed was 0.01 m/s, and on the V it carried both arms into a
  configuration where the corner needs more than f; the dead end showed only many segments
  later, where depth-first backtracking (one level at a time over 441 siblings) cannot undo
  it. The ranking is therefore Z + ε·(max|q̇_A| + max|q̇_B|) with ε = ``motion_weight``
  (0.01, dimensionless): among nearly equally fair children the one that moves less, in the
  sense of the thesis's "an excessive movement of either robot is minimized". At ε = 0.01 the
  thesis case's plan is unchanged bit for bit; ε = 0 restores eq. 3.8 alone.
- **Pruning by necessary conditions (not in the thesis).** A child is infeasible, and is
  dropped at once instead of many levels later, when some joint j (all four) cannot reach
  rest by the last knot: the knot velocity changes by at most f·T per segment (eq. 3.20) and
  q̇_N = 0, so |q̇_j,i| ≤ f·T·(N − i); for i = N − 1 this is the stop condition above. Nor may
  a joint be unable to stop inside its range: moving at q̇ on the segment just planned it
  still travels at least T·Σ_{m≥1} max(|q̇| − m·f·T, 0) before it can be at rest. Both are
  necessary for any completion, so no solution is lost and the first solution in the order of
  Fig. 3.4 is unchanged; they only spare the search the subtrees that cannot finish.
- **Eq. 3.16 is anchored per joint at the single-robot solution and is one-sided in
  magnitude.** The single-robot solution of a robot is that robot following the whole
  cooperative trajectory alone while the other holds still (the degenerate solution the thesis
  calls the special non-terminating solution); its knot-level joint accelerations ᵐa_j^i are
  computed once from its inverse kinematics on the same knots. A candidate is refined when
  every joint satisfies |ᵈa_j^i| ≤ |ᵐa_j^i| + a_allowance, so that the single-robot solution of
  either robot always lies inside the band (its own joints on the boundary, the idle robot's
  at zero). ``allowance = inf`` switches short-listing off.
- **Knot-level tolerance.** Inverse kinematics is exact, so at every knot P_A − P_B equals the
  objective to rounding (tested below 1e-9 m); between knots the quartics of the four joints
  do not keep the relative motion on the locus exactly, and ``metrics`` reports that
  interpolation contour error.

Where the search starts (sec. 3.4.5, fixed in issue 10). The thesis starts the search "with
a non-terminating solution", the single-robot solution, and probes its vicinity; on these arms
the single-robot solution is not within f (A alone needs 0.68 rad/s² on the S, 1.01 on the
V), so it is first shifted (:mod:`planners.two_stage_seed`: a minimax LP fit over A's knots,
starting from A alone, until every joint's knot-level acceleration is within 0.9 f or no
longer falls; on the V it reaches 0.98 f, the "2 % under f" of an offline fit). The search
runs in up to three attempts that share ``node_budget``:

1. eq. 3.8's ranking (plus the motion weight) from the root, a quarter of the budget — the
   thesis case (the S at its speed) is found here in 27 expansions without backtracking, so
   its plan is unchanged;
2. if that gives up, the seed is fitted and the search restarts from it: the seed's own
   continuation is a candidate at every knot (its k lies in [−1, 1]² of eq. 3.10, off the
   grid), the band of eq. 3.16 is widened to contain it (|a| ≤ max(|a_single|, |a_seed|) +
   allowance), and children are ranked by eq. 3.8 + ``seed_weight`` × (distance of A's
   knot from the seed's, rad, over T), a quarter of the budget;
3. the same with ten times the weight, the rest of the budget.

The V at the full default speed fails attempt 1 (5000 expansions) and is found by attempt 2
in 31. ``stats.search_attempts`` lists each attempt (weight, nodes, backtracks, outcome);
``nodes_expanded`` and ``backtracks`` are their sums. ``seed="none"`` gives attempt 1 alone
with the whole budget.

Locus error between knots: the interpolated relative position is within the bound
:func:`interpolation_error_bound` states (T²/8 × the largest relative acceleration the
quartics and the objective can have), reported as ``stats.interp_error_bound`` beside the
measured ``max_interp_error`` (0.11 mm against a bound of 1.45 mm on the S).

Proven infeasible: before the search, :mod:`planners.two_stage_certificate` tries to prove at
the six sharpest knots that no knot-level decomposition exists (a necessary condition over
every configuration the arms can have by then, by branch and bound; ≈0.1 s when it proves
nothing), and again at every knot when the search has given up; a proof is refused at once
with where, the relative acceleration needed and the speed factor to try (the ellipse,
pentagram and rounded star of ``planners.loci_library`` at the default speed).

Failure: no feasible decomposition → :class:`InfeasibleError` naming the deepest segment any
branch reached and its time span; running out of the node budget → InfeasibleError naming the
segment being expanded and the deepest reached. Both say why the candidates of the deepest
dead end failed (reach or joint range, joint acceleration > f, rest or braking bound,
short-listing band, end-effector speed) and the objective's relative acceleration there
against its peak, and the hint follows: out of reach → the locus; a sharp corner (the
relative acceleration there at least half its peak) → lower the speed or widen the corner;
the band → the allowance; otherwise the budget or the grid. The sharp-corner hint gives the
speed factor to try, √(f / the seed's peak) (joint accelerations grow between linearly and
quadratically with a common factor on v_max^c and a_max^c; an estimate), and names
``twinrig plan arms --fastest``, which bisects it (:mod:`planners.two_stage_fastest`).
Running out of budget is not a proof of infeasibility, and the message says so when the
certificate proves nothing either. A partial plan is never returned.

Entry points: :func:`plan_two_stage` returns the :class:`TwoStageResult` (the plan with its
knot-level solution); :func:`plan` is the same planner behind the one planner API
(:mod:`planners.api`), reporting its search as :class:`planners.api.ProgressReport`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Protocol, Sequence

import numpy as np

from models.arm import SINGULAR_SIN_BETA, DualArmParams
from models.errors import InfeasibleError, ParameterError
from models.validate import non_negative, positive, positive_int
from planners.api import PlanResult, Progress, ProgressReport
from planners.coop_trajectory import A_MAX_C, V_MAX_C, CoopTrajectory
from planners.locus import Locus, s_locus
from planners.plan import Plan
from planners.two_stage_seed import SeedSolution, seed_solution
from planners.two_stage_certificate import knot_certificate, reach_certificate
from planners.quartic import euler_knot_velocities, interpolate_knots, samples_per_segment

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")

#: relative slack on "≤ f" so that a value equal to the limit up to rounding counts as within.
_LIMIT_SLACK = 1e-12

#: the search's own progress callback ``progress(segment, n_segments, nodes_expanded)``
#: (:func:`plan_two_stage`); :func:`plan` turns it into :class:`planners.api.ProgressReport`.
ProgressFn = Callable[[int, int, int], None]


# =============================================================================== spec
@dataclass(frozen=True)
class TwoStageSpec:
    """What the two-stage planner is asked.

    Attributes:
        arms: the two robots and their frames (``models.arm.DualArmParams``).
        locus: objective locus, relative to its start, m (default: the S with r = 0.01 m).
        v_max: cooperative speed limit v_max^c, m/s (0.035).
        a_max: cooperative tangential acceleration limit a_max^c, m/s² (0.08).
        T: segment time, s (0.1); an integer multiple of ``Ts``.
        Ts: sampling time, s (0.002).
        f: joint acceleration limit at knot level, every joint, rad/s² (0.3, Table 3.1).
        grid: points per axis of A's k1, k2 grid (eq. 3.10), odd ≥ 3 so that k = 0 is on it.
        allowance: a_allowance of eq. 3.16, rad/s², ≥ 0 or ``math.inf`` (no short-listing).
        node_budget: most node expansions the search may make.
        fairness: ``"knot"`` or ``"running"`` (what eq. 3.8 is evaluated on; see the module).
        ee_speed_max: optional bound on each robot's own end-effector speed at knot level,
            |P_i+1 − P_i|/T, m/s (``None``: no bound). Not in sec. 3.4: docs/readings.md §1.2's
            minimum-time comparison asks that each end effector stay within v_max^c.
        motion_weight: ε of the ranking Z + ε·(max|q̇_A| + max|q̇_B|), dimensionless, ≥ 0
            (0.01; 0 ranks by eq. 3.8 alone). Not in the thesis: eq. 3.8 is indifferent to a
            common-mode motion of both robots, which the search otherwise accumulates (see
            the module docstring).
        seed: ``"single-robot"`` (default): when eq. 3.8's search gives up, restart it from
            the initial solution of sec. 3.4.5 (module docstring, "Where the search
            starts"); ``"none"``: eq. 3.8's search alone, with the whole budget.
        seed_weight: the weight of the distance from the initial solution in the restarts'
            ranking, dimensionless, ≥ 0 (10; the last attempt uses ten times it).
    """

    arms: DualArmParams = field(default_factory=DualArmParams)
    locus: Locus = field(default_factory=s_locus)
    v_max: float = V_MAX_C
    a_max: float = A_MAX_C
    T: float = 0.1
    Ts: float = 0.002
    f: float = 0.3
    grid: int = 21
    allowance: float = 0.2
    node_budget: int = 20000
    fairness: Literal["knot", "running"] = "knot"
    ee_speed_max: float | None = None
    motion_weight: float = 0.01
    seed: Literal["single-robot", "none"] = "single-robot"
    seed_weight: float = 10.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.arms, DualArmParams):
            raise ParameterError(f"arms must be a models.arm.DualArmParams, got {type(self.arms).__name__}")
        if not isinstance(self.locus, Locus):
            raise ParameterError(f"locus must be a planners.locus.Locus, got {type(self.locus).__name__}")
        s(self, "v_max", positive("v_max^c", self.v_max, "m/s"))
        s(self, "a_max", positive("a_max^c", self.a_max, "m/s²"))
        s(self, "T", positive("T (segment time)", self.T, "s"))
        s(self, "Ts", positive("T_s (sampling time)", self.Ts, "s"))
        samples_per_segment(self.T, self.Ts)
        s(self, "f", positive("f (joint acceleration limit)", self.f, "rad/s²"))
        g = self.grid
        if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or g < 3 or g % 2 == 0:
            raise ParameterError(f"grid must be an odd whole number >= 3 (so that k = 0 is on "
                                 f"the grid), got {g}")
        s(self, "grid", g)
        if isinstance(self.allowance, (int, float)) and self.allowance == math.inf:
            s(self, "allowance", math.inf)
        else:
            s(self, "allowance", non_negative("allowance (eq. 3.16)", self.allowance, "rad/s²"))
        s(self, "node_budget", positive_int("node_budget", self.node_budget))
        if self.fairness not in ("knot", "running"):
            raise ParameterError(f"fairness must be 'knot' or 'running', got {self.fairness!r}")
        if self.ee_speed_max is not None:
            s(self, "ee_speed_max", positive("ee_speed_max", self.ee_speed_max, "m/s"))
        s(self, "motion_weight", non_negative("motion_weight", self.motion_weight))
        if self.seed not in ("single-robot", "none"):
            raise ParameterError(f"seed must be 'single-robot' or 'none', got {self.seed!r}")
        s(self, "seed_weight", non_negative("seed_weight", self.seed_weight))

    @property
    def trajectory(self) -> CoopTrajectory:
        """The specified cooperative trajectory (eqs 3.5, 3.6)."""
        return CoopTrajectory(self.locus, self.v_max, self.a_max)

    def as_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-ready, for plan.json."""
        return {"rig": self.arms.as_dict(), "locus": self.locus.describe(),
                "v_max_c": self.v_max, "a_max_c": self.a_max, "T": self.T, "T_s": self.Ts,
                "f": self.f, "joint_acceleration_limit": self.f, "grid": self.grid,
                "allowance": None if math.isinf(self.allowance) else self.allowance,
                "short_listing": not math.isinf(self.allowance),
                "node_budget": self.node_budget, "fairness": self.fairness,
                "ee_speed_max": self.ee_speed_max, "motion_weight": self.motion_weight,
                "seed": self.seed, "seed_weight": self.seed_weight,
                "readings": {
                    "boundary": "one rest segment before the specified trajectory; "
                                "velocity 0 at the last knot (stop condition within f)",
                    "b_knot_velocity": "forward difference (Euler, eq. 3.11)",
                    "eq_3_8": f"evaluated on the {self.fairness} knot velocities, minimised, "
                              f"plus {self.motion_weight:g} x (max|v_A| + max|v_B|)",
                    "pruning": "necessary conditions at every knot: |v_j,i| <= f T (N - i) "
                               "(rest reachable by the end) and braking within the joint ranges",
                    "eq_3_16": "per joint |a_dual| <= |a_single-robot| + allowance; no band "
                               "for a robot that cannot follow the locus alone",
                    "start": "eq. 3.8's search; if it gives up, restarts from the initial "
                             "solution (single-robot solution shifted within f, sec. 3.4.5)",
                }}


# ========================================================================= search
class Expand(Protocol):
    def __call__(self, level: int, node: Any) -> Sequence[Any]: ...


@dataclass(frozen=True)
class SearchStats:
    """Counters of the state-tree search (Fig. 3.4).

    Attributes:
        nodes_expanded: nodes whose children were generated (the root included).
        deletions: nodes deleted because they had no refined child (or all their children
            were deleted).
        fold_backs: times the search moved up one level after the last sibling was deleted.
        deepest: deepest level any node reached (the root is level 0).
    """

    nodes_expanded: int
    deletions: int
    fold_backs: int
    deepest: int


@dataclass(frozen=True)
class SearchResult:
    """A root-to-goal path: ``nodes[l]`` is the node chosen at level l (``nodes[0]`` the root),
    ``ranks[l-1]`` its rank among its siblings (0 = best)."""

    nodes: tuple[Any, ...]
    ranks: tuple[int, ...]
    stats: SearchStats


class SearchFailed(Exception):
    """Raised by :func:`backtracking_search`; carries the stats and where it stopped."""

    def __init__(self, reason: Literal["exhausted", "budget"], level: int, stats: SearchStats):
        super().__init__(reason)
        self.reason = reason
        self.level = level
        self.stats = stats


def backtracking_search(root: Any, depth: int, expand: Expand, node_budget: int,
                        progress: Callable[[int, int], None] | None = None) -> SearchResult:
    """Depth-first backtracking over a state tree, expanding only the best remaining child.

    Fig. 3.4 / steps 1–7 of sec. 3.4.3: ``expand(level, node)`` returns the node's refined
    children, best first (an empty sequence when none is feasible). The search takes the
    first child, expands it, and so on until a node at level ``depth`` is reached. A node with
    no children is deleted and its next sibling tried; when no sibling is left, the parent is
    deleted and the search backs up one level (fold-back) to try the parent's next sibling.

    Args:
        root: the node at level 0. depth: level of the goal nodes (≥ 1).
        expand: the child generator. node_budget: most expansions allowed.
        progress: called as ``progress(level, nodes_expanded)`` after each expansion.
    Returns:
        the first path found, in the order above.
    Raises:
        SearchFailed: ``"exhausted"`` when even the root's children are all deleted,
            ``"budget"`` when ``node_budget`` expansions did not suffice.
    """
    levels: list[Sequence[Any]] = []  # levels[l] = children of the node chosen at level l
    ptr: list[int] = []               # ptr[l] = index of the child being tried in levels[l]
    expanded = deletions = fold_backs = deepest = 0

    def stats() -> SearchStats:
        return SearchStats(expanded, deletions, fold_backs, deepest)

    node = root
    while True:
        level = len(levels)  # level of ``node``
        if level == depth:
            path = [root] + [levels[i][ptr[i]] for i in range(depth)]
            return SearchResult(tuple(path), tuple(ptr), stats())
        if expanded >= node_budget:
            raise SearchFailed("budget", level, stats())
        children = expand(level, node)
        expanded += 1
        if progress is not None:
            progress(level, expanded)
        if len(children) > 0:
            levels.append(children)
            ptr.append(0)
            deepest = max(deepest, level + 1)
            node = children[0]
            continue
        # no refined child: delete this node, then fold back while no sibling is left
        if level == 0:
            raise SearchFailed("exhausted", 0, stats())
        deletions += 1
        ptr[-1] += 1
        while ptr[-1] >= len(levels[-1]):
            levels.pop()
            ptr.pop()
            fold_backs += 1
            if not levels:
                raise SearchFailed("exhausted", 0, stats())
            deletions += 1  # the parent, whose last child was just deleted
            ptr[-1] += 1
        node = levels[-1][ptr[-1]]


# ===================================================================== the arms
@dataclass(frozen=True)
class _Node:
    """State at knot i: joints there, the previous knot of B, A's velocity on segment i−1."""

    knot: int
    qa: np.ndarray        # (2,) rad
    va_prev: np.ndarray   # (2,) rad/s
    qb: np.ndarray        # (2,) rad
    qb_prev: np.ndarray   # (2,) rad
    run_a: float = 0.0    # running max |q̇_A| so far, rad/s
    run_b: float = 0.0    # running max |q̇_B| so far, rad/s


class _Children(Sequence[_Node]):
    """A node's refined children, sorted best first (arrays, materialised on access)."""

    def __init__(self, knot: int, qa: np.ndarray, va: np.ndarray, qb: np.ndarray,
                 qb_prev: np.ndarray, run_a: np.ndarray, run_b: np.ndarray) -> None:
        self.knot, self.qa, self.va, self.qb = knot, qa, va, qb
        self.qb_prev, self.run_a, self.run_b = qb_prev, run_a, run_b

    def __len__(self) -> int:
        return int(self.qa.shape[0])

    def __getitem__(self, j):
        return _Node(self.knot, self.qa[j], self.va[j], self.qb[j], self.qb_prev,
                     float(self.run_a[j]), float(self.run_b[j]))


def k_grid(n: int) -> np.ndarray:
    """The (k1, k2) pairs of eq. 3.10, shape (n², 2), k1 major, each in linspace(−1, 1, n)."""
    k = np.linspace(-1.0, 1.0, n)
    k1, k2 = np.meshgrid(k, k, indexing="ij")
    return np.stack([k1.ravel(), k2.ravel()], axis=1)


def ik_b_masked(arms: DualArmParams, X: np.ndarray, Y: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:  # eq. 3.14 over a candidate set
    """B's joints for global points (X, Y), shape (G,) each → (q (G, 2) rad, ok (G,) bool).

    A point out of reach, within ``SINGULAR_SIN_BETA`` of a singularity or outside B's joint
    ranges is marked not ok (a candidate that is simply infeasible) instead of raising; the
    reachable ones are solved by ``ArmParams.ik`` itself. (A local helper: ``models.arm``'s
    IK raises on the first bad point, which is right for a plan but not for a search.)
    """
    arm = arms.b
    x, y = arms.to_local("B", X, Y)
    c = (x * x + y * y - arm.l2**2 - arm.l3**2) / (2.0 * arm.l2 * arm.l3)
    ok = np.abs(c) < 1.0
    ok[ok] = np.sqrt(1.0 - c[ok] ** 2) >= SINGULAR_SIN_BETA
    q = np.zeros((x.size, 2))
    if ok.any():
        a, b = arm.ik(x[ok], y[ok], elbow=arms.elbow_b, check_limits=False)
        q[ok, 0], q[ok, 1] = a, b
        ok &= _within(q, arm.alpha_range, arm.beta_range)
    return q, ok


def _within(q: np.ndarray, ra: tuple[float, float], rb: tuple[float, float]) -> np.ndarray:
    return ((q[:, 0] >= ra[0]) & (q[:, 0] <= ra[1]) & (q[:, 1] >= rb[0]) & (q[:, 1] <= rb[1]))


def objective_knots(spec: TwoStageSpec) -> tuple[np.ndarray, np.ndarray, CoopTrajectory]:
    """The planner's knots: times (N+1,) s and objective P_A − P_B (N+1, 2) m, with the rest
    segment in front (rel_0 = rel_1 = 0, rel_i = spec((i−1)T)); and the specified trajectory."""
    traj = spec.trajectory
    k = traj.knots(spec.T)
    rel = np.vstack([k.position[:1], k.position])
    t = np.arange(rel.shape[0]) * spec.T
    return t, rel, traj


def single_robot_accelerations(spec: TwoStageSpec, rel: np.ndarray) -> np.ndarray:
    """Knot-level joint accelerations ᵐa of each robot doing the whole motion alone, (N+1, 4).

    Robot A alone: P_A = start + rel, B still; robot B alone: P_B = start − rel, A still. Second
    differences (eq. 3.15) with the robot at rest before the first and after the last knot.
    These anchor the short-listing criterion (eq. 3.16).

    A robot that cannot follow the whole locus alone (out of its reach or joint ranges: a task
    only the pair can do) has no single-robot solution; its columns are ``inf`` — no
    short-listing band for that robot's joints (our reading; the thesis assumes the solution
    exists) — and :func:`single_robot_missing` names it.
    """
    arms = spec.arms
    P0 = np.asarray(arms.start)
    out = []
    for robot, sign in (("A", 1.0), ("B", -1.0)):
        P = P0 + sign * rel
        try:
            a, b = arms.ik_global(robot, P[:, 0], P[:, 1])
        except InfeasibleError:
            out.append(np.full((rel.shape[0], 2), np.inf))
            continue
        q = np.stack([a, b], axis=1)
        q = np.vstack([q[:1], q, q[-1:]])
        out.append(np.diff(q, n=2, axis=0) / spec.T**2)
    return np.hstack(out)


def single_robot_missing(a_single: np.ndarray) -> tuple[str, ...]:
    """The robots without a single-robot solution in :func:`single_robot_accelerations`."""
    return tuple(r for r, c in (("A", 0), ("B", 2)) if np.isinf(a_single[:, c]).all())


class _ArmsTree:
    """The state tree of the two arms: expands a node into its refined, ranked children.

    Besides the thesis's feasibility checks it prunes, at every knot, the children that cannot
    be completed under any continuation (necessary conditions, so no solution is lost and the
    first solution in Fig. 3.4's order is unchanged): *rest reachability* and *braking within
    the joint ranges* (see the module docstring). It also records why the candidates of the
    deepest dead end were rejected, for the error message.
    """

    def __init__(self, spec: TwoStageSpec, rel: np.ndarray, a_single: np.ndarray,
                 seed: SeedSolution | None = None, seed_weight: float = 0.0) -> None:
        self.spec = spec
        self.seed_weight = seed_weight
        #: A's joints of the initial solution at the knots, (N+1, 2) rad (None: no seed)
        self.reference = None if seed is None else seed.qa
        self.rel = rel
        self.n = rel.shape[0] - 1  # last knot index N
        self.K = k_grid(spec.grid)
        self.dv = spec.f * spec.T * self.K  # eq. 3.10's velocity increments, (G, 2)
        self.offset = np.zeros(2)  # P_A − P_B at t = 0 (both tips start at the same point)
        anchor = np.abs(a_single)
        if seed is not None:  # the initial solution lies inside the band too
            anchor = np.maximum(anchor, np.abs(seed.knot_accelerations(spec.T)))
        self.band = anchor + spec.allowance  # eq. 3.16, (N+1, 4)
        self.lim = spec.f * (1.0 + _LIMIT_SLACK)
        self.stop_lim = spec.f * spec.T * (1.0 + _LIMIT_SLACK)
        self.ee_lim = (None if spec.ee_speed_max is None
                       else spec.ee_speed_max * spec.T * (1.0 + _LIMIT_SLACK))
        arms = spec.arms
        self.lo = np.array([arms.a.alpha_range[0], arms.a.beta_range[0],
                            arms.b.alpha_range[0], arms.b.beta_range[0]])
        self.hi = np.array([arms.a.alpha_range[1], arms.a.beta_range[1],
                            arms.b.alpha_range[1], arms.b.beta_range[1]])
        #: knot of the deepest node expanded without a refined child, and why its candidates
        #: were rejected (first failing check per candidate, in the order of ``expand``)
        self.dead_knot = -1
        self.dead_reasons: dict[str, int] = {}

    def rest_speed_bound(self, knot: int) -> float:
        """Largest |q̇| a joint may have on segment ``knot``→``knot+1`` and still be at rest
        at the last knot N: |q̇_i| ≤ f·T·(N − i), rad/s (eq. 3.20 with q̇_N = 0)."""
        return self.stop_lim * (self.n - knot)

    def braking_travel(self, v: np.ndarray) -> np.ndarray:
        """Least further travel, rad, of a joint that moves at ``v`` on the segment just
        planned and then slows by the most f·T per segment until at rest: T·Σ_{m≥1}
        max(|v| − m·f·T, 0), signed like ``v`` (shape of ``v``)."""
        fT, T = self.spec.f * self.spec.T, self.spec.T
        s = np.abs(v)
        m = np.floor(s / fT * (1.0 - _LIMIT_SLACK))  # segments with |v| − m·fT > 0
        return np.sign(v) * T * (m * s - fT * m * (m + 1) / 2.0)

    def expand(self, level: int, node: _Node) -> _Children:
        spec, arms, T = self.spec, self.spec.arms, self.spec.T
        i = node.knot
        dv = self.dv
        if self.reference is not None:
            # the initial solution's own continuation (k in [-1, 1]² of eq. 3.10, off the
            # grid) is a candidate too: the search starts from it (sec. 3.4.5)
            k_ref = ((self.reference[i + 1] - node.qa) / T - node.va_prev) / (spec.f * T)
            if np.all(np.abs(k_ref) <= 1.0 + 1e-9):
                dv = np.vstack([np.clip(k_ref, -1.0, 1.0)[None, :] * spec.f * T, dv])
        va = node.va_prev + dv                            # eq. 3.10, (G, 2)
        qa = node.qa + va * T                             # eq. 3.11
        xa, ya = arms.fk_global("A", qa[:, 0], qa[:, 1])  # eq. 3.12
        target = self.rel[i + 1] + self.offset
        qb, reach = ik_b_masked(arms, xa - target[0], ya - target[1])  # eqs 3.13, 3.14
        checks: list[tuple[str, np.ndarray]] = [("reach or joint range", reach & _within(
            qa, arms.a.alpha_range, arms.a.beta_range))]
        acc_b = (qb - 2.0 * node.qb + node.qb_prev) / T**2  # eq. 3.15
        acc_a = dv / T                                     # = f·k
        checks.append(("joint acceleration > f", np.all(np.abs(acc_b) <= self.lim, axis=1)))
        vb = (qb - node.qb) / T
        v = np.hstack([va, vb])
        q = np.hstack([qa, qb])
        if self.ee_lim is not None:  # each end effector's own speed (optional)
            pa = np.array(arms.fk_global("A", node.qa[0], node.qa[1]))
            pb = pa - (self.rel[i] + self.offset)
            pbx, pby = xa - target[0], ya - target[1]
            checks.append(("end-effector speed", (np.hypot(xa - pa[0], ya - pa[1]) <= self.ee_lim)
                           & (np.hypot(pbx - pb[0], pby - pb[1]) <= self.ee_lim)))
        # rest reachability (the stop condition at i + 1 = N, a necessary condition before)
        checks.append(("cannot be at rest by the end",
                       np.all(np.abs(v) <= self.rest_speed_bound(i), axis=1)))
        # braking within the joint ranges (necessary: every joint must stop inside its range)
        stop_at = q + self.braking_travel(v)
        checks.append(("cannot brake within the joint range",
                       np.all((stop_at >= self.lo) & (stop_at <= self.hi), axis=1)))
        # short-listing, eq. 3.16
        band = self.band[i]
        checks.append(("outside the short-listing band (eq. 3.16)",
                       np.all(np.abs(acc_a) <= band[:2], axis=1)
                       & np.all(np.abs(acc_b) <= band[2:], axis=1)))
        ok = np.ones(va.shape[0], bool)
        for _, c in checks:
            ok &= c
        idx = np.flatnonzero(ok)
        if idx.size == 0 and i >= self.dead_knot:
            self._record_dead_end(i, checks)
        ma = np.max(np.abs(va[idx]), axis=1)
        mb = np.max(np.abs(vb[idx]), axis=1)
        ra, rb = np.maximum(ma, node.run_a), np.maximum(mb, node.run_b)
        # eq. 3.8, minimised: on this segment's knot velocities, or on the running maxima;
        # plus the motion weight on both robots' knot speeds (common-mode drift, see module)
        z = np.abs(ra - rb) if spec.fairness == "running" else np.abs(ma - mb)
        if spec.motion_weight > 0.0:
            z = z + spec.motion_weight * (ma + mb)
        if self.reference is not None and self.seed_weight > 0.0:
            # sec. 3.4.5: probe the vicinity of the initial solution (two_stage_seed)
            dev = np.max(np.abs(qa[idx] - self.reference[i + 1]), axis=1) / T
            z = z + self.seed_weight * dev
        rank = np.argsort(z, kind="stable")
        order = idx[rank]
        return _Children(i + 1, qa[order], va[order], qb[order], node.qb, ra[rank], rb[rank])

    def _record_dead_end(self, knot: int, checks: list[tuple[str, np.ndarray]]) -> None:
        alive = np.ones(checks[0][1].shape[0], bool)
        reasons: dict[str, int] = {}
        for name, c in checks:
            n = int(np.count_nonzero(alive & ~c))
            if n:
                reasons[name] = reasons.get(name, 0) + n
            alive &= c
        if knot > self.dead_knot:
            self.dead_knot, self.dead_reasons = knot, reasons
        else:
            for k, n in reasons.items():
                self.dead_reasons[k] = self.dead_reasons.get(k, 0) + n


# ======================================================================= result
@dataclass(frozen=True)
class TwoStageStats:
    """What the planner reports about its search and its plan.

    Attributes:
        nodes_expanded, deletions, fold_backs: state-tree counters (Fig. 3.4).
        deepest_segment: deepest segment index the search reached.
        n_segments: segments of the plan (rest segment included).
        fairness: |max_t max|q̇_A| − max_t max|q̇_B|| over the whole plan at knot level, rad/s.
        fairness_ratio: min/max of those two maxima (1 = perfectly even), dimensionless.
        mean_z: mean of eq. 3.8 over the segments (the chosen candidates), rad/s.
        peak_knot_acceleration: per joint, the largest knot-level |q̈| (eq. 3.15/3.20), rad/s².
        peak_sample_acceleration: per joint, the largest |second difference|/T_s² of the
            T_s samples (how the single-robot planners measure it), rad/s².
        peak_interp_acceleration: per joint, the sup of the quartics' |p''| = 3·peak knot, rad/s².
        peak_velocity: per joint, largest |q̇| of the samples, rad/s.
        max_knot_error: largest |P_A − P_B − objective| at the knots, m.
        max_interp_error: largest |P_A − P_B − objective| at the samples, m.
        peak_ee_speed_knot: ``{"A", "B", "rel"}``: largest end-effector (and relative) speed
            at knot level |ΔP|/T, m/s. peak_ee_speed_sample: the same from the T_s samples.
        wall_time: planning time, s.
        backtracks: sibling switches over all attempts (a deleted node whose next sibling is
            tried, Fig. 3.4 (ii)–(iii)); the S at the thesis's speed needs none.
        search_attempts: per attempt, its seed weight, nodes expanded, backtracks and outcome
            (``"found"``, ``"budget"``, ``"exhausted"``); see "Where the search starts".
        seed_peak_acceleration: the initial solution's peak knot-level joint acceleration,
            rad/s² (None when the first attempt succeeded and no seed was fitted).
        interp_error_bound: the bound the planner states for the relative position's distance
            from the objective at every T_s sample (:func:`interpolation_error_bound`), m.
    """

    nodes_expanded: int
    deletions: int
    fold_backs: int
    deepest_segment: int
    n_segments: int
    fairness: float
    fairness_ratio: float
    mean_z: float
    peak_knot_acceleration: dict[str, float]
    peak_sample_acceleration: dict[str, float]
    peak_interp_acceleration: dict[str, float]
    peak_velocity: dict[str, float]
    max_knot_error: float
    max_interp_error: float
    peak_ee_speed_knot: dict[str, float]
    peak_ee_speed_sample: dict[str, float]
    wall_time: float
    backtracks: int = 0
    search_attempts: tuple[dict[str, Any], ...] = ()
    seed_peak_acceleration: float | None = None
    interp_error_bound: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class TwoStageResult:
    """The two-stage plan with its knot-level solution and statistics.

    Attributes:
        plan: ``planners.plan.Plan`` (rig ``"arms"``, planner ``"two-stage"``), columns
            ``A.alpha, A.beta, B.alpha, B.beta`` (rad), ``A.ee_x, A.ee_y, B.ee_x, B.ee_y``
            (global, m) and ``rel_x, rel_y`` (objective P_A − P_B, zero at the start, m).
        knot_t: knot times, (N+1,), s. knot_q: joints at the knots, (N+1, 4), rad, JOINTS order.
        knot_v: knot velocities (Euler), (N+1, 4), rad/s. knot_acc: knot-level accelerations
            at knots 0..N (rest before the first knot), (N+1, 4), rad/s².
        knot_rel: objective P_A − P_B at the knots, (N+1, 2), m.
        stats: :class:`TwoStageStats`.
    """

    plan: Plan
    knot_t: np.ndarray
    knot_q: np.ndarray
    knot_v: np.ndarray
    knot_acc: np.ndarray
    knot_rel: np.ndarray
    stats: TwoStageStats


def _segment_text(seg: int, T: float) -> str:
    return f"segment {seg} (t = {seg * T:.3g}..{(seg + 1) * T:.3g} s)"


def _failure_text(e: SearchFailed, spec: TwoStageSpec, tree: _ArmsTree, rel: np.ndarray,
                  n: int, attempts: Sequence[dict[str, Any]] = (),
                  seed: SeedSolution | None = None) -> str:
    """The error message of a failed search: where, why the candidates there were rejected,
    how sharp the objective is there, and what to change (the hint follows the reasons)."""
    T = spec.T
    stuck = min(e.stats.deepest + 1, n - 1)  # deepest segment a branch tried to plan
    acc_rel = np.linalg.norm(np.diff(rel, n=2, axis=0), axis=1) / T**2  # at knots 1..N-1
    lo, hi = max(stuck - 1, 1), min(stuck + 2, n - 1)
    here = float(np.max(acc_rel[lo - 1:hi]))  # knots stuck-1 .. stuck+1
    peak_k = int(np.argmax(acc_rel)) + 1
    reasons = tree.dead_reasons if tree.dead_knot == stuck else {}
    why = ", ".join(f"{k} ({v} candidates)"
                    for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
    why = f"; there every candidate failed: {why}" if why else ""
    sharp = (f"; the objective's relative acceleration |Δ²(P_A − P_B)|/T² there is "
             f"{here:.3g} m/s² (its peak is {float(acc_rel[peak_k - 1]):.3g} m/s² at "
             f"t = {peak_k * T:.3g} s)")
    geometric = {"reach or joint range", "cannot brake within the joint range"}
    if reasons and set(reasons) <= geometric:
        hint = ("the arms cannot reach the locus there within their joint ranges from the "
                "start point: shorten or move the locus")
    elif reasons and max(reasons, key=lambda r: reasons[r]) == \
            "outside the short-listing band (eq. 3.16)":
        hint = "raise the allowance (inf switches short-listing off)"
    elif here >= 0.5 * float(acc_rel[peak_k - 1]) and here > 0.0:
        hint = ("the objective is sharp there for f at this speed: lower v_max^c and a_max^c"
                f"{_speed_hint(spec, seed)}, widen its corners (corner radius), raise f, or "
                f"plan both arms' own minimum-time motion with --planner coop-optimal")
    else:
        hint = "raise --node-budget, --grid or --allowance"
    if seed is not None:
        hint += (f"; the initial solution fitted from {seed.start_text()}, which starts at "
                 f"{seed.single_peak_acceleration:.3g} rad/s², still needs "
                 f"{seed.peak_acceleration:.3g} rad/s² against f = {spec.f:g}")
    if attempts:
        hint += "; searches: " + ", ".join(
            f"{a['nodes_expanded']} nodes at seed weight {a['seed_weight']:g}" for a in attempts)
    if e.reason == "budget":
        return (f"two-stage planner: node budget of {spec.node_budget} expansions exhausted while "
                f"expanding {_segment_text(e.level + 1, T)}; the deepest segment reached was "
                f"{_segment_text(stuck, T)} of {n}{why}{sharp} ({hint}); the search gave up: "
                f"this is not a proof that no decomposition exists at this speed")
    return (f"two-stage planner: no decomposition exists under f = {spec.f:g} rad/s² with grid "
            f"{spec.grid} and allowance {spec.allowance:g} rad/s²: every branch of the state "
            f"tree dies, none gets past {_segment_text(stuck, T)} of {n} "
            f"(after {e.stats.nodes_expanded} expansions){why}{sharp} ({hint})")


def _speed_hint(spec: TwoStageSpec, seed: SeedSolution | None, refits: int = 4) -> str:
    """The speed factor to try: joint accelerations grow between linearly (tangential) and
    quadratically (centripetal) with a common factor c on v_max^c and a_max^c, so c =
    √(0.95 f / peak) of the initial solution's peak is the estimate; the initial solution is
    refitted at it up to ``refits`` times until its peak is within 0.95 f (``--fastest``
    bisects on the search itself)."""
    if seed is None or seed.peak_acceleration <= spec.f:
        return " (twinrig plan arms --fastest finds the largest factor that plans)"
    c, peak = 1.0, seed.peak_acceleration
    if math.sqrt(0.95 * spec.f / peak) < 0.25:   # a trajectory > 4x longer: refitting it
        refits = -1                               # costs minutes; the estimate says enough
        c = math.sqrt(0.95 * spec.f / peak)
    for _ in range(refits + 1):
        c *= math.sqrt(0.95 * spec.f / peak)
        slower = dataclasses.replace(spec, v_max=spec.v_max * c, a_max=spec.a_max * c)
        _, rel, _ = objective_knots(slower)
        try:
            peak = seed_solution(spec.arms, rel, spec.T, spec.f, target=0.95,
                                 every_split=False).peak_acceleration
        except InfeasibleError:       # no starting point at this speed: keep the estimate
            break
        if peak <= 0.95 * spec.f * (1 + 1e-6):
            break
    if refits < 0:
        there = ", an estimate from the initial solution's peak, not refitted"
    else:
        there = ("" if peak <= 0.95 * spec.f * (1 + 1e-6) else
                 f", where the initial solution still needs {peak:.3g} rad/s²: lower still")
    return (f" by a factor of about {c:.2f} (to {c * spec.v_max:.3g} m/s and "
            f"{c * spec.a_max:.3g} m/s²{there}; twinrig plan arms --fastest finds the largest "
            f"that plans)")


def _knot_arc_lengths(spec: TwoStageSpec, traj: CoopTrajectory) -> np.ndarray:
    """The locus's arc length at each planner knot, (N+1,) m (rel_i = spec((i − 1)T): the rest
    segment repeats the start)."""
    s_knots = traj.knots(spec.T).s
    return np.concatenate([s_knots[:1], s_knots])


def _refuse_if_out_of_reach(spec: TwoStageSpec, rel: np.ndarray, traj: CoopTrajectory) -> None:
    """Refuse, proven, when the locus asks a relative point no configuration of the two arms
    within their joint ranges gives (:func:`planners.two_stage_certificate.reach_certificate`:
    the four knots farthest from the start; no speed cures it)."""
    cert = reach_certificate(spec.arms, rel, spec.T, _knot_arc_lengths(spec, traj))
    if cert is not None:
        raise InfeasibleError(f"two-stage planner: {cert.text()}")


def _refuse_if_certified(spec: TwoStageSpec, rel: np.ndarray, traj: CoopTrajectory,
                         thorough: bool = False, seed: SeedSolution | None = None) -> None:
    """Refuse, proven infeasible, when the knot-level necessary condition of
    ``planners.two_stage_certificate`` fails at some knot (no search can find a plan).

    Before the search it tries the six sharpest knots with 6000 boxes each (≈0.1 s when it
    proves nothing); ``thorough`` (after the search gave up) tries every knot with 30 000.
    ``seed``: the search's initial solution if it fitted one (the hint's factor starts from it;
    fitted here otherwise)."""
    s_rel = _knot_arc_lengths(spec, traj)
    knots, cells = (rel.shape[0], 30000) if thorough else (6, 6000)
    cert = knot_certificate(spec.arms, rel, spec.T, spec.f, s_rel, knots=knots,
                            max_cells=cells)
    if cert is not None and cert.out_of_reach:      # no speed cures it
        raise InfeasibleError(f"two-stage planner: {cert.text()}")
    if cert is not None and seed is None:      # the search's own, when it had fitted one
        try:
            seed = seed_solution(spec.arms, rel, spec.T, spec.f)
        except InfeasibleError:        # no starting point: the hint cannot estimate a factor
            seed = None
        raise InfeasibleError(f"two-stage planner: {cert.text()}; lower v_max^c and a_max^c"
                              f"{_speed_hint(spec, seed)}, or plan both arms' own minimum-time "
                              f"motion along the locus with --planner coop-optimal")


def plan_two_stage(spec: TwoStageSpec | None = None, progress: ProgressFn | None = None,
                   status: Callable[[str], None] | None = None) -> TwoStageResult:
    """Decompose the cooperative trajectory between the two arms and interpolate it.

    Args:
        spec: what to plan (default: the thesis case).
        progress: optional ``progress(segment, n_segments, nodes_expanded)``, called when the
            search first expands a segment, every 200 expansions while it backtracks, and once
            when it has found the solution (segment = the one being expanded); the planner
            itself prints nothing.
        status: optional ``status(message)`` for the stages that are not the search (the
            initial-solution fit and, after a give-up, the certificate and the speed hint),
            whose length the planner cannot tell in advance.
    Returns:
        :class:`TwoStageResult`.
    Raises:
        InfeasibleError: no decomposition exists under the limits (names the deepest segment
            and its time), the node budget ran out (names the segment), or the start or the
            single-robot reference is out of reach.
    """
    t0 = time.perf_counter()
    spec = spec if spec is not None else TwoStageSpec()
    arms, T = spec.arms, spec.T

    def say(message: str) -> None:
        if status is not None:
            status(message)

    def fitting(share: float, k: int, n_starts: int) -> None:
        say(f"two-stage: fitting the initial solution, A taking {share:.0%} of the motion "
            f"(start {k}/{n_starts})")
    knot_t, rel, traj = objective_knots(spec)
    n = rel.shape[0] - 1
    _refuse_if_certified(spec, rel, traj)
    a_single = single_robot_accelerations(spec, rel)
    q0 = arms.start_configuration()
    qa0 = np.array([q0["A.alpha"], q0["A.beta"]])
    qb0 = np.array([q0["B.alpha"], q0["B.beta"]])
    # knot 0 → knot 1 is the rest segment: the search starts at knot 1 with everything still
    root = _Node(knot=1, qa=qa0, va_prev=np.zeros(2), qb=qb0, qb_prev=qb0)
    n_levels = n - 1

    reported = {"nodes": 0, "deepest": 0}

    def on_progress(level: int, nodes: int) -> None:
        # throttled: a new deepest segment, or every 200 expansions while backtracking
        if progress is not None and (level + 1 > reported["deepest"]
                                     or nodes - reported["nodes"] >= 200):
            reported["nodes"], reported["deepest"] = nodes, max(reported["deepest"], level + 1)
            progress(level + 1, n, nodes)

    # the attempts (module docstring, "Where the search starts"): eq. 3.8's ranking first;
    # when it gives up, the search is restarted from the initial solution and probes its
    # vicinity, twice, each time weighting the distance to it more
    seeded = spec.seed == "single-robot"
    weights = [0.0] + ([spec.seed_weight, 10.0 * spec.seed_weight] if seeded else [])
    shares = [spec.node_budget // 4, spec.node_budget // 4] if seeded else []
    seed: SeedSolution | None = None
    attempts: list[dict[str, Any]] = []
    used = 0
    found = None
    failed: tuple[SearchFailed, _ArmsTree] | None = None
    no_seed = ""
    for attempt, w in enumerate(weights):
        last = attempt == len(weights) - 1
        budget = spec.node_budget - used if last else shares[attempt]
        if attempt > 0 and seed is None:
            try:
                seed = seed_solution(arms, rel, T, spec.f, on_start=fitting)
            except InfeasibleError as no_start:   # no starting point: no restart either
                no_seed = f"; no restart from an initial solution: {no_start}"
                break
        tree = _ArmsTree(spec, rel, a_single, seed if attempt > 0 else None, seed_weight=w)

        def counted(level: int, nodes: int, before: int = used) -> None:
            on_progress(level, before + nodes)

        try:
            found = backtracking_search(root, n_levels, tree.expand, budget, counted)
        except SearchFailed as e:
            used += e.stats.nodes_expanded
            attempts.append({"seed_weight": w, "nodes_expanded": e.stats.nodes_expanded,
                             "backtracks": e.stats.deletions, "outcome": e.reason})
            failed = (e, tree)
            continue
        attempts.append({"seed_weight": w, "nodes_expanded": found.stats.nodes_expanded,
                         "backtracks": found.stats.deletions, "outcome": "found"})
        used += found.stats.nodes_expanded
        break
    if found is None:
        # a search that gave up is not a proof: first whether the locus leaves the arms'
        # workspace at all, then the certificate on every knot
        assert failed is not None
        say("two-stage: the search gave up; looking for a proof of infeasibility at every knot")
        _refuse_if_out_of_reach(spec, rel, traj)
        _refuse_if_certified(spec, rel, traj, thorough=True, seed=seed)
        say("two-stage: no proof; estimating the speed factor that would plan")
        gave_up, tree = failed
        gave_up.stats = dataclasses.replace(gave_up.stats, nodes_expanded=used)
        raise InfeasibleError(_failure_text(gave_up, spec, tree, rel, n, attempts, seed)
                              + no_seed) from None
    found = dataclasses.replace(found, stats=dataclasses.replace(found.stats, nodes_expanded=used))

    if progress is not None and reported["nodes"] != found.stats.nodes_expanded:
        progress(n - 1, n, found.stats.nodes_expanded)
    nodes = found.nodes
    qa = np.vstack([qa0] + [nd.qa for nd in nodes])
    qb = np.vstack([qb0] + [nd.qb for nd in nodes])
    knot_q = np.hstack([qa, qb])
    knot_v = euler_knot_velocities(knot_q, T, v_end=np.zeros(4))
    knot_acc = np.diff(np.vstack([np.zeros((1, 4)), knot_v]), axis=0) / T

    samples = interpolate_knots(knot_q, knot_v, T, spec.Ts)
    t = samples.t
    cols: dict[str, np.ndarray] = {j: samples.position[:, c] for c, j in enumerate(JOINTS)}
    xa, ya = arms.fk_global("A", cols["A.alpha"], cols["A.beta"])
    xb, yb = arms.fk_global("B", cols["B.alpha"], cols["B.beta"])
    objective = traj.position(np.clip(t - T, 0.0, None))  # the rest segment delays it by T
    cols.update({"A.ee_x": xa, "A.ee_y": ya, "B.ee_x": xb, "B.ee_y": yb,
                 "rel_x": objective[:, 0], "rel_y": objective[:, 1]})

    # statistics
    m = samples_per_segment(T, spec.Ts)
    ka, kb = np.max(np.abs(knot_v[:, :2])), np.max(np.abs(knot_v[:, 2:]))
    z_seg = np.abs(np.max(np.abs(knot_v[1:-1, :2]), axis=1) - np.max(np.abs(knot_v[1:-1, 2:]), axis=1))
    achieved = np.stack([xa - xb, ya - yb], axis=1)
    ee = {"A": np.stack([xa, ya], 1), "B": np.stack([xb, yb], 1), "rel": achieved}
    speed_knot = {r: float(np.max(np.linalg.norm(np.diff(p[::m], axis=0), axis=1)) / T)
                  for r, p in ee.items()}
    speed_sample = {r: float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)) / spec.Ts)
                    for r, p in ee.items()}
    err = np.linalg.norm(achieved - objective, axis=1)
    sd = np.diff(samples.position, n=2, axis=0) / spec.Ts**2
    per = lambda a: {j: float(a[c]) for c, j in enumerate(JOINTS)}  # noqa: E731
    stats = TwoStageStats(
        nodes_expanded=found.stats.nodes_expanded, deletions=found.stats.deletions,
        fold_backs=found.stats.fold_backs, deepest_segment=found.stats.deepest,
        n_segments=n, fairness=float(abs(ka - kb)),
        fairness_ratio=float(min(ka, kb) / max(ka, kb)) if max(ka, kb) > 0 else 1.0,
        mean_z=float(np.mean(z_seg)) if z_seg.size else 0.0,
        peak_knot_acceleration=per(np.max(np.abs(knot_acc), axis=0)),
        peak_sample_acceleration=per(np.max(np.abs(sd), axis=0)),
        peak_interp_acceleration=per(samples.peak_acceleration_exact),
        peak_velocity=per(np.max(np.abs(samples.velocity), axis=0)),
        max_knot_error=float(np.max(err[::m])), max_interp_error=float(np.max(err)),
        peak_ee_speed_knot=speed_knot, peak_ee_speed_sample=speed_sample,
        wall_time=time.perf_counter() - t0,
        backtracks=sum(a["backtracks"] for a in attempts),
        search_attempts=tuple(attempts),
        seed_peak_acceleration=None if seed is None else seed.peak_acceleration,
        interp_error_bound=interpolation_error_bound(spec, samples.f, knot_v)
        + float(np.max(err[::m])))
    metrics = _metrics(stats, spec, traj)
    # eq. 3.16 had no anchor for a robot that cannot follow the locus alone (no band there)
    metrics["single_robot_missing"] = list(single_robot_missing(a_single))
    plan = Plan(rig="arms", planner="two-stage", t=t, columns=cols, joints=JOINTS, ts=spec.Ts,
                params=spec.as_dict(), metrics=metrics,
                units={k: "rad" if k in JOINTS else "m" for k in cols})
    for a in (knot_t, knot_q, knot_v, knot_acc, rel):
        a.setflags(write=False)
    return TwoStageResult(plan=plan, knot_t=knot_t, knot_q=knot_q, knot_v=knot_v,
                          knot_acc=knot_acc, knot_rel=rel, stats=stats)


def interpolation_error_bound(spec: TwoStageSpec, seg_f: np.ndarray, knot_v: np.ndarray
                              ) -> float:
    """A bound on |P_A − P_B − objective| between the knots, m (to be added to the error at
    the knots, which is rounding).

    On segment k the error e(t) vanishes at both knots, so |e(t)| ≤ (t − t_k)(t_k+1 − t)/2 ·
    sup|ë| ≤ T²/8 · sup|ë|. Each joint's quartic has |p''| ≤ 3|f_k| (eq. 3.24) and |p'| ≤
    |v_k| + |f_k|·T (eq. 3.18: the cubic term's range on [0, T] is [−0.41, 1]·f_k·T); a 2-link
    tip then accelerates by at most l2(|α̈| + α̇²) + l3(|α̈ + β̈| + (α̇ + β̇)²) (eq. 3.12
    differentiated twice), and the objective by at most a_max^c + (v_max^c)²·κ_max. ë is the
    difference of A's tip, B's tip and the objective, so its sup is at most the sum.

    Args:
        seg_f: the quartics' apparent accelerations, (N, 4) rad/s², JOINTS order.
        knot_v: knot velocities, (N+1, 4) rad/s.
    """
    T = spec.T
    F = 3.0 * np.abs(seg_f)                                   # sup |p''| per segment, (N, 4)
    V = np.abs(knot_v[:-1]) + np.abs(seg_f) * T               # sup |p'| per segment
    tip = np.zeros(F.shape[0])
    for c, arm in ((0, spec.arms.a), (2, spec.arms.b)):
        tip += arm.l2 * (F[:, c] + V[:, c] ** 2) + arm.l3 * (
            F[:, c] + F[:, c + 1] + (V[:, c] + V[:, c + 1]) ** 2)
    kappa = spec.locus.curvature_bound()
    obj = spec.a_max + spec.v_max ** 2 * kappa
    return float(T * T / 8.0 * np.max(tip + obj))


def _metrics(stats: TwoStageStats, spec: TwoStageSpec, traj: CoopTrajectory) -> dict[str, Any]:
    out: dict[str, Any] = stats.as_dict()
    out["spec_duration"] = traj.duration
    out["lead_in"] = spec.T
    out["acceleration_limit"] = spec.f
    out["peak_knot_acceleration_ratio"] = {j: v / spec.f
                                           for j, v in stats.peak_knot_acceleration.items()}
    out["peak_sample_acceleration_ratio"] = {j: v / spec.f
                                             for j, v in stats.peak_sample_acceleration.items()}
    out["planning_wall_time"] = stats.wall_time
    return out


def search_progress(progress: Progress | None) -> ProgressFn | None:
    """The search's ``(segment, n_segments, nodes_expanded)`` callback as reports: fraction
    ``segment / n_segments`` (it falls back when the search folds back), message
    ``"two-stage: segment 12/28, 340 nodes expanded"``, stage ``"search"``."""
    if progress is None:
        return None

    def report(seg: int, n: int, nodes: int) -> None:
        progress(ProgressReport(min(1.0, seg / n) if n > 0 else None,
                                f"two-stage: segment {seg}/{n}, {nodes} nodes expanded", "search"))
    return report


def plan(spec: TwoStageSpec, progress: Progress | None = None) -> PlanResult:
    """:func:`plan_two_stage` behind the one planner API (table entry ``arms/two-stage``).

    The plan is the result's ``plan``; the statistics are :class:`TwoStageStats` by name
    (nodes expanded, deletions, fold-backs, deepest segment, …, ``wall_time`` in s). The
    knot-level solution is :func:`plan_two_stage`'s alone."""
    def status(message: str) -> None:
        if progress is not None:
            progress(ProgressReport(None, message, "fit"))

    res = plan_two_stage(spec, progress=search_progress(progress), status=status)
    return PlanResult(res.plan, res.stats.as_dict())


__all__ = ["JOINTS", "SearchFailed", "SearchResult", "SearchStats", "TwoStageResult",
           "TwoStageSpec", "TwoStageStats", "backtracking_search", "ik_b_masked", "k_grid",
           "objective_knots", "plan", "plan_two_stage", "search_progress",
           "single_robot_accelerations", "single_robot_missing"]
