"""The two gantries' report figures, in the manner of the thesis's ch. 4 (Figs 4.7–4.14).

- ``gantry_locus`` (Figs 4.2, 4.14): the relative locus — objective, planned and executed
  P_A − P_B — and each gantry's end-effector path in the global frame with its travel
  (dashed).
- ``gantry_share`` (Figs 4.11–4.13): robot A's cumulative contribution and its share of each
  step along the locus (arc length s) with the fairness band of eq. 4.15 (dashed), the
  tangential cooperative speed against time (planned, executed) and, for the thesis planner,
  its mode (progressive / folding back).
- ``gantry_axes`` (Figs 4.7–4.10): each axis's position (travel dashed), velocity and
  acceleration against time, planned and measured, with the bang-bang limits ±a_max dashed.
- ``gantry_errors``: the contour error along the locus, the errors in X and Y and each axis's
  following error (:func:`twinrig.figures.coop.error_figure`).

Planned velocities and accelerations are central and second differences at T_s
(:func:`sim.recording.planned_derivatives`; the thesis's own bound is on the second
difference, eqs 4.16–4.17, which is what is drawn).
"""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Rectangle

from models.gantry import DualGantryParams
from planners.plan import Plan
from sim.run import Run
from twinrig.figures.common import (C_A, C_ALT, C_B, C_MEAS, C_PLAN, MM, RigFigure, arc_length,
                                    finish, limit_lines, mark_time, min_span, near_limits,
                                    new_figure, plot, plot_xy, range_lines)
from twinrig.figures.coop import error_figure, locus_panel, objective

JOINTS = ("A.x", "A.y", "B.x", "B.y")
#: The thesis planner's mode codes (plan column ``mode``).
MODES = {0: "progressive", 1: "A folds back", 2: "B folds back", 3: "both fold back"}


def rig_of(plan: Plan | None) -> DualGantryParams | None:
    """The gantries' parameter set the plan was made for (None without a plan)."""
    if plan is None:
        return None
    from twinrig.rigs.gantry import RIG

    return RIG.rig_of(plan)


def fairness_band(plan: Plan) -> tuple[float, float] | None:
    """The plan's fairness band (lo, hi) on A's share, or None when it was off."""
    f = plan.params.get("fairness")
    if isinstance(f, (list, tuple)) and len(f) == 2 and all(isinstance(v, (int, float)) for v in f):
        return float(f[0]), float(f[1])
    return None


def travel_is_near(plan: Plan, rig: DualGantryParams, robot: str) -> bool:
    """Whether robot ``robot``'s planned motion comes near its travel on either axis."""
    g = rig.robot(robot)
    return any(near_limits(plan[f"{robot}.{ax}"], *g.joint_range(ax)) for ax in ("x", "y"))


def locus_figure(plan: Plan | None, run: Run | None, rig: DualGantryParams | None) -> RigFigure:
    """Relative locus, and each gantry's path in the global frame with its travel."""
    title = "gantries: locus and each gantry's path" + (
        f" ({plan.planner} plan)" if plan is not None else "")
    fig, ax = new_figure(1, 2, title, width=13.0, row_height=5.2)
    locus_panel(ax[0, 0], plan, run)
    a = ax[0, 1]
    for r, color in (("A", C_A), ("B", C_B)):
        if plan is not None and f"{r}.ee_x" in plan.columns:
            plot_xy(a, plan[f"{r}.ee_x"] * MM, plan[f"{r}.ee_y"] * MM, f"{r} planned", color)
        if run is not None and rig is not None:
            X, Y = rig.robot(r).to_global(run.position(f"{r}.x"), run.position(f"{r}.y"))
            plot_xy(a, X * MM, Y * MM, f"{r} executed", color, style=":")
        if rig is not None and plan is not None and travel_is_near(plan, rig, r):
            g = rig.robot(r)
            (x0, x1), (y0, y1) = g.x_range, g.y_range
            gx, gy = g.to_global(np.array([x0, x1]), np.array([y0, y1]))
            a.add_patch(Rectangle((min(gx) * MM, min(gy) * MM), abs(gx[1] - gx[0]) * MM,
                                  abs(gy[1] - gy[0]) * MM, fill=False, ls="--", lw=1.0,
                                  ec=color, label=f"{r}'s travel", gid="limit"))
    a.set_aspect("equal", adjustable="datalim")
    finish(a, "global X (mm)", "global Y (mm)", "end-effector paths, global frame")
    cap = ("Left: the objective locus in the cooperative space, the planned relative motion "
           "P_A − P_B (from the plan's end-effector columns) and the executed one (measured), "
           "relative to the start, mm. Right: each gantry's end-effector path in the global "
           "frame (B's x axis mirrored, eq. 4.6); dashed: a gantry's travel, where its motion "
           "comes near it.")
    return RigFigure("gantry_locus", title, cap, fig)


def share_figure(plan: Plan | None, run: Run | None) -> RigFigure:
    """A's contribution and share along s, tangential speed, the planner's mode."""
    from sim.recording import planned_derivatives

    has_mode = plan is not None and "mode" in plan.columns
    rows = (2 if plan is not None else 1) + (1 if has_mode else 0)
    title = "gantries: sharing, tangential speed" + (" and mode" if has_mode else "")
    fig, ax = new_figure(rows, 1, title, row_height=2.8)
    row = 0
    if plan is not None:
        from sim.recording_gantry import contribution

        cum, share = contribution(plan["A.ee_x"], plan["A.ee_y"], plan["B.ee_x"], plan["B.ee_y"])
        s = plan["locus_s"] if "locus_s" in plan.columns else arc_length(plan["rel_x"],
                                                                          plan["rel_y"])
        a = ax[row, 0]
        ok = np.isfinite(share)
        a.plot(s[1:][ok] * MM, share[ok], ".", ms=2, color=C_ALT, label="A's share of each step")
        ok = np.isfinite(cum)
        plot(a, s[ok] * MM, cum[ok], "A's cumulative contribution (Fig. 4.11)", C_PLAN,
             thin=False)
        band = fairness_band(plan)
        if band is not None:
            range_lines(a, band[0], band[1], f"fairness band [{band[0]:g}, {band[1]:g}] (eq. 4.15)")
        a.set_ylim(-0.05, 1.05)
        finish(a, "arc length along the locus, s (mm)", "A's share (1)",
               "robot A's share of the cooperative motion")
        row += 1
    a = ax[row, 0]
    if plan is not None:
        vx, _ = planned_derivatives(plan["rel_x"], plan.ts)
        vy, _ = planned_derivatives(plan["rel_y"], plan.ts)
        plot(a, plan.t, np.hypot(vx, vy), "planned", C_PLAN)
    if run is not None and "tangential_speed" in run.extra:
        plot(a, run.t, run.extra["tangential_speed"], "executed (measured)", C_MEAS, style="--")
    if plan is not None:
        mark_time(a, float(plan.t[-1]), "plan ends")
    finish(a, "t (s)", "tangential speed (m/s)",
           "tangential cooperative speed (Figs 4.12–4.13)")
    row += 1
    if has_mode:
        assert plan is not None
        a = ax[row, 0]
        a.step(plan.t, plan["mode"], where="post", color="tab:orange", lw=1.0, label="mode")
        a.set_yticks(list(MODES))
        a.set_ylim(-0.3, 3.8)
        a.text(0.01, 0.97, ",  ".join(f"{k}: {v}" for k, v in MODES.items()), fontsize=8,
               transform=a.transAxes, va="top")
        finish(a, "t (s)", "mode (1)", "thesis planner's mode (sec. 4.3.2)", legend=False)
    cap = ("Top: robot A's cumulative contribution — its path length over both robots' path "
           "lengths so far (Fig. 4.11) — and its share of each step, against the arc length "
           "along the locus; dashed: the fairness band each step's share must keep (eq. 4.15) "
           "when it is on. Then the tangential speed of the relative motion |d(P_A − P_B)/dt| "
           "(central differences; Figs 4.12–4.13)"
           + (" and the thesis planner's mode at each sample: "
              + ", ".join(f"{k} {v}" for k, v in MODES.items()) + "." if has_mode else "."))
    return RigFigure("gantry_share", title, cap, fig)


def axes_figure(plan: Plan | None, run: Run | None, rig: DualGantryParams | None) -> RigFigure:
    """Each axis's position, velocity and acceleration against time, with its limits."""
    from sim.recording import planned_derivatives

    title = "gantries: per-axis position, velocity and acceleration"
    fig, ax = new_figure(4, 3, title, width=14.0, row_height=2.4, sharex=True, hspace=0.25)
    for r_, j in enumerate(JOINTS):
        g = rig.robot(j[0]) if rig is not None else None
        near = False
        if plan is not None:
            v, acc = planned_derivatives(plan[j], plan.ts)
            plot(ax[r_, 0], plan.t, plan[j], "planned", C_PLAN)
            plot(ax[r_, 1], plan.t, v, "planned", C_PLAN)
            plot(ax[r_, 2], plan.t, acc, "planned (2nd difference)", C_PLAN, width=0.8)
        if run is not None:
            jt = run.joints[j]
            plot(ax[r_, 0], run.t, jt.position, "measured", C_MEAS, style="--")
            plot(ax[r_, 1], run.t, jt.velocity, "measured", C_MEAS, style="--")
            plot(ax[r_, 2], run.t, jt.acceleration, "measured", C_MEAS, width=0.8)
        if g is not None:
            lo, hi = g.joint_range(j[-1])
            q = plan[j] if plan is not None else run.position(j)  # type: ignore[union-attr]
            near = near_limits(q, lo, hi)
            if near:
                range_lines(ax[r_, 0], lo, hi, f"travel [{lo:g}, {hi:g}] m")
            limit_lines(ax[r_, 2], g.a_max, f"±a_max = {g.a_max:g} m/s²")
        min_span(ax[r_, 0], 1e-4)          # m: an axis that holds still stays flat
        min_span(ax[r_, 1], 1e-4)          # m/s
        last = r_ == len(JOINTS) - 1
        finish(ax[r_, 0], "t (s)" if last else "", f"{j} (m)", legend=r_ == 0 or near)
        finish(ax[r_, 1], "t (s)" if last else "", f"{j} velocity (m/s)", legend=r_ == 0)
        finish(ax[r_, 2], "t (s)" if last else "", f"{j} acceleration (m/s²)")
    cap = ("Each axis against time (Figs 4.7–4.10): planned (velocity and acceleration by "
           "central and second differences at T_s) and measured. Dashed: the per-axis "
           "acceleration limit ±a_max (eq. 4.13) the bang-bang planner runs at, and the travel "
           "where the motion comes near it. No velocity limit is set (docs/readings.md §1.3).")
    return RigFigure("gantry_axes", title, cap, fig)


def figures(plan: Plan | None, run: Run | None) -> list[RigFigure]:
    """The gantry report's figures for a plan, a run, or both (at least one)."""
    rig = rig_of(plan)
    out = []
    if objective(plan, run) is not None:     # not for a joint-space plan (an approach move)
        out.append(locus_figure(plan, run, rig))
        if plan is None or all(c in plan.columns for c in ("A.ee_x", "B.ee_x", "rel_x")):
            out.append(share_figure(plan, run))
    out.append(axes_figure(plan, run, rig))
    if run is not None and "contour_error" in run.extra:
        out.append(error_figure("gantry", "gantries run: contour error and per-axis errors",
                                run, plan, following=JOINTS, following_unit="mm",
                                following_scale=MM))
    return out
