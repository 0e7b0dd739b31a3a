"""Any standard CANopen master can drive the simulated drive: here the canopen library's own
RemoteNode/BaseNode402, with no agc_rt driver code, against the mill in its threaded mode.

This master runs the way canopen runs: its Notifier thread, a SYNC producer thread at 1 kHz and
a periodic RPDO; the library's calls block with their own time-outs. The test waits only through
those calls and asserts states and values, never durations.
"""

from __future__ import annotations

import math

import canopen
import pytest

from agc_rt.model import CylinderParams
from sim_backend.mill import SimulatedMill
from sim_backend.nodes import EDS_DIR

VEL_UNIT = 2 * math.pi / 60 * 1e-3  # [rad/s] per count of 0x60FF / 0x606C (0x60A9 = 0xFDB44700)


def test_canopen_base_node_402_drives_the_simulated_drive(channel: str) -> None:
    mill = SimulatedMill.virtual(CylinderParams(), channel, x0=0.05).start()
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, ignore_config=True)
    try:
        node = canopen.BaseNode402(5, str(EDS_DIR / "agc_drive.eds"))
        network.add_node(node)
        assert node.sdo[0x1000].raw == 0x00020192  # device type: CiA 402 servo drive
        node.nmt.state = "RESET COMMUNICATION"
        node.nmt.wait_for_bootup(2.0)
        node.nmt.state = "PRE-OPERATIONAL"
        node.sdo[0x6060].raw = 9  # cyclic synchronous velocity
        assert node.sdo[0x6061].raw == 9
        node.setup_402_state_machine()  # reads the PDO maps by SDO
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.001)
        node.rpdo[1].start(0.001)  # controlword + target velocity, sent every cycle
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED"
        assert mill.drive is not None and mill.drive.state.name == "OPERATION_ENABLED"
        target = 100.0  # [rad/s]
        node.rpdo[1]["Target velocity"].raw = round(target / VEL_UNIT)
        node.rpdo[1].update()
        follows = False
        for _ in range(500):  # TPDO receptions (each one SYNC)
            node.tpdo[1].wait_for_reception(1.0)
            velocity = node.tpdo[1]["Velocity actual value"].raw * VEL_UNIT
            if abs(velocity - target) < 0.5:
                follows = True
                break
        assert follows, f"velocity actual {velocity} rad/s never reached {target}"
        assert mill.plant.state.n == pytest.approx(target, abs=0.5)
        node.state = "SWITCH ON DISABLED"
    finally:
        network.sync.stop()
        node.rpdo[1].stop()
        network.disconnect()
        mill.close()
