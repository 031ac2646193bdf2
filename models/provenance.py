"""What made a file: twinrig's version, the git commit of the checkout it ran from, and the
versions of the packages its numbers depend on.

Every plan.json and metrics.json records :func:`software_versions` under ``"versions"``, and
``twinrig --version`` prints :func:`version_line`. Nothing here imports the packages it names
(their versions come from the installed distributions' metadata), so the planners can call it
without importing MuJoCo, and it costs one ``git`` call per process.
"""

from __future__ import annotations

import functools
import importlib.metadata as metadata
import shutil
import subprocess
from pathlib import Path
from typing import Any

#: The distribution of this project.
PACKAGE = "twinrig"
#: The packages whose versions a result depends on (distribution names), in print order.
DEPENDENCIES = ("mujoco", "numpy", "scipy", "rerun-sdk", "dm-control", "toppra")

#: The project root: the folder above ``models/`` (the checkout when run from one).
ROOT = Path(__file__).resolve().parent.parent


def distribution_version(name: str) -> str | None:
    """The installed version of distribution ``name``, or None when it is not installed."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


@functools.lru_cache(maxsize=1)
def git_commit(root: Path = ROOT) -> tuple[str, bool] | None:
    """(full commit hash, whether tracked files differ from it) of the git checkout at
    ``root``, or None when ``root`` is not a checkout (an installed wheel) or git is absent.

    Read once per process, with a 5 s time-out so that a broken git can never hang a command.
    """
    if not (root / ".git").exists() or shutil.which("git") is None:
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=5, check=False)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = head.stdout.strip()
    if len(commit) < 7:
        return None
    return commit, bool(status.stdout.strip()) if status.returncode == 0 else False


@functools.lru_cache(maxsize=1)
def _package_versions() -> tuple[tuple[str, str | None], ...]:
    """The installed versions of twinrig and :data:`DEPENDENCIES` (read once per process)."""
    return tuple((name, distribution_version(name)) for name in (PACKAGE, *DEPENDENCIES))


def software_versions() -> dict[str, Any]:
    """``{"twinrig": version, "git_commit": hash or None, "git_dirty": bool or None,
    "packages": {distribution: version or None}}`` — JSON-ready, for plan.json and
    metrics.json (``None``: not known / not installed). A fresh dict on every call."""
    g = git_commit()
    versions = dict(_package_versions())
    return {
        PACKAGE: versions.pop(PACKAGE),
        "git_commit": g[0] if g else None,
        "git_dirty": g[1] if g else None,
        "packages": versions,
    }


def version_line() -> str:
    """``twinrig 0.1.0 (git 4b23b8e6f137, modified)`` and the dependencies' versions, one
    line each (what ``twinrig --version`` prints)."""
    v = software_versions()
    head = f"{PACKAGE} {v[PACKAGE] or 'unknown version (not installed)'}"
    if v["git_commit"]:
        head += f" (git {v['git_commit'][:12]}{', modified' if v['git_dirty'] else ''})"
    deps = "  ".join(f"{k} {ver or '—'}" for k, ver in v["packages"].items())
    return f"{head}\n{deps}"
