"""Regenerate the golden log of tests/replay/: a short lockstep run of the simulated mill.

    .venv/bin/python tools/make_golden.py            # writes tests/replay/golden/step-10um-pid.mcap
    .venv/bin/python tools/make_golden.py --controller arc_lugre   # step-10um-arc_lugre.mcap

The replay test re-runs the logged controller over this file and demands every command bit for
bit. When a change to the PID controller, the limits, the supervisor or the loop changes the
commands on purpose, run this script and commit the new file with that change. The ARC log
(0.6 s, written by the ARC update before its fast rewrite) pins the ARC's commands and all its
diagnostics; regenerate it only when the ARC law changes on purpose.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agc_rt import bringup
from agc_rt.config import load

GOLDEN_DIR = Path(__file__).resolve().parent.parent / "tests" / "replay" / "golden"
#: what the golden runs are: short enough to stay under 250 KB, long enough to hold the step
SETTINGS = {
    "pid": ["loop.clock=lockstep", "loop.duration=1.0", "controller.kind=pid",
            "reference.t0=0.2", "reference.T_r=0.4", "log.writer=thread", "hardware.kind=sim",
            "metrics.window=[0.8, null]", "metrics.settle_from=0.6", "metrics.motion=[0.2, 0.7]"],
    "arc_lugre": ["loop.clock=lockstep", "loop.duration=0.6", "controller.kind=arc_lugre",
                  "reference.t0=0.1", "reference.T_r=0.3", "log.writer=thread",
                  "hardware.kind=sim", "metrics.window=[0.45, null]", "metrics.settle_from=0.4",
                  "metrics.motion=[0.1, 0.4]"],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", choices=sorted(SETTINGS), default="pid")
    ap.add_argument("--out", type=Path, help="default: tests/replay/golden/step-10um-<controller>.mcap")
    args = ap.parse_args()
    args.out = args.out or GOLDEN_DIR / f"step-10um-{args.controller}.mcap"
    cfg = load([], SETTINGS[args.controller], "step-10um")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    outcome = bringup.run(cfg, log_path=args.out)
    s = outcome.summary
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes): {s['cycles']} cycles, "
          f"max |e| {s['max_abs_error_um']:.3f} um in the window")


if __name__ == "__main__":
    main()
