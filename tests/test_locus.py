"""Loci: analytic geometry checked against closed forms and finite differences."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from models.errors import FileFormatError, ParameterError
from planners.locus import csv_locus, polyline_locus, s_locus, v_locus
from planners.locus_fit import FitSettings


def _interior(locus, n=997):
    """Arc lengths strictly inside pieces (away from junctions by > h)."""
    s = np.linspace(0.0, locus.length, n)[1:-1]
    h = 1e-6
    away = np.all(np.abs(s[:, None] - locus.breaks[None, :]) > 2 * h, axis=1)
    return s[away], h


@pytest.mark.parametrize("r", [0.01, 0.003, 0.2])
def test_s_locus_length_start_end(r):
    L = s_locus(r)
    assert L.length == pytest.approx(2.5 * math.pi * r, rel=1e-14)
    np.testing.assert_allclose(L.point(0.0), [0.0, 0.0], atol=1e-15)
    # eqs 4.3, 4.7: end = centre2 + r(cos(-3π/4), sin(-3π/4)) − start
    start = np.array([r * (1 + 1 / math.sqrt(2)), r * (3 + 1 / math.sqrt(2))])
    end = np.array([r, r]) + r * np.array([math.cos(-0.75 * math.pi), math.sin(-0.75 * math.pi)])
    np.testing.assert_allclose(L.end_point, end - start, atol=1e-14 * max(1, r) + 1e-16)
    # the junction: first arc at λ = 3π/2 on centre (r, 3r) is (r, 2r)
    np.testing.assert_allclose(L.point(1.25 * math.pi * r), np.array([r, 2 * r]) - start,
                               atol=1e-15)


def test_s_locus_points_on_the_two_circles():
    r = 0.01
    L = s_locus(r)
    start = np.array([r * (1 + 1 / math.sqrt(2)), r * (3 + 1 / math.sqrt(2))])
    s1 = np.linspace(0, 1.25 * math.pi * r, 50)
    s2 = np.linspace(1.25 * math.pi * r, L.length, 50)
    d1 = np.hypot(*(L.point(s1) + start - [r, 3 * r]).T)
    d2 = np.hypot(*(L.point(s2) + start - [r, r]).T)
    np.testing.assert_allclose(d1, r, rtol=1e-12)
    np.testing.assert_allclose(d2, r, rtol=1e-12)
    np.testing.assert_allclose(L.curvature(s1[1:-1]), 1 / r)
    np.testing.assert_allclose(L.curvature(s2[1:]), -1 / r)


@pytest.mark.parametrize("make", [lambda: s_locus(0.01), lambda: v_locus(),
                                  lambda: polyline_locus([[0, 0], [0.03, 0.01], [0.02, 0.05],
                                                          [0.06, 0.04]], 0.004)])
def test_derivatives_match_finite_differences(make):
    L = make()
    s, h = _interior(L)
    fd_t = (L.point(s + h) - L.point(s - h)) / (2 * h)
    np.testing.assert_allclose(L.tangent(s), fd_t, atol=1e-8)
    np.testing.assert_allclose(np.hypot(*L.tangent(s).T), 1.0, rtol=1e-14)
    fd_dt = (L.tangent(s + h) - L.tangent(s - h)) / (2 * h)
    np.testing.assert_allclose(L.second_derivative(s), fd_dt, atol=1e-6 * np.max(
        np.abs(L.curvature(s))) + 1e-9)
    kappa_fd = np.einsum("ij,ij->i", fd_dt, L.normal(s))
    np.testing.assert_allclose(L.curvature(s), kappa_fd, rtol=1e-6, atol=1e-9)
    # continuity of point and tangent across every junction
    for b in L.breaks[1:-1]:
        np.testing.assert_allclose(L.point(b - 1e-9), L.point(b + 1e-9), atol=3e-9)
        np.testing.assert_allclose(L.tangent(b - 1e-9), L.tangent(b + 1e-9), atol=1e-5)


def test_v_locus_geometry():
    seg, ang, rad = 0.05, math.pi / 3, 0.005
    V = v_locus(seg, ang, rad)
    kinds = [p.kind for p in V.primitives]
    assert kinds == ["line", "arc", "line"]
    cut = rad / math.tan(ang / 2)
    assert V.primitives[0].length == pytest.approx(seg - cut, rel=1e-14)
    assert V.primitives[2].length == pytest.approx(seg - cut, rel=1e-14)
    assert V.primitives[1].length == pytest.approx((math.pi - ang) * rad, rel=1e-14)
    # the two straight lines, extended, meet at the virtual vertex seg away from each free end
    t0 = V.tangent(0.0)
    t1 = V.tangent(V.length)
    vertex = V.point(0.0) + seg * t0
    np.testing.assert_allclose(V.end_point - seg * t1, vertex, atol=1e-15)
    # included angle between the segments (as seen from the vertex)
    cos_inc = float(np.dot(-t0, t1))
    assert math.acos(cos_inc) == pytest.approx(ang, rel=1e-12)
    # symmetric about the vertical through the vertex, vertex below the free ends
    s = np.linspace(0, V.length, 201)
    p = V.point(s) - vertex
    q = V.point(V.length - s) - vertex
    np.testing.assert_allclose(p[:, 0], -q[:, 0], atol=1e-15)
    np.testing.assert_allclose(p[:, 1], q[:, 1], atol=1e-15)
    assert vertex[1] < 0 and V.end_point[1] == pytest.approx(0.0, abs=1e-15)
    assert V.end_point[0] > 0  # travelled left to right
    # arc tangency: tangent continuous at both arc ends, arc centre `rad` from both lines
    for b in V.breaks[1:3]:
        np.testing.assert_allclose(V.tangent(b - 1e-12), V.tangent(b), atol=1e-9)
    mid = V.primitives[1].length / 2 + V.breaks[1]
    centre = V.point(mid) + rad * V.normal(mid)
    for t, anchor in ((t0, V.point(0.0)), (t1, V.end_point)):
        d = centre - anchor
        assert abs(d[0] * t[1] - d[1] * t[0]) == pytest.approx(rad, rel=1e-12)
    assert np.hypot(*(centre - vertex)) == pytest.approx(rad / math.sin(ang / 2), rel=1e-12)


def test_s_out_of_range_is_an_error_not_a_clip():
    L = s_locus()
    with pytest.raises(ParameterError, match=r"arc length s must lie in \[0"):
        L.point(L.length * 1.01)
    with pytest.raises(ParameterError, match="arc length"):
        L.tangent(-1e-6)
    with pytest.raises(ParameterError, match="finite"):
        L.point(np.nan)


def test_bad_geometry_is_refused():
    with pytest.raises(ParameterError, match="radius r must be > 0"):
        s_locus(-0.01)
    with pytest.raises(ParameterError, match="corner_radius"):
        v_locus(corner_radius=0.05)
    with pytest.raises(ParameterError, match="angle"):
        v_locus(angle=math.pi)


def test_distance_is_exact_offset():
    for L in (s_locus(), v_locus()):
        s = np.linspace(0, L.length, 301)
        # offsets towards the inside of arcs smaller than the radius are still the distance
        off = 0.0007
        pts = L.point(s) + off * L.normal(s)
        np.testing.assert_allclose(L.distance(pts), off, rtol=1e-9)
        np.testing.assert_allclose(L.distance(L.point(s)), 0.0, atol=1e-15)


def test_csv_locus(tmp_path):
    f = tmp_path / "l.csv"
    f.write_text("x,y\n1.0,2.0\n1.05,2.0\n1.05,2.04\n")
    L = csv_locus(f, corner_radius=0.01)
    assert [p.kind for p in L.primitives] == ["line", "arc", "line"]
    np.testing.assert_allclose(L.end_point, [0.05, 0.04], atol=1e-15)
    # the 90° corner with radius 0.01 cuts 0.01 from each segment and adds a quarter circle
    assert L.length == pytest.approx(0.04 + 0.03 + 0.5 * math.pi * 0.01, rel=1e-13)
    # clipped corner: radius too large for the 0.04 m end segment → shrinks to fit
    L2 = csv_locus(f, corner_radius=0.1)
    assert L2.params["clipped_corners"][0]["radius_m"] == pytest.approx(0.04, rel=1e-12)
    assert L2.distance(np.array([[0.0, 0.0], [0.05, 0.04]])).max() < 1e-15


@pytest.mark.parametrize("body,match", [
    ("x,y\n0,0\n", "at least 2 points"),
    ("x,y\n0,0\n0.1,0\n0.1,0\n", "row 4 repeats the point of row 3"),
    ("x,y\n0,0\nnan,0\n", ":3: column 'x' is not finite"),
    ("a,b\n0,0\n1,1\n", "header must be 'x,y'"),
    ("x,y\n0,0\n0.1,0\n0.0,0\n", "reverses at row 3"),
    ("x,y\n0,0\nfoo,1\n", "not a number"),
])
def test_csv_locus_bad_files(tmp_path, body, match):
    f = tmp_path / "bad.csv"
    f.write_text(body)
    with pytest.raises(FileFormatError, match=match):
        csv_locus(f)


def test_csv_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="does not exist"):
        csv_locus(tmp_path / "nope.csv")


# ------------------------------------------------------------------ clothoid pieces
def _clothoid_locus():
    """A line, a clothoid from κ = 0 up to 80 /m, an arc of 80 /m and a clothoid back down
    to −30 /m: curvature continuous, every kind of piece."""
    from planners.locus import Locus, Primitive

    prims = []
    p, th = (0.0, 0.0), 0.3
    for k0, L, rate in [(0.0, 0.01, 0.0), (0.0, 0.01, 8000.0), (80.0, 0.005, 0.0),
                        (80.0, 0.01, -11000.0)]:
        q = Primitive(start=p, heading=th, curvature=k0, length=L, curvature_rate=rate)
        prims.append(q)
        p, th = q.end, q.end_heading
    return Locus(tuple(prims), name="clothoids")


def test_clothoid_point_is_the_fresnel_integral():
    """A clothoid from κ = 0 with heading 0: P(u) = a (C(u/a), S(u/a)) with a = √(π/σ)
    (Fresnel integrals in scipy's normalisation), the textbook closed form."""
    from scipy.special import fresnel

    from planners.locus import Locus, Primitive

    sigma, L = 5000.0, 0.014                    # turns by σL²/2 = 0.49 rad
    loc = Locus((Primitive((0.0, 0.0), 0.0, 0.0, L, sigma),))
    u = np.linspace(0, L, 41)
    a = math.sqrt(math.pi / sigma)
    S, C = fresnel(u / a)
    np.testing.assert_allclose(loc.point(u), np.c_[a * C, a * S], atol=1e-16, rtol=1e-13)
    np.testing.assert_allclose(loc.heading(u), 0.5 * sigma * u ** 2, atol=1e-15)
    np.testing.assert_allclose(loc.curvature(u), sigma * u, rtol=1e-14)


def test_clothoid_derivatives_match_finite_differences():
    test_derivatives_match_finite_differences(_clothoid_locus)
    L = _clothoid_locus()
    # curvature continuous across every junction (linear on each piece)
    for b in L.breaks[1:-1]:
        assert L.curvature(b - 1e-12) == pytest.approx(L.curvature(b), abs=1e-6)
    s = np.linspace(0, L.length, 20001)
    assert L.curvature_bound() == pytest.approx(np.abs(L.curvature(s)).max(), rel=1e-9)


def test_clothoid_distance_and_bounding_box_against_dense_samples():
    L = _clothoid_locus()
    s = np.linspace(0, L.length, 401)
    off = 0.0004
    # offsets along the normal, within the curvature radius: the distance is the offset
    np.testing.assert_allclose(L.distance(L.point(s) + off * L.normal(s)), off, rtol=1e-9)
    np.testing.assert_allclose(L.distance(L.point(s)), 0.0, atol=1e-15)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.01, 0.03, size=(300, 2))
    dense = L.point(np.linspace(0, L.length, 400001))
    from scipy.spatial import cKDTree

    brute = cKDTree(dense).query(q)[0]
    d = L.distance(q)
    assert np.all(d <= brute + 1e-12)           # never farther than a point of the locus
    np.testing.assert_allclose(d, brute, atol=2e-8)   # the samples are 1e-7 m apart
    box = L.bounding_box()
    np.testing.assert_allclose(box, [dense.min(axis=0), dense.max(axis=0)], atol=1e-12)


def test_clothoid_round_trip_and_turn_limit():
    from planners.locus import Primitive, locus_from_description

    L = _clothoid_locus()
    d = L.describe()
    assert [q["kind"] for q in d["primitives"]] == ["line", "clothoid", "arc", "clothoid"]
    back = locus_from_description(json.loads(json.dumps(d)))
    s = np.linspace(0, L.length, 501)
    np.testing.assert_array_equal(back.point(s), L.point(s))
    with pytest.raises(ParameterError, match=r"clothoid primitive may turn by at most 1 rad"):
        Primitive((0.0, 0.0), 0.0, 0.0, 0.1, 300.0)       # κ_end·L = 3 rad


def test_fast_scalar_evaluations_agree_with_the_locus():
    """The planners' own fast point evaluations (Appendix E's scalar loop, the thesis gantry
    planner's vectorised one) on clothoid pieces are the locus's points."""
    from planners.arm_single import _FastLocus

    L = _clothoid_locus()
    s = np.linspace(0, L.length, 301)
    fast = _FastLocus(L, (0.1, -0.2))
    np.testing.assert_allclose([fast.point(float(v)) for v in s], L.point(s) + [0.1, -0.2],
                               atol=1e-15)
    from planners.gantry_thesis import _IncrementSearch

    search = _IncrementSearch(L, 0.1, 1.0, 1.0, None, False, 0.01, (0.1, 0.1))
    np.testing.assert_allclose(search._point(s), L.point(s), atol=1e-16)


def _v(turn_deg: float, leg: float = 0.02) -> np.ndarray:
    a = math.radians(180.0 - turn_deg)
    return np.array([[0.0, 0.0], [leg, 0.0], [leg - leg * math.cos(a), leg * math.sin(a)]])


@pytest.mark.parametrize("turn", [170.0, 179.9, 179.9999])
def test_a_v_that_nearly_turns_back_is_refused_not_collapsed(turn):
    """A V of 20 mm legs turning 170–179.9999°: a 5 mm rounding needs 57 mm to 5.7 km of each
    leg; clipped, it once took both legs whole (a 5.5e-8 m locus for 40 mm of path). Refused,
    and the radius it names rounds the V without clipping, the vertex within the stated
    distance of the locus (a second, geometric check)."""
    with pytest.raises(ParameterError, match=r"corner at point 1 turns by .*lose its shape") as e:
        polyline_locus(_v(turn), 0.005)
    msg = str(e.value)
    assert ("two moves" in msg) == (turn > 170.0)      # past 170° it says to stop and reverse
    r_ok = float(re.search(r"at most ([0-9.e+-]+) m rounds it", msg)[1])
    near = float(re.search(r"passing at most ([0-9.e+-]+) mm", msg)[1]) * 1e-3
    loc = polyline_locus(_v(turn), r_ok)
    assert not loc.params["clipped_corners"]
    assert loc.distance(np.array([[0.02, 0.0]]))[0] <= near * (1 + 1e-9)


def test_a_zigzag_of_sharp_turns_is_refused_and_a_right_angle_clip_is_kept():
    """A zig-zag turning ±175° every 20 mm lost half of every leg to clipped roundings (26.7 mm
    of 120); refused. A 90° corner clipped to a short end leg keeps the shape: accepted."""
    pts = [[0.0, 0.0]]
    for k in range(6):
        a = math.radians(2.5) * (1 if k % 2 else -1)
        d = 1 if k % 2 == 0 else -1
        pts.append([pts[-1][0] + d * 0.02 * math.cos(a), pts[-1][1] + 0.02 * abs(math.sin(a))])
    with pytest.raises(ParameterError, match="175.0° and its neighbours are too short") as e:
        polyline_locus(np.array(pts), 0.005)
    # every bad corner at once, with a radius that fits them all (and does)
    assert "4 more corner(s) cannot be rounded with radius 0.005 m either" in str(e.value)
    fits = float(re.search(r"at most ([0-9.e+-]+) m fits all 5", str(e.value))[1])
    assert not polyline_locus(np.array(pts), fits).params["clipped_corners"]
    loc = polyline_locus([[0, 0], [0.05, 0], [0.05, 0.004]], 0.01)
    assert loc.params["clipped_corners"][0]["radius_m"] == pytest.approx(0.004, rel=1e-12)


def test_a_nearly_repeated_point_that_makes_a_corner_is_refused(tmp_path):
    """A point 1 nm beside the previous one on a sampled arc made two ≈87° corners with radii
    of 1e-10 m; refused naming both rows. 1 nm along the path makes no corner: accepted."""
    th = np.linspace(0.0, math.pi, 30)
    arc = np.c_[0.01 * np.cos(th), 0.01 * np.sin(th)]
    normal = arc[15] / np.linalg.norm(arc[15])
    tangent = np.array([-normal[1], normal[0]])
    for off, refused in ((1e-9 * normal, True), (1e-9 * tangent, False)):
        pts = np.insert(arc, 16, arc[15] + off, axis=0)
        f = tmp_path / "p.csv"
        f.write_text("x,y\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in pts))
        if refused:
            with pytest.raises(FileFormatError, match=r"row 18 is only 1e-09 m from row 17"):
                csv_locus(f)
        else:
            assert csv_locus(f).length == pytest.approx(math.pi * 0.01, rel=1e-4)


def test_short_sides_that_are_real_are_not_near_repeats():
    """The near-repeat rule compares a chord with the chords beside it, on curves only: a
    0.03 mm chamfer on a 100 × 50 mm rectangle (a polyline) and a 50 µm arc sampled every
    0.8 µm after a line sampled every 1 mm (first refused against the median spacing) pass."""
    from planners.locus_fit import points_locus

    chamfer = [[0, 0], [0.1, 0], [0.1, 0.05], [0.00003, 0.05], [0, 0.04997], [0, 0]]
    assert points_locus(chamfer, FitSettings(corner_radius=1e-5)).length > 0.29
    line = np.c_[np.linspace(0.0, 0.5, 501), np.zeros(501)]
    th = np.linspace(-math.pi / 2, 0.0, 100)[1:]
    arc = np.c_[0.5 + 5e-5 * np.cos(th), 5e-5 + 5e-5 * np.sin(th)]
    loc = points_locus(np.vstack([line, arc]), FitSettings(corner_radius=1e-5))
    assert loc.length == pytest.approx(0.5 + 0.5 * math.pi * 5e-5, rel=1e-3)
