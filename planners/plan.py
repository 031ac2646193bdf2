"""The Plan: what every planner returns and what every backend plays.

A plan is a set of named, equally sampled columns over time plus the metadata that says how
it was made. On disk it is the plan folder of SPEC.md §3:

- ``plan.csv``: column ``t`` (s), then one column per named signal (rad or m).
- ``plan.json``: ``rig``, ``planner``, ``params``, ``duration`` (s), ``metrics``, and two
  keys of ours: ``ts`` (s, the sampling time) and ``joints`` (the columns that are commanded
  joint positions, in actuator order; every other column is information).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from models.errors import FileFormatError, ParameterError

PLAN_CSV = "plan.csv"
PLAN_JSON = "plan.json"

#: The most samples a plan or a run may have: 2 million (250 s at the belt's 125 µs, 67 min at
#: the arms' 2 ms). A request beyond it is refused before anything is allocated, instead of
#: exhausting memory (a 1 ns sampling time, a 1e9 rad move, a settle time of years).
MAX_SAMPLES = 2_000_000


def check_sample_count(what: str, duration: float, ts: float) -> int:
    """Number of samples ``⌈duration/ts⌉ + 1``; ParameterError above :data:`MAX_SAMPLES`."""
    n = math.ceil(duration / ts - 1e-9) + 1 if duration > 0 else 1
    if not math.isfinite(n) or n > MAX_SAMPLES:
        raise ParameterError(
            f"{what} of {duration:.6g} s at ts = {ts:.6g} s needs {n:.3g} samples, more than the "
            f"{MAX_SAMPLES:,} allowed: shorten it or use a coarser sampling time")
    return int(n)


@dataclass(frozen=True)
class Plan:
    """A sampled trajectory for one rig.

    Attributes:
        rig: ``"belt"``, ``"arms"`` or ``"gantry"``.
        planner: name of the planner that made it (e.g. ``"trapezoid+compensator"``).
        t: sample times, shape (N,), s, starting at 0 and spaced by ``ts``.
        columns: named signals, each shape (N,), rad or m; insertion order is file order.
        joints: the names in ``columns`` that are commanded joint positions (actuator order).
        ts: sampling time, s.
        params: every parameter the planner used (JSON-serialisable).
        metrics: figures the planner computed about its own plan (JSON-serialisable).
    """

    rig: str
    planner: str
    t: np.ndarray
    columns: Mapping[str, np.ndarray]
    joints: tuple[str, ...]
    ts: float
    params: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError(f"plan needs at least 2 samples, got t of shape {t.shape}")
        if not (self.ts > 0 and math.isfinite(self.ts)):
            raise ParameterError(f"ts must be > 0 s, got {self.ts}")
        if not np.all(np.isfinite(t)):
            raise ParameterError("plan time t must be finite everywhere")
        steps = np.diff(t)
        if np.max(np.abs(steps - self.ts)) > 1e-6 * self.ts + 1e-12:
            k = int(np.argmax(np.abs(steps - self.ts)))
            raise ParameterError(
                f"plan samples must be spaced by ts = {self.ts:g} s; "
                f"t[{k + 1}] - t[{k}] = {steps[k]:g} s")
        cols = {}
        for name, v in self.columns.items():
            a = np.asarray(v, dtype=float)
            if a.shape != t.shape:
                raise ParameterError(
                    f"plan column {name!r} has shape {a.shape}, expected {t.shape} like t")
            if not np.all(np.isfinite(a)):
                k = int(np.argmax(~np.isfinite(a)))
                raise ParameterError(f"plan column {name!r} is not finite at sample {k} "
                                     f"(t = {t[k]:g} s)")
            a.setflags(write=False)
            cols[name] = a
        t.setflags(write=False)
        for j in self.joints:
            if j not in cols:
                raise ParameterError(f"plan joint {j!r} has no column; columns: {list(cols)}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "columns", cols)
        object.__setattr__(self, "joints", tuple(self.joints))

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    def commands(self) -> np.ndarray:
        """Commanded joint positions, shape (N, len(joints)), in ``joints`` order."""
        return np.stack([self.columns[j] for j in self.joints], axis=1)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"plan has no column {name!r}; columns: {list(self.columns)}") from None

    # ------------------------------------------------------------------ files
    def save(self, folder: str | Path) -> Path:
        """Write ``plan.csv`` and ``plan.json`` into ``folder`` (created if needed)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        names = list(self.columns)
        data = np.column_stack([self.t] + [self.columns[k] for k in names])
        with open(folder / PLAN_CSV, "w", newline="") as f:
            f.write(",".join(["t"] + names) + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.17g")
        meta = {
            "rig": self.rig,
            "planner": self.planner,
            "duration": self.duration,
            "ts": self.ts,
            "joints": list(self.joints),
            "params": _jsonable(self.params),
            "metrics": _jsonable(self.metrics),
        }
        (folder / PLAN_JSON).write_text(json.dumps(meta, indent=2, allow_nan=False) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "Plan":
        """Read a plan folder; raises :class:`FileFormatError` naming what is wrong."""
        folder = Path(folder)
        if not folder.is_dir():
            raise FileFormatError(f"plan folder {str(folder)!r} does not exist")
        csv_path, json_path = folder / PLAN_CSV, folder / PLAN_JSON
        for p in (csv_path, json_path):
            if not p.is_file():
                raise FileFormatError(f"plan folder {str(folder)!r} has no {p.name}")
        try:
            meta = json.loads(json_path.read_text())
        except json.JSONDecodeError as e:
            raise FileFormatError(f"{json_path}: not valid JSON ({e})") from None
        if not isinstance(meta, dict):
            raise FileFormatError(f"{json_path}: expected a JSON object")
        for key in ("rig", "planner", "ts", "joints"):
            if key not in meta:
                raise FileFormatError(f"{json_path}: missing key {key!r}")
        header, data = read_numeric_csv(csv_path)
        if not header or header[0] != "t":
            raise FileFormatError(f"{csv_path}: first column must be 't', got {header[:1]}")
        try:
            return cls(rig=str(meta["rig"]), planner=str(meta["planner"]), t=data[:, 0],
                       columns={h: data[:, i + 1] for i, h in enumerate(header[1:])},
                       joints=tuple(meta["joints"]), ts=float(meta["ts"]),
                       params=meta.get("params", {}), metrics=meta.get("metrics", {}))
        except ParameterError as e:
            raise FileFormatError(f"plan folder {str(folder)!r}: {e}") from None


def read_numeric_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Read a CSV with one header row and numeric rows; returns (header, data (N, C)).

    Raises :class:`FileFormatError` naming the file, the row and the column on bad data.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{str(path)!r} does not exist")
    rows: list[list[float]] = []
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise FileFormatError(f"{path}: empty file, expected a header row") from None
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise FileFormatError(
                    f"{path}:{lineno}: {len(row)} fields, header has {len(header)}")
            try:
                vals = [float(c) for c in row]
            except ValueError:
                bad = next(c for c in row if not _is_float(c))
                col = header[row.index(bad)]
                raise FileFormatError(
                    f"{path}:{lineno}: column {col!r} is not a number: {bad!r}") from None
            for c, v in zip(header, vals):
                if not math.isfinite(v):
                    raise FileFormatError(f"{path}:{lineno}: column {c!r} is not finite: {v}")
            rows.append(vals)
    if not rows:
        raise FileFormatError(f"{path}: no data rows")
    return header, np.asarray(rows, dtype=float)


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and dataclass-ish values into JSON types."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj
