"""Studies (``twinrig sweep``): the file's checks, the points, where they run, resuming.

The points are short belt moves with a short settle so the module stays fast; the physics is
the pipeline's own (plan → MuJoCo → belt metrics)."""

from __future__ import annotations

import re

import json
import math
import tomllib
from pathlib import Path

import pytest

from models.belt import BeltDriveParams, belt_mode
from models.errors import ParameterError, TwinrigError
from twinrig.cli import main
from twinrig.study.command import builtin_studies
from twinrig.study.folder import columns, read_table
from twinrig.study.run import run_study, tables_equal
from twinrig.study.spec import load_study, parse_study

SMALL = {
    "study": {"name": "small", "rig": "belt", "settle": 0.15,
              "metrics": ["residual_vibration", "final_error", "belt_mode_hz", "move_time"]},
    "plan": {"q_to": 0.05},
    "vary": [{"name": "plant.K_L", "relative": [-0.5, 0.5], "points": 2},
             {"name": "plant.J_L", "unit": "kg·m²", "range": [1.0e-5, 3.0e-5], "points": 2}],
}


def test_points_resolve_model_and_plant_separately(tmp_path: Path) -> None:
    st = parse_study(SMALL)
    assert st.n_points == 4
    res = run_study(st, tmp_path / "s", progress=False)
    assert res.complete and res.computed == 4
    nominal = BeltDriveParams()
    for r in res.rows.values():
        assert r["status"] == "ok"
        # the plant the point ran on, rebuilt by hand: K_L·(1 + f), J_L absolute
        plant = BeltDriveParams(K_L=nominal.K_L * (1 + r["plant.K_L"]), J_L=r["plant.J_L"])
        assert r["belt_mode_hz"] == pytest.approx(belt_mode(plant)[0], rel=1e-12)
        # the compensator kept the nominal model: the plan is the same at every point
        assert r["move_time"] == res.rows[0]["move_time"]
    assert [(r["plant.K_L"], r["plant.J_L"]) for r in res.rows.values()] == \
        [(-0.5, 1e-5), (-0.5, 3e-5), (0.5, 1e-5), (0.5, 3e-5)]  # the first axis slowest
    tab = read_table(tmp_path / "s")
    assert list(tab) == columns(st)
    assert tab["point"] == [0, 1, 2, 3]
    for name in ("study.json", "points.csv", "rows.jsonl"):
        assert (tmp_path / "s" / name).is_file()
    doc = json.loads((tmp_path / "s" / "study.json").read_text())
    assert doc["complete"] and doc["points"] == 4 and doc["versions"]["mujoco"]
    assert doc["sessions"][0]["computed"] == 4 and doc["wall_time"] > 0


def test_resume_computes_only_the_missing_points(tmp_path: Path) -> None:
    st = parse_study(SMALL)
    first = run_study(st, tmp_path / "r", progress=False, stop_after=3)
    assert not first.complete and first.computed == 3
    second = run_study(st, tmp_path / "r", progress=False)
    assert second.complete and second.computed == 1 and second.reused == 3
    # a truncated last line (killed while writing) is dropped and that point recomputed
    rows = (tmp_path / "r" / "rows.jsonl").read_text().splitlines()
    (tmp_path / "r" / "rows.jsonl").write_text("\n".join(rows[:3]) + "\n" + rows[3][:20])
    third = run_study(st, tmp_path / "r", progress=False)
    assert third.computed == 1 and third.complete
    assert tables_equal(second.rows, third.rows, columns(st))
    # another study refuses the folder
    other = parse_study({**SMALL, "plan": {"q_to": 0.06}})
    with pytest.raises(ParameterError, match="another study"):
        run_study(other, tmp_path / "r", progress=False)


def test_in_process_and_two_dask_workers_give_identical_tables(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    st = parse_study(SMALL)
    local = run_study(st, tmp_path / "a", progress=False)
    dask = run_study(st, tmp_path / "b", workers=2, progress=False)
    assert dask.executor.startswith("local dask cluster (2 workers)")
    assert dask.computed == 4
    assert tables_equal(local.rows, dask.rows, columns(st))
    assert read_table(tmp_path / "a") == read_table(tmp_path / "b")
    assert (tmp_path / "a" / "points.csv").read_text() == (tmp_path / "b" / "points.csv").read_text()


def test_infeasible_point_is_a_row_not_a_failed_study(tmp_path: Path) -> None:
    doc = {"study": {"name": "bad-ts", "rig": "belt", "settle": 0.05,
                     "metrics": ["residual_vibration"]},
           "plan": {"q_to": 0.05},
           "vary": [{"name": "plan.ts", "unit": "s", "values": [125e-6, 2e-3]}]}
    res = run_study(parse_study(doc), tmp_path / "i", progress=False)
    ok, bad = res.rows[0], res.rows[1]
    assert ok["status"] == "ok"
    assert "too coarse" in bad["status"] and math.isnan(bad["residual_vibration"])


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = """
[study]
rig = "belt"
[plan]
q_to = 0.1
"""


@pytest.mark.parametrize("text, key, rule", [
    ("[study]\nrig = 'lathe'\n[[vary]]\nname='plant.J_L'\n", "study.rig", "must be one of belt"),
    (BASE + "[[vary]]\nname = 'plant.J_X'\nunit='kg·m²'\nrange=[1,2]\npoints=2\n",
     "vary[0].name", "names no settable field 'J_X'"),
    (BASE + "[[vary]]\nname = 'plant.J_L'\nunit='kg'\nrange=[1e-5,2e-5]\npoints=2\n",
     "vary[0].unit", "must be 'kg·m²'"),
    (BASE + "[[vary]]\nname = 'plant.J_L'\nrange=[1e-5,2e-5]\npoints=2\n",
     "vary[0].unit", "is required with a range"),
    (BASE + "[[vary]]\nname = 'plant.J_L'\nunit='kg·m²'\nrange=[2e-5,1e-5]\npoints=2\n",
     "vary[0].range", "low < high"),
    (BASE + "[[vary]]\nname = 'plant.J_L'\nunit='kg·m²'\nrange=[-1e-5,1e-5]\npoints=2\n",
     "vary[0]", "J_L must be > 0 kg·m²"),
    (BASE + "[[vary]]\nname = 'plant.K_L'\nrelative=[-1.5,0.5]\npoints=3\n",
     "vary[0].relative", "must stay above -1"),
    (BASE + "[[vary]]\nname = 'plant.K_L'\nrelative=[-0.5,0.5]\n",
     "vary[0].points", "whole number >= 1"),
    (BASE + "[[vary]]\nname = 'plan.compensate'\nvalues=[true, 3]\n",
     "vary[0].values[1]", "true or false"),
    (BASE + "metrics = ['residual_vibraton']\n[[vary]]\nname='plan.compensate'\nvalues=[true]\n",
     "plan.metrics", "is not a settable field"),
    (BASE.replace("rig = \"belt\"", "rig = \"belt\"\nmetrics = ['residual_vibraton']")
     + "[[vary]]\nname='plan.compensate'\nvalues=[true]\n", "study.metrics",
     "not a belt metric"),
    (BASE + "[[vary]]\nname='rig.J_L'\nunit='kg·m²'\nvalues=[1e-5]\n[[vary]]\nname='plant.J_L'\n"
            "unit='kg·m²'\nvalues=[1e-5]\n", "vary", "rig.J_L already sets model and plant"),
    (BASE, "vary", "at least one [[vary]]"),
    (BASE.replace("rig = \"belt\"", "rig = \"belt\"\nsampling = 'random'")
     + "[[vary]]\nname='plant.K_L'\nrelative=[-0.5,0.5]\n", "study.points", "random sampling"),
    (BASE.replace("rig = \"belt\"", "rig = \"belt\"\nsetle = 1"), "study.setle", "is unknown"),
])
def test_bad_study_files_get_one_line_naming_the_key(tmp_path: Path, text: str, key: str,
                                                     rule: str) -> None:
    with pytest.raises(TwinrigError) as e:
        load_study(_write(tmp_path, text))
    msg = str(e.value)
    assert "\n" not in msg
    assert f"key {key!r}" in msg and rule in msg


def test_not_toml_is_a_file_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(_write(tmp_path, "[study\nrig=")), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twinrig: error: study file") and "not valid TOML" in err


def test_random_sampling_is_seeded_and_within_ranges() -> None:
    doc = {"study": {"rig": "belt", "sampling": "random", "points": 50, "seed": 7},
           "plan": {"q_to": 0.1},
           "vary": [{"name": "plant.J_L", "unit": "kg·m²", "range": [1e-5, 1e-3], "scale": "log"},
                    {"name": "plan.compensate", "values": [True, False]}]}
    a, b = parse_study(doc).points(), parse_study(doc).points()
    assert a == b
    assert all(1e-5 <= p["plant.J_L"] <= 1e-3 for p in a)
    assert {p["plan.compensate"] for p in a} == {True, False}
    other = parse_study({**doc, "study": {**doc["study"], "seed": 8}}).points()
    assert other != a


@pytest.mark.parametrize("name", sorted(builtin_studies()))
def test_builtin_studies_parse(name: str) -> None:
    path = builtin_studies()[name]
    st = load_study(path)
    assert st.n_points >= 2
    assert tomllib.loads(path.read_text())["study"]["rig"] == st.rig.name


def test_sweep_command_writes_table_figures_and_recording(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    text = """
[study]
name = "cli"
rig = "belt"
settle = 0.1
metrics = ["residual_vibration", "final_error"]
[plan]
q_to = 0.05
[[vary]]
name = "plan.compensate"
values = [true, false]
[[vary]]
name = "plant.D_L"
relative = [-0.5, 0.5]
points = 2
"""
    out = tmp_path / "o"
    assert main(["sweep", str(_write(tmp_path, text)), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "4 points computed (in-process)" in printed.out
    # plain progress lines when not on a terminal, the project's Progress format
    assert re.search(r"  sweep 100 %  4/4 points, [\d.]+ points/s, 0m00s left", printed.err)
    for name in ("residual_vibration.png", "final_error.png", "study.rrd", "points.parquet"):
        assert (out / name).stat().st_size > 0
    # started again: nothing to compute, the same table
    before = (out / "points.csv").read_text()
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(out)]) == 0
    assert "0 points computed" in capsys.readouterr().out
    assert (out / "points.csv").read_text() == before


def test_batched_rollout_gives_the_pipelines_rows(tmp_path: Path) -> None:
    """The points that share a plan, rolled out together, against each point alone through
    the pipeline: every metric from positions and velocities bit for bit; the motor torque
    (the servo law on the state instead of MuJoCo's own forward pass) to rounding."""
    doc = {**SMALL, "study": {**SMALL["study"],
                              "metrics": ["residual_vibration", "final_error", "overshoot",
                                          "settling_time", "velocity_spike", "peak_motor_torque"]}}
    st = parse_study(doc)
    a = run_study(st, tmp_path / "batched", progress=False)
    b = run_study(st, tmp_path / "alone", progress=False, batch=False)
    exact = [c for c in columns(st) if c != "peak_motor_torque"]
    assert tables_equal(a.rows, b.rows, exact)
    for i in a.rows:
        assert a.rows[i]["peak_motor_torque"] == pytest.approx(b.rows[i]["peak_motor_torque"],
                                                               rel=1e-12)
    assert json.loads((tmp_path / "batched" / "study.json").read_text())["sessions"][0]["batched"]
