"""What a run of the two Performer-style arms is judged by (thesis ch. 3, Table 3.2).

From the MuJoCo run: the achieved relative position P_A − P_B (relative to the start, eq.
3.2) against the plan's objective ``rel_x, rel_y`` at the same instants — the error in X and
in Y (Table 3.2's "maximum error in X / in Y") — and the contour error proper (the distance
to the locus), see :class:`sim.coop_metrics.ContourErrors`. The same figures under the
decoupled 2nd-order servo model (eq. 3.9, ``models.arm_servo``), which has no force limit,
are reported beside them with the prefix ``model2.``.

The workpiece is the translation-only plate of the thesis (B's tip point). A plate rigidly
fixed to B's last link instead turns with Δ(α_B + β_B); the locus drawn on it is reported as
``rigid_plate.*``, the extra docs/readings.md §1.2 asks for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.arm import DualArmParams
from models.arm_servo import JOINTS, relative_position, simulate_second_order
from planners.locus import Locus
from planners.plan import Plan
from sim.coop_metrics import ContourErrors, ForceUse, relative_signals
from sim.run import Run


@dataclass(frozen=True)
class ArmRunMetrics:
    """Metrics of one run of the arms.

    Attributes:
        errors: the run's errors against the objective (MuJoCo), m.
        rigid_plate_max_contour_error: max distance from the locus of the point drawn on a
            plate fixed to B's last link, m.
        rigid_plate_max_angle_deg: max |Δ(α_B + β_B)|, how far that plate turns, degrees.
        force: how much of the actuators' torque range the run used (limits:
            ``ArmParams.force_limit`` of the plan's rig).
        model2: the same errors under the 2nd-order servo model (eq. 3.9), m.
        plan_duration: the plan's duration, s.

    :meth:`as_dict` gives the flat names of ``run.metrics`` (``max_err_x``,
    ``rigid_plate.max_contour_error``, ``model2.max_err_x``, …).
    """

    errors: ContourErrors
    rigid_plate_max_contour_error: float
    rigid_plate_max_angle_deg: float
    force: ForceUse
    model2: ContourErrors
    plan_duration: float

    def as_dict(self) -> dict[str, float]:
        return {**self.errors.as_dict(),
                "rigid_plate.max_contour_error": self.rigid_plate_max_contour_error,
                "rigid_plate.max_angle_deg": self.rigid_plate_max_angle_deg,
                **self.force.as_dict(), **self.model2.as_dict("model2."),
                "plan_duration": self.plan_duration}

    @classmethod
    def units(cls) -> dict[str, str]:
        """The unit of each :meth:`as_dict` name."""
        return {**ContourErrors.units(), "rigid_plate.max_contour_error": "m",
                "rigid_plate.max_angle_deg": "deg", **ForceUse.units(),
                **ContourErrors.units("model2."), "plan_duration": "s"}


def arm_signals(plan: Plan, positions: dict[str, np.ndarray], rig: DualArmParams,
                locus: Locus) -> dict[str, np.ndarray]:
    """From joint positions (rad, each (N,)): the achieved relative position, the objective and
    the errors (:func:`sim.coop_metrics.relative_signals`, m) and the rigid plate's
    ``rigid_plate.rel_x, .rel_y, .contour_error`` (m) and ``rigid_plate.angle`` (rad), (N,)."""
    rx, ry = relative_position(rig, positions)
    sig = relative_signals(plan, rx, ry, locus)
    # a plate rigidly fixed to B's last link turns (CCW in the global frame) by Δ(α_B + β_B)
    q0 = rig.start_configuration()
    dphi = positions["B.alpha"] + positions["B.beta"] - (q0["B.alpha"] + q0["B.beta"])
    c, s = np.cos(-dphi), np.sin(-dphi)
    px, py = c * rx - s * ry, s * rx + c * ry
    return {**sig, "rigid_plate.rel_x": px, "rigid_plate.rel_y": py,
            "rigid_plate.contour_error": locus.distance(np.stack([px, py], axis=1)),
            "rigid_plate.angle": dphi}


def arm_run_signals(plan: Plan, run: Run, rig: DualArmParams, locus: Locus
                    ) -> dict[str, np.ndarray]:
    """:func:`arm_signals` of the run's measured joints."""
    return arm_signals(plan, {j: run.position(j) for j in JOINTS}, rig, locus)


def model2_positions(plan: Plan, rig: DualArmParams, settle: float) -> dict[str, np.ndarray]:
    """Joint outputs of the 2nd-order servo model (eq. 3.9) for the plan's commands, rad,
    each (N + ⌈settle/ts⌉,) with the last command held for ``settle`` s."""
    r = simulate_second_order({j: plan[j] for j in JOINTS}, plan.ts,
                              {j: rig.arm(j[0]).k_p for j in JOINTS},
                              {j: rig.arm(j[0]).k_v for j in JOINTS}, settle=settle)
    return dict(r.position)


def arm_metrics(plan: Plan, run: Run, rig: DualArmParams, locus: Locus) -> ArmRunMetrics:
    """Compute :class:`ArmRunMetrics` of ``run`` (which played ``plan`` on ``rig``; ``locus``
    is the plan's objective locus). The model's run is as long as MuJoCo's: the plan's
    commands, then the last one held for the run's time after the plan."""
    sig = arm_run_signals(plan, run, rig, locus)
    force = ForceUse.of(run, JOINTS,
                        lambda j: rig.arm(j[0]).force_limit[0 if j.endswith("alpha") else 1])
    settle = max(0.0, float(run.t[-1] - plan.t[-1]))
    pm = model2_positions(plan, rig, settle)
    n = min(run.n, pm["A.alpha"].size)
    sig2 = arm_signals(plan, {j: pm[j][:n] for j in JOINTS}, rig, locus)
    return ArmRunMetrics(
        errors=ContourErrors.of(sig),
        rigid_plate_max_contour_error=float(np.max(sig["rigid_plate.contour_error"])),
        rigid_plate_max_angle_deg=float(np.degrees(np.max(np.abs(sig["rigid_plate.angle"])))),
        force=force,
        model2=ContourErrors.of(sig2),
        plan_duration=plan.duration,
    )
