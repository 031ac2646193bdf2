"""What a run of the two XY gantries is judged by (thesis ch. 4).

From the MuJoCo run: the achieved relative position P_A − P_B (from the measured joints,
relative to the start, eqs 4.1, 4.5, 4.6) against the plan's objective ``rel_x, rel_y`` at
the same instants (``err_x``, ``err_y``) and its distance to the locus (the contour error),
see :class:`sim.coop_metrics.ContourErrors`; the rms contour error is taken over the plan's
duration only (not the settling after it). Force use is measured against the scene's
actuators, whose ranges are the default rig's (``models.gantry.DualGantryParams()``), not
against the plan's limits: a plan made for lower limits is played on the same machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.gantry import DualGantryParams
from planners.gantry_common import JOINTS
from planners.locus import Locus
from planners.plan import Plan
from sim.coop_metrics import ContourErrors, ForceUse, relative_signals
from sim.run import Run


@dataclass(frozen=True)
class GantryRunMetrics:
    """Metrics of one run of the two gantries.

    Attributes:
        errors: the run's errors against the objective, m (rms over the plan's duration).
        plan_duration: the plan's duration, s.
        force: how much of the scene's actuator force ranges the run used.
        scene_a_max_A: the per-axis acceleration limit of robot A the scene was built for
            (the default rig's), m/s².
        plan_a_max_A: robot A's per-axis acceleration limit the plan was made for, m/s².

    :meth:`as_dict` gives the flat names of ``run.metrics`` (``max_err_x``, …,
    ``peak_force_ratio``, ``scene_a_max_A``).
    """

    errors: ContourErrors
    plan_duration: float
    force: ForceUse
    scene_a_max_A: float
    plan_a_max_A: float

    def as_dict(self) -> dict[str, float]:
        return {**self.errors.as_dict(), "plan_duration": self.plan_duration,
                **self.force.as_dict(), "scene_a_max_A": self.scene_a_max_A,
                "plan_a_max_A": self.plan_a_max_A}

    @classmethod
    def units(cls) -> dict[str, str]:
        """The unit of each :meth:`as_dict` name."""
        return {**ContourErrors.units(), "plan_duration": "s", **ForceUse.units(),
                "scene_a_max_A": "m/s²", "plan_a_max_A": "m/s²"}


def gantry_signals(plan: Plan, positions: dict[str, np.ndarray], rig: DualGantryParams,
                   locus: Locus, dt: float | None = None) -> dict[str, np.ndarray]:
    """Achieved relative position and its errors from joint positions (m, each (N,)).

    ``rel_x, rel_y``: P_A − P_B from the joints, relative to the start (eqs 4.1, 4.5, 4.6);
    ``rel_x.ref, rel_y.ref``: the plan's objective at the same instants (held after its end);
    ``err_x, err_y``: achieved − objective; ``contour_error``: distance to the locus, m;
    ``tangential_speed``: |d rel / dt| of the achieved motion (samples ``dt`` apart, default
    the plan's ``ts``), m/s.
    """
    n = positions["A.x"].size
    ax, ay = rig.a.to_global(positions["A.x"], positions["A.y"])
    bx, by = rig.b.to_global(positions["B.x"], positions["B.y"])
    rx, ry = ax - bx, ay - by
    dt = plan.ts if dt is None else dt
    speed = np.hypot(np.gradient(rx, dt), np.gradient(ry, dt)) if n > 1 else np.zeros(n)
    return {**relative_signals(plan, rx, ry, locus), "tangential_speed": speed}


def gantry_run_signals(plan: Plan, run: Run, rig: DualGantryParams, locus: Locus
                       ) -> dict[str, np.ndarray]:
    """:func:`gantry_signals` of the run's measured joints at the run's own sample spacing."""
    dt = float(run.t[1] - run.t[0]) if run.n > 1 else plan.ts
    return gantry_signals(plan, {j: run.position(j) for j in JOINTS}, rig, locus, dt)


def gantry_metrics(plan: Plan, run: Run, rig: DualGantryParams, locus: Locus
                   ) -> GantryRunMetrics:
    """Compute :class:`GantryRunMetrics` of ``run`` (which played ``plan``, made for ``rig``;
    ``locus`` is the plan's objective locus)."""
    sig = gantry_run_signals(plan, run, rig, locus)
    in_plan = run.t <= plan.duration + 1e-12
    scene = DualGantryParams()
    return GantryRunMetrics(
        errors=ContourErrors.of(sig, rms_mask=in_plan),
        plan_duration=plan.duration,
        force=ForceUse.of(run, JOINTS, lambda j: scene.robot(j[0]).force_limit(j[-1])),
        scene_a_max_A=scene.a.a_max,
        plan_a_max_A=rig.a.a_max,
    )
