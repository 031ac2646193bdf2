"""Loci: planar paths parameterised by arc length, built from exact lines and circular arcs.

A :class:`Locus` is a chain of :class:`Primitive` pieces (straight segments and circular
arcs) joined with a continuous tangent (the CSV locus may also join two pieces at a corner
if asked to; see :func:`csv_locus`). Because every piece is exact, the point, the unit
tangent, the signed curvature and the second derivative are analytic at every arc length
``s`` in ``[0, length]``: no sampling, no spline.

Conventions (all SI, metres):

- ``point(0) == (0, 0)``: a locus is relative to its start (docs/readings.md §1.4: the start of the
  S is the cooperative origin).
- ``tangent(s) = dP/ds`` is a unit vector; ``normal(s)`` is the tangent turned by +90°.
- ``curvature(s)`` is signed: ``d tangent / ds = curvature * normal`` (> 0 turning left).
- At a junction ``s_j`` between two pieces the piece that *starts* at ``s_j`` is used (the
  last piece at ``s = length``); only the curvature (and the second derivative) can jump.
- ``s`` outside ``[0, length]`` (beyond a rounding slack of ``1e-12 * length``) raises
  :class:`ParameterError`: a locus is never silently clipped or extrapolated.

The thesis's two loci:

- :func:`s_locus`: eqs 4.3–4.7 and docs/readings.md §1.4, two arcs of radius ``r``, length 2.5πr.
- :func:`v_locus`: Table 4.2 and docs/readings.md §1.3, two straight segments with a tangent arc in
  the corner, symmetric about the y axis, vertex below, travelled left to right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from models.errors import FileFormatError, ParameterError
from models.validate import as_float, finite_array, positive

#: A junction whose tangents differ by less than this (rad) counts as smooth.
SMOOTH_TOL = 1e-9


@dataclass(frozen=True)
class Primitive:
    """One exact piece of a locus: a straight segment (``curvature == 0``) or a circular arc.

    Attributes:
        start: start point (x, y), m, in the locus frame.
        heading: direction of the tangent at the start, rad (from +x, counter-clockwise).
        curvature: signed curvature, 1/m (> 0 turns left, 0 is a straight segment).
        length: arc length of the piece, m (> 0).
    """

    start: tuple[float, float]
    heading: float
    curvature: float
    length: float

    def __post_init__(self) -> None:
        positive("primitive length", self.length, "m")
        as_float("primitive heading", self.heading, "rad")
        as_float("primitive curvature", self.curvature, "1/m")
        for v in self.start:
            as_float("primitive start", v, "m")

    @property
    def kind(self) -> str:
        """``"line"`` or ``"arc"``."""
        return "line" if self.curvature == 0.0 else "arc"

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y), m."""
        p = _eval_points(np.array(self.start), self.heading, self.curvature, np.array(self.length))
        return float(p[0]), float(p[1])

    @property
    def end_heading(self) -> float:
        """Tangent direction at the end, rad."""
        return self.heading + self.curvature * self.length


def _eval_points(start: np.ndarray, heading: Any, kappa: Any, u: np.ndarray) -> np.ndarray:
    """Point at local arc length ``u`` of pieces (broadcast); shape (..., 2), m."""
    heading = np.asarray(heading, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    th = heading + kappa * u
    # chord form that is exact for lines (kappa = 0) and stable for small kappa*u:
    # P = start + u * sinc-like factor * (cos, sin)(heading + kappa u / 2)
    half = 0.5 * kappa * u
    with np.errstate(invalid="ignore", divide="ignore"):
        fac = np.where(np.abs(half) > 1e-8, np.sin(half) / np.where(half == 0, 1.0, half),
                       1.0 - half * half / 6.0)
    mid = heading + half
    del th
    x = start[..., 0] + u * fac * np.cos(mid)
    y = start[..., 1] + u * fac * np.sin(mid)
    return np.stack([x, y], axis=-1)


@dataclass(frozen=True)
class Locus:
    """A planar path parameterised by arc length ``s`` in ``[0, length]`` (m).

    Attributes:
        primitives: the pieces in travel order; each starts where the previous one ends.
        name: a short label for files and plots (``"s"``, ``"v"``, a CSV file name).
        params: how it was built (JSON-serialisable), for ``plan.json``.
        length: total arc length, m (computed).
        breaks: arc length at the start of each piece plus ``length``, shape (n+1,), m.
    """

    primitives: tuple[Primitive, ...]
    name: str = "locus"
    params: dict = field(default_factory=dict)
    length: float = field(init=False)
    breaks: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        prims = tuple(self.primitives)
        if not prims:
            raise ParameterError("a locus needs at least one primitive, got none")
        if len(prims) > 1:   # every end at once (the same formula as Primitive.end)
            st = np.array([p.start for p in prims], dtype=float)
            ends = _eval_points(st[:-1], np.array([p.heading for p in prims[:-1]]),
                                np.array([p.curvature for p in prims[:-1]]),
                                np.array([p.length for p in prims[:-1]]))
            gaps = np.hypot(*(ends - st[1:]).T)
            bad = np.flatnonzero(gaps > 1e-9 * np.maximum(1.0, np.hypot(*st[1:].T)))
            if bad.size:
                k = int(bad[0]) + 1
                raise ParameterError(f"locus primitive {k} starts {gaps[k - 1]:g} m away from "
                                     f"the end of primitive {k - 1}")
        if np.hypot(*prims[0].start) > 1e-12:
            raise ParameterError(f"a locus starts at (0, 0), got {prims[0].start}")
        breaks = np.concatenate([[0.0], np.cumsum([p.length for p in prims])])
        breaks.setflags(write=False)
        object.__setattr__(self, "primitives", prims)
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "length", float(breaks[-1]))
        self._arrays()  # cache

    # -------------------------------------------------------------- internals
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cache = self.__dict__.get("_cache")
        if cache is None:
            starts = np.array([p.start for p in self.primitives], dtype=float)
            heads = np.array([p.heading for p in self.primitives], dtype=float)
            kap = np.array([p.curvature for p in self.primitives], dtype=float)
            cache = (starts, heads, kap)
            object.__setattr__(self, "_cache", cache)
        return cache

    def _locate(self, s: Any) -> tuple[np.ndarray, np.ndarray]:
        """Validated ``s`` as an array and the index of the piece each value falls in."""
        try:
            a = np.asarray(s, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("arc length s must be a number or an array of numbers (m)") \
                from None
        if not np.all(np.isfinite(a)):
            raise ParameterError("arc length s must be finite (m)")
        slack = 1e-12 * self.length
        if a.size and (a.min() < -slack or a.max() > self.length + slack):
            bad = a.min() if a.min() < -slack else a.max()
            raise ParameterError(
                f"arc length s must lie in [0, {self.length:.9g}] m (the locus length), "
                f"got {float(bad):.9g}")
        a = np.clip(a, 0.0, self.length)
        k = np.searchsorted(self.breaks, a, side="right") - 1
        k = np.clip(k, 0, len(self.primitives) - 1)
        return a, k

    def piece_index(self, s: Any) -> np.ndarray:
        """Index of the piece that contains ``s`` (the later piece at a junction)."""
        return self._locate(s)[1]

    def heading(self, s: Any) -> np.ndarray:
        """Tangent direction at ``s``, rad; shape like ``s``."""
        a, k = self._locate(s)
        _, heads, kap = self._arrays()
        return heads[k] + kap[k] * (a - self.breaks[k])

    # -------------------------------------------------------------- public API
    def point(self, s: Any) -> np.ndarray:
        """Point at arc length ``s`` (scalar or array, m); shape (..., 2), m."""
        a, k = self._locate(s)
        starts, heads, kap = self._arrays()
        return _eval_points(starts[k], heads[k], kap[k], a - self.breaks[k])

    def tangent(self, s: Any) -> np.ndarray:
        """Unit tangent dP/ds at ``s``; shape (..., 2)."""
        th = self.heading(s)
        return np.stack([np.cos(th), np.sin(th)], axis=-1)

    def normal(self, s: Any) -> np.ndarray:
        """Unit normal (tangent turned +90°) at ``s``; shape (..., 2)."""
        th = self.heading(s)
        return np.stack([-np.sin(th), np.cos(th)], axis=-1)

    def curvature(self, s: Any) -> np.ndarray:
        """Signed curvature at ``s``, 1/m; shape like ``s``."""
        _, k = self._locate(s)
        return self._arrays()[2][k]

    def second_derivative(self, s: Any) -> np.ndarray:
        """d²P/ds² = curvature * normal at ``s``, 1/m; shape (..., 2)."""
        return self.curvature(s)[..., None] * self.normal(s)

    @property
    def end_point(self) -> np.ndarray:
        """Point at ``s = length``, shape (2,), m."""
        return self.point(self.length)

    def sample(self, n: int = 400) -> np.ndarray:
        """``n`` points spaced evenly in arc length, every piece end included; (M, 2), m."""
        s = np.union1d(np.linspace(0.0, self.length, max(int(n), 2)), self.breaks)
        return self.point(s)

    def distance(self, points: Any) -> np.ndarray:
        """Distance from each point to the locus (the contour error), m.

        Exact: the closest point on every piece is computed analytically (projection on a
        segment, radial projection on an arc, clipped to the piece's ends).

        Args:
            points: shape (..., 2), m, in the locus frame (relative to the start).
        Returns:
            shape (...,), m.
        """
        p = finite_array("points", points, "m")
        if p.shape[-1:] != (2,):
            raise ParameterError(f"points must have shape (..., 2), got {p.shape}")
        flat = p.reshape(-1, 2)
        best = np.full(flat.shape[0], np.inf)
        for prim, s0 in zip(self.primitives, self.breaks[:-1]):
            # an arc whose sagitta κL²/8 is below 1e-13 m is measured as its chord's line: the
            # same distance to 1e-13 m, without a centre ~1/κ away (a fitted locus's arcs near
            # an inflection can be that flat)
            if prim.curvature == 0.0 or abs(prim.curvature) * prim.length ** 2 < 1e-12:
                mid = prim.heading + 0.5 * prim.curvature * prim.length
                t = np.array([math.cos(mid), math.sin(mid)])
                rel = flat - np.array(prim.start)
                u = np.clip(rel @ t, 0.0, prim.length)
            else:
                rad = 1.0 / prim.curvature
                c = np.array(prim.start) + rad * np.array(
                    [-math.sin(prim.heading), math.cos(prim.heading)])
                # angle of the start point seen from the centre, and of each query point
                a0 = math.atan2(prim.start[1] - c[1], prim.start[0] - c[0])
                aq = np.arctan2(flat[:, 1] - c[1], flat[:, 0] - c[0])
                sweep = prim.curvature * prim.length  # signed angle swept, rad
                d = (aq - a0) if sweep > 0 else (a0 - aq)
                d = np.mod(d, 2 * np.pi)
                span = abs(sweep)
                # outside the swept angle: the nearer end wins (compare both below)
                u_in = np.where(d <= span, d, np.where(d - span < 2 * np.pi - d, span, 0.0))
                u = u_in / abs(prim.curvature)
            q = self.point(s0 + u)
            best = np.minimum(best, np.hypot(*(flat - q).T))
        return best.reshape(p.shape[:-1])

    def describe(self) -> dict:
        """JSON-serialisable description for ``plan.json``."""
        return {"name": self.name, "length_m": self.length, **self.params,
                "primitives": [{"kind": q.kind, "start": list(q.start), "heading_rad": q.heading,
                                "curvature_1_per_m": q.curvature, "length_m": q.length}
                               for q in self.primitives]}


def locus_from_description(d: dict) -> Locus:
    """The inverse of :meth:`Locus.describe`: rebuild a locus from its ``plan.json`` entry.

    Raises :class:`FileFormatError` when ``d`` names no primitives.
    """
    from models.errors import FileFormatError

    if not isinstance(d, dict) or "primitives" not in d:
        raise FileFormatError("the locus description names no primitives (plan.json params.locus)")
    try:
        prims = tuple(Primitive(start=tuple(q["start"]), heading=q["heading_rad"],
                                curvature=q["curvature_1_per_m"], length=q["length_m"])
                      for q in d["primitives"])
    except (KeyError, TypeError) as e:
        raise FileFormatError(f"malformed locus primitive in plan.json: missing {e}") from None
    extra = {k: v for k, v in d.items() if k not in ("name", "length_m", "primitives")}
    return Locus(prims, name=str(d.get("name", "locus")), params=extra)


def arc_chain(start_heading: float, pieces: Sequence[tuple[float, float]], name: str = "locus",
              params: dict | None = None) -> Locus:
    """A tangent-continuous locus from ``(curvature 1/m, length m)`` pieces, starting at (0, 0).

    Args:
        start_heading: tangent direction at ``s = 0``, rad.
        pieces: ``(curvature, length)`` per piece; curvature 0 is a straight segment.
    """
    prims = []
    p = (0.0, 0.0)
    th = float(start_heading)
    for kappa, length in pieces:
        q = Primitive(start=p, heading=th, curvature=float(kappa), length=float(length))
        prims.append(q)
        p, th = q.end, q.end_heading
    return Locus(tuple(prims), name=name, params=dict(params or {}))


def s_locus(r: float = 0.01) -> Locus:
    """The S-shaped locus of eqs 4.3–4.7 (docs/readings.md §1.4), relative to its start.

    Two arcs of radius ``r``: the first with centre (r, 3r) and parameter λ from π/4 up to
    3π/2 (counter-clockwise, curvature +1/r), the second with centre (r, r) and λ from π/2
    down to −3π/4 (clockwise, curvature −1/r). Each sweeps 5π/4, so the length is 2.5πr. The
    start point (r(1+1/√2), r(3+1/√2)) of the x^c'–y^c' frame is the cooperative origin
    (eq. 4.7), so ``point(s) = Q(λ(s)) − Q(π/4)``.

    Args:
        r: arc radius, m (docs/readings.md: Table 3.1's "curvature 1 cm" is read as the radius).
    """
    r = positive("S-locus radius r", r, "m")
    sweep = 1.25 * math.pi
    # tangent of a CCW circle at angle λ is (−sin λ, cos λ): heading λ + π/2 = 3π/4 at λ = π/4
    return arc_chain(0.75 * math.pi, [(1.0 / r, sweep * r), (-1.0 / r, sweep * r)],
                     name="s", params={"shape": "S", "r_m": r})


def v_locus(segment: float = 0.05, angle: float = math.pi / 3,
            corner_radius: float = 0.005) -> Locus:
    """The V-shaped locus of Table 4.2 (docs/readings.md §1.3), relative to its left free end.

    Two straight segments of length ``segment`` (each from its free end to the virtual
    vertex) with included angle ``angle``, the corner replaced by a circular arc of radius
    ``corner_radius`` tangent to both. Orientation (docs/readings.md's default; the thesis figure is
    lost): symmetric about the y axis, vertex below, travelled from the left free end to the
    right one. The tangent points of the arc lie ``corner_radius / tan(angle/2)`` from the
    vertex, so the straight parts are ``segment − corner_radius / tan(angle/2)`` long and the
    arc turns by ``π − angle`` (left).

    Args:
        segment: free end to virtual vertex, m.
        angle: included angle between the segments, rad, in (0, π).
        corner_radius: radius of the corner arc, m (> 0).
    """
    seg = positive("V-locus segment", segment, "m")
    ang = in_open_range("V-locus angle", angle, 0.0, math.pi, "rad")
    rad = positive("V-locus corner_radius", corner_radius, "m")
    cut = rad / math.tan(0.5 * ang)
    if cut >= seg:
        raise ParameterError(
            f"V-locus corner_radius {rad:g} m needs {cut:g} m of each segment, but a segment "
            f"is only {seg:g} m long (rule: corner_radius / tan(angle/2) < segment)")
    turn = math.pi - ang
    heading = -0.5 * math.pi + 0.5 * ang  # down and to the right, half the angle off −y
    return arc_chain(heading, [(0.0, seg - cut), (1.0 / rad, turn * rad), (0.0, seg - cut)],
                     name="v", params={"shape": "V", "segment_m": seg, "angle_rad": ang,
                                       "corner_radius_m": rad})


def in_open_range(name: str, value: Any, lo: float, hi: float, unit: str) -> float:
    x = as_float(name, value, unit)
    if not lo < x < hi:
        raise ParameterError(f"{name} must lie in ({lo:g}, {hi:g}) {unit}, got {x:g}")
    return x


def polyline_locus(points: Any, corner_radius: float, name: str = "polyline",
                   params: dict | None = None, source: str = "points") -> Locus:
    """A polyline whose interior corners are replaced by tangent circular arcs.

    Corner handling (the rule :func:`csv_locus` documents):

    - A corner that turns by φ (|φ| < π) gets an arc of radius ``corner_radius`` tangent to
      both segments; it cuts ``t = corner_radius * tan(|φ|/2)`` off each segment.
    - If the cuts do not fit, the arc is clipped: a corner may use at most the whole of an end
      segment and at most half of a segment shared with another corner; the radius then shrinks
      to ``t_max / tan(|φ|/2)``, so the locus still passes through the same straight lines.
    - Collinear points (|φ| < 1e-9 rad) are merged without an arc; a reversal (|φ| ≥ π − 1e-6)
      is refused, since the tangent would flip.

    Args:
        points: shape (N, 2), m, N ≥ 2; taken relative to the first point.
        corner_radius: m, > 0.
        source: ``"row"`` to name points by CSV row (header = row 1, no blank lines) in
            error messages, else points are named by 0-based index.
    """
    pts = finite_array("locus points", points, "m", ndim=2)
    if pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ParameterError(f"a locus needs at least 2 points (x, y), got shape {pts.shape}")
    rad = positive("corner_radius", corner_radius, "m")
    pts = pts - pts[0]
    seg = np.diff(pts, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    scale = max(1.0, float(np.abs(pts).max()))
    def label(j: int) -> str:  # j: 0-based point index
        return f"row {j + 2}" if source == "row" else f"point {j}"

    for k, L in enumerate(lens):
        if L <= 1e-12 * scale:
            raise ParameterError(f"locus {label(k + 1)} repeats the point of {label(k)} "
                                 f"({pts[k + 1][0]:g}, {pts[k + 1][1]:g}) m relative to the start")
    # merge collinear same-direction points
    heads = np.arctan2(seg[:, 1], seg[:, 0])
    keep = [0]
    for k in range(1, len(seg)):
        turn = _wrap(heads[k] - heads[keep[-1]])
        if abs(turn) >= math.pi - 1e-6:
            raise ParameterError(f"the locus reverses at {label(k)}: the path turns back "
                                 f"on itself ({math.degrees(turn):.1f}°), which has no tangent")
        if abs(turn) > SMOOTH_TOL:
            keep.append(k)
    vertices = [pts[0]] + [pts[k] for k in keep[1:]] + [pts[-1]]
    v = np.array(vertices)
    sv = np.diff(v, axis=0)
    L = np.hypot(sv[:, 0], sv[:, 1])
    h = np.arctan2(sv[:, 1], sv[:, 0])
    n_seg = len(L)
    turns = [_wrap(h[k + 1] - h[k]) for k in range(n_seg - 1)]
    cuts = []
    for k, phi in enumerate(turns):
        want = rad * math.tan(0.5 * abs(phi))
        left_avail = L[k] if k == 0 else 0.5 * L[k]
        right_avail = L[k + 1] if k + 1 == n_seg - 1 else 0.5 * L[k + 1]
        cuts.append(min(want, left_avail, right_avail))
    pieces: list[tuple[float, float]] = []
    clipped = []
    for k in range(n_seg):
        c_in = cuts[k - 1] if k > 0 else 0.0
        c_out = cuts[k] if k < n_seg - 1 else 0.0
        straight = L[k] - c_in - c_out
        if straight > 1e-12 * scale:
            pieces.append((0.0, straight))
        if k < n_seg - 1:
            phi = turns[k]
            r_k = cuts[k] / math.tan(0.5 * abs(phi))
            if r_k < rad * (1 - 1e-12):
                clipped.append({"vertex": int(k + 1), "radius_m": r_k})
            pieces.append((math.copysign(1.0 / r_k, phi), abs(phi) * r_k))
    info = {"corner_radius_m": rad, "n_points": int(pts.shape[0]), "clipped_corners": clipped}
    info.update(params or {})
    return arc_chain(float(h[0]), pieces, name=name, params=info)


def csv_locus(path: str | Path, corner_radius: float = 0.005, units: str = "m",
              corner_angle: float | None = None, fit_tol: float | None = None,
              smooth: float = 0.0) -> Locus:
    """A user locus from a CSV file (docs/readings.md §3): header ``x,y``, one point per row.

    The locus starts at the first point and is taken relative to it. The points sample a
    smooth curve except at corners (vertices turning by more than ``corner_angle``, default
    30°), which are rounded with ``corner_radius``: see :func:`planners.locus_fit.points_locus`
    (a polyline whose every vertex is a corner is :func:`polyline_locus`, as before).

    Args:
        units: ``"m"`` (default) or ``"mm"``: the unit of the file's numbers.
        corner_angle: rad; fit_tol: the arc spline's distance from the spline, m.
        smooth: 0 (the curve through every point) or the RMS distance from the points a
            smoothing spline may take, m (for noisy, measured points).

    Raises:
        FileFormatError: missing file, bad header, a non-number, NaN/inf, fewer than 2 points,
            a repeated point or a reversal, each naming the row (the header is row 1).
    """
    import hashlib

    from planners.locus_fit import FitSettings, points_locus
    from planners.plan import read_numeric_csv  # local: keeps locus importable on its own

    path = Path(path)
    scale = unit_scale(units)
    header, data = read_numeric_csv(path, max_rows=MAX_CSV_POINTS)
    if [h.lower() for h in header] != ["x", "y"]:
        raise FileFormatError(f"{path}: header must be 'x,y', got {','.join(header)!r}")
    if data.shape[0] < 2:
        raise FileFormatError(f"{path}: a locus needs at least 2 points, got {data.shape[0]}")
    kw: dict[str, float] = {"corner_radius": corner_radius, "smooth": smooth}
    if corner_angle is not None:
        kw["corner_angle"] = corner_angle
    if fit_tol is not None:
        kw["tol"] = fit_tol
    settings = FitSettings(**kw)
    source = {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
              "kind": "csv", "units": units}
    try:
        return points_locus(data * scale, settings, name=path.stem,
                            params={"shape": "csv", "file": str(path), "source": source},
                            source="row")
    except ParameterError as e:
        raise FileFormatError(f"{path}: {e}") from None


#: Most points a CSV locus may hold (a spline through more would take gigabytes).
MAX_CSV_POINTS = 1_000_000

#: Length units a locus file may be given in, and their size in metres.
UNITS = {"m": 1.0, "mm": 1e-3}


def unit_scale(units: str) -> float:
    """Metres per ``units`` (``"m"`` or ``"mm"``); ParameterError naming the choices otherwise."""
    if units not in UNITS:
        raise ParameterError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    return UNITS[units]


def _wrap(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return float((a + math.pi) % (2 * math.pi) - math.pi) if a != math.pi else a
