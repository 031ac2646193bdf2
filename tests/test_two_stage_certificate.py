"""The two-stage planner's infeasibility certificate (planners/two_stage_certificate.py).

Checked against what it claims, by independent means:

- its inequality holds for sampled decompositions: three knots of both arms with every bound
  of the knot model, the relative second difference from forward kinematics (no identity of
  the module used), against the bound over a box containing the sample;
- its knot bounds (w, m̄, fT²) hold on the knots of real plans (the S, and the V, which
  backtracks);
- it never certifies a request that plans: every knot of loci the planner plans (the S, the V,
  the circle, the semicircle at the default speed; the ellipse and figure-8 slowed down) is
  left unproven;
- where it certifies (ellipse, pentagram, rounded star at the default speed), a local minimax
  fit of the three knots around the certified knot, from many starts within the same bounds,
  finds no decomposition within f there either.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

from models.arm import DualArmParams
from models.errors import InfeasibleError
from planners import loci_library as ll
from planners.locus import s_locus, v_locus
from planners.two_stage import TwoStageSpec, objective_knots, plan_two_stage
from planners.two_stage_certificate import KnotBounds, bound_at, certify_knot, knot_certificate

ARMS = DualArmParams()
Q0 = ARMS.start_configuration()
JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")


def _spec(name: str, factor: float = 1.0) -> TwoStageSpec:
    loc = {"S": s_locus(), "V": v_locus()}.get(name) or ll.named()[name]
    return TwoStageSpec(locus=loc, v_max=0.035 * factor, a_max=0.08 * factor)


def _tips(q: np.ndarray) -> np.ndarray:
    """P_A − P_B from forward kinematics, q (..., 4) rad → (..., 2) m."""
    xa, ya = ARMS.fk_global("A", q[..., 0], q[..., 1])
    xb, yb = ARMS.fk_global("B", q[..., 2], q[..., 3])
    return np.stack([xa - xb, ya - yb], -1)


def test_the_inequality_holds_on_sampled_decompositions():
    rng = np.random.default_rng(7)
    q0 = np.array([Q0[j] for j in JOINTS])
    th = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    n = np.stack([np.cos(th), np.sin(th)], 1)
    worst_ratio = 0.0
    for i, n_knots in ((3, 30), (9, 30), (15, 30), (27, 30)):
        b = KnotBounds.at(i, n_knots, 0.1, 0.3)
        d0max = b.fT2 * min(i - 1, n_knots - i + 1)
        d1max = b.fT2 * min(i, n_knots - i)
        for _ in range(300):
            # a box somewhere in the reachable configurations, a point in it
            half = rng.uniform(0.0, 0.05, 4)
            c = q0 + rng.uniform(-1, 1, 4) * max(b.w - 0.05, 0.0)
            q = c + rng.uniform(-1, 1, 4) * half
            d0 = rng.uniform(-d0max, d0max, 4)
            # the extreme second differences are the interesting ones
            u = rng.choice([-1.0, 1.0], 4) * b.fT2 * rng.uniform(0.8, 1.0, 4)
            d1 = np.clip(d0 + u, -d1max, d1max)
            p = _tips(np.stack([q - d0, q, q + d1]))
            d2 = p[2] - 2 * p[1] + p[0]
            bound = bound_at(ARMS, b, c[None], half[None], n)[0]
            assert np.all(n @ d2 <= bound), (i, c, half)
            worst_ratio = max(worst_ratio, float(np.max(n @ d2 / bound)))
    assert worst_ratio > 0.5          # and the bound is not vacuous


@pytest.mark.parametrize("name", ["S", "V"])
def test_the_knot_bounds_hold_on_real_plans(name):
    spec = _spec(name)
    res = plan_two_stage(spec)
    q, n_knots = res.knot_q, res.knot_q.shape[0] - 1
    q0 = np.array([Q0[j] for j in JOINTS])
    for i in range(1, n_knots):
        b = KnotBounds.at(i, n_knots, spec.T, spec.f)
        d0, d1 = q[i] - q[i - 1], q[i + 1] - q[i]
        assert np.all(np.abs(q[i] - q0) <= b.w + 1e-12)
        assert np.all(np.abs(0.5 * (d0 + d1)) <= b.m_bar + 1e-12)
        assert np.all(np.abs(d1 - d0) <= b.fT2 * (1 + 1e-9))


@pytest.mark.parametrize("name, factor", [("S", 1.0), ("V", 1.0), ("circle", 1.0),
                                          ("semicircle", 1.0), ("ellipse", 0.69),
                                          ("figure8", 0.88)])
def test_requests_that_plan_are_never_certified(name, factor):
    # the planner plans every one of these (tests/test_planners_on_loci.py), so a knot-level
    # decomposition exists and no knot may be certified
    spec = _spec(name, factor)
    _, rel, _ = objective_knots(spec)
    for i in range(1, rel.shape[0] - 1):
        proven, _, _ = certify_knot(spec.arms, rel, spec.T, spec.f, i, max_cells=20000)
        assert not proven, (name, i)


def _local_minimax(spec: TwoStageSpec, rel: np.ndarray, i: int, starts: int, seed: int) -> float:
    """Least peak |knot acceleration| of all four joints at knot i over A's three knots
    i−1, i, i+1 (B by inverse kinematics of P_A − rel), within the certificate's bounds,
    by Nelder–Mead from random starts, rad/s² (a second method, local)."""
    n_knots = rel.shape[0] - 1
    b = KnotBounds.at(i, n_knots, spec.T, spec.f)
    d0max, d1max = b.fT2 * min(i - 1, n_knots - i + 1), b.fT2 * min(i, n_knots - i)
    q0 = np.array([Q0[j] for j in JOINTS])
    rng = np.random.default_rng(seed)

    def peak(x: np.ndarray) -> float:
        qa = x.reshape(3, 2)
        xa, ya = ARMS.fk_global("A", qa[:, 0], qa[:, 1])
        try:
            a, bb = ARMS.ik_global("B", xa - rel[i - 1:i + 2, 0], ya - rel[i - 1:i + 2, 1],
                                   check_limits=False)
        except InfeasibleError:                # out of B's reach: not a decomposition
            return 1e3
        q = np.hstack([qa, np.stack([a, bb], 1)])
        over = (np.sum(np.maximum(0, np.abs(q[1] - q0) - b.w))
                + np.sum(np.maximum(0, np.abs(q[1] - q[0]) - d0max))
                + np.sum(np.maximum(0, np.abs(q[2] - q[1]) - d1max)))
        return float(np.max(np.abs(q[2] - 2 * q[1] + q[0]))) / spec.T**2 + 1e3 * over

    best = np.inf
    for _ in range(starts):
        c = q0[:2] + rng.uniform(-b.w, b.w, 2)
        d = rng.uniform(-min(d0max, d1max), min(d0max, d1max), 2)
        r = minimize(peak, np.concatenate([c - d, c, c + d]), method="Nelder-Mead",
                     options={"maxiter": 3000, "xatol": 1e-10, "fatol": 1e-10})
        best = min(best, float(r.fun))
    return best


@pytest.mark.parametrize("name", ["ellipse", "pentagram", "rounded_star"])
def test_certified_at_the_default_speed_and_a_local_fit_agrees(name):
    spec = _spec(name)
    _, rel, traj = objective_knots(spec)
    s = traj.knots(spec.T).s
    cert = knot_certificate(spec.arms, rel, spec.T, spec.f, np.r_[s[:1], s])
    assert cert is not None
    assert cert.shortfall > 1.0 and cert.cells >= 1
    assert cert.needed == pytest.approx(
        np.linalg.norm(rel[cert.knot + 1] - 2 * rel[cert.knot] + rel[cert.knot - 1]) / spec.T**2)
    assert _local_minimax(spec, rel, cert.knot, starts=12, seed=1) > spec.f
    # the certificate is about this speed: slowed down to the factor the planner suggests,
    # the same knot is no longer certified
    slow = dataclasses.replace(spec, v_max=spec.v_max * 0.45, a_max=spec.a_max * 0.45)
    _, rel_slow, _ = objective_knots(slow)
    assert not any(certify_knot(slow.arms, rel_slow, slow.T, slow.f, i, max_cells=5000)[0]
                   for i in range(1, rel_slow.shape[0] - 1))


def _grid_reaches(point: np.ndarray, n: int = 120) -> bool:
    """Whether some B configuration on an n x n grid of its ranges and some A configuration
    within its ranges (either elbow) give P_A − P_B = point (relative to the start), by IK."""
    a_arm, b_arm = ARMS.a, ARMS.b
    al, be = np.meshgrid(np.linspace(*b_arm.alpha_range, n), np.linspace(*b_arm.beta_range, n))
    xb, yb = ARMS.fk_global("B", al.ravel(), be.ravel())
    x, y = ARMS.to_local("A", xb + point[0], yb + point[1])
    c = (x * x + y * y - a_arm.l2**2 - a_arm.l3**2) / (2 * a_arm.l2 * a_arm.l3)
    for elbow in (1, -1):
        beta = elbow * np.arccos(np.clip(c, -1, 1))
        alpha = np.arctan2(x, y) - np.arctan2(a_arm.l3 * np.sin(beta),
                                              a_arm.l2 + a_arm.l3 * np.cos(beta))
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        ok = ((np.abs(c) <= 1.0) & (alpha >= a_arm.alpha_range[0])
              & (alpha <= a_arm.alpha_range[1]) & (beta >= a_arm.beta_range[0])
              & (beta <= a_arm.beta_range[1]))
        if ok.any():
            return True
    return False


def test_a_locus_out_of_both_arms_reach_is_refused_as_such_and_a_grid_agrees():
    # a 60 cm circle: the pair cannot put P_A − P_B on it at its far side, at any speed
    spec = TwoStageSpec(locus=ll.circle(0.6))
    with pytest.raises(InfeasibleError, match=r"out of the two arms' reach: at s = [\d.]+ m "
                                              r".*at any speed\): shorten or move the locus"):
        plan_two_stage(spec)
    _, rel, traj = objective_knots(spec)
    s = traj.knots(spec.T).s
    from planners.two_stage_certificate import reach_certificate
    cert = reach_certificate(ARMS, rel, spec.T, np.r_[s[:1], s])
    assert cert is not None
    # independent: on a 120 x 120 grid of B's joint ranges, A cannot reach P_B + point within
    # its ranges on either elbow branch (and the same grid finds the start point reachable)
    assert not _grid_reaches(cert.point)
    assert _grid_reaches(np.zeros(2))
    # and the slowed-down request is refused the same way (speed does not cure it)
    slow = dataclasses.replace(spec, v_max=spec.v_max / 4, a_max=spec.a_max / 4)
    with pytest.raises(InfeasibleError, match="out of the two arms' reach"):
        plan_two_stage(slow)
