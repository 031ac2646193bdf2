"""A study's figures (PNG, matplotlib's Agg backend) and its Rerun recording.

Per metric, one figure: the numeric axes of a grid decide its kind — one numeric axis: lines
against it, one line per combination of the other (choice) axes; two: heat maps, one panel
per combination of the others; a random study: the metric against each numeric axis as
scatter plots. Points whose status is not ``ok`` are left out (gaps), and said so in the title.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twinrig.study.points import STATUS
from twinrig.study.spec import Axis, Study

RECORDING = "study.rrd"


def _combos(study: Study, choice_axes: Sequence[Axis]) -> list[dict[str, Any]]:
    return [dict(zip((a.name for a in choice_axes), c))
            for c in itertools.product(*(a.grid() for a in choice_axes))]


def _title(study: Study, metric: str, n_bad: int, n_none: int) -> str:
    unit = study.rig.metrics.get(metric, "")
    t = f"{study.name}: {metric}" + (f", {unit}" if unit else "")
    if n_bad:
        t += f"  ({n_bad} points not ok)"
    if n_none:
        t += f"\nblank: {n_none} points have no value (e.g. never settled within the run)"
    return t


def _value(r: Mapping[str, Any], metric: str) -> float:
    v = r.get(metric)
    if r.get(STATUS) != "ok" or v is None or isinstance(v, bool):
        return math.nan
    return float(v)


def _combo_label(combo: Mapping[str, Any]) -> str:
    return ", ".join(f"{k.split('.')[-1]}={v}" for k, v in combo.items()) or "all"


def write_figures(study: Study, rows: Mapping[int, Mapping[str, Any]], folder: str | Path
                  ) -> list[Path]:
    """One PNG per metric into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    out = []
    numeric = [a for a in study.axes if a.numeric]
    choice = [a for a in study.axes if not a.numeric]
    rs = [rows[i] for i in sorted(rows)]
    for metric in study.metrics:
        n_bad = sum(1 for r in rs if r.get(STATUS) != "ok")
        n_none = sum(1 for r in rs if r.get(STATUS) == "ok" and not math.isfinite(_value(r, metric)))
        if study.sampling == "random" or len(numeric) not in (1, 2):
            fig = _scatter(plt, study, rs, metric, numeric or list(study.axes))
        elif len(numeric) == 1:
            fig = _lines(plt, study, rs, metric, numeric[0], choice)
        else:
            fig = _heatmaps(plt, study, rs, metric, numeric[0], numeric[1], choice)
        fig.suptitle(_title(study, metric, n_bad, n_none), fontsize=10)
        p = folder / f"{metric}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out


def _lines(plt: Any, study: Study, rs: list[Mapping[str, Any]], metric: str, x: Axis,
           choice: Sequence[Axis]) -> Any:
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    for combo in _combos(study, choice):
        sel = [r for r in rs if all(r.get(k) == v for k, v in combo.items())]
        sel.sort(key=lambda r: r[x.name])
        ax.plot([r[x.name] for r in sel], [_value(r, metric) for r in sel], marker=".",
                label=_combo_label(combo))
    if x.scale == "log":
        ax.set_xscale("log")
    vals = np.array([_value(r, metric) for r in rs])
    if np.any(vals[np.isfinite(vals)] > 0) and _spans_decades(vals):
        ax.set_yscale("log")
    ax.set_xlabel(x.label)
    ax.set_ylabel(_metric_label(study, metric))
    ax.grid(True, which="both", alpha=0.3)
    if choice:
        ax.legend(fontsize=8)
    return fig


def _spans_decades(vals: np.ndarray) -> bool:
    v = vals[np.isfinite(vals) & (vals > 0)]
    return v.size > 1 and float(v.max() / v.min()) > 100.0


def _heatmaps(plt: Any, study: Study, rs: list[Mapping[str, Any]], metric: str, x: Axis,
              y: Axis, choice: Sequence[Axis]) -> Any:
    combos = _combos(study, choice)
    fig, axes = plt.subplots(1, len(combos), figsize=(4.6 * len(combos) + 0.8, 4.0),
                             layout="constrained", squeeze=False)
    xs, ys = list(x.grid()), list(y.grid())
    grids = []
    for combo in combos:
        g = np.full((len(ys), len(xs)), math.nan)
        for r in rs:
            if all(r.get(k) == v for k, v in combo.items()):
                g[ys.index(r[y.name]), xs.index(r[x.name])] = _value(r, metric)
        grids.append(g)
    allv = np.concatenate([g.ravel() for g in grids])
    fin = allv[np.isfinite(allv)]
    use_log = fin.size > 0 and bool(np.all(fin > 0)) and _spans_decades(fin)
    norm = None
    if fin.size:
        import matplotlib.colors as mcolors

        norm = (mcolors.LogNorm(fin.min(), fin.max()) if use_log
                else mcolors.Normalize(fin.min(), fin.max()))
    for ax, combo, g in zip(axes[0], combos, grids):
        im = ax.pcolormesh(_edges(xs, x.scale), _edges(ys, y.scale), g, norm=norm,
                           cmap="viridis", shading="flat")
        if x.scale == "log":
            ax.set_xscale("log")
        if y.scale == "log":
            ax.set_yscale("log")
        ax.set_xlabel(x.label)
        ax.set_ylabel(y.label)
        if choice:
            ax.set_title(_combo_label(combo), fontsize=9)
    fig.colorbar(im, ax=list(axes[0]), label=_metric_label(study, metric))
    return fig


def _edges(v: Sequence[float], scale: str) -> np.ndarray:
    a = np.asarray(v, float)
    if a.size == 1:
        return np.array([a[0] * 0.9, a[0] * 1.1]) if a[0] else np.array([-0.5, 0.5])
    if scale == "log":
        la = np.log(a)
        mid = (la[1:] + la[:-1]) / 2
        return np.exp(np.concatenate([[2 * la[0] - mid[0]], mid, [2 * la[-1] - mid[-1]]]))
    mid = (a[1:] + a[:-1]) / 2
    return np.concatenate([[2 * a[0] - mid[0]], mid, [2 * a[-1] - mid[-1]]])


def _scatter(plt: Any, study: Study, rs: list[Mapping[str, Any]], metric: str,
             axes_: Sequence[Axis]) -> Any:
    fig, axs = plt.subplots(1, len(axes_), figsize=(4.2 * len(axes_) + 0.6, 3.8),
                            layout="constrained", squeeze=False)
    y = np.array([_value(r, metric) for r in rs])
    for ax, a in zip(axs[0], axes_):
        x = [r[a.name] for r in rs]
        if a.numeric:
            ax.scatter(np.asarray(x, float), y, s=6)
        else:
            labels = [str(v) for v in a.grid()]
            ax.scatter([labels.index(str(v)) for v in x], y, s=6)
            ax.set_xticks(range(len(labels)), labels)
        if a.scale == "log":
            ax.set_xscale("log")
        if _spans_decades(y):
            ax.set_yscale("log")
        ax.set_xlabel(a.label)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
    return fig


def write_recording(study: Study, rows: Mapping[int, Mapping[str, Any]], folder: str | Path
                    ) -> Path:
    """``study.rrd``: every metric against the point index (timeline ``point``), one entity
    per metric, and each point's axis values under ``axes/``; for one numeric grid axis, the
    metric against that axis's value as a line strip per combination of the other axes."""
    import rerun as rr

    folder = Path(folder)
    path = folder / RECORDING
    from sim.recording import open_recording

    rec = open_recording("twinrig_study", path)
    idx = sorted(rows)
    pts = np.asarray(idx, dtype=np.int64)
    for metric in study.metrics:
        v = np.array([_value(rows[i], metric) for i in idx])
        rr.send_columns(f"metrics/{metric}", indexes=[rr.TimeColumn("point", sequence=pts)],
                        columns=rr.Scalars.columns(scalars=v), recording=rec)
    for a in study.axes:
        if a.numeric:
            v = np.array([float(rows[i][a.name]) for i in idx])
            rr.send_columns(f"axes/{a.name}", indexes=[rr.TimeColumn("point", sequence=pts)],
                            columns=rr.Scalars.columns(scalars=v), recording=rec)
    numeric = [a for a in study.axes if a.numeric]
    choice = [a for a in study.axes if not a.numeric]
    if study.sampling == "grid" and len(numeric) == 1:
        x = numeric[0]
        for metric in study.metrics:
            for combo in _combos(study, choice):
                sel = sorted((rows[i] for i in idx
                              if all(rows[i].get(k) == val for k, val in combo.items())),
                             key=lambda r: r[x.name])
                xy = np.array([[math.log10(r[x.name]) if x.scale == "log" else r[x.name],
                                _value(r, metric)] for r in sel])
                xy = xy[np.isfinite(xy).all(axis=1)]
                if xy.size:
                    rr.log(f"curves/{metric}/{_combo_label(combo)}", rr.LineStrips2D([xy]),
                           recording=rec, static=True)
    rec.flush()
    return path


def _metric_label(study: Study, metric: str) -> str:
    """``metric, unit`` (just ``metric`` for a dimensionless one)."""
    unit = study.rig.metrics.get(metric, "")
    return f"{metric}, {unit}" if unit else metric
