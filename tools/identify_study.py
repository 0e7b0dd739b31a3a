"""Identification on randomized true plants: errors and intervals over many draws.

    python tools/identify_study.py --draws 20                  # both presets, in-process mill
    python tools/identify_study.py --draws 3 --presets S --can # over CAN through SimulatedMill
    python tools/identify_study.py --draws 20 --json out/identify/study.json --keep out/identify
    python tools/identify_study.py --draws 20 --keep out/identify --refit   # the kept logs again
    python tools/identify_study.py --draws 10 --keep out/identify --refit --loaded  # + loading
    python tools/identify_study.py --draws 10 --restricted --keep out/identify-restricted

Each draw: a plant with every identified number 0.5x-2x its default (sim_backend.randomize,
seeded), nominal sensors, the default agc-identify sequence through the daemon in lockstep, the
fit. Prints one line per draw (relative error, 95 % interval, ! = not trusted) and per
parameter the worst error among the draws where it was trusted, how often it was trusted, the
mill time and stroke of the sequence and the wall time of the fit. Not part of the tests; the
tests' bounds (tests/identify/test_commissioning.py) come from its output.

``--restricted``: the friction of each draw where the Cramer-Rao bound of the sweep lets the
issue's targets be met (sim_backend.randomize.restricted_plant: v_top/vs 5-8, sigma2 v_top
0.5-1x the force noise of one sample; tools/identify_bound.py --condition); the rest as above.
Each line then also gives the bound (1-sigma, %) of Fc, vs, sigma2 at the draw's truth.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt.config import load_tree  # noqa: E402
from agc_rt.identify import overlay, solve  # noqa: E402
from agc_rt.identify.sequence import SEQUENCE, Window, run_sequence  # noqa: E402
from agc_rt.identify.program import IdentifyProgram  # noqa: E402
from agc_rt.model import CylinderParams  # noqa: E402
from sim_backend.randomize import (plant_overrides, random_load, random_plant,  # noqa: E402
                                   restricted_plant)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from identify_bound import bounds, force_noise, steady_samples, top_speed  # noqa: E402

PARAMS = ("tau_m", "Fc", "Fs", "vs", "sigma2", "beta_e", "C_t", "m", "sigma0", "sigma1", "Ks",
          "F_L0")
#: reported, not written to the overlay (fit.StribeckFit.at_top); "trusted" here: a 95 %
#: half-width under COMBO_TRUST
COMBOS = ("F_ss(v_top)", "Fc+sigma2*v_top")
COMBO_TRUST = 0.05
SENSORS = ["sensors.position_quantum=1.0e-7", "sensors.position_noise=5.0e-8",
           "sensors.pressure_noise=1.0e4"]
#: [m/s] top speed per preset: preset R retracts on its load alone (the cap side cannot be
#: pumped below the accumulator's check valve), so it cannot reverse at the pump's top speed
V_MAX = {"S": 0.012, "R": 0.006}


def truth_of(seed: int, preset: str, restricted: bool = False) -> CylinderParams:
    """The true plant of a draw: in the issue's box, or restricted to the identifiable region."""
    if not restricted:
        return random_plant(seed, preset)
    base = random_plant(seed, preset)
    return restricted_plant(seed, preset, top_speed(base), force_noise(base))


def crb(truth: CylinderParams, v_max: float) -> dict[str, float]:
    """The 1-sigma relative Cramer-Rao bounds of the default sweep at this truth."""
    v_top = min(v_max, top_speed(truth))
    levels = steady_samples(IdentifyProgram(x0=0.08, experiment="sweep", v_max=v_top,
                                            traverse=17.5e-3), 1000.0)
    return bounds(levels, force_noise(truth), truth.Fc, truth.Fs - truth.Fc, truth.vs,
                  truth.sigma2, truth.stribeck_exp, v_top)


def draw_sets(seed: int, preset: str, can: bool, p: CylinderParams) -> tuple[list[str], list[str]]:
    files = ["configs/site/simulated-can.yaml"] if can else []
    sets = ["loop.clock=lockstep", "run.x0=0.08", f"run.seed={seed}", f"plant.preset={preset}",
            *SENSORS, "hardware.kind=cia402" if can else "hardware.kind=sim"]
    if can:
        sets.append(f"hardware.bus.channel=study-{preset}{seed}")
    if preset == "R":
        sets.append("plant.A2=0.0424")
    return files, sets + [f"plant.{k}={v!r}" for k, v in plant_overrides(p).items()]


def one(seed: int, preset: str, can: bool, out: Path, refit: bool = False,
        loaded: bool = False, restricted: bool = False) -> dict:
    """One draw; with ``refit`` the logs kept in ``out`` by an earlier run are fitted again;
    with ``loaded`` a loading test on the loaded gap (sim_backend.randomize.random_load) too;
    with ``restricted`` the friction drawn where the issue's targets are reachable."""
    truth = truth_of(seed, preset, restricted)
    files, sets = draw_sets(seed, preset, can, truth)
    t0 = time.perf_counter()
    if refit:
        paths = [out / f"{name}.mcap" for name in SEQUENCE]
    else:
        paths = [r.log for r in run_sequence(load_tree(files, sets),
                                             Window(0.065, 0.098, V_MAX[preset]), out)]
    load = random_load(seed, preset)
    if loaded:  # the loading test on the same cylinder with the gap closed (its own run)
        log = out / "loaded" / "loading.mcap"
        if not (refit and log.exists()):
            loaded_sets = [*sets, "run.x0=0.08206", "plant.x_ref=0.08206",
                           *(f"plant.{k}={v!r}" for k, v in load.items())]
            run_sequence(load_tree(files, loaded_sets), Window(0.080, 0.090, V_MAX[preset]),
                         log.parent, experiments=("loading",))
        paths.append(log)
    t1 = time.perf_counter()
    logs = solve.load_logs(paths)
    ident = solve.identify(logs)
    t2 = time.perf_counter()
    text, _ = overlay.render(ident)
    (out / "overlay.yaml").write_text(text)
    row = {"seed": seed, "preset": preset, "mill_s": sum(float(lg.t[-1] - lg.t[0]) + lg.dt
                                                         for lg in logs),
           "stroke_mm": 1e3 * (max(float(lg.x.max()) for lg in logs)
                               - min(float(lg.x.min()) for lg in logs)),
           "run_wall_s": t1 - t0, "fit_wall_s": t2 - t1, "params": {},
           "v_top/vs": min(V_MAX[preset], top_speed(truth)) / truth.vs,
           "crb": crb(truth, V_MAX[preset])}
    combos = {}
    if ident.stribeck is not None:  # the well-conditioned combinations at the top speed
        sf = ident.stribeck
        v = sf.v_top
        e = math.exp(-(v / truth.vs) ** truth.stribeck_exp)
        top, line = sf.at_top()
        combos = {"F_ss(v_top)": (top, truth.Fc + (truth.Fs - truth.Fc) * e + truth.sigma2 * v),
                  "Fc+sigma2*v_top": (line, truth.Fc + truth.sigma2 * v)}
    for name in PARAMS + COMBOS:
        if name in COMBOS:
            e, true = combos.get(name, (None, math.nan))
        else:
            e = ident.estimates.get(name)
            true = truth.C_t if name == "C_t" else load[name] if name in load \
                else getattr(truth, name)
        if e is None:
            row["params"][name] = None
            continue
        row["params"][name] = {"err": float(e.value / true - 1.0), "ci": float(e.rel_ci),
                               "trusted": bool(ident.trusted(name) if name in PARAMS
                                               else e.rel_ci < COMBO_TRUST),
                               "true": float(true),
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
    ap.add_argument("--loaded", action="store_true",
                    help="also a loading test on the loaded gap (Ks, preload, leakage at loads)")
    ap.add_argument("--restricted", action="store_true",
                    help="friction drawn where the targets are reachable (see above)")
    ap.add_argument("--refit", action="store_true",
                    help="fit the logs an earlier run kept in --keep again (no mill time)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        for preset in args.presets.split(","):
            for seed in range(args.first, args.first + args.draws):
                row = one(seed, preset, args.can, base / f"{preset}{seed}", args.refit,
                          args.loaded, args.restricted)
                rows.append(row)
                cells = []
                for name in PARAMS + COMBOS:
                    p = row["params"][name]
                    cells.append(f"{name}=NA" if p is None else
                                 f"{name} {100 * p['err']:+.1f}%({100 * p['ci']:.0f}"
                                 f"{'' if p['trusted'] else '!'})")
                b = row["crb"]
                print(f"{preset}{seed:<3} mill {row['mill_s']:.1f} s stroke "
                      f"{row['stroke_mm']:.2f} mm fit {row['fit_wall_s']:.1f} s v_top/vs "
                      f"{row['v_top/vs']:.2f} bound Fc {100 * b['Fc']:.1f} vs "
                      f"{100 * b['vs']:.1f} sigma2 {100 * b['sigma2']:.1f} | "
                      + " ".join(cells), flush=True)
    print("\n| parameter | preset | trusted | worst error where trusted | worst error overall |")
    print("|---|---|---|---|---|")
    for name in PARAMS + COMBOS:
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
