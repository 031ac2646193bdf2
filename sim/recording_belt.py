"""The belt rig's Rerun recording: a plan and (optionally) its run, with a blueprint.

Entities (time series on the ``time`` timeline, s):
``/belt/position/{reference,command,motor,load}`` (rad), ``/belt/velocity/{reference,motor,
motor_derived,motor_rigid,load,limit}`` (rad/s), ``/belt/acceleration/{reference,motor,
motor_filtered,load,limit}`` (rad/s²), ``/belt/load_error`` (rad), ``/belt/torque/motor``
(N·m), and ``/belt/world/...``: the pulleys turning in 3D.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.belt import BeltDriveParams
from planners.plan import Plan
from sim.belt_metrics import belt_run_signals
from sim.recording import decimate, open_recording, send_limit, send_scalars, send_text
from sim.run import Run

BLUE, ORANGE, GREEN, GREY, PURPLE = (31, 119, 180), (255, 127, 14), (44, 160, 44), (127, 127, 127), (148, 103, 189)


def belt_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/belt/position", name="position (rad)"),
                rrb.TimeSeriesView(origin="/belt/velocity", name="velocity (rad/s)"),
                rrb.TimeSeriesView(origin="/belt/acceleration", name="acceleration (rad/s²)"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/belt/load_error", name="load error θ_L − target (rad)"),
                rrb.TimeSeriesView(origin="/belt/torque", name="motor torque (N·m)"),
                rrb.Spatial3DView(origin="/belt/world", name="belt drive"),
                rrb.Spatial2DView(origin="/camera", name="camera (twinrig sim --video)"),
                rrb.TextDocumentView(origin="/belt/info", name="plan"),
            ),
        ),
        collapse_panels=True,
    )


def record_belt(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool = False,
                params: BeltDriveParams | None = None) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path`` / the viewer."""
    params = params or BeltDriveParams()
    rec = open_recording("twinrig_belt", path, spawn, belt_blueprint())
    ts = plan.ts
    tp = plan.t
    r = plan["belt.reference"]
    send_scalars(rec, "/belt/position/reference", tp, r, "reference r", GREY)
    send_scalars(rec, "/belt/position/command", tp, plan["belt.motor"], "command u (modified taught data)", PURPLE)
    send_scalars(rec, "/belt/velocity/reference", tp[:-1], np.diff(r) / ts, "reference ṙ", GREY)
    send_scalars(rec, "/belt/acceleration/reference", tp[1:-1], np.diff(r, 2) / ts**2, "reference r̈", GREY)
    v_max = float(plan.params.get("v_max", 0.0) or 0.0)
    a_max = float(plan.params.get("a_max", 0.0) or 0.0)
    t_end = run.t if run is not None else tp
    if v_max:
        send_limit(rec, "/belt/velocity/limit", t_end, v_max, "v_max")
    if a_max:
        send_limit(rec, "/belt/acceleration/limit", t_end, a_max, "a_max")
    info = [f"**planner** {plan.planner}", f"**duration** {plan.duration:.6g} s",
            f"**ts** {ts * 1e6:g} µs"]
    info += [f"**{k}** {v}" for k, v in plan.params.items() if k != "belt"]
    if run is not None:
        info += ["", "**run metrics**"] + [f"- {k}: {v}" for k, v in run.metrics.items()]
    send_text(rec, "/belt/info", "\n\n".join(info))
    if run is not None:
        t = run.t
        m, ld = run.joints["belt.motor"], run.joints["belt.load"]
        sig = belt_run_signals(plan, run, params)
        send_scalars(rec, "/belt/position/motor", t, m.position, "motor θ_M", BLUE)
        send_scalars(rec, "/belt/position/load", t, ld.position, "load θ_L", ORANGE)
        send_scalars(rec, "/belt/velocity/motor", t, m.velocity, "motor θ̇_M (exact)", BLUE)
        send_scalars(rec, "/belt/velocity/motor_derived", t, sig["belt.motor.vel_derived"],
                     "motor θ̇_M (differentiated positions)", GREEN)
        send_scalars(rec, "/belt/velocity/motor_rigid", t, sig["belt.motor.vel_rigid"],
                     "motor, rigid-belt model", PURPLE)
        send_scalars(rec, "/belt/velocity/load", t, ld.velocity, "load θ̇_L", ORANGE)
        send_scalars(rec, "/belt/acceleration/motor", t, m.acceleration, "motor θ̈_M (exact)", BLUE)
        send_scalars(rec, "/belt/acceleration/motor_filtered", t, sig["belt.motor.acc_filtered"],
                     "motor θ̈_M (Chebyshev 100 Hz)", GREEN)
        send_scalars(rec, "/belt/acceleration/load", t, ld.acceleration, "load θ̈_L", ORANGE)
        send_scalars(rec, "/belt/load_error", t, sig["belt.load_error"], "θ_L − target", ORANGE)
        send_scalars(rec, "/belt/torque/motor", t, run.extra["belt.motor.force"], "τ_M", BLUE)
        _send_pulleys(rec, t, m.position, ld.position)
    rec.flush()
    rec.disconnect()


def _z_quaternions(angle: np.ndarray) -> np.ndarray:
    """Rotations about z by ``angle`` (N,) rad as xyzw quaternions (N, 4)."""
    h = 0.5 * np.asarray(angle, float)
    return np.column_stack([np.zeros_like(h), np.zeros_like(h), np.sin(h), np.cos(h)])


def _send_pulleys(rec: rr.RecordingStream, t: np.ndarray, qm: np.ndarray, ql: np.ndarray) -> None:
    """Two pulleys with a spoke each, turning with θ_M and θ_L (at most 2000 frames)."""
    idx = decimate(t.size, 2000)
    for name, x, q, color in (("motor", 0.0, qm, (31, 119, 180)), ("load", 0.3, ql, (255, 127, 14))):
        ent = f"/belt/world/{name}"
        rec.log(ent, rr.Transform3D(translation=[x, 0.0, 0.0]), static=True)
        rec.log(f"{ent}/pulley", rr.Cylinders3D(lengths=[0.02], radii=[0.04], colors=[(160, 160, 160)]),
                static=True)
        rec.log(f"{ent}/pulley/spoke", rr.Boxes3D(half_sizes=[[0.035, 0.004, 0.011]], colors=[color]),
                static=True)
        rr.send_columns(f"{ent}/pulley", indexes=[rr.TimeColumn("time", duration=t[idx])],
                        columns=rr.Transform3D.columns(quaternion=_z_quaternions(q[idx])),
                        recording=rec)
    rec.log("/belt/world/belt", rr.LineStrips3D([[[0, 0.041, 0], [0.3, 0.041, 0]],
                                                 [[0, -0.041, 0], [0.3, -0.041, 0]]],
                                                colors=[(30, 30, 30)]), static=True)
