"""The disturbance comparison (issue 15): every controller with and without each rejection feature
on the strip-entry, eccentricity and force-variation scenarios, nominal and experiment-like.

    python tools/disturbance_table.py --seeds 3 --markdown out/disturb/table.md   # ~4 min, 1 core
    python tools/disturbance_table.py --quick                                     # nominal, 1 seed

Each controller runs with its tuned overlay configs/controller/<kind>.yaml (tools/tune.py, the
same procedure for all; an overlay may carry the kind's own ``controller.rejection`` settings from
tools/tune.py --addon rejection --write). The rejection features (agc_rt.control.rejection):
``observer`` (load-force observer fed forward through the flow equation) and, on
the eccentricity scenario, ``harmonic`` (adaptive harmonic compensation at the stand's roll
orders). Seeds 1..N vary the sensor noise and the force variation's draw; cells give the mean
over seeds and the range. Beside the measured figures: the targets of the issue and, where a
target is out of reach, the physical limit computed from the plant (see ``limits``).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path
from typing import Any, Sequence

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from reproduce_paper import Job, Variant, run_matrix  # noqa: E402

from agc_rt.config import load  # noqa: E402

SCENARIOS = ("strip-entry", "eccentricity", "force-variation")
CONDITIONS = ("nominal", "experiment")
KINDS = (("PID + flow FF", "pid"), ("fuzzy IMC", "fuzzy_imc"), ("ARC-LuGre", "arc_lugre"))
OBSERVER = ("controller.rejection.observer=true",)
HARMONIC = ("controller.rejection.harmonic=true",)
#: ARC's own form: the roll orders as regressor terms (controller.harmonics, gamma_h default 1e7)
ARC_HARMONICS = ("controller.harmonics=[0.5625,1.125,1.0,2.0,3.0]",)
#: the eccentricity scenario without its eccentricity: the reference of the 1.3x target
NO_ECC = ("plant.disturbance.eccentricity.components=[]",)


def features(scenario: str, kind: str = "") -> list[tuple[str, tuple[str, ...]]]:
    out = [("none", ()), ("observer", OBSERVER)]
    if scenario == "eccentricity":
        out += [("harmonic", HARMONIC), ("observer + harmonic", OBSERVER + HARMONIC)]
        if kind.startswith("arc"):
            out += [("ARC regressor harmonics", ARC_HARMONICS)]
    return out


def jobs(scenarios: Sequence[str], conditions: Sequence[str], seeds: int) -> list[Job]:
    out = []
    for scenario in scenarios:
        for condition in conditions:
            for label, kind in KINDS:
                rows = features(scenario, kind)
                if scenario == "eccentricity":
                    rows = rows + [("no eccentricity", NO_ECC)]
                for feat, sets in rows:
                    for seed in range(1, seeds + 1):
                        out.append(Job(scenario, condition, Variant(f"{label}|{feat}", kind),
                                       (f"run.seed={seed}",
                                        f"plant.disturbance.variation.seed={seed}", *sets)))
    return out


def figures(summary: dict[str, Any]) -> dict[str, float | None]:
    """The numbers a row shows, from one run's summary."""
    out: dict[str, float | None] = {"max": summary.get("max_abs_error_um"),
                                    "rms": summary.get("rms_error_um")}
    for i, e in enumerate(summary.get("edges", [])):
        name = "entry" if i == 0 else "exit" if i == 1 else f"edge{i}"
        if e["peak_deviation_um"] is None:
            continue
        out[f"{name} peak"] = e["peak_deviation_um"]
        out[f"{name} recovery"] = e["recovery_s"] * 1e3 if e["recovery_s"] is not None else None
    orders = summary.get("orders_um")
    if orders:
        out["max order"] = max((v for v in orders.values() if v is not None), default=None)
    return out


def mean_range(values: list[float | None]) -> tuple[float | None, float | None, float | None]:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if len(vals) < len(values) or not vals:
        return None, None, None  # a seed that never recovered (or failed) makes the cell "-"
    return statistics.fmean(vals), min(vals), max(vals)


def collect(results: list[dict[str, Any]]) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """(scenario, condition, controller, feature) -> column -> (mean, lo, hi)."""
    groups: dict[tuple[str, str, str, str], list[dict[str, float | None]]] = {}
    errors: dict[tuple[str, str, str, str], str] = {}
    for r in results:
        job: Job = r["job"]
        ctrl, feat = job.variant.label.split("|")
        key = (job.scenario, job.condition, ctrl, feat)
        if r["summary"] is None or r["summary"].get("trips"):
            errors[key] = r.get("error") or f"trip: {r['summary']['trips'][0]['reason']}"
            continue
        groups.setdefault(key, []).append(figures(r["summary"]))
    out: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    for key, rows in groups.items():
        cols = rows[0].keys()
        out[key] = {c: mean_range([row.get(c) for row in rows]) for c in cols}
    for key, err in errors.items():
        out[key] = {"error": err}
    return out


def limits(condition: str) -> dict[str, float]:
    """Physical limits of the strip-entry scenario, from the plant's numbers.

    During the entry the rod chamber sits on its check valve at the accumulator pressure (the
    pump draws it down to 0.75 MPa), so the pump compresses chamber 1 alone: it follows a force
    rate of at most ``pump_rate`` = beta Dp A1/V1 n_max. Any controller, even one that knew the
    force in advance and ran the pump at the limit from the first instant, leaves the piston
    ``peak_um`` = max_t (F_s(t) - pump_rate t)/(K_h1 + Ks) behind (K_h1 = beta A1^2/V1: chamber 1 and
    the mill spring share the force the oil has not been pumped for), and needs at least
    ``recovery_ms`` = force/pump_rate to pump the whole compression volume. ``delay_um`` is the
    give during one sample-to-actuation period plus the motor lag at the peak rate, the bound
    for a controller whose pump could follow (an estimate).
    """
    cfg = load([ROOT / "configs" / "conditions" / f"{condition}.yaml"], ["hardware.kind=sim"],
               "strip-entry")
    p = cfg.plant
    strip = p.disturbance.strip
    x = cfg.run.x0
    v1, _ = p.volumes(x)
    k1 = p.beta_e * p.A1 ** 2 / v1 + p.Ks
    pump_rate = p.beta_e * p.Dp * p.A1 / v1 * cfg.limits.omega_max
    steps = [strip.t_entry + i * 1e-5 for i in range(int(3 * strip.rise / 1e-5))]
    peak = max(strip(t) - pump_rate * (t - strip.t_entry) for t in steps) / k1
    rate = strip.max_rate()
    return {"peak_um": peak * 1e6, "recovery_ms": strip.force / pump_rate * 1e3,
            "delay_um": rate * (cfg.loop.dt + p.tau_m) / (p.hydraulic_stiffness(x) + p.Ks) * 1e6,
            "pump_rate_MN_s": pump_rate / 1e6, "peak_rate_MN_s": rate / 1e6}


def fmt(cell: tuple[float | None, float | None, float | None] | None, seeds: int) -> str:
    if cell is None or cell[0] is None:
        return "-"
    m, lo, hi = cell
    if seeds > 1 and lo is not None and hi is not None and hi - lo > 0.005 * abs(m):
        return f"{m:.3g} ({lo:.3g}-{hi:.3g})"
    return f"{m:.3g}"


COLUMNS = {
    "strip-entry": ("entry peak", "entry recovery", "exit peak", "exit recovery", "max", "rms"),
    "eccentricity": ("max", "rms", "max order"),
    "force-variation": ("max", "rms"),
}
UNITS = {"entry peak": "um", "exit peak": "um", "entry recovery": "ms", "exit recovery": "ms",
         "max": "um", "rms": "um", "max order": "um"}


def markdown(table: dict[tuple[str, str, str, str], dict[str, Any]], seeds: int) -> str:
    lines = []
    for scenario in SCENARIOS:
        keys = [k for k in table if k[0] == scenario]
        if not keys:
            continue
        cols = COLUMNS[scenario]
        lines += [f"\n**{scenario}** (mean of seeds 1-{seeds}, range in brackets)\n",
                  "| condition | controller | rejection | "
                  + " | ".join(f"{c} [{UNITS[c]}]" for c in cols) + " |",
                  "|---|---|---|" + "---|" * len(cols)]
        for key in sorted(keys, key=lambda k: (CONDITIONS.index(k[1]), k[2], k[3])):
            row = table[key]
            cells = ([row["error"]] + [""] * (len(cols) - 1) if "error" in row
                     else [fmt(row.get(c), seeds) for c in cols])
            lines.append(f"| {key[1]} | {key[2]} | {key[3]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def targets(table: dict[tuple[str, str, str, str], dict[str, Any]]) -> str:
    """The issue's targets, checked on the measured table."""
    lines = ["\n**Targets** (best controller with its rejection on vs the best baseline with its "
             "own rejection on)\n"]

    def val(key: tuple[str, str, str, str], col: str) -> float | None:
        cell = table.get(key, {}).get(col)
        return None if cell is None or "error" in table.get(key, {}) else cell[0]

    for cond in CONDITIONS:
        lim = limits(cond) if any(k[1] == cond for k in table) else None
        if lim is None:
            continue
        for col in ("entry peak", "entry recovery"):
            with_rej = {c: val(("strip-entry", cond, c, "observer"), col) for c, _ in KINDS}
            arc = with_rej.pop("ARC-LuGre")
            base = {c: v for c, v in with_rej.items() if v is not None}
            if arc is None or not base:
                lines.append(f"- strip-entry {cond} {col}: ARC or every baseline did not recover")
                continue
            best = min(base, key=base.__getitem__)
            ok = arc <= 0.5 * base[best]
            lines.append(f"- strip-entry {cond} {col}: ARC + observer {arc:.3g} vs {best} + "
                         f"observer {base[best]:.3g}: ratio {arc / base[best]:.2f} (target <= 0.5:"
                         f" {'met' if ok else 'NOT met'})")
        lines.append(f"  physical limits (pump at its {lim['pump_rate_MN_s']:.3g} MN/s, chamber 2 "
                     f"on its check valve; the entry peaks at {lim['peak_rate_MN_s']:.3g} MN/s): "
                     f"entry peak >= {lim['peak_um']:.3g} um, recovery >= "
                     f"{lim['recovery_ms']:.3g} ms for any controller; a half of the baselines' "
                     f"peak is below that limit")
        for c, _ in KINDS:
            ecc = val(("eccentricity", cond, c, "observer + harmonic"), "max")
            ecc0 = val(("eccentricity", cond, c, "none"), "max")
            ref = val(("eccentricity", cond, c, "no eccentricity"), "max")
            if ecc is None or ref is None or ecc0 is None:
                continue
            lines.append(f"- eccentricity {cond} {c}: max {ecc:.3g} um with observer + harmonic, "
                         f"{ecc0:.3g} without, {ref:.3g} without eccentricity: ratio "
                         f"{ecc / ref:.2f} (target <= 1.3: {'met' if ecc <= 1.3 * ref else 'NOT met'})")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (the host is shared)")
    ap.add_argument("--quick", action="store_true", help="nominal only, one seed")
    ap.add_argument("--scenario", action="append", choices=SCENARIOS)
    ap.add_argument("--markdown", type=Path, help="also write the table here")
    args = ap.parse_args()
    conditions = ("nominal",) if args.quick else CONDITIONS
    seeds = 1 if args.quick else args.seeds
    results = run_matrix(jobs(args.scenario or SCENARIOS, conditions, seeds), workers=args.jobs)
    table = collect(results)
    text = markdown(table, seeds) + "\n" + targets(table) + "\n"
    print(text)
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(text)


if __name__ == "__main__":
    main()
