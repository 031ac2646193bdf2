"""The crash-safe run log: JSON lines written as the run goes.

One JSON object per line:

- ``{"type": "header", "role": "adapter"|"emulator", "rig": ..., "joints": [...],
  "channels": [...], "period": s, "session": id, ...}`` first;
- ``{"type": "sample", "k": index, "cmd": [...] | null, "meas": [...], "valid": [0/1, ...],
  "state": "RUNNING"}`` per measured sample (commanded and measured);
- ``{"type": "event", "what": "start"|"stop"|"end"|..., ...}`` for lifecycle events and
  stops, with the reason.

Every write is flushed to the OS at once, so a kill of the writing process loses nothing
already written; ``os.fsync`` runs at most every ``fsync_interval`` s (and at close), which
bounds what a machine crash can lose. :func:`read_log` reads a log up to its last complete
line: a line cut by a crash is dropped and reported (``truncated``).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import FileFormatError


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


class RunLogWriter:
    """Append-only JSON-lines log; see the module docstring.

    Args:
        path: the log file (truncated if it exists). header: fields of the header line.
        fsync_interval: least time between fsyncs, s.
    """

    def __init__(self, path: str | Path, header: dict[str, Any], fsync_interval: float = 0.25) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", encoding="utf-8")
        self._fsync_interval = fsync_interval
        self._last_sync = 0.0
        self.samples = 0
        self._write([{"type": "header", **header}])

    def _write(self, objs: list[dict[str, Any]]) -> None:
        if self._f.closed:
            return
        self._f.write("".join(json.dumps(o, allow_nan=False) + "\n" for o in objs))
        self._f.flush()
        now = time.monotonic()
        if now - self._last_sync >= self._fsync_interval:
            os.fsync(self._f.fileno())
            self._last_sync = now

    def samples_batch(self, first: int, cmd: np.ndarray | None, meas: np.ndarray,
                      valid: np.ndarray, state: str = "") -> None:
        """Log samples ``first ..`` (one line each): commands (m, n_joints) or None,
        measurements (m, n_channels), validity (m, n_channels)."""
        rows = []
        for i in range(meas.shape[0]):
            rows.append({"type": "sample", "k": first + i,
                         "cmd": None if cmd is None or np.all(np.isnan(cmd[i])) else [_num(x) for x in cmd[i]],
                         "meas": [_num(x) if ok else None for x, ok in zip(meas[i], valid[i])],
                         "valid": [int(bool(v)) for v in valid[i]], "state": state})
        self.samples += len(rows)
        self._write(rows)

    def event(self, what: str, **fields: Any) -> None:
        self._write([{"type": "event", "what": what, "wall": time.time(), **fields}])

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()

    def __enter__(self) -> "RunLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class RunLog:
    """A run log as read back.

    Attributes:
        header: the header line's fields.
        k: (M,) sample indices in log order. cmd: (M, n_joints) commands (NaN where none).
        meas: (M, n_channels) measurements (NaN where not valid). valid: (M, n_channels).
        state: (M,) the rig state reported with each sample.
        events: the event lines, in order.
        truncated: the last line was cut (the writer died mid-line).
    """

    header: dict[str, Any]
    k: np.ndarray
    cmd: np.ndarray
    meas: np.ndarray
    valid: np.ndarray
    state: list[str]
    events: list[dict[str, Any]]
    truncated: bool

    def event(self, what: str) -> dict[str, Any] | None:
        """The last event named ``what``, or None."""
        hits = [e for e in self.events if e.get("what") == what]
        return hits[-1] if hits else None


def read_log(path: str | Path) -> RunLog:
    """Read a run log; FileFormatError if it has no header or a malformed complete line."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"run log {str(path)!r} does not exist")
    raw = path.read_bytes()
    lines = raw.split(b"\n")
    truncated = bool(lines[-1].strip())  # text after the last newline: cut by a crash
    lines = lines[:-1]
    header: dict[str, Any] | None = None
    ks, cmds, meas, valid, states, events = [], [], [], [], [], []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise FileFormatError(f"{path}:{lineno}: not JSON ({e})") from None
        typ = obj.get("type") if isinstance(obj, dict) else None
        if typ == "header":
            header = obj
        elif typ == "sample":
            ks.append(int(obj["k"]))
            cmds.append([np.nan if x is None else x for x in (obj["cmd"] or [])])
            meas.append([np.nan if x is None else x for x in obj["meas"]])
            valid.append([bool(v) for v in obj["valid"]])
            states.append(obj.get("state", ""))
        elif typ == "event":
            events.append(obj)
        else:
            raise FileFormatError(f"{path}:{lineno}: unknown line type {typ!r}")
    if header is None:
        raise FileFormatError(f"run log {str(path)!r} has no header line")
    nj = len(header.get("joints", []))
    nc = len(header.get("channels", []))
    cmd_arr = np.full((len(ks), nj), np.nan)
    for i, c in enumerate(cmds):
        if c:
            cmd_arr[i] = c
    return RunLog(header, np.array(ks, int), cmd_arr,
                  np.array(meas, float).reshape(len(ks), nc),
                  np.array(valid, bool).reshape(len(ks), nc), states, events, truncated)
