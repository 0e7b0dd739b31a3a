"""Tune a controller by the same documented procedure for every kind (docs/controllers.md sec. 4).

    python tools/tune.py --controller pid                    # search its built-in grid
    python tools/tune.py --controller arc_lugre --write      # ... and write configs/controller/arc_lugre.yaml
    python tools/tune.py --controller pid --grid wc=150,200,250 --grid ki=1e4,2e4
    python tools/tune.py --controller pid --addon rejection   # the add-on's settings, on the mill's disturbances
    python tools/tune.py --controller pid --addon rejection --write   # ... into the kind's overlay

Procedure: coordinate search. Start from the controller's current defaults (its overlay file, if
any); for each parameter in turn, run every listed value with the others held at the best so
far and keep the best; repeat for ``--passes`` passes. Each candidate runs the paper's four
scenarios in the nominal and experiment-like conditions (8 lockstep runs, fixed seeds). The cost
is the mean over the runs of (max |e| + rms e) in um over the steady-state window; a run that
trips or ends with an error costs 1e3. Then the winner is checked for robustness: every nominal
model parameter the controllers use is mis-set by -30 % and +30 % in turn on the 10 um step and
on the sinusoid (nominal sensors, no other model error), and the worst max |e| is reported; a candidate whose worst
case exceeds ``--robust-limit`` is flagged.

With ``--addon rejection`` the same coordinate search runs over the disturbance rejection add-on's
settings (``controller.rejection.*``, agc_rt.control.rejection) of a controller kept at its tuned
overlay, on the mill's disturbances instead of the paper's cases: strip-entry and force-variation
with the observer, eccentricity with observer + harmonic, nominal and experiment-like. Its cost is
the mean over those runs of (max |e| + rms e) relative to the same run without the add-on (1 =
the add-on changes nothing; the strip entry's 160 um would otherwise drown the rest). It starts
from the kind's overlay's ``controller.rejection`` settings (else the add-on's defaults) and prints
the best; with ``--write`` the settings that differ from the add-on's defaults go into the overlay
as ``controller.rejection`` (the kind's own tuned settings and comments are kept). The robustness
check does not apply (the add-on adds no model of its own).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reproduce_paper import CONFIG_DIR, SCENARIOS, Job, Variant, run_matrix  # noqa: E402

from agc_rt.config import read_yaml  # noqa: E402

TUNE_CONDITIONS = ("nominal", "experiment")

#: the grids searched by default (values in SI, as in the Config classes)
GRIDS: dict[str, dict[str, list[Any]]] = {
    "pid": {
        "wc": [80.0, 130.0, 160.0, 200.0, 250.0, 300.0],
        "ki": [None, 3.0e7, 6.0e7, 1.2e8, 2.4e8, 4.8e8],  # None: Kp wc/4
        "friction_ff": [False, True],
        "n_filter": [200.0],
    },
    "fuzzy_imc": {
        "lambda0": [0.003, 0.004, 0.005, 0.006, 0.008, 0.012],
        "e_norm": [2.0e-7, 5.0e-7, 1.0e-6, 5.0e-6],
        "ed_norm": [1.0e-5, 1.0e-4, 1.0e-3],
        "friction_ff": [False, True],
    },
    "arc_lugre": {
        "kp_flow": [130.0, 160.0, 200.0, 250.0, 300.0],
        "ki_flow": [5.0e3, 1.0e4, 2.0e4, 4.0e4],
        "eso_omega": [100.0, 200.0, 400.0],
        "k3s1": [0.0, 1.0, 10.0, 30.0],
        "k2s1": [2.0e4, 2.0e5, 1.0e6],
        "k1": [20.0, 40.0, 80.0],
        "gamma1": [0.01, 0.1],
    },
    "arc_lugre_paper": {
        "eso_omega": [600.0, 800.0, 1000.0],
        "k3s1": [100.0, 150.0],
    },
}

#: the add-ons' grids (``--addon``), values in SI as in their Config classes
ADDON_GRIDS: dict[str, dict[str, list[Any]]] = {
    "rejection": {
        "obs_omega": [150.0, 300.0, 600.0],
        "obs_lead": [0.0, 2.0e-3, 3.5e-3, 5.0e-3],
        "obs_deadband": [0.5e6, 1.5e6, 3.0e6],
        "harm_rate": [0.25, 0.5, 1.0],
        "harm_lead": [0.0, 3.5e-3],
    },
}
_OBS = ("controller.rejection.observer=true",)
#: (scenario, the features switched on there) for ``--addon rejection``
ADDON_SCENARIOS = (("strip-entry", _OBS), ("force-variation", _OBS),
                   ("eccentricity", _OBS + ("controller.rejection.harmonic=true",)))

#: nominal-model parameters mis-set by +-30 % in the robustness check
ROBUST_PARAMS = ("beta_e", "C_t", "Dp", "m", "A1", "V01", "V02", "Ks", "sigma0", "sigma1", "sigma2",
                 "Fc", "Fs", "tau_m")


#: the nominal condition's sensors on top of the ideal condition (whose model has no mismatch)
NOISY = ("sensors.position_quantum=1e-7", "sensors.position_noise=5e-8",
         "sensors.pressure_noise=1e4", "sensors.pressure_bits=16")


def _yaml_value(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def cost(results: Sequence[dict[str, Any]]) -> float:
    total = 0.0
    for r in results:
        s = r["summary"]
        if s is None or s.get("trip_reason") or s.get("max_abs_error_um") is None:
            total += 1e3
        else:
            total += s["max_abs_error_um"] + s["rms_error_um"]
    return total / max(1, len(results))


def evaluate(kind: str, params: dict[str, Any], workers: int,
             conditions: Sequence[str] = TUNE_CONDITIONS) -> tuple[float, list[dict[str, Any]]]:
    sets = tuple(f"controller.{k}={_yaml_value(v)}" for k, v in params.items())
    variant = Variant(kind, kind, sets, overlay=False)
    jobs = [Job(sc, cond, variant) for sc in SCENARIOS for cond in conditions]
    results = run_matrix(jobs, workers=workers, show=False)
    return cost(results), results


def _figure(r: dict[str, Any]) -> float:
    s = r["summary"]
    if s is None or s.get("trip_reason") or s.get("trips") or s.get("max_abs_error_um") is None:
        return 1e3
    return s["max_abs_error_um"] + s["rms_error_um"]


def addon_jobs(kind: str, params: dict[str, Any] | None) -> list[Job]:
    """The add-on runs (``params``: its settings; None: the same runs without the add-on)."""
    sets = () if params is None else tuple(
        f"controller.rejection.{k}={_yaml_value(v)}" for k, v in params.items())
    variant = Variant(kind, kind, sets)  # with the kind's tuned overlay
    return [Job(sc, cond, variant, () if params is None else feats)
            for sc, feats in ADDON_SCENARIOS for cond in TUNE_CONDITIONS]


def tune_addon(kind: str, addon: str, grid: dict[str, list[Any]], passes: int,
               workers: int, start: dict[str, Any]) -> tuple[dict[str, Any], float]:
    """Coordinate search of an add-on's settings from ``start``; cost relative to the runs
    without it. Returns the best settings and their cost."""
    plain = [_figure(r) for r in run_matrix(addon_jobs(kind, None), workers=workers, show=False)]

    def relative(params: dict[str, Any]) -> tuple[float, list[dict[str, Any]]]:
        results = run_matrix(addon_jobs(kind, params), workers=workers, show=False)
        ratios = [_figure(r) / p for r, p in zip(results, plain)]
        return sum(ratios) / len(ratios), results

    from agc_rt import registry

    defaults = registry.load("addon", addon).Config()
    best: dict[str, Any] = dict(start)
    best_cost, _ = relative(best)
    print(f"{addon} on {kind}, start {best or 'the defaults'}: cost {best_cost:.4f} "
          f"(1 = as without it)", flush=True)
    for p in range(passes):
        for key, values in grid.items():
            for value in values:
                if best.get(key, getattr(defaults, key)) == value:
                    continue
                trial = {**best, key: value}
                c, _ = relative(trial)
                mark = ""
                if c < best_cost:
                    best, best_cost, mark = trial, c, "  <- best"
                print(f"pass {p + 1} {key}={_yaml_value(value)}: cost {c:.4f}{mark}", flush=True)
    c, results = relative(best)
    print(f"\nbest {addon} settings for {kind}: {best or 'the defaults'}: cost {c:.4f}")
    for r, p0 in zip(results, plain):
        print(f"  {r['job'].scenario:15s} {r['job'].condition:10s} max + rms {_figure(r):.4g} um "
              f"(without it {p0:.4g})")
    return {k: v for k, v in best.items() if getattr(defaults, k) != v}, c


def _overlay_text(kind: str, comments: list[str], settings: dict[str, Any]) -> str:
    """The overlay file: its comment lines, then ``controller:`` with ``settings`` (a dict value
    is written as a nested block)."""
    lines = [*comments, "controller:", f"  kind: {kind}"]
    for k, v in settings.items():
        if isinstance(v, dict):
            if v:
                lines.append(f"  {k}:")
                lines += [f"    {kk}: {_yaml_value(vv)}" for kk, vv in v.items()]
        else:
            lines.append(f"  {k}: {_yaml_value(v)}")
    return "\n".join(lines) + "\n"


def _comments(path: Path, drop_prefix: str) -> list[str]:
    """The overlay's comment lines, without those starting with ``drop_prefix``."""
    if not path.exists():
        return []
    return [ln for ln in path.read_text().splitlines()
            if ln.startswith("#") and not ln.startswith(drop_prefix)]


def robustness(kind: str, params: dict[str, Any], workers: int) -> tuple[float, str]:
    """Worst max |e| [um] over +-30 % errors in each nominal model parameter (one at a time,
    nominal sensors, 10 um step and sinusoid)."""
    base = tuple(f"controller.{k}={_yaml_value(v)}" for k, v in params.items()) + NOISY
    jobs = []
    for name in ROBUST_PARAMS:
        for f in (0.7, 1.3):
            v = Variant(f"{name} x{f}", kind, base + (f"model.mismatch.{name}={f}",), overlay=False)
            jobs += [Job("step-10um", "ideal", v), Job("paper-sine", "ideal", v)]
    results = run_matrix(jobs, workers=workers, show=False)
    worst, where = 0.0, ""
    for r in results:
        s = r["summary"]
        e = 1e9 if s is None or s.get("trip_reason") else s["max_abs_error_um"]
        if e > worst:
            worst, where = e, f"{r['job'].variant.label} on {r['job'].scenario}"
    return worst, where


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", required=True, choices=sorted(GRIDS))
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="replace the built-in grid (repeatable)")
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--robust-limit", type=float, default=5.0, help="[um] worst-case flag")
    ap.add_argument("--write", action="store_true", help="write configs/controller/<kind>.yaml")
    ap.add_argument("--addon", choices=sorted(ADDON_GRIDS),
                    help="tune this add-on's settings on the mill's disturbances instead")
    args = ap.parse_args(argv)
    kind = args.controller
    grid = dict(ADDON_GRIDS[args.addon] if args.addon else GRIDS[kind])
    if args.grid:
        from agc_rt.config import yaml_load

        grid = {}
        for g in args.grid:
            key, _, values = g.partition("=")
            grid[key] = [yaml_load(v) for v in values.split(",")]
    overlay = CONFIG_DIR / "controller" / f"{kind}.yaml"
    start = read_yaml(overlay).get("controller", {}) if overlay.exists() else {}
    addon_settings = {a: dict(start.get(a) or {}) for a in ADDON_GRIDS}
    if args.addon:
        best_addon, c = tune_addon(kind, args.addon, grid, args.passes, args.jobs,
                                   addon_settings[args.addon])
        if args.write:
            mark = f"# {args.addon}: "
            kept = {k: v for k, v in start.items() if k not in ("kind", args.addon)}
            note = [f"{mark}tuned by tools/tune.py --controller {kind} --addon {args.addon} "
                    f"--passes {args.passes} (cost {c:.4f}",
                    f"{mark}relative to the runs without it); other settings: the add-on's defaults."]
            overlay.parent.mkdir(parents=True, exist_ok=True)
            overlay.write_text(_overlay_text(kind, _comments(overlay, mark) + note,
                                             {**kept, args.addon: best_addon}))
            print(f"wrote {overlay}")
        return 0
    best = {k: v for k, v in start.items() if k != "kind" and k not in ADDON_GRIDS}
    best_cost, _ = evaluate(kind, best, args.jobs)
    print(f"start {best}: cost {best_cost:.4f}")
    for p in range(args.passes):
        for key, values in grid.items():
            for value in values:
                if best.get(key) == value:
                    continue
                trial = {**best, key: value}
                c, _ = evaluate(kind, trial, args.jobs)
                mark = ""
                if c < best_cost:
                    best, best_cost, mark = trial, c, "  <- best"
                print(f"pass {p + 1} {key}={_yaml_value(value)}: cost {c:.4f}{mark}", flush=True)
    print(f"\nbest {best}: cost {best_cost:.4f}")
    _, results = evaluate(kind, best, args.jobs)
    for r in results:
        s = r["summary"]
        print(f"  {r['job'].scenario:11s} {r['job'].condition:10s} max {s['max_abs_error_um']:.3f} "
              f"rms {s['rms_error_um']:.3f} um" if s else f"  {r['job']}: {r['error']}")
    worst, where = robustness(kind, best, args.jobs)
    flag = "OK" if worst <= args.robust_limit else "FLAGGED"
    print(f"robustness (+-30 % per model parameter): worst max |e| {worst:.3f} um ({where}) {flag}")
    if args.write:
        comments = [f"# Tuned by tools/tune.py --controller {kind} (cost {best_cost:.4f}: mean of max + rms",
                    "# steady-state error in um over 4 scenarios x {nominal, experiment});",
                    f"# robustness: worst max |e| {worst:.3f} um under +-30 % model errors."]
        # an add-on's tuned settings (and their comment lines) stay as they were
        comments += [ln for ln in _comments(overlay, "# Tuned by")
                     if any(ln.startswith(f"# {a}: ") for a in ADDON_GRIDS)]
        overlay.parent.mkdir(parents=True, exist_ok=True)
        overlay.write_text(_overlay_text(kind, comments, {**best, **addon_settings}))
        print(f"wrote {overlay}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
