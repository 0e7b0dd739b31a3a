"""The estimator behind the ARC's config option: off by default (the law is untouched), and with
persistent excitation it moves sigma0 toward the truth where the gradient law drives it away
(tools/arc_adaptation.py has the full trajectories; docs/commissioning.md sec. 6)."""

from __future__ import annotations

import sys
from pathlib import Path

from agc_rt.config import load
from agc_rt.bringup import make_controller

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))
from arc_adaptation import REFERENCES, run  # noqa: E402


def test_default_leaves_the_law_unwrapped() -> None:
    cfg = load(["configs/controller/arc_lugre.yaml"], ["hardware.kind=sim"])
    law = make_controller(cfg)
    assert law.config.estimator == "none"
    assert law.update.__qualname__.endswith("_make_update.<locals>.update")  # the fast closure


def test_composite_estimation_moves_sigma0_toward_the_truth() -> None:
    # nominal condition: theta_hat starts at 0.7 x the true sigma0; 10 s of the multisine.
    # measured: gradient law 0.23 x truth at 10 s, composite 1.06 x
    shipped, _ = run("arc_lugre_paper", REFERENCES["multisine"], [], 10.0)
    composite, s = run("arc_lugre_paper", REFERENCES["multisine"],
                       ["controller.estimator=composite"], 10.0)
    assert abs(shipped[-1][1][0] - 1.0) > 0.5
    assert abs(composite[-1][1][0] - 1.0) < 0.25
    assert s["trips"] == []
