"""What the two cooperative rigs' report figures share (arms, ch. 3; gantries, ch. 4).

- :func:`locus_panel`: the relative locus P_A − P_B in the cooperative space — the objective
  (the plan's ``rel_x, rel_y``), the planned relative motion (from the plan's end-effector
  columns, relative to the start) and the executed one (the run's ``rel_x, rel_y``), in mm.
- :func:`error_figure`: the contour error along the locus (against the objective's arc
  length at the same instant) and the errors in X and Y against time, in mm, plus each
  commanded joint's following error (measured − command) when ``following`` says so.

Loci are drawn with the world's y up and equal axes.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.axes import Axes

from planners.plan import Plan
from sim.run import Run
from twinrig.figures.common import (C_A, C_B, C_MEAS, C_PLAN, MM, RigFigure, arc_length,
                                    extend, finish, mark_time, new_figure, plot, plot_xy)


def planned_relative(plan: Plan) -> tuple[np.ndarray, np.ndarray] | None:
    """The planned P_A − P_B relative to the start, from the plan's end-effector columns
    (m, each (N,)), or None if the plan has none."""
    cols = ("A.ee_x", "A.ee_y", "B.ee_x", "B.ee_y")
    if not all(c in plan.columns for c in cols):
        return None
    rx = plan["A.ee_x"] - plan["B.ee_x"]
    ry = plan["A.ee_y"] - plan["B.ee_y"]
    return rx - rx[0], ry - ry[0]


def objective(plan: Plan | None, run: Run | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The objective relative locus (m): the plan's ``rel_x, rel_y``, else the run's
    ``rel_x.ref, rel_y.ref``; None if neither has one."""
    if plan is not None and "rel_x" in plan.columns:
        return plan["rel_x"], plan["rel_y"]
    if run is not None and "rel_x.ref" in run.extra:
        return run.extra["rel_x.ref"], run.extra["rel_y.ref"]
    return None


def locus_panel(ax: Axes, plan: Plan | None, run: Run | None) -> None:
    """Objective, planned and executed relative locus, mm, equal axes."""
    obj = objective(plan, run)
    if obj is not None:
        plot_xy(ax, obj[0] * MM, obj[1] * MM, "objective locus", "0.55", width=3.0)
    if plan is not None:
        pr = planned_relative(plan)
        if pr is not None:
            plot_xy(ax, pr[0] * MM, pr[1] * MM, "planned P_A − P_B", C_PLAN, style="--")
    if run is not None and "rel_x" in run.extra:
        plot_xy(ax, run.extra["rel_x"] * MM, run.extra["rel_y"] * MM,
                "executed P_A − P_B (measured)", C_MEAS)
    if obj is not None:
        ax.plot(obj[0][:1] * MM, obj[1][:1] * MM, "o", color="k", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    finish(ax, "X (mm)", "Y (mm)", "relative locus (cooperative space)")


def relative_time_panels(ax_x: Axes, ax_y: Axes, plan: Plan | None, run: Run | None) -> None:
    """X and Y of the relative motion against time: objective and executed (Fig. 3.13)."""
    obj = objective(plan, run)
    for ax, k, name in ((ax_x, 0, "X"), (ax_y, 1, "Y")):
        if obj is not None:
            t_obj = plan.t if plan is not None and "rel_x" in plan.columns else run.t  # type: ignore[union-attr]
            plot(ax, t_obj, obj[k] * MM, "objective", C_PLAN)
        if run is not None and "rel_x" in run.extra:
            plot(ax, run.t, run.extra["rel_x" if k == 0 else "rel_y"] * MM, "executed",
                 C_MEAS, style="--")
        finish(ax, "t (s)", f"{name} (mm)", f"relative position {name} against time")


def error_figure(prefix: str, title: str, run: Run, plan: Plan | None,
                 following: Sequence[str] = (), following_unit: str = "",
                 following_scale: float = 1.0) -> RigFigure:
    """Contour error along the locus, X/Y errors against time, joints' following errors."""
    rows = 2 + (1 if following else 0)
    fig, axes = new_figure(rows, 1, title)
    ox, oy = run.extra["rel_x.ref"], run.extra["rel_y.ref"]
    s = arc_length(ox, oy)
    a = axes[0, 0]
    plot(a, s * MM, run.extra["contour_error"] * MM, "contour error (distance to the locus)",
         C_MEAS)
    finish(a, "arc length of the objective along the locus, s (mm)", "contour error (mm)",
           "contour error along the locus")
    a = axes[1, 0]
    plot(a, run.t, run.extra["err_x"] * MM, "error in X (executed − objective)", C_A)
    plot(a, run.t, run.extra["err_y"] * MM, "error in Y (executed − objective)", C_B)
    plot(a, run.t, run.extra["contour_error"] * MM, "contour error", "0.4", style=":")
    if plan is not None:
        mark_time(a, float(plan.t[-1]), "plan ends")
    finish(a, "t (s)", "error (mm)", "errors against time (same instants)")
    if following:
        a = axes[2, 0]
        colors = ("tab:blue", "tab:cyan", "tab:orange", "tab:brown")
        for j, c in zip(following, colors):
            plot(a, run.t, (run.position(j) - run.command(j)) * following_scale,
                 f"{j}: measured − command", c)
        finish(a, "t (s)", f"following error ({following_unit})", "per-joint following error")
    cap = ("Top: the distance of the executed relative position P_A − P_B from the locus, "
           "against the arc length the objective has reached at the same instant. Middle: "
           "executed − objective in X and Y at the same instants (the time-synchronous errors "
           "of Table 3.2) and the contour error."
           + (" Bottom: each commanded joint's measured position minus its command."
              if following else ""))
    return RigFigure(f"{prefix}_errors", title, cap, fig)


def relative_from_run(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """The run's executed relative position (m), or None."""
    if "rel_x" not in run.extra:
        return None
    return run.extra["rel_x"], run.extra["rel_y"]


__all__ = ["error_figure", "extend", "locus_panel", "objective", "planned_relative",
           "relative_from_run", "relative_time_panels"]
