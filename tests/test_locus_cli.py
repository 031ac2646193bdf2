"""The --locus options of the cooperative rigs: files, units, the size check, plan.json."""

from __future__ import annotations

import argparse
import hashlib
import math

import numpy as np
import pytest

from models.errors import FileFormatError, ParameterError
from planners.plan import Plan
from twinrig.rigs import arms, gantry


def _args(mod, **kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    mod.add_plan_arguments(p)
    argv = []
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return p.parse_args(argv)


def _circle_csv(path, r: float, n: int = 200) -> None:
    th = np.linspace(0, 2 * np.pi, n + 1)
    path.write_text("x,y\n" + "\n".join(f"{r * math.cos(t):.17g},{r * math.sin(t):.17g}"
                                        for t in th))


def test_a_locus_in_millimetres_is_named_as_such(tmp_path):
    f = tmp_path / "circle_mm.csv"
    _circle_csv(f, 20.0)
    with pytest.raises(ParameterError, match=r"spans 40 × 40 m — larger than .*gantries.*"
                                             r"is it in millimetres\? use --units mm"):
        gantry.plan_from_args(_args(gantry, locus=f, planner="optimal"))
    plan = gantry.plan_from_args(_args(gantry, locus=f, planner="optimal", units="mm"))
    loc = plan.params["locus"]
    assert loc["length_m"] == pytest.approx(2 * math.pi * 0.02, rel=1e-6)
    assert loc["source"] == {"file": "circle_mm.csv", "units": "mm", "kind": "csv",
                             "sha256": hashlib.sha256(f.read_bytes()).hexdigest()}
    with pytest.raises(ParameterError, match="is it in millimetres"):
        arms.plan_from_args(_args(arms, locus=f, planner="single-optimal"))


def test_locus_w_says_what_is_expected(tmp_path):
    with pytest.raises(ParameterError, match=r"--locus must be s, v or a CSV \(header x,y\), "
                                             r"SVG or DXF file, got 'w'"):
        gantry.plan_from_args(_args(gantry, locus="w", planner="optimal"))
    with pytest.raises(FileFormatError, match=r"does not exist \(expected s, v or a CSV"):
        gantry.plan_from_args(_args(gantry, locus=tmp_path / "no.dxf", planner="optimal"))


def test_plan_folder_rebuilds_the_same_curve(tmp_path):
    f = tmp_path / "c.csv"
    _circle_csv(f, 0.02, 60)
    plan = gantry.plan_from_args(_args(gantry, locus=f, planner="optimal", corner_angle=20,
                                       fit_tol=2e-7))
    back = Plan.load(plan.save(tmp_path / "plan"))
    loc, ref = gantry.locus_of(back), gantry.locus_of(plan)
    assert loc.primitives == ref.primitives
    assert back.params["locus"]["corner_angle_deg"] == pytest.approx(20.0)
    assert back.params["locus"]["fit_tol_m"] == pytest.approx(2e-7)
    assert back.params["locus"]["fit"]["spline_deviation_m"] <= 2e-7
    # the plan's relative motion lies on the rebuilt curve at every sample
    rel = np.stack([back["rel_x"], back["rel_y"]], axis=1)
    assert loc.distance(rel).max() < 1e-9


def test_dxf_contour_through_the_cli(tmp_path):
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    m = doc.modelspace()
    m.add_circle((0, 0), 15, dxfattribs={"layer": "a"})
    m.add_circle((100, 0), 10, dxfattribs={"layer": "b"})
    f = tmp_path / "two.dxf"
    doc.saveas(f)
    with pytest.raises(FileFormatError, match="holds 2 contours"):
        gantry.plan_from_args(_args(gantry, locus=f, planner="optimal"))
    plan = gantry.plan_from_args(_args(gantry, locus=f, planner="optimal", layer="b"))
    assert plan.params["locus"]["length_m"] == pytest.approx(2 * math.pi * 0.01, rel=1e-12)
    assert plan.params["locus"]["source"]["layer"] == "b"


def test_recording_shows_the_given_points(tmp_path):
    from sim.recording import list_entities

    f = tmp_path / "c.csv"
    _circle_csv(f, 0.02, 40)
    plan = gantry.plan_from_args(_args(gantry, locus=f, planner="optimal"))
    path = tmp_path / "plan.rrd"
    gantry.record(plan, None, path)
    ents = set(list_entities(path))
    assert "/gantry/locus/given" in ents and "/gantry/locus/objective" in ents
    assert len(plan.params["locus"]["given_points_m"]) == 41


def test_a_locus_in_metres_read_as_millimetres_is_named_as_such(tmp_path):
    """The other way round: a 20 mm circle in metres read with --units mm was planned as a
    circle of 20 µm, without a word. A file's locus under 0.1 mm is refused, naming the likely
    unit; read in inches or centimetres, the same numbers give the circle in those units."""
    f = tmp_path / "circle_m.csv"
    _circle_csv(f, 0.01)
    for units, span in (("mm", r"0\.02 × 0\.02"), ("um", r"2e-05 × 2e-05")):
        with pytest.raises(ParameterError, match=rf"spans {span} mm \(read in {units}\) — "
                           r"smaller than 0\.1 mm.*is it in metres\? use --units m"):
            gantry.plan_from_args(_args(gantry, locus=f, planner="optimal", units=units))
    g = tmp_path / "circle.csv"
    _circle_csv(g, 1.0)
    for units, scale in (("cm", 0.01), ("in", 0.0254)):
        plan = gantry.plan_from_args(_args(gantry, locus=g, planner="optimal", units=units))
        assert plan.params["locus"]["length_m"] == pytest.approx(2 * math.pi * scale, rel=1e-6)


def test_the_unit_hint_names_the_unit_that_fits(tmp_path):
    """A 20 mm circle written in millimetres read in micrometres was told 'is it in metres?',
    which gives 20 m; the hint now names the first unit in which the numbers fit the rig."""
    f = tmp_path / "circle_mm.csv"
    _circle_csv(f, 10.0)
    with pytest.raises(ParameterError, match=r"read in um\) .* is it in millimetres\? use "
                                             r"--units mm"):
        gantry.plan_from_args(_args(gantry, locus=f, planner="optimal", units="um"))


def test_the_thesis_planners_step_cap_is_a_cli_option_named_when_it_is_reached(tmp_path):
    """The thesis gantry planner gives up after a cap of knot evaluations; the cap had no
    option, and the message named no setting to raise."""
    from models.errors import InfeasibleError

    f = tmp_path / "c.csv"
    _circle_csv(f, 0.02)
    with pytest.raises(InfeasibleError, match=r"within 50 knot evaluations \(--max-steps\)"):
        gantry.plan_from_args(_args(gantry, locus=f, planner="thesis", max_steps=50))
    plan = gantry.plan_from_args(_args(gantry, locus=f, planner="thesis", max_steps=200_000))
    assert plan.metrics["knots_evaluated"] <= 200_000
