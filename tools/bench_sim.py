"""Benchmark: the lockstep closed loop's real-time factor and the per-cycle cost of its parts.

    python tools/bench_sim.py [--scenario step-10um] [--controller pid] [--seconds 6] [--repeat 3]
    python tools/bench_sim.py --arc [--scenario step-10um] [--seconds 4]   # ARC before vs after
    python tools/bench_sim.py --count {arc,arc-harmonics,pid} --bursts N   # under callgrind

Prints, for one run: simulated seconds per wall second of the whole lockstep loop (plant, sensors,
controller, limits, supervisor, metrics, in-memory log), and the cost in microseconds of one plant
period, one sensor sample and one controller update measured alone. Ratios are within one run,
since these machines are shared and noisy. Not part of the test suite.

``--arc`` compares the ARC update as it was (the frozen readable form,
tests/unit/control/arc_reference.py) with the current one, both on the inputs of one closed-loop ``arc_lugre`` run, interleaved, and
PID beside them: the update alone (the minimum over many 200-update bursts, which filters out the
other jobs on a shared host), then the replay of one lockstep log with each (real time factor, best
of the repetitions, every command checked bit for bit).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import build, load, load_tree, resolve  # noqa: E402
from sim_backend.plant import PumpCylinderPlant  # noqa: E402
from sim_backend.sensors import SensorParams, Sensors  # noqa: E402


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def burst_us(ctrl: Any, inputs: list[tuple[Any, Any, float]], bursts: int) -> float:
    """The fastest per-update cost over ``bursts`` runs through ``inputs`` (state carried)."""
    best = math.inf
    for _ in range(bursts):
        state = ctrl.reset(inputs[0][0], inputs[0][1])
        update = ctrl.update
        t0 = time.perf_counter()
        for meas, ref, dt in inputs:
            state = update(state, meas, ref, dt).state
        best = min(best, (time.perf_counter() - t0) / len(inputs))
    return best * 1e6


def arc_before_after(args: argparse.Namespace) -> None:
    from agc_rt import replay as replay_mod
    from tests.unit.control.arc_reference import reference_of
    from tests.unit.control.harmonics_reference import (addon_with_loop_forms,
                                                        arc_with_generated_real_forms,
                                                        arc_with_loop_forms)
    from tests.unit.control.rejection_reference import reference_of as rejection_reference_of

    def closed_loop(kind: str, extra: Sequence[str] = ()) -> tuple[Any, list[Any]]:
        cfg = load([], [f"controller.kind={kind}", f"loop.duration={args.seconds}",
                        "hardware.kind=sim", *extra], args.scenario)
        out = bringup.run_lockstep(cfg)
        mid = len(out.records) // 2  # 200 updates from the middle of the run, state carried
        rows = [(r.meas, r.ref, r.tick.dt) for r in out.records[mid - 100:mid + 100]]
        return bringup.make_controller(cfg), rows

    arc, arc_in = closed_loop("arc_lugre")
    pid, pid_in = closed_loop("pid")
    old = reference_of(arc)
    # ARC with the disturbance rejection on (observer + harmonic, agc_rt.control.rejection), on
    # the eccentricity scenario's inputs (roll speed measured)
    scenario, args.scenario = args.scenario, "eccentricity"
    rej, rej_in = closed_loop("arc_lugre", ("controller.rejection.observer=true",
                                            "controller.rejection.harmonic=true"))
    # ... the same wrapper with its update as it was (tests/unit/control/rejection_reference.py),
    # and ARC's own regressor form of the harmonics (controller.harmonics)
    rej_old = rejection_reference_of(rej)
    regr, regr_in = closed_loop("arc_lugre", ("controller.harmonics=[0.5625,1.125,1.0,2.0,3.0]",))
    # ... and both with the harmonic terms as loops over the orders, as they were before the
    # generated straight-line code (tests/unit/control/harmonics_reference.py); ARC's also as
    # the generated real-arithmetic code it ran before its complex form (two calls a cycle)
    rej_loops = addon_with_loop_forms(rej)
    regr_loops = arc_with_loop_forms(regr)
    regr_real = arc_with_generated_real_forms(regr)
    args.scenario = scenario
    forms = {"ARC before": (old, arc_in), "ARC after": (arc, arc_in), "PID": (pid, pid_in),
             "ARC after + rejection as it was (eccentricity)": (rej_old, rej_in),
             "ARC after + rejection, its fit as loops (eccentricity)": (rej_loops, rej_in),
             "ARC after + rejection (eccentricity)": (rej, rej_in),
             "ARC after + regressor harmonics as loops (eccentricity)": (regr_loops, regr_in),
             "ARC after + regressor harmonics, real arithmetic, two calls (eccentricity)": (
                 regr_real, regr_in),
             "ARC after + regressor harmonics (eccentricity)": (regr, regr_in)}
    us: dict[str, list[float]] = {name: [] for name in forms}
    for _ in range(args.bursts // 10):  # interleaved, so all of them see the same host
        for name, (ctrl, inputs) in forms.items():
            us[name].append(burst_us(ctrl, inputs, 10))
    before = min(us["ARC before"])
    table(f"ARC update on {args.scenario} closed-loop inputs, Python {sys.version.split()[0]}, "
          f"best of {args.bursts} bursts of 200 updates", ("update", "us", "vs ARC before"),
          [(name, f"{min(v):.2f}", f"{before / min(v):.2f}x faster") for name, v in us.items()])
    order_floor()

    with tempfile.TemporaryDirectory() as tmp:
        logs = {}
        for kind in ("arc_lugre", "pid"):
            logs[kind] = Path(tmp) / f"{kind}.mcap"
            cfg = load([], [f"controller.kind={kind}", f"loop.duration={args.seconds}",
                            "loop.clock=lockstep", "hardware.kind=sim", "log.writer=thread"],
                       args.scenario)
            bringup.run(cfg, log_path=logs[kind])
        real_make = bringup.make_controller
        # (wall, CPU) real-time factors: the CPU time leaves out what the other jobs took
        speeds: dict[str, list[tuple[float, float]]] = {"ARC before": [], "ARC after": [],
                                                         "PID": []}
        try:
            parts = {"ARC after": replay_parts(logs["arc_lugre"], args.repeat),
                     "PID": replay_parts(logs["pid"], args.repeat)}
            for _ in range(args.repeat):
                for name, log in (("ARC before", logs["arc_lugre"]),
                                  ("ARC after", logs["arc_lugre"]), ("PID", logs["pid"])):
                    bringup.make_controller = (  # type: ignore[assignment]
                        (lambda c: reference_of(real_make(c))) if name == "ARC before" else real_make)
                    c0 = time.process_time()
                    r = replay_mod.replay([log])
                    cpu = time.process_time() - c0
                    if not r.comparison.bit_exact:
                        raise SystemExit(f"{name}: the replay is not bit for bit")
                    speeds[name].append((r.speed, r.log_duration_s / cpu))
        finally:
            bringup.make_controller = real_make  # type: ignore[assignment]
    pid_wall, pid_cpu = (max(v[i] for v in speeds["PID"]) for i in (0, 1))
    names = list(parts)
    table(f"the replay's cost per cycle in us, each part alone (best of {args.repeat}); the loop, "
          f"supervisor, comparison and metrics are the rest of the whole replay's loop",
          ("part", *names), [(part, *(f"{parts[n][part]:.2f}" for n in names))
                             for part in parts[names[0]]])
    table(f"replay of a {args.seconds:g} s lockstep log of {args.scenario} (each bit for bit), best "
          f"of {args.repeat}; CPU: log seconds per CPU second of the whole replay() call",
          ("replay", "x real time (wall)", "vs PID", "x real time (CPU)", "vs PID"),
          [(name, f"{max(w for w, _ in v):.1f}", f"{max(w for w, _ in v) / pid_wall:.2f}",
            f"{max(c for _, c in v):.1f}", f"{max(c for _, c in v) / pid_cpu:.2f}")
           for name, v in speeds.items()])


COUNT_FORMS = {"arc": ("arc_lugre", "step-10um", ()), "pid": ("pid", "step-10um", ()),
               "arc-harmonics": ("arc_lugre", "eccentricity",
                                 ("controller.harmonics=[0.5625,1.125,1.0,2.0,3.0]",))}


def count_updates(form: str, bursts: int) -> None:
    """Run ``bursts`` bursts of 200 updates of one form (state carried) on its closed-loop inputs
    (a 1 s lockstep run), nothing else: the instructions an update takes, free of the host's
    load, are the difference of two runs under callgrind divided by the updates between them::

        valgrind --tool=callgrind --callgrind-out-file=/dev/null \\
            python tools/bench_sim.py --count arc --bursts 1     # and --bursts 21: / 4000
    """
    kind, scenario, extra = COUNT_FORMS[form]
    cfg = load([], [f"controller.kind={kind}", "loop.duration=1.0", "hardware.kind=sim", *extra],
               scenario)
    out = bringup.run_lockstep(cfg)
    mid = len(out.records) // 2
    inputs = [(r.meas, r.ref, r.tick.dt) for r in out.records[mid - 100:mid + 100]]
    ctrl = bringup.make_controller(cfg)
    update = ctrl.update
    for _ in range(bursts):
        state = ctrl.reset(inputs[0][0], inputs[0][1])
        for meas, ref, dt in inputs:
            state = update(state, meas, ref, dt).state


def order_floor() -> None:
    """[us] what one roll order of ARC's regressor terms costs in CPython: the generated terms
    (agc_rt.control.harmonics.arc_terms) for 1 to 5 orders whose phasors are products of the
    first (1, 2, ..., 5: one rect call whatever the count), and the least a per-order body can
    do (its phasor given: the product c e, its sum, the step c + g / e, the rate's r p and sum;
    no projection), both as the cost above one order, per added order."""
    from agc_rt.control import harmonics

    def bare(n: int) -> Any:
        body = [f"    p{k} = c{k} * e{k}\n    f = f + p{k}\n    n{k} = c{k} + g / e{k}\n"
                f"    q = q + {k + 1.0!r} * p{k}\n" for k in range(n)]
        src = (f"def bare(hc, es, g):\n    ({''.join(f'c{k}, ' for k in range(n))}) = hc\n"
               f"    ({''.join(f'e{k}, ' for k in range(n))}) = es\n    f = q = 0j\n"
               + "".join(body) + f"    return ({''.join(f'n{k}, ' for k in range(n))}), f, q\n")
        namespace: dict[str, Any] = {}
        exec(src, namespace)  # noqa: S102 - built here from literals
        return namespace["bare"]

    def best(fn: Any, args: tuple[Any, ...], n: int = 2000) -> float:
        out = math.inf
        for _ in range(30):
            t0 = time.perf_counter()
            for _ in range(n):
                fn(*args)
            out = min(out, (time.perf_counter() - t0) / n)
        return out * 1e6

    hc = tuple(complex(100.0 * k, -50.0 * k) for k in range(1, 6))
    es = tuple(complex(math.cos(0.3 * k), math.sin(0.3 * k)) for k in range(1, 6))
    full = {n: best(harmonics.arc_terms(tuple(float(k) for k in range(1, n + 1)), 1e7, 2e4, 0.1),
                    (1.0, hc[:n], 5.0, 1e-3, 1e-6)) for n in (1, 5)}
    lean = {n: best(bare(n), (hc[:n], es[:n], -0.01)) for n in (1, 5)}
    table("one roll order's cost in CPython (us per added order, best of 30 x 2000 calls)",
          ("form", "1 order (us)", "5 orders (us)", "per added order (us)"),
          [("generated terms (arc_terms), orders 1..n", f"{full[1]:.3f}", f"{full[5]:.3f}",
            f"{(full[5] - full[1]) / 4:.3f}"),
           ("least per-order body (phasor given, no projection)", f"{lean[1]:.3f}",
            f"{lean[5]:.3f}", f"{(lean[5] - lean[1]) / 4:.3f}")])


def replay_parts(log: Path, repeat: int) -> dict[str, float]:
    """[us per cycle] the replay of ``log`` in parts, each timed alone (best of ``repeat``)."""
    from agc_rt.datalog.logfile import CYCLE_TOPIC
    from agc_rt.datalog.reader import LogScan
    from agc_rt.replay import logged_events, open_payloads, replay, replay_config

    run, payloads, _ = open_payloads([log])
    data = list(payloads)
    n, codec = len(data), run.codec
    dicts = [codec.loads(d) for d in data]
    inputs = [codec.inputs_of(d) for d in dicts]
    ctrl = bringup.make_controller(replay_config(run.tree))

    def controller_alone() -> None:
        state = ctrl.reset(inputs[0][1], inputs[0][2])
        for tick, meas, ref in inputs:
            state = ctrl.update(state, meas, ref, tick.dt).state

    def best(fn: Any) -> float:
        out = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            out = min(out, time.perf_counter() - t0)
        return out / n * 1e6

    def each(fn: Any, items: list[Any]) -> Any:
        def run() -> None:
            for item in items:  # each result dropped at once, as in the replay
                fn(item)
        return run

    out = {"events (summary's chunk index)": best(lambda: logged_events([log])),
           "read the cycle messages": best(lambda: sum(1 for _ in LogScan(log).payloads(
               CYCLE_TOPIC))),
           "JSON decode": best(each(codec.loads, data)),
           "the loop's inputs (Tick, Measurement, Reference)": best(each(codec.inputs_of, dicts)),
           "controller update": best(controller_alone)}
    whole = min(replay([log]).elapsed_s for _ in range(repeat)) / n * 1e6
    loop = whole - sum(v for k, v in out.items() if not k.startswith("events"))
    out["loop, limits, supervisor, comparison, metrics (the rest)"] = loop
    out["whole replay loop"] = whole
    out["x real time"] = 1e3 / whole  # a 1 ms period
    return out


def table(title: str, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    print(f"\n{title}")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arc", action="store_true", help="ARC update and replay, before vs after")
    ap.add_argument("--bursts", type=int, default=300, help="with --arc: bursts per update form")
    ap.add_argument("--scenario", default="step-10um")
    ap.add_argument("--controller", default="pid", help="kind, with its tuned overlay")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--count", choices=sorted(COUNT_FORMS), help="only run --bursts bursts of one "
                    "form's 200 closed-loop updates, for an instruction count (see count_updates)")
    args = ap.parse_args()
    if args.count:
        count_updates(args.count, args.bursts)
        return
    if args.arc:
        arc_before_after(args)
        return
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
