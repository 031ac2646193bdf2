"""The two-stage planner's infeasibility certificate (planners/two_stage_certificate.py),
checked by independent computations: an LP over the knot (scipy) that finds no joint
accelerations within f reproducing the locus's relative second difference even with the
error bound as a box, and the error bound itself against sampled configurations and steps."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from planners import loci_library as ll
from planners.two_stage import TwoStageSpec, objective_knots
from planners.two_stage_certificate import global_jacobians, knot_certificate, tip_error_bound


def _cert(name: str):
    spec = TwoStageSpec(locus=ll.named()[name])
    _, rel, traj = objective_knots(spec)
    s = traj.knots(spec.T).s
    return spec, rel, knot_certificate(spec.arms, rel, spec.T, spec.f, np.r_[s[:1], s])


def test_rounded_star_certified_infeasible_and_an_lp_agrees():
    spec, rel, cert = _cert("rounded_star")
    assert cert is not None and cert.needed > cert.available
    i, T, f = cert.knot, spec.T, spec.f
    n_knots = rel.shape[0] - 1
    d2 = rel[i + 1] - 2 * rel[i] + rel[i - 1]
    fT2 = f * T * T
    delta = fT2 * (min(i, n_knots - i) + 1)
    w = fT2 * i * (i + 1) / 2
    err = sum(tip_error_bound(spec.arms.arm(r).l2, spec.arms.arm(r).l3, w, delta, fT2)
              for r in ("A", "B"))
    # LP: G^T u + e = d2, |u| <= fT2 per joint, e in a 64-gon circumscribing the disc
    # |e| <= err (so it holds the disc): infeasible means no knot-level decomposition
    # reaches d2 at this knot
    G = global_jacobians(spec.arms)
    th = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    A_ub = np.hstack([np.zeros((64, 4)), np.stack([np.cos(th), np.sin(th)], 1)])
    A_eq = np.hstack([G.T, np.eye(2)])

    def lp(scale: float) -> int:
        bounds = [(-fT2 * scale, fT2 * scale)] * 4 + [(None, None)] * 2
        return linprog(np.zeros(6), A_ub=A_ub, b_ub=np.full(64, err), A_eq=A_eq, b_eq=d2,
                       bounds=bounds, method="highs").status

    assert lp(1.0) == 2                                       # infeasible
    assert lp(1.3) == 0          # and a little more room is feasible: the bound is not vacuous

def test_tip_error_bound_holds_on_sampled_configurations():
    rng = np.random.default_rng(3)
    arms = TwoStageSpec().arms
    fT2, w, delta = 0.003, 0.1, 0.02
    for robot in ("A", "B"):
        arm = arms.arm(robot)
        q0 = np.array([arms.start_configuration()[f"{robot}.{j}"] for j in ("alpha", "beta")])
        J0 = arm.jacobian(*q0)
        bound = tip_error_bound(arm.l2, arm.l3, w, delta, fT2)
        worst = 0.0
        for _ in range(2000):
            q = q0 + rng.uniform(-w, w, 2)
            d0 = rng.uniform(-delta, delta, 2)
            u = rng.uniform(-fT2, fT2, 2)
            d1 = np.clip(d0 + u, -delta, delta)
            u = d1 - d0
            p = [np.array(arm.fk(*qq)) for qq in (q - d0, q, q + d1)]
            worst = max(worst, float(np.linalg.norm(p[2] - 2 * p[1] + p[0] - J0 @ u)))
        assert worst <= bound and worst > 0.1 * bound


def test_planned_loci_are_not_certified():
    for name in ("circle", "semicircle", "ellipse", "figure8", "pentagram"):
        assert _cert(name)[2] is None, name
