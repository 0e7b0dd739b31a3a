"""The mill's disturbances against closed forms and an independent integrator; the scenario
metrics (edge peak and recovery, order-tracked error) on synthetic records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from agc_rt.config import MetricsConfig
from agc_rt.cycle.metrics import summarize
from agc_rt.errors import ConfigError
from agc_rt.mill_disturbance import (EccentricityComponent, ForceVariation, RollEccentricity,
                                     StripForce)
from agc_rt.model import Disturbance
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick, Verdict


def test_strip_force_rises_holds_and_falls_with_a_continuous_rate() -> None:
    s = StripForce(force=550e3, t_entry=1.0, t_exit=3.0, rise=0.04, fall=0.04)
    assert s(1.0) == 0.0 and s(0.5) == 0.0
    assert s(1.02) == pytest.approx(275e3)  # half-way up the half-cosine
    assert s(1.04) == s(2.0) == 550e3
    assert s(3.02) == pytest.approx(275e3) and s(3.04) == pytest.approx(0.0, abs=1e-6)
    h = 1e-7
    for t in (1.0 + h, 1.04, 3.0 + h, 3.04):  # the rate is continuous at each corner
        assert abs(s(t + h) - s(t - h)) / (2 * h) < 1e4
    assert s.max_rate() == pytest.approx(math.pi / 2 * 550e3 / 0.04)
    rates = [(s(t + h) - s(t - h)) / (2 * h) for t in np.linspace(1.0, 1.04, 41)]
    assert max(rates) == pytest.approx(s.max_rate(), rel=1e-4)
    with pytest.raises(ConfigError, match="t_exit"):
        StripForce(force=1.0, t_entry=1.0, t_exit=1.01, rise=0.04)


def test_roll_angle_is_the_integral_of_the_ramping_speed() -> None:
    ecc = RollEccentricity(speed=4.44, speed_end=6.67, ramp=(2.0, 4.0),
                           components=(EccentricityComponent(0.5625, 4000.0),))
    for t in (0.5, 2.0, 2.7, 4.0, 5.5):
        ref, _ = quad(ecc.speed_at, 0.0, t, points=[2.0, 4.0], limit=200)
        assert ecc.angle_at(t) == pytest.approx(ref, rel=1e-12)
    assert ecc.speed_at(3.0) == pytest.approx(0.5 * (4.44 + 6.67))
    assert ecc(1.0) == pytest.approx(4000.0 * math.sin(0.5625 * 4.44))
    d = Disturbance(eccentricity=ecc)
    assert d.roll_speed(5.0) == 6.67 and math.isnan(Disturbance().roll_speed(5.0))


def test_force_variation_has_its_rms_in_its_band_and_is_reproducible() -> None:
    v = ForceVariation(rms=6000.0, band=(1.0, 30.0), components=16, seed=3)
    assert v.sines == ForceVariation(rms=6000.0, band=(1.0, 30.0), components=16, seed=3).sines
    assert v.sines != ForceVariation(rms=6000.0, band=(1.0, 30.0), components=16, seed=4).sines
    assert all(1.0 <= w <= 30.0 for _, w, _ in v.sines)
    d = Disturbance(variation=v)
    t = np.arange(0.0, 2000.0, 0.01)  # long against the lowest beat: the sinusoids decorrelate
    f = np.array([d(x) for x in t[::10]])
    assert np.sqrt(np.mean(f * f)) == pytest.approx(6000.0, rel=0.05)
    assert Disturbance().sines() == () and Disturbance().extra() is None


def _records(err: list[float], dt: float, roll_speed: float = math.nan) -> list[CycleRecord]:
    x0 = 0.08
    return [CycleRecord(Tick(k, k * dt, dt), Measurement(k * dt, x0 + e, 1e6, 1e6, 0.0,
                                                         x_true=x0 + e, roll_speed=roll_speed),
                        Reference(x0), Command(0.0), Command(0.0), 0, Verdict.OK, "")
            for k, e in enumerate(err)]


def test_edge_metrics_give_the_peak_and_the_time_back_inside_the_band() -> None:
    dt = 1e-3
    t = np.arange(0.0, 4.0, dt)
    # a decaying deviation after each edge: 10 um e^{-(t - t_e)/0.05}, back inside 1 um after
    # 0.05 ln 10 = 115 ms
    e = np.where(t >= 1.0, 10e-6 * np.exp(-(t - 1.0) / 0.05), 0.0)
    e = e + np.where(t >= 3.0, -6e-6 * np.exp(-(t - 3.0) / 0.05), 0.0)
    s = summarize(_records(list(e), dt), MetricsConfig(window=(0.5, None), edges=(1.0, 3.0)))
    entry, leave = s["edges"]
    assert entry["peak_deviation_um"] == pytest.approx(10.0)
    assert entry["recovery_s"] == pytest.approx(0.05 * math.log(10.0), abs=2 * dt)
    assert leave["peak_deviation_um"] == pytest.approx(6.0, rel=1e-3)
    assert leave["recovery_s"] == pytest.approx(0.05 * math.log(6.0), abs=2 * dt)


def test_order_tracking_finds_the_error_at_a_roll_order() -> None:
    dt, w = 1e-3, 5.0
    t = np.arange(0.0, 20.0, dt)
    phi = w * (t + dt)  # the accumulator integrates the speed from the first sample
    e = 0.3e-6 * np.sin(2.0 * phi + 0.4) + 0.1e-6 * np.sin(0.5625 * phi)
    s = summarize(_records(list(e), dt, roll_speed=w),
                  MetricsConfig(window=(1.0, None), orders=(2.0, 0.5625, 3.0)))
    got = s["orders_um"]
    assert got["2"] == pytest.approx(0.3, rel=0.02)
    assert got["0.5625"] == pytest.approx(0.1, rel=0.05)
    assert got["3"] < 0.01
