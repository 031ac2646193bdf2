"""The belt drive's report figures, in the manner of the thesis's ch. 2.

- ``belt_command`` (Fig. 2.3 and the modified taught data of sec. 2.4): the planned reference
  r and the command u sent to the servo (u = F·r when compensated; u = r otherwise) —
  position, velocity and acceleration against time, ±v_max and ±a_max dashed.
- ``belt_velocity`` (Figs 2.5, 2.10): motor velocity — measured, derived from the positions
  the thesis's way, the rigid-belt servo driven by the same command, and the reference's —
  the load velocity, and the velocity spike (measured − rigid belt), ±v_max dashed.
- ``belt_acceleration`` (Fig. 2.10): motor and load acceleration — measured, derived and
  filtered (4th-order Chebyshev, 100 Hz) — and the reference's, ±a_max dashed.
- ``belt_position`` (Figs 2.10–2.12): positions, the following errors (load − r, motor − u),
  the load position error after the move against the settling band (dashed), and the belt
  mode's amplitude in the load (residual vibration), where the command comes to rest marked.

Velocities and accelerations of planned signals are central and second differences
(:func:`sim.recording.planned_derivatives`). The limits are the plan's ``v_max``, ``a_max``
(plan.json params); without a plan they are not drawn.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from planners.plan import Plan
from sim.run import Run
from twinrig.figures.common import (C_ALT, C_MEAS, C_MODEL, C_PLAN, RigFigure, extend, finish,
                                    limit_lines, mark_time, new_figure, plot)

MOTOR, LOAD = "belt.motor", "belt.load"


def _derivatives(q: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    from sim.recording import planned_derivatives

    return planned_derivatives(q, ts)


def _limits(plan: Plan | None) -> tuple[float | None, float | None]:
    if plan is None:
        return None, None
    v, a = plan.params.get("v_max"), plan.params.get("a_max")
    return (float(v) if isinstance(v, (int, float)) else None,
            float(a) if isinstance(a, (int, float)) else None)


def _compensated(plan: Plan) -> bool:
    return bool(plan.params.get("compensate", not np.array_equal(plan[MOTOR],
                                                                 plan["belt.reference"])))


def _direction(r: np.ndarray | None) -> float:
    """+1 or −1: the sign of the move (0 when unknown or no move)."""
    return float(np.sign(r[-1] - r[0])) if r is not None and r.size else 0.0


def command_figure(plan: Plan) -> RigFigure:
    """The plan: reference r and command u, their velocity and acceleration, with limits."""
    v_max, a_max = _limits(plan)
    comp = _compensated(plan)
    r, u, t = plan["belt.reference"], plan[MOTOR], plan.t
    vr, ar = _derivatives(r, plan.ts)
    vu, au = _derivatives(u, plan.ts)
    title = (f"belt plan ({plan.planner}): reference r and "
             f"{'compensated command u = F·r' if comp else 'command u = r (uncompensated)'}")
    fig, ax = new_figure(3, 1, title, sharex=True)
    for row, (yr, yu, what, unit, lim) in enumerate(
            ((r, u, "position", "rad", None), (vr, vu, "velocity", "rad/s", v_max),
             (ar, au, "acceleration", "rad/s²", a_max))):
        a = ax[row, 0]
        plot(a, t, yr, "reference r (planned trapezoid)", C_PLAN)
        if comp:
            plot(a, t, yu, "command u (modified taught data)", C_MEAS, style="--")
        if lim is not None:
            limit_lines(a, lim, f"{'v' if row == 1 else 'a'}_max = {lim:g} {unit}",
                        sign=_direction(r) if row == 1 else 0.0)
        finish(a, "t (s)" if row == 2 else "", f"{what} ({unit})")
    cap = ("The planned trapezoid r (eqs. 2.3–2.5) and the command u sent to the servo"
           + (" — the modified taught data u = F·r of the feed-forward compensator "
              "F = H/G_L (eqs. 2.13–2.14), which leads r and runs on after the move until it "
              "settles" if comp else ", here r itself (no compensation)")
           + ". Velocities and accelerations by central and second differences at T = "
           f"{plan.ts * 1e6:g} µs; dashed: the plan's limits.")
    return RigFigure("belt_command", title, cap, fig)


def velocity_figure(run: Run, plan: Plan | None) -> RigFigure:
    """Motor and load velocity against time, and the velocity spike."""
    v_max, _ = _limits(plan)
    t, ts = run.t, _ts(run, plan)
    m, ld = run.joints[MOTOR], run.joints[LOAD]
    r = run.extra.get("belt.reference")
    vr = _derivatives(r, ts)[0] if r is not None else None
    title = "belt run: motor and load velocity"
    fig, ax = new_figure(3, 1, title, sharex=True)
    a = ax[0, 0]
    if vr is not None:
        plot(a, t, vr, "reference ṙ", C_PLAN)
    plot(a, t, m.velocity, "motor, measured", C_MEAS)
    if "belt.motor.vel_derived" in run.extra:
        plot(a, t, run.extra["belt.motor.vel_derived"], "motor, derived from positions",
             C_ALT, style="--")
    if "belt.motor.vel_rigid" in run.extra:
        plot(a, t, run.extra["belt.motor.vel_rigid"], "motor, rigid-belt servo model",
             C_MODEL, style=":")
    if v_max is not None:
        limit_lines(a, v_max, f"v_max = {v_max:g} rad/s", sign=_direction(r))
    finish(a, "", "motor velocity (rad/s)")
    a = ax[1, 0]
    if vr is not None:
        plot(a, t, vr, "reference ṙ", C_PLAN)
    plot(a, t, ld.velocity, "load, measured", C_MEAS)
    if v_max is not None:
        limit_lines(a, v_max, f"v_max = {v_max:g} rad/s", sign=_direction(r))
    finish(a, "", "load velocity (rad/s)")
    a = ax[2, 0]
    if "belt.motor.vel_rigid" in run.extra:
        plot(a, t, m.velocity - run.extra["belt.motor.vel_rigid"],
             "motor velocity − rigid-belt model", C_MEAS)
    finish(a, "t (s)", "velocity spike (rad/s)")
    how = run.meta.get("derivatives", "?") if run.meta.get("measured") else "exact, simulator"
    cap = (f"Motor and load velocity (Figs 2.5, 2.10): measured ({how}), "
           "the motor's derived from its positions by numerical differentiation and the "
           "100 Hz Chebyshev low-pass as the thesis did, the same servo with a rigid belt "
           "(the 2nd-order model that cannot show the spike) and the reference's. Bottom: the "
           "velocity spike of sec. 2.3, measured − rigid belt. Dashed: the plan's v_max, on the "
           "side the move goes.")
    return RigFigure("belt_velocity", title, cap, fig)


def acceleration_figure(run: Run, plan: Plan | None) -> RigFigure:
    """Motor and load acceleration against time."""
    _, a_max = _limits(plan)
    t, ts = run.t, _ts(run, plan)
    m, ld = run.joints[MOTOR], run.joints[LOAD]
    r = run.extra.get("belt.reference")
    ar = _derivatives(r, ts)[1] if r is not None else None
    title = "belt run: motor and load acceleration"
    fig, ax = new_figure(2, 1, title, sharex=True, row_height=3.0)
    for row, (jt, who) in enumerate(((m, "motor"), (ld, "load"))):
        a = ax[row, 0]
        if ar is not None:
            plot(a, t, ar, "reference r̈", C_PLAN)
        plot(a, t, jt.acceleration, f"{who}, measured", C_MEAS, width=0.8)
        if who == "motor" and "belt.motor.acc_filtered" in run.extra:
            plot(a, t, run.extra["belt.motor.acc_filtered"],
                 "motor, derived and low-passed (100 Hz)", C_ALT, style="--")
        if a_max is not None:
            limit_lines(a, a_max, f"±a_max = {a_max:g} rad/s²")
        finish(a, "t (s)" if row == 1 else "", "acceleration (rad/s²)", f"{who} acceleration")
    cap = ("Motor and load acceleration (Fig. 2.10): measured, the motor's derived from its "
           "positions by double differentiation and the 4th-order Chebyshev low-pass at "
           "100 Hz (sec. 2.5), and the reference's. Dashed: ±a_max of the plan.")
    return RigFigure("belt_acceleration", title, cap, fig)


def position_figure(run: Run, plan: Plan | None) -> RigFigure:
    """Positions, following errors, the load error against the band, the belt mode."""
    t = run.t
    m, ld = run.joints[MOTOR], run.joints[LOAD]
    u = run.command(MOTOR)
    r = run.extra.get("belt.reference")
    from sim.belt_metrics import DEFAULT_BAND

    band = run.metrics.get("band", DEFAULT_BAND)   # the metrics' band (regress drops the key)
    target = float(r[-1]) if r is not None else float(u[-1])
    move_time = float(plan.metrics.get("move_time", 0.0)) if plan is not None else None
    title = "belt run: positions, errors and residual vibration"
    fig, ax = new_figure(4, 1, title, row_height=2.4, sharex=True)
    a = ax[0, 0]
    if r is not None:
        plot(a, t, r, "reference r", C_PLAN)
    plot(a, t, u, "command u", C_ALT, style="--")
    plot(a, t, m.position, "motor, measured", C_MODEL, style=":")
    plot(a, t, ld.position, "load, measured", C_MEAS)
    finish(a, "", "position (rad)")
    a = ax[1, 0]
    if r is not None:
        plot(a, t, ld.position - r, "load − reference r", C_MEAS)
    plot(a, t, m.position - u, "motor − command u", C_PLAN, style="--")
    finish(a, "", "following error (rad)")
    a = ax[2, 0]
    e = ld.position - target
    k0 = 0 if move_time is None else int(np.searchsorted(t, move_time))
    plot(a, t[k0:], e[k0:] * 1e3, "load − target", C_MEAS)
    if isinstance(band, (int, float)):
        limit_lines(a, band * 1e3, f"settling band ±{band * 1e3:g} mrad")
        a.set_yscale("symlog", linthresh=band * 1e3)
    finish(a, "", "load error (mrad)",
           title="load position error after the move (Fig. 2.11)" if move_time is not None
           else "load position error (Fig. 2.11)")
    a = ax[3, 0]
    if plan is not None:
        from sim.belt_metrics import belt_mode_amplitude
        from twinrig.rigs.belt import params_of

        amp = belt_mode_amplitude(params_of(plan), run)
        plot(a, t, np.maximum(amp, 1e-18), "belt-mode amplitude in the load", C_MEAS)
        a.set_yscale("log")
        mark_time(a, float(plan.t[-1]), "command at rest (plan ends)")
        if move_time is not None:
            mark_time(ax[2, 0], move_time, "move ends")
    else:
        a.text(0.5, 0.5, "no plan folder: the belt parameters for the mode are unknown",
               ha="center", va="center", transform=a.transAxes)
    finish(a, "t (s)", "belt mode (rad)")
    cap = ("Top: reference, command, motor and load positions (Figs 2.10, 2.12). Then the "
           "following errors, the load position error θ_L − θ_target after the move's end "
           "(Fig. 2.11; dashed: the settling band the metrics use; linear inside the band, "
           "logarithmic outside) and the amplitude of the "
           "belt mode in the load position (modal projection of the measured state, log scale), "
           "whose value after the command has come to rest is the residual vibration."
           + (" This run was measured: its positions are quantised encoder (and, within its "
              "range, laser) readings and its velocities derived, so the mode amplitude and "
              "the errors here show that measurement floor, not only the belt."
              if run.meta.get("measured") else ""))
    return RigFigure("belt_position", title, cap, fig)


def group_figure(name: str, variants: Mapping[str, tuple[Plan, Run]]) -> RigFigure | None:
    """The same move compensated and uncompensated side by side (``variants`` by scenario
    variant, ``comp`` and ``uncomp``; None unless both are there): the load velocity, the load
    error after the move against the settling band and the belt mode — the thesis's claim of
    accurate positioning without residual vibration (Fig. 2.11)."""
    if not {"comp", "uncomp"} <= set(variants):
        return None
    from sim.belt_metrics import DEFAULT_BAND, belt_mode_amplitude
    from twinrig.rigs.belt import params_of

    title = f"{name}: compensated vs uncompensated"
    fig, ax = new_figure(3, 1, title, sharex=True)
    styles = {"comp": (C_MEAS, "-", "compensated"), "uncomp": (C_PLAN, "--", "uncompensated")}
    band = DEFAULT_BAND
    for key in ("uncomp", "comp"):
        plan, run = variants[key]
        color, style, label = styles[key]
        band = float(run.metrics.get("band", band))
        plot(ax[0, 0], run.t, run.joints[LOAD].velocity, label, color, style=style)
        e = run.joints[LOAD].position - float(plan["belt.reference"][-1])
        k0 = int(np.searchsorted(run.t, float(plan.metrics.get("move_time", 0.0))))
        plot(ax[1, 0], run.t[k0:], e[k0:] * 1e3, label, color, style=style)
        amp = belt_mode_amplitude(params_of(plan), run)
        plot(ax[2, 0], run.t, np.maximum(amp, 1e-18), label, color, style=style)
    limit_lines(ax[1, 0], band * 1e3, f"settling band ±{band * 1e3:g} mrad")
    ax[1, 0].set_yscale("symlog", linthresh=band * 1e3)
    ax[2, 0].set_yscale("log")
    finish(ax[0, 0], "", "load velocity (rad/s)")
    finish(ax[1, 0], "", "load error (mrad)", "load position error after the move (Fig. 2.11)")
    finish(ax[2, 0], "t (s)", "belt mode (rad)", "belt-mode amplitude in the load")
    cap = ("The same move planned with and without the feed-forward compensator F = H/G_L: "
           "the load velocity, the load position error after the move's end (linear inside "
           "the settling band, logarithmic outside) and the belt mode's amplitude in the load "
           "(modal projection of the measured state).")
    return RigFigure(f"{name.replace('.', '_')}_compare", title, cap, fig)


def _ts(run: Run, plan: Plan | None) -> float:
    if plan is not None:
        return plan.ts
    return float(run.t[1] - run.t[0]) if run.n > 1 else 1.0


def figures(plan: Plan | None, run: Run | None) -> list[RigFigure]:
    """The belt report's figures for a plan, a run, or both (at least one)."""
    out = []
    if plan is not None and "belt.reference" not in plan.columns:
        # a plan of commands alone (an approach move): no reference r to compare with
        from twinrig.figures.common import joint_time_figures

        out.append(joint_time_figures("belt", f"belt plan ({plan.planner}): command", plan.t,
                                      {MOTOR: plan[MOTOR]}, None, ("rad",), plan.ts))
    elif plan is not None:
        out.append(command_figure(plan))
    if run is not None:
        if plan is not None and "belt.reference" in plan.columns and \
                "belt.reference" not in run.extra:
            run = run.with_extra({"belt.reference": extend(plan["belt.reference"], run.n)})
        out += [velocity_figure(run, plan), acceleration_figure(run, plan),
                position_figure(run, plan)]
    return out
