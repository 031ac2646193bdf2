"""Helpers to run an emulator in a thread or a subprocess (tests, benchmarks, rehearsals).

Everything binds 127.0.0.1 and every wait is bounded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from hw import protocol as P
from hw.emulator import Emulator, EmulatorOptions
from hw.rigs import RigSpec

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def emulator_thread(spec: RigSpec, realtime: bool = False, options: EmulatorOptions | None = None,
                    log: str | Path | None = None, max_wall: float = 120.0) -> Iterator[Emulator]:
    """An :class:`Emulator` serving on 127.0.0.1 in a daemon thread for the ``with`` body."""
    emu = Emulator(spec, "127.0.0.1", 0, realtime=realtime, options=options, log=log)
    stop = threading.Event()
    th = threading.Thread(target=emu.serve, kwargs=dict(stop=stop, max_wall=max_wall), daemon=True)
    th.start()
    try:
        yield emu
    finally:
        stop.set()
        th.join(timeout=10.0)


def spawn(args: list[str], **kw) -> subprocess.Popen:
    """``python -m ...`` in the project root with the test interpreter."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen([sys.executable, *args], cwd=str(ROOT), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def spawn_emulator(rig: str, *extra: str, timeout: float = 30.0) -> tuple[subprocess.Popen, int]:
    """Start ``python -m hw.emulator RIG --port 0 ...`` and return (process, port)."""
    proc = spawn(["-m", "hw.emulator", rig, "--host", "127.0.0.1", "--port", "0", *extra])
    t_end = time.monotonic() + timeout
    line = ""
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        if line.startswith("listening on "):
            port = int(line.split()[2].rsplit(":", 1)[1])
            return proc, port
        if proc.poll() is not None:
            break
    proc.kill()
    err = proc.stderr.read() if proc.stderr else ""
    raise RuntimeError(f"emulator did not start: {line!r} {err}")


def wait_for(cond, timeout: float, interval: float = 0.01) -> bool:
    """Poll ``cond()`` until it is true or ``timeout`` s passed; returns the last value."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(interval)
    return bool(cond())


def count_lines(path: str | Path, word: str = '"sample"') -> int:
    p = Path(path)
    if not p.is_file():
        return 0
    with open(p, "rb") as f:
        return sum(1 for line in f if word.encode() in line)


def offset_feedback(channel: int, offset: float, from_sample: int) -> Callable[[str, bytes], bytes]:
    """A ``tamper`` for :class:`hw.relay.Relay`: the STATE datagrams to the adapter read
    ``offset`` (rad or m) more on ``channel`` from sample ``from_sample`` on, re-encoded with
    their session and sequence number. A test double of a sensor fault that the rig itself
    does not see, so only the adapter's own checks can catch it."""
    def tamper(direction: str, data: bytes) -> bytes:
        if direction != "to_adapter":
            return data
        try:
            pkt = P.decode(data)
        except P.ProtocolError:
            return data
        m = pkt.msg
        if not isinstance(m, P.State):
            return data
        hit = np.arange(m.first, m.first + m.values.shape[0]) >= from_sample
        if not hit.any():
            return data
        vals = m.values.copy()
        vals[hit, channel] += offset
        return P.encode(dataclasses.replace(m, values=vals), pkt.session, pkt.seq)
    return tamper
