"""The cooperative rigs' Rerun recording: what the two-arm and the two-gantry rig share.

A :class:`CoopRecorder` writes, under the rig's root ``/<name>`` (``/arms``, ``/gantry``):

- ``/<name>/<locus_group>/{objective,planned,achieved}`` (2D, static): the objective locus and
  the planned and achieved (MuJoCo) relative locus P_A − P_B;
- ``/<name>/world``: the scene's own MuJoCo geometry under ``world/mujoco``, each end
  effector's planned and achieved path in the global frame (``world/paths/<robot>.planned``,
  ``.achieved``) and what the rig draws itself (:meth:`CoopRecorder.send_world`);
- ``/<name>/<joint_group>/<joint>/{position,velocity,acceleration}/{planned,measured}`` with
  ±a_max lines ``acceleration/limit_hi``, ``limit_lo``; the planned velocity and acceleration
  are :func:`sim.recording.planned_derivatives` of the planned positions at the plan's ``ts``;
- ``/<name>/error/contour``: the contour error of the run; ``/<name>/info``: a text panel.

A rig supplies the rest as class attributes and small hooks (its links or axes, its own
series and views): ``sim.recording_arms.ArmsRecorder``, ``sim.recording_gantry.GantryRecorder``.
Every series goes in bulk with ``rr.send_columns`` on the ``time`` timeline.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar, Generic, Mapping, Sequence, TypeVar

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from planners.locus import Locus
from planners.plan import Plan
from sim.recording import (BLUE, GREY, ORANGE, RED, body_positions, decimate, metrics_lines,
                           open_recording, planned_derivatives, send_limit, send_mujoco_geometry,
                           send_path3d, send_points_over_time, send_scalars, send_strip2d,
                           send_text, time_column)
from sim.run import Run

#: At most this many animation frames of the 3-D world.
MAX_FRAMES = 800
#: The robots and the colour each is drawn in.
ROBOTS = (("A", BLUE), ("B", ORANGE))
#: The colour of the workpiece plate (translucent).
PLATE_COLOR = (230, 220, 190, 120)

#: The rig's parameters (``DualArmParams``, ``DualGantryParams``).
R = TypeVar("R")
#: A run's rig signals by name, each (N,) (``twinrig.rigs.<rig>.run_signals``).
Signals = Mapping[str, np.ndarray]


class CoopRecorder(Generic[R]):
    """One cooperative rig's recording of the rig ``rig`` (its parameters) and the objective
    ``locus``; subclasses set the class attributes and the hooks.

    Class attributes:
        name: the rig, the root entity ``/<name>`` and the app id ``twinrig_<name>``.
        scene: the compiled MuJoCo scene drawn in 3-D.
        joints: the commanded joints, A's two then B's two (the plan's columns).
        joint_group: the folder of the joint series, ``/<name>/<joint_group>/<joint>/...``.
        locus_group: the folder of the 2-D loci, ``/<name>/<locus_group>/...``.
        bodies: the bodies of a robot (``{r}`` stands for A or B) whose world positions
            :meth:`send_world` gets, in this order.
        path_radius: the line radius of the global end-effector paths, m.
        duration_label: what the info panel calls the plan's duration.
        world_name, locus_name, left_shares: the 3-D and 2-D views' titles, and the row
            shares of the left column (3-D, 2-D, camera).
    """

    name: ClassVar[str]
    scene: ClassVar[str]
    joints: ClassVar[tuple[str, ...]]
    joint_group: ClassVar[str]
    locus_group: ClassVar[str]
    bodies: ClassVar[tuple[str, ...]]
    path_radius: ClassVar[float]
    duration_label: ClassVar[str] = "duration"
    world_name: ClassVar[str]
    locus_name: ClassVar[str] = "relative locus P_A − P_B"
    left_shares: ClassVar[tuple[int, ...]] = (3, 2, 2)

    def __init__(self, rig: R, locus: Locus) -> None:
        self.rig = rig
        self.locus = locus

    # ------------------------------------------------------------------ the rig's hooks
    def a_max(self, joint: str) -> float:
        """The acceleration limit of ``joint``, its unit/s²."""
        raise NotImplementedError

    def to_global(self, robot: str, q1: np.ndarray, q2: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``robot``'s end effector (X, Y) in the global frame, m, from its two joints (N,)."""
        raise NotImplementedError

    def send_world(self, rec: rr.RecordingStream, index: Sequence[rr.TimeColumn],
                   frames: Mapping[str, np.ndarray]) -> None:
        """Draw the rig's own 3-D parts; ``frames[robot]``: (F, len(bodies), 3) world
        positions of the robot's :attr:`bodies` at the frames of ``index``."""
        raise NotImplementedError

    def plan_series(self, rec: rr.RecordingStream, plan: Plan) -> None:
        """The rig's own series of the plan (none by default)."""

    def run_series(self, rec: rr.RecordingStream, t: np.ndarray, signals: Signals) -> None:
        """The rig's own series of the run's ``signals`` at times ``t`` (none by default)."""

    def info_lines(self, plan: Plan) -> list[str]:
        """Lines of the info panel after the rig, planner, duration and locus."""
        return []

    @classmethod
    def side_views(cls) -> tuple[rrb.Container | rrb.View, ...]:
        """The rows of the right column below the joint grid (shares 2 and 1)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ shared
    @classmethod
    def blueprint(cls) -> rrb.Blueprint:
        root = f"/{cls.name}"
        joint_views = [rrb.TimeSeriesView(origin=f"{root}/{cls.joint_group}/{j}", name=j)
                       for j in cls.joints]
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial3DView(origin=f"{root}/world", name=cls.world_name),
                    rrb.Spatial2DView(origin=f"{root}/{cls.locus_group}", name=cls.locus_name),
                    rrb.Spatial2DView(origin="/camera", name="camera (twinrig sim --video)"),
                    row_shares=list(cls.left_shares),
                ),
                rrb.Vertical(
                    rrb.Grid(*joint_views, name=cls.joint_group),
                    *cls.side_views(),
                    row_shares=[3, 2, 1],
                ),
                column_shares=[1, 1],
            ),
            collapse_panels=True,
        )

    def robot_joints(self, robot: str) -> tuple[str, str]:
        """``robot``'s two joints, in plan order."""
        first, second = (j for j in self.joints if j.startswith(f"{robot}."))
        return first, second

    def send_planned(self, rec: rr.RecordingStream, plan: Plan, t_end: np.ndarray) -> None:
        """The objective and planned loci, the planned paths and the planned joint series."""
        root = f"/{self.name}"
        lp = self.locus.sample(800)
        send_strip2d(rec, f"{root}/{self.locus_group}/objective", lp[:, 0], lp[:, 1], GREY,
                     "objective locus")
        send_strip2d(rec, f"{root}/{self.locus_group}/planned", plan["rel_x"], plan["rel_y"],
                     BLUE, "planned P_A − P_B")
        given = self.locus.params.get("given_points_m")   # a user locus: the points it was
        if given:                                          # fitted to (CSV points, CAD vertices)
            g = np.asarray(given, dtype=float).reshape(-1, 2)
            rec.log(f"{root}/{self.locus_group}/given",
                    rr.Points2D(np.column_stack([g[:, 0], -g[:, 1]]), colors=[ORANGE],
                                radii=[0.0003]), static=True)
        for r, color in ROBOTS:
            send_path3d(rec, f"{root}/world/paths/{r}.planned", plan[f"{r}.ee_x"],
                        plan[f"{r}.ee_y"], color, self.path_radius, f"{r} planned")
        tp = plan.t
        for j in self.joints:
            base = f"{root}/{self.joint_group}/{j}"
            q = plan[j]
            v, a = planned_derivatives(q, plan.ts)
            send_scalars(rec, f"{base}/position/planned", tp, q, f"{j} command", GREY)
            send_scalars(rec, f"{base}/velocity/planned", tp, v, f"{j} planned velocity", GREY)
            send_scalars(rec, f"{base}/acceleration/planned", tp, a,
                         f"{j} planned acceleration", GREY)
            lim = self.a_max(j)
            send_limit(rec, f"{base}/acceleration/limit_hi", t_end, lim, "+a_max")
            send_limit(rec, f"{base}/acceleration/limit_lo", t_end, -lim, "−a_max")
        self.plan_series(rec, plan)

    def send_measured(self, rec: rr.RecordingStream, run: Run,
                      signals: Signals | None) -> None:
        """The measured joint series, the achieved locus and paths, the run's errors."""
        root, t = f"/{self.name}", run.t
        for j in self.joints:
            base, tr = f"{root}/{self.joint_group}/{j}", run.joints[j]
            send_scalars(rec, f"{base}/position/measured", t, tr.position, j, BLUE)
            send_scalars(rec, f"{base}/velocity/measured", t, tr.velocity, j, BLUE)
            send_scalars(rec, f"{base}/acceleration/measured", t, tr.acceleration, j, BLUE)
        if signals is not None:
            send_strip2d(rec, f"{root}/{self.locus_group}/achieved", signals["rel_x"],
                         signals["rel_y"], RED, "achieved P_A − P_B (MuJoCo)")
            send_scalars(rec, f"{root}/error/contour", t, signals["contour_error"],
                         "contour error", RED)
            self.run_series(rec, t, signals)
        for r, _ in ROBOTS:
            X, Y = self.to_global(r, *(run.position(j) for j in self.robot_joints(r)))
            send_path3d(rec, f"{root}/world/paths/{r}.achieved", X, Y, RED, self.path_radius,
                        f"{r} achieved")

    def send_animation(self, rec: rr.RecordingStream, t: np.ndarray,
                       q: Mapping[str, np.ndarray]) -> None:
        """The 3-D world posed at the joint positions ``q`` (each (N,)) at times ``t`` (N,)."""
        idx = decimate(t.size, MAX_FRAMES)
        q = {j: q[j] for j in self.joints}
        send_mujoco_geometry(rec, f"/{self.name}/world/mujoco", self.scene, q, t, idx)
        frames = body_positions(self.scene, q, idx,
                                {r: [b.format(r=r) for b in self.bodies] for r, _ in ROBOTS})
        self.send_world(rec, [time_column(t[idx])], frames)

    def send_workpiece(self, rec: rr.RecordingStream, frame: str,
                       index: Sequence[rr.TimeColumn], tool: np.ndarray, *, board: str,
                       center: Sequence[float], half_sizes: Sequence[float], z: float,
                       line_radius: float, tool_radius: float) -> None:
        """The workpiece plate in the moving (world-aligned) ``frame``: a board, the objective
        locus drawn on it at height ``z`` and the tool's mark ``tool`` (F, 3) in that frame,
        which for P_A − P_B lies on the locus."""
        rec.log(f"{frame}/{board}",
                rr.Boxes3D(centers=[center], half_sizes=[half_sizes], colors=[PLATE_COLOR],
                           fill_mode="solid"), static=True)
        pts = self.locus.sample(600)
        rec.log(f"{frame}/objective",
                rr.LineStrips3D([np.column_stack([pts[:, 0], pts[:, 1], np.full(len(pts), z)])],
                                colors=[GREY], radii=[line_radius]), static=True)
        send_points_over_time(rec, f"{frame}/tool", index, tool, RED, tool_radius)

    def info(self, plan: Plan, run: Run | None) -> str:
        lines = [f"**rig** {self.name}", f"**planner** {plan.planner}",
                 f"**{self.duration_label}** {plan.duration:.4f} s",
                 f"**locus** {self.locus.name} ({self.locus.length * 1e3:.2f} mm)",
                 *self.info_lines(plan)]
        if run is not None:
            lines += ["", "**run metrics**", *metrics_lines(run.metrics)]
        return "\n\n".join(lines)

    def record(self, plan: Plan, run: Run | None, path: str | Path | None, spawn: bool,
               signals: Signals | None = None) -> None:
        """Write the recording of ``plan`` (and ``run`` if given) to ``path`` and/or the
        viewer; ``signals``: the run's rig signals (achieved ``rel_x``, ``rel_y``,
        ``contour_error`` and the rig's own), when ``run`` is given."""
        rec = open_recording(f"twinrig_{self.name}", path, spawn, self.blueprint())
        self.send_planned(rec, plan, run.t if run is not None else plan.t)
        if run is None:
            self.send_animation(rec, plan.t, {j: plan[j] for j in self.joints})
        else:
            self.send_measured(rec, run, signals)
            self.send_animation(rec, run.t, {j: run.position(j) for j in self.joints})
        send_text(rec, f"/{self.name}/info", self.info(plan, run))
        rec.flush()
        rec.disconnect()
