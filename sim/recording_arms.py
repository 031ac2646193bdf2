"""The two-arm rig's Rerun recording: loci on the workpiece, end-effector paths, 3D arms, joints.

The shared parts are :class:`sim.recording_coop.CoopRecorder`'s; entities (all series in bulk
with ``rr.send_columns`` on the ``time`` timeline):

- ``/arms/workpiece/objective``, ``/planned``, ``/achieved``, ``/rigid_plate`` (static, the
  plane z = 0 seen from +z with y up):
  the objective locus, the planned and the achieved relative locus P_A − P_B on the
  translation-only workpiece, and the locus a plate rigidly fixed to B's last link would carry.
- ``/arms/world``: the arms animated in 3D from the MuJoCo scene's geometry (``world/mujoco``)
  and as link strips through the compiled ``dual_arm`` scene's body frames
  (``world/{A,B}/links``), each end effector's path in the global frame (planned and
  achieved), and the workpiece plate moving with B's tip (``world/plate``) with the objective
  locus drawn on it and A's tool point over it.
- ``/arms/joints/<joint>/{position,velocity,acceleration}``: planned (the velocity and
  acceleration by central and second differences of the commands, rad/s and rad/s²; see
  :func:`sim.recording.planned_derivatives`) and measured, with ±a_max lines on the
  accelerations; ``/arms/joints/<joint>/torque``: the actuator's torque (N·m) and its force
  range (gravity compensation comes on top of it). One tab per quantity, one plot per joint.
- ``/arms/error/{x,y,contour}``: the error in X and Y and the contour error over time.
- for a ``coop-optimal`` plan (issue 11), the split it found, along the locus on the
  workpiece view: ``/arms/workpiece/split/A`` (A's tip displacement d(s) from the start),
  ``/split/B`` (B's, d(s) − P(s)) and ``/split/pairs`` (the segment from B's displacement to
  A's at every 0.1 s, each a copy of the locus vector P(s) at that instant); and in the info
  panel which limit is active where and the lower bound.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.arm import DualArmParams
from planners.locus import Locus
from planners.plan import Plan
from sim.recording import BLUE, GREEN, ORANGE, send_planar_strip, send_strips_over_time, send_translations
from sim.recording_coop import ROBOTS, CoopRecorder, Signals
from sim.run import Run

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")


class ArmsRecorder(CoopRecorder[DualArmParams]):
    """The two-arm rig's hooks: links as strips, the plate on B's tip, X/Y errors."""

    name = "arms"
    scene = "dual_arm"
    joints = JOINTS
    joint_group = "joints"
    locus_group = "workpiece"
    bodies = ("{r}.link2", "{r}.link3", "{r}.tip_body")
    path_radius = 0.0003
    unit = "rad"
    force_group = "torque"
    force_unit = "N·m"
    world_up = rr.ViewCoordinates.RIGHT_HAND_Y_UP
    world_name = "arms (MuJoCo geometry)"
    locus_name = "locus on the workpiece (m)"
    left_shares = (3, 3, 2)

    def a_max(self, joint: str) -> float:
        return self.rig.arm(joint[0]).a_max

    def to_global(self, robot: str, q1: np.ndarray, q2: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        return self.rig.fk_global(robot, q1, q2)

    def send_world(self, rec: rr.RecordingStream, index: Sequence[rr.TimeColumn],
                   frames: Mapping[str, np.ndarray]) -> None:
        for r, color in ROBOTS:
            send_strips_over_time(rec, f"/arms/world/{r}/links", index, list(frames[r]), color,
                                  0.008)
        # the workpiece plate translates with B's tip; the objective locus is drawn on it
        btip = frames["B"][:, 2, :]
        send_translations(rec, "/arms/world/plate", index, btip)
        self.send_workpiece(rec, "/arms/world/plate", index, frames["A"][:, 2, :] - btip,
                            board="board", center=(0.015, 0.02, -0.003),
                            half_sizes=(0.04, 0.05, 0.001), z=0.0, line_radius=0.0004,
                            tool_radius=0.0015)

    def plan_series(self, rec: rr.RecordingStream, plan: Plan) -> None:
        if "split" not in plan.params:
            return
        x0, y0 = self.rig.start
        da = np.column_stack([plan["A.ee_x"] - x0, plan["A.ee_y"] - y0])
        db = np.column_stack([plan["B.ee_x"] - x0, plan["B.ee_y"] - y0])
        send_planar_strip(rec, "/arms/workpiece/split/A", da[:, 0], da[:, 1], BLUE,
                          "A's tip displacement d(s)")
        send_planar_strip(rec, "/arms/workpiece/split/B", db[:, 0], db[:, 1], ORANGE,
                          "B's tip displacement d(s) - P(s)")
        step = max(1, int(round(0.1 / plan.ts)))
        pairs = [np.array([[b[0], b[1], 0.0], [a[0], a[1], 0.0]])   # the planar view: true y
                 for a, b in zip(da[::step], db[::step])]
        rec.log("/arms/workpiece/split/pairs",
                rr.LineStrips3D(pairs, colors=[GREEN], radii=[0.00005]), static=True)

    def info_lines(self, plan: Plan) -> list[str]:
        m = plan.metrics
        if "split" not in plan.params:
            return []
        act = ", ".join(f"{k[len('active.'):]} {v * 100:.0f} %" for k, v in m.items()
                        if k.startswith("active.") and v > 0)
        return [f"**split** best constant w = {m['constant_split_w']:.3f} "
                f"({m['constant_split_time']:.3f} s); optimised {plan.duration:.3f} s",
                f"**lower bound** {m['lower_bound']:.3f} s (relaxation)",
                f"**at a limit** (share of samples) {act}"]

    def run_series(self, rec: rr.RecordingStream, t: np.ndarray, signals: Signals) -> None:
        send_planar_strip(rec, "/arms/workpiece/rigid_plate", signals["rigid_plate.rel_x"],
                          signals["rigid_plate.rel_y"], GREEN, "on a plate fixed to B's last link")

    def side_views(self, plan: Plan | None, measured: bool) -> tuple[rrb.View, ...]:
        info = rrb.TextDocumentView(origin="/arms/info", name="info")
        if not measured:
            return (info,)
        return (rrb.TimeSeriesView(origin="/arms/error",
                                   name="error in X, Y and contour error (m)"), info)


def record_arms(plan: Plan, run: Run | None, path: str | Path | None, spawn: bool,
                rig: DualArmParams, locus: Locus,
                signals: Mapping[str, np.ndarray] | None = None, camera: bool = False
                ) -> None:
    """Write the recording of ``plan`` (and ``run`` if given) to ``path``; ``spawn``: then
    open it in the viewer; ``camera``: lay out the camera panel (``twinrig sim --video``).

    ``signals``: ``twinrig.rigs.arms.run_signals(plan, run)`` (achieved relative position,
    errors, rigid plate) when ``run`` is given.
    """
    ArmsRecorder(rig, locus).record(plan, run, path, spawn, signals, camera)


__all__ = ["JOINTS", "ArmsRecorder", "record_arms"]
