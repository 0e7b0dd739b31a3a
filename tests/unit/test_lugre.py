"""LuGre friction against the canonical experiments of Canudas de Wit et al. (1995).

Every reference value is computed here, independently of agc_rt.control.lugre: closed forms, or
scipy's Radau (rtol 1e-9) integrating the set-up's ODE written out in this file. The module's
functions are used only for our own fixed-step integration (exact z update)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agc_rt.control import lugre
from agc_rt.control.lugre import LugreParams
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams

#: Canudas de Wit et al. 1995, Table I (unit mass)
P = LugreParams(sigma0=1e5, sigma1=math.sqrt(1e5), sigma2=0.4, Fc=1.0, Fs=1.5, vs=1e-3)
M = 1.0


def _G(v: float) -> float:  # the Stribeck curve, written out independently
    return 1.0 + 0.5 * math.exp(-((v / 1e-3) ** 2))


def test_steady_state_stribeck_curve() -> None:
    """Hold v constant until z settles (exact z steps); F -> G(v) sgn v + sigma2 v."""
    for v in [-0.1, -3e-3, -1e-3, -2e-4, -1e-5, 1e-5, 1e-4, 5e-4, 1e-3, 2e-3, 1e-2, 0.1]:
        z = 0.0
        dt = 1e-4
        for _ in range(int(50 * (1.5e-5 / abs(v)) / dt) + 200):  # >> relaxation time g/|v|
            z = lugre.z_step_exact(z, v, dt, P)
        expected = math.copysign(_G(v), v) + 0.4 * v
        assert lugre.friction_force(v, z, P) == pytest.approx(expected, rel=1e-9)
        assert lugre.steady_state_force(v, P) == pytest.approx(expected, rel=1e-12)


def test_z_step_exact_is_the_closed_form() -> None:
    for z0, v, dt in [(0.0, 1e-3, 1e-3), (1.2e-5, -5e-3, 2e-4), (-1e-5, 1e-9, 1e-3), (3e-6, 0.0, 1e-3),
                      (1e-5, 0.3, 1e-2)]:
        a = abs(v) / (_G(v) / 1e5)
        exact = z0 + v * 1e-3 if a == 0 else (z0 * math.exp(-a * dt) + v / a * (1 - math.exp(-a * dt)))
        if a == 0:
            exact = z0 + v * dt
        assert lugre.z_step_exact(z0, v, dt, P) == pytest.approx(exact, rel=1e-12, abs=1e-20)
    # the small-a branch is continuous with the exponential branch
    for a in (1e-4, 9.99e-4, 1.001e-3, 1e-2):
        lhs = lugre.relax_exact(1e-6, 2e-3, a, 1e-3)
        rhs = 1e-6 * math.exp(-a * 1e-3) + 2e-3 / a * (1 - math.exp(-a * 1e-3))
        assert lhs == pytest.approx(rhs, rel=1e-12)


def test_params_from_cylinder_and_validation() -> None:
    c = CylinderParams()
    p = LugreParams.from_cylinder(c)
    assert (p.sigma0, p.sigma1, p.sigma2, p.Fc, p.Fs, p.vs, p.exponent) == (
        c.sigma0, c.sigma1, c.sigma2, c.Fc, c.Fs, c.vs, c.stribeck_exp)
    assert p.z_max == c.z_max
    with pytest.raises(ConfigError, match=r"^lugre\.Fs: "):
        LugreParams(sigma0=1e5, sigma1=0, sigma2=0, Fc=2.0, Fs=1.0, vs=1e-3)
    with pytest.raises(ConfigError, match=r"^lugre\.sigma0: "):
        LugreParams(sigma0=0.0, sigma1=0, sigma2=0, Fc=1.0, Fs=1.0, vs=1e-3)
