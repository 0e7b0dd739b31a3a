"""Injected faults over CAN: each is detected and ends in the safe state within a stated number of
cycles: the drive in SWITCH ON DISABLED (or FAULT), its output zero and the motor below 1 rpm.

The loop is the real ControlLoop with its supervisor. The PID drives the piston towards a hold
point 3 mm away, so the motor runs at the 300 rad/s command limit when the fault hits at t = 0.1 s
(SYNC 100) and the quick stop (2e4 rad/s^2) has real work to do: about 15 cycles of ramp plus
the motor's lag, after the detection time of the fault. The safe state is read from the mill's
own record of each SYNC, not from the driver.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.timing import SteppedPacer
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.types import Health
from drivers.cia402 import Cia402Hardware, build_hardware
from sim_backend.mill import SimulatedMill
from sim_backend.nodes import DriveState

T_FAULT = 0.1
K_FAULT = 100
#: a 3 mm step at t = 0 drives the cylinder fast into the fault; the following-error rule would
#: trip on that step first, so it is off here (tests/unit/test_safety.py has it)
SETS = ("controller.kind=pid", "reference.kind=hold", "reference.x0=0.085", "loop.duration=0.5",
        "safety.max_following_error=0")
SAFE = (DriveState.SWITCH_ON_DISABLED, DriveState.FAULT)


def run_with_fault(cfg: AppConfig, inject: Callable[[SimulatedMill], Any]) -> tuple[Any, list, Cia402Hardware, SimulatedMill]:
    hw = build_hardware(cfg)
    sink = MemorySink()
    mills: list[SimulatedMill] = []

    def on_tick(rec: Any) -> None:
        if rec.tick.seq == 0:
            mill = hw.simulator
            mill.record = True
            inject(mill)
            mills.append(mill)

    loop = ControlLoop(hw, bringup.make_controller(cfg), bringup.make_reference(cfg), sink,
                       SteppedPacer(cfg.loop.dt), cfg.limits, cfg.safety, on_tick=on_tick)
    result = loop.run(cfg.loop.duration)
    return result, sink.records, hw, mills[0]


def cycles_to_safe(mill: SimulatedMill, k_fault: int = K_FAULT) -> int:
    for r in mill.history:
        if r.k >= k_fault and r.drive in SAFE and r.u == 0.0 and abs(r.n) <= 0.105:
            return r.k - k_fault
    raise AssertionError(f"never safe; last {mill.history[-1]}")


#: the quick stop from 300 rad/s at 2e4 rad/s^2 takes 15 cycles; the motor's speed loop
#: (tau_m = 2.5 ms) lags ~50 rad/s behind and needs ~16 more to fall below 1 rpm: 32 in all
STOP = 32
FAULTS = [
    # (name, injection, trip reason, health flag reported, cycles to the trip, cycles to safe)
    # stale data trips on the 4th stale cycle (safety.max_stale_cycles = 3)
    ("encoder TPDO dropped", lambda m: m.drop("encoder", at=T_FAULT), "stale data",
     Health.STALE_POSITION, 3, 3 + STOP),
    ("pressure TPDO late by one cycle", lambda m: m.delay("pressure", 1, at=T_FAULT), "stale data",
     Health.STALE_PRESSURE, 3, 3 + STOP),
    ("drive TPDO truncated", lambda m: m.corrupt("drive", "truncate", at=T_FAULT), "stale data",
     Health.BAD_FRAME, 3, 3 + STOP),
    # last heartbeat at 90 ms (10 ms producer), consumer timeout 30 ms
    ("encoder heartbeat stops", lambda m: m.stop_heartbeat("encoder", at=T_FAULT),
     "heartbeat lost", Health.HEARTBEAT_LOST, 21, 21 + STOP),
    # an EMCY trips in the cycle it arrives; the drive's own fault reaction ramps down too
    ("drive fault with EMCY", lambda m: m.drive_fault(0x2310, at=T_FAULT),
     "emergency message (EMCY 0x2310)", Health.EMCY, 0, STOP),
    ("encoder stuck (reports it)", lambda m: m.sensor_stuck("encoder", at=T_FAULT),
     "emergency message (EMCY 0xFF02)", Health.SENSOR_FAULT, 0, 1 + STOP),
    ("pressure out of range", lambda m: m.sensor_out_of_range("pressure", 4.5e7, channel=1, at=T_FAULT),
     "emergency message (EMCY 0xFF01)", Health.SENSOR_FAULT, 0, 1 + STOP),
]


@pytest.mark.parametrize(("name", "inject", "reason", "flag", "trip_after", "limit"), FAULTS,
                         ids=[f[0] for f in FAULTS])
def test_fault_is_detected_and_ends_safe(can_cfg: Callable[..., AppConfig], name: str,
                                         inject: Callable[[SimulatedMill], Any], reason: str,
                                         flag: Health, trip_after: int, limit: int) -> None:
    result, records, hw, mill = run_with_fault(can_cfg(*SETS), inject)
    before = records[K_FAULT - 1]
    assert before.meas.health is Health.OK
    assert abs(mill.history[K_FAULT - 1].n) > 250  # running fast when it hits
    assert result.stopped_by == "trip" and result.trip is not None and result.trip.startswith(reason), result.trip
    assert any(r.meas.health & flag for r in records[K_FAULT:])
    assert records[-1].tick.seq - K_FAULT == trip_after
    if "late" in name:  # the late frames were seen, counted, and not used
        assert hw.per_pdo()["pressure:0x187"]["late"] >= trip_after
    n = cycles_to_safe(mill)
    print(f"{name}: trip {trip_after} cycles after the fault, safe after {n}")
    assert n <= limit
    assert mill.drive is not None and mill.drive.state in SAFE


def test_bus_off_the_drive_stops_itself_on_the_missing_master_heartbeat(
        can_cfg: Callable[..., AppConfig]) -> None:
    """Bus-off: nothing passes, so the master cannot stop the drive. The drive's consumer
    heartbeat (0x1016, 30 ms) and abort-connection option (0x6007 = quick stop) do it."""
    result, records, hw, mill = run_with_fault(can_cfg(*SETS), lambda m: m.bus_off(at=T_FAULT))
    assert result.trip == "bus-off"
    assert any("deactivate during shutdown failed" in msg for _, _, msg in result.events)
    n = cycles_to_safe(mill)
    print(f"bus-off: safe after {n} cycles")
    assert 30 <= n <= 30 + STOP  # the 30 ms master heartbeat timeout, then the ramp
    assert mill.drive is not None and mill.drive.master_hb_lost


def test_master_that_falls_silent_is_stopped_by_the_drive(hw_factory: Callable[..., Cia402Hardware]) -> None:
    """A stalled Python loop sends nothing; here SYNCs go on (as from a kernel timer) but the
    master heartbeat does not: the drive quick-stops after 0x1016's 30 ms, with EMCY 0x8130."""
    import can

    hw = hw_factory()
    hw.configure()
    hw.activate()
    mill = hw.simulator
    mill.record = True
    from agc_rt.types import Command, Tick
    for k in range(20):
        hw.read(Tick(k, k * 1e-3, 1e-3))
        hw.write(Command(200.0), Tick(k, k * 1e-3, 1e-3))
    bus = mill.lockstep_bus()  # the master is gone; another handle keeps sending SYNC
    try:
        for _ in range(80):
            bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
    finally:
        bus.shutdown()
    assert mill.drive.master_hb_lost
    last_hb_k = 10  # the master's heartbeats went out before SYNC 0 and SYNC 10
    n = cycles_to_safe(mill, last_hb_k)
    assert 30 <= n <= 30 + STOP
    assert math.isclose(mill.history[-1].u, 0.0)
