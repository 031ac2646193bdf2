"""Belt run metrics (sim.belt_metrics): the thesis's claims, recomputed independently.

Where a MuJoCo run is not the point, runs are built from the exact linear model (matrix
exponential), which test_simulator.py shows MuJoCo matches to 1e-9 rad.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.belt import BeltDriveParams, belt_state_space, rigid_belt_transfer_function
from models.errors import ParameterError
from models.lti import TransferFunction, simulate_zoh
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.belt_metrics import DEFAULT_BAND, belt_metrics, belt_run_signals, rigid_belt_velocity
from sim.belt_scene import load_belt_scene
from sim.run import JointTrace, Run
from sim.simulator import simulate

#: Encoder resolution used as the yardstick of "accurate positioning": 8192 pulses/rev
#: (the thesis's Table C.1 encoders), 2π/8192 ≈ 7.7e-4 rad.
ENCODER = 2 * math.pi / 8192
DEFAULT = BeltDriveParams()


def exact_run(plan: Plan, params: BeltDriveParams, settle: float) -> Run:
    u = np.asarray(plan["belt.motor"])
    u = np.concatenate([u, np.full(int(round(settle / plan.ts)), u[-1])])
    z = simulate_zoh(belt_state_space(params), u, plan.ts, x0=np.array([u[0], 0, u[0], 0]))
    n = u.size
    o = lambda k: z.output(k)[:n]  # noqa: E731
    joints = {"belt.motor": JointTrace(o("motor"), o("motor_vel"), o("motor_acc"), u),
              "belt.load": JointTrace(o("load"), o("load_vel"), o("load_acc"), None)}
    return Run("belt", np.arange(n) * plan.ts, joints, ("belt.motor",),
               {"belt.motor.force": o("motor_torque")})


def settling_time_of(t, e, k_end, band):
    """Independent: time from the move's end until |e| stays within band (None if never)."""
    for k in range(len(e) - 1, k_end - 1, -1):
        if abs(e[k]) > band:
            return None if k == len(e) - 1 else t[k + 1] - t[k_end]
    return 0.0


@pytest.fixture(scope="module")
def thesis_runs():
    scene = load_belt_scene()
    out = {}
    for comp in (True, False):
        plan = plan_belt(BeltMoveSpec(q_to=2 * math.pi, compensate=comp))
        run = simulate(scene, plan, settle=1.0)
        out[comp] = (plan, run, belt_metrics(plan, run, DEFAULT))
    return out


def test_compensated_settles_faster_and_does_not_overshoot(thesis_runs):
    pc, rc, mc = thesis_runs[True]
    pu, ru, mu = thesis_runs[False]
    assert mc.settling_time is not None and mu.settling_time is not None
    assert mc.settling_time < 0.5 * mu.settling_time
    # recomputed here from the load trace
    for plan, run, m in (thesis_runs[True], thesis_runs[False]):
        e = run.position("belt.load") - 2 * math.pi
        k_end = int(math.ceil(plan.metrics["move_time"] / plan.ts - 1e-9))
        ts = settling_time_of(run.t, e, k_end, DEFAULT_BAND)
        assert m.settling_time == pytest.approx(ts, abs=1e-12)
        assert m.overshoot == pytest.approx(max(0.0, float(np.max(e[k_end:]))), abs=1e-15)
        assert m.final_error == pytest.approx(abs(e[-1]), abs=1e-15)
        assert m.peak_tracking_error == pytest.approx(
            float(np.max(np.abs(run.position("belt.load") - np.concatenate(
                [plan["belt.reference"], np.full(run.n - plan.n, 2 * math.pi)])))), rel=1e-12)
    # "no oscillations in load positioning" (Fig. 2.11): the load never passes the target by
    # more than a nanoradian-scale numerical residue
    assert mc.overshoot < 1e-8
    # and the belt mode left after the move is far below the encoder resolution
    assert mc.residual_vibration < 1e-2 * ENCODER


def test_final_error_far_below_encoder_resolution(thesis_runs):
    _, _, mc = thesis_runs[True]
    _, _, mu = thesis_runs[False]
    assert mc.final_error < 1e-3 * ENCODER
    assert mu.final_error < 1e-2 * ENCODER       # even uncompensated, after 1 s of settling


def test_metrics_agree_between_mujoco_and_the_exact_model(thesis_runs):
    plan, run, m = thesis_runs[False]
    m2 = belt_metrics(plan, exact_run(plan, DEFAULT, 1.0), DEFAULT)
    for k in ("velocity_spike", "peak_motor_velocity", "final_error", "peak_tracking_error",
              "peak_motor_torque"):
        assert getattr(m, k) == pytest.approx(getattr(m2, k), rel=1e-5, abs=1e-9), k
    assert m.settling_time == pytest.approx(m2.settling_time, abs=plan.ts)


def test_velocity_spike_vanishes_for_a_stiff_belt_and_grows_as_K_L_falls():
    spikes = []
    for K_L in (1e5, 1e3, 51.3, 20.0, 5.0):
        p = BeltDriveParams(K_L=K_L)
        plan = plan_belt(BeltMoveSpec(q_to=1.0, compensate=False, params=p))
        m = belt_metrics(plan, exact_run(plan, p, 0.05), p)
        spikes.append(m.velocity_spike)
    assert spikes[0] < 1e-6 * 24.0          # ~0 next to the 24 rad/s cruise speed
    assert spikes[0] < 1e-2 * spikes[2]
    assert all(a < b for a, b in zip(spikes, spikes[1:])), spikes


def test_velocity_spike_is_measured_against_the_rigid_belt_model():
    p = DEFAULT
    plan = plan_belt(BeltMoveSpec(q_to=0.5, q_from=0.2, compensate=False))
    u = np.asarray(plan["belt.motor"])
    # second method for the rigid-belt velocity: s·G_rigid(s) driven by u − u[0] from rest
    tf = rigid_belt_transfer_function(p)
    s_tf = TransferFunction(np.polymul(tf.num, [1.0, 0.0]), tf.den)
    v2 = simulate_zoh(s_tf, u - u[0], plan.ts).outputs[0][: u.size]
    v = rigid_belt_velocity(p, u, plan.ts)
    np.testing.assert_allclose(v, v2, rtol=0, atol=1e-10 * np.max(np.abs(v2)))
    # the metric is max |θ̇_M − v_rigid|, and where it happens
    run = exact_run(plan, p, 0.0)
    m = belt_metrics(plan, run, p)
    dev = np.abs(run.joints["belt.motor"].velocity - v2)
    assert m.velocity_spike == pytest.approx(float(np.max(dev)), rel=1e-9)
    assert m.spike_time == pytest.approx(run.t[int(np.argmax(dev))], abs=1e-12)


def synthetic(e_load: np.ndarray, ts: float = 1e-3, move_steps: int = 10, target: float = 1.0):
    """A plan moving 0 → target in ``move_steps`` samples and a run whose load error is
    ``e_load`` (the motor follows the load; only the load matters for settling)."""
    n = e_load.size
    ref = np.minimum(np.arange(n) / move_steps, 1.0) * target
    plan = Plan("belt", "test", np.arange(n) * ts, {"belt.motor": ref, "belt.reference": ref},
                ("belt.motor",), ts, metrics={"move_time": move_steps * ts})
    load = target + e_load
    z = np.zeros(n)
    run = Run("belt", np.arange(n) * ts,
              {"belt.motor": JointTrace(load.copy(), z, z, ref), "belt.load": JointTrace(load, z, z)},
              ("belt.motor",), {"belt.motor.force": z})
    return plan, run


def test_settling_time_definition_on_a_synthetic_run():
    n, band = 200, 1e-4
    e = np.zeros(n)
    e[:10] = -np.linspace(1, 0.1, 10)     # during the move
    e[10:60] = 5e-4                        # outside the band after the move (k = 10 .. 59)
    e[60:] = 5e-5                          # inside from k = 60 on
    e[35] = 0.0                            # a dip inside the band does not count as settled
    plan, run = synthetic(e)
    m = belt_metrics(plan, run, DEFAULT, band=band)
    assert m.settling_time == pytest.approx(0.050, abs=1e-12)      # t[60] − t[10]
    assert m.overshoot == pytest.approx(5e-4)
    assert m.final_error == pytest.approx(5e-5)
    assert m.error_at_move_end == pytest.approx(5e-4)
    # already inside at the move's end: 0; never inside: None
    plan, run = synthetic(np.concatenate([np.full(10, -0.5), np.full(n - 10, 1e-6)]))
    assert belt_metrics(plan, run, DEFAULT, band=band).settling_time == 0.0
    plan, run = synthetic(np.concatenate([np.full(10, -0.5), np.full(n - 10, -2e-4)]))
    m = belt_metrics(plan, run, DEFAULT, band=band)
    assert m.settling_time is None
    assert m.overshoot == 0.0              # approached from below: never passed the target
    # a wider band settles sooner
    assert belt_metrics(*synthetic(e), DEFAULT, band=1e-3).settling_time == 0.0


def test_band_must_be_positive():
    plan, run = synthetic(np.zeros(50))
    with pytest.raises(ParameterError, match="band must be > 0 rad"):
        belt_metrics(plan, run, DEFAULT, band=0.0)


def test_run_signals_have_the_run_length_and_meaning(thesis_runs):
    plan, run, _ = thesis_runs[True]
    sig = belt_run_signals(plan, run, DEFAULT)
    for k, v in sig.items():
        assert v.shape == run.t.shape, k
    np.testing.assert_array_equal(sig["belt.load_error"], run.position("belt.load") - 2 * math.pi)
    assert sig["belt.reference"][-1] == 2 * math.pi
    # the derived velocity (central differences) matches the exact one to O(ω² T²)
    v = run.joints["belt.motor"].velocity
    assert np.max(np.abs(sig["belt.motor.vel_derived"][1:-1] - v[1:-1])) < 0.05


def test_residual_vibration_is_the_free_belt_oscillation_once_the_command_rests(thesis_runs):
    # independent of the metric's eigenvector projection: once the command rests the load's
    # position is a sum of the model's free modes, so a least-squares fit of
    #   c0 + c1 e^{p1 t} + c2 e^{p2 t} + e^{σt}(a cos ωt + b sin ωt)
    # (p1, p2, σ ± iω the model's poles) to the *measured positions alone* gives the belt
    # mode's amplitude √(a² + b²) at the instant the command came to rest
    from models.belt import load_transfer_function

    poles = load_transfer_function(DEFAULT).poles()
    real = np.sort(poles[np.abs(poles.imag) < 1e-9].real)
    cplx = poles[poles.imag > 1e-9][0]
    for plan, run, m in (thesis_runs[True], thesis_runs[False]):
        k = plan.n
        t = run.t[k:k + 400] - run.t[k]
        y = run.position("belt.load")[k:k + 400]
        env = np.exp(cplx.real * t)
        A = np.column_stack([np.ones_like(t), np.exp(real[0] * t), np.exp(real[1] * t),
                             env * np.cos(cplx.imag * t), env * np.sin(cplx.imag * t)])
        coef = np.linalg.lstsq(A, y, rcond=None)[0]
        amp = math.hypot(coef[3], coef[4])
        assert m.residual_vibration == pytest.approx(amp, rel=0.05, abs=1e-12)
    mc, mu = thesis_runs[True][2], thesis_runs[False][2]
    assert mu.residual_vibration > 1e-8                  # the raw trapezoid leaves the mode ringing
    assert mc.residual_vibration < 1e-3 * mu.residual_vibration
    # while the command still moves, the compensated one excites the mode a little (its fast
    # ZOH staircase), as the README says: that peak is reported separately
    assert mc.belt_mode_peak > 1e3 * mc.residual_vibration
