"""Run a plan through any :class:`hw.actuators.Actuators` and return a :class:`sim.run.Run`.

:func:`run_plan` is the one way a plan is played, whatever is behind the interface:

1. pre-flight: :func:`hw.limits.check_plan` refuses a plan that breaks a rig limit, naming
   the joint, the sample and the limit, before anything is configured;
2. configure, activate with the first set-points, then keep the rig's buffer filled
   (:meth:`Actuators.space`) while reading feedback;
3. every measured sample is checked (position range, following error) and written to the
   run log as it arrives (:mod:`hw.runlog`);
4. a stop (requested, by the rig's watchdog, or by a check here) ends the run with
   :class:`RunStopped`, which carries the reason and the log path;
5. the Run: the measured positions; velocities and accelerations exact when the backend
   has them (the simulator), else derived the thesis's way (numerical differentiation, then
   a 4th-order Chebyshev low-pass: ``lowpass``, default the rig's 100 Hz belt / 20 Hz arms).

A channel that is not a commanded joint (the belt's laser on ``belt.load``) is a measured
joint of the Run; where the laser is out of range the column holds the motor encoder's
reading instead (the rigid-belt estimate) and ``<channel>.valid`` (0/1) says which samples
the laser measured.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hw.actuators import ActuatorStatus, Actuators
from hw.limits import LimitViolation, check_feedback, check_plan, command_matrix
from hw.protocol import Reason, RigState
from hw.rigs import Encoder
from hw.runlog import RunLogWriter
from models.errors import TwinrigError
from models.signal import ChebyshevLowPass, differentiate
from models.validate import non_negative, positive
from planners.plan import Plan
from sim.run import JointTrace, Run


class RunStopped(TwinrigError):
    """The run ended before its last sample; the message says why.

    Attributes:
        status: the rig's last status. reason: :class:`hw.protocol.Reason`. received: samples
        measured. log: path of the run log (readable up to the stop).
    """

    def __init__(self, status: ActuatorStatus, received: int, total: int,
                 log: Path | None) -> None:
        self.status, self.reason, self.received, self.log = status, status.reason, received, log
        where = f"; log: {log}" if log else ""
        super().__init__(f"run stopped after {received} of {total} samples: "
                         f"{status.reason.name}: {status.text}{where}")


@dataclass(frozen=True)
class RunOptions:
    """How :func:`run_plan` drives the actuators.

    Attributes:
        settle: hold the last set-point this much longer, s.
        deadline: give up (controlled stop) after this much wall time, s (None: from the
            plan duration: 30 s + 20 × duration; a bound so nothing hangs).
        drain: after a stop, keep reading feedback this long, s (to log the stop ramp).
        lowpass: filter for derived accelerations (None: the rig's Chebyshev cut-off).
        read_timeout: longest wait in one read, s.
        check_feedback: check every measured sample against position range and following
            error (a violation stops the run).
    """

    settle: float = 0.0
    deadline: float | None = None
    drain: float = 0.5
    lowpass: ChebyshevLowPass | None = None
    read_timeout: float = 0.005
    check_feedback: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "settle", non_negative("settle", self.settle, "s"))
        object.__setattr__(self, "drain", non_negative("drain", self.drain, "s"))
        object.__setattr__(self, "read_timeout", positive("read_timeout", self.read_timeout, "s"))
        if self.deadline is not None:
            object.__setattr__(self, "deadline", positive("deadline", self.deadline, "s"))


def plan_commands(act: Actuators, plan: Plan, settle: float = 0.0) -> np.ndarray:
    """The plan's commands in the rig's joint order, held for ``settle`` s more: (N, n_joints)."""
    u = command_matrix(act.spec, plan.joints, plan.commands())
    n_settle = int(math.ceil(settle / plan.ts - 1e-9)) if settle > 0 else 0
    if n_settle:
        u = np.vstack([u, np.repeat(u[-1:], n_settle, axis=0)])
    return u


def run_plan(plan: Plan, act: Actuators, options: RunOptions | None = None,
             log: str | Path | None = None,
             progress: Callable[[float], None] | None = None) -> Run:
    """Play ``plan`` through ``act`` (configured here if it is not yet) and return the Run.

    Raises:
        LimitViolation: pre-flight refusal (nothing moved) or a set-point beyond a limit.
        RunStopped: the run stopped early (reason in the message; log readable).
    """
    opt = options or RunOptions()
    spec = act.spec
    u = plan_commands(act, plan, opt.settle)
    check_plan(spec, spec.joints, u, plan.ts)
    N = u.shape[0]
    nc = spec.n_channels
    vals = np.full((N, nc), np.nan)
    valid = np.zeros((N, nc), bool)
    got = np.zeros(N, bool)
    exact_v = exact_a = None
    extras: dict[str, np.ndarray] = {}
    if act.lifecycle.value == "unconfigured":
        act.configure()
    writer = None
    log_path = Path(log) if log else None
    if log_path:
        writer = RunLogWriter(log_path, {"role": "adapter", **spec.as_dict(),
                                         "backend": act.backend, "samples": N,
                                         "plan_rig": plan.rig, "planner": plan.planner})
    deadline = opt.deadline if opt.deadline is not None else 30.0 + 20.0 * N * plan.ts
    t_wall0 = time.perf_counter()
    t_end = time.monotonic() + deadline
    status: ActuatorStatus | None = None
    stop_reason: tuple[Reason, str] | None = None
    received = 0
    try:
        m = max(1, min(N, act.capacity))
        act.activate(N, u[:m], final=u[-1])
        if writer:
            writer.event("start", total=N)
        nxt = m
        chunk = max(1, N // 20)
        while True:
            if nxt < N:
                n = act.space()
                if n > 0:
                    nxt += act.write(nxt, u[nxt:nxt + n])
            fb = act.read(timeout=opt.read_timeout)
            if fb is not None and fb.count:
                lo, hi = fb.first, min(fb.first + fb.count, N)
                if hi > lo:
                    sl = slice(0, hi - lo)
                    vals[lo:hi], valid[lo:hi], got[lo:hi] = fb.values[sl], fb.valid[sl], True
                    if fb.velocity is not None:
                        if exact_v is None:
                            exact_v, exact_a = np.full((N, nc), np.nan), np.full((N, nc), np.nan)
                        exact_v[lo:hi], exact_a[lo:hi] = fb.velocity[sl], fb.acceleration[sl]
                    for k, v in fb.extra.items():
                        extras.setdefault(k, np.full(N, np.nan))[lo:hi] = v[sl]
                    received = max(received, hi)
                if writer:
                    cmd = np.full((fb.count, spec.n_joints), np.nan)
                    cmd[:hi - lo] = u[lo:hi] if hi > lo else cmd[:0]
                    states = fb.state
                    st = RigState(int(states[0])).name if states is not None else "RUNNING"
                    writer.samples_batch(fb.first, cmd, fb.values, fb.valid, st)
                if opt.check_feedback and hi > lo:
                    try:
                        for k in range(lo, hi):
                            check_feedback(spec, k, u[k], vals[k], valid[k], what="run")
                    except LimitViolation as e:
                        stop_reason = (Reason.LIMIT, str(e))
                        act.stop(str(e), Reason.LIMIT)
                if progress is not None and received % chunk == 0:
                    progress(received / N)
            status = act.status()
            if stop_reason is None and status.stopped:
                stop_reason = (status.reason, status.text)
            if stop_reason is not None:
                _drain(act, writer, opt.drain, u, N)
                break
            if received >= N and got.all():
                break
            if time.monotonic() > t_end:
                stop_reason = (Reason.FEEDBACK, f"run deadline of {deadline:g} s passed with "
                               f"{received} of {N} samples measured")
                act.stop(stop_reason[1], Reason.FEEDBACK)
                break
        status = act.deactivate()
    except BaseException as e:
        if writer:
            writer.event("abort", error=f"{type(e).__name__}: {e}")
            writer.close()
        if act.lifecycle.value == "active":
            try:
                act.estop(f"adapter aborted: {type(e).__name__}")
                act.deactivate()
            except Exception:
                pass
        raise
    wall = time.perf_counter() - t_wall0
    if stop_reason is not None:
        st = ActuatorStatus(RigState.STOPPED, stop_reason[0], stop_reason[1],
                            status.played if status else 0)
        if writer:
            writer.event("stop", reason=stop_reason[0].name, text=stop_reason[1],
                         received=received)
            writer.close()
        raise RunStopped(st, int(got.sum()), N, log_path)
    if writer:
        writer.event("end", received=int(got.sum()), wall_time=wall)
        writer.close()
    return _build_run(plan, act, u, vals, valid, exact_v, exact_a, extras, opt, wall)


def _drain(act: Actuators, writer: RunLogWriter | None, drain: float, u: np.ndarray, N: int) -> None:
    """Log what the rig still reports after a stop (its stop ramp), for up to ``drain`` s."""
    t_end = time.monotonic() + drain
    while time.monotonic() < t_end:
        fb = act.read(timeout=0.01)
        if fb is None:
            continue
        if writer:
            cmd = np.full((fb.count, act.spec.n_joints), np.nan)
            st = RigState(int(fb.state[0])).name if fb.state is not None else "STOPPING"
            writer.samples_batch(fb.first, cmd, fb.values, fb.valid, st)


def _build_run(plan: Plan, act: Actuators, u: np.ndarray, vals: np.ndarray, valid: np.ndarray,
               exact_v: np.ndarray | None, exact_a: np.ndarray | None,
               extras: dict[str, np.ndarray], opt: RunOptions, wall: float) -> Run:
    spec = act.spec
    N = u.shape[0]
    t = np.arange(N) * plan.ts
    lowpass = opt.lowpass or ChebyshevLowPass(min(spec.lowpass_hz, 0.45 / plan.ts))
    joints: dict[str, JointTrace] = {}
    extra: dict[str, np.ndarray] = {}
    first_encoder = next(i for i, c in enumerate(spec.channels) if isinstance(c, Encoder))
    for i, ch in enumerate(spec.channels):
        x = vals[:, i].copy()
        if not valid[:, i].all():
            extra[f"{ch.name}.valid"] = valid[:, i].astype(float)
            x[~valid[:, i]] = vals[~valid[:, i], first_encoder]
        if exact_v is not None:
            v, a = exact_v[:, i].copy(), exact_a[:, i].copy()
        else:
            der = differentiate(x, plan.ts, lowpass if N > 3 * (2 * 2 + 1) + 1 else None)
            v, a = der.velocity, der.acceleration
        cmd = u[:, spec.joints.index(ch.joint)].copy() if ch.joint in spec.joints else None
        joints[ch.joint] = JointTrace(x, v, a, cmd)
    for k, v in extras.items():
        extra[k] = v
    measured = exact_v is None
    meta = {"backend": act.backend, "scene": spec.scene, "control_period": plan.ts,
            "settle": opt.settle, "wall_time": wall, "plan_planner": plan.planner,
            "measured": measured,
            "derivatives": (f"numerical differentiation + Chebyshev low-pass "
                            f"{lowpass.cutoff_hz:g} Hz (order {lowpass.order}, "
                            f"{lowpass.ripple_db:g} dB)") if measured else "exact (simulator)",
            "resolution": {c.name: c.resolution for c in spec.channels} if measured else {}}
    return Run(plan.rig, t, joints, spec.joints, extra, {}, meta)
