"""Simulated transducers: quantisation, noise level, seeded reproducibility, range clipping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_rt.errors import ConfigError
from sim_backend.plant import PlantState
from sim_backend.sensors import SensorParams, Sensors


def _state(x: float = 0.08206, p1: float = 1.07e7, p2: float = 1.0e6, n: float = 4.2) -> PlantState:
    return PlantState(x, 0.0, 0.0, p1, p2, n, 0.0, 0.0)


def _samples(params: SensorParams, count: int, state: PlantState | None = None) -> np.ndarray:
    s = Sensors(params)
    st = state or _state()
    return np.array([s.sample(st) for _ in range(count)])


def test_quantisation_steps() -> None:
    p = SensorParams(position_noise=0.0, pressure_noise=0.0)
    data = _samples(p, 3, _state(x=0.0820612345))
    assert data[0, 0] == pytest.approx(round(0.0820612345 / 1e-7) * 1e-7, abs=1e-15)
    q = 4e7 / 65535
    assert data[0, 1] == pytest.approx(round(1.07e7 / q) * q, abs=1e-6)
    assert data[0, 2] == pytest.approx(round(1.0e6 / q) * q, abs=1e-6)
    assert data[0, 3] == 4.2
    # with noise every reading still lies on the grid
    noisy = _samples(SensorParams(), 1000)
    assert np.allclose(noisy[:, 0] / 1e-7, np.round(noisy[:, 0] / 1e-7), atol=1e-6)
    assert np.allclose(noisy[:, 1] / q, np.round(noisy[:, 1] / q), atol=1e-6)


def test_noise_rms_matches_the_parameters() -> None:
    # quantum 0 isolates the noise; 40 000 samples give the RMS to about +-0.7 % (1 sigma)
    p = SensorParams(position_quantum=0.0, position_noise=5e-8, pressure_noise=1e4,
                     pressure_bits=32, omega_noise=0.3, seed=7)
    st = _state()
    data = _samples(p, 40000, st)
    err = data - np.array([st.x, st.p1, st.p2, st.n])
    rms = np.sqrt((err**2).mean(axis=0))
    assert rms == pytest.approx([5e-8, 1e4, 1e4, 0.3], rel=0.03)
    # zero mean: within 4 standard errors
    assert (np.abs(err.mean(axis=0)) < 4 * np.array([5e-8, 1e4, 1e4, 0.3]) / math.sqrt(40000)).all()
    # the channels are independent
    assert abs(np.corrcoef(err[:, 1], err[:, 2])[0, 1]) < 0.03
    # default quantised position: quantisation adds q^2/12 to the variance
    data_q = _samples(SensorParams(seed=7), 40000, st)
    rms_q = math.sqrt(((data_q[:, 0] - st.x) ** 2).mean())
    assert rms_q == pytest.approx(math.sqrt(5e-8**2 + 1e-7**2 / 12), rel=0.03)


def test_same_seed_same_sequence_other_seed_other_sequence() -> None:
    a = _samples(SensorParams(seed=3), 10000)  # crosses block refills
    b = _samples(SensorParams(seed=3), 10000)
    c = _samples(SensorParams(seed=4), 10000)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 0], c[:, 0])


def test_pressures_are_clipped_to_the_range() -> None:
    p = SensorParams(pressure_min=0.0, pressure_max=4e7)
    data = _samples(p, 200, _state(p1=5e7, p2=-3e5))
    assert (data[:, 1] == 4e7).all()
    assert (data[:, 2] == 0.0).all()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"position_quantum": -1e-7}, "position_quantum"), ({"pressure_noise": float("nan")}, "pressure_noise"),
     ({"pressure_max": -1.0}, "pressure_max"), ({"pressure_bits": 0}, "pressure_bits"),
     ({"pressure_bits": 16.0}, "pressure_bits"), ({"seed": -1}, "seed")],
)
def test_bad_parameters_are_config_errors(kwargs, field) -> None:
    with pytest.raises(ConfigError, match=rf"^sensors\.{field}: "):
        SensorParams(**kwargs)
