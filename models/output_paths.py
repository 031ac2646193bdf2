"""Checks of the places a command will write, done before any planning, simulation or motion.

Every command with ``--out`` (a plan folder, a run folder, the regression's folder, an export
file), ``--json``/``--junit`` or ``--log`` calls one of these first, so that a mistyped path
is refused in a line naming the option, the path and the rule — not after minutes of work,
and never by overwriting a file that is not the command's own (``--out README.md``).

The rules:

- a folder may be new (it is created later), empty, or an earlier output of the same kind
  (it holds one of the kind's marker files, e.g. ``plan.json``; its files are replaced);
  anything else — a file, a folder holding other things — is refused;
- a file may be new, or an existing file that is an earlier output of the same kind (the
  kind's suffix, e.g. ``.json``, or a test on its first bytes); a folder is refused;
- the nearest existing folder on the way must be a folder and writable: a probe file is
  created and removed there (so a read-only mount is found whatever the permission bits
  say); nothing else is created.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from models.errors import ParameterError


@dataclass(frozen=True)
class OutputKind:
    """What a command writes.

    Attributes:
        what: how messages name it (``"plan folder"``).
        markers: folders: glob patterns, relative to the folder, of files only an earlier
            output of this kind holds (``"plan.json"``, ``"*/plan/plan.json"``).
        suffixes: files: suffixes an existing file may have to be overwritten (``".json"``).
        looks_like: files: alternatively, a test of an existing file's first bytes.
    """

    what: str
    markers: tuple[str, ...] = ()
    suffixes: tuple[str, ...] = ()
    looks_like: Callable[[bytes], bool] | None = None


PLAN_FOLDER = OutputKind("plan folder", markers=("plan.json", "plan.csv"))
RUN_FOLDER = OutputKind("run folder", markers=("metrics.json", "run.csv", "run.log.jsonl",
                                              "previous/run.log.jsonl"))
REGRESS_FOLDER = OutputKind("regression output folder",
                            markers=("*/plan/plan.json", "*/run/metrics.json"))
JSON_FILE = OutputKind("JSON file", suffixes=(".json",))
JUNIT_FILE = OutputKind("JUnit XML file", suffixes=(".xml",))
LOG_FILE = OutputKind("run log (JSON lines)", suffixes=(".jsonl",),
                      looks_like=lambda head: head.lstrip()[:1] in (b"{", b""))
TAUGHT_FILE = OutputKind("taught-data file", suffixes=(".csv",),
                         looks_like=lambda head: head.startswith((b"# twinrig taught data",
                                                                  b"k,t,")))


def _writable_ancestor(p: Path, option: str) -> None:
    """The nearest existing folder on the way to ``p`` is a folder and takes a new file."""
    d = p.parent if str(p.parent) else Path(".")
    while not d.exists():
        if d.parent == d:
            break
        d = d.parent
    if not d.is_dir():
        raise ParameterError(f"{option} {str(p)!r}: {str(d)!r} is a file, not a folder")
    probe = d / f".twinrig-probe-{os.getpid()}-{id(p)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        why = f"[Errno {e.errno}] {e.strerror}" if e.errno else str(e)
        raise ParameterError(f"{option} {str(p)!r}: cannot write in {str(d)!r}: {why}") from None


def check_output_folder(path: str | Path, option: str, kind: OutputKind) -> Path:
    """Check that ``path`` may become (or be replaced by) a ``kind`` folder; return it.

    Raises:
        ParameterError: e.g. ``--out 'README.md' is an existing file: --out names the plan
            folder to write (plan.csv, plan.json), e.g. plans/my_move``.
    """
    p = Path(path)
    if str(path) == "":
        raise ParameterError(f"{option} must name a {kind.what}, got ''")
    if p.exists() and not p.is_dir():
        raise ParameterError(f"{option} {str(p)!r} is an existing file: {option} names the "
                             f"{kind.what} to write (a new or empty folder, or an earlier "
                             f"{kind.what} to replace)")
    if p.is_dir():
        try:
            entries = sorted(e.name for e in p.iterdir())
        except OSError as e:
            raise ParameterError(f"{option} {str(p)!r} cannot be read: {e.strerror}") from None
        if entries and not any(any(p.glob(m)) for m in kind.markers):
            shown = ", ".join(entries[:4]) + (", ..." if len(entries) > 4 else "")
            raise ParameterError(f"{option} {str(p)!r} is a folder that is not empty and not a "
                                 f"{kind.what} (it holds {shown}): give a new or empty folder, "
                                 f"or an earlier {kind.what} to replace")
        if not os.access(p, os.W_OK | os.X_OK):
            raise ParameterError(f"{option} {str(p)!r}: the folder is not writable")
        _writable_ancestor(p / "x", option)
        return p
    _writable_ancestor(p, option)
    return p


def check_output_file(path: str | Path, option: str, kind: OutputKind) -> Path:
    """Check that ``path`` may become (or replace) a ``kind`` file; return it.

    Raises:
        ParameterError: e.g. ``--json 'README.md' exists and is not a JSON file (.json):
            refusing to overwrite it``.
    """
    p = Path(path)
    if str(path) in ("", "."):
        raise ParameterError(f"{option} must name a {kind.what}, got {str(path)!r}")
    if p.is_dir():
        raise ParameterError(f"{option} {str(p)!r} is a folder: {option} names the "
                             f"{kind.what} to write")
    if p.exists():
        ok = p.suffix.lower() in kind.suffixes
        if not ok and kind.looks_like is not None:
            try:
                with open(p, "rb") as f:
                    ok = kind.looks_like(f.read(64))
            except OSError:
                ok = False
        if not ok:
            want = " or ".join(kind.suffixes) if kind.suffixes else "its format"
            raise ParameterError(f"{option} {str(p)!r} exists and is not a {kind.what} "
                                 f"({want}): refusing to overwrite it; give a new file name")
        if not os.access(p, os.W_OK):
            raise ParameterError(f"{option} {str(p)!r}: the file is not writable")
    _writable_ancestor(p, option)
    return p


def check_outputs(checks: Sequence[tuple[str | Path | None, str, OutputKind, bool]]) -> None:
    """Run each ``(path, option, kind, is_folder)`` check whose path is not None."""
    for path, option, kind, folder in checks:
        if path is None:
            continue
        (check_output_folder if folder else check_output_file)(path, option, kind)
