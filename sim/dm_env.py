"""Every rig as a ``dm_control.rl.control.Environment``: track the plan's reference.

``make_env(plan, scene)`` wraps a scene and a plan into a dm_env environment, so the rigs run
with dm_env agents and dm_control's viewer:

- **Physics**: a ``dm_control.mujoco.Physics`` on a copy of the scene's compiled model (so
  parameter edits made by ``load_scene(edit=...)`` are kept); any MuJoCo warning raises
  ``dm_control.rl.control.PhysicsError`` (dm_control's rule, as :mod:`sim.simulator`).
- **Timing**: one agent step = one plan sample: the control timestep is ``plan.ts``, held as
  zero-order hold for a whole number of physics substeps (:class:`ParameterError` otherwise).
- **Episode**: starts at rest on the plan's first command (exactly as
  :func:`sim.simulator.simulate`, whose rest state it copies) at t = 0 and ends (``LAST``,
  discount 1: a time limit, not a terminal state) at the plan's end t = ``plan.duration``
  plus ``settle``: ``plan.n - 1 + ceil(settle/ts)`` steps. Observation k is the state at
  t_k = k·ts, so a run has one observation per plan sample, like :class:`sim.run.Run`.
- **Action**: (n_act,) position set-points in the scene's actuator order
  (``task.actuator_names``; for the thesis rigs the same as ``plan.joints``), bounded per
  actuator by the intersection of (:func:`action_bounds`, which says for each bound where it
  comes from): the actuator's ``ctrlrange`` where ``ctrllimited``; for a position servo, its
  joint's ``range`` where limited; and the rig's command range — the ``lower``/``upper`` of
  command ranges the hardware description enforces too (:func:`rig_limits`). For the thesis rigs: the
  arms' and gantries' MJCF give each actuator a ``ctrlrange`` equal to its joint's range (the
  gantries' travel [0, 0.4] m; the arms' joint ranges of ``models.arm``), which the rigs'
  limits repeat; the belt's motor pulley turns without a range and its actuator has no
  ``ctrlrange`` (MuJoCo would clamp ``twinrig sim``'s commands silently, and ``sim`` studies
  plans a rig would refuse), so its bound is the rig's command range, ±100 rad
  (:mod:`models.command_ranges`). Only an actuator that none of these bounds gets
  ±``mjMAXVAL`` as in
  dm_control. An action of the wrong shape, not finite or outside the bounds is refused
  (:class:`ParameterError` naming the bound and its source), never clipped.
- **Observation** (dict of float64 arrays):
  ``position``, ``velocity`` (n_act,): the actuated joints' state; ``reference`` (n_act,):
  the plan's next set-point (the command for [t_k, t_k+1); after the plan, its last one);
  for a tracking rig (a plan with a ``<prefix>.reference`` column and one passive joint of
  that prefix, the belt's load) ``output`` and ``output_reference`` (1,): that joint's
  position and the planned r(t_k); for a cooperative rig (a plan with ``rel_x, rel_y``)
  ``relative`` (2,): the achieved relative position and ``relative_reference`` (2,): the
  objective at t_k.
- **Reward** at t_k (k ≥ 1), m or rad, ≤ 0: cooperative rigs −‖p_rel(t_k) − rel(t_k)‖, the
  time-synchronous tracking error of the relative position (the distance from the objective
  *point* at t_k; it bounds from above the contour error, the distance to the locus, which the
  run metrics report); tracking rigs −|θ_L(t_k) − r(t_k)|, the tracking error; any other plan
  −‖q_act(t_k) − u(t_{k−1})‖ (each actuated joint against the command held on [t_{k−1}, t_k)).

Readings (stated here, the thesis has no RL interface):

- Achieved relative position p_rel = (P_A − P_B) − (P_A − P_B)(t_0): the world x, y of the two
  end-effector sites, taken relative to their value in the rest state, because the plan's
  ``rel_x, rel_y`` are zero at the start (docs/readings.md §3). The sites are found in the scene by
  name (``<robot>.tip``, ``.tool``, ``.ee``, ``.plate``, ... or the only site of that robot;
  robots = the prefixes of ``plan.joints``); pass ``ee_sites`` to choose others.
- The reward of step k compares the state at t_k with the plan at t_k: the command sent at
  t_{k-1} cannot have moved the rig to the planned point yet, so a real servo's lag is
  penalised (which is the point of the compensator and the cooperative planner).
"""

from __future__ import annotations

import copy
import ctypes.util
import math
import os
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, Mapping, Sequence


def _choose_gl_backend() -> None:
    """Headless machines get ``MUJOCO_GL=egl`` before dm_control picks a backend.

    dm_control chooses its OpenGL backend once, when ``dm_control.mujoco`` is first imported:
    by default GLFW, which cannot open a context without a display. With no display and no
    ``MUJOCO_GL`` set we choose EGL (offscreen) if libEGL is installed; with a display we leave
    the default so that dm_control's viewer (which needs GLFW) works. An explicit ``MUJOCO_GL``
    always wins.
    """
    if "MUJOCO_GL" in os.environ:
        return
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    if ctypes.util.find_library("EGL") is None:
        return  # no libEGL: rendering will be reported unavailable (sim.video.renderer_status)
    os.environ["MUJOCO_GL"] = "egl"


_choose_gl_backend()  # before mujoco is imported: it reads MUJOCO_GL at import time too

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


def _import_dm_mujoco() -> tuple[ModuleType, str | None]:
    """``dm_control.mujoco``, and why rendering is unavailable if its GL backend failed.

    A backend named by ``MUJOCO_GL`` whose library is missing (``osmesa`` without
    libosmesa6, ``egl`` without libEGL) makes dm_control's import fail. Physics without
    rendering still works, so we import it again with rendering switched off, keep the
    reason for :func:`sim.video.renderer_status`, and restore ``MUJOCO_GL``.
    """
    import sys

    try:
        from dm_control import mujoco as dmm

        return dmm, None
    except Exception as e:  # ImportError, AttributeError from PyOpenGL, RuntimeError, ...
        asked = os.environ.get("MUJOCO_GL")
        why = f"MUJOCO_GL={asked} cannot be loaded ({type(e).__name__}: {e})"
        for name in [n for n in sys.modules if n == "dm_control" or n.startswith("dm_control.")]:
            del sys.modules[name]
        os.environ["MUJOCO_GL"] = "disable"
        try:
            from dm_control import mujoco as dmm
        finally:
            if asked is None:
                os.environ.pop("MUJOCO_GL", None)
            else:
                os.environ["MUJOCO_GL"] = asked
        return dmm, why


if TYPE_CHECKING:
    # the module itself to mypy (dm_control has no type hints), so that dm_mujoco.Physics
    # names a type in the annotations below
    from dm_control import mujoco as dm_mujoco
    GL_IMPORT_ERROR: str | None
else:
    dm_mujoco, GL_IMPORT_ERROR = _import_dm_mujoco()

import dm_env  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402

from models.errors import ParameterError  # noqa: E402
from models.validate import non_negative  # noqa: E402
from planners.plan import Plan  # noqa: E402
from sim.scene import Scene, SceneError, load_scene, scene_for_plan  # noqa: E402
from sim.simulator import Simulator, substeps_for  # noqa: E402

#: End-effector site names looked for under each robot's prefix, in order of preference.
EE_SITE_NAMES: tuple[str, ...] = ("tip", "tool", "ee", "end_effector", "tcp", "plate",
                                  "workpiece")

#: The full integration state copied from the simulator's rest state into the physics.
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def default_scene(plan: Plan) -> Scene:
    """The scene a plan runs on when none is given: its registered rig's
    (:func:`sim.scene.scene_for_plan`; the belt's with the plan's parameter set)."""
    from models.errors import ParameterError

    try:
        return scene_for_plan(plan)
    except ParameterError as e:
        raise SceneError(f"no default scene for rig {plan.rig!r} ({e}); pass scene=") from None


def find_end_effector_sites(model: mujoco.MjModel, robots: Sequence[str]) -> tuple[str, ...]:
    """The end-effector site of each robot prefix (``"A"`` → ``"A.tip"``), see module doc.

    Raises:
        SceneError: a robot has no site, or several sites none of which has a known name.
    """
    names = [model.site(i).name for i in range(model.nsite)]
    out = []
    for r in robots:
        mine = [n for n in names if n.startswith(f"{r}.")]
        pick = next((f"{r}.{s}" for s in EE_SITE_NAMES if f"{r}.{s}" in mine), None)
        if pick is None and len(mine) == 1:
            pick = mine[0]
        if pick is None:
            raise SceneError(
                f"cannot tell robot {r!r}'s end-effector site: its sites are {mine} (looked for "
                f"{[f'{r}.{s}' for s in EE_SITE_NAMES]}); pass ee_sites=(...) to make_env")
        out.append(pick)
    return tuple(out)


@dataclass(frozen=True)
class ActionBounds:
    """The bounds of an environment's action, per actuator in the scene's actuator order.

    Attributes:
        names: the actuators. lower, upper: (n_act,) bounds of the set-point, rad or m
            (±``mjMAXVAL`` where nothing bounds it). units: each set-point's unit.
        sources: where each actuator's bound comes from, e.g. ``"ctrlrange ∩ joint range ∩
            rig limits"`` (the sources that bound it, intersected), or ``"unbounded"``.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    units: tuple[str, ...]
    sources: tuple[str, ...]


def rig_limits(rig: str) -> dict[str, tuple[float, float]]:
    """The command range (lower, upper), rad or m, of each joint of the registered ``rig``:
    the registry's ``command_ranges`` (:mod:`models.command_ranges`, the same ranges the
    hardware description ``hw.rigs`` enforces; ``sim`` imports nothing of ``hw``). ``{}`` for
    a rig that is not registered or states none."""
    from models import rigs as registry

    try:
        desc = registry.rig(rig)
    except ParameterError:
        return {}
    if not desc.command_ranges:
        return {}
    ranges = registry.resolve(desc.command_ranges)()
    return {name: (float(lo), float(hi)) for name, (lo, hi) in ranges.items()}


def action_bounds(scene: Scene, limits: Mapping[str, tuple[float, float]] | None = None
                  ) -> ActionBounds:
    """The set-point bounds of ``scene``'s actuators: the intersection of the actuator's
    ``ctrlrange`` (where ``ctrllimited``), its joint's ``range`` (where limited, for a position
    servo, whose control is the joint's set-point) and ``limits[name]`` (the rig's command
    range, rad or m); see the module docstring.

    Raises:
        SceneError: the sources leave an empty range for an actuator.
    """
    m = scene.model
    limits = limits or {}
    lo_all, hi_all, units, sources = [], [], [], []
    for a, name in enumerate(scene.actuator_names):
        lo, hi, src = -math.inf, math.inf, []
        if m.actuator_ctrllimited[a]:
            lo, hi = max(lo, m.actuator_ctrlrange[a, 0]), min(hi, m.actuator_ctrlrange[a, 1])
            src.append("ctrlrange")
        j = int(m.actuator_trnid[a, 0])
        servo = (int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                 and m.actuator_biasprm[a, 1] < 0)
        slide = int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE)
        if servo and m.jnt_limited[j]:
            lo, hi = max(lo, m.jnt_range[j, 0]), min(hi, m.jnt_range[j, 1])
            src.append("joint range")
        if name in limits:
            lo, hi = max(lo, float(limits[name][0])), min(hi, float(limits[name][1]))
            src.append("rig limits")
        if lo > hi:
            raise SceneError(f"actuator {name!r} of scene {scene.name!r}: its bounds "
                             f"({' ∩ '.join(src)}) leave no set-point: [{lo:g}, {hi:g}]")
        lo_all.append(max(lo, -mujoco.mjMAXVAL))
        hi_all.append(min(hi, mujoco.mjMAXVAL))
        units.append(("m" if slide else "rad") if servo else "control unit")
        sources.append(" ∩ ".join(src) or "unbounded")
    return ActionBounds(tuple(scene.actuator_names), np.array(lo_all, float),
                        np.array(hi_all, float), tuple(units), tuple(sources))


@dataclass(frozen=True)
class _Schedule:
    """What the task plays, per step k = 0 .. n_steps (arrays have n_steps + 1 rows)."""

    commands: np.ndarray          # (n+1, n_act) set-point for [t_k, t_k+1), actuator order
    output_ref: np.ndarray | None  # (n+1,) planned output r(t_k) (tracking rigs)
    relative_ref: np.ndarray | None  # (n+1, 2) objective rel(t_k) (cooperative rigs)


class TrackingTask(control.Task):
    """Track a plan's reference on a scene (see the module docstring for the whole contract).

    Args:
        plan: the plan to track.
        scene: the scene it runs on (actuators named like ``plan.joints``).
        settle: extra time after the plan with its last values held, s (≥ 0).
        ee_sites: end-effector site of each robot (``("A.tip", "B.tip")``) for a cooperative
            plan; found by name when None.
        output_joint: the passive joint tracked against ``<prefix>.reference``; found when
            None.
        limits: the rig's command range per joint name, (lower, upper) in rad or m
            (:func:`rig_limits` of the plan's rig when None; ``{}`` for none).
    """

    def __init__(self, plan: Plan, scene: Scene, settle: float = 0.0,
                 ee_sites: Sequence[str] | None = None, output_joint: str | None = None,
                 limits: Mapping[str, tuple[float, float]] | None = None) -> None:
        self.plan = plan
        self.scene = scene
        self.settle = non_negative("settle", settle, "s")
        self.actuator_names = scene.actuator_names
        try:
            order = [scene.actuator_index(j) for j in plan.joints]
        except SceneError as e:
            raise SceneError(f"plan for rig {plan.rig!r} does not fit scene {scene.name!r}: "
                             f"{e}") from None
        if len(order) != len(scene.actuator_names):
            missing = set(scene.actuator_names) - set(plan.joints)
            raise SceneError(f"plan gives no command for actuators {sorted(missing)} of scene "
                             f"{scene.name!r}")
        self.substeps = substeps_for(plan.ts, scene.physics_dt)
        n_settle = int(math.ceil(self.settle / plan.ts - 1e-9))
        self.n_steps = plan.n - 1 + n_settle
        cmds = np.empty((plan.n, len(order)))
        cmds[:, order] = plan.commands()
        cmds = _hold(cmds, n_settle)

        m = scene.model
        act_jnt = [scene.joint_names[i] for i in scene.actuator_joint]
        self._act_qadr = scene.qpos_adr[scene.actuator_joint]
        self._act_dadr = scene.dof_adr[scene.actuator_joint]
        self.bounds = action_bounds(scene, rig_limits(plan.rig) if limits is None else limits)
        self._lo, self._hi = self.bounds.lower, self.bounds.upper

        self.kind = "joints"
        out_ref = rel_ref = None
        self.output_joint: str | None = None
        self.ee_sites: tuple[str, ...] = ()
        if "rel_x" in plan.columns and "rel_y" in plan.columns:
            self.kind = "cooperative"
            robots = list(dict.fromkeys(j.split(".")[0] for j in plan.joints if "." in j))
            if ee_sites is None:
                if len(robots) != 2:
                    raise SceneError(f"a cooperative plan needs two robots (joint prefixes), "
                                     f"got {robots}; pass ee_sites=(A_site, B_site)")
                ee_sites = find_end_effector_sites(m, robots)
            ee_sites = tuple(ee_sites)
            if len(ee_sites) != 2:
                raise ParameterError(f"ee_sites must name 2 sites (robot A's, robot B's), got "
                                     f"{list(ee_sites)}")
            self._site_ids = []
            for s in ee_sites:
                sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s)
                if sid < 0:
                    raise SceneError(f"scene {scene.name!r} has no site {s!r}; sites: "
                                     f"{[m.site(i).name for i in range(m.nsite)]}")
                self._site_ids.append(sid)
            self.ee_sites = ee_sites
            rel_ref = _hold(np.stack([plan["rel_x"], plan["rel_y"]], axis=1), n_settle)
        else:
            refs = [c for c in plan.columns if c.endswith(".reference")]
            passive = [j for j in scene.joint_names if j not in act_jnt]
            if output_joint is None and len(refs) == 1:
                prefix = refs[0][: -len(".reference")]
                mine = [j for j in passive if j.startswith(prefix + ".")]
                if len(mine) == 1:
                    output_joint = mine[0]
            if output_joint is not None:
                if not refs:
                    raise ParameterError(f"output_joint {output_joint!r} given but the plan has "
                                         f"no '<prefix>.reference' column; columns: "
                                         f"{list(plan.columns)}")
                self.kind = "tracking"
                self.output_joint = output_joint
                j = scene.joint_index(output_joint)
                self._out_qadr = int(scene.qpos_adr[j])
                out_ref = _hold(np.asarray(plan[refs[0]], float)[:, None], n_settle)[:, 0]
        self._sched = _Schedule(cmds, out_ref, rel_ref)
        self._k = 0
        self._rel0 = np.zeros(2)
        self._rest_state: np.ndarray | None = None

    # ---------------------------------------------------------------- episode
    @property
    def step_index(self) -> int:
        """Index k of the current sample (the observation is the state at t_k = k·ts)."""
        return self._k

    def rest_state(self) -> np.ndarray:
        """The full integration state at rest on the first command (from the Simulator)."""
        if self._rest_state is None:
            sim = Simulator(self.scene, self.plan.ts)
            sim.reset(self._sched.commands[0])
            size = mujoco.mj_stateSize(sim.model, _STATE)
            st = np.empty(size)
            mujoco.mj_getState(sim.model, sim.data, st, _STATE)
            self._rest_state = st
        return self._rest_state

    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        m, d = physics.model.ptr, physics.data.ptr
        mujoco.mj_setState(m, d, self.rest_state(), _STATE)
        mujoco.mj_forward(m, d)
        self._k = 0
        if self.kind == "cooperative":
            self._rel0 = self._relative_raw(physics)

    def before_step(self, action: Any, physics: dm_mujoco.Physics) -> None:
        if self._k >= self.n_steps:
            raise ParameterError(f"the episode is over (step {self._k} of {self.n_steps}); "
                                 "call reset()")
        physics.set_control(self.check_action(action))

    def after_step(self, physics: dm_mujoco.Physics) -> None:
        self._k += 1

    def get_termination(self, physics: dm_mujoco.Physics) -> float | None:
        return 1.0 if self._k >= self.n_steps else None

    # ------------------------------------------------------------- specs
    def action_spec(self, physics: dm_mujoco.Physics) -> specs.BoundedArray:
        return specs.BoundedArray(shape=(len(self.actuator_names),), dtype=np.float64,
                                  minimum=self._lo.copy(), maximum=self._hi.copy(),
                                  name="position set-points: " + ", ".join(self.actuator_names))

    def observation_spec(self, physics: dm_mujoco.Physics) -> dict[str, specs.Array]:
        n = len(self.actuator_names)
        out = {"position": specs.Array((n,), np.float64, "position"),
               "velocity": specs.Array((n,), np.float64, "velocity"),
               "reference": specs.Array((n,), np.float64, "reference")}
        if self.kind == "tracking":
            out["output"] = specs.Array((1,), np.float64, "output")
            out["output_reference"] = specs.Array((1,), np.float64, "output_reference")
        if self.kind == "cooperative":
            out["relative"] = specs.Array((2,), np.float64, "relative")
            out["relative_reference"] = specs.Array((2,), np.float64, "relative_reference")
        return out

    def check_action(self, action: Any) -> np.ndarray:
        """The action as (n_act,) float; ParameterError naming the actuator if it is bad."""
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ParameterError(f"action must be {len(self.actuator_names)} numbers "
                                 f"({list(self.actuator_names)}), got {action!r}") from None
        if a.shape != (len(self.actuator_names),):
            raise ParameterError(f"action must have {len(self.actuator_names)} values "
                                 f"({list(self.actuator_names)}), got {a.size}")
        bad = ~np.isfinite(a) | (a < self._lo) | (a > self._hi)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ParameterError(
                f"action for actuator {self.actuator_names[i]!r} must be a finite set-point in "
                f"[{self._lo[i]:g}, {self._hi[i]:g}] {self.bounds.units[i]} "
                f"({self.bounds.sources[i]}), got {float(a[i])!r}")
        return a

    # ------------------------------------------------------- observation
    def reference(self, k: int | None = None) -> np.ndarray:
        """The set-point for [t_k, t_k+1) in actuator order (the current step by default)."""
        k = self._k if k is None else k
        return self._sched.commands[min(k, self.n_steps)].copy()

    def _output_ref(self) -> np.ndarray:
        """(n_steps + 1,) planned output r(t_k): a tracking task's."""
        r = self._sched.output_ref
        assert r is not None, "not a tracking task"
        return r

    def _relative_ref(self) -> np.ndarray:
        """(n_steps + 1, 2) objective rel(t_k): a cooperative task's."""
        r = self._sched.relative_ref
        assert r is not None, "not a cooperative task"
        return r

    def _relative_raw(self, physics: dm_mujoco.Physics) -> np.ndarray:
        x = physics.data.ptr.site_xpos
        a, b = self._site_ids
        return np.array([x[a, 0] - x[b, 0], x[a, 1] - x[b, 1]])

    def relative(self, physics: dm_mujoco.Physics) -> np.ndarray:
        """Achieved relative position (P_A − P_B) − (P_A − P_B)(t_0), (2,), m."""
        return self._relative_raw(physics) - self._rel0

    def get_observation(self, physics: dm_mujoco.Physics) -> dict[str, np.ndarray]:
        d = physics.data.ptr
        k = min(self._k, self.n_steps)
        obs = {"position": d.qpos[self._act_qadr].copy(),
               "velocity": d.qvel[self._act_dadr].copy(),
               "reference": self._sched.commands[k].copy()}
        if self.kind == "tracking":
            obs["output"] = np.array([d.qpos[self._out_qadr]])
            obs["output_reference"] = np.array([self._output_ref()[k]])
        elif self.kind == "cooperative":
            obs["relative"] = self.relative(physics)
            obs["relative_reference"] = self._relative_ref()[k].copy()
        return obs

    def error(self, physics: dm_mujoco.Physics) -> float:
        """The tracking error at the current sample, ≥ 0 (rad or m; see the module docstring)."""
        d = physics.data.ptr
        k = min(self._k, self.n_steps)
        if self.kind == "cooperative":
            return float(np.hypot(*(self.relative(physics) - self._relative_ref()[k])))
        if self.kind == "tracking":
            return float(abs(d.qpos[self._out_qadr] - self._output_ref()[k]))
        # joints: the state at t_k against the command held on [t_{k-1}, t_k)
        return float(np.linalg.norm(d.qpos[self._act_qadr] - self._sched.commands[max(k - 1, 0)]))

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        return -self.error(physics)


def _hold(a: np.ndarray, n_extra: int) -> np.ndarray:
    """``a`` (N, ...) with its last row repeated ``n_extra`` times."""
    if n_extra <= 0:
        return a
    return np.concatenate([a, np.repeat(a[-1:], n_extra, axis=0)], axis=0)


def make_physics(scene: Scene) -> dm_mujoco.Physics:
    """A dm_control Physics on a copy of the scene's compiled model."""
    return dm_mujoco.Physics.from_model(dm_mujoco.wrapper.MjModel(copy.copy(scene.model)))


def make_env(plan: Plan, scene: Scene | str | None = None, *, settle: float = 0.0,
             ee_sites: Sequence[str] | None = None, output_joint: str | None = None,
             flat_observation: bool = False,
             limits: Mapping[str, tuple[float, float]] | None = None) -> control.Environment:
    """A dm_control environment that tracks ``plan`` on ``scene`` (see the module docstring).

    Args:
        plan: the plan (its commands are the references, its ``ts`` the control timestep).
        scene: a :class:`Scene`, a scene name/path, or None for the rig's scene
            (:func:`default_scene`).
        settle: extra time after the plan's end with its last values held, s.
        ee_sites: the two end-effector sites (A's, B's) of a cooperative rig; found by name
            when None.
        output_joint: the passive joint tracked against the plan's ``*.reference`` column
            (the belt's ``belt.load``); found when None.
        flat_observation: dm_control's option to concatenate the observation into one array.
        limits: the rig's command range per joint, (lower, upper) rad or m, intersected with
            the scene's bounds (:func:`action_bounds`); None: the plan's registered rig's
            (:func:`rig_limits`), ``{}``: the scene's alone.
    Returns:
        ``control.Environment`` with ``control_timestep() == plan.ts``; ``env.task`` is the
        :class:`TrackingTask` (``actuator_names``, ``n_steps``, ``reference()``, ``error()``).
    Raises:
        ParameterError: ``plan.ts`` is not a whole number of physics steps, or bad settle.
        SceneError: the plan does not fit the scene, or an end-effector site is ambiguous.
    """
    if scene is None:
        scene = default_scene(plan)
    elif not isinstance(scene, Scene):
        scene = load_scene(scene)
    task = TrackingTask(plan, scene, settle=settle, ee_sites=ee_sites, output_joint=output_joint,
                        limits=limits)
    physics = make_physics(scene)
    return control.Environment(physics, task, n_sub_steps=task.substeps,
                               flat_observation=flat_observation)


def replay_agent(timestep: dm_env.TimeStep) -> np.ndarray:
    """The simplest dm_env policy: send the observed next set-point (plays the plan)."""
    return np.asarray(timestep.observation["reference"])


def run_episode(env: control.Environment, policy: Any = replay_agent,
                render: Any = None) -> dict[str, np.ndarray]:
    """Run one episode with ``policy(timestep) -> action``; returns its arrays.

    ``render`` (optional) is called with ``(k, physics)`` after the reset and after each step.
    Returns ``{"t": (K,), "position", "velocity", "reference": (K, n_act), "reward": (K,)
    (NaN at the first step), "step_type": (K,) int}`` with K = ``env.task.n_steps + 1``.
    """
    ts = env.reset()
    rows = [ts]
    times = [env.physics.data.time]
    if render is not None:
        render(0, env.physics)
    while not ts.last():
        ts = env.step(policy(ts))
        rows.append(ts)
        times.append(env.physics.data.time)
        if render is not None:
            render(len(rows) - 1, env.physics)
    obs = {k: np.stack([r.observation[k] for r in rows]) for k in rows[0].observation}
    obs["t"] = np.asarray(times)
    obs["reward"] = np.array([np.nan if r.reward is None else r.reward for r in rows])
    obs["step_type"] = np.array([int(r.step_type) for r in rows])
    return obs


def observation_names(env: control.Environment) -> Mapping[str, tuple[str, ...]]:
    """What each entry of an observation holds, e.g. ``{"position": ("belt.motor",), ...}``."""
    task: TrackingTask = env.task
    out: dict[str, tuple[str, ...]] = {k: tuple(task.actuator_names)
                                       for k in ("position", "velocity", "reference")}
    if task.kind == "tracking":
        assert task.output_joint is not None   # a tracking task names it
        out["output"] = (task.output_joint,)
        out["output_reference"] = (task.output_joint,)
    if task.kind == "cooperative":
        out["relative"] = out["relative_reference"] = ("rel_x", "rel_y")
    return out
