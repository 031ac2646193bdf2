"""twinrig/tables: Table 3.2 and Table 4.3, computed by their own modules and printed by
``twinrig compare``. The planners behind them are tested elsewhere (and their figures are
golden values of ``twinrig regress``); here the tables' own arithmetic and rendering, with
stand-in plans whose numbers are known."""

from __future__ import annotations

import argparse
import json
import types

import pytest

from planners.coop_trajectory import A_MAX_C, V_MAX_C
from planners.locus import v_locus
from twinrig.rigs import arms, gantry
from twinrig.tables import table_3_2 as t32
from twinrig.tables import table_4_3 as t43

TIMES = {"single": 0.8, "thesis-single": 1.0, "thesis": 0.62, "optimal": 0.6}


def _fake_gantry_plans(monkeypatch):
    """make_plan → a stand-in whose duration per planner is TIMES (scaled ×2 on the V)."""
    calls = []

    def make_plan(locus, planner, rig, fairness=None, n_grid=3000):
        calls.append((planner, rig.a.a_max, fairness))
        k = 2.0 if rig.a.a_max == 0.5 else 1.0
        return types.SimpleNamespace(duration=TIMES[planner] * k, metrics={
            "fairness_min": 0.4, "fairness_max": 0.6, "fold_backs": 3 if "thesis" in planner else None})

    monkeypatch.setattr(gantry, "make_plan", make_plan)
    return calls


def test_table_4_3_ratios_and_cases(monkeypatch):
    calls = _fake_gantry_plans(monkeypatch)
    r = t43.table_4_3(fairness=None)
    assert list(r) == list(t43.CASES) == ["s", "v"]
    assert [c[:2] for c in calls] == [(p, a) for _, _, a in t43.CASES.values() for p in TIMES]
    for key in r:
        assert list(r[key]) == ["single", "thesis-single", "thesis", "optimal"]
        for p, t in TIMES.items():
            assert r[key][p]["ratio_to_single"] == pytest.approx(t / 0.8, rel=1e-15)
            assert r[key][p]["ratio_to_optimum"] == pytest.approx(t / 0.6, rel=1e-15)
    assert r["v"]["optimal"]["time"] == 1.2 and r["s"]["thesis"]["fold_backs"] == 3


def test_compare_gantry_prints_the_rendered_table_and_writes_it(monkeypatch, capsys, tmp_path):
    _fake_gantry_plans(monkeypatch)
    p = argparse.ArgumentParser()
    gantry.RIG.add_compare_arguments(p)
    out = tmp_path / "t.json"
    assert gantry.RIG.compare(p.parse_args(["--fairness", "off", "--json", str(out)])) == 0
    printed = capsys.readouterr().out.splitlines()
    table = json.loads(out.read_text())
    assert printed == "\n".join(t43.render(table)).splitlines()
    assert printed[0].startswith("Table 4.3")
    assert "S-locus, 1 m/s² per axis" in printed and "V-locus, 0.5 m/s² per axis" in printed
    row = next(ln for ln in printed if ln.strip().startswith("cooperative, thesis planner"))
    assert row.split()[3:6] == ["0.620", "0.775", "1.033"]    # time, / single, / optimum


def test_two_stage_spec_scales_both_cooperative_limits():
    s = t32.two_stage_spec(1.25, ee_speed_max=V_MAX_C, node_budget=300, locus=v_locus())
    assert (s.v_max, s.a_max) == (V_MAX_C * 1.25, A_MAX_C * 1.25)
    assert (s.ee_speed_max, s.node_budget) == (V_MAX_C, 300)
    assert s.locus.describe() == v_locus().describe()
    assert t32.two_stage_spec().locus.describe()["name"] == "s"
    assert arms.two_stage_plan is t32.two_stage_plan           # bench/bench_arms.py's import
    assert arms.fastest_cooperative is t32.fastest_cooperative


def test_fastest_cooperative_bisects_on_what_decomposes(monkeypatch, tmp_path):
    # a stand-in planner that decomposes every factor up to 1.3: the bisection between 1 and
    # 2 converges on it from below, and the result is cached by its key
    from models.errors import InfeasibleError

    import dataclasses

    import planners.two_stage_fastest as fastest
    from planners.coop_trajectory import V_MAX_C

    @dataclasses.dataclass(frozen=True)
    class StandInPlan:
        duration: float
        metrics: dict
        params: dict

    @dataclasses.dataclass(frozen=True)
    class StandInResult:
        plan: StandInPlan

    tried = []

    def plan_two_stage(spec):       # the bisection is the one of `plan arms --fastest`
        factor = spec.v_max / V_MAX_C
        assert spec.ee_speed_max == V_MAX_C and spec.node_budget == 50
        tried.append(factor)
        if factor > 1.3 + 1e-12:
            raise InfeasibleError("too fast")
        return StandInResult(StandInPlan(duration=2.0 / factor, metrics={}, params={}))

    monkeypatch.setattr(fastest, "plan_two_stage", plan_two_stage)
    cache = tmp_path / "fc.json"
    fc = t32.fastest_cooperative(iterations=10, node_budget=50, cache=cache)
    assert 1.3 - 1 / 2 ** 10 <= fc["factor"] <= 1.3
    assert fc["plan_duration"] == pytest.approx(2.0 / fc["factor"])
    assert [f for f, ok in fc["attempts"]][:2] == [1.0, 2.0]
    assert all(ok == (f <= 1.3) for f, ok in fc["attempts"])
    n = len(tried)
    assert t32.fastest_cooperative(iterations=10, node_budget=50, cache=cache) == \
        json.loads(json.dumps(fc))
    assert len(tried) == n                                     # from the cache
    t32.fastest_cooperative(iterations=9, node_budget=50, cache=cache)
    assert len(tried) > n                                      # another key: planned again


def test_table_3_2_renders_ours_beside_the_thesis():
    row = {"duration": 2.5, "spec_duration": 2.4, "peak_acc_knot": 0.3, "peak_acc_sample": 0.9,
           "max_err_x": 2e-3, "max_err_y": 1e-3, "max_contour_error": 5e-4,
           "model2.max_err_x": 2.3e-3, "model2.max_err_y": 2.2e-3, "saturated_fraction": 0.25}
    r = {k: dict(row) for k in ("equal.single", "equal.coop", "min.single_appendix_e",
                                "min.single_appendix_e_literal", "min.single_optimal",
                                "min.coop")}
    r["fastest_coop"] = {"factor": 1.125}
    lines = t32.render(r)
    assert lines[0] == "Table 3.2 — ours (thesis)"
    err_x = next(ln for ln in lines if ln.startswith("equal time: max err X"))
    assert err_x.split()[-4:] == ["2.00", f"({t32.THESIS['mono_err_x'] * 1e3:.1f})", "2.00",
                                  f"({t32.THESIS['coop_err_x'] * 1e3:.1f})"]
    assert any("1.1250" in ln for ln in lines if "fastest factor" in ln)
    assert any("25.0" in ln for ln in lines if "force limit" in ln)
