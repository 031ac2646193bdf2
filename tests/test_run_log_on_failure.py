"""Every run's log survives its failure, and every log the project writes says the same about
where it came from.

- ``twinrig run`` that fails before or during the session (a UDP port nobody answers, with or
  without ``--approach``; a CAN bus without drives; the simulator failing or interrupted
  mid-run) leaves ``run.log.jsonl`` with the header (backend, peer, when, versions: the
  fields of :func:`hw.runlog.log_header`), the attempt's events and an ``abort`` naming why;
- bad arguments leave no folder at all;
- the run log, the UDP emulator's log and the emulated drives' log carry the same header
  fields (:data:`hw.runlog.HEADER_FIELDS`), from one helper; ``emulate --bus --log`` refuses
  a file that is not a log before any work, as ``emulate --log`` does.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest

from hw.runlog import HEADER_FIELDS, read_log
from models.provenance import software_versions
from twinrig.cli import main as twinrig

RUN_LOG = "run.log.jsonl"


def run_cli(capsys, *args) -> tuple[int, str, str]:
    rc = twinrig([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def belt_plan(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plans") / "belt"
    assert twinrig(["plan", "belt", "--to", "0.05", "--out", str(d)]) == 0
    return d


@pytest.fixture(scope="module")
def gantry_plan(tmp_path_factory) -> Path:
    from hw.canopen_testing import smooth_plan
    from hw.rigs import rig_spec

    d = tmp_path_factory.mktemp("plans") / "gantry"
    smooth_plan(rig_spec("gantry"), n=200).save(d)
    return d


def _silent_port() -> int:
    """A loopback UDP port nobody listens on (bound, read, closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _common_header(header: dict) -> None:
    for k in HEADER_FIELDS:
        assert k in header, f"header has {k!r}"
    assert header["versions"] == software_versions()
    assert header["started"].endswith("+00:00") and header["pid"] > 0


def _events(log) -> list[str]:
    return [e["what"] for e in log.events]


@pytest.mark.parametrize("approach", [False, True])
def test_a_rig_nobody_answers_leaves_the_log_of_the_attempt(belt_plan, tmp_path, capsys,
                                                            approach):
    port = _silent_port()
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--backend",
                         f"udp://127.0.0.1:{port}", "--insecure-loopback", "--out", out,
                         *(["--approach", "--yes"] if approach else []))
    assert rc == 2
    assert err.splitlines()[-1].startswith("twinrig: error: no authentic answer from a rig at "
                                           f"udp://127.0.0.1:{port}")
    assert f"note: the run log {str(out / RUN_LOG)!r}" in err
    log = read_log(out / RUN_LOG)
    _common_header(log.header)
    h = log.header
    assert h["role"] == "adapter" and h["backend"] == f"udp://127.0.0.1:{port}"
    assert h["peer"] == f"127.0.0.1:{port}" and h["authenticated"] is False
    assert h["planner"] == "trapezoid+compensator" and h["samples"] > 0
    assert isinstance(h["argv"], list) and h["host"]
    assert _events(log) == ["configure", "abort"] and log.k.size == 0
    assert "ConnectionFailed: no authentic answer" in log.event("abort")["error"]
    assert log.event("abort")["wall"] >= h["started_wall"]
    assert sorted(p.name for p in out.iterdir()) == [RUN_LOG], "nothing else: nothing ran"


def test_a_bus_without_drives_leaves_the_log_of_the_attempt(gantry_plan, tmp_path, capsys):
    pytest.importorskip("canopen")
    bus = f"canopen://virtual/twinrig-test-{tmp_path.name}"
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", "gantry", "--plan", gantry_plan, "--backend", bus,
                         "--out", out)
    assert rc == 2 and "does not answer" in err.splitlines()[-1], err
    log = read_log(out / RUN_LOG)
    _common_header(log.header)
    h = log.header
    assert h["backend"].startswith(bus) and h["bus"] == h["backend"]
    from hw.rigs import canopen_node_ids, rig_spec
    assert h["nodes"] == canopen_node_ids(rig_spec("gantry"))   # the rig's map, no --node-ids
    assert "CiA 402 drives" in h["peer"] and "node" in h["peer"]
    assert _events(log) == ["configure", "abort"]
    assert "does not answer" in log.event("abort")["error"]


def _failing_read(real, n: int, exc: BaseException):
    """SimActuators._read that fails on its ``n``-th call (after samples were measured)."""
    calls = [0]

    def read(act, timeout):
        calls[0] += 1
        if calls[0] >= n:
            raise exc
        return real(act, timeout)
    return read


@pytest.mark.parametrize("exc, rc_want", [
    ("simulation", 2),
    (KeyboardInterrupt(), 130),
])
def test_a_simulated_run_that_fails_midway_keeps_its_log(belt_plan, tmp_path, capsys,
                                                        monkeypatch, exc, rc_want):
    from hw.sim_backend import SimActuators
    from sim.scene import SimulationError

    if exc == "simulation":
        exc = SimulationError("MuJoCo warning: bad acceleration at t = 0.01 s")
    monkeypatch.setattr(SimActuators, "_read", _failing_read(SimActuators._read, 3, exc))
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--backend", "sim",
                         "--out", out, "--no-record")
    assert rc == rc_want, err
    log = read_log(out / RUN_LOG)
    _common_header(log.header)
    assert log.header["backend"] == "sim" and "MuJoCo simulator" in log.header["peer"]
    assert _events(log)[:3] == ["configure", "configured", "start"]
    assert _events(log)[-1] == "abort" and _events(log).count("abort") == 1
    assert type(exc).__name__ in log.event("abort")["error"]
    assert log.k.size > 0 and np.array_equal(log.k, np.arange(log.k.size)), "samples so far"
    assert not (out / "run.csv").exists()


@pytest.mark.parametrize("args", [
    ["--backend", "sim", "--feedback-timeout", "0"],
    ["--backend", "udp://127.0.0.1:notaport", "--insecure-loopback"],
    ["--backend", "udp://127.0.0.1:9", "--key", "MISSING_KEY"],
    ["--backend", "sim", "--node-ids", "belt.motor=1"],
    ["--backend", "sim", "--lowpass", "1e9"],
    ["--backend", "canopen://virtual/x"],          # the belt's 125 µs cycle: over the bus budget
])
def test_bad_arguments_leave_no_folder(belt_plan, tmp_path, capsys, args):
    out = tmp_path / "new" / "run"
    args = [str(tmp_path / "missing.key") if a == "MISSING_KEY" else a for a in args]
    rc, _, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--out", out, *args)
    assert rc == 2 and err.splitlines()[-1].startswith("twinrig: error: "), err
    assert not (tmp_path / "new").exists(), "no folder for a run that was never attempted"


def test_a_run_that_ends_well_logs_the_attempt_before_the_run(belt_plan, tmp_path, capsys):
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--backend", "sim",
                         "--out", out, "--no-record")
    assert rc == 0, err
    log = read_log(out / RUN_LOG)
    assert _events(log) == ["configure", "configured", "start", "end"]
    assert log.k.size == log.header["samples"]


def test_a_refused_run_and_an_approach_are_in_the_runs_log(belt_plan, tmp_path, capsys):
    """The rig stands away from the plan's start: the refusal is the log's abort; with
    --approach the run's log holds the approach (its samples in approach/) and the run."""
    from hw.rigs import rig_spec
    from hw.testing import emulator_thread, write_test_key

    key = write_test_key(tmp_path)
    with emulator_thread(rig_spec("belt"), initial=np.array([0.3])) as emu:
        args = ["run", "belt", "--plan", belt_plan, "--backend",
                f"udp://{emu.address[0]}:{emu.address[1]}", "--key", key, "--no-record",
                "--settle", "0.01"]
        rc, _, err = run_cli(capsys, *args, "--out", tmp_path / "refused")
        assert rc == 2 and "stands at" in err, err
        log = read_log(tmp_path / "refused" / RUN_LOG)
        assert _events(log) == ["configure", "configured", "abort"] and log.k.size == 0
        assert "stands at" in log.event("abort")["error"] and log.header["authenticated"]
        rc, _, err = run_cli(capsys, *args, "--out", tmp_path / "ok", "--approach", "--yes")
        assert rc == 0, err
    log = read_log(tmp_path / "ok" / RUN_LOG)
    assert _events(log) == ["configure", "configured", "approach", "approach done",
                            "configure", "configured", "start", "end"]
    ap = log.event("approach")
    assert ap["held"] == [0.3] and Path(ap["log"]) == tmp_path / "ok" / "approach" / RUN_LOG
    assert read_log(ap["log"]).event("end") is not None


# ---------------------------------------------------------------------------- one header
def test_the_emulators_logs_carry_the_same_header(tmp_path):
    from hw.rigs import rig_spec
    from hw.testing import adapter, emulator_thread

    spec = rig_spec("belt")
    with emulator_thread(spec, log=tmp_path / "emu.jsonl") as emu:
        with adapter(spec, emu.address) as act:
            act.configure()
            # configure() returns once it has sent the heartbeat that proves the key; the
            # emulator begins the session (and its log) when that datagram is read, which on a
            # loaded machine can come after the emulator was told to stop (a CI run failed so)
            deadline = time.monotonic() + 10.0
            while emu.s is None and time.monotonic() < deadline:
                time.sleep(0.005)
    udp = read_log(tmp_path / "emu.jsonl").header
    _common_header(udp)
    assert udp["role"] == "emulator" and udp["peer"][0] == "127.0.0.1"

    pytest.importorskip("canopen")
    from hw.canopen_bus import parse_canopen_url
    from hw.canopen_emulator import EmulatedDrives
    from hw.rigs import canopen_node_ids

    g = rig_spec("gantry")
    drives = EmulatedDrives(g, parse_canopen_url(f"canopen://virtual/hdr-{tmp_path.name}"),
                            canopen_node_ids(g), log=tmp_path / "drives.jsonl")
    try:
        drives._open_log()    # what the first enabled drive does
    finally:
        drives.close()
    can = read_log(tmp_path / "drives.jsonl").header
    _common_header(can)
    assert can["role"] == "canopen drives" and len(can["nodes"]) == 4
    common = set(HEADER_FIELDS) | {"rig", "joints", "channels", "period", "peer"}
    assert common <= set(udp) and common <= set(can)


def test_emulate_bus_log_refuses_a_file_that_is_not_a_log(tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    rc, out, err = run_cli(capsys, "emulate", "gantry", "--bus", "canopen://virtual/x",
                           "--log", notes, "--max-wall", "0.1")
    assert rc == 2 and err.startswith("twinrig: error: --log ") and "refusing to overwrite" in err
    assert notes.read_text() == "my notes\n" and out == "", "refused before the bus was opened"


def test_a_refused_log_path_leaves_no_folder_behind(tmp_path, monkeypatch):
    """The probe of an unwritable folder fails (as on a read-only mount, which permission
    bits do not show to root): the folders the check made are removed again."""
    import errno
    import os

    import hw.runlog as runlog
    from models.errors import ParameterError

    real_open = os.open

    def refuse_probe(path, *a, **kw):
        if ".probe-" in str(path):
            raise OSError(errno.EROFS, "Read-only file system")
        return real_open(path, *a, **kw)

    monkeypatch.setattr(runlog.os, "open", refuse_probe)
    with pytest.raises(ParameterError, match="is not writable: .*Read-only file system"):
        runlog.check_log_file(tmp_path / "a" / "b" / "run.log.jsonl", "--log")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_attempt_in_an_earlier_runs_folder_sets_that_run_aside(belt_plan, tmp_path,
                                                                         capsys):
    # the earlier run's results must not sit beside the log of an attempt that failed, and a
    # connection failure must not destroy them either: they move to previous/
    out = tmp_path / "run"
    rc, _, _ = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--out", out, "--no-record")
    assert rc == 0 and (out / "run.csv").is_file()
    first = (out / "metrics.json").read_text()
    port = _silent_port()
    rc, _, err = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--backend",
                         f"udp://127.0.0.1:{port}", "--insecure-loopback", "--out", out)
    assert rc == 2
    assert "held an earlier run" in err and "previous" in err
    assert not (out / "run.csv").exists() and not (out / "metrics.json").exists()
    assert (out / "previous" / "metrics.json").read_text() == first
    assert (out / "previous" / "run.csv").is_file()
    assert _events(read_log(out / RUN_LOG))[-1] == "abort"
    assert _events(read_log(out / "previous" / RUN_LOG))[-1] == "end"
    # and the folder is still a run folder a third attempt may use
    rc, _, _ = run_cli(capsys, "run", "belt", "--plan", belt_plan, "--out", out, "--no-record")
    assert rc == 0 and (out / "run.csv").is_file()
    assert _events(read_log(out / "previous" / RUN_LOG))[-1] == "abort"
