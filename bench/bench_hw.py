"""Benchmark of the hardware path on loopback (prints measured numbers; asserts nothing).

- adapter update rate: set-points per second the adapter gets through to an unpaced
  emulator, against the rig's rate (1 / period);
- emulator servo-loop jitter in --realtime mode: lateness of each tick against its due time;
- set-point end-to-end latency: a SETPOINTS datagram sent to a READY emulator until its
  STATUS acknowledging it comes back (one round trip through the protocol).

Run: ``/work/venv/bin/python bench/bench_hw.py``
"""

from __future__ import annotations

import socket
import time

import numpy as np

from hw import protocol as P
from hw.adapter import UdpActuators
from hw.rigs import rig_spec
from hw.runner import run_plan
from hw.testing import emulator_thread
from planners.belt import BeltMoveSpec, plan_belt


def update_rate(rig: str = "belt") -> None:
    spec = rig_spec(rig)
    plan = plan_belt(BeltMoveSpec(q_to=10.0))
    with emulator_thread(spec) as emu, UdpActuators(spec, *emu.address) as act:
        t0 = time.perf_counter()
        run = run_plan(plan, act)
        wall = time.perf_counter() - t0
    rate = run.n / wall
    print(f"adapter update rate ({rig}, unpaced emulator): {rate:,.0f} set-points/s "
          f"= {rate * spec.period:.2f} x the rig rate {1 / spec.period:,.0f}/s "
          f"({run.n} samples in {wall:.3f} s)")


def jitter(rig: str = "belt") -> None:
    spec = rig_spec(rig)
    plan = plan_belt(BeltMoveSpec(q_to=3.0))
    with emulator_thread(spec, realtime=True) as emu, UdpActuators(spec, *emu.address) as act:
        run_plan(plan, act)
        late = np.array(emu.jitter)
    print(f"emulator realtime loop ({rig}, period {spec.period * 1e6:.0f} us): tick lateness "
          f"median {np.median(late) * 1e6:.0f} us, p99 {np.percentile(late, 99) * 1e6:.0f} us, "
          f"max {late.max() * 1e6:.0f} us over {late.size} ticks "
          f"(lateness / period p99 = {np.percentile(late, 99) / spec.period:.1f})")


def latency(n: int = 300) -> None:
    """Unpaced emulator, RUNNING with an empty buffer: send set-point k, wait for the STATE
    that carries sample k (protocol both ways + one servo tick)."""
    spec = rig_spec("belt")
    with emulator_thread(spec) as emu:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(1.0)
        seq = [0]

        def send(msg):
            seq[0] += 1
            s.sendto(P.encode(msg, 77, seq[0]), emu.address)

        send(P.Hello("belt", 1, 2, P.period_ns(spec.period)))
        s.recvfrom(65536)
        send(P.Setpoints(0, np.zeros((1, 1))))
        send(P.Start(n + 1, (0.0,)))
        lat = []
        for k in range(1, n + 1):
            t0 = time.perf_counter()
            send(P.Setpoints(k, np.zeros((1, 1))))
            ok = False
            while time.perf_counter() - t0 < 1.0 and not ok:
                try:
                    pkt = P.decode(s.recvfrom(65536)[0])
                except socket.timeout:
                    break
                m = pkt.msg
                ok = isinstance(m, P.State) and m.first <= k < m.first + m.values.shape[0]
            if ok:
                lat.append(time.perf_counter() - t0)
        send(P.Bye())
        s.close()
    lat = np.array(lat)
    print(f"set-point end-to-end latency on loopback (SETPOINTS k -> STATE with sample k): "
          f"median {np.median(lat) * 1e3:.3f} ms, p99 {np.percentile(lat, 99) * 1e3:.3f} ms "
          f"over {lat.size} set-points ({lat.size / n:.0%} answered)")


if __name__ == "__main__":
    update_rate()
    jitter()
    latency()
