"""Test and benchmark loci beyond the thesis's S and V: circles, semicircles, ellipses,
figure-8s, rounded stars, pentagrams and random smooth curves.

Every locus here is an exact chain of lines, circular arcs or clothoid pieces
(:func:`planners.locus.arc_chain` or :func:`planners.locus.polyline_locus`),
tangent-continuous, starting at (0, 0):

- :func:`circle`, :func:`semicircle`: one arc of radius ``r`` (the whole turn, half of it),
  starting at the origin heading +x, turning left.
- :func:`ellipse`: semi-axes ``a`` (x), ``b`` (y), approximated by ``n`` arcs. Piece k covers
  the ellipse's parameter range [2πk/n, 2π(k+1)/n]; its length is the ellipse's arc length
  over that range and its curvature the heading change over the length, so the total turn is
  exactly 2π and the chain follows the ellipse within O(1/n²) (n = 64: ≈ 1e-4 of a).
- :func:`figure8`: two tangent circles of radius ``r``: a full left turn, then a full right
  turn; the curvature jumps from +1/r to −1/r where they touch (self-intersecting).
- :func:`rounded_star`: a star polygon with ``points`` tips (outer radius ``r_out``, inner
  ``r_in``), each corner rounded with ``corner_radius``; :func:`pentagram` the {5/2} star
  (self-intersecting, turns of 144°).
- :func:`random_smooth`: ``n`` pieces of random curvature in [−1/r_min, 1/r_min] and random
  length, from a seeded generator, within a box of ``size``.
- :func:`random_clothoid`: the curvature-continuous kind: random curvatures in
  [−1/r_min, 1/r_min] at ``n + 1`` knots, linear in arc length between them (clothoid
  pieces, the kind a fitted CSV or CAD curve is made of).

Sizes are metres; the defaults are within both rigs' reach (the arms' workspace around the
start point, the gantries' travel) — the callers choose the scale.
"""

from __future__ import annotations

import math

import numpy as np

from models.errors import ParameterError
from models.validate import positive, positive_int
from planners.locus import Locus, arc_chain, polyline_locus


def circle(r: float = 0.01) -> Locus:
    """A full circle of radius ``r`` (m), counter-clockwise from the origin heading +x."""
    r = positive("circle radius", r, "m")
    return arc_chain(0.0, [(1.0 / r, 2.0 * math.pi * r)], name="circle",
                     params={"shape": "circle", "r_m": r})


def semicircle(r: float = 0.01) -> Locus:
    """Half a circle of radius ``r`` (m), counter-clockwise from the origin heading +x."""
    r = positive("semicircle radius", r, "m")
    return arc_chain(0.0, [(1.0 / r, math.pi * r)], name="semicircle",
                     params={"shape": "semicircle", "r_m": r})


def _ellipse_speed(a: float, b: float, t: np.ndarray) -> np.ndarray:
    return np.hypot(a * np.sin(t), b * np.cos(t))


def ellipse(a: float = 0.015, b: float = 0.008, n: int = 64) -> Locus:
    """An ellipse of semi-axes ``a`` (x) and ``b`` (y), m, as ``n`` tangent arcs (module)."""
    a = positive("ellipse semi-axis a", a, "m")
    b = positive("ellipse semi-axis b", b, "m")
    n = positive_int("ellipse pieces n", n)
    # start at the bottom (parameter −π/2) heading +x; heading of (a cos t, b sin t)' is
    # atan2(b cos t, −a sin t)
    t = -0.5 * math.pi + 2.0 * math.pi * np.arange(n + 1) / n
    head = np.unwrap(np.arctan2(b * np.cos(t), -a * np.sin(t)))
    pieces = []
    gl_x, gl_w = np.polynomial.legendre.leggauss(12)
    for k in range(n):
        lo, hi = t[k], t[k + 1]
        tm = 0.5 * (hi - lo) * gl_x + 0.5 * (hi + lo)
        length = float(0.5 * (hi - lo) * np.sum(gl_w * _ellipse_speed(a, b, tm)))
        pieces.append(((head[k + 1] - head[k]) / length, length))
    return arc_chain(float(head[0]), pieces, name="ellipse",
                     params={"shape": "ellipse", "a_m": a, "b_m": b, "arcs": n})


def figure8(r: float = 0.008) -> Locus:
    """Two tangent circles of radius ``r`` (m): a full left turn, then a full right turn."""
    r = positive("figure-8 radius", r, "m")
    c = 2.0 * math.pi * r
    return arc_chain(0.0, [(1.0 / r, c), (-1.0 / r, c)], name="figure8",
                     params={"shape": "figure8", "r_m": r, "self_intersecting": True})


def star_points(points: int, r_out: float, r_in: float) -> np.ndarray:
    """Vertices of a star polygon, closed (first = last), starting at an inner vertex, (2p+1, 2)."""
    k = np.arange(2 * points + 1)
    rad = np.where(k % 2 == 0, r_in, r_out)
    ang = -0.5 * math.pi + math.pi * k / points
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)


def rounded_star(points: int = 5, r_out: float = 0.015, r_in: float = 0.007,
                 corner_radius: float = 0.003) -> Locus:
    """A star with ``points`` tips, every corner rounded with ``corner_radius`` (m)."""
    points = positive_int("star points", points)
    pts = star_points(points, positive("star r_out", r_out, "m"), positive("star r_in", r_in, "m"))
    return polyline_locus(pts, corner_radius, name="rounded_star",
                          params={"shape": "rounded_star", "points": points, "r_out_m": r_out,
                                  "r_in_m": r_in})


def pentagram(r: float = 0.015, corner_radius: float = 0.002) -> Locus:
    """The {5/2} star polygon of circumradius ``r`` (m), its corners (144° turns) rounded."""
    r = positive("pentagram radius", r, "m")
    ang = 0.5 * math.pi + 4.0 * math.pi * np.arange(6) / 5.0
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    return polyline_locus(pts, corner_radius, name="pentagram",
                          params={"shape": "pentagram", "r_m": r, "self_intersecting": True})


def random_smooth(seed: int, n: int = 6, r_min: float = 0.006, size: float = 0.03,
                  length: float = 0.06) -> Locus:
    """A random tangent-continuous arc chain: ``n`` pieces, curvature within ±1/``r_min``,
    total length ``length`` (m); redrawn (same generator) until it stays within a square of
    side ``size`` (m) around its start."""
    r_min = positive("r_min", r_min, "m")
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        w = rng.uniform(0.5, 1.5, n)
        lens = length * w / w.sum()
        kap = rng.uniform(-1.0, 1.0, n) / r_min
        kap[np.abs(kap) < 0.1 / r_min] = 0.0
        loc = arc_chain(float(rng.uniform(0, 2 * math.pi)),
                        list(zip(kap.tolist(), lens.tolist())), name=f"random{seed}",
                        params={"shape": "random_smooth", "seed": seed, "r_min_m": r_min})
        if np.max(np.abs(loc.sample(400))) <= 0.5 * size:
            return loc
    raise ParameterError(f"no random curve of length {length:g} m with r_min {r_min:g} m stays "
                         f"within a {size:g} m square in 1000 draws: lengthen the box")


def random_clothoid(seed: int, n: int = 5, r_min: float = 0.006, size: float = 0.03,
                    length: float = 0.05) -> Locus:
    """A random curvature-continuous chain: curvatures uniform in ±1/``r_min`` at ``n + 1``
    knots a random distance apart, linear in arc length between them (each stretch split
    into clothoid pieces turning by at most 0.5 rad), total ``length`` (m); redrawn (same
    generator) until it stays within a square of side ``size`` (m) around its start."""
    r_min = positive("r_min", r_min, "m")
    n = positive_int("random_clothoid stretches n", n)
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        w = rng.uniform(0.5, 1.5, n)
        lens = length * w / w.sum()
        kap = rng.uniform(-1.0, 1.0, n + 1) / r_min
        pieces: list[tuple[float, float, float]] = []
        for k in range(n):
            rate = (kap[k + 1] - kap[k]) / lens[k]
            parts = max(1, math.ceil(max(abs(kap[k]), abs(kap[k + 1])) * lens[k] / 0.5))
            h = lens[k] / parts
            pieces.extend((float(kap[k] + rate * h * j), float(h), float(rate))
                          for j in range(parts))
        loc = arc_chain(float(rng.uniform(0, 2 * math.pi)), pieces, name=f"clothoid{seed}",
                        params={"shape": "random_clothoid", "seed": seed, "r_min_m": r_min})
        if np.max(np.abs(loc.sample(400))) <= 0.5 * size:
            return loc
    raise ParameterError(f"no random curve of length {length:g} m with r_min {r_min:g} m stays "
                         f"within a {size:g} m square in 1000 draws: lengthen the box")


#: the named loci of the benches and the all-planners tests, at a scale for both rigs
def named(scale: float = 1.0) -> dict[str, Locus]:
    """``circle, semicircle, ellipse, figure8, rounded_star, pentagram``, sizes × ``scale``."""
    return {"circle": circle(0.01 * scale), "semicircle": semicircle(0.01 * scale),
            "ellipse": ellipse(0.015 * scale, 0.008 * scale),
            "figure8": figure8(0.008 * scale),
            "rounded_star": rounded_star(5, 0.015 * scale, 0.007 * scale, 0.003 * scale),
            "pentagram": pentagram(0.015 * scale, 0.002 * scale)}
