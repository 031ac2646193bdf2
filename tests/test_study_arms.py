"""The arms study (``twinrig sweep`` on rig ``arms``): Table 3.2's equal-time comparison
against the actuators' force margin, checked against the arms rig's own pipeline run on the
unedited scene and against the 2nd-order servo model (no torque limit)."""

from __future__ import annotations

from pathlib import Path
from collections.abc import Mapping
from typing import Any

import pytest

from models.errors import ParameterError
from twinrig.study.arms import equal_time_plans
from twinrig.study.folder import columns, read_table
from twinrig.study.run import run_study
from twinrig.study.spec import Study, parse_study

TINY: dict[str, Any] = {
    "study": {"name": "tiny_arms", "rig": "arms",
              "metrics": ["single.max_err_x", "single.max_err_y", "coop.max_err_x",
                          "coop.max_err_y", "gain_x", "gain_y", "single.saturated_fraction",
                          "coop.saturated_fraction", "single.peak_force_ratio",
                          "coop.peak_force_ratio"]},
    "vary": [{"name": "rig.force_margin", "unit": "", "values": [1.2, 1.5, 4.0]}],
}


#: the tiny study, its results folder, its rows by force margin
Tiny = tuple[Study, Path, dict[float, Mapping[str, Any]]]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Tiny:
    st = parse_study(TINY)
    out = tmp_path_factory.mktemp("arms") / "s"
    res = run_study(st, out, progress=False)
    assert res.complete and res.computed == 3
    return st, out, {r["rig.force_margin"]: r for r in res.rows.values()}


def test_default_margin_reproduces_the_rigs_own_run(tiny: Tiny) -> None:
    """At 1.5 (the margin scenes/dual_arm.xml is written with) the edited scene gives the
    errors of the arms rig's own pipeline run on the file as it is (Table 3.2's column)."""
    from twinrig.pipeline import measure, play
    from twinrig.rigs import load

    rig = load("arms")
    row = tiny[2][1.5]
    for key, plan in equal_time_plans().items():
        m = measure(rig, plan, play(rig, plan, settle=rig.settle_time(plan))).metrics
        assert row[f"{key}.max_err_x"] == pytest.approx(m["max_err_x"], rel=1e-9)
        assert row[f"{key}.max_err_y"] == pytest.approx(m["max_err_y"], rel=1e-9)
        assert row[f"{key}.saturated_fraction"] == pytest.approx(m["saturated_fraction"])


def test_gain_comes_from_the_torque_limit(tiny: Tiny) -> None:
    rows = tiny[2]
    for r in rows.values():  # MuJoCo's forcerange holds at every sample
        assert r["single.peak_force_ratio"] <= 1 + 1e-9
        assert r["coop.peak_force_ratio"] <= 1 + 1e-9
        assert r["gain_x"] == pytest.approx(r["single.max_err_x"] / r["coop.max_err_x"])
    tight, wide = rows[1.2], rows[4.0]
    # tight torque: one arm saturates most of the move and is several times less accurate
    assert tight["single.saturated_fraction"] > 0.5 > tight["coop.saturated_fraction"]
    assert tight["gain_x"] > 2 and tight["gain_y"] > 2
    # ample torque: nobody saturates and the two track alike (two identical linear servos)
    assert wide["single.saturated_fraction"] == 0 == wide["coop.saturated_fraction"]
    assert wide["gain_x"] == pytest.approx(1, abs=0.05)
    assert wide["gain_y"] == pytest.approx(1, abs=0.05)
    # ... at the 2nd-order servo model's lag (eq. 3.9, no torque limit)
    from planners.locus import s_locus
    from sim.arm_metrics import arm_metrics
    from twinrig.rigs import load
    from twinrig.pipeline import play
    from twinrig.study.arms import ArmsStudyParams, arms_scene

    plan = equal_time_plans()["single"]
    p = ArmsStudyParams(4.0)
    rig = load("arms")
    m = arm_metrics(plan, play(rig, plan, scene=arms_scene(p)), p.dual(), s_locus()).as_dict()
    assert wide["single.max_err_x"] == pytest.approx(m["model2.max_err_x"], rel=0.05)


def test_table_columns(tiny: Tiny) -> None:
    st, out, _ = tiny
    tab = read_table(out)
    assert list(tab) == columns(st)
    assert list(tab)[:2] == ["point", "rig.force_margin"]
    assert set(TINY["study"]["metrics"]) <= set(tab)
    assert tab["rig.force_margin"] == [1.2, 1.5, 4.0]


@pytest.mark.parametrize("axis, key", [
    ({"name": "model.K_L", "relative": [-0.5, 0.5], "points": 2}, "vary[0].name"),
    ({"name": "rig.force_margin", "unit": "N·m", "range": [1.0, 2.0], "points": 2},
     "vary[0].unit"),
    ({"name": "rig.force_margin", "unit": "", "range": [0.5, 2.0], "points": 2}, "vary[0]"),
])
def test_bad_arms_keys_are_one_line_errors(axis: dict[str, Any], key: str) -> None:
    with pytest.raises(ParameterError) as e:
        parse_study({**TINY, "vary": [axis]})
    msg = str(e.value)
    assert "\n" not in msg and repr(key) in msg
