"""The two-arm rig's Rerun recording: loci on the workpiece, end-effector paths, 3D arms, joints.

Entities (all series in bulk with ``rr.send_columns`` on the ``time`` timeline):

- ``/arms/workpiece/objective``, ``/achieved``, ``/rigid_plate`` (2D, static): the objective
  locus and the achieved relative locus P_A − P_B on the translation-only workpiece, and the
  locus a plate rigidly fixed to B's last link would carry.
- ``/arms/world``: the arms animated in 3D from the MuJoCo scene's geometry (body frames of
  the compiled ``dual_arm`` scene at every recorded frame, drawn as link strips), each end
  effector's path in the global frame (planned and achieved), and the workpiece plate moving
  with B's tip with the objective locus drawn on it.
- ``/arms/joints/<joint>/{position,velocity,acceleration}``: planned (from the plan's
  commands by differences) and measured, with ±a_max lines on the accelerations.
- ``/arms/error/{x,y,contour}``: the error in X and Y and the contour error over time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.arm import DualArmParams
from planners.locus import Locus
from planners.plan import Plan
from sim.recording import (BLUE, GREEN, GREY, ORANGE, RED, body_positions, decimate,
                           open_recording, send_limit, send_mujoco_geometry, send_scalars,
                           send_strip2d, send_text,
                           time_column)
from sim.run import Run

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")
MAX_FRAMES = 800


def arms_blueprint() -> rrb.Blueprint:
    joint_views = [rrb.TimeSeriesView(origin=f"/arms/joints/{j}", name=j) for j in JOINTS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/arms/world", name="arms (MuJoCo geometry)"),
                rrb.Spatial2DView(origin="/arms/workpiece", name="locus on the workpiece"),
                rrb.Spatial2DView(origin="/camera", name="camera (twinrig sim --video)"),
                row_shares=[3, 3, 2],
            ),
            rrb.Vertical(
                rrb.Grid(*joint_views, name="joints"),
                rrb.TimeSeriesView(origin="/arms/error", name="error in X, Y and contour error"),
                rrb.TextDocumentView(origin="/arms/info", name="info"),
                row_shares=[3, 2, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def _send_arms(rec: rr.RecordingStream, t: np.ndarray, q: Mapping[str, np.ndarray],
               rel: tuple[np.ndarray, np.ndarray], locus: Locus) -> None:
    idx = decimate(t.size, MAX_FRAMES)
    send_mujoco_geometry(rec, "/arms/world/mujoco", "dual_arm", {j: q[j] for j in JOINTS}, t, idx)
    frames = body_positions("dual_arm", {j: q[j] for j in JOINTS}, idx,
                            {r: [f"{r}.{b}" for b in ("link2", "link3", "tip_body")] for r in "AB"})
    tc = [time_column(t[idx])]
    for r, color in (("A", BLUE), ("B", ORANGE)):
        strips = [frames[r][f] for f in range(idx.size)]
        rr.send_columns(f"/arms/world/{r}/links", indexes=tc,
                        columns=rr.LineStrips3D.columns(strips=strips).partition([1] * idx.size),
                        recording=rec)
        rec.log(f"/arms/world/{r}/links", rr.LineStrips3D.from_fields(colors=[color], radii=[0.008]),
                static=True)
    # the workpiece plate translates with B's tip; the objective locus is drawn on it
    btip = frames["B"][:, 2, :]
    rr.send_columns("/arms/world/plate", indexes=tc,
                    columns=rr.Transform3D.columns(translation=btip), recording=rec)
    pts = locus.sample(600)
    rec.log("/arms/world/plate/objective",
            rr.LineStrips3D([np.column_stack([pts, np.zeros(len(pts))])], colors=[GREY],
                            radii=[0.0004]), static=True)
    rec.log("/arms/world/plate/board",
            rr.Boxes3D(centers=[[0.015, 0.02, -0.003]], half_sizes=[[0.04, 0.05, 0.001]],
                       colors=[(230, 220, 190, 120)], fill_mode="solid"), static=True)
    tool = frames["A"][:, 2, :] - btip
    rr.send_columns("/arms/world/plate/tool", indexes=tc,
                    columns=rr.Points3D.columns(positions=tool), recording=rec)
    rec.log("/arms/world/plate/tool", rr.Points3D.from_fields(colors=[RED], radii=[0.0015]),
            static=True)


def record_arms(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool,
                rig: DualArmParams, locus: Locus,
                signals: Mapping[str, np.ndarray] | None = None) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path`` and/or the viewer.

    ``signals``: ``twinrig.rigs.arms.run_signals(plan, run)`` (achieved relative position,
    errors, rigid plate) when ``run`` is given.
    """
    rec = open_recording("twinrig_arms", path, spawn, arms_blueprint())
    ts, tp = plan.ts, plan.t
    # --- workpiece (2D) and global paths
    lp = locus.sample(800)
    send_strip2d(rec, "/arms/workpiece/objective", lp[:, 0], lp[:, 1], GREY, "objective locus")
    send_strip2d(rec, "/arms/workpiece/planned", plan["rel_x"], plan["rel_y"], BLUE, "planned P_A − P_B")
    for r, color in (("A", BLUE), ("B", ORANGE)):
        x, y = plan[f"{r}.ee_x"], plan[f"{r}.ee_y"]
        rec.log(f"/arms/world/paths/{r}.planned",
                rr.LineStrips3D([np.column_stack([x, y, np.zeros_like(x)])[decimate(x.size, 4000)]],
                                colors=[color], radii=[0.0003], labels=[f"{r} planned"]), static=True)
    # --- joints (planned)
    lim = {j: rig.arm(j[0]).a_max for j in JOINTS}
    for j in JOINTS:
        q = plan[j]
        send_scalars(rec, f"/arms/joints/{j}/position/planned", tp, q, f"{j} command", GREY)
        send_scalars(rec, f"/arms/joints/{j}/velocity/planned", tp[:-1], np.diff(q) / ts,
                     f"{j} planned velocity", GREY)
        send_scalars(rec, f"/arms/joints/{j}/acceleration/planned", tp[1:-1],
                     np.diff(q, 2) / ts ** 2, f"{j} planned acceleration", GREY)
    t_end = run.t if run is not None else tp
    for j in JOINTS:
        send_limit(rec, f"/arms/joints/{j}/acceleration/limit_hi", t_end, lim[j], "+a_max")
        send_limit(rec, f"/arms/joints/{j}/acceleration/limit_lo", t_end, -lim[j], "−a_max")
    info = [f"**rig** arms", f"**planner** {plan.planner}", f"**duration** {plan.duration:.4f} s",
            f"**locus** {locus.name} ({locus.length * 1e3:.2f} mm)"]
    if run is None:
        q = {j: plan[j] for j in JOINTS}
        _send_arms(rec, tp, q, (plan["rel_x"], plan["rel_y"]), locus)
    else:
        t = run.t
        q = {j: run.position(j) for j in JOINTS}
        for j in JOINTS:
            tr = run.joints[j]
            send_scalars(rec, f"/arms/joints/{j}/position/measured", t, tr.position, f"{j}", BLUE)
            send_scalars(rec, f"/arms/joints/{j}/velocity/measured", t, tr.velocity, f"{j}", BLUE)
            send_scalars(rec, f"/arms/joints/{j}/acceleration/measured", t, tr.acceleration,
                         f"{j}", BLUE)
        if signals is not None:
            send_strip2d(rec, "/arms/workpiece/achieved", signals["rel_x"], signals["rel_y"], RED,
                    "achieved P_A − P_B (MuJoCo)")
            send_strip2d(rec, "/arms/workpiece/rigid_plate", signals["rigid_plate.rel_x"],
                    signals["rigid_plate.rel_y"], GREEN, "on a plate fixed to B's last link")
            send_scalars(rec, "/arms/error/x", t, signals["err_x"], "error in X", BLUE)
            send_scalars(rec, "/arms/error/y", t, signals["err_y"], "error in Y", ORANGE)
            send_scalars(rec, "/arms/error/contour", t, signals["contour_error"],
                         "contour error", RED)
        for r, color in (("A", BLUE), ("B", ORANGE)):
            X, Y = rig.fk_global(r, q[f"{r}.alpha"], q[f"{r}.beta"])
            rec.log(f"/arms/world/paths/{r}.achieved",
                    rr.LineStrips3D([np.column_stack([X, Y, np.zeros_like(X)])[decimate(X.size, 4000)]],
                                    colors=[RED], radii=[0.0003], labels=[f"{r} achieved"]),
                    static=True)
        _send_arms(rec, t, q, (signals or {}).get("rel_x"), locus)
        info += ["", "**run metrics**"] + [f"- {k}: {v:.6g}" if isinstance(v, float) else f"- {k}: {v}"
                                          for k, v in run.metrics.items()]
    send_text(rec, "/arms/info", "\n\n".join(info))
    rec.flush()
    rec.disconnect()
