"""udp_multicast as a bus of its own: a multicast group hears only itself, even beside another
group on the same port, and agc-sim refuses to serve node ids that already answer on its bus.

Both run in a private network namespace with only loopback (tests/hil/netns.py). No wall-clock
timing is asserted: a frame either arrives within a generous timeout or must not arrive at all.
"""

from __future__ import annotations

import json
import subprocess
import textwrap
from pathlib import Path
from typing import Iterator

import pytest

# udp_multicast needs msgpack, which the test extra installs (agc_rt[hil])
import msgpack  # noqa: F401

from tests.hil.netns import PYTHON, ROOT, Netns, make_netns, multicast_group

HIL = str(ROOT / "configs/site/hil-udp.yaml")

#: one frame from a handle on group A; who hears it: A's other handle, a handle on group B of the
#: same port opened by the driver, and one opened by python-can alone (Linux's default)
HEARING = textwrap.dedent("""
    import json, sys
    import can
    from drivers.canbus import BusConfig, open_bus
    a, b = sys.argv[1], sys.argv[2]
    a1, a2, b1 = (open_bus(BusConfig(interface="udp_multicast", channel=g)) for g in (a, a, b))
    raw_b = can.Bus(interface="udp_multicast", channel=b, ignore_config=True)
    a1.send(can.Message(arbitration_id=0x123, data=b"\\x01\\x02", is_extended_id=False))
    got = {}
    for name, bus in (("a2", a2), ("raw_b", raw_b), ("b1", b1)):
        msg = bus.recv(2.0 if name != "b1" else 1.0)
        got[name] = None if msg is None else [msg.arbitration_id, msg.data.hex()]
    for bus in (a1, a2, b1, raw_b):
        bus.shutdown()
    print(json.dumps(got))
""")


@pytest.fixture
def ns() -> Iterator[Netns]:
    space = make_netns()
    yield space
    space.close()


def test_a_group_hears_only_itself_beside_another_group_on_the_same_port(ns: Netns) -> None:
    a, b = multicast_group(), multicast_group()
    done = ns.run([PYTHON, "-c", HEARING, a, b])
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["a2"] == [0x123, "0102"]  # the group itself hears it
    # the hazard: python-can alone, on group B, hears group A's frame (both bind the port on
    # every address; Linux delivers every joined group to such a socket)
    assert got["raw_b"] == [0x123, "0102"], "Linux no longer mixes groups; revisit _own_group_only"
    assert got["b1"] is None  # the driver's handle on group B does not


def test_agc_sim_refuses_node_ids_that_already_answer_on_its_bus(ns: Netns,
                                                                  tmp_path: Path) -> None:
    group, other = multicast_group(), multicast_group()
    first = ns.popen([PYTHON, "-m", "sim_backend.cli", "-c", HIL, "--channel", group],
                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        assert first.stderr is not None
        line = first.stderr.readline().decode()
        assert "agc-sim: serving" in line, line
        second = ns.run([PYTHON, "-m", "sim_backend.cli", "-c", HIL, "--channel", group,
                         "--duration", "0.5"])
        assert second.returncode == 3, second.stderr
        assert second.stderr.strip().splitlines()[-1] == (
            f"agc-sim: error: drive 5, encoder 6, pressure 7 already answer(s) on udp_multicast "
            f"{group}: another agc-sim, or the real device, is on this bus; serve on a channel "
            f"of its own")
        # on a group of its own, beside the first on the same port, it serves
        third = ns.run([PYTHON, "-m", "sim_backend.cli", "-c", HIL, "--channel", other,
                        "--duration", "0.5"])
        assert third.returncode == 0, third.stderr
        assert f"agc-sim: serving drive 5, encoder 6, pressure 7 on udp_multicast {other}" \
            in third.stderr
        assert first.poll() is None  # the first one was only asked its device type
    finally:
        first.terminate()
        first.communicate(timeout=20)


def test_a_bus_that_cannot_open_leaves_only_the_one_line(ns: Netns) -> None:
    """A bad interface argument (port=abc): the error, and not python-can's "UdpMulticastBus
    was not properly shut down" after it when the half-made bus object is collected at exit."""
    code = textwrap.dedent("""
        import logging
        logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
        from drivers.canbus import BusConfig, open_bus
        from agc_rt.errors import HardwareError
        try:
            open_bus(BusConfig(interface="udp_multicast", channel="239.74.163.1",
                               options={"port": "abc"}))
        except HardwareError as err:
            print(err)
    """)
    done = ns.run([PYTHON, "-c", code])
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("hardware.bus: cannot open udp_multicast channel "
                                  "'239.74.163.1': "), done.stdout
    assert "not properly shut down" not in done.stderr, done.stderr
