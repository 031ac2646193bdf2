"""The 8 mm figure-8 at the two-stage planner's default speed: is there a decomposition within f?

The two-stage planner gives up on it unproven (README, "Every planner on every locus"): its
initial-solution fit — the knot-level minimax problem itself, solved by sequential linear
programming (``planners.two_stage_seed``) — stops above f = 0.3 rad/s², and no knot is certified
infeasible. This bench measures the same problem with a second method, so that the README's
evidence is reproducible:

- the planner's own fit (SLP from A alone), its peak;
- SLSQP (scipy) on the epigraph form — minimise t subject to −t ≤ q̈ ≤ t for all four joints at
  every knot, A's knots 2..N the variables, B's by complementary motion and inverse kinematics
  (eqs 3.13–3.14, the planner's ``_b_joints``) — from ``--starts`` random starting points: A
  doing a random share of the motion (constant, or varying smoothly along the locus) plus a
  random smooth common motion of both tips; the converged peaks are printed as a histogram;
- the same problem cut after knot K (no stop at the end: a relaxation), which shows where on
  the figure-8 the limit binds;
- the largest speed factor on v_max^c and a_max^c at which the SLSQP optimum (from the
  planner's fit) is within f, by bisection.

Nothing here is a proof: the minimax problem is non-convex, and a global certificate would need
a bound over several knots at once (``planners/two_stage_certificate.py`` bounds one knot).

Run: ``python bench/bench_figure8_decomposition.py [--starts N] [--seed S]``. Every number is
computed in this run.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
from scipy.optimize import minimize

from models.errors import InfeasibleError
from planners.loci_library import figure8
from planners.two_stage import TwoStageSpec, objective_knots
from planners.two_stage_seed import (_acceleration_operator, _b_joints, _knot_accelerations,
                                     seed_solution)


class Decomposition:
    """The knot-level minimax problem of one request: ``peak(qa)`` and an SLSQP solve."""

    def __init__(self, factor: float = 1.0, last: int | None = None,
                 spec: TwoStageSpec | None = None) -> None:
        """``factor`` on v_max^c and a_max^c of ``spec`` (default: the 8 mm figure-8 at the
        default speed); ``last``: keep only knots 0..last and drop the stop at the end (a
        relaxation: its optimum is at most the whole problem's)."""
        base = spec if spec is not None else TwoStageSpec(locus=figure8(0.008))
        self.spec = dataclasses.replace(base, v_max=base.v_max * factor,
                                        a_max=base.a_max * factor)
        _, rel, _ = objective_knots(self.spec)
        self.rel = rel if last is None else rel[:last + 1]
        self.arms, self.T, self.f = self.spec.arms, self.spec.T, self.spec.f
        self.n1 = self.rel.shape[0]
        self.rows = self.n1 if last is None else self.n1 - 1   # the rows of q̈ kept
        self.Mf = _acceleration_operator(self.n1, self.T)[:self.rows, 2:]

    def accelerations(self, qa: np.ndarray) -> np.ndarray:
        """Knot-level q̈ of the four joints at the kept knots, (rows, 4), rad/s²."""
        qb, _ = _b_joints(self.arms, qa, self.rel)
        acc = np.hstack([_knot_accelerations(qa, self.T), _knot_accelerations(qb, self.T)])
        return acc[:self.rows]

    def peak(self, qa: np.ndarray) -> tuple[float, bool]:
        """Largest knot-level |q̈| of the four joints, rad/s², and whether B reaches every
        knot."""
        bad = _b_joints(self.arms, qa, self.rel)[1]
        return float(np.abs(self.accelerations(qa)).max()), not bool(bad.any())

    def _acc_and_jacobian(self, qa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qb, _ = _b_joints(self.arms, qa, self.rel)
        G = np.empty((self.n1, 2, 2))            # dq_B/dq_A per knot, by differences
        for c in range(2):
            dq = qa.copy()
            dq[:, c] += 1e-7
            G[:, :, c] = (_b_joints(self.arms, dq, self.rel)[0] - qb) / 1e-7
        acc = self.accelerations(qa)
        nf = self.n1 - 2
        J = np.zeros((self.rows, 4, 2 * nf))
        for j in range(2):
            J[:, j, j::2] = self.Mf
            for c in range(2):
                J[:, 2 + j, c::2] = self.Mf * G[None, 2:, j, c]
        return acc.ravel(), J.reshape(self.rows * 4, 2 * nf)

    def solve(self, qa0: np.ndarray, maxiter: int = 300) -> tuple[float, np.ndarray]:
        """SLSQP on the epigraph form from A's knots ``qa0`` (N+1, 2); (peak, A's knots)."""
        head = qa0[:2].copy()

        def knots(z: np.ndarray) -> np.ndarray:
            return np.vstack([head, z[:-1].reshape(-1, 2)])

        memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def ev(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in memo:
                memo.clear()
                memo[key] = self._acc_and_jacobian(knots(z))
            return memo[key]

        def cons(z: np.ndarray) -> np.ndarray:
            a = ev(z)[0]
            return np.concatenate([z[-1] - a, z[-1] + a])

        def cjac(z: np.ndarray) -> np.ndarray:
            J = ev(z)[1]
            one = np.ones((J.shape[0], 1))
            return np.vstack([np.hstack([-J, one]), np.hstack([J, one])])

        z0 = np.append(qa0[2:].ravel(), self.peak(qa0)[0])
        unit = np.zeros(z0.size)
        unit[-1] = 1.0
        r = minimize(lambda z: z[-1], z0, jac=lambda z: unit, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": cons, "jac": cjac}],
                     options={"maxiter": maxiter, "ftol": 1e-12})
        qa = knots(r.x)
        return self.peak(qa)[0], qa

    def random_start(self, rng: np.random.Generator) -> np.ndarray | None:
        """A taking a random share of the motion (constant or smoothly varying) plus a random
        smooth common motion of both tips; None if an arm cannot reach it."""
        u = np.linspace(0.0, 1.0, self.n1)
        share = np.full(self.n1, rng.uniform(0.0, 1.0))
        if rng.uniform() < 0.5:
            share += rng.uniform(-0.3, 0.3) * np.sin(math.pi * u * int(rng.integers(1, 4)))
        common = np.zeros((self.n1, 2))
        for k in (1, 2, 3):
            common += rng.uniform(-0.01, 0.01, 2)[None, :] * np.sin(math.pi * k * u)[:, None]
        common[:2] = 0.0                       # knots 0 and 1: at rest at the start
        P = np.asarray(self.arms.start) + share[:, None] * self.rel + common
        try:
            a, b = self.arms.ik_global("A", P[:, 0], P[:, 1])
        except InfeasibleError:                # out of A's reach: draw again
            return None
        qa = np.stack([np.asarray(a, float), np.asarray(b, float)], axis=1)
        return qa if self.peak(qa)[1] else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=24, help="random SLSQP starts (default 24)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    if a.starts < 1:
        ap.error(f"--starts must be at least 1, got {a.starts}")
    prob = Decomposition(1.0)
    f = prob.f
    t0 = time.perf_counter()
    seed = seed_solution(prob.arms, prob.rel, prob.T, f)
    print(f"figure-8 (two tangent 8 mm circles) at the default speed: {prob.n1} knots, "
          f"T = {prob.T:g} s, f = {f:g} rad/s²")
    print(f"  planner's initial-solution fit (SLP from A alone): {seed.peak_acceleration:.7f} "
          f"rad/s² ({seed.evaluations} LP steps, {time.perf_counter() - t0:.1f} s)")
    best, qa_best = prob.solve(seed.qa)
    print(f"  SLSQP from the planner's fit: {best:.7f} rad/s²")
    rng = np.random.default_rng(a.seed)
    peaks: list[float] = []
    t1 = time.perf_counter()
    while len(peaks) < a.starts:
        qa0 = prob.random_start(rng)
        if qa0 is None:
            continue
        p, qa = prob.solve(qa0)
        if prob.peak(qa)[1]:
            peaks.append(p)
            if p < best:
                best, qa_best = p, qa
    arr = np.array(peaks)
    print(f"  SLSQP from {a.starts} random starts ({time.perf_counter() - t1:.0f} s): best "
          f"{arr.min():.7f}, median {np.median(arr):.7f} rad/s²; below f: "
          f"{int(np.sum(arr <= f))}")
    edges = [arr.min() - 1e-9, arr.min() + 1e-5, 0.31, 0.32, 0.35, np.inf]
    counts = np.histogram(arr, bins=edges)[0]
    names = ["within 1e-5 of the best", "to 0.31", "0.31–0.32", "0.32–0.35", "above 0.35"]
    print("  converged peaks: " + ", ".join(f"{n} {c}" for n, c in zip(names, counts)))
    # where it binds: the first knots alone, without the stop at the end (a relaxation of the
    # whole problem), from the best solution's first knots
    pre = []
    for last in (12, 13, 14, 15, 16):
        part = Decomposition(1.0, last)
        pre.append((last, part.solve(qa_best[:last + 1])[0]))
    print("  the first knots alone (knots 0..K, no stop; at most the whole problem's optimum): "
          + ", ".join(f"K = {k}: {p:.5f}" for k, p in pre))
    lo, hi = 0.9, 1.0
    for _ in range(7):                          # the speed at which the optimum meets f
        mid = 0.5 * (lo + hi)
        pm = Decomposition(mid)
        s = seed_solution(pm.arms, pm.rel, pm.T, pm.f, target=0.5)
        if pm.solve(s.qa)[0] <= f:
            lo = mid
        else:
            hi = mid
    print(f"  largest speed factor whose SLSQP optimum is within f: {lo:.4f}–{hi:.4f} "
          f"(the planner plans at 0.98 and refuses at 1.0; no proof either way at 1.0)")


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
