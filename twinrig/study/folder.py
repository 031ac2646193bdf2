"""A study's results folder: ``study.json``, the points as they finish (``rows.jsonl``, what a
resumed study reads back), and at the end the table as ``points.parquet`` and ``points.csv``.

``rows.jsonl`` has one JSON object per finished point, written and flushed as it finishes, so
a study stopped at any moment loses at most the points still running. Its floats are written
with Python's shortest round-trip repr: a row read back is bit for bit the row computed.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from models.errors import FileFormatError, ParameterError
from twinrig.study.points import POINT, STATUS
from twinrig.study.spec import Study

STUDY_JSON = "study.json"
ROWS = "rows.jsonl"
PARQUET = "points.parquet"
CSV = "points.csv"


def versions() -> dict[str, str]:
    """The versions a study's numbers depend on."""
    import mujoco
    import numpy
    import scipy

    import twinrig

    out = {"python": platform.python_version(), "mujoco": mujoco.__version__,
           "numpy": numpy.__version__, "scipy": scipy.__version__,
           "twinrig": getattr(twinrig, "__version__", "")}
    try:
        from importlib.metadata import version

        out["twinrig"] = out["twinrig"] or version("twinrig")
    except Exception:  # not installed as a distribution (run from a checkout)
        pass
    return out


def columns(study: Study) -> list[str]:
    """The table's columns: point, the axes, the metrics, status."""
    return [POINT, *(a.name for a in study.axes), *study.metrics, STATUS]


class StudyFolder:
    """The results folder of one study (created if needed).

    Args:
        study: the study.
        path: the folder.
        fresh: forget any rows already there (else they are kept: the study resumes).
    Raises ParameterError if the folder holds another study's results (another digest).
    """

    def __init__(self, study: Study, path: str | Path, fresh: bool = False) -> None:
        self.study = study
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        sj = self.path / STUDY_JSON
        self.sessions: list[dict[str, Any]] = []
        if sj.is_file() and not fresh:
            try:
                doc = json.loads(sj.read_text())
            except json.JSONDecodeError as e:
                raise FileFormatError(f"{sj}: not valid JSON ({e})") from None
            if doc.get("digest") != study.digest:
                raise ParameterError(
                    f"folder {str(self.path)!r} holds the results of another study "
                    f"({doc.get('name')!r}, digest {str(doc.get('digest'))[:12]}): give another "
                    "--out, or --fresh to start this folder over")
            self.sessions = list(doc.get("sessions", []))
        if fresh:
            for name in (ROWS, PARQUET, CSV):
                (self.path / name).unlink(missing_ok=True)
        self._rows_file: Any = None

    # ------------------------------------------------------------------ rows
    def done(self) -> dict[int, dict[str, Any]]:
        """The rows already computed, by point index (a truncated last line — the study was
        killed while writing it — is dropped: that point is computed again)."""
        out: dict[int, dict[str, Any]] = {}
        p = self.path / ROWS
        if not p.is_file():
            return out
        n = self.study.n_points
        for line in p.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            i = row.get(POINT) if isinstance(row, dict) else None
            if isinstance(i, int) and 0 <= i < n and STATUS in row:
                out[i] = row
        return out

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Add finished rows to ``rows.jsonl`` and flush."""
        if self._rows_file is None:
            self._rows_file = open(self.path / ROWS, "a")
        for r in rows:
            self._rows_file.write(json.dumps(r) + "\n")
        self._rows_file.flush()

    def close(self) -> None:
        if self._rows_file is not None:
            self._rows_file.close()
            self._rows_file = None

    # ------------------------------------------------------------------ files
    def write_study_json(self, complete: bool, session: Mapping[str, Any] | None = None) -> Path:
        """``study.json``: the study, its digest, the versions, and every session's wall time."""
        if session is not None:
            self.sessions.append(dict(session))
        doc = {"name": self.study.name, "rig": self.study.rig.name,
               "planner": self.study.planner, "file": self.study.path,
               "digest": self.study.digest, "points": self.study.n_points,
               "complete": complete, "study": self.study.source, "versions": versions(),
               "sessions": self.sessions,
               "wall_time": sum(float(s.get("wall_time", 0.0)) for s in self.sessions),
               "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        p = self.path / STUDY_JSON
        tmp = p.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(p)
        return p

    def write_table(self, rows: Mapping[int, Mapping[str, Any]]) -> tuple[Path, Path]:
        """``points.parquet`` and ``points.csv``, one row per point in point order."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = columns(self.study)
        ordered = [rows[i] for i in sorted(rows)]
        data = {c: [r.get(c) for r in ordered] for c in cols}
        pq.write_table(pa.table(data), self.path / PARQUET)
        with open(self.path / CSV, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in ordered:
                w.writerow([_cell(r.get(c)) for c in cols])
        return self.path / PARQUET, self.path / CSV


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return v


def read_table(path: str | Path) -> dict[str, list[Any]]:
    """A study folder's ``points.parquet`` as {column: values}."""
    import pyarrow.parquet as pq

    p = Path(path)
    p = p / PARQUET if p.is_dir() else p
    if not p.is_file():
        raise FileFormatError(f"{str(p)!r}: no study table (run twinrig sweep first)")
    return pq.read_table(p).to_pydict()
