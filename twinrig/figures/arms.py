"""The two arms' report figures, in the manner of the thesis's ch. 3 (Figs 3.10–3.15).

- ``arms_locus`` (Figs 3.13, 3.2): the relative locus — objective, planned and executed
  P_A − P_B — the end effectors' paths in the global frame (planned; executed from the
  measured joints by forward kinematics, eq. 3.12), and X, Y of the relative motion against
  time.
- ``arms_joints`` (Figs 3.10–3.12): each joint's position, velocity, acceleration and (for a
  run) actuator torque against time, planned and measured; dashed: the joint acceleration
  limit f (Table 3.1), the actuators' torque range and, where the motion comes near them,
  the joint ranges.
- ``arms_errors`` (Fig. 3.15): the contour error along the locus, the errors in X and Y
  against time and each joint's following error (:func:`twinrig.figures.coop.error_figure`).

The planned velocity and acceleration are central and second differences of the planned
positions at T_s (:func:`sim.recording.planned_derivatives`); the limit f applies at knot
level in the two-stage planner, and its quartics reach 3f between knots by design (eq. 3.25).
"""

from __future__ import annotations


from models.arm import DualArmParams
from planners.plan import Plan
from sim.run import Run
from twinrig.figures.common import (C_A, C_B, C_MEAS, C_PLAN, MM, RigFigure, finish,
                                    limit_lines, mark_time, min_span, near_limits, new_figure,
                                    plot,
                                    plot_xy, range_lines)
from twinrig.figures.coop import error_figure, locus_panel, objective, relative_time_panels

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")


def rig_of(plan: Plan | None) -> DualArmParams | None:
    """The arms' parameter set the plan was made for (None without a plan)."""
    if plan is None:
        return None
    from twinrig.rigs.arms import RIG

    return RIG.rig_of(plan)


def locus_figure(plan: Plan | None, run: Run | None, rig: DualArmParams | None) -> RigFigure:
    """Relative locus, global end-effector paths, relative X and Y against time."""
    title = "arms: relative locus" + (f" ({plan.planner} plan)" if plan is not None else "")
    fig, ax = new_figure(2, 2, title, width=12.0, row_height=4.0)
    locus_panel(ax[0, 0], plan, run)
    a = ax[1, 0]
    for r, color in (("A", C_A), ("B", C_B)):
        if plan is not None and f"{r}.ee_x" in plan.columns:
            plot_xy(a, plan[f"{r}.ee_x"] * MM, plan[f"{r}.ee_y"] * MM, f"{r} planned", color)
        if run is not None and rig is not None:
            X, Y = rig.fk_global(r, run.position(f"{r}.alpha"), run.position(f"{r}.beta"))
            plot_xy(a, X * MM, Y * MM, f"{r} executed (FK of measured joints)", color,
                    style=":")
    a.set_aspect("equal", adjustable="datalim")
    finish(a, "global X (mm)", "global Y (mm)", "end-effector paths, global frame (eq. 3.1)")
    relative_time_panels(ax[0, 1], ax[1, 1], plan, run)
    cap = ("Top left: the objective locus, the planned relative motion P_A − P_B (from the "
           "plan's end-effector columns) and the executed one (from the measured joints), "
           "relative to the start, mm (Fig. 3.13, second row). Bottom left: each end "
           "effector's path in the global frame (A's base at the origin, B's at X_BO with its "
           "x axis reversed). Right: X and Y of the relative motion against time (Fig. 3.13, "
           "first row).")
    return RigFigure("arms_locus", title, cap, fig)


def joints_figure(plan: Plan | None, run: Run | None, rig: DualArmParams | None) -> RigFigure:
    """Each joint's position, velocity, acceleration (and torque) against time, limits."""
    from sim.recording import planned_derivatives

    torque = run is not None and all(f"{j}.force" in run.extra for j in JOINTS)
    rows = 4 if torque else 3
    title = "arms: joint positions, velocities, accelerations" + (", torques" if torque else "")
    fig, ax = new_figure(rows, 4, title, width=15.0, row_height=2.5, sharex=True, hspace=0.25)
    for c, j in enumerate(JOINTS):
        arm = rig.arm(j[0]) if rig is not None else None
        k = 0 if j.endswith("alpha") else 1
        if plan is not None:
            v, acc = planned_derivatives(plan[j], plan.ts)
            plot(ax[0, c], plan.t, plan[j], "planned", C_PLAN)
            plot(ax[1, c], plan.t, v, "planned", C_PLAN)
            plot(ax[2, c], plan.t, acc, "planned (2nd difference)", C_PLAN, width=0.8)
        if run is not None:
            jt = run.joints[j]
            plot(ax[0, c], run.t, jt.position, "measured", C_MEAS, style="--")
            plot(ax[1, c], run.t, jt.velocity, "measured", C_MEAS, style="--")
            plot(ax[2, c], run.t, jt.acceleration, "measured", C_MEAS, width=0.8)
        near = False
        if arm is not None:
            lo, hi = arm.alpha_range if k == 0 else arm.beta_range
            q = plan[j] if plan is not None else run.position(j)  # type: ignore[union-attr]
            near = near_limits(q, lo, hi)
            if near:
                range_lines(ax[0, c], lo, hi, f"joint range [{lo:.3g}, {hi:.3g}] rad")
            limit_lines(ax[2, c], arm.a_max, f"±f = {arm.a_max:g} rad/s²")
        min_span(ax[0, c], 1e-3)           # rad: a joint that holds still stays flat
        min_span(ax[1, c], 1e-3)           # rad/s
        first = c == 0                     # one legend per row, in the first column
        finish(ax[0, c], "", f"{j} (rad)", f"{j}", legend=first or near)
        finish(ax[1, c], "", f"{j} velocity (rad/s)", legend=first)
        finish(ax[2, c], "t (s)" if rows == 3 else "", f"{j} acceleration (rad/s²)",
               legend=True)
        if torque:
            assert run is not None
            plot(ax[3, c], run.t, run.extra[f"{j}.force"], "actuator torque", C_MEAS)
            if arm is not None:
                limit_lines(ax[3, c], arm.force_limit[k],
                            f"±torque range {arm.force_limit[k]:.3g} N·m")
            if plan is not None:
                mark_time(ax[3, c], float(plan.t[-1]), "plan ends")
            finish(ax[3, c], "t (s)", f"{j} torque (N·m)", legend=True)
    cap = ("Each joint against time (Figs 3.10–3.12): planned (velocity and acceleration by "
           "central and second differences at T_s) and measured. Dashed: the joint "
           "acceleration limit f of Table 3.1 — the two-stage planner holds it at knot level "
           "(every T) and its quartics reach 3f between knots by design (eq. 3.25) — and, for "
           "a run, the actuators' torque range (the thesis's limited torque, sec. 3.6; gravity "
           "compensation is on top of it). The joint ranges are drawn where the motion comes "
           "near them. The thesis's planner sets no joint velocity limit."
           + (f" Torques of this run: {run.meta['force']}." if torque and run is not None
              and run.meta.get("force") else ""))
    return RigFigure("arms_joints", title, cap, fig)


def figures(plan: Plan | None, run: Run | None) -> list[RigFigure]:
    """The arms report's figures for a plan, a run, or both (at least one)."""
    rig = rig_of(plan)
    out = []
    if objective(plan, run) is not None:     # not for a joint-space plan (an approach move)
        out.append(locus_figure(plan, run, rig))
    out.append(joints_figure(plan, run, rig))
    if run is not None and "contour_error" in run.extra:
        out.append(error_figure("arms", "arms run: contour error and errors in X and Y", run,
                                plan, following=JOINTS, following_unit="mrad",
                                following_scale=1e3))
    return out
