"""models/arm.py: kinematics against identities, finite differences and the rig's start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.arm import DualArmParams, performer_mk2, performer_mk3
from models.errors import InfeasibleError, ParameterError

MK2 = performer_mk2()
MK3 = performer_mk3()
RIG = DualArmParams()


def test_fk_matches_eq_3_12_by_hand():
    x, y = MK2.fk(0.0, 0.0)
    assert (float(x), float(y)) == pytest.approx((0.0, 0.5))
    x, y = MK2.fk(math.pi / 2, -math.pi / 2)   # link 2 along +x, link 3 along +y
    assert (float(x), float(y)) == pytest.approx((0.27, 0.23))


@pytest.mark.parametrize("arm", [MK2, MK3], ids=["MK2", "MK3"])
@pytest.mark.parametrize("elbow", [1, -1])
def test_ik_inverts_fk_vectorised(arm, elbow):
    rng = np.random.default_rng(1)
    a = rng.uniform(-1.4, 1.4, 500)
    b = elbow * rng.uniform(0.05, 2.5, 500)
    x, y = arm.fk(a, b)
    a2, b2 = arm.ik(x, y, elbow=elbow)
    np.testing.assert_allclose(a2, a, atol=1e-9)
    np.testing.assert_allclose(b2, b, atol=1e-9)
    x2, y2 = arm.fk(a2, b2)
    np.testing.assert_allclose(np.hypot(x2 - x, y2 - y), 0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-2.5, 2.5))
def test_jacobian_matches_finite_differences(a, b):
    h = 1e-6
    j = MK3.jacobian(a, b)
    for col, (da, db) in enumerate(((h, 0), (0, h))):
        xp, yp = MK3.fk(a + da, b + db)
        xm, ym = MK3.fk(a - da, b - db)
        np.testing.assert_allclose(j[:, col], [(xp - xm) / (2 * h), (yp - ym) / (2 * h)],
                                   atol=1e-8)
    assert np.linalg.det(j) == pytest.approx(-MK3.l2 * MK3.l3 * math.sin(b), abs=1e-12)


def test_out_of_reach_names_robot_point_and_reason():
    with pytest.raises(InfeasibleError, match=r"robot A .*\(0\.6, 0\.1\).*reach"):
        MK2.ik(0.6, 0.1)
    with pytest.raises(InfeasibleError, match=r"robot B .*nearer the base"):
        MK3.ik(0.01, 0.0)
    with pytest.raises(InfeasibleError, match=r"sample 2"):
        MK2.ik([0.3, 0.3, 0.9], [0.2, 0.2, 0.2])


def test_singularity_is_an_error_not_nan():
    with pytest.raises(InfeasibleError, match="singularity"):
        MK2.ik(0.0, 0.5)          # arm stretched straight up: β = 0
    with pytest.raises(InfeasibleError, match="singularity"):
        MK2.ik(0.0, 0.04)         # folded: β = π (|l2 − l3| = 0.04)


def test_joint_limits_are_checked():
    with pytest.raises(InfeasibleError, match="alpha .* outside its limits"):
        MK2.ik(-0.3, -0.2)        # needs α well below -π/2 on the β > 0 branch
    with pytest.raises(ParameterError, match="elbow"):
        MK2.ik(0.3, 0.2, elbow=0)
    with pytest.raises(ParameterError, match="finite"):
        MK2.ik(float("nan"), 0.2)


def test_bad_parameters_are_named():
    with pytest.raises(ParameterError, match=r"A\.l2 must be > 0 m, got -1"):
        performer_mk2(l2=-1)
    with pytest.raises(ParameterError, match="a_max"):
        performer_mk2(a_max=0)
    with pytest.raises(InfeasibleError):
        DualArmParams(start=(0.3, 0.9))


def test_frames_round_trip_and_b_is_mirrored():
    X = np.array([0.1, 0.3, 0.45])
    Y = np.array([0.2, 0.25, 0.1])
    for robot in "AB":
        x, y = RIG.to_local(robot, X, Y)
        X2, Y2 = RIG.to_global(robot, x, y)
        np.testing.assert_allclose(X2, X)
        np.testing.assert_allclose(Y2, Y)
    xb, yb = RIG.to_local("B", 0.6, 0.3)
    assert (float(xb), float(yb)) == (0.0, 0.3)
    assert float(RIG.to_global("B", 0.1, 0.0)[0]) == pytest.approx(0.5)   # x^B points to A


def test_start_configuration_puts_both_tips_at_start():
    q = RIG.start_configuration()
    for robot in "AB":
        X, Y = RIG.fk_global(robot, q[f"{robot}.alpha"], q[f"{robot}.beta"])
        assert (float(X), float(Y)) == pytest.approx((0.30, 0.20), abs=1e-12)
        assert q[f"{robot}.beta"] > 0
    rx, ry = RIG.relative((q["A.alpha"], q["A.beta"]), (q["B.alpha"], q["B.beta"]))
    assert abs(float(rx)) < 1e-12 and abs(float(ry)) < 1e-12
    assert RIG.a.home == pytest.approx((0.30, 0.20))
    assert RIG.b.home == pytest.approx((0.30, 0.20))


def test_mass_matrix_is_kinetic_energy_hessian():
    # Independent check: kinetic energy of the rods + tip computed by sampling points on them.
    a, b = 0.4, 1.1
    qd = np.array([0.7, -0.3])
    m = MK2.mass_matrix(a, b, armature=False)
    s = (np.arange(2000) + 0.5) / 2000
    e = 0.0
    for length, mass, base_fn in ((MK2.l2, MK2.m2, None), (MK2.l3, MK2.m3, "l3")):
        pts_s = s * length
        if base_fn is None:
            pa = np.array([np.cos(a), -np.sin(a)])  # d(tip of rod at dist r)/dα = r·(cos α, −sin α)
            vel = np.outer(pts_s, pa) * qd[0]
        else:
            j1 = MK2.l2 * np.array([np.cos(a), -np.sin(a)])
            d = np.array([np.cos(a + b), -np.sin(a + b)])
            vel = (j1[None, :] + np.outer(pts_s, d)) * qd[0] + np.outer(pts_s, d) * qd[1]
        e += 0.5 * mass / len(s) * np.sum(vel ** 2)
    vt = MK2.jacobian(a, b) @ qd
    e += 0.5 * MK2.m_tip * vt @ vt
    assert 0.5 * qd @ m @ qd == pytest.approx(e, rel=1e-5)


def test_servo_gains_follow_effective_inertia():
    j = MK3.effective_inertia
    assert j[0] > MK3.armature[0] > 0
    assert MK3.armature == pytest.approx((2.5e-5 * 160 ** 2,) * 2)
    assert MK3.servo_kp == pytest.approx((j[0] * 2250, j[1] * 2250))
    assert MK3.servo_kv == pytest.approx((j[0] * 150, j[1] * 150))
    assert MK3.force_limit == pytest.approx((1.5 * j[0] * 0.3, 1.5 * j[1] * 0.3))
    assert MK3.counts_per_rad[0] == pytest.approx(8192 * 160 / (2 * math.pi))


def test_scalar_ik_equals_vector_ik_and_raises_the_same():
    rng = np.random.default_rng(5)
    for _ in range(100):
        a, b = rng.uniform(-1.4, 1.4), rng.uniform(0.05, 2.5)
        x, y = MK3.fk(a, b)
        for elbow in (1, -1):
            va, vb = MK3.ik(x, y, elbow=elbow, check_limits=False)
            sa, sb = MK3.ik1(float(x), float(y), elbow=elbow)
            assert (sa, sb) == pytest.approx((float(va), float(vb)), abs=1e-12)
    with pytest.raises(InfeasibleError, match="robot B .*reach"):
        MK3.ik1(0.6, 0.0)
    with pytest.raises(InfeasibleError, match="singularity"):
        MK3.ik1(*(float(v) for v in MK3.fk(0.3, 1e-8)))


def test_path_derivatives_match_finite_differences_of_ik():
    # tip path: a circle of radius 0.02 m around (0.3, 0.2), parameter s = arc length
    r, c = 0.02, np.array([0.3, 0.2])
    s = np.linspace(0.0, 0.1, 41)
    h = 1e-5

    def p(s):
        return c + r * np.stack([np.cos(s / r), np.sin(s / r)], axis=-1)
    dp = np.stack([-np.sin(s / r), np.cos(s / r)], axis=-1)
    ddp = -np.stack([np.cos(s / r), np.sin(s / r)], axis=-1) / r
    q = np.stack(MK2.ik(*p(s).T), axis=-1)
    qp = np.stack(MK2.ik(*p(s + h).T), axis=-1)
    qm = np.stack(MK2.ik(*p(s - h).T), axis=-1)
    dq, ddq = MK2.path_derivatives(q[:, 0], q[:, 1], dp, ddp)
    np.testing.assert_allclose(dq, (qp - qm) / (2 * h), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ddq, (qp - 2 * q + qm) / h ** 2, rtol=1e-4, atol=1e-2)
