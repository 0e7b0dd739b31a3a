"""Benchmark: the lockstep closed loop's real-time factor and the per-cycle cost of its parts.

    python tools/bench_sim.py [--scenario step-10um] [--controller pid] [--seconds 6] [--repeat 3]

Prints, for one run: simulated seconds per wall second of the whole lockstep loop (plant, sensors,
controller, limits, supervisor, metrics, in-memory log), and the cost in microseconds of one plant
period, one sensor sample and one controller update measured alone. Ratios are within one run,
since these machines are shared and noisy. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import build, load_tree, resolve  # noqa: E402
from sim_backend.plant import PumpCylinderPlant  # noqa: E402
from sim_backend.sensors import SensorParams, Sensors  # noqa: E402


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="step-10um")
    ap.add_argument("--controller", default="pid", help="kind, with its tuned overlay")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = resolve(load_tree([], [f"loop.duration={args.seconds}", "loop.clock=lockstep",
                                 "log.enabled=false", "hardware.kind=sim"], args.scenario,
                            controller=args.controller))

    rtf = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        outcome = bringup.run_lockstep(cfg)
        wall = time.perf_counter() - t0
        rtf.append(outcome.summary["duration_s"] / wall)

    dt = cfg.loop.dt
    plant = PumpCylinderPlant(cfg.plant)
    state = plant.reset(cfg.run.x0)
    u = state.n
    plant_us = per_call_us(lambda: plant.step(u, dt), 5000)
    sensors = Sensors(build(SensorParams, dict(cfg.sensors), "sensors"))
    sensor_us = per_call_us(lambda: sensors.sample(plant.state), 20000)

    ctrl = bringup.make_controller(cfg)
    ref_src = bringup.make_reference(cfg)
    rec = outcome.records[len(outcome.records) // 2]
    cstate = ctrl.reset(rec.meas, rec.ref)
    ref = ref_src(rec.tick.t)
    ctrl_us = per_call_us(lambda: ctrl.update(cstate, rec.meas, ref, dt), 20000)

    budget = dt * 1e6
    loop_us = budget / statistics.median(rtf)
    print(f"scenario {args.scenario}, controller {args.controller}, preset {cfg.plant.preset}, "
          f"{args.seconds:g} s simulated x {args.repeat}, Python {sys.version.split()[0]}")
    print("| part | us per 1 ms cycle | share of the loop |")
    print("|---|---|---|")
    print(f"| whole lockstep loop | {loop_us:.1f} | 100 % |")
    print(f"| plant step (1 ms) | {plant_us:.1f} | {100 * plant_us / loop_us:.0f} % |")
    print(f"| sensor sample | {sensor_us:.2f} | {100 * sensor_us / loop_us:.0f} % |")
    print(f"| controller update | {ctrl_us:.2f} | {100 * ctrl_us / loop_us:.0f} % |")
    rest = loop_us - plant_us - sensor_us - ctrl_us
    print(f"| loop bookkeeping (limits, supervisor, records, metrics) | {rest:.1f} | "
          f"{100 * rest / loop_us:.0f} % |")
    print(f"real-time factor: median {statistics.median(rtf):.1f}x "
          f"(runs: {', '.join(f'{r:.1f}' for r in rtf)}); target >= 20x")


if __name__ == "__main__":
    main()
