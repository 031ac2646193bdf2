"""The two-gantry rig's Rerun recording (thesis ch. 4, Figs 4.7–4.14).

The shared parts are :class:`sim.recording_coop.CoopRecorder`'s; entities (every series in
bulk with ``rr.send_columns`` on the ``time`` timeline):

- ``/gantry/locus/{objective,planned,achieved}`` (static, the plane z = 0 seen from +z with
  y up): the objective locus, the planned and the achieved (MuJoCo) relative locus P_A − P_B.
- ``/gantry/world``: both gantries animated in 3D from the compiled ``dual_gantry`` scene
  (``world/mujoco``; and carriage beams and stages, ``world/{A,B}/{beam,stage}``, at every
  recorded frame), each end effector's planned and achieved path in the global frame, and the
  workpiece plate moving with B's stage with the objective locus drawn on it and A's tool
  point over it.
- ``/gantry/axes/<joint>/{position,velocity,acceleration}``: planned (the velocity and
  acceleration by central and second differences of the commands, m/s and m/s²; see
  :func:`sim.recording.planned_derivatives`) and measured, with ±a_max lines on the
  accelerations; ``/gantry/axes/<joint>/force``: the actuator's force (N) and its force range.
  One tab per quantity, one plot per axis.
- ``/gantry/speed/{planned,achieved}``: the tangential cooperative speed (Figs 4.12–4.13),
  both by central differences.
- ``/gantry/contribution/A``: robot A's cumulative contribution — its path length over the sum
  of both robots' path lengths so far (Fig. 4.11) — and ``/gantry/share/A`` its share per step.
- ``/gantry/mode``: 0 progressive, 1/2/3 robot A/B/both folding back (thesis planner only).
- ``/gantry/error/{x,y,contour}``: the error in X and in Y at the same instants (the run
  metrics' ``max_err_x``, ``max_err_y``) and the contour error of the MuJoCo run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.gantry import DualGantryParams
from planners.locus import Locus
from planners.plan import Plan
from sim.recording import (BLUE, GREEN, ORANGE, RED, planned_derivatives, send_scalars,
                           send_strips_over_time, send_translations)
from sim.recording_coop import ROBOTS, CoopRecorder, Signals
from sim.run import Run

JOINTS = ("A.x", "A.y", "B.x", "B.y")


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


class GantryRecorder(CoopRecorder[DualGantryParams]):
    """The two-gantry rig's hooks: beams and stages, the plate on B's stage, and the series of
    Figs 4.11–4.13 (tangential speed, A's contribution and share) and the planner's mode."""

    name = "gantry"
    scene = "dual_gantry"
    joints = JOINTS
    joint_group = "axes"
    locus_group = "locus"
    bodies = ("{r}.carriage", "{r}.stage")
    path_radius = 0.0002
    unit = "m"
    force_group = "force"
    force_unit = "N"
    duration_label = "completion time"
    world_name = "gantries (MuJoCo geometry)"

    def a_max(self, joint: str) -> float:
        return self.rig.robot(joint[0]).a_max

    def to_global(self, robot: str, q1: np.ndarray, q2: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        return self.rig.robot(robot).to_global(q1, q2)

    def send_world(self, rec: rr.RecordingStream, index: Sequence[rr.TimeColumn],
                   frames: Mapping[str, np.ndarray]) -> None:
        for r, color in ROBOTS:
            g = self.rig.robot(r)
            y0, y1 = g.y_range
            # the carriage beam spans the y travel at the carriage's x; the stage is a box on it
            sgn = 1.0 if r == "A" else -1.0
            strips = [np.array([[c[0], g.base[1] + y0 - 0.03, c[2] + sgn * 0.05],
                                [c[0], g.base[1] + y1 + 0.03, c[2] + sgn * 0.05]])
                      for c in frames[r][:, 0, :]]
            send_strips_over_time(rec, f"/gantry/world/{r}/beam", index, strips, color, 0.006)
            send_translations(rec, f"/gantry/world/{r}/stage", index, frames[r][:, 1, :])
            rec.log(f"/gantry/world/{r}/stage/box",
                    rr.Boxes3D(centers=[[0, 0, 0.06 * sgn]], half_sizes=[[0.02, 0.02, 0.015]],
                               colors=[color]), static=True)
        # the workpiece plate translates with B's stage (a world-aligned translation, so the
        # plate's frame has world axes); the tool's mark on it is P_A − P_B, on the locus
        tool = frames["A"][:, 1, :] - frames["B"][:, 1, :]
        tool[:, 2] = -0.007
        self.send_workpiece(rec, "/gantry/world/B/stage", index, tool, board="plate",
                            center=(0.0, -0.01, 0.004), half_sizes=(0.06, 0.06, 0.002),
                            z=-0.0065, line_radius=0.0003, tool_radius=0.0012)

    def plan_series(self, rec: rr.RecordingStream, plan: Plan) -> None:
        tp = plan.t
        vx, _ = planned_derivatives(plan["rel_x"], plan.ts)
        vy, _ = planned_derivatives(plan["rel_y"], plan.ts)
        send_scalars(rec, "/gantry/speed/planned", tp, np.hypot(vx, vy),
                     "planned tangential speed (m/s)", BLUE)
        cum, share = contribution(plan["A.ee_x"], plan["A.ee_y"], plan["B.ee_x"], plan["B.ee_y"])
        ok = np.isfinite(cum)
        send_scalars(rec, "/gantry/contribution/A", tp[ok], cum[ok],
                     "A's cumulative contribution (1)", BLUE)
        ok = np.isfinite(share)
        send_scalars(rec, "/gantry/share/A", tp[1:][ok], share[ok], "A's share per step (1)", GREEN)
        if "mode" in plan.columns:
            send_scalars(rec, "/gantry/mode", tp, plan["mode"],
                         "mode: 0 progressive, 1 A / 2 B / 3 both folding back (code)",
                         ORANGE)

    def run_series(self, rec: rr.RecordingStream, t: np.ndarray, signals: Signals) -> None:
        send_scalars(rec, "/gantry/speed/achieved", t, signals["tangential_speed"],
                     "achieved tangential speed (m/s)", RED)

    def info_lines(self, plan: Plan) -> list[str]:
        m = plan.metrics
        lines = [f"**limits** A {self.rig.a.a_max:g} m/s², B {self.rig.b.a_max:g} m/s² per axis",
                 (f"**fairness** {m.get('fairness_min', float('nan')):.3f} … "
                  f"{m.get('fairness_max', float('nan')):.3f}")]
        if "fold_backs" in m:
            lines.append(f"**fold-backs** {m['fold_backs']} (deepest {m['max_fold_back_degree']})")
        return lines

    def side_views(self, plan: Plan | None, measured: bool) -> tuple[rrb.Container, ...]:
        top: list[rrb.View] = [
            rrb.TimeSeriesView(origin="/gantry/speed", name="tangential speed (m/s)"),
            rrb.TimeSeriesView(origin="/gantry", contents=["/gantry/contribution/**",
                                                           "/gantry/share/**"],
                               name="A's contribution and share per step (1)")]
        if plan is None or "mode" in plan.columns:
            top.append(rrb.TimeSeriesView(origin="/gantry/mode", name="planner mode (code)"))
        bottom: list[rrb.View] = [rrb.TextDocumentView(origin="/gantry/info", name="info")]
        if measured:
            bottom.insert(0, rrb.TimeSeriesView(origin="/gantry/error",
                                                name="error in X, Y and contour error (m)"))
        return (rrb.Horizontal(*top), rrb.Horizontal(*bottom))


def record_gantry(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool,
                  rig: DualGantryParams, locus: Locus,
                  signals: Mapping[str, np.ndarray] | None = None, camera: bool = False
                  ) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path``; ``spawn``: then
    open it in the viewer; ``camera``: lay out the camera panel (``twinrig sim --video``).

    ``signals``: ``twinrig.rigs.gantry.run_signals(plan, run)`` when ``run`` is given.
    """
    GantryRecorder(rig, locus).record(plan, run, path, spawn, signals, camera)


__all__ = ["JOINTS", "GantryRecorder", "contribution", "record_gantry"]
