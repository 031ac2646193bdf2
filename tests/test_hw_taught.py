"""Taught-data export: SI and absolute pulses rounded from the exact value (eq. C.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hw.rigs import rig_spec
from hw.taught import read_taught, to_taught, write_taught
from planners.belt import BeltMoveSpec, plan_belt
from planners.plan import Plan
from twinrig.commands_hw import main


def test_pulses_are_rounded_absolute_counts(tmp_path):
    p = plan_belt(BeltMoveSpec(q_to=1.0))
    spec = rig_spec("belt")
    d = to_taught(p, spec, "pulses")
    cf = 8192 / (2 * math.pi)
    exact = p["belt.motor"] * cf
    assert d.values.dtype == np.int64
    assert np.all(np.abs(d.values[:, 0] - exact) <= 0.5)
    # no accumulation: summing rounded increments would drift; absolute counts do not
    assert d.values[-1, 0] == round(1.0 * cf)
    write_taught(d, tmp_path / "t.csv", p, spec)
    meta, header, data = read_taught(tmp_path / "t.csv")
    assert header == ["k", "t", "belt.motor"] and meta["units"] == "pulses"
    assert np.array_equal(data[:, 2].astype(np.int64), d.values[:, 0])
    assert data[1, 1] == pytest.approx(p.ts)


def test_arms_use_gear_160_and_overrides():
    ts = 2e-3
    t = np.arange(5) * ts
    cols = {j: np.full(5, 0.1 * (i + 1)) for i, j in enumerate(("A.alpha", "A.beta", "B.alpha", "B.beta"))}
    p = Plan("arms", "test", t, cols, tuple(cols), ts)
    spec = rig_spec("arms")
    d = to_taught(p, spec, "pulses", {"A.alpha": 1000.0})
    assert d.values[0, 0] == 100
    assert d.values[0, 1] == round(0.2 * 8192 * 160 / (2 * math.pi))
    with pytest.raises(Exception, match="unknown joints"):
        to_taught(p, spec, "pulses", {"C.gamma": 1.0})


def test_cli_export_si(tmp_path):
    p = plan_belt(BeltMoveSpec(q_to=0.5))
    p.save(tmp_path / "plan")
    rc = main(["export", "--plan", str(tmp_path / "plan"), "--format", "taught", "--units", "si",
               "--out", str(tmp_path / "taught.csv")])
    assert rc == 0
    _, header, data = read_taught(tmp_path / "taught.csv")
    assert np.array_equal(data[:, 2], p["belt.motor"])
    assert main(["export", "--plan", str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 2
