"""Loci from SVG and DXF drawings (planners.locus_cad), against the figures' analytic values."""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ellipe

from models.errors import FileFormatError
from planners.locus_cad import cad_locus
from planners.locus_fit import FitSettings

ezdxf = pytest.importorskip("ezdxf")
pytest.importorskip("svgelements")


def svg(tmp_path, body: str, size: str = 'width="100mm" height="100mm" viewBox="0 0 100 100"',
        name: str = "d.svg"):
    f = tmp_path / name
    f.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" {size}>{body}</svg>')
    return f


def _g1(loc) -> float:
    p = loc.primitives
    return max((abs((b.heading - a.end_heading + math.pi) % (2 * math.pi) - math.pi)
                for a, b in zip(p[:-1], p[1:])), default=0.0)


def test_svg_circle_from_two_arcs_is_exact(tmp_path):
    f = svg(tmp_path, '<path d="M 70 50 A 20 20 0 0 1 30 50 A 20 20 0 0 1 70 50 Z"/>')
    loc = cad_locus(f)
    assert [p.kind for p in loc.primitives] == ["arc", "arc"]
    assert loc.length == pytest.approx(2 * math.pi * 0.02, rel=1e-12)
    # sweep-flag 1 turns clockwise on the y-down page; with y flipped up it stays clockwise
    np.testing.assert_allclose([p.curvature for p in loc.primitives], -50.0, rtol=1e-12)
    np.testing.assert_allclose(loc.end_point, [0, 0], atol=1e-15)
    assert loc.params["source"]["kind"] == "svg" and loc.params["fit"]["closed"]


def test_svg_units_transform_and_y_flip(tmp_path):
    body = '<g transform="scale(2)"><path d="M 0 0 L 10 0 L 10 10"/></g>'
    # viewBox 50 wide over 100 mm: one user unit is 2 mm; the group scales by 2 more
    f = svg(tmp_path, body, 'width="100mm" height="100mm" viewBox="0 0 50 50"')
    loc = cad_locus(f, FitSettings(corner_radius=1e-4))
    pts = loc.point(np.array([0.0, loc.length]))
    np.testing.assert_allclose(pts[1], [0.04, -0.04], atol=1e-12)   # page y down → world y up
    assert [p.kind for p in loc.primitives] == ["line", "arc", "line"]
    # --units mm: the user units are millimetres (the document's width ignored)
    loc_mm = cad_locus(f, FitSettings(corner_radius=1e-4), units="mm")
    np.testing.assert_allclose(loc_mm.end_point, [0.02, -0.02], atol=1e-12)
    # no width at all: CSS px, 96 per inch
    f2 = svg(tmp_path, '<path d="M 0 0 L 96 0"/>', size="", name="px.svg")
    assert cad_locus(f2).length == pytest.approx(0.0254, rel=1e-12)


def test_svg_beziers_match_their_integrated_length(tmp_path):
    c = np.array([[0, 0], [10, 20], [30, 20], [40, 0]], dtype=float)   # cubic, page units = mm
    q = np.array([[40, 0], [50, 10], [60, 0]], dtype=float)             # quadratic, tangent-on
    q[1] = c[3] + (c[3] - c[2]) * 0.5                                    # G1 with the cubic
    f = svg(tmp_path, f'<path d="M 0 0 C 10 20 30 20 40 0 Q {q[1][0]} {q[1][1]} 60 0"/>')
    loc = cad_locus(f)

    def speed(ctrl, t):
        n = len(ctrl) - 1
        d = n * np.diff(ctrl, axis=0)
        b = sum(math.comb(n - 1, i) * t ** i * (1 - t) ** (n - 1 - i) * d[i] for i in range(n))
        return math.hypot(*b)
    exact = (quad(lambda t: speed(c, t), 0, 1, epsabs=1e-13)[0]
             + quad(lambda t: speed(q, t), 0, 1, epsabs=1e-13)[0]) * 1e-3
    assert loc.length == pytest.approx(exact, rel=1e-6)
    assert loc.params["fit"]["pieces"] == {"lines": 0, "arcs": 0, "curves": 2}
    assert loc.params["fit"]["corners"] == []          # G1 at the junction: no rounding
    assert _g1(loc) < 1e-9
    # curvature of the cubic at its middle (t = 1/2, by symmetry at s = half its length)
    b1 = 0.75 * (c[3] + c[2] - c[1] - c[0])                          # B'(1/2)
    b2 = 3.0 * ((c[2] - 2 * c[1] + c[0]) + (c[3] - 2 * c[2] + c[1]))  # B''(1/2)
    k_mid = (b1[0] * b2[1] - b1[1] * b2[0]) / math.hypot(*b1) ** 3 * 1e3   # 1/m
    s_mid = quad(lambda t: speed(c, t), 0, 0.5)[0] * 1e-3
    assert loc.curvature(s_mid) == pytest.approx(-k_mid, rel=0.01)     # y flipped: sign too


def _slot_doc(units: int = 4):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = units
    m = doc.modelspace()
    m.add_line((0, 0), (40, 0))
    m.add_line((0, 20), (40, 20))                      # drawn the "wrong" way: reversed
    m.add_arc((40, 10), 10, -90, 90)
    m.add_lwpolyline([(0, 20, 0, 0, 1.0), (0, 0)], format="xyseb")   # bulge 1: a semicircle
    return doc


def test_dxf_slot_lines_and_arcs_stay_exact(tmp_path):
    f = tmp_path / "slot.dxf"
    _slot_doc().saveas(f)
    loc = cad_locus(f)
    assert sorted(p.kind for p in loc.primitives) == ["arc", "arc", "line", "line"]
    assert loc.length == pytest.approx(0.08 + 2 * math.pi * 0.01, rel=1e-12)
    np.testing.assert_allclose(sorted(abs(p.curvature) for p in loc.primitives), [0, 0, 100, 100],
                               rtol=1e-12)
    assert _g1(loc) < 1e-9 and loc.params["fit"]["closed"]
    assert loc.params["fit"]["corners"] == []
    # in metres the same drawing is 1000 times larger
    _slot_doc(6).saveas(f)
    assert cad_locus(f).length == pytest.approx(1000 * (0.08 + 2 * math.pi * 0.01), rel=1e-12)


def test_dxf_circle_ellipse_spline_and_the_contour_choice(tmp_path):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    m = doc.modelspace()
    m.add_circle((100, 100), 5, dxfattribs={"layer": "holes"})
    m.add_ellipse((200, 0), major_axis=(20, 0), ratio=0.5, dxfattribs={"layer": "ell"})
    fit_pts = [(300, 0), (310, 10), (320, 0), (330, 10)]
    m.add_spline(fit_points=fit_pts, dxfattribs={"layer": "spl"})
    f = tmp_path / "parts.dxf"
    doc.saveas(f)
    with pytest.raises(FileFormatError, match=r"holds 3 contours; choose one with --contour") as e:
        cad_locus(f)
    assert "1: layer 'ell', closed, 96.88" in str(e.value)
    circle = cad_locus(f, layer="holes")
    assert [p.kind for p in circle.primitives] == ["arc"]
    assert circle.length == pytest.approx(2 * math.pi * 0.005, rel=1e-12)
    ell = cad_locus(f, contour=1)
    assert ell.length == pytest.approx(4 * 0.02 * ellipe(1 - 0.25), rel=2e-6)
    s = np.linspace(0, ell.length, 1001)
    p = ell.point(s) + [0.02, 0.0]
    t = np.arctan2(p[:, 1] / 0.01, p[:, 0] / 0.02)
    k = 0.02 * 0.01 / (0.02 ** 2 * np.sin(t) ** 2 + 0.01 ** 2 * np.cos(t) ** 2) ** 1.5
    assert np.abs(ell.curvature(s) - k).max() <= 0.0101 * k.max()    # kappa_tol of κ_max
    spl = cad_locus(f, layer="spl")
    bs = doc.modelspace().query("SPLINE")[0].construction_tool()
    dense = np.array([[v[0], v[1]] for v in bs.points(np.linspace(0, bs.max_t, 50001))])
    assert spl.length == pytest.approx(np.sum(np.hypot(*np.diff(dense, axis=0).T)) * 1e-3,
                                       rel=1e-6)
    # the spline passes through its fit points (relative to the first one)
    fp = (np.array(fit_pts, dtype=float) - fit_pts[0]) * 1e-3
    assert spl.distance(fp).max() < 2e-6
    with pytest.raises(FileFormatError, match="no pieces on layer 'nope'"):
        cad_locus(f, layer="nope")


def test_dxf_gap_and_units(tmp_path):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    m = doc.modelspace()
    m.add_line((0, 0), (10, 0))
    m.add_line((10.2, 0), (20, 5))
    f = tmp_path / "gap.dxf"
    doc.saveas(f)
    with pytest.raises(FileFormatError, match=r"gap of 0.2 mm between the end of LINE #0.*"
                                              r"\(10.000, 0.000\) mm"):
        cad_locus(f, contour=0)
    loc = cad_locus(f, gap_tol=3e-4, settings=FitSettings(corner_radius=1e-3))
    assert loc.params["fit"]["max_gap_bridged_m"] == pytest.approx(2e-4, rel=1e-9)
    assert len(loc.params["fit"]["corners"]) == 1
    doc.header["$INSUNITS"] = 0
    doc.saveas(f)
    with pytest.raises(FileFormatError, match=r"states no usable units.*--units m\|cm\|mm"):
        cad_locus(f, gap_tol=3e-4)
    assert cad_locus(f, gap_tol=3e-4, units="mm").params["source"]["units"] == "mm"


def test_missing_cad_extra_names_the_install(tmp_path, monkeypatch):
    f = tmp_path / "x.dxf"
    _slot_doc().saveas(f)
    monkeypatch.setitem(sys.modules, "ezdxf", None)     # import ezdxf → ImportError
    with pytest.raises(FileFormatError, match=r"pip install 'twinrig\[cad\]'"):
        cad_locus(f)


def test_entities_not_read_are_named(tmp_path):
    doc = ezdxf.new()
    m = doc.modelspace()
    m.add_polyline2d([(0, 0), (10, 0), (10, 10)])
    m.add_text("part 7")
    f = tmp_path / "old.dxf"
    doc.saveas(f)
    with pytest.raises(FileFormatError, match=r"no lines, arcs or curves .*\(not read: 1 POLYLINE, "
                                              r"1 TEXT\)"):
        cad_locus(f)
    m.add_line((0, 0), (0, -10))
    doc.saveas(f)
    assert cad_locus(f).params["source"]["not_read"] == {"POLYLINE": 1, "TEXT": 1}


def test_svg_shapes_are_paths(tmp_path):
    c = cad_locus(svg(tmp_path, '<circle cx="50" cy="50" r="20"/>', name="c.svg"))
    assert {p.kind for p in c.primitives} == {"arc"}
    assert c.length == pytest.approx(2 * math.pi * 0.02, rel=1e-12)
    r = cad_locus(svg(tmp_path, '<rect x="10" y="10" width="40" height="20" rx="5"/>',
                      name="r.svg"))
    assert r.length == pytest.approx(2 * (0.03 + 0.01) + 2 * math.pi * 0.005, rel=1e-12)
    assert r.params["fit"]["corners"] == [] and _g1(r) < 1e-9
    # a circle under a non-uniform scale is an ellipse: a smooth curve, not an arc
    e = cad_locus(svg(tmp_path, '<g transform="rotate(30) scale(2,1)"><circle cx="20" cy="20" '
                                'r="10"/></g>', name="e.svg"))
    assert e.length == pytest.approx(4 * 0.02 * ellipe(0.75), rel=2e-6)
    assert e.params["fit"]["pieces"]["curves"] >= 1


def test_svg_layers_are_inkscape_labels_or_ids(tmp_path):
    body = ('<g xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
            'inkscape:groupmode="layer" inkscape:label="cut" id="layer1">'
            '<path id="p1" d="M 0 0 L 10 0"/></g><circle id="c1" cx="50" cy="50" r="5"/>')
    f = svg(tmp_path, body, name="layers.svg")
    with pytest.raises(FileFormatError, match=r"0: layer 'cut', open, 10.000 mm"):
        cad_locus(f)
    assert cad_locus(f, layer="cut").length == pytest.approx(0.01, rel=1e-12)
    assert cad_locus(f, layer="c1").length == pytest.approx(2 * math.pi * 0.005, rel=1e-12)


def test_a_short_first_line_taken_whole_by_its_corner_keeps_the_start(tmp_path):
    """A 0.3 mm lead-in line, then a cubic at a 47° corner: the rounding takes the whole line
    (clipped). The arcs once started at the corner instead of the start, so the whole drawing
    moved by the line (ended 0.3 mm off, unreported). Now the locus starts at the drawn start
    tangent to the line and ends at the drawn end (relative to the start, y up)."""
    f = svg(tmp_path, '<path d="M 5 30 L 5.3 30 C 10 25 12 22 15 10" fill="none"/>',
            size='width="40mm" height="40mm" viewBox="0 0 40 40"')
    loc = cad_locus(f)
    corner = loc.params["fit"]["corners"][0]
    assert corner["clipped"] and abs(corner["turn_deg"]) == pytest.approx(46.77, abs=0.05)
    np.testing.assert_allclose(loc.end_point, [0.010, 0.020], atol=1e-7)
    assert loc.primitives[0].heading == pytest.approx(0.0, abs=1e-12)
    assert _g1(loc) < 1e-9


def test_an_arc_under_a_skew_is_the_skewed_ellipse(tmp_path):
    """A circular arc under skewX(20): its image is an elliptical arc whose semi-axis images
    are conjugate, not orthogonal; it was refused ("cannot parameterise"). Checked against
    the arc computed here by hand (centre from the endpoint rule of SVG's arc, large-arc 1,
    sweep 0 ⇒ the angle decreasing, the centre below the chord in SVG's y-down frame) and
    skewed point by point."""
    f = svg(tmp_path, '<g transform="skewX(20)"><path d="M 10 20 A 8 8 0 1 0 20 20" '
                      'fill="none"/></g>', size='width="60mm" height="60mm" viewBox="0 0 60 60"')
    loc = cad_locus(f)
    h = math.sqrt(64 - 25)
    c = np.array([15.0, 20.0 + h])
    th = np.linspace(math.atan2(-h, -5.0) + 2 * math.pi, math.atan2(-h, 5.0), 20001)
    pts = c + 8.0 * np.c_[np.cos(th), np.sin(th)]                 # SVG units = mm, y down
    sk = np.c_[pts[:, 0] + math.tan(math.radians(20)) * pts[:, 1], pts[:, 1]]
    rel = (sk - sk[0]) * np.array([1e-3, -1e-3])                  # m, y up, from the start
    length = float(np.sum(np.hypot(*np.diff(rel, axis=0).T)))
    assert loc.length == pytest.approx(length, rel=1e-6)
    np.testing.assert_allclose(loc.end_point, rel[-1], atol=1e-6)      # the fit's tolerance
    assert loc.distance(rel).max() < 1e-6


@pytest.mark.parametrize("large", [0, 1])
@pytest.mark.parametrize("sweep", [0, 1])
def test_svg_elliptical_arcs_of_every_flag_go_from_start_to_end_on_their_ellipse(
        tmp_path, large, sweep):
    """An 8 × 4 mm elliptical arc from (10, 20) to (20, 20) with each large-arc and sweep flag.
    With sweep 0 the locus once left the start the wrong way round and ended at (−10, 0) mm
    instead of (10, 0): the fit read the parameter as increasing. Checked: it ends at the
    drawn end, every point lies on one of the two ellipses through the ends (centres
    (15, 20 ± 4·√(1 − (5/8)²)) by hand), and a large and a small arc together make the whole
    ellipse."""
    d = f"M 10 20 A 8 4 0 {large} {sweep} 20 20"
    f = svg(tmp_path, f'<path d="{d}" fill="none"/>', size='width="60mm" height="60mm" '
                                                         'viewBox="0 0 60 60"')
    loc = cad_locus(f)
    np.testing.assert_allclose(loc.end_point, [0.010, 0.0], atol=1e-6)   # the fit's tolerance
    p = loc.point(np.linspace(0.0, loc.length, 501)) * 1e3 + np.array([10.0, -20.0])  # mm, y up
    dy = 4.0 * math.sqrt(1 - (5 / 8) ** 2)
    on = [np.abs(((p[:, 0] - 15) / 8) ** 2 + ((p[:, 1] + 20 - yc) / 4) ** 2 - 1).max()
          for yc in (dy, -dy)]
    assert min(on) < 1e-3          # ≈ 2 µm off the ellipse (the fit: 1 µm); the other: > 0.6
    other = cad_locus(svg(tmp_path, f'<path d="M 10 20 A 8 4 0 {1 - large} {1 - sweep} 20 20" '
                          f'fill="none"/>', size='width="60mm" height="60mm" viewBox="0 0 60 60"',
                          name="o.svg"))
    # the complementary flags draw the rest of the same ellipse
    assert loc.length + other.length == pytest.approx(4 * 0.008 * ellipe(1 - 0.25), rel=1e-8)
    assert (loc.length > other.length) == bool(large)


@pytest.mark.parametrize("matrix", [(1, 0, 0, 1, 0, 0), (1, 0, 0, -1, 0, 60), (-1, 0, 0, 1, 60, 0),
                                    (-1, 0, 0.4, 1, 60, 0), (1, 0, 0.5, 0.866, 0, 0)])
@pytest.mark.parametrize("sweep", [0, 1])
def test_svg_half_ellipses_under_mirrors_and_shears_lie_on_the_drawn_side(tmp_path, matrix,
                                                                           sweep):
    """A half ellipse reaches its end going either way round: under a mirror it was read on the
    wrong side (8 mm off). And a circle under a shear that keeps both axis images equally long
    was read as a circle (2.3 mm off). Checked against the arc computed by hand (SVG y down:
    sweep 0 turns the angle from π down through π/2, sweep 1 up through 3π/2) and mapped
    through the matrix point by point."""
    m = " ".join(str(v) for v in matrix)
    rx, ry = (8, 8) if matrix[2] == 0.5 else (8, 4)
    f = svg(tmp_path, f'<g transform="matrix({m})"><path d="M 10 30 A {rx} {ry} 0 0 {sweep} '
                      f'26 30" fill="none"/></g>', size='width="60mm" height="60mm" '
                                                      'viewBox="0 0 60 60"')
    loc = cad_locus(f)
    th = np.linspace(math.pi, 0.0 if sweep == 0 else 2 * math.pi, 4001)
    p = np.c_[18 + rx * np.cos(th), 30 + ry * np.sin(th)]
    a, b, c, d, e, f_ = matrix
    q = np.c_[a * p[:, 0] + c * p[:, 1] + e, b * p[:, 0] + d * p[:, 1] + f_]
    rel = (q - q[0]) * np.array([1e-3, -1e-3])                   # m, y up, from the start
    assert loc.distance(rel).max() < 1e-6
    assert loc.length == pytest.approx(float(np.sum(np.hypot(*np.diff(rel, axis=0).T))),
                                       rel=1e-6)


def test_straight_beziers_with_retracted_handles_are_the_lines_they_draw(tmp_path):
    """Drawing programs write straight sides as cubics with both handles on the end points.
    Such a square was refused ("a zero tangent ... at its end"); it is now read exactly as the
    same square drawn with lines: the same pieces, length and corners."""
    d_curves = ("M 10,10 C 10,10 30,10 30,10 C 30,10 30,30 30,30 "
                "C 30,30 10,30 10,30 Q 10,20 10,10 Z")     # the last side a straight quadratic
    lines = cad_locus(svg(tmp_path, '<path d="M 10,10 L 30,10 L 30,30 L 10,30 Z"/>', name="l.svg"))
    curves = cad_locus(svg(tmp_path, f'<path d="{d_curves}"/>'))
    assert curves.params["fit"]["pieces"] == {"lines": 4, "arcs": 0, "curves": 0}
    assert curves.length == pytest.approx(lines.length, rel=1e-12)
    s = np.linspace(0.0, lines.length, 400)
    np.testing.assert_allclose(curves.point(s), lines.point(s), atol=1e-12)
    assert curves.params["fit"]["retracted_handles_moved"] == 0


def test_a_cubic_with_a_retracted_end_handle_is_read_within_the_fit_tolerance(tmp_path):
    """A cubic whose end handle lies on its end point has a zero tangent and unbounded
    curvature there (κ ~ 1/√s); it was refused. The handle is now moved 1 µm off the end
    point along the limit tangent (P3 − P1), which moves the curve by at most 4/9 µm: every
    point of the drawn Bézier lies within that plus the fit tolerance of the locus, both ends
    are the drawn ends within it, the end heading is the limit tangent's, and the report counts it."""
    f = svg(tmp_path, '<path d="M 0,0 C 10,10 20,0 20,0" fill="none"/>')
    loc = cad_locus(f)
    fit = loc.params["fit"]
    assert fit["retracted_handles_moved"] == 1
    c = np.array([[0, 0], [10, -10], [20, 0], [20, 0]], dtype=float) * 1e-3   # m, y up
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    drawn = ((1 - t) ** 3 * c[0] + 3 * t * (1 - t) ** 2 * c[1] + 3 * t ** 2 * (1 - t) * c[2]
             + t ** 3 * c[3])
    assert float(loc.distance(drawn).max()) <= 4 / 9 * 1e-6 + FitSettings().tol
    np.testing.assert_allclose(loc.end_point, c[3], atol=FitSettings().tol)
    lim = c[3] - c[1]
    assert loc.primitives[-1].end_heading == pytest.approx(math.atan2(lim[1], lim[0]), abs=1e-3)
    from planners.locus_fit import fit_summary
    assert any("1 handle(s) or control point(s) lay on their end point" in ln
               and "by at most 0.444 µm" in ln for ln in fit_summary(loc.params))


def test_a_straight_bezier_that_runs_back_along_itself_is_refused_naming_it(tmp_path):
    """Control points on one line but beyond the end: the curve goes past its end and comes
    back; it was refused as a curvature of "0 1/m (a radius of 1e+300 m)"; now it says what it
    is and where."""
    f = svg(tmp_path, '<path d="M 0,0 C 20,0 -10,0 10,0" fill="none"/>')
    with pytest.raises(FileFormatError, match=r"Path #\d+ segment 1: a straight Bézier from "
                       r"\(0, -?0\) to \(0\.01, -?0\) m runs back along itself"):
        cad_locus(f)


def test_a_closed_drawing_whose_fit_ends_nanometres_off_its_start_does_not_touch_itself(tmp_path):
    """A square with one side a cubic: the fitted contour ends 8 nm off its start, and it was
    reported as touching itself there ("s = 0.00 and 85.75 mm"). Its ends meet within a touch,
    so it is closed and meets itself nowhere."""
    f = svg(tmp_path, '<path d="M 10,10 L 30,10 C 40,10 40,30 30,30 L 10,30 Z"/>')
    loc = cad_locus(f)
    assert loc.params["fit"]["closed"]
    assert loc.params["fit"]["self_intersections"] == []
    assert loc.params["fit"]["self_intersection_counts"] == {"crossing": 0, "touch": 0}


def test_a_rational_spline_quarter_circle_has_the_circles_curvature_everywhere(tmp_path):
    """A DXF SPLINE with weights (1, √2/2, 1) is an exact quarter circle of 10 mm. Its
    derivatives were taken by central differences clipped at the ends: the tangent was halved
    and the curvature lost there (10 and 2.6 1/m at the ends instead of 100), the interior
    noisy, and the fit ran out of pieces. From the homogeneous B-spline they are exact."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_rational_spline([(10, 0), (10, 10), (0, 10)],
                                         [1, math.sqrt(2) / 2, 1], degree=2)
    f = tmp_path / "q.dxf"
    doc.saveas(f)
    loc = cad_locus(f)
    assert loc.length == pytest.approx(math.pi * 0.005, rel=1e-9)
    s = np.linspace(0.0, loc.length, 101)
    np.testing.assert_allclose(loc.curvature(s), 100.0, rtol=1e-6)
    np.testing.assert_allclose(loc.end_point, [-0.01, 0.01], atol=1e-9)
    assert loc.params["fit"]["fit_tol_met"]


def _slot(tmp_path, angle_deg: float, decimals: int, name: str):
    """A 14 × 6 mm slot (two lines, two tangent half circles of 3 mm) turned by ``angle_deg``,
    its coordinates rounded to ``decimals`` places of a millimetre, as drawings are saved."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))

    def R(x: float, y: float) -> tuple[float, float]:
        return round(c * x - s * y, decimals), round(s * x + c * y, decimals)

    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    m = doc.modelspace()
    m.add_line(R(0, -3), R(8, -3))
    m.add_line(R(8, 3), R(0, 3))
    m.add_arc(R(8, 0), 3, angle_deg - 90, angle_deg + 90)
    m.add_arc(R(0, 0), 3, angle_deg + 90, angle_deg + 270)
    f = tmp_path / name
    doc.saveas(f)
    return f


@pytest.mark.parametrize("angle", [17.0, 43.0, 71.0])
def test_a_drawing_saved_with_rounded_coordinates_keeps_its_curvature(tmp_path, angle):
    """Rounded to 0.001 mm, the slot's pieces meet up to 0.7 µm apart and up to 10⁻⁴ rad
    askew. Each junction became a 'corner' whose rounding was as short as r·tan(φ/2), tens of
    nm, bridging the gap with curvatures of 10⁶–10⁸ 1/m (the plan 40 % slower). The arcs now
    take at least 2√(g·r) each side: the curvature stays within 1.5 × the drawn 1/(3 mm)
    and the exact gantry optimum's time within 1 % of the unrounded drawing's."""
    from planners.gantry_optimal import plan_optimal
    from twinrig.rigs.gantry import make_rig

    exact = cad_locus(_slot(tmp_path, angle, 12, "exact.dxf"))
    rounded = cad_locus(_slot(tmp_path, angle, 3, "rounded.dxf"))
    assert rounded.length == pytest.approx(exact.length, rel=1e-4)
    assert rounded.curvature_bound() <= 1.5 / 0.003
    rig = make_rig(a_max=1.0)
    t_exact = plan_optimal(rig, exact).t[-1]
    assert plan_optimal(rig, rounded).t[-1] <= t_exact * 1.01
    # the bridges are no corners where the pieces were drawn tangent: none turns by 0.01°
    assert all(abs(c["turn_deg"]) < 0.01 for c in rounded.params["fit"]["corners"])


def test_a_tiny_gap_at_a_tiny_kink_is_bridged_gently(tmp_path):
    """A line ending 0.1 µm off a tangent 10 mm arc's start (tilted by 10⁻⁵ rad): read with
    a 31 nm rounding, curvature 3·10⁷ 1/m. Now within 1.5 × the arc's 100 1/m, and the locus
    ends where the drawing does (the gap bridged, not carried on)."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    m = doc.modelspace()
    m.add_line((0, 0), (10, 1e-4))
    m.add_arc((10, 10), 10, 270, 360)
    f = tmp_path / "kink.dxf"
    doc.saveas(f)
    loc = cad_locus(f)
    assert loc.curvature_bound() <= 150.0
    np.testing.assert_allclose(loc.end_point, [0.020, 0.010], atol=2e-9)


def _dxf(tmp_path, build, name: str = "d.dxf", insunits: int = 4):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = insunits
    build(doc, doc.modelspace())
    f = tmp_path / name
    doc.saveas(f)
    return f, doc


def _ezdxf_points(doc, t0: float | None = None, t1: float | None = None, n: int = 20001):
    """The SPLINE's own points by ezdxf, mm, over [t0, t1] (default its valid domain)."""
    bs = doc.modelspace().query("SPLINE")[0].construction_tool()
    k = list(bs.knots())
    lo = k[bs.degree] if t0 is None else t0
    hi = k[len(bs.control_points)] if t1 is None else t1
    return np.array([[v[0], v[1]] for v in bs.points(np.linspace(lo, hi, n))])


def test_a_closed_periodic_spline_is_read_closed_on_its_own_domain(tmp_path):
    """A closed spline (flags 3, unclamped knots 0 … 14) was read from t = 0 as an open curve
    from a control point, 118 mm long instead of 56.7 mm. Its domain is [t_p, t_n]: closed, and
    on the curve ezdxf evaluates there."""
    cp = [(10 * math.cos(a), 10 * math.sin(a), 0) for a in np.linspace(0, 2 * math.pi, 8,
                                                                          endpoint=False)]
    f, doc = _dxf(tmp_path, lambda d, m: m.add_spline().set_closed(cp, degree=3))
    loc = cad_locus(f)
    dense = _ezdxf_points(doc) * 1e-3
    assert loc.params["fit"]["closed"]
    assert loc.length == pytest.approx(np.sum(np.hypot(*np.diff(dense, axis=0).T)), rel=1e-6)
    assert loc.distance(dense - dense[0]).max() < 2e-6


def test_spline_degree_one_and_c0_knots_are_lines_and_corners(tmp_path):
    """A degree-1 spline crashed inside ezdxf (IndexError); it is the polyline of its control
    points. A degree-2 spline with a double inner knot has a real corner there (90° at
    (10, 10) mm); it was refused as a 'near-cusp' at another place. It is split there and the
    corner rounded like any other junction."""
    pts = [(0, 0), (10, 0), (10, 10), (20, 10)]
    f, _ = _dxf(tmp_path, lambda d, m: m.add_open_spline(pts, degree=1), "d1.dxf")
    g, _ = _dxf(tmp_path, lambda d, m: m.add_lwpolyline(pts), "lw.dxf")
    a, b = cad_locus(f), cad_locus(g)
    assert a.params["fit"]["pieces"]["lines"] == 3
    assert a.length == pytest.approx(b.length, rel=1e-12)
    s = np.linspace(0.0, b.length, 500)
    np.testing.assert_allclose(a.point(s), b.point(s), atol=1e-12)
    knots = [0, 0, 0, 1, 1, 2, 2, 2]
    h, doc = _dxf(tmp_path, lambda d, m: m.add_open_spline(
        [(0, 0), (10, 0), (10, 10), (20, 10), (30, 0)], degree=2, knots=knots), "c0.dxf")
    loc = cad_locus(h)
    corners = loc.params["fit"]["corners"]
    assert len(corners) == 1 and abs(corners[0]["turn_deg"]) == pytest.approx(90.0, abs=1e-6)
    assert corners[0]["point_m"] == pytest.approx([0.010, 0.010], abs=1e-9)
    # away from the rounding the locus is the spline
    far = _ezdxf_points(doc) * 1e-3
    far = far[np.hypot(*(far - [0.010, 0.010]).T) > 0.008]
    assert loc.distance(far).max() < 2e-6


def test_a_spline_whose_end_control_points_coincide_is_read(tmp_path):
    """A clamped spline whose first two control points coincide has a zero tangent at its
    start (refused before); the second is moved 0.44 µm towards the third, the report counts
    it, and the locus stays within that plus the fit tolerance of ezdxf's curve."""
    f, doc = _dxf(tmp_path, lambda d, m: m.add_open_spline(
        [(0, 0), (0, 0), (10, 10), (20, 0), (30, 5)], degree=3))
    loc = cad_locus(f)
    assert loc.params["fit"]["retracted_handles_moved"] == 1
    dense = _ezdxf_points(doc, n=4001) * 1e-3
    assert loc.distance(dense).max() <= 4 / 9 * 1e-6 + FitSettings().tol


@pytest.mark.parametrize("what, build", [
    ("LINE", lambda d, m: m.add_line((0, 0, 0), (10, 0, 10))),
    ("LINE", lambda d, m: m.add_line((0, 0, 0), (0, 0, 10))),     # once dropped unreported
    ("SPLINE", lambda d, m: m.add_open_spline([(0, 0, 0), (10, 10, 10), (20, -10, 20),
                                               (30, 0, 30)], degree=3)),
    ("ELLIPSE", lambda d, m: m.add_ellipse((0, 0, 0), (20, 0, 0), 0.5, 0, math.pi,
                                           dxfattribs={"extrusion": (0, -0.6, 0.8)})),
])
def test_entities_out_of_the_xy_plane_are_refused(tmp_path, what, build):
    """A 3-D line was read as its projection (10 mm for 14.1), a vertical one vanished, a
    tilted ellipse was read flat with the wrong minor axis: refused, naming the entity."""
    f, _ = _dxf(tmp_path, build)
    with pytest.raises(FileFormatError, match=rf"{what} #0 .* is not in the XY plane"):
        cad_locus(f)


def test_hidden_layers_zero_circles_bad_numbers_and_unit_codes(tmp_path):
    """A construction line on a layer switched off was chained into the contour (an extra
    40 mm leg): it is left out and counted, unless --layer names its layer. A circle of zero
    radius crashed (ZeroDivisionError): counted as not read. A LINE with a NaN coordinate was
    dropped unreported: refused naming it. $INSUNITS 13 (µm) was 'no usable units'."""
    def build(d, m):
        d.layers.add("constr")
        m.add_line((0, 0), (20, 0), dxfattribs={"layer": "cut"})
        m.add_line((20, 0), (20, 20), dxfattribs={"layer": "cut"})
        m.add_line((20, 20), (60, 20), dxfattribs={"layer": "constr"})
        m.add_circle((5, 5), 0.0, dxfattribs={"layer": "cut"})
        lay = d.layers.get("constr")
        lay.off()
        lay.freeze()
    f, _ = _dxf(tmp_path, build)
    loc = cad_locus(f)
    assert loc.length < 0.040           # the two visible legs, rounded: no 40 mm leg
    assert loc.params["source"]["not_read"] == {"CIRCLE of zero radius": 1,
                                                "pieces on layers that are off or frozen": 1}
    assert cad_locus(f, layer="constr").length == pytest.approx(0.040, rel=1e-12)
    g, _ = _dxf(tmp_path, lambda d, m: (m.add_line((0, 0), (10, 0)),
                                        m.add_line((10, 0), (float("nan"), 0))), "nan.dxf")
    with pytest.raises(FileFormatError, match=r"LINE #1 .* not a finite number \(nan, 0"):
        cad_locus(g)
    h, _ = _dxf(tmp_path, lambda d, m: m.add_circle((0, 0), 10_000), "um.dxf", insunits=13)
    assert cad_locus(h).length == pytest.approx(2 * math.pi * 0.01, rel=1e-12)


def test_a_contour_broken_by_gaps_is_reported_as_gaps_not_just_as_contours(tmp_path):
    """A slot whose two junctions leave 0.04 mm gaps chains into two open contours; the
    refusal listed them as a choice and said nothing of the gaps until one was chosen. It
    now names the gaps in the same message."""
    def build(d, m):
        m.add_line((0, -10), (30, -10))
        m.add_arc((30, 0), 10, -90, 90)
        m.add_line((30, 10), (0, 10))
        m.add_arc((0, 0), 10, 90, 270)
        for e in m:      # open the two junctions at the right half circle's ends by 0.04 mm
            if e.dxftype() == "LINE":
                s, t = e.dxf.start, e.dxf.end
                e.dxf.start, e.dxf.end = ((s[0] - 0.04, s[1]) if s[0] > 15 else s,
                                          (t[0] - 0.04, t[1]) if t[0] > 15 else t)
    f, _ = _dxf(tmp_path, build)
    with pytest.raises(FileFormatError, match=r"(?s)holds 2 contours.*one contour broken by a "
                                              r"gap:\n  contour 0 has a gap of 0\.04 mm"):
        cad_locus(f)


def test_svg_shapes_that_are_not_drawn_are_not_read(tmp_path):
    """A hidden Inkscape layer (display:none), <defs> and clip paths were already left out;
    a shape with visibility hidden (attribute or style) was read as a second contour. It is
    left out and counted."""
    body = ('<defs><path id="p1" d="M 0,0 L 50,50"/></defs>'
            '<g style="display:none"><path d="M 10,10 L 90,10"/></g>'
            '<path d="M 10,50 L 40,50 L 40,80 Z"/>'
            '<path d="M 60,60 L 70,60" visibility="hidden"/>'
            '<path d="M 60,70 L 70,70" style="visibility:hidden"/>')
    loc = cad_locus(svg(tmp_path, body))
    assert loc.params["source"]["not_read"] == {"hidden shapes": 2}
    assert loc.params["fit"]["closed"]


def test_quadratic_splines_and_splines_with_too_few_points(tmp_path):
    """A quadratic spline's curvature jumps at every knot, which a clothoid spline cannot
    follow: every one with 4 or more control points was refused as a 'near-cusp'. It is read
    piece by piece between knots, tangent at each, open or closed, on ezdxf's curve. A spline
    with fewer control points than its order crashed inside ezdxf; it is refused naming it."""
    f, doc = _dxf(tmp_path, lambda d, m: m.add_open_spline([(0, 0), (10, 5), (20, 0), (30, 5)],
                                                           degree=2))
    loc = cad_locus(f)
    assert loc.params["fit"]["corners"] == []
    assert loc.distance(_ezdxf_points(doc, n=4001) * 1e-3).max() < 2e-6
    pts = [(10 * math.cos(a), 10 * math.sin(a), 0) for a in np.arange(8) * math.pi / 4]
    g, doc = _dxf(tmp_path, lambda d, m: m.add_spline().set_closed(pts, degree=2), "c.dxf")
    loc = cad_locus(g)
    dense = _ezdxf_points(doc, n=4001) * 1e-3
    assert loc.params["fit"]["closed"] and loc.params["fit"]["corners"] == []
    assert loc.distance(dense - dense[0]).max() < 2e-6
    h, _ = _dxf(tmp_path, lambda d, m: m.add_open_spline([(0, 0), (10, 5), (20, 0)], degree=3),
                "few.dxf")
    with pytest.raises(FileFormatError, match=r"SPLINE #0 .* is not a valid spline \(got 3 "
                                              r"control points"):
        cad_locus(h)


def test_a_gap_beside_a_short_piece_is_closed_by_a_shift_not_a_tight_bend(tmp_path):
    """A 15 µm piece, then a 9 µm sideways gap to a collinear line: the bridge wanted 2√(g·r)
    = 0.42 mm each side and got 7.5 µm, a bend of 1.2·10⁵ 1/m without a word. Where the
    neighbours cannot give the bridge, the rest is shifted by the gap instead: straight."""
    f, _ = _dxf(tmp_path, lambda d, m: (m.add_line((0, 0), (10, 0)),
                                        m.add_line((10, 0), (10.015, 0)),
                                        m.add_line((10.015, 0.009), (20, 0.009))))
    loc = cad_locus(f)
    assert loc.curvature_bound() == 0.0
    assert loc.length == pytest.approx(0.020, rel=1e-9)


def test_non_numbers_anywhere_in_a_dxf_entity_are_refused(tmp_path):
    """A NaN arc angle, bulge or circle radius (or ellipse ratio, which ezdxf will not write)
    made the piece's length NaN, and it was dropped without a word (the radius counted as
    'zero'); each is refused, naming the entity and the value."""
    cases = [("end angle", lambda m: m.add_arc((0, 0), 5, 0, float("nan"))),
             ("bulge at vertex 0", lambda m: m.add_lwpolyline([(0, 0, 0, 0, float("nan")),
                                                               (10, 0)], format="xyseb")),
             ("radius", lambda m: m.add_circle((0, 0), float("nan")))]
    for i, (what, add) in enumerate(cases):
        f, _ = _dxf(tmp_path, lambda d, m, add=add: (add(m), m.add_line((30, 0), (40, 0))),
                    f"n{i}.dxf")
        with pytest.raises(FileFormatError, match=rf"#0 .* has an? {what} that is not a finite"):
            cad_locus(f)


def test_a_bezier_out_and_back_to_its_start_is_refused_as_reversing(tmp_path):
    """``C 0,0 20,20 0,0``: straight out and back, its chord zero, so the straightness check
    was skipped and the message spoke of a curvature of '0 1/m (a radius of 1e+300 m)'."""
    for d in ("M 0,0 C 0,0 20,20 0,0", "M 0,0 C 10,10 20,20 0,0"):
        with pytest.raises(FileFormatError, match="runs back along itself"):
            cad_locus(svg(tmp_path, f'<path d="{d}" fill="none"/>'))


def test_one_gap_between_two_contours_is_named_once(tmp_path):
    f, _ = _dxf(tmp_path, lambda d, m: (m.add_line((0, 0), (10, 0)),
                                        m.add_line((10.05, 0), (20, 5))))
    with pytest.raises(FileFormatError) as e:
        cad_locus(f)
    assert str(e.value).count("has a gap of 0.05 mm") == 1


# ------------------------------------------------------------- property: drawn curves as read
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

CAD_PROPERTY = settings(max_examples=25, deadline=None, derandomize=True,
                        suppress_health_check=[HealthCheck.too_slow])
_coord = st.integers(0, 30).map(float)        # whole millimetres: coincident points happen


def _max_curvature(d1: np.ndarray, d2: np.ndarray) -> float:
    sp = np.hypot(d1[:, 0], d1[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp ** 3
    return float(np.nanmax(np.where(sp > 0, k, np.inf)))


@CAD_PROPERTY
@given(pts=st.lists(st.tuples(_coord, _coord), min_size=4, max_size=4))
def test_any_drawn_cubic_is_read_within_the_tolerance_or_refused_for_a_reason(tmp_path_factory,
                                                                              pts):
    """A random cubic Bézier (whole-mm control points, so handles on end points, straight
    and reversing ones occur): either every point of the drawn curve lies within the fit
    tolerance (plus the 0.44 µm of a moved handle) of the locus, or the refusal is a clear
    one and the curve, sampled independently, really has a cusp, a reversal or a curvature
    beyond what the clothoid spline resolves."""
    c = np.array(pts) * np.array([1e-3, -1e-3])          # m, y up (the SVG's y is down)
    tmp = tmp_path_factory.mktemp("cubic")
    d = "M {} {} C {} {} {} {} {} {}".format(*np.ravel(pts))
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    drawn = ((1 - t) ** 3 * c[0] + 3 * t * (1 - t) ** 2 * c[1] + 3 * t ** 2 * (1 - t) * c[2]
             + t ** 3 * c[3])
    d1 = 3 * ((1 - t) ** 2 * (c[1] - c[0]) + 2 * t * (1 - t) * (c[2] - c[1]) + t ** 2 * (c[3] - c[2]))
    d2 = 6 * ((1 - t) * (c[2] - 2 * c[1] + c[0]) + t * (c[3] - 2 * c[2] + c[1]))
    try:
        loc = cad_locus(svg(tmp, f'<path d="{d}" fill="none"/>'))
    except FileFormatError as e:
        msg = str(e)
        assert re.search(r"runs back along itself|zero tangent|turns too sharply|shorter than "
                         r"the gap tolerance", msg), msg
        chord = np.hypot(*(c[3] - c[0]))
        assert (_max_curvature(d1[1:-1], d2[1:-1]) > 1e3 or chord < 1e-5
                or "runs back" in msg), msg
        return
    assert loc.distance(drawn - drawn[0]).max() <= FitSettings().tol + 4 / 9 * 1e-6 + 1e-9


@CAD_PROPERTY
@given(degree=st.integers(2, 4), data=st.data())
def test_any_dxf_spline_is_read_on_ezdxfs_curve(tmp_path_factory, degree, data):
    """A random spline (rational or not, clamped or closed): read on the curve ezdxf itself
    evaluates (an independent implementation), within the fit tolerance, or refused for a
    stated reason."""
    n = data.draw(st.integers(degree + 1, degree + 5))
    cps = data.draw(st.lists(st.tuples(_coord, _coord), min_size=n, max_size=n, unique=True))
    kind = data.draw(st.sampled_from(["open", "rational", "closed"]))
    tmp = tmp_path_factory.mktemp("spline")

    def build(d, m):
        if kind == "open":
            m.add_open_spline(cps, degree=degree)
        elif kind == "rational":
            m.add_rational_spline(cps, data.draw(st.lists(st.floats(0.3, 3.0), min_size=n,
                                                          max_size=n)), degree=degree)
        else:
            m.add_spline().set_closed([(x, y, 0) for x, y in cps], degree=degree)
    f, doc = _dxf(tmp, build)
    try:
        loc = cad_locus(f)
    except FileFormatError as e:
        assert re.search(r"turns too sharply|zero tangent|reverses|shorter than the gap", str(e)), e
        return
    dense = _ezdxf_points(doc, n=3001) * 1e-3
    assert loc.distance(dense - dense[0]).max() <= FitSettings().tol + 4 / 9 * 1e-6 + 1e-9


def test_pieces_at_different_heights_are_not_one_contour(tmp_path):
    """Two lines meeting in plan view but 5 mm apart in z were chained into one contour; a
    contour drawn wholly at z = 5 mm (a line, an arc, a polyline with that elevation) is
    read as before."""
    f, _ = _dxf(tmp_path, lambda d, m: (m.add_line((0, 0, 0), (10, 0, 0)),
                                        m.add_line((10, 0, 5), (10, 10, 5))))
    with pytest.raises(FileFormatError, match=r"lie at different heights: LINE #0 .* z = 0 mm, "
                                              r"LINE #1 .* z = 5 mm"):
        cad_locus(f)
    g, _ = _dxf(tmp_path, lambda d, m: (m.add_line((0, 0, 5), (10, 0, 5)),
                                        m.add_arc((10, 5, 5), 5, -90, 90),
                                        m.add_lwpolyline([(10, 10), (0, 10)],
                                                         dxfattribs={"elevation": 5})), "z5.dxf")
    assert cad_locus(g).length == pytest.approx(0.020 + math.pi * 0.005, rel=1e-9)
