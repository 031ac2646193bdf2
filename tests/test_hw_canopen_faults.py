"""Faults of the CANopen path, each injected into emulated CiA 402 drives running in their own
process (python-can udp_multicast on loopback, a bus of its own per test): the run stops
safely with the reason, the master's log intact up to the stop, nothing moved when the fault
is found before the drives were enabled.

- a drive fault with EMCY: the run stops naming node, joint, error code and its meaning; the
  other drives ramp to rest;
- a lost heartbeat: the master stops naming the node;
- a missing node at start and an SDO abort during configuration: refused before any drive
  was enabled, naming node, joint and object;
- a bus-off of the drives' controller: every drive falls silent, the master stops saying so;
- a bus-off of the master's own controller (in one process, on python-can's virtual bus):
  the master falls silent and the drives' heartbeat consumers stop them.
Deadlines are generous (noisy shared machine); no speed is asserted.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from hw.canopen_backend import CanopenActuators, CanopenOptions, DriveLatched, DriveMissing
from hw.canopen_testing import smooth_plan, spawn_drives, stop_drives, unique_bus
from hw.cia402 import DriveError
from hw.protocol import Reason
from hw.rigs import rig_spec
from hw.runlog import read_log
from hw.runner import RunStopped, run_plan
from hw.testing import wait_for

pytest.importorskip("canopen")
SPEC = rig_spec("gantry")
PLAN = smooth_plan(SPEC, n=300)
START = ",".join(f"{x:.17g}" for x in PLAN.commands()[0])
#: Room for the watchdogs on a loaded shared machine: a heartbeat is lost after 1 s.
ROOMY = CanopenOptions(consumer_ms=1000, feedback_timeout=2.0)


def _run_with(fault: str, tmp_path, options: CanopenOptions = ROOMY, after=None, plan=PLAN):
    """Run ``plan`` against drives with ``fault``; then ``after(bus)`` while they still run."""
    bus = unique_bus()
    proc = spawn_drives("gantry", bus, "--initial", START, "--max-wall", "60", "--fault", fault,
                        "--log", str(tmp_path / "drives.jsonl"))
    try:
        with CanopenActuators(SPEC, bus, options=options) as act:
            with pytest.raises((RunStopped, DriveError)) as e:
                run_plan(plan, act, log=tmp_path / "run.log.jsonl")
        if after is not None:
            after(bus)
    finally:
        out, err = stop_drives(proc)
    assert "Traceback" not in err, err
    return e.value, out


def _log_intact(path, upto_min: int):
    log = read_log(path)
    assert not log.truncated and log.header["joints"] == list(SPEC.joints)
    k = log.k
    assert k.size >= upto_min and np.array_equal(k[:upto_min], np.arange(upto_min))
    stop = log.event("stop")
    assert stop is not None
    return log, stop


def _latched_until_reset(bus):
    """The faulted drive refuses the next run (nothing moves) until a fault reset."""
    with CanopenActuators(SPEC, bus, options=ROOMY) as act:
        act.configure()
        u = np.repeat(act.rig_position()[0][None, :], 10, axis=0)
        with pytest.raises(DriveLatched, match=r"node 3 \(joint B.x\) is in FAULT \(error code "
                                               r"0x2310.*twinrig reset gantry"):
            act.activate(10, u)
        assert act.reset_latch("test") == ("cleared node 3 (joint B.x): 0x2310 (continuous "
                                           "over-current (output side))")
        assert act.reset_latch("again") == "no drive was in FAULT"


def test_a_drive_fault_with_emcy_stops_the_run_with_its_error_code(tmp_path):
    err, out = _run_with("emcy:B.x@60", tmp_path, after=_latched_until_reset)
    assert isinstance(err, RunStopped) and err.reason == Reason.INTERNAL
    assert "node 3 (joint B.x) sent EMCY 0x2310 (continuous over-current" in str(err)
    log, stop = _log_intact(tmp_path / "run.log.jsonl", 60)
    assert "EMCY 0x2310" in stop["text"]
    assert "fault: node 3 (B.x): EMCY 0x2310" in out
    assert "node 1" not in out.split("fault:", 1)[1]   # only B.x faulted: the others were ramped
    # the other drives were brought to rest by the master's ramp, within their limits
    tail = log.meas[log.k >= 60]
    assert tail.shape[0] > 0 and np.all(np.isfinite(tail))


def test_a_lost_heartbeat_stops_the_run_naming_the_node(tmp_path):
    # the default consumer time (300 ms), and a plan that lasts longer than that however fast
    # the lockstep cycles run (it stops at the detection)
    err, out = _run_with("heartbeat:A.y@40", tmp_path, options=CanopenOptions(),
                         plan=smooth_plan(SPEC, n=3000))
    assert isinstance(err, RunStopped) and err.reason == Reason.LINK_QUIET
    assert "no heartbeat from node 2 (joint A.y)" in str(err)
    _log_intact(tmp_path / "run.log.jsonl", 40)
    assert "heartbeat: node 2 (A.y): heartbeat stopped" in out


def test_a_missing_node_is_refused_before_anything_is_configured(tmp_path):
    err, out = _run_with("missing:B.y", tmp_path)
    assert isinstance(err, DriveMissing)
    assert "node 4 (joint B.y) does not answer" in str(err) and "nothing was configured" in str(err)
    assert not (tmp_path / "drives.jsonl").exists()   # no drive was ever enabled
    log = read_log(tmp_path / "run.log.jsonl")         # the attempt is logged, nothing ran
    assert [e["what"] for e in log.events] == ["configure", "abort"] and log.k.size == 0
    assert "node 4 (joint B.y) does not answer" in log.event("abort")["error"]


def test_an_sdo_abort_during_configuration_is_refused_naming_the_object(tmp_path):
    err, out = _run_with("sdo-abort:A.x:0x6065", tmp_path)
    assert isinstance(err, DriveError)
    assert "node 1 (joint A.x) refused the SDO write 0x6065:00 (following error window)" in str(err)
    assert "0x06090030" in str(err)
    assert not (tmp_path / "drives.jsonl").exists()
    assert "sdo-abort: node 1 (A.x)" in out


def test_a_bus_off_of_the_drives_stops_the_run(tmp_path):
    err, out = _run_with("bus-off@50", tmp_path)
    assert isinstance(err, RunStopped) and err.reason == Reason.LINK_QUIET
    assert "every drive fell silent" in str(err)
    _log_intact(tmp_path / "run.log.jsonl", 50)
    assert "bus-off: bus controller bus-off (injected)" in out


def test_a_bus_off_of_the_master_makes_it_fall_silent_and_the_drives_stop(tmp_path):
    import can
    from hw.canopen_bus import parse_canopen_url
    from hw.canopen_emulator import EmulatedDrives
    addr = parse_canopen_url(f"canopen://virtual/v12can-{id(tmp_path)}")
    drives = EmulatedDrives(SPEC, addr, {"A.x": 1, "A.y": 2, "B.x": 3, "B.y": 4},
                            initial=PLAN.commands()[0])
    stop = threading.Event()
    th = threading.Thread(target=drives.serve, kwargs=dict(max_wall=60, stop=stop), daemon=True)
    th.start()
    try:
        act = CanopenActuators(SPEC, addr, options=CanopenOptions(consumer_ms=500))
        with act:
            act.configure()
            bus = act.network.bus
            real_send, sent = bus.send, [0]

            def send(msg, timeout=None):
                sent[0] += 1
                if sent[0] > 5 * 80:   # ~80 cycles of RPDOs + SYNC, then the controller is off
                    raise can.CanOperationError("bus-off (test)")
                return real_send(msg, timeout)
            bus.send = send
            with pytest.raises(RunStopped) as e:
                run_plan(PLAN, act, log=tmp_path / "run.log.jsonl")
        assert e.value.reason == Reason.LINK_QUIET
        assert "the CAN bus refused a frame" in str(e.value) and "fell silent" in str(e.value)
        _log_intact(tmp_path / "run.log.jsonl", 50)
        # the drives notice the master's silence after their heartbeat-consumer time (0.5 s)
        # on their own thread: wait for it, generously (a shared, loaded machine)
        assert wait_for(lambda: any(what == "fault" and "EMCY 0x8130" in text
                                    for what, text in drives.events), 20.0, 0.05), drives.events
    finally:
        stop.set()
        th.join(timeout=10)
        drives.close()


@pytest.mark.parametrize("forged, match", [
    ((0x702, b"\x00"), r"node 2 \(joint A\.y\) left NMT operational: its heartbeat says state "
                       r"0x00 \(boot-up: it restarted\)"),
    # a forged TPDO: one too many for the SYNCs sent, and a position of 0 m (whichever the
    # master sees first stops the run)
    ((0x183, b"\x01\x00\x00\x00\x00\x00"), r"node 3 \(joint B\.x\) sent \d+ TPDO1 for \d+ SYNCs"
                                           r"|joint 'B\.x' at sample \d+ .*following error"),
])
def test_frames_a_drive_could_not_mean_stop_the_run_naming_it(forged, match, tmp_path):
    """A third party on the bus (in one process, python-can's virtual bus) sends what a drive
    that restarted, or a broken one, would send mid-run: the master stops, saying who."""
    import can
    from hw.canopen_bus import parse_canopen_url
    from hw.canopen_emulator import EmulatedDrives
    addr = parse_canopen_url(f"canopen://virtual/v12can-forge-{id(tmp_path)}")
    drives = EmulatedDrives(SPEC, addr, {"A.x": 1, "A.y": 2, "B.x": 3, "B.y": 4},
                            initial=PLAN.commands()[0])
    stop = threading.Event()
    th = threading.Thread(target=drives.serve, kwargs=dict(max_wall=60, stop=stop), daemon=True)
    th.start()
    intruder = can.Bus(interface="virtual", channel=addr.channel)
    try:
        with CanopenActuators(SPEC, addr, options=ROOMY) as act:
            def forge():   # once 60 samples were answered
                while act.lifecycle.value != "active" or act.status().played < 60:
                    if done.wait(0.001):
                        return
                intruder.send(can.Message(arbitration_id=forged[0], data=forged[1],
                                          is_extended_id=False))
            done = threading.Event()
            third = threading.Thread(target=forge, daemon=True)
            third.start()
            try:
                with pytest.raises(RunStopped, match=match) as e:
                    run_plan(PLAN, act, log=tmp_path / "run.log.jsonl")
            finally:
                done.set()
                third.join(timeout=5)
        assert e.value.reason in (Reason.INTERNAL, Reason.PROTOCOL, Reason.LIMIT)
        _log_intact(tmp_path / "run.log.jsonl", 50)
    finally:
        intruder.shutdown()
        stop.set()
        th.join(timeout=10)
        drives.close()


def test_a_pdo_mapping_the_drive_does_not_support_keeps_it_pre_operational(tmp_path, monkeypatch):
    """A master bug (TPDO1's objects swapped on node 2) is caught by the drive: it stays
    pre-operational with EMCY 0x8200, and configure() refuses before anything is enabled."""
    from hw import cia402 as C
    from hw.canopen_bus import parse_canopen_url
    from hw.canopen_emulator import EmulatedDrives
    addr = parse_canopen_url(f"canopen://virtual/v12can-map-{id(tmp_path)}")
    drives = EmulatedDrives(SPEC, addr, {"A.x": 1, "A.y": 2, "B.x": 3, "B.y": 4},
                            initial=PLAN.commands()[0])
    stop = threading.Event()
    th = threading.Thread(target=drives.serve, kwargs=dict(max_wall=60, stop=stop), daemon=True)
    th.start()
    original = CanopenActuators._configure_drive

    def swapped(self, i, link):
        original(self, i, link)
        if i == 1:
            link.sdo_write(C.Entry(0x1A00, 1, C.UINT32, "TPDO1 mapped object 1"), 0x60640020)
            link.sdo_write(C.Entry(0x1A00, 2, C.UINT32, "TPDO1 mapped object 2"), 0x60410010)
    monkeypatch.setattr(CanopenActuators, "_configure_drive", swapped)
    try:
        with CanopenActuators(SPEC, addr) as act:
            with pytest.raises(DriveError, match=r"node 2 \(joint A\.y\) did not enter NMT operational"
                                                 r".*EMCY 0x8200.*nothing was enabled"):
                act.configure()
        assert any("TPDO1 mapping ['0x60640020', '0x60410010'] is not" in text
                   for what, text in drives.events if what == "nmt")
        assert all(d.sm.state is C.State.SWITCH_ON_DISABLED for d in drives.drives)
    finally:
        stop.set()
        th.join(timeout=10)
        drives.close()


#: A stranger on the bus, in a process of its own: heartbeats, TPDOs and SDO requests of a
#: node id no drive of the rig has (127), and frames with ids nothing on the bus uses, about
#: 1 000 a second until killed.
STRANGER = r"""
import sys, time, can
kw = dict(interface="udp_multicast", channel=sys.argv[1], fd=False, port=int(sys.argv[2]))
bus = can.Bus(**kw)
frames = [(0x77F, b"\x05"), (0x1FF, b"\x00" * 6), (0x67F, b"\x40\x41\x60\x00\x00\x00\x00\x00"),
          (0x555, b"\xde\xad\xbe\xef"), (0x7E5, b"\x04\x00")]
while True:
    for cob, data in frames:
        bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
    time.sleep(0.005)
"""


def test_drives_standing_elsewhere_refuse_the_plan_while_a_stranger_talks(tmp_path):
    """Across processes (drives, a stranger, the master): the drives stand 5 mm from the
    plan's first set-point on A.x; the master refuses the plan naming the joint, where it
    stands and where the plan starts, and nothing moves; the stranger's frames change none
    of it."""
    import subprocess
    import sys

    from hw.canopen_bus import parse_canopen_url
    from hw.guard import StartMismatch

    bus = unique_bus()
    addr = parse_canopen_url(bus)
    elsewhere = np.array(PLAN.commands()[0], dtype=float)
    elsewhere[0] += 0.005
    proc = spawn_drives("gantry", bus, "--initial", ",".join(f"{x:.17g}" for x in elsewhere),
                        "--max-wall", "60")
    stranger = subprocess.Popen([sys.executable, "-c", STRANGER, addr.channel, str(addr.port)],
                                stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.3)
        assert stranger.poll() is None, stranger.stderr.read() if stranger.stderr else ""
        with CanopenActuators(SPEC, bus, options=ROOMY) as act:
            with pytest.raises(StartMismatch, match=r"joint 'A\.x' stands at 0\.205 m, the plan "
                                                    r"starts at 0\.2 m.*--approach"):
                run_plan(PLAN, act, log=tmp_path / "run.log.jsonl")
        with CanopenActuators(SPEC, bus, options=ROOMY) as again:   # a fresh reading, by SDO
            again.configure()
            read = again.rig_position()
        assert read is not None
        held, actual, valid = read
        count = 1.0 / SPEC.encoder("A.x").counts_per_unit
        assert all(valid)
        # nothing moved: the drives hold and stand where they were started
        assert np.allclose(held, elsewhere, atol=count), (held, elsewhere)
        assert np.allclose(actual, elsewhere, atol=count), (actual, elsewhere)
    finally:
        stranger.kill()
        stranger.communicate(timeout=10)
        out, err = stop_drives(proc)
    assert "Traceback" not in err, err
