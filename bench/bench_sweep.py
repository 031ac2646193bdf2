"""Study benchmarks (``twinrig sweep``): what the study machinery costs, what MuJoCo's threaded
rollout would gain, and how a local Dask cluster scales from one worker to two.

On a robustness-style study of the belt (one compensated 2π plan made on the nominal model,
played on plants whose K_L is off by up to ±50 %), it prints, as ratios measured in this run:

1. points per second of ``run_study`` in process, batched (the points sharing a plan rolled
   out together, the default) and each point alone through the pipeline (``--no-batch``),
   against a bare loop of the same simulations (``sim.simulator.simulate`` on scenes
   compiled beforehand, nothing else);
2. the rollout batching's gain: the same plants' physics by one ``mujoco.rollout.rollout``
   call over all of them (threads = cores, every substep an ``mj_step``) against the
   sequential per-plant ``mj_step`` loop of those substeps — the most batching could save;
3. points per second on a local Dask cluster of two workers against one worker (the
   workers started and warmed up first: the cluster's start-up, ~5 s, is left out).

Run: ``python bench/bench_sweep.py [--points N] [--repeat R]``. Nothing here is pass/fail.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mujoco  # noqa: E402
import mujoco.rollout  # noqa: E402
import numpy as np  # noqa: E402

from twinrig.study.run import run_study  # noqa: E402
from twinrig.study.spec import parse_study  # noqa: E402


def study(points: int) -> dict:
    return {"study": {"name": "bench", "rig": "belt",
                      "metrics": ["residual_vibration", "settling_time", "final_error"]},
            "plan": {"q_to": 2 * math.pi},
            "vary": [{"name": "plant.K_L", "relative": [-0.5, 0.5], "points": points}]}


def bare_loop(st) -> tuple[float, list]:
    """Wall time of simulating every point's plan on its plant, scenes compiled beforehand."""
    from sim.belt_scene import load_belt_scene
    from sim.simulator import simulate
    from twinrig.study.rigs import _plan

    pts = st.points()
    jobs = []
    for p in pts:
        kw, model, plant = st.resolve(p)
        jobs.append((_plan(st.planner, "belt", kw, model), load_belt_scene(plant)))
    t0 = time.perf_counter()
    for plan, scene in jobs:
        simulate(scene, plan, settle=1.0)
    return time.perf_counter() - t0, jobs


def rollout_gain(jobs: list, repeat: int) -> tuple[float, float, int]:
    """(sequential s, rollout s, threads) for the physics of ``jobs`` as bare mj_step runs."""
    plan0, scene0 = jobs[0]
    m0 = scene0.model
    sub = int(round(plan0.ts / m0.opt.timestep))
    n_settle = int(math.ceil(1.0 / plan0.ts - 1e-9))
    u = np.concatenate([plan0.commands()[:, 0], np.full(n_settle, plan0.commands()[-1, 0])])
    ctrl = np.repeat(u, sub)[:, None]
    models = [sc.model for _, sc in jobs]
    nstate = mujoco.mj_stateSize(m0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.empty((len(models), nstate))
    for i, m in enumerate(models):
        d = mujoco.MjData(m)
        d.qpos[:] = 0.0
        d.ctrl[:] = u[0]
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, init[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    nthread = os.cpu_count() or 1
    datas = [mujoco.MjData(m0) for _ in range(nthread)]

    def sequential() -> None:
        for i, m in enumerate(models):
            d = mujoco.MjData(m)
            mujoco.mj_setState(m, d, init[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            for c in ctrl[:, 0]:
                d.ctrl[0] = c
                mujoco.mj_step(m, d)

    def batched() -> None:
        mujoco.rollout.rollout(models, datas, init, np.broadcast_to(ctrl, (len(models),) +
                                                                    ctrl.shape))

    best_s = best_b = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sequential()
        best_s = min(best_s, time.perf_counter() - t0)
        t0 = time.perf_counter()
        batched()
        best_b = min(best_b, time.perf_counter() - t0)
    return best_s, best_b, nthread


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=16, help="points of the benchmark study")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many rollout timings")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask scaling")
    args = ap.parse_args()
    st = parse_study(study(args.points))
    n = st.n_points
    t_bare, jobs = bare_loop(st)
    with tempfile.TemporaryDirectory() as tmp:
        run_study(st, Path(tmp) / "warm", progress=False)  # imports, plan cache, scenes
        t_batch = run_study(st, Path(tmp) / "in", progress=False).wall_time
        t_alone = run_study(st, Path(tmp) / "alone", progress=False, batch=False).wall_time
        print(f"belt study, {n} points (2π compensated move + 1 s settle, plant K_L ±50 %)")
        print(f"  in process: batched {n / t_batch:.3g} points/s, each alone {n / t_alone:.3g} "
              f"points/s (batching {t_alone / t_batch:.3f}×); bare simulate loop "
              f"{n / t_bare:.3g} points/s (study/bare {t_bare / t_batch:.3f} batched, "
              f"{t_bare / t_alone:.3f} alone)")
        ts, tb, nt = rollout_gain(jobs, args.repeat)
        print(f"  physics only: sequential mj_step loop {ts:.3f} s, mujoco.rollout over the "
              f"{n} plants ({nt} threads) {tb:.3f} s: gain {ts / tb:.3f}×")
        if not args.no_dask:
            try:
                import distributed
            except ImportError:
                print("  dask: not installed (pip install 'twinrig[cluster]')")
                return
            rates = {}
            for nw in (1, 2):
                cluster = distributed.LocalCluster(n_workers=nw, threads_per_worker=1,
                                                   processes=True, dashboard_address=None)
                try:
                    addr = cluster.scheduler_address
                    # warm the workers (imports, plan, scenes) on a small study first
                    run_study(parse_study(study(2 * nw)), Path(tmp) / f"w{nw}", scheduler=addr,
                              progress=False)
                    r = run_study(st, Path(tmp) / f"d{nw}", scheduler=addr, progress=False)
                    rates[nw] = n / r.wall_time
                finally:
                    cluster.close()
            print(f"  dask (workers started and warm): 1 worker {rates[1]:.3g} points/s, "
                  f"2 workers {rates[2]:.3g} points/s: scaling {rates[2] / rates[1]:.3f}× "
                  f"({os.cpu_count()} cores, shared with other users)")

if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
