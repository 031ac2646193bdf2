"""Cooperative minimum time for the two arms (``coop-optimal``): the fastest pair of joint
trajectories that draws the relative locus from rest to rest (issue 11; not in the thesis).

The task. Robot A's tip moves by d(s) from the common start point, robot B's by d(s) − P(s),
so that P_A − P_B = P(s), the locus point at arc length s (eqs 3.2, 3.13), for every choice of
the *split* d(s): a planar curve with d(0) = 0 and its end free. Every joint's acceleration
must stay within f (0.3 rad/s²) and its velocity within ``joint_v_max`` at every 2 ms sample,
each end effector's own speed within v_max^c (0.035 m/s), both arms within reach and their
joint ranges, on their start elbow branches (inverse kinematics never changes branch and is
refused within 1e-6 of a singularity). Both arms start and end at rest.

The method, and why this one:

1. For a fixed split the joint paths q_A(s) = IK_A(start + d(s)) and
   q_B(s) = IK_B(start + d(s) − P(s)) are fixed, and the fastest timing is a time-optimal
   path parameterisation (TOPP) of the four-joint path under the joint acceleration bounds,
   with the joint and end-effector speed limits as a bound on ṡ (|d'| ṡ ≤ v_max,
   |d' − P'| ṡ ≤ v_max). Derivatives are analytic through the kinematics
   (``ArmParams.path_derivatives``).
2. The split is a smooth curve with few parameters: d(s) = w·P(s) + Σ_k c_k B_k(s), with
   cubic B-splines B_k on n uniform intervals of [0, L] (the one nonzero at s = 0 left out,
   so d(0) = 0) and 2-D coefficients c_k: 2·(n + 2) + 1 numbers (37 at n = 16). The
   coefficients move the tips *across* the locus as well as along it, which is where most of
   the time is won: the relative acceleration may then use the Minkowski sum of the two
   tips' acceleration sets rather than their common scaled intersection (a constant split).
3. Warm start: the best constant split w (d = w·P, a scan and a bounded scalar search on
   the exact TOPP time). Then L-BFGS-B (scipy.optimize) on the coefficients, its gradient
   by finite differences (a step of 10 µm); an infeasible split (reach, joint range,
   singularity) counts as a long time. In stages: 2 spline intervals first, then 4, 8, 16,
   each stage starting from the last one's curve (exact on the finer knots). The inner TOPP
   is :func:`planners.topp_grid.topp_on_grid` on a coarse grid (``search_grid``), ~2–3 ms a
   call. **The objective is smoothed**: the TOPP time is a minimum of minima (whichever
   joint's bound is active), so it has kinks exactly where two joints' limits balance —
   where the optimum sits — and a quasi-Newton method stalls in them: searching on the
   exact time, the result depended on the budget (500 / 700 / 1000 evaluations per stage:
   2.477 / 2.317 / 2.332 s on the S, toppra's time of the split found). The search
   therefore uses the TOPP with every minimum replaced by a soft minimum (temperature
   ``smoothing`` = 2 % of the minimum), a smooth surrogate slightly slower than the exact
   time; its optimum no longer depends on the budget (2.300–2.301 s for all three) and is
   faster. The exact time is what is reported and what the final profile uses. A direct
   transcription (the split and ṡ² at every grid point as variables of one nonlinear
   program) would have hundreds of variables and no feasible iterate on the way; every
   iterate here is a feasible plan.
4. The final profile of the chosen split is toppra's (TOPP-RA, ``n_grid`` points,
   interpolation discretisation), sampled at T_s for constant s̈ between grid points
   (``planners.arm_optimal``'s pieces), then **verified at every sample**: the four joints
   by inverse kinematics at each sample's s, accelerations by second differences with rest
   before and after, velocities by first differences, each end effector's chord speed. A
   limit exceeded by ρ > 1 is cured by stretching time uniformly (√ρ for accelerations, ρ
   for speeds) and checking again; the factor is ``metrics["slowdown"]``. A plan that still
   breaks a limit is never returned.

The certificate (:func:`lower_bound`): a relaxation that any feasible plan satisfies, so its
minimum time bounds the optimum from below. In any plan at most as long as ours (T_ub), each
tip stays within ρ = v_max·T_ub of the start. There each tip's acceleration J(q) q̈ + J̇ q̇ has,
in every direction u, a support at most h(u) = f·Σ_j |u·J_j| + v_max²·λ_max(l2 g1g1ᵀ +
l3 g2g2ᵀ) (the second term bounds the velocity product, g = rows of J⁻¹ giving α̇ and
α̇ + β̇), maximised over a 41 × 41 grid of that disc (a sampled maximum, not a rigorous one
between grid points); the relative acceleration P̈ = a_A − a_B then satisfies
|u·P̈| ≤ h_A(u) + h_B(u) for every u, and the relative speed ṡ ≤ 2 v_max. The TOPP of the
locus under those bounds for 24 directions (an outer polygon) is a lower bound (round 1:
1.79 s on the S). Two more rounds narrow the disc where the motion cannot yet be late: the
optimum passes s no later than T_ub − τ(s), τ(s) the time the last round's relaxation still
needs from s, so each tip is within v_max·(T_ub − τ(s)) of the start there (1.94 s on the S
after three rounds). It is loose where the arms' Jacobians vary over the discs; it is what we
can certify, not an estimate of the optimum.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import minimize, minimize_scalar

from models.arm import DualArmParams
from models.errors import InfeasibleError, ParameterError
from models.validate import instance_of, non_negative, positive, positive_int
from planners.api import PlanResult, Progress, ProgressReport
from planners.arm_optimal import resample_const_accel, time_from_speed
from planners.arm_single import JOINTS, V_MAX, SingleArmSpec, arm_plan
from planners.locus import Locus
from planners.plan import Plan
from planners.topp_grid import topp_on_grid

try:  # toppra logs at INFO on import and per solve
    import toppra
    import toppra.algorithm
    import toppra.constraint
    from toppra.interpolator import AbstractGeometricPath
    logging.getLogger("toppra").setLevel(logging.WARNING)
except ImportError:  # pragma: no cover - toppra is a declared dependency
    toppra = None
    AbstractGeometricPath = object

#: a practically unbounded limit for toppra
_UNBOUNDED = 1e6
#: the objective's value for a split the arms cannot follow (reach, range, singularity), s
_INFEASIBLE_TIME = 1e3
#: a sample counts as "at a limit" when its ratio to that limit is at least this
ACTIVE_RATIO = 0.97
#: spline coefficients are optimised in units of this, m
_COEFF_SCALE = 0.01
#: the optimiser's finite-difference step in those units (1e-5 m): a step much smaller than
#: this follows the TOPP time into the kinks where its active constraint changes
_FD_STEP = 1e-3


# ===================================================================== the request
@dataclass(frozen=True)
class CoopOptimalSpec:
    """What the cooperative minimum-time planner (``coop-optimal``) is asked.

    Attributes:
        locus: the relative locus P(s) (relative to its start), m.
        rig: the two arms (``models.arm.DualArmParams``): their ``a_max`` (f, rad/s²), link
            lengths, joint ranges, start point and elbows.
        v_max: each end effector's own speed limit v_max^c, m/s (0.035).
        joint_v_max: every joint's speed limit, rad/s (2.0, the rig's, ``hw.rigs.arms_rig``).
        ts: sampling time T_s, s (0.002): the limits hold at every sample.
        knot_T: segment time for the knot-level metrics, s (0.1).
        stages: spline intervals of the split curve at each stage of the optimisation,
            increasing, each a multiple of the one before ((2, 4, 8, 16)): a stage starts
            from the previous stage's curve, represented exactly on the finer knots, so the
            coarse shape is found with few parameters and the detail after it; 2·(n + 2)
            coefficients at n intervals.
        evaluations: TOPP evaluations of the optimiser per stage, ≥ 0 (700; 0 keeps the
            best constant split). The result depends only on these counts, not on the
            machine's speed, unless ``time_budget`` cuts the search short (then said in
            ``metrics["optimiser_stop"]``).
        search_grid: TOPP grid intervals while optimising, ≥ 20 (150).
        n_grid: toppra grid intervals for the final profile, ≥ 20 (2000; the CLI's
            ``--n-grid``, as for ``single-optimal``).
        time_budget: most wall time of the optimiser, s (120: a safety stop that a search of
            ≈10 s of CPU reaches only on a machine loaded many times over).
        smoothing: the soft-minimum temperature of the search's TOPP, relative, ≥ 0 (0.02;
            0 searches on the exact TOPP time). See the module doc, item 3.
    """

    locus: Locus
    rig: DualArmParams = field(default_factory=DualArmParams)
    v_max: float = V_MAX
    joint_v_max: float = 2.0
    ts: float = 0.002
    knot_T: float = 0.1
    stages: tuple[int, ...] = (2, 4, 8, 16)
    evaluations: int = 700
    search_grid: int = 150
    n_grid: int = 2000
    time_budget: float = 120.0
    smoothing: float = 0.02

    def __post_init__(self) -> None:
        s = object.__setattr__
        instance_of("locus", self.locus, Locus, "planners.locus.Locus")
        instance_of("rig", self.rig, DualArmParams, "models.arm.DualArmParams")
        s(self, "v_max", positive("v_max^c (each end effector's speed limit)", self.v_max, "m/s"))
        s(self, "joint_v_max", positive("joint_v_max", self.joint_v_max, "rad/s"))
        s(self, "ts", positive("ts", self.ts, "s"))
        s(self, "knot_T", positive("knot_T", self.knot_T, "s"))
        try:
            stages = tuple(positive_int("stages[k]", n) for n in self.stages)
        except TypeError:
            raise ParameterError(f"stages must be a sequence of spline interval counts, got "
                                 f"{self.stages!r}") from None
        if not stages or any(b % a for a, b in zip(stages, stages[1:])) or \
                any(b <= a for a, b in zip(stages, stages[1:])):
            raise ParameterError(f"stages must be increasing spline interval counts, each a "
                                 f"multiple of the one before, got {self.stages!r}")
        s(self, "stages", stages)
        for k in ("search_grid", "n_grid"):
            v = positive_int(k, getattr(self, k))
            if v < 20:
                raise ParameterError(f"{k} must be >= 20 grid intervals, got {v}")
            s(self, k, v)
        me = self.evaluations
        if isinstance(me, bool) or not isinstance(me, (int, np.integer)) or me < 0:
            raise ParameterError(f"evaluations must be an integer >= 0, got {me!r}")
        s(self, "evaluations", int(me))
        s(self, "time_budget", positive("time_budget", self.time_budget, "s"))
        s(self, "smoothing", non_negative("smoothing", self.smoothing))

    @property
    def task(self) -> SingleArmSpec:
        """The locus, rig, speed limit and sampling as :mod:`planners.arm_single` takes them
        (for the shared resampling helpers)."""
        return SingleArmSpec(self.locus, self.rig, v_max=self.v_max, ts=self.ts,
                             knot_T=self.knot_T)


# ===================================================================== the split
@dataclass(frozen=True)
class SplitCurve:
    """Robot A's tip displacement d(s) = w·P(s) + Σ_k c_k B_k(s) (m); B's is d(s) − P(s).

    Attributes:
        w: the constant part: A's share of every step along the locus, dimensionless.
        knots: the cubic B-splines' knot vector on [0, L], m (clamped, uniform inside).
        coeffs: c_k, shape (K, 2), m, for the B-splines B_1 … B_K (B_0 is left out so that
            d(0) = 0).
    """

    w: float
    knots: tuple[float, ...]
    coeffs: tuple[tuple[float, float], ...]

    @classmethod
    def constant(cls, w: float, length: float, n_knots: int) -> SplitCurve:
        """d = w·P, with the zero spline of ``n_knots`` intervals over [0, ``length``]."""
        tk = _knot_vector(length, n_knots)
        return cls(float(w), tuple(tk), tuple((0.0, 0.0) for _ in range(tk.size - 5)))

    def with_vector(self, x: np.ndarray) -> SplitCurve:
        """The split for the optimiser's vector ``x = (w, c/0.01 m flattened)``."""
        c = np.asarray(x[1:], float).reshape(-1, 2) * _COEFF_SCALE
        return SplitCurve(float(x[0]), self.knots, tuple(map(tuple, c.tolist())))

    def vector(self) -> np.ndarray:
        """The optimiser's vector of this split (see :meth:`with_vector`)."""
        return np.concatenate([[self.w], np.asarray(self.coeffs, float).ravel() / _COEFF_SCALE])

    def refined(self, n_knots: int) -> SplitCurve:
        """The same curve on ``n_knots`` uniform intervals (a multiple of the present
        count, so the finer splines contain the coarser ones and the fit is exact)."""
        L = self.knots[-1]
        tk = _knot_vector(L, n_knots)
        ss = np.linspace(0.0, L, 8 * n_knots + 40)
        old = self.basis(ss)[0] @ np.asarray(self.coeffs, float).reshape(-1, 2)
        c = np.linalg.lstsq(_basis(tk, ss)[0], old, rcond=None)[0]
        return SplitCurve(self.w, tuple(tk), tuple(map(tuple, c.tolist())))

    def basis(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """B_1 … B_K and their first and second derivatives at ``s``, each (N, K)."""
        return _basis(np.asarray(self.knots), np.asarray(s, float))

    def displacement(self, locus: Locus, s: np.ndarray,
                     basis: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d, d', d'' at arc lengths ``s`` (N,): each (N, 2), in m, 1 and 1/m."""
        b = self.basis(s) if basis is None else basis
        c = np.asarray(self.coeffs, float).reshape(-1, 2)
        P = (locus.point(s), locus.tangent(s), locus.second_derivative(s))
        d0, d1, d2 = (self.w * p + bk @ c for p, bk in zip(P, b))
        return d0, d1, d2

    def describe(self) -> dict[str, Any]:
        """JSON-ready (for plan.json)."""
        return {"w": self.w, "knots_m": list(self.knots), "coeffs_m": [list(c) for c in self.coeffs],
                "form": "d(s) = w P(s) + sum_k c_k B_k(s), cubic B-splines, B_0 left out"}


def _knot_vector(length: float, n_knots: int) -> np.ndarray:
    return np.concatenate([[0.0] * 3, np.linspace(0.0, length, n_knots + 1), [length] * 3])


def _basis(tk: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nb = tk.size - 4
    eye = np.eye(nb)
    spl = BSpline(tk, eye, 3, extrapolate=False)
    out = []
    for nu in range(3):
        v = spl(s, nu) if nu else spl(s)
        out.append(np.nan_to_num(np.asarray(v, float))[:, 1:])
    return out[0], out[1], out[2]


# ===================================================================== the joint path
class PairPath(NamedTuple):
    """Both arms' joint paths for one split, at arc lengths s."""

    s: np.ndarray      #: arc lengths (N,), m
    q: np.ndarray      #: (N, 4) A.alpha, A.beta, B.alpha, B.beta, rad
    dq: np.ndarray     #: dq/ds (N, 4), rad/m
    ddq: np.ndarray    #: d²q/ds² (N, 4), rad/m²
    ee_rate: np.ndarray  #: |d'|, |d' − P'| (N, 2): each tip's speed per unit ṡ, dimensionless
    tips: np.ndarray   #: (N, 4) global A.ee_x, A.ee_y, B.ee_x, B.ee_y, m


def pair_path(spec: CoopOptimalSpec, split: SplitCurve, s: np.ndarray,
              basis: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
              derivatives: bool = True) -> PairPath:
    """Both arms' joints along the locus for ``split`` (analytic derivatives).

    Raises InfeasibleError (from inverse kinematics) where a tip leaves its reach or its
    joint ranges or comes within 1e-6 of a singularity (naming robot, point and sample).
    """
    rig, loc = spec.rig, spec.locus
    s = np.asarray(s, float)
    d0, d1, d2 = split.displacement(loc, s, basis)
    P0 = loc.point(s)
    XA = rig.start[0] + d0[:, 0]
    YA = rig.start[1] + d0[:, 1]
    XB, YB = XA - P0[:, 0], YA - P0[:, 1]
    aA, bA = rig.ik_global("A", XA, YA)
    aB, bB = rig.ik_global("B", XB, YB)
    q = np.column_stack([aA, bA, aB, bB])
    tips = np.column_stack([XA, YA, XB, YB])
    e1 = d1 - loc.tangent(s)
    rate = np.column_stack([np.hypot(d1[:, 0], d1[:, 1]), np.hypot(e1[:, 0], e1[:, 1])])
    if not derivatives:
        z = np.zeros_like(q)
        return PairPath(s, q, z, z, rate, tips)
    mirror = np.array([-1.0, 1.0])          # B's x axis points back toward A (eq. 3.1)
    e2 = d2 - loc.second_derivative(s)
    dqA, ddqA = rig.a.path_derivatives(aA, bA, d1, d2)
    dqB, ddqB = rig.b.path_derivatives(aB, bB, e1 * mirror, e2 * mirror)
    return PairPath(s, q, np.column_stack([dqA, dqB]), np.column_stack([ddqA, ddqB]), rate, tips)


def speed_cap(spec: CoopOptimalSpec, path: PairPath) -> np.ndarray:
    """The bound on ṡ² from the joint and end-effector speed limits at each point, (m/s)²."""
    with np.errstate(divide="ignore"):
        cj = (spec.joint_v_max / np.abs(path.dq).max(axis=1)) ** 2
        ce = (spec.v_max / path.ee_rate.max(axis=1)) ** 2
    return np.minimum(cj, ce)


def locus_grid(locus: Locus, n: int) -> np.ndarray:
    """n uniform intervals over the locus, each junction added on both sides (the joint
    paths' second derivatives jump there); arc lengths, m."""
    return _grid(locus, n)


def _grid(locus: Locus, n: int) -> np.ndarray:
    L = locus.length
    eps = 1e-7 * L
    inner = locus.breaks[1:-1]
    return np.unique(np.concatenate([np.linspace(0, L, n + 1), inner - eps, inner + eps]))


class _Objective:
    """The TOPP time of a split on a fixed coarse grid, with the grid's B-splines cached."""

    def __init__(self, spec: CoopOptimalSpec, template: SplitCurve, smooth: float = 0.0) -> None:
        self.spec = spec
        self.template = template
        self.smooth = smooth
        self.grid = _grid(spec.locus, spec.search_grid)
        self.basis = template.basis(self.grid)
        self.a_lim = np.array([spec.rig.a.a_max] * 2 + [spec.rig.b.a_max] * 2)
        self.calls = 0
        self.best = math.inf
        self.best_x: np.ndarray | None = None

    def time(self, split: SplitCurve, exact: bool = False) -> float:
        """The TOPP time of ``split`` (on this objective's knots), s; smoothed unless
        ``exact``."""
        self.calls += 1
        try:
            path = pair_path(self.spec, split, self.grid, self.basis)
            T = topp_on_grid(self.grid, path.dq, path.ddq, self.a_lim, speed_cap(self.spec, path),
                             smooth=0.0 if exact else self.smooth).duration
        except InfeasibleError:
            return _INFEASIBLE_TIME
        return T

    def __call__(self, x: np.ndarray) -> float:
        T = self.time(self.template.with_vector(x))
        if T < self.best:
            self.best, self.best_x = T, np.array(x, float)
        return T


# ===================================================================== the optimisation
class SplitSearch(NamedTuple):
    """What the search for the split found."""

    constant: SplitCurve      #: the best constant split
    constant_time: float      #: its TOPP time on the coarse grid, s
    split: SplitCurve         #: the optimised split
    time: float               #: its TOPP time on the coarse grid, s
    evaluations: int          #: TOPP evaluations in all
    stopped: str              #: why the optimiser stopped


class _Budget(Exception):
    pass


def best_constant_split(spec: CoopOptimalSpec, objective: _Objective) -> tuple[float, float]:
    """(w, time s): A's share of every step that minimises the TOPP time of d = w·P.

    A coarse scan of w in [0, 1] (a share the arms cannot follow counts as infeasible), then
    a bounded Brent search around the best. Raises InfeasibleError naming the first share's
    reason if no share in [0, 1] is feasible.
    """
    tmpl = objective.template
    ws = np.linspace(0.0, 1.0, 21)
    times = []
    for w in ws:
        times.append(objective.time(SplitCurve(float(w), tmpl.knots, tmpl.coeffs)))
    k = int(np.argmin(times))
    if times[k] >= _INFEASIBLE_TIME:
        why = ""
        try:
            g = objective.grid
            path = pair_path(spec, SplitCurve(0.5, tmpl.knots, tmpl.coeffs), g, objective.basis)
            topp_on_grid(g, path.dq, path.ddq, objective.a_lim, speed_cap(spec, path))
        except InfeasibleError as e:
            why = f" (at w = 0.5: {e})"
        raise InfeasibleError(f"no constant split of locus {spec.locus.name!r} between the arms "
                              f"is feasible for any share w in [0, 1]{why}")
    lo, hi = ws[max(k - 1, 0)], ws[min(k + 1, ws.size - 1)]
    r = minimize_scalar(lambda w: objective.time(SplitCurve(float(w), tmpl.knots, tmpl.coeffs)),
                        bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    if r.fun < times[k]:
        return float(r.x), float(r.fun)
    return float(ws[k]), float(times[k])


def optimise_split(spec: CoopOptimalSpec, progress: Progress | None = None) -> SplitSearch:
    """The best constant split, then L-BFGS-B on the split curve stage by stage (see the
    module doc and :attr:`CoopOptimalSpec.stages`)."""
    L = spec.locus.length
    obj = _Objective(spec, SplitCurve.constant(0.5, L, spec.stages[0]))
    w, t_const = best_constant_split(spec, obj)
    const = SplitCurve.constant(w, L, spec.stages[0])
    if progress:
        progress(ProgressReport(0.0, f"coop-optimal: best constant split w = {w:.3f}, "
                                     f"{t_const:.4f} s", "split"))
    t0 = time.perf_counter()
    calls = obj.calls
    best, best_t = const, t_const
    stopped = "constant split kept (evaluations = 0)"
    last = [t0]
    n_st = len(spec.stages)
    if spec.evaluations > 0:
        for k, n in enumerate(spec.stages):
            start = best.refined(n) if k else best
            obj = _Objective(spec, start, spec.smoothing)
            x = start.vector()
            obj(x)                         # the stage's own (smoothed) value of its start
            budget = spec.evaluations

            def f(x: np.ndarray, obj: _Objective = obj, k: int = k, n: int = n,
                  budget: int = budget) -> float:
                if obj.calls >= budget or time.perf_counter() - t0 > spec.time_budget:
                    raise _Budget
                v = obj(x)
                now = time.perf_counter()
                if progress and now - last[0] > 0.5:
                    last[0] = now
                    progress(ProgressReport(min(1.0, (k + obj.calls / budget) / n_st),
                                            f"coop-optimal: stage {k + 1}/{n_st} ({n} "
                                            f"intervals), {obj.calls} evaluations, best "
                                            f"{obj.best:.4f} s", "split"))
                return v

            try:
                while obj.calls < budget:
                    # restarted from the best point while budget is left: the quasi-Newton
                    # model goes stale where the active constraints change
                    r = minimize(f, x, method="L-BFGS-B",
                                 options={"maxfun": budget - obj.calls, "eps": _FD_STEP,
                                          "maxls": 30, "ftol": 1e-15, "gtol": 1e-12})
                    stopped = str(r.message)
                    assert obj.best_x is not None
                    if np.array_equal(obj.best_x, x):
                        break
                    x = obj.best_x
            except _Budget:
                stopped = ("evaluation budget reached" if obj.calls >= budget
                           else f"time budget {spec.time_budget:g} s reached")
            calls += obj.calls
            assert obj.best_x is not None
            best = start.with_vector(obj.best_x)
            best_t = obj.time(best, exact=True) if spec.smoothing else obj.best
            if progress:
                progress(ProgressReport(min(1.0, (k + 1) / n_st),
                                        f"coop-optimal: stage {k + 1}/{n_st} ({n} intervals) "
                                        f"done, {best_t:.4f} s", "split"))
            if time.perf_counter() - t0 > spec.time_budget:
                stopped = f"time budget {spec.time_budget:g} s reached in stage {k + 1}"
                break
    return SplitSearch(const, t_const, best, best_t, calls, stopped)


# ===================================================================== the final profile
class _PairToppraPath(AbstractGeometricPath):
    """The pair's joint path for toppra, coordinates (4 joints, A's tip length, B's)."""

    def __init__(self, spec: CoopOptimalSpec, split: SplitCurve) -> None:
        self.spec, self.split = spec, split

    def __call__(self, path_positions: Any, order: int = 0) -> np.ndarray:
        s = np.clip(np.atleast_1d(np.asarray(path_positions, float)), 0.0, self.spec.locus.length)
        p = pair_path(self.spec, self.split, s, derivatives=order > 0)
        if order == 0:
            out = np.column_stack([p.q, s, s])
        elif order == 1:
            out = np.column_stack([p.dq, p.ee_rate])
        elif order == 2:
            out = np.column_stack([p.ddq, np.zeros((s.size, 2))])
        else:
            raise ParameterError(f"path derivative order must be 0, 1 or 2, got {order}")
        return out[0] if np.ndim(path_positions) == 0 else out

    @property
    def dof(self) -> int:
        return 6

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.spec.locus.length])


def toppra_profile(spec: CoopOptimalSpec, split: SplitCurve) -> tuple[np.ndarray, np.ndarray]:
    """toppra's time-optimal ṡ (m/s) on the fine grid (m) for ``split``, rest at both ends."""
    if toppra is None:  # pragma: no cover
        raise ParameterError("the cooperative optimum needs toppra (pip install toppra)")
    grid = _grid(spec.locus, spec.n_grid)
    f_a, f_b = spec.rig.a.a_max, spec.rig.b.a_max
    jv, v = spec.joint_v_max, spec.v_max
    vlim = np.array([[-jv, jv]] * 4 + [[-v, v]] * 2)
    alim = np.array([[-f_a, f_a]] * 2 + [[-f_b, f_b]] * 2 + [[-_UNBOUNDED, _UNBOUNDED]] * 2)
    cons = [toppra.constraint.JointVelocityConstraint(vlim),
            toppra.constraint.JointAccelerationConstraint(
                alim, discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)]
    algo = toppra.algorithm.TOPPRA(cons, _PairToppraPath(spec, split), gridpoints=grid,
                                   parametrizer="ParametrizeConstAccel")
    sd = algo.compute_parameterization(0.0, 0.0)[1]
    if sd is None:
        raise InfeasibleError(f"toppra found no feasible parameterisation of the pair's path "
                              f"(locus {spec.locus.name!r}) under the joint and speed limits")
    return grid, np.maximum(np.asarray(sd, float), 0.0)


# ===================================================================== sample-level check
#: the limits checked at every sample, in the order of :attr:`SampleCheck.ratios`' columns
LIMITS = tuple([f"{j} acceleration" for j in JOINTS] + [f"{j} velocity" for j in JOINTS]
               + ["A end-effector speed", "B end-effector speed"])


class SampleCheck(NamedTuple):
    """Every limit's ratio at every sample (:func:`check_samples`)."""

    ratios: np.ndarray   #: (N, 10): |limit quantity| / limit per sample, columns :data:`LIMITS`
    q: np.ndarray        #: (N, 4) joint positions, rad
    tips: np.ndarray     #: (N, 4) global tip positions, m

    @property
    def worst(self) -> float:
        return float(self.ratios.max())

    def stretch(self) -> float:
        """The uniform time stretch that brings every ratio to ≤ 1 (√ for accelerations)."""
        acc = float(self.ratios[:, :4].max())
        vel = float(self.ratios[:, 4:].max())
        return max(1.0, math.sqrt(acc), vel)


def check_samples(spec: CoopOptimalSpec, split: SplitCurve, s: np.ndarray) -> SampleCheck:
    """The plan's limits at every sample of the arc lengths ``s`` (N,) taken T_s apart:
    joint accelerations by second differences with rest before the first and after the
    last sample, joint velocities by first differences, each tip's chord speed."""
    p = pair_path(spec, split, s, derivatives=False)
    ts = spec.ts
    qp = np.vstack([p.q[:1], p.q, p.q[-1:]])
    acc = np.abs(np.diff(qp, 2, axis=0)) / ts ** 2
    vel = np.abs(np.diff(qp, axis=0)) / ts           # N + 1 steps, incl. the rests
    vel = np.maximum(vel[:-1], vel[1:])              # per sample: the steps on either side
    tp = np.vstack([p.tips[:1], p.tips, p.tips[-1:]])
    step = np.diff(tp, axis=0)
    spd = np.column_stack([np.hypot(step[:, 0], step[:, 1]), np.hypot(step[:, 2], step[:, 3])]) / ts
    spd = np.maximum(spd[:-1], spd[1:])
    f = np.array([spec.rig.a.a_max] * 2 + [spec.rig.b.a_max] * 2)
    ratios = np.column_stack([acc / f, vel / spec.joint_v_max, spd / spec.v_max])
    return SampleCheck(ratios, p.q, p.tips)


def active_limits(t: np.ndarray, ratios: np.ndarray, threshold: float = ACTIVE_RATIO
                  ) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Which limit is at (≥ ``threshold`` of) its bound where: the fraction of the samples
    at each limit (by name) and the intervals (``t0``, ``t1`` s, ``limit``) where the
    largest ratio is at a limit, in time order."""
    frac = {name: float(np.mean(ratios[:, k] >= threshold)) for k, name in enumerate(LIMITS)}
    top = np.argmax(ratios, axis=1)
    at = ratios[np.arange(t.size), top] >= threshold
    label = np.where(at, top, -1)
    spans: list[dict[str, Any]] = []
    k0 = 0
    for k in range(1, t.size + 1):
        if k == t.size or label[k] != label[k0]:
            if label[k0] >= 0:
                spans.append({"t0": float(t[k0]), "t1": float(t[k - 1]),
                              "limit": LIMITS[int(label[k0])]})
            k0 = k
    return frac, spans


# ===================================================================== the certificate
class LowerBound(NamedTuple):
    """A lower bound on the cooperative minimum time (:func:`lower_bound`)."""

    time: float          #: s
    radius: float        #: the disc around the start each tip stays in, m
    directions: int      #: directions of the outer polygon


def _tip_capability(arm: Any, elbow: int, centre: tuple[float, float], radius: float,
                    to_local: Any, v_max: float, n: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """An arm's Jacobians J (P, 2, 2) (robot frame, m/rad) on an n × n grid of the disc of
    ``radius`` (m) around the global point ``centre``, and at each the bound on the velocity
    product |J̇ q̇| for tip speeds ≤ ``v_max`` (P,), m/s²:
    v_max²·λ_max(l2 g1 g1ᵀ + l3 g2 g2ᵀ), g1, g2 the rows of J⁻¹ giving α̇ and α̇ + β̇."""
    g = np.linspace(-radius, radius, n)
    X, Y = np.meshgrid(centre[0] + g, centre[1] + g)
    keep = (X - centre[0]) ** 2 + (Y - centre[1]) ** 2 <= radius ** 2
    x, y = to_local(X[keep], Y[keep])
    c = (x * x + y * y - arm.l2 ** 2 - arm.l3 ** 2) / (2 * arm.l2 * arm.l3)
    x, y = x[np.abs(c) < 1.0 - 1e-9], y[np.abs(c) < 1.0 - 1e-9]   # beyond reach: no plan goes
    a, b = arm.ik(x, y, elbow=elbow, check_limits=False)
    J = arm.jacobian(a, b)
    Ji = np.linalg.inv(J)
    g1 = Ji[:, 0, :]
    g2 = Ji[:, 0, :] + Ji[:, 1, :]
    Q = arm.l2 * np.einsum("pi,pj->pij", g1, g1) + arm.l3 * np.einsum("pi,pj->pij", g2, g2)
    return J, v_max ** 2 * np.linalg.eigvalsh(Q)[:, -1]


def lower_bound(spec: CoopOptimalSpec, t_upper: float, directions: int = 24,
                n_grid: int = 2000, rounds: int = 3, radii: int = 12) -> LowerBound:
    """The relaxation of the module doc, for plans no longer than ``t_upper`` (s).

    Round 1 takes the disc of radius v_max·t_upper for every s. Each further round narrows
    it where the motion cannot yet be late: the optimum reaches s no later than
    t_upper − τ(s), where τ(s) = ∫_s^L ds/√K is the last round's bound on the time still
    needed (K its controllable set: no motion passes s faster), so each tip is within
    v_max·(t_upper − τ(s)) of the start there. The discs are taken from ``radii`` sizes,
    always the next larger one; the bound only grows from round to round."""
    rig, loc = spec.rig, spec.locus
    r_max = spec.v_max * t_upper
    sizes = r_max * np.linspace(1.0 / radii, 1.0, radii)
    ang = np.pi * np.arange(directions) / directions
    U = np.column_stack([np.cos(ang), np.sin(ang)])           # global directions
    H = np.zeros((radii, directions))                         # support per disc size
    for robot in ("A", "B"):
        arm = rig.arm(robot)
        sign = np.array([1.0, 1.0]) if robot == "A" else np.array([-1.0, 1.0])
        Ul = U * sign                                         # directions in the robot frame
        for k, rho in enumerate(sizes):
            J, vel = _tip_capability(arm, rig.elbow(robot), rig.start, float(rho),
                                     lambda X, Y, r=robot: rig.to_local(r, X, Y), spec.v_max)
            proj = np.abs(np.einsum("mi,pij->pmj", Ul, J)).sum(axis=2) * arm.a_max + vel[:, None]
            H[k] += proj.max(axis=0)
    H = np.maximum.accumulate(H, axis=0)                      # a larger disc holds more
    grid = _grid(loc, n_grid)
    dP = loc.tangent(grid) @ U.T                              # (M, directions)
    ddP = loc.second_derivative(grid) @ U.T
    cap = np.full(grid.size, (2.0 * spec.v_max) ** 2)
    level = np.full(grid.size, radii - 1)
    best = 0.0
    for _ in range(max(1, rounds)):
        Hs = H[level]                                         # (M, directions)
        prof = topp_on_grid(grid, dP / Hs, ddP / Hs, np.ones(directions), cap)
        best = max(best, prof.duration)
        sd = np.sqrt(np.maximum(prof.controllable, 0.0))
        den = sd[1:] + sd[:-1]
        with np.errstate(divide="ignore"):
            dt = np.where(den > 0, 2.0 * np.diff(grid) / np.where(den > 0, den, 1.0), np.inf)
        togo = np.concatenate([np.cumsum(dt[::-1])[::-1], [0.0]])   # τ(s), s
        rho = spec.v_max * np.clip(t_upper - togo, 0.0, t_upper)
        level = np.clip(np.searchsorted(sizes, rho - 1e-15), 0, radii - 1)
    return LowerBound(best, r_max, directions)


# ===================================================================== the plan
def plan_coop_optimal(spec: CoopOptimalSpec, progress: Progress | None = None) -> Plan:
    """The cooperative minimum-time plan (see the module doc)."""
    t0 = time.perf_counter()
    search = optimise_split(spec, progress)
    split = search.split
    if progress:
        progress(ProgressReport(None, f"coop-optimal: split found ({search.time:.4f} s on "
                                      f"{spec.search_grid} intervals), toppra on {spec.n_grid}",
                                "profile"))
    fallback = ""
    try:
        grid, sd = toppra_profile(spec, split)
    except InfeasibleError as e:      # the search grid missed a narrow infeasible spot
        if split == search.constant:
            raise
        fallback = f"optimised split refused on the fine grid ({e}); best constant split kept"
        split = search.constant
        grid, sd = toppra_profile(spec, split)
    raw_T = float(time_from_speed(grid, sd)[-1])
    task = spec.task
    scale = 1.0
    for _ in range(12):
        t, s = resample_const_accel(task, grid, sd, scale)
        check = check_samples(spec, split, s)
        if check.worst <= 1.0 + 1e-9:
            break
        scale *= check.stretch() * (1 + 1e-6)
    else:
        raise InfeasibleError(f"coop-optimal: the plan still exceeds a limit by "
                              f"{check.worst:.4g}x after slowing down by {scale:.4g}")
    wall_plan = time.perf_counter() - t0
    lb = lower_bound(spec, float(t[-1]))
    frac, spans = active_limits(t, check.ratios)
    pts = spec.locus.point(s)
    q = {j: check.q[:, k] for k, j in enumerate(JOINTS)}
    disp = split.displacement(spec.locus, s)[0]
    share = np.einsum("ij,ij->i", np.diff(disp, axis=0), np.diff(pts, axis=0))
    along = np.hypot(*np.diff(pts, axis=0).T) ** 2
    metrics = {
        "wall_time": time.perf_counter() - t0, "planning_wall_time": wall_plan,
        "raw_duration": raw_T, "slowdown": float(t[-1]) / raw_T, "limit_ratio": check.worst,
        "constant_split_w": search.constant.w, "constant_split_time": search.constant_time,
        "optimised_grid_time": search.time, "evaluations": search.evaluations,
        "optimiser_stop": search.stopped + (f"; {fallback}" if fallback else ""), "lower_bound": lb.time,
        "lower_bound_radius": lb.radius, "optimality_gap_max": float(t[-1]) / lb.time - 1.0,
        "mean_share_A": float(np.sum(share) / max(np.sum(along), 1e-300)),
        **{f"active.{k}": v for k, v in frac.items()}}
    params = {"locus": spec.locus.describe(), "v_max": spec.v_max,
              "joint_v_max": spec.joint_v_max, "stages": list(spec.stages),
              "search_grid": spec.search_grid, "n_grid": spec.n_grid,
              "evaluations": spec.evaluations,
              "time_budget": spec.time_budget, "split": split.describe(),
              "active_limits": spans,
              "method": "split curve by L-BFGS-B over TOPP (topp_grid), final toppra "
                        "TOPP-RA, verified at every sample"}
    return arm_plan("coop-optimal", spec.rig, t, q, (pts[:, 0], pts[:, 1]), spec.ts, params,
                    metrics, spec.knot_T)


def pair_plan_on_timing(spec: CoopOptimalSpec, split: SplitCurve, t: np.ndarray,
                        s: np.ndarray, planner: str = "coop-split",
                        params: dict[str, Any] | None = None) -> Plan:
    """Both arms on a *given* timing s(t) of the locus with ``split`` (no optimisation): the
    pair's side of an equal-time comparison. ``t`` (N,) s at T_s, ``s`` (N,) m. The plan's
    metrics say how it stands against every limit at every sample (``limit_ratio``, the
    joint figures); nothing is slowed down — it is a comparison at a fixed time."""
    check = check_samples(spec, split, s)
    pts = spec.locus.point(s)
    q = {j: check.q[:, k] for k, j in enumerate(JOINTS)}
    p = {"locus": spec.locus.describe(), "v_max": spec.v_max, "split": split.describe(),
         **(params or {})}
    return arm_plan(planner, spec.rig, np.asarray(t, float), q, (pts[:, 0], pts[:, 1]),
                    spec.ts, p, {"limit_ratio": check.worst}, spec.knot_T)


def plan(spec: CoopOptimalSpec, progress: Progress | None = None) -> PlanResult:
    """:func:`plan_coop_optimal` behind the one planner API (table entry
    ``arms/coop-optimal``): reports during the split search (fraction of the evaluation or
    time budget, best time so far) and one when the final profile is computed; the
    statistics are the plan's metrics."""
    p = plan_coop_optimal(spec, progress)
    return PlanResult(p, dict(p.metrics))


__all__ = ["ACTIVE_RATIO", "LIMITS", "CoopOptimalSpec", "LowerBound", "PairPath",
           "SampleCheck", "SplitCurve", "SplitSearch", "active_limits", "best_constant_split",
           "check_samples", "locus_grid", "lower_bound", "optimise_split", "pair_path",
           "pair_plan_on_timing", "plan", "plan_coop_optimal", "speed_cap", "toppra_profile"]
