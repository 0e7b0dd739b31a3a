"""agc-run's end-of-run summary for a run shorter than its scenario's steady-state window."""

from __future__ import annotations

from agc_rt import bringup
from agc_rt.cli import format_summary
from agc_rt.config import load


def _summary(duration: float) -> str:
    cfg = load([], ["hardware.kind=sim", "controller.kind=pid", f"loop.duration={duration}"],
                "step-10um")  # its window starts at 3 s
    out = bringup.run_lockstep(cfg)
    return format_summary(out.summary).splitlines()[1]


def test_a_run_that_ends_before_the_window_says_so_instead_of_an_inverted_window() -> None:
    assert _summary(0.5) == "  steady-state window from 3.00 s: not reached (the run ended at 0.50 s)"


def test_a_run_through_the_window_gives_its_figures() -> None:
    line = _summary(3.2)
    assert line.startswith("  steady-state window 3.00-3.20 s: max |e| ") and " um   rms " in line
