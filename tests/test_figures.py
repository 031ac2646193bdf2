"""``twinrig report`` and ``regress --report`` (twinrig.figures): the pictures read back (size,
not blank), their axes (labels with units, limit lines at the limits, plotted data equal to
the run's CSV columns), the HTML page (parses, embeds each figure once, metrics with units),
and the errors for folders that are not plans or runs."""

from __future__ import annotations

import base64
import sys
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from planners.plan import Plan
from sim.run import Run
from twinrig import rigs
from twinrig.cli import main
from twinrig.figures import arms as arms_fig
from twinrig.figures import belt as belt_fig
from twinrig.figures import gantry as gantry_fig
from twinrig.figures import build
from twinrig.figures.common import DPI, MAX_POINTS, MM, RigFigure, near_limits, thin_index
from twinrig.figures.source import open_source, with_plan_folder
from twinrig.figures.units import metric_unit
from twinrig.pipeline import measure, play

# ------------------------------------------------------------------------------ fixtures
def _folders(tmp: Path, name: str, plan: Plan, settle: float) -> tuple[Path, Path]:
    mod = rigs.load(plan.rig)
    run = measure(mod, plan, play(mod, plan, settle=settle))
    pdir, rdir = tmp / name / "plan_here", tmp / name / "run_here"
    plan.save(pdir)
    with_plan_folder(run, pdir).save(rdir)
    return pdir, rdir


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    """A plan folder and the run folder that played it, per rig (short motions)."""
    from planners.belt import BeltMoveSpec
    from twinrig.rigs.belt import plan_spec
    from twinrig.rigs.coop import make_locus
    from twinrig.rigs.gantry import make_plan, make_rig
    from twinrig.tables.table_3_2 import two_stage_plan

    tmp = tmp_path_factory.mktemp("figures")
    return {
        "belt": _folders(tmp, "belt", plan_spec(BeltMoveSpec(q_to=0.5)), 0.25),
        "gantry": _folders(tmp, "gantry", make_plan(make_locus("s"), "optimal", make_rig(1.0)),
                           0.2),
        "arms": _folders(tmp, "arms", two_stage_plan(1.0).plan, 0.2),
    }


def _csv(run_dir: Path) -> dict[str, np.ndarray]:
    header = (run_dir / "run.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(run_dir / "run.csv", delimiter=",", skiprows=1)
    return {h: data[:, i] for i, h in enumerate(header)}


def _line(ax, label: str):
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(lines) == 1, f"{label!r} in {[ln.get_label() for ln in ax.get_lines()]}"
    return lines[0]


def _limits(ax) -> list[float]:
    return sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln.get_gid() == "limit")


def _is_samples_of(line, t: np.ndarray, y: np.ndarray, scale: float = 1.0) -> None:
    """Every plotted point of ``line`` is a sample (t_k, scale·y_k) of the column, and the
    column's extremes are among them."""
    xd, yd = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
    k = np.searchsorted(t, xd)
    assert np.array_equal(t[k], xd)
    np.testing.assert_allclose(yd, scale * y[k], rtol=1e-12, atol=1e-15)
    assert np.isclose(yd.max(), scale * y.max()) and np.isclose(yd.min(), scale * y.min())


def _by_name(figs: list[RigFigure]) -> dict[str, RigFigure]:
    return {f.name: f for f in figs}


# ------------------------------------------------------------------------------ pictures
class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.imgs: list[dict[str, str]] = []
        self.cells: list[str] = []
        self._in_td = False

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.imgs.append({k: v or "" for k, v in attrs})
        self._in_td = tag == "td"

    def handle_data(self, data):
        if self._in_td:
            self.cells.append(data)


def test_belt_run_report_pictures_and_page(folders, capsys):
    _, rdir = folders["belt"]
    assert main(["report", str(rdir)]) == 0
    out = rdir / "report"
    pngs = sorted(out.glob("*.png"))
    assert [p.stem for p in pngs] == sorted(["belt_command", "belt_velocity",
                                             "belt_acceleration", "belt_position"])
    src = open_source(rdir)
    assert src.plan is not None and src.kind == "run"       # found from metrics.json
    rows = {"belt_command": 3, "belt_velocity": 3, "belt_acceleration": 2, "belt_position": 4}
    # (the acceleration's two panels are 3 in high, the others 2.4–2.6 in)
    for p in pngs:
        img = mpimg.imread(p)
        assert img.shape[1] == round(11.0 * DPI)             # the belt's figures are 11 in wide
        assert img.shape[0] > rows[p.stem] * 2.0 * DPI        # and at least 2 in per panel
        ink = np.any(img[:, :, :3] < 0.95, axis=2).mean()   # background is white
        assert ink > 0.03, f"{p.name} is nearly blank ({ink:.3f})"
    page = _Page()
    html = (out / "report.html").read_text(encoding="utf-8")
    page.feed(html)
    assert sorted(i["data-name"] for i in page.imgs) == [p.stem for p in pngs]  # each once
    for i in page.imgs:
        head, data = i["src"].split(",", 1)
        assert head == "data:image/png;base64"
        assert base64.b64decode(data) == (out / f"{i['data-name']}.png").read_bytes()
    cells = page.cells
    k = cells.index("settling_time")
    assert cells[k + 2] == "s"                              # metric, value, unit
    assert cells[cells.index("peak_motor_torque") + 2] == "N·m"
    assert "http" not in html.replace("http://www.w3.org", "")  # nothing fetched
    assert "belt run report: 4 figures" in capsys.readouterr().out


def test_belt_figures_axes_limits_and_data(folders):
    pdir, rdir = folders["belt"]
    plan, run = Plan.load(pdir), Run.load(rdir)
    csv = _csv(rdir)
    figs = _by_name(belt_fig.figures(plan, run))
    v_max, a_max = plan.params["v_max"], plan.params["a_max"]
    ax = figs["belt_velocity"].figure.axes
    assert ax[0].get_ylabel() == "motor velocity (rad/s)" and ax[2].get_xlabel() == "t (s)"
    assert _limits(ax[0]) == [v_max]                         # a move in + only approaches +v_max
    _is_samples_of(_line(ax[0], "motor, measured"), csv["t"], csv["belt.motor.vel"])
    _is_samples_of(_line(ax[1], "load, measured"), csv["t"], csv["belt.load.vel"])
    ax = figs["belt_acceleration"].figure.axes
    assert (ax[1].get_title(), ax[1].get_ylabel()) == ("load acceleration", "acceleration (rad/s²)")
    assert _limits(ax[0]) == [-a_max, a_max]
    _is_samples_of(_line(ax[0], "motor, measured"), csv["t"], csv["belt.motor.acc"])
    ax = figs["belt_command"].figure.axes
    assert [a.get_ylabel() for a in ax] == ["position (rad)", "velocity (rad/s)",
                                            "acceleration (rad/s²)"]
    _is_samples_of(_line(ax[0], "command u (modified taught data)"), plan.t, plan["belt.motor"])
    ax = figs["belt_position"].figure.axes
    assert _limits(ax[2]) == pytest.approx([-0.1, 0.1])      # ±0.1 mrad settling band, in mrad
    target = plan["belt.reference"][-1]
    line = _line(ax[2], "load − target")
    k0 = np.searchsorted(csv["t"], plan.metrics["move_time"])
    _is_samples_of(line, csv["t"][k0:], csv["belt.load"][k0:] - target, scale=1e3)


def test_gantry_figures_axes_limits_and_data(folders):
    pdir, rdir = folders["gantry"]
    plan, run = Plan.load(pdir), Run.load(rdir)
    csv = _csv(rdir)
    figs = _by_name(gantry_fig.figures(plan, run))
    assert list(figs) == ["gantry_locus", "gantry_share", "gantry_axes", "gantry_errors"]
    rig = rigs.load("gantry").rig_of(plan)
    ax = figs["gantry_axes"].figure.axes                      # 4 rows × (pos, vel, acc)
    for r, j in enumerate(("A.x", "A.y", "B.x", "B.y")):
        acc = ax[3 * r + 2]
        assert acc.get_ylabel() == f"{j} acceleration (m/s²)"
        a = rig.robot(j[0]).a_max
        assert _limits(acc) == [-a, a]
        _is_samples_of(_line(acc, "measured"), csv["t"], csv[f"{j}.acc"])
        _is_samples_of(_line(ax[3 * r + 1], "measured"), csv["t"], csv[f"{j}.vel"])
        _is_samples_of(_line(ax[3 * r], "planned"), plan.t, plan[j])
    share = figs["gantry_share"].figure.axes[0]
    assert _limits(share) == pytest.approx([0.35, 0.65])      # the fairness band
    assert share.get_xlabel() == "arc length along the locus, s (mm)"
    locus = figs["gantry_locus"].figure.axes[0]
    assert (locus.get_xlabel(), locus.get_ylabel()) == ("X (mm)", "Y (mm)")
    ex = _line(locus, "executed P_A − P_B (measured)")
    step = max(1, int(np.ceil(run.n / MAX_POINTS)))            # plot_xy's every step-th point
    k = np.unique(np.concatenate([np.arange(0, run.n, step), [run.n - 1]]))
    np.testing.assert_allclose(ex.get_xdata(), csv["rel_x"][k] * MM)
    np.testing.assert_allclose(ex.get_ydata(), csv["rel_y"][k] * MM)
    # the S stays far from the travel: no travel drawn to shrink the paths to dots
    assert not any(p.get_gid() == "limit" for p in figs["gantry_locus"].figure.axes[1].patches)
    assert not near_limits(plan["A.x"], 0.0, 0.4)
    assert near_limits(np.array([0.30, 0.39]), 0.0, 0.4)
    err = figs["gantry_errors"].figure.axes
    assert err[0].get_ylabel() == "contour error (mm)"
    _is_samples_of(_line(err[1], "error in X (executed − objective)"), csv["t"], csv["err_x"], MM)


def test_arms_figures_limits_torques_and_errors(folders):
    pdir, rdir = folders["arms"]
    plan, run = Plan.load(pdir), Run.load(rdir)
    csv = _csv(rdir)
    figs = _by_name(arms_fig.figures(plan, run))
    assert list(figs) == ["arms_locus", "arms_joints", "arms_errors"]
    rig = rigs.load("arms").rig_of(plan)
    ax = figs["arms_joints"].figure.axes                       # 4 rows × 4 joints
    for c, j in enumerate(("A.alpha", "A.beta", "B.alpha", "B.beta")):
        arm = rig.arm(j[0])
        acc, torque = ax[8 + c], ax[12 + c]
        assert acc.get_ylabel() == f"{j} acceleration (rad/s²)"
        assert _limits(acc) == [-arm.a_max, arm.a_max]
        fl = arm.force_limit[0 if j.endswith("alpha") else 1]
        assert torque.get_ylabel() == f"{j} torque (N·m)"
        assert _limits(torque) == pytest.approx([-fl, fl])
        _is_samples_of(_line(torque, "actuator torque"), csv["t"], csv[f"{j}.force"])
        _is_samples_of(_line(ax[4 + c], "measured"), csv["t"], csv[f"{j}.vel"])
    err = figs["arms_errors"].figure.axes
    line = _line(err[0], "contour error (distance to the locus)")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(csv["rel_x.ref"]),
                                                  np.diff(csv["rel_y.ref"])))])
    k = thin_index(csv["contour_error"])
    np.testing.assert_allclose(line.get_xdata(), s[k] * MM)
    np.testing.assert_allclose(line.get_ydata(), csv["contour_error"][k] * MM)
    assert err[0].get_xlabel().endswith("(mm)")


def test_plan_folder_report(folders, tmp_path):
    pdir, _ = folders["gantry"]
    out = tmp_path / "rep"
    assert main(["report", str(pdir), "--out", str(out)]) == 0
    names = sorted(p.stem for p in out.glob("*.png"))
    assert names == ["gantry_axes", "gantry_locus", "gantry_share"]   # no run: no errors figure
    html = (out / "report.html").read_text()
    assert html.count("<img ") == 3 and "Plan metrics" in html and "Run metrics" not in html
    assert plan_sha(pdir) in html                                       # provenance


def plan_sha(pdir: Path) -> str:
    import json

    return json.loads((pdir / "plan.json").read_text())["sha256"]


# ------------------------------------------------------------------------------ errors
@pytest.mark.parametrize("case", ["missing", "file", "empty", "regress_root"])
def test_wrong_folder_is_one_line_error(case, folders, tmp_path, capsys):
    import shutil

    pdir, _ = folders["belt"]
    target = {"missing": tmp_path / "nope", "file": pdir / "plan.csv", "empty": tmp_path,
              "regress_root": tmp_path / "regress_out"}[case]
    if case == "regress_root":                    # regress --out: <root>/<scenario>/plan/
        shutil.copytree(pdir, target / "belt.some.scenario" / "plan")
    assert main(["report", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("twinrig: error: report: ")
    assert "expected a plan folder (plan.csv + plan.json), a run folder" in err
    if case == "file":
        assert "give its folder" in err
    if case == "regress_root":
        assert "twinrig regress --report" in err


def test_out_checked_before_any_work_and_wrong_plan_refused(folders, tmp_path, capsys):
    _, rdir = folders["belt"]
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["report", str(rdir), "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "is not a folder" in err and "drawing" not in err
    gantry_plan, _ = folders["gantry"]
    assert main(["report", str(rdir), "--plan", str(gantry_plan), "--out",
                 str(tmp_path / "o")]) == 2
    assert "not the plan this run played" in capsys.readouterr().err


def test_run_written_into_its_plan_folder_is_a_run_with_that_plan(folders, tmp_path):
    import shutil

    pdir, rdir = folders["belt"]
    both = tmp_path / "both"
    shutil.copytree(pdir, both)
    for f in ("run.csv", "metrics.json"):
        shutil.copy(rdir / f, both / f)
    src = open_source(both)
    assert src.kind == "run" and src.plan is not None and src.plan_folder == both


def test_run_without_its_plan_is_drawn_without_limits(folders, tmp_path):
    import shutil

    _, rdir = folders["belt"]
    lone = tmp_path / "lone"
    shutil.copytree(rdir, lone, ignore=shutil.ignore_patterns("report"))
    import json

    # the plan folder its metrics.json names is gone, and no plan/ stands next to it
    doc = json.loads((lone / "metrics.json").read_text())
    doc["meta"]["plan_folder"] = str(tmp_path / "gone")
    (lone / "metrics.json").write_text(json.dumps(doc))
    src = open_source(lone)
    assert src.plan is None and any("no longer there" in n for n in src.notes)
    figs = _by_name(belt_fig.figures(None, src.run))
    assert _limits(figs["belt_velocity"].figure.axes[0]) == []


# ------------------------------------------------------------------------------ helpers
def test_thin_index_keeps_extremes_and_bounds_the_count():
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.normal(size=50_000))
    y[12_345] = 1e3                                          # a spike
    k = thin_index(y, 1000)
    assert k.size <= 1000 and np.all(np.diff(k) > 0) and k[0] == 0 and k[-1] == y.size - 1
    assert 12_345 in k and y.argmin() in k
    assert np.array_equal(thin_index(y[:500], 1000), np.arange(500))


def test_metric_units_from_names_and_declarations():
    assert metric_unit("belt", "final_error") == "rad"
    assert metric_unit("gantry", "final_error") == "m"
    assert metric_unit("gantry", "A.x.peak_acceleration") == "m/s²"
    assert metric_unit("arms", "A.beta.peak_acc_knot") == "rad/s²"
    assert metric_unit("arms", "peak_velocity.B.alpha") == "rad/s"
    assert metric_unit("arms", "model2.max_err_y") == "m"
    assert metric_unit("arms", "rigid_plate.max_angle_deg") == "deg"
    assert metric_unit("belt", "something_new") == ""            # never guessed
    assert metric_unit("belt", "something_new", {"something_new": "N·m"}) == "N·m"
    assert metric_unit("gantry", "fairness_min", {"fairness_min": "-"}) == "1"


# ------------------------------------------------------------------------------ regress
def test_regress_report_index_links_each_scenario(tmp_path):
    from twinrig.regress import regress

    out = tmp_path / "rr"
    import io

    rc = regress(["belt.short.*"], stream=io.StringIO(), report_dir=out)
    assert rc == 0
    index = (out / "index.html").read_text()
    for name in ("belt.short.comp", "belt.short.uncomp"):
        assert f'href="{name}/report.html"' in index
        page = (out / name / "report.html").read_text()
        assert page.count("<img ") == 4 and "golden" in page and ">ok<" in page
        assert sorted(p.name for p in (out / name).glob("*.png")) == [
            "belt_acceleration.png", "belt_command.png", "belt_position.png",
            "belt_velocity.png"]
    assert index.count(">ok<") == 2
    # the group's compensated-vs-uncompensated figure, embedded in the index
    assert index.count("<img ") == 1 and 'data-name="belt_short_compare"' in index
    assert (out / "groups" / "belt_short_compare.png").is_file()


def test_belt_group_figure_compensated_settles_uncompensated_does_not(folders):
    from planners.belt import BeltMoveSpec
    from twinrig.rigs.belt import plan_spec

    pdir, rdir = folders["belt"]
    comp = (Plan.load(pdir), Run.load(rdir))
    mod = rigs.load("belt")
    p_un = plan_spec(BeltMoveSpec(q_to=0.5, compensate=False))
    uncomp = (p_un, measure(mod, p_un, play(mod, p_un, settle=0.25)))
    assert belt_fig.group_figure("belt.x", {"comp": comp}) is None
    fig = belt_fig.group_figure("belt.x", {"comp": comp, "uncomp": uncomp})
    assert fig is not None and fig.name == "belt_x_compare"
    ax = fig.figure.axes[1]
    assert _limits(ax) == pytest.approx([-0.1, 0.1])
    c = np.asarray(_line(ax, "compensated").get_ydata())
    u = np.asarray(_line(ax, "uncompensated").get_ydata())
    # in mrad, from each move's end: the compensated load is inside the band 0.1 s after it,
    # the uncompensated one far outside at that time (the thesis's claim, Fig. 2.11)
    tc = np.asarray(_line(ax, "compensated").get_xdata())
    tu = np.asarray(_line(ax, "uncompensated").get_xdata())
    assert np.all(np.abs(c[tc > tc[0] + 0.12]) < 0.1)
    assert np.abs(u[np.searchsorted(tu, tu[0] + 0.12)]) > 1.0


def test_regress_report_folder_checked_before_any_scenario(tmp_path):
    from models.errors import ParameterError
    from twinrig.regress import regress

    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ParameterError, match="--report .* is not a folder"):
        regress(["belt.short.uncomp"], report_dir=f, progress=pytest.fail)


def test_plain_regress_and_help_do_not_load_the_figures(monkeypatch):
    """Without --report nothing of the report's drawing is imported (toppra, which the arms'
    planners use, imports matplotlib itself: the figures are what would cost)."""
    import io

    from twinrig.cli import build_parser
    from twinrig.regress import regress

    drawing = [m for m in sys.modules if m.startswith("twinrig.figures.")
               and m != "twinrig.figures.command"]
    for m in drawing:                       # as if never imported (restored afterwards)
        monkeypatch.delitem(sys.modules, m)
    build_parser(["--help"])
    assert regress(["belt.short.comp"], stream=io.StringIO()) == 0
    assert [m for m in sys.modules if m.startswith("twinrig.figures.")] == [
        "twinrig.figures.command"]


def test_a_rig_without_figures_of_its_own_gets_its_joints(tmp_path):
    """A registered rig that twinrig.figures does not know (tests/rigs/linear.py): each
    joint's command and measured position, the page with the run's metrics."""
    from tests.rigs import linear

    linear.register()
    try:
        plan = linear.plan_move(0.0, 0.3)
        mod = rigs.load("linear")
        run = measure(mod, plan, play(mod, plan, settle=0.2))
        plan.save(tmp_path / "plan")
        run.save(tmp_path / "run")
        assert main(["report", str(tmp_path / "run"), "--out", str(tmp_path / "rep")]) == 0
        assert [p.name for p in (tmp_path / "rep").glob("*.png")] == ["linear_joints.png"]
        src = open_source(tmp_path / "run")                   # its plan found in ../plan
        (fig,) = build.draw(src.plan, src.run)
        ax = fig.figure.axes[0]
        assert ax.get_ylabel() == f"{linear.JOINT} (m)"
        _is_samples_of(_line(ax, "measured"), run.t, run.position(linear.JOINT))
        html = (tmp_path / "rep" / "report.html").read_text()
        for k in run.metrics:
            assert f"<td>{k}</td>" in html
    finally:
        linear.unregister()


@pytest.mark.parametrize("rig", ["belt", "arms", "gantry"])
def test_a_joint_space_plan_draws_without_locus_or_reference(rig):
    """An approach move (hw.approach: commanded joints only, no reference, no locus) gets the
    figures that make sense for it, and no error."""
    from hw.approach import plan_approach
    from hw.rigs import rig_spec

    spec = rig_spec(rig)
    start = np.array([lim.lower + 0.3 * (lim.upper - lim.lower) for lim in spec.limits])
    plan = plan_approach(spec, start, start + 0.01, fraction=0.5)
    figs = build.draw(plan, None)
    assert figs and all(f.figure.axes for f in figs)
    names = [f.name for f in figs]
    assert not any(n.endswith(("_locus", "_share", "_errors")) for n in names)
