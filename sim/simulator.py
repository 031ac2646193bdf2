"""Play position set-points into a MuJoCo scene as zero-order hold with whole substeps.

The control period (the plan's sampling time, e.g. 125 µs on the belt machine) must be a
whole multiple of the physics step (the dm_control rule); each command is held for that many
``mj_step`` substeps. At every control instant t_k the simulator records the state at t_k
(position and velocity, exact) and the acceleration just after command k is applied (the
right limit: a ZOH input makes the acceleration jump at each sample), then advances.
Any MuJoCo warning aborts the run with :class:`sim.scene.SimulationError`.

How :func:`simulate` plays a plan (the samples are the same either way, bit for bit):
- with the Euler and implicit integrators (the arm and gantry scenes) it hands the whole
  command sequence to one ``mujoco.batch.Batch.rollout`` on the calling thread: every substep
  is an ``mj_step``, and the acceleration and forces recorded after a command's first substep
  are those of that step's own forward pass at t_k, so no Python runs per command;
- with RK4 (the belt) the later stages of ``mj_RungeKutta`` overwrite those fields, so it runs
  the forward pass at t_k itself, records, then integrates (``mj_step`` without computing the
  forward pass twice), in a Python loop that does nothing else per command.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import mujoco
import mujoco.batch
import numpy as np

from models.errors import ParameterError
from models.validate import non_negative, positive
from planners.plan import Plan, check_sample_count
from sim.run import JointTrace, Run
from sim.scene import Scene, SceneError, check_warnings

#: How often (control periods) the run checks MuJoCo's warning counters.
WARNING_CHECK_EVERY = 200

_QPOS_QVEL = int(mujoco.mjtState.mjSTATE_QPOS) | int(mujoco.mjtState.mjSTATE_QVEL)
_RK4 = int(mujoco.mjtIntegrator.mjINT_RK4)

#: Integrators whose ``mj_step`` leaves ``qacc`` and ``actuator_force`` as its own forward pass
#: computed them at the start of the step (RK4's later stages overwrite them).
_ROLLOUT_INTEGRATORS = frozenset(int(i) for i in (
    mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
    mujoco.mjtIntegrator.mjINT_IMPLICITFAST))


def _integrator(model: mujoco.MjModel) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
    """The integration half of ``mj_step`` for the model's integrator.

    ``mj_step`` is checkPos, checkVel, forward, checkAcc, then this. The simulator calls the
    first four itself at every command (it records the accelerations and forces they compute)
    and then this, so no forward pass is computed twice.
    """
    kind = int(model.opt.integrator)
    if kind == int(mujoco.mjtIntegrator.mjINT_EULER):
        return mujoco.mj_Euler
    if kind == _RK4:
        return lambda m, d: mujoco.mj_RungeKutta(m, d, 4)
    if kind in (int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        return mujoco.mj_implicit
    raise SceneError(f"unsupported integrator {mujoco.mjtIntegrator(kind).name}")


def _forward_checked(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """The first half of ``mj_step``: state checks and the forward pass."""
    mujoco.mj_checkPos(m, d)
    mujoco.mj_checkVel(m, d)
    mujoco.mj_forward(m, d)
    mujoco.mj_checkAcc(m, d)


def substeps_for(control_period: float, physics_dt: float) -> int:
    """Number of physics steps per control period; ParameterError unless it is whole."""
    control_period = positive("control_period", control_period, "s")
    n = control_period / physics_dt
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-6 * n:
        raise ParameterError(
            f"the control period {control_period:g} s must be a whole multiple of the physics "
            f"step {physics_dt:g} s (got {n:.6g} steps)")
    return k


def _home_keyframe(m: mujoco.MjModel) -> int:
    """Index of the scene's ``home`` keyframe (``home`` or ``<prefix>.home``), or -1."""
    for k in range(m.nkey):
        if m.key(k).name.split(".")[-1] == "home":
            return k
    return -1


def _place_at_rest(m: mujoco.MjModel, act_qadr: np.ndarray, qpos: np.ndarray, ctrl: np.ndarray,
                   c: np.ndarray) -> None:
    """Every actuated joint at its command ``c`` (written into ``qpos`` and ``ctrl``, an
    MjData's or a batch row's); a passive joint coupled to an actuated one (the belt's load)
    starts aligned with it, so the rig is at rest: the scene's keyframe defines the rest
    offsets."""
    qpos[act_qadr] = c
    ctrl[:] = c
    _align_passive(m, act_qadr, qpos)


def _align_passive(m: mujoco.MjModel, act_qadr: np.ndarray, qpos: np.ndarray) -> None:
    """Joints not driven by an actuator but tied to one by a fixed tendon (the belt) start at
    the tendon's rest length relative to the driven joint."""
    for t in range(m.ntendon):
        adr, num = m.tendon_adr[t], m.tendon_num[t]
        if num != 2 or int(m.wrap_type[adr]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
            continue
        j0, j1 = m.wrap_objid[adr], m.wrap_objid[adr + 1]
        c0, c1 = m.wrap_prm[adr], m.wrap_prm[adr + 1]
        q0, q1 = m.jnt_qposadr[j0], m.jnt_qposadr[j1]
        rest = float(m.tendon_lengthspring[t, 0])
        if q0 in act_qadr and q1 not in act_qadr:
            qpos[q1] = (rest - c0 * qpos[q0]) / c1
        elif q1 in act_qadr and q0 not in act_qadr:
            qpos[q0] = (rest - c1 * qpos[q1]) / c0


def _checked_command(command: np.ndarray, scene: Scene) -> np.ndarray:
    c = np.asarray(command, dtype=float).reshape(-1)
    n = len(scene.actuator_names)
    if c.shape != (n,):
        raise ParameterError(f"command must have {n} values "
                             f"({list(scene.actuator_names)}), got {c.shape[0]}")
    if not np.all(np.isfinite(c)):
        raise ParameterError(f"command must be finite, got {c.tolist()}")
    return c


@dataclass(frozen=True)
class SimState:
    """The rig's state at one instant.

    Attributes:
        t: time, s. q, qd: (n_joints,) positions and velocities in ``Scene.joint_names``
        order. qdd: (n_joints,) accelerations (right limit after the current command).
        force: (n_act,) actuator forces/torques, N or N·m.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    force: np.ndarray


class Simulator:
    """A scene stepped at a fixed control period with ZOH commands.

    Args:
        scene: the compiled scene.
        control_period: the command period, s (a whole multiple of the physics step).
    """

    def __init__(self, scene: Scene, control_period: float) -> None:
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(scene.model)
        self.control_period = positive("control_period", control_period, "s")
        self.substeps = substeps_for(control_period, scene.physics_dt)
        self._act_qadr = scene.qpos_adr[scene.actuator_joint]
        self._integrate = _integrator(scene.model)
        self._steps = 0
        self._fresh = False

    @property
    def n_actuators(self) -> int:
        return len(self.scene.actuator_names)

    def reset(self, command: np.ndarray | None = None,
              q: Mapping[str, float] | None = None) -> SimState:
        """Rest state: the ``home`` keyframe if the scene has one, then every actuated joint
        at ``command`` (so the run starts at rest on the first set-point), then ``q``."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        key = _home_keyframe(m)
        if key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        if command is not None:
            _place_at_rest(m, self._act_qadr, d.qpos, d.ctrl, self._check_command(command))
        if q is not None:
            for name, val in q.items():
                d.qpos[self.scene.qpos_adr[self.scene.joint_index(name)]] = val
        d.qvel[:] = 0.0
        d.time = 0.0
        self._steps = 0
        mujoco.mj_forward(m, d)
        self._fresh = False
        return self.state()

    def _check_command(self, command: np.ndarray) -> np.ndarray:
        return _checked_command(command, self.scene)

    def state(self) -> SimState:
        d, sc = self.data, self.scene
        return SimState(float(d.time), d.qpos[sc.qpos_adr].copy(), d.qvel[sc.dof_adr].copy(),
                        d.qacc[sc.dof_adr].copy(), d.actuator_force.copy())

    def apply(self, command: np.ndarray) -> None:
        """Set the command held from now on and refresh accelerations/forces (mj_forward)."""
        self.data.ctrl[:] = self._check_command(command)
        _forward_checked(self.model, self.data)
        self._fresh = True

    def advance(self) -> None:
        """Advance one control period with the current command held."""
        m, d = self.model, self.data
        if not self._fresh:
            _forward_checked(m, d)
        self._integrate(m, d)
        if self.substeps > 1:
            mujoco.mj_step(m, d, self.substeps - 1)
        self._fresh = False
        self._steps += 1
        if self._steps % WARNING_CHECK_EVERY == 0:
            check_warnings(self.data, f"in scene {self.scene.name!r}")

    def step(self, command: np.ndarray) -> SimState:
        """Apply ``command``, record the state at this instant, advance one period."""
        self.apply(command)
        s = self.state()
        self.advance()
        return s

    def check(self) -> None:
        check_warnings(self.data, f"in scene {self.scene.name!r}")


@dataclass(frozen=True)
class _Record:
    """What a run records at its n control instants, in MuJoCo's layout (views into the
    buffers the run wrote): ``state`` (n, nq + nv) positions then velocities, ``qacc`` (n, nv),
    ``force`` (n, nu)."""

    state: np.ndarray
    qacc: np.ndarray
    force: np.ndarray


def _progress_chunk(n: int) -> int:
    """Commands between two calls of the progress callback: it gets k/n for k = 0, chunk, ..."""
    return max(1, n // 20)


def _progress_blocks(n: int, progress: bool) -> list[tuple[int, int]]:
    """Commands [a, b) played in one go: all of them, or from one progress point to the next."""
    edges = set(range(0, n, _progress_chunk(n))) if progress else {0}
    e = sorted(edges | {n})
    return list(zip(e[:-1], e[1:]))


class _FieldShapes:
    """The template ``mujoco.batch.Batch`` reads field shapes and dtypes from.

    The batch makes an MjData for it on first use; an MjData allocates and clears the model's
    whole arena (13 MB for these scenes, ~0.4 ms: more than a short gantry plan takes to play).
    This holds the fields :func:`_play_rollout` binds and records; any other one it is asked for
    comes from a real MjData made then.
    """

    def __init__(self, m: mujoco.MjModel) -> None:
        self._model = m
        self.time = 0.0
        self.qpos, self.qvel = np.zeros(m.nq), np.zeros(m.nv)
        self.ctrl, self.qacc, self.actuator_force = np.zeros(m.nu), np.zeros(m.nv), np.zeros(m.nu)

    def __getattr__(self, name: str):  # only for names not set above
        if name.startswith("__"):
            raise AttributeError(name)
        data = self.__dict__.get("_data")
        if data is None:
            data = self.__dict__["_data"] = mujoco.MjData(self._model)
        return getattr(data, name)


def _play_rollout(scene: Scene, cmds: np.ndarray, sub: int, where: str,
                  progress: Callable[[float], None] | None) -> tuple[_Record, float]:
    """Play ``cmds`` (n, nu) in ctrl order, ``sub`` substeps each, by batch rollouts of one
    simulation on the calling thread. Returns the record and the wall time of the rollouts, s.

    The batch starts from the rest state :meth:`Simulator.reset` makes (the same calls on the
    batch's row) and runs ``mj_step`` at every substep with ctrl set from ``cmds``; it records
    after each substep the state and the forward pass's ``qacc`` and ``actuator_force`` (which
    describe the state before that substep, the instant t_k for a command's first). It stops
    stepping when a warning counter rises, which is then raised as in :func:`check_warnings`.
    """
    m = scene.model
    n, nq, nv = cmds.shape[0], m.nq, m.nv
    b = mujoco.batch.Batch(m, 1, 1)
    b._data = _FieldShapes(m)
    b.reset(keyframe=_home_keyframe(m), stage=int(mujoco.mjtStage.mjSTAGE_NONE))
    qpos, qvel = b.bind("qpos")[0], b.bind("qvel")[0]
    _place_at_rest(m, scene.qpos_adr[scene.actuator_joint], qpos, b.bind("ctrl")[0],
                   _checked_command(cmds[0], scene))
    qvel[:] = 0.0
    b.bind("time")[:] = 0.0
    # row j of ``states`` is the state after j substeps: the rest state, then the records
    states = np.empty((n * sub + 1, nq + nv))
    states[0, :nq], states[0, nq:] = qpos, qvel
    u = np.repeat(cmds, sub, axis=0)[None]
    out = {_QPOS_QVEL: states[1:].reshape(1, n * sub, nq + nv), "qacc": np.empty((1, n * sub, nv)),
           "actuator_force": np.empty((1, n * sub, m.nu))}
    warning = b.warning
    t0 = time.perf_counter()
    for a, e in _progress_blocks(n, progress is not None):
        if progress is not None:  # the blocks start at the progress points
            progress(a / n)
        sl = slice(a * sub, e * sub)
        try:
            b.rollout((e - a) * sub, u[:, sl], record=tuple(out),
                      out={k: v[:, sl] for k, v in out.items()})
        except mujoco.batch.SimulationError as err:  # an mju_error, as mj_step raises it
            raise mujoco.FatalError(f"{err} {where}") from None
        if warning.any():
            _raise_warned(b, m, where)
    wall = time.perf_counter() - t0
    rec = _Record(states[:n * sub:sub], out["qacc"][0, ::sub], out["actuator_force"][0, ::sub])
    return rec, wall


def _raise_warned(b: mujoco.batch.Batch, m: mujoco.MjModel, where: str) -> None:
    """The batch's simulation warned: raise :class:`SimulationError` from its data."""
    d = mujoco.MjData(m)
    b.get_data(0, d)
    check_warnings(d, where)


def _play_loop(scene: Scene, cmds: np.ndarray, ts: float, where: str,
               progress: Callable[[float], None] | None) -> tuple[_Record, float]:
    """Play ``cmds`` (n, nu) in ctrl order through a :class:`Simulator` with RK4.

    Per command: ctrl, (checkPos, checkVel when a command is one substep), forward and
    checkAcc, whose state, accelerations and forces are recorded, then ``mj_RungeKutta`` and
    ``mj_step`` for the other substeps: exactly ``mj_step`` without computing the forward
    pass twice (mj_step's checkPos/checkVel of the state at a command instant are left to the
    next substep's). The warning counters are read every :data:`WARNING_CHECK_EVERY`
    commands and at the end.
    """
    sim = Simulator(scene, ts)
    sim.reset(cmds[0])
    m, d, sub = sim.model, sim.data, sim.substeps
    if int(m.opt.integrator) != _RK4:
        raise SceneError(f"the stepwise loop is for RK4, scene {scene.name!r} uses "
                         f"{mujoco.mjtIntegrator(m.opt.integrator).name}")
    n, nq, nv, nu = cmds.shape[0], m.nq, m.nv, m.nu
    # One row per command: qpos, qvel, qacc, actuator_force. The loop copies through flat
    # memoryviews with offsets from ranges: for a few doubles that costs about half of numpy's
    # row assignment, and the loop does nothing else but call MuJoCo.
    e1, e2, e3, width = nq, nq + nv, nq + 2 * nv, nq + 2 * nv + nu
    rows = np.empty((n, width))
    rec_mv, cmd_mv = (memoryview(a).cast("B").cast("d")  # type: ignore[arg-type]  # ndarray is a Buffer
                      for a in (rows, np.ascontiguousarray(cmds)))
    ctrl, qpos, qvel, qacc, force = (memoryview(a) for a in (d.ctrl, d.qpos, d.qvel, d.qacc,
                                                               d.actuator_force))
    forward, check_acc, step = mujoco.mj_forward, mujoco.mj_checkAcc, mujoco.mj_step
    check_pos, check_vel, rk = mujoco.mj_checkPos, mujoco.mj_checkVel, mujoco.mj_RungeKutta
    warned = d.warning.number  # a live view of the counters
    single, more = sub == 1, sub - 1
    chunk = _progress_chunk(n)
    # after command k: the warning counters when k % WARNING_CHECK_EVERY == 0, progress(k/n)
    # when k % chunk == 0, as a loop testing k at every command would
    events = set(range(0, n, WARNING_CHECK_EVERY))
    if progress is not None:
        events |= set(range(0, n, chunk))
    ends = sorted({k + 1 for k in events} | {n})
    t0 = time.perf_counter()
    a = 0
    for e in ends:
        for o, c in zip(range(a * width, e * width, width), range(a * nu, e * nu, nu)):
            ctrl[:] = cmd_mv[c:c + nu]
            if single:
                check_pos(m, d)
                check_vel(m, d)
            forward(m, d)
            check_acc(m, d)
            rec_mv[o:o + e1] = qpos
            rec_mv[o + e1:o + e2] = qvel
            rec_mv[o + e2:o + e3] = qacc
            rec_mv[o + e3:o + width] = force
            rk(m, d, 4)
            if more:
                step(m, d, more)
        k, a = e - 1, e
        if (k % WARNING_CHECK_EVERY == 0 or e == n) and warned.any():
            check_warnings(d, where)
        if progress is not None and k % chunk == 0:
            progress(k / n)
    wall = time.perf_counter() - t0
    return _Record(rows[:, :e2], rows[:, e2:e3], rows[:, e3:]), wall


def simulate(scene: Scene, plan: Plan, settle: float = 0.0,
             progress: Callable[[float], None] | None = None) -> Run:
    """Play ``plan`` into ``scene`` and return the :class:`Run`.

    The plan's ``joints`` columns go to the actuators of the same names, held for ``plan.ts``
    each; the rig starts at rest on the first command. After the plan the last command is
    held for ``settle`` seconds more. ``progress`` (optional) gets the fraction done.
    """
    settle = non_negative("settle", settle, "s")
    try:
        order = [scene.actuator_index(j) for j in plan.joints]
    except SceneError as e:
        raise SceneError(f"plan for rig {plan.rig!r} does not fit scene {scene.name!r}: {e}") from None
    if len(order) != len(scene.actuator_names):
        missing = set(scene.actuator_names) - set(plan.joints)
        raise SceneError(f"plan gives no command for actuators {sorted(missing)} of scene "
                         f"{scene.name!r}")
    check_sample_count("the run (plan + settle)", plan.duration + settle, plan.ts)
    n_settle = int(math.ceil(settle / plan.ts - 1e-9))
    cmds = np.empty((plan.n + n_settle, len(order)))  # ctrl order; the last one held to the end
    cmds[:plan.n, order] = plan.commands()
    cmds[plan.n:] = cmds[plan.n - 1]
    m = scene.model
    sub = substeps_for(plan.ts, scene.physics_dt)
    _integrator(m)  # an unsupported integrator is refused before anything runs
    where = f"in scene {scene.name!r}"
    if int(m.opt.integrator) in _ROLLOUT_INTEGRATORS:
        rec, wall = _play_rollout(scene, cmds, sub, where, progress)
    else:  # RK4
        rec, wall = _play_loop(scene, cmds, plan.ts, where, progress)
    n, nq = cmds.shape[0], m.nq
    t = np.arange(n) * plan.ts
    joints = {}
    act_joint_names = [scene.joint_names[i] for i in scene.actuator_joint]
    for i, name in enumerate(scene.joint_names):
        cmd = None
        if name in act_joint_names:
            cmd = cmds[:, act_joint_names.index(name)].copy()
        qa, da = scene.qpos_adr[i], scene.dof_adr[i]
        joints[name] = JointTrace(rec.state[:, qa].copy(), rec.state[:, nq + da].copy(),
                                  rec.qacc[:, da].copy(), cmd)
    extra = {f"{a}.force": rec.force[:, i].copy() for i, a in enumerate(scene.actuator_names)}
    meta = {"backend": "sim", "scene": scene.name, "physics_dt": scene.physics_dt,
            "substeps": sub, "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
            "control_period": plan.ts, "settle": settle, "wall_time": wall,
            "plan_planner": plan.planner}
    actuated = tuple(act_joint_names)
    return Run(plan.rig, t, joints, actuated, extra, {}, meta)
