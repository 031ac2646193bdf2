"""Exact time-optimal parameterisation of robot A's joint path (the reference for Appendix E).

Same task and limits as :mod:`planners.arm_single`: robot A alone draws the locus (B holds
still), every joint's acceleration ≤ a_max (0.3 rad/s²) and the end-effector speed ≤ v_max^c
(0.035 m/s). The path is handed to toppra (TOPP-RA, reachability analysis) *analytically*: a
geometric path class evaluates the joint positions by inverse kinematics of
``start + locus.point(s)`` and their first and second derivatives from the locus's tangent and
second derivative through the Jacobian (``ArmParams.path_derivatives``) — no spline through
samples. A third path coordinate equal to the arc length s carries the end-effector speed
limit as a "joint velocity" limit (|dp/ds| = 1, so the tip speed is ṡ); it has no acceleration
limit.

toppra bounds the constraints at its grid points only, and our resampling at T_s = 2 ms
turns the profile into second differences, so the result can overshoot slightly. The plan is
therefore checked at every 2 ms sample (joint accelerations by second differences with rest
before and after, chord speed) and, where it exceeds a limit by a ratio ρ > 1, slowed down by
stretching time uniformly by √ρ until it passes; the factor is ``metrics["slowdown"]``.

Entry points: :func:`plan` takes a :class:`SingleOptimalSpec` (the one planner API,
:mod:`planners.api`); :func:`plan_single_optimal` is the same planner with the task and the
grid as separate arguments.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from models.arm import DualArmParams
from models.errors import InfeasibleError, ParameterError
from models.validate import positive_int
from planners.api import PlanResult, Progress, message_progress, result_from_plan
from planners.arm_single import V_MAX, SingleArmSpec, arm_plan, slow_down_within_limits
from planners.locus import Locus
from planners.plan import Plan

try:  # toppra logs at INFO on import and per solve
    import toppra
    import toppra.algorithm
    import toppra.constraint
    from toppra.interpolator import AbstractGeometricPath
    logging.getLogger("toppra").setLevel(logging.WARNING)
except ImportError:  # pragma: no cover - toppra is a declared dependency of the tests
    toppra = None
    AbstractGeometricPath = object

#: a practically unbounded limit for toppra (rad/s, rad/s²)
_UNBOUNDED = 1e6


class ArmLocusPath(AbstractGeometricPath):
    """Robot A's joint path along the locus as a toppra geometric path, coordinates (α, β, s).

    ``path(s, order)``: order 0 → (α, β, s); 1 → (α', β', 1); 2 → (α'', β'', 0); s in m.
    """

    def __init__(self, spec: SingleArmSpec) -> None:
        self.spec = spec
        self.arm = spec.rig.a
        self.elbow = spec.rig.elbow_a
        x0, y0 = spec.rig.to_local("A", *spec.rig.start)
        self.origin = np.array([float(x0), float(y0)])

    def __call__(self, path_positions: Any, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(path_positions, dtype=float))
        s = np.clip(s, 0.0, self.spec.locus.length)
        loc = self.spec.locus
        p = self.origin + loc.point(s)
        a, b = self.arm.ik(p[:, 0], p[:, 1], elbow=self.elbow)
        if order == 0:
            out = np.stack([a, b, s], axis=1)
        else:
            dq, ddq = self.arm.path_derivatives(a, b, loc.tangent(s), loc.second_derivative(s))
            if order == 1:
                out = np.column_stack([dq, np.ones_like(s)])
            elif order == 2:
                out = np.column_stack([ddq, np.zeros_like(s)])
            else:
                raise ParameterError(f"path derivative order must be 0, 1 or 2, got {order}")
        return out[0] if np.ndim(path_positions) == 0 else out

    @property
    def dof(self) -> int:
        return 3

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.spec.locus.length])


def optimal_profile(spec: SingleArmSpec, n_grid: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """toppra's time-optimal speed ṡ (m/s) on a grid of arc lengths (m), rest at both ends.

    The grid is uniform with every junction of the locus added on both sides (the joint
    path's second derivative jumps there).
    """
    if toppra is None:  # pragma: no cover
        raise ParameterError("the exact time-optimal planner needs toppra (pip install toppra)")
    n_grid = positive_int("n_grid", n_grid)
    path = ArmLocusPath(spec)
    L = spec.locus.length
    eps = 1e-7 * L
    inner = spec.locus.breaks[1:-1]
    grid = np.unique(np.concatenate([np.linspace(0, L, n_grid + 1),
                                     inner - eps, inner + eps]))
    a = spec.rig.a.a_max
    vlim = np.array([[-_UNBOUNDED, _UNBOUNDED], [-_UNBOUNDED, _UNBOUNDED],
                     [-spec.v_max, spec.v_max]])
    alim = np.array([[-a, a], [-a, a], [-_UNBOUNDED, _UNBOUNDED]])
    cons = [toppra.constraint.JointVelocityConstraint(vlim),
            toppra.constraint.JointAccelerationConstraint(
                alim, discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)]
    algo = toppra.algorithm.TOPPRA(cons, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    sdd, sd, _ = algo.compute_parameterization(0.0, 0.0)[:3]
    if sd is None:
        raise InfeasibleError("toppra found no feasible parameterisation of robot A's path "
                              f"(locus {spec.locus.name!r}) under the joint and speed limits")
    return grid, np.maximum(np.asarray(sd, float), 0.0)


def time_from_speed(grid: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """t(s) on the grid for a speed profile with constant s̈ between grid points:
    Δt = 2 Δs / (ṡ_i + ṡ_{i+1}); s."""
    den = sd[1:] + sd[:-1]
    if np.any(den <= 0):
        k = int(np.argmax(den <= 0))
        raise InfeasibleError(f"the optimal profile stops inside the locus at s = {grid[k]:.6g} m")
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(grid) / den)])


def resample_const_accel(spec: SingleArmSpec, grid: np.ndarray, sd: np.ndarray,
                         scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Sample s(t) at k·T_s exactly for constant s̈ between grid points (toppra's
    ConstAccel model), time stretched by ``scale`` and rounded up to whole samples.
    Returns (t (N,), s (N,)) with s[0] = 0 and s[-1] = L."""
    t_nodes = time_from_speed(grid, sd)
    T = float(t_nodes[-1]) * scale
    n = int(math.ceil(T / spec.ts - 1e-9))
    c = n * spec.ts / float(t_nodes[-1])           # total stretch ≥ scale
    tn = t_nodes * c
    u = sd / c
    w = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * np.diff(grid)) / c ** 2
    t = np.arange(n + 1) * spec.ts
    i = np.clip(np.searchsorted(tn, t, side="right") - 1, 0, grid.size - 2)
    tau = t - tn[i]
    s = grid[i] + u[i] * tau + 0.5 * w[i] * tau ** 2
    s = np.clip(s, 0.0, spec.locus.length)
    s[0], s[-1] = 0.0, spec.locus.length
    return t, s


def plan_single_optimal(spec: SingleArmSpec, n_grid: int = 2000,
                        progress: Callable[[str], None] | None = None) -> Plan:
    """The exact time-optimal plan for robot A alone (see the module doc)."""
    t0 = time.perf_counter()
    grid, sd = optimal_profile(spec, n_grid)
    t_of_s = time_from_speed(grid, sd)
    raw_T = float(t_of_s[-1])
    if progress:
        progress(f"single-optimal: toppra profile {raw_T:.4f} s on {grid.size} grid points")
    t, s, ratio, q = slow_down_within_limits(
        spec, lambda scale: resample_const_accel(spec, grid, sd, scale), "time-optimal plan", 10)
    pts = spec.locus.point(s)
    metrics = {"wall_time": time.perf_counter() - t0, "raw_duration": raw_T,
               "slowdown": float(t[-1]) / raw_T, "limit_ratio": ratio, "grid_points": int(grid.size)}
    params = {"locus": spec.locus.describe(), "v_max": spec.v_max, "moving_robot": "A",
              "n_grid": n_grid, "method": "toppra TOPP-RA, analytic path, ConstAccel"}
    return arm_plan("single-optimal", spec.rig, t, q, (pts[:, 0], pts[:, 1]), spec.ts, params,
                    metrics, spec.knot_T)


@dataclass(frozen=True)
class SingleOptimalSpec:
    """What the exact time optimum of robot A alone (``single-optimal``) is asked: the task
    of :class:`planners.arm_single.SingleArmSpec` (whose bisection settings it does not use)
    and toppra's grid.

    Attributes:
        locus: the objective locus (relative to its start), m.
        rig: the two arms (A moves, B holds still at the start); their ``a_max``, rad/s².
        v_max: end-effector speed limit v_max^c, m/s (0.035).
        ts: sampling time T_s, s (0.002).
        knot_T: segment time for the knot-level metrics, s (0.1).
        n_grid: toppra grid intervals over the locus (junctions added), ≥ 1 (2000).
        task: (computed) the same task as a :class:`SingleArmSpec`, validated by it.
    """

    locus: Locus
    rig: DualArmParams = field(default_factory=DualArmParams)
    v_max: float = V_MAX
    ts: float = 0.002
    knot_T: float = 0.1
    n_grid: int = 2000
    task: SingleArmSpec = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        task = SingleArmSpec(self.locus, self.rig, v_max=self.v_max, ts=self.ts,
                             knot_T=self.knot_T)
        object.__setattr__(self, "v_max", task.v_max)
        object.__setattr__(self, "ts", task.ts)
        object.__setattr__(self, "knot_T", task.knot_T)
        object.__setattr__(self, "n_grid", positive_int("n_grid", self.n_grid))
        object.__setattr__(self, "task", task)


def plan(spec: SingleOptimalSpec, progress: Progress | None = None) -> PlanResult:
    """:func:`plan_single_optimal` behind the one planner API (table entry
    ``arms/single-optimal``): one report (no fraction, stage ``"profile"``) when toppra's
    profile is found; the statistics are the plan's metrics (raw duration, slowdown, limit
    ratio, grid points, ``wall_time`` s, and the joint figures)."""
    return result_from_plan(plan_single_optimal(spec.task, n_grid=spec.n_grid,
                                                progress=message_progress(progress, "profile")))


@dataclass(frozen=True)
class OptimalityGap:
    """How far the Appendix E plan is from the optimum (durations in s)."""

    appendix_e: float
    optimal: float

    @property
    def ratio(self) -> float:
        return self.appendix_e / self.optimal

    @property
    def excess(self) -> float:
        return self.appendix_e - self.optimal
