"""The Plan: what every planner returns and what every backend plays.

A plan is a set of named, equally sampled columns over time plus the metadata that says how
it was made. On disk it is the plan folder of docs/readings.md §3:

- ``plan.csv``: column ``t`` (s), then one column per named signal, UTF-8 (in fact ASCII),
  one header row, one row per sample, every number written with 17 significant digits.
- ``plan.json``: ``rig``, ``planner``, ``duration`` (s, the last ``t``), ``ts`` (s, the
  sampling time), ``joints`` (the columns that are commanded joint positions, in actuator
  order; every other column is information), ``samples`` (the number of data rows of
  plan.csv), ``sha256`` (hex SHA-256 of plan.csv's exact bytes), ``units`` (every column's
  unit, ``t`` included), ``params``, ``metrics`` and ``versions`` (what wrote it:
  :func:`models.provenance.software_versions`; not checked on loading, and a folder written
  before it was recorded loads the same).

Units. A column's unit is one of :data:`UNITS` (SI, one spelling each); anything else
(``deg``, ``mm``, ``rpm``, ``m/s^2``) is refused, never converted. A commanded joint is a
position: ``rad`` on the belt and arms rigs, ``m`` on the gantry (rad or m on any other rig).
A planner passes the units it knows; the rest are inferred by :func:`infer_unit`.

A plan folder is something a rig trusts: :meth:`Plan.load` refuses, with one line naming the
file and, where it can, the line, column or key and the rule, every folder that is not exactly
what :meth:`Plan.save` wrote — a duplicated column, a truncated or edited plan.csv (row count
and digest), missing or non-SI units, non-UTF-8 bytes, wrong JSON types, a ``duration`` that
is not the last ``t``, more than :data:`MAX_SAMPLES` samples (refused from plan.json, before
plan.csv is read).

Folders written before ``samples``, ``sha256`` and ``units`` were recorded are refused with a
hint: after checking plan.csv by eye, ``python -m planners.plan --resave DIR`` loads such a
folder with every other check, infers its units and writes it again with the three keys.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Mapping, Protocol, Sequence, TypeVar, overload

import numpy as np

from models.errors import FileFormatError, ParameterError
from models.provenance import software_versions

PLAN_CSV = "plan.csv"
PLAN_JSON = "plan.json"

#: The most samples a plan or a run may have: 2 million (250 s at the belt's 125 µs, 67 min at
#: the arms' 2 ms). A request beyond it is refused before anything is allocated, instead of
#: exhausting memory (a 1 ns sampling time, a 1e9 rad move, a settle time of years).
MAX_SAMPLES = 2_000_000

#: The units a plan column may carry: SI, one spelling each. ``1`` is dimensionless (a mode
#: code, a count, a ratio). Nothing else is accepted, and nothing is ever converted.
UNITS: tuple[str, ...] = ("s", "rad", "m", "rad/s", "m/s", "rad/s²", "m/s²", "N", "N·m", "1")

#: Units a commanded joint may have on a rig that is not registered (:mod:`models.rigs`).
POSITION_UNITS: tuple[str, ...] = ("rad", "m")


def rig_joint_unit(rig: str, joint: str) -> str | None:
    """The position unit of a registered rig's commanded joint (:mod:`models.rigs`: belt
    and arms rad, gantry m): the joint's own, or for a joint of another name the rig's when
    all its joints share one; None for a rig that is not registered."""
    from models import rigs

    if rig not in rigs.names():
        return None
    d = rigs.rig(rig)
    if joint in d.joints:
        return d.unit(joint)
    return d.units[0] if len(set(d.units)) == 1 else None

# Units inferred from a column's whole name, then from the part after its last dot.
_NAME_UNITS: Mapping[str, str] = {"t": "s", "rel_x": "m", "rel_y": "m", "locus_s": "m",
                                  "mode": "1"}
_PART_UNITS: Mapping[str, str] = {"alpha": "rad", "beta": "rad", "motor": "rad", "load": "rad",
                                  "reference": "rad", "x": "m", "y": "m", "ee_x": "m",
                                  "ee_y": "m"}

_MAX_JSON_BYTES = 64 << 20     # a plan.json is kilobytes; refuse anything absurd unread
_MAX_LINE_BYTES = 1 << 20      # one CSV line (header or row)
_CHUNK_BYTES = 1 << 20         # plan.csv is read, hashed and parsed 1 MiB at a time
_SHA256_HEX = re.compile(r"[0-9a-fA-F]{64}")
# A number as plan.csv may write it: ASCII, optional sign, decimal or exponent; nan/inf are
# matched here so that the finiteness check names them.
_NUMBER = re.compile(r"[ \t]*[+-]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?"
                     r"|nan|inf|infinity)[ \t]*", re.IGNORECASE)
_BAD_NAME_CHARS = (",", '"', "\n", "\r")


def check_sample_count(what: str, duration: float, ts: float) -> int:
    """Number of samples ``⌈duration/ts⌉ + 1``; ParameterError above :data:`MAX_SAMPLES`."""
    n = math.ceil(duration / ts - 1e-9) + 1 if duration > 0 else 1
    if not math.isfinite(n) or n > MAX_SAMPLES:
        raise ParameterError(
            f"{what} of {duration:.6g} s at ts = {ts:.6g} s needs {n:.3g} samples, more than the "
            f"{MAX_SAMPLES:,} allowed: shorten it or use a coarser sampling time")
    return int(n)


# ---------------------------------------------------------------------------------- units
def infer_unit(rig: str, name: str, is_joint: bool) -> str | None:
    """The unit a column gets when its planner does not say; None if it cannot be inferred.

    Rule (docs/readings.md §3 names the columns): ``t`` is s; a commanded joint of a known rig has the
    rig's position unit (:func:`rig_joint_unit`: belt and arms rad, gantry m); otherwise by
    name: ``rel_x``, ``rel_y``, ``locus_s`` m, ``mode`` 1 (the gantry thesis planner's mode
    code); ``<robot>.alpha|beta|motor|load|reference`` rad; ``<robot>.x|y|ee_x|ee_y`` m.
    Any other column has no inferred unit: its planner must say (a unit is never guessed).
    """
    if name == "t":
        return "s"
    if is_joint and rig_joint_unit(rig, name) is not None:
        return rig_joint_unit(rig, name)
    if name in _NAME_UNITS:
        return _NAME_UNITS[name]
    robot, dot, part = name.rpartition(".")
    if dot and robot:
        return _PART_UNITS.get(part)
    return None


def check_unit(rig: str, name: str, unit: Any, is_joint: bool) -> str:
    """Return ``unit`` if column ``name`` may carry it, else raise :class:`ParameterError`.

    The unit must be one of :data:`UNITS`; ``t`` must be in s; a commanded joint must be in
    its registered rig's position unit (:func:`rig_joint_unit`), else rad or m.
    """
    if not isinstance(unit, str):
        raise ParameterError(f"the unit of plan column {name!r} must be a string such as "
                             f"'rad', got {_short(unit)}")
    if unit not in UNITS:
        raise ParameterError(
            f"plan column {name!r} has unit {unit!r}, not one of the accepted SI units "
            f"{', '.join(UNITS)} (write the column in SI; units are never converted)")
    if name == "t" and unit != "s":
        raise ParameterError(f"plan column 't' is time and must be in s, got {unit!r}")
    if is_joint:
        want = rig_joint_unit(rig, name)
        if want is not None and unit != want:
            raise ParameterError(f"plan joint {name!r} of a {rig} rig is commanded in {want}, "
                                 f"got unit {unit!r}")
        if want is None and unit not in POSITION_UNITS:
            raise ParameterError(f"plan joint {name!r} is a commanded position and must be in "
                                 f"rad or m, got unit {unit!r}")
    return unit


def resolve_units(rig: str, names: Sequence[str], joints: Sequence[str],
                  units: Mapping[str, Any] | None) -> dict[str, str]:
    """Every column's unit, ``t`` first then ``names`` in order: given ones checked, the rest
    inferred (:func:`infer_unit`); ParameterError for a unit that is missing or not allowed,
    or given for a column that does not exist."""
    given = dict(units or {})
    known = ["t", *names]
    for k in given:
        if k not in known:
            raise ParameterError(f"a unit is given for {k!r}, which is not a plan column; "
                                 f"columns: {known}")
    jset = set(joints)
    out: dict[str, str] = {}
    for name in known:
        unit = given.get(name)
        if unit is None:
            unit = infer_unit(rig, name, name in jset)
            if unit is None:
                raise ParameterError(
                    f"plan column {name!r} has no unit and none can be inferred from its name: "
                    f"pass units={{{name!r}: ...}} with one of {', '.join(UNITS)}")
        out[name] = check_unit(rig, name, unit, name in jset)
    return out


def _check_column_name(name: Any) -> str:
    if not isinstance(name, str) or not name:
        raise ParameterError(f"a plan column name must be a non-empty string, got {name!r}")
    if name == "t":
        raise ParameterError("a plan column may not be named 't': that is the time column")
    if name != name.strip() or any(c in name for c in _BAD_NAME_CHARS):
        raise ParameterError(f"plan column name {name!r} may not contain commas, quotes or "
                             f"line breaks, nor start or end with a space")
    return name


# ----------------------------------------------------------------------------------- plan
@dataclass(frozen=True)
class Plan:
    """A sampled trajectory for one rig.

    Attributes:
        rig: ``"belt"``, ``"arms"`` or ``"gantry"``.
        planner: name of the planner that made it (e.g. ``"trapezoid+compensator"``).
        t: sample times, shape (N,), s, starting at 0 and spaced by ``ts``.
        columns: named signals, each shape (N,), in ``units``; insertion order is file order.
        joints: the names in ``columns`` that are commanded joint positions (actuator order).
        ts: sampling time, s.
        params: every parameter the planner used (JSON-serialisable).
        metrics: figures the planner computed about its own plan (JSON-serialisable).
        units: each column's unit (one of :data:`UNITS`); optional: what is not given is
            inferred by :func:`infer_unit`. After construction it holds every column, ``t``
            (s) first, in file order.
    """

    rig: str
    planner: str
    t: np.ndarray
    columns: Mapping[str, np.ndarray]
    joints: tuple[str, ...]
    ts: float
    params: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError(f"plan needs at least 2 samples, got t of shape {t.shape}")
        if not (self.ts > 0 and math.isfinite(self.ts)):
            raise ParameterError(f"ts must be > 0 s, got {self.ts}")
        if not np.all(np.isfinite(t)):
            raise ParameterError("plan time t must be finite everywhere")
        dev = np.diff(t)
        dev -= self.ts
        np.abs(dev, out=dev)                      # |t[k+1] - t[k] - ts|, in place: N can be 2 M
        k = int(np.argmax(dev))
        if dev[k] > 1e-6 * self.ts + 1e-12:
            raise ParameterError(
                f"plan samples must be spaced by ts = {self.ts:g} s; "
                f"t[{k + 1}] - t[{k}] = {t[k + 1] - t[k]:g} s")
        del dev
        cols = {}
        for name, v in self.columns.items():
            _check_column_name(name)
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
        joints = tuple(self.joints)
        for i, j in enumerate(joints):
            if j not in cols:
                raise ParameterError(f"plan joint {j!r} has no column; columns: {list(cols)}")
            if j in joints[:i]:
                raise ParameterError(f"plan joint {j!r} is listed twice in joints {list(joints)}")
        units = resolve_units(self.rig, list(cols), joints, self.units)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "columns", cols)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "units", units)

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
        """Write ``plan.csv`` and ``plan.json`` into ``folder`` (created if needed).

        plan.json records the number of samples, the SHA-256 of the plan.csv bytes written
        and every column's unit. Each file is written under a temporary name and renamed, so
        a reader never sees half a file; plan.csv goes first, so an interrupted save leaves a
        folder whose digest does not match (refused) rather than a mixed plan.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        names = list(self.columns)
        data = np.column_stack([self.t] + [self.columns[k] for k in names])
        digest = hashlib.sha256()
        tmp_csv = folder / (PLAN_CSV + ".tmp")
        with open(tmp_csv, "wb") as f:
            out = _HashingWriter(f, digest)
            out.write(",".join(["t"] + names) + "\n")
            np.savetxt(out, data, delimiter=",", fmt="%.17g")
        os.replace(tmp_csv, folder / PLAN_CSV)
        meta = {
            "rig": self.rig,
            "planner": self.planner,
            "duration": self.duration,
            "ts": self.ts,
            "joints": list(self.joints),
            "samples": self.n,
            "sha256": digest.hexdigest(),
            "units": dict(self.units),
            "params": _jsonable(self.params),
            "metrics": _jsonable(self.metrics),
            "versions": software_versions(),
        }
        tmp_json = folder / (PLAN_JSON + ".tmp")
        tmp_json.write_text(json.dumps(meta, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        os.replace(tmp_json, folder / PLAN_JSON)
        return folder

    @classmethod
    def load(cls, folder: str | Path, *, legacy: bool = False) -> "Plan":
        """Read a plan folder; raises :class:`FileFormatError` with one line naming what is
        wrong (the file and, where it can, the line, column or key and the rule).

        plan.json is read and checked first (types, the :data:`MAX_SAMPLES` budget, units,
        joints), then plan.csv's header, then its rows, 1 MiB at a time into arrays allocated
        for exactly ``samples`` rows: reading stops at the first row beyond that. Then the row
        count, the SHA-256 and ``duration`` are compared with plan.json.

        Args:
            legacy: accept a folder written before ``samples``, ``sha256`` and ``units`` were
                recorded (what is there is still checked; absent units are inferred, an absent
                digest is not checked). Only for re-saving such a folder (``--resave``).
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise FileFormatError(not_a_plan_folder(folder))
        csv_path, json_path = folder / PLAN_CSV, folder / PLAN_JSON
        for p in (csv_path, json_path):
            if not p.is_file():
                raise FileFormatError(f"plan folder {str(folder)!r} has no {p.name}")
        meta = _PlanMeta.read(json_path, folder, legacy)
        reader = _CsvReader(csv_path)
        try:
            header = reader.header
            if not header or header[0] != "t":
                raise FileFormatError(f"{csv_path}: first column must be 't', got {header[:1]}")
            meta.check_header(header)
            cols = np.empty((len(header), meta.samples if meta.samples is not None else 0))
            k = 0
            parts: list[np.ndarray] = []
            for lineno, block, a in reader.blocks():
                r = a.shape[0]
                limit = meta.samples if meta.samples is not None else MAX_SAMPLES
                if k + r > limit:
                    line = _line_of_row(block, lineno, limit - k)
                    if meta.samples is None:
                        raise FileFormatError(
                            f"{csv_path}:{line}: more than the {MAX_SAMPLES:,} samples allowed "
                            f"(reading stopped here): shorten the plan or use a coarser "
                            f"sampling time")
                    raise FileFormatError(
                        f"{csv_path}:{line}: more data rows than the {meta.samples:,} of "
                        f"plan.json's 'samples' (reading stopped here): plan.csv was changed "
                        f"after plan.json was written")
                if meta.samples is not None:
                    cols[:, k:k + r] = a.T
                else:
                    parts.append(a)
                k += r
            digest = reader.hexdigest()
        finally:
            reader.close()
        if k == 0:
            raise FileFormatError(f"{csv_path}: no data rows")
        if meta.samples is None:
            cols = np.concatenate(parts).T
        elif k != meta.samples:
            raise FileFormatError(
                f"{csv_path}: {k:,} data rows, but plan.json says samples = {meta.samples:,}: "
                f"plan.csv is truncated or was changed after plan.json was written")
        if meta.sha256 is not None and digest != meta.sha256.lower():
            raise FileFormatError(
                f"{csv_path}: its SHA-256 is not the sha256 in plan.json: plan.csv was changed "
                f"after plan.json was written (or is truncated mid-line); re-plan it")
        try:
            plan = cls(rig=meta.rig, planner=meta.planner, t=cols[0],
                       columns={h: cols[i + 1] for i, h in enumerate(header[1:])},
                       joints=meta.joints, ts=meta.ts, params=meta.params,
                       metrics=meta.metrics, units=meta.units or {})
        except ParameterError as e:
            raise FileFormatError(f"plan folder {str(folder)!r}: {e}") from None
        tol = 1e-6 * meta.ts + 1e-12
        if abs(plan.duration - meta.duration) > tol:
            raise FileFormatError(
                f"{json_path}: 'duration' = {meta.duration!r} s but plan.csv's last t is "
                f"{plan.duration!r} s (they must agree within {tol:.3g} s)")
        return plan


def not_a_plan_folder(path: Path) -> str:
    """Why ``path`` (not a folder) is not a plan folder, and what to give instead: a file
    inside a plan folder (``plans/belt_2pi/plan.csv``) names its folder."""
    if path.is_file():
        if path.name in (PLAN_CSV, PLAN_JSON) or (path.parent / PLAN_JSON).is_file():
            return (f"{str(path)!r} is a file inside a plan folder: a plan is the folder that "
                    f"holds {PLAN_CSV} and {PLAN_JSON} — give the folder "
                    f"{str(path.parent)!r}")
        return (f"{str(path)!r} is a file, not a plan folder (the folder that holds "
                f"{PLAN_CSV} and {PLAN_JSON}, written by `twinrig plan --out DIR`)")
    return f"plan folder {str(path)!r} does not exist"


#: The keys plan.json held a rig's parameter set under before ``"rig"``, per rig: the belt
#: planner wrote ``"belt"``, the two-stage planner ``"arms"`` (:func:`rig_params` still reads them).
LEGACY_RIG_KEYS: Mapping[str, str] = {"belt": "belt", "arms": "arms"}

_P = TypeVar("_P")
_P_co = TypeVar("_P_co", covariant=True)


class _FromDict(Protocol[_P_co]):
    """A parameter set's class: ``from_dict`` reads back its ``as_dict()``."""

    def from_dict(self, d: Mapping[str, Any], /) -> _P_co: ...


def rig_params(plan: Plan, cls: _FromDict[_P], default: _P) -> _P:
    """The rig's parameter set a plan was made for, read back whole with ``cls.from_dict``.

    Every planner writes the rig's ``as_dict()`` under ``params["rig"]``; a plan folder written
    before that holds it under its rig's older key (:data:`LEGACY_RIG_KEYS`: ``"belt"`` or
    ``"arms"``), which is read when ``"rig"`` is absent. ``default`` when neither is there
    (or the key holds null). A dict that ``from_dict`` refuses (unknown, missing or mistyped
    key, value out of range) is a ParameterError naming the plan.json key and the rule.
    """
    params = plan.params
    keys = ["rig"] + ([LEGACY_RIG_KEYS[plan.rig]] if plan.rig in LEGACY_RIG_KEYS else [])
    for key in keys:
        d = params.get(key)
        if d is None:
            continue
        try:
            return cls.from_dict(d)
        except ParameterError as e:
            raise ParameterError(f"{plan.rig} plan ({plan.planner}): plan.json params[{key!r}] "
                                 f"is not a valid parameter set: {e}") from None
    return default


def resave_legacy(folder: str | Path) -> Plan:
    """Load a plan folder written before plan.json recorded ``samples``, ``sha256`` and
    ``units`` (with every other check; units inferred by :func:`infer_unit`) and save it again
    in place with them. Check plan.csv first: from now on its digest vouches for it."""
    plan = Plan.load(folder, legacy=True)
    plan.save(folder)
    return plan


class _HashingWriter:
    """A write-only text file that encodes to UTF-8, hashes and writes to a binary file."""

    def __init__(self, f: Any, digest: Any) -> None:
        self._f, self._digest = f, digest

    def write(self, s: str | bytes) -> int:
        b = s.encode("utf-8") if isinstance(s, str) else bytes(s)
        self._digest.update(b)
        return self._f.write(b)


# ------------------------------------------------------------------------------ plan.json
@dataclass(frozen=True)
class _PlanMeta:
    """plan.json, every key type-checked; ``samples``, ``sha256`` are None only in legacy."""

    path: Path
    rig: str
    planner: str
    duration: float
    ts: float
    joints: tuple[str, ...]
    samples: int | None
    sha256: str | None
    units: dict[str, str] | None
    params: dict[str, Any]
    metrics: dict[str, Any]

    @classmethod
    def read(cls, path: Path, folder: Path, legacy: bool) -> "_PlanMeta":
        doc = read_json_object(path)
        for key in ("rig", "planner", "ts", "joints", "duration"):
            if key not in doc:
                raise FileFormatError(f"{path}: missing key {key!r}")
        new_keys = ("samples", "sha256", "units")
        if not legacy and not any(k in doc for k in new_keys):
            raise FileFormatError(
                f"{path}: no 'samples', 'sha256' or 'units' (a plan folder written before they "
                f"were recorded): re-plan it, or check plan.csv and record them with "
                f"`python -m planners.plan --resave {folder}`")
        if not legacy:
            for key in new_keys:
                if key not in doc:
                    raise FileFormatError(f"{path}: missing key {key!r}")
        rig = _json_str(doc, "rig", path)
        planner = _json_str(doc, "planner", path)
        ts = _json_number(doc, "ts", path, "s")
        if not ts > 0:
            raise FileFormatError(f"{path}: 'ts' must be > 0 s, got {_short(doc['ts'])}")
        duration = _json_number(doc, "duration", path, "s")
        joints = doc["joints"]
        if not isinstance(joints, list):
            raise FileFormatError(f"{path}: 'joints' must be a list of column names, "
                                  f"got {_short(joints)}")
        for i, j in enumerate(joints):
            if not isinstance(j, str):
                raise FileFormatError(f"{path}: 'joints'[{i}] must be a column name (a string), "
                                      f"got {_short(j)}")
            if j in joints[:i]:
                raise FileFormatError(f"{path}: 'joints' lists {j!r} twice")
        params = _json_object(doc, "params", path)
        metrics = _json_object(doc, "metrics", path)
        samples = sha = units = None
        if "samples" in doc or not legacy:
            samples = doc.get("samples")
            if isinstance(samples, bool) or not isinstance(samples, int):
                raise FileFormatError(f"{path}: 'samples' must be a whole number (a JSON "
                                      f"integer), got {_short(samples)}")
            if samples < 2:
                raise FileFormatError(f"{path}: 'samples' must be at least 2, got {samples}")
            if samples > MAX_SAMPLES:
                raise FileFormatError(
                    f"{path}: the plan of {duration:.6g} s at ts = {ts:.6g} s has "
                    f"{_count(samples)} samples, more than the {MAX_SAMPLES:,} allowed: shorten "
                    f"it or use a coarser sampling time (plan.csv was not read)")
        elif legacy:
            n = round(duration / ts) + 1
            if n > MAX_SAMPLES:
                raise FileFormatError(
                    f"{path}: the plan of {duration:.6g} s at ts = {ts:.6g} s has about {n:,} "
                    f"samples, more than the {MAX_SAMPLES:,} allowed: shorten it or use a "
                    f"coarser sampling time (plan.csv was not read)")
        if "sha256" in doc or not legacy:
            sha = doc.get("sha256")
            if not isinstance(sha, str) or not _SHA256_HEX.fullmatch(sha):
                raise FileFormatError(f"{path}: 'sha256' must be 64 hexadecimal digits (the "
                                      f"SHA-256 of plan.csv), got {_short(sha)}")
        if "units" in doc or not legacy:
            units = _json_object(doc, "units", path)
            for k, u in units.items():
                if not isinstance(u, str):
                    raise FileFormatError(f"{path}: 'units'[{k!r}] must be a string such as "
                                          f"'rad', got {_short(u)}")
        return cls(path, rig, planner, duration, ts, tuple(joints), samples, sha, units,
                   params, metrics)

    def check_header(self, header: list[str]) -> None:
        """Before any row is read: the joints are columns, every column has a unit (and only
        columns have one), each unit is allowed."""
        for j in self.joints:
            if j not in header:
                raise FileFormatError(f"{self.path}: joint {j!r} has no column in {PLAN_CSV}; "
                                      f"columns: {header}")
        if self.units is None:
            return
        for c in header:
            if c not in self.units:
                raise FileFormatError(f"{self.path}: 'units' has no unit for column {c!r} of "
                                      f"{PLAN_CSV} (every column needs one)")
        for c in self.units:
            if c not in header:
                raise FileFormatError(f"{self.path}: 'units' names column {c!r}, which "
                                      f"{PLAN_CSV} does not have; columns: {header}")
        jset = set(self.joints)
        for c in header:
            try:
                check_unit(self.rig, c, self.units[c], c in jset)
            except ParameterError as e:
                raise FileFormatError(f"{self.path}: 'units': {e}") from None


def read_json_object(path: str | Path) -> dict[str, Any]:
    """Read a JSON object from a UTF-8 file; FileFormatError (one line) for non-UTF-8 bytes,
    invalid or non-standard JSON (NaN, Infinity), a key repeated in one object, absurd size or
    nesting, or a top level that is not an object."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > _MAX_JSON_BYTES:
            raise FileFormatError(f"{path}: {size:,} bytes, more than the {_MAX_JSON_BYTES:,} "
                                  f"a JSON file here may have")
        raw = path.read_bytes()
    except OSError as e:
        raise FileFormatError(f"{path}: cannot read it ({e.strerror})") from None
    text = _decode_utf8(raw, path, 1)
    try:
        doc = json.loads(text, object_pairs_hook=_unique_keys, parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise FileFormatError(f"{path}: not valid JSON ({e})") from None
    except _JsonRefusal as e:
        raise FileFormatError(f"{path}: {e}") from None
    except ValueError as e:                     # e.g. an integer of more than 4300 digits
        raise FileFormatError(f"{path}: not usable JSON ({e})") from None
    except RecursionError:
        raise FileFormatError(f"{path}: nested too deeply") from None
    if not isinstance(doc, dict):
        raise FileFormatError(f"{path}: expected a JSON object")
    return doc


class _JsonRefusal(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _JsonRefusal(f"key {k!r} appears twice in one object (which one wins is "
                               f"not defined)")
        out[k] = v
    return out


def _no_constant(name: str) -> Any:
    raise _JsonRefusal(f"{name} is not valid JSON (only finite numbers)")


def _json_str(doc: Mapping[str, Any], key: str, path: Path) -> str:
    v = doc[key]
    if not isinstance(v, str):
        raise FileFormatError(f"{path}: {key!r} must be a string, got {_short(v)}")
    return v


def _json_number(doc: Mapping[str, Any], key: str, path: Path, unit: str) -> float:
    v = doc[key]
    try:
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    except OverflowError:                       # an integer beyond any float
        ok = False
    if not ok:
        raise FileFormatError(f"{path}: {key!r} must be a number ({unit}), got {_short(v)}")
    return float(v)


def _json_object(doc: Mapping[str, Any], key: str, path: Path) -> dict[str, Any]:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise FileFormatError(f"{path}: {key!r} must be a JSON object, got {_short(v)}")
    return v


def _short(v: Any, limit: int = 40) -> str:
    """A value as JSON, cut to ``limit`` characters (messages stay one line)."""
    try:
        s = json.dumps(v, ensure_ascii=False)
    except (TypeError, ValueError):
        s = f"<{type(v).__name__}>"
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _count(n: int) -> str:
    """A whole number with thousands separators, or its order of magnitude if it is huge."""
    digits = len(str(n))
    return f"{n:,}" if digits <= 15 else f"about 10^{digits - 1}"


def _decode_utf8(raw: bytes, path: Path, first_line: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = first_line + raw.count(b"\n", 0, e.start)
        col = e.start - raw.rfind(b"\n", 0, e.start)
        raise FileFormatError(f"{path}:{line}: not UTF-8 text (byte 0x{raw[e.start]:02x} at "
                              f"column {col})") from None


# -------------------------------------------------------------------------------- the CSV
class _CsvReader:
    """A numeric CSV read in blocks of whole lines, every byte hashed (SHA-256) as it is read.

    The header is read on construction (refused: empty file, non-UTF-8, a line longer than
    1 MiB, a column name twice). :meth:`blocks` then parses the rows: a fast path
    (``numpy.loadtxt``, C) per block, and the careful row-by-row parser only when the fast
    path fails or finds a non-finite value, so bad files get messages naming line and column.
    """

    def __init__(self, path: Path, strip_bom: bool = False) -> None:
        self.path = path
        try:
            self._f = open(path, "rb")
        except OSError as e:
            raise FileFormatError(f"{path}: cannot read it ({e.strerror})") from None
        try:
            self._digest = hashlib.sha256()
            first = self._f.readline(_MAX_LINE_BYTES + 1)
            self._digest.update(first)
            if not first:
                raise FileFormatError(f"{path}: empty file, expected a header row")
            if len(first) > _MAX_LINE_BYTES:
                raise FileFormatError(f"{path}:1: header longer than {_MAX_LINE_BYTES:,} bytes")
            text = _decode_utf8(first, path, 1)
            if strip_bom:
                text = text.removeprefix("\ufeff")
            try:
                self.header = [h.strip() for h in next(csv.reader([text]), [])]
            except csv.Error as e:
                raise FileFormatError(f"{path}:1: not a CSV header ({e})") from None
            seen: dict[str, int] = {}
            for i, h in enumerate(self.header):
                if h in seen:
                    raise FileFormatError(
                        f"{path}:1: column {h!r} appears twice in the header (columns "
                        f"{seen[h] + 1} and {i + 1}); which one to use is not defined")
                seen[h] = i
        except BaseException:
            self._f.close()
            raise

    def blocks(self) -> Iterator[tuple[int, bytes, np.ndarray]]:
        """Yield ``(first line number, block bytes, rows (r, C))`` for each block of lines;
        blank lines are skipped. Raises FileFormatError on the first bad row."""
        lineno, rest = 2, b""
        while True:
            chunk = self._f.read(_CHUNK_BYTES)
            self._digest.update(chunk)
            buf = rest + chunk if rest else chunk
            if chunk:
                cut = buf.rfind(b"\n") + 1
                block, rest = buf[:cut], buf[cut:]
                if len(rest) > _MAX_LINE_BYTES:
                    line = lineno + block.count(b"\n")
                    raise FileFormatError(f"{self.path}:{line}: line longer than "
                                          f"{_MAX_LINE_BYTES:,} bytes")
            else:
                block, rest = buf, b""
            if block:
                unterminated = not block.endswith(b"\n")
                yield lineno, block, _parse_block(block, self.path, self.header, lineno,
                                                  unterminated)
                lineno += block.count(b"\n")
            if not chunk:
                return

    def hexdigest(self) -> str:
        """SHA-256 of every byte read so far (the whole file once :meth:`blocks` is done)."""
        return self._digest.hexdigest()

    def close(self) -> None:
        self._f.close()


def _parse_block(block: bytes, path: Path, header: list[str], lineno: int,
                 unterminated: bool) -> np.ndarray:
    """Rows of one block of whole lines, shape (r, len(header)); FileFormatError on bad data."""
    text = _decode_utf8(block, path, lineno)
    ncol = len(header)
    if block.isspace():
        return np.empty((0, ncol))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # bytes, not text: a StringIO would hold 4 bytes a character
            a = np.loadtxt(io.BytesIO(block), delimiter=",", comments=None, ndmin=2,
                           dtype=float, encoding="latin1")
        if a.shape[1] == ncol and np.isfinite(a).all():
            return a
    except ValueError:
        pass
    last = lineno + text.count("\n") if unterminated else None
    return _parse_rows_carefully(text, path, header, lineno, last)


def _parse_rows_carefully(text: str, path: Path, header: list[str], lineno: int,
                          unterminated_line: int | None) -> np.ndarray:
    """The slow parser: row by row, naming the line and column of the first bad field."""
    def fail(line: int, msg: str) -> FileFormatError:
        if line == unterminated_line:
            msg += " (the file ends in this line without a newline: is it truncated?)"
        return FileFormatError(f"{path}:{line}: {msg}")

    rows: list[list[float]] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as e:                   # e.g. a field beyond csv's size limit
            raise fail(lineno - 1 + max(reader.line_num, 1), f"not a CSV row ({e})") from None
        line = lineno - 1 + reader.line_num
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise fail(line, f"{len(row)} fields, header has {len(header)}")
        vals = []
        for c, h in zip(row, header):
            try:
                if not _NUMBER.fullmatch(c):
                    raise ValueError(c)
                v = float(c)
            except ValueError:
                raise fail(line, f"column {h!r} is not a number: {c!r}") from None
            if not math.isfinite(v):
                raise fail(line, f"column {h!r} is not finite: {v}")
            vals.append(v)
        rows.append(vals)
    return np.asarray(rows, dtype=float).reshape(-1, len(header))


def _line_of_row(block: bytes, lineno: int, k: int) -> int:
    """File line of the row with index ``k`` (0-based, blank lines skipped) in ``block``."""
    seen = 0
    for i, raw in enumerate(block.split(b"\n")):
        if raw.strip():
            if seen == k:
                return lineno + i
            seen += 1
    return lineno + block.count(b"\n")


def _lines_of_rows(block: bytes, lineno: int, n: int) -> np.ndarray:
    """File line of each of the ``n`` rows in ``block`` (blank lines skipped)."""
    total = block.count(b"\n") + (0 if block.endswith(b"\n") else 1)
    if total == n:                      # no blank lines: consecutive
        return np.arange(lineno, lineno + n)
    # the rows the careful parser skips: blank, or every field blank ("," or '"",""')
    return np.array([lineno + i for i, raw in enumerate(block.split(b"\n"))
                     if raw.replace(b",", b"").replace(b'"', b"").strip()])


@overload
def read_numeric_csv(path: str | Path, max_rows: int | None = ...,
                     lines: Literal[False] = ...,
                     check_header: Callable[[list[str]], None] | None = ...
                     ) -> tuple[list[str], np.ndarray]: ...
@overload
def read_numeric_csv(path: str | Path, max_rows: int | None = ..., *,
                     lines: Literal[True],
                     check_header: Callable[[list[str]], None] | None = ...
                     ) -> tuple[list[str], np.ndarray, np.ndarray]: ...
def read_numeric_csv(path: str | Path, max_rows: int | None = None, lines: bool = False,
                     check_header: Callable[[list[str]], None] | None = None) -> Any:
    """Read a UTF-8 CSV with one header row and numeric rows; returns (header, data (N, C)),
    and with ``lines`` the file line of each row (N,), since blank lines are skipped.
    ``check_header`` is called with the header before any row is parsed (a wrong header
    then gets its own message, not a row's parse error).

    A leading byte-order mark is ignored. Raises :class:`FileFormatError` naming the file,
    the line and the column on bad data (non-UTF-8 bytes, a column name twice, a wrong number
    of fields, a non-number, NaN or infinity), and beyond ``max_rows`` data rows (reading
    stops there).
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{str(path)!r} does not exist")
    reader = _CsvReader(path, strip_bom=True)
    parts: list[np.ndarray] = []
    where: list[np.ndarray] = []
    k = 0
    try:
        if check_header is not None:
            check_header(reader.header)
        for lineno, block, a in reader.blocks():
            if max_rows is not None and k + a.shape[0] > max_rows:
                line = _line_of_row(block, lineno, max_rows - k)
                raise FileFormatError(f"{path}:{line}: more than the {max_rows:,} data rows "
                                      f"allowed (reading stopped here)")
            if a.shape[0]:
                parts.append(a)
                if lines:
                    where.append(_lines_of_rows(block, lineno, a.shape[0]))
            k += a.shape[0]
    finally:
        reader.close()
    if not parts:
        raise FileFormatError(f"{path}: no data rows")
    data = parts[0] if len(parts) == 1 else np.concatenate(parts)
    if lines:
        return reader.header, data, np.concatenate(where)
    return reader.header, data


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


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m planners.plan --resave DIR...``: record samples, sha256 and units in plan
    folders written before they were (see :func:`resave_legacy`)."""
    import argparse

    from models.entry_point import run_program
    prog = "python -m planners.plan"
    ap = argparse.ArgumentParser(prog=prog, description=main.__doc__)
    ap.add_argument("--resave", nargs="+", type=Path, required=True, metavar="DIR",
                    help="plan folders to load (units inferred) and write again")
    args = ap.parse_args(argv)

    def resave_all() -> int:
        for d in args.resave:
            plan = resave_legacy(d)
            units = ", ".join(f"{k} {u}" for k, u in plan.units.items())
            print(f"{d}: {plan.n:,} samples re-saved with units {units}")
        return 0

    return run_program(prog, resave_all)


if __name__ == "__main__":
    raise SystemExit(main())
