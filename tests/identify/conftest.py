"""Identification fixtures: one commissioning sequence on the default plant, shared by the tests
that read its logs (fit, overlay, report, bad input). Lockstep, in-process simulated mill,
nominal sensors."""

from __future__ import annotations

from pathlib import Path

import pytest

from agc_rt.config import load_tree
from agc_rt.identify.sequence import Window, run_sequence

#: nominal sensors (docs/controls.md 5.4): 0.1 um quantum, 0.05 um and 10 kPa RMS noise
NOMINAL_SENSORS = ["sensors.position_quantum=1.0e-7", "sensors.position_noise=5.0e-8",
                   "sensors.pressure_noise=1.0e4"]
SIM = ["hardware.kind=sim", "loop.clock=lockstep", "run.x0=0.08", *NOMINAL_SENSORS]
WINDOW = Window(0.070, 0.095, 0.012)


@pytest.fixture(scope="session")
def default_logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("identify-default")
    results = run_sequence(load_tree([], SIM), WINDOW, out, programs={"sweep": {"passes": 1}})
    return [r.log for r in results]
