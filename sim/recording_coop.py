"""The cooperative rigs' Rerun recording: what the two-arm and the two-gantry rig share.

A :class:`CoopRecorder` writes, under the rig's root ``/<name>`` (``/arms``, ``/gantry``):

- ``/<name>/<locus_group>/{objective,planned,achieved}`` (static, in the z = 0 plane, drawn
  in a 3-D view seen from +z with y up: :func:`sim.recording.plane_view`, so the coordinates
  read in the viewer are the true ones): the objective locus and the planned and achieved
  (MuJoCo) relative locus P_A − P_B;
- ``/<name>/world``: the scene's own MuJoCo geometry under ``world/mujoco``, each end
  effector's planned and achieved path in the global frame (``world/paths/<robot>.planned``,
  ``.achieved``) and what the rig draws itself (:meth:`CoopRecorder.send_world`);
- ``/<name>/<joint_group>/<joint>/{position,velocity,acceleration}/{planned,measured}`` with
  ±a_max lines ``acceleration/limit_hi``, ``limit_lo``; the planned velocity and acceleration
  are :func:`sim.recording.planned_derivatives` of the planned positions at the plan's ``ts``;
  ``<joint>/<force_group>/{measured,limit_hi,limit_lo}``: the actuator's force (its torque for
  a hinge) and the scene's force range, when the run has it;
- ``/<name>/error/{x,y,contour}``: the error in X and Y at the same instants and the contour
  error of the run; ``/<name>/info``: a text panel.

The layout has one unit per plot: a tab per quantity (position, velocity, acceleration,
force or torque) holding one plot per joint; every series' legend name ends with its unit
(:func:`sim.recording.unit_label`). The camera panel is laid out only for a run recorded with
``camera=True`` (``twinrig sim --video``).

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
from sim.recording import (BLUE, GREY, ORANGE, RED, body_positions, close_recording,
                           decimate, metrics_lines, open_recording, plane_view, scene_model,
                           planned_derivatives, send_limit, send_mujoco_geometry, send_path3d,
                           send_planar_strip, send_points_over_time, send_scalars, send_text,
                           time_column, unit_label)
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
        unit, force_group, force_unit: the joints' position unit (``rad``, ``m``), what the
            actuator exerts (``torque``, ``force``) and its unit (``N·m``, ``N``).
        world_up: the world's up axis as Rerun view coordinates (the arms move in the
            vertical x–y plane: ``RIGHT_HAND_Y_UP``; the gantries' table: ``RIGHT_HAND_Z_UP``).
        world_name, locus_name, left_shares: the 3-D world's and the locus plane's titles, and
            the row shares of the left column (world, locus, camera).
    """

    name: ClassVar[str]
    scene: ClassVar[str]
    joints: ClassVar[tuple[str, ...]]
    joint_group: ClassVar[str]
    locus_group: ClassVar[str]
    bodies: ClassVar[tuple[str, ...]]
    path_radius: ClassVar[float]
    duration_label: ClassVar[str] = "duration"
    unit: ClassVar[str]
    force_group: ClassVar[str]
    force_unit: ClassVar[str]
    world_up: ClassVar[rr.components.ViewCoordinates] = rr.ViewCoordinates.RIGHT_HAND_Z_UP
    world_name: ClassVar[str]
    locus_name: ClassVar[str] = "relative locus P_A − P_B (m)"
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

    def side_views(self, plan: Plan | None, measured: bool) -> tuple[rrb.Container | rrb.View, ...]:
        """The rows of the right column below the joint tabs (shares 2 and 1) for ``plan``
        (None: any), ``measured``: with a run's series (no empty plot of a plan alone)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ shared
    def quantities(self, forces: bool = True) -> tuple[tuple[str, str], ...]:
        """The joint series' groups and their units: (entity folder, unit), one tab each;
        ``forces``: with the actuators' forces (a run that has them)."""
        u = self.unit
        out = (("position", u), ("velocity", f"{u}/s"), ("acceleration", f"{u}/s²"))
        return out + ((self.force_group, self.force_unit),) if forces else out

    def locus_bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The objective locus's x and y extent with a 10 % margin, m."""
        p = self.locus.sample(400)
        lo, hi = p.min(axis=0), p.max(axis=0)
        pad = 0.1 * max(float((hi - lo).max()), 1e-3)
        return (float(lo[0] - pad), float(hi[0] + pad)), (float(lo[1] - pad), float(hi[1] + pad))

    def blueprint(self, camera: bool = False, plan: Plan | None = None,
                  run: Run | None = None) -> rrb.Blueprint:
        """The layout (see the module docstring) of a recording of ``plan`` (and ``run``):
        no panel that would stay empty; ``camera``: with the camera panel."""
        root = f"/{self.name}"
        tabs = [rrb.Grid(*(rrb.TimeSeriesView(origin=f"{root}/{self.joint_group}/{j}/{q}",
                                               name=unit_label(f"{j} {q}", u))
                           for j in self.joints), name=unit_label(q, u))
                for q, u in self.quantities(self.has_forces(run))]
        xr, yr = self.locus_bounds()
        left: list[rrb.View] = [
            rrb.Spatial3DView(origin=f"{root}/world", name=self.world_name),
            plane_view(f"{root}/{self.locus_group}", self.locus_name, xr, yr)]
        side = self.side_views(plan, run is not None)
        shares = list(self.left_shares[:2])
        if camera:
            left.append(rrb.Spatial2DView(origin="/camera", name="camera"))
            shares.append(self.left_shares[2])
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(*left, row_shares=shares),
                rrb.Vertical(
                    rrb.Tabs(*tabs, name=self.joint_group),
                    *side,
                    row_shares=[3, 2, 1][:1 + len(side)],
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
        send_planar_strip(rec, f"{root}/{self.locus_group}/objective", lp[:, 0], lp[:, 1],
                          GREY, "objective locus")
        send_planar_strip(rec, f"{root}/{self.locus_group}/planned", plan["rel_x"],
                          plan["rel_y"], BLUE, "planned P_A − P_B")
        given = self.locus.params.get("given_points_m")   # a user locus: the points it was
        if given:                                          # fitted to (CSV points, CAD vertices)
            g = np.asarray(given, dtype=float).reshape(-1, 2)
            rec.log(f"{root}/{self.locus_group}/given",
                    rr.Points3D(np.column_stack([g, np.zeros(len(g))]), colors=[ORANGE],
                                radii=[0.0003]), static=True)
        for r, color in ROBOTS:
            send_path3d(rec, f"{root}/world/paths/{r}.planned", plan[f"{r}.ee_x"],
                        plan[f"{r}.ee_y"], color, self.path_radius, f"{r} planned")
        tp = plan.t
        for j in self.joints:
            base = f"{root}/{self.joint_group}/{j}"
            q = plan[j]
            v, a = planned_derivatives(q, plan.ts)
            u = self.unit
            send_scalars(rec, f"{base}/position/planned", tp, q, f"{j} command ({u})", GREY)
            send_scalars(rec, f"{base}/velocity/planned", tp, v, f"{j} planned ({u}/s)", GREY)
            send_scalars(rec, f"{base}/acceleration/planned", tp, a, f"{j} planned ({u}/s²)",
                         GREY)
            lim = self.a_max(j)
            send_limit(rec, f"{base}/acceleration/limit_hi", t_end, lim, f"+a_max ({u}/s²)")
            send_limit(rec, f"{base}/acceleration/limit_lo", t_end, -lim, f"−a_max ({u}/s²)")
        self.plan_series(rec, plan)

    def send_measured(self, rec: rr.RecordingStream, run: Run,
                      signals: Signals | None) -> None:
        """The measured joint series, the achieved locus and paths, the run's errors."""
        root, t, u = f"/{self.name}", run.t, self.unit
        forcerange = self.force_ranges()
        for j in self.joints:
            base, tr = f"{root}/{self.joint_group}/{j}", run.joints[j]
            send_scalars(rec, f"{base}/position/measured", t, tr.position, f"{j} ({u})", BLUE)
            send_scalars(rec, f"{base}/velocity/measured", t, tr.velocity, f"{j} ({u}/s)", BLUE)
            send_scalars(rec, f"{base}/acceleration/measured", t, tr.acceleration,
                         f"{j} ({u}/s²)", BLUE)
            force = run.extra.get(f"{j}.force")
            if force is not None and self.has_forces(run):
                fg, fu = self.force_group, self.force_unit
                send_scalars(rec, f"{base}/{fg}/measured", t, force, f"{j} {fg} ({fu})", BLUE)
                if j in forcerange:
                    lo, hi = forcerange[j]
                    send_limit(rec, f"{base}/{fg}/limit_hi", t, hi, f"force range ({fu})")
                    send_limit(rec, f"{base}/{fg}/limit_lo", t, lo, f"force range ({fu})")
        if signals is not None:
            send_planar_strip(rec, f"{root}/{self.locus_group}/achieved", signals["rel_x"],
                              signals["rel_y"], RED, "achieved P_A − P_B (MuJoCo)")
            send_scalars(rec, f"{root}/error/x", t, signals["err_x"], "error in X (m)", BLUE)
            send_scalars(rec, f"{root}/error/y", t, signals["err_y"], "error in Y (m)", ORANGE)
            send_scalars(rec, f"{root}/error/contour", t, signals["contour_error"],
                         "contour error (m)", RED)
            self.run_series(rec, t, signals)
        for r, _ in ROBOTS:
            X, Y = self.to_global(r, *(run.position(j) for j in self.robot_joints(r)))
            send_path3d(rec, f"{root}/world/paths/{r}.achieved", X, Y, RED, self.path_radius,
                        f"{r} achieved")

    def has_forces(self, run: Run | None) -> bool:
        """Whether ``run`` holds every joint's actuator force (``<joint>.force``)."""
        return run is not None and all(f"{j}.force" in run.extra for j in self.joints)

    def force_ranges(self) -> dict[str, tuple[float, float]]:
        """Each joint's actuator force range in the scene (N or N·m), where it has one."""
        m = scene_model(self.scene)
        out = {}
        for j in self.joints:
            a = m.actuator(j).id
            if m.actuator_forcelimited[a]:
                lo, hi = m.actuator_forcerange[a]
                out[j] = (float(lo), float(hi))
        return out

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
               signals: Signals | None = None, camera: bool = False) -> None:
        """Write the recording of ``plan`` (and ``run`` if given) to ``path``; ``spawn``: then
        open it in the viewer (:mod:`sim.viewer`); ``signals``: the run's rig signals
        (achieved ``rel_x``, ``rel_y``, ``err_x``, ``err_y``, ``contour_error`` and the rig's
        own), when ``run`` is given; ``camera``: lay out the camera panel (``--video``)."""
        rec = open_recording(f"twinrig_{self.name}", path, spawn, self.blueprint(camera, plan, run))
        rec.log(f"/{self.name}/world", self.world_up, static=True)
        self.send_planned(rec, plan, run.t if run is not None else plan.t)
        if run is None:
            self.send_animation(rec, plan.t, {j: plan[j] for j in self.joints})
        else:
            self.send_measured(rec, run, signals)
            self.send_animation(rec, run.t, {j: run.position(j) for j in self.joints})
        send_text(rec, f"/{self.name}/info", self.info(plan, run))
        close_recording(rec, path, spawn)
