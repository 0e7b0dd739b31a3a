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



# ---- independent reference: the set-up's ODE written out here, integrated by Radau ------------
S0, S1, S2 = 1e5, math.sqrt(1e5), 0.4
RTOL = 1e-9
ATOL = [1e-12, 1e-12, 1e-14]


def _friction(v: float, z: float) -> float:
    dz = v - abs(v) * z * S0 / _G(v)
    return S0 * z + S1 * dz + S2 * v


def _mass_rhs(t: float, y, force) -> list[float]:
    x, v, z = y
    dz = v - abs(v) * z * S0 / _G(v)
    return [v, (force(t, x) - (S0 * z + S1 * dz + S2 * v)) / M, dz]


def _mass_jac(t: float, y, force, k_x: float) -> list[list[float]]:
    """Analytic Jacobian (scipy's numerical one fails on states the force does not depend on)."""
    v, z = float(y[1]), float(y[2])
    G = _G(v)
    dG = -(v / 1e-3**2) * math.exp(-((v / 1e-3) ** 2))
    sgn = math.copysign(1.0, v) if v != 0 else 0.0
    dzdv = 1.0 - sgn * z * S0 / G + abs(v) * z * S0 * dG / G**2
    dzdz = -abs(v) * S0 / G
    return [[0.0, 1.0, 0.0],
            [k_x / M, -(S1 * dzdv + S2) / M, -(S0 + S1 * dzdz) / M],
            [0.0, dzdv, dzdz]]


def _radau_mass(force, breaks: list[float], k_x: float = 0.0):
    """Radau over each smooth piece of the applied force; returns a dense solution callable.
    ``k_x`` is d force/dx (the spring of the stick-slip set-up)."""
    y = [0.0, 0.0, 0.0]
    pieces = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        sol = solve_ivp(_mass_rhs, (a, b), y, method="Radau", rtol=RTOL, atol=ATOL,
                        args=(force,), dense_output=True,
                        jac=lambda t, yy, f: _mass_jac(t, yy, f, k_x))
        assert sol.success
        pieces.append((a, b, sol.sol))
        y = sol.y[:, -1]

    def at(ts: np.ndarray) -> np.ndarray:
        out = np.empty((len(ts), 3))
        for a, b, f in pieces:
            sel = (ts >= a) & (ts <= b)
            out[sel] = f(ts[sel]).T
        return out

    return at


def _ours_mass(force, t_end: float, dt: float) -> np.ndarray:
    """Our fixed-step integration with the module's functions: kick-drift-kick, exact z drift.
    Rows (t, x, v, z, F) at every step."""
    n = int(round(t_end / dt))
    x = v = z = 0.0
    acc = (force(0.0, x) - lugre.friction_force(v, z, P)) / M
    rows = np.empty((n + 1, 5))
    rows[0] = (0.0, x, v, z, lugre.friction_force(v, z, P))
    for k in range(n):
        t1 = (k + 1) * dt
        vh = v + 0.5 * dt * acc
        z = lugre.z_step_exact(z, vh, dt, P)
        x += dt * vh
        v = vh + 0.5 * dt * (force(t1, x) - lugre.friction_force(vh, z, P)) / M
        f = lugre.friction_force(v, z, P)
        acc = (force(t1, x) - f) / M
        rows[k + 1] = (t1, x, v, z, f)
    return rows


def _presliding_force(t: float, x: float = 0.0) -> float:
    """1995 Fig. 2: ramp to 0.95 Fs, hold, ramp to -0.95 Fs, hold, ramp back up, hold."""
    r = 0.1425
    if t <= 10.0:
        return r * t
    if t <= 15.0:
        return 1.425
    if t <= 35.0:
        return 1.425 - r * (t - 15.0)
    if t <= 40.0:
        return -1.425
    if t <= 60.0:
        return -1.425 + r * (t - 40.0)
    return 1.425


def test_presliding_hysteresis_under_slow_force_ramps() -> None:
    ours = _ours_mass(_presliding_force, 65.0, 1e-3)
    ref = _radau_mass(_presliding_force, [0.0, 10.0, 15.0, 35.0, 40.0, 60.0, 65.0])(ours[:, 0])
    span = ours[:, 1].max() - ours[:, 1].min()
    assert span < 1e-4  # presliding: tens of micrometres (a few Fs/sigma0), no gross sliding
    assert np.abs(ours[:, 1] - ref[:, 0]).max() < 2e-3 * span
    # initial slope dx/du = 1/sigma0 (bristles as a spring)
    first = (ours[:, 0] >= 0.07) & (ours[:, 0] <= 0.28)  # u = 0.01 ... 0.04 N, after the start-up lag
    slope = np.polyfit([_presliding_force(t) for t in ours[first, 0]], ours[first, 1], 1)[0]
    assert slope == pytest.approx(1 / S0, rel=0.03)
    # hysteresis: on the way down x is larger than on the way up at the same force
    up = ours[(ours[:, 0] > 40.0) & (ours[:, 0] <= 60.0)]
    down = ours[(ours[:, 0] > 15.0) & (ours[:, 0] <= 35.0)]
    u_up = np.array([_presliding_force(t) for t in up[:, 0]])
    u_down = np.array([_presliding_force(t) for t in down[:, 0]])
    x_down_at_0 = np.interp(0.0, u_down[::-1], down[::-1, 1])
    x_up_at_0 = np.interp(0.0, u_up, up[:, 1])
    assert x_down_at_0 - x_up_at_0 > 0.2 * span
    # the loop closes after one cycle: back at +0.95 Fs the displacement returns
    x15 = ours[int(15.0 / 1e-3), 1]
    x65 = ours[-1, 1]
    assert abs(x65 - x15) < 0.02 * span


def _lag_loop(omega: float) -> float:
    """v(t) = 1e-3 (cos wt + 1.5): our exact-step z against Radau; returns the loop area."""
    def vel(t: float) -> float:
        return 1e-3 * (math.cos(omega * t) + 1.5)

    period = 2 * math.pi / omega
    t_end = 5.0 + 2 * period
    dt = period / 4000
    n = int(round(t_end / dt))
    z = 0.0
    ts = np.arange(n + 1) * dt
    forces = np.empty(n + 1)
    for k in range(n + 1):
        forces[k] = lugre.friction_force(vel(ts[k]), z, P)
        z = lugre.z_step_exact(z, vel(ts[k] + 0.5 * dt), dt, P)

    def rhs(t, y):
        v = vel(t)
        return [v - abs(v) * y[0] * S0 / _G(v)]

    sol = solve_ivp(rhs, (0.0, t_end), [0.0], method="Radau", rtol=RTOL, atol=[1e-14],
                    dense_output=True)
    zr = sol.sol(ts)[0]
    fr = np.array([_friction(vel(t), zz) for t, zz in zip(ts, zr)])
    last = ts >= t_end - period
    assert np.abs(forces[last] - fr[last]).max() < 2e-4  # [N] on a 1-1.5 N loop
    # loop area of the last cycle in the (v, F) plane, from the reference solution
    vs = np.array([vel(t) for t in ts[last]])
    return float(abs(np.trapezoid(fr[last], vs)))


def test_frictional_lag_loops_match_radau_and_widen_with_frequency() -> None:
    areas = [_lag_loop(w) for w in (1.0, 10.0, 25.0)]
    assert areas[0] < areas[1] < areas[2]
    assert areas[2] > 5 * areas[0]


def test_break_away_force_decreases_with_force_rate() -> None:
    """Force u = r t on the free unit mass; break-away = the friction force where it first drops
    (the mass starts to slide)."""
    ours_fb = []
    for rate in (0.1, 1.0, 3.0, 10.0, 30.0):
        t_end = 2.0 / rate
        dt = min(1e-4, t_end / 20000)
        ours = _ours_mass(lambda t, x, r=rate: r * t, t_end, dt)
        k = int(np.argmax(np.diff(ours[:, 4]) < 0))
        ours_fb.append(ours[k, 4])
        ts = np.linspace(0.0, t_end, 200001)
        ref = _radau_mass(lambda t, x, r=rate: r * t, [0.0, t_end])(ts)
        fr = np.array([_friction(v, z) for v, z in zip(ref[:, 1], ref[:, 2])])
        kr = int(np.argmax(np.diff(fr) < 0))
        assert ours[k, 4] == pytest.approx(fr[kr], rel=5e-3)
    assert ours_fb[0] > 0.98 * P.Fs
    assert all(a > b for a, b in zip(ours_fb, ours_fb[1:]))
    assert ours_fb[-1] < 0.8 * P.Fs


def test_stick_slip_limit_cycle() -> None:
    """Unit mass pulled through a spring k = 2 N/m whose end moves at 0.1 m/s (1995 Fig. 6)."""
    def pull(t: float, x: float) -> float:
        return 2.0 * (0.1 * t - x)

    t_end = 34.0
    ours = _ours_mass(pull, t_end, 1e-4)
    ref = _radau_mass(pull, [0.0, t_end], k_x=-2.0)(ours[:, 0])

    def slip_onsets(t: np.ndarray, v: np.ndarray) -> np.ndarray:
        up = np.nonzero((v[:-1] < 0.05) & (v[1:] >= 0.05))[0]
        return t[up]

    t_ours = slip_onsets(ours[:, 0], ours[:, 2])
    t_ref = slip_onsets(ours[:, 0], ref[:, 1])
    assert len(t_ours) == len(t_ref) >= 4
    periods = np.diff(t_ours)
    # periodic: after the first cycle all periods agree, and they agree with Radau's
    assert np.ptp(periods[1:]) < 1e-3 * periods[1:].mean()
    assert periods[1:].mean() == pytest.approx(np.diff(t_ref)[1:].mean(), rel=1e-3)
    assert ours[:, 2].max() == pytest.approx(ref[:, 1].max(), rel=1e-3)
    # the mass really sticks between slips (velocity near zero), then slips faster than the pull
    assert ours[ours[:, 0] > 5.0, 2].min() < 1e-3 and ours[:, 2].max() > 0.2
    assert np.abs(ours[:, 3]).max() <= P.z_max * (1 + 1e-9)


def test_z_bound_is_invariant() -> None:
    rng = np.random.default_rng(5)
    z_max = P.Fs / P.sigma0
    for z0 in (z_max, -z_max, 0.0):
        z = z0
        for v, dt in zip(rng.normal(0.0, 0.05, 20000) * rng.choice([1e-3, 1.0, 30.0], 20000),
                         rng.choice([1e-6, 1e-4, 1e-2], 20000)):
            z = lugre.z_step_exact(z, float(v), float(dt), P)
            assert abs(z) <= z_max * (1 + 1e-12)


@pytest.mark.parametrize("exponent", [2.0, 1.5, 0.8])
def test_smooth_rate_and_its_analytic_derivative(exponent: float) -> None:
    p = LugreParams(sigma0=3e8, sigma1=3e4, sigma2=2e4, Fc=3e3, Fs=4.5e3, vs=0.01, exponent=exponent)
    eps = 1e-6
    for v in [-3e-2, -1e-2, -1e-4, -3e-6, -1e-7, 0.0, 2e-7, 5e-6, 1e-3, 7e-3, 2e-2]:
        # closed forms written here: |v|_eps = sqrt(v^2 + eps^2) - eps, g = (Fc + (Fs-Fc) e^-|v/vs|^l)/s0
        gv = (3e3 + 1.5e3 * math.exp(-abs(v / 0.01) ** exponent)) / 3e8
        assert lugre.g(v, p) == pytest.approx(gv, rel=1e-14)
        assert lugre.s_rate(v, p) == pytest.approx((math.sqrt(v * v + eps * eps) - eps) / gv, rel=1e-12, abs=1e-12)
        h = max(abs(v) * 1e-5, 1e-10)
        fd = (lugre.s_rate(v + h, p) - lugre.s_rate(v - h, p)) / (2 * h)
        assert lugre.s_rate_prime(v, p) == pytest.approx(fd, rel=1e-5, abs=1e-3)
        if v != 0.0 and (exponent >= 1.0 or abs(v) > 1e-6):
            fd_g = (lugre.g(v + h, p) - lugre.g(v - h, p)) / (2 * h)
            assert lugre.g_prime(v, p) == pytest.approx(fd_g, rel=1e-4, abs=1e-10)  # g' up to 5e-4 s
    assert lugre.s_rate(0.0, p) == 0.0
    assert lugre.abs_smooth(0.0) == 0.0 and lugre.abs_smooth_prime(0.0) == 0.0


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
