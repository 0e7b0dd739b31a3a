"""Opening the configured bus: a missing interface package is said with what to install."""

from __future__ import annotations

import subprocess
import sys


def test_udp_multicast_without_msgpack_says_what_to_install() -> None:
    # msgpack blocked before python-can imports its udp_multicast interface: the real
    # failure a wheel installed without the hil extra meets (no socket is opened)
    code = (
        "import sys; sys.modules['msgpack'] = None\n"
        "from drivers.canbus import BusConfig, open_bus\n"
        "from agc_rt.errors import HardwareError\n"
        "try:\n"
        "    open_bus(BusConfig(interface='udp_multicast', channel='239.74.163.250'))\n"
        "except HardwareError as err:\n"
        "    print(err)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == (
        "hardware.bus: cannot open udp_multicast channel '239.74.163.250': msgpack not installed "
        "(pip install 'agc_rt[hil]', or 'python-can[multicast]')")

