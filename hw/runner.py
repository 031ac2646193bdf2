"""Run a plan through any :class:`hw.actuators.Actuators` and return a :class:`sim.run.Run`.

:func:`run_plan` is the one way a plan is played, whatever is behind the interface:

1. pre-flight: :func:`hw.limits.check_plan` refuses a plan that breaks a rig limit, naming
   the joint, the sample and the limit, before anything is configured;
2. the run log is opened (:class:`AttemptLog`: what is attempted, before anything is sent, so
   that a rig that cannot be reached still leaves a log saying why); configure, activate with
   the first set-points, then keep the rig's buffer filled (:meth:`Actuators.space`) while
   reading feedback;
3. every measured sample is checked (position range, following error) and written to the
   run log as it arrives (:mod:`hw.runlog`);
4. a stop (requested, by the rig's watchdog, or by a check here) ends the run with
   :class:`RunStopped`, which carries the reason and the log path;
5. the Run: the measured positions; velocities and accelerations exact when the backend
   has them (the simulator), else derived the thesis's way: velocity and acceleration by
   numerical differentiation, then the 4th-order Chebyshev low-pass (``lowpass``, default the
   rig's 100 Hz belt / 20 Hz arms and gantries) on both (``filter_velocity``).

Pre-flight (:func:`preflight`, before anything is configured) also checks the derivative
filter: a cut-off at or above the Nyquist frequency 1/(2T), or a run too short for the
zero-phase filter, is refused then, not after the rig moved. The rig's default cut-off is
refused the same way (never clipped). On a backend with exact derivatives (the simulator) a
given ``lowpass`` is still checked but not applied; the Run's meta says so.

Reading (issue 5 says "velocity and acceleration ... numerical differentiation, then a
4th-order Chebyshev low-pass"; the thesis filtered the acceleration, sec. 2.5): the velocity
is filtered too by default, since one encoder pulse per sample is 2π/8192/125 µs ≈ 6.1 rad/s
of velocity on the belt, so unfiltered derived velocities are quantisation noise.

A channel that is not a commanded joint (the belt's laser on ``belt.load``) is a measured
joint of the Run; where the laser is out of range the column holds the motor encoder's
reading instead (the rigid-belt estimate) and ``<channel>.valid`` (0/1) says which samples
the laser measured.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from hw.actuators import ActuatorStatus, Actuators, FeedbackBatch
from hw.limits import LimitViolation, PlanCheck, check_feedback, check_plan, command_matrix
from hw.protocol import Reason, RigState
from hw.rigs import Encoder, RigSpec
from hw.runlog import LogWriteError, RunLogWriter, check_log_path, log_header
from models.errors import ParameterError, TwinrigError
from models.signal import ChebyshevLowPass, differentiate
from models.validate import non_negative, positive
from planners.plan import Plan, check_sample_count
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
        lowpass: filter of the derived velocities and accelerations of a measured run
            (None: the rig's Chebyshev cut-off ``spec.lowpass_hz``). Checked before the run.
        filter_velocity: low-pass the derived velocity as well as the acceleration (default
            True; False keeps the raw central-difference velocity).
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
    filter_velocity: bool = True

    def __post_init__(self) -> None:
        if self.lowpass is not None and not isinstance(self.lowpass, ChebyshevLowPass):
            raise ParameterError(f"lowpass must be a ChebyshevLowPass or None, got "
                                 f"{type(self.lowpass).__name__}")
        object.__setattr__(self, "settle", non_negative("settle", self.settle, "s"))
        object.__setattr__(self, "drain", non_negative("drain", self.drain, "s"))
        object.__setattr__(self, "read_timeout", positive("read_timeout", self.read_timeout, "s"))
        if self.deadline is not None:
            object.__setattr__(self, "deadline", positive("deadline", self.deadline, "s"))


@dataclass(frozen=True)
class Preflight:
    """What :func:`preflight` established before anything moves.

    Attributes:
        commands: (N, n_joints) the set-points in the rig's joint order, settle included.
        check: the plan's peak commanded velocity and acceleration per joint.
        lowpass: the filter a measured run's derivatives get (None: the backend's
            derivatives are exact).
        lowpass_ignored: a ``lowpass`` was given but the backend's derivatives are exact, so
            it is not applied (the CLI says so).
    """

    commands: np.ndarray
    check: PlanCheck
    lowpass: ChebyshevLowPass | None
    lowpass_ignored: bool


def check_cutoff(spec: RigSpec, ts: float, lowpass: ChebyshevLowPass | None) -> ChebyshevLowPass:
    """``lowpass`` (default: the rig's ``lowpass_hz``) if its cut-off is below the Nyquist
    frequency 1/(2·ts); ParameterError otherwise (never clipped)."""
    lp = lowpass if lowpass is not None else ChebyshevLowPass(spec.lowpass_hz)
    nyq = 0.5 / ts
    if not lp.cutoff_hz < nyq:
        what = ("lowpass cut-off" if lowpass is not None else
                f"the {spec.name} rig's default low-pass cut-off (RigSpec.lowpass_hz)")
        raise ParameterError(f"{what} must be < the Nyquist frequency {nyq:g} Hz of the "
                             f"sampling time {ts:g} s, got {lp.cutoff_hz:g} Hz")
    return lp


def derivative_filter(spec: RigSpec, ts: float, n: int, lowpass: ChebyshevLowPass | None = None,
                      filter_velocity: bool = True) -> ChebyshevLowPass:
    """The low-pass a measured run of ``n`` samples at ``ts`` s gets, checked now: the
    cut-off (:func:`check_cutoff`) and that the filter applies to ``n`` samples (a dry run
    on zeros, so every rule of :func:`models.signal.differentiate` is checked)."""
    lp = check_cutoff(spec, ts, lowpass)
    try:
        differentiate(np.zeros(n), ts, lp, filter_velocity=filter_velocity)
    except ParameterError as e:
        raise ParameterError(f"the derivatives of a measured run of {n} samples cannot be "
                             f"filtered by the {lp.cutoff_hz:g} Hz low-pass: {e}") from None
    return lp


def preflight(plan: Plan, spec: RigSpec, options: "RunOptions | None" = None,
              exact_derivatives: bool = False) -> Preflight:
    """Everything :func:`run_plan` checks before anything moves (no actuator needed):
    the plan against the rig's limits (:func:`hw.limits.check_plan`) and the derivative
    filter (:func:`derivative_filter`; on a backend with ``exact_derivatives`` a given
    ``lowpass`` is checked against Nyquist only, since it is not applied).

    Raises:
        LimitViolation: the plan breaks a limit (joint, sample, value, limit, rule).
        ParameterError: bad sampling time, joints, or derivative filter.
    """
    opt = options or RunOptions()
    n_settle = int(math.ceil(opt.settle / plan.ts - 1e-9)) if opt.settle > 0 else 0
    check_sample_count("run (plan + settle)", (plan.n - 1 + n_settle) * plan.ts, plan.ts)
    u = _commands(spec, plan, opt.settle)
    chk = check_plan(spec, spec.joints, u, plan.ts)
    if exact_derivatives:
        if opt.lowpass is not None:
            check_cutoff(spec, plan.ts, opt.lowpass)
        return Preflight(u, chk, None, opt.lowpass is not None)
    lp = derivative_filter(spec, plan.ts, u.shape[0], opt.lowpass, opt.filter_velocity)
    return Preflight(u, chk, lp, False)


def _commands(spec: RigSpec, plan: Plan, settle: float) -> np.ndarray:
    u = command_matrix(spec, plan.joints, plan.commands())
    n_settle = int(math.ceil(settle / plan.ts - 1e-9)) if settle > 0 else 0
    if n_settle:
        u = np.vstack([u, np.repeat(u[-1:], n_settle, axis=0)])
    return u


def plan_commands(act: Actuators, plan: Plan, settle: float = 0.0) -> np.ndarray:
    """The plan's commands in the rig's joint order, held for ``settle`` s more: (N, n_joints)."""
    return _commands(act.spec, plan, settle)


class StopCause(NamedTuple):
    """Why a run ended early: the reason code and its text."""

    reason: Reason
    text: str


@dataclass
class _Measurements:
    """What the run has measured so far, by sample index (arrays of the run's length N)."""

    vals: np.ndarray                        # (N, n_channels) readings, NaN where missing
    valid: np.ndarray                       # (N, n_channels) whether each is a measurement
    got: np.ndarray                         # (N,) which samples arrived
    exact_v: np.ndarray | None = None       # (N, n_channels) exact velocity (a simulator)
    exact_a: np.ndarray | None = None       # (N, n_channels) exact acceleration
    extras: dict[str, np.ndarray] = field(default_factory=dict)   # (N,) each
    received: int = 0                       # one past the highest sample index stored

    @classmethod
    def empty(cls, n: int, nc: int) -> "_Measurements":
        return cls(np.full((n, nc), np.nan), np.zeros((n, nc), bool), np.zeros(n, bool))

    def store(self, fb: FeedbackBatch) -> tuple[int, int]:
        """Keep the batch's samples that belong to the run; returns their range [lo, hi)."""
        n, nc = self.got.size, self.vals.shape[1]
        lo, hi = fb.first, min(fb.first + fb.count, n)
        if hi <= lo:
            return lo, lo
        sl = slice(0, hi - lo)
        self.vals[lo:hi], self.valid[lo:hi], self.got[lo:hi] = fb.values[sl], fb.valid[sl], True
        if fb.velocity is not None and fb.acceleration is not None:
            if self.exact_v is None or self.exact_a is None:
                self.exact_v, self.exact_a = np.full((n, nc), np.nan), np.full((n, nc), np.nan)
            self.exact_v[lo:hi], self.exact_a[lo:hi] = fb.velocity[sl], fb.acceleration[sl]
        for k, v in fb.extra.items():
            self.extras.setdefault(k, np.full(n, np.nan))[lo:hi] = v[sl]
        self.received = max(self.received, hi)
        return lo, hi


class _RunSession:
    """One run of :func:`run_plan`: the set-points going out, the feedback coming in, the
    checks and the log, and why it ended (``stop``)."""

    def __init__(self, plan: Plan, act: Actuators, opt: RunOptions, pf: Preflight,
                 log: "AttemptLog | None", owned: bool,
                 progress: Callable[[float], None] | None) -> None:
        self.plan, self.act, self.opt, self.pf = plan, act, opt, pf
        self.spec = act.spec
        self.u = pf.commands
        self.N = self.u.shape[0]
        self.m = _Measurements.empty(self.N, self.spec.n_channels)
        self.log_path = log.path if log is not None else None
        self.progress = progress
        self.writer = log
        self._owned = owned        # this session closes the log (else its caller does)
        self.stop: StopCause | None = None
        self.status: ActuatorStatus | None = None
        self.next_write = 0
        self.chunk = max(1, self.N // 20)
        self.deadline = (opt.deadline if opt.deadline is not None
                         else 30.0 + 20.0 * self.N * plan.ts)

    # ------------------------------------------------------------------ phases
    def close_log(self) -> None:
        if self.writer is not None and self._owned:
            self.writer.close()

    def start(self) -> None:
        """Activate with as many set-points as the rig buffers."""
        m = max(1, min(self.N, self.act.capacity))
        self.act.activate(self.N, self.u[:m], final=self.u[-1])
        if self.writer:
            self.writer.event("start", total=self.N)
        self.next_write = m

    def feed(self) -> None:
        """Keep the rig's buffer filled ahead."""
        if self.next_write < self.N:
            n = self.act.space()
            if n > 0:
                self.next_write += self.act.write(self.next_write,
                                                  self.u[self.next_write:self.next_write + n])

    def take(self, fb: FeedbackBatch) -> None:
        """Store, log and check one batch of feedback."""
        lo, hi = self.m.store(fb)
        if self.writer:
            cmd = np.full((fb.count, self.spec.n_joints), np.nan)
            cmd[:hi - lo] = self.u[lo:hi] if hi > lo else cmd[:0]
            st = RigState(int(fb.state[0])).name if fb.state is not None else "RUNNING"
            self.writer.samples_batch(fb.first, cmd, fb.values, fb.valid, st)
        if self.opt.check_feedback and hi > lo:
            try:
                for k in range(lo, hi):
                    check_feedback(self.spec, k, self.u[k], self.m.vals[k], self.m.valid[k],
                                   what="run")
            except LimitViolation as e:
                self._stop(Reason.LIMIT, str(e))
        if self.progress is not None and self.m.received % self.chunk == 0:
            self.progress(self.m.received / self.N)

    def _stop(self, reason: Reason, text: str) -> None:
        self.stop = StopCause(reason, text)
        self.act.stop(text, reason)

    def check(self) -> bool:
        """Whether the run is over: a failed log or a stop (ours or the rig's), all samples
        measured, or the deadline."""
        if self.writer is not None and self.writer.failed is not None and self.stop is None:
            self._stop(Reason.LOG, f"the run log cannot be written: {self.writer.failed}")
        self.status = self.act.status()
        if self.stop is None and self.status.stopped:
            self.stop = StopCause(self.status.reason, self.status.text)
        if self.stop is not None:
            _drain(self.act, self.writer, self.opt.drain, self.u, self.N)
            return True
        if self.m.received >= self.N and self.m.got.all():
            return True
        if time.monotonic() > self.t_end:
            self._stop(Reason.FEEDBACK, f"run deadline of {self.deadline:g} s passed with "
                                        f"{self.m.received} of {self.N} samples measured")
            return True
        return False

    def loop(self) -> None:
        self.t_end = time.monotonic() + self.deadline
        self.start()
        while True:
            self.feed()
            fb = self.act.read(timeout=self.opt.read_timeout)
            if fb is not None and fb.count:
                self.take(fb)
            if self.check():
                break
        self.status = self.act.deactivate()

    def abort(self, e: BaseException) -> None:
        """Anything unexpected: log it, e-stop the rig, leave it inactive."""
        if self.writer:
            self.writer.abort(e)
            self.close_log()
        if self.act.lifecycle.value == "active":
            try:
                self.act.estop(f"adapter aborted: {type(e).__name__}")
                self.act.deactivate()
            except Exception:
                pass

    def finish(self, wall: float) -> None:
        """Close the log; RunStopped if the run ended early."""
        if self.stop is not None:
            st = ActuatorStatus(RigState.STOPPED, self.stop.reason, self.stop.text,
                                self.status.played if self.status else 0)
            if self.writer:
                self.writer.event("stop", reason=self.stop.reason.name, text=self.stop.text,
                                  received=self.m.received)
                self.close_log()
            raise RunStopped(st, int(self.m.got.sum()), self.N, self.log_path)
        if self.writer:
            self.writer.event("end", received=int(self.m.got.sum()), wall_time=wall)
            self.close_log()


def run_plan(plan: Plan, act: Actuators, options: RunOptions | None = None,
             log: "str | Path | AttemptLog | None" = None,
             progress: Callable[[float], None] | None = None) -> Run:
    """Play ``plan`` through ``act`` (configured here if it is not yet) and return the Run.

    ``log``: a path: the run log is opened there after the pre-flight and before ``act`` is
    configured, so that a rig that cannot be reached leaves a log saying what was attempted
    and why it ended (:class:`AttemptLog`), and closed at the end; an :class:`AttemptLog`:
    its caller's (which may hold more of the attempt, e.g. an approach move) — written to,
    not closed.

    Raises:
        LimitViolation: pre-flight refusal (nothing moved) or a set-point beyond a limit.
        ParameterError: pre-flight refusal of the derivative filter (nothing moved).
        RunStopped: the run stopped early (reason in the message; log readable).
    """
    opt = options or RunOptions()
    pf = preflight(plan, act.spec, opt, act.exact_derivatives)
    owned = not isinstance(log, AttemptLog)
    attempt = (log if isinstance(log, AttemptLog) else
               AttemptLog(check_log_path(log), plan, act, pf.commands.shape[0]) if log else None)
    session = _RunSession(plan, act, opt, pf, attempt, owned, progress)
    try:
        if act.lifecycle.value == "unconfigured":
            if attempt is not None:
                attempt.configure(act)
            else:
                act.configure()
        t_wall0 = time.perf_counter()
        session.loop()
    except BaseException as e:
        session.abort(e)
        raise
    wall = time.perf_counter() - t_wall0
    session.finish(wall)
    m = session.m
    return _build_run(plan, act, pf.commands, m.vals, m.valid, m.exact_v, m.exact_a, m.extras,
                      opt, wall, pf)


#: The events that end an attempt's log: the run ended, stopped, or was aborted.
ENDING_EVENTS = ("end", "stop", "abort")


def run_log_header(plan: Plan, act: Actuators, samples: int) -> dict[str, Any]:
    """The run log's header (:func:`hw.runlog.log_header`, role ``adapter``): the rig, the
    backend and its peer (:meth:`hw.actuators.Actuators.link`), the plan, how many samples
    (settle included), when, which process, the versions."""
    return log_header("adapter", act.spec.as_dict(), backend=act.backend, **act.link(),
                      samples=int(samples), plan_rig=plan.rig, planner=plan.planner)


class AttemptLog:
    """The run log of one attempt to run a plan on a rig, opened before anything is sent.

    Its header says what is attempted (:func:`run_log_header`: backend, peer, plan, time,
    versions) before the backend connects; each step follows as an event when it happens
    (``configure`` — ``configured``, ``start``, the samples, ``end`` or ``stop``); and whatever
    ends the attempt early — a rig nobody answers, a refusal, Ctrl-C, an error of this process
    — is an ``abort`` event naming it (:meth:`abort`; as a context manager on any exception).
    A kill of the process leaves the header and the events written so far (every line goes to
    the OS as it is written, :class:`hw.runlog.RunLogWriter`). A write the OS refuses does not
    raise here: :attr:`failed` holds it and the run turns it into a controlled stop.

    Args:
        path: the log file (checked by the caller, :func:`hw.runlog.check_log_path`).
        plan, act: what is attempted. samples: the run's set-points, settle included.
    """

    def __init__(self, path: str | Path, plan: Plan, act: Actuators, samples: int) -> None:
        self.path = Path(path)
        self._w = _Log(RunLogWriter(self.path, run_log_header(plan, act, samples)))
        #: the ending event written (:data:`ENDING_EVENTS`), or None while the attempt runs
        self.ended: str | None = None
        self._logged_error: BaseException | None = None

    @property
    def failed(self) -> LogWriteError | None:
        return self._w.failed

    def event(self, what: str, **fields: Any) -> None:
        self._w.event(what, **fields)
        if what in ENDING_EVENTS:
            self.ended = what

    def samples_batch(self, first: int, cmd: np.ndarray | None, meas: np.ndarray,
                      valid: np.ndarray, state: str = "") -> None:
        self._w.samples_batch(first, cmd, meas, valid, state)

    def configure(self, act: Actuators) -> None:
        """``act.configure()`` between a ``configure`` event and a ``configured`` one (its
        failure is the caller's to log: :meth:`abort`)."""
        self.event("configure", backend=act.backend)
        act.configure()
        self.event("configured", capacity=int(act.capacity))

    def abort(self, e: BaseException, **fields: Any) -> None:
        """Log why the attempt ended early (``abort`` with the error and ``fields``;
        ``error`` when the run had already ended and something after it failed). Once per
        error."""
        if e is self._logged_error:
            return
        self._logged_error = e
        text = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        if self.ended is None:
            self.event("abort", error=text, **fields)
        else:
            self.event("error", error=text, after=self.ended, **fields)

    def close(self) -> None:
        self._w.close()

    def __enter__(self) -> "AttemptLog":
        return self

    def __exit__(self, typ: type[BaseException] | None, e: BaseException | None,
                 tb: object) -> None:
        if e is not None and not isinstance(e, RunStopped):   # a stop is logged as "stop"
            self.abort(e)
        self.close()


class _Log:
    """The run log as the runner uses it: a write that fails (disk full) does not raise here;
    the writer keeps the error (``failed``) and the run loop turns it into a controlled stop
    naming the file."""

    def __init__(self, w: RunLogWriter) -> None:
        self._w = w

    @property
    def failed(self) -> LogWriteError | None:
        return self._w.failed

    def __getattr__(self, name: str):
        fn = getattr(self._w, name)

        def call(*a, **kw):
            try:
                return fn(*a, **kw)
            except LogWriteError:
                return None
        return call


def _drain(act: Actuators, writer: "AttemptLog | None", drain: float, u: np.ndarray, N: int) -> None:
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
               extras: dict[str, np.ndarray], opt: RunOptions, wall: float,
               pf: Preflight) -> Run:
    spec = act.spec
    N = u.shape[0]
    t = np.arange(N) * plan.ts
    measured = exact_v is None
    lowpass = pf.lowpass
    if measured and lowpass is None:  # a backend that promised exact derivatives sent none
        lowpass = derivative_filter(spec, plan.ts, N, opt.lowpass, opt.filter_velocity)
    joints: dict[str, JointTrace] = {}
    extra: dict[str, np.ndarray] = {}
    first_encoder = next(i for i, c in enumerate(spec.channels) if isinstance(c, Encoder))
    for i, ch in enumerate(spec.channels):
        x = vals[:, i].copy()
        if not valid[:, i].all():
            extra[f"{ch.name}.valid"] = valid[:, i].astype(float)
            x[~valid[:, i]] = vals[~valid[:, i], first_encoder]
        if exact_v is not None:
            assert exact_a is not None   # exact velocity and acceleration come together
            v, a = exact_v[:, i].copy(), exact_a[:, i].copy()
        else:
            der = differentiate(x, plan.ts, lowpass, filter_velocity=opt.filter_velocity)
            v, a = der.velocity, der.acceleration
        cmd = u[:, spec.joints.index(ch.joint)].copy() if ch.joint in spec.joints else None
        joints[ch.joint] = JointTrace(x, v, a, cmd)
    for k, v in extras.items():
        extra[k] = v
    lowpass_hz: float | None = None
    if measured:
        assert lowpass is not None   # the preflight's, or derivative_filter's just above
        lowpass_hz = lowpass.cutoff_hz
        derivatives = (f"velocity and acceleration by numerical differentiation (central "
                       f"differences), then a Chebyshev type-I low-pass {lowpass.cutoff_hz:g} Hz "
                       f"(order {lowpass.order}, {lowpass.ripple_db:g} dB, "
                       f"{'zero phase' if lowpass.zero_phase else 'causal'}) on "
                       f"{'both' if opt.filter_velocity else 'the acceleration only'}")
    else:
        derivatives = "exact (simulator)"
        if opt.lowpass is not None:
            derivatives += (f"; the requested {opt.lowpass.cutoff_hz:g} Hz low-pass was not "
                            f"applied")
    meta = {"backend": act.backend, "scene": spec.scene, "control_period": plan.ts,
            "settle": opt.settle, "wall_time": wall, "plan_planner": plan.planner,
            "measured": measured, "derivatives": derivatives,
            "lowpass_hz": lowpass_hz,
            "filter_velocity": bool(opt.filter_velocity) if measured else None,
            "resolution": {c.name: c.resolution for c in spec.channels} if measured else {}}
    timing = act.timing()
    if timing:
        meta["rig_timing"] = timing
    return Run(plan.rig, t, joints, spec.joints, extra, {}, meta)
