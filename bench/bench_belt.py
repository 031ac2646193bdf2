"""Belt-drive benchmarks: simulator throughput vs raw MuJoCo, and planner wall time.

Prints, for the belt scene and the compensated thesis move (2π rad, 24 rad/s, 4314 rad/s²):
- physics steps per second of ``sim.simulator.simulate`` (ZOH commands, state recorded at every
  command) against a bare loop of ``mujoco.mj_step(m, d, nstep)`` with the same nstep
  (substeps per command) from the same rest state on the same model in the same process, as a
  ratio (goal ≥ 0.9), best of interleaved rounds (``--repeat`` or more, for about 3 s); and,
  for information, against one single ``mj_step(m, d, N·nstep)`` call (no control at all);
- the wall time of the trapezoid planner + feed-forward compensator for that move.

Run: ``python bench/bench_belt.py [--repeat N]``. Numbers are measured in this run; nothing
here is a pass/fail test.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of, simulator_throughput  # noqa: E402
from planners.belt import BeltMoveSpec, plan_belt
from sim.belt_scene import load_belt_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="take the best of this many runs")
    args = ap.parse_args()

    spec = BeltMoveSpec(q_to=2 * math.pi)
    t_plan = best_of(lambda: plan_belt(spec), args.repeat)
    spec_u = BeltMoveSpec(q_to=2 * math.pi, compensate=False)
    t_plan_u = best_of(lambda: plan_belt(spec_u), args.repeat)
    plan = plan_belt(spec)
    scene = load_belt_scene()
    tp = simulator_throughput(scene, plan, settle=0.0, repeat=args.repeat)
    print(tp.report("belt scene", scene.physics_dt, plan.ts))
    print(f"planner, 2π rad thesis move: trapezoid + compensator {t_plan * 1e3:.1f} ms, "
          f"trapezoid alone {t_plan_u * 1e3:.1f} ms (best of {args.repeat})")


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
