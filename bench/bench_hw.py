"""Benchmark of the lab path (protocol v2) on loopback: prints measured figures, asserts nothing.

Every party that matters for timing runs in its own process (``python -m hw.emulator`` via
:func:`hw.testing.spawn_emulator`, the adapter as this script in ``--child`` mode via
:func:`hw.testing.spawn`, which plays a plan with :func:`hw.runner.run_plan` through
:class:`hw.adapter.UdpActuators`, as ``twinrig run`` does), authenticated with the test key
(:func:`hw.testing.write_test_key`). Everything binds 127.0.0.1; every wait is bounded.

1. **Datagrams/s the rig can authenticate**: :func:`hw.protocol.decode` of typical
   SETPOINTS, STATE and HEARTBEAT datagrams under a session key and unkeyed
   (``--insecure-loopback``), the tag check alone, the emulator's whole receive path
   (``Emulator._handle``: peek, rate limit, decode, anti-replay window, set-point guard,
   buffer) and the guard alone, against what the belt at 8 kHz needs.
2. **Adapter update rate and round trip** (unpaced emulator, no log): set-points/s through
   adapter + emulator against the rig's rate 1/T; SETPOINTS k → the STATE carrying sample k.
3. **Late ticks of the realtime emulator** (``--realtime``, with ``--log`` and, for the belt,
   also without) at 8 kHz (belt) and 500 Hz (gantry): ticks, ticks later than one period,
   p99 and worst lateness, from the emulator's log and from the adapter's
   ``run.meta["rig_timing"]`` (what ``twinrig run`` writes to metrics.json as
   ``rig_late_*``). ``--max-lateness 1`` so that a stall is measured, not stopped; the line
   says whether the default 50 ms would have stopped the run.
4. **Supervision stop latency**: the adapter process is frozen (SIGSTOP) mid-run; latency is
   the emulator log's ``stop`` event ``wall`` minus the SIGSTOP time, against the 0.1 s
   supervision timeout; with the samples the rig played after the freeze (the last sample
   line in its log at the freeze, against the stop's ``sample``) and its stop ramp. Gantry at
   2 ms and belt at 125 µs, a fresh emulator (``--initial PLAN_DIR``) per repetition.
5. **Peak RSS against plan length**: belt plans of 15 s and 240 s at 125 µs (120 k and 1.92 M
   samples; compensated trapezoid moves 0 ↔ 50 rad back to back, then held; checked with
   ``hw.limits.check_plan``), run unpaced through an emulator with ``--log``; the peak RSS
   (``VmHWM``) of the emulator and of the adapter process, and the ratio (goal for the
   emulator: within 20 %). The 240 s run dominates the wall time (≈ 100 s: the emulator
   plays and logs ≈ 20 k samples/s).

6. **CANopen cycle statistics at 2 ms** (``canopen``): the gantry's four CiA 402 drives
   emulated in another process (``twinrig emulate gantry --bus ...``) on python-can's
   udp_multicast bus; the master (:class:`hw.canopen_backend.CanopenActuators`, ``paced``)
   sends RPDOs + SYNC by the wall clock at 2 ms. Printed: configure time (SDO configuration of
   four drives), SYNC lateness (p50, p99, worst, cycles later than one period, and how far the
   schedule slipped: a late SYNC is never caught up with a burst), the round trip
   SYNC → the last drive's TPDO1, the bus budget of the cycle at 1 Mbit/s; and the lockstep
   rate (cycles/s when the next cycle waits for the answers, as the tests run).

Run: ``/work/main/.venv/bin/python bench/bench_hw.py [--quick] [--only SECTION ...]``
(default ≈ 3 min on 2 cores at a load of 2, longer on a more loaded machine; ``--quick``
≈ 30 s with shorter plans and fewer repetitions). Numbers are measured in this run; nothing
here is a pass/fail test. Each section ends with its wall time and the load average, since
the realtime figures depend on what else the machine runs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import signal
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
SECTIONS = ("auth", "link", "lateness", "supervision", "rss", "canopen")
SUPERVISION_TIMEOUT = 0.1
#: supervision timeout of the long unpaced runs of section 5, s: on a loaded machine a pause
#: of the adapter of more than 0.1 s is likely somewhere in 4 minutes and would end the run
#: (that is what supervision is for; section 4 measures it), so the memory figure is taken
#: with a generous one
RSS_SUPERVISION = 1.0
#: the belt's plan pieces: a compensated trapezoid 0 → BELT_SWING rad and back
BELT_SWING = 50.0
#: gantry corner points (m) the gantry plans move between, per joint A.x, A.y, B.x, B.y
GANTRY_P0 = (0.1, 0.3, 0.3, 0.1)
GANTRY_P1 = (0.3, 0.1, 0.1, 0.3)


# ----------------------------------------------------------------------------- plans
def belt_cycle_plan(seconds: float):
    """A belt plan of exactly ``seconds`` s at 125 µs (N = seconds/T + 1 samples):
    compensated trapezoid moves 0 → 50 rad → 0 → … (``planners.belt.plan_belt``, each
    rest to rest) back to back while whole moves fit, then holding where the last one ended.
    Columns ``belt.motor`` (the command) and ``belt.reference``."""
    from planners.belt import BeltMoveSpec, plan_belt
    from planners.plan import Plan
    ts = 125e-6
    n = round(seconds / ts) + 1
    pieces = [plan_belt(BeltMoveSpec(q_to=BELT_SWING)),
              plan_belt(BeltMoveSpec(q_from=BELT_SWING, q_to=0.0))]
    us, rs, m, i = [], [], 0, 0
    while True:
        p = pieces[i % 2]
        u, r = p.columns["belt.motor"], p.columns["belt.reference"]
        if m:
            u, r = u[1:], r[1:]          # each piece starts where the last one rests
        if m + u.size > n:
            break
        us.append(u)
        rs.append(r)
        m += u.size
        i += 1
    if not us:
        u, r = np.zeros(n), np.zeros(n)
    else:
        u, r = np.concatenate(us), np.concatenate(rs)
        u = np.concatenate([u, np.full(n - u.size, u[-1])])
        r = np.concatenate([r, np.full(n - r.size, r[-1])])
    return Plan("belt", "bench_hw: trapezoid+compensator moves, then hold", np.arange(n) * ts,
                {"belt.motor": u, "belt.reference": r}, ("belt.motor",), ts,
                params={"moves": i, "swing_rad": BELT_SWING}, metrics={})


def belt_move_plan(q_to: float):
    """One compensated trapezoid move from 0 (the emulated belt's home) to ``q_to`` rad."""
    from planners.belt import BeltMoveSpec, plan_belt
    return plan_belt(BeltMoveSpec(q_to=q_to))


def gantry_cycle_plan(seconds: float, fraction: float = 0.5):
    """A gantry plan of exactly ``seconds`` s at 2 ms: synchronised trapezoid moves
    (``hw.approach.plan_approach`` at ``fraction`` of the limits) between GANTRY_P0 and
    GANTRY_P1 with 0.2 s holds, starting at GANTRY_P0 (the emulator gets ``--initial``)."""
    from hw.approach import plan_approach
    from hw.rigs import rig_spec
    from planners.plan import Plan
    spec = rig_spec("gantry")
    T = spec.period
    n = round(seconds / T) + 1
    p0, p1 = np.array(GANTRY_P0), np.array(GANTRY_P1)
    go = plan_approach(spec, p0, p1, fraction).commands()
    back = plan_approach(spec, p1, p0, fraction).commands()
    hold = round(0.2 / T)
    parts, m, i = [go], go.shape[0], 1
    while True:
        seg = back if i % 2 else go
        piece = np.vstack([np.repeat(seg[:1], hold, axis=0), seg[1:]])
        if m + piece.shape[0] > n:
            break
        parts.append(piece)
        m += piece.shape[0]
        i += 1
    u = np.vstack(parts)
    if u.shape[0] > n:
        raise ValueError(f"a gantry plan of {seconds:g} s is shorter than one move "
                         f"({(u.shape[0] - 1) * T:g} s)")
    u = np.vstack([u, np.repeat(u[-1:], n - u.shape[0], axis=0)])
    return Plan("gantry", "bench_hw: synchronised trapezoids (hw.approach)", np.arange(n) * T,
                {j: u[:, k] for k, j in enumerate(spec.joints)}, spec.joints, T,
                params={"fraction": fraction, "moves": i}, metrics={})


def plan_peaks(plan) -> str:
    """The plan's peaks against the rig's limits (``hw.limits.check_plan``: it refuses a plan
    beyond them)."""
    from hw.limits import check_plan, command_matrix
    from hw.rigs import rig_spec
    spec = rig_spec(plan.rig)
    chk = check_plan(spec, spec.joints, command_matrix(spec, plan.joints, plan.commands()),
                     plan.ts)
    lim = spec.limits[0]
    v = max(chk.peak_velocity.values())
    a = max(chk.peak_acceleration.values())
    return (f"peak |v| {v:.3g} ≤ {lim.velocity:g} {lim.unit}/s, peak |a| {a:.4g} ≤ "
            f"{lim.acceleration:g} {lim.unit}/s² (hw.limits.check_plan passes)")


# ----------------------------------------------------------------------------- child
def child_main(cfg_text: str) -> int:
    """``--child CONFIG``: the adapter process. Plays a plan through UdpActuators with
    run_plan and prints one line ``RESULT {json}``."""
    cfg = json.loads(cfg_text)
    from hw.adapter import UdpActuators
    from hw.protocol import load_key
    from hw.rigs import rig_spec
    from hw.runner import RunOptions, run_plan
    from models.errors import TwinrigError
    from planners.plan import Plan
    spec = rig_spec(cfg["rig"])
    if "belt_seconds" in cfg:
        plan = belt_cycle_plan(float(cfg["belt_seconds"]))
    else:
        plan = Plan.load(cfg["plan_dir"])
    out: dict = {"n": plan.n}
    t0 = time.perf_counter()
    try:
        with UdpActuators(spec, "127.0.0.1", int(cfg["port"]), key=load_key(cfg["key"])) as act:
            run = run_plan(plan, act, RunOptions(deadline=float(cfg["deadline"])))
            out.update(ok=True, samples=run.n, wall=run.meta["wall_time"],
                       rig_timing=run.meta.get("rig_timing"), stats=act.stats)
    except TwinrigError as e:
        out.update(ok=False, error=f"{type(e).__name__}: {e}")
    out["total_wall"] = time.perf_counter() - t0
    out["vm_hwm_mb"] = vm_hwm()
    print("RESULT " + json.dumps(out), flush=True)
    return 0


# ----------------------------------------------------------------------------- processes
class Procs:
    """The processes this benchmark started (killed by their own handle on the way out)."""

    def __init__(self) -> None:
        self.live: list = []

    def add(self, p):
        self.live.append(p)
        return p

    def finish(self, p, timeout: float = 10.0, interrupt: bool = False) -> None:
        """End ``p`` (SIGINT first if ``interrupt``, else SIGKILL), waiting at most ``timeout``."""
        if p.poll() is None and interrupt:
            p.send_signal(signal.SIGINT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=timeout)
        if p.poll() is None:
            p.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=timeout)
        for f in (p.stdout, p.stderr):
            if f:
                with contextlib.suppress(OSError):
                    f.close()
        if p in self.live:
            self.live.remove(p)

    def close_all(self) -> None:
        for p in list(self.live):
            self.finish(p, timeout=5.0)


PROCS = Procs()


def spawn_child(cfg: dict):
    from hw.testing import spawn
    return PROCS.add(spawn([str(HERE), "--child", json.dumps(cfg)]))


def start_emulator(rig: str, *extra: str, key: Path):
    from hw.testing import spawn_emulator
    proc, port = spawn_emulator(rig, *extra, key_file=key)
    PROCS.add(proc)
    return proc, port


def wait_exit(p, timeout: float) -> tuple[int | None, str, str]:
    """Wait (at most ``timeout`` s, then kill) for ``p`` to exit; (exit code, or None if it
    had to be killed, its stdout, its stderr)."""
    try:
        out, err = p.communicate(timeout=timeout)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        p.kill()
        try:
            out, err = p.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            out, err = "", ""
        rc = None
    PROCS.finish(p)
    return rc, out or "", err or ""


def vm_hwm(pid: int | str = "self") -> float:
    """Peak resident set size of a live process, MB (``VmHWM`` of ``/proc/<pid>/status``).

    Not ``getrusage``/``wait4``: the ``ru_maxrss`` of a child started by ``subprocess`` also
    counts the address space it had before ``exec`` (this benchmark's), so it reads at least
    the benchmark's own size (146 MB for an emulator whose VmHWM was 63 MB)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def wait_log_text(path: Path, text: bytes, timeout: float) -> bool:
    """Wait (bounded) until the last 4 KiB of the log at ``path`` contain ``text``."""
    t_end = time.monotonic() + timeout
    while True:
        try:
            with open(path, "rb") as f:
                f.seek(max(0, path.stat().st_size - 4096))
                if text in f.read():
                    return True
        except OSError:
            pass
        if time.monotonic() > t_end:
            return False
        time.sleep(0.05)


def child_result(out: str, err: str) -> dict:
    for line in out.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    return {"ok": False, "error": f"no result; stderr: {err.strip()[-400:]!r}"}


class LogTail:
    """Follows an emulator run log (JSON lines) as it is written: the last sample index, the
    samples logged in state STOPPING, and the events."""

    _SAMPLE = b'{"type": "sample", "k": '

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0
        self.rest = b""
        self.last_k = -1
        self.stopping = 0
        self.events: list[dict] = []

    def poll(self) -> None:
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                data = f.read()
        except FileNotFoundError:
            return
        self.offset += len(data)
        lines = (self.rest + data).split(b"\n")
        self.rest = lines.pop()
        for ln in lines:
            if ln.startswith(self._SAMPLE):
                i = len(self._SAMPLE)
                self.last_k = int(ln[i:ln.index(b",", i)])
                if ln.endswith(b'"STOPPING"}'):
                    self.stopping += 1
            elif ln.startswith(b'{"type": "event"'):
                self.events.append(json.loads(ln))

    def event(self, what: str) -> dict | None:
        return next((e for e in self.events if e.get("what") == what), None)

    def wait_event(self, what: str, timeout: float, interval: float = 0.002) -> dict | None:
        t_end = time.monotonic() + timeout
        while True:
            self.poll()
            ev = self.event(what)
            if ev is not None or time.monotonic() > t_end:
                return ev
            time.sleep(interval)


def log_events(path: Path) -> list[dict]:
    """Every event line of a run log (sample lines skipped without parsing)."""
    out = []
    try:
        with open(path, "rb") as f:
            for ln in f:
                if ln.startswith(b'{"type": "event"'):
                    out.append(json.loads(ln))
    except FileNotFoundError:
        pass
    return out


def ms(x: float) -> str:
    v = x * 1e3
    return f"{v:.0f} ms" if abs(v) >= 100 else f"{v:.3g} ms"


def quantile_ms(x: float) -> str:
    """A lateness quantile of :class:`hw.guard.Lateness`: its histogram ends at 0.1 s, so a
    quantile there means "at least 100 ms"."""
    from hw.guard import Lateness
    top = Lateness.BINS * 1e-6
    return f"≥ {ms(top)} (histogram top)" if x >= top - 1e-9 else ms(x)


# ----------------------------------------------------------------------------- 1. auth
def best_chunk(items: list, fn) -> float:
    """Items per second over the fastest of 4 consecutive chunks of ``items`` (taken in
    order: sequence numbers and sample indices must advance)."""
    k = len(items) // 4
    best = float("inf")
    for c in range(4):
        t0 = time.perf_counter()
        for x in items[c * k:(c + 1) * k]:
            fn(x)
        best = min(best, time.perf_counter() - t0)
    return k / best


def bench_auth(quick: bool) -> None:
    from hw import protocol as P
    from hw.emulator import Emulator, EmulatorOptions
    from hw.guard import SetpointGuard
    from hw.rigs import rig_spec
    from hw.testing import TEST_KEY, RawPeer

    print("\n== 1. datagrams/s the rig can authenticate (this process, one core) ==")
    sid = 0x2468ACE1
    skey = P.session_key(TEST_KEY, P.new_nonce(), P.new_nonce(), sid)
    nsp1, nsp4, nst2 = P.max_setpoints(1), P.max_setpoints(4), P.max_states(2)
    cases = [
        (f"SETPOINTS belt ({nsp1} set-points)", P.Setpoints(0, np.linspace(0, 1, nsp1)[:, None]),
         nsp1),
        (f"SETPOINTS gantry ({nsp4} × 4)", P.Setpoints(0, np.full((nsp4, 4), 0.2)), nsp4),
        (f"STATE belt ({nst2} samples × 2)", P.State(
            P.RigState.RUNNING, P.Reason.NONE, 4000, 0, np.zeros((nst2, 2)),
            np.ones((nst2, 2), bool)), nst2),
        ("HEARTBEAT", P.Heartbeat(), 0),
    ]
    reps = 2000 if quick else 10000

    def rate(fn, data: bytes, key: bytes) -> float:
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(reps):
                fn(data, key)
            best = min(best, time.perf_counter() - t0)
        return reps / best

    def tag_only(data: bytes, key: bytes) -> None:
        P._tag(key, data[:-P.TAG_LEN], False)

    print(f"  {'datagram':34s} {'bytes':>5s} {'decode, session key':>20s} {'unkeyed':>12s} "
          f"{'tag check alone':>16s}")
    for name, msg, n in cases:
        d = P.encode(msg, sid, 7, skey)
        d0 = P.encode(msg, sid, 7, b"")
        r_k, r_0, r_t = rate(P.decode, d, skey), rate(P.decode, d0, b""), rate(tag_only, d, skey)
        extra = f"  = {r_k * n / 1e6:.2f} M set-points/s" if name.startswith("SETPOINTS") else ""
        print(f"  {name:34s} {len(d):5d} {r_k:15,.0f} /s {r_0:9,.0f} /s {r_t:13,.0f} /s{extra}")

    # The emulator's whole receive path, in process: a real handshake with RawPeer, then
    # Emulator._handle on pre-built authentic datagrams (the rate limit lifted, and the buffer
    # large enough that every SETPOINTS batch is checked by the guard and buffered).
    spec = rig_spec("belt")
    n_dg = 2000 if quick else 8000
    emu = Emulator(spec, "127.0.0.1", 0, key=TEST_KEY, options=EmulatorOptions(
        capacity=(n_dg + 1) * nsp1, peer_rate=1e9, peer_burst=1e9))
    peer = RawPeer(emu.address, spec=spec)
    try:
        peer.send(P.Hello(spec.name, spec.n_joints, spec.n_channels, P.period_ns(spec.period),
                          peer.nonce))
        t_end = time.monotonic() + 5.0
        while peer.ack is None and time.monotonic() < t_end:
            emu.poll(0.005)
            peer.pump(0.005)
        peer.send(P.Heartbeat())            # proves the key: the session begins
        for _ in range(5):
            emu.poll(0.005)
        addr = peer.sock.getsockname()
        if emu.s is None or not emu.s.confirmed:
            print("  emulator _handle path: no session could be set up (skipped)")
            return
        def handle(d: bytes) -> None:
            emu._handle(d, addr, None)

        r_hb = best_chunk([peer.datagram(P.Heartbeat()) for _ in range(n_dg)], handle)
        zeros = np.zeros((nsp1, 1))
        r_sp = best_chunk([peer.datagram(P.Setpoints(i * nsp1, zeros)) for i in range(n_dg)],
                          handle)
        buffered = emu.s.end
        rejected = emu.stats.rejected_auth + emu.stats.rejected_old_seq + emu.stats.rate_limited
    finally:
        peer.close()
        emu.close()
    g = SetpointGuard(spec, np.zeros(1))
    batch = np.zeros((nsp1, 1))
    r_g = best_chunk(list(range(n_dg)), lambda i: g.check(i * nsp1, batch))
    print("  emulator receive path (Emulator._handle: peek, rate limit, decode, anti-replay, "
          "dispatch; rate limit lifted):")
    print(f"    HEARTBEAT                        {r_hb:12,.0f} datagrams/s")
    print(f"    SETPOINTS belt, guard + buffer   {r_sp:12,.0f} datagrams/s = "
          f"{r_sp * nsp1 / 1e6:.2f} M set-points/s ({buffered:,} of {n_dg * nsp1:,} buffered, "
          f"{rejected} rejected)")
    print(f"    of which SetpointGuard.check     {r_g:12,.0f} batches/s")
    need = 1 / spec.period / nsp1 + 50
    print(f"  the belt at 8 kHz needs ≈ {need:.0f} datagrams/s from its adapter "
          f"({1 / spec.period:,.0f} set-points/s in batches of {nsp1}, + ≤ 50 heartbeats/s): "
          f"{r_sp / need:,.0f}× headroom, ≈ {100 * need / r_sp:.1f} % of a core; datagrams over "
          f"the per-peer limit ({EmulatorOptions().peer_rate:,.0f}/s, burst "
          f"{EmulatorOptions().peer_burst:,.0f}) are dropped unread")


# ----------------------------------------------------------------------------- 2. link
def bench_link(quick: bool, tmp: Path, key: Path) -> None:
    from hw import protocol as P
    from hw.rigs import rig_spec
    from hw.runner import RunOptions, run_plan
    from hw.testing import TEST_KEY, RawPeer, adapter
    from models.errors import TwinrigError

    print("\n== 2. adapter update rate and round trip (emulator unpaced, no log, own process; "
          "adapter in this process) ==")
    cases = [("belt", belt_move_plan(20.0 if quick else BELT_SWING))]
    if not quick:
        cases.append(("gantry", gantry_cycle_plan(6.0)))
    for rig, plan in cases:
        spec = rig_spec(rig)
        extra = ()
        if rig == "gantry":
            d = tmp / "link_gantry_plan"
            plan.save(d)
            extra = ("--initial", str(d))
        emu, port = start_emulator(rig, *extra, "--sessions", "1", "--max-wall", "120", key=key)
        try:
            with adapter(spec, ("127.0.0.1", port)) as act:
                t0 = time.perf_counter()
                run = run_plan(plan, act, RunOptions(deadline=120.0))
                wall = time.perf_counter() - t0
            r = run.n / wall
            print(f"  {rig:6s} {run.n:7,d} samples in {wall:6.3f} s: {r:9,.0f} set-points/s = "
                  f"{r * spec.period:5.2f} × the rig rate {1 / spec.period:,.0f}/s "
                  f"(limited by the slower of adapter and unpaced emulator)")
        except TwinrigError as e:
            print(f"  {rig}: run failed: {type(e).__name__}: {e}")
        finally:
            PROCS.finish(emu, interrupt=True)

    # round trip: SETPOINTS k to a RUNNING unpaced emulator with an empty buffer, until the
    # STATE carrying sample k comes back (protocol both ways, authenticated, + one servo tick)
    spec = rig_spec("belt")
    n = 100 if quick else 400
    emu, port = start_emulator("belt", "--sessions", "1", "--max-wall", "60", key=key)
    peer = RawPeer(("127.0.0.1", port), key=TEST_KEY, spec=spec)
    lat = []
    try:
        ack = peer.hello(wait=5.0)
        if ack is None or peer.skey is None:
            print("  round trip: no handshake (skipped)")
            return
        held = np.array(ack.held)
        peer.send(P.Setpoints(0, held[None, :]))
        peer.send(P.Start(n + 1, tuple(held)))
        for k in range(1, n + 1):
            t0 = time.perf_counter()
            peer.send(P.Setpoints(k, held[None, :]))
            t_end = t0 + 0.5
            ok = False
            while not ok:
                left = t_end - time.perf_counter()
                if left <= 0:
                    break
                r, _, _ = select.select([peer.sock], [], [], left)
                if not r:
                    break
                try:
                    data = peer.sock.recv(65536)
                    m = P.decode(data, peer.skey).msg
                except (OSError, P.ProtocolError):
                    continue
                ok = isinstance(m, P.State) and m.first <= k < m.first + m.values.shape[0]
            if ok:
                lat.append(time.perf_counter() - t0)
        peer.send(P.Bye())
    finally:
        peer.close()
        PROCS.finish(emu, interrupt=True)
    if lat:
        a = np.array(lat)
        print(f"  round trip SETPOINTS k → STATE with sample k (belt, authenticated): median "
              f"{np.median(a) * 1e3:.3f} ms, p99 {np.percentile(a, 99) * 1e3:.3f} ms, max "
              f"{a.max() * 1e3:.3f} ms over {a.size} set-points ({a.size / n:.0%} answered); "
              f"the belt's period is {spec.period * 1e3:g} ms")
    else:
        print("  round trip: no answer")


# ----------------------------------------------------------------------------- 3. lateness
def lateness_run(rig: str, plan, tmp: Path, key: Path, log: bool = True) -> None:
    """One realtime run of ``plan``; prints the emulator's lateness figures (its log's ``end``
    event, or, without a log, the adapter's ``rig_timing``)."""
    from hw.rigs import rig_spec
    spec = rig_spec(rig)
    secs = plan.duration
    d = tmp / f"late_{rig}_plan"
    plan.save(d)
    path = tmp / f"late_{rig}.jsonl"
    emu, port = start_emulator(rig, "--realtime", *(("--log", str(path)) if log else ()),
                               "--max-lateness", "1", "--initial", str(d), "--sessions", "1",
                               "--max-wall", str(60 + 3 * secs), key=key)
    child = spawn_child({"rig": rig, "port": port, "key": str(key), "plan_dir": str(d),
                         "deadline": 30 + 3 * secs})
    _, out, err = wait_exit(child, 60 + 3 * secs)
    res = child_result(out, err)
    wait_exit(emu, 15.0)
    evs = log_events(path) if log else []
    path.unlink(missing_ok=True)
    end = next((e for e in evs if e["what"] == "end"), None)
    stops = [e for e in evs if e["what"] == "stop"]
    rt = res.get("rig_timing")
    label = f"  {rig:6s} {1 / spec.period:6,.0f} Hz, {'--log   ' if log else 'no log  '}:"
    if end is not None and end.get("ticks"):
        ticks, late = int(end["ticks"]), int(end["late_ticks"])
        p99, worst = float(end["late_p99_s"]), float(end["late_worst_s"])
        src = "emulator log"
    elif rt:
        ticks, late = int(res.get("samples") or plan.n), int(rt["late_ticks"])
        p99, worst = float(rt["late_p99_s"]), float(rt["late_worst_s"])
        src = "adapter's rig_timing"
    else:
        print(f"{label} no lateness figures (adapter: {res.get('error', 'ok')})")
        return
    print(f"{label} {ticks:6,d} ticks, {late:6,d} late by > 1 period ({late / ticks:6.2%}), "
          f"p99 {quantile_ms(p99)}, worst {ms(worst)} = {worst / spec.period:,.0f} periods; the default "
          f"--max-lateness 50 ms {'would have stopped it (OVERRUN)' if worst > 0.05 else 'not reached'}"
          f" [{src}]")
    if rt and log:
        print(f"         adapter's run.meta['rig_timing'] (twinrig run's metrics.json rig_late_*): "
              f"late_ticks {rt['late_ticks']}, p99 {quantile_ms(rt['late_p99_s'])}, worst "
              f"{ms(rt['late_worst_s'])}")
    for s in stops:
        race = (" (after the last sample: the adapter's STOP on deactivate() overtook the rig's "
                "DONE)" if s["reason"] == "REQUESTED" and s["sample"] == plan.n else "")
        print(f"         emulator logged a stop: {s['reason']} at sample {s['sample']} of "
              f"{plan.n}: {s['text'].split(' (')[0][:110]}{race}")
    if not res.get("ok") and not stops:
        print(f"         adapter: {res.get('error', '')[:200]}")


def bench_lateness(quick: bool, tmp: Path, key: Path) -> None:
    secs = 1.5 if quick else 5.0
    print(f"\n== 3. late ticks of the realtime emulator (--realtime --max-lateness 1; {secs:g} s "
          f"plans; adapter in its own process) ==")
    lateness_run("belt", belt_cycle_plan(secs), tmp, key)
    if not quick:
        lateness_run("belt", belt_cycle_plan(secs), tmp, key, log=False)
    lateness_run("gantry", gantry_cycle_plan(secs), tmp, key)


# ----------------------------------------------------------------------------- 4. supervision
def supervision_runs(rig: str, plan, reps: int, tmp: Path, key: Path) -> None:
    from hw.rigs import rig_spec
    spec = rig_spec(rig)
    d = tmp / f"sup_{rig}_plan"
    plan.save(d)
    lat, after, ramp, notes = [], [], [], []
    for i in range(reps):
        log = tmp / f"sup_{rig}_{i}.jsonl"
        emu, port = start_emulator(rig, "--realtime", "--log", str(log), "--supervision-timeout",
                                   str(SUPERVISION_TIMEOUT), "--max-lateness", "1",
                                   "--initial", str(d), "--max-wall", "60", key=key)
        child = spawn_child({"rig": rig, "port": port, "key": str(key), "plan_dir": str(d),
                             "deadline": 60})
        try:
            tail = LogTail(log)
            if tail.wait_event("start", 30.0, interval=0.005) is None:
                out = ""
                if child.poll() is not None:
                    out = child.stdout.read()
                notes.append(f"run {i}: never started ({child_result(out, '').get('error')})")
                continue
            time.sleep(0.3 + 0.07 * i)        # freeze at a different phase each time
            t_freeze = time.time()
            os.kill(child.pid, signal.SIGSTOP)
            tail.poll()
            k_freeze = tail.last_k
            ev = tail.wait_event("stop", 5.0)
            if ev is None:
                notes.append(f"run {i}: no stop within 5 s of the freeze")
                continue
            if ev.get("reason") != "LINK_QUIET":
                notes.append(f"run {i}: stopped for {ev.get('reason')}: {ev.get('text')}")
            time.sleep(0.2)
            tail.poll()
            lat.append(float(ev["wall"]) - t_freeze)
            after.append(int(ev["sample"]) - (k_freeze + 1))
            ramp.append(tail.stopping)
        finally:
            PROCS.finish(child)
            PROCS.finish(emu, interrupt=True)
            log.unlink(missing_ok=True)
    if lat:
        print(f"  {rig:6s} (T = {spec.period * 1e6:g} µs, {len(lat)} freezes): stop latency "
              f"median {ms(statistics.median(lat))}, max {ms(max(lat))} (min {ms(min(lat))}) "
              f"against the {SUPERVISION_TIMEOUT * 1e3:g} ms timeout; played after the freeze: "
              f"median {statistics.median(after):.0f}, max {max(after)} samples "
              f"(= {max(after) * spec.period * 1e3:.3g} ms), then a stop ramp of "
              f"{min(ramp)}–{max(ramp)} samples")
        print("         each: " + ", ".join(f"{x * 1e3:.1f} ms/{n}" for x, n in zip(lat, after)))
    for n in notes:
        print(f"  {rig}: {n}")


def bench_supervision(quick: bool, tmp: Path, key: Path) -> None:
    reps = 2 if quick else 5
    print(f"\n== 4. supervision stop latency (adapter frozen by SIGSTOP mid-run; emulator "
          f"--realtime --log --supervision-timeout {SUPERVISION_TIMEOUT:g} --max-lateness 1) ==")
    print("  latency = the emulator log's stop event wall time − the SIGSTOP time; the last "
          "datagram before the freeze is up to one heartbeat interval (20 ms) older than the freeze")
    supervision_runs("gantry", gantry_cycle_plan(2.5), reps, tmp, key)
    if not quick:
        supervision_runs("belt", belt_move_plan(40.0), 3, tmp, key)


# ----------------------------------------------------------------------------- 5. rss
def bench_rss(quick: bool, tmp: Path, key: Path) -> None:
    lengths = (3.0, 9.0) if quick else (15.0, 240.0)
    print(f"\n== 5. peak RSS against plan length (belt at 125 µs, unpaced, emulator --log "
          f"--supervision-timeout {RSS_SUPERVISION:g}; VmHWM of each process) ==")
    print(f"  plans: compensated trapezoid moves 0 ↔ {BELT_SWING:g} rad back to back, then a "
          f"hold")
    rows = []
    for secs in lengths:
        plan = belt_cycle_plan(secs)
        n, moves, peaks = plan.n, plan.params["moves"], plan_peaks(plan)
        del plan
        log = tmp / f"rss_{secs:g}.jsonl"
        budget = 120 + 2.0 * secs
        emu, port = start_emulator("belt", "--log", str(log), "--supervision-timeout",
                                   str(RSS_SUPERVISION), "--max-wall", str(budget + 60), key=key)
        try:
            child = spawn_child({"rig": "belt", "port": port, "key": str(key),
                                 "belt_seconds": secs, "deadline": budget})
            _, out, err = wait_exit(child, budget + 30)
            res = child_result(out, err)
            ended = wait_log_text(log, b'"what": "end"', 30.0)
            rss_e = vm_hwm(emu.pid) if ended else float("nan")
        finally:
            PROCS.finish(emu, interrupt=True)
        size = log.stat().st_size / 2**20 if log.exists() else float("nan")
        log.unlink(missing_ok=True)
        rows.append((secs, n, moves, peaks, rss_e, float(res.get("vm_hwm_mb", "nan")), res, size))
    print(f"  {'plan':>6s} {'samples':>10s} {'moves':>5s} {'emulator':>10s} {'adapter':>10s} "
          f"{'run wall':>9s} {'rate':>11s} {'emulator log':>13s}")
    for secs, n, moves, _peaks, rss_e, rss_a, res, size in rows:
        if res.get("ok"):
            wall = float(res["wall"])
            tail = f"{wall:8.1f}s {res['samples'] / wall:8,.0f}/s {size:9.0f} MB"
        else:
            tail = f"  FAILED: {res.get('error')}"
        print(f"  {secs:5g}s {n:10,d} {moves:5d} {rss_e:7.0f} MB {rss_a:7.0f} MB {tail}")
    print(f"  each plan: {rows[-1][3]}")
    (s0, _, _, _, e0, a0, _, _), (s1, _, _, _, e1, a1, _, _) = rows
    n0, n1 = rows[0][1], rows[1][1]
    print(f"  ratio {s1:g} s / {s0:g} s: emulator {e1 / e0:.2f} (goal: within 20 %, ≤ 1.20), "
          f"adapter {a1 / a0:.2f} (it holds the run in arrays: +{a1 - a0:.0f} MB for "
          f"{n1 - n0:,} more samples)")


# ----------------------------------------------------------------------------- main
def bench_canopen(quick: bool, tmp: Path) -> None:
    """Section 6: the CANopen master paced at 2 ms against emulated drives in a process."""
    print("\n6. CANopen: gantry, 4 emulated CiA 402 drives on udp_multicast, cycle 2 ms")
    try:
        import canopen  # noqa: F401
    except ImportError:
        print("   skipped: the 'canopen' extra is not installed")
        return
    from hw.canopen_backend import CanopenActuators, CanopenOptions
    from hw.canopen_testing import smooth_plan, spawn_drives, stop_drives, unique_bus
    from hw.rigs import rig_spec
    from hw.runner import RunStopped, run_plan
    spec = rig_spec("gantry")
    for paced, n in ((True, 500 if quick else 2500), (False, 300 if quick else 1000)):
        plan = smooth_plan(spec, n=n)
        start = ",".join(f"{x:.17g}" for x in plan.commands()[0])
        bus = unique_bus()
        proc = spawn_drives("gantry", bus, "--initial", start, "--max-wall", "300")
        stopped = ""
        try:
            act = CanopenActuators(spec, bus, options=CanopenOptions(paced=paced))
            with act:
                t0 = time.perf_counter()
                act.configure()
                t_cfg = time.perf_counter() - t0
                t0 = time.perf_counter()
                try:
                    run_plan(plan, act)
                except RunStopped as e:   # what a loaded machine does to a 2 ms cycle: said
                    stopped = str(e).split("; log:")[0]
                wall = time.perf_counter() - t0
        except Exception as e:   # noqa: BLE001 - a benchmark reports, it does not stop
            print(f"   {'paced' if paced else 'lockstep'}: failed: {type(e).__name__}: {e}")
            continue
        finally:
            stop_drives(proc)
        if stopped:
            print(f"   {'paced' if paced else 'lockstep'}: {stopped}")
        if paced:
            lt = act.lateness
            rt = np.array(act.round_trip) if act.round_trip else np.zeros(1)
            print(f"   configure (NMT, SDO configuration and PDO mapping of 4 drives): {t_cfg:.2f} s")
            rate = "" if stopped else f" ({lt.count / wall:.0f}/s, goal {1 / spec.period:.0f}/s)"
            print(f"   paced: {lt.count} SYNC cycles sent in {wall:.2f} s{rate}; "
                  f"SYNC lateness p50 {ms(lt.quantile(0.5))}, "
                  f"p99 {ms(lt.quantile(0.99))}, worst {ms(lt.worst)}; "
                  f"{lt.late_ticks} cycles later than one period; the schedule slipped "
                  f"{ms(act.slip)} in all (SYNCs are never sent closer than 0.9 periods)")
            print(f"   round trip SYNC -> last TPDO1: median {ms(float(np.median(rt)))}, "
                  f"p99 {ms(float(np.quantile(rt, 0.99)))}, max {ms(float(rt.max()))}")
            print(f"   bus budget at 1 Mbit/s: {act.budget.describe()}")
        else:
            print(f"   lockstep: {n} cycles in {wall:.2f} s = {n / wall:.0f} cycles/s "
                  f"({n / wall * spec.period:.2f} × the rig's rate)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="shorter plans and fewer repetitions (≈ 30 s)")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, default=None,
                    help="run only these sections")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        return child_main(args.child)
    from hw.testing import write_test_key
    todo = args.only or SECTIONS
    t0 = time.perf_counter()
    print(f"bench_hw{' --quick' if args.quick else ''}: loopback, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench_hw_") as td:
        tmp = Path(td)
        key = write_test_key(tmp)
        runs = {"auth": lambda: bench_auth(args.quick),
                "link": lambda: bench_link(args.quick, tmp, key),
                "lateness": lambda: bench_lateness(args.quick, tmp, key),
                "supervision": lambda: bench_supervision(args.quick, tmp, key),
                "rss": lambda: bench_rss(args.quick, tmp, key),
                "canopen": lambda: bench_canopen(args.quick, tmp)}
        try:
            for name in SECTIONS:
                if name in todo:
                    t1 = time.perf_counter()
                    runs[name]()
                    print(f"  ({name}: {time.perf_counter() - t1:.0f} s wall, load average "
                          f"{os.getloadavg()[0]:.2f})")
        finally:
            PROCS.close_all()
    print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    from models.entry_point import run_script
    raise SystemExit(run_script(__file__, main))
