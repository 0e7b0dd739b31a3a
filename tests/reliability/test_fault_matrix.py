"""The fault-injection matrix: every fault detected, the documented reaction taken, the safe state
reached within a stated number of cycles, and the MCAP log complete up to and past the fault with
the trip as an event.

Each case is the real daemon loop (``bringup.assemble``: ControlLoop, supervisor, MCAP sink with
its writer process) in lockstep, staying tripped (``loop.on_trip: wait``) to 0.5 s so the log
covers what happens after the trip. As in tests/hil/test_faults.py the PID drives the piston to a
hold point 3 mm away, so the motor runs at the 300 rad/s command limit when the fault hits at
t = 0.1 s (cycle 100). CAN cases inject into the SimulatedMill (sim_backend.faults); the others
use the in-process sim's sensor faults or wrap the controller or the pacer.

The safe state is judged from the plant side, never from the loop's own view: for the CAN mill
the mill's record of each SYNC (drive in SWITCH ON DISABLED or FAULT, or for a zero-speed
reaction still enabled; speed target 0; motor below 1 rpm); for the in-process sim the measured
motor speed below 1 rpm with a zero (and, unless zero-speed, disabled) command.

The documented reaction of each rule is docs/daemon.md's table; it is written out here by hand
and compared with ``agc_rt.cycle.safety.REACTIONS`` too, so a change of policy fails loudly.

Set ``AGC_MATRIX_OUT=file.json`` to collect the measured figures (tools/fault_matrix.py).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Callable

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig, load
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.safety import REACTIONS, Rule
from agc_rt.daemon import service as daemon
from agc_rt.datalog import logtools
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.types import Command, Tick, Verdict
from sim_backend.mill import SimulatedMill
from sim_backend.nodes import DriveState
from tests.hil.test_faults import K_FAULT, SETS, STOP, T_FAULT
from tests.reliability.logread import cycles_and_events

N_CYCLES = 500  #: 0.5 s at 1 kHz
RUN = (*[s for s in SETS if not s.startswith("loop.duration")], "loop.duration=0.5",
       "loop.on_trip=wait")
OFF = (DriveState.SWITCH_ON_DISABLED, DriveState.FAULT)
STOPPED = 0.105  #: [rad/s] 1 rpm
RESULTS: list[dict[str, Any]] = []


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    rule: str  #: the rule that must fire (docs/daemon.md)
    reaction: str  #: its documented reaction
    detect: int  #: at most this many cycles from the fault to the trip
    safe: int  #: at most this many cycles from the fault to the safe state
    mill: Callable[[SimulatedMill], Any] | None = None  #: injection into the CAN mill
    sets: tuple[str, ...] = ()  #: config (in-process sim faults)
    wrap: Callable[[ControlLoop], None] | None = None  #: injection into the loop's parts
    hw: str = "can"  #: "can" (CiA 402 driver + SimulatedMill) or "sim" (in-process)
    note: str = ""


def nan_controller(loop: ControlLoop) -> None:
    """The controller's output becomes NaN from the fault on (a numerical blow-up)."""
    ctl = loop.controller
    update = ctl.update

    def broken(state: Any, meas: Any, ref: Any, dt: float) -> Any:
        step = update(state, meas, ref, dt)
        return step._replace(command=Command(math.nan)) if meas.t >= T_FAULT - 1e-9 else step

    setattr(ctl, "update", broken)


class StormPacer:
    """Lockstep, but from the fault on every tick reports one skipped period (a host that cannot
    keep up), with the loop's time and dt moving as a real pacer's would."""

    virtual = True

    def __init__(self, dt: float) -> None:
        self.dt, self.seq, self.missed, self.overruns = dt, 0, 0, 0

    def start(self) -> Tick:
        self.seq = 0
        return Tick(0, 0.0, self.dt)

    def next(self) -> Tick:
        storm = self.seq >= K_FAULT
        step = 2 if storm else 1
        self.seq += step
        if storm:
            self.missed += 1
            self.overruns += 1
        return Tick(self.seq, self.seq * self.dt, self.dt * step, 0.0, step - 1)


def overrun_storm(loop: ControlLoop) -> None:
    loop.pacer = StormPacer(loop.pacer_dt())


def sensor_fault(signal: str, value: str) -> tuple[str, ...]:
    return ("hardware.kind=sim",
            f"hardware.sim.sensor_faults=[{{signal: {signal}, value: '{value}', start: {T_FAULT}}}]")


#: stale data trips on its 4th consecutive cycle (safety.max_stale_cycles = 3); a heartbeat is
#: lost 30 ms after the last one (last at 90 ms: 20 cycles after the fault); EMCYs act at once
NODES = ("drive", "encoder", "pressure")
CASES: list[Case] = [
    *[Case(f"{n} TPDO lost", "stale_limit", "QUICK_STOP", 3, 3 + STOP,
           mill=lambda m, n=n: m.drop(n, at=T_FAULT)) for n in NODES],
    *[Case(f"{n} TPDO late (1 cycle)", "stale_limit", "QUICK_STOP", 3, 3 + STOP,
           mill=lambda m, n=n: m.delay(n, 1, at=T_FAULT)) for n in NODES],
    *[Case(f"{n} TPDO corrupt (wrong length)", "stale_limit", "QUICK_STOP", 3, 3 + STOP,
           mill=lambda m, n=n: m.corrupt(n, "truncate", at=T_FAULT)) for n in NODES],
    Case("drive fault + EMCY 0x2310", "emcy", "DISABLE", 0, STOP,
         mill=lambda m: m.drive_fault(0x2310, at=T_FAULT)),
    *[Case(f"{n} heartbeat lost", "heartbeat_lost", "DISABLE", 21, 21 + STOP,
           mill=lambda m, n=n: m.stop_heartbeat(n, at=T_FAULT)) for n in NODES],
    Case("bus-off", "bus_off", "DISABLE", 0, 30 + STOP, mill=lambda m: m.bus_off(at=T_FAULT),
         note="nothing passes: the drive's own master-heartbeat consumer (30 ms) quick-stops it"),
    Case("position sensor stuck (flags it)", "emcy", "DISABLE", 0, 1 + STOP,
         mill=lambda m: m.sensor_stuck("encoder", at=T_FAULT)),
    Case("position sensor jumps (garbage TPDO)", "sensor_fault", "QUICK_STOP", 0, STOP,
         mill=lambda m: m.corrupt("encoder", "garbage", at=T_FAULT),
         note="random bytes of the right length: outside the encoder's range, so the driver "
              "flags it"),
    Case("position sensor out of range", "emcy", "DISABLE", 0, 1 + STOP,
         mill=lambda m: m.sensor_out_of_range("encoder", 0.2, at=T_FAULT)),
    Case("pressure sensor open circuit (flags it)", "emcy", "DISABLE", 0, 1 + STOP,
         mill=lambda m: m.sensor_out_of_range("pressure", -5.0e5, channel=1, at=T_FAULT)),
    Case("pressure sensor open circuit (silent)", "pressure_implausible", "QUICK_STOP", 0, STOP,
         sets=sensor_fault("p_a", "-5e5"), hw="sim"),
    Case("position NaN", "non_finite_measurement", "QUICK_STOP", 0, STOP,
         sets=sensor_fault("x", "nan"), hw="sim"),
    Case("pressure +inf", "non_finite_measurement", "QUICK_STOP", 0, STOP,
         sets=sensor_fault("p_b", "inf"), hw="sim"),
    Case("controller output NaN", "non_finite_command", "ZERO_SPEED", 0, STOP,
         wrap=nan_controller),
    Case("overrun storm (every tick late)", "overruns", "QUICK_STOP", 102, 102 + STOP,
         wrap=overrun_storm, hw="sim",
         note="cycles are periods: 51 late ticks of 2 periods each (limit 50 in a row)"),
]


def make_cfg(case: Case, can_cfg: Callable[..., AppConfig]) -> AppConfig:
    if case.hw == "can":
        return can_cfg(*RUN, *case.sets)
    return load([], ["loop.clock=lockstep", "log.enabled=false", *RUN, *case.sets])


def run_case(case: Case, cfg: AppConfig, log: Path) -> tuple[Any, list[Any], SimulatedMill | None]:
    mills: list[SimulatedMill] = []
    mem = MemorySink()

    def on_tick(rec: Any) -> None:
        if rec.tick.seq == 0 and case.mill is not None:
            mill = parts.loop.hw.simulator  # type: ignore[attr-defined]
            mill.record = True
            case.mill(mill)
            mills.append(mill)

    parts = bringup.assemble(cfg, sinks=[mem], log_path=log, on_tick=on_tick,
                             stay_tripped=daemon.stays_tripped(cfg))
    if case.wrap is not None:
        case.wrap(parts.loop)
    result = parts.loop.run(cfg.loop.duration)
    return result, mem.records, (mills[0] if mills else None)


def safe_cycle(case: Case, records: list[Any], mill: SimulatedMill | None) -> int:
    """Cycles from the fault to the first cycle in the safe state (plant side)."""
    zero_speed = case.reaction == "ZERO_SPEED"
    if mill is not None:
        for r in mill.history:
            if r.k >= K_FAULT and r.u == 0.0 and abs(r.n) <= STOPPED \
                    and (zero_speed or r.drive in OFF):
                return r.k - K_FAULT
        raise AssertionError(f"never safe; last SYNC {mill.history[-1]}")
    for rec in records:
        if rec.tick.seq >= K_FAULT and rec.applied.omega == 0.0 and abs(rec.meas.omega) <= STOPPED \
                and (zero_speed or not rec.applied.enable):
            return rec.tick.seq - K_FAULT
    raise AssertionError(f"never safe; last record {records[-1]}")


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_matrix(case: Case, can_cfg: Callable[..., AppConfig], tmp_path: Path) -> None:
    assert REACTIONS[Rule(case.rule)].name == case.reaction  # the documented policy is the code's
    log = tmp_path / "run.mcap"
    result, records, mill = run_case(case, make_cfg(case, can_cfg), log)
    # healthy up to the fault, running fast when it hits
    assert all(r.verdict is Verdict.OK for r in records[:K_FAULT]), case.name
    assert abs(records[K_FAULT - 1].applied.omega) > 250.0
    # detected by the documented rule, with the documented reaction, in time
    assert result.trips, f"{case.name}: not detected"
    first = result.trips[0]
    assert (first.rule, first.reaction) == (case.rule, case.reaction), first
    k_trip = round(first.t / 1e-3)
    detect = k_trip - K_FAULT
    assert 0 <= detect <= case.detect, (case.name, detect)
    n_safe = safe_cycle(case, records, mill)
    assert n_safe <= case.safe, (case.name, n_safe)
    # the log: finished, complete (every cycle the loop ran, bit for bit), the trip as an event
    rep = logtools.doctor(log)
    assert rep.ok and rep.gaps == 0, rep.text()
    cycles, events = cycles_and_events(log)
    assert len(cycles) == len(records) == result.cycles
    assert [c["tick_seq"] for c in cycles] == [r.tick.seq for r in records]
    assert all(c["meas_x"] == r.meas.x or (math.isnan(c["meas_x"]) and math.isnan(r.meas.x))
               for c, r in zip(cycles, records))
    at_trip = next(c for c in cycles if c["verdict"] == int(Verdict.TRIP))
    assert at_trip["tick_seq"] == k_trip and at_trip["reason"] == first.reason
    trips = [e for e in events if e.kind == "trip"]
    assert trips and trips[0].fields["rule"] == case.rule
    assert trips[0].fields["reaction"] == case.reaction and trips[0].t == first.t
    assert result.cycles == N_CYCLES or case.wrap is overrun_storm
    RESULTS.append({"fault": case.name, "hw": case.hw, "rule": case.rule,
                    "reaction": case.reaction, "detect_cycles": detect, "safe_cycles": n_safe,
                    "logged": len(cycles), "ran": result.cycles, "lost": result.cycles - len(cycles),
                    "reason": first.reason, "trips": [t.rule for t in result.trips],
                    "note": case.note})
    print(f"{case.name}: {case.rule} {case.reaction}, trip after {detect}, safe after {n_safe}")


def teardown_module() -> None:
    out = os.environ.get("AGC_MATRIX_OUT")
    if out and RESULTS:
        path = Path(out)
        old = json.loads(path.read_text()) if path.exists() else []
        path.write_text(json.dumps(old + RESULTS, indent=2) + "\n")
