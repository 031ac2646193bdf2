"""Opening a recording in the Rerun viewer without ever waiting on it (``--spawn``).

:func:`open_viewer` is what ``twinrig plan|sim ... --spawn`` calls once the ``.rrd`` file is
written (``--spawn`` implies the recording):

1. **Find the viewer**: ``rerun`` next to the running interpreter first
   (``Path(sys.executable).parent``: the venv's ``bin/``, so ``.venv/bin/twinrig`` finds
   ``.venv/bin/rerun`` without the venv being activated), then on ``PATH``.
2. **Check for a display**: ``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux and the other Unixes;
   macOS and Windows are assumed to have one. Without a display the viewer is not started
   (it would only die saying so); :attr:`ViewerLaunch.message` says what to do instead:
   ``rerun FILE`` on a machine with a display, or the web viewer
   ``rerun --web-viewer --bind 127.0.0.1 FILE`` and the URL it serves (bound to loopback: a
   viewer's ports are reachable from the whole network otherwise; from another machine
   forward both ports over ssh).
3. **Start it detached**: its own session (``start_new_session``; on Windows a detached
   process group), stdin/stdout closed, stderr
   to an unlinked temporary file; twinrig never waits on it. It only watches for
   ``grace`` seconds (default 1 s) whether the viewer dies at once, to report its exit
   status and last line of stderr (an unusable display, a broken install) instead of
   claiming success. A viewer that keeps running is left running when twinrig exits.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, TextIO
from urllib.parse import quote

#: The Rerun viewer's default ports: the web viewer's HTTP port and its gRPC proxy.
WEB_VIEWER_PORT = 9090
GRPC_PORT = 9876
#: Seconds :func:`open_viewer` watches a started viewer for an immediate death.
GRACE_S = 1.0


@dataclass(frozen=True)
class ViewerLaunch:
    """What :func:`open_viewer` did.

    Attributes:
        started: a viewer process was started and was still running after the grace period.
        pid: its process id (None when none was started or it died at once).
        viewer: the viewer executable used or that would be used (None: none found).
        message: one or more lines for the user: what was opened, or what to do instead.
    """

    started: bool
    pid: int | None
    viewer: Path | None
    message: str


def find_viewer(executable: str | Path | None = None,
                path_env: str | None = None) -> Path | None:
    """The ``rerun`` viewer next to ``executable`` (default: the running interpreter), else
    the first on ``path_env`` (default: ``PATH``); None when there is none."""
    exe = Path(sys.executable if executable is None else executable)
    names = ("rerun.exe", "rerun") if os.name == "nt" else ("rerun",)
    for n in names:
        cand = exe.parent / n
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    found = shutil.which("rerun", path=path_env)
    return Path(found) if found else None


def has_display(env: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a graphical viewer can open a window here: ``DISPLAY`` or ``WAYLAND_DISPLAY``
    set and non-empty; on macOS (``darwin``) and Windows (``win32``, ``cygwin``) assumed."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform == "darwin" or platform.startswith(("win", "cygwin")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def web_viewer_url(http_port: int = WEB_VIEWER_PORT, grpc_port: int = GRPC_PORT) -> str:
    """The address ``rerun --web-viewer FILE`` serves its viewer at, with the recording."""
    proxy = quote(f"rerun+http://localhost:{grpc_port}/proxy", safe="")
    return f"http://127.0.0.1:{http_port}?url={proxy}"


def instead(path: str | Path, viewer: Path | None) -> str:
    """What to run instead of a viewer that cannot be started here, for recording ``path``."""
    exe = str(viewer) if viewer is not None else "rerun"
    return (f"  on a machine with a display:  rerun {path}\n"
            f"  or the web viewer here:       {exe} --web-viewer --bind 127.0.0.1 {path}\n"
            f"    then open {web_viewer_url()} in a browser\n"
            f"    (from another machine: ssh -L {WEB_VIEWER_PORT}:localhost:{WEB_VIEWER_PORT} "
            f"-L {GRPC_PORT}:localhost:{GRPC_PORT} THIS_HOST)")


def open_viewer(path: str | Path, *, viewer: Path | None = None,
                env: Mapping[str, str] | None = None, platform: str | None = None,
                grace: float = GRACE_S) -> ViewerLaunch:
    """Open the recording ``path`` in the Rerun viewer, detached (see the module docstring).

    Args:
        path: an existing ``.rrd`` file.
        viewer: the viewer executable (default :func:`find_viewer`).
        env: the environment to check for a display and to start the viewer in (default
            ``os.environ``). platform: ``sys.platform`` by default.
        grace: seconds to watch for a viewer that dies at once (≥ 0; never longer).
    Returns:
        a :class:`ViewerLaunch`; never raises for a missing or dying viewer, never blocks
        longer than ``grace`` s.
    """
    path = Path(path)
    env = dict(os.environ if env is None else env)
    viewer = viewer if viewer is not None else find_viewer()
    if not path.is_file():
        return ViewerLaunch(False, None, viewer, f"no recording at {path} to open in the viewer")
    if viewer is None:
        return ViewerLaunch(False, None, None,
                            f"the Rerun viewer 'rerun' is neither next to {sys.executable} nor "
                            f"on PATH (it comes with the rerun-sdk package); to look at "
                            f"{path}:\n" + instead(path, None))
    if not has_display(env, platform):
        return ViewerLaunch(False, None, viewer,
                            f"no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so "
                            f"the viewer was not started; to look at {path}:\n"
                            + instead(path, viewer))
    err = tempfile.TemporaryFile()
    try:
        detach = (getattr(subprocess, "DETACHED_PROCESS", 0)
                  | getattr(subprocess, "CREATE_NEW_PROCESS_GROUP", 0)) if os.name == "nt" else 0
        proc = subprocess.Popen([str(viewer), str(path)], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=err, env=env,
                                start_new_session=True, close_fds=True, creationflags=detach)
    except OSError as e:
        err.close()
        return ViewerLaunch(False, None, viewer, f"the viewer {viewer} could not be started "
                            f"({e.strerror or e}); to look at {path}:\n" + instead(path, viewer))
    deadline = time.monotonic() + max(0.0, float(grace))
    code = proc.poll()
    while code is None and time.monotonic() < deadline:
        time.sleep(0.05)
        code = proc.poll()
    if code is None:
        err.close()   # the viewer keeps its own handle; nothing here waits on it
        return ViewerLaunch(True, proc.pid, viewer,
                            f"viewer started (pid {proc.pid}): {viewer} {path}")
    err.seek(0)
    lines = [ln for ln in err.read(65536).decode(errors="replace").splitlines() if ln.strip()]
    err.close()
    why = f": {_plain(lines[-1])}" if lines else ""
    return ViewerLaunch(False, None, viewer,
                        f"the viewer {viewer} exited at once with status {code}{why}; to look "
                        f"at {path}:\n" + instead(path, viewer))


def _plain(line: str) -> str:
    """A log line without terminal colour codes, at most 300 characters."""
    import re

    return re.sub(r"\x1b\[[0-9;]*m", "", line).strip()[:300]


def show(path: str | Path, stream: TextIO | None = None, *, viewer: Path | None = None,
         env: Mapping[str, str] | None = None, platform: str | None = None,
         grace: float = GRACE_S) -> ViewerLaunch:
    """:func:`open_viewer` and its message printed to ``stream`` (stderr by default),
    prefixed ``twinrig: `` (``note`` when the viewer could not be started)."""
    launch = open_viewer(path, viewer=viewer, env=env, platform=platform, grace=grace)
    out = sys.stderr if stream is None else stream
    prefix = "twinrig: " if launch.started else "twinrig: note: "
    out.write(prefix + launch.message + "\n")
    out.flush()
    return launch
