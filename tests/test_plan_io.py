"""The plan folder of SPEC.md §3: round trip, and malformed folders give FileFormatError."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from models.errors import FileFormatError, ParameterError
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import PLAN_CSV, PLAN_JSON, Plan


def small_plan() -> Plan:
    t = np.arange(6) * 0.002
    return Plan(rig="arms", planner="test", t=t,
                columns={"A.alpha": np.sin(t) + 1 / 3, "A.beta": -t**2, "rel_x": np.exp(t)},
                joints=("A.alpha", "A.beta"), ts=0.002,
                params={"v_max": 0.035, "locus": "S", "limits": np.array([0.3, 0.3]),
                        "n": np.int64(7), "flag": np.bool_(True)},
                metrics={"peak": np.float64(1.25), "nan_metric": float("nan")})


def test_round_trip_is_exact(tmp_path):
    p = small_plan()
    p.save(tmp_path / "plan")
    q = Plan.load(tmp_path / "plan")
    assert (q.rig, q.planner, q.joints, q.ts) == (p.rig, p.planner, p.joints, p.ts)
    assert list(q.columns) == list(p.columns)           # file order kept
    np.testing.assert_array_equal(q.t, p.t)             # %.17g: bit-exact
    for k in p.columns:
        np.testing.assert_array_equal(q[k], p[k])
    assert q.params == {"v_max": 0.035, "locus": "S", "limits": [0.3, 0.3], "n": 7, "flag": True}
    assert q.metrics == {"peak": 1.25, "nan_metric": None}    # NaN is not valid JSON
    np.testing.assert_array_equal(q.commands(), np.stack([p["A.alpha"], p["A.beta"]], axis=1))


def test_files_have_the_spec_layout(tmp_path):
    plan = plan_belt(BeltMoveSpec(q_to=0.05))
    plan.save(tmp_path)
    header = (tmp_path / PLAN_CSV).read_text().splitlines()[0]
    assert header == "t,belt.motor,belt.reference"
    meta = json.loads((tmp_path / PLAN_JSON).read_text())
    for key in ("rig", "planner", "duration", "ts", "joints", "params", "metrics"):
        assert key in meta
    assert meta["rig"] == "belt" and meta["joints"] == ["belt.motor"]
    assert meta["duration"] == pytest.approx(plan.duration)
    q = Plan.load(tmp_path)
    np.testing.assert_array_equal(q["belt.motor"], plan["belt.motor"])
    assert q.params["belt"]["K_L"] == 51.3


@pytest.fixture
def folder(tmp_path):
    small_plan().save(tmp_path / "p")
    return tmp_path / "p"


def rewrite_csv(folder, lines):
    (folder / PLAN_CSV).write_text("\n".join(lines) + "\n")


def csv_lines(folder):
    return (folder / PLAN_CSV).read_text().splitlines()


def test_missing_folder(tmp_path):
    with pytest.raises(FileFormatError, match="does not exist"):
        Plan.load(tmp_path / "nowhere")


@pytest.mark.parametrize("name", [PLAN_CSV, PLAN_JSON])
def test_missing_file(folder, name):
    (folder / name).unlink()
    with pytest.raises(FileFormatError, match=f"has no {name}"):
        Plan.load(folder)


def test_bad_json(folder):
    (folder / PLAN_JSON).write_text("{ not json")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        Plan.load(folder)


def test_json_not_an_object(folder):
    (folder / PLAN_JSON).write_text("[1, 2]")
    with pytest.raises(FileFormatError, match="expected a JSON object"):
        Plan.load(folder)


@pytest.mark.parametrize("key", ["rig", "planner", "ts", "joints"])
def test_json_missing_key(folder, key):
    meta = json.loads((folder / PLAN_JSON).read_text())
    del meta[key]
    (folder / PLAN_JSON).write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match=f"missing key '{key}'"):
        Plan.load(folder)


def test_non_numeric_cell_names_row_and_column(folder):
    lines = csv_lines(folder)
    cells = lines[3].split(",")
    cells[2] = "abc"                    # column A.beta, file line 4
    lines[3] = ",".join(cells)
    rewrite_csv(folder, lines)
    with pytest.raises(FileFormatError) as e:
        Plan.load(folder)
    msg = str(e.value)
    assert f"{PLAN_CSV}:4:" in msg and "'A.beta'" in msg and "'abc'" in msg


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_cell(folder, bad):
    lines = csv_lines(folder)
    cells = lines[2].split(",")
    cells[1] = bad
    lines[2] = ",".join(cells)
    rewrite_csv(folder, lines)
    with pytest.raises(FileFormatError, match=r"plan.csv:3: column 'A.alpha' is not finite"):
        Plan.load(folder)


def test_wrong_number_of_fields(folder):
    lines = csv_lines(folder)
    lines[2] = lines[2] + ",1.0"
    rewrite_csv(folder, lines)
    with pytest.raises(FileFormatError, match=r"plan.csv:3: 5 fields, header has 4"):
        Plan.load(folder)


def test_unequal_spacing(folder):
    lines = csv_lines(folder)
    cells = lines[3].split(",")
    cells[0] = repr(float(cells[0]) + 0.0005)
    lines[3] = ",".join(cells)
    rewrite_csv(folder, lines)
    with pytest.raises(FileFormatError, match=r"spaced by ts = 0.002 s; t\[\d\] - t\[\d\] = "):
        Plan.load(folder)


def test_ts_that_does_not_match_the_samples(folder):
    meta = json.loads((folder / PLAN_JSON).read_text())
    meta["ts"] = 0.001
    (folder / PLAN_JSON).write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="spaced by ts = 0.001 s"):
        Plan.load(folder)


def test_first_column_must_be_t(folder):
    lines = csv_lines(folder)
    lines[0] = "time" + lines[0][1:]
    rewrite_csv(folder, lines)
    with pytest.raises(FileFormatError, match="first column must be 't'"):
        Plan.load(folder)


def test_joint_without_column(folder):
    meta = json.loads((folder / PLAN_JSON).read_text())
    meta["joints"] = ["A.alpha", "A.gamma"]
    (folder / PLAN_JSON).write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="joint 'A.gamma' has no column"):
        Plan.load(folder)


def test_empty_and_header_only_csv(folder):
    (folder / PLAN_CSV).write_text("")
    with pytest.raises(FileFormatError, match="empty file"):
        Plan.load(folder)
    (folder / PLAN_CSV).write_text("t,A.alpha,A.beta,rel_x\n")
    with pytest.raises(FileFormatError, match="no data rows"):
        Plan.load(folder)


def test_single_row_is_refused(folder):
    lines = csv_lines(folder)
    rewrite_csv(folder, lines[:2])
    with pytest.raises(FileFormatError, match="at least 2 samples"):
        Plan.load(folder)


# ------------------------------------------------------------------ in-memory validation
def test_plan_constructor_refuses_bad_data():
    t = np.arange(4) * 0.1
    with pytest.raises(ParameterError, match="ts must be > 0 s"):
        Plan("belt", "x", t, {"a": t}, ("a",), ts=0.0)
    with pytest.raises(ParameterError, match="ts must be > 0 s"):
        Plan("belt", "x", t, {"a": t}, ("a",), ts=math.nan)
    with pytest.raises(ParameterError, match=r"column 'a' has shape \(3,\)"):
        Plan("belt", "x", t, {"a": t[:3]}, ("a",), ts=0.1)
    with pytest.raises(ParameterError, match=r"column 'a' is not finite at sample 2 \(t = 0.2 s\)"):
        Plan("belt", "x", t, {"a": np.array([0, 1, np.inf, 2])}, ("a",), ts=0.1)
    p = Plan("belt", "x", t, {"a": t}, ("a",), ts=0.1)
    with pytest.raises(KeyError, match="no column 'b'"):
        p["b"]
    with pytest.raises(ValueError):
        p["a"][0] = 5.0                     # columns are read-only
