"""Identifying the belt (``twinrig identify belt``) and its excitation (``--profile chirp``).

Runs are simulated with known parameters — the exact model, or MuJoCo through the pipeline —
then quantised like the rig's encoder (2π/8192) and laser (1e-5 rad, only within ±0.05 rad of
the target), with noise; the true values must fall inside the fit's 95 % intervals."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from models.belt import BeltDriveParams, belt_mode, belt_state_space
from models.belt_identify import BeltMeasurement, belt_zoh_response, fit_belt, quantise
from models.errors import ParameterError
from models.lti import simulate_zoh
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.belt_scene import load_belt_scene
from sim.simulator import simulate
from twinrig.cli import main

TRUE = BeltDriveParams(J_M=1.2e-5, J_L=1.3e-5, K_L=60.0, D_L=4.0e-4)
ENCODER = 2 * math.pi / 8192
LASER = 1e-5
#: noise on the laser reading, rad: about half its quantum, so the quantisation is dithered
#: (without it the rounding error follows the signal and biases the fit)
LOAD_NOISE = 6e-6


def _inside(fit, true: BeltDriveParams, names) -> None:
    for n in names:
        lo, hi = fit.ci95[n]
        assert lo <= getattr(true, n) <= hi, (n, fit.values[n], lo, hi)


def test_modal_zoh_response_is_the_state_space_recursion() -> None:
    u = np.concatenate([np.zeros(5), np.linspace(0.0, 0.3, 800), np.full(400, 0.3)])
    m, ld = belt_zoh_response(TRUE, u, 125e-6)
    r = simulate_zoh(belt_state_space(TRUE), u, 125e-6)
    assert np.max(np.abs(m - r.outputs[0][:-1])) < 1e-12
    assert np.max(np.abs(ld - r.outputs[2][:-1])) < 1e-12


def test_exact_data_gives_back_the_parameters() -> None:
    plan = plan_belt(BeltMoveSpec(q_to=0.03, compensate=False, profile="chirp", params=TRUE,
                                  chirp_duration=0.4, chirp_f0=20.0, chirp_f1=700.0,
                                  a_max=2e4, v_max=100.0))
    u = plan["belt.motor"]
    m, ld = belt_zoh_response(TRUE, u, plan.ts)
    start = BeltDriveParams(J_M=0.7e-5, J_L=2.0e-5, K_L=40.0, D_L=6e-4)
    fit = fit_belt(BeltMeasurement(plan.ts, u, m, ld), start)
    for n in ("J_M", "J_L", "K_L", "D_L"):
        assert fit.values[n] == pytest.approx(getattr(TRUE, n), rel=1e-6)
    assert set(fit.identified) == {"J_M", "J_L", "K_L", "D_L"}


def _measured(plan: Plan, true: BeltDriveParams, seed: int, noise: bool):
    run = simulate(load_belt_scene(true), plan, settle=0.3)
    rng = np.random.default_rng(seed)
    m, ld = run.position("belt.motor"), run.position("belt.load")
    if noise:
        m = m + rng.normal(0.0, 5e-5, m.size)
        ld = ld + rng.normal(0.0, LOAD_NOISE, ld.size)
    lq = quantise(ld, LASER)
    lq[np.abs(ld - plan["belt.reference"][-1]) > 0.05] = np.nan  # the laser's window
    return BeltMeasurement(plan.ts, run.command("belt.motor"), quantise(m, ENCODER), lq,
                           ENCODER, LASER)


@pytest.mark.parametrize("noise", [False, True])
def test_a_trapezoid_pins_down_only_the_rigid_body(noise: bool) -> None:
    plan = plan_belt(BeltMoveSpec(q_to=2 * math.pi, compensate=False, params=TRUE))
    fit = fit_belt(_measured(plan, TRUE, 3, noise), BeltDriveParams())
    assert {"J_M", "J_L", "K_L"} <= set(fit.open)
    s, lo, hi = fit.inertia_sum
    # the sum is pinned down (its interval is a linearisation where the open parameters
    # happened to end, so it is held to its width plus the same again, not to the interval)
    assert abs(s - (TRUE.J_M + TRUE.J_L)) <= (hi - lo) and (hi - lo) / s < 0.01
    assert fit.weakest  # it names the direction it cannot see
    _inside(fit, TRUE, ["D_L"])


@pytest.mark.parametrize("measured", [False, True])
def test_a_chirp_within_the_rig_limits_sees_the_belt(measured: bool) -> None:
    """MuJoCo's run as it is (exact readings), and as the rig would read it: quantised and
    noisy — the true values inside the 95 % intervals. (Quantisation without enough noise to
    dither it is a deterministic error that follows the signal: it biases the fit beyond its
    intervals; a real rig's readings carry noise.)"""
    from hw.rigs import belt_rig

    lim = belt_rig().limits[0]
    plan = plan_belt(BeltMoveSpec(q_to=0.04, compensate=False, profile="chirp", params=TRUE,
                                  chirp_duration=1.5, chirp_f0=20.0, chirp_f1=700.0,
                                  v_max=lim.velocity, a_max=lim.acceleration))
    assert belt_mode(TRUE)[0] < 700.0
    if measured:
        meas = _measured(plan, TRUE, 5, noise=True)
    else:
        run = simulate(load_belt_scene(TRUE), plan, settle=0.3)
        meas = BeltMeasurement(plan.ts, run.command("belt.motor"), run.position("belt.motor"),
                               run.position("belt.load"))
    fit = fit_belt(meas, BeltDriveParams())
    if measured:
        # the belt's stiffness and damping come out; how the inertia splits between the
        # pulleys is the weakest direction at this noise, but the intervals still hold it
        assert {"K_L", "D_L"} <= set(fit.identified)
        _inside(fit, TRUE, fit.free)
        s, lo, hi = fit.inertia_sum
        assert lo <= TRUE.J_M + TRUE.J_L <= hi and (hi - lo) / s < 0.01
    else:
        assert set(fit.identified) == {"J_M", "J_L", "K_L", "D_L"}
        # exact readings: what is left is MuJoCo's RK4 error against the exact ZOH response
        # (~1e-11 rad), far below any rig's noise — the values come back to 1e-4
        for n in fit.free:
            assert fit.values[n] == pytest.approx(getattr(TRUE, n), rel=1e-4)


def test_chirp_keeps_the_limits_at_every_sample_and_starts_and_ends_at_rest() -> None:
    spec = BeltMoveSpec(q_to=0.5, q_from=0.2, compensate=False, profile="chirp", v_max=24.0,
                        a_max=4314.0, chirp_duration=0.8)
    plan = plan_belt(spec)
    r = plan["belt.reference"]
    v, a = np.diff(r) / spec.ts, np.diff(r, 2) / spec.ts**2
    assert np.max(np.abs(v)) <= spec.v_max and np.max(np.abs(a)) <= spec.a_max
    # at rest at both ends: the first and last steps move by a vanishing fraction of v_max
    assert r[0] == r[-1] == 0.2 and abs(v[0]) < 1e-5 * spec.v_max and abs(v[-1]) < 1e-5 * spec.v_max
    assert np.max(np.abs(r - 0.2)) <= 0.3
    # the low frequencies get the whole amplitude the velocity limit allows
    assert np.max(np.abs(r - 0.2)) > 0.9 * min(0.3, spec.v_max / (2 * math.pi * spec.chirp_f0))
    with pytest.raises(ParameterError, match="without compensation"):
        BeltMoveSpec(q_to=0.5, profile="chirp")
    with pytest.raises(ParameterError, match="chirp_f1 must be > chirp_f0"):
        BeltMoveSpec(q_to=0.5, profile="chirp", compensate=False, chirp_f1=1.0)


def test_identify_cli_writes_a_parameter_file_that_plan_uses(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    true = ["--J-M", "1.2e-5", "--J-L", "1.3e-5", "--K-L", "60", "--D-L", "4e-4"]
    assert main(["plan", "belt", "--to", "0.02", "--profile", "chirp", "--no-compensation",
                 "--chirp-duration", "0.3", "--chirp-f0", "50", "--chirp-f1", "700",
                 "--amax", "20000", "--vmax", "100", *true, "--out", str(tmp_path / "p")]) == 0
    assert main(["sim", "belt", "--plan", str(tmp_path / "p"), "--out", str(tmp_path / "r"),
                 "--settle", "0.1", "--no-rerun"]) == 0
    capsys.readouterr()
    assert main(["identify", "belt", "--run", str(tmp_path / "r"),
                 "--out", str(tmp_path / "fit.json")]) == 0
    out = capsys.readouterr().out
    assert "J_L" in out and "95 %" in out and "identified" in out
    assert "warning" not in out
    # exact readings said to come from a 767 µrad encoder: far cleaner than its rounding, so
    # the command warns that the intervals may be optimistic
    assert main(["identify", "belt", "--run", str(tmp_path / "r"), "--encoder-resolution",
                 str(ENCODER), "--out", str(tmp_path / "fit2.json")]) == 0
    assert "warning: the motor encoder's residual" in capsys.readouterr().out
    doc = json.loads((tmp_path / "fit.json").read_text())
    for n, v in (("J_M", 1.2e-5), ("J_L", 1.3e-5), ("K_L", 60.0), ("D_L", 4e-4)):
        assert doc["params"][n] == pytest.approx(v, rel=1e-4)
    assert main(["plan", "belt", "--to", "1", "--params", str(tmp_path / "fit.json"),
                 "--out", str(tmp_path / "p2")]) == 0
    assert Plan.load(tmp_path / "p2").params["rig"] == doc["params"]
    # an option given on top of the file wins for that one value
    assert main(["plan", "belt", "--to", "1", "--params", str(tmp_path / "fit.json"),
                 "--K-L", "70", "--out", str(tmp_path / "p3")]) == 0
    p3 = Plan.load(tmp_path / "p3").params["rig"]
    assert p3["K_L"] == 70.0 and p3["J_L"] == doc["params"]["J_L"]


def test_bad_parameter_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"params": {"K_p": 15.0}}))
    assert main(["plan", "belt", "--to", "1", "--params", str(f), "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twinrig: error: parameter file") and "missing key" in err
    assert main(["identify", "belt", "--run", str(tmp_path / "nope")]) == 2
    assert "twinrig: error:" in capsys.readouterr().err


@pytest.mark.parametrize("profile", ["chirp", "trapezoid"])
def test_quantised_noiseless_runs_stay_inside_the_intervals_with_the_quantisation_bound(
        profile: str) -> None:
    """Quantised, noiseless readings: a deterministic, bounded error the statistical interval
    alone misses; in the intervals with the worst-case quantisation bound added
    (``ci_worst``) the true values lie inside."""
    from hw.rigs import belt_rig

    lim = belt_rig().limits[0]
    if profile == "chirp":
        plan = plan_belt(BeltMoveSpec(q_to=0.04, compensate=False, profile="chirp", params=TRUE,
                                      chirp_duration=1.5, chirp_f0=20.0, chirp_f1=700.0,
                                      v_max=lim.velocity, a_max=lim.acceleration))
    else:
        plan = plan_belt(BeltMoveSpec(q_to=2 * math.pi, compensate=False, params=TRUE))
    fit = fit_belt(_measured(plan, TRUE, 0, noise=False), BeltDriveParams())
    assert all(b > 0 for b in fit.quant_bound.values())
    for n in fit.free:
        lo, hi = fit.ci_worst[n]
        assert lo <= getattr(TRUE, n) <= hi, (n, fit.values[n], lo, hi)
        assert fit.ci_worst[n][0] <= fit.ci95[n][0] and fit.ci95[n][1] <= fit.ci_worst[n][1]
    s, lo, hi = fit.inertia_sum_worst
    assert lo <= TRUE.J_M + TRUE.J_L <= hi
    if profile == "trapezoid":
        assert {"J_M", "J_L", "K_L"} <= set(fit.open)
