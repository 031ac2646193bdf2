"""Points → smooth loci (planners.locus_fit), checked against analytic curves and planners."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy.special import ellipe

from models.errors import FileFormatError, ParameterError
from planners.gantry_optimal import plan_optimal
from planners.locus import arc_chain, csv_locus, locus_from_description, polyline_locus
from planners.locus_fit import FitSettings, biarcs, fit_summary, points_locus
from twinrig.rigs.gantry import make_rig

R = 0.02


def circle_points(n: int, r: float = R) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.c_[r * np.cos(th), r * np.sin(th)]


def _headings_continuous(loc) -> float:
    """Largest tangent jump at a junction between pieces, rad."""
    p = loc.primitives
    return max((abs((b.heading - a.end_heading + math.pi) % (2 * math.pi) - math.pi)
                for a, b in zip(p[:-1], p[1:])), default=0.0)


def _extrema(k: np.ndarray, rel: float = 2e-3) -> int:
    """Local extrema of a sampled curvature that stand out by more than ``rel`` of its
    largest magnitude (a reversal counts once the curvature has moved back by that much)."""
    eps = rel * float(np.abs(k).max())
    count, direction, ref = 0, 0, float(k[0])
    for v in k[1:]:
        if direction >= 0 and v > ref:
            ref = v
            direction = 1
        elif direction <= 0 and v < ref:
            ref = v
            direction = -1
        elif abs(v - ref) > eps:          # moved back by more than eps: a reversal
            count += direction != 0
            direction, ref = -direction if direction else (1 if v > ref else -1), float(v)
    return count


def _curvature_steps(loc) -> float:
    """Largest curvature jump at a junction between pieces, 1/m (the fitted smooth stretches
    are curvature-continuous: clothoid pieces)."""
    p = loc.primitives
    return max((abs(b.curvature - a.end_curvature) for a, b in zip(p[:-1], p[1:])), default=0.0)


@pytest.fixture(scope="module")
def circle_optimum():
    """The exact cooperative gantry optimum (1 m/s²) on the analytic 20 mm circle."""
    ref = arc_chain(math.pi / 2, [(1 / R, 2 * math.pi * R)])
    return plan_optimal(make_rig(1.0), ref).metrics["continuous_time"]


@pytest.mark.parametrize("n", [50, 200, 4000])
def test_sampled_circle_plans_like_the_circle(n, circle_optimum):
    loc = points_locus(circle_points(n))
    # the curve itself: curvature 1/r everywhere, length 2πr, closed smoothly
    s = np.linspace(0, loc.length, 5001)
    np.testing.assert_allclose(loc.curvature(s), 1 / R, rtol=2e-3)
    assert loc.length == pytest.approx(2 * math.pi * R, rel=1e-6)
    np.testing.assert_allclose(loc.end_point, [0, 0], atol=1e-12)
    assert _headings_continuous(loc) < 1e-9
    np.testing.assert_allclose(loc.tangent(0.0), loc.tangent(loc.length), atol=1e-9)
    # curvature continuous, across the closure too
    assert _curvature_steps(loc) <= 1e-9 / R
    assert loc.curvature(0.0) == pytest.approx(loc.curvature(loc.length), rel=1e-9)
    # the same time as the analytic circle's, within 0.5 % (it was 64 % off as a polyline)
    t = plan_optimal(make_rig(1.0), loc).metrics["continuous_time"]
    assert t == pytest.approx(circle_optimum, rel=5e-3)
    f = loc.params["fit"]
    assert f["closed"] and f["smooth_close"] and f["corners"] == []
    assert f["self_intersections"] == []
    # reported deviations: the curve passes through the points, bulges by the sagitta
    assert f["max_point_deviation_m"] <= 1e-6
    sagitta = R * (1 - math.cos(math.pi / n))
    assert f["max_polyline_deviation_m"] == pytest.approx(sagitta, rel=0.02)


def test_the_old_polyline_reading_is_what_the_issue_measured(circle_optimum):
    """The control: the same points read as a polyline (5 mm arc at each vertex) are far off,
    so the test above can tell the two readings apart."""
    poly = polyline_locus(circle_points(200), 0.005)
    t = plan_optimal(make_rig(1.0), poly).metrics["continuous_time"]
    assert t > 1.3 * circle_optimum


def test_ellipse_points_length_and_curvature():
    a, b = 0.04, 0.02
    t = np.linspace(0, 2 * np.pi, 301)
    loc = points_locus(np.c_[a * np.cos(t), b * np.sin(t)])
    perimeter = 4 * a * ellipe(1 - (b / a) ** 2)
    assert loc.length == pytest.approx(perimeter, rel=1e-5)     # the spline's own error
    s = np.linspace(0, loc.length, 2001)
    p = loc.point(s) + [a, 0.0]                       # back to the ellipse's frame
    tt = np.arctan2(p[:, 1] / b, p[:, 0] / a)
    k_exact = a * b / (a * a * np.sin(tt) ** 2 + b * b * np.cos(tt) ** 2) ** 1.5
    # within the stated tolerance: 1 % of the largest curvature (plus the spline's own error)
    assert np.abs(loc.curvature(s) - k_exact).max() <= 0.012 * k_exact.max()
    # curvature continuous: no step between neighbouring pieces, nor across the closure
    f = loc.params["fit"]
    assert f["curvature_step_max_1_per_m"] <= 1e-9 * k_exact.max()
    assert _curvature_steps(loc) <= 1e-9 * k_exact.max()
    assert loc.curvature(0.0) == pytest.approx(loc.curvature(loc.length), rel=1e-9)
    assert {p.kind for p in loc.primitives} == {"clothoid"}
    assert _headings_continuous(loc) < 1e-9


def test_corners_only_where_the_contour_turns_sharply():
    """A 'D': a sampled semicircle and a straight side; the two 90° vertices are corners, the
    semicircle stays smooth with curvature 1/R."""
    th = np.linspace(-np.pi / 2, np.pi / 2, 61)
    arc = np.c_[R * np.cos(th), R + R * np.sin(th)]
    side = np.c_[np.zeros(4), np.linspace(2 * R, 0, 5)[1:]]
    pts = np.vstack([arc, side])          # closed: ends where it started, at a corner
    rc = 0.001
    loc = points_locus(pts, FitSettings(corner_radius=rc))
    f = loc.params["fit"]
    assert [c["index"] for c in f["corners"]] == [60]     # the top; the start/end is a free end
    assert f["corners"][0]["turn_deg"] == pytest.approx(90.0, abs=1.0)
    assert _headings_continuous(loc) < 1e-9
    # away from the rounded corner every point lies on the curve, on the arc at curvature 1/R
    far = np.hypot(*(pts - pts[60]).T) > 3 * rc
    assert loc.distance(pts[far] - pts[0]).max() < 2e-6
    s = np.linspace(0, loc.length, 4001)
    on_arc = (s > 0.1 * math.pi * R) & (s < 0.9 * math.pi * R)
    np.testing.assert_allclose(loc.curvature(s[on_arc]), 1 / R, rtol=5e-3)
    # the straight side is one exact line
    assert loc.primitives[-1].kind == "line"
    assert loc.primitives[-1].length == pytest.approx(2 * R - rc, rel=1e-3)


def test_closed_smoothly_through_a_start_between_corners():
    """A closed 'D' that starts in the middle of its semicircle: both corners rounded, and the
    start joined smoothly (same point and tangent at s = 0 and s = length)."""
    th = np.linspace(0.0, np.pi / 2, 31)
    top = np.c_[R * np.cos(th), R + R * np.sin(th)]          # right-middle → top
    side = np.c_[np.zeros(4), np.linspace(2 * R, 0, 5)[1:]]   # down the straight side
    th2 = np.linspace(-np.pi / 2, 0.0, 31)[1:]
    bottom = np.c_[R * np.cos(th2), R + R * np.sin(th2)]      # bottom → right-middle
    pts = np.vstack([top, side, bottom])
    loc = points_locus(pts, FitSettings(corner_radius=0.001))
    f = loc.params["fit"]
    assert f["closed"] and f["smooth_close"] and len(f["corners"]) == 2
    np.testing.assert_allclose(loc.end_point, [0, 0], atol=1e-12)
    np.testing.assert_allclose(loc.tangent(0.0), loc.tangent(loc.length), atol=1e-6)
    assert _headings_continuous(loc) < 1e-9
    np.testing.assert_allclose(loc.curvature(0.0), 1 / R, rtol=5e-3)


def test_a_polyline_of_corners_is_the_polyline_as_before():
    pts = [[0, 0], [0.03, 0.01], [0.02, 0.05], [0.06, 0.04]]
    new = points_locus(pts, FitSettings(corner_radius=0.004))
    old = polyline_locus(pts, 0.004)
    assert new.primitives == old.primitives
    assert new.params["fit"]["kind"] == "polyline"


def test_figure_eight_is_planned_and_its_crossing_reported():
    t = np.linspace(0.4, 0.4 + 2 * np.pi, 401)
    pts = np.c_[0.03 * np.sin(t), 0.015 * np.sin(2 * t)]
    loc = points_locus(pts)
    xs = loc.params["fit"]["self_intersections"]
    assert len(xs) == 1
    # the analytic crossing is the origin of the figure, relative to the first point
    origin = -pts[0]
    assert math.hypot(xs[0]["x_m"] - origin[0], xs[0]["y_m"] - origin[1]) < 1e-4
    np.testing.assert_allclose(loc.point(xs[0]["s1_m"]), origin, atol=2e-4)
    np.testing.assert_allclose(loc.point(xs[0]["s2_m"]), origin, atol=2e-4)
    assert plan_optimal(make_rig(1.0), loc).duration > 0


def test_round_trip_through_plan_json(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("x,y\n" + "\n".join(f"{x:.17g},{y:.17g}" for x, y in circle_points(120) * 1e3))
    loc = csv_locus(f, units="mm")
    d = json.loads(json.dumps(loc.describe()))
    back = locus_from_description(d)
    assert back.primitives == loc.primitives
    src = back.params["source"]
    assert src["units"] == "mm" and src["kind"] == "csv" and len(src["sha256"]) == 64
    assert back.params["fit"]["max_point_deviation_m"] == loc.params["fit"]["max_point_deviation_m"]
    assert back.length == pytest.approx(2 * math.pi * R, rel=1e-6)
    assert len(back.params["given_points_m"]) == 121


def test_biarc_of_a_circle_is_the_circle():
    """Two points on a circle with the circle's tangents: both arcs have curvature 1/r."""
    a0, a1 = 0.3, 1.1
    p0 = np.array([[math.cos(a0), math.sin(a0)]]) * R
    p1 = np.array([[math.cos(a1), math.sin(a1)]]) * R
    t0 = np.array([[-math.sin(a0), math.cos(a0)]])
    t1 = np.array([[-math.sin(a1), math.cos(a1)]])
    j, k1, l1, k2, l2, ok = biarcs(p0, t0, p1, t1)
    assert ok[0]
    np.testing.assert_allclose([k1[0], k2[0]], 1 / R, rtol=1e-12)
    assert l1[0] + l2[0] == pytest.approx((a1 - a0) * R, rel=1e-12)
    assert math.hypot(*j[0]) == pytest.approx(R, rel=1e-12)


@pytest.mark.parametrize("kw,match", [
    ({"corner_angle": 0.0}, "corner_angle must lie in"),
    ({"corner_radius": -1.0}, "corner_radius must be > 0"),
    ({"tol": 0.0}, "fit tolerance must be > 0"),
])
def test_bad_settings(kw, match):
    with pytest.raises(ParameterError, match=match):
        FitSettings(**kw)


def test_bad_units_and_files(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("x,y\n0,0\n1,0\n1,1\n")
    with pytest.raises(ParameterError, match="units must be one of m, cm, mm, um, in, got 'ft'"):
        csv_locus(f, units="ft")
    f.write_text("x,y\n0,0\n1,0\n0,0\n")
    with pytest.raises(FileFormatError, match="reverses at row 3"):
        csv_locus(f)


def test_noisy_points_with_a_smoothing_spline_plan_like_the_circle(circle_optimum):
    """5 µm of measurement noise on a 20 mm circle: the smoothing spline (--smooth 5e-6)
    stays within a few σ of the points and plans within 0.5 % of the circle."""
    rng = np.random.default_rng(7)
    pts = circle_points(400) + rng.normal(0.0, 5e-6, (401, 2))
    pts[-1] = pts[0]
    loc = points_locus(pts, FitSettings(smooth=5e-6))
    f = loc.params["fit"]
    assert f["fit_tol_met"] and f["kind"].startswith("clothoid spline of a C2 smoothing")
    assert f["max_point_deviation_m"] < 6 * 5e-6
    given = np.array(loc.params["given_points_m"])          # in the locus frame
    assert loc.distance(given).max() == pytest.approx(f["max_point_deviation_m"], rel=1e-6)
    t = plan_optimal(make_rig(1.0), loc).metrics["continuous_time"]
    assert t == pytest.approx(circle_optimum, rel=5e-3)


def _polar_curvature(r, dr, ddr):
    return (r * r + 2 * dr * dr - r * ddr) / (r * r + dr * dr) ** 1.5


try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
except ImportError:       # pragma: no cover - hypothesis is a test dependency
    given = None

if given is not None:
    @settings(max_examples=8, deadline=None)
    @given(amps=st.lists(st.floats(-0.06, 0.06), min_size=4, max_size=4),
           phases=st.lists(st.floats(0, 2 * math.pi), min_size=4, max_size=4),
           n=st.integers(120, 400))
    def test_random_smooth_closed_curves(amps, phases, n):
        """r(θ) = R (1 + Σ a_k cos(kθ + φ_k)), k = 2…5, as n points: the locus passes through
        every point, is G1 and closed smoothly, and its curvature is the curve's within the
        stated tolerance (1 % of the largest curvature, plus the spline's own error)."""
        k = np.arange(2, 6)
        th = np.linspace(0, 2 * np.pi, n + 1)
        arg = k[None, :] * th[:, None] + np.array(phases)[None, :]
        a = np.array(amps)[None, :]
        r = R * (1 + np.sum(a * np.cos(arg), axis=1))
        pts = np.c_[r * np.cos(th), r * np.sin(th)]
        loc = points_locus(pts)
        f = loc.params["fit"]
        given_pts = np.array(loc.params["given_points_m"])
        exact = loc.distance(given_pts).max()
        assert exact <= 1e-6 + 1e-12
        assert f["max_point_deviation_m"] == pytest.approx(exact, rel=1e-6, abs=1e-12)
        assert _headings_continuous(loc) < 1e-9 and f["smooth_close"]
        np.testing.assert_allclose(loc.tangent(0.0), loc.tangent(loc.length), atol=1e-6)
        s = np.linspace(0, loc.length, 3001)
        p = loc.point(s) + pts[0]
        t = np.arctan2(p[:, 1], p[:, 0])
        arg = k[None, :] * t[:, None] + np.array(phases)[None, :]
        rr = R * (1 + np.sum(a * np.cos(arg), axis=1))
        dr = R * np.sum(-a * k * np.sin(arg), axis=1)
        ddr = R * np.sum(-a * k * k * np.cos(arg), axis=1)
        kx = _polar_curvature(rr, dr, ddr)
        assert np.abs(loc.curvature(s) - kx).max() <= 0.015 * np.abs(kx).max()
        assert _curvature_steps(loc) <= 1e-9 * np.abs(kx).max()
        # and it does not zig-zag: about as many curvature extrema as the curve itself (a fit
        # that turned exactly as the spline over every interval had one at nearly every knot,
        # and Appendix E a switch point at each)
        assert _extrema(loc.curvature(s)) <= _extrema(kx) + 6


def test_a_square_starting_mid_side_is_closed_with_all_four_corners_rounded():
    pts = [[0, 0], [0.01, 0], [0.01, 0.02], [-0.01, 0.02], [-0.01, 0], [0, 0]]
    loc = points_locus(pts, FitSettings(corner_radius=0.005))
    assert [p.kind for p in loc.primitives] == ["line", "arc"] * 4 + ["line"]
    assert loc.length == pytest.approx(0.08 - 8 * 0.005 + 4 * 0.5 * math.pi * 0.005, rel=1e-12)
    np.testing.assert_allclose(loc.end_point, [0, 0], atol=1e-15)
    assert len(loc.params["fit"]["corners"]) == 4 and _headings_continuous(loc) < 1e-12


def test_summary_prints_the_reported_numbers():
    from planners.locus_fit import fit_summary

    t = np.linspace(0.4, 0.4 + 2 * np.pi, 201)
    loc = points_locus(np.c_[0.03 * np.sin(t), 0.015 * np.sin(2 * t)], name="eight")
    d = json.loads(json.dumps(loc.describe()))
    text = "\n".join(fit_summary(d))
    f = d["fit"]
    assert f"from their polyline {f['max_polyline_deviation_m'] * 1e6:.3g} µm" in text
    x = f["self_intersections"][0]
    assert (f"crosses itself 1 time(s): s = {x['s1_m'] * 1e3:.2f} and {x['s2_m'] * 1e3:.2f} mm"
            in text)


def test_summary_of_an_older_plan_json_still_says_arc_spline():
    # plan.json files written before the clothoid spline hold n_arcs and
    # arc_spline_deviation_m; their summary must describe what they hold
    from planners.locus_fit import fit_summary

    loc = points_locus(circle_points(50))
    d = json.loads(json.dumps(loc.describe()))
    f = d["fit"]
    new = "\n".join(fit_summary(d))
    assert f"clothoid spline within {f['spline_deviation_m'] * 1e6:.3g} µm" in new
    assert f"{f['n_pieces']} pieces, curvature continuous" in new
    f["arc_spline_deviation_m"] = f.pop("spline_deviation_m")
    f["n_arcs"] = f.pop("n_pieces")
    f["kind"] = "arc spline of a C2 chord-length cubic spline"
    old = "\n".join(fit_summary(d))
    assert f"arc spline within {f['arc_spline_deviation_m'] * 1e6:.3g} µm" in old
    assert f"{f['n_arcs']} arcs)" in old and "clothoid" not in old


def _two_loops_reversing(n: int = 200, r: float = 0.008) -> np.ndarray:
    """Two circles through the start, the second run the other way: the path turns back
    (≈180°) where they meet, at point n."""
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    one = np.c_[r * np.sin(th), r * (1 - np.cos(th))]
    two = np.c_[-r * np.sin(th), -r * (1 - np.cos(th))]
    return np.vstack([one, two[1:]])


def test_a_corner_that_would_eat_its_curved_neighbours_is_refused_with_the_radius_that_fits():
    """The rounding of a near-reversal once took both loops whole (a locus 5e-11 m long,
    reported 5 nm from the points). It is refused, naming the corner and a radius that fits;
    that radius is accepted and 1 % more is not."""
    pts = _two_loops_reversing()
    with pytest.raises(ParameterError, match=r"corner at point 200 turns by .*cannot be "
                       r"rounded.*turns back on itself") as e:
        points_locus(pts)
    r_fit = float(re.search(r"largest radius that fits is about ([0-9.e+-]+) m", str(e.value))[1])
    loc = points_locus(pts, FitSettings(corner_radius=r_fit))
    assert loc.length > 0.9 * 4 * math.pi * 0.008          # both loops are still there
    with pytest.raises(ParameterError, match="cannot be rounded"):
        points_locus(pts, FitSettings(corner_radius=1.01 * r_fit))


def test_a_corner_beside_a_tight_arc_is_refused_beyond_the_radius_that_fits():
    """A 90° corner between a line and a 2 mm sampled arc: a 5 mm rounding would replace most
    of the arc; the radius that fits keeps the arc's turn given up within half of the
    corner's (checked on the locus built with it)."""
    th = np.linspace(0.0, np.pi, 41)
    arc = np.c_[0.018 + 0.002 * np.cos(th), 0.002 * np.sin(th)]      # from (0.02, 0) up
    line = np.c_[np.linspace(0.0, 0.02, 11)[:-1], np.zeros(10)]
    pts = np.vstack([line, arc])
    with pytest.raises(ParameterError, match=r"corner at point 10 turns by 90.0°") as e:
        points_locus(pts, FitSettings(corner_radius=0.005))
    r_fit = float(re.search(r"largest radius that fits is about ([0-9.e+-]+) m", str(e.value))[1])
    # the arc may give up at most 45° (half of 90°): a cut of 2 mm·π/4 = r·tan(45°)
    assert r_fit == pytest.approx(0.002 * math.pi / 4, rel=1e-2)
    loc = points_locus(pts, FitSettings(corner_radius=r_fit))
    assert loc.length == pytest.approx(0.02 + 0.002 * math.pi, rel=0.05)


def test_the_point_deviation_reported_is_measured_on_the_rounded_locus():
    """With corners the report is the largest distance of every given point from the locus
    returned, checked by a second method (a dense sampling of the locus)."""
    from scipy.spatial import cKDTree

    th = np.linspace(-np.pi / 2, np.pi / 2, 61)
    arc = np.c_[R * np.cos(th), R + R * np.sin(th)]
    side = np.c_[np.zeros(4), np.linspace(2 * R, 0, 5)[1:]]
    pts = np.vstack([arc, side])
    loc = points_locus(pts, FitSettings(corner_radius=0.004))
    s = np.linspace(0.0, loc.length, 400001)
    dense, _ = cKDTree(loc.point(s)).query(pts - pts[0])
    reported = loc.params["fit"]["max_point_deviation_m"]
    h = loc.length / 400000
    assert dense.max() - h <= reported <= dense.max() + 1e-12
    # the rounding of the 90° corner at the top moves the curve off that vertex
    assert reported == pytest.approx(0.004 * (math.sqrt(2) - 1), rel=0.05)


@pytest.mark.parametrize("start_at_touch", [True, False])
def test_a_figure_eight_of_tangent_circles_reports_where_it_touches_itself(start_at_touch):
    """Two 8 mm circles meeting tangentially were reported as not meeting at all. One touch
    where they meet: at the start for the library's figure-8 (the path passes its own start
    halfway), in the middle when the CSV starts a quarter of the way round."""
    from planners.loci_library import figure8
    from planners.locus_fit import self_intersections

    r = 0.008
    if start_at_touch:
        loc = figure8(r)
    else:
        th = np.linspace(0.0, 2 * np.pi, 201)
        one = np.c_[r * np.sin(th), r * (1 - np.cos(th))]
        two = np.c_[r * np.sin(th), -r * (1 - np.cos(th))]
        ring = np.vstack([one, two[1:-1]])
        pts = np.vstack([ring[50:], ring[:51]])           # start a quarter round the first loop
        loc = points_locus(pts)
    touch = np.zeros(2) if start_at_touch else -np.array([r, r])     # relative to the start
    for n in (1500, 1999, 2000, 2001, 3000):
        xs = self_intersections(loc, n=n)
        # one contact, whatever the sampling: a touch, or at a grazing angle a crossing
        assert len(xs) == 1, (n, xs)
        h = loc.length / n
        assert math.hypot(xs[0]["x_m"] - touch[0], xs[0]["y_m"] - touch[1]) < 2 * h
        assert xs[0]["s2_m"] - xs[0]["s1_m"] == pytest.approx(loc.length / 2, abs=4 * h)
    if start_at_touch:           # the exact circles at the default sampling: a touch, no gap
        xs = self_intersections(loc)
        assert xs[0]["kind"] == "touch" and xs[0]["gap_m"] < 1e-12
    assert self_intersections(points_locus(circle_points(400))) == []


def test_points_too_noisy_for_their_corners_are_pointed_at_smooth():
    """A 10 mm circle in 2 000 points with 2 µm of noise: the noise turns a few vertices into
    corners whose rounding is refused; the refusal says the points may be noisy and names
    --smooth, with which the same points fit."""
    rng = np.random.default_rng(3)
    pts = circle_points(2000, 0.01) + rng.normal(0.0, 2e-6, (2001, 2))
    pts[-1] = pts[0]
    with pytest.raises(ParameterError, match=r"of the 2001 points are corners .* --smooth M"):
        points_locus(pts)
    loc = points_locus(pts, FitSettings(smooth=2e-6))
    assert loc.length == pytest.approx(2 * math.pi * 0.01, rel=1e-3)


def test_a_small_circle_inside_a_large_one_touches_it_once_and_parallel_legs_do_not():
    """A 5 mm circle run inside a 20 mm one, tangent to it: once reported as several touches
    and crossings at the one place; one contact now, wherever the locus starts and however it
    is sampled. A serpentine of legs 0.2 mm apart (closer than half the sampling step) never
    touches itself, and its real crossings are all reported, not crowded out by touches."""
    from planners.locus import arc_chain
    from planners.locus_fit import self_intersections

    big, small = 0.02, 0.005
    for f in (0.1, 0.3, 0.5, 0.77):
        loc = arc_chain(0.0, [(1 / big, 2 * math.pi * big * (1 - f)), (1 / small,
                        2 * math.pi * small), (1 / big, 2 * math.pi * big * f)])
        for n in (2000, 2001):
            xs = self_intersections(loc, n=n)
            assert len(xs) == 1, (f, n, xs)
            # the contact is where the small circle starts and ends: s = 2πR(1 − f) and + 2πr
            s1 = 2 * math.pi * big * (1 - f)
            assert xs[0]["s1_m"] == pytest.approx(s1, abs=4 * loc.length / n)
    pts = []
    for k in range(100):
        xs0 = (0.0, 0.01) if k % 2 == 0 else (0.01, 0.0)
        pts += [[xs0[0], k * 2e-4], [xs0[1], k * 2e-4]]
    pts.append([0.005, -0.005])                  # back across every leg: 99 real crossings
    xs = self_intersections(polyline_locus(np.array(pts), 1e-4, keep_shape=False))
    assert [x["kind"] for x in xs] == ["crossing"] * 20


def test_every_crossing_of_a_tight_serpentine_is_counted_and_the_count_is_printed():
    """A serpentine of 100 legs 0.2 mm apart (U-turns of r = 0.1 mm), crossed back by one line:
    it crosses each of the 99 legs below its start once (analytic) and touches nothing. At
    2 000 samples (0.5 mm apart) neighbouring crossings near a U-turn were merged, 85 were
    found, and the merged ones came out as 42 'touches' of zero gap, the refinement comparing
    a branch with itself; the summary counted only the 20 listed. The default sampling now
    follows the smallest radius, every crossing is counted, and the summary gives the count."""
    pts = []
    for k in range(100):
        xs0 = (0.0, 0.01) if k % 2 == 0 else (0.01, 0.0)
        pts += [[xs0[0], k * 2e-4], [xs0[1], k * 2e-4]]
    pts.append([0.005, -0.005])
    loc = points_locus(np.array(pts), FitSettings(corner_radius=1e-4))
    fit = loc.params["fit"]
    assert fit["self_intersection_counts"] == {"crossing": 99, "touch": 0}
    xs = fit["self_intersections"]
    assert len(xs) == 20 and {x["kind"] for x in xs} == {"crossing"}
    for x in xs:     # each on the line back, x = 5 mm × (19.8 mm − y) / 24.8 mm from the start
        assert x["x_m"] == pytest.approx(0.005 * (0.0198 - x["y_m"]) / 0.0248, abs=2e-5)
    line = [ln for ln in fit_summary(loc.params) if "crosses itself" in ln]
    assert line and "crosses itself 99 time(s), 20 listed in plan.json" in line[0]


def test_a_d_shape_keeps_the_default_corner_radius():
    """A 10 mm semicircle closed by its diameter, 5 mm corners: the rounding takes a stretch
    of the arc turning 29°, within half of the corners' 90°, so the curved-neighbour rule
    leaves this ordinary shape alone (the length: arc and side less the two cuts, plus the
    rounding's arcs, within a few per cent)."""
    th = np.linspace(-np.pi / 2, np.pi / 2, 61)
    arc = np.c_[0.01 * np.cos(th), 0.01 + 0.01 * np.sin(th)]
    side = np.c_[np.zeros(4), np.linspace(0.02, 0.0, 5)[1:]]
    loc = points_locus(np.vstack([arc, side]))
    assert len(loc.params["fit"]["corners"]) == 1
    assert 0.8 * (math.pi * 0.01 + 0.02) < loc.length < math.pi * 0.01 + 0.02


def test_csv_rows_are_named_by_their_file_line_and_bad_headers_say_why(tmp_path):
    """Blank lines are skipped, and messages once counted rows as if they were not there
    ("row 5 repeats row 4" for lines 7 and 6). A header with another separator or a comment
    line first got a row-level parse error ("column 'x;y' is not a number")."""
    f = tmp_path / "c.csv"
    f.write_text("x,y\n0,0\n\n\n0.01,0\n0.01,0.01\n0.01,0.01\n0,0.02\n")
    with pytest.raises(FileFormatError, match="row 7 repeats the point of row 6"):
        csv_locus(f)
    f.write_text("x,y\r\n0,0\r\n\r\n0.01,0\r\n0.01,0\r\n")
    with pytest.raises(FileFormatError, match="row 5 repeats the point of row 4"):
        csv_locus(f)
    for text, why in (("x;y\n0;0\n1;0\n", "separated by semicolons; use commas"),
                      ("x\ty\n0\t0\n1\t0\n", "separated by tabs; use commas"),
                      ("# a circle\nx,y\n0,0\n1,0\n", r"comment lines are not read")):
        f.write_text(text)
        with pytest.raises(FileFormatError, match=rf"c\.csv:1: header must be 'x,y', got .*{why}"):
            csv_locus(f)


def test_quoted_headers_and_rows_of_blank_fields(tmp_path):
    """A quoted header ("x","y") was read until the header check was moved before the rows;
    it is read again. A row of blank fields (",") is skipped like a blank line, and the rows
    after it keep their file lines in messages."""
    f = tmp_path / "c.csv"
    f.write_text('"x","y"\n0,0\n0.01,0\n0.01,0.01\n')
    assert csv_locus(f).length > 0.01
    f.write_text("x,y\n0,0\n0.005,0.001\n,\n0.01,0\n0.01,0\n0.02,0.01\n")
    with pytest.raises(FileFormatError, match="row 6 repeats the point of row 5"):
        csv_locus(f)
