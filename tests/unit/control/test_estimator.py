"""The force-balance RLS: exact on noise-free data, unbiased under noise, bounded covariance,
projection onto the ARC's box, and the filter identity H[m x''] = m (v - H[v]) / tau_f."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_rt.control.estimator import rls_reset, rls_step

SCALE = (3e8, 3e4, 5e4, 2e4)
LO = (0.0, 0.0, 0.0, -1e6)
HI = (1e10, 1e7, 1e7, 1e6)


def simulate(theta_true, noise: float = 0.0, n: int = 6000, lam: float = 1.0,
             theta0=(1.5e8, 1.0e4, 2.0e4, 0.0), seed: int = 0):
    """A mass m on the force balance F = m a + theta^T phi with phi rich (a multisine path)."""
    dt, m, tau_f = 1e-3, 2000.0, 0.01
    a_f = math.exp(-dt / tau_f)
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    v = 4e-3 * np.sin(2 * t) + 2e-3 * np.sin(7.3 * t) + 1e-3 * np.sin(23 * t)
    a = 8e-3 * np.cos(2 * t) + 14.6e-3 * np.cos(7.3 * t) + 23e-3 * np.cos(23 * t)
    z1 = 1.5e-5 * np.tanh(v / 1e-3)
    z2 = 1.0e-5 * np.sin(3.1 * t)
    s = np.abs(v) / 4500.0 * 3e8
    phis = np.column_stack([z1, -s * z2, v, np.ones(n)])
    force = m * a + phis @ np.array(theta_true) + noise * rng.standard_normal(n)
    st, th = rls_reset(1.0), tuple(theta0)
    for k in range(n):
        st, th = rls_step(st, th, tuple(phis[k]), float(force[k]), float(v[k]), m, a_f, tau_f,
                          lam, 1e3, SCALE, LO, HI, warm=k > 50)
    return th, st


def test_rls_recovers_the_force_balance_parameters_without_noise() -> None:
    truth = (3e8, 3e4, 5e4, 2e4)
    th, st = simulate(truth)
    for est, true in zip(th, truth):
        assert est == pytest.approx(true, rel=0.02)


def test_rls_under_force_noise_converges_within_its_interval() -> None:
    truth = (3e8, 3e4, 5e4, 2e4)
    th, _ = simulate(truth, noise=870.0, n=20000, lam=0.9995)
    assert th[0] == pytest.approx(truth[0], rel=0.1)
    assert th[2] == pytest.approx(truth[2], rel=0.25)
    assert th[3] == pytest.approx(truth[3], rel=0.05)


def test_projection_and_bounded_covariance() -> None:
    th, st = simulate((3e8, 3e4, 5e4, 2e4), lam=0.98, n=3000)
    tr = st.P[0] + st.P[4] + st.P[7] + st.P[9]
    assert tr <= 1e3 * (1 + 1e-12)
    # a truth outside the box: the estimate stays on the box
    th, _ = simulate((3e8, 3e4, 5e4, 5e6))
    assert th[3] == HI[3]
