"""A report: the rig's figures as PNGs and one self-contained ``report.html`` beside them.

:func:`draw` makes the figures of a plan and/or run (the rig's module in
:data:`FIGURE_MODULES`; a rig without one gets each joint's command and measured position),
:func:`write_report` writes them and the page. :func:`check_out_dir` is the check of an output
folder that the commands make before any work.
"""

from __future__ import annotations

import importlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from models.errors import ParameterError
from planners.plan import Plan
from sim.run import Run
from twinrig.figures.common import RigFigure, joint_time_figures, save
from twinrig.figures.html import EmbeddedFigure, MetricRow, flatten, key_value_table, metrics_table, page
from twinrig.figures.source import ReportSource
from twinrig.figures.units import metric_unit

#: The rigs with figures of their own: ``figures(plan, run) -> list[RigFigure]``.
FIGURE_MODULES: Mapping[str, str] = {"belt": "twinrig.figures.belt",
                                     "arms": "twinrig.figures.arms",
                                     "gantry": "twinrig.figures.gantry"}
REPORT_HTML = "report.html"
#: plan.json keys shown in the provenance table by name (others follow as they are).
_PLAN_KEYS = ("rig", "planner", "duration", "ts", "samples", "joints", "sha256")


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote.

    Attributes:
        folder: the output folder.
        html: the page, ``folder/report.html``.
        pngs: the figures' PNGs, in page order.
        figures: the figure objects (only when asked to keep them, else empty).
        wall: seconds spent drawing and writing.
    """

    folder: Path
    html: Path
    pngs: tuple[Path, ...]
    figures: tuple[RigFigure, ...]
    wall: float


def check_out_dir(out: str | Path, what: str = "--out") -> Path:
    """``out`` as a Path if a report can be written there: a folder or nothing yet, under a
    folder this user may write to; ParameterError naming the path and the rule otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"{what} {str(out)!r} exists and is not a folder: the report is "
                             f"a folder of PNGs and {REPORT_HTML}")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ParameterError(f"{what} {str(out)!r}: cannot write under {str(probe)!r} "
                             f"(not a writable folder)")
    return out


def draw(plan: Plan | None, run: Run | None) -> list[RigFigure]:
    """The figures of ``plan`` and/or ``run`` (at least one given), for their rig."""
    rig = plan.rig if plan is not None else run.rig  # type: ignore[union-attr]
    mod = FIGURE_MODULES.get(rig)
    if mod is not None:
        figures: Callable[[Plan | None, Run | None], list[RigFigure]] = \
            importlib.import_module(mod).figures
        return figures(plan, run)
    return [_generic(plan, run)]


def _generic(plan: Plan | None, run: Run | None) -> RigFigure:
    from planners.plan import rig_joint_unit

    rig = plan.rig if plan is not None else run.rig  # type: ignore[union-attr]
    if plan is not None:
        planned = {j: plan[j] for j in plan.joints}
        ts = plan.ts
        units = [plan.units.get(j, "") for j in plan.joints]
    else:
        assert run is not None
        planned = {j: run.command(j) for j in run.actuated}
        ts = float(run.t[1] - run.t[0]) if run.n > 1 else 1.0
        units = [rig_joint_unit(rig, j) or "" for j in run.actuated]
    measured = {j: run.position(j) for j in run.actuated} if run is not None else None
    return joint_time_figures(rig, f"{rig}: joint positions", run.t if run is not None else
                              plan.t, planned, measured, units, ts)  # type: ignore[union-attr]


def metric_rows(rig: str, metrics: Mapping[str, Any],
                declared: Mapping[str, str] | None = None) -> list[MetricRow]:
    """The metrics as table rows with their units (:func:`twinrig.figures.units.metric_unit`)."""
    return [MetricRow(k, v, metric_unit(rig, k, declared)) for k, v in flatten(metrics).items()]


def provenance(src: ReportSource) -> list[tuple[str, str]]:
    """The provenance sections: the plan's (plan.json) and the run's (metrics.json meta)."""
    out = []
    if src.plan is not None:
        p = src.plan
        items: dict[str, Any] = {"folder": str(src.plan_folder) if src.plan_folder
                                 else "(in memory, not written)"}
        doc = _plan_json(src.plan_folder)
        for k in _PLAN_KEYS:
            items[k] = doc.get(k, getattr(p, k, None)) if doc else getattr(p, k, None)
        if not doc:                          # a plan in memory (regress): never written
            items["samples"] = p.n
            items.pop("sha256", None)
        for k, v in (doc or {}).items():
            if k not in _PLAN_KEYS and k not in ("units", "params", "metrics"):
                items[k] = v
        units = doc.get("units") if doc else None
        if isinstance(units, dict):
            items["units"] = ", ".join(f"{k} {v}" for k, v in units.items())
        out.append(("Plan", key_value_table(items)))
        out.append(("Plan parameters", key_value_table(flatten(p.params))))
    if src.run is not None:
        meta = dict(src.run.meta)
        items = {"folder": str(src.folder) if src.folder else "(in memory)", "rig": src.run.rig,
                 "samples": src.run.n, "simulated / run time (s)": float(src.run.t[-1]),
                 "actuated": list(src.run.actuated), **flatten(meta)}
        for k, v in src.metrics_doc.items():
            if k not in ("rig", "actuated", "joints", "meta", "metrics", "units", "metric_units"):
                items[k] = v
        out.append(("Run", key_value_table(items)))
    return out


def _plan_json(folder: Path | None) -> dict[str, Any]:
    import json

    if folder is None or not (folder / "plan.json").is_file():
        return {}
    try:
        doc = json.loads((folder / "plan.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def write_report(src: ReportSource, out: str | Path, *, title: str | None = None,
                 run_rows: Sequence[MetricRow] | None = None,
                 keep_figures: bool = False,
                 progress: Callable[[float], None] | None = None) -> Report:
    """Draw ``src``'s figures into ``out`` (created) as PNGs and write ``out/report.html``.

    Args:
        title: the page's title (default: the rig, the planner and the folder).
        run_rows: the metrics table to show instead of the run's own metrics (the regression
            passes its comparison with the golden values).
        keep_figures: keep the figure objects in the result (tests inspect their axes).
        progress: called with the fraction of the figures drawn and saved (0 once they are
            laid out, then after each PNG), for ``twinrig report``'s bar.
    """
    t0 = time.perf_counter()
    out = check_out_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    figs = draw(src.plan, src.run)
    pngs, embedded = [], []
    if progress is not None:
        progress(0.0)
    for i, f in enumerate(figs):
        path = save(f, out)
        pngs.append(path)
        embedded.append(EmbeddedFigure(f.name, f.title, f.caption, path))
        if progress is not None:
            progress((i + 1) / len(figs))
    rig = src.rig
    planner = src.plan.planner if src.plan is not None else str(
        (src.run.meta if src.run is not None else {}).get("plan_planner", "?"))
    what = {"plan": "plan", "run": "run", "scenario": "plan and run"}[src.kind]
    title = title or f"twinrig report: {rig} {what} ({planner})" + (
        f" — {src.folder}" if src.folder is not None else "")
    sections: list[tuple[str, str]] = []
    if src.run is not None:
        # the units the run's writer declared (sim/*_metrics.py via Run.metric_units); the
        # name rules of figures.units only for folders written before they were recorded
        old = src.metrics_doc.get("units")
        declared = dict(src.run.metric_units) or (old if isinstance(old, dict) else None)
        rows = list(run_rows) if run_rows is not None else metric_rows(rig, src.run.metrics, declared)
        sections.append(("Run metrics", metrics_table(rows)))
    elif run_rows is not None:
        sections.append(("Metrics", metrics_table(list(run_rows))))
    if src.plan is not None:
        sections.append(("Plan metrics", metrics_table(metric_rows(rig, src.plan.metrics))))
    sections += provenance(src)
    html_path = out / REPORT_HTML
    html_path.write_text(page(title, sections, src.notes, embedded), encoding="utf-8")
    return Report(out, html_path, tuple(pngs), tuple(figs) if keep_figures else (),
                  time.perf_counter() - t0)
