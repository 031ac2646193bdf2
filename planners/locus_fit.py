"""Smooth loci from points and curves: a C² spline held as a clothoid spline.

A user's points (a CSV, a sampled CAD curve) sample a smooth curve except at the vertices
where the contour turns sharply. :func:`points_locus` builds the :class:`planners.locus.Locus`
of such points in three steps:

1. **Corners.** The turning angle at every interior vertex (the angle between the incoming
   and the outgoing chord) is compared with ``corner_angle`` (default 30°): a vertex that
   turns by more is a corner, every other vertex lies on a smooth stretch. A closed contour
   (first point = last point) whose closing vertex is not a corner is closed smoothly.
2. **Smooth stretches.** The points between two corners (or the ends) are interpolated by a
   chord-length C² cubic spline (``scipy.interpolate.CubicSpline``: periodic on a smoothly
   closed contour, not-a-knot otherwise). A stretch of two points, or of collinear points, is
   a straight segment.
3. **Clothoid spline.** Every smooth stretch is represented by a chain of clothoid pieces,
   one per knot interval, whose curvature is linear in arc length and *continuous* across the
   knots (and across the closure of a closed curve); each piece is as long as the spline's
   arc over the interval, its knot curvatures are the spline's corrected (least squares,
   smoothly) so that the chain turns exactly as the spline does over every 8 intervals
   (:func:`fit_clothoids`). The knots are refined until the chain lies within ``tol``
   (default 1 µm) of the spline and its curvature within ``kappa_tol`` (default 1 %) of the
   spline's, relative to the stretch's largest curvature (what a curvature error costs a
   planner is κ_err·v², against the κ_max·v² that limits its speed). Corners are rounded
   with arcs of ``corner_radius`` (a corner is where the curvature may jump).

Why clothoid pieces rather than the spline itself: every consumer of a :class:`Locus` (the
planners' fast paths, the exact distance, ``plan.json``) works on pieces whose heading is a
polynomial in arc length, so arc length is exact by construction (no numerical
reparameterisation of the spline), and the curvature is continuous like the spline's. A
densely sampled circle is a chain of pieces of one curvature 1/r, not a polyline with a small
arc at every vertex. (Until December 2026 the stretches were arc splines, biarcs whose
curvature was piecewise constant within 1 % of the spline's; the corners still use biarcs.)

What is reported (``Locus.params["fit"]``, also in ``plan.json``): the largest distance of the
locus from the given points (corner points included: rounding cuts them) and from the
polyline through them, the clothoid spline's distance from the spline, the largest curvature
step between neighbouring pieces (0 up to rounding inside a smooth stretch), the corners
found, and the self-intersections of the result (:func:`self_intersections`; a figure-8 is a
real task, so they are reported, not refused).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from models.errors import ParameterError
from models.validate import as_float, finite_array, non_negative, positive
from planners.locus import (MAX_CLOTHOID_TURN, SMOOTH_TOL, CornerRefusal, Locus, Primitive,
                            _eval_points, _wrap, gauss_legendre_01, heading_at, polyline_locus,
                            refuse_corners, refuse_swallowing_corner, round_down)

#: two consecutive points of a curve closer than this share of the chords beside them, either
#: of them a corner, are refused as a near-repeat: the chord between them has an arbitrary direction,
#: which made a pair of ~87° corners with radii of 1e-10 m out of a point 1 nm off a sampled arc
NEAR_REPEAT = 1e-3

#: A turn at a vertex of more than this is a corner by default, rad.
CORNER_ANGLE = math.radians(30.0)
#: The clothoid spline's default largest distance from the spline it represents, m.
FIT_TOL = 1e-6
#: The default largest difference between the pieces' and the spline's curvature, relative to the
#: stretch's largest curvature.
KAPPA_TOL = 0.01
#: Most given points stored in ``params["given_points_m"]`` (for the Rerun view).
MAX_STORED_POINTS = 2000
#: Most pieces one smooth stretch may take before the fit gives up refining.
MAX_PIECES = 5000


@dataclass(frozen=True)
class FitSettings:
    """How points become a locus.

    Attributes:
        corner_angle: a vertex turning by more than this is a corner, rad, in (0, π).
        corner_radius: radius of the arc that rounds each corner, m (> 0).
        tol: largest distance of the clothoid spline from the C² spline, m (> 0).
        kappa_tol: largest difference of the pieces' curvature from the spline's curvature,
            relative to the stretch's largest curvature (at least 1/its length), in (0, 1).
        smooth: 0 (default): the spline passes through every point; > 0: a smoothing
            spline (``scipy.interpolate.splprep``) whose RMS distance from the points of a
            stretch is about ``smooth``, m — for measured, noisy points.
    """

    corner_angle: float = CORNER_ANGLE
    corner_radius: float = 0.005
    tol: float = FIT_TOL
    kappa_tol: float = KAPPA_TOL
    smooth: float = 0.0

    def __post_init__(self) -> None:
        a = as_float("corner_angle", self.corner_angle, "rad")
        if not 0.0 < a < math.pi:
            raise ParameterError(f"corner_angle must lie in (0, 180) degrees, got "
                                 f"{math.degrees(a):g}")
        positive("corner_radius", self.corner_radius, "m")
        positive("fit tolerance", self.tol, "m")
        k = as_float("kappa_tol", self.kappa_tol)
        if not 0.0 < k < 1.0:
            raise ParameterError(f"kappa_tol must lie in (0, 1), got {k:g}")
        non_negative("smooth", self.smooth, "m")

    def as_dict(self) -> dict[str, float]:
        return {"corner_angle_deg": math.degrees(self.corner_angle),
                "corner_radius_m": self.corner_radius, "fit_tol_m": self.tol,
                "kappa_tol": self.kappa_tol, "smooth_m": self.smooth}


# ----------------------------------------------------------------------------- curves
class Curve(Protocol):
    """A regular parametric plane curve on ``[u0, u1]``."""

    u0: float
    u1: float

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P(u), P'(u), P''(u) at the parameters ``u`` (n,); each (n, 2), m."""
        ...


@dataclass(frozen=True)
class SplineCurve:
    """Chord-length C² cubic spline through ``points`` (n, 2), m; periodic if ``closed``."""

    points: np.ndarray
    closed: bool = False
    #: the chord-length parameter of each point, (n,), m (computed)
    u_points: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        p = np.asarray(self.points, dtype=float)
        u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        if self.closed:
            p = p.copy()
            p[-1] = p[0]
            bc = "periodic"
        else:
            bc = "not-a-knot" if p.shape[0] > 3 else "natural"
        object.__setattr__(self, "_cs", CubicSpline(u, p, axis=0, bc_type=bc))
        object.__setattr__(self, "u_points", u)

    @property
    def u0(self) -> float:
        return 0.0

    @property
    def u1(self) -> float:
        return float(self.u_points[-1])

    @property
    def breaks(self) -> np.ndarray:
        """The spline's knots (where its third derivative jumps)."""
        return self.u_points

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cs = self._cs  # type: ignore[attr-defined]
        return cs(u), cs(u, 1), cs(u, 2)

    def velocity(self, u: np.ndarray, piece: np.ndarray | None = None) -> np.ndarray:
        """P'(u) alone, (n, 2), m per unit of u (for the arc length); ``piece``: the spline
        interval of each u if known (then no search)."""
        cs = self._cs  # type: ignore[attr-defined]
        if piece is None:
            return cs(u, 1)
        t = (u - cs.x[piece])[:, None]
        c = cs.c[:, piece]                                  # (4, n, 2)
        return (3.0 * c[0] * t + 2.0 * c[1]) * t + c[2]

    def piece_of(self, u: np.ndarray) -> np.ndarray:
        """The spline interval each parameter u lies in, (n,) int."""
        return np.clip(np.searchsorted(self.u_points, u, side="right") - 1, 0,
                       self.u_points.size - 2)


@dataclass(frozen=True)
class SmoothingSplineCurve:
    """Parametric C² smoothing cubic B-spline near ``points`` (n ≥ 4, 2), m: the sum of
    squared distances is at most n·rms² (``scipy.interpolate.splprep``, s = n·rms²);
    periodic if ``closed``. Parameter in [0, 1]; ``u_points``: the parameter of each point."""

    points: np.ndarray
    rms: float
    closed: bool = False
    u_points: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import splprep

        p = np.asarray(self.points, dtype=float).copy()
        if self.closed:
            p[-1] = p[0]
        tck, u = splprep([p[:, 0], p[:, 1]], s=p.shape[0] * self.rms ** 2,
                         per=1 if self.closed else 0, k=3, quiet=2)
        object.__setattr__(self, "_tck", tck)
        object.__setattr__(self, "u_points", np.asarray(u, dtype=float))

    u0: float = field(default=0.0, init=False)
    u1: float = field(default=1.0, init=False)

    @property
    def breaks(self) -> np.ndarray:
        """The B-spline's distinct knots within [0, 1]."""
        knots: np.ndarray = np.asarray(self._tck[0])  # type: ignore[attr-defined]
        t = np.unique(knots.astype(float))
        return t[(t >= 0.0) & (t <= 1.0)]

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from scipy.interpolate import splev

        tck = self._tck  # type: ignore[attr-defined]
        out = [np.stack(splev(np.asarray(u, dtype=float), tck, der=d), axis=-1) for d in (0, 1, 2)]
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class BezierCurve:
    """A Bézier curve of any degree with control points ``ctrl`` (k+1, 2), m, on [0, 1]."""

    ctrl: np.ndarray
    u0: float = 0.0
    u1: float = 1.0

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.asarray(self.ctrl, dtype=float)
        d1 = (c.shape[0] - 1) * np.diff(c, axis=0)
        d2 = (d1.shape[0] - 1) * np.diff(d1, axis=0) if d1.shape[0] > 1 else np.zeros((1, 2))
        return _bernstein(c, u), _bernstein(d1, u), _bernstein(d2, u)


def _bernstein(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Σ_i c_i B_{i,n}(u), (len(u), 2)."""
    n = c.shape[0] - 1
    u = np.asarray(u, dtype=float)[:, None]
    out = np.zeros((u.shape[0], 2))
    for i in range(n + 1):
        out += math.comb(n, i) * u ** i * (1 - u) ** (n - i) * c[i]
    return out


@dataclass(frozen=True)
class EllipseCurve:
    """``centre + cos(u)·major + sin(u)·minor`` for u in [u0, u1] (rad); vectors in m."""

    centre: tuple[float, float]
    major: tuple[float, float]
    minor: tuple[float, float]
    u0: float
    u1: float

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(u)[:, None], np.sin(u)[:, None]
        a, b = np.array(self.major), np.array(self.minor)
        return np.array(self.centre) + c * a + s * b, -s * a + c * b, -c * a - s * b


@dataclass(frozen=True)
class FunctionCurve:
    """A curve given by a function ``f(u) -> (P, P', P'')`` (each (n, 2)) on [u0, u1]."""

    f: Callable[..., tuple[np.ndarray, ...]]
    u0: float
    u1: float
    #: parameters where the curve is less smooth (a B-spline's knots), for the arc length
    breaks: tuple[float, ...] = ()

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, d1, d2 = self.f(u)
        return p, d1, d2


@dataclass(frozen=True)
class ReversedCurve:
    """``curve`` travelled from its end to its start."""

    curve: Any

    @property
    def u0(self) -> float:
        return float(self.curve.u0)

    @property
    def u1(self) -> float:
        return float(self.curve.u1)

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, d1, d2 = self.curve.eval(self.u0 + self.u1 - np.asarray(u, dtype=float))
        return p, -d1, d2


def curvature_of(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Signed curvature (x'y'' − y'x'')/|P'|³ of a parametric curve, 1/m; shape (n,)."""
    sp = np.hypot(d1[:, 0], d1[:, 1])
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(sp, 1e-100) ** 3


# ------------------------------------------------------------------------------ arcs
@dataclass
class Seg:
    """One line, arc or clothoid piece of a chain being built, in absolute coordinates (m, rad,
    1/m; ``rate`` = dκ/du, 1/m²)."""

    start: np.ndarray
    heading: float
    kappa: float
    length: float
    rate: float = 0.0

    @property
    def end(self) -> np.ndarray:
        return _eval_points(self.start, self.heading, self.kappa, np.array(self.length), self.rate)

    @property
    def end_heading(self) -> float:
        return float(heading_at(self.heading, self.kappa, self.rate, self.length))

    @property
    def end_kappa(self) -> float:
        return self.kappa + self.rate * self.length

    def at(self, u: float) -> tuple[np.ndarray, float]:
        """Point and heading at local arc length ``u``."""
        return (_eval_points(self.start, self.heading, self.kappa, np.array(u), self.rate),
                heading_at(self.heading, self.kappa, self.rate, u))

    def reversed(self) -> "Seg":
        # travelled backwards, v = L − u: κ_rev(v) = −κ(L − v) = −κ_end + σ v
        return Seg(self.end, self.end_heading + math.pi, -self.end_kappa, self.length, self.rate)


def _arc_to(p: np.ndarray, th: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Arcs from points ``p`` (n, 2) with headings ``th`` (n,) to points ``q``: curvature,
    length, end heading, each (n,). Half the sweep is the angle φ of the chord off the
    tangent: κ = 2 sin φ / c, length = c φ / sin φ."""
    d = q - p
    c = np.hypot(d[:, 0], d[:, 1])
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]) - th + np.pi, 2 * np.pi) - np.pi
    kappa = 2.0 * np.sin(phi) / np.maximum(c, 1e-300)
    small = np.abs(phi) < 1e-7
    ratio = np.where(small, 1.0 + phi * phi / 6.0, phi / np.where(small, 1.0, np.sin(phi)))
    return kappa, c * ratio, th + 2.0 * phi


def biarcs(p0: np.ndarray, t0: np.ndarray, p1: np.ndarray, t1: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Equal-chord biarcs from (p0, unit tangent t0) to (p1, t1), each (n, 2).

    The two control points p0 + α t0 and p1 − α t1 lie 2α apart, so α solves
    2(1 − t0·t1) α² + 2 (v·t) α − v·v = 0 with v = p1 − p0, t = t0 + t1; the joint J is their
    midpoint. Returns (J (n, 2), κ1, L1, κ2, L2, ok (n,) bool); ``ok`` is False where no
    such biarc exists (the tangents point against the chord).
    """
    v = p1 - p0
    t = t0 + t1
    a = 2.0 * (1.0 - np.einsum("ij,ij->i", t0, t1))
    b = np.einsum("ij,ij->i", v, t)
    c = np.einsum("ij,ij->i", v, v)
    disc = np.sqrt(np.maximum(b * b + a * c, 0.0))
    den = b + disc
    ok = (den > 1e-300) & (c > 0)
    alpha = np.where(ok, c / np.where(ok, den, 1.0), 0.0)
    j = 0.5 * (p0 + alpha[:, None] * t0 + p1 - alpha[:, None] * t1)
    th0 = np.arctan2(t0[:, 1], t0[:, 0])
    k1, l1, thj = _arc_to(p0, th0, j)
    k2, l2, _ = _arc_to(j, thj, p1)
    ok &= (l1 > 0) & (l2 > 0)
    return j, k1, l1, k2, l2, ok


@dataclass(frozen=True)
class CurveFit:
    """The clothoid spline of one curve: its pieces and how well it fits.

    Attributes:
        segs: the pieces in travel order, one per knot interval (curvature linear in arc
            length on each, continuous across the knots).
        knots: the curve parameters of the knots, (m+1,).
        deviation: largest distance of the pieces from the curve at the test points, m.
        kappa_error: largest |κ_piece − κ_curve| at the test points, 1/m.
        tol_met: whether every tolerance was met (else the refinement hit MAX_PIECES).
    """

    segs: list[Seg]
    knots: np.ndarray
    deviation: float
    kappa_error: float
    tol_met: bool


#: Gauss–Legendre nodes and weights on [0, 1] for the curves' arc length and turning.
_GX, _GW = gauss_legendre_01(16)
_GX8, _GW8 = gauss_legendre_01(8)
#: Most a fitted piece may turn (max |κ| × length), rad: well inside MAX_CLOTHOID_TURN.
_PIECE_TURN = 0.25


class _ArcLength:
    """Arc length S(u) of a curve from its start, m, to rounding: Gauss–Legendre over the
    curve's smooth pieces (between its ``breaks``, if it has any; each halved until 8 points
    on it and 8 on each half agree to 1e-13), then 16 points within the piece a query falls
    in."""

    def __init__(self, curve: Any) -> None:
        u0, u1 = float(curve.u0), float(curve.u1)
        b = np.asarray(getattr(curve, "breaks", ()), dtype=float)
        b = np.unique(np.concatenate([[u0, u1], b[(b > u0) & (b < u1)],
                                      np.linspace(u0, u1, 65)]))
        lo, hi = b[:-1].copy(), b[1:].copy()
        pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for rnd in range(12):
            mid = 0.5 * (lo + hi)
            three = self._gl(curve, np.concatenate([lo, lo, mid]), np.concatenate([hi, mid, hi]),
                             _GX8, _GW8).reshape(3, -1)
            halves = three[1] + three[2]
            bad = np.abs(halves - three[0]) > 1e-13 * np.maximum(halves, 1e-300)
            if rnd == 11:
                bad[:] = False
            pieces.append((lo[~bad], hi[~bad], halves[~bad]))
            if not bad.any():
                break
            lo, hi = np.concatenate([lo[bad], mid[bad]]), np.concatenate([mid[bad], hi[bad]])
        lo = np.concatenate([q[0] for q in pieces])
        hi = np.concatenate([q[1] for q in pieces])
        ln = np.concatenate([q[2] for q in pieces])
        order = np.argsort(lo)
        self.curve = curve
        self.b = np.concatenate([lo[order], hi[order][-1:]])
        self.S = np.concatenate([[0.0], np.cumsum(ln[order])])

    @staticmethod
    def _gl(curve: Any, a: np.ndarray, c: np.ndarray, x: np.ndarray | None = None,
            w: np.ndarray | None = None) -> np.ndarray:
        x = _GX if x is None else x
        w = _GW if w is None else w
        uq = a[:, None] + (c - a)[:, None] * x[None, :]
        if hasattr(curve, "piece_of"):      # each interval lies in one polynomial piece
            piece = np.repeat(curve.piece_of(np.minimum(a, c) + 0.5 * np.abs(c - a)), x.size)
            d1 = curve.velocity(uq.ravel(), piece)
        else:
            d1 = curve.eval(uq.ravel())[1]
        sp = np.hypot(d1[:, 0], d1[:, 1]).reshape(uq.shape)
        return (c - a) * (sp @ w)

    def __call__(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        j = np.clip(np.searchsorted(self.b, u, side="right") - 1, 0, self.b.size - 2)
        return self.S[j] + self._gl(self.curve, self.b[j], u)


#: Knot intervals per block of :func:`_knot_curvatures` (the heading is exact at block ends).
_BLOCK = 8


def _block_of(m: int) -> np.ndarray:
    """The block index of each of ``m`` knot intervals, (m,)."""
    return np.arange(m) // _BLOCK


def _knot_curvatures(dtheta: np.ndarray, h: np.ndarray, k_hat: np.ndarray, periodic: bool
                     ) -> np.ndarray:
    """Curvatures κ_k at the knots (m+1,): the curve's own ``k_hat`` corrected, as little as
    possible in least squares, so that the clothoid spline turns exactly as the curve does
    over every block of :data:`_BLOCK` knot intervals, Σ h_k (κ_k + κ_k+1)/2 = Σ Δθ_k (and, on
    a closed curve, κ_m = κ_0: the curvature continuous across the closure).

    Why blocks, not every interval: an equation per interval leaves only the mode
    κ_k = a_k + (−1)^k x free, and the trapezoid errors of unevenly refined intervals then
    make the curvature zig-zag from knot to knot (within tolerance, but every zig-zag is a
    local minimum of a planner's velocity limit curve). Over a block the correction is smooth:
    κ = k_hat + Aᵀy with (A Aᵀ) y = b − A k_hat, A Aᵀ tridiagonal and small."""
    m = h.size
    blk = _block_of(m)
    nb = int(blk[-1]) + 1
    rows = nb + (1 if periodic else 0)
    A = np.zeros((rows, m + 1))
    np.add.at(A, (blk, np.arange(m)), 0.5 * h)
    np.add.at(A, (blk, np.arange(1, m + 1)), 0.5 * h)
    b = np.bincount(blk, weights=dtheta, minlength=nb).astype(float)
    if periodic:
        A[-1, 0], A[-1, m] = -1.0, 1.0
        b = np.append(b, 0.0)
    y = np.linalg.solve(A @ A.T, b - A @ k_hat)
    return k_hat + A.T @ y


def _refuse_too_sharp(p: np.ndarray, k_hat: np.ndarray, h: np.ndarray) -> None:
    """Raise for a curve that the clothoid spline cannot follow within :data:`MAX_PIECES`
    pieces (a near-cusp): knot points ``p`` (m+1, 2) m, curvatures ``k_hat`` (m+1,) 1/m,
    piece lengths ``h`` (m,) m."""
    k = int(np.argmax(np.abs(k_hat)))
    kmax = float(abs(k_hat[k]))
    raise ParameterError(
        f"a smooth piece of the locus turns too sharply to follow near ({p[k][0]:.6g}, "
        f"{p[k][1]:.6g}) m: its curvature reaches {kmax:.3g} 1/m (a radius of "
        f"{1.0 / max(kmax, 1e-300):.3g} m) over {float(h.min()):.3g} m, a near-cusp that "
        f"{MAX_PIECES} pieces of the clothoid spline do not resolve; round it in the drawing "
        f"or give the curve a radius the rig can follow")


def _chain_headings(th0: float, kap: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Headings at the knots (m+1,) of clothoid pieces from heading ``th0``, rad."""
    return th0 + np.concatenate([[0.0], np.cumsum(0.5 * h * (kap[:-1] + kap[1:]))])


def _clothoid_chain(p0: np.ndarray, th: np.ndarray, kap: np.ndarray, h: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Chords (m, 2) and knot points (m+1, 2) of the clothoid pieces from ``p0``, m."""
    rate = np.diff(kap) / h
    chords = _eval_points(np.zeros((h.size, 2)), th[:-1], kap[:-1], h, rate)
    return chords, np.vstack([p0[None, :], p0[None, :] + np.cumsum(chords, axis=0)])


def fit_clothoids(curve: Any, tol: float = FIT_TOL, kappa_tol: float = KAPPA_TOL,
                  forced: Sequence[float] = (), n0: int = 16, periodic: bool = False
                  ) -> CurveFit:
    """The clothoid spline of ``curve`` (a :class:`Curve`): one piece per knot interval, its
    curvature linear in arc length and continuous across the knots, its heading equal to the
    curve's at every :data:`_BLOCK`-th knot (:func:`_knot_curvatures`), its length the curve's
    arc length.

    Every knot interval is halved until (i) the piece started at the curve's knot point ends
    within ``tol/2 · h/L`` of the next one (these errors add up along the chain, to at most
    tol/2), (ii) at 1/4, 1/2 and 3/4 of it the piece lies within tol/2 of the curve and (iii)
    its curvature within ``kappa_tol`` of the curve's (relative to the stretch's largest
    curvature) and (iv) it turns by at most 0.25 rad. Arc lengths are the curve's to
    rounding (:class:`_ArcLength`). On a closed curve the pieces' lengths are then adjusted
    (by less than tol/2 in all) so that the chain closes exactly; an open chain ends within
    tol/2 of the curve's end.
    ``forced``: parameters that must be knots (a contour's start inside a stretch);
    ``periodic``: the curve is closed smoothly: if its ends, tangents and curvatures meet, the
    chain's curvature is made continuous across the closure too.
    """
    u0, u1 = float(curve.u0), float(curve.u1)
    if not u1 > u0:       # the headings come from P'(u): the curve is travelled as u grows
        raise ValueError(f"a curve's parameter must increase along it, got [{u0}, {u1}]")
    base = np.linspace(u0, u1, max(int(n0), 1) + 1)
    fk = np.clip(np.asarray(forced, dtype=float), u0, u1)
    if fk.size:     # a forced knot replaces the uniform knots within 1/4 interval of it
        near = np.abs(base[:, None] - fk[None, :]).min(axis=1) < 0.25 * (u1 - u0) / max(n0, 1)
        near[0] = near[-1] = False
        base = base[~near]
    knots = np.unique(np.concatenate([base, fk]))
    probe = np.linspace(u0, u1, 65)
    pp, pd1, pd2 = curve.eval(probe)
    scale_len = float(np.sum(np.hypot(*np.diff(pp, axis=0).T)))
    # curvature errors are relative to the stretch's largest curvature (or 1/its length):
    # what an error costs a planner is κ_err·v², against the κ_max·v² that limits the speed
    k_ref = max(1.0 / max(scale_len, 1e-12), float(np.abs(curvature_of(pd1, pd2)).max()))
    fr = np.array([0.25, 0.5, 0.75])
    arc = _ArcLength(curve)
    if periodic:    # closed with the tangent and the curvature continuous across the closure
        e, e1, e2 = curve.eval(np.array([u0, u1]))
        ke = curvature_of(e1, e2)
        periodic = (float(np.hypot(*(e[1] - e[0]))) <= 1e-9 * max(scale_len, 1e-300)
                    and abs(_wrap(math.atan2(e1[1, 1], e1[1, 0]) - math.atan2(e1[0, 1], e1[0, 0])))
                    <= SMOOTH_TOL and abs(float(ke[1] - ke[0])) <= 1e-6 * k_ref)
    while True:
        p, d1, d2 = curve.eval(knots)
        sp = np.hypot(d1[:, 0], d1[:, 1])
        if np.any(sp <= 0):
            k = int(np.argmin(sp))
            end = (" at its end: a control point on the end point, which makes the curvature "
                   "unbounded there (move the handle off the end point)"
                   if k in (0, knots.size - 1) else ": a cusp")
            raise ParameterError(f"a smooth piece of the locus has a zero tangent at "
                                 f"({p[k][0]:.6g}, {p[k][1]:.6g}) m{end}; the planners need "
                                 f"its tangent and curvature everywhere")
        m = knots.size - 1
        a, b = knots[:-1], knots[1:]
        s_knots = arc(knots)
        h = np.diff(s_knots)
        length = float(h.sum())
        if np.any(h <= 1e-12 * length):    # refined down to nothing: the curve nearly stops
            _refuse_too_sharp(p, curvature_of(d1, d2), h)
        k_hat = curvature_of(d1, d2)
        k_ref = max(k_ref, float(np.abs(k_hat).max()))
        # the curve's headings at the knots, unwrapped by a rough turning (the trapezoid of
        # κ ds: each interval turns by less than π once (iv) holds): exact to rounding
        ang = np.arctan2(d1[:, 1], d1[:, 0])
        rough = 0.5 * h * (k_hat[:-1] + k_hat[1:])
        turn = rough + np.mod(np.diff(ang) - rough + np.pi, 2 * np.pi) - np.pi
        kap = _knot_curvatures(turn, h, k_hat, periodic)
        th = _chain_headings(ang[0], kap, h)      # the curve's at every block end
        rate = np.diff(kap) / h
        chords, _ = _clothoid_chain(p[0], th, kap, h)
        local = np.hypot(*(chords - np.diff(p, axis=0)).T)          # (i)
        # (ii), (iii): the piece from the curve's knot point against the curve at the probes
        uq = a[:, None] + (b - a)[:, None] * fr[None, :]
        sq = arc(uq.ravel()) - np.repeat(s_knots[:-1], fr.size)
        xq, dq1, dq2 = curve.eval(uq.ravel())
        rep = np.repeat(np.arange(m), fr.size)
        on = p[rep] + _eval_points(np.zeros((rep.size, 2)), th[rep], kap[rep], sq, rate[rep])
        dev = np.hypot(*(on - xq).T).reshape(m, fr.size).max(axis=1)
        kerr_q = np.abs(kap[rep] + rate[rep] * sq - curvature_of(dq1, dq2)).reshape(m, fr.size)
        kerr = np.maximum(kerr_q.max(axis=1),
                          np.maximum(np.abs(kap[:-1] - k_hat[:-1]), np.abs(kap[1:] - k_hat[1:])))
        # a piece's heading error comes from the block's earlier pieces: (i) and (ii) refine
        # the whole block
        blk = _block_of(m)
        off = (local > 0.5 * tol * h / max(length, 1e-300)) | (dev > 0.5 * tol)
        bad = (np.isin(blk, blk[off]) | (kerr > kappa_tol * k_ref)
               | (np.maximum(np.abs(kap[:-1]), np.abs(kap[1:])) * h > _PIECE_TURN)
               | (np.abs(turn) > _PIECE_TURN))
        if not bad.any() or m + int(bad.sum()) > MAX_PIECES:
            if np.any(np.maximum(np.abs(kap[:-1]), np.abs(kap[1:])) * h > MAX_CLOTHOID_TURN):
                _refuse_too_sharp(p, k_hat, h)
            break
        knots = np.sort(np.concatenate([knots, a[bad] + 0.5 * (b - a)[bad]]))
    # the lengths' last bit: end exactly where the curve ends (Gauss-Newton on a
    # scaling h_k (1 + λ·t_k) along each chord's direction t_k, λ in R²)
    target = p[-1] - p[0]
    for _ in range(3 if periodic else 0):
        chords, pts = _clothoid_chain(p[0], th, kap, h)
        miss = chords.sum(axis=0) - target
        if float(np.hypot(*miss)) <= 1e-14 * max(length, 1e-300):
            break
        t = chords / np.maximum(np.hypot(*chords.T), 1e-300)[:, None]
        G = np.einsum("k,ki,kj->ij", h, t, t)
        lam = np.linalg.lstsq(G, -miss, rcond=1e-10)[0]
        h = h * (1.0 + t @ lam)
        kap = _knot_curvatures(turn, h, k_hat, periodic)
        th = _chain_headings(th[0], kap, h)
    rate = np.diff(kap) / h
    chords, pts = _clothoid_chain(p[0], th, kap, h)
    segs = [Seg(pts[i].copy(), float(th[i]), float(kap[i]), float(h[i]), float(rate[i]))
            for i in range(m)]
    drift = np.hypot(*(pts - p).T)           # the chain's knots off the curve's knots
    dev_all = float(max((dev + drift[:-1]).max(), drift[-1]))
    return CurveFit(segs, knots, dev_all, float(kerr.max()), not bad.any())


# ------------------------------------------------------------------------ chains
def chain_length(chain: Sequence[Seg]) -> float:
    return float(sum(s.length for s in chain))


def _point_along(chain: Sequence[Seg], t: float) -> tuple[np.ndarray, float]:
    """Point (m) and heading (rad) ``t`` m along ``chain`` (its end if t ≥ its length)."""
    for s in chain:
        if t <= s.length:
            p, th = s.at(t)
            return np.asarray(p, dtype=float), float(th)
        t -= s.length
    return chain[-1].end, chain[-1].end_heading


def trim_start(chain: list[Seg], t: float) -> list[Seg]:
    """``chain`` without its first ``t`` m of arc length."""
    out = list(chain)
    while out and t >= out[0].length - 1e-15:
        t -= out.pop(0).length
    if out and t > 0:
        s = out[0]
        p, th = s.at(t)
        out[0] = Seg(p, th, s.kappa + s.rate * t, s.length - t, s.rate)
    return out


def trim_end(chain: list[Seg], t: float) -> list[Seg]:
    """``chain`` without its last ``t`` m of arc length."""
    out = list(chain)
    while out and t >= out[-1].length - 1e-15:
        t -= out.pop().length
    if out and t > 0:
        s = out[-1]
        out[-1] = Seg(s.start, s.heading, s.kappa, s.length - t, s.rate)
    return out


def _abs_turn(kappa: float, rate: float, a: float, b: float) -> float:
    """∫|κ + rate·u| du over [a, b] of one piece, rad (κ linear in u may change sign)."""
    def F(u: float) -> float:
        return kappa * u + 0.5 * rate * u * u
    if rate != 0.0:
        u0 = -kappa / rate
        if a < u0 < b:
            return abs(F(u0) - F(a)) + abs(F(b) - F(u0))
    return abs(F(b) - F(a))


def turn_near_end(chain: Sequence[Seg], t: float, at_end: bool) -> float:
    """How much the first (``at_end`` False) or last ``t`` m of ``chain`` turn, ∫|κ| ds, rad."""
    out = 0.0
    for s in (reversed(chain) if at_end else chain):
        if t <= 0:
            break
        u = min(t, s.length)
        out += (_abs_turn(s.kappa, s.rate, s.length - u, s.length) if at_end
                else _abs_turn(s.kappa, s.rate, 0.0, u))
        t -= u
    return out


def _largest_fitting_cut(chain: Sequence[Seg], at_end: bool, cap: float, allowed: float
                         ) -> float:
    """The largest cut t ≤ ``cap`` (m) off the end (``at_end``) or start of ``chain`` whose
    stretch turns by at most ``allowed`` rad (:func:`turn_near_end` grows with t)."""
    def turn(t: float) -> float:
        return turn_near_end(chain, t, at_end)

    if turn(cap) <= allowed:
        return cap
    lo, hi = 0.0, cap
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if turn(mid) <= allowed else (lo, mid)
    return lo


#: a corner's rounding may take from a curved neighbour a stretch that turns by at most this
#: share of the corner's own turn, so that the arcs replace a nearly straight neighbourhood
#: (two tangents meeting at the corner's angle) and not a piece of the curve's shape
CORNER_NEIGHBOUR_TURN = 0.5
#: ... and always this much, rad (≈ 2.9°): a slight corner (a smoothing spline's junction)
#: cuts so little that its neighbour's turn there is no shape to keep
CORNER_NEIGHBOUR_TURN_MIN = 0.05


#: a gap between two runs up to this is closed by shifting what follows, m; a larger one
#: (a drawing's pieces within --gap-tol of each other) is bridged by the junction's arcs
GAP_SHIFT = 1e-9


def bridge_cut(gap: float, radius: float) -> float:
    """The cut each side of a junction needs to bridge a gap of ``gap`` (m) with arcs about as
    gentle as ``radius`` (m): a biarc that shifts sideways by g over 2c bends by about 2g/c²,
    within 1/(2r) for c ≥ 2√(g·r). Zero for a gap up to :data:`GAP_SHIFT`."""
    return 2.0 * math.sqrt(gap * radius) if gap > GAP_SHIFT else 0.0


@dataclass(frozen=True)
class Corner:
    """A rounded corner: where it was, how much it turned and the radius it got."""

    index: int          #: vertex index (points) or piece index (CAD)
    point: tuple[float, float]
    turn_deg: float
    radius_m: float     #: the smallest radius of its rounding arcs
    clipped: bool       #: whether the neighbours were too short for the full radius


def join_with_corners(runs: list[list[Seg]], corner_at: list[tuple[int, tuple[float, float]]],
                      radius: float, label: Callable[[int], str],
                      smooth_tol: float = SMOOTH_TOL) -> tuple[list[Seg], list[Corner]]:
    """Concatenate ``runs`` (each G1 inside), rounding the junction k (between run k and
    run k+1, at ``corner_at[k]``) with arcs of ``radius``: each neighbour gives up
    ``radius·tan(|φ|/2)`` (at most all of an end run, half of a run shared with another
    corner), and a biarc joins the cut ends (one arc when the cut is symmetric). A junction
    whose tangent turns by at most ``smooth_tol`` (rad) and whose runs meet within
    :data:`GAP_SHIFT` is left as it is; one that reverses is refused, and so is one whose
    rounding would take from a curved neighbour a stretch turning by more than
    :data:`CORNER_NEIGHBOUR_TURN` of the corner's turn (the message names the largest radius
    that fits). Where the runs leave a gap (a drawing's pieces within its gap tolerance) the
    cut is at least :func:`bridge_cut`, so that the arcs bridging it stay about as gentle as
    ``radius`` (a 0.1 µm gap at a 10⁻⁵ rad kink once got a 31 nm rounding, curvature 3·10⁷
    1/m); a junction that only bridges a gap is no corner. Where the neighbours cannot give
    that cut (too short, or curved more than the corner rule allows) the gap is closed by
    shifting what follows instead, as a gap within :data:`GAP_SHIFT` always is."""
    runs = [list(r) for r in runs]
    n = len(runs)
    corners: list[Corner] = []
    cuts_in = [0.0] * n
    cuts_out = [0.0] * n
    joins: list[tuple[float, float, float] | None] = []
    refused: list[CornerRefusal] = []
    lens = [chain_length(r) for r in runs]
    shifted = [False] * n     # junction k closes its gap by shifting run k + 1 and after
    for k in range(n - 1):
        phi = _wrap(runs[k + 1][0].heading - runs[k][-1].end_heading)
        if abs(phi) >= math.pi - 1e-6:
            raise ParameterError(f"the locus reverses at {label(corner_at[k][0])}: the path turns "
                                 f"back on itself ({math.degrees(phi):.1f}°), which has no tangent")
        gap = float(np.hypot(*(np.asarray(runs[k + 1][0].start, dtype=float)
                               - runs[k][-1].end)))
        bridge = bridge_cut(gap, radius)
        left = lens[k] if k == 0 else 0.5 * lens[k]
        right = lens[k + 1] if k + 1 == n - 1 else 0.5 * lens[k + 1]
        allowed = max(CORNER_NEIGHBOUR_TURN * abs(phi), CORNER_NEIGHBOUR_TURN_MIN)
        if bridge > 0.0 and (bridge > min(left, right)
                             or turn_near_end(runs[k], bridge, at_end=True) > allowed
                             or turn_near_end(runs[k + 1], bridge, at_end=False) > allowed):
            # the neighbours cannot give the cut that bridges the gap gently (too short, or
            # curved): it is closed by shifting what follows instead, by the gap (within the
            # gap tolerance), and the junction is rounded as if it were closed
            bridge = 0.0
            shifted[k] = True
        if abs(phi) <= smooth_tol and bridge == 0.0:
            joins.append(None)
            continue
        turn_cut = radius * math.tan(0.5 * abs(phi))
        want = max(turn_cut, bridge)
        cut = min(want, left, right)
        before = turn_near_end(runs[k], cut, at_end=True)
        after = turn_near_end(runs[k + 1], cut, at_end=False)
        if max(before, after) > allowed:
            fits = min(_largest_fitting_cut(runs[k], True, left, allowed),
                       _largest_fitting_cut(runs[k + 1], False, right, allowed))
            r_fits = round_down(fits / math.tan(0.5 * abs(phi)))
            side, bent = ("before", before) if before >= after else ("after", after)
            back = (" The path nearly turns back on itself there: to reverse, the motion must "
                    "stop, so plan the parts before and after it as two moves."
                    if abs(phi) > math.radians(170) else "")
            refused.append(CornerRefusal(
                f"the corner at {label(corner_at[k][0])} turns by {math.degrees(phi):.1f}° and "
                f"cannot be rounded with radius {radius:g} m: the rounding would take "
                f"{cut * 1e3:.3g} mm of the curved stretch {side} it (r·tan(|φ|/2) = "
                f"{turn_cut * 1e3:.3g} mm wanted), which turns by {math.degrees(bent):.1f}° "
                f"over that length, more than {CORNER_NEIGHBOUR_TURN:g} of the corner's turn "
                f"(at least {math.degrees(CORNER_NEIGHBOUR_TURN_MIN):.1f}°: "
                f"{math.degrees(allowed):.1f}°), so the arcs would replace part of the curve's "
                f"shape. The largest radius that fits is about {r_fits:.3g} m "
                f"(--corner-radius).{back}", r_fits))
        else:
            try:
                refuse_swallowing_corner(phi, radius, left, right, label(corner_at[k][0]))
            except CornerRefusal as e:
                refused.append(e)
        cuts_out[k] = cut
        cuts_in[k + 1] = cut
        joins.append((phi, cut, want))
    refuse_corners(refused, radius)
    trimmed = [trim_end(trim_start(r, cuts_in[k]), cuts_out[k]) for k, r in enumerate(runs)]
    out: list[Seg] = []
    for k in range(n):
        out.extend(trimmed[k])
        if k == n - 1:
            break
        jn = joins[k]
        if jn is None:
            continue
        phi, cut, want = jn
        # nothing out yet: the corner took the whole first run, so the arcs start where it did
        a_end = out[-1] if out else None
        pa = a_end.end if a_end is not None else runs[k][0].start
        tha = a_end.end_heading if a_end is not None else runs[k][0].heading
        # the next run taken whole: the arcs end where its own corners meet, cuts_in along it
        nb = trimmed[k + 1]
        pb, thb = ((nb[0].start, nb[0].heading) if nb
                   else _point_along(runs[k + 1], cuts_in[k + 1]))
        if shifted[k]:    # as if the gap were closed: run k + 1 moved onto run k's end
            pb = np.asarray(pb, dtype=float) - (np.asarray(runs[k + 1][0].start, dtype=float)
                                                - runs[k][-1].end)
        ta = np.array([[math.cos(tha), math.sin(tha)]])
        tb = np.array([[math.cos(thb), math.sin(thb)]])
        j, k1, l1, k2, l2, ok = biarcs(pa[None], ta, pb[None], tb)
        if not ok[0]:
            raise ParameterError(f"the corner at {label(corner_at[k][0])} cannot be rounded "
                                 f"with radius {radius:g} m")
        if abs(k1[0] - k2[0]) <= 1e-9 * max(abs(k1[0]), 1.0):
            arcs = [Seg(pa, tha, float(k1[0]), float(l1[0] + l2[0]))]
        else:
            arcs = [Seg(pa, tha, float(k1[0]), float(l1[0])),
                    Seg(j[0], tha + float(k1[0] * l1[0]), float(k2[0]), float(l2[0]))]
        out.extend(arcs)
        if abs(phi) <= smooth_tol:       # a gap bridged, no corner
            continue
        r_min = min(1.0 / abs(a.kappa) if a.kappa else math.inf for a in arcs)
        corners.append(Corner(corner_at[k][0], corner_at[k][1], math.degrees(phi), r_min,
                              cut < want * (1 - 1e-12)))
    return out, corners


def chain_to_locus(chain: Sequence[Seg], name: str, params: dict) -> Locus:
    """The locus of a G1 chain, relative to its start: each piece starts where the previous
    one ends (recomputed: the chords summed, so rounding does not open gaps), headings as
    given."""
    segs = [s for s in chain if s.length > 0]
    th = np.array([s.heading for s in segs], dtype=float)
    ka = np.array([s.kappa for s in segs], dtype=float)
    le = np.array([s.length for s in segs], dtype=float)
    ra = np.array([s.rate for s in segs], dtype=float)
    chords = _eval_points(np.zeros((len(segs), 2)), th, ka, le, ra)
    starts = np.vstack([[0.0, 0.0], np.cumsum(chords, axis=0)[:-1]])
    prims = tuple(Primitive(start=(float(p[0]), float(p[1])), heading=float(h), curvature=float(k),
                            length=float(L), curvature_rate=float(r))
                  for p, h, k, L, r in zip(starts, th, ka, le, ra))
    return Locus(prims, name=name, params=params)


# ----------------------------------------------------------------- self-intersection
#: a locus coming this close to itself along two branches without crossing touches itself, m
#: (twice the default fit tolerance: two fitted branches of one tangent contact)
TOUCH_GAP = 2e-6


#: samples per radius of curvature when looking for self-contacts (chords sag by R/512)
CONTACT_SAMPLES_PER_RADIUS = 8
#: fewest and most samples of a locus when looking for self-contacts
CONTACT_SAMPLES_MIN, CONTACT_SAMPLES_MAX = 2000, 200_000


def contact_samples(locus: Locus) -> int:
    """How many samples :func:`self_intersections` takes by default: enough that the spacing
    is at most 1/:data:`CONTACT_SAMPLES_PER_RADIUS` of the smallest radius of curvature (two
    branches closer than that are bent by a radius at least that small), at least
    :data:`CONTACT_SAMPLES_MIN`, at most :data:`CONTACT_SAMPLES_MAX`."""
    want = locus.length * locus.curvature_bound() * CONTACT_SAMPLES_PER_RADIUS
    return int(min(CONTACT_SAMPLES_MAX, max(CONTACT_SAMPLES_MIN, math.ceil(want))))


def self_intersections(locus: Locus, n: int | None = None, limit: int = 20,
                       counts: dict[str, int] | None = None) -> list[dict[str, Any]]:
    """Where the locus crosses or touches itself: ``[{"s1_m", "s2_m", "x_m", "y_m", "kind"},
    ...]`` (s1 < s2, point relative to the start, kind ``"crossing"`` or ``"touch"``), at
    most ``limit``, in order of s1. Found on ``n`` samples (default :func:`contact_samples`)
    evenly spaced in arc length h apart, so the place is exact to about h = ``length / n``:

    - a crossing: two sample segments intersect (the pairs whose midpoints are within h, a
      kd-tree query: two chords no longer than h can meet only then);
    - a touch (two tangent branches, as where the two circles of a figure-8 meet, or a path
      through its own start): the locus within :data:`TOUCH_GAP` of itself at two places more
      than 4h apart along it, with no crossing there (:func:`_touches`); its closest approach
      is reported, with its gap ``gap_m``. A contact at a grazing angle may come out as one
      crossing or one touch, depending on the sampling; never both.

    Crossings come first within ``limit``; ``counts``, if given, receives how many of each
    kind were found in all (``{"crossing": n, "touch": m}``), since the list may be cut.

    The touching ends of a closed locus are neither."""
    from scipy.spatial import cKDTree

    s = np.linspace(0.0, locus.length, max(int(contact_samples(locus) if n is None else n), 8))
    h = float(s[1] - s[0])
    p = locus.point(s)
    a, b = p[:-1], p[1:]
    m = a.shape[0]
    # closed when its ends meet within a touch: the fit of a closed drawing may end a few nm
    # off its start (a square with one Bézier side ended 8 nm off and "touched itself" there)
    closed = bool(np.hypot(*(p[-1] - p[0])) <= min(TOUCH_GAP, 0.01 * locus.length))
    pairs = cKDTree(0.5 * (a + b)).query_pairs(h * (1 + 1e-9), output_type="ndarray")
    pairs = pairs.reshape(-1, 2)
    ii, jx = pairs.min(axis=1), pairs.max(axis=1)
    keep = jx > ii + 1                       # neighbours share a sample
    if closed:                               # and so do the last and the first
        keep &= ~((ii == 0) & (jx == m - 1))
    ii, jx = ii[keep], jx[keep]
    r, q = b[ii] - a[ii], b[jx] - a[jx]
    den = r[:, 0] * q[:, 1] - r[:, 1] * q[:, 0]
    w = a[jx] - a[ii]
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = (w[:, 0] * q[:, 1] - w[:, 1] * q[:, 0]) / den
        uu = (w[:, 0] * r[:, 1] - w[:, 1] * r[:, 0]) / den
    hit = (np.abs(den) > 0) & (tt >= 0) & (tt < 1) & (uu >= 0) & (uu < 1)
    found: list[tuple[float, float, float, float]] = []
    for k in np.flatnonzero(hit):
        x = a[ii[k]] + tt[k] * r[k]
        found.append((float(s[ii[k]] + tt[k] * h), float(s[jx[k]] + uu[k] * h),
                      float(x[0]), float(x[1])))
    found.sort()
    raw = found
    merged: list[tuple[float, float, float, float]] = []
    for c in found:     # a grazing contact crosses the sampled polygon several times: once
        if not any(abs(c[0] - o[0]) < 4 * h and abs(c[1] - o[1]) < 4 * h for o in merged):
            merged.append(c)
    found = merged
    out: list[dict[str, Any]] = [{"s1_m": a1, "s2_m": a2, "x_m": x, "y_m": y, "kind": "crossing"}
                                 for a1, a2, x, y in found[:limit]]
    touches = _touches(locus, p, s, closed, [(a1, a2) for a1, a2, _, _ in raw])
    if counts is not None:
        counts.update(crossing=len(found), touch=len(touches))
    out.extend(touches[:max(0, limit - len(out))])   # crossings first: touches never crowd them out
    out.sort(key=lambda e: (e["s1_m"], e["s2_m"]))
    return out


def self_contacts(locus: Locus) -> dict[str, Any]:
    """The fit report's self-contact entries: ``self_intersections`` (at most 20 listed) and
    ``self_intersection_counts`` (how many crossings and touches there are in all)."""
    counts: dict[str, int] = {}
    listed = self_intersections(locus, counts=counts)
    return {"self_intersections": listed, "self_intersection_counts": counts}


def _touches(locus: Locus, p: np.ndarray, s: np.ndarray, closed: bool,
             crossings: list[tuple[float, float]]) -> list[dict[str, Any]]:
    """The touches of :func:`self_intersections` among samples ``p`` (n, 2) m at arc lengths
    ``s`` (n,) m, h apart: pairs of samples within h/2 of each other and more than 4h apart
    along the locus, grouped into contacts (pairs next to each other on both branches, round
    the closure too); each contact's closest approach refined on the locus itself, and kept
    when it is within :data:`TOUCH_GAP` and no crossing lies in it."""
    from scipy.spatial import cKDTree

    h = float(s[1] - s[0])
    length = float(s[-1])
    if closed:                      # the last sample is the first
        p, s = p[:-1], s[:-1]
    m = p.shape[0]
    pairs = cKDTree(p).query_pairs(0.5 * h, output_type="ndarray")
    if pairs.size == 0:
        return []
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    sep = j - i
    if closed:
        sep = np.minimum(sep, m - sep)
    keep = sep > 4
    i, j = i[keep], j[keep]
    if i.size == 0:
        return []
    # contacts: connected pairs (union-find; neighbours within 2 samples on both branches)
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(i, j))}
    parent = list(range(i.size))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for k, (a, b) in enumerate(zip(i.tolist(), j.tolist())):
        for da in range(-2, 3):
            for db in range(-2, 3):
                a2, b2 = a + da, b + db
                if closed:
                    a2, b2 = a2 % m, b2 % m
                elif not (0 <= a2 < m and 0 <= b2 < m):
                    continue
                other = index.get((min(a2, b2), max(a2, b2)))
                if other is not None:
                    parent[root(other)] = root(k)
    groups: dict[int, list[int]] = {}
    for k in range(i.size):
        groups.setdefault(root(k), []).append(k)

    def along(a: float, b: float) -> float:      # distance along the locus
        d = abs(a - b)
        return min(d, length - d) if closed else d

    def samples(c: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        u = np.linspace(c - w, c + w, 401)
        u = np.mod(u, length) if closed else np.clip(u, 0.0, length)
        return u, locus.point(u)

    out: list[dict[str, Any]] = []
    for g in groups.values():
        ga, gb = i[g], j[g]
        best = int(np.argmin(np.hypot(*(p[ga] - p[gb]).T)))
        c1, c2 = float(s[ga[best]]), float(s[gb[best]])
        w1 = max(along(float(x), c1) for x in s[ga]) + 2 * h
        w2 = max(along(float(x), c2) for x in s[gb]) + 2 * h
        if any((along(x1, c1) <= w1 and along(x2, c2) <= w2)
               or (along(x2, c1) <= w1 and along(x1, c2) <= w2) for x1, x2 in crossings):
            continue                 # a crossing at a grazing angle: reported as the crossing
        for _ in range(3):           # the closest approach, zooming in on the locus
            u1, q1 = samples(c1, w1)
            u2, q2 = samples(c2, w2)
            d = np.hypot(q1[:, None, 0] - q2[None, :, 0], q1[:, None, 1] - q2[None, :, 1])
            apart = np.abs(u1[:, None] - u2[None, :])
            if closed:
                apart = np.minimum(apart, length - apart)
            d[apart <= 4 * h] = np.inf   # the windows may overlap: one branch is no contact
            k1, k2 = np.unravel_index(int(np.argmin(d)), d.shape)
            c1, c2, gap = float(u1[k1]), float(u2[k2]), float(d[k1, k2])
            w1, w2 = 4 * w1 / 400, 4 * w2 / 400
        if gap > TOUCH_GAP:
            continue
        mid = 0.5 * (locus.point(np.array([c1]))[0] + locus.point(np.array([c2]))[0])
        a1, a2 = sorted((c1, c2))
        out.append({"s1_m": a1, "s2_m": a2, "x_m": float(mid[0]), "y_m": float(mid[1]),
                    "kind": "touch", "gap_m": gap})
    return out

# ------------------------------------------------------------------------ points
def turning_angles(pts: np.ndarray) -> np.ndarray:
    """Turning angle at each interior vertex of the polyline ``pts`` (n, 2), rad, (n−2,)."""
    seg = np.diff(pts, axis=0)
    h = np.arctan2(seg[:, 1], seg[:, 0])
    return np.mod(np.diff(h) + np.pi, 2 * np.pi) - np.pi


def _collinear(p: np.ndarray) -> bool:
    """Whether every interior vertex of ``p`` turns by at most SMOOTH_TOL."""
    return p.shape[0] <= 2 or bool(np.all(np.abs(turning_angles(p)) <= SMOOTH_TOL))


def _polyline_deviation(curve: Any, pts: np.ndarray) -> float:
    """Largest distance of the spline between consecutive points from the chord between
    them, m (sampled at 1/4, 1/2 and 3/4 of each chord's parameter interval)."""
    u = curve.u_points
    f = np.array([0.25, 0.5, 0.75])
    uq = (u[:-1, None] + np.diff(u)[:, None] * f[None, :]).ravel()
    x = curve.eval(uq)[0].reshape(-1, f.size, 2)
    a, b = pts[:-1], pts[1:]
    d = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("ikj,ij->ik", x - a[:, None], d) / L2[:, None], 0.0, 1.0)
    foot = a[:, None] + t[..., None] * d[:, None]
    return float(np.hypot(*(x - foot).transpose(2, 0, 1)).max())


def _point_deviation(fit: CurveFit, pts: np.ndarray) -> float:
    """Largest distance of the fitted pieces from the points the curve was fitted to, m."""
    loc = chain_to_locus(fit.segs, "fit", {})
    return float(loc.distance(pts - fit.segs[0].start).max())


def _refuse_near_repeats(pts: np.ndarray, lens: np.ndarray, corner_angle: float,
                         label: Callable[[int], str]) -> None:
    """Refuse two consecutive points of a curve closer than :data:`NEAR_REPEAT` of the chords
    beside them, either point a corner: the chord between them points anywhere, and makes
    spurious corners (a point 1 nm beside its neighbour on a sampled arc gave two ≈87° corners
    of 1e-10 m radius). A polyline's short sides (a chamfer) are real and not checked."""
    sharp = np.zeros(pts.shape[0], dtype=bool)
    sharp[1:-1] = np.abs(turning_angles(pts)) > corner_angle
    beside = np.full(lens.size, np.inf)
    beside[1:] = lens[:-1]
    beside[:-1] = np.minimum(beside[:-1], lens[1:])
    near = np.flatnonzero((lens < NEAR_REPEAT * beside) & (sharp[:-1] | sharp[1:]))
    if near.size:
        k = int(near[0])
        raise ParameterError(
            f"locus {label(k + 1)} is only {lens[k]:.3g} m from {label(k)}, while the points "
            f"beside them are {float(beside[k]):.3g} m apart or more: a nearly repeated point "
            f"makes a spurious sharp corner there (the chord between them can point anywhere); "
            f"remove one of the two")


def points_locus(points: Any, settings: FitSettings = FitSettings(), name: str = "points",
                 params: dict | None = None, source: str = "points", rows: Any = None
                 ) -> Locus:
    """The smooth locus through ``points`` (N, 2), m (see the module docstring).

    A polyline all of whose vertices are corners or exactly straight is
    :func:`planners.locus.polyline_locus` (lines with rounded corners), unchanged.

    Args:
        points: shape (N, 2), N ≥ 2; taken relative to the first point.
        settings: corner threshold and radius, fit tolerances.
        source: ``"row"`` names points by CSV row in messages (header = row 1).
        rows: the file line of each point (blank lines skipped), for those names.
    Returns:
        the locus; ``params["fit"]`` reports the fit (module docstring).
    """
    pts = finite_array("locus points", points, "m", ndim=2)
    if pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ParameterError(f"a locus needs at least 2 points (x, y), got shape {pts.shape}")
    pts = pts - pts[0]

    def label(jx: int) -> str:
        if source != "row":
            return f"point {jx}"
        return f"row {int(rows[jx]) if rows is not None else jx + 2}"

    seg = np.diff(pts, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    scale = max(1e-300, float(np.abs(pts).max()))
    rep = np.flatnonzero(lens <= 1e-12 * max(1.0, scale))
    if rep.size:
        k = int(rep[0])
        raise ParameterError(f"locus {label(k + 1)} repeats the point of {label(k)} "
                             f"({pts[k + 1][0]:g}, {pts[k + 1][1]:g}) m relative to the start")
    n = pts.shape[0]
    closed = n >= 4 and float(np.hypot(*(pts[-1] - pts[0]))) <= 1e-9 * scale
    turns = turning_angles(pts)
    corner_idx = [int(k) + 1 for k in np.flatnonzero(np.abs(turns) > settings.corner_angle)]
    close_turn = float(turning_angles(np.vstack([pts[-2], pts[0], pts[1]]))[0]) if closed else 0.0
    smooth_close = closed and abs(close_turn) <= settings.corner_angle
    info: dict[str, Any] = dict(params or {})
    info.update(settings.as_dict())
    info["n_points"] = int(n)
    stride = max(1, math.ceil(n / MAX_STORED_POINTS))
    given = pts[::stride]
    info["given_points_m"] = [[float(x), float(y)] for x, y in given]
    info["given_points_stride"] = int(stride)
    # runs of points between corners
    bounds = [0] + corner_idx + [n - 1]
    runs_idx = [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]
    wrap = smooth_close and bool(corner_idx)
    all_straight = all(_collinear(pts[a:b + 1]) for a, b in runs_idx)
    if not all_straight:
        _refuse_near_repeats(pts, lens, settings.corner_angle, label)
    if all_straight and not smooth_close:
        loc = polyline_locus(pts, settings.corner_radius, name=name, params=info, source=source,
                             rows=rows)
        poly = {"kind": "polyline", "closed": bool(closed), "smooth_close": False,
               "corners": [{"index": int(c), "turn_deg": float(math.degrees(turns[c - 1]))}
                           for c in corner_idx],
               "max_point_deviation_m": float(np.max(loc.distance(pts))),
               "max_polyline_deviation_m": 0.0, "spline_deviation_m": 0.0,
               "curvature_step_max_1_per_m": None,
               **self_contacts(loc)}
        loc.params["fit"] = poly
        return loc
    stretches: list[tuple[np.ndarray, bool, float | None]] = []  # points, periodic, forced u
    if smooth_close and not corner_idx:
        stretches.append((pts, True, None))
    elif wrap:   # the stretch through the start: from the last corner round to the first
        c_first, c_last = corner_idx[0], corner_idx[-1]
        stretches.append((np.vstack([pts[c_last:n - 1], pts[0:c_first + 1]]), False,
                          float(n - 1 - c_last)))      # index of the start in it
        stretches.extend((pts[a:b + 1], False, None) for a, b in runs_idx[1:-1])
    else:
        stretches.extend((pts[a:b + 1], False, None) for a, b in runs_idx)
    chains: list[list[Seg]] = []
    tail: list[Seg] = []
    dev_fit = dev_pts = dev_poly = 0.0
    tol_met = True
    for p, periodic, start_index in stretches:
        if _collinear(p) and not periodic:
            d = p[-1] - p[0]
            if start_index is None:
                chains.append([Seg(p[0].copy(), math.atan2(d[1], d[0]), 0.0,
                                   float(np.hypot(*d)))])
                continue
            # the straight stretch through the start (a polygon starting mid-side)
            q = p[int(start_index)]
            h = math.atan2(d[1], d[0])
            chains.append([Seg(q.copy(), h, 0.0, float(np.hypot(*(p[-1] - q))))])
            tail = [Seg(p[0].copy(), h, 0.0, float(np.hypot(*(q - p[0]))))]
            continue
        curve: SplineCurve | SmoothingSplineCurve
        if settings.smooth > 0 and p.shape[0] >= 4:
            curve = SmoothingSplineCurve(p, settings.smooth, closed=periodic)
        else:
            curve = SplineCurve(p, closed=periodic)
        forced = [] if start_index is None else [float(curve.u_points[int(start_index)])]
        n0 = int(min(max(p.shape[0] - 1, 4), 64))
        fit = fit_clothoids(curve, settings.tol, settings.kappa_tol, forced=forced, n0=n0,
                            periodic=periodic)
        tol_met &= fit.tol_met
        dev_fit = max(dev_fit, fit.deviation)
        dev_pts = max(dev_pts, _point_deviation(fit, p))
        dev_poly = max(dev_poly, _polyline_deviation(curve, p))
        if start_index is None:
            chains.append(fit.segs)
        else:   # the wrap stretch: split at the contour's start
            ks = int(np.argmin(np.abs(fit.knots - forced[0])))
            chains.append(fit.segs[ks:])
            tail = fit.segs[:ks]
    if tail:
        chains.append(tail)
    corner_at = [(c, (float(pts[c][0]), float(pts[c][1]))) for c in corner_idx]
    try:
        chain, corners = join_with_corners(chains, corner_at, settings.corner_radius, label)
    except ParameterError as e:
        if len(corner_idx) < 3:
            raise
        raise ParameterError(
            f"{e} — {len(corner_idx)} of the {n} points are corners (turning by more than "
            f"{math.degrees(settings.corner_angle):g}°): if they are measured, noisy points, "
            f"use --smooth M, a smoothing spline about M (m) from them, or a larger "
            f"--corner-angle") from None
    steps = [abs(b.kappa - a.end_kappa) for a, b in zip(chain[:-1], chain[1:])]
    corner_dev = 0.0
    # the locus starts where the curve does: the first point, or near it for a smoothing
    # spline; the given points are stored relative to that start, in the locus frame
    origin = np.asarray(chain[0].start, dtype=float)
    info["given_points_m"] = [[float(x), float(y)] for x, y in given - origin]
    loc0 = chain_to_locus(chain, name, info)
    if corner_idx:   # the roundings moved the curve near the corners: every point, measured
        corner_dev = float(np.max(loc0.distance(pts - origin)))
    fit_info = {"kind": ("clothoid spline of a C2 smoothing cubic spline" if settings.smooth > 0
                         else "clothoid spline of a C2 chord-length cubic spline"),
                "closed": bool(closed), "smooth_close": bool(smooth_close),
                "corners": [{"index": c.index, "point_m": [c.point[0] - float(origin[0]),
                                                           c.point[1] - float(origin[1])],
                             "turn_deg": c.turn_deg,
                             "radius_m": c.radius_m, "clipped": c.clipped} for c in corners],
                "max_point_deviation_m": max(dev_pts, corner_dev),
                "max_polyline_deviation_m": dev_poly, "spline_deviation_m": dev_fit,
                "fit_tol_met": bool(tol_met), "n_pieces": len(loc0.primitives),
                "curvature_step_max_1_per_m": float(max(steps)) if steps else 0.0,
                **self_contacts(loc0)}
    loc0.params["fit"] = fit_info     # the locus's own params dict, filled in before it is returned
    return loc0


def fit_summary(params: dict) -> list[str]:
    """Human lines about a locus's fit (``params`` of a locus or its plan.json entry)."""
    f = params.get("fit")
    if not isinstance(f, dict):
        return []
    src = params.get("source") or {}
    head = f"locus {params.get('name', '')}"
    if src:
        head += f" from {src.get('file', '?')} ({src.get('kind', '?')}, {src.get('units', '?')})"
    lines = [head + f": {f.get('kind')}, {params.get('length_m', float('nan')) * 1e3:.3f} mm"
             + (", closed" if f.get("closed") else "")]
    # a plan.json written before the clothoid spline (December 2026) holds an arc spline
    arcs = "n_arcs" in f
    dev = f.get("arc_spline_deviation_m" if arcs else "spline_deviation_m", 0.0) * 1e6
    n = f.get("n_arcs" if arcs else "n_pieces", 0)
    spline = "arc spline" if arcs else "clothoid spline"
    if "max_point_deviation_m" in f:
        lines.append(f"largest distance from the given points {f['max_point_deviation_m'] * 1e6:.3g} µm,"
                     f" from their polyline {f['max_polyline_deviation_m'] * 1e6:.3g} µm"
                     + ("" if f.get("kind") == "polyline" else
                        f" ({spline} within {dev:.3g} µm of the spline, {n} "
                        + ("arcs)" if arcs else "pieces, curvature continuous between corners)")))
    pc = f.get("pieces")
    if isinstance(pc, dict):
        lines.append(f"{pc.get('lines', 0)} line(s), {pc.get('arcs', 0)} arc(s) kept exact, "
                     f"{pc.get('curves', 0)} curve(s) as {spline}s within {dev:.3g} µm; {n} "
                     f"pieces; largest gap bridged {f.get('max_gap_bridged_m', 0.0) * 1e6:.3g} µm")
    if f.get("retracted_handles_moved"):
        lines.append(f"{f['retracted_handles_moved']} handle(s) or control point(s) lay on "
                     f"their end point (a zero tangent, unbounded curvature): moved off it "
                     f"along the curve's tangent, which moves the curve by at most "
                     f"{f.get('retracted_curve_shift_m', 0.0) * 1e6:.3g} µm; the curvature "
                     f"there stays large (a radius of some µm), where the motion slows down")
    if f.get("fit_tol_met") is False:
        hint = ("a curve of the drawing too intricate for them? a larger --fit-tol"
                if isinstance(pc, dict) else "noisy points? --smooth M fits a smoothing spline")
        lines.append(f"warning: the clothoid spline stopped at {MAX_PIECES} pieces per stretch "
                     f"short of its tolerances ({hint})")
    cs = f.get("corners") or []
    if cs:
        why = ("where the tangent turns" if isinstance(pc, dict)
               else f"turn > {params.get('corner_angle_deg', 0):.3g}°")
        lines.append(f"{len(cs)} corner(s) rounded ({why}): "
                     + ", ".join(f"#{c['index']} {c['turn_deg']:.1f}°"
                                 + (f" (clipped to r = {c['radius_m'] * 1e3:.3g} mm)"
                                    if c.get("clipped") else "") for c in cs[:8])
                     + (" …" if len(cs) > 8 else ""))
    nr = src.get("not_read") or {}
    if nr:
        lines.append("not read from the drawing: " + ", ".join(f"{n} {k}" for k, n in sorted(nr.items())))
    xs = f.get("self_intersections") or []
    totals = f.get("self_intersection_counts") or {}
    for kind, verb in (("crossing", "crosses"), ("touch", "touches")):
        ks = [x for x in xs if x.get("kind", "crossing") == kind]
        total = max(len(ks), int(totals.get(kind, 0)))
        if total:
            listed = "" if total == len(ks) else f", {len(ks)} listed in plan.json"
            lines.append(f"the locus {verb} itself {total} time(s){listed}: " + "; ".join(
                f"s = {x['s1_m'] * 1e3:.2f} and {x['s2_m'] * 1e3:.2f} mm at "
                f"({x['x_m'] * 1e3:.2f}, {x['y_m'] * 1e3:.2f}) mm" for x in ks[:4])
                + (" …" if len(ks) > 4 else ""))
    return lines
