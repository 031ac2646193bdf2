"""`twinrig run` on both backends writes the same kind of run folder (SPEC.md §3)."""

from __future__ import annotations

import numpy as np

from hw.rigs import rig_spec
from hw.testing import emulator_thread
from planners.belt import BeltMoveSpec, plan_belt
from sim.run import Run
from twinrig.commands_hw import main


def test_run_on_sim_and_emulator_gives_the_same_folder(tmp_path):
    plan = plan_belt(BeltMoveSpec(q_to=0.5))
    plan.save(tmp_path / "plan")
    assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", "sim",
                 "--out", str(tmp_path / "sim")]) == 0
    with emulator_thread(rig_spec("belt")) as emu:
        host, port = emu.address
        assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend",
                     f"udp://{host}:{port}", "--out", str(tmp_path / "udp")]) == 0
    a, b = Run.load(tmp_path / "sim"), Run.load(tmp_path / "udp")
    for f in ("run.csv", "metrics.json", "run.rrd", "run.log.jsonl"):
        assert (tmp_path / "sim" / f).is_file() and (tmp_path / "udp" / f).is_file()
    assert set(a.columns()) <= set(b.columns()) | {"belt.motor.force"}
    assert "belt.reference" in a.extra and "belt.reference" in b.extra
    assert a.n == b.n
    half_pulse = 0.5 / rig_spec("belt").encoder("belt.motor").counts_per_unit
    assert np.abs(a.position("belt.motor") - b.position("belt.motor")).max() <= half_pulse + 1e-12
    assert set(a.metrics) == set(b.metrics)


def test_run_refusals_are_user_errors(tmp_path, capsys):
    plan = plan_belt(BeltMoveSpec(q_to=0.5))
    plan.save(tmp_path / "plan")
    assert main(["run", "arms", "--plan", str(tmp_path / "plan"), "--out", str(tmp_path / "o")]) == 2
    assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", "tcp://x",
                 "--out", str(tmp_path / "o")]) == 2
    assert "udp://HOST:PORT" in capsys.readouterr().err
