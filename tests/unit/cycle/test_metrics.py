"""Metrics against closed forms of synthetic error signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_rt.config import MetricsConfig
from agc_rt.cycle.metrics import LogHistogram, summarize
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick, Verdict

DT = 1e-3


def records(errors: np.ndarray, x_ref: float = 0.08, ref_of_t=None) -> list[CycleRecord]:
    out = []
    for k, e in enumerate(errors):
        t = k * DT
        xd = ref_of_t(t) if ref_of_t else x_ref
        meas = Measurement(t, xd + e + 5e-6, 1e6, 1e6, 0.0, x_true=xd + e)  # truth wins over x
        out.append(CycleRecord(Tick(k, t, DT), meas, Reference(xd), Command(0.0), Command(0.0), 0,
                               Verdict.OK, ""))
    return out


def test_sine_error_max_and_rms() -> None:
    t = np.arange(10000) * DT
    amp = 1.5e-6
    e = amp * np.sin(2 * math.pi * 5.0 * t)
    s = summarize(records(e), MetricsConfig(window=(2.0, 8.0)))
    assert s["max_abs_error_um"] == pytest.approx(1.5, rel=1e-3)
    assert s["rms_error_um"] == pytest.approx(1.5 / math.sqrt(2), rel=1e-3)
    # |A sin| has CDF (2/pi) asin(y/A): the 99.7th percentile is A sin(0.997 pi/2)
    assert s["p99_7_abs_error_um"] == pytest.approx(1.5 * math.sin(0.997 * math.pi / 2), rel=0.01)
    assert s["window_samples"] == 6001


def test_settling_time_of_an_exponential_decay() -> None:
    t = np.arange(6000) * DT
    e0, tau, band = 50e-6, 0.3, 2e-6
    e = np.where(t < 1.0, 0.0, e0 * np.exp(-(t - 1.0) / tau))
    s = summarize(records(e), MetricsConfig(window=(3.0, None), settle_from=1.0, band=band))
    assert s["settling_time_s"] == pytest.approx(tau * math.log(e0 / band), abs=2 * DT)


def test_never_settled_is_none_and_overshoot_of_a_step() -> None:
    t = np.arange(3000) * DT
    e = 5e-6 * np.ones_like(t)
    s = summarize(records(e), MetricsConfig(window=(1.0, None), settle_from=0.5, band=2e-6))
    assert s["settling_time_s"] is None
    # the true position passes the final value by 3 um
    ref = lambda tt: 0.08 + 10e-6 * min(1.0, tt)  # noqa: E731
    bump = 3e-6 * np.exp(-((t - 1.2) / 0.05) ** 2)
    s = summarize(records(bump, ref_of_t=ref), MetricsConfig(step=10e-6, motion=(0.0, 1.5)),
                  x_final=0.08 + 10e-6)
    assert s["overshoot_um"] == pytest.approx(3.0, rel=1e-3)
    assert s["max_tracking_error_um"] == pytest.approx(3.0, rel=1e-3)


def test_log_histogram_percentiles_match_numpy() -> None:
    rng = np.random.default_rng(3)
    values = rng.lognormal(-13, 1.0, 20000)
    h = LogHistogram(1e-12, 1.0)
    for v in values:
        h.add(float(v))
    for q in (50, 99, 99.7):
        assert h.percentile(q) == pytest.approx(np.percentile(values, q), rel=0.01)
