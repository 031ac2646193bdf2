"""The plan folder of docs/readings.md §3: round trip, and malformed folders give FileFormatError.

Every refusal is one line naming the file and the thing that is wrong; the digest, the row
count and the units are checked against an independent computation (hashlib, the file's
lines).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

import planners.plan as plan_mod
from models.errors import FileFormatError, ParameterError
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import MAX_SAMPLES, PLAN_CSV, PLAN_JSON, UNITS, Plan, read_numeric_csv, rig_params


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
    assert q.units == p.units == {"t": "s", "A.alpha": "rad", "A.beta": "rad", "rel_x": "m"}
    q.save(tmp_path / "again")                           # saving what was loaded: same bytes
    for name in (PLAN_CSV, PLAN_JSON):
        assert (tmp_path / "again" / name).read_bytes() == (tmp_path / "plan" / name).read_bytes()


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
    raw = (tmp_path / PLAN_CSV).read_bytes()
    assert meta["samples"] == plan.n == len(raw.splitlines()) - 1
    assert meta["sha256"] == hashlib.sha256(raw).hexdigest()
    assert meta["units"] == {"t": "s", "belt.motor": "rad", "belt.reference": "rad"}
    q = Plan.load(tmp_path)
    np.testing.assert_array_equal(q["belt.motor"], plan["belt.motor"])
    assert q.params["rig"]["K_L"] == 51.3


@pytest.fixture
def folder(tmp_path):
    small_plan().save(tmp_path / "p")
    return tmp_path / "p"


def rewrite_csv(folder, lines):
    (folder / PLAN_CSV).write_text("\n".join(lines) + "\n")


def csv_lines(folder):
    return (folder / PLAN_CSV).read_text().splitlines()


def read_meta(folder):
    return json.loads((folder / PLAN_JSON).read_text())


def write_meta(folder, meta):
    (folder / PLAN_JSON).write_text(json.dumps(meta))


def resign(folder):
    """Record plan.csv's row count and digest in plan.json as a careful hand editor would."""
    raw = (folder / PLAN_CSV).read_bytes()
    meta = read_meta(folder)
    meta["samples"] = sum(1 for ln in raw.splitlines()[1:] if ln.strip())
    meta["sha256"] = hashlib.sha256(raw).hexdigest()
    write_meta(folder, meta)


def refusal(folder, *names: str) -> str:
    """Plan.load(folder) refuses with one line naming the file and each of ``names``."""
    with pytest.raises(FileFormatError) as e:
        Plan.load(folder)
    msg = str(e.value)
    assert "\n" not in msg, msg
    for name in names:
        assert name in msg, (name, msg)
    return msg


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


@pytest.mark.parametrize("key", ["rig", "planner", "ts", "joints", "duration", "samples",
                                 "sha256", "units"])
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
    resign(folder)                      # past the digest: the Plan's own check speaks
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
    resign(folder)
    with pytest.raises(FileFormatError, match="'samples' must be at least 2, got 1"):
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


# ------------------------------------------------------------------ units
def t6(ts=0.002):
    return np.arange(6) * ts


def test_units_are_inferred_per_rig_and_column():
    t = t6()
    z = np.zeros(6)
    belt = Plan("belt", "x", t, {"belt.motor": z, "belt.reference": z}, ("belt.motor",), 0.002)
    assert belt.units == {"t": "s", "belt.motor": "rad", "belt.reference": "rad"}
    cols = {j: z for j in ("A.x", "A.y", "B.x", "B.y", "A.ee_x", "B.ee_y", "rel_x", "rel_y",
                           "locus_s", "mode")}
    gantry = Plan("gantry", "x", t, cols, ("A.x", "A.y", "B.x", "B.y"), 0.002)
    assert gantry.units == {"t": "s", **{k: "m" for k in cols if k != "mode"}, "mode": "1"}
    # a joint of a known rig takes the rig's unit whatever its name
    assert Plan("arms", "x", t, {"q": z}, ("q",), 0.002).units["q"] == "rad"
    assert Plan("gantry", "x", t, {"q": z}, ("q",), 0.002).units["q"] == "m"
    # a rig the table does not know: by name (the dm_env tests name plans by scene)
    assert Plan("dual_arm", "x", t, {"A.alpha": z, "rel_x": z}, ("A.alpha",), 0.002).units == \
        {"t": "s", "A.alpha": "rad", "rel_x": "m"}


def test_a_column_whose_unit_cannot_be_inferred_needs_one():
    t, z = t6(), np.zeros(6)
    with pytest.raises(ParameterError, match=r"'belt.torque' has no unit .*units=\{'belt.torque'"):
        Plan("belt", "x", t, {"belt.motor": z, "belt.torque": z}, ("belt.motor",), 0.002)
    p = Plan("belt", "x", t, {"belt.motor": z, "belt.torque": z}, ("belt.motor",), 0.002,
             units={"belt.torque": "N·m"})
    assert p.units["belt.torque"] == "N·m"


@pytest.mark.parametrize("unit", ["deg", "mm", "rpm", "m/s^2", "", "RAD"])
def test_non_si_units_are_refused_not_converted(unit):
    t, z = t6(), np.zeros(6)
    with pytest.raises(ParameterError) as e:
        Plan("belt", "x", t, {"belt.motor": z, "info": z}, ("belt.motor",), 0.002,
             units={"info": unit})
    msg = str(e.value)
    assert "'info'" in msg and repr(unit) in msg and ", ".join(UNITS) in msg and "\n" not in msg


def test_every_accepted_unit_round_trips(tmp_path):
    t, z = t6(), np.zeros(6)
    cols = {f"c{i}": z + i for i in range(len(UNITS))}
    units = {f"c{i}": u for i, u in enumerate(UNITS)}
    p = Plan("belt", "x", t, {"belt.motor": z, **cols}, ("belt.motor",), 0.002, units=units)
    assert Plan.load(p.save(tmp_path / "p")).units == {"t": "s", "belt.motor": "rad", **units}


def test_joint_units_must_be_the_rigs_position_unit():
    t, z = t6(), np.zeros(6)
    with pytest.raises(ParameterError, match="joint 'belt.motor' of a belt rig is commanded in "
                                             "rad, got unit 'm'"):
        Plan("belt", "x", t, {"belt.motor": z}, ("belt.motor",), 0.002, units={"belt.motor": "m"})
    with pytest.raises(ParameterError, match="joint 'A.x' of a gantry rig is commanded in m"):
        Plan("gantry", "x", t, {"A.x": z}, ("A.x",), 0.002, units={"A.x": "rad"})
    with pytest.raises(ParameterError, match="joint 'A.q' is a commanded position and must be in "
                                             "rad or m, got unit 'rad/s'"):
        Plan("other", "x", t, {"A.q": z}, ("A.q",), 0.002, units={"A.q": "rad/s"})
    with pytest.raises(ParameterError, match="'t' is time and must be in s"):
        Plan("belt", "x", t, {"belt.motor": z}, ("belt.motor",), 0.002, units={"t": "1"})
    with pytest.raises(ParameterError, match="unit is given for 'belt.motr', which is not a"):
        Plan("belt", "x", t, {"belt.motor": z}, ("belt.motor",), 0.002, units={"belt.motr": "rad"})


@pytest.mark.parametrize("name", ["t", "a,b", 'a"b', "a\nb", " a", ""])
def test_column_names_that_would_break_the_csv_are_refused(name):
    t, z = t6(), np.zeros(6)
    with pytest.raises(ParameterError, match="column"):
        Plan("belt", "x", t, {"belt.motor": z, name: z}, ("belt.motor",), 0.002, units={name: "1"})


def test_duplicate_joints_are_refused():
    t, z = t6(), np.zeros(6)
    with pytest.raises(ParameterError, match="joint 'belt.motor' is listed twice"):
        Plan("belt", "x", t, {"belt.motor": z}, ("belt.motor", "belt.motor"), 0.002)


def _planned(name):
    from models.gantry import DualGantryParams
    from planners.arm_single import plan_single_specified
    from planners.gantry_optimal import plan_optimal
    from planners.locus import s_locus, v_locus
    from planners.two_stage import plan_two_stage
    return {"belt": lambda: plan_belt(BeltMoveSpec(q_to=0.05)),
            "arms single": lambda: plan_single_specified(s_locus()),
            "arms two-stage": lambda: plan_two_stage().plan,
            "gantry optimal": lambda: plan_optimal(DualGantryParams().with_limits(0.5),
                                                   v_locus())}[name]()


@pytest.mark.parametrize("name", ["belt", "arms single", "arms two-stage", "gantry optimal"])
def test_planners_record_the_spec_units(name, tmp_path):
    plan = _planned(name)
    position = {"belt": "rad", "arms": "rad", "gantry": "m"}[plan.rig]
    want = {"t": "s"}
    for c in plan.columns:                      # docs/readings.md §3: joints rad or m, the rest m
        want[c] = position if c in plan.joints or c.startswith("belt.") else "m"
    assert plan.units == want
    assert read_meta(plan.save(tmp_path))["units"] == want
    assert Plan.load(tmp_path).units == want


@pytest.mark.parametrize("name", ["belt", "arms single", "arms two-stage", "gantry optimal"])
def test_every_planner_writes_its_rig_whole_under_one_key(name, tmp_path):
    from models.arm import DualArmParams
    from models.belt import BeltDriveParams
    from models.gantry import DualGantryParams

    plan = _planned(name)
    cls, made_for = {"belt": (BeltDriveParams, BeltDriveParams()),
                     "arms": (DualArmParams, DualArmParams()),
                     "gantry": (DualGantryParams, DualGantryParams().with_limits(0.5))}[plan.rig]
    params = read_meta(plan.save(tmp_path))["params"]
    assert params["rig"] == json.loads(json.dumps(made_for.as_dict()))
    assert "belt" not in params and "arms" not in params
    assert rig_params(Plan.load(tmp_path), cls, None) == made_for


def _older_folder(plan: Plan, key: str, folder):
    """``plan`` saved as the planners wrote it before ``"rig"``: the rig's as_dict (unchanged
    since) under ``key``."""
    params = dict(plan.params)
    params[key] = params.pop("rig")
    dataclasses.replace(plan, params=params).save(folder)
    assert "rig" not in read_meta(folder)["params"]
    return Plan.load(folder)


def test_an_older_folder_with_the_belt_key_still_loads(tmp_path):
    from models.belt import BeltDriveParams
    from sim.belt_scene import belt_params_of, scene_for_plan
    from twinrig.rigs import belt

    bp = BeltDriveParams(K_L=40.0, J_L=2.0e-5)
    old = _older_folder(plan_belt(BeltMoveSpec(q_to=0.05, params=bp)), "belt", tmp_path)
    assert rig_params(old, BeltDriveParams, None) == bp
    assert belt.params_of(old) == bp
    got = belt_params_of(scene_for_plan(old).model)         # the scene carries the old key's set
    assert got.K_L == pytest.approx(40.0, rel=1e-12) and got.J_L == pytest.approx(2.0e-5, rel=1e-9)


def test_an_older_folder_with_the_arms_key_still_loads(tmp_path):
    from models.arm import DualArmParams
    from planners.arm_single import plan_single_specified
    from planners.locus import s_locus
    from twinrig.rigs import arms

    d = DualArmParams()                   # both limits away from the default, and unequal
    rig = DualArmParams(a=dataclasses.replace(d.a, a_max=0.5), b=dataclasses.replace(d.b, a_max=0.4))
    old = _older_folder(plan_single_specified(s_locus(), rig), "arms", tmp_path)
    assert rig_params(old, DualArmParams, None) == rig
    assert arms.rig_of(old) == rig        # whole: B's own limit too, not A's copied


def test_a_malformed_rig_is_a_refusal_naming_the_key(tmp_path):
    from models.arm import DualArmParams
    from models.belt import BeltDriveParams
    from planners.arm_single import plan_single_specified
    from planners.locus import s_locus

    plan = plan_single_specified(s_locus())
    rig = plan.params["rig"]
    bad = dataclasses.replace(plan, params={**plan.params,
                                            "rig": {**rig, "A": {**rig["A"], "a_mx": 1.0}}})
    with pytest.raises(ParameterError, match=r"params\['rig'\].*'A\.a_mx'.*did you mean 'A\.a_max'"):
        rig_params(bad, DualArmParams, None)
    old = dataclasses.replace(plan_belt(BeltMoveSpec(q_to=0.05)),
                              params={"belt": {**BeltDriveParams().as_dict(), "K_L": "51.3"}})
    with pytest.raises(ParameterError, match=r"params\['belt'\].*K_L must be a number"):
        rig_params(old, BeltDriveParams, None)
    with pytest.raises(ParameterError, match=r"params\['rig'\].*must be a mapping"):
        rig_params(dataclasses.replace(old, params={"rig": [1, 2]}), BeltDriveParams, None)
    assert rig_params(dataclasses.replace(old, params={}), BeltDriveParams, "none") == "none"


# ------------------------------------------------------------------ refusals on load
def test_units_in_plan_json_that_are_not_si_are_refused(folder):
    meta = read_meta(folder)
    meta["units"]["rel_x"] = "mm"
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, "'rel_x'", "'mm'", ", ".join(UNITS))


def test_a_belt_joint_in_metres_is_refused(tmp_path):
    plan_belt(BeltMoveSpec(q_to=0.05)).save(tmp_path)
    meta = read_meta(tmp_path)
    meta["units"]["belt.motor"] = "m"
    write_meta(tmp_path, meta)
    refusal(tmp_path, PLAN_JSON, "'belt.motor'", "belt rig", "'m'")


def test_a_column_without_a_unit_is_refused(folder):
    meta = read_meta(folder)
    del meta["units"]["A.beta"]
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, "no unit for column 'A.beta'")


def test_a_unit_for_a_column_that_does_not_exist_is_refused(folder):
    meta = read_meta(folder)
    meta["units"]["A.gamma"] = "rad"
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, "'A.gamma'", "does not have")


def test_duplicate_column_names_are_refused(folder):
    lines = csv_lines(folder)
    assert lines[0] == "t,A.alpha,A.beta,rel_x"
    lines[0] = "t,A.alpha,A.alpha,rel_x"       # the second would silently win in a dict
    rewrite_csv(folder, lines)
    resign(folder)
    refusal(folder, f"{PLAN_CSV}:1:", "'A.alpha' appears twice", "columns 2 and 3")


def test_truncated_at_a_line_boundary(folder):
    rewrite_csv(folder, csv_lines(folder)[:-1])
    refusal(folder, PLAN_CSV, "5 data rows", "samples = 6", "truncated")


def test_truncated_mid_number_is_a_digest_mismatch(folder):
    raw = (folder / PLAN_CSV).read_bytes()
    assert raw.endswith(b"\n") and raw[-5:-1].isdigit()
    (folder / PLAN_CSV).write_bytes(raw[:-3])    # the last number loses two digits
    refusal(folder, PLAN_CSV, "SHA-256", "changed after plan.json was written")


def test_truncated_mid_row_names_the_line(folder):
    raw = (folder / PLAN_CSV).read_bytes()
    cut = raw.rstrip(b"\n").rfind(b",")
    (folder / PLAN_CSV).write_bytes(raw[:cut])
    refusal(folder, f"{PLAN_CSV}:7:", "3 fields, header has 4", "truncated")


def test_any_edit_is_a_digest_mismatch(folder):
    raw = bytearray((folder / PLAN_CSV).read_bytes())
    k = raw.index(b"\n") + 5                    # a digit of the first data row
    raw[k] = ord("7") if raw[k] != ord("7") else ord("3")
    (folder / PLAN_CSV).write_bytes(bytes(raw))
    refusal(folder, PLAN_CSV, "SHA-256", "changed after plan.json was written")


def test_a_recorded_digest_that_is_not_hex_is_refused(folder):
    meta = read_meta(folder)
    meta["sha256"] = meta["sha256"][:-1] + "g"
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, "'sha256' must be 64 hexadecimal digits")


def test_more_rows_than_samples_stops_reading_there(folder, monkeypatch):
    # Small blocks; after the first extra row come more than a block of rows, then bytes
    # that are not UTF-8: a reader that did not stop would report those instead.
    monkeypatch.setattr(plan_mod, "_CHUNK_BYTES", 64)
    lines = csv_lines(folder)
    extra = [lines[-1]] * 20
    raw = ("\n".join(lines + extra) + "\n").encode() + b"\xff\xfe garbage\n"
    (folder / PLAN_CSV).write_bytes(raw)
    msg = refusal(folder, f"{PLAN_CSV}:8:", "more data rows than the 6", "reading stopped")
    assert "UTF-8" not in msg


def test_non_utf8_bytes_in_plan_csv(folder):
    raw = bytearray((folder / PLAN_CSV).read_bytes())
    second = raw.index(b"\n") + 1
    third = raw.index(b"\n", second) + 1
    raw[third + 2] = 0xE9                         # latin-1 'é' in file line 3
    (folder / PLAN_CSV).write_bytes(bytes(raw))
    refusal(folder, f"{PLAN_CSV}:3:", "not UTF-8", "0xe9")


def test_non_utf8_bytes_in_the_header(folder):
    raw = (folder / PLAN_CSV).read_bytes()
    (folder / PLAN_CSV).write_bytes(raw.replace(b"rel_x", b"rel_\xff", 1))
    refusal(folder, f"{PLAN_CSV}:1:", "not UTF-8", "0xff")


def test_non_utf8_bytes_in_plan_json(folder):
    raw = (folder / PLAN_JSON).read_bytes().replace(b'"test"', b'"t\xe9st"', 1)
    (folder / PLAN_JSON).write_bytes(raw)
    refusal(folder, f"{PLAN_JSON}:", "not UTF-8", "0xe9")


@pytest.mark.parametrize("key, value, says", [
    ("ts", "abc", "'ts' must be a number (s), got \"abc\""),
    ("ts", True, "'ts' must be a number (s), got true"),
    ("ts", -0.002, "'ts' must be > 0 s"),
    ("duration", None, "'duration' must be a number (s), got null"),
    ("joints", 5, "'joints' must be a list of column names, got 5"),
    ("joints", ["A.alpha", 3], "'joints'[1] must be a column name (a string), got 3"),
    ("joints", ["A.alpha", "A.alpha"], "'joints' lists 'A.alpha' twice"),
    ("rig", 7, "'rig' must be a string, got 7"),
    ("planner", ["x"], "'planner' must be a string"),
    ("samples", 6.5, "'samples' must be a whole number"),
    ("samples", "6", "'samples' must be a whole number"),
    ("samples", True, "'samples' must be a whole number"),
    ("samples", -3, "'samples' must be at least 2"),
    ("sha256", 12, "'sha256' must be 64 hexadecimal digits"),
    ("sha256", "ab" * 31, "'sha256' must be 64 hexadecimal digits"),
    ("units", ["rad"], "'units' must be a JSON object"),
    ("units", {"t": "s", "A.alpha": 1, "A.beta": "rad", "rel_x": "m"},
     "'units'['A.alpha'] must be a string"),
    ("params", [1, 2], "'params' must be a JSON object, got [1, 2]"),
    ("metrics", "fast", "'metrics' must be a JSON object, got \"fast\""),
    ("ts", 10**400, "'ts' must be a number (s)"),                # no float holds it
    ("samples", 10**400, "about 10^400 samples, more than the"),
])
def test_wrong_json_types_are_one_line_refusals(folder, key, value, says):
    meta = read_meta(folder)
    meta[key] = value
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, says)


def test_a_key_twice_in_plan_json_is_refused(folder):
    text = (folder / PLAN_JSON).read_text()
    (folder / PLAN_JSON).write_text(text.replace('"ts":', '"ts": 0.001, "ts":', 1))
    refusal(folder, PLAN_JSON, "key 'ts' appears twice")


def test_absurd_json_is_a_refusal_not_a_crash(folder):
    text = (folder / PLAN_JSON).read_text()
    (folder / PLAN_JSON).write_text(text.replace('"metrics": {', '"deep": ' + "[" * 100_000
                                                 + "]" * 100_000 + ', "metrics": {', 1))
    refusal(folder, PLAN_JSON, "nested too deeply")
    (folder / PLAN_JSON).write_text(text.replace('"metrics": {', '"big": 1' + "0" * 5000
                                                 + ', "metrics": {', 1))
    refusal(folder, PLAN_JSON, "not usable JSON")


def test_random_damage_is_refused_or_harmless(folder):
    """Flip, drop or insert single bytes anywhere in either file: Plan.load refuses with one
    FileFormatError line (any change to plan.csv), or, for a change to plan.json that is
    still a valid plan.json (a digit of a metric), returns the very same samples."""
    rng = np.random.default_rng(8)
    want = Plan.load(folder)
    originals = {n: (folder / n).read_bytes() for n in (PLAN_CSV, PLAN_JSON)}
    for trial in range(400):
        name = (PLAN_CSV, PLAN_JSON)[trial % 2]
        raw = bytearray(originals[name])
        k = int(rng.integers(len(raw)))
        how = trial % 3
        if how == 0:
            raw[k] = int(rng.integers(256))
        elif how == 1:
            del raw[k:]                          # truncation
        else:
            raw.insert(k, int(rng.choice(list(b"0123456789,.-\n\xff"))))
        (folder / name).write_bytes(bytes(raw))
        try:
            got = Plan.load(folder)
        except FileFormatError as e:
            assert "\n" not in str(e)
        else:
            assert name == PLAN_JSON or bytes(raw) == originals[name], (k, how)
            for c in want.columns:
                np.testing.assert_array_equal(got[c], want[c])
        (folder / name).write_bytes(originals[name])


def test_nan_in_plan_json_is_refused(folder):
    text = (folder / PLAN_JSON).read_text()
    (folder / PLAN_JSON).write_text(text.replace('"peak": 1.25', '"peak": NaN', 1))
    refusal(folder, PLAN_JSON, "NaN is not valid JSON")


def test_duration_must_be_the_last_t(folder):
    meta = read_meta(folder)
    last = meta["duration"]
    assert last == pytest.approx(0.01)
    meta["duration"] = last + 1e-3
    write_meta(folder, meta)
    refusal(folder, PLAN_JSON, "'duration'", "last t")
    meta["duration"] = last + 1e-15                 # within the tolerance (1e-6 ts)
    write_meta(folder, meta)
    assert Plan.load(folder).duration == last


# ------------------------------------------------------------------ the sample budget
def test_a_plan_beyond_the_budget_is_refused_before_plan_csv_is_read(folder):
    meta = read_meta(folder)
    meta["samples"] = 3_000_000
    write_meta(folder, meta)
    (folder / PLAN_CSV).write_bytes(b"\xff\xfe not a csv at all")   # never opened
    msg = refusal(folder, PLAN_JSON, "3,000,000 samples", f"more than the {MAX_SAMPLES:,} allowed")
    assert "SHA-256" not in msg and "UTF-8" not in msg


def test_budget_message_is_the_one_planners_give():
    with pytest.raises(ParameterError) as e:
        plan_mod.check_sample_count("the move", 400.0, 1e-4)
    assert f"more than the {MAX_SAMPLES:,} allowed: shorten it or use a coarser sampling " \
           f"time" in str(e.value)


# ------------------------------------------------------------------ old plan folders
def make_legacy(folder):
    meta = read_meta(folder)
    for k in ("samples", "sha256", "units"):
        del meta[k]
    write_meta(folder, meta)


def test_an_old_folder_is_refused_with_how_to_resave(folder):
    make_legacy(folder)
    refusal(folder, PLAN_JSON, "'samples', 'sha256' or 'units'",
            f"python -m planners.plan --resave {folder}")


def test_resave_records_samples_digest_and_units(folder, capsys):
    before = Plan.load(folder)
    make_legacy(folder)
    assert plan_mod.main(["--resave", str(folder)]) == 0
    assert "6 samples re-saved" in capsys.readouterr().out
    after = Plan.load(folder)
    assert after.units == before.units
    np.testing.assert_array_equal(after.commands(), before.commands())
    digest = hashlib.sha256((folder / PLAN_CSV).read_bytes()).hexdigest()
    assert read_meta(folder)["sha256"] == digest


def test_resave_still_checks_everything_else(folder, capsys):
    make_legacy(folder)
    rewrite_csv(folder, csv_lines(folder)[:1] + ["0.001,1,2,3"] + csv_lines(folder)[2:])
    assert plan_mod.main(["--resave", str(folder)]) == 2
    assert "spaced by ts" in capsys.readouterr().err


def test_an_old_folder_beyond_the_budget(folder, monkeypatch):
    make_legacy(folder)
    monkeypatch.setattr(plan_mod, "MAX_SAMPLES", 4)
    with pytest.raises(FileFormatError, match="about 6 samples, more than the 4 allowed"):
        Plan.load(folder, legacy=True)
    meta = read_meta(folder)
    meta["duration"] = 0.004                       # lies: the rows are still counted
    write_meta(folder, meta)
    with pytest.raises(FileFormatError, match=r"plan.csv:6: more than the 4 samples allowed"):
        Plan.load(folder, legacy=True)


# ------------------------------------------------------------------ the reader itself
def test_errors_beyond_the_first_block_name_the_right_line(tmp_path, monkeypatch):
    monkeypatch.setattr(plan_mod, "_CHUNK_BYTES", 100)
    t = np.arange(200) * 0.01
    Plan("belt", "x", t, {"belt.motor": np.sin(t)}, ("belt.motor",), 0.01).save(tmp_path)
    lines = csv_lines(tmp_path)
    lines[150] = lines[150].split(",")[0] + ",x1"
    rewrite_csv(tmp_path, lines)
    refusal(tmp_path, f"{PLAN_CSV}:151:", "'belt.motor' is not a number: 'x1'")


def test_fast_and_careful_parsers_agree(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    x = rng.standard_normal((300, 3)) * 10.0 ** rng.integers(-8, 8, (300, 3))
    text = "a,b,c\n" + "".join(",".join("%.17g" % v for v in row) + "\n" for row in x)
    (tmp_path / "x.csv").write_text(text)
    monkeypatch.setattr(plan_mod, "_CHUNK_BYTES", 500)
    fast = read_numeric_csv(tmp_path / "x.csv")[1]
    careful = plan_mod._parse_rows_carefully(text.split("\n", 1)[1], tmp_path, ["a", "b", "c"],
                                             2, None)
    np.testing.assert_array_equal(fast, x)
    np.testing.assert_array_equal(careful, x)
    # quoted fields defeat the fast path; the careful one reads them the same
    quoted = "a,b,c\n" + "".join(",".join('"%.17g"' % v for v in row) + "\n" for row in x)
    (tmp_path / "q.csv").write_text(quoted)
    np.testing.assert_array_equal(read_numeric_csv(tmp_path / "q.csv")[1], x)


@pytest.mark.parametrize("cell", ["1_0", "١", "0x10", "1d5"])
def test_only_plain_ascii_numbers_are_numbers(tmp_path, cell):
    (tmp_path / "x.csv").write_text(f"x,y\n0,0\n1,{cell}\n")
    with pytest.raises(FileFormatError, match=r"x.csv:3: column 'y' is not a number"):
        read_numeric_csv(tmp_path / "x.csv")


def test_read_numeric_csv_bom_utf8_and_row_limit(tmp_path):
    (tmp_path / "bom.csv").write_bytes("\ufeffx,y\n0,0\n1,2\n".encode("utf-8"))
    header, data = read_numeric_csv(tmp_path / "bom.csv")
    assert header == ["x", "y"] and data.tolist() == [[0, 0], [1, 2]]
    (tmp_path / "latin.csv").write_bytes("x,y\n0,0\n1,2 \xb5\n".encode("latin-1"))
    with pytest.raises(FileFormatError, match=r"latin.csv:3: not UTF-8 text \(byte 0xb5"):
        read_numeric_csv(tmp_path / "latin.csv")
    with pytest.raises(FileFormatError, match=r"bom.csv:3: more than the 1 data rows allowed"):
        read_numeric_csv(tmp_path / "bom.csv", max_rows=1)
    (tmp_path / "dup.csv").write_text("x,x\n0,0\n")
    with pytest.raises(FileFormatError, match=r"dup.csv:1: column 'x' appears twice"):
        read_numeric_csv(tmp_path / "dup.csv")
