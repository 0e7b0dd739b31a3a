"""What the ARC's adaptation does with its parameters: theta_hat against the truth over a run.

    python tools/arc_adaptation.py                      # paper-sine and multisine, 30 s, nominal
    python tools/arc_adaptation.py --seconds 60 --variant "rls=controller.estimator=rls"

Runs each controller (arc_lugre_paper, arc_lugre) x reference (the paper's sine; a persistently
exciting multisine, reference.kind=multisine) x variant in the nominal condition (friction model
off by 0.7/0.5/0.6, 0.1 um + 10 kPa sensors), lockstep, in-process mill, and prints
theta_hat1..3 (sigma0, sigma1, sigma1 + sigma2) at t = 0, 5, 10, 20, 30 s as a ratio to the
truth, with the steady-state max / rms error. Not part of the tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import load_tree, resolve  # noqa: E402

REFERENCES: dict[str, dict | None] = {
    "paper-sine": None,  # the scenario's own
    "multisine": {"kind": "multisine", "x0": 0.082},  # agc_rt.identify.program.Multisine
}
CONTROLLERS = ("arc_lugre_paper", "arc_lugre")


def run(controller: str, reference: dict | None, variant: list[str], seconds: float) -> tuple:
    sets = ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim",
            f"loop.duration={seconds}", f"metrics.window=[2.0, {seconds}]", *variant]
    files = ["configs/conditions/nominal.yaml", f"configs/controller/{controller}.yaml"]
    tree = load_tree(files, sets, "paper-sine")
    if reference is not None:
        tree["reference"] = dict(reference)
    cfg = resolve(tree)
    outcome = bringup.run_lockstep(cfg)
    p = cfg.plant
    truth = (p.sigma0, p.sigma1, p.sigma1 + p.sigma2)
    recs = outcome.records
    marks = [t for t in (0.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0) if t <= seconds]
    rows = []
    for t in marks:
        k = min(int(round(t / cfg.loop.dt)), len(recs) - 1)
        d = recs[k].diag
        rows.append((t, tuple(d[f"theta_hat{j + 1}"] / truth[j] for j in range(3))))
    return rows, outcome.summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--variant", action="append", default=[],
                    help="label=override[,override...] (default: the shipped law only)")
    args = ap.parse_args()
    variants = [("shipped", [])] + [
        (v.split("=", 1)[0], [s for s in v.split("=", 1)[1].split(",") if s]) for v in args.variant]
    print("| controller | reference | variant | theta_hat / truth at t [s]: sigma0, sigma1, "
          "sigma1+sigma2 | max / rms error [um] |")
    print("|---|---|---|---|---|")
    for controller in CONTROLLERS:
        for ref, reference in REFERENCES.items():
            for label, sets in variants:
                rows, s = run(controller, reference, sets, args.seconds)
                traj = "; ".join(f"{t:g}: {a:.2f} {b:.2f} {c:.2f}" for t, (a, b, c) in rows)
                print(f"| {controller} | {ref} | {label} | {traj} | "
                      f"{s['max_abs_error_um']:.3g} / {s['rms_error_um']:.3g} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
