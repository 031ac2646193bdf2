"""The crash-safe run log: JSON lines written as the run goes.

One JSON object per line:

- ``{"type": "header", "role": "adapter"|"emulator"|"canopen drives", "rig": ...,
  "joints": [...], "channels": [...], "period": s, "started": ISO 8601 UTC, "versions":
  {...}, ...}`` first. Every writer of the project builds it with :func:`log_header`, so all
  logs carry the same fields (:data:`HEADER_FIELDS`: role, when it started, which process on
  which host with which command line, the software versions of
  :func:`models.provenance.software_versions`), then their own (backend, peer, session, ...);
- ``{"type": "sample", "k": index, "cmd": [...] | null, "meas": [...], "valid": [0/1, ...],
  "state": "RUNNING"}`` per measured sample (commanded and measured);
- ``{"type": "event", "what": "start"|"stop"|"end"|..., ...}`` for lifecycle events and
  stops, with the reason.

Every write goes to the OS at once (an unbuffered ``os.write``), so a kill of the writing
process loses nothing already written; ``os.fsync`` runs at most every ``fsync_interval`` s
(and at close), which bounds what a machine crash can lose. :func:`read_log` reads a log up to
its last complete line: a line cut by a crash is dropped and reported (``truncated``).

Safe to depend on in a long session (issue 8 item 7):

- :func:`check_log_path` is called at start-up, before any session, so that a log path that
  can never be written is a refusal at start rather than a crash at the first HELLO; a log
  path the user gave (``--log``, the run folder's log) is checked with :func:`check_log_file`,
  which also refuses to overwrite a file that is not a log.
- When the OS refuses a write, an fsync or the close (disk full, EIO, ...), every
  :class:`RunLogWriter` method raises :class:`LogWriteError` naming the file and the OS error,
  once; the writer is then closed and inert (later calls do nothing), so the caller can make a
  controlled stop and carry on. What reached the file before the failure stays readable (a
  line cut by the failure reads as ``truncated``).
- The writer streams: it keeps nothing per sample (a counter only), so its memory is flat in
  the run length.
- :class:`LogBudget` bounds how many log files a churning client can make per time window.
"""

from __future__ import annotations

import collections
import errno as _errno
import json
import math
import os
import socket
import stat
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import FileFormatError, ParameterError, TwinrigError
from models.output_paths import LOG_FILE, check_output_file
from models.provenance import software_versions
from models.validate import non_negative, positive, positive_int


class LogWriteError(TwinrigError):
    """The OS refused a write, flush, fsync or close of a run log (disk full, EIO, ...).

    The message names the file and the OS error, e.g. ``run log '/data/run.jsonl': write
    failed: [Errno 28] No space left on device``. Attributes: ``path`` (the log),
    ``op`` (``"write"``, ``"fsync"`` or ``"close"``), ``errno`` (the OS error number or None).
    """

    def __init__(self, path: Path, op: str, error: OSError) -> None:
        super().__init__(f"run log {str(path)!r}: {op} failed: {error}")
        self.path = path
        self.op = op
        self.errno = error.errno


#: The header fields every log the project writes carries (:func:`log_header`).
HEADER_FIELDS = ("role", "started", "started_wall", "host", "pid", "argv", "versions")


def log_header(role: str, rig: Mapping[str, Any], **fields: Any) -> dict[str, Any]:
    """The header line's fields of a log the project writes (the run's, the emulator's, the
    emulated drives'): one place, so every log says the same about where it came from.

    Args:
        role: who writes it (``"adapter"``, ``"emulator"``, ``"canopen drives"``).
        rig: the rig's description (:meth:`hw.rigs.RigSpec.as_dict`: rig, joints, channels,
            period, limits).
        fields: the writer's own fields (backend, peer, session, ...), after the common ones.

    Returns:
        ``{"role", **rig, "started": ISO 8601 UTC, "started_wall": s since the epoch,
        "host", "pid", "argv": the command line, "versions": software_versions(), **fields}``.
    """
    now = time.time()
    return {"role": role, **rig,
            "started": datetime.fromtimestamp(now, timezone.utc).isoformat(timespec="milliseconds"),
            "started_wall": now, "host": socket.gethostname(), "pid": os.getpid(),
            "argv": list(sys.argv), "versions": software_versions(), **fields}


def check_log_file(path: str | Path, option: str) -> Path:
    """Check a log path the user gave (``--log FILE``, a run folder's log) before any work:
    never a file that is not a log (:data:`models.output_paths.LOG_FILE`: ``.jsonl`` or JSON
    lines), and really writable (:func:`check_log_path`). Returns it as a Path.

    Raises:
        ParameterError: naming ``option``, the path and the rule.
    """
    check_output_file(path, option, LOG_FILE)
    return check_log_path(path)


def check_log_path(path: str | Path) -> Path:
    """Check at start-up that a run log can be written at ``path``; return it as a Path.

    The directory is created if missing, then really tried: a probe file is created beside
    the log, written, fsynced and removed (so a read-only mount, missing permission, or a
    disk already full is found here whatever the permission bits say, also for root). The path
    must not be a directory, and an existing file there must be openable for writing (it is
    not modified). Files the writer derives from ``path`` in the same directory (the
    emulator's ``<name>.<n>`` per session) are covered by the same check.

    Raises:
        ParameterError: one line naming the path and why, e.g. ``log directory '/ro' is not
            writable: [Errno 30] Read-only file system``.
    """
    try:
        p = Path(path)
    except TypeError:
        raise ParameterError(f"log path must be a path, got {path!r}") from None
    if str(p) in ("", "."):
        raise ParameterError(f"log path must name a file, got {str(path)!r}")
    if p.is_dir():
        raise ParameterError(f"log path {str(p)!r} is a directory, not a file")
    d = p.parent
    if d.exists() and not d.is_dir():
        raise ParameterError(f"log directory {str(d)!r} is not a directory")
    created = [a for a in (d, *d.parents) if not a.exists()]   # deepest first
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        _remove_empty(created)
        raise ParameterError(f"log directory {str(d)!r} cannot be created: {e}") from None
    probe = d / f".{p.name}.probe-{os.getpid()}-{time.monotonic_ns()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                     0o600)
        try:
            os.write(fd, b"probe\n")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        _remove_empty(created)   # a refused path leaves no folder behind
        why = f"[Errno {e.errno}] {e.strerror}" if e.errno else str(e)  # not the probe's name
        raise ParameterError(f"log directory {str(d)!r} is not writable: {why}") from None
    if p.exists():
        try:
            fd = os.open(p, os.O_WRONLY | os.O_APPEND | getattr(os, "O_CLOEXEC", 0))
            os.close(fd)
        except OSError as e:
            raise ParameterError(f"log file {str(p)!r} is not writable: {e}") from None
    return p


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders (deepest first) that a refused check created, if still empty."""
    for f in folders:
        try:
            f.rmdir()
        except OSError:
            return


# ---------------------------------------------------------------------------- encoding
def _plain(o: Any) -> Any:
    """``o`` as plain JSON data: NaN/inf -> None, numpy scalars/arrays, enums, paths."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, (str, int, bool)) or o is None:
        return o
    return _plain(_default(o))


def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Enum):
        return o.name
    return str(o)


def _dumps(obj: dict[str, Any]) -> str:
    """One JSON line. Well-formed input is encoded exactly as ``json.dumps`` does; NaN or
    infinity anywhere becomes ``null`` and an unknown type its ``str`` (a lifecycle event must
    never fail to be logged because a field is odd)."""
    try:
        return json.dumps(obj, allow_nan=False, default=_default)
    except ValueError:
        return json.dumps(_plain(obj), allow_nan=False, default=_default)


def _rows_json(a: np.ndarray) -> list[str]:
    """The rows of a 2-D float array as the insides of JSON arrays (``1.0, null``),
    non-finite values as ``null``.

    One ``json.dumps`` for the whole batch (C speed) instead of Python work per value:
    ``json`` writes non-finite values as the tokens ``NaN``, ``Infinity``, ``-Infinity`` (no
    finite float's repr contains an ``N`` or ``I``), which are replaced by ``null``; the rows
    are split at ``], [`` (the values hold no brackets).
    """
    m = a.shape[0]
    if a.shape[1] == 0:
        return [""] * m
    s = json.dumps(a.tolist())
    if "N" in s or "I" in s:  # NaN / Infinity present
        s = s.replace("-Infinity", "null").replace("Infinity", "null").replace("NaN", "null")
    return s[2:-2].split("], [") if m else []


_SMALL_BATCH = 32  # below this many rows plain Python beats the fixed cost of numpy calls


def _rows_small(cmd: np.ndarray | None, meas: np.ndarray, ok: np.ndarray
                ) -> tuple[list[str], list[str], list[str]]:
    """The cmd (``[...]`` or ``null``), meas and valid (insides of ``[...]``) texts of each
    row, for a few rows: one ``tolist`` per array, then ``repr`` per value (exactly what
    ``json`` writes for a finite float; ``x - x == 0`` is the finiteness test)."""
    ml, vl = meas.tolist(), ok.tolist()
    meas_rows = [", ".join([repr(x) if v and x - x == 0.0 else "null" for x, v in zip(mr, vr)])
                 for mr, vr in zip(ml, vl)]
    valid_rows = [", ".join(["1" if v else "0" for v in vr]) for vr in vl]
    if cmd is None:
        cmd_rows = ["null"] * len(ml)
    else:
        cmd_rows = ["null" if all(x != x for x in cr) else
                    "[" + ", ".join([repr(x) if x - x == 0.0 else "null" for x in cr]) + "]"
                    for cr in cmd.tolist()]
    return cmd_rows, meas_rows, valid_rows


def _rows_large(cmd: np.ndarray | None, meas: np.ndarray, ok: np.ndarray
                ) -> tuple[list[str], list[str], list[str]]:
    """As :func:`_rows_small`, for many rows: one ``json.dumps`` per array."""
    m = meas.shape[0]
    meas_rows = _rows_json(np.where(ok, meas, np.nan))
    valid_rows = _rows_json_int(ok)
    if cmd is None:
        cmd_rows = ["null"] * m
    else:
        cmd_rows = [f"[{r}]" for r in _rows_json(cmd)]
        for i in np.flatnonzero(np.isnan(cmd).all(axis=1)):
            cmd_rows[i] = "null"
    return cmd_rows, meas_rows, valid_rows


def _rows_json_int(ok: np.ndarray) -> list[str]:
    """The rows of a 2-D bool array as the insides of JSON arrays of 0/1 (``1, 0``)."""
    m = ok.shape[0]
    if ok.shape[1] == 0:
        return [""] * m
    return json.dumps(ok.astype(np.int8).tolist())[2:-2].split("], [")


# ---------------------------------------------------------------------------- writer
class RunLogWriter:
    """Append-only JSON-lines log; see the module docstring.

    Args:
        path: the log file (truncated if it exists; its directory is created).
        header: fields of the header line.
        fsync_interval: least time between fsyncs, s (>= 0; ``math.inf``: only at close).

    Raises:
        ParameterError: ``fsync_interval`` invalid, or the file cannot be opened (naming it).
        LogWriteError: the header cannot be written (the writer is then closed).

    Every method raises :class:`LogWriteError` when the OS refuses a write or fsync; after
    that (and after :meth:`close`) the writer is inert: ``failed`` holds the error, ``closed``
    is True, and further calls do nothing and raise nothing. Not thread-safe (one writer per
    thread, as before).
    """

    def __init__(self, path: str | Path, header: dict[str, Any], fsync_interval: float = 0.25) -> None:
        self.path = Path(path)
        if not (isinstance(fsync_interval, (int, float)) and fsync_interval == math.inf):
            fsync_interval = non_negative("fsync_interval", fsync_interval, "s")
        self._fsync_interval = float(fsync_interval)
        self._last_sync = time.monotonic()
        self.samples = 0
        self.failed: LogWriteError | None = None
        self._fd = -1
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC
                               | getattr(os, "O_CLOEXEC", 0), 0o666)
            # fsync means nothing on a pipe or device (/dev/null says EINVAL): skip it there
            self._can_sync = stat.S_ISREG(os.fstat(self._fd).st_mode)
        except OSError as e:
            if self._fd >= 0:
                os.close(self._fd)
                self._fd = -1
            raise ParameterError(f"run log {str(self.path)!r} cannot be opened: {e}") from None
        self._write(_dumps({"type": "header", **header}) + "\n", sync=True)

    @property
    def closed(self) -> bool:
        """The writer is closed (by :meth:`close` or by a failed write) and does nothing."""
        return self._fd < 0

    def _fail(self, op: str, e: OSError) -> None:
        fd, self._fd = self._fd, -1
        try:
            os.close(fd)
        except OSError:
            pass
        self.failed = LogWriteError(self.path, op, e)
        raise self.failed from e

    def _write(self, text: str, sync: bool = False) -> None:
        if self._fd < 0:
            return
        data = memoryview(text.encode("utf-8"))
        try:
            while data:
                n = os.write(self._fd, data)
                if n <= 0:  # a regular file never does this; be sure not to spin
                    raise OSError(_errno.EIO, os.strerror(_errno.EIO))
                data = data[n:]
        except OSError as e:  # EINTR is retried by os.write itself (PEP 475)
            self._fail("write", e)
        if self._can_sync:
            now = time.monotonic()
            if sync or now - self._last_sync >= self._fsync_interval:
                try:
                    os.fsync(self._fd)
                except OSError as e:
                    self._fail("fsync", e)
                self._last_sync = now

    def samples_batch(self, first: int, cmd: np.ndarray | None, meas: np.ndarray,
                      valid: np.ndarray, state: str = "") -> None:
        """Log samples ``first ..`` (one line each): commands (m, n_joints) or None,
        measurements (m, n_channels), validity (m, n_channels).

        A command row that is all NaN is logged as ``null``; a measurement that is not valid
        or not finite as ``null``. One write for the whole batch.
        """
        if self._fd < 0:
            return
        meas = np.asarray(meas, dtype=float)
        if meas.ndim != 2:
            raise ParameterError(f"meas must be a 2-D array (samples, channels), got shape "
                                 f"{meas.shape}")
        m = meas.shape[0]
        if m == 0:
            return
        ok = np.asarray(valid, dtype=bool)
        if ok.shape != meas.shape:
            raise ParameterError(f"valid must have the shape of meas {meas.shape}, got {ok.shape}")
        c = None
        if cmd is not None:
            c = np.asarray(cmd, dtype=float)
            if c.ndim != 2 or c.shape[0] != m:
                raise ParameterError(f"cmd must be a 2-D array with {m} rows, got shape {c.shape}")
        if m < _SMALL_BATCH:
            cmd_rows, meas_rows, valid_rows = _rows_small(c, meas, ok)
        else:
            cmd_rows, meas_rows, valid_rows = _rows_large(c, meas, ok)
        k0 = int(first)
        tail = f', "state": {json.dumps(str(state))}}}\n'
        text = "".join([f'{{"type": "sample", "k": {k0 + i}, "cmd": {cr}, "meas": [{mr}], '
                        f'"valid": [{vr}]{tail}'
                        for i, (cr, mr, vr) in enumerate(zip(cmd_rows, meas_rows, valid_rows))])
        self._write(text)
        self.samples += m

    def event(self, what: str, **fields: Any) -> None:
        """Log a lifecycle event with a wall-clock time (``wall``, s since the epoch) and
        ``fields``. A field named ``type`` is kept as ``type_`` (the line's type stays
        ``event``); NaN/inf fields are written as ``null``."""
        if self._fd < 0:
            return
        if "type" in fields:
            fields["type_"] = fields.pop("type")
        self._write(_dumps({"type": "event", "what": what, "wall": time.time(), **fields}) + "\n")

    def close(self) -> None:
        """fsync and close; LogWriteError if the OS refuses (the writer is closed anyway).
        Does nothing if already closed or failed."""
        if self._fd < 0:
            return
        if self._can_sync:
            try:
                os.fsync(self._fd)
            except OSError as e:
                self._fail("fsync", e)
        fd, self._fd = self._fd, -1
        try:
            os.close(fd)
        except OSError as e:
            self.failed = LogWriteError(self.path, "close", e)
            raise self.failed from e

    def __enter__(self) -> "RunLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # an abandoned writer must not leak its descriptor
        fd = getattr(self, "_fd", -1)
        if fd >= 0:
            self._fd = -1
            try:
                os.close(fd)
            except OSError:
                pass



# ---------------------------------------------------------------------------- budget
class LogBudget:
    """At most ``max_files`` new log files in any sliding window of ``per_seconds`` s.

    The emulator asks :meth:`allow` before it opens a session's log; a client churning
    sessions (HELLO/BYE) then cannot create an unbounded number of files. A file granted at
    time ``t`` counts against every window ``(now - per_seconds, now]`` that contains it, i.e.
    until ``now >= t + per_seconds``. Memory is bounded by ``max_files``. The clock is the
    caller's (pass ``time.monotonic()``); if it steps back, grants already made keep counting
    until the clock passes them again (never more files, only fewer).

    Attributes:
        max_files, per_seconds: the policy. refused: how many requests were refused so far.
    """

    def __init__(self, max_files: int, per_seconds: float = 60.0) -> None:
        if isinstance(max_files, bool):
            raise ParameterError(f"max_files must be a whole number >= 1, got {max_files!r}")
        self.max_files = positive_int("max_files", max_files)
        self.per_seconds = positive("per_seconds", per_seconds, "s")
        self.refused = 0
        self._granted: collections.deque[float] = collections.deque()

    def _expire(self, now: float) -> float:
        if isinstance(now, bool) or not isinstance(now, (int, float, np.integer, np.floating)) \
                or not math.isfinite(now):
            raise ParameterError(f"now must be a finite time in s, got {now!r}")
        now = float(now)
        g = self._granted
        while g and now - g[0] >= self.per_seconds:
            g.popleft()
        return now

    def allow(self, now: float) -> bool:
        """Whether a new log file may be created at time ``now`` (s); a True is a grant and
        counts against the window, a False counts in ``refused``."""
        now = self._expire(now)
        if len(self._granted) < self.max_files:
            self._granted.append(now)
            return True
        self.refused += 1
        return False

    def next_allowed(self, now: float) -> float:
        """The earliest time (s, on the caller's clock) at which :meth:`allow` will grant
        again: ``now`` if it would grant now. Grants nothing."""
        now = self._expire(now)
        if len(self._granted) < self.max_files:
            return now
        return self._granted[0] + self.per_seconds

    def __repr__(self) -> str:
        return f"LogBudget(max_files={self.max_files}, per_seconds={self.per_seconds:g})"


# ---------------------------------------------------------------------------- reader
@dataclass(frozen=True)
class RunLog:
    """A run log as read back.

    Attributes:
        header: the header line's fields.
        k: (M,) sample indices in log order. cmd: (M, n_joints) commands (NaN where none).
        meas: (M, n_channels) measurements (NaN where not valid). valid: (M, n_channels).
        state: (M,) the rig state reported with each sample.
        events: the event lines, in order.
        truncated: the last line was cut (the writer died mid-line).
    """

    header: dict[str, Any]
    k: np.ndarray
    cmd: np.ndarray
    meas: np.ndarray
    valid: np.ndarray
    state: list[str]
    events: list[dict[str, Any]]
    truncated: bool

    def event(self, what: str) -> dict[str, Any] | None:
        """The last event named ``what``, or None."""
        hits = [e for e in self.events if e.get("what") == what]
        return hits[-1] if hits else None


_CHUNK = 4096  # sample lines parsed into Python lists before they are packed into arrays


class _Columns:
    """Sample columns packed into numpy chunks as they are read, so that a long log is held
    as arrays (8 bytes a value), not as lists of Python floats (~32 bytes a value)."""

    def __init__(self, path: Path, nj: int, nc: int) -> None:
        self.path, self.nj, self.nc = path, nj, nc
        self.none_cmd = [None] * nj
        self.k: list[int] = []
        self.cmd: list[list] = []
        self.meas: list[list] = []
        self.valid: list[list] = []
        self.lines: list[int] = []
        self.chunks: list[tuple[np.ndarray, ...]] = []
        self.n = 0

    def add(self, lineno: int, obj: dict[str, Any]) -> None:
        try:
            k, c, m, v = obj["k"], obj["cmd"], obj["meas"], obj["valid"]
        except KeyError as e:
            raise FileFormatError(
                f"{self.path}:{lineno}: sample line has no {e.args[0]!r}") from None
        if not c:
            c = self.none_cmd
        for name, row, n in (("cmd", c, self.nj), ("meas", m, self.nc), ("valid", v, self.nc)):
            if not isinstance(row, list) or len(row) != n:
                raise FileFormatError(f"{self.path}:{lineno}: sample {name} must be a list of "
                                      f"{n} values, got {row!r:.80}")
        self.k.append(k)
        self.cmd.append(c)
        self.meas.append(m)
        self.valid.append(v)
        self.lines.append(lineno)
        if len(self.k) >= _CHUNK:
            self.pack()

    def pack(self) -> None:
        if not self.k:
            return
        try:
            arrs = (np.array(self.k, dtype=np.int64), np.array(self.cmd, dtype=float),
                    np.array(self.meas, dtype=float), np.array(self.valid, dtype=bool))
            if any(a.ndim != 2 for a in arrs[1:]):
                raise ValueError("nested lists")
        except (TypeError, ValueError, OverflowError):
            raise FileFormatError(f"{self.path}:{self._bad_line()}: sample values are not "
                                  f"numbers") from None
        self.chunks.append(arrs)
        self.n += len(self.k)
        self.k, self.cmd, self.meas, self.valid, self.lines = [], [], [], [], []

    def _bad_line(self) -> int:
        for i, ln in enumerate(self.lines):
            try:
                int(self.k[i])
                for row in (self.cmd[i], self.meas[i], self.valid[i]):
                    if np.array(row, dtype=float).ndim != 1:
                        raise ValueError("nested")
            except (TypeError, ValueError, OverflowError):
                return ln
        return self.lines[0]

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        self.pack()
        if not self.chunks:
            return (np.zeros(0, int), np.full((0, self.nj), np.nan), np.full((0, self.nc), np.nan),
                    np.zeros((0, self.nc), bool))
        if len(self.chunks) == 1:
            return self.chunks[0]  # type: ignore[return-value]
        out = tuple(np.concatenate([c[i] for c in self.chunks]) for i in range(4))
        self.chunks = []
        return out  # type: ignore[return-value]


def read_log(path: str | Path) -> RunLog:
    """Read a run log; FileFormatError if it has no header first or a malformed complete line.

    Streams the file line by line; the samples are packed into arrays in chunks as they are
    read. Text after the last newline (a line cut by a crash or a full disk) is dropped and
    reported as ``truncated``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"run log {str(path)!r} does not exist")
    header: dict[str, Any] | None = None
    cols: _Columns | None = None
    states: list[str] = []
    state_names: dict[str, str] = {}
    events: list[dict[str, Any]] = []
    truncated = False
    with open(path, "rb") as f:
        for lineno, line in enumerate(f, start=1):
            if not line.endswith(b"\n"):
                truncated = bool(line.strip())  # text after the last newline: cut by a crash
                break
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except ValueError as e:  # JSONDecodeError, or not UTF-8
                raise FileFormatError(f"{path}:{lineno}: not JSON ({e})") from None
            typ = obj.get("type") if isinstance(obj, dict) else None
            if typ == "sample" and cols is not None:
                cols.add(lineno, obj)
                s = obj.get("state", "")
                s = state_names.setdefault(s, s) if isinstance(s, str) else str(s)
                states.append(s)
            elif typ == "event" and header is not None:
                events.append(obj)
            elif typ == "header" and header is None:
                header = obj
                cols = _Columns(path, _count(path, lineno, obj, "joints"),
                                _count(path, lineno, obj, "channels"))
            elif typ in ("sample", "event"):
                raise FileFormatError(f"{path}:{lineno}: {typ} line before the header line")
            elif typ == "header":
                raise FileFormatError(f"{path}:{lineno}: a second header line")
            else:
                raise FileFormatError(f"{path}:{lineno}: unknown line type {typ!r}")
    if header is None or cols is None:
        raise FileFormatError(f"run log {str(path)!r} has no header line")
    k, cmd, meas, valid = cols.arrays()
    return RunLog(header, k, cmd, meas, valid, states, events, truncated)


def _count(path: Path, lineno: int, header: dict[str, Any], key: str) -> int:
    v = header.get(key, [])
    if not isinstance(v, list):
        raise FileFormatError(f"{path}:{lineno}: header {key!r} must be a list, got {v!r:.80}")
    return len(v)
