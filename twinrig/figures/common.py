"""What every rig's report figures share: the figure record, drawing helpers, saving.

Figures are :class:`matplotlib.figure.Figure` objects made directly (no ``pyplot``, so no
display, no global state and no backend to choose: saving renders with Agg). Every figure
of a report is a :class:`RigFigure` (its file stem, title, caption and the figure itself),
so tests can inspect the axes: labels, the limit lines (:func:`limit_lines`, dashed, ``gid``
``"limit"``) and the plotted data.

Plotted series are thinned to at most :data:`MAX_POINTS` samples per line by
:func:`thin_index`, which keeps each bucket's minimum and maximum (so peaks and spikes stay
visible): every plotted point is one of the series' own samples, at its own time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

#: Most points drawn per line (min and max of each of MAX_POINTS / 2 buckets).
MAX_POINTS = 3000
#: Resolution of the written PNGs, dots per inch.
DPI = 90
#: Lengths on loci and contour errors are drawn in mm: value in m times this.
MM = 1e3

#: Line colours: planned / reference, measured, a second measured signal, a model.
C_PLAN, C_MEAS, C_ALT, C_MODEL, C_LIMIT = "tab:blue", "tab:red", "tab:green", "tab:purple", "0.25"
C_A, C_B = "tab:blue", "tab:orange"


@dataclass(frozen=True)
class RigFigure:
    """One figure of a report.

    Attributes:
        name: file stem of its PNG (``belt_velocity``), unique within a report.
        title: one line (the figure's suptitle and the HTML heading).
        caption: what it shows and how it was computed (the HTML caption).
        figure: the matplotlib figure (closed by nobody: it is garbage once dropped).
    """

    name: str
    title: str
    caption: str
    figure: Figure


def new_figure(nrows: int, ncols: int, title: str, width: float = 11.0,
               row_height: float = 2.6, sharex: bool = False,
               hspace: float = 0.45, wspace: float | None = None,
               top: float = 0.8) -> tuple[Figure, np.ndarray]:
    """A figure of ``nrows`` × ``ncols`` axes (a 2-D array of Axes) with ``title``; ``top``
    is the room above the first row, inches (the title and the first row's axes titles).

    The margins are fixed (no layout engine: constrained layout cost a third of the drawing
    time, which ``regress --report`` pays for every scenario)."""
    height = max(3.0, row_height * nrows + 0.9)
    fig = Figure(figsize=(width, height), dpi=DPI)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)
    fig.subplots_adjust(left=0.75 / width, right=1 - 0.25 / width, top=1 - top / height,
                        bottom=0.5 / height, hspace=hspace,
                        wspace=wspace if wspace is not None else 0.32 + 0.04 * ncols)
    fig.suptitle(title, fontsize=12)
    return fig, axes


def thin_index(y: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices (sorted, unique) of at most ``max_points`` samples of ``y`` (N,): the first and
    last sample and each bucket's minimum and maximum; all of them when N ≤ max_points."""
    y = np.asarray(y, float)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    buckets = max(1, (max_points - 2) // 2)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    yy = np.where(np.isfinite(y), y, 0.0)
    idx = [0, n - 1]
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi <= lo:
            continue
        seg = yy[lo:hi]
        idx.append(lo + int(np.argmin(seg)))
        idx.append(lo + int(np.argmax(seg)))
    return np.unique(np.asarray(idx))


def plot(ax: Axes, x: np.ndarray, y: np.ndarray, label: str, color: str, *,
         style: str = "-", width: float = 1.2, thin: bool = True) -> Line2D:
    """Draw ``y`` against ``x`` (both (N,)), thinned by :func:`thin_index` of ``y``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    k = thin_index(y) if thin else np.arange(y.size)
    (line,) = ax.plot(x[k], y[k], style, color=color, lw=width, label=label)
    return line


def plot_xy(ax: Axes, x: np.ndarray, y: np.ndarray, label: str, color: str, *,
            style: str = "-", width: float = 1.2, step: int | None = None) -> Line2D:
    """A path ``(x, y)`` (both (N,)): every ``step``-th point (and the last) so that at most
    :data:`MAX_POINTS` are drawn."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    s = step or max(1, int(np.ceil(x.size / MAX_POINTS)))
    k = np.unique(np.concatenate([np.arange(0, x.size, s), [x.size - 1]])).astype(int) \
        if x.size else np.zeros(0, int)
    (line,) = ax.plot(x[k], y[k], style, color=color, lw=width, label=label)
    return line


def limit_lines(ax: Axes, value: float, label: str, symmetric: bool = True,
                color: str = C_LIMIT, sign: float = 0.0) -> list[Line2D]:
    """Dashed horizontal line(s) at ``value`` and ``-value`` (``gid`` ``"limit"``, the first
    labelled for the legend): both when ``symmetric``, unless ``sign`` (> 0 or < 0) says the
    motion only approaches one of them (then only that one: a one-way move's velocity)."""
    if sign > 0 or not symmetric:
        values = [value]
    elif sign < 0:
        values = [-value]
    else:
        values = [value, -value]
    return [ax.axhline(v, ls="--", lw=1.0, color=color, label=label if i == 0 else "_limit",
                       gid="limit") for i, v in enumerate(values)]


def range_lines(ax: Axes, lo: float, hi: float, label: str) -> list[Line2D]:
    """Dashed lines at both ends of a range [lo, hi] (``gid`` ``"limit"``)."""
    return [ax.axhline(lo, ls="--", lw=1.0, color=C_LIMIT, label=label, gid="limit"),
            ax.axhline(hi, ls="--", lw=1.0, color=C_LIMIT, gid="limit")]


def near_limits(q: np.ndarray, lo: float, hi: float) -> bool:
    """Whether the motion ``q`` (N,) comes within half its own span of ``lo`` or ``hi`` (then
    the range is drawn; otherwise it would only shrink the motion to a line)."""
    span = max(float(np.ptp(q)), 1e-9)
    return min(float(q.min()) - lo, hi - float(q.max())) < 0.5 * span


def min_span(ax: Axes, span: float) -> None:
    """Widen the y axis to at least ``span`` (a robot that holds still shows a flat line, not
    its 1e-16 rounding noise magnified to full height)."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def mark_time(ax: Axes, t: float, label: str) -> Line2D:
    """A dotted vertical line at time ``t`` s (e.g. where the plan ends)."""
    return ax.axvline(t, ls=":", lw=1.0, color="0.45", label=label, gid="mark")


def finish(ax: Axes, xlabel: str, ylabel: str, title: str | None = None,
           legend: bool = True,
           legend_loc: Literal["upper right", "upper left", "lower left", "lower right"]
           = "upper right") -> None:
    """Labels (with units), a light grid and a legend of the labelled artists (at a fixed
    place: matplotlib's "best" searches every plotted point and costs more than the plot)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    if legend and any(not h.get_label().startswith("_")
                      for h in ax.get_lines() + ax.collections):
        ax.legend(fontsize=7, loc=legend_loc)


def extend(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` (M,) cut or held at its last value to ``n`` samples."""
    x = np.asarray(x, float)
    if x.size >= n:
        return x[:n]
    return np.concatenate([x, np.full(n - x.size, x[-1] if x.size else np.nan)])


def arc_length(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cumulative length along the polyline ``(x, y)`` (both (N,)), (N,), in their unit."""
    d = np.hypot(np.diff(x), np.diff(y))
    return np.concatenate([[0.0], np.cumsum(d)])


def save(fig: RigFigure, folder: Path) -> Path:
    """Write ``fig`` as ``folder/<name>.png``; returns the path."""
    path = folder / f"{fig.name}.png"
    # zlib level 1: a third of the time of the default, files ~1.3× larger
    fig.figure.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 1})
    return path


def joint_time_figures(prefix: str, title: str, t: np.ndarray,
                       planned: dict[str, np.ndarray], measured: dict[str, np.ndarray] | None,
                       units: Sequence[str], ts: float) -> RigFigure:
    """A generic figure: each joint's commanded and measured position against time (one row
    per joint) — for a rig without figures of its own."""
    names = list(planned)
    fig, axes = new_figure(len(names), 1, title, sharex=True)
    for ax, name, unit in zip(axes[:, 0], names, units):
        q = planned[name]
        plot(ax, ts * np.arange(q.size), q, "command", C_PLAN)
        if measured is not None and name in measured:
            plot(ax, t, measured[name], "measured", C_MEAS, style="--")
        finish(ax, "t (s)", f"{name} ({unit})")
    return RigFigure(f"{prefix}_joints", title, "Each commanded joint's position against "
                     "time: the plan's command and, for a run, the measured position.", fig)
