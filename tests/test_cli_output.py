"""What the command line gives people and machines: exit statuses, regress --json/--junit,
progress without carriage returns off a terminal, units on printed metrics, versions in
every plan.json and metrics.json, output paths checked before any work, the messages."""

from __future__ import annotations

import argparse
import io
import json
import re
import subprocess
import threading
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import twinrig.regress
from models.provenance import ROOT, software_versions
from planners.api import ProgressReport
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from sim.run import Run
from twinrig import report
from twinrig.cli import main

REAL_GOLDEN = twinrig.regress.GOLDEN_DIR


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def belt_plan(tmp_path_factory) -> Path:
    """A short belt plan folder (0.1 rad, compensated)."""
    folder = tmp_path_factory.mktemp("plans") / "belt_short"
    plan_belt(BeltMoveSpec(q_to=0.1)).save(folder)
    return folder


# ------------------------------------------------------------------ exit statuses, regress
def test_only_matching_nothing_is_bad_input_not_a_regression(capsys):
    rc, out, err = run_cli(capsys, "regress", "--only", "nothing")
    assert rc == 2 and out == ""
    assert err.startswith("twinrig: error: --only nothing: no scenario matches")


def _doctored_golden(tmp_path: Path) -> Path:
    """The real golden values with one metric of belt.step.comp moved outside its tolerance."""
    g = json.loads((REAL_GOLDEN / "belt.json").read_text())
    g["belt.step.comp"]["peak_motor_torque"] *= 1.5
    folder = tmp_path / "golden"
    folder.mkdir()
    (folder / "belt.json").write_text(json.dumps(g))
    return folder


def test_a_forced_regression_in_json_and_junit(tmp_path, capsys, monkeypatch):
    golden = _doctored_golden(tmp_path)
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", golden)
    js, xml = tmp_path / "out" / "r.json", tmp_path / "out" / "r.xml"
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.*", "--json", js,
                           "--junit", xml)
    assert rc == 1, err
    doc = json.loads(js.read_text())
    assert (doc["passed"], doc["failed"], doc["exit_status"]) == (1, 1, 1)
    assert doc["regressions"] == ["belt.step.comp"]
    assert doc["versions"] == software_versions()
    by_name = {s["name"]: s for s in doc["scenarios"]}
    assert by_name["belt.step.uncomp"]["status"] == "pass"
    bad = by_name["belt.step.comp"]
    assert bad["status"] == "fail" and bad["rig"] == "belt"
    m = {x["name"]: x for x in bad["metrics"]}
    torque = m["peak_motor_torque"]
    golden_value = json.loads((golden / "belt.json").read_text())["belt.step.comp"][
        "peak_motor_torque"]
    assert torque["status"] == "fail" and torque["unit"] == "N·m"
    assert torque["golden"] == golden_value
    # the file's own numbers say why it failed: outside abs_tol + rel_tol·|golden|
    assert abs(torque["value"] - torque["golden"]) > torque["abs_tol"] + \
        torque["rel_tol"] * abs(torque["golden"])
    assert all(x["status"] == "ok" for k, x in m.items() if k != "peak_motor_torque")
    assert all(x["unit"] for x in m.values())

    root = ET.parse(xml).getroot()
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("2", "1", "0")
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert set(cases) == {"step.comp", "step.uncomp"}
    assert all(c.get("classname") == "belt" and float(c.get("time")) > 0 for c in cases.values())
    assert cases["step.uncomp"].find("failure") is None
    failures = cases["step.comp"].findall("failure")
    assert len(failures) == 1
    msg = failures[0].get("message")
    assert msg.startswith("peak_motor_torque = ")
    assert repr(torque["value"]) in msg and repr(golden_value) in msg and "N·m" in msg
    assert f"tolerance {torque['tolerance']}" in msg
    assert "results (JSON) in" in out and "results (JUnit XML) in" in out


def test_a_failing_scenario_is_a_junit_error(tmp_path, capsys, monkeypatch):
    def broken(sc, out_dir=None):
        raise RuntimeError("simulated planner crash")
    monkeypatch.setattr(twinrig.regress, "run_scenario", broken)
    xml = tmp_path / "r.xml"
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.comp", "--junit", xml)
    assert rc == 1
    case = ET.parse(xml).getroot().find(".//testcase")
    error = case.find("error")
    assert error is not None and "simulated planner crash" in error.get("message")


@pytest.mark.parametrize("option, bad", [("--json", "README.md"), ("--junit", "README.md"),
                                         ("--json", "docs"), ("--out", "README.md"),
                                         ("--out", "docs")])
def test_regress_outputs_are_checked_before_any_scenario_runs(capsys, monkeypatch, option, bad):
    def never(*a, **k):
        raise AssertionError("a scenario ran before the outputs were checked")
    monkeypatch.setattr(twinrig.regress, "run_scenario", never)
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.comp", option, ROOT / bad)
    assert rc == 2 and err.startswith(f"twinrig: error: {option} ")
    assert (ROOT / "README.md").read_text().startswith("# twinrig")


# ------------------------------------------------------------------ progress
def test_progress_off_a_terminal_is_plain_lines():
    s = io.StringIO()
    p = report.Progress("simulating", stream=s, gap=0.0)
    for k in range(1001):
        p(k / 1000)
    p.done()
    lines = s.getvalue().splitlines()
    assert "\r" not in s.getvalue() and s.getvalue().endswith("\n")
    assert lines[0] == "  simulating   0 %" and lines[-1] == "  simulating 100 %"
    assert len(lines) == 11                     # one per 10 %, not one per call
    pct = [int(re.search(r"(\d+) %", x).group(1)) for x in lines]
    assert pct == sorted(pct)


def test_planner_reports_off_a_terminal_are_throttled():
    s = io.StringIO()
    p = report.Progress("planning", stream=s, interval=3600.0)
    for k in range(100):   # a backtracking search: fraction falls and rises, message changes
        p(ProgressReport(None if k % 3 else 0.3 + 0.2 * np.sin(k), f"two-stage: node {k}"))
    p.close()
    text = s.getvalue()
    assert "\r" not in text and len(text.splitlines()) <= 11
    assert text.splitlines()[0].startswith("  planning") and "two-stage: node 0" in text


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_on_a_terminal_is_a_bar_that_redraws():
    s = _Tty()
    p = report.Progress("simulating", stream=s)
    assert p.tty
    for k in range(5):
        p(k / 4)
        assert report.line_open()
    p.done()
    assert not report.line_open()
    assert "\r" in s.getvalue() and "100%" in s.getvalue() and "simulating" in s.getvalue()


def test_regress_prints_one_line_per_scenario_off_a_terminal(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(twinrig.regress, "GOLDEN_DIR", _doctored_golden(tmp_path))
    rc, out, err = run_cli(capsys, "regress", "--only", "belt.step.*")
    assert rc == 1 and "\r" not in err
    assert re.search(r"^\[1/2\] belt\.step\.comp: REGRESSION \(\d+\.\d\d s\)$", err, re.M)
    assert re.search(r"^\[2/2\] belt\.step\.uncomp: ok \(\d+\.\d\d s\)$", err, re.M)


# ------------------------------------------------------------------ units
def test_every_printed_metric_of_sim_has_its_unit(belt_plan, tmp_path, capsys):
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", belt_plan, "--out", tmp_path / "r",
                           "--settle", "0.05", "--no-rerun")
    assert rc == 0, err
    assert "\r" not in err
    doc = json.loads((tmp_path / "r" / "metrics.json").read_text())
    units = doc["metric_units"]
    assert set(units) == set(doc["metrics"])
    lines = [x for x in out.splitlines() if x.startswith("  ") and not x.startswith("   ")]
    printed = {x.split()[0]: x.split()[1:] for x in lines}
    assert set(printed) == set(doc["metrics"])
    for name, rest in printed.items():
        value = doc["metrics"][name]
        assert rest == [f"{value:.6g}", units[name]], name
    assert printed["velocity_spike"][1] == "rad/s" and printed["peak_motor_torque"][1] == "N·m"


def test_the_typed_metrics_declare_a_unit_for_every_name():
    from sim.arm_metrics import ArmRunMetrics
    from sim.belt_metrics import BeltRunMetrics
    from sim.coop_metrics import ContourErrors, ForceUse
    from sim.gantry_metrics import GantryRunMetrics

    e = ContourErrors(1.0, 2.0, 3.0, 4.0, 5.0)
    f = ForceUse(0.5, 0.1)
    arm = ArmRunMetrics(e, 0.1, 2.0, f, e, 3.0)
    gantry = GantryRunMetrics(e, 1.0, f, 1.0, 1.0)
    belt = BeltRunMetrics(*([0.1] * 15), velocity_quantisation_floor=3.0,
                          velocity_spike_floor=0.1, belt_mode_floor=1e-4)
    for m in (arm, gantry, belt):
        units = type(m).units()
        assert set(units) == set(m.as_dict()), type(m).__name__
        assert all(isinstance(u, str) and u for u in units.values())
    assert ArmRunMetrics.units()["model2.max_err_x"] == "m"
    assert GantryRunMetrics.units()["plan_a_max_A"] == "m/s²"


def test_every_regress_metric_has_a_unit():
    """Every metric the golden files hold is one a scenario declares a unit for."""
    from twinrig.regress import collect, load_golden

    scenarios, errors = collect(None)
    assert not errors
    for sc in scenarios:
        golden = load_golden(sc.rig).get(sc.name, {})
        assert golden, sc.name
        missing = sorted(set(golden) - set(sc.units))
        assert not missing, f"{sc.name}: no unit for {missing}"


def test_the_regression_and_the_typed_metrics_agree_on_units():
    from sim.arm_metrics import ArmRunMetrics
    from sim.belt_metrics import BeltRunMetrics
    from sim.gantry_metrics import GantryRunMetrics
    from twinrig.regress import collect

    typed = {"belt": BeltRunMetrics.units(), "arms": ArmRunMetrics.units(),
             "gantry": GantryRunMetrics.units()}
    for sc in collect(None)[0]:
        for name, unit in sc.units.items():
            if name in typed.get(sc.rig, {}):
                assert typed[sc.rig][name] == unit, (sc.name, name)


# ------------------------------------------------------------------ versions
def test_version_names_the_package_the_commit_and_the_dependencies(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    first, deps = out.splitlines()[:2]
    from importlib.metadata import version
    assert first.startswith(f"twinrig {version('twinrig')}")
    for name in ("mujoco", "numpy", "scipy", "rerun-sdk", "dm-control", "toppra"):
        assert f"{name} {version(name)}" in deps
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode == 0:
        assert f"git {head.stdout.strip()[:12]}" in first


def test_plan_json_and_metrics_json_record_the_versions(belt_plan, tmp_path):
    meta = json.loads((belt_plan / "plan.json").read_text())
    assert meta["versions"] == software_versions()
    v = meta["versions"]
    assert v["packages"]["numpy"] == np.__version__
    assert set(v["packages"]) == {"mujoco", "numpy", "scipy", "rerun-sdk", "dm-control",
                                  "toppra"}
    plan = Plan.load(belt_plan)
    from twinrig.pipeline import measure, play
    from twinrig.rigs import load
    rig = load("belt")
    run = measure(rig, plan, play(rig, plan, settle=0.01))
    run.save(tmp_path / "run")
    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert doc["versions"] == software_versions()
    assert doc["metric_units"]["settling_time"] == "s"
    back = Run.load(tmp_path / "run")
    assert back.metric_units == run.metric_units


def test_folders_written_before_the_versions_still_load(belt_plan, tmp_path):
    import shutil
    old = tmp_path / "old_plan"
    shutil.copytree(belt_plan, old)
    meta = json.loads((old / "plan.json").read_text())
    del meta["versions"]
    (old / "plan.json").write_text(json.dumps(meta))
    plan = Plan.load(old)                         # the sha256 covers plan.csv only
    assert plan.n == Plan.load(belt_plan).n
    t = np.arange(3) * 0.1
    from sim.run import JointTrace
    run = Run("belt", t, {"belt.motor": JointTrace(t, t, t, t)}, ("belt.motor",),
              metrics={"x": 1.0})
    run.save(tmp_path / "old_run")
    doc = json.loads((tmp_path / "old_run" / "metrics.json").read_text())
    del doc["versions"], doc["metric_units"]
    (tmp_path / "old_run" / "metrics.json").write_text(json.dumps(doc))
    back = Run.load(tmp_path / "old_run")
    assert back.metrics == {"x": 1.0} and back.metric_units == {}


# ------------------------------------------------------------------ messages, --out
def test_a_file_inside_a_plan_folder_names_the_folder(belt_plan, tmp_path, capsys):
    for f in ("plan.csv", "plan.json"):
        rc, out, err = run_cli(capsys, "sim", "belt", "--plan", belt_plan / f, "--out",
                               tmp_path / "r")
        assert rc == 2
        assert err.strip() == (f"twinrig: error: {str(belt_plan / f)!r} is a file inside a plan "
                               f"folder: a plan is the folder that holds plan.csv and plan.json "
                               f"— give the folder {str(belt_plan)!r}")
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", tmp_path / "nope", "--out",
                           tmp_path / "r")
    assert rc == 2 and "does not exist" in err


@pytest.mark.parametrize("target, why", [
    ("README.md", "is an existing file"),
    ("docs", "is a folder that is not empty and not a plan folder"),
    ("README.md/sub", "is a file, not a folder"),
])
def test_plan_out_is_checked_before_planning(capsys, monkeypatch, target, why):
    from twinrig.rigs import belt as belt_rig

    def never(args):
        raise AssertionError("planned before --out was checked")
    monkeypatch.setattr(belt_rig.RIG, "plan_from_args", never)
    before = (ROOT / "README.md").read_bytes()
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.1", "--out", ROOT / target)
    assert rc == 2 and err.startswith("twinrig: error: --out ") and why in err, err
    assert (ROOT / "README.md").read_bytes() == before


def test_an_earlier_output_folder_may_be_replaced(belt_plan, tmp_path, capsys):
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.1", "--out", tmp_path / "p")
    assert rc == 0, err
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.2", "--out", tmp_path / "p")
    assert rc == 0, err                              # a plan folder over a plan folder
    empty = tmp_path / "empty"
    empty.mkdir()
    rc, out, err = run_cli(capsys, "plan", "belt", "--to", "0.1", "--out", empty)
    assert rc == 0, err
    rc, out, err = run_cli(capsys, "sim", "belt", "--plan", belt_plan, "--out", tmp_path / "p",
                           "--no-rerun")
    assert rc == 2 and "not a run folder" in err     # a plan folder is not a run folder


@pytest.mark.parametrize("argv", [
    ["sim", "belt", "--plan", "{plan}", "--out", "{root}/README.md"],
    ["run", "belt", "--plan", "{plan}", "--out", "{root}/docs"],
    ["export", "--plan", "{plan}", "--out", "{root}/README.md"],
    ["export", "--plan", "{plan}", "--out", "{root}/docs"],
])
def test_every_command_checks_its_out_before_any_work(belt_plan, capsys, argv):
    before = (ROOT / "README.md").read_bytes()
    rc, out, err = run_cli(capsys, *[a.format(plan=belt_plan, root=ROOT) for a in argv])
    assert rc == 2 and err.startswith("twinrig: error: --out "), err
    assert out == ""
    assert (ROOT / "README.md").read_bytes() == before


def test_emulate_log_never_overwrites_a_file_that_is_not_a_log(capsys, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    rc, out, err = run_cli(capsys, "emulate", "belt", "--insecure-loopback", "--port", "0",
                           "--log", notes, "--max-wall", "0.1")
    assert rc == 2 and "--log" in err and "refusing to overwrite" in err
    assert notes.read_text() == "my notes\n"


# ------------------------------------------------------------------ the emulator's console
def test_emulate_says_what_it_is_where_it_listens_and_how_it_authenticates(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "emulate", "belt", "--insecure-loopback", "--port", "0",
                           "--max-wall", "0.2")
    assert rc == 0, err
    lines = out.splitlines()
    m = re.match(r"listening on 127\.0\.0\.1:(\d+) \(UDP, rig belt", lines[0])
    assert m and int(m.group(1)) > 0
    assert any(x.startswith("  rig: belt, period 0.000125 s") for x in lines)
    assert any("UNAUTHENTICATED" in x for x in lines if x.startswith("  link:"))
    assert any(x.startswith("  log: none") and "printed here" in x for x in lines)
    assert lines[-1].startswith("emulator closed: 0 sessions")


def test_every_stop_reaches_the_console_without_a_log():
    from hw import protocol as P
    from hw.emulator import Emulator, EmulatorOptions
    from hw.rigs import rig_spec
    from hw.testing import TEST_KEY, RawPeer

    spec = rig_spec("belt")
    said: list[str] = []
    emu = Emulator(spec, "127.0.0.1", 0, options=EmulatorOptions(supervision_timeout=2.0),
                   key=TEST_KEY, console=said.append)
    stop = threading.Event()
    th = threading.Thread(target=emu.serve, kwargs=dict(stop=stop, max_wall=30), daemon=True)
    th.start()
    try:
        c = RawPeer(emu.address, spec=spec)
        c.hello()
        c.send(P.Setpoints(0, np.zeros((50, 1))))
        c.send(P.Start(5000, (0.0,)))
        c.send(P.EStop(P.Reason.ESTOP, "big red button"))
        c.pump_until(lambda c: c.last_status() and c.last_status().state == P.RigState.ESTOPPED)
        c.send(P.Bye())
        c.close()
    finally:
        stop.set()
        th.join(timeout=10)
    text = "\n".join(said)
    assert re.search(r"session 0x[0-9a-f]{8} from 127\.0\.0\.1:\d+ begun", text)
    assert "run started, 5000 set-points" in text
    assert re.search(r"stop: ESTOP: .*big red button \(after \d+ set-points, emergency\)", text)
    assert re.search(r"latched ESTOP: .*big red button — every run is refused until `twinrig "
                     r"reset belt`", text)
    assert "ended in state ESTOPPED" in text


# ------------------------------------------------------------------ quantisation on a rig
def test_an_emulated_belt_run_says_its_velocity_spike_is_encoder_quantisation():
    from hw.rigs import rig_spec
    from hw.testing import adapter, emulator_thread
    from twinrig.commands_hw import measurement_notes
    from twinrig.pipeline import measure, play
    from twinrig.rigs import load

    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    rig = load("belt")
    sim = measure(rig, plan, play(rig, plan, settle=0.2))
    assert "velocity_quantisation_floor" not in sim.metrics       # exact positions
    assert "belt_mode_floor" not in sim.metrics
    spec = rig_spec("belt")
    from hw.runner import RunOptions
    with emulator_thread(spec) as emu, adapter(spec, emu.address) as act:
        lab = measure(rig, plan, play(rig, plan, act, options=RunOptions(settle=0.2)))
    floor = lab.metrics["velocity_quantisation_floor"]
    assert lab.metric_units["velocity_quantisation_floor"] == "rad/s"
    # quantisation dominates the emulated reading: the floor is most of it, and both are far
    # above the belt's own spike in simulation; the same for the filtered velocity_spike
    assert 0.5 * lab.metrics["velocity_spike_derived"] <= floor
    assert floor > 100 * sim.metrics["velocity_spike_derived"]
    spike_floor = lab.metrics["velocity_spike_floor"]
    assert 0.5 * lab.metrics["velocity_spike"] <= spike_floor < floor
    assert spike_floor > 5 * sim.metrics["velocity_spike"]
    # the belt mode's amplitude reads the sensors too: the exact linear response read through
    # the same sensors explains the emulated reading, far above the simulated one
    mode = lab.metrics["belt_mode_floor"]
    assert lab.metrics["belt_mode_peak"] <= 1.5 * mode
    assert mode > 10 * sim.metrics["belt_mode_peak"]
    notes = measurement_notes(lab)
    assert any("encoder quantisation" in n and f"{floor:.3g} rad/s" in n
               and f"{spike_floor:.3g} rad/s" in n for n in notes)
    assert any("belt_mode_floor" in n and f"{mode:.3g} rad" in n for n in notes)
    assert any(n.startswith("force and torque figures are estimated") for n in notes)
    assert measurement_notes(sim) == []


def test_the_quantisation_floor_vanishes_with_a_fine_encoder():
    from models.belt import BeltDriveParams
    from sim.belt_metrics import velocity_quantisation_floor

    plan = plan_belt(BeltMoveSpec(q_to=0.1))
    u = np.concatenate([plan["belt.motor"], np.full(400, plan["belt.motor"][-1])])
    coarse = velocity_quantisation_floor(BeltDriveParams(), u, plan.ts, 2 * np.pi / 8192)
    fine = velocity_quantisation_floor(BeltDriveParams(), u, plan.ts, 1e-9)
    # one count per sample at 125 µs is 6.1 rad/s raw; the 100 Hz filter leaves a fraction
    assert 0.5 < coarse < 6.2
    assert fine < 1e-3 * coarse


# ------------------------------------------------------------------ export
def test_export_without_header_comments_has_the_metadata_beside_it(belt_plan, tmp_path, capsys):
    from hw.taught import read_taught, sidecar_path

    out = tmp_path / "belt.csv"
    rc, o, err = run_cli(capsys, "export", "--plan", belt_plan, "--units", "pulses", "--out",
                         out, "--no-header-comments")
    assert rc == 0, err
    first = out.read_text().splitlines()[0]
    assert first == "k,t,belt.motor"                  # a plain CSV: header first
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    plan = Plan.load(belt_plan)
    assert data.shape == (plan.n, 3)
    side = json.loads(sidecar_path(out).read_text())
    assert sidecar_path(out).name == "belt.csv.json"
    assert side["format"] == "twinrig taught data" and side["units"] == "pulses"
    assert side["samples"] == plan.n and side["sampling_time_s"] == plan.ts
    assert side["joints"][0]["cf"] == pytest.approx(8192 / (2 * np.pi))
    assert side["versions"] == software_versions()
    meta, header, back = read_taught(out)
    assert header == ["k", "t", "belt.motor"] and meta["units"] == "pulses"
    assert meta["rig"] == "belt" and meta["belt.motor"] == "pulse"
    np.testing.assert_array_equal(back, data)
    # with the comments (the default) the reader gives the same fields, and so does the file
    out2 = tmp_path / "belt2.csv"
    assert run_cli(capsys, "export", "--plan", belt_plan, "--units", "pulses", "--out",
                   out2)[0] == 0
    meta2, header2, back2 = read_taught(out2)
    assert out2.read_text().startswith("# twinrig taught data")
    assert header2 == header and {k: meta2[k] for k in ("rig", "units", "belt.motor")} == \
        {k: meta[k] for k in ("rig", "units", "belt.motor")}
    np.testing.assert_array_equal(back2, back)


# ------------------------------------------------------------------ docs in the clone
def test_no_reference_points_outside_the_clone():
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True,
                           text=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    offenders = []
    for f in files:
        p = ROOT / f
        if p.suffix not in (".py", ".md", ".xml", ".toml", ".txt") or not p.is_file():
            continue
        text = p.read_text(encoding="utf-8", errors="replace")
        if f != "tests/test_cli_output.py" and ("SPEC.md" in text or "../shared" in text):
            offenders.append(f)
    assert not offenders
    assert (ROOT / "docs" / "readings.md").is_file()
    readings = (ROOT / "docs" / "readings.md").read_text()
    for section in ("## 1.", "### 1.1", "### 1.2", "### 1.3", "### 1.4", "## 2.", "## 3."):
        assert section in readings


def test_the_help_texts_name_the_readings_in_the_clone(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    assert "docs/readings.md §3" in capsys.readouterr().out


def test_argparse_namespace_is_not_needed_for_startup_lines():
    # startup_lines reads only the options it prints (no hidden attribute probing)
    from hw.emulator import Emulator, startup_lines
    from hw.rigs import rig_spec
    emu = Emulator(rig_spec("gantry"), "127.0.0.1", 0, insecure_loopback=True)
    try:
        lines = startup_lines(emu, argparse.Namespace(key=None, realtime=True))
    finally:
        emu.close()
    assert "lateness" in lines[3] and "[0, 0.4] m" in lines[1]


def test_the_run_log_header_records_the_versions(belt_plan, tmp_path, capsys):
    from hw.runlog import read_log

    rc, out, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--backend", "sim",
                           "--out", tmp_path / "r", "--settle", "0.01", "--no-record")
    assert rc == 0, err
    log = read_log(tmp_path / "r" / "run.log.jsonl")
    assert log.header["versions"] == software_versions()
    doc = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert doc["versions"] == software_versions() and doc["metric_units"]["final_error"] == "rad"


def test_the_emulator_console_is_bounded_but_never_drops_a_stop():
    from hw.emulator import CONSOLE_BURST, Emulator
    from hw.rigs import rig_spec

    said: list[str] = []
    emu = Emulator(rig_spec("belt"), "127.0.0.1", 0, insecure_loopback=True, console=said.append)
    try:
        for k in range(10 * CONSOLE_BURST):          # e.g. a peer refused again and again
            emu._say(f"HELLO {k} refused")
        emu._say_event("stop", {"reason": "LINK_QUIET", "text": "nothing for 0.1 s",
                                "sample": 7, "emergency": False})
    finally:
        emu.close()
    assert CONSOLE_BURST <= len(said) <= CONSOLE_BURST + 5
    assert said[-1].endswith("stop: LINK_QUIET: nothing for 0.1 s (after 7 set-points)")


def test_junit_and_json_of_a_rig_that_cannot_list_its_scenarios_and_odd_values():
    from twinrig.regress import MetricResult, ScenarioResult
    from twinrig.regress_output import junit_tree, results_document
    from twinrig.scenario import Scenario

    sc = Scenario(name="belt.x", rig="belt", description="d", make_plan=lambda: None,
                  evaluate=lambda p, r: {})
    r = ScenarioResult(sc, [MetricResult("a", float("nan"), 1.0, False, "±1e-09", "m"),
                            MetricResult("b", 2.0, None, False, "±1e-09", "s")], wall=0.5)
    errors = ["rig 'broken': cannot list scenarios: ImportError: no module named x"]
    doc = results_document([r], errors, 1.0)
    json.dumps(doc, allow_nan=False)                       # strictly valid JSON
    assert doc["exit_status"] == 1 and doc["rig_errors"] == errors
    a, b = doc["scenarios"][0]["metrics"]
    assert a["value"] == "nan" and a["status"] == "fail" and b["status"] == "new"
    root = junit_tree([r], errors, 1.0).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("2", "1", "1")
    fail = root.find(".//testcase[@name='x']/failure")
    assert "a = nan m, golden 1.0 m" in fail.get("message")
    assert "b = 2.0 s: no golden value" in fail.get("message")
    err = root.find(".//testsuite[@name='twinrig.rigs']/testcase/error")
    assert "cannot list scenarios" in err.get("message")
