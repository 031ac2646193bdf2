"""Helpers to rehearse the CANopen backend against emulated drives in another process (tests,
benchmarks): a bus of its own per call, the drives' process started and stopped with every
wait bounded."""

from __future__ import annotations

import itertools
import os
import select
import subprocess
import time

import numpy as np

from hw.rigs import RigSpec
from hw.testing import spawn
from planners.plan import Plan

_COUNTER = itertools.count()


def unique_bus() -> str:
    """A ``canopen://udp_multicast/...`` URL no other call (in this or another process)
    uses: group and UDP port from the process id and a counter (python-can's udp_multicast
    binds the port on every address, so the port must differ too)."""
    n = next(_COUNTER)
    pid = os.getpid()
    group = f"239.74.{(pid >> 8) & 0xFF}.{(pid + n) & 0xFF}"
    port = 20000 + ((pid * 37 + n * 101) % 12000)   # below Linux's ephemeral ports (32768-)
    return f"canopen://udp_multicast/{group}?port={port}"


def spawn_drives(rig: str, bus: str, *extra: str, timeout: float = 60.0) -> subprocess.Popen:
    """Start ``twinrig emulate RIG --bus BUS ...`` (as ``python -m twinrig``); returns once its
    nodes are on the bus (its first line printed), or raises RuntimeError with its stderr."""
    proc = spawn(["-m", "twinrig", "emulate", rig, "--bus", bus, *extra])
    assert proc.stdout is not None   # spawn() pipes it
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        r, _, _ = select.select([proc.stdout], [], [], 0.1)
        if r:
            line = proc.stdout.readline()
            if line.startswith("drives on "):
                return proc
        if proc.poll() is not None:
            break
    proc.kill()
    err = proc.stderr.read() if proc.stderr else ""
    raise RuntimeError(f"emulated drives did not start: {err}")


def stop_drives(proc: subprocess.Popen, timeout: float = 10.0) -> tuple[str, str]:
    """Terminate the drives' process; (stdout, stderr) of what it printed."""
    if proc.poll() is None:
        proc.terminate()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=timeout)
    return out, err


def smooth_plan(spec: RigSpec, n: int = 200, amplitude: float = 0.02,
                start: np.ndarray | None = None) -> Plan:
    """A rest-to-rest move there and back: out by ``amplitude`` (rad or m) on every joint
    (alternating sign) from ``start`` (default: the middle of each range) and back to it,
    ``n`` samples at the rig's period (so one emulated rig serves many runs)."""
    if start is None:
        start = np.array([0.5 * (lim.lower + lim.upper) for lim in spec.limits])
    ts = spec.period
    t = np.arange(n) * ts
    s = 0.5 * (1 - np.cos(2 * np.pi * t / t[-1])) * amplitude
    cols = {j: start[i] + (s if i % 2 == 0 else -s) for i, j in enumerate(spec.joints)}
    return Plan(spec.name, "test", t, cols, tuple(cols), ts)


def quantised(plan: Plan, spec: RigSpec) -> Plan:
    """``plan`` with every commanded joint rounded to whole encoder increments (what CiA 402
    drives in App. C position units receive as targets)."""
    cols = dict(plan.columns)
    for j in plan.joints:
        cf = spec.encoder(j).counts_per_unit
        cols[j] = np.round(np.asarray(plan[j]) * cf) / cf
    return Plan(plan.rig, plan.planner, plan.t, cols, plan.joints, plan.ts)
