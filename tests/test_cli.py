"""The ``twinrig`` command, called in-process through ``twinrig.cli.main``."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

import twinrig.regress
from planners.plan import Plan
from twinrig.cli import main

REAL_GOLDEN = twinrig.regress.GOLDEN_DIR


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def header(path):
    with open(path) as f:
        return next(csv.reader(f))


def test_plan_then_sim_writes_the_spec_folders(tmp_path, capsys):
    plan_dir, run_dir = tmp_path / "plan", tmp_path / "run"
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.1", "--out", str(plan_dir))
    assert rc == 0, err
    assert "belt plan by trapezoid+compensator" in out and str(plan_dir) in out
    assert header(plan_dir / "plan.csv") == ["t", "belt.motor", "belt.reference"]
    meta = json.loads((plan_dir / "plan.json").read_text())
    assert meta["rig"] == "belt" and meta["planner"] == "trapezoid+compensator"
    assert meta["params"]["q_to"] == 0.1 and meta["params"]["v_max"] == 24.0
    assert meta["params"]["rig"]["K_L"] == 51.3
    assert "duration" in meta and "metrics" in meta
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", str(plan_dir), "--out", str(run_dir),
                           "--settle", "0.05")
    assert rc == 0, err
    cols = header(run_dir / "run.csv")
    # docs/readings.md §3: t; each actuated joint's position and .ref; the belt's load and reference
    assert cols[:4] == ["t", "belt.motor", "belt.motor.ref", "belt.load"]
    assert "belt.reference" in cols
    assert (run_dir / "run.rrd").is_file()
    doc = json.loads((run_dir / "metrics.json").read_text())
    assert doc["rig"] == "belt"
    for k in ("settling_time", "final_error", "velocity_spike", "overshoot", "move_time"):
        assert k in doc["metrics"], k
    plan = Plan.load(plan_dir)
    data = np.loadtxt(run_dir / "run.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == plan.n + 400                     # 0.05 s at 125 µs
    np.testing.assert_array_equal(data[: plan.n, cols.index("belt.motor.ref")], plan["belt.motor"])
    assert abs(data[-1, cols.index("belt.load")] - 0.1) < 1e-6
    assert "Traceback" not in err


def test_sim_no_rerun(tmp_path, capsys):
    assert main(["plan", "belt", "--to", "0.05", "--no-compensation", "--out", str(tmp_path / "p")]) == 0
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", str(tmp_path / "p"), "--out",
                           str(tmp_path / "r"), "--settle", "0", "--no-rerun")
    assert rc == 0, err
    assert (tmp_path / "r" / "run.csv").is_file() and (tmp_path / "r" / "metrics.json").is_file()
    assert not (tmp_path / "r" / "run.rrd").exists()
    assert "recording" not in out


def test_plan_rerun_writes_plan_rrd(tmp_path, capsys):
    rc, out, _ = run_cli(capsys, "plan", "belt", "--to", "0.05", "--out", str(tmp_path / "p"),
                         "--rerun")
    assert rc == 0 and (tmp_path / "p" / "plan.rrd").is_file()


HELP_CASES = [
    ((), ["plan", "sim", "regress"]),
    (("plan",), ["belt"]),
    (("plan", "belt"), ["--to", "--from", "--vmax", "--amax", "--gamma", "--ts", "--profile",
                        "--no-compensation", "--torque-limit", "--out", "--rerun", "--K-L",
                        "--J-M", "rad/s"]),
    (("sim",), ["belt"]),
    (("sim", "belt"), ["--plan", "--out", "--settle", "--no-rerun", "--spawn"]),
    (("regress",), ["--only", "--update-golden", "--out"]),
]


@pytest.mark.parametrize("cmd, options", HELP_CASES,
                         ids=lambda x: " ".join(x) if isinstance(x, tuple) else None)
def test_help_of_every_subcommand(capsys, cmd, options):
    with pytest.raises(SystemExit) as e:
        main([*cmd, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in options:
        assert opt in out, f"{' '.join(cmd)} --help does not mention {opt}"


@pytest.mark.parametrize("extra, needles", [
    (["--amax", "-1"], ["a_max", "-1", "> 0", "rad/s²"]),
    (["--vmax", "nan"], ["v_max", "nan", "finite", "rad/s"]),
    (["--gamma", "5"], ["gamma", "5", "< 0", "rad/s"]),
    (["--ts", "0.01"], ["ts", "too coarse", "µs"]),
    (["--from", "0.1"], ["q_to", "q_from", "0.1", "differ"]),
    (["--K-L", "0"], ["K_L", "0", "> 0", "N·m/rad"]),
    (["--torque-limit", "1e-4"], ["torque", "N·m", "t = "]),
])
def test_bad_plan_inputs_exit_2_with_one_line(tmp_path, capsys, extra, needles):
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.1", "--out", str(tmp_path / "p"), *extra)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("twinrig: error: ")
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    assert "Traceback" not in err + out
    assert not (tmp_path / "p").exists()          # nothing written on a refused plan


def test_missing_plan_folder_exits_2(tmp_path, capsys):
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", str(tmp_path / "nope"), "--out",
                           str(tmp_path / "r"))
    assert rc == 2
    assert err.strip().splitlines() == [f"twinrig: error: plan folder '{tmp_path / 'nope'}' does not exist"]


def test_gantry_plan_given_to_sim_belt_exits_2(tmp_path, capsys):
    t = np.arange(5) * 0.002
    Plan("gantry", "test", t, {"A.x": t, "A.y": t, "B.x": t, "B.y": t},
         ("A.x", "A.y", "B.x", "B.y"), ts=0.002).save(tmp_path / "g")
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", str(tmp_path / "g"), "--out",
                           str(tmp_path / "r"))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "'gantry' plan, not 'belt'" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", "belt", "--out", "x"])            # --to missing
    assert e.value.code == 2
    assert "--to" in capsys.readouterr().err


def test_regress_prints_to_the_current_stdout(capsys, monkeypatch, tmp_path):
    # `twinrig regress` must write its table to sys.stdout as it is when called (so that
    # capsys, contextlib.redirect_stdout or an embedding program see it); a default argument
    # `stream=sys.stdout` freezes the stdout of import time instead.
    (tmp_path / "belt.json").write_text(json.dumps({"belt.step.comp": {"x": 1.0}}))
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", tmp_path)
    monkeypatch.setattr(twinrig.regress, "run_scenario",
                        lambda sc, out=None: ({"x": 1.0}, None, None))
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.comp")
    assert rc == 0
    assert "1 passed, 0 failed" in out, "regress output did not go to the current sys.stdout"


def test_regress_belt_step_passes(capsys):
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.*")
    assert rc == 0, out + err
    assert "2 passed, 0 failed" in out
    assert "FAIL" not in out


def test_doctored_golden_fails(tmp_path, capsys, monkeypatch):
    g = json.loads((REAL_GOLDEN / "belt.json").read_text())
    g["belt.step.comp"]["peak_motor_torque"] *= 1.5
    (tmp_path / "belt.json").write_text(json.dumps(g))
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", tmp_path)
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.*")
    assert rc == 1
    assert "FAIL" in out and "regressions: belt.step.comp" in out
    assert "1 passed, 1 failed" in out


def test_update_golden_writes_the_file(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", tmp_path / "golden")
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.uncomp", "--update-golden")
    assert rc == 0, out + err
    written = json.loads((tmp_path / "golden" / "belt.json").read_text())
    assert list(written) == ["belt.step.uncomp"]
    real = json.loads((REAL_GOLDEN / "belt.json").read_text())["belt.step.uncomp"]
    assert set(written["belt.step.uncomp"]) == set(real)
    for k, v in real.items():
        assert written["belt.step.uncomp"][k] == pytest.approx(v, rel=1e-6, abs=1e-12), k
    # the real golden file is untouched
    assert json.loads((REAL_GOLDEN / "belt.json").read_text())["belt.step.uncomp"] == real
    # and a second run against the new file passes
    rc, out, _ = run_cli(capsys, "regress", "--only", "belt.step.uncomp")
    assert rc == 0 and "1 passed, 0 failed" in out


def test_regress_unknown_pattern_exits_2(capsys):
    # 1 is the regression's own status: a selection that matches nothing is bad input
    rc, out, err = run_cli(capsys, "regress", "--only", "no.such.*")
    assert rc == 2 and out == ""
    assert err.startswith("twinrig: error: --only no.such.*: no scenario matches")
    assert "belt.2pi_fast.comp" in err          # what there is to choose from


def test_regress_out_writes_plan_run_and_recording(tmp_path, capsys, monkeypatch):
    golden = tmp_path / "golden"
    golden.mkdir()
    shutil.copy(REAL_GOLDEN / "belt.json", golden / "belt.json")
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", golden)
    rc, out, _ = run_cli(capsys, "regress", "--only", "belt.step.comp", "--out", str(tmp_path / "o"))
    assert rc == 0
    base = tmp_path / "o" / "belt.step.comp"
    for f in ("plan/plan.csv", "plan/plan.json", "run/run.csv", "run/metrics.json", "run/run.rrd"):
        assert (base / f).is_file(), f
    doc = json.loads((base / "run" / "metrics.json").read_text())
    assert doc["metric_units"] and set(doc["metric_units"]) == set(doc["metrics"])
