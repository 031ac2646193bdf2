"""The report's HTML: one self-contained page per report (figures embedded as base64 PNGs,
the metrics with units, the provenance from plan.json and metrics.json) and the index page of
``twinrig regress --report``.

Nothing is fetched by the page (no scripts, no external style sheets or images), so it opens
from a mail attachment or an artefact store as it is. Every text is HTML-escaped.
"""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
td, th { border: 1px solid #ddd; padding: 2px 8px; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } td.num { text-align: right; font-family: monospace; }
figure { margin: 1em 0 2em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; max-width: 1000px; }
.ok { color: #176b1d; font-weight: bold; } .fail { color: #b00020; font-weight: bold; }
.note { background: #fff6d6; padding: 4px 8px; border-left: 3px solid #e0b000; }
"""


@dataclass(frozen=True)
class MetricRow:
    """One row of a metrics table.

    Attributes:
        name: the metric's name as written (nested ones dotted: ``command_demand.peak_torque``).
        value: its value (a number, bool, text or None).
        unit: its unit, "" when nothing says.
        golden, tolerance, status: the regression's comparison (None / "" outside regress).
    """

    name: str
    value: Any
    unit: str
    golden: Any = None
    tolerance: str = ""
    status: str = ""


@dataclass(frozen=True)
class EmbeddedFigure:
    """A written PNG and what the page says about it."""

    name: str
    title: str
    caption: str
    png: Path


def esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def fmt(v: Any) -> str:
    """A value for a table cell: floats to 6 significant digits, lists shortened."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    if isinstance(v, (list, tuple)):
        if len(v) <= 8 and all(isinstance(x, (int, float, str)) and not isinstance(x, bool)
                               for x in v):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return f"({len(v)} entries)"
    if isinstance(v, dict):
        return json.dumps(v, default=str)[:200]
    return str(v)


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as dotted keys (``{"a": {"b": 1}}`` → ``{"a.b": 1}``); lists kept."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def table(head: Sequence[str], rows: Iterable[Sequence[str]], numeric: Sequence[int] = ()) -> str:
    """An HTML table; cells are already escaped/marked up; ``numeric`` column indices are
    right-aligned."""
    h = "".join(f"<th>{c}</th>" for c in head)
    body = []
    for r in rows:
        body.append("<tr>" + "".join(f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>"
                                     for i, c in enumerate(r)) + "</tr>")
    return f"<table><tr>{h}</tr>" + "".join(body) + "</table>"


def metrics_table(rows: Sequence[MetricRow]) -> str:
    """The metrics (with the regression's columns when any row has a status)."""
    if not rows:
        return "<p>none</p>"
    if any(r.status for r in rows):
        cls = {"ok": "ok", "FAIL": "fail", "NEW": "fail"}
        return table(["metric", "value", "unit", "golden", "tolerance", "status"],
                     ([esc(r.name), esc(fmt(r.value)), esc(r.unit), esc(fmt(r.golden)),
                       esc(r.tolerance), f'<span class="{cls.get(r.status, "")}">{esc(r.status)}</span>']
                      for r in rows), numeric=(1, 3))
    return table(["metric", "value", "unit"],
                 ([esc(r.name), esc(fmt(r.value)), esc(r.unit)] for r in rows), numeric=(1,))


def key_value_table(items: Mapping[str, Any]) -> str:
    return table(["key", "value"], ([esc(k), esc(fmt(v))] for k, v in items.items()))


def figure_html(f: EmbeddedFigure) -> str:
    """A figure with its PNG embedded (base64) and its caption."""
    data = base64.b64encode(f.png.read_bytes()).decode("ascii")
    return (f'<figure id="{esc(f.name)}"><h3>{esc(f.title)}</h3>'
            f'<img src="data:image/png;base64,{data}" alt="{esc(f.title)}" '
            f'data-name="{esc(f.name)}">'
            f"<figcaption>{esc(f.caption)} (<code>{esc(f.png.name)}</code>)</figcaption></figure>")


def page(title: str, sections: Sequence[tuple[str, str]], notes: Sequence[str] = (),
         figures: Sequence[EmbeddedFigure] = ()) -> str:
    """The whole page: title, notes, sections (heading, HTML), then the figures."""
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
             f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{esc(title)}</h1>"]
    parts += [f'<p class="note">{esc(n)}</p>' for n in notes]
    if figures:
        parts.append("<p>Figures: " + ", ".join(f'<a href="#{esc(f.name)}">{esc(f.title)}</a>'
                                                for f in figures) + "</p>")
    for head, body in sections:
        parts.append(f"<h2>{esc(head)}</h2>{body}")
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [figure_html(f) for f in figures]
    parts.append("</body></html>\n")
    return "\n".join(parts)


@dataclass(frozen=True)
class IndexRow:
    """One scenario on the index page."""

    name: str
    description: str
    ok: bool
    status: str
    link: str | None
    wall: float
    error: str | None = None


def index_page(title: str, rows: Sequence[IndexRow], summary: str,
               figures: Sequence[EmbeddedFigure] = ()) -> str:
    """The index of a regression's reports: each scenario, its pass/fail and its page, then
    the figures that compare scenarios of one group (embedded)."""
    body = table(
        ["scenario", "result", "what", "wall time (s)", "report"],
        ([esc(r.name),
          f'<span class="{"ok" if r.ok else "fail"}">{esc(r.status)}</span>'
          + (f"<br><small>{esc(r.error.splitlines()[0])}</small>" if r.error else ""),
          esc(r.description), f"{r.wall:.2f}",
          f'<a href="{esc(r.link)}">report</a>' if r.link else "—"] for r in rows),
        numeric=(3,))
    return page(title, [("Scenarios", f"<p>{esc(summary)}</p>" + body)], figures=figures)
