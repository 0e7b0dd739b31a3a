"""The simulated plant: convergence of the fixed-step scheme, agreement with scipy's Radau on the
same ODE, static equilibrium, and physics checks (open-gap speed, valves, natural frequency)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agc_rt.model import CylinderParams, Disturbance, preset
from agc_rt.reference import SCurve
from sim_backend.plant import PlantState, PumpCylinderPlant

X0 = 0.08206
DT = 1e-3
LOADED = dict(Ks=1.5e9, F_L0=600e3, x_ref=X0, disturbance=Disturbance((6000.0, 2000.0), (2.5, 31.4)))
CASES = {
    "loaded": CylinderParams(**LOADED),
    # stiff friction: sigma0 = 1e9 N/m, Fc/sigma0 = 1e-6 m
    "stiff-friction": CylinderParams(**LOADED, sigma0=1e9, Fc=1e3, Fs=1.5e3),
    "open-gap": CylinderParams(),
    "preset-R": CylinderParams(**{**preset("R"), **LOADED}),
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
    params = dataclasses.replace(CASES[name], disturbance=Disturbance())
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
