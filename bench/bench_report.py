"""What a report costs (twinrig.figures): drawing and writing one scenario's report per rig,
against planning and simulating the same scenario, in CPU seconds (the machine is shared:
CPU time is what a quiet machine's wall time would be) and wall seconds.

For one built-in scenario of each rig: the best of ``--repeat`` reports (figures made, PNGs
written, report.html with them embedded), split into making the figures and rendering and
writing them, and the scenario's own plan + simulation. Prints measured numbers and ratios
only; nothing here passes or fails.

    python bench/bench_report.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from pathlib import Path
from typing import Callable, TypeVar

from planners.plan import Plan
from sim.run import Run

from twinrig import rigs
from twinrig.figures.build import draw, write_report
from twinrig.figures.common import save
from twinrig.figures.source import ReportSource
from twinrig.pipeline import measure, play
from twinrig.regress import collect
from twinrig.scenario import Scenario

T = TypeVar("T")
SCENARIOS = ("belt.2pi_fast.comp", "arms.equal_time.coop", "gantry.s.thesis")


def _cpu(fn: Callable[[], T]) -> tuple[float, float, T]:
    """(CPU s, wall s, result) of one call."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - w0, out


def _scenario(sc: Scenario) -> tuple[Plan, Run]:
    mod = rigs.load(sc.rig)
    plan = sc.make_plan()
    return plan, measure(mod, plan, play(mod, plan, settle=sc.settle))


def bench(sc: Scenario, folder: Path, repeat: int) -> str:
    """One line: the scenario's plan + simulation CPU, its report's best CPU and wall time,
    the report split into making the figures and rendering + writing them."""
    c_sc, _, (plan, run) = _cpu(functools.partial(_scenario, sc))
    src = ReportSource("scenario", None, plan, run)
    report = functools.partial(write_report, src, folder / sc.name)
    report()                                        # warm: imports, font cache
    best = min(_cpu(report)[:2] for _ in range(repeat))
    c_fig, _, figs = _cpu(functools.partial(draw, plan, run))
    c_render = _cpu(lambda: [save(f, folder) for f in figs])[0]
    return (f"{sc.name:24s} {c_sc:12.2f}s {best[0]:10.2f}s {c_fig:7.2f}s {c_render:6.2f}s "
            f"{best[1]:5.2f}s {best[0] / c_sc:15.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scs = {s.name: s for s in collect(list(SCENARIOS))[0]}
    print(f"{'scenario':24s} {'plan+sim cpu':>13s} {'report cpu':>11s} {'figures':>8s} "
          f"{'render':>7s} {'wall':>6s} {'report/scenario':>16s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            print(bench(scs[name], Path(tmp), args.repeat), flush=True)


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
