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
