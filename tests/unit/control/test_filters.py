"""The discrete ESO: pole placement against numpy's eigenvalues, exactness on polynomials, noise gain
against the closed-form discrete Lyapunov solution (scipy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from agc_rt.control.filters import eso_gains, eso_step, lowpass_step
from agc_rt.errors import ConfigError

T = 1e-3


def error_matrix(g, T: float = T) -> np.ndarray:
    phi = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    L = np.array([[g.l1], [g.l2], [g.l3]])
    C = np.array([[1.0, 0.0, 0.0]])
    return (np.eye(3) - L @ C) @ phi


@pytest.mark.parametrize("wo", [50.0, 200.0, 400.0, 800.0, 2000.0])
def test_error_poles_are_the_image_of_the_continuous_bandwidth(wo: float) -> None:
    g = eso_gains(wo, T)
    poles = np.linalg.eigvals(error_matrix(g))
    p = math.exp(-wo * T)
    # a triple root splits by ~eps^(1/3) numerically; the polynomial itself must match exactly
    np.testing.assert_allclose(np.poly(error_matrix(g)), np.poly([p, p, p]), atol=1e-12)
    assert np.all(np.abs(poles - p) < 1e-3)


def test_estimates_are_exact_for_constant_acceleration() -> None:
    # x(t) = x0 + v0 t + a t^2/2 is in the observer's model: the error decays to zero
    g = eso_gains(400.0, T)
    x0, v0, a = 0.082, 1.5e-3, -2.0e-2
    x = v = acc = 0.0
    x = x0
    for k in range(1, 400):
        t = k * T
        x, v, acc = eso_step(x, v, acc, x0 + v0 * t + 0.5 * a * t * t, g, T)
    t = 399 * T
    assert x == pytest.approx(x0 + v0 * t + 0.5 * a * t * t, abs=1e-12)
    assert v == pytest.approx(v0 + a * t, abs=1e-9)
    assert acc == pytest.approx(a, abs=1e-6)


def test_velocity_noise_gain_matches_the_discrete_lyapunov_solution() -> None:
    # white position noise sigma through the estimator: steady covariance P = M P M^T + K K^T sigma^2,
    # with M = (I - L C) Phi the error matrix and K = L (the estimate's response to the noise).
    g = eso_gains(400.0, T)
    m = error_matrix(g)
    L = np.array([[g.l1], [g.l2], [g.l3]])
    sigma = 1e-7
    # solved in time-scaled coordinates [x, v T, a T^2] (the raw ones are ill-conditioned)
    D = np.diag([1.0, 1.0 / T, 1.0 / (T * T)])
    ms = np.linalg.solve(D, m @ D)
    Ls = np.linalg.solve(D, L)
    P = D @ scipy.linalg.solve_discrete_lyapunov(ms, Ls @ Ls.T) @ D * sigma**2
    rng = np.random.default_rng(3)
    x = v = a = 0.0
    vs = []
    for k in range(60000):
        x, v, a = eso_step(x, v, a, sigma * rng.standard_normal(), g, T)
        if k > 1000:
            vs.append(v)
    assert np.std(vs) == pytest.approx(math.sqrt(P[1, 1]), rel=0.05)


def test_lowpass_is_the_exact_exponential_step() -> None:
    assert lowpass_step(1.0, 3.0, 0.02, T) == pytest.approx(3.0 + (1.0 - 3.0) * math.exp(-T / 0.02))
    assert lowpass_step(1.0, 3.0, 0.0, T) == 3.0


def test_bad_bandwidth_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="controller.eso_omega"):
        eso_gains(0.0, T)
    with pytest.raises(ConfigError, match="controller.eso_omega"):
        eso_gains(5000.0, T)  # omega_o T > 3
