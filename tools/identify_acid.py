"""The acid test: arc_lugre with the identified model against the true and the default model.

    python tools/identify_acid.py --plants 5 --markdown out/identify/acid.md
    python tools/identify_acid.py --preset R --plants 5 --from out/identify --seeds 3
    python tools/identify_acid.py --restricted --plants 5 --from out/identify-restricted --seeds 3

For each randomized plant (seeds 1..N, preset S or R; sim_backend.randomize): identify it with the
default agc-identify sequence (in-process mill, lockstep, nominal sensors), then run the four
scenarios (paper-sine, step-100um, step-50um, step-10um) with arc_lugre and its tuned overlay
(configs/controller/arc_lugre.yaml), nominal sensors, the plant = the truth, and the
controller's nominal model in turn

* ``true``: the truth (model.mismatch = {}),
* ``identified``: the overlay over the defaults (untrusted numbers stay at their defaults),
* ``default``: the preset's defaults,

expressed as model.mismatch factors against the truth. Prints max / rms steady-state error [um]
per plant, scenario and model, and the ratio identified/true. Not part of the tests.

With ``--seeds N`` every run is repeated with N sensor-noise seeds (the plant's seed, then
101, 102, ...) and the table gives the median of the max and the mean of the rms: the max of
one run is a single sample a few position quanta high, and with the *true* model alone it
spreads by +-20 % from one noise seed to the next (measured: 0.128-0.179 um on S3 step-100um),
more than the 10 % the acid test resolves. The last column gives that spread of the true
model's max (min-max over the seeds).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import load  # noqa: E402
from agc_rt.identify.overlay import consistent_friction  # noqa: E402
from agc_rt.model import CylinderParams, preset  # noqa: E402
from sim_backend.randomize import DRAWN, plant_overrides  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parent))
from identify_study import SENSORS, one, truth_of  # noqa: E402

SCENARIOS = ("paper-sine", "step-100um", "step-50um", "step-10um")
MODEL_KEYS = DRAWN  # the numbers the controller's model can differ in


def mismatch(model: dict[str, float], truth: CylinderParams) -> dict[str, float]:
    return {k: model[k] / getattr(truth, k) for k in MODEL_KEYS if k in model}


def over_site(plant: dict[str, float], site: CylinderParams) -> dict[str, float]:
    """The overlay's plant numbers over a site configured at ``site``: with the overlay's Fs/Fc
    rule (agc_rt.identify.overlay.consistent_friction) applied against the site's values (in
    the study's logs the configured values were the truth: the simulated plant is configured
    through plant:)."""
    values, _, _ = consistent_friction({k: float(v) for k, v in plant.items()}, site)
    return {k: float(values.get(k, getattr(site, k))) for k in MODEL_KEYS}


def run(scenario: str, truth: CylinderParams, factors: dict[str, float], seed: int) -> dict:
    sets = ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim", *SENSORS,
            f"plant.preset={truth.preset}",
            f"run.seed={seed}", "model.mismatch=" + yaml.safe_dump(factors,
                                                                   default_flow_style=True).strip()]
    sets += [f"plant.{k}={v!r}" for k, v in plant_overrides(truth).items()]
    cfg = load(["configs/controller/arc_lugre.yaml"], sets, scenario)
    return bringup.run_lockstep(cfg).summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", type=int, default=5)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--preset", default="S", choices=("S", "R"))
    ap.add_argument("--restricted", action="store_true",
                    help="the plants of identify_study --restricted (friction where identifiable)")
    ap.add_argument("--seeds", type=int, default=1, help="sensor-noise seeds per run (median)")
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="take the overlays from a study's --keep folder "
                         "(<preset><seed>/overlay.yaml)")
    args = ap.parse_args()
    default = CylinderParams(**preset(args.preset))  # type: ignore[arg-type]
    lines = ["| plant | scenario | true model max / rms | identified max / rms | "
             "default max / rms | identified/true (max, rms) | true max over the seeds |",
             "|---|---|---|---|---|---|---|"]
    print(lines[0])
    print(lines[1])
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first, args.first + args.plants):
            truth = truth_of(seed, args.preset, args.restricted)
            where = (args.source or Path(tmp)) / f"{args.preset}{seed}"
            if args.source is None:
                one(seed, args.preset, False, where, restricted=args.restricted)
            ident = yaml.safe_load((where / "overlay.yaml").read_text())["plant"]
            identified = over_site(ident, default)
            models = {"true": {}, "identified": mismatch(identified, truth),
                      "default": mismatch({k: getattr(default, k) for k in MODEL_KEYS}, truth)}
            noise_seeds = [seed] + [100 + i for i in range(1, args.seeds)]
            for scenario in SCENARIOS:
                s = {name: [run(scenario, truth, f, ns) for ns in noise_seeds]
                     for name, f in models.items()}
                mx = {n: statistics.median(r["max_abs_error_um"] for r in s[n]) for n in s}
                rms = {n: statistics.fmean(r["rms_error_um"] for r in s[n]) for n in s}
                cells = [f"{mx[n]:.3g} / {rms[n]:.3g}" for n in ("true", "identified", "default")]
                ratio = (f"{mx['identified'] / mx['true']:.2f}, "
                         f"{rms['identified'] / rms['true']:.2f}")
                spread = [r["max_abs_error_um"] for r in s["true"]]
                line = (f"| {args.preset}{seed} | {scenario} | " + " | ".join(cells)
                        + f" | {ratio} | "
                        f"{min(spread):.3g}-{max(spread):.3g} |")
                lines.append(line)
                print(line, flush=True)
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
