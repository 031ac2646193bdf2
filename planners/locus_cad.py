"""Loci from CAD drawings: SVG paths and DXF entities chained into one contour.

What is read (everything converted to metres, y up):

- **SVG** (``svgelements``, transforms applied): every shape's path segments — lines, circular
  and elliptical arcs, quadratic and cubic Béziers (``<rect>``, ``<circle>``, ``<polyline>``…
  are paths too). Units: the document's user units through its ``width``/``height`` and
  ``viewBox`` (96 px per inch when it states none); ``units`` overrides them (the user units
  are then taken to be that unit). SVG's y axis points down and is flipped.
- **DXF** (``ezdxf``, modelspace): LINE, ARC, CIRCLE, LWPOLYLINE (bulges are arcs), SPLINE,
  ELLIPSE, in the XY plane (an extrusion of (0, 0, −1) mirrors x, as DXF's OCS says). Units:
  the header's ``$INSUNITS``; a drawing that states none (0) needs ``units``.
- **Layers**: a DXF entity's layer; an SVG element's Inkscape layer label (``inkscape:label``
  of its layer group), else its id — ``layer`` matches either.

Exact lines stay lines and exact circular arcs stay arcs (Locus primitives); Béziers, splines
and ellipses become clothoid splines (curvature continuous) within the fit tolerance
(:func:`planners.locus_fit.fit_clothoids`).
Pieces are chained end to start (reordered and reversed as needed) when their ends lie within
``gap_tol`` (default 10 µm); a contour whose open end lies within 2 % of its size of another
end, but farther than ``gap_tol``, is an error naming both places. A junction where the tangent
turns is rounded with ``corner_radius`` (as a CSV's corners). A file with several contours
needs ``contour`` (index) or ``layer``; otherwise :class:`FileFormatError` lists them.

``svgelements`` and ``ezdxf`` are the optional extra ``[cad]``, imported only here, only when
a drawing is read.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import FileFormatError, ParameterError
from models.validate import positive
from planners.locus import UNITS, Locus, unit_scale
from planners.locus_fit import (BezierCurve, EllipseCurve, FitSettings, FunctionCurve,
                                ReversedCurve, Seg, chain_to_locus, fit_clothoids, join_with_corners,
                                self_contacts)

#: Default largest gap between two pieces that are chained, m.
GAP_TOL = 1e-5
#: A junction turning by less than this (rad) is smooth in a drawing (no rounding arc).
CAD_SMOOTH_TOL = 1e-6
#: DXF $INSUNITS codes → metres (0: unitless).
INSUNITS = {1: 0.0254, 2: 0.3048, 3: 1609.344, 4: 1e-3, 5: 1e-2, 6: 1.0, 7: 1e3,
            8: 0.0254e-6, 9: 0.0254e-3, 10: 0.9144, 11: 1e-10, 12: 1e-9, 13: 1e-6, 14: 0.1,
            15: 10.0, 16: 100.0, 17: 1e9, 18: 1.495978707e11, 19: 9.4607304725808e15,
            20: 3.0856775814913673e16, 21: 1200.0 / 3937.0}


def _need(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise FileFormatError(f"reading a CAD locus needs {module}: pip install 'twinrig[cad]'") \
            from None


@dataclass
class Piece:
    """One drawing entity: an exact line/arc (``seg``) or a smooth curve (``curve``), in m."""

    label: str
    layer: str
    seg: Seg | None = None
    curve: Any = None
    reversed_: bool = False
    alt: str = ""           #: another name ``--layer`` matches (an SVG element's id)
    retracted: int = 0      #: Bézier handles found on their end point and moved off it
    hidden: bool = False    #: on a layer that is off or frozen (read only if --layer names it)
    z: float = 0.0          #: height of a DXF entity's plane, m (WCS z)

    def endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        if self.seg is not None:
            return np.asarray(self.seg.start, dtype=float), np.asarray(self.seg.end, dtype=float)
        p, _, _ = self.curve.eval(np.array([self.curve.u0, self.curve.u1]))
        return p[0], p[1]

    def flipped(self) -> "Piece":
        if self.seg is not None:
            return Piece(self.label, self.layer, seg=self.seg.reversed(),
                         reversed_=not self.reversed_, alt=self.alt)
        return Piece(self.label, self.layer, curve=ReversedCurve(self.curve),
                     reversed_=not self.reversed_, alt=self.alt)

    def length(self) -> float:
        if self.seg is not None:
            return self.seg.length
        p, _, _ = self.curve.eval(np.linspace(self.curve.u0, self.curve.u1, 257))
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


@dataclass
class Contour:
    """Pieces chained end to start."""

    pieces: list[Piece] = field(default_factory=list)

    @property
    def start(self) -> np.ndarray:
        return self.pieces[0].endpoints()[0]

    @property
    def end(self) -> np.ndarray:
        return self.pieces[-1].endpoints()[1]

    @property
    def layer(self) -> str:
        return ",".join(sorted({p.layer for p in self.pieces}))

    def length(self) -> float:
        return sum(p.length() for p in self.pieces)

    def closed(self, tol: float) -> bool:
        return bool(np.hypot(*(self.end - self.start)) <= tol) and len(self.pieces) >= 1

    def size(self) -> float:
        pts = np.array([q for p in self.pieces for q in p.endpoints()])
        return float(np.hypot(*(pts.max(axis=0) - pts.min(axis=0))))


# --------------------------------------------------------------------------- pieces
def _arc_seg(centre: np.ndarray, radius: float, a0: float, sweep: float) -> Seg:
    """A circular arc around ``centre`` from angle ``a0`` sweeping ``sweep`` (signed, rad)."""
    start = centre + radius * np.array([math.cos(a0), math.sin(a0)])
    heading = a0 + math.copysign(0.5 * math.pi, sweep)
    return Seg(start, heading, math.copysign(1.0 / radius, sweep), abs(sweep) * radius)


def _elliptical_arc(c: np.ndarray, a: np.ndarray, b: np.ndarray, start: np.ndarray,
                    end: np.ndarray, sweep: float, where: str) -> EllipseCurve:
    """c + cos t·a + sin t·b from ``start`` to ``end`` (m, y flipped), sweeping ``sweep`` rad
    of the parameter t. a and b are the images of the arc's semi-axes, conjugate
    semi-diameters of the drawn ellipse: an affine transform (a skew, a scale after a
    rotation) keeps t, so t at the start comes from solving [a b]·(cos t, sin t) = start − c,
    not from the axes' angles (which a skew does not keep: such arcs were refused as "cannot
    parameterise"). Under a mirroring transform svgelements reverses the sweep; the images'
    handedness (the cross product of a and b) tells it, and a half ellipse, which reaches its
    end either way, was read on the wrong side before."""
    M = np.column_stack([a, b])
    if abs(float(np.linalg.det(M))) <= 1e-12 * float(np.dot(a, a) + np.dot(b, b)):
        raise FileFormatError(f"{where}: the elliptical arc is flattened to a line by its "
                              f"transform")
    cs = np.linalg.solve(M, start - c)
    t0 = math.atan2(float(cs[1]), float(cs[0]))
    size = float(np.hypot(*a) + np.hypot(*b))
    # the semi-axes' images keep their handedness unless the transform mirrors (sign of its
    # determinant; y is flipped here once more), and svgelements then reverses the sweep
    mirrored = float(a[0] * b[1] - a[1] * b[0]) > 0.0
    for sw in ((-sweep, sweep) if mirrored else (sweep, -sweep)):
        # the fit needs t increasing: a negative sweep is the same arc with b → −b, t → −t
        cur = (EllipseCurve(tuple(c), tuple(a), tuple(b), t0, t0 + sw) if sw > 0 else
               EllipseCurve(tuple(c), tuple(a), tuple(-b), -t0, -t0 - sw))
        ends = cur.eval(np.array([cur.u0, cur.u1]))[0]
        if max(np.hypot(*(ends[0] - start)), np.hypot(*(ends[1] - end))) <= 1e-6 * size:
            return cur
    raise FileFormatError(f"{where}: the elliptical arc's ends do not lie on its ellipse "
                          f"(start {start.tolist()} m, end {end.tolist()} m): it cannot be "
                          f"parameterised; convert it to a path of Béziers in the drawing")


def _line_seg(p: np.ndarray, q: np.ndarray) -> Seg | None:
    d = q - p
    L = float(np.hypot(*d))
    return Seg(p.copy(), math.atan2(d[1], d[0]), 0.0, L) if L > 0 else None


#: a Bézier handle within this share of the curve's size of its end point is retracted
RETRACTED_HANDLE = 1e-9
#: how far a retracted handle is moved off its end point, m: the curve moves by at most 4/9
#: of it (the largest cubic Bernstein weight), well within the fit tolerance
HANDLE_NUDGE = 1e-6


def _unretract(c: np.ndarray, end: int, inner: int, far: int, tol: float, shift: float) -> bool:
    """Move control point ``inner`` of ``c`` (k, 2) m off the end point ``end`` when it lies
    within ``tol`` of it (a zero tangent there): by ``shift`` (at most 5 % of the way) towards
    control point ``far``, along the curve's limit tangent. Whether it moved (in place)."""
    if float(np.hypot(*(c[inner] - c[end]))) > tol:
        return False
    w = c[far] - c[end]
    lw = float(np.hypot(*w))
    if lw <= tol:
        return False                 # nothing to point the tangent at: a cusp, left to the fit
    c[inner] = c[end] + min(shift, 0.05 * lw) * w / lw
    return True


def _increasing(a: np.ndarray) -> bool:
    """Whether the 1-D Bézier of degree ≤ 3 with coefficients ``a`` never decreases on [0, 1]
    (its derivative, of degree ≤ 2, checked at both ends and at its vertex)."""
    e = np.diff(a)
    if e.size == 1:
        return bool(e[0] >= 0)
    if e.size == 2:
        return bool(min(e) >= 0)
    q2, q1, q0 = e[0] - 2 * e[1] + e[2], 2 * (e[1] - e[0]), e[0]   # q(t) ∝ the derivative
    vals = [e[0], e[2]]
    if q2 > 0 and 0 < -q1 / (2 * q2) < 1:
        t = -q1 / (2 * q2)
        vals.append(q2 * t * t + q1 * t + q0)
    return bool(min(vals) >= 0)


def _bezier_piece(label: str, layer: str, ctrl: np.ndarray, where: str) -> Piece:
    """The piece of one quadratic or cubic Bézier with control points ``ctrl`` (3 or 4, 2), m.

    Drawing programs write straight segments as Béziers with their handles on the end points
    (Inkscape after a path operation, most PDF and DXF converters): control points all on the
    chord, run forward, are read as the exact line. A cubic with one handle retracted onto
    its end point has a zero tangent there and unbounded curvature (κ ~ 1/√s); it is read
    with the handle moved :data:`HANDLE_NUDGE` off the end point towards the next control
    point, along the curve's limit tangent (the curve moves by at most 4/9 of that), and the
    piece counts it. A straight one that runs back along itself is refused (``where`` names
    the element); both handles of one end point on it stays a cusp, refused by the fit."""
    c = np.array(ctrl, dtype=float)
    size = max(float(np.ptp(c, axis=0).max()), 1e-300)
    d = c[-1] - c[0]
    chord = float(np.hypot(*d))
    if chord <= RETRACTED_HANDLE * size:     # back to its start: along its farthest point
        d = c[int(np.argmax(np.hypot(*(c - c[0]).T)))] - c[0]
        chord = float(np.hypot(*d))
    if chord > 0:
        u = d / chord
        off = (c - c[0]) @ np.array([-u[1], u[0]])
        if float(np.abs(off).max()) <= RETRACTED_HANDLE * size:
            if _increasing((c - c[0]) @ u):
                return Piece(label, layer, seg=_line_seg(c[0], c[-1]))
            raise FileFormatError(
                f"{where}: a straight Bézier from ({c[0][0]:.6g}, {c[0][1]:.6g}) to "
                f"({c[-1][0]:.6g}, {c[-1][1]:.6g}) m runs back along itself (a handle lies "
                f"beyond an end point, or it returns to its start): the motion would stop and "
                f"reverse there; draw it as lines (points in m, y up)")
    moved = 0
    if c.shape[0] == 4:
        moved = sum(_unretract(c, end, inner, far, RETRACTED_HANDLE * size, HANDLE_NUDGE)
                    for end, inner, far in ((0, 1, 2), (3, 2, 1)))
    return Piece(label, layer, curve=BezierCurve(c), retracted=moved)


_INKSCAPE_LABEL = "{http://www.inkscape.org/namespaces/inkscape}label"
_LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254, "pt": 0.0254 / 72,
                 "pc": 0.0254 / 6, "px": 0.0254 / 96, "": 0.0254 / 96}


def _physical_length(raw: str) -> float | None:
    """An SVG length such as ``"100mm"`` in metres (None: a percentage or unreadable)."""
    import re

    m = re.fullmatch(r"([0-9.eE+-]+)\s*([a-z]*)", raw)
    if not m or m.group(2) not in _LENGTH_UNITS:
        return None
    try:
        return float(m.group(1)) * _LENGTH_UNITS[m.group(2)]
    except ValueError:
        return None


def svg_pieces(path: Path, units: str | None) -> tuple[list[Piece], dict[str, int]]:
    """The pieces of every shape in an SVG file, m, y up, and how many elements of which
    other kind (text, images) were not read."""
    se = _need("svgelements")
    try:
        svg = se.SVG.parse(str(path), reify=True)
    except Exception as e:  # svgelements raises many types on a malformed file
        raise FileFormatError(f"{path}: not a readable SVG ({type(e).__name__}: {e})") from None
    # svgelements maps user units to px (96 per inch) through width/height and the viewBox;
    # the scale is taken from the document's own width (its unit converted here, exactly)
    vb = getattr(svg, "viewbox", None)
    upx = 1.0                                           # svgelements' px per user unit
    if vb is not None and getattr(vb, "width", None):
        upx = float(svg.width) / float(vb.width)
    if units is not None:
        scale = unit_scale(units) / upx
    else:
        raw = str(svg.values.get("width", "") or "").strip()
        w = _physical_length(raw)
        if w is not None and vb is not None and getattr(vb, "width", None):
            scale = w / float(vb.width) / upx           # metres per user unit / upx
        else:
            scale = 0.0254 / 96.0                       # CSS px
    def P(z: Any) -> np.ndarray:
        return np.array([float(z.x) * scale, -float(z.y) * scale])

    pieces: list[Piece] = []
    ignored: dict[str, int] = {}
    for ne, el in enumerate(svg.elements()):
        if not isinstance(el, se.Shape):
            if isinstance(el, (se.SVGText, se.SVGImage)):
                ignored[type(el).__name__] = ignored.get(type(el).__name__, 0) + 1
            continue
        if str(el.values.get("visibility", "")).strip() in ("hidden", "collapse"):
            # not drawn (svgelements already leaves out display:none, <defs> and clip paths)
            ignored["hidden shapes"] = ignored.get("hidden shapes", 0) + 1
            continue
        # the layer: Inkscape's layer label (inherited by the layer's elements), else the id
        ident = str(getattr(el, "id", None) or "")
        layer = str(el.values.get(_INKSCAPE_LABEL) or ident)
        n0 = len(pieces)
        for ns, sg in enumerate(el.segments()):
            label = f"{type(el).__name__} #{ne} segment {ns}"
            if isinstance(sg, se.Move) or sg.start is None or sg.end is None:
                continue
            if isinstance(sg, (se.Line, se.Close)):
                s = _line_seg(P(sg.start), P(sg.end))
                if s is not None:
                    pieces.append(Piece(label, layer, seg=s))
            elif isinstance(sg, se.Arc):
                c, a, b = P(sg.center), P(sg.prx) - P(sg.center), P(sg.pry) - P(sg.center)
                ra, rb = float(np.hypot(*a)), float(np.hypot(*b))
                st = P(sg.start)
                # a circle only if the axes' images stay equal *and* perpendicular (a shear can
                # keep their lengths: such an arc was read as a circle, 2.3 mm off)
                if (abs(ra - rb) <= 1e-9 * max(ra, rb)
                        and abs(float(np.dot(a, b))) <= 1e-9 * ra * rb):
                    a0 = math.atan2(st[1] - c[1], st[0] - c[0])
                    pieces.append(Piece(label, layer, seg=_arc_seg(c, ra, a0, -float(sg.sweep))))
                else:
                    pieces.append(Piece(label, layer, curve=_elliptical_arc(
                        c, a, b, st, P(sg.end), float(sg.sweep), f"{path}: {label}")))
            elif isinstance(sg, se.QuadraticBezier):
                pieces.append(_bezier_piece(label, layer, np.array(
                    [P(sg.start), P(sg.control), P(sg.end)]), f"{path}: {label}"))
            elif isinstance(sg, se.CubicBezier):
                pieces.append(_bezier_piece(label, layer, np.array(
                    [P(sg.start), P(sg.control1), P(sg.control2), P(sg.end)]), f"{path}: {label}"))
        for p in pieces[n0:]:
            p.alt = ident
    return pieces, ignored


def _spline_pieces(bs: Any, label: str, layer: str, scale: float, where: str) -> list[Piece]:
    """The pieces of one DXF SPLINE (ezdxf ``BSpline`` ``bs``, drawing units × ``scale`` = m).

    - Its domain is [t_p, t_n] (degree p, n control points): the whole knot vector of a
      clamped spline, the inner part of an unclamped (periodic, closed) one, which was once
      read from t = 0 as an open curve through a control point.
    - Degree 1 is the polyline of its control points (exact lines).
    - At an inner knot of multiplicity ≥ p − 1 the spline is only C1 there (its curvature
      jumps, which no clothoid spline follows: every quadratic spline was refused as a
      near-cusp) or C0 (a corner): it is split into pieces there, joined tangent or as a
      corner like any other junction.
    - A clamped end whose next control point lies on it (a zero tangent) has that point
      moved :data:`HANDLE_NUDGE` × 4/9 towards the one after (no basis weight exceeds 1, so
      the curve moves by at most that); counted like a Bézier's.
    - Rational splines are differentiated exactly through the homogeneous B-spline
      (w·x, w·y, w); central differences, as before, halved the tangent and lost the
      curvature at the ends.
    - One not in a plane z = const is refused."""
    cps = np.array([[q[0], q[1], q[2]] for q in bs.control_points], dtype=float)
    if not np.all(np.isfinite(cps)):
        raise FileFormatError(f"{where}: a control point is not a finite number")
    size = max(float(np.ptp(cps[:, :2], axis=0).max()), 1e-300)
    if float(np.ptp(cps[:, 2])) > 1e-9 * size:
        raise FileFormatError(f"{where} is not in the XY plane (z from {cps[:, 2].min():g} to "
                              f"{cps[:, 2].max():g} drawing units): a planar locus is needed")
    p = int(bs.degree)
    knots = [float(v) for v in bs.knots()]
    n = cps.shape[0]
    xy = cps[:, :2] * scale
    if p == 1:
        return [Piece(f"{label} segment {i}", layer, seg=sg)
                for i in range(n - 1) if (sg := _line_seg(xy[i], xy[i + 1])) is not None]
    lo, hi = knots[p], knots[n]
    ws = [float(w) for w in bs.weights()] if bs.is_rational else [1.0] * n
    moved = sum(clamped and n >= 3 and _unretract(xy, end, inner, far,
                                                  RETRACTED_HANDLE * size * scale,
                                                  HANDLE_NUDGE * 4 / 9)
                for end, inner, far, clamped in ((0, 1, 2, knots[0] == knots[p]),
                                                 (n - 1, n - 2, n - 3, knots[n] == knots[-1])))
    from scipy.interpolate import BSpline

    hom = BSpline(np.asarray(knots), np.array([(w * x, w * y, w) for (x, y), w in
                                               zip(xy.tolist(), ws)]), p)   # vectorised
    # inner knots where the spline is only C1 (its curvature jumps: a clothoid spline follows
    # no jump) or C0 (a corner): split there; every knot of a quadratic spline
    inner_knots = sorted({t for t in knots if lo < t < hi and knots.count(t) >= p - 1})
    cuts = [lo, *inner_knots, hi]
    out: list[Piece] = []
    for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        # at a knot ezdxf takes the span that starts there: a piece's end is evaluated just
        # before it (its own side of a C0 knot; inside an unclamped spline's domain)
        b_in = b if b >= float(bs.max_t) else b - 1e-12 * (b - a)

        def f(u: np.ndarray, a: float = a, b: float = b_in) -> tuple[np.ndarray, ...]:
            t = np.clip(np.asarray(u, dtype=float), a, b)
            h0, h1, h2 = hom(t), hom(t, 1), hom(t, 2)      # each (n, [w·x, w·y, w])
            w0, w1, w2 = h0[:, 2:], h1[:, 2:], h2[:, 2:]
            c = h0[:, :2] / w0
            c1 = (h1[:, :2] - w1 * c) / w0
            c2 = (h2[:, :2] - 2 * w1 * c1 - w2 * c) / w0
            return c, c1, c2
        brk = tuple(t for t in sorted(set(knots)) if a <= t <= b)
        out.append(Piece(label if len(cuts) == 2 else f"{label} part {i}", layer,
                         curve=FunctionCurve(f, a, b, breaks=brk),
                         retracted=moved if i == 0 else 0))
    return out


def _height(e: Any, kind: str, mir: float) -> float:
    """The WCS z of a planar DXF entity's plane, drawing units (OCS elevation for ARC,
    CIRCLE, LWPOLYLINE: mirrored with the extrusion (0, 0, −1))."""
    try:
        if kind == "LINE":
            return float(e.dxf.start[2])
        if kind in ("ARC", "CIRCLE"):
            return mir * float(e.dxf.center[2])
        if kind == "LWPOLYLINE":
            return mir * float(e.dxf.get("elevation", 0.0))
        if kind == "ELLIPSE":
            return float(e.dxf.center[2])
        if kind == "SPLINE":
            cps = list(e.control_points) or list(e.fit_points)
            return float(cps[0][2]) if cps else 0.0
    except (AttributeError, IndexError, TypeError):
        pass
    return 0.0


def dxf_pieces(path: Path, units: str | None) -> tuple[list[Piece], dict[str, int]]:
    """The pieces of a DXF file's modelspace, m, and how many entities of which other type
    (POLYLINE, INSERT, HATCH, TEXT, …) were not read."""
    ezdxf = _need("ezdxf")
    try:
        doc = ezdxf.readfile(str(path))
    except (OSError, ezdxf.DXFError) as err:
        raise FileFormatError(f"{path}: not a readable DXF ({err})") from None
    if units is not None:
        scale = unit_scale(units)
    else:
        code = int(doc.header.get("$INSUNITS", 0))
        if code not in INSUNITS:
            raise FileFormatError(f"{path}: the drawing states no usable units ($INSUNITS = "
                                  f"{code}); give them with --units "
                                  f"{'|'.join(UNITS)}")
        scale = INSUNITS[code]
    pieces: list[Piece] = []
    ignored: dict[str, int] = {}
    for k, ent in enumerate(doc.modelspace()):
        e = ent
        kind = e.dxftype()
        label = f"{kind} #{k} (handle {e.dxf.handle})"
        layer = str(e.dxf.get("layer", "0"))
        ext = tuple(e.dxf.get("extrusion", (0.0, 0.0, 1.0))) if e.dxf.hasattr("extrusion") \
            else (0.0, 0.0, 1.0)
        if kind in ("ARC", "CIRCLE", "LWPOLYLINE", "ELLIPSE"):
            if abs(ext[0]) > 1e-9 or abs(ext[1]) > 1e-9:
                raise FileFormatError(f"{path}: {label} is not in the XY plane "
                                      f"(extrusion {ext})")
        lay = doc.layers.get(layer) if layer in doc.layers else None
        hidden = bool(lay is not None and (lay.is_off() or lay.is_frozen()))
        mir = -1.0 if ext[2] < 0 else 1.0      # OCS (0, 0, -1): x mirrored, turns reversed

        def P(x: float, y: float, mir: float = mir, label: str = label) -> np.ndarray:
            q = np.array([mir * float(x) * scale, float(y) * scale])
            if not np.all(np.isfinite(q)):
                raise FileFormatError(f"{path}: {label} has a coordinate that is not a finite "
                                      f"number ({x}, {y})")
            return q

        def num(v: Any, what: str, label: str = label) -> float:
            x = float(v)
            if not math.isfinite(x):
                raise FileFormatError(f"{path}: {label} has {'an' if what[0] in 'aeiou' else 'a'}"
                                      f" {what} that is not a finite number ({v})")
            return x

        n_before = len(pieces)
        if kind == "LINE":
            a, b = e.dxf.start, e.dxf.end
            if abs(float(a[2]) - float(b[2])) > 1e-9 * max(1.0, abs(float(a[2])), abs(float(b[2]))):
                raise FileFormatError(f"{path}: {label} is not in the XY plane (z from "
                                      f"{a[2]:g} to {b[2]:g} drawing units): a planar locus "
                                      f"is needed")
            s = _line_seg(P(a[0], a[1], 1.0), P(b[0], b[1], 1.0))
            if s is not None:
                pieces.append(Piece(label, layer, seg=s))
        elif kind in ("ARC", "CIRCLE"):
            c = P(e.dxf.center[0], e.dxf.center[1])
            r = num(e.dxf.radius, "radius") * scale
            if not r > 0:                     # a point: nothing to follow
                ignored[f"{kind} of zero radius"] = ignored.get(f"{kind} of zero radius", 0) + 1
                continue
            if kind == "CIRCLE":
                a0, sweep = 0.0, 2 * math.pi
            else:
                a_start, a_end = num(e.dxf.start_angle, "start angle"), num(e.dxf.end_angle,
                                                                             "end angle")
                a0 = math.radians(a_start)
                sweep = math.radians((a_end - a_start) % 360.0)
                sweep = sweep or 2 * math.pi
            if mir < 0:
                a0, sweep = math.pi - a0, -sweep
            pieces.append(Piece(label, layer, seg=_arc_seg(c, r, a0, sweep)))
        elif kind == "LWPOLYLINE":
            v = [tuple(q) for q in e.get_points("xyb")]
            if e.closed and len(v) > 1:
                v.append(v[0])
            for i in range(len(v) - 1):
                p, q = P(v[i][0], v[i][1]), P(v[i + 1][0], v[i + 1][1])
                bulge = num(v[i][2], f"bulge at vertex {i}")
                lab = f"{label} vertex {i}"
                d = q - p
                c_len = float(np.hypot(*d))
                if c_len == 0:
                    continue
                if bulge == 0:
                    pieces.append(Piece(lab, layer, seg=_line_seg(p, q)))
                    continue
                sweep = 4.0 * math.atan(bulge) * mir      # bulge = tan(θ/4), > 0 left
                rad = c_len / (2.0 * abs(math.sin(0.5 * sweep)))
                heading = math.atan2(d[1], d[0]) - 0.5 * sweep
                pieces.append(Piece(lab, layer, seg=Seg(p, heading, math.copysign(1 / rad, sweep),
                                                        abs(sweep) * rad)))
        elif kind == "SPLINE":
            try:
                bs = e.construction_tool()
            except (ezdxf.DXFError, ValueError, IndexError) as err:
                raise FileFormatError(f"{path}: {label} is not a valid spline ({err})") from None
            pieces.extend(_spline_pieces(bs, label, layer, scale, f"{path}: {label}"))
        elif kind == "ELLIPSE":
            c = P(e.dxf.center[0], e.dxf.center[1], 1.0)
            major = P(e.dxf.major_axis[0], e.dxf.major_axis[1], 1.0)
            ez = tuple(e.dxf.get("extrusion", (0, 0, 1)))
            minor = (num(e.dxf.ratio, "axis ratio") * np.array([-major[1], major[0]])
                     * (1 if ez[2] >= 0 else -1))
            t0, t1 = num(e.dxf.start_param, "start parameter"), num(e.dxf.end_param,
                                                                     "end parameter")
            if t1 <= t0:
                t1 += 2 * math.pi
            pieces.append(Piece(label, layer, curve=EllipseCurve(tuple(c), tuple(major),
                                                                 tuple(minor), t0, t1)))
        else:
            ignored[kind] = ignored.get(kind, 0) + 1
        z = _height(e, kind, mir) * scale
        for pc in pieces[n_before:]:
            pc.hidden = hidden
            pc.z = z
    return pieces, ignored


# ------------------------------------------------------------------------- chaining
def chain_pieces(pieces: list[Piece], gap_tol: float) -> list[Contour]:
    """Chain pieces into contours: each contour grows at its end, then at its start, by the
    unused piece whose nearer end lies closest (within ``gap_tol``), reversed if needed."""
    free = list(pieces)
    out: list[Contour] = []
    while free:
        c = Contour([free.pop(0)])
        for forward in (True, False):
            while free and not c.closed(gap_tol):
                here = c.end if forward else c.start
                best, bd, flip = -1, math.inf, False
                for i, p in enumerate(free):
                    a, b = p.endpoints()
                    for d, fl in ((float(np.hypot(*(a - here))), not forward),
                                  (float(np.hypot(*(b - here))), forward)):
                        if d < bd:
                            best, bd, flip = i, d, fl
                if bd > gap_tol:
                    break
                p = free.pop(best)
                p = p.flipped() if flip else p
                if forward:
                    c.pieces.append(p)
                else:
                    c.pieces.insert(0, p)
        out.append(c)
    return out


def _mm(p: np.ndarray) -> str:
    return f"({p[0] * 1e3:.3f}, {p[1] * 1e3:.3f}) mm"


def _check_gaps(path: Path, c: Contour, others: list[Contour], gap_tol: float) -> None:
    """Refuse a contour with an open end near another end (a gap larger than ``gap_tol``)."""
    gap = _gap_of(c, others, gap_tol)
    if gap is not None:
        raise FileFormatError(f"{path}: the contour has {gap[0]}")


def _gap_of(c: Contour, others: list[Contour], gap_tol: float
            ) -> tuple[str, frozenset[tuple[float, float]]] | None:
    """("a gap of … mm between … and …", its two end points) when an open end of ``c`` lies
    within 2 % of its size of another end (its own other end, or one of ``others``), farther
    than ``gap_tol``."""
    if c.closed(gap_tol):
        return None
    near = 0.02 * max(c.size(), 1e-12)
    ends = [(c.start, f"the start of {c.pieces[0].label}"), (c.end, f"the end of {c.pieces[-1].label}")]
    cands = list(ends)
    for o in others:
        if o is not c:
            cands += [(o.start, f"{o.pieces[0].label}"), (o.end, f"{o.pieces[-1].label}")]
    for p, what in ends:
        for q, other in cands:
            if q is p:
                continue
            d = float(np.hypot(*(q - p)))
            if gap_tol < d <= near:
                return (f"a gap of {d * 1e3:.4g} mm between {what} at {_mm(p)} and {other} at "
                        f"{_mm(q)} (more than the gap tolerance {gap_tol * 1e3:.4g} mm): close "
                        f"it in the drawing or raise --gap-tol",
                        frozenset({(float(p[0]), float(p[1])), (float(q[0]), float(q[1]))}))
    return None


def describe_contours(contours: list[Contour], gap_tol: float) -> list[str]:
    return [f"  {i}: layer {c.layer or '-'!r}, {'closed' if c.closed(gap_tol) else 'open'}, "
            f"{c.length() * 1e3:.3f} mm, {len(c.pieces)} piece(s), starts at {_mm(c.start)}"
            for i, c in enumerate(contours)]


def cad_locus(path: str | Path, settings: FitSettings = FitSettings(), units: str | None = None,
              contour: int | None = None, layer: str | None = None,
              gap_tol: float = GAP_TOL) -> Locus:
    """The locus of one contour of an SVG or DXF drawing (module docstring).

    Args:
        units: a key of :data:`planners.locus.UNITS` to override the drawing's units (None: the
            drawing's).
        contour: index of the contour (as listed in the error when there are several).
        layer: keep only the pieces on this layer (DXF layer, SVG element id).
        gap_tol: largest gap between chained pieces, m.
    Raises:
        FileFormatError: unreadable file, no pieces, a gap, several contours and no choice.
    """
    path = Path(path)
    gap_tol = positive("gap_tol", gap_tol, "m")
    if not path.is_file():
        raise FileFormatError(f"{str(path)!r} does not exist")
    kind = path.suffix.lower().lstrip(".")
    if units is not None:
        unit_scale(units)
    pieces, ignored = svg_pieces(path, units) if kind == "svg" else dxf_pieces(path, units)
    # pieces shorter than the gap tolerance (a closing segment of rounding length, an arc of
    # no sweep) are dropped: the gap they leave is within the tolerance
    n_read = len(pieces)
    pieces = [p for p in pieces if p.length() > gap_tol]
    if n_read and not pieces:
        raise FileFormatError(
            f"{path}: all {n_read} piece(s) are shorter than the gap tolerance "
            f"({gap_tol * 1e6:g} µm) in the units read ({units or 'the drawing’s own'}): check "
            f"the drawing's units, or give them with --units {'|'.join(UNITS)}")
    n_hidden = sum(1 for p in pieces if p.hidden and layer not in (p.layer, p.alt))
    if n_hidden:      # construction lines on a layer switched off: not part of the drawing
        pieces = [p for p in pieces if not p.hidden or layer in (p.layer, p.alt)]
        ignored["pieces on layers that are off or frozen"] = n_hidden
    skipped = ", ".join(f"{n} {k}" for k, n in sorted(ignored.items()))
    if layer is not None:
        layers = sorted({p.layer for p in pieces})
        pieces = [p for p in pieces if layer in (p.layer, p.alt)]
        if not pieces:
            raise FileFormatError(f"{path}: no pieces on layer {layer!r} (layers: "
                                  f"{', '.join(map(repr, layers)) or 'none'})")
    if not pieces:
        raise FileFormatError(f"{path}: no lines, arcs or curves to make a locus of"
                              + (f" (not read: {skipped})" if skipped else ""))
    contours = chain_pieces(pieces, gap_tol)
    if contour is None:
        if len(contours) > 1:
            # open pieces of one contour that a gap split apart: the gap is the news
            notes: list[str] = []
            seen: list[frozenset[tuple[float, float]]] = []
            for i, oc in enumerate(contours):
                g = _gap_of(oc, contours, gap_tol)
                if g is not None and g[1] not in seen:     # one gap: named once
                    seen.append(g[1])
                    notes.append(f"  contour {i} has {g[0]}")
            raise FileFormatError(
                f"{path} holds {len(contours)} contours; choose one with --contour INDEX or "
                f"--layer NAME:\n" + "\n".join(describe_contours(contours, gap_tol))
                + ("\nsome may be one contour broken by a gap:\n" + "\n".join(notes)
                   if notes else ""))
        contour = 0
    if not 0 <= contour < len(contours):
        raise FileFormatError(f"{path}: --contour must lie in 0 … {len(contours) - 1}, got "
                              f"{contour}:\n" + "\n".join(describe_contours(contours, gap_tol)))
    c = contours[contour]
    _check_gaps(path, c, contours, gap_tol)
    zs = [p.z for p in c.pieces]
    if max(zs) - min(zs) > gap_tol:      # chained in plan view, but not one planar contour
        lo, hi = min(range(len(zs)), key=zs.__getitem__), max(range(len(zs)), key=zs.__getitem__)
        raise FileFormatError(
            f"{path}: the contour's pieces lie at different heights: {c.pieces[lo].label} at "
            f"z = {zs[lo] * 1e3:.4g} mm, {c.pieces[hi].label} at z = {zs[hi] * 1e3:.4g} mm; a "
            f"locus is one planar contour (choose the pieces with --layer)")
    runs: list[list[Seg]] = []
    dev = kerr = 0.0
    tol_met = True
    n_curves = 0
    for p in c.pieces:
        if p.seg is not None:
            runs.append([p.seg])
        else:
            n_curves += 1
            try:
                fit = fit_clothoids(p.curve, settings.tol, settings.kappa_tol,
                                    periodic=len(c.pieces) == 1 and c.closed(gap_tol))
            except ParameterError as e:       # name the drawing's element; points in m, y up
                raise FileFormatError(f"{path}: {p.label}: {e} (points in m, y up)") from None
            dev, kerr, tol_met = max(dev, fit.deviation), max(kerr, fit.kappa_error), \
                tol_met and fit.tol_met
            runs.append(fit.segs)
    origin = c.start
    runs = [[Seg(np.asarray(s.start, dtype=float) - origin, s.heading, s.kappa, s.length, s.rate)
             for s in r] for r in runs]
    names = [p.label for p in c.pieces]
    at = [(k + 1, (float(runs[k + 1][0].start[0]), float(runs[k + 1][0].start[1])))
          for k in range(len(runs) - 1)]
    try:
        chain, corners = join_with_corners(runs, at, settings.corner_radius,
                                           lambda k: f"the start of {names[k]}",
                                           smooth_tol=CAD_SMOOTH_TOL)
    except ParameterError as e:
        raise FileFormatError(f"{path}: {e}") from None
    gaps = [float(np.hypot(*(b.endpoints()[0] - a.endpoints()[1])))
            for a, b in zip(c.pieces[:-1], c.pieces[1:])]
    verts = np.array([p.endpoints()[0] for p in c.pieces] + [c.end]) - origin
    info: dict[str, Any] = {
        "shape": kind, "file": str(path), **settings.as_dict(),
        "source": {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                   "kind": kind, "units": units or "drawing", "contour": int(contour),
                   "layer": layer, "gap_tol_m": gap_tol, "contours_in_file": len(contours),
                   "not_read": ignored},
        "given_points_m": [[float(x), float(y)] for x, y in verts],
        "given_points_stride": 1}
    loc0 = chain_to_locus(chain, path.stem, info)
    fit_info = {"kind": f"{kind} contour", "closed": c.closed(gap_tol),
                "pieces": {"lines": sum(1 for p in c.pieces if p.seg is not None and p.seg.kappa == 0),
                           "arcs": sum(1 for p in c.pieces if p.seg is not None and p.seg.kappa != 0),
                           "curves": n_curves},
                "max_gap_bridged_m": max(gaps) if gaps else 0.0,
                "spline_deviation_m": dev, "fit_tol_met": bool(tol_met),
                "corners": [{"index": k.index, "point_m": list(k.point), "turn_deg": k.turn_deg,
                             "radius_m": k.radius_m, "clipped": k.clipped} for k in corners],
                "n_pieces": len(loc0.primitives),
                "retracted_handles_moved": sum(p.retracted for p in c.pieces),
                "retracted_curve_shift_m": HANDLE_NUDGE * 4 / 9,
                **self_contacts(loc0)}
    loc0.params["fit"] = fit_info     # the locus's own params dict, filled in before it is returned
    return loc0
