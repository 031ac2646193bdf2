"""The crash-safe run log (hw/runlog.py): start-up path check, write failures, the log-file
budget, the line format and reading back (issue 8 item 7).

How the unwritable directories really fail here, also as root (root ignores permission bits):
a path under a regular file (``ENOTDIR``/not a directory), ``/sys`` (sysfs refuses to create
files, ``EACCES`` even for root), and a read-only bind mount of a temporary directory
(``EROFS``) where the process may mount; ``chmod 0o555`` only where not root.
A full disk is ``/dev/full``: every write there fails with ``ENOSPC``.
"""

from __future__ import annotations

import errno
import json
import math
import os
import subprocess
import tracemalloc

import numpy as np
import pytest

from hw.runlog import (LogBudget, LogWriteError, RunLogWriter, check_log_path, read_log)
from models.errors import FileFormatError, ParameterError, TwinrigError

HEADER = {"role": "adapter", "rig": "belt", "joints": ["belt.motor", "x"],
          "channels": ["belt.motor", "belt.load", "x"], "period": 1.25e-4}
NJ, NC = 2, 3


def _have_dev_full() -> bool:
    try:
        fd = os.open("/dev/full", os.O_WRONLY)
    except OSError:
        return False
    try:
        os.write(fd, b"x")
    except OSError as e:
        return e.errno == errno.ENOSPC
    finally:
        os.close(fd)
    return False


needs_dev_full = pytest.mark.skipif(not _have_dev_full(), reason="no /dev/full (ENOSPC device)")


# ---------------------------------------------------------------------------- check_log_path
def test_check_accepts_a_writable_path_and_creates_its_directory(tmp_path):
    p = tmp_path / "new" / "deeper" / "run.jsonl"
    assert check_log_path(str(p)) == p
    assert p.parent.is_dir()
    assert list(p.parent.iterdir()) == [], "the probe file is removed"
    p.write_text("keep me\n")
    assert check_log_path(p) == p and p.read_text() == "keep me\n", "an existing log is not touched"


def test_check_refuses_a_directory(tmp_path):
    with pytest.raises(ParameterError, match=f"log path '{tmp_path}' is a directory"):
        check_log_path(tmp_path)


def test_check_refuses_a_directory_that_is_a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("")
    with pytest.raises(ParameterError, match=f"log directory '{f}' is not a directory"):
        check_log_path(f / "run.jsonl")
    with pytest.raises(ParameterError, match=f"log directory '{f / 'x'}' cannot be created: "
                                             r"\[Errno 20\] Not a directory"):
        check_log_path(f / "x" / "run.jsonl")
    with pytest.raises(ParameterError, match="log directory '/dev/null' is not a directory"):
        check_log_path("/dev/null/x")


def _sysfs_mounted() -> bool:
    try:
        with open("/proc/mounts") as f:
            return any(line.split()[1:3] == ["/sys", "sysfs"] for line in f)
    except OSError:
        return False


@pytest.fixture
def readonly_dir(request, tmp_path):
    """A directory this process cannot create files in, made by the method in the param."""
    how = request.param
    if how == "sysfs":
        if not _sysfs_mounted():
            pytest.skip("/sys is not sysfs here")
        yield "/sys"
    elif how == "chmod":
        if os.geteuid() == 0:
            pytest.skip("root ignores permission bits")
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        yield str(d)
        d.chmod(0o755)
    elif how == "bind-ro":
        d = tmp_path / "ro"
        d.mkdir()
        try:
            r = subprocess.run(["mount", "--bind", "-o", "ro", str(d), str(d)],
                               capture_output=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            pytest.skip("mount not available")
        if r.returncode != 0:
            pytest.skip(f"cannot bind-mount here: {r.stderr.decode(errors='replace').strip()}")
        try:
            if not os.statvfs(d).f_flag & os.ST_RDONLY:
                pytest.skip("bind mount is not read-only (old mount(8))")
            yield str(d)
        finally:
            subprocess.run(["umount", str(d)], capture_output=True, timeout=10)


@pytest.mark.parametrize("readonly_dir", ["bind-ro", "sysfs", "chmod"], indirect=True)
def test_check_refuses_a_read_only_directory(readonly_dir):
    """Refused at check time, with the path and the OS reason on one line."""
    path = os.path.join(readonly_dir, "run.jsonl")
    with pytest.raises(ParameterError) as ei:
        check_log_path(path)
    msg = str(ei.value)
    assert msg.startswith(f"log directory '{readonly_dir}' is not writable: [Errno ")
    assert "\n" not in msg and ".probe" not in msg
    assert not os.path.exists(path)


@pytest.mark.parametrize("readonly_dir", ["bind-ro"], indirect=True)
def test_writer_refuses_to_open_in_a_read_only_directory(readonly_dir):
    path = os.path.join(readonly_dir, "run.jsonl")
    with pytest.raises(ParameterError, match=f"run log '{path}' cannot be opened: .*Read-only"):
        RunLogWriter(path, HEADER)


# ---------------------------------------------------------------------------- writer failures
def test_writer_open_failure_is_a_parameter_error_naming_the_path(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("")
    with pytest.raises(ParameterError, match=f"run log '{f / 'run.jsonl'}' cannot be opened"):
        RunLogWriter(f / "run.jsonl", HEADER)
    with pytest.raises(ParameterError, match=f"run log '{tmp_path}' cannot be opened"):
        RunLogWriter(tmp_path, HEADER)
    for bad in (-1.0, math.nan, "soon"):
        with pytest.raises(ParameterError, match="fsync_interval"):
            RunLogWriter(tmp_path / "x.jsonl", HEADER, fsync_interval=bad)


@needs_dev_full
def test_header_on_a_full_disk_raises_log_write_error():
    with pytest.raises(LogWriteError) as ei:
        RunLogWriter("/dev/full", HEADER)
    e = ei.value
    assert isinstance(e, TwinrigError)
    assert str(e) == "run log '/dev/full': write failed: [Errno 28] No space left on device"
    assert e.errno == errno.ENOSPC and e.op == "write" and str(e.path) == "/dev/full"


def _fill_disk(w: RunLogWriter) -> None:
    """From now on the writer's file descriptor is /dev/full: the disk is full."""
    fd = os.open("/dev/full", os.O_WRONLY)
    os.dup2(fd, w._fd)
    os.close(fd)


def _batch(m: int, k0: int = 0):
    t = (k0 + np.arange(m))[:, None] * 1e-3
    meas = np.hstack([np.sin(t), np.cos(t), t])
    cmd = np.hstack([t, -t])
    return cmd, meas, np.ones((m, NC), bool)


@needs_dev_full
@pytest.mark.parametrize("method", ["samples_batch", "event", "close"])
def test_full_disk_mid_run_raises_once_then_the_writer_is_inert(tmp_path, method):
    """Each method that reaches the OS raises LogWriteError naming the file; then nothing
    raises again (the runner's abort path calls event() and close() after it), and what was
    written before the disk filled reads back."""
    path = tmp_path / "run.jsonl"
    w = RunLogWriter(path, HEADER)
    w.samples_batch(0, *_batch(5))
    _fill_disk(w)
    calls = {"samples_batch": lambda: w.samples_batch(5, *_batch(3, 5)),
             "event": lambda: w.event("stop", reason="TEST"),
             "close": w.close}
    with pytest.raises(LogWriteError) as ei:
        calls[method]()
    msg = str(ei.value)
    assert msg.startswith(f"run log '{path}': ")
    if method == "close":  # /dev/full cannot fsync: the close's fsync is what fails
        assert ei.value.op == "fsync" and "[Errno 22]" in msg
    else:
        assert msg.endswith("write failed: [Errno 28] No space left on device")
    assert w.closed and w.failed is ei.value
    # inert: nothing raises, nothing is written
    w.samples_batch(8, *_batch(2, 8))
    w.event("abort", error="LogWriteError")
    w.close()
    w.close()
    with w:
        pass
    assert w.samples == 5
    log = read_log(path)
    assert not log.truncated and np.array_equal(log.k, np.arange(5)) and log.events == []


# ---------------------------------------------------------------------------- the line format
def _reference_line(k, cmd_row, meas_row, valid_row, state) -> str:
    """The line as the original writer made it (one value at a time, json.dumps)."""
    num = lambda x: float(x) if math.isfinite(float(x)) else None  # noqa: E731
    return json.dumps({"type": "sample", "k": k,
                       "cmd": None if cmd_row is None or np.all(np.isnan(cmd_row))
                       else [num(x) for x in cmd_row],
                       "meas": [num(x) if ok else None for x, ok in zip(meas_row, valid_row)],
                       "valid": [int(bool(v)) for v in valid_row], "state": state},
                      allow_nan=False)


def _awkward(rng, m, n):
    a = rng.normal(size=(m, n)) * 10.0 ** rng.integers(-300, 300, size=(m, n))
    a[rng.random((m, n)) < 0.15] = np.nan
    a[rng.random((m, n)) < 0.05] = np.inf
    a[rng.random((m, n)) < 0.05] = -np.inf
    a[rng.random((m, n)) < 0.05] = -0.0
    a[rng.random((m, n)) < 0.05] = 5e-324
    return a


@pytest.mark.parametrize("m", [1, 2, 31, 32, 33, 256])
def test_lines_match_the_original_format_exactly(tmp_path, m):
    """Batches of every size (both encoding paths) give byte for byte the original lines."""
    rng = np.random.default_rng(m)
    path = tmp_path / "run.jsonl"
    cmd, meas = _awkward(rng, m, NJ), _awkward(rng, m, NC)
    cmd[rng.random(m) < 0.3] = np.nan  # whole rows without a command
    valid = rng.random((m, NC)) < 0.8
    with RunLogWriter(path, HEADER) as w:
        w.samples_batch(7, cmd, meas, valid, "RUNNING")
        w.samples_batch(7 + m, None, meas, valid, "STOPPING")
    lines = path.read_text().splitlines()
    assert json.loads(lines[0]) == {"type": "header", **HEADER}
    want = ([_reference_line(7 + i, cmd[i], meas[i], valid[i], "RUNNING") for i in range(m)]
            + [_reference_line(7 + m + i, None, meas[i], valid[i], "STOPPING") for i in range(m)])
    assert lines[1:] == want


def test_round_trip_with_nan_inf_and_invalid(tmp_path):
    """Across several read chunks: what was valid and finite comes back exactly; every other
    measurement, and every non-finite command, is NaN."""
    rng = np.random.default_rng(0)
    path = tmp_path / "run.jsonl"
    sizes = [1, 256, 3, 40, 1] * 40  # 12 040 samples: more than one 4096-line read chunk
    cmds, meass, valids, states = [], [], [], []
    with RunLogWriter(path, HEADER, fsync_interval=math.inf) as w:
        k = 0
        for m in sizes:
            cmd, meas = _awkward(rng, m, NJ), _awkward(rng, m, NC)
            valid = rng.random((m, NC)) < 0.8
            state = "RUNNING" if k % 2 else "READY"
            w.samples_batch(k, cmd, meas, valid, state)
            cmds.append(cmd), meass.append(meas), valids.append(valid)
            states += [state] * m
            k += m
        w.event("end", received=k, rms=math.nan, worst=np.float64(np.inf), n=np.int64(3),
                type="user field")
        assert w.samples == k
    cmd, meas, valid = np.vstack(cmds), np.vstack(meass), np.vstack(valids)
    log = read_log(path)
    assert log.header == {"type": "header", **HEADER} and not log.truncated
    assert np.array_equal(log.k, np.arange(k))
    assert np.array_equal(log.valid, valid)
    assert np.array_equal(log.meas, np.where(valid & np.isfinite(meas), meas, np.nan),
                          equal_nan=True)
    assert np.array_equal(log.cmd, np.where(np.isfinite(cmd), cmd, np.nan), equal_nan=True)
    assert log.cmd.shape == (k, NJ) and log.meas.shape == (k, NC)
    assert log.state == states
    end = log.event("end")
    assert end["received"] == k and end["rms"] is None and end["worst"] is None
    assert end["n"] == 3 and end["type"] == "event" and end["type_"] == "user field"


def test_writer_memory_is_flat_in_the_run_length(tmp_path):
    """Ten times the samples, no more memory held: the writer streams."""
    _, meas, valid = _batch(16)
    w = RunLogWriter(tmp_path / "run.jsonl", HEADER, fsync_interval=math.inf)
    tracemalloc.start()
    try:
        def held_after(n):
            for i in range(n):
                w.samples_batch(16 * i, None, meas, valid, "RUNNING")
            return tracemalloc.get_traced_memory()[0]
        held_after(50)  # warm up
        base = tracemalloc.get_traced_memory()[0]
        grew_short = held_after(200) - base
        grew_long = held_after(2000) - base
    finally:
        tracemalloc.stop()
        w.close()
    assert grew_long < 20_000 and grew_long < grew_short + 10_000, (grew_short, grew_long)


# ---------------------------------------------------------------------------- reading back
def test_log_cut_mid_line_reads_up_to_the_last_complete_line(tmp_path):
    path = tmp_path / "run.jsonl"
    with RunLogWriter(path, HEADER) as w:
        w.samples_batch(0, *_batch(10))
    raw = path.read_bytes()
    last = raw.rstrip(b"\n").rfind(b"\n") + 1  # start of the last sample line
    for cut, n, truncated in ((len(raw), 10, False), (last, 9, False), (last + 25, 9, True),
                              (len(raw) - 1, 9, True)):
        path.write_bytes(raw[:cut])
        log = read_log(path)
        assert (len(log.k), log.truncated) == (n, truncated), cut
        assert np.array_equal(log.k, np.arange(n))
    path.write_bytes(raw[:20])  # the header itself cut
    with pytest.raises(FileFormatError, match="has no header line"):
        read_log(path)


def test_malformed_complete_lines_are_refused_with_the_line(tmp_path):
    path = tmp_path / "run.jsonl"
    head = json.dumps({"type": "header", **HEADER})
    good = json.dumps({"type": "sample", "k": 0, "cmd": None, "meas": [1, 2, 3],
                       "valid": [1, 1, 1], "state": ""})
    cases = {
        "short meas": (head, good, good.replace("[1, 2, 3]", "[1, 2]")),
        "not numbers": (head, good, good.replace("[1, 2, 3]", '[1, "a", 3]')),
        "nested": (head, good, good.replace("[1, 2, 3]", "[[1], [2], [3]]")),
        "no k": (head, good, good.replace('"k": 0, ', "")),
        "before header": (good, head, good),
        "second header": (head, good, head),
    }
    for _name, lines in cases.items():
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(FileFormatError, match=f"{path}:(3|1): "):
            read_log(path)
    path.write_bytes(head.encode() + b"\n\xff\xfe\n")
    with pytest.raises(FileFormatError, match=f"{path}:2: not JSON"):
        read_log(path)


# ---------------------------------------------------------------------------- LogBudget
def test_budget_grants_max_files_per_sliding_window():
    b = LogBudget(3, per_seconds=10.0)
    assert [b.allow(t) for t in (0.0, 1.0, 2.0)] == [True, True, True]
    assert not b.allow(3.0) and not b.allow(9.999)
    assert b.next_allowed(9.999) == 10.0
    assert b.allow(10.0), "the grant at 0 s has left the window"
    assert not b.allow(10.5)
    assert b.next_allowed(10.5) == 11.0
    assert b.allow(11.0) and b.allow(12.0) and not b.allow(12.0)
    assert b.refused == 4
    assert b.next_allowed(100.0) == 100.0
    assert [b.allow(100.0) for _ in range(4)] == [True, True, True, False]


def test_budget_against_brute_force_under_churn():
    """A client churning HELLO/BYE at random times: every request is granted exactly when
    fewer than max_files grants lie in the window ``(now - per, now]``, so no window ever holds
    more than max_files files."""
    rng = np.random.default_rng(5)
    for max_files, per in ((1, 0.5), (4, 2.0), (20, 60.0)):
        b = LogBudget(max_files, per)
        times = np.cumsum(rng.exponential(per / max_files / 3, size=3000))
        grants: list[float] = []
        for t in times:
            expect = sum(1 for g in grants if t - g < per) < max_files
            assert b.allow(float(t)) == expect
            if expect:
                grants.append(float(t))
        g = np.array(grants)
        worst = max(np.searchsorted(g, x + per, side="left") - i for i, x in enumerate(g))
        assert worst == max_files
        assert b.refused == len(times) - len(grants) > 0


def test_budget_clock_stepping_back_never_grants_more():
    b = LogBudget(2, 10.0)
    assert b.allow(100.0) and b.allow(101.0)
    assert not b.allow(50.0), "a clock stepped back does not free the window"


@pytest.mark.parametrize("kwargs, match", [
    ({"max_files": 0}, "max_files must be a whole number >= 1, got 0"),
    ({"max_files": -3}, "max_files must be a whole number >= 1"),
    ({"max_files": 2.5}, "max_files must be a whole number >= 1, got 2.5"),
    ({"max_files": True}, "max_files must be a whole number >= 1"),
    ({"max_files": 5, "per_seconds": 0.0}, "per_seconds must be > 0 s, got 0"),
    ({"max_files": 5, "per_seconds": -1}, "per_seconds must be > 0 s"),
    ({"max_files": 5, "per_seconds": math.inf}, "per_seconds must be finite"),
    ({"max_files": 5, "per_seconds": math.nan}, "per_seconds must be finite"),
])
def test_budget_parameters_are_validated(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        LogBudget(**kwargs)


def test_budget_refuses_a_bad_time():
    b = LogBudget(2)
    for bad in (math.nan, math.inf, None, "now"):
        with pytest.raises(ParameterError, match="now must be a finite time in s"):
            b.allow(bad)
    assert b.allow(0) and b.refused == 0

