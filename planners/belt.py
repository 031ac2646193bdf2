"""The belt-drive move planner: trapezoid (eqs. 2.3–2.5) + feed-forward compensator (2.13–2.14).

``plan_belt(BeltMoveSpec(...)) -> Plan`` gives the plan folder of docs/readings.md §3 for rig ``belt``
(:func:`plan` is the same planner behind the one planner API, :mod:`planners.api`):
column ``belt.reference`` is the planned r, ``belt.motor`` the command u sent to the servo
(the compensated "modified taught data", or r itself when compensation is off).

With compensation the plan runs on past the end of the move for ``tail`` seconds with r held
at its end value, because u = F·r has a transient of its own after r stops (four poles at γ);
the tail is chosen so that the command has settled to within ``tail_tolerance``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from models.belt import BeltDriveParams
from models.errors import InfeasibleError, ParameterError
from models.validate import as_float, positive
from planners.api import PlanResult, Progress, result_from_plan
from planners.compensator import check_gamma, check_sampling, compensate, input_demand
from planners.plan import Plan, check_sample_count
from planners.trapezoid import trapezoid

PROFILES = ("trapezoid", "step", "chirp", "scurve")


@dataclass(frozen=True)
class BeltMoveSpec:
    """What the belt planner is asked.

    Attributes:
        q_to: target position, rad. q_from: start position, rad (default 0).
        v_max: cruise limit, rad/s (Table 2.1: 24). a_max: acceleration limit, rad/s² (4314).
        ts: sampling time T, s (Table 2.1: 125 µs).
        gamma: pole location of H(s), rad/s (Table 2.1: −130).
        compensate: apply F(s) = H(s)/G_L(s) (the modified taught data).
        profile: ``"trapezoid"`` (minimum time), ``"step"`` (r jumps to q_to at t = ts) or
            ``"chirp"`` (an identification excitation, :func:`planners.belt_chirp.chirp`:
            a tapered log sweep about q_from of amplitude up to |q_to − q_from|, within
            v_max and a_max at every sample; only without compensation).
            ``"scurve"``: the jerk-limited minimum-time move of ruckig (not from the
            thesis; ruckig is imported only then) within v_max, a_max and ``jerk``.
        jerk: the S-curve's jerk limit, rad/s³.
        chirp_f0, chirp_f1: the chirp's start and end frequency, Hz.
        chirp_duration: the chirp's length, s.
        shaper: ``"none"``, ``"zv"``, ``"zvd"`` or ``"ei"``: convolve the reference with that
            input shaper (:mod:`planners.shapers`, not from the thesis) tuned to the belt mode
            of ``params`` — what a user might pick instead of the compensator.
        step_duration: length of a step plan, s (before any tail); the step is at t = ts.
        tail_tolerance: the compensated command must be within this of q_to at the end, rad.
        torque_limit: if set, refuse a plan whose command asks more motor torque, N·m.
        speed_limit: if set, refuse a plan whose command asks more motor speed, rad/s.
        params: the belt drive (the compensator inverts it; the plan records it).
    """

    q_to: float
    q_from: float = 0.0
    v_max: float = 24.0
    a_max: float = 4314.0
    ts: float = 125e-6
    gamma: float = -130.0
    compensate: bool = True
    profile: str = "trapezoid"
    step_duration: float = 0.1
    chirp_f0: float = 5.0
    chirp_f1: float = 600.0
    chirp_duration: float = 2.0
    shaper: str = "none"
    jerk: float = 2.0e6
    tail_tolerance: float = 1e-8
    torque_limit: float | None = None
    speed_limit: float | None = None
    params: BeltDriveParams = field(default_factory=BeltDriveParams)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_to", as_float("q_to", self.q_to, "rad"))
        object.__setattr__(self, "q_from", as_float("q_from", self.q_from, "rad"))
        object.__setattr__(self, "v_max", positive("v_max", self.v_max, "rad/s"))
        object.__setattr__(self, "a_max", positive("a_max", self.a_max, "rad/s²"))
        object.__setattr__(self, "ts", positive("ts", self.ts, "s"))
        object.__setattr__(self, "gamma", check_gamma(self.gamma))
        object.__setattr__(self, "step_duration",
                           positive("step_duration", self.step_duration, "s"))
        object.__setattr__(self, "tail_tolerance",
                           positive("tail_tolerance", self.tail_tolerance, "rad"))
        if self.profile not in PROFILES:
            raise ParameterError(f"profile must be one of {PROFILES}, got {self.profile!r}")
        if self.q_to == self.q_from:
            raise ParameterError(
                f"q_to must differ from q_from (both {self.q_to:g} rad): nothing to plan")
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit",
                               positive("torque_limit", self.torque_limit, "N·m"))
        if self.speed_limit is not None:
            object.__setattr__(self, "speed_limit",
                               positive("speed_limit", self.speed_limit, "rad/s"))
        if self.profile == "chirp":
            _check_chirp(self)
        object.__setattr__(self, "jerk", positive("jerk", self.jerk, "rad/s³"))
        from planners.shapers import SHAPERS

        if self.shaper not in SHAPERS:
            raise ParameterError(f"shaper must be one of {', '.join(SHAPERS)}, got {self.shaper!r}")
        if self.compensate:
            check_sampling(self.params, self.gamma, self.ts)


def _check_chirp(spec: BeltMoveSpec) -> None:
    for name in ("chirp_f0", "chirp_f1", "chirp_duration"):
        object.__setattr__(spec, name, positive(name, getattr(spec, name),
                                                "s" if name == "chirp_duration" else "Hz"))
    if not spec.chirp_f0 < spec.chirp_f1:
        raise ParameterError(f"chirp_f1 must be > chirp_f0 = {spec.chirp_f0:g} Hz, got "
                             f"{spec.chirp_f1:g} Hz")
    nyquist = 0.5 / spec.ts
    if spec.chirp_f1 > 0.25 * nyquist:
        raise ParameterError(f"chirp_f1 must be <= {0.25 * nyquist:g} Hz (a quarter of the "
                             f"Nyquist frequency at ts = {spec.ts:g} s), got {spec.chirp_f1:g} Hz")
    if spec.compensate:
        raise ParameterError("profile 'chirp' excites the drive itself for identification: "
                             "plan it without compensation (compensate = False, "
                             "--no-compensation)")


def _settle_tail(spec: BeltMoveSpec, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Extend r with its end value until F·r has settled; returns (r_ext, u)."""
    # H's four coincident poles: the envelope of (γt)³e^{γt}/3! falls below 1e-8·|Δ| within
    # about 30/|γ|; start there and double if needed.
    n_tail = int(math.ceil(30.0 / abs(spec.gamma) / spec.ts))
    dist = abs(spec.q_to - spec.q_from)
    for _ in range(6):
        check_sample_count("the compensated plan with its settling tail",
                           (r.size + n_tail) * spec.ts, spec.ts)
        r_ext = np.concatenate([r, np.full(n_tail, r[-1])])
        u = compensate(spec.params, spec.gamma, r_ext, spec.ts)
        tail = u[r.size:]
        if np.max(np.abs(tail[-max(1, n_tail // 10):] - spec.q_to)) <= spec.tail_tolerance * max(1.0, dist):
            return r_ext, u
        n_tail *= 2
    raise InfeasibleError(
        f"the compensated command did not settle within {n_tail * spec.ts:g} s after the move "
        f"(gamma = {spec.gamma:g} rad/s)")


def plan_belt(spec: BeltMoveSpec) -> Plan:
    """Plan a belt-drive move; see :class:`BeltMoveSpec`. Returns a ``belt`` Plan."""
    t0 = time.perf_counter()
    shape_info: dict[str, float] = {}
    if spec.profile == "trapezoid":
        prof = trapezoid(spec.q_from, spec.q_to, spec.v_max, spec.a_max)
        _, r = prof.sample(spec.ts)
        move_time = prof.duration
        switches = prof.switch_times().tolist()
        shape = {"triangular": prof.triangular, "t_acc": prof.t_acc, "t_cruise": prof.t_cruise,
                 "v_peak": prof.v_peak}
    elif spec.profile == "scurve":
        from planners.scurve import scurve

        r, move_time = scurve(spec.q_from, spec.q_to, spec.v_max, spec.a_max, spec.jerk, spec.ts)
        switches = []
        shape = {}
    elif spec.profile == "chirp":
        from planners.belt_chirp import chirp

        ch = chirp(spec.q_from, abs(spec.q_to - spec.q_from), spec.chirp_f0, spec.chirp_f1,
                   spec.chirp_duration, spec.v_max, spec.a_max, spec.ts)
        r = ch.r
        move_time = ch.duration
        switches = []
        shape = {"chirp_peak_amplitude": ch.peak_amplitude, "chirp_scale": ch.scale}
    else:
        # The rig rests at q_from at t = 0; r jumps to q_to at t = ts (one sample in).
        check_sample_count("the step", spec.step_duration, spec.ts)
        n = int(math.ceil(spec.step_duration / spec.ts))
        r = np.concatenate([[spec.q_from], np.full(n, spec.q_to)])
        move_time = spec.ts
        switches = [spec.ts]
        shape = {}
    if spec.shaper != "none":
        from models.belt import belt_mode
        from planners.shapers import shape as shaped, shaper as make_shaper

        sh = make_shaper(spec.shaper, *belt_mode(spec.params))
        r = shaped(r, spec.ts, sh)
        move_time += sh.span
        shape_info["shaper_span"] = sh.span
    if spec.compensate:
        r, u = _settle_tail(spec, r)
    else:
        u = r.copy()
    t = np.arange(r.size) * spec.ts
    demand = input_demand(spec.params, u, spec.ts)
    wall = time.perf_counter() - t0
    if spec.torque_limit is not None and demand.peak_torque > spec.torque_limit:
        raise InfeasibleError(
            f"the command asks {demand.peak_torque:.4g} N·m of motor torque at "
            f"t = {demand.t_peak_torque:.4g} s, above torque_limit = "
            f"{spec.torque_limit:g} N·m (move gamma closer to 0 or lower a_max)")
    if spec.speed_limit is not None and demand.peak_motor_speed > spec.speed_limit:
        raise InfeasibleError(
            f"the command asks {demand.peak_motor_speed:.4g} rad/s of motor speed at "
            f"t = {demand.t_peak_motor_speed:.4g} s, above speed_limit = "
            f"{spec.speed_limit:g} rad/s")
    ref_vel = np.diff(r) / spec.ts
    ref_acc = np.diff(r, 2) / spec.ts**2 if r.size > 2 else np.zeros(1)
    params = {k: v for k, v in asdict(spec).items() if k != "params"}
    params["rig"] = spec.params.as_dict()     # read back by planners.plan.rig_params
    metrics = {
        "move_time": move_time,
        "acceleration_switch_times": switches,
        "peak_reference_velocity": float(np.max(np.abs(ref_vel))) if ref_vel.size else 0.0,
        "peak_reference_acceleration": float(np.max(np.abs(ref_acc))),
        "velocity_ratio_to_limit": float(np.max(np.abs(ref_vel)) / spec.v_max) if ref_vel.size else 0.0,
        "acceleration_ratio_to_limit": float(np.max(np.abs(ref_acc)) / spec.a_max),
        "command_demand": demand.as_dict(),
        "planning_wall_time": wall,
        **shape,
        **shape_info,
    }
    name = spec.profile + ("" if spec.shaper == "none" else f"+{spec.shaper}") + (
        "+compensator" if spec.compensate else "")
    return Plan(rig="belt", planner=name, t=t,
                columns={"belt.motor": u, "belt.reference": r},
                joints=("belt.motor",), ts=spec.ts, params=params, metrics=metrics,
                units={"belt.motor": "rad", "belt.reference": "rad"})


def plan(spec: BeltMoveSpec, progress: Progress | None = None) -> PlanResult:
    """:func:`plan_belt` behind the one planner API (table entry ``belt/trapezoid``).

    ``progress`` is never called: the planner takes milliseconds. The statistics are the
    plan's metrics (move time, switch times, the command's demand, ``wall_time`` = the
    metric ``planning_wall_time``, s)."""
    return result_from_plan(plan_belt(spec))
