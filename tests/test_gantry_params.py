"""GantryParams / DualGantryParams: frames, servo figures and validation messages."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.errors import ParameterError
from models.gantry import DualGantryParams, GantryParams, gantry_b


def test_frames_are_inverse_and_b_is_mirrored():
    rig = DualGantryParams()
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 0.4, (2, 50))
    for g in (rig.a, rig.b):
        X, Y = g.to_global(x, y)
        xx, yy = g.to_local(X, Y)
        np.testing.assert_allclose(xx, x, atol=1e-15)
        np.testing.assert_allclose(yy, y, atol=1e-15)
    Xb, _ = rig.b.to_global(x, y)
    np.testing.assert_allclose(Xb, rig.b.base[0] - x)          # eq. 4.6
    q = rig.start_joints()
    for r in "AB":
        g = rig.robot(r)
        np.testing.assert_allclose(g.to_global(q[f"{r}.x"], q[f"{r}.y"]), rig.start, atol=1e-15)
    d = rig.as_dict()
    assert d["axis_signs_A"] == [1, 1] and d["axis_signs_B"] == [-1, 1]
    assert d["base_B"] == [0.4, 0.0] and d["ts"] == 0.002


def test_servo_figures():
    g = GantryParams()
    assert g.servo_kp("x") == pytest.approx(g.mass_x * g.k_p * g.k_v)
    assert g.servo_kv("y") == pytest.approx(g.mass_y * g.k_v)
    assert g.force_limit("x") == pytest.approx(g.force_margin * g.mass_x * g.a_max)
    with pytest.raises(ParameterError, match="axis must be 'x' or 'y'"):
        g.mass("z")


@pytest.mark.parametrize("kw,match", [
    (dict(mass_x=-1.0), r"A.mass_x must be > 0 kg, got -1"),
    (dict(mass_y=9.0), r"mass_y must be < A.mass_x"),
    (dict(a_max=float("nan")), r"A.a_max must be finite"),
    (dict(x_sign=2), r"x_sign must be \+1 or -1"),
    (dict(x_range=(0.4, 0.0)), r"low < high"),
    (dict(force_margin=0.5), r"force_margin must lie in \[1, 100\]"),
])
def test_gantry_validation(kw, match):
    with pytest.raises(ParameterError, match=match):
        GantryParams(**kw)


def test_dual_gantry_validation():
    with pytest.raises(ParameterError, match="x_sign"):
        DualGantryParams(b=gantry_b(x_sign=1))
    with pytest.raises(ParameterError, match="outside its travel"):
        DualGantryParams(start=(0.5, 0.2))
    with pytest.raises(ParameterError, match=r"ts must lie in"):
        DualGantryParams(ts=0.0)
    rig = DualGantryParams().with_limits(1.0, 0.5)
    assert (rig.a.a_max, rig.b.a_max) == (1.0, 0.5)
    with pytest.raises(ParameterError, match="named 'A' and 'B'"):
        DualGantryParams(a=dataclasses.replace(DualGantryParams().a, name="C"))
