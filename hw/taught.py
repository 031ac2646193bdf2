"""Taught data: a plan as the file a controller that plays set-points from a file takes.

At the plan's sampling time, one row per sample: ``k``, ``t`` and every commanded joint, in SI
units (rad, m) or in encoder pulses. Pulses use the conversion factor of Appendix C,

    CF_i = N · N_i / (2π)   pulse/rad     # eq. C.1

with N = 8192 pulse/rev (Table C.1) and the joint's gear ratio N_i (Performer joints 2 and 3:
160, 160; the belt: 1); a gantry axis uses N / lead pulse/m (ball screw, lead 10 mm by
default). Each sample's count is rounded (to nearest, ties to even) from its exact absolute
value u_k · CF, never accumulated from increments, so no rounding error builds up: every
count is within half a pulse of the exact value.

File layout (CSV; the ``#`` comment lines first unless ``header_comments=False``, for CSV
readers that take them as data)::

    # twinrig taught data
    # rig: belt; planner: ...; sampling time: 0.000125 s; samples: 2226
    # units: pulses
    # belt.motor: pulse; CF = 1303.797... pulse/rad (eq. C.1)
    k,t,belt.motor
    0,0,0
    ...

and always the same metadata in a sidecar JSON beside it, ``<file>.json`` (``arms.csv`` →
``arms.csv.json``, :func:`sidecar_path`): ``format``, ``rig``, ``planner``,
``sampling_time_s``, ``samples``, ``units``, ``columns``, per joint its column unit and
conversion factor, and the software versions. :func:`read_taught` reads either form.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hw.limits import command_matrix
from hw.rigs import RigSpec
from models.errors import FileFormatError, ParameterError
from models.provenance import software_versions
from models.validate import positive
from planners.plan import Plan

UNITS = ("si", "pulses")


@dataclass(frozen=True)
class TaughtData:
    """A plan converted to taught data.

    Attributes:
        joints: joint names (rig order). units: ``si`` or ``pulses``. ts: sampling time, s.
        values: (N, n_joints) rad/m (si) or whole pulses (int64).
        factors: pulse per unit of each joint (used for pulses).
    """

    joints: tuple[str, ...]
    units: str
    ts: float
    values: np.ndarray
    factors: tuple[float, ...]


def conversion_factors(spec: RigSpec, overrides: dict[str, float] | None = None) -> tuple[float, ...]:
    """CF of every commanded joint, pulse/rad or pulse/m (eq. C.1), with overrides by name."""
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(spec.joints)
    if unknown:
        raise ParameterError(f"conversion factor given for unknown joints {sorted(unknown)}; "
                             f"rig {spec.name!r} joints: {list(spec.joints)}")
    out = []
    for j in spec.joints:
        unit = "m" if _is_linear(spec, j) else "rad"
        cf = overrides.get(j, spec.encoder(j).counts_per_unit)
        out.append(positive(f"conversion factor of {j}", cf, f"pulse/{unit}"))
    return tuple(out)


def to_taught(plan: Plan, spec: RigSpec, units: str = "si",
              factors: dict[str, float] | None = None) -> TaughtData:
    """Convert ``plan`` to taught data for ``spec`` (rig joint order)."""
    if units not in UNITS:
        raise ParameterError(f"units must be one of {list(UNITS)}, got {units!r}")
    u = command_matrix(spec, plan.joints, plan.commands())
    cf = conversion_factors(spec, factors)
    if units == "pulses":
        exact = u * np.array(cf)
        if np.any(np.abs(exact) >= 2**62):
            raise ParameterError("pulse counts do not fit 64-bit integers")
        vals = np.rint(exact).astype(np.int64)  # absolute count per sample, rounded once
    else:
        vals = u.copy()
    return TaughtData(spec.joints, units, plan.ts, vals, cf)


#: The first comment line and the sidecar's ``format``.
FORMAT = "twinrig taught data"


def sidecar_path(path: str | Path) -> Path:
    """The sidecar JSON of a taught-data file: ``<file>.json`` beside it."""
    p = Path(path)
    return p.with_name(p.name + ".json")


def taught_metadata(data: TaughtData, plan: Plan | None = None,
                    spec: RigSpec | None = None) -> dict[str, Any]:
    """What the header comments and the sidecar JSON say about ``data``."""
    joints = []
    for j, cf in zip(data.joints, data.factors):
        unit = "m" if spec is not None and _is_linear(spec, j) else "rad"
        joints.append({"name": j, "unit": "pulse" if data.units == "pulses" else unit,
                       "cf": cf, "cf_unit": f"pulse/{unit}"})
    return {"format": FORMAT, "rig": spec.name if spec else (plan.rig if plan else None),
            "planner": plan.planner if plan else None, "sampling_time_s": data.ts,
            "samples": int(data.values.shape[0]), "units": data.units,
            "columns": ["k", "t", *data.joints], "joints": joints,
            "versions": software_versions()}


def write_taught(data: TaughtData, path: str | Path, plan: Plan | None = None,
                 spec: RigSpec | None = None, header_comments: bool = True) -> Path:
    """Write taught data as the CSV of the module docstring (the ``#`` lines only with
    ``header_comments``) and its sidecar JSON (:func:`sidecar_path`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = data.values.shape[0]
    meta = taught_metadata(data, plan, spec)
    lines = []
    if header_comments:
        lines = [f"# {FORMAT}",
                 f"# rig: {meta['rig'] or '?'}; planner: {meta['planner'] or '?'}; sampling "
                 f"time: {data.ts:.17g} s; samples: {n}",
                 f"# units: {data.units}"]
        for jm in meta["joints"]:
            lines.append(f"# {jm['name']}: {jm['unit']}; CF = {jm['cf']:.17g} {jm['cf_unit']} "
                         f"(eq. C.1)")
    lines.append(",".join(meta["columns"]))
    sidecar_path(path).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    with open(path, "w", newline="") as f:
        f.write("\n".join(lines) + "\n")
        for k in range(n):
            if data.units == "pulses":
                row = [str(int(x)) for x in data.values[k]]
            else:
                row = [repr(float(x)) for x in data.values[k]]
            f.write(f"{k},{k * data.ts:.17g},{','.join(row)}\n")
    return path


def _is_linear(spec: RigSpec, joint: str) -> bool:
    return spec.limit(joint).unit == "m"


def _sidecar_fields(path: Path) -> dict[str, str]:
    """The sidecar's metadata as the comment fields :func:`read_taught` returns (``rig``,
    ``planner``, ``sampling time``, ``samples``, ``units``, ``<joint>``), or {} if none."""
    sc = sidecar_path(path)
    if not sc.is_file():
        return {}
    try:
        doc = json.loads(sc.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FileFormatError(f"{sc}: not valid JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FileFormatError(f"{sc}: not the sidecar of a taught-data file (no "
                              f"\"format\": \"{FORMAT}\")")
    out = {"rig": str(doc.get("rig")), "planner": str(doc.get("planner")),
           "sampling time": f"{doc.get('sampling_time_s')} s", "samples": str(doc.get("samples")),
           "units": str(doc.get("units"))}
    for jm in doc.get("joints") or []:
        if isinstance(jm, dict) and "name" in jm:
            out[str(jm["name"])] = str(jm.get("unit"))
    return out


def read_taught(path: str | Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read a taught-data file, with or without its ``#`` header comments: (metadata fields
    — from the comments, else from the sidecar JSON —, header, data (N, columns))."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"taught data {str(path)!r} does not exist")
    meta: dict[str, str] = {}
    header: list[str] = []
    rows = []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            body = line[1:].strip()
            for part in body.split(";"):
                if ":" in part:
                    k, v = part.split(":", 1)
                    meta[k.strip()] = v.strip()
        elif not header:
            header = line.split(",")
        elif line.strip():
            rows.append([float(x) for x in line.split(",")])
    if not header:
        raise FileFormatError(f"{path}: no header row")
    if not meta:
        meta = _sidecar_fields(path)
    return meta, header, np.array(rows, float)
