"""A certificate that no knot-level decomposition exists (two-stage planner, sec. 3.4).

The two-stage planner's knot model (``planners.two_stage``): knots t_i = i·T, both robots at
their start configuration q⁰ and at rest at knots 0 and 1, Euler knot velocities
v_i = (q_i+1 − q_i)/T, v_N = 0, every joint within its range, and every joint's knot-level
acceleration within f: |q_i+1 − 2q_i + q_i−1| ≤ f·T². At every knot
P_A(q_A,i) − P_B(q_B,i) equals the objective rel_i.

What any decomposition in that model (any grid, any ranking, any budget) must satisfy at a
knot i, 1 ≤ i ≤ N − 1, for each of the four joints:

- speeds: v_0 = 0 and |v_j − v_j−1| ≤ f·T give |v_j| ≤ f·T·j; v_N = 0 gives
  |v_j| ≤ f·T·(N − j). So the incoming step d₀ = q_i − q_i−1 = v_i−1·T is at most
  f·T²·min(i − 1, N − i + 1), the outgoing d₁ = v_i·T at most f·T²·min(i, N − i), and the
  mean step m = (d₀ + d₁)/2 at most m̄, their mean;
- configuration: |q_i − q⁰| ≤ Σ_{j<i} |v_j|·T ≤ w = f·T²·i(i − 1)/2, within the joint range;
- second difference u = d₁ − d₀, |u| ≤ f·T².

The tip of a 2-link arm is a sum of links l·ê(θ) (θ = α for l2, α + β for l3; ê the link's
global direction, B's mirrored by eq. 3.1). With a link's mean step μ and second difference
ν (μ = m_α, ν = u_α for l2; μ = m_α + m_β, ν = u_α + u_β for l3) its second difference is
exactly, by the sum-to-product identity,

    Δ²(l·ê) = l·[2 cos μ · ê(θ + ν/2) − 2 ê(θ)]
            = l·ν·ê'(θ) − l·4 sin²(μ/2)·ê(θ) + l·ε,   |ε| ≤ μ²|ν|/2 + ν²/4,

a tangential part (summed over the links: J(q)·u, eq. 3.12 differentiated), a centripetal
part along the link (toward its joint) and a remainder. For P_A − P_B = rel at all three
knots, Δ²rel = Δ²P_A − Δ²P_B, so for every unit vector n

    n·Δ²rel ≤ f·T²·Σ_k |n·g_k(q)|                          (g_k: the four Jacobian columns)
              + Σ_A-links l·μ̄²·max(0, −n·ê(θ)) + Σ_B-links l·μ̄²·max(0, n·ê(θ))
              + Σ_links l·(μ̄²ν̄/2 + ν̄²/4)                 (μ̄ = m̄ or 2m̄, ν̄ = fT² or 2fT²).

The certificate proves, by branch and bound over both robots' configurations at the knot
(a box of four joint angles), that no configuration satisfies it: a box is discarded when
P_A − P_B = rel_i is impossible in it (|P_A(c_A) − P_B(c_B) − rel_i| > the tips' Lipschitz
bound (l2 + l3)·r_α + l3·r_β each), or when for some n the right side's bound over the box
(the Jacobian columns widened by their Lipschitz bounds, (l2 + l3)·r_α + l3·r_β for g_α and
l3·(r_α + r_β) for g_β; each link direction by the angle's half-width) is below the left;
otherwise it is halved along its widest joint. When every box is discarded, no knot-level
decomposition exists at that knot, hence none at all: the request is infeasible. When boxes
are left after ``max_cells``, or one gets narrower than 1e-6 rad, it proves nothing.

This is a relaxation (it keeps one knot's second difference and its closure only), so it
proves the sharp cases (a corner, a tight curve at speed) and is silent on the marginal
ones; :func:`bound_at` states the inequality for one configuration, so tests can check it
against sampled decompositions (``tests/test_two_stage_certificate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from models.arm import ArmParams, DualArmParams

#: the boxes are split until this half-width, rad; a box still undecided there proves nothing
_MIN_HALF_WIDTH = 1e-6
#: m: forward kinematics' rounding, so that a box of zero width (knot 1, at q⁰) is not
#: discarded for P_A − P_B = rel_i holding only to 1e-17 m
_CLOSURE_ROUNDING = 1e-9
#: relative slack on the certified inequality (floating-point rounding of sums of ~1e-3 m)
_SLACK = 1e-9


@dataclass(frozen=True)
class KnotCertificate:
    """Where the knot-level necessary condition fails.

    Attributes:
        knot: knot index i (plan time i·T). t: that time, s (the objective is the specified
            trajectory delayed by the rest segment T). s: arc length of the locus there, m.
        needed: |Δ²rel_i|/T², the relative acceleration the locus needs at the knot, m/s².
        shortfall: over every configuration box, the least ratio of what the locus needs
            along the box's chosen direction to the most the arms can give along it (> 1).
        cells: configuration boxes examined by the branch and bound.
        box_half_width: w, how far each joint can be from its start by then, rad.
        step_bound: m̄/T, the largest mean knot velocity a joint can have there, rad/s.
        f: the joint acceleration limit, rad/s².
        whole_ranges: the box was every joint's whole range (``w`` no bound at all).
    """

    knot: int
    t: float
    s: float
    needed: float
    shortfall: float
    cells: int
    box_half_width: float
    step_bound: float
    f: float
    whole_ranges: bool = False

    @property
    def out_of_reach(self) -> bool:
        """Whether it proves the locus point unreachable at any speed: closure alone failed
        and the box was the joints' whole ranges (``w`` at least every range's width)."""
        return not np.isfinite(self.shortfall) and self.whole_ranges

    def text(self) -> str:
        if self.out_of_reach:
            return (f"out of the two arms' reach: at s = {self.s:.4g} m (t = {self.t:.3g} s) "
                    f"no configurations of the two arms within their joint ranges put P_A − "
                    f"P_B on the locus (proven over {self.cells} configuration boxes by "
                    f"planners/two_stage_certificate.py, at any speed): shorten or move the "
                    f"locus, or check its units")
        if not np.isfinite(self.shortfall):
            return (f"infeasible at this speed: at t = {self.t:.3g} s (s = {self.s:.4g} m) no "
                    f"configuration the two arms can reach by then from rest with every joint "
                    f"within f = {self.f:g} rad/s² (each joint within "
                    f"{self.box_half_width:.3g} rad of its start and its range) puts P_A − P_B "
                    f"on the locus (proven over {self.cells} configuration boxes by "
                    f"planners/two_stage_certificate.py)")
        return (f"infeasible at this speed: at t = {self.t:.3g} s (s = {self.s:.4g} m) the locus "
                f"needs {self.needed:.3g} m/s² of relative acceleration, and no "
                f"configuration the two arms can have by then (each joint within "
                f"{self.box_half_width:.3g} rad of its start and its range, at most "
                f"{self.step_bound:.3g} rad/s) gives it with every joint within "
                f"f = {self.f:g} rad/s² (a necessary condition for any knot-level "
                f"decomposition, proven over {self.cells} configuration boxes by "
                f"planners/two_stage_certificate.py)")


@dataclass(frozen=True)
class KnotBounds:
    """The model's bounds at knot i (module docstring), per joint: w, m̄ (rad), fT² (rad)."""

    w: float
    m_bar: float
    fT2: float

    @staticmethod
    def at(i: int, n_knots: int, T: float, f: float) -> "KnotBounds":
        fT2 = f * T * T
        d0 = fT2 * min(i - 1, n_knots - i + 1)
        d1 = fT2 * min(i, n_knots - i)
        return KnotBounds(w=fT2 * i * (i - 1) / 2, m_bar=0.5 * (d0 + d1), fT2=fT2)


def _links(theta: np.ndarray, mirrored: bool) -> tuple[np.ndarray, np.ndarray]:
    """A link's global direction ê(θ) and ê'(θ), (..., 2); B's x axis is mirrored (eq. 3.1)."""
    sx = -1.0 if mirrored else 1.0
    return (np.stack([sx * np.sin(theta), np.cos(theta)], -1),
            np.stack([sx * np.cos(theta), -np.sin(theta)], -1))


def remainder_bound(arms: DualArmParams, b: KnotBounds) -> float:
    """Σ over both arms' links of l·(μ̄²ν̄/2 + ν̄²/4), m (module docstring)."""
    out = 0.0
    for arm in (arms.a, arms.b):
        for length, mu, nu in ((arm.l2, b.m_bar, b.fT2), (arm.l3, 2 * b.m_bar, 2 * b.fT2)):
            out += length * (mu * mu * nu / 2 + nu * nu / 4)
    return out


def bound_at(arms: DualArmParams, b: KnotBounds, c: np.ndarray, r: np.ndarray,
             n: np.ndarray) -> np.ndarray:
    """The most n·Δ²rel can be over configuration boxes, m (module docstring's inequality).

    Args:
        c, r: box centres and half-widths, (K, 4) rad (A.alpha, A.beta, B.alpha, B.beta).
        n: unit directions, (D, 2).
    Returns:
        (K, D): f·T²·Σ|n·g_k| widened + the centripetal bound + the remainder, m.
    """
    tang = np.zeros((c.shape[0], n.shape[0]))
    cent = np.zeros_like(tang)
    for k, (arm, sign) in enumerate(((arms.a, -1.0), (arms.b, 1.0))):
        a, bb, ra, rb = c[:, 2 * k], c[:, 2 * k + 1], r[:, 2 * k, None], r[:, 2 * k + 1, None]
        e2, de2 = _links(a, k == 1)
        e3, de3 = _links(a + bb, k == 1)
        g_alpha, g_beta = arm.l2 * de2 + arm.l3 * de3, arm.l3 * de3
        tang += (np.abs(g_alpha @ n.T) + (arm.l2 + arm.l3) * ra + arm.l3 * rb
                 + np.abs(g_beta @ n.T) + arm.l3 * (ra + rb))
        # A's centripetal part enters Δ²rel as −C_A, B's as +C_B
        cent += (arm.l2 * b.m_bar ** 2 * np.maximum(0.0, sign * (e2 @ n.T) + ra)
                 + arm.l3 * (2 * b.m_bar) ** 2 * np.maximum(0.0, sign * (e3 @ n.T) + ra + rb))
    return b.fT2 * tang + cent + remainder_bound(arms, b)


def _tip(arm: ArmParams, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([arm.l2 * np.sin(a) + arm.l3 * np.sin(a + b),
                     arm.l2 * np.cos(a) + arm.l3 * np.cos(a + b)], 1)


def _closure_possible(arms: DualArmParams, c: np.ndarray, r: np.ndarray,
                      rel_i: np.ndarray) -> np.ndarray:
    """Boxes where P_A − P_B = rel_i may hold (the tips' Lipschitz bound), (K,) bool."""
    pa = _tip(arms.a, c[:, 0], c[:, 1])
    pb = _tip(arms.b, c[:, 2], c[:, 3])
    pb[:, 0] = arms.x_bo - pb[:, 0]
    slack = ((arms.a.l2 + arms.a.l3) * r[:, 0] + arms.a.l3 * r[:, 1]
             + (arms.b.l2 + arms.b.l3) * r[:, 2] + arms.b.l3 * r[:, 3])
    return np.linalg.norm(pa - pb - rel_i, axis=1) <= slack + _CLOSURE_ROUNDING


def _halve(c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each box (centres ``c``, half-widths ``r``, (K, 4) rad) cut in two along its widest
    joint, (2K, 4) each."""
    k = np.argmax(r, axis=1)
    rows = np.arange(r.shape[0])
    r = r.copy()
    r[rows, k] /= 2
    off = np.zeros_like(r)
    off[rows, k] = r[rows, k]
    return np.vstack([c - off, c + off]), np.vstack([r, r])


def _range_box(arms: DualArmParams, q0: dict[str, float] | None, w: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """The box of both arms' joints within ``w`` of ``q0`` (None: anywhere) and their ranges,
    as a centre and half-widths, (1, 4) rad each."""
    lo, hi = [], []
    for robot in ("A", "B"):
        arm = arms.arm(robot)
        for j, rng in (("alpha", arm.alpha_range), ("beta", arm.beta_range)):
            lo.append(rng[0] if q0 is None else max(q0[f"{robot}.{j}"] - w, rng[0]))
            hi.append(rng[1] if q0 is None else min(q0[f"{robot}.{j}"] + w, rng[1]))
    return (np.array([[(x + y) / 2 for x, y in zip(lo, hi)]]),
            np.array([[(y - x) / 2 for x, y in zip(lo, hi)]]))


#: a discard test of :func:`_branch_and_bound`: boxes (centres, half-widths, (K, 4) rad) →
#: which of them it rules out, (K,) bool
Discard = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _branch_and_bound(arms: DualArmParams, c: np.ndarray, r: np.ndarray, rel_i: np.ndarray,
                      discard: Discard | None, max_cells: int) -> tuple[bool, int]:
    """Split the boxes until every one is ruled out — by closure (P_A − P_B = ``rel_i``
    impossible in it) or by ``discard`` — (True), or until ``max_cells`` boxes were examined or
    one is narrower than :data:`_MIN_HALF_WIDTH` (False); with the boxes examined."""
    examined = 0
    while c.shape[0]:
        examined += c.shape[0]
        if examined > max_cells:
            return False, examined
        keep = _closure_possible(arms, c, r, rel_i)
        c, r = c[keep], r[keep]
        if c.shape[0] and discard is not None:
            keep = ~discard(c, r)
            c, r = c[keep], r[keep]
        if not c.shape[0]:
            break
        if r.max(axis=1).min() < _MIN_HALF_WIDTH:
            return False, examined
        c, r = _halve(c, r)
    return True, examined


def certify_knot(arms: DualArmParams, rel: np.ndarray, T: float, f: float, i: int,
                 max_cells: int = 20000, directions: int = 72
                 ) -> tuple[bool, int, float]:
    """Branch and bound at knot i (module docstring).

    Args:
        rel: objective at the knots, (N+1, 2) m (rest segment included). T: segment time, s.
        f: joint acceleration limit, rad/s². i: the knot, 1 ≤ i ≤ N − 1.
        max_cells: most boxes examined before giving up. directions: unit vectors tried.
    Returns:
        (proven, boxes examined, least need/bound ratio over the discarded-by-bound boxes).
    """
    n_knots = rel.shape[0] - 1
    b = KnotBounds.at(i, n_knots, T, f)
    d2 = rel[i + 1] - 2 * rel[i] + rel[i - 1]
    th = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    n = np.stack([np.cos(th), np.sin(th)], axis=1)
    need = n @ d2                                              # (D,)
    ratio = [np.inf]

    def beyond_the_bound(c: np.ndarray, r: np.ndarray) -> np.ndarray:
        bound = bound_at(arms, b, c, r, n)
        margin = need[None, :] - bound * (1 + _SLACK)
        done = margin.max(axis=1) > 0
        if done.any():
            best = np.argmax(margin[done], axis=1)
            ratio[0] = min(ratio[0], float(np.min(need[best] / bound[done][np.arange(best.size),
                                                                            best])))
        return done

    c, r = _range_box(arms, arms.start_configuration(), b.w)
    proven, examined = _branch_and_bound(arms, c, r, rel[i], beyond_the_bound, max_cells)
    return proven, examined, ratio[0]


def knot_certificate(arms: DualArmParams, rel: np.ndarray, T: float, f: float,
                     s: np.ndarray, knots: int = 6, max_cells: int = 20000
                     ) -> KnotCertificate | None:
    """The first knot (of the ``knots`` with the largest relative acceleration) where no
    knot-level decomposition can exist, or None if the bound proves nothing there.

    Args:
        arms: the two robots. rel: objective at the knots, (N+1, 2) m (rest segment
        included). T: segment time, s. f: joint acceleration limit, rad/s².
        s: arc length at each knot, (N+1,) m. knots: how many knots to try, sharpest first.
        max_cells: boxes per knot before that knot is given up.
    """
    n_knots = rel.shape[0] - 1
    if n_knots < 2:
        return None
    d2 = np.linalg.norm(np.diff(rel, n=2, axis=0), axis=1)     # knots 1..N-1
    for i in (np.argsort(-d2, kind="stable")[:knots] + 1).tolist():
        proven, cells, ratio = certify_knot(arms, rel, T, f, i, max_cells=max_cells)
        if proven:
            b = KnotBounds.at(i, n_knots, T, f)
            widths = [hi - lo for arm in (arms.a, arms.b)
                      for lo, hi in (arm.alpha_range, arm.beta_range)]
            return KnotCertificate(knot=i, t=i * T, s=float(s[i]), needed=float(d2[i - 1]) / T**2,
                                   shortfall=ratio, cells=cells, box_half_width=b.w,
                                   step_bound=b.m_bar / T, f=f, whole_ranges=b.w >= max(widths))
    return None


@dataclass(frozen=True)
class ReachCertificate:
    """Where the locus leaves the two arms' joint workspace, whatever the speed.

    Attributes:
        knot, t, s: the knot, its time (s) and the locus's arc length there (m).
        point: the relative point P_A − P_B the locus asks there (relative to the start), m.
        cells: configuration boxes examined.
    """

    knot: int
    t: float
    s: float
    point: np.ndarray
    cells: int

    def text(self) -> str:
        return (f"out of the two arms' reach: at s = {self.s:.4g} m (t = {self.t:.3g} s) the "
                f"locus asks P_A − P_B = ({self.point[0]:.4g}, {self.point[1]:.4g}) m from the "
                f"start, and no configurations of the two arms within their joint ranges give "
                f"it (proven over {self.cells} configuration boxes by "
                f"planners/two_stage_certificate.py, at any speed): shorten or move the locus, "
                f"or check its units")


def certify_out_of_reach(arms: DualArmParams, rel_i: np.ndarray, max_cells: int = 20000
                         ) -> tuple[bool, int]:
    """Branch and bound on closure alone over both arms' whole joint ranges: True when no
    configuration pair gives P_A − P_B = ``rel_i`` (m, relative to the start); with the boxes
    examined."""
    c, r = _range_box(arms, None, 0.0)
    return _branch_and_bound(arms, c, r, rel_i, None, max_cells)


def reach_certificate(arms: DualArmParams, rel: np.ndarray, T: float, s: np.ndarray,
                      knots: int = 4, max_cells: int = 20000) -> ReachCertificate | None:
    """The first of the ``knots`` knots farthest from the start whose relative point no
    configuration within the joint ranges gives, or None if none is proven out of reach."""
    dist = np.linalg.norm(rel, axis=1)
    for i in np.argsort(-dist, kind="stable")[:knots].tolist():
        proven, cells = certify_out_of_reach(arms, rel[i], max_cells)
        if proven:
            return ReachCertificate(knot=i, t=i * T, s=float(s[i]), point=rel[i].copy(),
                                    cells=cells)
    return None
