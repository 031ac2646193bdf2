"""``twinrig regress --json FILE --junit FILE``: the regression's results for machines.

- :func:`results_document`: one JSON-ready dict — every scenario with its status, wall time,
  error (if any) and every metric with its value, golden value, unit, tolerance (absolute and
  relative, and as printed) and whether it passed; the totals; the software versions
  (:func:`models.provenance.software_versions`).
- :func:`junit_tree`: JUnit XML as CI systems read it (GitLab, Jenkins, GitHub test
  reporters): one ``<testsuite>`` per rig, one ``<testcase>`` per scenario (``classname`` its
  rig, ``name`` the rest of its name, ``time`` its wall time); a scenario whose metrics left
  their tolerance has one ``<failure>`` naming each such metric with value, golden value, unit
  and tolerance; a scenario whose planner or simulation raised has an ``<error>``; a rig
  module that could not list its scenarios is a testcase with an ``<error>`` of its own.

Both files are written whole to a temporary name and renamed, so a reader (a CI step after a
killed run) never sees half a file.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from models.provenance import software_versions

if TYPE_CHECKING:
    from twinrig.regress import MetricResult, ScenarioResult


def _number(v: Any) -> Any:
    """A metric value for JSON: finite floats as they are, NaN/inf as strings, others as-is."""
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def metric_status(m: "MetricResult") -> str:
    """``ok``, ``fail`` (outside its tolerance) or ``new`` (no golden value: a failure too)."""
    if m.ok:
        return "ok"
    return "new" if m.golden is None else "fail"


def results_document(results: Sequence["ScenarioResult"], errors: Sequence[str],
                     wall_time: float, update_golden: bool = False) -> dict[str, Any]:
    """The JSON document of :mod:`twinrig.regress`'s results (see the module docstring)."""
    scenarios = []
    for r in results:
        sc = r.scenario
        metrics = []
        for m in r.metrics:
            tol = sc.tolerance(m.name)
            metrics.append({"name": m.name, "value": _number(m.value),
                            "golden": _number(m.golden), "unit": m.unit,
                            "abs_tol": tol.abs_tol, "rel_tol": tol.rel_tol,
                            "tolerance": m.tol, "status": metric_status(m)})
        scenarios.append({"name": sc.name, "rig": sc.rig, "description": sc.description,
                          "status": "error" if r.error else ("pass" if r.ok else "fail"),
                          "wall_time_s": round(r.wall, 6), "error": r.error,
                          "metrics": metrics})
    failed = [s["name"] for s in scenarios if s["status"] != "pass"]
    return {
        "format": "twinrig regress results",
        "format_version": 1,
        "passed": len(scenarios) - len(failed),
        "failed": len(failed),
        "regressions": failed,
        "rig_errors": list(errors),
        "exit_status": 1 if (failed or errors) else 0,
        "golden_updated": update_golden,
        "wall_time_s": round(wall_time, 6),
        "rule": "a metric passes when |value - golden| <= abs_tol + rel_tol * |golden|",
        "versions": software_versions(),
        "scenarios": scenarios,
    }


def _unit(m: "MetricResult") -> str:
    """`` unit`` to append to a number (nothing for a dimensionless ``-`` or unknown unit)."""
    return f" {m.unit}" if m.unit and m.unit != "-" else ""


def _failure_text(m: "MetricResult") -> str:
    unit = _unit(m)
    if m.golden is None:
        return f"{m.name} = {m.value!r}{unit}: no golden value (tolerance {m.tol})"
    return (f"{m.name} = {m.value!r}{unit}, golden {m.golden!r}{unit}, tolerance {m.tol}"
            f"{unit}")


def junit_tree(results: Sequence["ScenarioResult"], errors: Sequence[str],
               wall_time: float) -> ET.ElementTree:
    """The JUnit XML of the results (see the module docstring)."""
    root = ET.Element("testsuites", name="twinrig regress", time=f"{wall_time:.3f}")
    by_rig: dict[str, list[ScenarioResult]] = {}
    for r in results:
        by_rig.setdefault(r.scenario.rig, []).append(r)
    n_tests = n_fail = n_err = 0
    for rig, rs in by_rig.items():
        suite = ET.SubElement(root, "testsuite", name=f"twinrig.{rig}")
        fails = errs = 0
        for r in rs:
            sc = r.scenario
            case = ET.SubElement(suite, "testcase", classname=sc.rig,
                                 name=sc.name.removeprefix(f"{sc.rig}."), time=f"{r.wall:.3f}")
            if r.error:
                errs += 1
                first = r.error.splitlines()[0]
                e = ET.SubElement(case, "error", message=first,
                                  type=first.split(":", 1)[0] or "Error")
                e.text = r.error
                continue
            bad = [m for m in r.metrics if not m.ok]
            if bad:
                fails += 1
                f = ET.SubElement(case, "failure", type="regression",
                                  message="; ".join(_failure_text(m) for m in bad))
                f.text = "\n".join(_failure_text(m) for m in bad)
            out = ET.SubElement(case, "system-out")
            out.text = "\n".join(
                f"{m.name} = {m.value!r}{_unit(m)} (golden {m.golden!r}, tolerance {m.tol}): "
                f"{metric_status(m)}" for m in r.metrics)
        suite.set("tests", str(len(rs)))
        suite.set("failures", str(fails))
        suite.set("errors", str(errs))
        suite.set("time", f"{sum(r.wall for r in rs):.3f}")
        n_tests, n_fail, n_err = n_tests + len(rs), n_fail + fails, n_err + errs
    if errors:
        suite = ET.SubElement(root, "testsuite", name="twinrig.rigs", tests=str(len(errors)),
                              failures="0", errors=str(len(errors)), time="0")
        for i, text in enumerate(errors):
            case = ET.SubElement(suite, "testcase", classname="rigs", name=f"load_{i}", time="0")
            ET.SubElement(case, "error", message=text, type="RigError").text = text
        n_tests, n_err = n_tests + len(errors), n_err + len(errors)
    root.set("tests", str(n_tests))
    root.set("failures", str(n_fail))
    root.set("errors", str(n_err))
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_json(path: str | Path, results: Sequence["ScenarioResult"], errors: Sequence[str],
               wall_time: float, update_golden: bool = False) -> Path:
    """Write :func:`results_document` to ``path``."""
    doc = results_document(results, errors, wall_time, update_golden)
    p = Path(path)
    _write_atomically(p, (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())
    return p


def write_junit(path: str | Path, results: Sequence["ScenarioResult"], errors: Sequence[str],
                wall_time: float) -> Path:
    """Write :func:`junit_tree` to ``path`` (UTF-8, with an XML declaration)."""
    import io

    buf = io.BytesIO()
    junit_tree(results, errors, wall_time).write(buf, encoding="utf-8", xml_declaration=True)
    p = Path(path)
    _write_atomically(p, buf.getvalue() + b"\n")
    return p
