"""ControlLoop on a fake hardware whose physics is a closed form: an ideal pump and cylinder,
x' = (Dp/A1) n, with the one-period command delay of a SYNC-driven drive.

Under P control with gain Kp = wc/Kq the sampled error then follows a closed-form recurrence,
which the tests check exactly; and the fake injects the faults the loop must survive."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from agc_rt.config import LimitsConfig, SafetyConfig
from agc_rt.control.pid import PidConfig, PidController
from agc_rt.cycle.loop import SAFE_COMMAND, ControlLoop
from agc_rt.cycle.reference import Hold
from agc_rt.cycle.timing import SteppedPacer
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.model import CylinderParams
from agc_rt.types import Command, DriveState, Measurement, Tick, Verdict

DT = 1e-3
MODEL = CylinderParams()
KQ = MODEL.Dp / MODEL.A1


class IntegratorHardware:
    def __init__(self, x0: float, fail_at: int | None = None, nan_at: int | None = None) -> None:
        self.x = x0
        self.active = self.pending = 0.0
        self.fail_at, self.nan_at = fail_at, nan_at
        self.calls: list[str] = []
        self.written: list[Command] = []

    def configure(self) -> None:
        self.calls.append("configure")

    def activate(self) -> None:
        self.calls.append("activate")

    def read(self, tick: Tick) -> Measurement:
        if tick.seq:
            self.x += KQ * self.active * DT
            self.active = self.pending
        if tick.seq == self.fail_at:
            raise OSError("sensor cable pulled")
        x = math.nan if tick.seq == self.nan_at else self.x
        return Measurement(tick.t, x, 2e6, 1e6, self.active, DriveState.OPERATION_ENABLED)

    def write(self, cmd: Command, tick: Tick) -> None:
        self.written.append(cmd)
        self.pending = cmd.omega if cmd.enable else 0.0

    def deactivate(self) -> None:
        self.calls.append("deactivate")

    def close(self) -> None:
        self.calls.append("close")


def run_loop(hw: IntegratorHardware, target: float, seconds: float, **pid: float):
    model = replace(MODEL, C_ip=0.0, C_ic=0.0)
    ctrl = PidController(PidConfig(**{"k_ff": 0.0, **pid}), model, DT)
    sink = MemorySink()
    loop = ControlLoop(hw, ctrl, Hold(target), sink, SteppedPacer(DT),
                       LimitsConfig(omega_max=300.0, slew_max=1e6), SafetyConfig())
    return loop.run(seconds), sink


def test_p_control_matches_the_closed_form_with_one_period_delay() -> None:
    """With the drive applying u_k at the next sample, e_k = e_(k-1) - a e_(k-2) (a = wc T),
    e_0 = e_1 = E: e_k = c1 z1^k + c2 z2^k with z^2 - z + a = 0. About exp(-wc t)."""
    wc, big_e = 40.0, 1e-4
    hw = IntegratorHardware(0.0820)
    result, sink = run_loop(hw, 0.0820 + big_e, 0.2, wc=wc, ki=0.0)
    assert result.cycles == 200 and result.trip is None
    a = wc * DT
    z1, z2 = (1 + math.sqrt(1 - 4 * a)) / 2, (1 - math.sqrt(1 - 4 * a)) / 2
    c1 = big_e * (1 - z2) / (z1 - z2)
    c2 = big_e - c1
    for rec in sink.records:
        k = rec.tick.seq
        assert rec.ref.x - rec.meas.x == pytest.approx(c1 * z1**k + c2 * z2**k, rel=1e-6, abs=1e-15)
    e_50ms = sink.records[50].ref.x - sink.records[50].meas.x
    assert e_50ms == pytest.approx(big_e * math.exp(-wc * 0.05), rel=0.15)
    assert sink.closed and hw.calls == ["configure", "activate", "deactivate", "close"]


def test_exception_in_read_trips_to_the_safe_state_and_keeps_the_log() -> None:
    hw = IntegratorHardware(0.082, fail_at=50)
    result, sink = run_loop(hw, 0.082, 1.0)
    assert result.trip == "exception in read: OSError: sensor cable pulled"
    assert result.cycles == 51
    assert len(sink.records) == 51 and sink.records[-1].verdict is Verdict.TRIP
    assert hw.written[-1] == SAFE_COMMAND and hw.calls[-2:] == ["deactivate", "close"]
    assert any(kind == "trip" for _, kind, _, _ in sink.events)
    assert sink.closed


def test_nan_sensor_value_trips_with_zero_speed() -> None:
    hw = IntegratorHardware(0.082, nan_at=30)
    result, sink = run_loop(hw, 0.0821, 1.0)
    assert result.trip == "non-finite measurement x=nan"
    assert sink.records[-1].applied == SAFE_COMMAND
    assert hw.written[-1] == SAFE_COMMAND and "deactivate" in hw.calls
