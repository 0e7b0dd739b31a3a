"""Cost and accuracy of the plant integrator against alternatives, in one run.

Prints, per scheme: microseconds per 1 ms plant step (best of several repeats, plain CPython),
the ratio to our default scheme, and the largest deviation from scipy's Radau (rtol 1e-9) over a
1 s open-loop pattern on the loaded mill (holding speed + 2.4 rad/s pulses, disturbance on).
Also the sensor sample cost. Usage: ``python tools/bench_plant.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from agc_rt.model import CylinderParams, Disturbance
from sim_backend.plant import PlantState, PumpCylinderPlant
from sim_backend.sensors import Sensors

X0 = 0.08206
DT = 1e-3
STEPS = 1000
PULSES = [(0.0, 0.1, 0.0), (0.1, 0.2, 2.4), (0.2, 0.5, 0.0), (0.5, 0.6, -2.4), (0.6, 1.0, 0.0)]
LOADED = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=X0,
                        disturbance=Disturbance((6000.0, 2000.0), (2.5, 31.4)))
STIFF = dataclasses.replace(LOADED, sigma0=1e9, Fc=1e3, Fs=1.5e3)


def _command(k: int, n0: float) -> float:
    t = k * DT
    return n0 + next(d for a, b, d in PULSES if a <= t < b - 1e-12)


class Rk4Plant:
    """Classic fixed-step RK4 on ``PumpCylinderPlant.derivatives`` (the reference notes' prototype
    scheme: 20 sub-steps of 50 us per 1 ms), pressures clipped at the floor after each step."""

    def __init__(self, params: CylinderParams, substeps: int = 20) -> None:
        self.model = PumpCylinderPlant(params)
        self.substeps = substeps
        self.t = 0.0
        self.y: list[float] = []

    def reset(self, x0: float) -> PlantState:
        self.y = list(self.model.reset(x0))
        self.t = 0.0
        return PlantState(*self.y)

    def step(self, u: float, dt: float) -> PlantState:
        f = self.model.derivatives
        h = dt / self.substeps
        y, t = self.y, self.t
        for _ in range(self.substeps):
            k1 = f(t, y, u)
            k2 = f(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(y, k1)], u)
            k3 = f(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(y, k2)], u)
            k4 = f(t + h, [a + h * b for a, b in zip(y, k3)], u)
            y = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
            y[3] = max(y[3], self.model.params.p_floor)
            y[4] = max(y[4], self.model.params.p_floor)
            t += h
        self.y, self.t = y, t
        return PlantState(*y)

    @property
    def holding_speed(self) -> float:
        return self.model.holding_speed


def _trajectory(plant) -> tuple[np.ndarray, float]:
    plant.reset(X0)
    n0 = plant.holding_speed
    rows = [plant.step(_command(k, n0), DT) for k in range(STEPS)]
    return np.array(rows, dtype=float), n0


def _cost_us(plant, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        plant.reset(X0)
        n0 = plant.holding_speed
        cmds = [_command(k, n0) for k in range(STEPS)]
        step = plant.step
        t0 = time.perf_counter()
        for u in cmds:
            step(u, DT)
        best = min(best, (time.perf_counter() - t0) / STEPS * 1e6)
    return best


def _radau(params: CylinderParams) -> np.ndarray:
    plant = PumpCylinderPlant(params)
    y = np.array(plant.reset(X0), dtype=float)
    n0 = plant.holding_speed
    atol = [1e-13, 1e-11, 1e-14, 1e-3, 1e-3, 1e-9, 1.0, 1e-9]
    out = []
    for a, b, du in PULSES:
        sol = solve_ivp(lambda t, s, u=n0 + du: plant.derivatives(t, s, u), (a, b), y,
                        method="Radau", rtol=1e-9, atol=atol, dense_output=True)
        out.append(sol.sol(np.arange(round(a / DT) + 1, round(b / DT) + 1) * DT).T)
        y = sol.y[:, -1]
    return np.vstack(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    for label, params in (("loaded mill, default friction", LOADED),
                          ("loaded mill, stiff friction (sigma0 1e9, Fc/sigma0 1e-6 m)", STIFF)):
        auto = PumpCylinderPlant(params).substeps_for(DT)
        schemes: list[tuple[str, Callable[[], object]]] = [
            (f"kick-drift-kick, auto ({auto} sub-steps)", lambda: PumpCylinderPlant(params)),
            ("kick-drift-kick, 2 sub-steps", lambda: PumpCylinderPlant(params, substeps=2)),
            ("kick-drift-kick, 4 sub-steps", lambda: PumpCylinderPlant(params, substeps=4)),
            (f"kick-drift-kick, {2 * auto} sub-steps", lambda: PumpCylinderPlant(params, substeps=2 * auto)),
            ("RK4 on derivatives(), 20 sub-steps (50 us)", lambda: Rk4Plant(params, 20)),
            ("RK4 on derivatives(), 5 sub-steps (200 us)", lambda: Rk4Plant(params, 5)),
        ]
        ref = _radau(params)
        print(f"\n{label}: 1 ms plant step, best of {args.repeats}")
        print(f"{'scheme':48s} {'us/step':>8s} {'ratio':>6s} {'max|dx| um':>11s} {'max|dp| Pa':>11s}")
        base = None
        for name, make in schemes:
            cost = _cost_us(make(), args.repeats)
            base = base or cost
            traj, _ = _trajectory(make())
            with np.errstate(all="ignore"):
                dx = np.abs(traj[:, 0] - ref[:, 0]).max() * 1e6
                dp = np.abs(traj[:, 3:5] - ref[:, 3:5]).max()
            print(f"{name:48s} {cost:8.2f} {cost / base:6.2f} {dx:11.2e} {dp:11.2e}")

    sensors = Sensors()
    state = PumpCylinderPlant(LOADED).reset(X0)
    best = math.inf
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for _ in range(20000):
            sensors.sample(state)
        best = min(best, (time.perf_counter() - t0) / 20000 * 1e6)
    print(f"\nsensors.sample: {best:.2f} us per sample")


if __name__ == "__main__":
    main()
