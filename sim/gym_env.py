"""Every rig as a Gymnasium environment: track a plan's reference (``pip install 'twinrig[gym]'``).

A thin layer on :mod:`sim.dm_env` — one source of truth: the physics, the timing, the episode,
the observation and the action bounds are the dm_control environment's, and the spaces are
made from its specs (:func:`space_of`):

- **action_space**: ``Box(low, high, (n_act,), float64)`` from the dm_env action spec —
  position set-points in actuator order bounded by ``ctrlrange`` ∩ joint range ∩ the rig's
  command range (:func:`sim.dm_env.action_bounds` says where each bound comes from). An
  action outside it, of the wrong shape or not finite is refused with a
  :class:`models.errors.ParameterError`, never clipped.
- **observation_space**: ``Dict`` of ``Box(-inf, inf, shape, float64)``, one per dm_env
  observation (``position``, ``velocity``, ``reference`` and ``output``/``output_reference``
  for the belt, ``relative``/``relative_reference`` for the cooperative rigs).
- **reset(seed=None, options=None)** → ``(obs, info)``: the episode starts at rest on the
  plan's first command at t = 0, exactly as :func:`sim.simulator.simulate` (the dynamics are
  deterministic; ``seed`` seeds ``self.np_random`` as Gymnasium asks, for an agent's own use).
- **step(action)** → ``(obs, reward, terminated, truncated, info)``: one plan sample of
  ``plan.ts`` s. ``terminated`` is always False (nothing ends the task early) and
  ``truncated`` is True at the plan's end plus ``settle`` (a time limit: dm_env's LAST with
  discount 1). ``info``: ``t`` (s), ``step`` (k), ``tracking_error`` (= −reward).
- **Reward** at t_k (k ≥ 1), ≤ 0, m or rad: minus the tracking error of the plan's reference
  (:meth:`sim.dm_env.TrackingTask.error`): the belt −|θ_L(t_k) − r(t_k)| (the load against the
  planned r, not the compensated command); the arms and gantries −‖p_rel(t_k) − rel(t_k)‖,
  the distance of the achieved relative position P_A − P_B from the objective point at the
  same instant. Replaying ``obs["reference"]`` plays the plan (``twinrig sim``'s run, sample
  for sample); an agent scores 0 only by tracking better than the servo does.

Registered ids (on importing this module; ``gymnasium.make("sim.gym_env:twinrig/Belt-v0")``
imports it for you): ``twinrig/Belt-v0``, ``twinrig/Arms-v0``, ``twinrig/Gantry-v0``, each
with ``plan=`` (a :class:`planners.plan.Plan` or a plan folder; default: the rig's thesis
task: the belt's compensated 2π rad move at the thesis limits, the arms' two-stage S, the
gantries' exact cooperative optimum on the S) and ``settle=``, ``scene=``, ``limits=`` as
:func:`sim.dm_env.make_env`. Rendering is not offered here (``render_mode`` must be None):
``twinrig sim --video`` renders runs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, SupportsFloat

import numpy as np

from models.errors import ParameterError, TwinrigError


class MissingExtraError(TwinrigError, ImportError):
    """An optional dependency of twinrig is not installed (the message names the extra)."""


try:
    import gymnasium
    from gymnasium import spaces
except ImportError as e:  # gymnasium is the optional extra [gym]
    raise MissingExtraError(f"the Gymnasium environments need gymnasium ({e}): "
                            "pip install 'twinrig[gym]'") from None

from dm_env import specs  # noqa: E402

from planners.plan import Plan  # noqa: E402
from sim.dm_env import TrackingTask, make_env  # noqa: E402
from sim.scene import Scene  # noqa: E402

#: The registered environment ids and their rigs.
ENV_IDS = {"twinrig/Belt-v0": "belt", "twinrig/Arms-v0": "arms", "twinrig/Gantry-v0": "gantry"}


def default_plan(rig: str) -> Plan:
    """The thesis task of ``rig``: the belt's compensated 2π rad trapezoid at the thesis
    limits (Table 2.1), the arms' two-stage cooperative S (sec. 3.4), the gantries' exact
    cooperative optimum on the S at 1 m/s² per axis; planned through :mod:`planners.api`."""
    from planners.api import planner

    if rig == "belt":
        from planners.belt import BeltMoveSpec

        return planner("belt", "trapezoid").plan(BeltMoveSpec(q_to=2 * math.pi)).plan
    if rig == "arms":
        info = planner("arms", "two-stage")
        return info.plan(info.spec_type()).plan
    if rig == "gantry":
        info = planner("gantry", "optimal")
        return info.plan(info.spec_type()).plan
    raise ParameterError(f"no default plan for rig {rig!r}: pass plan= (a Plan or a plan "
                         f"folder); default plans exist for {sorted(ENV_IDS.values())}")


def space_of(spec: specs.Array) -> spaces.Box:
    """A Gymnasium ``Box`` of a dm_env spec: a ``BoundedArray``'s bounds, else unbounded."""
    if isinstance(spec, specs.BoundedArray):
        low = np.broadcast_to(np.asarray(spec.minimum, spec.dtype), spec.shape).copy()
        high = np.broadcast_to(np.asarray(spec.maximum, spec.dtype), spec.shape).copy()
        return spaces.Box(low=low, high=high, shape=spec.shape, dtype=spec.dtype)
    return spaces.Box(low=-np.inf, high=np.inf, shape=spec.shape, dtype=spec.dtype)


class TwinrigEnv(gymnasium.Env[dict[str, Any], np.ndarray]):
    """One rig tracking ``plan`` (see the module docstring for the contract).

    Args:
        plan: a :class:`planners.plan.Plan`, a plan folder, or None for
            :func:`default_plan` of ``rig``.
        rig: the rig of the default plan (and a check on a given plan's rig), or None.
        scene, settle, limits: as :func:`sim.dm_env.make_env` (settle in s).
        render_mode: must be None.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, plan: Plan | str | Path | None = None, *, rig: str | None = None,
                 scene: Scene | str | None = None, settle: float = 0.0,
                 limits: Mapping[str, tuple[float, float]] | None = None,
                 render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ParameterError(f"render_mode must be None (twinrig sim --video renders "
                                 f"runs), got {render_mode!r}")
        if plan is None:
            if rig is None:
                raise ParameterError("TwinrigEnv needs plan= (a Plan or a plan folder) or rig=")
            plan = default_plan(rig)
        elif not isinstance(plan, Plan):
            plan = Plan.load(plan)
        if rig is not None and plan.rig != rig:
            raise ParameterError(f"plan is for rig {plan.rig!r}, this environment is {rig!r}")
        self.plan = plan
        self.dm_env = make_env(plan, scene, settle=settle, limits=limits)
        self.render_mode = None
        self.action_space = space_of(self.dm_env.action_spec())
        self.observation_space: spaces.Dict = spaces.Dict(
            {k: space_of(s) for k, s in self.dm_env.observation_spec().items()})
        self._started = False
        self._done = False

    @property
    def task(self) -> TrackingTask:
        """The dm_env task (actuator names, bounds, ``n_steps``, ``reference()``, ``error()``)."""
        task: TrackingTask = self.dm_env.task
        return task

    def _info(self) -> dict[str, Any]:
        return {"t": float(self.dm_env.physics.data.time), "step": self.task.step_index,
                "tracking_error": self.task.error(self.dm_env.physics)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ParameterError(f"reset takes no options, got {sorted(options)}")
        ts = self.dm_env.reset()
        self._started, self._done = True, False
        return dict(ts.observation), self._info()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], SupportsFloat, bool,
                                                bool, dict[str, Any]]:
        if not self._started or self._done:
            what = "is over" if self._done else "has not started"
            raise ParameterError(f"the episode {what}: call reset()")
        ts = self.dm_env.step(action)
        self._done = bool(ts.last())
        return dict(ts.observation), float(ts.reward), False, self._done, self._info()


def _register() -> None:
    for env_id, rig in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="sim.gym_env:TwinrigEnv",
                               kwargs={"rig": rig})


_register()

__all__ = ["ENV_IDS", "MissingExtraError", "TwinrigEnv", "default_plan", "space_of"]
