"""What the CLI prints: metric lists and progress lines (to stderr, so stdout stays data)."""

from __future__ import annotations

import sys
from typing import Any, Mapping, TextIO


def print_metrics(metrics: Mapping[str, Any], stream: TextIO | None = None, indent: str = "  ") -> None:
    """One line per scalar metric (nested dicts and lists stay in metrics.json)."""
    out = stream if stream is not None else sys.stdout
    for k, v in metrics.items():
        if isinstance(v, float):
            out.write(f"{indent}{k:<26} {v:.6g}\n")
        elif not isinstance(v, (dict, list, tuple)):
            out.write(f"{indent}{k:<26} {v}\n")


_LINE_OPEN = False


def line_open() -> bool:
    """Whether a progress line is still open (no newline after it yet) on stderr."""
    return _LINE_OPEN


def progress_line(text: str) -> None:
    """Overwrite the current stderr line with ``text`` (a progress report)."""
    global _LINE_OPEN
    print(f"\r{text}", end="", file=sys.stderr, flush=True)
    _LINE_OPEN = True


def end_line() -> None:
    global _LINE_OPEN
    if _LINE_OPEN:
        print(file=sys.stderr, flush=True)
    _LINE_OPEN = False


class Progress:
    """``progress(fraction)`` callback printing ``label  NN %`` in 10 % steps on stderr."""

    def __init__(self, label: str) -> None:
        self.label = label
        self._last = -1

    def __call__(self, frac: float) -> None:
        pct = min(100, int(frac * 100) // 10 * 10)
        if pct != self._last:
            self._last = pct
            progress_line(f"  {self.label} {pct:3d} %")

    def done(self) -> None:
        progress_line(f"  {self.label} 100 %")
        end_line()
