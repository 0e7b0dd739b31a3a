"""Run controller variants over the paper's scenarios in lockstep and print a markdown table.

    python tools/scenario_table.py                       # PID: traditional (k_ff=0) and with flow FF
    python tools/scenario_table.py --variant "arc=controller.kind=arc_lugre" --variant "pid="

A variant is ``label=override[,override...]`` with ``--set``-style overrides. Not part of the tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import load  # noqa: E402

SCENARIOS = ("paper-sine", "step-100um", "step-50um", "step-10um")
DEFAULT_VARIANTS = ("PID traditional=controller.kind=pid,controller.k_ff=0",
                    "PID + flow FF=controller.kind=pid,controller.k_ff=1")
COLUMNS = (("max_abs_error_um", "max |e| um"), ("rms_error_um", "rms um"),
           ("p99_7_abs_error_um", "p99.7 um"), ("settling_time_s", "t_s s"),
           ("overshoot_um", "overshoot um"), ("max_tracking_error_um", "motion max um"))


def fmt(v: object) -> str:
    return "-" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", default=None)
    ap.add_argument("--scenario", action="append", default=None)
    ap.add_argument("--set", dest="sets", action="append", default=[], help="applied to every run")
    args = ap.parse_args()
    variants = args.variant or list(DEFAULT_VARIANTS)
    print("| scenario | controller | " + " | ".join(c[1] for c in COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 2) + "|")
    for scenario in args.scenario or SCENARIOS:
        for variant in variants:
            label, _, overrides = variant.partition("=")
            sets = [s for s in overrides.split(",") if s] + list(args.sets)
            cfg = load([], ["log.enabled=false", "hardware.kind=sim", *sets], scenario)
            s = bringup.run_lockstep(cfg).summary
            row = " | ".join(fmt(s[key]) for key, _ in COLUMNS)
            print(f"| {scenario} | {label} | {row} |", flush=True)


if __name__ == "__main__":
    main()
