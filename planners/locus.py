"""Loci: planar paths parameterised by arc length, built from lines, circular arcs and clothoids.

A :class:`Locus` is a chain of :class:`Primitive` pieces joined with a continuous tangent
(the CSV locus may also join two pieces at a corner if asked to; see :func:`csv_locus`).
A piece's curvature is linear in its arc length, ``κ(u) = κ0 + σu``: a straight segment
(κ0 = σ = 0), a circular arc (σ = 0) or a clothoid piece (σ ≠ 0, the pieces a fitted smooth
curve is made of, so that its curvature is continuous; :mod:`planners.locus_fit`). The
heading, the signed curvature and the second derivative are analytic at every arc length
``s`` in ``[0, length]``; the point is analytic on lines and arcs and, on a clothoid piece,
a 12-point Gauss–Legendre quadrature of the unit tangent, exact to rounding because a piece
may turn by at most :data:`MAX_CLOTHOID_TURN` (no sampling, no numerical arc length).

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
#: Largest ``max(|κ0|, |κ1|)·length`` of a clothoid piece, rad: its point quadrature is then
#: exact to rounding (the fit makes pieces turning far less).
MAX_CLOTHOID_TURN = 1.0


def gauss_legendre_01(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` Gauss–Legendre nodes and weights on [0, 1], each (n,)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def heading_at(heading: Any, kappa: Any, rate: Any, u: Any) -> Any:
    """Heading at local arc length ``u`` of a piece, rad: θ0 + u (κ0 + σu/2) (broadcast)."""
    return heading + u * (kappa + 0.5 * rate * u)


# Gauss–Legendre nodes and weights on [0, 1] for the clothoid's point (12 points: the error
# of a phase varying by at most 1 rad is below 1e-20 of the piece's length)
_GL_X, _GL_W = gauss_legendre_01(12)


@dataclass(frozen=True)
class Primitive:
    """One piece of a locus, its curvature linear in its arc length u: ``κ(u) = κ0 + σu``.

    A straight segment (``curvature == curvature_rate == 0``), a circular arc
    (``curvature_rate == 0``) or a clothoid piece (``curvature_rate != 0``; it may turn by at
    most :data:`MAX_CLOTHOID_TURN`, ``max(|κ0|, |κ0 + σL|)·L``).

    Attributes:
        start: start point (x, y), m, in the locus frame.
        heading: direction of the tangent at the start, rad (from +x, counter-clockwise).
        curvature: signed curvature κ0 at the start, 1/m (> 0 turns left).
        length: arc length L of the piece, m (> 0).
        curvature_rate: σ = dκ/du, 1/m².
    """

    start: tuple[float, float]
    heading: float
    curvature: float
    length: float
    curvature_rate: float = 0.0

    def __post_init__(self) -> None:
        positive("primitive length", self.length, "m")
        as_float("primitive heading", self.heading, "rad")
        as_float("primitive curvature", self.curvature, "1/m")
        as_float("primitive curvature_rate", self.curvature_rate, "1/m²")
        for v in self.start:
            as_float("primitive start", v, "m")
        if self.curvature_rate != 0.0:
            turn = max(abs(self.curvature), abs(self.end_curvature)) * self.length
            if turn > MAX_CLOTHOID_TURN:
                raise ParameterError(
                    f"a clothoid primitive may turn by at most {MAX_CLOTHOID_TURN:g} rad "
                    f"(max |curvature| × length), got {turn:g} rad: split it")

    @property
    def kind(self) -> str:
        """``"line"``, ``"arc"`` or ``"clothoid"``."""
        if self.curvature_rate != 0.0:
            return "clothoid"
        return "line" if self.curvature == 0.0 else "arc"

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y), m."""
        p = _eval_points(np.array(self.start), self.heading, self.curvature, np.array(self.length),
                         self.curvature_rate)
        return float(p[0]), float(p[1])

    @property
    def end_heading(self) -> float:
        """Tangent direction at the end, rad."""
        return float(heading_at(self.heading, self.curvature, self.curvature_rate, self.length))

    @property
    def end_curvature(self) -> float:
        """Signed curvature at the end, 1/m."""
        return self.curvature + self.curvature_rate * self.length


def _eval_points(start: np.ndarray, heading: Any, kappa: Any, u: Any, rate: Any = None
                 ) -> np.ndarray:
    """Point at local arc length ``u`` of pieces (broadcast); shape (..., 2), m.

    ``rate`` (σ, 1/m²; None or 0: lines and arcs) makes a piece a clothoid:
    ``P(u) = start + ∫0^u (cos θ, sin θ)(w) dw`` with ``θ(w) = heading + κ0 w + σ w²/2``.
    """
    heading = np.asarray(heading, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    u = np.asarray(u, dtype=float)
    start = np.asarray(start, dtype=float)
    # chord form that is exact for lines (kappa = 0) and stable for small kappa*u:
    # P = start + u * sinc-like factor * (cos, sin)(heading + kappa u / 2)
    half = 0.5 * kappa * u
    with np.errstate(invalid="ignore", divide="ignore"):
        fac = np.where(np.abs(half) > 1e-8, np.sin(half) / np.where(half == 0, 1.0, half),
                       1.0 - half * half / 6.0)
    mid = heading + half
    x = start[..., 0] + u * fac * np.cos(mid)
    y = start[..., 1] + u * fac * np.sin(mid)
    if rate is not None:
        rate = np.asarray(rate, dtype=float)
        if np.any(rate != 0.0):
            hb, kb, rb, ub = np.broadcast_arrays(heading, kappa, rate, u)
            w = ub[..., None] * _GL_X
            th = heading_at(hb[..., None], kb[..., None], rb[..., None], w)
            cl = rb != 0.0
            x = np.where(cl, start[..., 0] + ub * (np.cos(th) @ _GL_W), x)
            y = np.where(cl, start[..., 1] + ub * (np.sin(th) @ _GL_W), y)
    return np.stack([x, y], axis=-1)


def _dist_to_pieces(x: np.ndarray, start: np.ndarray, heading: np.ndarray, kappa: np.ndarray,
                    rate: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Distance from each point ``x[i]`` (n, 2) to its own piece i, m; each piece argument
    (n,) (start (n, 2)).

    Lines: projection on the segment; arcs: radial projection inside the swept angle; both
    exact. Clothoid pieces (short: they turn by at most MAX_CLOTHOID_TURN): Newton's method on
    (P(u) − x)·T(u) = 0 from the projection on the chord, clipped to the piece; the piece's
    ends are always candidates.
    """
    end = _eval_points(start, heading, kappa, length, rate)
    best = np.minimum(np.hypot(*(x - start).T), np.hypot(*(x - end).T))
    cl = rate != 0.0
    # an arc whose sagitta κL²/8 is below 1e-13 m is measured as its chord's line: the same
    # distance to 1e-13 m, without a centre ~1/κ away (a fitted locus's arcs near an
    # inflection can be that flat)
    flat = ~cl & ((kappa == 0.0) | (np.abs(kappa) * length ** 2 < 1e-12))
    arc = ~cl & ~flat
    if flat.any():
        i = np.flatnonzero(flat)
        mid = heading[i] + 0.5 * kappa[i] * length[i]
        t = np.stack([np.cos(mid), np.sin(mid)], axis=1)
        rel = x[i] - start[i]
        u = np.clip(np.einsum("ij,ij->i", rel, t), 0.0, length[i])
        best[i] = np.minimum(best[i], np.hypot(*(rel - u[:, None] * t).T))
    if arc.any():
        i = np.flatnonzero(arc)
        r = 1.0 / kappa[i]
        cx = start[i, 0] - r * np.sin(heading[i])
        cy = start[i, 1] + r * np.cos(heading[i])
        a0 = np.arctan2(start[i, 1] - cy, start[i, 0] - cx)
        aq = np.arctan2(x[i, 1] - cy, x[i, 0] - cx)
        sweep = kappa[i] * length[i]
        d = np.mod(np.where(sweep > 0, aq - a0, a0 - aq), 2 * np.pi)
        inside = d <= np.abs(sweep)
        radial = np.abs(np.hypot(x[i, 0] - cx, x[i, 1] - cy) - np.abs(r))
        best[i] = np.where(inside, np.minimum(best[i], radial), best[i])
    if cl.any():
        i = np.flatnonzero(cl)
        chord = end[i] - start[i]
        c2 = np.maximum(np.einsum("ij,ij->i", chord, chord), 1e-300)
        u = np.clip(np.einsum("ij,ij->i", x[i] - start[i], chord) / c2, 0.0, 1.0) * length[i]
        for _ in range(8):
            p = _eval_points(start[i], heading[i], kappa[i], u, rate[i])
            th = heading_at(heading[i], kappa[i], rate[i], u)
            tx, ty = np.cos(th), np.sin(th)
            dx, dy = p[:, 0] - x[i, 0], p[:, 1] - x[i, 1]
            g = dx * tx + dy * ty
            gp = 1.0 + (kappa[i] + rate[i] * u) * (-dx * ty + dy * tx)
            step = np.where(gp > 0.1, g / np.where(gp > 0.1, gp, 1.0), g)
            u_new = np.clip(u - step, 0.0, length[i])
            done = bool(np.all(np.abs(u_new - u) <= 1e-15 * length[i]))
            u = u_new
            if done:
                break
        p = _eval_points(start[i], heading[i], kappa[i], u, rate[i])
        best[i] = np.minimum(best[i], np.hypot(*(p - x[i]).T))
    return best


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
                                np.array([p.length for p in prims[:-1]]),
                                np.array([p.curvature_rate for p in prims[:-1]]))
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
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per piece: starts (n, 2) m, headings (n,) rad, start curvatures (n,) 1/m and
        curvature rates (n,) 1/m²."""
        cache = self.__dict__.get("_cache")
        if cache is None:
            starts = np.array([p.start for p in self.primitives], dtype=float)
            heads = np.array([p.heading for p in self.primitives], dtype=float)
            kap = np.array([p.curvature for p in self.primitives], dtype=float)
            rate = np.array([p.curvature_rate for p in self.primitives], dtype=float)
            cache = (starts, heads, kap, rate)
            object.__setattr__(self, "_cache", cache)
        return cache

    @property
    def has_clothoids(self) -> bool:
        """Whether any piece is a clothoid (curvature varying along it)."""
        return bool(np.any(self._arrays()[3] != 0.0))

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
        _, heads, kap, rate = self._arrays()
        u = a - self.breaks[k]
        return heading_at(heads[k], kap[k], rate[k], u)

    # -------------------------------------------------------------- public API
    def point(self, s: Any) -> np.ndarray:
        """Point at arc length ``s`` (scalar or array, m); shape (..., 2), m."""
        a, k = self._locate(s)
        starts, heads, kap, rate = self._arrays()
        return _eval_points(starts[k], heads[k], kap[k], a - self.breaks[k], rate[k])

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
        a, k = self._locate(s)
        _, _, kap, rate = self._arrays()
        return kap[k] + rate[k] * (a - self.breaks[k])

    def curvature_bound(self) -> float:
        """Largest |curvature| over the whole locus, 1/m (curvature is linear on each piece,
        so the pieces' ends bound it)."""
        _, _, kap, rate = self._arrays()
        ends = kap + rate * np.diff(self.breaks)
        return float(max(np.abs(kap).max(), np.abs(ends).max()))

    def bounding_box(self) -> np.ndarray:
        """Exact per-axis minimum and maximum of the locus points, ``[[min_x, min_y], [max_x,
        max_y]]``, m: the pieces' ends plus the points where the heading is a multiple of
        90° (on a clothoid piece the heading is quadratic in u: the roots of each)."""
        _, heads, kap, rate = self._arrays()
        cand = [self.breaks]
        q = 0.5 * math.pi
        for k in range(len(self.primitives)):
            a, b = float(self.breaks[k]), float(self.breaks[k + 1])
            L, h, c, r = b - a, float(heads[k]), float(kap[k]), float(rate[k])
            if c == 0.0 and r == 0.0:
                continue
            th = [h, heading_at(h, c, r, L)]
            if r != 0.0 and 0.0 < -c / r < L:               # the heading's turning point
                th.append(h - 0.5 * c * c / r)
            m = np.arange(math.ceil(min(th) / q), math.floor(max(th) / q) + 1)
            if r == 0.0:
                u = (m * q - h) / c
            else:   # 0.5 r u² + c u + (h − m q) = 0
                disc = c * c - 2.0 * r * (h - m * q)
                sq = np.sqrt(np.maximum(disc, 0.0))
                u = np.concatenate([(-c + sq) / r, (-c - sq) / r])
            cand.append(a + np.clip(u[(u >= -1e-12 * L) & (u <= L * (1 + 1e-12))], 0.0, L))
        pts = self.point(np.concatenate(cand))
        return np.stack([pts.min(axis=0), pts.max(axis=0)])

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
        segment, radial projection on an arc, clipped to the piece's ends), on a clothoid
        piece by Newton's method to rounding (:func:`_dist_to_pieces`).

        Args:
            points: shape (..., 2), m, in the locus frame (relative to the start).
        Returns:
            shape (...,), m.
        """
        p = finite_array("points", points, "m")
        if p.shape[-1:] != (2,):
            raise ParameterError(f"points must have shape (..., 2), got {p.shape}")
        flat = p.reshape(-1, 2)
        starts, heads, kap, rate = self._arrays()
        lens = np.diff(self.breaks)
        # an upper bound first (the nearest of dense samples, points on the locus), then only
        # the pieces that can come nearer: every point of a piece lies within half its length
        # of its middle. Pieces up to 4× the median length are found through a k-d tree of
        # their middles (in chunks of points, so memory stays bounded), longer ones directly.
        from scipy.spatial import cKDTree

        best = cKDTree(self.sample(max(200, 4 * len(self.primitives)))).query(flat)[0]
        mids = self.point(0.5 * (self.breaks[:-1] + self.breaks[1:]))
        half = 0.5 * lens
        long_ = half > 4.0 * float(np.median(half))
        short = np.flatnonzero(~long_)
        tree = cKDTree(mids[short]) if short.size else None
        for c in range(0, flat.shape[0], 2000):
            blk = slice(c, c + 2000)
            pts_b, best_b = flat[blk], best[blk]
            cand = []
            if tree is not None:
                hits = tree.query_ball_point(pts_b, best_b + float(half[short].max()))
                cnt = np.fromiter((len(h) for h in hits), dtype=int, count=len(hits))
                ip = np.repeat(np.arange(pts_b.shape[0]), cnt)
                if ip.size:
                    cand.append((ip, short[np.concatenate(hits).astype(int)]))
            for k in np.flatnonzero(long_):
                ip = np.arange(pts_b.shape[0])
                cand.append((ip, np.full(ip.size, k)))
            if not cand:
                continue
            ip = np.concatenate([a for a, _ in cand])
            ik = np.concatenate([b for _, b in cand])
            keep = np.hypot(*(pts_b[ip] - mids[ik]).T) - half[ik] < best_b[ip]
            ip, ik = ip[keep], ik[keep]
            d = _dist_to_pieces(pts_b[ip], starts[ik], heads[ik], kap[ik], rate[ik], lens[ik])
            np.minimum.at(best_b, ip, d)
            best[blk] = best_b
        return best.reshape(p.shape[:-1])

    def describe(self) -> dict:
        """JSON-serialisable description for ``plan.json``."""
        return {"name": self.name, "length_m": self.length, **self.params,
                "primitives": [{"kind": q.kind, "start": list(q.start), "heading_rad": q.heading,
                                "curvature_1_per_m": q.curvature, "length_m": q.length,
                                **({"curvature_rate_1_per_m2": q.curvature_rate}
                                   if q.curvature_rate != 0.0 else {})}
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
                                curvature=q["curvature_1_per_m"], length=q["length_m"],
                                curvature_rate=q.get("curvature_rate_1_per_m2", 0.0))
                      for q in d["primitives"])
    except (KeyError, TypeError) as e:
        raise FileFormatError(f"malformed locus primitive in plan.json: missing {e}") from None
    extra = {k: v for k, v in d.items() if k not in ("name", "length_m", "primitives")}
    return Locus(prims, name=str(d.get("name", "locus")), params=extra)


def arc_chain(start_heading: float, pieces: Sequence[tuple[float, ...]], name: str = "locus",
              params: dict | None = None) -> Locus:
    """A tangent-continuous locus from ``(curvature 1/m, length m)`` pieces, starting at (0, 0).

    Args:
        start_heading: tangent direction at ``s = 0``, rad.
        pieces: ``(curvature, length)`` per piece; curvature 0 is a straight segment; a third
            element, the curvature rate (1/m²), makes the piece a clothoid.
    """
    prims = []
    p = (0.0, 0.0)
    th = float(start_heading)
    for piece in pieces:
        kappa, length = piece[0], piece[1]
        rate = piece[2] if len(piece) > 2 else 0.0
        q = Primitive(start=p, heading=th, curvature=float(kappa), length=float(length),
                      curvature_rate=float(rate))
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


def round_down(x: float, digits: int = 3) -> float:
    """``x`` > 0 rounded down to ``digits`` significant figures (a printed bound that holds)."""
    if not x > 0:
        return x
    e = math.floor(math.log10(x)) - digits + 1
    return math.floor(x / 10.0 ** e) * 10.0 ** e


#: a clipped corner rounding may pass at most this share of its cut from the corner; beyond it
#: (corners turning more than about 147.5°) clipping would lose the locus's shape
CLIPPED_CORNER_REACH = 0.75


class CornerRefusal(ParameterError):
    """A corner that cannot be rounded with the radius asked; ``fits``: a radius that rounds
    it, m (a smaller one does too)."""

    def __init__(self, message: str, fits: float) -> None:
        super().__init__(message)
        self.fits = fits


def refuse_corners(refusals: list[CornerRefusal], radius: float) -> None:
    """Raise the first of ``refusals`` (if any), naming how many more corners fail and a
    radius that fits every one, so that a drawing is mended in one go, not corner by corner."""
    if not refusals:
        return
    if len(refusals) == 1:
        raise refusals[0]
    fits = min(r.fits for r in refusals)
    raise CornerRefusal(f"{refusals[0]} {len(refusals) - 1} more corner(s) cannot be rounded "
                        f"with radius {radius:g} m either; a --corner-radius of at most "
                        f"{fits:.3g} m fits all {len(refusals)}.", fits)


def refuse_swallowing_corner(phi: float, radius: float, cap_in: float, cap_out: float,
                             where: str) -> None:
    """Check the rounding of a corner that turns by ``phi`` (rad) with ``radius`` (m), its cut
    r·tan(|φ|/2) clipped to the lengths its two neighbours may give (``cap_in``, ``cap_out``,
    m: all of an end stretch, half of a shared one).

    Clipped, the arc shrinks to fit (its radius cut/tan(|φ|/2), reported) and, tangent to
    both neighbours at the cut, passes δ = cut·(1 − sin(ψ/2))/cos(ψ/2) = cut·tan(π/4 − ψ/4)
    from the corner (ψ = π − |φ|, the included angle). When δ exceeds
    :data:`CLIPPED_CORNER_REACH` of the cut, which happens only for a corner turning more than
    about 147.5°, the neighbours are too short for any clipped rounding to keep the shape (a V
    that nearly turns back became a 6e-8 m locus, a zig-zag lost half of every leg), and the
    corner is refused at ``where``, naming a radius that rounds it unclipped with δ at most
    that share of what its neighbours may give.
    """
    want = radius * math.tan(0.5 * abs(phi))
    cap = min(cap_in, cap_out)
    if want <= cap:
        return
    half = 0.5 * (math.pi - abs(phi))
    g = (1.0 - math.sin(half)) / math.cos(half)
    if g <= CLIPPED_CORNER_REACH:
        return
    r_ok = round_down(CLIPPED_CORNER_REACH * cap / g * math.tan(half))   # printed: holds
    smaller = (f"a --corner-radius of at most {r_ok:.3g} m rounds it without clipping, passing "
               f"at most {CLIPPED_CORNER_REACH * cap * 1e3:.3g} mm from the corner")
    advice = (f" The path nearly turns back on itself there: to reverse, the motion must stop, "
              f"so plan the parts before and after it as two moves ({smaller})."
              if abs(phi) > math.radians(170) else f" {smaller[0].upper()}{smaller[1:]}.")
    raise CornerRefusal(
        f"the corner at {where} turns by {math.degrees(phi):.1f}° and its neighbours are too "
        f"short to round it with radius {radius:g} m: that needs r·tan(|φ|/2) = "
        f"{want * 1e3:.3g} mm of each side, and {cap * 1e3:.3g} mm is there (all of an end "
        f"stretch, half of a shared one); clipped to fit, the rounding would pass "
        f"{cap * g * 1e3:.3g} mm from the corner, more than {CLIPPED_CORNER_REACH:g} of that, "
        f"and the locus would lose its shape there.{advice}", r_ok)


def polyline_locus(points: Any, corner_radius: float, name: str = "polyline",
                   params: dict | None = None, source: str = "points",
                   rows: Any = None,
                   keep_shape: bool = True) -> Locus:
    """A polyline whose interior corners are replaced by tangent circular arcs.

    Corner handling (the rule :func:`csv_locus` documents):

    - A corner that turns by φ (|φ| < π) gets an arc of radius ``corner_radius`` tangent to
      both segments; it cuts ``t = corner_radius * tan(|φ|/2)`` off each segment.
    - If the cuts do not fit, the arc is clipped: a corner may use at most the whole of an end
      segment and at most half of a segment shared with another corner; the radius then shrinks
      to ``t_max / tan(|φ|/2)``, so the locus still passes through the same straight lines —
      unless that would lose the shape (:func:`refuse_swallowing_corner`: refused).
    - Collinear points (|φ| < 1e-9 rad) are merged without an arc; a reversal (|φ| ≥ π − 1e-6)
      is refused, since the tangent would flip.

    Args:
        points: shape (N, 2), m, N ≥ 2; taken relative to the first point.
        corner_radius: m, > 0.
        source: ``"row"`` to name points by CSV row (header = row 1) in error messages,
            else points are named by 0-based index.
        rows: with ``"row"``, the file line of each point (blank lines skipped; default:
            point j on line j + 2).
        keep_shape: refuse a clipped corner that would lose the polyline's shape
            (:func:`refuse_swallowing_corner`); False clips it anyway — still a valid locus,
            for tests that want planners on every chain of lines and arcs.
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
        if source != "row":
            return f"point {j}"
        return f"row {int(rows[j]) if rows is not None else j + 2}"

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
    refused: list[CornerRefusal] = []
    for k, phi in enumerate(turns):
        left_avail = L[k] if k == 0 else 0.5 * L[k]
        right_avail = L[k + 1] if k + 1 == n_seg - 1 else 0.5 * L[k + 1]
        cut = min(rad * math.tan(0.5 * abs(phi)), left_avail, right_avail)
        if keep_shape:
            try:
                refuse_swallowing_corner(phi, rad, left_avail, right_avail, label(keep[k + 1]))
            except CornerRefusal as e:
                refused.append(e)
        cuts.append(cut)
    refuse_corners(refused, rad)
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


def _check_csv_header(path: Path, header: list[str]) -> None:
    """Refuse a locus CSV whose header (its first line, parsed) is not ``x,y``, before its rows
    are read, saying why when the cause is plain (another separator, a comment line): the
    rows' parse error ("column 'x;y' is not a number") pointed at the wrong line."""
    cols = [c.lower() for c in header]
    if cols == ["x", "y"]:
        return
    head = ",".join(header)
    why = ""
    for sep, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "bars")):
        if len(cols) == 1 and [c.strip() for c in cols[0].split(sep)] == ["x", "y"]:
            why = f": the file is separated by {name}; use commas"
    if head.startswith("#"):
        why = ": the first line must be the header (comment lines are not read)"
    elif not head:
        why = ": the first line is blank"
    raise FileFormatError(f"{path}:1: header must be 'x,y', got {head[:60]!r}{why}")


def csv_locus(path: str | Path, corner_radius: float = 0.005, units: str = "m",
              corner_angle: float | None = None, fit_tol: float | None = None,
              smooth: float = 0.0) -> Locus:
    """A user locus from a CSV file (docs/readings.md §3): header ``x,y``, one point per row.

    The locus starts at the first point and is taken relative to it. The points sample a
    smooth curve except at corners (vertices turning by more than ``corner_angle``, default
    30°), which are rounded with ``corner_radius``: see :func:`planners.locus_fit.points_locus`
    (a polyline whose every vertex is a corner is :func:`polyline_locus`, as before).

    Args:
        units: a key of :data:`UNITS` (default ``"m"``): the unit of the file's numbers.
        corner_angle: rad; fit_tol: the clothoid spline's distance from the spline, m.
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
    _, data, lines = read_numeric_csv(path, max_rows=MAX_CSV_POINTS, lines=True,
                                      check_header=lambda h: _check_csv_header(path, h))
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
                            source="row", rows=lines)
    except ParameterError as e:
        raise FileFormatError(f"{path}: {e}") from None


#: Most points a CSV locus may hold (a spline through more would take gigabytes).
MAX_CSV_POINTS = 1_000_000

#: Length units a locus file may be given in (--units), and their size in metres.
UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "in": 0.0254}


def unit_scale(units: str) -> float:
    """Metres per ``units`` (a key of :data:`UNITS`); ParameterError naming the choices otherwise."""
    if units not in UNITS:
        raise ParameterError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    return UNITS[units]


def _wrap(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return float((a + math.pi) % (2 * math.pi) - math.pi) if a != math.pi else a
