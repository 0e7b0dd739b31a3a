"""Fuzzy IMC: the realisation against the closed-form C(s) and scipy's simulation of it, the
reference's low-frequency equivalents, the Sugeno scheduler, bumpless start and lambda changes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from agc_rt.control.fuzzy_imc import (
    KAPPA_TABLE,
    FuzzyImcConfig,
    FuzzyImcController,
    _memberships_e,
    _memberships_r,
    kappa_of,
)
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams
from agc_rt.types import Measurement, Reference

DT = 1e-3
P = CylinderParams(Ks=0.0, F_L0=20e3)
KQ = P.Dp / P.A1
TAU = P.tau_m


def closed_form_c(s: complex, lam: float) -> complex:
    """C(s) = (tau s + 1)(3 lam s + 1) / (Kq lam^2 s (lam s + 3)) (docs/controllers.md 3.2)."""
    return (TAU * s + 1) * (3 * lam * s + 1) / (KQ * lam**2 * s * (lam * s + 3))


@pytest.mark.parametrize("lam", [0.003, 0.015, 0.03, 0.06])
def test_partial_fractions_equal_the_imc_controller(lam: float) -> None:
    ki, kd0, kf = FuzzyImcController(FuzzyImcConfig(), P, DT).gains(lam)
    for w in (0.3, 3.0, 30.0, 300.0, 3000.0):
        s = 1j * w
        assert ki / s + kd0 + kf / (lam * s + 3) == pytest.approx(closed_form_c(s, lam), rel=1e-12)


def test_low_frequency_equivalents_match_the_reference_table() -> None:
    # docs/controls.md 3.2: lambda 30 ms -> Kp_eq 7.4e5, Ki_eq 9.0e6; 15 ms -> 1.5e6, 3.6e7
    ctrl = FuzzyImcController(FuzzyImcConfig(), P, DT)
    for lam, kp_ref, ki_ref in ((0.03, 7.4e5, 9.0e6), (0.015, 1.5e6, 3.6e7), (0.06, 3.6e5, 2.2e6)):
        ki, kd0, kf = ctrl.gains(lam)
        assert ki == pytest.approx(ki_ref, rel=0.03)
        assert kd0 + kf / 3.0 == pytest.approx(kp_ref, rel=0.03)


def test_discrete_controller_follows_scipy_simulation_of_c() -> None:
    lam = 0.02
    cfg = FuzzyImcConfig(lambda0=lam, fuzzy=False, k_ff=0.0)
    ctrl = FuzzyImcController(cfg, P, DT)
    x0 = 0.082
    meas0 = Measurement(0.0, x0, 1.0e6, 1.0e6, 0.0)  # dp = 0: the integral starts at 0
    state = ctrl.reset(meas0, Reference(x0))
    t = np.arange(0, 0.6, DT)
    e = 1e-6 * np.sin(2 * np.pi * 3.0 * t) * (1 - np.exp(-t / 0.05))
    us = []
    for k, ek in enumerate(e):
        step = ctrl.update(state, dataclasses.replace(meas0, x=x0 - ek), Reference(x0), DT)
        state = step.state
        us.append(step.command.omega)
    num = np.polymul([TAU, 1], [3 * lam, 1])
    den = np.polymul([KQ * lam**2, 0], [lam, 3])
    _, y, _ = signal.lsim(signal.TransferFunction(num, den), e, t)
    scale = np.max(np.abs(y))
    # Euler integral + exact low-pass step vs the continuous system: agreement to ~1 % of range
    assert np.max(np.abs(np.array(us) - y)) < 0.02 * scale


def test_memberships_are_partitions_of_unity() -> None:
    for E in np.linspace(0, 1, 41):
        assert sum(_memberships_e(E)) == pytest.approx(1.0)
    for R in np.linspace(-1, 1, 41):
        assert sum(_memberships_r(R)) == pytest.approx(1.0)


def test_scheduler_corners_and_range() -> None:
    assert kappa_of(0.0, -1.0, KAPPA_TABLE) == pytest.approx(2.0)  # small, converging: slow
    assert kappa_of(1.0, 1.0, KAPPA_TABLE) == pytest.approx(0.5)  # large, diverging: fast
    assert kappa_of(0.5, 0.0, KAPPA_TABLE) == pytest.approx(1.0)
    grid = [kappa_of(E, R, KAPPA_TABLE) for E in np.linspace(0, 1, 21) for R in np.linspace(-1, 1, 21)]
    assert min(grid) >= 0.5 and max(grid) <= 2.0
    # growing error never makes the loop slower
    for R in (-1.0, 0.0, 1.0):
        ks = [kappa_of(E, R, KAPPA_TABLE) for E in np.linspace(0, 1, 21)]
        assert all(b <= a + 1e-12 for a, b in zip(ks, ks[1:]))


def test_start_is_bumpless_and_lambda_moves_no_state() -> None:
    cfg = FuzzyImcConfig(lambda0=0.01)
    ctrl = FuzzyImcController(cfg, P, DT)
    x0 = 0.082
    m = Measurement(0.0, x0, 1.4e6, 1.0e6, 0.0)
    state = ctrl.reset(m, Reference(x0))
    step = ctrl.update(state, m, Reference(x0), DT)
    assert step.command.omega == pytest.approx(P.C_t * 0.4e6 / P.Dp, rel=1e-9)
    # a large error shrinks lambda at the rate limit; the integral and low-pass states are
    # continuous (in rad/s), so the command has no jump beyond the direct term's change
    s = step.state
    lam_prev = s.lam
    for _ in range(20):
        st = ctrl.update(s, dataclasses.replace(m, x=x0 - 20e-6), Reference(x0), DT)
        assert abs(st.state.lam - lam_prev) <= cfg.lambda_rate * DT + 1e-15
        assert cfg.lambda0 * 0.5 - 1e-15 <= st.state.lam <= cfg.lambda0 * 2.0 + 1e-15
        # the integral (in rad/s) only accumulates Ki(lambda) e dt: a lambda change rescales nothing
        ki = ctrl.gains(st.state.lam)[0]
        assert st.state.integral - s.integral == pytest.approx(DT * ki * 20e-6, rel=1e-9)
        lam_prev, s = st.state.lam, st.state
    assert s.lam < cfg.lambda0


def _settled_lambda(cfg: FuzzyImcConfig, e: float, e_dot: float) -> float:
    """lambda after 300 cycles at a constant error e and error rate e' (the position held, the
    reference moving at e' from x0 + e: the ESO's velocity stays 0, so e' = ref.v)."""
    ctrl = FuzzyImcController(cfg, P, DT)
    x0 = 0.082
    m = Measurement(0.0, x0, 1.0e6, 1.0e6, 0.0)
    ref = Reference(x0 + e, e_dot)
    state = ctrl.reset(m, ref)
    for _ in range(300):
        state = ctrl.update(state, m, ref, DT).state
    return state.lam


@pytest.mark.parametrize(("e", "e_dot", "limit"), [(30e-6, 0.0, "speed"), (1e-6, 3e-3, "rate")])
def test_lambda_is_bounded_by_the_pumps_authority(e: float, e_dot: float, limit: str) -> None:
    """The proportional command Kd0 = 3 tau_m/(Kq lambda^2) times the error may not exceed the
    speed limit, nor times the error rate the motor's acceleration limit: at 30 um (the table
    alone: kappa 0.6, lambda 1.8 ms, Kd0 |e| = 5.6 u_max) and at 3 mm/s (table 3.1 ms,
    Kd0 |e'| = 2.8 a_max) lambda settles where the product is the limit."""
    table = _settled_lambda(FuzzyImcConfig(authority_bound=False), e, e_dot)
    lam = _settled_lambda(FuzzyImcConfig(), e, e_dot)
    kd0 = 3.0 * TAU / (KQ * lam * lam)
    if limit == "speed":
        assert 3.0 * TAU / (KQ * table**2) * e > 5.0 * 300.0
        assert kd0 * e == pytest.approx(300.0, rel=1e-3)
    else:
        assert 3.0 * TAU / (KQ * table**2) * e_dot > 2.5 * P.a_max
        assert kd0 * e_dot == pytest.approx(P.a_max, rel=1e-3)
    assert FuzzyImcConfig().lambda0 * 0.5 < lam < FuzzyImcConfig().lambda0 * 2.0


def test_the_authority_bound_leaves_small_errors_alone() -> None:
    """At the paper cases' errors (<= 2 um, <= 0.5 mm/s) the schedule is the table's, bit for
    bit."""
    for e, e_dot in ((2e-6, 0.0), (0.5e-6, 5e-4), (-2e-6, -3e-4)):
        assert _settled_lambda(FuzzyImcConfig(), e, e_dot) == \
            _settled_lambda(FuzzyImcConfig(authority_bound=False), e, e_dot)


def test_saturation_stops_the_integral_and_nan_asks_for_a_trip() -> None:
    ctrl = FuzzyImcController(FuzzyImcConfig(), P, DT)
    m = Measurement(0.0, 0.080, 1.0e6, 1.0e6, 0.0)
    state = ctrl.reset(m, Reference(0.080))
    step = ctrl.update(state, m, Reference(0.090), DT)
    assert step.command.omega == pytest.approx(300.0) and step.state.integral == state.integral
    bad = ctrl.update(state, dataclasses.replace(m, x=math.nan), Reference(0.080), DT)
    assert math.isnan(bad.command.omega) and bad.state is state
    assert set(bad.diag) == set(ctrl.diag_fields)


@pytest.mark.parametrize(("kwargs", "key"), [({"lambda0": 0.0}, "controller.lambda0"),
                                             ({"kappa": (1.0,) * 14}, "controller.kappa"),
                                             ({"k_ff": -1.0}, "controller.k_ff")])
def test_bad_config_names_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        FuzzyImcConfig(**kwargs)


@pytest.mark.parametrize("lambda0", [1e-300, 1.9e-3])
def test_a_lambda_below_the_control_period_is_refused(lambda0: float) -> None:
    """lambda0 x min(kappa) (0.5) below the 1 ms period: refused at start-up (1e-300 made the
    first update divide by an underflowed 0)."""
    with pytest.raises(ConfigError, match="controller.lambda0.*below the control period"):
        FuzzyImcController(FuzzyImcConfig(lambda0=lambda0), P, DT)
    FuzzyImcController(FuzzyImcConfig(lambda0=2e-3), P, DT)
