"""The transport-independent CiA 402 layer, the bus budget, the EDS and the bus/node-id
options, without a bus: against the CiA 402 tables, a second conversion (taught data), the
published worst-case frame lengths, and ``canopen``'s own EDS parser."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hw import cia402 as C
from hw.can_budget import BusBudgetExceeded, cycle_budget, frame_bits
from hw.canopen_bus import EDS, parse_canopen_url, parse_node_ids
from hw.rigs import rig_spec
from hw.taught import to_taught
from models.errors import ParameterError

GANTRY = rig_spec("gantry")


def _pattern(p: str) -> tuple[int, int]:
    """A CiA 402 table pattern ('x0xx 1111', bit 7 .. 0 from the left) as (mask, value)."""
    bits = p.replace(" ", "")[::-1]
    mask = sum(1 << i for i, c in enumerate(bits) if c != "x")
    value = sum(1 << i for i, c in enumerate(bits) if c == "1")
    return mask, value


#: CiA 402 statusword table (bits 6..0).
STATUS_TABLE = {C.State.NOT_READY_TO_SWITCH_ON: "0xx 0000", C.State.SWITCH_ON_DISABLED: "1xx 0000",
                C.State.READY_TO_SWITCH_ON: "01x 0001", C.State.SWITCHED_ON: "01x 0011",
                C.State.OPERATION_ENABLED: "01x 0111", C.State.QUICK_STOP_ACTIVE: "00x 0111",
                C.State.FAULT_REACTION_ACTIVE: "0xx 1111", C.State.FAULT: "0xx 1000"}
#: CiA 402 device control commands (controlword bits 7, 3..0).
COMMAND_TABLE = {C.Command.SHUTDOWN: "0xxx x110", C.Command.SWITCH_ON: "0xxx 0111",
                 C.Command.ENABLE_OPERATION: "0xxx 1111", C.Command.DISABLE_VOLTAGE: "0xxx xx0x",
                 C.Command.QUICK_STOP: "0xxx x01x", C.Command.FAULT_RESET: "1xxx xxxx"}


def test_statuswords_decode_as_the_cia402_table_says_whatever_the_other_bits():
    for sw in range(0, 1 << 7):
        hits = [s for s, p in STATUS_TABLE.items() if sw & _pattern(p)[0] == _pattern(p)[1]]
        if hits:
            assert len(hits) == 1
            for high in (0, 0x80, 0x200, 0x2000, 0xFF00):
                assert C.decode_statusword(sw | high) is hits[0]
        else:
            with pytest.raises(C.DriveError, match="no CiA 402 state"):
                C.decode_statusword(sw)
    for state, bits in C.STATUS_BITS.items():   # what the emulated drives report
        assert C.decode_statusword(bits) is state


def test_controlwords_decode_as_the_cia402_table_says():
    for cw in range(0, 1 << 8):
        hits = [c for c, p in COMMAND_TABLE.items() if cw & _pattern(p)[0] == _pattern(p)[1]]
        if C.Command.FAULT_RESET in hits:
            hits = [C.Command.FAULT_RESET]
        assert hits and C.decode_controlword(cw) is hits[0], hex(cw)
        assert len(set(hits)) == 1 or hits[0] is C.Command.FAULT_RESET


class _Drive:
    """An SdoLink on a DriveStateMachine (a drive that answers at once), or one that ignores
    controlwords (``stuck``)."""

    def __init__(self, stuck: bool = False) -> None:
        self.sm, self.stuck, self.writes = C.DriveStateMachine(), stuck, []

    def sdo_read(self, entry):
        return {0x6041: self.sm.statusword, 0x603F: 0x2310}[entry.index]

    def sdo_write(self, entry, value):
        self.writes.append(value)
        if not self.stuck:
            self.sm.controlword(value)


def test_drive_to_walks_the_state_machine_and_checks_each_transition():
    d = _Drive()
    sw = C.drive_to(d, C.State.OPERATION_ENABLED, "node 1")
    assert C.decode_statusword(sw) is C.State.OPERATION_ENABLED
    assert d.writes == [0x06, 0x07, 0x0F]
    C.drive_to(d, C.State.SWITCHED_ON, "node 1")   # disable operation (transition 5)
    assert d.sm.state is C.State.SWITCHED_ON
    t = itertools.count(0.0, 0.1)
    with pytest.raises(C.DriveError, match=r"node 7: SHUTDOWN \(controlword 0x0006\) should take the "
                                           r"drive from SWITCH ON DISABLED to READY TO SWITCH ON "
                                           r"within 0.5 s; statusword 0x0240"):
        C.drive_to(_Drive(stuck=True), C.State.OPERATION_ENABLED, "node 7", timeout=0.5,
                   clock=lambda: next(t), sleep=lambda s: None)


def test_a_fault_latches_until_a_reset_edge_and_quick_stop_ramps_first():
    d = _Drive()
    C.drive_to(d, C.State.OPERATION_ENABLED, "node 1")
    d.sm.fault()
    assert d.sm.state is C.State.FAULT_REACTION_ACTIVE and d.sm.moving
    d.sm.reaction_done()
    assert d.sm.state is C.State.FAULT
    for cw in (0x06, 0x07, 0x0F):
        assert d.sm.controlword(cw) is C.State.FAULT    # nothing but a reset leaves FAULT
    with pytest.raises(C.DriveError, match="node 1: the drive is in FAULT"):
        C.drive_to(d, C.State.OPERATION_ENABLED, "node 1")
    assert C.fault_reset(d, "node 1") == 0x2310
    assert d.sm.state is C.State.SWITCH_ON_DISABLED
    C.drive_to(d, C.State.OPERATION_ENABLED, "node 1")
    assert d.sm.controlword(0x02) is C.State.QUICK_STOP_ACTIVE and d.sm.moving
    d.sm.quick_stop_done()
    assert d.sm.state is C.State.SWITCH_ON_DISABLED


def test_positions_in_drive_units_are_the_counts_of_the_taught_data():
    """App. C two ways: DriveUnits (the CANopen targets) and hw.taught (``twinrig export
    --units pulses``) give the same whole counts for every sample."""
    from hw.canopen_testing import smooth_plan
    spec = rig_spec("arms")
    from models.arm import DualArmParams
    p = DualArmParams()
    plan = smooth_plan(spec, n=50, start=np.array([*p.a.home_configuration(),
                                                   *p.b.home_configuration()]))
    taught = to_taught(plan, spec, "pulses")
    units = C.joint_units(spec)
    for i, u in enumerate(units):
        assert u.cf == pytest.approx(8192 * 160 / (2 * np.pi))          # eq. C.1, gear 160
        got = [u.to_counts(x) for x in plan[spec.joints[i]]]
        assert got == list(taught.values[:, i])
        assert all(abs(u.from_counts(n) - x) <= 0.5 / u.cf for n, x in zip(got, plan[spec.joints[i]]))
    with pytest.raises(ParameterError, match="A.alpha: position 1e\\+06 rad is .* INTEGER32"):
        units[0].to_counts(1e6)


def test_interpolation_period_and_the_configuration_come_from_the_rig():
    assert C.interpolation_period(0.002) == (2, -3)
    assert C.interpolation_period(125e-6) == (125, -6)
    with pytest.raises(ParameterError, match="0x60C2"):
        C.interpolation_period(1 / 3)
    lim = GANTRY.limits[0]
    u = C.joint_units(GANTRY)[0]
    cfg = {w.entry.name: w.value for w in C.drive_configuration(lim, u, 0.002, 127, 300, 50)}
    assert cfg["modes of operation"] == 8
    assert (cfg["interpolation time period value"], cfg["interpolation time index"]) == (2, -3)
    assert cfg["communication cycle period"] == 2000
    assert cfg["min position limit"] == round(lim.lower * u.cf)
    assert cfg["max position limit"] == round(lim.upper * u.cf)
    assert cfg["max profile velocity"] == int(lim.velocity * u.cf)          # 0.5 m/s
    assert cfg["following error window"] == int(lim.following_error * u.cf)  # 20 mm
    assert cfg["quick stop deceleration"] == int(lim.acceleration * u.cf)
    assert cfg["consumer heartbeat time"] == (127 << 16) | 300
    assert cfg["producer heartbeat time"] == 50


def test_pdo_layouts_fit_a_classic_can_frame_and_round_trip():
    for pdo in (C.RX_PDO, *C.TX_PDOS):
        assert pdo.size <= 8
    assert C.RX_PDO.unpack(C.RX_PDO.pack(-123456, 0x0F)) == (-123456, 0x0F)
    sw, pos = C.TX_PDOS[0].unpack(C.TX_PDOS[0].pack(0x0237, 2**31 - 1))
    assert (sw, pos) == (0x0237, 2**31 - 1)
    assert C.RX_PDO.mapping_words() == (0x607A0020, 0x60400010)
    with pytest.raises(ValueError):
        C.TX_PDOS[1].unpack(b"\0\0\0")


def test_the_eds_is_valid_for_canopen_and_holds_every_object_the_layer_uses():
    canopen = pytest.importorskip("canopen")
    od = canopen.import_od(str(EDS), 5)
    for entry in C.OD.values():
        obj = od[entry.index]
        var = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[entry.sub]
        assert var.data_type == entry.type.code, entry
    assert od[0x1000].default & 0xFFFF == C.PROFILE_402
    assert od[0x6502].default & C.SUPPORTS_CSP
    assert od[0x1400][1].default == 0x205 and od[0x1800][1].default == 0x185
    assert od[0x1801][1].default == 0x285 and od[0x1014].default == 0x85
    for pdo in (C.RX_PDO, *C.TX_PDOS):   # the EDS's default mapping is the layer's
        m = od[pdo.map_index]
        words = tuple(m[s].default for s in range(1, m[0].default + 1))
        assert words == pdo.mapping_words(), pdo.name
    for idx in (0x6041, 0x6064, 0x606C):
        assert od[idx].readable and not od[idx].writable and od[idx].pdo_mappable
    for idx in (0x6040, 0x607A):
        assert od[idx].writable and od[idx].pdo_mappable


def test_worst_case_frame_lengths_are_the_published_ones():
    # Davis et al. 2007: 8·n + 47 + ⌊(34 + 8n − 1)/4⌋: 55 bits empty, 135 bits for 8 bytes
    assert frame_bits(0) == 55 and frame_bits(8) == 135
    assert [frame_bits(n) for n in range(9)] == [55, 65, 75, 85, 95, 105, 115, 125, 135]
    with pytest.raises(ParameterError):
        frame_bits(9)


def test_the_bus_budget_refuses_the_belt_and_carries_the_arms_and_gantries():
    with pytest.raises(BusBudgetExceeded, match=r"381 bits per 125 µs cycle at 1000 kbit/s .*"
                                                 r"305 % .* at least 476 µs"):
        cycle_budget(1, 125e-6, 1_000_000).check()
    for rig in ("arms", "gantry"):
        b = cycle_budget(rig_spec(rig).n_joints, 0.002, 1_000_000).check()
        # SYNC, per drive RPDO1 + TPDO1 + TPDO2, and 5 heartbeats of 65 bits per 25 cycles
        assert b.bits_per_cycle == 55 + 4 * (115 + 115 + 95) + 5 * 65 // 25
        assert 0.6 < b.load < 0.8
    with pytest.raises(BusBudgetExceeded, match="at 500 kbit/s"):
        cycle_budget(4, 0.002, 500_000).check()
    with pytest.raises(ParameterError, match="bitrate must be one of"):
        cycle_budget(4, 0.002, 999_999)


def test_bus_urls_and_node_ids_are_checked():
    a = parse_canopen_url("canopen://socketcan/can0?bitrate=500000")
    assert (a.interface, a.channel, a.bitrate, a.port) == ("socketcan", "can0", 500_000, None)
    assert parse_canopen_url("canopen://udp_multicast/239.74.0.1?port=43000").port == 43000
    for bad, msg in (("udp://x:1", "not a CANopen bus"), ("canopen://socketcan/", "no channel"),
                     ("canopen://socketcan/can0?bitrate=7", "bitrate must be one of"),
                     ("canopen://socketcan/can0?speed=1", "unknown option 'speed'"),
                     ("canopen://Sock-et/can0", "python-can interface name")):
        with pytest.raises(ParameterError, match=msg):
            parse_canopen_url(bad)
    assert parse_node_ids(GANTRY, None) == {"A.x": 1, "A.y": 2, "B.x": 3, "B.y": 4}
    assert parse_node_ids(GANTRY, "B.y=0x10")["B.y"] == 16
    for bad, msg in (("A.x=2", "same node id 2"), ("Q=1", "has no joint 'Q'"),
                     ("A.x=127", "1–126"), ("A.x", "JOINT=ID")):
        with pytest.raises(ParameterError, match=msg):
            parse_node_ids(GANTRY, bad)


def test_the_cli_refuses_what_the_bus_cannot_carry_or_does_not_mean(tmp_path, capsys):
    """``twinrig run`` checks the backend URL, the node ids and the bus budget before the bus
    is opened (exit 2, one line)."""
    from planners.belt import BeltMoveSpec, plan_belt
    from twinrig.commands_hw import main
    plan_belt(BeltMoveSpec(q_to=0.1)).save(tmp_path / "belt")
    args = ["run", "belt", "--plan", str(tmp_path / "belt"), "--out", str(tmp_path / "o")]
    cases = [(["--backend", "canopen://socketcan/can_nowhere?bitrate=1000000"],
              "bus budget exceeded: 381 bits per 125 µs cycle"),
             (["--backend", "canopen://socketcan/can0?bitrate=1000001"], "bitrate must be one of"),
             (["--backend", "canopen://socketcan/can0", "--node-ids", "belt.motor=200"], "1–126"),
             (["--backend", "sim", "--node-ids", "belt.motor=2"], "canopen:// backends only"),
             (["--backend", "canopen://socketcan/can0", "--key", "k"], "apply to udp:// backends")]
    for extra, msg in cases:
        assert main(args + extra) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()
