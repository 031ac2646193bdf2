"""The two-gantry rig's Rerun recording (thesis ch. 4, Figs 4.7–4.14).

Entities (every series in bulk with ``rr.send_columns`` on the ``time`` timeline):

- ``/gantry/locus/{objective,planned,achieved}`` (2D, static): the objective locus, the
  planned and the achieved (MuJoCo) relative locus P_A − P_B.
- ``/gantry/world``: both gantries animated in 3D from the compiled ``dual_gantry`` scene
  (carriage beams and stages at every recorded frame), each end effector's planned and
  achieved path in the global frame, and the workpiece plate moving with B's stage with the
  objective locus drawn on it and A's tool point over it.
- ``/gantry/axes/<joint>/{position,velocity,acceleration}``: planned (differences of the
  commands: the thesis's velocities and accelerations, eqs 4.16–4.17) and measured, with
  ±a_max lines on the accelerations.
- ``/gantry/speed/{planned,achieved}``: the tangential cooperative speed (Figs 4.12–4.13).
- ``/gantry/contribution/A``: robot A's cumulative contribution — its path length over the sum
  of both robots' path lengths so far (Fig. 4.11) — and ``/gantry/share/A`` its share per step.
- ``/gantry/mode``: 0 progressive, 1/2/3 robot A/B/both folding back (thesis planner only).
- ``/gantry/error/contour``: the contour error of the MuJoCo run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.gantry import DualGantryParams
from planners.locus import Locus
from planners.plan import Plan
from sim.recording import (BLUE, GREEN, GREY, ORANGE, RED, body_positions, decimate,
                           open_recording, send_limit, send_mujoco_geometry, send_scalars,
                           send_strip2d, send_text,
                           time_column)
from sim.run import Run

JOINTS = ("A.x", "A.y", "B.x", "B.y")
MAX_FRAMES = 800


def gantry_blueprint() -> rrb.Blueprint:
    axis_views = [rrb.TimeSeriesView(origin=f"/gantry/axes/{j}", name=j) for j in JOINTS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/gantry/world", name="gantries (MuJoCo geometry)"),
                rrb.Spatial2DView(origin="/gantry/locus", name="relative locus P_A − P_B"),
                rrb.Spatial2DView(origin="/camera", name="camera (twinrig sim --video)"),
                row_shares=[3, 2, 2],
            ),
            rrb.Vertical(
                rrb.Grid(*axis_views, name="axes"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="/gantry/speed", name="tangential speed"),
                    rrb.TimeSeriesView(origin="/gantry/contribution", name="A's contribution"),
                    rrb.TimeSeriesView(origin="/gantry/mode", name="mode"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="/gantry/error", name="contour error"),
                    rrb.TextDocumentView(origin="/gantry/info", name="info"),
                ),
                row_shares=[3, 2, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def contribution(x_a: np.ndarray, y_a: np.ndarray, x_b: np.ndarray, y_b: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Robot A's cumulative contribution (N,) and its share per step (N−1,) (Fig. 4.11)."""
    la = np.hypot(np.diff(x_a), np.diff(y_a))
    lb = np.hypot(np.diff(x_b), np.diff(y_b))
    ca, cb = np.concatenate([[0.0], np.cumsum(la)]), np.concatenate([[0.0], np.cumsum(lb)])
    tot = ca + cb
    cum = np.divide(ca, tot, out=np.full_like(tot, np.nan), where=tot > 0)
    step = np.divide(la, la + lb, out=np.full_like(la, np.nan), where=(la + lb) > 0)
    return cum, step


def _send_gantries(rec: rr.RecordingStream, t: np.ndarray, q: Mapping[str, np.ndarray],
                   rig: DualGantryParams, locus: Locus) -> None:
    idx = decimate(t.size, MAX_FRAMES)
    send_mujoco_geometry(rec, "/gantry/world/mujoco", "dual_gantry", {j: q[j] for j in JOINTS},
                         t, idx)
    fr = body_positions("dual_gantry", {j: q[j] for j in JOINTS}, idx,
                            {r: [f"{r}.carriage", f"{r}.stage"] for r in "AB"})
    tc = [time_column(t[idx])]
    for r, color in (("A", BLUE), ("B", ORANGE)):
        g = rig.robot(r)
        y0, y1 = g.y_range
        car = fr[r][:, 0, :]
        # the carriage beam spans the y travel at the carriage's x; the stage is a box on it
        sgn = 1.0 if r == "A" else -1.0
        strips = [np.array([[c[0], g.base[1] + y0 - 0.03, c[2] + sgn * 0.05],
                            [c[0], g.base[1] + y1 + 0.03, c[2] + sgn * 0.05]]) for c in car]
        rr.send_columns(f"/gantry/world/{r}/beam", indexes=tc,
                        columns=rr.LineStrips3D.columns(strips=strips).partition([1] * idx.size),
                        recording=rec)
        rec.log(f"/gantry/world/{r}/beam", rr.LineStrips3D.from_fields(colors=[color],
                                                                      radii=[0.006]), static=True)
        rr.send_columns(f"/gantry/world/{r}/stage", indexes=tc,
                        columns=rr.Transform3D.columns(translation=fr[r][:, 1, :]), recording=rec)
        rec.log(f"/gantry/world/{r}/stage/box",
                rr.Boxes3D(centers=[[0, 0, 0.06 * sgn]], half_sizes=[[0.02, 0.02, 0.015]],
                           colors=[color]), static=True)
    # the workpiece plate translates with B's stage (a world-aligned translation, so the plate's
    # frame has world axes); the tool's mark on it is P_A − P_B, which lies on the locus
    rec.log("/gantry/world/B/stage/plate",
            rr.Boxes3D(centers=[[0.0, -0.01, 0.004]], half_sizes=[[0.06, 0.06, 0.002]],
                       colors=[(230, 220, 190, 120)], fill_mode="solid"), static=True)
    pts = locus.sample(600)
    rec.log("/gantry/world/B/stage/objective",
            rr.LineStrips3D([np.column_stack([pts[:, 0], pts[:, 1], np.full(len(pts), -0.0065)])],
                            colors=[GREY], radii=[0.0003]), static=True)
    tool = fr["A"][:, 1, :] - fr["B"][:, 1, :]
    tool[:, 2] = -0.007
    rr.send_columns("/gantry/world/B/stage/tool", indexes=tc,
                    columns=rr.Points3D.columns(positions=tool), recording=rec)
    rec.log("/gantry/world/B/stage/tool", rr.Points3D.from_fields(colors=[RED], radii=[0.0012]),
            static=True)


def record_gantry(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool,
                  rig: DualGantryParams, locus: Locus,
                  signals: Mapping[str, np.ndarray] | None = None) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path`` and/or the viewer.

    ``signals``: ``twinrig.rigs.gantry.run_signals(plan, run)`` when ``run`` is given.
    """
    rec = open_recording("twinrig_gantry", path, spawn, gantry_blueprint())
    ts, tp = plan.ts, plan.t
    lp = locus.sample(800)
    send_strip2d(rec, "/gantry/locus/objective", lp[:, 0], lp[:, 1], GREY, "objective locus")
    send_strip2d(rec, "/gantry/locus/planned", plan["rel_x"], plan["rel_y"], BLUE, "planned P_A − P_B")
    for r, color in (("A", BLUE), ("B", ORANGE)):
        x, y = plan[f"{r}.ee_x"], plan[f"{r}.ee_y"]
        rec.log(f"/gantry/world/paths/{r}.planned",
                rr.LineStrips3D([np.column_stack([x, y, np.zeros_like(x)])[decimate(x.size, 4000)]],
                                colors=[color], radii=[0.0002], labels=[f"{r} planned"]),
                static=True)
    t_end = run.t if run is not None else tp
    for j in JOINTS:
        q = plan[j]
        lim = rig.robot(j[0]).a_max
        qp = np.concatenate([[q[0]], q])          # at rest before t = 0
        send_scalars(rec, f"/gantry/axes/{j}/position/planned", tp, q, f"{j} command", GREY)
        send_scalars(rec, f"/gantry/axes/{j}/velocity/planned", tp, np.diff(qp) / ts,
                     f"{j} planned velocity", GREY)
        send_scalars(rec, f"/gantry/axes/{j}/acceleration/planned", tp[:-1],
                     np.diff(qp, 2) / ts ** 2, f"{j} planned acceleration", GREY)
        send_limit(rec, f"/gantry/axes/{j}/acceleration/limit_hi", t_end, lim, "+a_max")
        send_limit(rec, f"/gantry/axes/{j}/acceleration/limit_lo", t_end, -lim, "−a_max")
    v_pl = np.hypot(np.diff(plan["rel_x"]), np.diff(plan["rel_y"])) / ts
    send_scalars(rec, "/gantry/speed/planned", tp[1:], v_pl, "planned tangential speed", BLUE)
    cum, share = contribution(plan["A.ee_x"], plan["A.ee_y"], plan["B.ee_x"], plan["B.ee_y"])
    ok = np.isfinite(cum)
    send_scalars(rec, "/gantry/contribution/A", tp[ok], cum[ok], "A's cumulative contribution",
                 BLUE)
    ok = np.isfinite(share)
    send_scalars(rec, "/gantry/share/A", tp[1:][ok], share[ok], "A's share per step", GREEN)
    if "mode" in plan.columns:
        send_scalars(rec, "/gantry/mode", tp, plan["mode"],
                     "mode: 0 progressive, 1 A / 2 B / 3 both folding back", ORANGE)
    m = plan.metrics
    info = [f"**rig** gantry", f"**planner** {plan.planner}",
            f"**completion time** {plan.duration:.4f} s",
            f"**locus** {locus.name} ({locus.length * 1e3:.2f} mm)",
            f"**limits** A {rig.a.a_max:g} m/s², B {rig.b.a_max:g} m/s² per axis",
            f"**fairness** {m.get('fairness_min', float('nan')):.3f} … "
            f"{m.get('fairness_max', float('nan')):.3f}"]
    if "fold_backs" in m:
        info.append(f"**fold-backs** {m['fold_backs']} (deepest {m['max_fold_back_degree']})")
    if run is None:
        _send_gantries(rec, tp, {j: plan[j] for j in JOINTS}, rig, locus)
    else:
        t = run.t
        q = {j: run.position(j) for j in JOINTS}
        for j in JOINTS:
            tr = run.joints[j]
            send_scalars(rec, f"/gantry/axes/{j}/position/measured", t, tr.position, j, BLUE)
            send_scalars(rec, f"/gantry/axes/{j}/velocity/measured", t, tr.velocity, j, BLUE)
            send_scalars(rec, f"/gantry/axes/{j}/acceleration/measured", t, tr.acceleration, j,
                         BLUE)
        if signals is not None:
            send_strip2d(rec, "/gantry/locus/achieved", signals["rel_x"], signals["rel_y"], RED,
                    "achieved P_A − P_B (MuJoCo)")
            send_scalars(rec, "/gantry/speed/achieved", t, signals["tangential_speed"],
                         "achieved tangential speed", RED)
            send_scalars(rec, "/gantry/error/contour", t, signals["contour_error"],
                         "contour error", RED)
        for r in "AB":
            X, Y = rig.robot(r).to_global(q[f"{r}.x"], q[f"{r}.y"])
            rec.log(f"/gantry/world/paths/{r}.achieved",
                    rr.LineStrips3D([np.column_stack([X, Y, np.zeros_like(X)])[decimate(X.size, 4000)]],
                                    colors=[RED], radii=[0.0002], labels=[f"{r} achieved"]),
                    static=True)
        _send_gantries(rec, t, q, rig, locus)
        info += ["", "**run metrics**"] + [f"- {k}: {v:.6g}" if isinstance(v, float) else
                                          f"- {k}: {v}" for k, v in run.metrics.items()]
    send_text(rec, "/gantry/info", "\n\n".join(info))
    rec.flush()
    rec.disconnect()
