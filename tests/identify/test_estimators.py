"""The estimators against independent references: closed forms and an independent integrator."""

from __future__ import annotations

import math

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import agc_rt.control.lugre as lugre
from agc_rt.identify import fit
from agc_rt.model import CylinderParams

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))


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


def _fit_points(v: np.ndarray, F: np.ndarray, se: np.ndarray) -> fit.StribeckFit:
    class FakeLog:  # what fit_stribeck reads through level_points
        known = {"stribeck_exp": 2.0}

    orig = fit.level_points
    fit.level_points = lambda log: (np.column_stack([v, F, se]), 0)
    try:
        return fit.fit_stribeck([FakeLog()])  # type: ignore[list-item]
    finally:
        fit.level_points = orig


def test_below_twice_vs_fc_and_sigma2_trade_off_but_the_curve_at_the_top_is_tight() -> None:
    """The default sweep's levels (speeds and steady sample counts) on the default curve, whose
    vs is about the top speed, 871 N of white force noise per cycle: Fc and sigma2 are nearly
    collinear, so sigma2 is never trusted (Fc at best barely); F_ss(v_top) and
    Fc + sigma2 v_top are tight and honest. The fit's
    intervals agree with the Cramer-Rao bound computed independently (analytic Fisher
    information, tools/identify_bound.py)."""
    import identify_bound
    from agc_rt.identify.program import IdentifyProgram
    from agc_rt.identify.solve import TRUST

    v_top = 0.0115
    prog = IdentifyProgram(0.08, "sweep", v_max=v_top, traverse=17.5e-3)
    levels = identify_bound.steady_samples(prog, 1000.0)
    v = np.array([lv for lv, _ in levels])
    se = 871.0 / np.sqrt([n for _, n in levels])
    Fc, Fs, vs, s2 = 3000.0, 4500.0, 0.010, 2.0e4
    rng = np.random.default_rng(7)
    worst: dict[str, float] = {}
    for _ in range(5):
        F = 20e3 + fit.stribeck(v, Fc, Fs, vs, s2, 2.0) + rng.normal(0.0, 1.0, len(v)) * se
        sf = _fit_points(v, F, se)
        assert sf.sigma2.rel_ci > TRUST["sigma2"]
        assert abs(sf.Fc.value - Fc) < 3.5 * sf.Fc.se, sf.Fc
        top, line = sf.at_top()
        e = math.exp(-(v_top / vs) ** 2)
        for est, true in ((top, Fc + (Fs - Fc) * e + s2 * v_top), (line, Fc + s2 * v_top)):
            assert abs(est.value - true) < 3.5 * est.se, est
            worst[est.name] = max(worst.get(est.name, 0.0), est.rel_ci)
    assert worst["F_ss(v_top)"] < 0.01 and worst["Fc+sigma2*v_top"] < 0.06
    b = identify_bound.bounds(levels, 871.0, Fc, Fs - Fc, vs, s2, 2.0, v_top)
    assert b["F_ss(v_top)"] < 0.005 and b["sigma2"] > 0.5  # sigma2: 1-sigma above 50 %
    assert 0.5 < top.se / (b["F_ss(v_top)"] * top.value) < 2.0


def test_where_the_bound_allows_the_fit_meets_the_issues_friction_targets() -> None:
    """The identifiability condition of docs/commissioning.md 5.1 (tools/identify_bound.py
    --condition): with v_top/vs = 5 and twice the floors it states, the default sweep's
    levels with 871 N of white force noise per cycle give Fc, Fs within 5 %, vs within 20 % and
    sigma2 within 15 % on every one of 10 noise draws, all trusted; at v_top/vs = 1.15 (the
    default curve) the same noise leaves sigma2 untrusted and above its target."""
    import identify_bound
    from agc_rt.identify.program import IdentifyProgram
    from agc_rt.identify.solve import TRUST

    v_top, noise = 0.0115, 871.0
    prog = IdentifyProgram(0.08, "sweep", v_max=v_top, traverse=17.5e-3)
    levels = identify_bound.steady_samples(prog, 1000.0)
    v = np.array([lv for lv, _ in levels])
    se = noise / np.sqrt([n for _, n in levels])
    vs = v_top / 5.0
    floor = {k: 2.0 * b / identify_bound.TARGETS[k] for k, b in
             identify_bound.absolute_bounds(levels, noise, vs, 2.0, v_top).items()}
    Fc = 2.0 * floor["Fc"]
    Fs = max(2.0 * floor["Fs"], Fc + 2.0 * floor["vs"])
    s2 = 2.0 * floor["sigma2"] / v_top
    rng = np.random.default_rng(11)
    for _ in range(10):
        F = 20e3 + fit.stribeck(v, Fc, Fs, vs, s2, 2.0) + rng.normal(0.0, 1.0, len(v)) * se
        sf = _fit_points(v, F, se)
        for est, true in ((sf.Fc, Fc), (sf.Fs, Fs), (sf.vs, vs), (sf.sigma2, s2)):
            assert abs(est.value / true - 1.0) < identify_bound.TARGETS[est.name], est
            assert est.rel_ci < TRUST[est.name], est
    # the box's default curve: sigma2's 1-sigma bound is 68 %, its 95 % interval too wide
    F = (20e3 + fit.stribeck(v, 3000.0, 4500.0, 0.010, 2.0e4, 2.0)
         + rng.normal(0.0, 1.0, len(v)) * se)
    assert _fit_points(v, F, se).sigma2.rel_ci > 2 * identify_bound.TARGETS["sigma2"]


def test_a_sweep_level_on_which_the_loop_oscillates_is_dropped() -> None:
    """A level whose motor speed swings (the tracking loop's limit cycle, measured at ~45 Hz and
    27 % RMS on the steep drop of a low-vs curve, where the level's mean force lay 7-8 standard
    errors off the steady curve) is dropped; the speed's noise alone (0.3 rad/s) and a swing
    under 15 % of the mean are not."""
    from types import SimpleNamespace

    from agc_rt.identify.program import Segment

    dt, v, T = 1e-3, 0.42e-3, 0.6
    t = np.arange(0.0, T, dt)
    w_mean = v * 0.0616 / (16e-6 / (2.0 * math.pi))  # 10.2 rad/s
    rng = np.random.default_rng(3)

    def level(swing: float) -> tuple[np.ndarray, int]:
        w = (w_mean + rng.normal(0.0, 0.3, len(t))
             + swing * w_mean * math.sqrt(2.0) * np.sin(2.0 * math.pi * 45.0 * t))
        log = SimpleNamespace(t=t, x=0.08 + v * t, ok=np.ones(len(t), bool), w=w,
                              known={"A1": 0.0616, "Dp": 16e-6 / (2.0 * math.pi)},
                              force=rng.normal(2e4, 750.0, len(t)),
                              program=SimpleNamespace(segments=[
                                  Segment(0.0, T, 0.08, v, tag="level", skip=0.1)]))
        return fit.level_points(log)  # type: ignore[arg-type]

    for swing, kept in ((0.0, 1), (0.10, 1), (0.27, 0)):
        pts, dropped = level(swing)
        assert (len(pts), dropped) == (kept, 1 - kept), swing
    assert level(0.0)[0][0, 0] == pytest.approx(v, rel=1e-6)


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


def test_least_squares_keeps_regressors_of_very_different_scales() -> None:
    """The continuity rows: a flow volume ~1e-7 m^3 beside a pressure integral ~1e5 Pa s; with
    thousands of rows lstsq's cut-off once dropped the small column (beta_e came out 0)."""
    rng = np.random.default_rng(5)
    n = 3000
    y = rng.normal(0.0, 1e-7, n)
    b = rng.normal(0.0, 1.5e5, n)
    beta, ct = 1.7e9, 1.2e-12
    a = beta * y - beta * ct * b + rng.normal(0.0, 1.0, n)
    th, cov, _ = fit._ls(np.column_stack([y, b]), a)
    assert th[0] == pytest.approx(beta, rel=1e-3)
    assert -th[1] / th[0] == pytest.approx(ct, rel=1e-3)
    assert abs(th[0] - beta) < 4.0 * math.sqrt(cov[0, 0])
