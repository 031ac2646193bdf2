"""Taught data: a plan as the file a controller that plays set-points from a file takes.

At the plan's sampling time, one row per sample: ``k``, ``t`` and every commanded joint, in SI
units (rad, m) or in encoder pulses. Pulses use the conversion factor of Appendix C,

    CF_i = N · N_i / (2π)   pulse/rad     # eq. C.1

with N = 8192 pulse/rev (Table C.1) and the joint's gear ratio N_i (Performer joints 2 and 3:
160, 160; the belt: 1); a gantry axis uses N / lead pulse/m (ball screw, lead 10 mm by
default). Each sample's count is rounded (to nearest, ties to even) from its exact absolute
value u_k · CF, never accumulated from increments, so no rounding error builds up: every
count is within half a pulse of the exact value.

File layout (CSV with ``#`` comment lines first)::

    # twinrig taught data
    # rig: belt; planner: ...; sampling time: 0.000125 s; samples: 2226
    # units: pulses
    # belt.motor: CF = 1303.797... pulse/rad (8192 pulse/rev, gear 1)
    k,t,belt.motor
    0,0,0
    ...
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw.limits import command_matrix
from hw.rigs import RigSpec
from models.errors import FileFormatError, ParameterError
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


def write_taught(data: TaughtData, path: str | Path, plan: Plan | None = None,
                 spec: RigSpec | None = None) -> Path:
    """Write taught data as the CSV of the module docstring."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = data.values.shape[0]
    lines = ["# twinrig taught data",
             f"# rig: {spec.name if spec else (plan.rig if plan else '?')}; planner: "
             f"{plan.planner if plan else '?'}; sampling time: {data.ts:.17g} s; samples: {n}",
             f"# units: {data.units}"]
    for j, cf in zip(data.joints, data.factors):
        unit = "m" if spec is not None and _is_linear(spec, j) else "rad"
        lines.append(f"# {j}: {'pulse' if data.units == 'pulses' else unit}"
                     f"; CF = {cf:.17g} pulse/{unit} (eq. C.1)")
    lines.append(",".join(["k", "t", *data.joints]))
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


def read_taught(path: str | Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read a taught-data file: (comment fields, header, data (N, columns))."""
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
    return meta, header, np.array(rows, float)
