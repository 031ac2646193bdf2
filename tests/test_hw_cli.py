"""`twinrig run` on both backends writes the same kind of run folder (docs/readings.md §3)."""

from __future__ import annotations

import numpy as np
import pytest

from hw.rigs import rig_spec
from hw.runner import preflight, RunOptions
from hw import protocol as P
from hw.testing import emulator_thread, write_test_key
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
    key = write_test_key(tmp_path)
    with emulator_thread(rig_spec("belt")) as emu:
        host, port = emu.address
        assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend",
                     f"udp://{host}:{port}", "--out", str(tmp_path / "udp"),
                     "--key", str(key)]) == 0
    a, b = Run.load(tmp_path / "sim"), Run.load(tmp_path / "udp")
    for f in ("run.csv", "metrics.json", "run.rrd", "run.log.jsonl"):
        assert (tmp_path / "sim" / f).is_file() and (tmp_path / "udp" / f).is_file()
    assert set(a.columns()) <= set(b.columns()) | {"belt.motor.force"}
    assert "belt.reference" in a.extra and "belt.reference" in b.extra
    assert a.n == b.n
    half_pulse = 0.5 / rig_spec("belt").encoder("belt.motor").counts_per_unit
    assert np.abs(a.position("belt.motor") - b.position("belt.motor")).max() <= half_pulse + 1e-12
    # a measured run adds what encoder quantisation alone reads (sim.belt_metrics)
    from sim.belt_metrics import MEASURED_ONLY
    assert set(b.metrics) == set(a.metrics) | set(MEASURED_ONLY)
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
    ("--feedback-timeout", "0", "--feedback-timeout must lie in [0.01, 60] s, got 0"),
    ("--feedback-timeout", "1e9", "--feedback-timeout must lie in [0.01, 60] s"),
    ("--feedback-timeout", "nan", "--feedback-timeout must be finite"),
    ("--approach-speed", "0", "--approach-speed must lie in (0, 1]"),
    ("--key", "/nonexistent/key", "key file '/nonexistent/key' cannot be read"),
])
@pytest.mark.parametrize("backend", ["sim", "udp"])
def test_bad_run_options_are_refused_before_anything_moves(option, value, message, backend,
                                                          belt_plan_dir, tmp_path, capsys):
    """Same refusal on both backends; on UDP the rig never hears a datagram and no run
    folder is made (the review: --lowpass 5000 used to play the whole plan first)."""
    out = tmp_path / "out"
    if option == "--key" and backend == "sim":
        value, message = str(write_test_key(tmp_path)), "apply to udp:// backends"
    key = [] if option == "--key" or backend == "sim" else ["--key", str(write_test_key(tmp_path))]
    with emulator_thread(rig_spec("belt")) as emu:
        url = "sim" if backend == "sim" else f"udp://{emu.address[0]}:{emu.address[1]}"
        rc = main(["run", "belt", "--plan", str(belt_plan_dir), "--backend", url,
                   "--out", str(out), option, value, "--no-record", *key])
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
    ("--supervision-timeout", "nan", "--supervision-timeout must be finite"),
    ("--supervision-timeout", "1e9", "--supervision-timeout must lie in [0.005, 2] s"),
    ("--supervision-timeout", "1e-9", "--supervision-timeout must lie in [0.005, 2] s"),
    ("--dry-timeout", "-1", "--dry-timeout must lie in [0.01, 10] s"),
    ("--max-lateness", "5", "--max-lateness must lie in [0.001, 1] s"),
    ("--initial", "1,2", "--initial needs 1 values"),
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



def test_emulate_needs_a_key_unless_told_and_never_insecure_off_loopback(tmp_path, capsys):
    assert main(["emulate", "belt", "--port", "0", "--max-wall", "0.1"]) == 2
    assert "no key" in capsys.readouterr().err
    assert main(["emulate", "belt", "--host", "0.0.0.0", "--port", "0", "--insecure-loopback",
                 "--max-wall", "0.1"]) == 2
    assert "only allowed on loopback" in capsys.readouterr().err
    loose = tmp_path / "loose.key"
    loose.write_text("00" * 32)
    loose.chmod(0o644)
    assert main(["emulate", "belt", "--port", "0", "--key", str(loose), "--max-wall", "0.1"]) == 2
    assert "must not be readable or writable by group or others" in capsys.readouterr().err


def test_keygen_writes_a_private_key_and_never_overwrites(tmp_path, capsys):
    k = tmp_path / "rig.key"
    assert main(["keygen", str(k)]) == 0
    assert (k.stat().st_mode & 0o777) == 0o600 and len(P.load_key(k)) == 32
    assert main(["keygen", str(k)]) == 2
    assert "exists" in capsys.readouterr().err


def test_run_refuses_a_plan_away_from_the_rig_and_approach_moves_it_there(tmp_path, capsys):
    """The emulated arms stand away from the plan's start: refused by the adapter
    (nothing sent beyond the handshake, nothing played); with --approach the rig is moved
    there first (shown, logged in approach/), then the plan runs."""
    from planners.plan import Plan
    from twinrig.cli import main as twinrig
    spec = rig_spec("arms")
    key = write_test_key(tmp_path)
    assert twinrig(["plan", "arms", "--planner", "two-stage", "--out", str(tmp_path / "plan")]) == 0
    p = Plan.load(tmp_path / "plan")
    start = p.commands()[0]
    elsewhere = start + np.array([0.05, -0.04, 0.03, 0.02])
    with emulator_thread(spec, initial=elsewhere) as emu:
        home = emu.held.copy()
        url = f"udp://{emu.address[0]}:{emu.address[1]}"
        args = ["run", "arms", "--plan", str(tmp_path / "plan"), "--backend", url,
                "--key", str(key), "--no-record", "--settle", "0.1"]
        assert main([*args, "--out", str(tmp_path / "refused")]) == 2
        err = capsys.readouterr().err
        assert "A.alpha" in err and "stands at" in err and "--approach" in err
        assert emu.stats.samples_played == 0
        assert main([*args, "--out", str(tmp_path / "ok"), "--approach", "--yes"]) == 0
        err = capsys.readouterr().err
        assert "approach:" in err and "A.alpha" in err
        assert np.abs(emu.held - p.commands()[-1]).max() < 1e-12
    assert (tmp_path / "ok" / "approach" / "run.log.jsonl").is_file()
    ap = Plan.load(tmp_path / "ok" / "approach")
    assert np.array_equal(ap.commands()[0], home) and np.array_equal(ap.commands()[-1], start)
    run = Run.load(tmp_path / "ok")
    assert run.n > p.n


def test_reset_clears_a_latched_rig_and_says_what_it_was(tmp_path, capsys):
    key = write_test_key(tmp_path)
    with emulator_thread(rig_spec("belt")) as emu:
        emu.latch.trip(P.Reason.ESTOP, "adapter: operator e-stop")
        url = f"udp://{emu.address[0]}:{emu.address[1]}"
        plan_belt(BeltMoveSpec(q_to=0.2)).save(tmp_path / "plan")
        assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", url,
                     "--key", str(key), "--out", str(tmp_path / "o"), "--no-record"]) == 2
        err = capsys.readouterr().err
        assert "latched ESTOP" in err and "twinrig reset belt" in err
        assert main(["reset", "belt", "--backend", url, "--key", str(key)]) == 0
        assert "cleared latched ESTOP: adapter: operator e-stop" in capsys.readouterr().out
        assert not emu.latch.latched
        assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", url,
                     "--key", str(key), "--out", str(tmp_path / "o"), "--no-record"]) == 0


def test_a_realtime_run_reports_the_rigs_late_ticks(tmp_path, capsys):
    from hw.emulator import EmulatorOptions
    import json
    key = write_test_key(tmp_path)
    plan_belt(BeltMoveSpec(q_to=0.2)).save(tmp_path / "plan")
    with emulator_thread(rig_spec("belt"), realtime=True,
                         options=EmulatorOptions(max_lateness=1.0)) as emu:
        url = f"udp://{emu.address[0]}:{emu.address[1]}"
        assert main(["run", "belt", "--plan", str(tmp_path / "plan"), "--backend", url,
                     "--key", str(key), "--out", str(tmp_path / "o"), "--no-record",
                     "--settle", "0"]) == 0
        ticks = emu.lateness.count
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())["metrics"]
    for k in ("rig_late_ticks", "rig_late_p99_s", "rig_late_worst_s"):
        assert k in m and k in out
    assert 0 <= m["rig_late_ticks"] <= ticks and m["rig_late_worst_s"] >= m["rig_late_p99_s"]


def test_a_log_that_fails_mid_run_is_a_controlled_stop_naming_the_file(tmp_path, monkeypatch):
    """The adapter's own run log fails (disk full) after some samples: the run stops with
    reason LOG naming the file, and the rig is told to stop."""
    from hw import runlog
    from hw.runner import RunStopped, run_plan
    from hw.testing import adapter
    real = runlog.RunLogWriter.samples_batch
    calls = []

    def failing(self, *a, **kw):
        calls.append(1)
        if len(calls) > 5:
            self._fail("write", OSError(28, "No space left on device"))
        return real(self, *a, **kw)
    monkeypatch.setattr(runlog.RunLogWriter, "samples_batch", failing)
    with emulator_thread(rig_spec("belt")) as emu:
        with adapter(rig_spec("belt"), emu.address) as act, pytest.raises(RunStopped) as ei:
            run_plan(plan_belt(BeltMoveSpec(q_to=5.0)), act, log=tmp_path / "a.jsonl")
        assert emu.stats.stops and emu.stats.stops[0][0] == "REQUESTED"
    assert ei.value.reason.name == "LOG" and "a.jsonl" in str(ei.value)
    assert "No space left on device" in str(ei.value)
