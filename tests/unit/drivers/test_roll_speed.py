"""The work roll's speed over CANopen: CiA 402 0x60E5:1 (additional velocity actual value, the
drive's second encoder) in the drive's TPDO2, as the eccentricity scenario maps it; encoded by the
simulated drive and decoded to rad/s at the driver's boundary."""

from __future__ import annotations

import math
import struct

import canopen
import pytest

from agc_rt.config import CONFIG_DIR, read_yaml
from agc_rt.errors import ConfigError
from drivers.layout import load_layout, load_od, pdo_codec

COUNT = 2.0 * math.pi / 60.0 / 1000.0  #: [rad/s] per 0.001 rpm (0x60A9 = 0xFDB44700)


def eccentricity_layout() -> object:
    overrides = read_yaml(CONFIG_DIR / "scenarios" / "eccentricity.yaml")["hardware"]["cia402"]
    return load_layout("mill", overrides)


def test_the_plain_layout_maps_no_roll_speed() -> None:
    layout = load_layout("mill")
    signals = {e.signal for spec in layout.nodes.values() for pdo in spec.tpdo.values()
               for e in pdo.mapping}
    assert "roll_speed" not in signals  # no extra frame for a stand without the sensor


def test_the_scenario_maps_it_in_the_drive_tpdo2_and_it_decodes_to_rad_per_s() -> None:
    layout = eccentricity_layout()
    drive = layout.nodes["drive"]
    codec = pdo_codec("drive", "tpdo", 2, drive, drive.tpdo[2], load_od("drive", drive))
    assert codec.cob_id == 0x280 + drive.node_id
    assert [(f.index, f.subindex, f.signal) for f in codec.fields] == [(0x60E5, 1, "roll_speed")]
    raw = 42_400  # 42.4 rpm
    (value,) = codec.decode(struct.pack("<i", raw))
    si = layout.signals["roll_speed"].factor * value + layout.signals["roll_speed"].offset
    assert si == pytest.approx(42.4 * 2.0 * math.pi / 60.0, rel=1e-12)  # 4.440 rad/s


def test_the_roll_speed_cannot_be_written_to_the_drive() -> None:
    overrides = {"nodes": {"drive": {"rpdo": {2: {"transmission": 1, "mapping": [
        {"index": 0x60E5, "sub_index": 1, "signal": "roll_speed"}]}}}},
        "signals": {"roll_speed": {"factor": COUNT}}}
    with pytest.raises(ConfigError, match="cannot be in a rpdo"):
        load_layout("mill", overrides)


def test_the_simulated_drive_sends_the_mill_roll_speed_in_its_velocity_unit() -> None:
    from sim_backend.faults import FaultPlan
    from sim_backend.nodes import DriveNode

    class Host:
        """The little of a mill the drive's sample reads."""

        faults = FaultPlan()

        def __init__(self, speed: float) -> None:
            self.speed = speed
            self.network = canopen.Network()  # not connected: it only holds the node

        def roll_speed(self) -> float:
            return self.speed

        def now(self) -> float:
            return 0.0

        def transmit(self, *frame: object) -> None:
            raise AssertionError("sample sends nothing")

        def motor_angle(self) -> float:
            return 0.0

        def pump_displacement(self) -> float:
            return 1e-6

    for speed, raw in ((5.0, round(5.0 / COUNT)), (math.nan, 0), (-1.0, round(-1.0 / COUNT))):
        drive = DriveNode("drive", 5, Host(speed))  # type: ignore[arg-type]
        drive.sample(0.08, 1e7, 1e6, 10.0, 0.0)
        assert drive.value(0x60E5, 1) == raw
