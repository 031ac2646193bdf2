"""--spawn never hangs: the viewer is found next to the interpreter, not started without a
display (saying what to do instead), started detached and never waited on. Fake viewers (one
that dies at once, one that never exits) stand in for Rerun's; where a hang is possible the
command runs in its own process with a timeout."""

from __future__ import annotations

import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim.viewer import find_viewer, has_display, open_viewer, web_viewer_url

ROOT = Path(__file__).resolve().parents[1]
#: Seconds a command that must not wait on its viewer may take at most (a belt plan and
#: its recording take about 3 s on a quiet machine).
CLI_TIMEOUT = 90

pytestmark = pytest.mark.skipif(os.name == "nt", reason="fake viewers are POSIX shell scripts")


def fake_viewer(folder: Path, body: str) -> Path:
    """An executable ``rerun`` in ``folder`` running the shell ``body``."""
    folder.mkdir(parents=True, exist_ok=True)
    exe = folder / "rerun"
    exe.write_text("#!/bin/sh\n" + body + "\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP)
    return exe


DIES = 'echo "Error: neither WAYLAND_DISPLAY nor WAYLAND_SOCKET nor DISPLAY is set." >&2; exit 1'
NEVER_EXITS = "exec sleep 120"


def kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def test_the_viewer_next_to_the_interpreter_comes_before_path(tmp_path):
    here = fake_viewer(tmp_path / "venv" / "bin", "exit 0")
    other = fake_viewer(tmp_path / "elsewhere", "exit 0")
    assert find_viewer(tmp_path / "venv" / "bin" / "python", str(other.parent)) == here
    assert find_viewer(tmp_path / "nothing" / "python", str(other.parent)) == other
    assert find_viewer(tmp_path / "nothing" / "python", str(tmp_path / "empty")) is None


def test_a_display_is_looked_for_except_on_macos_and_windows():
    assert not has_display({}, "linux")
    assert not has_display({"DISPLAY": ""}, "linux")
    assert has_display({"DISPLAY": ":0"}, "linux")
    assert has_display({"WAYLAND_DISPLAY": "wayland-0"}, "freebsd13")
    assert has_display({}, "darwin") and has_display({}, "win32")


def test_without_a_display_nothing_is_started_and_the_way_to_look_is_said(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"x")
    marker = tmp_path / "started"
    exe = fake_viewer(tmp_path / "bin", f"touch {marker}")
    launch = open_viewer(rrd, viewer=exe, env={"PATH": os.environ.get("PATH", "")},
                         platform="linux")
    time.sleep(0.2)
    assert not launch.started and launch.pid is None and not marker.exists()
    assert "no display" in launch.message
    assert f"rerun {rrd}" in launch.message
    assert f"{exe} --web-viewer --bind 127.0.0.1 {rrd}" in launch.message
    assert web_viewer_url() in launch.message
    assert web_viewer_url() == ("http://127.0.0.1:9090?url="
                                "rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy")


def test_a_viewer_that_dies_at_once_is_reported_with_its_reason(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"x")
    exe = fake_viewer(tmp_path / "bin", DIES)
    t0 = time.monotonic()
    launch = open_viewer(rrd, viewer=exe, env={"DISPLAY": ":77"}, platform="linux", grace=5.0)
    assert time.monotonic() - t0 < 4.0          # noticed when it died, not at the deadline
    assert not launch.started
    assert "exited at once with status 1" in launch.message
    assert "neither WAYLAND_DISPLAY" in launch.message and f"rerun {rrd}" in launch.message


def test_a_viewer_that_never_exits_is_left_running_detached(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"x")
    exe = fake_viewer(tmp_path / "bin", NEVER_EXITS)
    t0 = time.monotonic()
    launch = open_viewer(rrd, viewer=exe, env={"DISPLAY": ":77"}, platform="linux", grace=0.3)
    try:
        assert time.monotonic() - t0 < 3.0
        assert launch.started and launch.pid is not None
        assert f"pid {launch.pid}" in launch.message
        os.kill(launch.pid, 0)                     # still running
        assert os.getsid(launch.pid) == launch.pid  # in a session of its own
    finally:
        if launch.pid is not None:
            kill(launch.pid)


def test_no_viewer_anywhere_says_how_to_get_one(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"x")
    launch = open_viewer(rrd, viewer=None, env={"DISPLAY": ":0"}, platform="linux")
    if launch.viewer is None:                      # the venv has one: then this is moot
        assert "rerun-sdk" in launch.message and f"rerun {rrd}" in launch.message
    missing = open_viewer(tmp_path / "none.rrd", viewer=Path("/bin/true"))
    assert not missing.started and "no recording" in missing.message


# --------------------------------------------------------------------------- the CLI
#: Runs the CLI with the viewer looked for as if the interpreter lived in ``argv[1]`` (so that
#: the fake viewer there is the one "next to the interpreter"), argv[2:] the command line.
RUNNER = ("import sys; import sim.viewer as v; real = v.find_viewer; "
          "v.find_viewer = lambda executable=None, path_env=None: real(sys.argv[1], path_env); "
          "from twinrig.cli import main; sys.exit(main(sys.argv[2:]))")


def run_cli(bin_dir: Path, args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", RUNNER, str(bin_dir / "python"), *args],
                          cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=CLI_TIMEOUT)


def base_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    return env


def test_plan_spawn_without_rerun_writes_the_recording_and_without_display_says_so(
        tmp_path, monkeypatch, capsys):
    # without a display nothing is started, so no hang is possible: in process
    from twinrig.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    out = tmp_path / "plan"
    assert main(["plan", "belt", "--to", "0.1", "--out", str(out), "--spawn"]) == 0
    err = capsys.readouterr().err
    assert (out / "plan.rrd").is_file()
    assert "no display" in err and f"rerun {out / 'plan.rrd'}" in err
    assert "--web-viewer" in err


def test_plan_spawn_with_a_viewer_that_dies_at_once_reports_it(tmp_path):
    env = {**base_env(), "DISPLAY": ":77"}
    fake_viewer(tmp_path / "dies", DIES)
    r = run_cli(tmp_path / "dies", ["plan", "belt", "--to", "0.1", "--out", str(tmp_path / "p"),
                                    "--spawn"], env)
    assert r.returncode == 0, r.stderr            # the plan and its recording are complete
    assert (tmp_path / "p" / "plan.rrd").is_file()
    assert "exited at once with status 1" in r.stderr and "neither WAYLAND_DISPLAY" in r.stderr


def test_sim_spawn_with_a_viewer_that_never_exits_returns(tmp_path):
    from planners.belt import BeltMoveSpec, plan_belt

    plan = tmp_path / "plan"
    plan_belt(BeltMoveSpec(q_to=0.1)).save(plan)
    env = {**base_env(), "DISPLAY": ":77"}
    # twinrig returns (its output pipes closed: the viewer does not hold them) and the
    # viewer keeps running in its own session
    fake_viewer(tmp_path / "stays", NEVER_EXITS)
    r = run_cli(tmp_path / "stays", ["sim", "belt", "--plan", str(plan), "--out",
                                     str(tmp_path / "run"), "--spawn"], env)
    m = re.search(r"viewer started \(pid (\d+)\)", r.stderr)
    assert m, r.stderr
    pid = int(m.group(1))
    try:
        assert r.returncode == 0, r.stderr
        assert (tmp_path / "run" / "run.rrd").is_file()
        os.kill(pid, 0)
    finally:
        kill(pid)


def test_sim_spawn_without_the_recording_is_refused_before_any_work(tmp_path, capsys):
    from twinrig.cli import main

    # refused before the plan folder is even read (no hang possible: in process)
    code = main(["sim", "belt", "--plan", str(tmp_path / "no_plan"), "--out",
                 str(tmp_path / "run"), "--spawn", "--no-rerun"])
    assert code == 2 and "drop --no-rerun" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
