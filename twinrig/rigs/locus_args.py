"""The ``--locus`` options every cooperative rig's ``plan`` takes, and their resolution.

:func:`add_locus_arguments` adds ``--locus {s,v,FILE.csv,FILE.svg,FILE.dxf}`` and the options
of user loci (``--units``, ``--corner-radius``, ``--corner-angle``, ``--fit-tol``, ``--smooth``,
``--contour``, ``--layer``, ``--gap-tol``); :func:`locus_from_args` builds the locus they name;
:func:`check_locus_size` refuses a locus that cannot fit the rig at all and names the likely
unit mistake.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from models.errors import FileFormatError, ParameterError
from planners.locus import UNITS, Locus, csv_locus, s_locus, v_locus

if TYPE_CHECKING:
    from models.arm import DualArmParams
    from models.gantry import DualGantryParams

#: What ``--locus`` accepts besides the built-in names, by file suffix.
FILE_KINDS = (".csv", ".svg", ".dxf")


def add_locus_arguments(p: argparse.ArgumentParser) -> None:
    """``--locus`` and the options of loci from files (see the README's "Loci")."""
    p.add_argument("--locus", default="s", metavar="{s,v,FILE.csv,FILE.svg,FILE.dxf}",
                   help="objective locus: the S (SPEC §1.4), the V (§1.3), a CSV of points "
                        "(header x,y; a smooth curve except where it turns sharply) or a "
                        "contour of an SVG or DXF drawing; taken relative to its start "
                        "(default s)")
    g = p.add_argument_group("loci from files (--locus FILE)")
    g.add_argument("--units", choices=tuple(UNITS), default=None,
                   help="unit of the file's numbers (default: m for CSV, the drawing's own for "
                        "SVG/DXF)")
    g.add_argument("--corner-radius", type=float, default=0.005, metavar="M",
                   help="radius of the arc that rounds each corner, m (default 0.005)")
    g.add_argument("--corner-angle", type=float, default=30.0, metavar="DEG",
                   help="CSV: a vertex turning by more than this is a corner, degrees "
                        "(default 30)")
    g.add_argument("--fit-tol", type=float, default=1e-6, metavar="M",
                   help="largest distance of the clothoid spline from the fitted curve, m "
                        "(default 1e-6)")
    g.add_argument("--smooth", type=float, default=0.0, metavar="M",
                   help="CSV: 0 puts the curve through every point; > 0 fits a smoothing "
                        "spline whose RMS distance from the points is about M, m, for noisy "
                        "measured points (default 0)")
    g.add_argument("--contour", type=int, default=None, metavar="INDEX",
                   help="SVG/DXF: which contour, when the drawing holds several")
    g.add_argument("--layer", default=None, metavar="NAME",
                   help="SVG/DXF: use only the pieces on this layer (SVG: Inkscape layer label "
                        "or element id)")
    g.add_argument("--gap-tol", type=float, default=1e-5, metavar="M",
                   help="SVG/DXF: largest gap between pieces chained into one contour, m "
                        "(default 1e-5)")


def locus_from_args(args: argparse.Namespace) -> Locus:
    """The locus ``args.locus`` names (s, v or a CSV/SVG/DXF file), with the file options."""
    name = str(args.locus)
    if name == "s":
        return s_locus(getattr(args, "radius", 0.01))
    if name == "v":
        return v_locus()
    path = Path(name)
    suffix = path.suffix.lower()
    if suffix not in FILE_KINDS:
        raise ParameterError(f"--locus must be s, v or a CSV (header x,y), SVG or DXF file, got "
                             f"{name!r}")
    if not path.is_file():
        raise FileFormatError(f"--locus {name!r} does not exist (expected s, v or a CSV, SVG or "
                              "DXF file)")
    g = getattr
    angle = math.radians(float(g(args, "corner_angle", 30.0)))
    tol = float(g(args, "fit_tol", 1e-6))
    radius = float(g(args, "corner_radius", 0.005))
    units = g(args, "units", None)
    if suffix == ".csv":
        return csv_locus(path, radius, units=units or "m", corner_angle=angle, fit_tol=tol,
                         smooth=float(g(args, "smooth", 0.0)))
    from planners.locus_cad import cad_locus
    from planners.locus_fit import FitSettings

    try:
        settings = FitSettings(corner_angle=angle, corner_radius=radius, tol=tol)
    except ParameterError as e:
        raise ParameterError(f"--locus {name}: {e}") from None
    return cad_locus(path, settings, units=units, contour=g(args, "contour", None),
                     layer=g(args, "layer", None), gap_tol=float(g(args, "gap_tol", 1e-5)))


def locus_span(locus: Locus) -> tuple[float, float]:
    """Width and height of the locus's bounding box, m (from 2000 samples and every piece
    end)."""
    pts = locus.sample(2000)
    ext = np.ptp(pts, axis=0)
    return float(ext[0]), float(ext[1])


#: a locus from a file spanning less than this, m, is refused as a likely unit mistake (a
#: drawing in metres read in millimetres: a 20 mm circle became one of 20 µm, and planned)
MIN_SPAN = 1e-4


def _unit_hint(w: float, h: float, units: str | None, room: tuple[float, float]) -> str:
    """"; is it in U? use --units U" for the first unit (m, mm, cm, in, um) in which the
    file's numbers give a span within ``room`` and at least :data:`MIN_SPAN`; for a drawing
    read in its own units, a word to check them."""
    if units == "drawing":
        return "; check the drawing's units, or give them with --units"
    if units not in UNITS:
        return ""
    names = {"m": "metres", "mm": "millimetres", "cm": "centimetres", "in": "inches",
             "um": "micrometres"}
    for u in ("m", "mm", "cm", "in", "um"):
        k = UNITS[u] / UNITS[units]
        if u != units and w * k <= room[0] and h * k <= room[1] and max(w, h) * k >= MIN_SPAN:
            return f"; is it in {names[u]}? use --units {u}"
    return ""


def check_locus_size(locus: Locus, room: tuple[float, float], what: str) -> None:
    """Refuse a locus whose span exceeds ``room`` (width, height, m) — the most relative motion
    the rig can make — or, read from a file, is under :data:`MIN_SPAN`, naming the likely unit
    mistake (a drawing in millimetres read as metres, or the other way)."""
    w, h = locus_span(locus)
    src = (locus.params.get("source") or {}) if isinstance(locus.params, dict) else {}
    units = src.get("units")
    if src and max(w, h) < MIN_SPAN:     # a file's locus this small is a unit mistake
        read = "the drawing's units" if units == "drawing" else units
        raise ParameterError(f"the locus {locus.name!r} spans {w * 1e3:.3g} × {h * 1e3:.3g} mm "
                             f"(read in {read}) — smaller than {MIN_SPAN * 1e3:g} mm, too small "
                             f"to be meant for these rigs{_unit_hint(w, h, units, room)}")
    if w <= room[0] * (1 + 1e-9) and h <= room[1] * (1 + 1e-9):
        return
    raise ParameterError(f"the locus {locus.name!r} spans {w:.4g} × {h:.4g} m — larger than "
                         f"{what} ({room[0]:.3g} × {room[1]:.3g} m)"
                         f"{_unit_hint(w, h, units if src else None, room)}")


def gantry_room(rig: "DualGantryParams") -> tuple[float, float]:
    """The most relative motion two gantries can make per axis: both travels together, m."""
    def width(ax: str) -> float:
        return sum(rig.robot(g).joint_range(ax)[1] - rig.robot(g).joint_range(ax)[0]
                   for g in ("A", "B"))
    return width("x"), width("y")


def arms_room(rig: "DualArmParams") -> tuple[float, float]:
    """The most relative motion two arms can make per axis: both workspaces' diameters, m."""
    r = 2.0 * (rig.a.reach + rig.b.reach)
    return r, r

