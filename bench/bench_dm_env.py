"""Steps per second of the dm_control environments (sim/dm_env.py) against ``simulate``.

For each rig's scene: one episode of the replay agent through ``make_env`` (dm_env
TimeSteps, observation dicts, reward per step) against ``sim.simulator.simulate`` on the
same plan (the same ``mj_step`` calls without the dm_env layer), and raw ``mj_step`` with
the same substeps. Optionally (``--render``) the offscreen frame rate of ``sim.video``.
Prints measured numbers and ratios only; nothing here passes or fails.

    python bench/bench_dm_env.py [--repeat 3] [--render]
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.dm_env import make_env, run_episode
from sim.scene import Scene, list_scenes, load_scene
from sim.simulator import simulate, substeps_for


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _raw(scene: Scene, plan: Plan) -> None:
    m = scene.model
    d = mujoco.MjData(m)
    sub = substeps_for(plan.ts, scene.physics_dt)
    cmds = plan.commands()
    for k in range(plan.n):
        d.ctrl[:] = cmds[k]
        mujoco.mj_step(m, d, sub)


def _cases() -> list[tuple[str, Scene, Plan]]:
    cases = [("belt 2π move (125 µs)", load_scene("belt_drive"),
              plan_belt(BeltMoveSpec(q_to=2 * np.pi)))]
    from planners.two_stage import plan_two_stage

    cases.append(("arms two-stage S (2 ms)", load_scene("dual_arm"), plan_two_stage().plan))
    if any(p.stem == "dual_gantry" for p in list_scenes()):
        sc = load_scene("dual_gantry")
        n, ts = 1000, 2e-3
        t = np.arange(n) * ts
        home = sc.model.key(0).ctrl.copy() if sc.model.nkey else np.zeros(sc.model.nu)
        bump = 0.01 * (1 - np.cos(np.pi * t / t[-1])) / 2
        cols = {a: home[i] + bump for i, a in enumerate(sc.actuator_names)}
        cols.update(rel_x=np.zeros(n), rel_y=np.zeros(n))
        cases.append(("gantry synthetic (2 ms)", sc,
                      Plan("gantry", "synthetic", t, cols, sc.actuator_names, ts)))
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--render", action="store_true", help="also time offscreen rendering")
    args = ap.parse_args()
    print(f"{'case':<26} {'steps':>6} {'substeps':>8} {'env steps/s':>12} "
          f"{'simulate/s':>11} {'raw mj_step/s':>13} {'env/sim':>8} {'env/raw':>8}")
    for name, scene, plan in _cases():
        env = make_env(plan, scene)
        sub = env.task.substeps
        t_env = _median(lambda env=env: run_episode(env), args.repeat)
        t_sim = _median(lambda scene=scene, plan=plan: simulate(scene, plan), args.repeat)
        t_raw = _median(lambda scene=scene, plan=plan: _raw(scene, plan), args.repeat)
        n = plan.n
        print(f"{name:<26} {n:>6d} {sub:>8d} {n / t_env:>12.0f} {n / t_sim:>11.0f} "
              f"{n / t_raw:>13.0f} {t_sim / t_env:>8.2f} {t_raw / t_env:>8.2f}")
    print("(steps/s: control steps of plan.ts per wall second; env/sim < 1 means the dm_env "
          "layer is slower)")
    if args.render:
        from sim.video import gl_backend, render_frames, renderer_status

        why = renderer_status()
        if why is not None:
            print(f"rendering: unavailable ({why})")
            return
        for name, scene, plan in _cases():
            for w, h in ((320, 240), (640, 480)):
                t0 = time.perf_counter()
                t, frames = render_frames(plan, scene, None, max(1, (plan.n - 1) // 20), w, h)
                dt = time.perf_counter() - t0
                print(f"rendering {name:<26} {w}x{h}: {t.size} frames in {dt:.2f} s "
                      f"= {t.size / dt:.1f} frames/s incl. the episode (backend {gl_backend()})")


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
