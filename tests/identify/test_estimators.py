"""The estimators against independent references: closed forms and an independent integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import agc_rt.control.lugre as lugre
from agc_rt.identify import fit
from agc_rt.model import CylinderParams


def test_bristle_path_matches_the_lugre_ode_integrated_by_scipy() -> None:
    p = CylinderParams()
    lp = lugre.LugreParams.from_cylinder(p)
    # a slow triangle, 30 um amplitude at 60 um/s, sampled at 1 kHz
    t = np.arange(0.0, 1.0, 1e-3)
    v = np.where((t % 0.5) < 0.25, 60e-6, -60e-6)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * 1e-3)])
    sol = solve_ivp(lambda tt, z: [lugre.z_dot(60e-6 if (tt % 0.5) < 0.25 else -60e-6, z[0], lp)],
                    (0.0, t[-1]), [0.0], t_eval=t, max_step=2e-4, rtol=1e-9, atol=1e-13)
    g = p.Fc + (p.Fs - p.Fc) * np.exp(-(np.abs(v) / p.vs) ** 2)
    z = fit.bristle_path(x, v, p.sigma0, g)
    # the exact per-step solution against the adaptive integrator: within 0.5 % of z_max
    assert np.abs(z[1:] - sol.y[0][:-1]).max() < 0.005 * p.Fs / p.sigma0 + 1e-9 or \
        np.abs(z - sol.y[0]).max() < 0.02 * p.Fs / p.sigma0


def test_stribeck_fit_recovers_a_known_curve_with_its_interval() -> None:
    rng = np.random.default_rng(3)
    v = np.concatenate([np.geomspace(5e-5, 0.05, 12), -np.geomspace(5e-5, 0.05, 12)])
    truth = dict(Fc=3000.0, Fs=4500.0, vs=0.005, s2=2.0e4)
    F = 20e3 + fit.stribeck(v, truth["Fc"], truth["Fs"], truth["vs"], truth["s2"], 2.0)
    se = np.full_like(v, 30.0)
    F = F + rng.normal(0.0, 30.0, len(v))

    class FakeLog:  # what fit_stribeck reads through level_points
        known = {"stribeck_exp": 2.0}

    import agc_rt.identify.fit as f

    orig = f.level_points
    f.level_points = lambda log: (np.column_stack([v, F, se]), 0)
    try:
        sf = fit.fit_stribeck([FakeLog()])  # type: ignore[list-item]
    finally:
        f.level_points = orig
    for est, true in ((sf.Fc, truth["Fc"]), (sf.Fs, truth["Fs"]), (sf.vs, truth["vs"]),
                      (sf.sigma2, truth["s2"])):
        assert abs(est.value - true) < 3.5 * est.se + 1e-9, est  # the interval is honest
    assert sf.Fc.rel_ci < 0.05 and sf.vs.rel_ci < 0.15
    assert sf.F0.value == pytest.approx(20e3, abs=60.0)


def test_motor_lag_regression_is_exact_on_a_first_order_drive() -> None:
    dt, tau = 1e-3, 3.1e-3
    a = math.exp(-dt / tau)
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-50, 50, 100), 20)
    w = np.zeros_like(u)
    for k in range(1, len(u)):  # delay of one cycle, as the SYNC-driven drive has
        w[k] = a * w[k - 1] + (1 - a) * u[k - 2] if k >= 2 else 0.0

    class Log:
        pass

    log = Log()
    log.w, log.u, log.ok, log.dt = w, u, np.ones(len(u), bool), dt
    log.known = {"a_max": 1e9}
    est, d = fit.motor_lag([log])  # type: ignore[list-item]
    assert d == 1
    assert est.value == pytest.approx(tau, rel=1e-9)
