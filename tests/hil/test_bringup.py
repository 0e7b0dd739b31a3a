"""Bring-up over CAN: NMT, SDO configuration with read-back, PDO maps, 402 enable; and the frames
on the bus, decoded here with ``struct`` independently of the driver's codec."""

from __future__ import annotations

import math
import struct
from typing import Callable

import can
import pytest
from can.interfaces.virtual import VirtualBus
from click.testing import CliRunner

from agc_rt.cli import agc_run
from agc_rt.errors import CommTimeout, HardwareError, SdoAbort
from agc_rt.types import Command, DriveState, Health, Tick
from drivers.cia402 import Cia402Hardware
from sim_backend.nodes import DriveState as SimState

DT = 1e-3
VEL_UNIT = 2 * math.pi / 60 * 1e-3  # [rad/s] 0.001 rpm, as 0x60A9 = 0xFDB44700 says


def tick(k: int) -> Tick:
    return Tick(k, k * DT, DT)


def test_bring_up_reaches_operation_enabled(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory()
    hw.configure()
    mill = hw.simulator
    drive = mill.drive
    # what the driver wrote, as the device holds it (read from the sim's own dictionary)
    assert drive.param(0x1006) == 1000 and drive.param(0x1007) == 800
    assert drive.param(0x1016, 1) == (1 << 16) | 30  # watching master node 1, 30 ms
    assert drive.param(0x6060) == 9 and drive.param(0x6007) == 3 and drive.param(0x605A) == 2
    assert (drive.param(0x60C2, 1), drive.param(0x60C2, 2)) == (1, -3)
    assert all(n.nmt.name == "OPERATIONAL" for n in mill.nodes)
    assert drive.state is SimState.SWITCH_ON_DISABLED
    assert mill.sync_count == 0  # bring-up sends no SYNC: the plant has not moved
    hw.activate()
    assert drive.state is SimState.OPERATION_ENABLED
    assert mill.sync_count == 0
    m = hw.read(tick(0))
    assert m.drive is DriveState.OPERATION_ENABLED and m.health is Health.OK and m.age == 0.0
    assert m.x == pytest.approx(0.08206, abs=1e-6)


def test_frames_are_byte_exact_per_the_mapping(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory()
    hw.configure()
    hw.activate()
    mill = hw.simulator
    spy = can.Bus(interface="virtual", channel=mill.bus.channel_id, ignore_config=True)
    try:
        cmds = [0.0, 12.5, -7.25, 40.0, 40.0, 40.0]
        truth = []
        for k, w in enumerate(cmds):
            hw.read(tick(k))
            truth.append((mill.plant.state.x, mill.plant.state.p1, mill.plant.state.p2))
            hw.write(Command(w), tick(k))
        frames = []
        while (msg := spy.recv(0.0)) is not None:
            frames.append(msg)
    finally:
        spy.shutdown()
    syncs = [i for i, f in enumerate(frames) if f.arbitration_id == 0x080]
    assert len(syncs) == len(cmds)
    assert all(len(frames[i].data) == 0 for i in syncs)
    rpdos = [f for f in frames if f.arbitration_id == 0x205]
    assert len(rpdos) == len(cmds) + 1  # the one before SYNC 0, then one per write
    for f, w in zip(rpdos[1:], cmds):
        assert len(f.data) == 6
        cw, target = struct.unpack("<Hi", f.data)
        assert cw == 0x000F
        assert target == round(w / VEL_UNIT)
    tpdo_ids = (0x185, 0x186, 0x187)
    for n, k in enumerate(syncs):
        end = syncs[n + 1] if n + 1 < len(syncs) else len(frames)
        window = [f for f in frames[k + 1:end] if f.arbitration_id in tpdo_ids]
        assert [f.arbitration_id for f in window] == [0x185, 0x186, 0x187]
        sw, vel, torque = struct.unpack("<Hih", window[0].data)
        assert sw & 0x6F == 0x27 and sw & 0x1000  # OPERATION ENABLED, following the target
        (pos,) = struct.unpack("<i", window[1].data)
        p1, p2 = struct.unpack("<ii", window[2].data)
        x, tp1, tp2 = truth[n]
        assert abs(pos * 1e-9 - x) < 5 * 5e-8 + 1e-7  # noise 50 nm RMS, 0.1 um quantum
        assert abs(p1 - tp1) < 6e4 and abs(p2 - tp2) < 6e4  # 10 kPa RMS noise, 610 Pa quantum
        assert abs(torque * 0.05 - mill.plant.params.Dp * (p1 - p2)) < 0.05 + 1e-6


def test_a_missing_node_is_a_startup_error_naming_it(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory("hardware.master.bootup_timeout_ms=50")
    # a bus with no mill on it at all: nobody answers the NMT reset
    hw._simulator_factory = None  # noqa: SLF001
    hw._bus_factory = lambda wait: VirtualBus(channel=f"{hw.config.bus.channel}-empty")  # noqa: SLF001
    with pytest.raises(CommTimeout, match=r"node 5 \(drive\).*node 6 \(encoder\).*no boot-up"):
        hw.configure()


def test_a_wrong_read_back_names_node_and_object(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory()
    hw.configure()
    hw.simulator.misreport("drive", 0x6060, 0, value=3)  # the drive says PV after we wrote CSV
    with pytest.raises(HardwareError, match=r"node 5 \(drive\): 0x6060:00 \(modes of operation\) "
                                            r"reads back 3, wrote 9"):
        hw.configure()


def test_wrong_device_type_is_refused(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory()
    hw.configure()
    hw.simulator.misreport("encoder", 0x1000, 0, value=0x00020192)
    with pytest.raises(HardwareError, match=r"node 6 \(encoder\): 0x1000:00 \(device type\) is "
                                            r"0x00020192, profile 402; expected CiA 406"):
        hw.configure()


def test_an_sdo_abort_is_a_clear_startup_error(hw_factory: Callable[..., Cia402Hardware]) -> None:
    # mode 8 (CSP) is not in the drive's 0x6502: the device aborts the download
    hw = hw_factory("hardware.nodes.drive.sdo=[{index: 0x6060, value: 8}]")
    with pytest.raises(SdoAbort, match=r"node 5: SDO 0x6060:0 aborted with 0x06090030") as err:
        hw.configure()
    assert err.value.code == 0x06090030


def test_pv_fallback_when_the_drive_has_no_csv(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory()
    hw.configure()
    hw.simulator.misreport("drive", 0x6502, 0, value=0x0004)  # PV only
    hw.configure()
    assert hw.mode is not None and hw.mode.name == "PROFILE_VELOCITY"
    assert hw.simulator.drive.mode == 3
    assert any("falling back" in text for _, text in hw.events)


def test_no_fallback_allowed_means_startup_error(hw_factory: Callable[..., Cia402Hardware]) -> None:
    hw = hw_factory("hardware.drive.fallback=none")
    hw.configure()
    hw.simulator.misreport("drive", 0x6502, 0, value=0x0004)
    with pytest.raises(HardwareError, match=r"node 5 \(drive\): 0x6502:00 .* no CYCLIC_SYNC_VELOCITY"):
        hw.configure()


def test_agc_run_exits_3_on_a_device_that_answers_wrongly(channel: str) -> None:
    result = CliRunner().invoke(agc_run, [
        "-c", "configs/site/simulated-can.yaml", "--clock", "lockstep", "--duration", "0.01",
        "--no-log", "--set", f"hardware.bus.channel={channel}",
        "--set", "hardware.nodes.encoder.check=[{index: 0x6005, sub_index: 1, value: 10}]"])
    assert result.exit_code == 3, result.output
    assert "node 6 (encoder): 0x6005:01 (measuring step settings) reads back 1, expected 0xA (10)" in result.output


def test_agc_run_lockstep_over_can_runs_clean(channel: str) -> None:
    result = CliRunner().invoke(agc_run, [
        "-c", "configs/site/simulated-can.yaml", "--clock", "lockstep", "--duration", "0.2",
        "--no-log", "--set", f"hardware.bus.channel={channel}"])
    assert result.exit_code == 0, result.output
    assert "hardware cia402" in result.output
