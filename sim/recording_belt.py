"""The belt rig's Rerun recording: a plan and (optionally) its run, with a blueprint.

Entities (time series on the ``time`` timeline, s):
``/belt/position/{reference,command,motor,load}`` (rad), ``/belt/velocity/{reference,motor,
motor_derived,motor_rigid,load,limit}`` (rad/s), ``/belt/acceleration/{reference,motor,
motor_filtered,load,limit}`` (rad/s²), ``/belt/load_error`` (rad), ``/belt/torque/motor``
(N·m), and ``/belt/world/...``: the scene's own MuJoCo geometry, the pulleys turning in 3D.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun.blueprint as rrb

from models.belt import BeltDriveParams
from planners.plan import Plan
from sim.belt_metrics import belt_run_signals
from sim.recording import (close_recording, decimate, open_recording, send_limit,
                           send_mujoco_geometry, send_scalars, send_text)
from sim.run import Run

BLUE, ORANGE, GREEN = (31, 119, 180), (255, 127, 14), (44, 160, 44)
GREY, PURPLE = (127, 127, 127), (148, 103, 189)


def belt_blueprint(camera: bool = False, measured: bool = True,
                   torque: bool = True) -> rrb.Blueprint:
    """The belt's layout: one unit per plot; the run's plots and the pulleys only when
    ``measured`` (a plan alone has none of them), the motor torque only with ``torque`` (a
    run that has it); the camera panel only with ``camera`` (``twinrig sim --video``)."""
    right: list[rrb.View] = []
    if measured:
        right.append(rrb.TimeSeriesView(origin="/belt/load_error",
                                        name="load error θ_L − target (rad)"))
        if torque:
            right.append(rrb.TimeSeriesView(origin="/belt/torque", name="motor torque (N·m)"))
        right.append(rrb.Spatial3DView(origin="/belt/world", name="belt drive"))
    if camera:
        right.append(rrb.Spatial2DView(origin="/camera", name="camera"))
    right.append(rrb.TextDocumentView(origin="/belt/info", name="plan"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/belt/position", name="position (rad)"),
                rrb.TimeSeriesView(origin="/belt/velocity", name="velocity (rad/s)"),
                rrb.TimeSeriesView(origin="/belt/acceleration", name="acceleration (rad/s²)"),
            ),
            rrb.Vertical(*right),
        ),
        collapse_panels=True,
    )


def record_belt(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool = False,
                params: BeltDriveParams | None = None, camera: bool = False) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path``; ``spawn``: then
    open it in the viewer (:mod:`sim.viewer`); ``camera``: lay out a camera panel for the
    frames ``twinrig sim --video`` adds. Every series' legend name ends with its unit."""
    params = params or BeltDriveParams()
    torque = run is not None and "belt.motor.force" in run.extra
    rec = open_recording("twinrig_belt", path, spawn, belt_blueprint(camera, run is not None, torque))
    ts = plan.ts
    tp = plan.t
    r = plan["belt.reference"]
    send_scalars(rec, "/belt/position/reference", tp, r, "reference r (rad)", GREY)
    send_scalars(rec, "/belt/position/command", tp, plan["belt.motor"],
                 "command u, the modified taught data (rad)", PURPLE)
    send_scalars(rec, "/belt/velocity/reference", tp[:-1], np.diff(r) / ts,
                 "reference ṙ (rad/s)", GREY)
    send_scalars(rec, "/belt/acceleration/reference", tp[1:-1], np.diff(r, 2) / ts**2,
                 "reference r̈ (rad/s²)", GREY)
    v_max = float(plan.params.get("v_max", 0.0) or 0.0)
    a_max = float(plan.params.get("a_max", 0.0) or 0.0)
    t_end = run.t if run is not None else tp
    if v_max:
        send_limit(rec, "/belt/velocity/limit", t_end, v_max, "v_max (rad/s)")
    if a_max:
        send_limit(rec, "/belt/acceleration/limit", t_end, a_max, "a_max (rad/s²)")
    info = [f"**planner** {plan.planner}", f"**duration** {plan.duration:.6g} s",
            f"**ts** {ts * 1e6:g} µs"]
    info += [f"**{k}** {v}" for k, v in plan.params.items() if k not in ("rig", "belt")]
    if run is not None:
        info += ["", "**run metrics**"] + [f"- {k}: {v}" for k, v in run.metrics.items()]
    send_text(rec, "/belt/info", "\n\n".join(info))
    if run is not None:
        t = run.t
        m, ld = run.joints["belt.motor"], run.joints["belt.load"]
        sig = belt_run_signals(plan, run, params)
        send_scalars(rec, "/belt/position/motor", t, m.position, "motor θ_M (rad)", BLUE)
        send_scalars(rec, "/belt/position/load", t, ld.position, "load θ_L (rad)", ORANGE)
        send_scalars(rec, "/belt/velocity/motor", t, m.velocity, "motor θ̇_M, exact (rad/s)",
                     BLUE)
        send_scalars(rec, "/belt/velocity/motor_derived", t, sig["belt.motor.vel_derived"],
                     "motor θ̇_M, differentiated positions (rad/s)", GREEN)
        send_scalars(rec, "/belt/velocity/motor_rigid", t, sig["belt.motor.vel_rigid"],
                     "motor, rigid-belt model (rad/s)", PURPLE)
        send_scalars(rec, "/belt/velocity/load", t, ld.velocity, "load θ̇_L (rad/s)", ORANGE)
        send_scalars(rec, "/belt/acceleration/motor", t, m.acceleration,
                     "motor θ̈_M, exact (rad/s²)", BLUE)
        send_scalars(rec, "/belt/acceleration/motor_filtered", t, sig["belt.motor.acc_filtered"],
                     "motor θ̈_M, Chebyshev 100 Hz (rad/s²)", GREEN)
        send_scalars(rec, "/belt/acceleration/load", t, ld.acceleration, "load θ̈_L (rad/s²)",
                     ORANGE)
        send_scalars(rec, "/belt/load_error", t, sig["belt.load_error"], "θ_L − target (rad)",
                     ORANGE)
        if torque:
            send_scalars(rec, "/belt/torque/motor", t, run.extra["belt.motor.force"],
                         "τ_M (N·m)", BLUE)
        send_mujoco_geometry(rec, "/belt/world", "belt_drive",
                             {"belt.motor": m.position, "belt.load": ld.position}, t,
                             decimate(t.size, 2000))
    close_recording(rec, path, spawn)
