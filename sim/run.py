"""The Run: what playing a plan through actuators produced, and the run folder.

A run folder (docs/readings.md §3) holds ``run.csv``, ``metrics.json`` and, when recording is on,
``run.rrd``. ``run.csv`` has column ``t``; for every actuated joint its measured position
``<joint>`` and command ``<joint>.ref``; every other measured joint's position (the belt's
``belt.load``); each joint's ``<joint>.vel`` and ``<joint>.acc``; then the extra signals
(``belt.reference``, ``rel_x``, ``rel_x.ref``, ...).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from models.errors import FileFormatError
from models.provenance import software_versions
from planners.plan import _jsonable, read_numeric_csv

RUN_CSV = "run.csv"
METRICS_JSON = "metrics.json"
RUN_RRD = "run.rrd"


@dataclass(frozen=True)
class JointTrace:
    """One joint over a run; every array has shape (N,) like ``Run.t``.

    Attributes:
        position: measured position, rad or m.
        velocity: rad/s or m/s (exact from the simulator; derived for hardware).
        acceleration: rad/s² or m/s² (exact right-limit after each command in the simulator).
        command: the position set-point held on [t_k, t_{k+1}), or None for a passive joint.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    command: np.ndarray | None = None


@dataclass(frozen=True)
class Run:
    """The result of playing a plan (python-control style: named fields over time).

    Attributes:
        rig: ``belt``, ``arms`` or ``gantry``.
        t: (N,) sample times, s.
        joints: measured joints by name (actuated ones carry their command).
        actuated: names of the actuated joints, in actuator order.
        extra: further named signals, each (N,).
        metrics: figures computed about the run (JSON-serialisable).
        meta: how it was run (backend, scene, physics step, substeps, ...).
        metric_units: the unit of each metric by name (``"m"``, ``"rad/s"``; ``"-"`` for a
            dimensionless one), from the typed metrics that computed them.
    """

    rig: str
    t: np.ndarray
    joints: Mapping[str, JointTrace]
    actuated: tuple[str, ...]
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    metric_units: Mapping[str, str] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.t.size)

    def position(self, joint: str) -> np.ndarray:
        return self._joint(joint).position

    def command(self, joint: str) -> np.ndarray:
        c = self._joint(joint).command
        if c is None:
            raise KeyError(f"joint {joint!r} is not actuated; actuated: {list(self.actuated)}")
        return c

    def _joint(self, joint: str) -> JointTrace:
        try:
            return self.joints[joint]
        except KeyError:
            raise KeyError(f"run has no joint {joint!r}; joints: {list(self.joints)}") from None

    def with_extra(self, extra: Mapping[str, np.ndarray]) -> "Run":
        """A copy with more extra signals (each (N,))."""
        for k, v in extra.items():
            if np.shape(v) != self.t.shape:
                raise ValueError(f"extra signal {k!r} has shape {np.shape(v)}, expected {self.t.shape}")
        return replace(self, extra={**self.extra, **{k: np.asarray(v, float) for k, v in extra.items()}})

    def with_metrics(self, metrics: Mapping[str, Any],
                     units: Mapping[str, str] | None = None) -> "Run":
        """A copy with more metrics (and their units by name)."""
        return replace(self, metrics={**self.metrics, **metrics},
                       metric_units={**self.metric_units, **(units or {})})

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns in file order (without ``t``)."""
        cols: dict[str, np.ndarray] = {}
        for name in self.actuated:
            jt = self.joints[name]
            assert jt.command is not None, f"actuated joint {name!r} has no command"
            cols[name] = jt.position
            cols[f"{name}.ref"] = jt.command
        for name, jt in self.joints.items():
            if name not in self.actuated:
                cols[name] = jt.position
        for name, jt in self.joints.items():
            cols[f"{name}.vel"] = jt.velocity
            cols[f"{name}.acc"] = jt.acceleration
        cols.update(self.extra)
        return cols

    def save(self, folder: str | Path) -> Path:
        """Write ``run.csv`` and ``metrics.json`` into ``folder`` (created if needed).

        metrics.json: ``rig``, ``actuated``, ``joints``, ``meta``, ``metrics``,
        ``metric_units`` (each metric's unit) and ``versions`` (what wrote it,
        :func:`models.provenance.software_versions`)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        cols = self.columns()
        data = np.column_stack([self.t] + list(cols.values()))
        with open(folder / RUN_CSV, "w", newline="") as f:
            f.write(",".join(["t"] + list(cols)) + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.17g")
        doc = {"rig": self.rig, "actuated": list(self.actuated), "joints": list(self.joints),
               "meta": _jsonable(self.meta), "metrics": _jsonable(self.metrics),
               "metric_units": dict(self.metric_units), "versions": software_versions()}
        (folder / METRICS_JSON).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "Run":
        """Read a run folder written by :meth:`save`."""
        folder = Path(folder)
        mpath = folder / METRICS_JSON
        if not mpath.is_file():
            raise FileFormatError(f"run folder {str(folder)!r} has no {METRICS_JSON}")
        try:
            doc = json.loads(mpath.read_text())
        except json.JSONDecodeError as e:
            raise FileFormatError(f"{mpath}: not valid JSON ({e})") from None
        header, data = read_numeric_csv(folder / RUN_CSV)
        col = {h: data[:, i] for i, h in enumerate(header)}
        try:
            actuated = tuple(doc["actuated"])
            names = list(doc["joints"])
            joints = {}
            for j in names:
                joints[j] = JointTrace(col[j], col[f"{j}.vel"], col[f"{j}.acc"],
                                       col[f"{j}.ref"] if j in actuated else None)
        except KeyError as e:
            raise FileFormatError(f"run folder {str(folder)!r}: missing column or key {e}") from None
        known = {"t"} | set(names) | {f"{j}.{s}" for j in names for s in ("vel", "acc", "ref")}
        extra = {h: col[h] for h in header if h not in known}
        units = doc.get("metric_units")   # absent in folders written before it was recorded
        return cls(doc.get("rig", ""), col["t"], joints, actuated, extra,
                   doc.get("metrics", {}), doc.get("meta", {}),
                   {k: v for k, v in units.items() if isinstance(v, str)}
                   if isinstance(units, dict) else {})
