"""A minimal rig, registered from the tests: one linear axis with its trivial planner (a
trapezoid, thesis eqs. 2.1–2.5). It shows what a new rig needs — its scene, its hardware
description, its CLI glue (this module), and one :func:`models.rigs.register` call
(:func:`register`) — and nothing else: no shared file is edited.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw.rigs import Encoder, JointLimits, RigSpec
from models import rigs as registry
from planners import api
from planners.plan import Plan
from planners.trapezoid import trapezoid
from sim.run import Run
from twinrig.rigs.base import Rig
from twinrig.scenario import Scenario, Tolerance

NAME = "linear"
SCENE = str(Path(__file__).with_name("linear_axis.xml"))
JOINT = "axis.x"
PERIOD = 0.002


@dataclass(frozen=True)
class MoveSpec:
    """A move of the axis: from q0 to q1, m, under v_max (m/s) and a_max (m/s²)."""

    q0: float
    q1: float
    v_max: float = 0.2
    a_max: float = 1.0
    ts: float = PERIOD


def plan(spec: MoveSpec, progress: api.Progress | None = None) -> api.PlanResult:
    """The planner API: ``plan(spec, progress=None) -> PlanResult``."""
    t0 = time.perf_counter()
    p = plan_move(spec.q0, spec.q1, spec.v_max, spec.a_max, spec.ts)
    return api.result_from_plan(p, t0)


def register() -> registry.RigDescription:
    """The registration a new rig needs: the rig (and its planner in the planner table)."""
    api.register(api.PlannerInfo("trapezoid", NAME, MoveSpec, "minimum-time trapezoid", plan),
                 replace=True)
    return registry.register(registry.RigDescription(
        name=NAME, scene=SCENE, joints=(JOINT,), units=("m",), period=PERIOD, lowpass_hz=20.0,
        help="one linear axis (a test rig): trapezoid moves", cli=__name__,
        hw_spec=f"{__name__}:linear_rig"), replace=True)


def unregister() -> None:
    api.unregister(NAME)
    registry.unregister(NAME)


def linear_rig(period: float = PERIOD) -> RigSpec:
    """The axis as the hardware layer sees it: 0–0.5 m, 0.5 m/s, 5 m/s², 10 µm encoder."""
    lim = JointLimits(JOINT, 0.0, 0.5, 0.5, 5.0, 0.02, unit="m", start_tolerance=0.001)
    return RigSpec(NAME, SCENE, period, (lim,), (Encoder(JOINT, JOINT, 1e5),), lowpass_hz=20.0)


def plan_move(q0: float, q1: float, v_max: float = 0.2, a_max: float = 1.0,
              ts: float = PERIOD) -> Plan:
    """The trivial planner: a minimum-time trapezoid from q0 to q1, m."""
    prof = trapezoid(q0, q1, v_max, a_max, unit="m")
    n = int(np.ceil(prof.duration / ts - 1e-9)) + 1
    t = np.arange(n) * ts
    q = np.array([prof.position(min(x, prof.duration)) for x in t])
    q[-1] = q1
    return Plan(NAME, "trapezoid", t, {JOINT: q}, (JOINT,), ts,
                params={"q0": q0, "q1": q1, "v_max": v_max, "a_max": a_max},
                metrics={"move_time": prof.duration})


def _metrics(plan: Plan, run: Run) -> dict[str, float]:
    e = run.position(JOINT) - run.command(JOINT)
    return {"peak_following_error": float(np.max(np.abs(e))),
            "final_error": float(abs(run.position(JOINT)[-1] - plan[JOINT][-1]))}


class LinearRig(Rig):
    NAME = NAME

    def add_plan_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("--from", dest="q0", type=float, default=0.1, metavar="M",
                       help="start, m (default 0.1, the home keyframe)")
        p.add_argument("--to", dest="q1", type=float, required=True, metavar="M", help="end, m")

    def plan_from_args(self, args: argparse.Namespace) -> Plan:
        return api.planner(NAME, "trapezoid").plan(MoveSpec(args.q0, args.q1)).plan

    def settle_time(self, plan: Plan) -> float:
        return 0.2

    def run_metrics(self, plan: Plan, run: Run) -> dict[str, float]:
        return _metrics(plan, run)

    def metric_units(self, plan: Plan) -> dict[str, str]:
        return {"peak_following_error": "m", "final_error": "m"}

    def scenarios(self) -> list[Scenario]:
        return [Scenario(name="linear.move", rig=NAME, description="0.1 → 0.3 m",
                         make_plan=lambda: plan_move(0.1, 0.3),
                         evaluate=lambda plan, run: _metrics(plan, run),
                         tolerances={"peak_following_error": Tolerance(1e-6, 1e-9)},
                         units={"peak_following_error": "m", "final_error": "m"},
                         settle=0.2)]


RIG = LinearRig()
