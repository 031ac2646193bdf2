"""``twinrig regress``: run the built-in scenarios and compare their metrics with golden values.

Golden values live in ``twinrig/golden/<rig>.json`` as ``{scenario: {metric: value}}``; the
tolerances are declared with the scenarios (``twinrig/rigs/<rig>.py``) and printed in the
table. A scenario whose metric leaves its tolerance, or that has no golden value, or whose
planner or simulation fails, is a regression: the command exits 1.
"""

from __future__ import annotations

import fnmatch
import json
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from models.errors import ParameterError, TwinrigError
from twinrig import rigs
from twinrig.report import Progress
from twinrig.scenario import Scenario

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"


@dataclass
class MetricResult:
    name: str
    value: Any
    golden: Any
    ok: bool
    tol: str
    unit: str


@dataclass
class ScenarioResult:
    scenario: Scenario
    metrics: list[MetricResult] = field(default_factory=list)
    error: str | None = None
    wall: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None and all(m.ok for m in self.metrics)


def golden_path(rig: str) -> Path:
    return GOLDEN_DIR / f"{rig}.json"


def load_golden(rig: str) -> dict:
    p = golden_path(rig)
    if not p.is_file():
        return {}
    return json.loads(p.read_text())


def collect(patterns: list[str] | None = None) -> tuple[list[Scenario], list[str]]:
    """All scenarios of every rig present (filtered by fnmatch ``patterns``), and errors of
    rig modules that failed to load."""
    out, errors = [], []
    for name in rigs.available():
        try:
            mod = rigs.load(name)
            scs = list(mod.scenarios())
        except Exception as e:  # a broken rig module is itself a regression
            errors.append(f"rig {name!r}: cannot list scenarios: {type(e).__name__}: {e}")
            continue
        out.extend(scs)
    if patterns:
        out = [s for s in out if any(fnmatch.fnmatch(s.name, p) or s.name.startswith(p)
                                     for p in patterns)]
    return out, errors


def run_scenario(sc: Scenario, out_dir: Path | None = None) -> tuple[dict, Any, Any]:
    """Plan (and simulate) one scenario; returns (metrics, plan, run)."""
    from twinrig.pipeline import play

    mod = rigs.load(sc.rig)
    plan = sc.make_plan()
    run = play(mod, plan, settle=sc.settle) if sc.simulate else None
    metrics = dict(sc.evaluate(plan, run))
    if out_dir is not None:
        folder = out_dir / sc.name
        plan.save(folder / "plan")
        if run is not None:
            run = run.with_metrics(metrics, {k: u for k, u in sc.units.items() if k in metrics})
            run.save(folder / "run")
            mod.record(plan, run, folder / "run" / "run.rrd", False)
    return metrics, plan, run


def _compare(sc: Scenario, metrics: dict, golden: dict | None) -> list[MetricResult]:
    res = []
    for k, v in metrics.items():
        tol = sc.tolerance(k)
        unit = sc.units.get(k, "")
        tol_s = f"±{tol.abs_tol:g}" + (f" +{tol.rel_tol:g}×" if tol.rel_tol else "")
        if golden is None or k not in golden:
            res.append(MetricResult(k, v, None, False, tol_s, unit))
            continue
        g = golden[k]
        if v is None or g is None or isinstance(v, bool) or isinstance(g, bool):
            ok = v == g
        else:
            ok = tol.passes(float(v), float(g))
        res.append(MetricResult(k, v, g, ok, tol_s, unit))
    return res


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def print_table(results: list[ScenarioResult], stream: TextIO) -> None:
    """Scenarios of one group side by side (one column per variant), others alone."""
    groups: dict[str, list[ScenarioResult]] = {}
    for r in results:
        groups.setdefault(r.scenario.group or r.scenario.name, []).append(r)
    for gname, rs in groups.items():
        heads_desc = {r.scenario.description.split(" — ")[0] for r in rs}
        if len(heads_desc) == 1:
            stream.write(f"\n{gname}: {heads_desc.pop()}\n")
        else:
            stream.write(f"\n{gname}:\n")
            for r in rs:
                stream.write(f"  {r.scenario.variant or r.scenario.name}: {r.scenario.description}\n")
        for r in rs:
            if r.error:
                stream.write(f"  [{r.scenario.variant or r.scenario.name}] ERROR: {r.error}\n")
        rs = [r for r in rs if not r.error]
        if not rs:
            continue
        names = []
        for r in rs:
            for m in r.metrics:
                if m.name not in names:
                    names.append(m.name)
        heads = [r.scenario.variant or r.scenario.name.split(".")[-1] for r in rs]
        w0 = max(24, max(len(n) for n in names) + 2)
        line = f"  {'metric':<{w0}}" + "".join(f"{h:>26}" for h in heads) + "  unit     tolerance"
        stream.write(line + "\n")
        for n in names:
            cells = []
            unit, tol = "", ""
            for r in rs:
                found = next((x for x in r.metrics if x.name == n), None)
                if found is None:
                    cells.append(f"{'':>26}")
                    continue
                unit, tol = found.unit, found.tol
                mark = "ok" if found.ok else ("NEW" if found.golden is None else "FAIL")
                cell = f"{_fmt(found.value)} {mark}"
                if not found.ok and found.golden is not None:
                    cell = f"{_fmt(found.value)}≠{_fmt(found.golden)} FAIL"
                cells.append(f"{cell:>26}")
            stream.write(f"  {n:<{w0}}" + "".join(cells) + f"  {unit:<8} {tol}\n")
        walls = ", ".join(f"{r.scenario.variant or r.scenario.name}: {r.wall:.2f} s" for r in rs)
        stream.write(f"  (wall time {walls})\n")


def regress(patterns: list[str] | None = None, update_golden: bool = False,
            out_dir: Path | None = None, stream: TextIO | None = None,
            progress: Progress | None = None, json_path: Path | None = None,
            junit_path: Path | None = None, report_dir: Path | None = None) -> int:
    """Run the scenarios; print the table (to ``stream``, default the current stdout); return
    0 if nothing regressed, else 1. A selection that matches no scenario is a
    :class:`ParameterError` (the CLI's exit status 2). ``json_path``, ``junit_path``: also
    write the results there (:mod:`twinrig.regress_output`). ``report_dir``: also write each
    scenario's report and an index there (:mod:`twinrig.figures.regress_reports`; the folder
    is checked first)."""
    stream = stream if stream is not None else sys.stdout
    reports = None
    if report_dir is not None:
        from twinrig.figures.regress_reports import RegressReports
        reports = RegressReports(report_dir, update_golden)
    scs, errors = collect(patterns)
    if not scs and not errors:
        known = [s.name for s in collect(None)[0]]
        raise ParameterError(f"--only {' '.join(patterns or [])}: no scenario matches (names "
                             f"or globs; there are {len(known)}: {', '.join(known[:6])}"
                             f"{', ...' if len(known) > 6 else ''})")
    goldens = {rig: load_golden(rig) for rig in {s.rig for s in scs}}
    results = []
    t_all = time.perf_counter()
    for i, sc in enumerate(scs, 1):
        if progress:
            progress.update((i - 1) / len(scs), f"[{i}/{len(scs)}] {sc.name}")
        t0 = time.perf_counter()
        res = ScenarioResult(sc)
        plan = run = None
        try:
            metrics, plan, run = run_scenario(sc, out_dir)
            res.metrics = _compare(sc, metrics, goldens[sc.rig].get(sc.name))
            if update_golden:
                goldens[sc.rig][sc.name] = metrics
        except TwinrigError as e:
            res.error = f"{type(e).__name__}: {e}"
        except Exception as e:  # report, keep going: one broken scenario must not hide others
            res.error = f"{type(e).__name__}: {e}\n" + "".join(traceback.format_exc(limit=4))
        res.wall = time.perf_counter() - t0
        if progress:
            progress.line(f"[{i}/{len(scs)}] {sc.name}: "
                          f"{'ok' if res.ok or update_golden else 'REGRESSION'} ({res.wall:.2f} s)")
            progress.update(i / len(scs), f"[{i}/{len(scs)}] {sc.name}")
        results.append(res)
        if reports is not None:
            reports.add(res, plan, run, progress)
    if progress:
        progress.done()
    if update_golden:
        GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
        for rig, g in goldens.items():
            golden_path(rig).write_text(json.dumps(g, indent=2, sort_keys=True) + "\n")
        for r in results:
            if r.error is None:
                for m in r.metrics:
                    m.golden, m.ok = m.value, True
    print_table(results, stream)
    for err in errors:
        stream.write(f"\nERROR {err}\n")
    bad = [r.scenario.name for r in results if not r.ok]
    total = time.perf_counter() - t_all
    stream.write(f"\n{len(results) - len(bad)} passed, {len(bad)} failed"
                 f" — {len(results)} scenarios in {total:.1f} s"
                 + (" (golden values updated)" if update_golden else "") + "\n")
    if out_dir is not None:
        stream.write(f"plans, runs and recordings in {out_dir}\n")
    if reports is not None:
        reports.finish(stream)
    if bad:
        stream.write("regressions: " + ", ".join(bad) + "\n")
    write_outputs(results, errors, total, json_path, junit_path, update_golden, stream)
    return 1 if (bad or errors) else 0


def write_outputs(results: list[ScenarioResult], errors: list[str], wall_time: float,
                  json_path: Path | None, junit_path: Path | None, update_golden: bool,
                  stream: TextIO) -> None:
    """``--json`` / ``--junit``: the results for machines (:mod:`twinrig.regress_output`)."""
    from twinrig import regress_output

    if json_path is not None:
        regress_output.write_json(json_path, results, errors, wall_time, update_golden)
        stream.write(f"results (JSON) in {json_path}\n")
    if junit_path is not None:
        regress_output.write_junit(junit_path, results, errors, wall_time)
        stream.write(f"results (JUnit XML) in {junit_path}\n")
