"""Table 4.3 of the thesis, our reading: the two gantries' task completion time per planner.

The thesis's numbers are lost from the extracted text; what it compares is kept: on the S
(1 m/s² per axis) and the V (0.5 m/s² per axis), the single-gantry minimum time (the exact
optimum of robot A alone, and the thesis planner with B stopped) against the thesis's
cooperative planner and the exact cooperative optimum, each as a ratio to the single-gantry
time and to the optimum, with each planner's wall time.

:func:`table_4_3` computes it, :func:`render` gives the lines ``twinrig compare gantry``
prints. :data:`CASES` are also the gantry scenarios' and ``bench/bench_gantry.py``'s cases.
"""

from __future__ import annotations

import time
from typing import Any

from planners.api import Progress, ProgressReport
from planners.gantry_common import FairnessBand
from twinrig.rigs.coop import make_locus

#: case key → (title, locus name for :func:`twinrig.rigs.coop.make_locus`, per-axis
#: acceleration limit of both robots, m/s²)
CASES = {"s": ("S-locus, 1 m/s² per axis", "s", 1.0), "v": ("V-locus, 0.5 m/s² per axis", "v", 0.5)}

#: the planners compared (``twinrig.rigs.gantry.PLANNERS``), in table order, with their labels
PLANNER_LABELS = {"single": "single gantry, exact optimum",
                  "thesis-single": "single gantry, thesis planner (B stopped)",
                  "thesis": "cooperative, thesis planner", "optimal": "cooperative, exact optimum"}


def table_4_3(fairness: FairnessBand | None = FairnessBand(),
              progress: Progress | None = None) -> dict[str, Any]:
    """Completion time of every planner on both loci, ratios to the single time and to the
    optimum, and each planner's wall time, as a JSON-ready dict.

    ``{case: {planner: {"time" (s), "wall" (s), "fold_backs", "fairness_min",
    "fairness_max", "continuous_time" (s), "ratio_to_single", "ratio_to_optimum"}}}`` for
    every case of :data:`CASES` and planner of :data:`PLANNER_LABELS`; ``fairness`` is the
    band of eq. 4.15 for the cooperative planners (None: off). ``progress`` gets a report
    before each plan.
    """
    from twinrig.rigs.gantry import make_plan, make_rig

    out: dict[str, Any] = {}
    for key, (_, loc_name, a) in CASES.items():
        loc = make_locus(loc_name)
        rig = make_rig(a)
        row = {}
        for planner in PLANNER_LABELS:
            if progress is not None:
                k = list(CASES).index(key) * len(PLANNER_LABELS) + list(PLANNER_LABELS).index(planner)
                progress(ProgressReport(k / (len(CASES) * len(PLANNER_LABELS)),
                                        f"Table 4.3: {key}, {planner}"))
            t0 = time.perf_counter()
            p = make_plan(loc, planner, rig, fairness)
            row[planner] = {"time": p.duration, "wall": time.perf_counter() - t0,
                            "fold_backs": p.metrics.get("fold_backs"),
                            "fairness_min": p.metrics["fairness_min"],
                            "fairness_max": p.metrics["fairness_max"],
                            "continuous_time": p.metrics.get("continuous_time")}
        for r in row.values():
            r["ratio_to_single"] = r["time"] / row["single"]["time"]
            r["ratio_to_optimum"] = r["time"] / row["optimal"]["time"]
        out[key] = row
    return out


def render(r: dict[str, Any]) -> list[str]:
    """The lines of Table 4.3 for :func:`table_4_3`'s result ``r``: per case, each planner's
    time (s), its ratios to the single-gantry time and to the optimum, its wall time (s) and
    the range of A's share of every step."""
    out = ["Table 4.3 — task completion time (the thesis's numbers are not in the extracted text)"]
    for key, (title, _, _) in CASES.items():
        out.append(f"\n{title}")
        out.append(f"  {'planner':44s}{'time [s]':>10s}{'/ single':>10s}{'/ optimum':>11s}"
                   f"{'wall [s]':>10s}{'fairness':>15s}")
        for planner, label in PLANNER_LABELS.items():
            v = r[key][planner]
            out.append(f"  {label:44s}{v['time']:>10.3f}{v['ratio_to_single']:>10.3f}"
                       f"{v['ratio_to_optimum']:>11.3f}{v['wall']:>10.3f}"
                       f"{v['fairness_min']:>8.2f}–{v['fairness_max']:.2f}")
    return out
