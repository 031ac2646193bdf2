"""What the CLI prints: metric lists with units, notes, and progress (to stderr, so stdout stays
data).

:class:`Progress` is the one progress display of every long command (planning in ``plan`` and
``compare``, simulating in ``sim``, the scenarios of ``regress``, a lab ``run``): on a terminal
a tqdm bar that redraws in place; anywhere else (a CI log, a pipe, a file) plain lines, each
ended by a newline and never a carriage return, at most one per 10 % of the work (or per
:attr:`Progress.interval` seconds for a stage that cannot say how far it is).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Mapping, TextIO

from planners.api import ProgressReport

#: Shown for a metric whose unit the code that computed it did not declare.
UNKNOWN_UNIT = ""


def format_value(v: Any) -> str:
    """A metric value as the console shows it: floats to 6 significant digits."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if v is None:
        return "—"
    return str(v)


def metric_lines(metrics: Mapping[str, Any], units: Mapping[str, str] | None = None,
                 indent: str = "  ") -> list[str]:
    """One line per scalar metric, ``name  value unit`` (``-``: dimensionless); nested dicts
    and lists stay in metrics.json."""
    units = units or {}
    out = []
    for k, v in metrics.items():
        if isinstance(v, (dict, list, tuple)):
            continue
        unit = units.get(k, UNKNOWN_UNIT)
        line = f"{indent}{k:<26} {format_value(v):>12}"
        if unit and v is not None:
            line += f" {unit}"
        out.append(line.rstrip())
    return out


def print_metrics(metrics: Mapping[str, Any], stream: TextIO | None = None, indent: str = "  ",
                  units: Mapping[str, str] | None = None) -> None:
    """:func:`metric_lines` on ``stream`` (default stdout)."""
    out = stream if stream is not None else sys.stdout
    for line in metric_lines(metrics, units, indent):
        out.write(line + "\n")


def print_notes(notes: list[str], stream: TextIO | None = None) -> None:
    """Each note as ``note: ...`` on ``stream`` (default stdout, beside the metrics)."""
    out = stream if stream is not None else sys.stdout
    for n in notes:
        out.write(f"note: {n}\n")


# ---------------------------------------------------------------------------- progress
_ACTIVE: list["Progress"] = []


def line_open() -> bool:
    """Whether a progress bar is still drawn (no newline after it yet) on stderr."""
    return any(p.bar_open for p in _ACTIVE)


def end_line() -> None:
    """Finish every open progress display (its last state stays on screen)."""
    for p in list(_ACTIVE):
        p.close()


def _is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """A progress display on stderr: call it with a fraction in [0, 1] (the simulator's and
    the hardware runner's callbacks) or a planner's :class:`ProgressReport`; :meth:`line`
    prints a line that always shows; :meth:`done` (or :meth:`close`) ends it.

    Args:
        label: what is in progress (``"simulating"``).
        stream: where to write (default: the current ``sys.stderr``).
        tty: draw a bar (True) or print plain lines (False); default: whether ``stream`` is a
            terminal.
        step: plain lines: one per this fraction of the work (default 0.1), and at most one
            per ``gap`` s (default 1; the first and the 100 % line always show).
        interval: plain lines: a report without a fraction (or a fraction that falls back, as
            a backtracking search's does) is printed at most once per this many s (default 5).
        plain_updates: plain lines: print the updates at all (False: only :meth:`line`, for
            work that prints a line per item of its own, as ``regress`` does).
    """

    def __init__(self, label: str, stream: TextIO | None = None, tty: bool | None = None,
                 step: float = 0.1, interval: float = 5.0, plain_updates: bool = True,
                 gap: float = 1.0) -> None:
        self.label = label
        self.gap = gap
        self.plain_updates = plain_updates
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _is_tty(self.stream) if tty is None else tty
        self.step, self.interval = step, interval
        self._bar: Any = None
        self._printed_bucket = -1
        self._last_line = -math.inf
        self._last_text = ""
        self._last_draw = -math.inf
        self._closed = False
        _ACTIVE.append(self)

    @property
    def bar_open(self) -> bool:
        return self._bar is not None

    # ------------------------------------------------------------------ input
    def __call__(self, x: float | ProgressReport) -> None:
        if isinstance(x, ProgressReport):
            self.update(x.fraction, x.message)
        else:
            self.update(float(x))

    def update(self, fraction: float | None, message: str = "") -> None:
        """Report ``fraction`` (None: unknown) of the work done, with an optional message."""
        if self._closed:
            return
        if fraction is not None:
            fraction = min(1.0, max(0.0, fraction)) if math.isfinite(fraction) else None
        if self.tty:
            self._draw(fraction, message)
        elif self.plain_updates:
            self._plain(fraction, message)

    def line(self, text: str) -> None:
        """A line that is always printed (above the bar on a terminal)."""
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def done(self, message: str = "") -> None:
        """The work is complete: show 100 % (with ``message``) and end the display."""
        if self._closed:
            return
        if self.tty:
            self._draw(1.0, message)
        elif self.plain_updates and (self._printed_bucket < self._bucket(1.0)
                                     or (message and message != self._last_text)):
            self._emit(1.0, message)
        self.close()

    def close(self) -> None:
        """End the display where it stands (a failed or interrupted piece of work)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self._closed = True
        if self in _ACTIVE:
            _ACTIVE.remove(self)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ output
    def _draw(self, fraction: float | None, message: str) -> None:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=100, desc=f"  {self.label}", file=self.stream, leave=True,
                             dynamic_ncols=True, mininterval=0.1,
                             bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}<{remaining}"
                                        "{postfix}")
        if fraction is not None:
            self._bar.n = round(100 * fraction, 1)
        if message:
            self._bar.set_postfix_str(message, refresh=False)
        now = time.monotonic()
        if now - self._last_draw >= 0.1 or fraction == 1.0:   # at most 10 redraws a second
            self._bar.refresh()
            self._last_draw = now

    def _bucket(self, fraction: float) -> int:
        return int(fraction / self.step + 1e-9)

    def _plain(self, fraction: float | None, message: str) -> None:
        now = time.monotonic()
        if fraction is not None and self._bucket(fraction) > self._printed_bucket and \
                (self._printed_bucket < 0 or now - self._last_line >= self.gap):
            self._emit(fraction, message)
        elif message and message != self._last_text and now - self._last_line >= self.interval:
            self._emit(fraction, message)

    def _emit(self, fraction: float | None, message: str) -> None:
        pct = "" if fraction is None else f" {int(100 * fraction + 1e-9):3d} %"
        text = f"  {self.label}{pct}" + (f"  {message}" if message else "")
        self.stream.write(text + "\n")
        self.stream.flush()
        if fraction is not None:
            self._printed_bucket = max(self._printed_bucket, self._bucket(fraction))
        self._last_line = time.monotonic()
        self._last_text = message


_PLANNING: list[Progress] = []


def planning_progress(report: ProgressReport) -> None:
    """A planner's progress callback for the CLI: one :class:`Progress` ("planning") per
    planning run, ended by :func:`end_line` when planning is over."""
    if not _PLANNING or _PLANNING[0] not in _ACTIVE:
        _PLANNING[:] = [Progress("planning")]
    _PLANNING[0](report)


def progress_line(text: str) -> None:
    """A one-line status report (the old overwrite-the-line printer, kept for callers written
    against it): shown by the current planning :class:`Progress` — as the bar's message on a
    terminal, a throttled plain line elsewhere; ended by :func:`end_line`."""
    planning_progress(ProgressReport(None, text.strip()))
