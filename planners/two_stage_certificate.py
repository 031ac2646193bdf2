"""A certificate that no knot-level decomposition exists (two-stage planner, sec. 3.4).

The two-stage planner's knot model (``planners.two_stage``): knots t_i = i·T, both robots at
their start configuration q⁰ and at rest at knots 0 and 1, Euler knot velocities
v_i = (q_i+1 − q_i)/T, v_N = 0, and every joint's knot-level acceleration within f:
|q_i+1 − 2q_i + q_i−1| ≤ f·T² (A's are f·k with |k| ≤ 1, B's by the second difference). At
every knot P_A(q_A,i) − P_B(q_B,i) equals the objective rel_i.

Necessary condition checked here, at each knot i, for *any* decomposition in that model (any
grid, any ranking, any budget):

- speeds: |v_m| ≤ f·T·(m + 1) (from rest) and |v_m| ≤ f·T·(N − m) (to rest), so both
  per-knot steps d₀ = q_i − q_i−1 and d₁ = q_i+1 − q_i are at most δ = f·T²·(min(i, N−i) + 1)
  per joint;
- configurations: |q_i − q⁰| ≤ w = f·T²·i(i+1)/2 per joint;
- the second difference of a tip, P = l2·e(α) + l3·e(α+β), e(θ) = (sin θ, cos θ):
  Δ²P = J(q⁰)·u + E with u = d₁ − d₀ (|u_j| ≤ f·T²) and
  |E| ≤ l2·w·fT² + l3·2w·2fT²  (J's change over the box, |e'(θ) − e'(θ⁰)| ≤ |θ − θ⁰|)
      + l2·δ² + l3·(2δ)²        (Taylor remainders of both steps, |e''| = 1);
- so Δ²rel = J_A(q_A⁰)u_A − J_B(q_B⁰)u_B + E_A − E_B, and for every unit vector n
  n·Δ²rel ≤ f·T²·Σ_k |n·g_k| + |E_A| + |E_B| (g_k: the four Jacobian columns, B's negated).

A direction n where the left side exceeds the right proves that no knot-level decomposition
exists at that knot. The bound is rigorous but coarse (it holds the Jacobian at the start
configuration and widens with the box), so it proves only the early or sharp cases; finding
none proves nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.arm import DualArmParams


@dataclass(frozen=True)
class KnotCertificate:
    """Where the knot-level necessary condition fails.

    Attributes:
        knot: knot index i (plan time i·T). t: that time, s (the objective is the specified
            trajectory delayed by the rest segment T). s: arc length of the locus there, m.
        direction: unit vector n, (2,), along which the bound fails.
        needed: n·Δ²rel/T², the relative acceleration the locus needs along n, m/s².
        available: the most the two arms can give along n within f (f·T²·Σ|n·g| + the error
            bound, over T²), m/s².
        f: the joint acceleration limit, rad/s².
    """

    knot: int
    t: float
    s: float
    direction: np.ndarray
    needed: float
    available: float
    f: float

    def text(self) -> str:
        return (f"infeasible at this speed: at t = {self.t:.3g} s (s = {self.s:.4g} m) the locus "
                f"needs {self.needed:.3g} m/s² of relative acceleration along "
                f"({self.direction[0]:.3f}, {self.direction[1]:.3f}), the two arms can give at "
                f"most {self.available:.3g} m/s² there with every joint within f = {self.f:g} "
                f"rad/s² (a necessary condition for any knot-level decomposition, "
                f"planners/two_stage_certificate.py)")


def global_jacobians(arms: DualArmParams) -> np.ndarray:
    """Columns g_k of J_A(q_A⁰) and −J_B(q_B⁰) in the global frame, (4, 2), m/rad."""
    q0 = arms.start_configuration()
    cols = []
    for robot, sign in (("A", 1.0), ("B", -1.0)):
        J = arms.arm(robot).jacobian(q0[f"{robot}.alpha"], q0[f"{robot}.beta"])
        if robot == "B":
            J = J * np.array([[-1.0], [1.0]])     # eq. 3.1: B's x axis is mirrored
        cols += [sign * J[:, 0], sign * J[:, 1]]
    return np.array(cols)


def tip_error_bound(l2: float, l3: float, w: float, delta: float, fT2: float) -> float:
    """|Δ²P − J(q⁰)u| bound for one arm, m (module docstring): box half-width w rad, step
    bound delta rad, second-difference bound fT2 rad."""
    return l2 * w * fT2 + l3 * 2 * w * 2 * fT2 + l2 * delta**2 + l3 * (2 * delta) ** 2


def knot_certificate(arms: DualArmParams, rel: np.ndarray, T: float, f: float,
                     s: np.ndarray, directions: int = 3600) -> KnotCertificate | None:
    """The first knot where no knot-level decomposition can exist, or None if the bound
    proves nothing.

    Args:
        arms: the two robots. rel: objective at the knots, (N+1, 2) m (rest segment
        included). T: segment time, s. f: joint acceleration limit, rad/s².
        s: arc length at each knot, (N+1,) m. directions: unit vectors tried.
    """
    n_knots = rel.shape[0] - 1
    G = global_jacobians(arms)
    th = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    nvec = np.stack([np.cos(th), np.sin(th)], axis=1)
    fT2 = f * T * T
    support = fT2 * np.abs(nvec @ G.T).sum(axis=1)          # h_Z(n), (directions,)
    d2 = rel[2:] - 2 * rel[1:-1] + rel[:-2]                 # knots 1..N-1, m
    links = [(arms.arm(r).l2, arms.arm(r).l3) for r in ("A", "B")]
    for i in range(1, n_knots):
        delta = fT2 * (min(i, n_knots - i) + 1)
        w = fT2 * i * (i + 1) / 2
        err = sum(tip_error_bound(l2, l3, w, delta, fT2) for l2, l3 in links)
        gap = nvec @ d2[i - 1] - support - err
        j = int(np.argmax(gap))
        if gap[j] > 0:
            return KnotCertificate(knot=i, t=i * T, s=float(s[i]), direction=nvec[j],
                                   needed=float(nvec[j] @ d2[i - 1]) / T**2,
                                   available=float(support[j] + err) / T**2, f=f)
    return None
