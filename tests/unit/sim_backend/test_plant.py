"""The simulated plant: convergence of the fixed-step scheme, agreement with scipy's Radau on the
same ODE, static equilibrium, and physics checks (open-gap speed, valves, natural frequency)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agc_rt.cycle.reference import SCurve
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams, Disturbance, preset
from sim_backend.plant import PumpCylinderPlant

X0 = 0.08206
DT = 1e-3
LOADED = dict(Ks=1.5e9, F_L0=600e3, x_ref=X0, disturbance=Disturbance((6000.0, 2000.0), (2.5, 31.4)))
CASES = {
    "loaded": CylinderParams(**LOADED),
    # stiff friction: sigma0 = 1e9 N/m, Fc/sigma0 = 1e-6 m
    "stiff-friction": CylinderParams(**LOADED, sigma0=1e9, Fc=1e3, Fs=1.5e3),
    "open-gap": CylinderParams(),
    "preset-R": CylinderParams(**{**preset("R"), **LOADED}),
    # the optional model parts: 2 % pump flow ripple, second-order motor speed loop
    "ripple-motor2": CylinderParams(**LOADED, ripple=0.02, motor_order=2),
}
#: tolerances asserted below (sub-step halving and Radau agreement over 1 s)
TOL_X = 0.005e-6  # [m]
TOL_P = 500.0  # [Pa]


def _closed_loop(params: CylinderParams, substeps: int | None) -> np.ndarray:
    """1 s of a 10 um S-curve (0.1 s -> 0.6 s) under a proportional position loop with flow
    feed-forward on the true position (one-sample delay, ZOH): the trajectory the convergence
    test compares. Rows: PlantState per ms."""
    plant = PumpCylinderPlant(params, substeps=substeps)
    plant.reset(X0)
    ref = SCurve(x0=X0, dx=10e-6, t0=0.1, T_r=0.5)
    kq = params.A1 / params.Dp
    u = plant.holding_speed
    rows = []
    for k in range(1000):
        state = plant.step(u, DT)
        r = ref(plant.t)
        u = plant.holding_speed + kq * (r.v + 40.0 * (r.x - state.x))
        rows.append(state)
    return np.array(rows)


@pytest.mark.parametrize("name", CASES)
def test_halving_the_substep_changes_the_trajectory_by_less_than_tolerance(name: str) -> None:
    params = CASES[name]
    n = PumpCylinderPlant(params).substeps_for(DT)
    coarse = _closed_loop(params, n)
    fine = _closed_loop(params, 2 * n)
    assert abs(coarse[-1, 0] - X0 - 10e-6) < 1e-6  # the move happened (sanity)
    assert np.abs(coarse[:, 0] - fine[:, 0]).max() < TOL_X
    assert np.abs(coarse[:, 3:5] - fine[:, 3:5]).max() < TOL_P


SEGMENTS = [(0.0, 0.1, 0.0), (0.1, 0.2, 2.4), (0.2, 0.5, 0.0), (0.5, 0.6, -2.4), (0.6, 1.0, 0.0)]


@pytest.mark.parametrize("name", CASES)
def test_agrees_with_radau_on_the_same_ode(name: str) -> None:
    """Open-loop pattern holding + 2.4 rad/s pulses (u piecewise constant, so scipy integrates each
    segment exactly as the ZOH plant sees it)."""
    params = CASES[name]
    plant = PumpCylinderPlant(params)
    y = np.array(plant.reset(X0), dtype=float)
    n0 = plant.holding_speed
    ours = []
    for k in range(1000):
        du = next(d for a, b, d in SEGMENTS if a <= k * DT < b - 1e-12)
        ours.append(plant.step(n0 + du, DT))
    ours_a = np.array(ours)
    atol = [1e-12, 1e-10, 1e-13, 1e-2, 1e-2, 1e-8, 1.0, 1e-8]
    theirs = []
    for a, b, du in SEGMENTS:
        sol = solve_ivp(lambda t, s, u=n0 + du: plant.derivatives(t, s, u), (a, b), y,
                        method="Radau", rtol=1e-8, atol=atol, dense_output=True)
        assert sol.success
        ks = np.arange(round(a / DT) + 1, round(b / DT) + 1) * DT
        theirs.append(sol.sol(ks).T)
        y = sol.y[:, -1]
    theirs_a = np.vstack(theirs)
    assert np.abs(ours_a[:, 0] - theirs_a[:, 0]).max() < TOL_X
    assert np.abs(ours_a[:, 3:5] - theirs_a[:, 3:5]).max() < TOL_P
    assert np.abs(ours_a[:, 5] - theirs_a[:, 5]).max() < 1e-6  # motor speed: closed form


@pytest.mark.parametrize("name", CASES)
def test_reset_is_a_static_equilibrium(name: str) -> None:
    params = dataclasses.replace(CASES[name], disturbance=Disturbance(), ripple=0.0)
    plant = PumpCylinderPlant(params)
    s0 = plant.reset(X0)
    assert s0.v == 0.0 and s0.z == 0.0
    force = params.A1 * s0.p1 - params.A2 * s0.p2
    assert abs(force - params.load_force(X0)) < 1e-6 * params.F_L0
    assert min(s0.p1, s0.p2) == pytest.approx(params.p_acc, rel=1e-3)
    for _ in range(1000):
        s = plant.step(plant.holding_speed, DT)
    assert abs(s.x - X0) < 0.01e-6
    assert abs(s.p1 - s0.p1) < 100.0 and abs(s.p2 - s0.p2) < 100.0


# ---- physics checks ---------------------------------------------------------------------------
def test_open_gap_speed_is_pump_flow_over_area() -> None:
    params = CylinderParams()  # open gap: 20 kN balance load, no mill spring
    plant = PumpCylinderPlant(params)
    plant.reset(0.05)
    n_cmd = 60.0
    run = np.array([plant.step(n_cmd, DT) for _ in range(600)])
    late = run[300:]  # the lightly damped hydraulic ringing has mostly decayed; average over it
    v_mean = (late[-1, 0] - late[0, 0]) / ((len(late) - 1) * DT)
    dp_mean = float((late[:, 3] - late[:, 4]).mean())
    v_ideal = params.Dp * n_cmd / params.A1
    leak = params.C_t * dp_mean / params.A1  # what cross-port leakage takes away
    assert late[-1, 5] == pytest.approx(n_cmd, rel=1e-12)
    assert 0.0 < v_ideal - v_mean <= 1.01 * leak
    assert v_mean == pytest.approx(v_ideal - leak, rel=1e-3)
    # sliding: the mean pressure force carries the load and the sliding friction
    f_slide = params.Fc + (params.Fs - params.Fc) * math.exp(-(v_mean / params.vs) ** 2) + params.sigma2 * v_mean
    force = float((params.A1 * late[:, 3] - params.A2 * late[:, 4]).mean())
    assert force == pytest.approx(params.F_L0 + f_slide, rel=2e-3)


def _pressure_run(params: CylinderParams, extra_speed: float, steps: int) -> np.ndarray:
    plant = PumpCylinderPlant(params)
    plant.reset(X0)
    return np.array([plant.step(plant.holding_speed + extra_speed, DT) for _ in range(steps)])


def test_check_valve_feeds_the_sucked_chamber() -> None:
    # loaded mill: the pump pushes oil into chamber 1 against Ks faster than the piston can move,
    # chamber 2 (the larger V1/V2 ratio) is sucked below the accumulator pressure
    params = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=X0)
    run = _pressure_run(params, 100.0, 100)
    pc = params.p_acc - params.dp_crack
    q_max = params.Dp * np.abs(run[:, 5]).max() + params.A2 * np.abs(run[:, 1]).max()
    assert run[:, 4].min() < pc  # the valve opened
    assert run[:, 4].min() >= pc - q_max / params.K_cv  # and supplied at most the flow drawn
    assert run[:, 4].min() > 0.5e6
    blocked = _pressure_run(dataclasses.replace(params, K_cv=0.0), 100.0, 100)
    assert blocked[:, 4].min() == params.p_floor  # without it the chamber cavitates to the floor


def test_relief_valve_caps_the_pressure() -> None:
    params = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=X0)
    run = _pressure_run(params, 300.0, 400)
    q_max = params.Dp * params.n_max
    assert run[:, 3].max() >= params.p_relief
    assert run[:, 3].max() <= params.p_relief + q_max / params.K_rv
    unrelieved = _pressure_run(dataclasses.replace(params, K_rv=0.0), 300.0, 400)
    assert unrelieved[:, 3].max() > params.p_relief + 5e6


#: no friction and no leakage, so the free oscillation is the hydraulic-mechanical mode alone
FRICTIONLESS = dict(Fc=1e-3, Fs=1e-3, sigma0=1.0, sigma1=0.0, sigma2=0.0, C_ip=0.0, C_ic=0.0)


@pytest.mark.parametrize(
    ("kwargs", "x0", "rel"),
    [({}, X0, 0.01), ({}, 0.05, 0.01), (dict(Ks=1.5e9, F_L0=600e3, x_ref=X0), X0, 0.01),
     # preset R: the rod line to the accumulator (K_line) stiffens the mode slightly
     ({**preset("R")}, X0, 0.03), ({**preset("R"), "Ks": 1.5e9, "F_L0": 600e3, "x_ref": X0}, X0, 0.03)],
)
def test_small_free_oscillation_has_the_hydraulic_natural_frequency(kwargs, x0, rel) -> None:
    params = CylinderParams(**{**FRICTIONLESS, "x_ref": x0, **kwargs})
    plant = PumpCylinderPlant(params, substeps=1)
    plant.reset(x0)
    n0, dt = plant.holding_speed, 1e-4
    p1, xs = [], []
    for k in range(4000):  # a 2 ms speed pulse, then watch 370 ms of ringing
        s = plant.step(n0 + 50.0 if k < 20 else n0, dt)
        p1.append(s.p1)
        xs.append(s.x)
    sig = np.array(p1[300:]) - np.mean(p1[300:])
    k = np.nonzero((sig[:-1] < 0) & (sig[1:] >= 0))[0]
    crossings = (k + sig[k] / (sig[k] - sig[k + 1])) * dt
    omega = 2 * math.pi / np.diff(crossings).mean()
    assert np.ptp(xs) < 10e-6  # small oscillation
    assert omega == pytest.approx(params.natural_frequency(float(np.mean(xs))), rel=rel)


def test_motor_speed_follows_the_rate_limited_first_order_lag() -> None:
    params = CylinderParams()
    plant = PumpCylinderPlant(params)
    plant.reset(X0)
    n0 = plant.holding_speed
    u = 250.0
    # closed form: ramp at a_max until |u - n| = a_max tau, then exp(-t/tau)
    t1 = (u - n0 - params.a_max * params.tau_m) / params.a_max
    for k in range(1, 40):
        n = plant.step(u, DT).n
        t = k * DT
        if t <= t1:
            expected = n0 + params.a_max * t
        else:
            expected = u - params.a_max * params.tau_m * math.exp(-(t - t1) / params.tau_m)
        assert n == pytest.approx(expected, rel=1e-12)
    assert plant.step(1e4, DT).n <= params.n_max  # speed limit


def test_second_order_motor_step_response() -> None:
    params = CylinderParams(motor_order=2)
    plant = PumpCylinderPlant(params, substeps=1)
    plant.reset(X0)
    n0, step = plant.holding_speed, 10.0  # small: the acceleration limit stays inactive
    run = np.array([plant.step(n0 + step, 1e-4) for _ in range(400)])
    wn, zeta = params.motor_wn, params.motor_zeta
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(1, 401) * 1e-4
    closed = n0 + step * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    assert np.abs(run[:, 5] - closed).max() < 1e-9 * step
    assert run[:, 5].max() - n0 == pytest.approx(step * (1 + math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))),
                                                 rel=1e-3)
    # a large step is acceleration limited
    plant.reset(X0)
    accel = np.diff([plant.step(300.0, 1e-4).n for _ in range(200)]) / 1e-4
    assert accel.max() <= params.a_max * (1 + 1e-9) and accel.max() > 0.99 * params.a_max


def test_stroke_end_stops_hold_the_piston_inside_the_stroke() -> None:
    params = CylinderParams()
    plant = PumpCylinderPlant(params)
    plant.reset(0.099)
    for _ in range(500):
        s = plant.step(300.0, DT)
        assert 0.0 <= s.x <= params.L
    assert s.x == params.L and s.v == 0.0 and math.isfinite(s.p1)


def test_bad_arguments_are_clear_errors() -> None:
    plant = PumpCylinderPlant(CylinderParams())
    with pytest.raises(ConfigError, match=r"^run\.x0: must lie"):
        plant.reset(0.2)
    loaded = PumpCylinderPlant(CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=X0))
    with pytest.raises(ConfigError, match=r"^run\.x0: no static equilibrium"):
        loaded.reset(X0 + 0.01)  # 15 MN more than the preload: beyond the relief pressure
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.0, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        plant.step(float("nan"), DT)
    with pytest.raises(ValueError, match="plant.substeps"):
        PumpCylinderPlant(CylinderParams(), substeps=0)
