"""`twinrig run` on both backends writes the same kind of run folder (SPEC.md §3)."""

from __future__ import annotations

import numpy as np
import pytest

from hw.rigs import rig_spec
from hw.runner import preflight, RunOptions
from hw.testing import emulator_thread
from models.errors import ParameterError
from models.signal import ChebyshevLowPass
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
    # measured velocities are filtered: the belt's velocity spike is not quantisation noise
    # (one pulse per sample is 6.1 rad/s; unfiltered, the emulated spike read 3.03 rad/s)
    pulse_per_sample = 2 * half_pulse / rig_spec("belt").period
    assert abs(b.metrics["velocity_spike"] - a.metrics["velocity_spike"]) <= 0.1 * pulse_per_sample


def test_run_refusals_are_user_errors(tmp_path, capsys):
    plan = plan_belt(BeltMoveSpec(q_to=0.5))
    plan.save(tmp_path / "plan")
    assert main(["run", "arms", "--plan", str(tmp_path / "plan"), "--out", str(tmp_path / "o")]) == 2
    assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", "tcp://x",
                 "--out", str(tmp_path / "o")]) == 2
    assert "udp://HOST:PORT" in capsys.readouterr().err


@pytest.fixture()
def belt_plan_dir(tmp_path):
    plan_belt(BeltMoveSpec(q_to=0.5)).save(tmp_path / "plan")
    return tmp_path / "plan"


@pytest.mark.parametrize("option, value, message", [
    ("--lowpass", "5000", "must be < the Nyquist frequency 4000 Hz"),
    ("--lowpass", "4000", "must be < the Nyquist frequency 4000 Hz"),
    ("--lowpass", "0", "--lowpass must be > 0 Hz"),
    ("--lowpass", "nan", "--lowpass must be finite"),
    ("--settle", "-1", "--settle must be >= 0 s"),
    ("--settle", "inf", "--settle must be finite"),
    ("--feedback-timeout", "0", "--feedback-timeout must be > 0 s"),
    ("--feedback-timeout", "nan", "--feedback-timeout must be finite"),
])
@pytest.mark.parametrize("backend", ["sim", "udp"])
def test_bad_run_options_are_refused_before_anything_moves(option, value, message, backend,
                                                          belt_plan_dir, tmp_path, capsys):
    """Same refusal on both backends; on UDP the rig never hears a datagram and no run
    folder is made (the review: --lowpass 5000 used to play the whole plan first)."""
    out = tmp_path / "out"
    with emulator_thread(rig_spec("belt")) as emu:
        url = "sim" if backend == "sim" else f"udp://{emu.address[0]}:{emu.address[1]}"
        rc = main(["run", "belt", "--plan", str(belt_plan_dir), "--backend", url,
                   "--out", str(out), option, value, "--no-record"])
        assert emu.stats.received == 0
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "internal error" not in err
    assert not out.exists()


def test_lowpass_on_sim_is_said_to_be_ignored(belt_plan_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "belt", "--plan", str(belt_plan_dir), "--backend", "sim", "--out",
                 str(out), "--lowpass", "50", "--no-record"]) == 0
    err = capsys.readouterr().err
    assert "--lowpass 50 is not applied on --backend sim" in err and "exact" in err
    assert "was not applied" in Run.load(out).meta["derivatives"]


def test_default_cutoff_is_refused_not_clipped():
    """A rig whose default cut-off is not below Nyquist is refused, naming the default."""
    from dataclasses import replace
    spec = replace(rig_spec("belt"), lowpass_hz=5000.0)
    plan = plan_belt(BeltMoveSpec(q_to=0.5))
    with pytest.raises(ParameterError, match="default low-pass cut-off .* Nyquist .* got 5000 Hz"):
        preflight(plan, spec)
    # the simulator's exact derivatives do not use it: nothing to refuse
    assert preflight(plan, spec, exact_derivatives=True).lowpass is None
    # a valid explicit filter is the one applied
    pf = preflight(plan, spec, RunOptions(lowpass=ChebyshevLowPass(200.0)))
    assert pf.lowpass.cutoff_hz == 200.0 and not pf.lowpass_ignored


def test_measured_run_too_short_for_the_filter_is_refused_before_it_moves():
    from planners.plan import Plan
    ts = 125e-6
    t = np.arange(10) * ts
    plan = Plan("belt", "test", t, {"belt.motor": np.zeros(10)}, ("belt.motor",), ts)
    with pytest.raises(ParameterError, match="measured run of 10 samples"):
        preflight(plan, rig_spec("belt"))
    preflight(plan, rig_spec("belt"), exact_derivatives=True)
    causal = RunOptions(lowpass=ChebyshevLowPass(100.0, zero_phase=False))
    assert preflight(plan, rig_spec("belt"), causal).lowpass.zero_phase is False


@pytest.mark.parametrize("port", ["70000", "-1", "65536"])
def test_emulate_bad_port_is_a_clear_error(port, capsys):
    assert main(["emulate", "belt", "--port", port]) == 2
    err = capsys.readouterr().err
    assert "--port must be a whole number in 0–65535" in err and port in err


@pytest.mark.parametrize("option, value, message", [
    ("--max-wall", "0", "--max-wall must be > 0 s"),
    ("--sessions", "0", "--sessions must be a whole number >= 1"),
    ("--link-timeout", "nan", "--link-timeout must be finite"),
    ("--dry-timeout", "-1", "--dry-timeout must be > 0 s"),
])
def test_emulate_bad_options_are_clear_errors(option, value, message, capsys):
    assert main(["emulate", "belt", "--port", "0", option, value]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("value, message", [
    ("nan", "must be finite (pulse/rad), got nan"),
    ("inf", "must be finite (pulse/rad), got inf"),
    ("-3", "must be > 0 pulse/rad, got -3"),
])
def test_export_bad_conversion_factor(value, message, belt_plan_dir, tmp_path, capsys):
    assert main(["export", "--plan", str(belt_plan_dir), "--units", "pulses",
                 "--cf", f"belt.motor={value}", "--out", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert "conversion factor of belt.motor" in err and message in err

