"""The simulated nodes' per-SYNC shortcuts give what the general code gives."""

from __future__ import annotations

import math

import pytest

from sim_backend import nodes
from sim_backend.mill import SimulatedMill
from agc_rt.model import CylinderParams
from drivers.canbus import ZeroCopyVirtualBus


@pytest.mark.parametrize("fmt", ["i", "h"])
@pytest.mark.parametrize("value", [0.0, 0.49999999999999994, 0.5, -0.5, -1.5, 2.5, 1e9, -1e9,
                                   2147483646.6, 2147483647.5, -2147483648.5, 32767.5, -32768.7,
                                   1e300, -1e300, math.inf, -math.inf, math.nan, 7, -3])
def test_bound_clamps_round_and_saturate_as_clamp_int(fmt: str, value: float) -> None:
    clamp = nodes._clamp_to(fmt)  # noqa: SLF001
    assert clamp(value) == nodes.clamp_int(value, fmt)
    assert type(clamp(value)) is int


def test_tpdo_readers_pack_the_nodes_live_values() -> None:
    """Each TPDO's data, built from its compiled readers, holds the node's live process values
    (read here from the node's attributes, not through its reader table) and its parameters."""
    with SimulatedMill(CylinderParams(), ZeroCopyVirtualBus(channel="nodes-fast"), own_bus=True) as mill:
        for node in mill.nodes:
            node.nmt_command(0x01)  # operational: PDOs compiled from the node's own EDS maps
        mill._on_sync()  # noqa: SLF001 -- samples taken
        drive, encoder, pressure = mill.drive, mill.encoder, mill.pressure
        assert drive is not None and encoder is not None and pressure is not None
        live = {(drive, 0x6041, 0): drive.statusword(), (drive, 0x606C, 0): drive.vel_raw,
                (drive, 0x6077, 0): drive.torque_raw, (drive, 0x6064, 0): drive.pos_raw,
                (drive, 0x6061, 0): drive.mode, (encoder, 0x6004, 0): encoder.position_raw,
                (pressure, 0x9130, 1): nodes.clamp_int(pressure.pv[0], "i"),
                (pressure, 0x9130, 2): nodes.clamp_int(pressure.pv[1], "i")}
        checked = 0
        for node in mill.nodes:
            for tpdo in node.tpdos:
                values = tpdo.fmt.unpack(tpdo.data())
                for (index, sub), v in zip(tpdo.objects, values, strict=True):
                    want = live.get((node, index, sub), None)
                    assert v == (node.param(index, sub) if want is None else want), hex(index)
                    checked += want is not None
        assert checked >= 6  # statusword, speed, torque, position, both pressures at least
        assert drive.vel_raw != 0 or drive.torque_raw != 0 or encoder.position_raw != 0
        assert drive.value(0x1017, 0) is None  # a parameter, not a process value


def _operational_mill(channel: str) -> SimulatedMill:
    mill = SimulatedMill(CylinderParams(), ZeroCopyVirtualBus(channel=channel), own_bus=True)
    for node in mill.nodes:
        node.nmt_command(0x01)
    return mill


def _tpdo_values(node: nodes.SimNode) -> dict[tuple[int, int], int]:
    out = {}
    for tpdo in node.tpdos:
        out.update(zip(tpdo.objects, tpdo.fmt.unpack(tpdo.data()), strict=True))
    return out


def test_unit_parameters_written_mid_run_reach_the_next_sync() -> None:
    """The nodes keep the factors they compute from parameters (velocity unit 0x60A9, encoder
    step 0x6005:1, pressure unit 0x6131) between SYNCs; an SDO download of any of them is in
    the next SYNC's TPDOs. Raw values from the CiA units by hand."""
    with _operational_mill("nodes-units") as mill:
        mill.sensors.sample = lambda state: (0.08, 1.2e7, 3.0e6, 10.0)  # x, p1, p2, omega
        drive, encoder, pressure = mill.drive, mill.encoder, mill.pressure
        assert drive is not None and encoder is not None and pressure is not None
        mill._on_sync()  # noqa: SLF001
        assert _tpdo_values(encoder)[(0x6004, 0)] == 80_000_000  # 1 nm steps
        assert _tpdo_values(pressure)[(0x9130, 1)] == 12_000_000  # Pa
        rpm_milli = 10.0 / (2 * math.pi / 60 * 1e-3)  # 0x60A9 0xFDB44700: 0.001 rpm
        assert _tpdo_values(drive)[(0x606C, 0)] == round(rpm_milli)

        def download(node: nodes.SimNode, index: int, sub: int, value: int) -> None:
            node.local.set_data(index, sub, node._var(index, sub).encode_raw(value))  # noqa: SLF001

        download(encoder, 0x6005, 1, 10)  # 10 nm steps
        download(pressure, 0x6131, 1, 0x004E0000)  # channel 1 in bar
        download(drive, 0x60A9, 0, 0x00B44700)  # 1 rpm
        mill._on_sync()  # noqa: SLF001
        assert _tpdo_values(encoder)[(0x6004, 0)] == 8_000_000
        assert _tpdo_values(pressure)[(0x9130, 1)] == 120
        assert _tpdo_values(pressure)[(0x9130, 2)] == 3_000_000  # channel 2 still in Pa
        assert _tpdo_values(drive)[(0x606C, 0)] == round(rpm_milli * 1e-3)


#: CiA 402 transitions out of OPERATION ENABLED by controlword (bits 0-3, 7), by hand
_FROM_OPERATION_ENABLED = {0x0F: "OPERATION_ENABLED", 0x1F: "OPERATION_ENABLED",
                           0x8F: "OPERATION_ENABLED", 0x07: "SWITCHED_ON",
                           0x06: "READY_TO_SWITCH_ON", 0x0E: "READY_TO_SWITCH_ON",
                           0x00: "SWITCH_ON_DISABLED", 0x0D: "SWITCH_ON_DISABLED",
                           0x02: "QUICK_STOP_ACTIVE", 0x0B: "QUICK_STOP_ACTIVE"}


@pytest.mark.parametrize("cw", sorted(_FROM_OPERATION_ENABLED))
def test_the_drive_leaves_operation_enabled_as_cia402_says(cw: int) -> None:
    with _operational_mill(f"nodes-cw-{cw}") as mill:
        drive = mill.drive
        assert drive is not None
        for step in (0x06, 0x07, 0x0F, 0x0F):  # shutdown, switch on, enable, enable held
            drive.apply_controlword(step)
        assert drive.state is nodes.DriveState.OPERATION_ENABLED
        drive.u = 3.0
        drive.apply_controlword(cw)
        assert drive.state.name == _FROM_OPERATION_ENABLED[cw]
        assert drive.controlword == cw
        # still driven while enabled or ramping down in quick stop; otherwise the stage is off
        assert drive.u == (3.0 if drive.state.name in ("OPERATION_ENABLED", "QUICK_STOP_ACTIVE") else 0.0)


def test_the_drives_process_values_are_those_of_the_last_sample() -> None:
    """The drive computes its raw process values from the last SYNC's sample when they are read
    (TPDO or SDO upload): 0 before the first SYNC, then the CiA units of that sample by hand."""
    params = CylinderParams()
    with _operational_mill("nodes-drive-raw") as mill:
        drive = mill.drive
        assert drive is not None
        objects = ((0x606C, 0), (0x6077, 0), (0x6064, 0), (0x2110, 0), (0x2111, 1), (0x2111, 2),
                   (0x60E5, 1))
        assert [drive.value(i, s) for i, s in objects] == [0] * len(objects)
        mill.sensors.sample = lambda state: (0.08, 1.2e7, 3.0e6, 10.0)  # x, p1, p2, omega
        mill._on_sync()  # noqa: SLF001
        mill.plant._state = mill.plant.state._replace(theta=5.0)  # noqa: SLF001 -- a shaft angle
        theta = mill.plant.state.theta
        rated = drive.param(0x6076, 0) * 1e-3  # [N m]
        want = [round(10.0 / (2 * math.pi / 60 * 1e-3)),  # 0.001 rpm
                round(1000.0 * params.Dp * (1.2e7 - 3.0e6) / rated),  # per mille of rated
                math.floor(theta / (2 * math.pi) * 65536.0 + 0.5), 80_000_000,  # nm
                12_000_000, 3_000_000, 0]  # Pa, Pa; no roll turning
        assert [drive.value(i, s) for i, s in objects] == want
        assert (drive.vel_raw, drive.torque_raw, drive.pos_raw) == tuple(want[:3])
        assert want[2] == 52152  # 5 rad of 2 pi in 65536 steps
        sent = _tpdo_values(drive)
        assert (sent[(0x606C, 0)], sent[(0x6077, 0)]) == (want[0], want[1])


def test_a_reset_starts_the_drives_master_heartbeat_consumer_afresh() -> None:
    """CiA 301: NMT reset communication restores 0x1016, and the consumer starts again with the
    first heartbeat it receives. The last session's master (when it was last heard) must not
    trip the new one: a new master writes 0x1016 before its heartbeat is due, and the drive had
    then quick-stopped at once with EMCY 0x8130 ('heartbeat lost' of a master long gone)."""
    with _operational_mill("nodes-consumer") as mill:
        drive = mill.drive
        assert drive is not None
        consumer = (1 << 16) | 30  # master node 1, 30 ms

        def download_consumer() -> None:
            drive.local.set_data(0x1016, 1, drive._var(0x1016, 1).encode_raw(consumer))  # noqa: SLF001

        download_consumer()
        drive.master_heartbeat(1, 0.0)  # the last session's master, at t = 0
        drive.nmt_command(0x82)  # a new master: reset communication ...
        download_consumer()  # ... writes 0x1016 again, its heartbeat comes later
        emcy = drive.emcy_count
        drive._check_master_heartbeat(5.0)  # noqa: SLF001 - 5 s on: no heartbeat yet
        assert drive.emcy_count == emcy and not drive.master_hb_lost
        drive.master_heartbeat(1, 5.0)  # the new master's first heartbeat arms the consumer
        drive._check_master_heartbeat(5.02)  # noqa: SLF001
        assert drive.emcy_count == emcy
        drive._check_master_heartbeat(5.04)  # noqa: SLF001 - 40 ms silent: lost, as before
        assert drive.master_hb_lost and drive.emcy_count > emcy
