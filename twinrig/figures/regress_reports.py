"""``twinrig regress --report DIR``: one report per scenario (``DIR/<scenario>/``) and
``DIR/index.html`` linking them with each scenario's pass/fail.

Each scenario's page shows its metrics beside the golden values, tolerances and verdicts of
the regression, then the figures of its plan and run (drawn from the objects just computed:
nothing is read back from disk). A scenario whose figures fail to draw keeps its verdict;
the index says why its report is missing, and so does a warning on stderr.

A rig whose figure module defines ``group_figure(group, {variant: (plan, run)})`` gets one
more figure per scenario group on the index (the belt: each move compensated against
uncompensated), drawn when the regression ends.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Callable, TextIO

from twinrig.figures.build import FIGURE_MODULES, check_out_dir, write_report
from twinrig.figures.common import save
from twinrig.figures.html import EmbeddedFigure, IndexRow, MetricRow, index_page
from twinrig.figures.source import ReportSource, check_plan_of_run
from twinrig.figures.units import metric_unit

INDEX_HTML = "index.html"
#: The folder (under the report root) of the groups' figures.
GROUPS_DIR = "groups"


def group_hook(rig: str) -> Callable[..., Any] | None:
    """The rig's ``group_figure`` (None when its figure module has none)."""
    import importlib

    mod = FIGURE_MODULES.get(rig)
    return getattr(importlib.import_module(mod), "group_figure", None) if mod else None


class RegressReports:
    """The reports of one regression run, written as the scenarios finish.

    ``RegressReports(root)`` checks ``root`` at once (before any scenario runs). With
    ``update_golden`` this run's values become the golden ones: a scenario that ran is then
    "updated", its pages compare it with the golden values it replaces."""

    def __init__(self, root: str | Path, update_golden: bool = False) -> None:
        self.root = check_out_dir(root, "--report")
        self.update_golden = update_golden
        self.rows: list[IndexRow] = []
        self.wall = 0.0
        self.groups: dict[tuple[str, str], dict[str, tuple[Any, Any]]] = {}

    def add(self, result: Any, plan: Any, run: Any,
            progress: Any = None) -> None:
        """Write the report of ``result`` (a :class:`twinrig.regress.ScenarioResult`) from
        its ``plan`` and ``run`` (either None when the scenario failed before it)."""
        sc = result.scenario
        status = "ERROR" if result.error else (
            "updated" if self.update_golden else ("ok" if result.ok else "REGRESSION"))
        link, err = None, result.error
        if plan is not None:
            t0 = time.perf_counter()
            try:
                if run is not None:
                    check_plan_of_run(plan, run, f"scenario {sc.name}")
                    run = run.with_metrics({m.name: m.value for m in result.metrics})
                src = ReportSource("scenario" if run is not None else "plan", None, plan, run)
                # the scenario's declared unit ("-": dimensionless), else the metric's own
                rows = [MetricRow(m.name, m.value, metric_unit(sc.rig, m.name, {m.name: m.unit}),
                                  m.golden, m.tol,
                                  "ok" if m.ok else ("NEW" if m.golden is None else "FAIL"))
                        for m in result.metrics]
                rep = write_report(src, self.root / sc.name, run_rows=rows,
                                   title=f"twinrig regress: {sc.name} — {status}")
                link = f"{sc.name}/{rep.html.name}"
                if run is not None and sc.group and sc.variant and group_hook(sc.rig):
                    self.groups.setdefault((sc.rig, sc.group), {})[sc.variant] = (plan, run)
            except Exception as e:  # a figure that fails must not hide the verdicts
                msg = f"report not written: {type(e).__name__}: {e}"
                err = f"{err}\n{msg}" if err else msg
                print(f"twinrig: warning: {sc.name}: {msg}", file=sys.stderr)
                if os.environ.get("TWINRIG_DEBUG"):
                    traceback.print_exc()
            self.wall += time.perf_counter() - t0
            if progress and link:
                progress.line(f"    report {self.root / link} ({time.perf_counter() - t0:.2f} s)")
        self.rows.append(IndexRow(sc.name, sc.description,
                                  result.ok or (self.update_golden and not result.error),
                                  status, link, result.wall, err))

    def finish(self, stream: TextIO | None = None) -> Path:
        """Write ``index.html``; returns its path."""
        n_ok = sum(r.ok for r in self.rows)
        summary = (f"{n_ok} passed, {len(self.rows) - n_ok} failed — {len(self.rows)} "
                   f"scenarios; reports drawn in {self.wall:.1f} s")
        self.root.mkdir(parents=True, exist_ok=True)
        figures = []
        t0 = time.perf_counter()
        for (rig, group), variants in self.groups.items():
            hook = group_hook(rig)
            fig = hook(group, variants) if hook is not None else None
            if fig is None:
                continue
            (self.root / GROUPS_DIR).mkdir(exist_ok=True)
            figures.append(EmbeddedFigure(fig.name, fig.title, fig.caption,
                                          save(fig, self.root / GROUPS_DIR)))
        self.groups.clear()
        self.wall += time.perf_counter() - t0
        summary = (f"{n_ok} passed, {len(self.rows) - n_ok} failed — {len(self.rows)} "
                   f"scenarios; reports drawn in {self.wall:.1f} s")
        path = self.root / INDEX_HTML
        path.write_text(index_page("twinrig regress", self.rows, summary, figures),
                        encoding="utf-8")
        if stream is not None:
            stream.write(f"reports: {path} ({self.wall:.1f} s to draw)\n")
        return path

