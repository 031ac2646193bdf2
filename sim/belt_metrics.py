"""What a belt-drive run is judged by (thesis sec. 2.3 and 2.5).

- ``move_time``: the planned move's duration, s.
- ``velocity_spike``: the "spiky phenomenon" of sec. 2.3 — the motor velocity's departure,
  rad/s, from what the same servo would do with a rigid belt (K_L → ∞, the 2nd-order model
  that cannot show the spike), driven by the same command; and ``spike_time`` where it peaks.
  ``velocity_spike_derived`` is the same measured as the thesis did, from the motor positions
  by numerical differentiation (central differences, the velocity unfiltered). On a measured
  run (the emulator, a rig) both read encoder quantisation as well as the belt — at 125 µs one
  count (0.77 mrad) is 6 rad/s of raw velocity per sample, against 0.004–0.07 rad/s of belt
  spike in simulation — so a measured run also gets ``velocity_quantisation_floor`` (the
  derived spike's figure for a rigid belt read through the same encoder: what quantisation
  alone makes ``velocity_spike_derived`` read on this move) and ``velocity_spike_floor``
  (the same for ``velocity_spike``, whose measured velocity the run derived and low-pass
  filtered); both are absent on a simulated run, whose positions are exact.
  The belt-mode amplitude reads the sensors too (0.1 mrad on the emulator against 1e-15 rad
  in simulation): ``belt_mode_floor`` is what the same projection reads from the exact linear
  response read through the run's sensors and filter (measured runs only).
- ``peak_motor_velocity`` (rad/s) and ``peak_motor_acc_filtered`` (rad/s², from positions by
  double differentiation and the 4th-order Chebyshev low-pass at 100 Hz, as the thesis did).
- Load position error e = θ_L − θ_target (Fig. 2.11): ``peak_tracking_error`` max |θ_L − r|
  during the run, ``final_error`` |e| at the end of the run, ``error_at_move_end``.
- ``residual_vibration``: once the command has come to rest (after the plan's last sample:
  the end of the move, or of the compensated command's settling tail), the largest amplitude,
  rad, of the belt mode in the load position — the measured state minus the equilibrium of the
  held command, projected on the lightly damped eigenvector pair of the 4th-order model
  (:func:`belt_mode_amplitude`). ``belt_mode_peak``: the same amplitude's peak over the whole
  run, i.e. how much the motion excites the belt mode while the command still moves.
- ``overshoot``: how far the load passes the target after the move, rad (0 when it never does).
- ``settling_time``: time after the move's end until |e| stays within ``band`` (default
  0.1 mrad), s; None if it never does within the run.
- ``peak_motor_torque``: max |τ_M| of the actuator, N·m.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from models.belt import BeltDriveParams, belt_state_space
from models.lti import StateSpace, simulate_zoh
from models.signal import ChebyshevLowPass, differentiate
from models.validate import positive
from planners.plan import Plan
from sim.run import Run

#: Settling band of the load position error, rad (0.1 mrad ≈ 0.006°).
DEFAULT_BAND = 1e-4
#: The thesis's acceleration filter on the belt machine (sec. 2.5).
BELT_LOWPASS = ChebyshevLowPass(cutoff_hz=100.0)


#: The fields of :class:`BeltRunMetrics` a simulated run does not have (None there).
MEASURED_ONLY = ("velocity_quantisation_floor", "velocity_spike_floor", "belt_mode_floor")


@dataclass(frozen=True)
class BeltRunMetrics:
    """Metrics of one belt run (see module docstring for definitions and units)."""

    move_time: float
    velocity_spike: float
    spike_time: float
    velocity_spike_derived: float
    peak_motor_velocity: float
    peak_motor_acc_filtered: float
    peak_tracking_error: float
    error_at_move_end: float
    final_error: float
    residual_vibration: float
    belt_mode_peak: float
    overshoot: float
    settling_time: float | None
    peak_motor_torque: float
    band: float
    velocity_quantisation_floor: float | None = None
    velocity_spike_floor: float | None = None
    belt_mode_floor: float | None = None

    #: The unit of every field (what the CLI prints beside each value).
    UNITS: ClassVar[dict[str, str]] = {
        "move_time": "s", "velocity_spike": "rad/s", "spike_time": "s",
        "velocity_spike_derived": "rad/s", "peak_motor_velocity": "rad/s",
        "peak_motor_acc_filtered": "rad/s²", "peak_tracking_error": "rad",
        "error_at_move_end": "rad", "final_error": "rad", "residual_vibration": "rad",
        "belt_mode_peak": "rad", "overshoot": "rad", "settling_time": "s",
        "peak_motor_torque": "N·m", "band": "rad", "velocity_quantisation_floor": "rad/s",
        "velocity_spike_floor": "rad/s", "belt_mode_floor": "rad"}

    def as_dict(self) -> dict:
        """Every field by name; the floors only on a measured run."""
        d = asdict(self)
        for k in MEASURED_ONLY:
            if d[k] is None:
                del d[k]
        return d

    @classmethod
    def units(cls) -> dict[str, str]:
        """The unit of each :meth:`as_dict` name."""
        return dict(cls.UNITS)


def rigid_belt_velocity(params: BeltDriveParams, u: np.ndarray, ts: float) -> np.ndarray:
    """Motor velocity of the rigid-belt servo under the ZOH command u, rad/s (N,)."""
    return rigid_belt_motion(params, u, ts)[1]


def rigid_belt_motion(params: BeltDriveParams, u: np.ndarray, ts: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Motor position (rad) and velocity (rad/s) of the rigid-belt servo under the ZOH
    command u, each (N,) (the model of :func:`rigid_belt_velocity`)."""
    J = params.J_M + params.J_L
    A = np.array([[0.0, 1.0], [-params.servo_kp / J, -(params.K_vg + params.D_L) / J]])
    B = np.array([[0.0], [params.servo_kp / J]])
    ss = StateSpace(A, B, np.eye(2), np.zeros((2, 1)))
    out = simulate_zoh(ss, u, ts, x0=np.array([u[0], 0.0])).outputs
    return out[0][:-1], out[1][:-1]


def velocity_quantisation_floor(params: BeltDriveParams, u: np.ndarray, ts: float,
                                resolution: float, lowpass: ChebyshevLowPass = BELT_LOWPASS,
                                filter_velocity: bool = False,
                                motion: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """What encoder quantisation alone makes a derived velocity spike read, rad/s: the
    rigid-belt motor motion under the command u (N,), read through an encoder of
    ``resolution`` rad per count (rounded to whole counts, as the emulator's encoders do),
    differentiated (:func:`models.signal.differentiate` with ``lowpass`` and
    ``filter_velocity``: by default as ``velocity_spike_derived`` is, the velocity unfiltered),
    against the rigid-belt velocity itself; the largest over samples 1 … N−2. ``motion``:
    :func:`rigid_belt_motion` of the same u, when the caller has it already."""
    pos, vel = motion if motion is not None else rigid_belt_motion(params, u, ts)
    counts = np.round(pos / positive("encoder resolution", resolution, "rad"))
    der = differentiate(counts * resolution, ts, lowpass=lowpass,
                        filter_velocity=filter_velocity)
    return float(np.max(np.abs(der.velocity - vel)[1:-1]))


def belt_mode_amplitude(params: BeltDriveParams, run: Run) -> np.ndarray:
    """Amplitude of the belt mode in the load position over the run, rad, shape (N,).

    x − x_eq(u) is projected on the left eigenvector of the complex pole pair with the largest
    imaginary part; the load's share of that mode is |2 V[θ_L, k] z_k|.
    """
    m, ld = run.joints["belt.motor"], run.joints["belt.load"]
    return mode_amplitude_of_state(params, np.stack([m.position, m.velocity, ld.position,
                                                     ld.velocity]), run.command("belt.motor"))


def mode_amplitude_of_state(params: BeltDriveParams, X: np.ndarray, u: np.ndarray
                            ) -> np.ndarray:
    """:func:`belt_mode_amplitude` of the states X = [θ_M, θ̇_M, θ_L, θ̇_L] (4, N) under the
    held command u (N,), rad, shape (N,)."""
    ss = belt_state_space(params)
    w, V = np.linalg.eig(ss.A)
    k = int(np.argmax(np.abs(w.imag)))
    Vi = np.linalg.inv(V)
    x_eq = -np.linalg.solve(ss.A, ss.B[:, 0])          # equilibrium per unit held input
    X = X - np.outer(x_eq, u)
    return np.abs(2.0 * V[2, k] * (Vi[k] @ X))


def belt_mode_floor(params: BeltDriveParams, run: Run, u: np.ndarray, ts: float,
                    resolution: Mapping[str, float]) -> float:
    """What measurement alone makes the belt-mode amplitude (``residual_vibration``,
    ``belt_mode_peak``) read on a measured run, rad: the linear model's exact response to
    the command u (N,) from rest, read through sensors of the run's ``resolution`` per channel
    (rounded to whole counts; the load where the run's laser was invalid from the motor
    encoder, as the runner does), differentiated and filtered as the run was
    (``run.meta`` ``lowpass_hz``, ``filter_velocity``), then projected as
    :func:`belt_mode_amplitude` does; the maximum over the run."""
    ss = belt_state_space(params)
    x_eq = -np.linalg.solve(ss.A, ss.B[:, 0])
    X = simulate_zoh(ss, u, ts, x0=x_eq * u[0]).states[:, :u.size]
    q_m = positive("motor encoder resolution", resolution["belt.motor"], "rad")
    q_l = positive("load sensor resolution", resolution.get("belt.load", q_m), "rad")
    pm = np.round(X[0] / q_m) * q_m
    pl = np.round(X[2] / q_l) * q_l
    valid = run.extra.get("belt.load.valid")
    if valid is not None and np.shape(valid) == pl.shape:
        pl = np.where(np.asarray(valid) > 0.5, pl, pm)
    lp = ChebyshevLowPass(float(run.meta.get("lowpass_hz") or BELT_LOWPASS.cutoff_hz))
    fv = bool(run.meta.get("filter_velocity", True))
    vm = differentiate(pm, ts, lp, filter_velocity=fv).velocity
    vl = differentiate(pl, ts, lp, filter_velocity=fv).velocity
    return float(np.max(mode_amplitude_of_state(params, np.stack([pm, vm, pl, vl]), u)))


def belt_metrics(plan: Plan, run: Run, params: BeltDriveParams,
                 band: float = DEFAULT_BAND) -> BeltRunMetrics:
    """Compute :class:`BeltRunMetrics` of ``run`` (which played ``plan``)."""
    band = positive("band", band, "rad")
    ts = plan.ts
    t = run.t
    motor, load = run.joints["belt.motor"], run.joints["belt.load"]
    u = run.command("belt.motor")
    n_plan = plan.n
    r = np.concatenate([plan["belt.reference"], np.full(run.n - n_plan, plan["belt.reference"][-1])])
    target = float(plan["belt.reference"][-1])
    move_time = float(plan.metrics.get("move_time", 0.0))

    motion = rigid_belt_motion(params, u, ts)   # once: the spikes and the floors read it
    rigid = motion[1]
    dev = np.abs(motor.velocity - rigid)
    k_spike = int(np.argmax(dev))
    der = differentiate(motor.position, ts, lowpass=BELT_LOWPASS)
    dev_derived = np.abs(der.velocity - rigid)[1:-1]

    e = load.position - target
    k_end = min(run.n - 1, int(np.ceil(move_time / ts - 1e-9)))
    mode_amp = belt_mode_amplitude(params, run)
    direction = np.sign(target - float(plan["belt.reference"][0]))
    over = direction * e[k_end:]
    outside = np.flatnonzero(np.abs(e[k_end:]) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == run.n - 1 - k_end:
        settling = None
    else:
        settling = float(t[k_end + outside[-1] + 1] - t[k_end])
    return BeltRunMetrics(
        move_time=move_time,
        velocity_spike=float(dev[k_spike]),
        spike_time=float(t[k_spike]),
        velocity_spike_derived=float(np.max(dev_derived)),
        peak_motor_velocity=float(np.max(np.abs(motor.velocity))),
        peak_motor_acc_filtered=float(np.max(np.abs(der.acceleration))),
        peak_tracking_error=float(np.max(np.abs(load.position - r))),
        error_at_move_end=float(abs(e[k_end])),
        final_error=float(abs(e[-1])),
        residual_vibration=float(np.max(mode_amp[min(n_plan, run.n - 1):])),
        belt_mode_peak=float(np.max(mode_amp)),
        overshoot=float(max(0.0, np.max(over))),
        settling_time=settling,
        peak_motor_torque=float(np.max(np.abs(run.extra["belt.motor.force"]))),
        band=band,
        **_floors_if_measured(params, run, u, ts, motion),
    )


def _floors_if_measured(params: BeltDriveParams, run: Run, u: np.ndarray, ts: float,
                        motion: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> dict[str, float]:
    """:func:`velocity_quantisation_floor` (as ``velocity_spike_derived`` differentiates, and
    as the run derived its measured velocity: ``run.meta`` ``lowpass_hz``,
    ``filter_velocity``) and :func:`belt_mode_floor` of a measured run with known sensor
    resolutions (``run.meta["resolution"]``), else {}."""
    res = run.meta.get("resolution") or {}
    q = res.get("belt.motor")
    if not run.meta.get("measured") or not isinstance(q, (int, float)) or not q > 0:
        return {}
    lp = ChebyshevLowPass(float(run.meta.get("lowpass_hz") or BELT_LOWPASS.cutoff_hz))
    motion = motion if motion is not None else rigid_belt_motion(params, u, ts)
    return {"velocity_quantisation_floor": velocity_quantisation_floor(
                params, u, ts, float(q), motion=motion),
            "velocity_spike_floor": velocity_quantisation_floor(
                params, u, ts, float(q), lp, bool(run.meta.get("filter_velocity", True)),
                motion=motion),
            "belt_mode_floor": belt_mode_floor(params, run, u, ts, res)}


def belt_run_signals(plan: Plan, run: Run, params: BeltDriveParams) -> dict[str, np.ndarray]:
    """Derived signals worth keeping with a run (each (N,)): the planned reference, the load
    error, the rigid-belt motor velocity, and the thesis-style derived motor velocity and
    filtered acceleration."""
    ref = plan["belt.reference"]
    r = np.concatenate([ref, np.full(run.n - plan.n, ref[-1])])
    der = differentiate(run.joints["belt.motor"].position, plan.ts, lowpass=BELT_LOWPASS)
    return {
        "belt.reference": r,
        "belt.load_error": run.joints["belt.load"].position - ref[-1],
        "belt.motor.vel_rigid": rigid_belt_velocity(params, run.command("belt.motor"), plan.ts),
        "belt.motor.vel_derived": der.velocity,
        "belt.motor.acc_filtered": der.acceleration,
    }
