"""Closed loop over CAN in lockstep: the same trajectory as the in-process simulation, same seed.

Both run the same controller, plant, sensors and seed; the only differences are the bus and the
integer scaling at the driver boundary (target velocity in counts of 0.001 rpm = 1.05e-4 rad/s,
position in nm, pressure in Pa). The velocity rounding moves the true piston by ~1e-12 m per
cycle; the controller cannot see that, so the true trajectories stay a few nm apart (bound
asserted: 10 nm). Where the two true positions straddle a boundary of the 0.1 um position
sensor, the measured positions differ by that one quantum (and the PID's command by Kp x 0.1 um
for that cycle): allowed in at most 1 % of the cycles, never more than one quantum.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig, load

VEL_UNIT = 2 * math.pi / 60 * 1e-3  # [rad/s] one count of 0x60FF
SETS = ("loop.duration=4.0", "controller.kind=pid")


def _run(cfg: AppConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    out = bringup.run_lockstep(cfg)
    recs = out.records
    x = np.array([r.meas.x for r in recs])
    x_true = np.array([r.meas.x_true for r in recs])
    u = np.array([r.applied.omega for r in recs])
    return x, x_true, u, out.summary


def test_lockstep_over_can_traces_the_in_process_trajectory(can_cfg: Callable[..., AppConfig]) -> None:
    sim_cfg = load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim", *SETS], "step-10um")
    x_s, xt_s, u_s, sum_s = _run(sim_cfg)
    x_c, xt_c, u_c, sum_c = _run(can_cfg(*SETS, scenario="step-10um"))
    assert sum_s["stopped_by"] == sum_c["stopped_by"] == "duration"
    assert len(x_s) == len(x_c) == 4000
    np.testing.assert_allclose(xt_c, xt_s, rtol=0, atol=10e-9)
    dx = np.abs(x_c - x_s)
    assert dx.max() <= 1e-7 + 1e-12  # at most one sensor quantum
    differ = dx > 1e-9  # beyond the encoder's 1 nm count
    assert differ.mean() <= 0.01
    # the commands agree to one velocity count wherever the controller saw the same position
    same_so_far = np.cumsum(differ) == 0
    np.testing.assert_allclose(u_c[same_so_far], u_s[same_so_far], rtol=0, atol=VEL_UNIT)
    assert same_so_far.sum() > 1000
    # and it moved: the step was followed (not two flat lines that trivially agree)
    assert xt_c[-1] - xt_c[0] == pytest.approx(10e-6, abs=2e-6)


def test_closed_loop_step_over_can_meets_the_in_process_accuracy(
        can_cfg: Callable[..., AppConfig]) -> None:
    sim_cfg = load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim", *SETS], "step-10um")
    *_, sum_s = _run(sim_cfg)
    *_, sum_c = _run(can_cfg(*SETS, scenario="step-10um"))
    for key in ("max_abs_error_um", "rms_error_um", "max_tracking_error_um"):
        assert sum_c[key] is not None and math.isfinite(sum_c[key])
        assert sum_c[key] == pytest.approx(sum_s[key], abs=0.01), key  # within 10 nm
    assert sum_c["trips"] == []


def test_threaded_mill_on_a_plain_bus_gives_the_same_run(can_cfg: Callable[..., AppConfig],
                                                         channel: str) -> None:
    """The agc-sim arrangement in one process: the mill in its own thread on a plain virtual bus,
    the driver in lockstep waiting (generously, not sleeping) for each SYNC's TPDOs."""
    from agc_rt.config import build
    from sim_backend.mill import SimulatedMill
    from sim_backend.sensors import SensorParams

    sets = ("loop.duration=0.3", "controller.kind=pid", "reference.kind=hold", "reference.x0=0.0821")
    cfg = can_cfg(*sets, "hardware.simulate=false")
    sensors = build(SensorParams, {"seed": cfg.run.seed, **cfg.sensors}, "sensors")
    with SimulatedMill.virtual(cfg.plant, channel, sensors=sensors, x0=cfg.run.x0).start():
        x_c, *_, sum_c = _run(cfg)
    x_s, *_ = _run(load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim", *sets]))
    assert sum_c["trips"] == [] and len(x_c) == 300
    assert np.max(np.abs(x_c - x_s)) <= 1e-7 + 1e-12  # at most one sensor quantum
