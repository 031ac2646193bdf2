"""What a user would pick instead of the compensator: input shapers and the S-curve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.belt import BeltDriveParams, belt_mode, belt_state_space
from models.lti import simulate_zoh
from models.errors import ParameterError
from planners.belt import BeltMoveSpec, plan_belt
from planners.shapers import EI_VIBRATION, shaper


def _residual(s, f_hz: float, zeta: float) -> float:
    """The impulses' vibration at a mode, relative to one unit impulse (the textbook measure)."""
    wn = 2 * math.pi * f_hz
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.array(s.times)
    a = np.array(s.amplitudes)
    env = np.exp(zeta * wn * (t - t[-1]))
    return float(abs(np.sum(a * env * np.exp(1j * wd * t))))


@pytest.mark.parametrize("name", ["zv", "zvd", "ei"])
def test_shapers_cancel_their_design_mode(name: str) -> None:
    f, z = belt_mode(BeltDriveParams())
    s = shaper(name, f, z)
    assert sum(s.amplitudes) == pytest.approx(1.0, abs=1e-15)
    assert min(s.amplitudes) > 0
    at = _residual(s, f, z)
    if name == "ei":
        assert at <= EI_VIBRATION * 1.01  # EI allows V at the design frequency …
        # … and is the least sensitive: at 20 % off it leaves less than ZV
        assert _residual(s, 1.2 * f, z) < _residual(shaper("zv", f, z), 1.2 * f, z)
    else:
        assert at < 1e-12
    # ZVD is flatter about the design frequency than ZV
    if name == "zvd":
        assert _residual(s, 1.1 * f, z) < _residual(shaper("zv", f, z), 1.1 * f, z)


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei", "scurve"])
def test_alternative_plans_keep_the_limits_and_end_at_the_target(kind: str) -> None:
    pytest.importorskip("ruckig") if kind == "scurve" else None
    kw = {"profile": "scurve"} if kind == "scurve" else {"shaper": kind}
    spec = BeltMoveSpec(q_to=2 * math.pi, compensate=False, **kw)
    plan = plan_belt(spec)
    r = plan["belt.reference"]
    v, a = np.diff(r) / spec.ts, np.diff(r, 2) / spec.ts**2
    assert np.max(np.abs(v)) <= spec.v_max * (1 + 1e-9)
    assert np.max(np.abs(a)) <= spec.a_max * (1 + 1e-9)
    assert r[0] == 0.0 and r[-1] == pytest.approx(2 * math.pi, abs=1e-12)
    base = plan_belt(BeltMoveSpec(q_to=2 * math.pi, compensate=False))
    assert plan.metrics["move_time"] > base.metrics["move_time"]  # they buy smoothness with time
    # on the exact model, each leaves less belt-mode vibration than the bare trapezoid: the
    # state once the command rests, minus its equilibrium, on the belt mode's eigenvectors
    ss = belt_state_space(BeltDriveParams())
    w, V = np.linalg.eig(ss.A)
    k = int(np.argmax(np.abs(w.imag)))
    left = np.linalg.inv(V)[k]

    def after(u: np.ndarray) -> float:
        x = simulate_zoh(ss, u, spec.ts).states[:, -1] - np.array([1.0, 0.0, 1.0, 0.0]) * u[-1]
        return float(abs(2 * V[2, k] * (left @ x)))

    assert after(plan["belt.motor"]) < 0.5 * after(base["belt.motor"])


def test_bad_shaper_is_one_line() -> None:
    with pytest.raises(ParameterError, match="shaper must be one of none, zv, zvd, ei, got 'zz'"):
        BeltMoveSpec(q_to=1.0, shaper="zz")
