"""The initial solution of the two-stage planner's search (sec. 3.4.5), made to respect f.

Sec. 3.4.5: "a non-terminating optimal solution search is started with a non-terminating
solution ... the unique solution corresponding to single-robot case ... can be considered as
the initial solution", and sec. 3.7 (item 4): "single robot solution is assumed to be the
initial non-terminating solution to probe for optimal solutions at its vicinity. Shifting the
initial non-terminating solution in some methodical way ... is a possible direction".

On the thesis's own loci the single-robot solution is *not* within f (robot A alone needs
≈0.68 rad/s² at knot level on the S; that is why two robots are used), so a search that
merely starts at it dies at the first sharp segment. Our reading (not in the thesis): the
initial solution is shifted methodically, starting *from* the single-robot solution — A's
knot joints are moved, from A doing the whole motion alone (B still), so as to minimise the
largest knot-level joint acceleration of all four joints (A's, and B's by complementary motion
and inverse kinematics, eqs 3.13–3.15). The fit is sequential linear programming: B's joints
are linearised per knot around the current iterate (a 2×2 Jacobian of eq. 3.14 ∘ 3.13), the
accelerations are then linear in A's knots, and the minimax step within a trust region is an LP
(:func:`scipy.optimize.linprog`, HiGHS); a step is kept only if the true peak falls. The result
is the reference the tree search then probes the vicinity of (:mod:`planners.two_stage`
ranks children by their distance to it besides eq. 3.8). It is only a reference: feasibility
is still decided by the search's own checks at every knot, so a poor reference costs nodes,
never a limit.

Shapes: ``rel`` (N+1, 2) m, the objective at the knots (rest segment included: rel_0 =
rel_1 = 0); returned joints (N+1, 2) rad for A and for B.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from models.arm import DualArmParams
from models.errors import InfeasibleError


@dataclass(frozen=True)
class SeedSolution:
    """The reference decomposition at the knots.

    Attributes:
        qa, qb: A's and B's joints at the knots, (N+1, 2) rad each.
        peak_acceleration: largest knot-level |q̈| over all four joints, rad/s².
        single_peak_acceleration: the same for the solution it started from (the
            single-robot one unless ``start_share`` < 1).
        evaluations: LP steps of the fit.
        start_share: the share of the relative motion A took in the solution the fit started
            from: 1.0 is the single-robot solution (A alone); less when A alone cannot reach
            the locus, or when a fit from a split ended lower (:func:`_starting_points`).
        shares_fitted: the starting shares fitted, in order (the fit stops at the first
            within ``target · f`` and keeps the lowest).
    """

    qa: np.ndarray
    qb: np.ndarray
    peak_acceleration: float
    single_peak_acceleration: float
    evaluations: int
    start_share: float = 1.0
    shares_fitted: tuple[float, ...] = (1.0,)

    def start_text(self) -> str:
        """``"A alone"`` or ``"A taking 50 % of the motion"``: what the fit started from."""
        if self.start_share == 1.0:
            return "A alone"
        if 1.0 in self.shares_fitted:
            return (f"A taking {100 * self.start_share:.0f} % of the motion (the lowest of the "
                    f"fits from A taking " + ", ".join(f"{100 * s:.0f}"
                                                       for s in self.shares_fitted) + " %)")
        return (f"A taking {100 * self.start_share:.0f} % of the motion, A alone being out of "
                f"reach")

    def knot_accelerations(self, T: float) -> np.ndarray:
        """Knot-level accelerations of A's and B's joints, (N+1, 4), rad/s² (JOINTS order)."""
        return np.hstack([_knot_accelerations(self.qa, T), _knot_accelerations(self.qb, T)])


def _knot_accelerations(q: np.ndarray, T: float) -> np.ndarray:
    """Knot-level accelerations of knots (N+1, k) as the planner defines them: Euler knot
    velocities v_i = (q_i+1 − q_i)/T, v_N = 0, at rest before knot 0; (N+1, k), rad/s²."""
    v = np.vstack([np.diff(q, axis=0) / T, np.zeros((1, q.shape[1]))])
    return np.diff(np.vstack([np.zeros((1, q.shape[1])), v]), axis=0) / T


def _b_joints(arms: DualArmParams, qa: np.ndarray, rel: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """B's joints by complementary motion (eq. 3.13) and IK (eq. 3.14); unreachable points
    are pulled onto B's reach circle so that the fit stays smooth, and flagged."""
    xa, ya = arms.fk_global("A", qa[:, 0], qa[:, 1])
    X, Y = xa - rel[:, 0], ya - rel[:, 1]
    arm = arms.b
    x, y = arms.to_local("B", X, Y)
    r = np.hypot(x, y)
    r_lo, r_hi = abs(arm.l2 - arm.l3) * 1.02, (arm.l2 + arm.l3) * 0.98
    bad = (r < r_lo) | (r > r_hi)
    rc = np.clip(r, r_lo, r_hi)
    x, y = x * rc / r, y * rc / r
    a, b = arm.ik(x, y, elbow=arms.elbow_b, check_limits=False)
    return np.stack([a, b], axis=1), bad


#: the shares of the relative motion robot A takes in the fit's starting point, tried in turn
#: (1: the single-robot solution; then splits, then B alone), the first both arms can reach
_START_SHARES = (1.0, 0.5, 0.25, 0.75, 0.0)


def _starting_points(arms: DualArmParams, rel: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The fit's starting points: A's knots (N+1, 2) rad and A's share of the motion, for each
    share λ of :data:`_START_SHARES` at which both arms reach every knot (P_A = start + λ·rel,
    B the rest; λ = 1 is the single-robot solution, A alone), in that order.

    Raises:
        InfeasibleError: no share works (names A alone's failure).
    """
    P0 = np.asarray(arms.start, dtype=float)
    first: InfeasibleError | None = None
    out: list[tuple[np.ndarray, float]] = []
    for share in _START_SHARES:
        try:
            a, b = arms.ik_global("A", P0[0] + share * rel[:, 0], P0[1] + share * rel[:, 1])
        except InfeasibleError as e:
            first = first or e
            continue
        qa = np.stack([np.asarray(a, float), np.asarray(b, float)], axis=1)
        if not _b_joints(arms, qa, rel)[1].any():
            out.append((qa, share))
    if not out:
        raise InfeasibleError(f"no starting point for the initial solution: robot A alone cannot "
                              f"follow the locus ({first}), nor can the two arms splitting it "
                              f"{', '.join(f'{s:g}' for s in _START_SHARES[1:])}") from None
    return out


def _acceleration_operator(n1: int, T: float) -> np.ndarray:
    """The matrix M with ``_knot_accelerations(q) == M @ q`` for knots (n1, k), (n1, n1)."""
    return _knot_accelerations(np.eye(n1), T)


def seed_solution(arms: DualArmParams, rel: np.ndarray, T: float, f: float,
                  target: float = 0.9, max_iterations: int = 400,
                  every_split: bool = True,
                  on_start: Callable[[float, int, int], None] | None = None) -> SeedSolution:
    """Shift the single-robot solution (A alone) to minimise the largest knot-level joint
    acceleration of both robots, stopping once it is within ``target · f`` (module docstring).

    The minimax problem is not convex: a fit from A alone can stop in a basin above f while
    one from a split of the motion ends within it (a random curve at 0.9 of the default
    speed: 1.0004 f from A alone, 0.980 f from A taking half, and the search then plans it).
    So when the fit from A alone does not reach ``target · f``, it is run from each split of
    :data:`_START_SHARES` in turn, stopping at the first within ``target · f``, and the lowest
    is kept.

    Args:
        arms: the two robots. rel: objective at the knots, (N+1, 2) m, rel_0 = rel_1 = 0.
        T: segment time, s. f: joint acceleration limit, rad/s².
        target: the fit stops at ``target · f`` (< 1 leaves the grid search room), in (0, 1].
        every_split: False fits from the first starting point only (an estimate is enough).
        on_start: called as ``on_start(share, k, n)`` before the fit from the k-th of the n
            starting points (A taking ``share`` of the motion), for progress.
        max_iterations: cap on LP steps; the fit also stops when 25 steps in a row lowered
            the peak by less than 1e-5 · f in all (converged: a fit stopped early had left
            the figure-8 at 0.98 of the default speed at 0.3015 rad/s² where it converges to
            0.2971, within f, and the search refused a request that has a decomposition).
    Raises:
        InfeasibleError: no starting point: neither A alone nor the splits of
            :data:`_START_SHARES` reach the locus from the start point.
    """
    best: SeedSolution | None = None
    fitted: list[float] = []
    starts = _starting_points(arms, rel)
    for k, (qa, share) in enumerate(starts):
        if on_start is not None:
            on_start(share, k + 1, len(starts) if every_split else 1)
        fit = _fit_from(arms, rel, T, f, qa, share, target, max_iterations)
        fitted.append(share)
        if best is None or fit.peak_acceleration < best.peak_acceleration:
            best = fit
        if best.peak_acceleration <= target * f or not every_split:
            break
    assert best is not None                   # _starting_points returned at least one
    return dataclasses.replace(best, shares_fitted=tuple(fitted))


def _fit_from(arms: DualArmParams, rel: np.ndarray, T: float, f: float, qa: np.ndarray,
              share: float, target: float, max_iterations: int) -> SeedSolution:
    """The fit (module docstring) from one starting point ``qa`` (A taking ``share``)."""
    from scipy.optimize import linprog

    n1 = rel.shape[0]
    qb, bad = _b_joints(arms, qa, rel)
    qb_start = np.repeat(qb[:1], n1, axis=0) if share == 1.0 else qb   # A alone: B still
    single = float(np.max(np.abs(np.hstack([_knot_accelerations(qa, T),
                                            _knot_accelerations(qb_start, T)]))))

    def peak(qa_: np.ndarray) -> tuple[float, np.ndarray, bool]:
        qb_, bad_ = _b_joints(arms, qa_, rel)
        acc = np.hstack([_knot_accelerations(qa_, T), _knot_accelerations(qb_, T)])
        return float(np.max(np.abs(acc))), qb_, bool(bad_.any())

    cur, qb, _ = peak(qa)
    M = _acceleration_operator(n1, T)
    nf = n1 - 2                               # knots 2..N are free (0, 1: the rest segment)
    if nf <= 0:
        return SeedSolution(qa, qb, cur, single, 0, share)
    Mf = M[:, 2:]                             # acc = M q; only the free columns vary
    rho = 0.5 * f * T * T * 10.0              # trust region on A's knot joints, rad
    h = 1e-7
    steps = 0
    history = [cur]
    for steps in range(1, max_iterations + 1):  # noqa: B007 (reported below)
        if cur <= target * f or rho < 1e-9:
            break
        if len(history) > 25 and history[-26] - cur < 1e-5 * f:
            break
        history.append(cur)
        # per-knot Jacobian of B's joints w.r.t. A's, (n1, 2, 2)
        G = np.empty((n1, 2, 2))
        for c in range(2):
            dq = qa.copy()
            dq[:, c] += h
            G[:, :, c] = (_b_joints(arms, dq, rel)[0] - qb) / h
        acc_a0 = M @ qa                       # (n1, 2)
        acc_b0 = M @ qb
        # variables: Δ_A (nf, 2) flattened knot-major, then t
        nv = 2 * nf + 1
        rows, rhs = [], []
        for j in range(2):                    # A's joint j: acc = acc_a0[:, j] + Mf Δ[:, j]
            A_ = np.zeros((n1, nv))
            A_[:, j:2 * nf:2] = Mf
            rows += [np.hstack([A_[:, :-1], -np.ones((n1, 1))]),
                     np.hstack([-A_[:, :-1], -np.ones((n1, 1))])]
            rhs += [-acc_a0[:, j], acc_a0[:, j]]
        for j in range(2):                    # B's joint j: Δqb_k = G_k Δqa_k
            A_ = np.zeros((n1, 2 * nf))
            for c in range(2):
                A_[:, c::2] = Mf * G[2:, j, c][None, :]
            rows += [np.hstack([A_, -np.ones((n1, 1))]), np.hstack([-A_, -np.ones((n1, 1))])]
            rhs += [-acc_b0[:, j], acc_b0[:, j]]
        c_obj = np.zeros(nv)
        c_obj[-1] = 1.0
        bounds = [(-rho, rho)] * (2 * nf) + [(0.0, None)]
        lp = linprog(c_obj, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs), bounds=bounds,
                     method="highs")
        if lp.status != 0:
            rho *= 0.5
            continue
        trial = qa.copy()
        trial[2:] += lp.x[:-1].reshape(nf, 2)
        new, qb_new, out_of_reach = peak(trial)
        if new < cur and not out_of_reach:
            qa, qb, cur = trial, qb_new, new
            rho *= 1.5
        else:
            rho *= 0.5
    return SeedSolution(qa, qb, cur, single, steps, share)
