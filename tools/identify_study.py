"""Identification on randomized true plants: errors and intervals over many draws.

    python tools/identify_study.py --draws 20                  # both presets, in-process mill
    python tools/identify_study.py --draws 3 --presets S --can # over CAN through SimulatedMill
    python tools/identify_study.py --draws 20 --json out/identify/study.json --keep out/identify

Each draw: a plant with every identified number 0.5x-2x its default (sim_backend.randomize,
seeded), nominal sensors, the default agc-identify sequence through the daemon in lockstep, the
fit. Prints one line per draw (relative error, 95 % interval, ! = not trusted) and per
parameter the worst error among the draws where it was trusted, how often it was trusted, the
mill time and stroke of the sequence and the wall time of the fit. Not part of the tests; the
tests' bounds (tests/identify/test_commissioning.py) come from its output.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt.config import load_tree  # noqa: E402
from agc_rt.identify import overlay, solve  # noqa: E402
from agc_rt.identify.sequence import Window, run_sequence  # noqa: E402
from sim_backend.randomize import plant_overrides, random_plant  # noqa: E402

PARAMS = ("tau_m", "Fc", "Fs", "vs", "sigma2", "beta_e", "C_t", "m", "sigma0", "sigma1")
SENSORS = ["sensors.position_quantum=1.0e-7", "sensors.position_noise=5.0e-8",
           "sensors.pressure_noise=1.0e4"]
#: [m/s] top speed per preset: preset R retracts on its load alone (the cap side cannot be
#: pumped below the accumulator's check valve), so it cannot reverse at the pump's top speed
V_MAX = {"S": 0.012, "R": 0.006}


def draw_sets(seed: int, preset: str, can: bool) -> tuple[list[str], list[str]]:
    p = random_plant(seed, preset)
    files = ["configs/site/simulated-can.yaml"] if can else []
    sets = ["loop.clock=lockstep", "run.x0=0.08", f"run.seed={seed}", f"plant.preset={preset}",
            *SENSORS, "hardware.kind=cia402" if can else "hardware.kind=sim"]
    if can:
        sets.append(f"hardware.bus.channel=study-{preset}{seed}")
    if preset == "R":
        sets.append("plant.A2=0.0424")
    return files, sets + [f"plant.{k}={v!r}" for k, v in plant_overrides(p).items()]


def one(seed: int, preset: str, can: bool, out: Path) -> dict:
    truth = random_plant(seed, preset)
    files, sets = draw_sets(seed, preset, can)
    t0 = time.perf_counter()
    results = run_sequence(load_tree(files, sets), Window(0.065, 0.098, V_MAX[preset]), out)
    t1 = time.perf_counter()
    ident = solve.identify(solve.load_logs([r.log for r in results]))
    t2 = time.perf_counter()
    text, _ = overlay.render(ident)
    (out / "overlay.yaml").write_text(text)
    row = {"seed": seed, "preset": preset, "mill_s": sum(r.mill_s for r in results),
           "stroke_mm": 1e3 * (max(r.stroke[1] for r in results)
                               - min(r.stroke[0] for r in results)),
           "run_wall_s": t1 - t0, "fit_wall_s": t2 - t1, "params": {}}
    for name in PARAMS:
        e = ident.estimates.get(name)
        true = truth.C_t if name == "C_t" else getattr(truth, name)
        if e is None:
            row["params"][name] = None
            continue
        row["params"][name] = {"err": float(e.value / true - 1.0), "ci": float(e.rel_ci),
                               "trusted": bool(ident.trusted(name)), "true": float(true),
                               "value": float(e.value)}
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--presets", default="S,R")
    ap.add_argument("--first", type=int, default=1, help="first seed")
    ap.add_argument("--can", action="store_true", help="over CAN (SimulatedMill, virtual bus)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--keep", type=Path, default=None, help="keep logs and overlays here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        for preset in args.presets.split(","):
            for seed in range(args.first, args.first + args.draws):
                row = one(seed, preset, args.can, base / f"{preset}{seed}")
                rows.append(row)
                cells = []
                for name in PARAMS:
                    p = row["params"][name]
                    cells.append(f"{name}=NA" if p is None else
                                 f"{name} {100 * p['err']:+.1f}%({100 * p['ci']:.0f}"
                                 f"{'' if p['trusted'] else '!'})")
                print(f"{preset}{seed:<3} mill {row['mill_s']:.1f} s stroke "
                      f"{row['stroke_mm']:.2f} mm fit {row['fit_wall_s']:.1f} s | "
                      + " ".join(cells), flush=True)
    print("\n| parameter | preset | trusted | worst error where trusted | worst error overall |")
    print("|---|---|---|---|---|")
    for name in PARAMS:
        for preset in args.presets.split(","):
            ps = [r["params"][name] for r in rows if r["preset"] == preset and r["params"][name]]
            tr = [abs(p["err"]) for p in ps if p["trusted"]]
            worst_t = f"{100 * max(tr):.1f} %" if tr else "-"
            worst = f"{100 * max(abs(p['err']) for p in ps):.1f} %" if ps else "-"
            print(f"| {name} | {preset} | {len(tr)}/{len(ps)} | {worst_t} | {worst} |")
    mill = [r["mill_s"] for r in rows]
    print(f"\nmill time per sequence {min(mill):.1f}-{max(mill):.1f} s; stroke "
          f"{min(r['stroke_mm'] for r in rows):.2f}-{max(r['stroke_mm'] for r in rows):.2f} mm; "
          f"fit wall {min(r['fit_wall_s'] for r in rows):.1f}-"
          f"{max(r['fit_wall_s'] for r in rows):.1f} s; sequence wall (lockstep) "
          f"{min(r['run_wall_s'] for r in rows):.1f}-{max(r['run_wall_s'] for r in rows):.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
