"""One pipeline: plan → play (the simulator, or any actuator interface) → Run → metrics.

``twinrig sim``, ``twinrig run``, ``twinrig regress`` and ``twinrig compare`` all play plans
through :func:`play` and measure them with :func:`measure`; the dm_control environments take
their scene from the same registry (:func:`sim.scene.scene_for_plan`).

- ``actuators=None``: :func:`sim.simulator.simulate` on the rig's scene — any plan, even one a
  rig would refuse, exact derivatives and forces; what the regression's golden values are.
- ``actuators=`` an :class:`hw.actuators.Actuators` (the simulator backend, a rig over UDP):
  :func:`hw.runner.run_plan`, with the rig's pre-flight limit check, watchdogs and crash-safe
  log; a measured run gets its servo forces estimated from the servo law.

Either way the rig's own run signals (docs/readings.md §3 columns) are added to the Run.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

from planners.plan import Plan
from sim.run import Run
from sim.scene import Scene
from twinrig.rigs.base import RigModule

if TYPE_CHECKING:
    from hw.runner import AttemptLog


def play(rig: RigModule, plan: Plan, actuators: Any = None, settle: float | None = None,
         scene: Scene | None = None, options: Any = None,
         log: "str | Path | AttemptLog | None" = None,
         progress: Callable[[float], None] | None = None) -> Run:
    """Play ``plan`` on ``rig``: simulated (``actuators`` None) or through ``actuators``.

    Args:
        rig: the rig's CLI glue (:func:`twinrig.rigs.load`).
        settle: hold the last command this much longer, s (default: the rig's settle time;
            with ``actuators``, ``options.settle`` when options are given).
        scene: the compiled scene (default: the rig's scene for this plan).
        options: :class:`hw.runner.RunOptions` (``actuators`` only).
        log: path of the run log, or the caller's open :class:`hw.runner.AttemptLog`
            (``actuators`` only).
        progress: ``progress(fraction)``.
    """
    if actuators is None:
        from sim.simulator import simulate

        s = rig.settle_time(plan) if settle is None else settle
        run = simulate(scene if scene is not None else rig.scene_for(plan), plan, settle=s,
                       progress=progress)
        return run.with_extra(rig.run_signals(plan, run))
    from hw.runner import RunOptions, run_plan

    if options is None:
        options = RunOptions(settle=rig.settle_time(plan) if settle is None else settle)
    run = run_plan(plan, actuators, options, log=log, progress=progress)
    if run.meta.get("measured"):
        run = add_force_estimates(run, rig, plan, scene)
    return run.with_extra({k: v for k, v in rig.run_signals(plan, run).items()
                           if k not in run.extra})


def measure(rig: RigModule, plan: Plan, run: Run,
            more: Mapping[str, Any] | None = None,
            more_units: Mapping[str, str] | None = None) -> Run:
    """The Run with the rig's run metrics (and ``more``) as its metrics, and their units
    (the rig's :meth:`~twinrig.rigs.base.RigModule.metric_units`, and ``more_units``)."""
    metrics = dict(rig.run_metrics(plan, run))
    metrics.update(more or {})
    units = {k: u for k, u in rig.metric_units(plan).items() if k in metrics}
    units.update(more_units or {})
    return run.with_metrics(metrics, units)


def add_force_estimates(run: Run, rig: RigModule, plan: Plan, scene: Scene | None = None) -> Run:
    """A measured run has no force sensor: add ``<joint>.force`` from the servo law
    (:func:`hw.servo.servo_force_estimate`) so rig metrics that need it work; marked in meta."""
    from hw.servo import servo_force_estimate

    sc = scene if scene is not None else rig.scene_for(plan)
    est = {}
    for j in run.actuated:
        key = f"{j}.force"
        if key not in run.extra:
            est[key] = servo_force_estimate(sc, j, run.command(j), run.position(j),
                                            run.joints[j].velocity)
    if not est:
        return run
    run = run.with_extra(est)
    return replace(run, meta={**run.meta, "force": "estimated from the servo law and the "
                                                    "measured state (no force sensor)"})
