"""A lockstep run freezes what existed before it for the cyclic collector, and only that."""

from __future__ import annotations

import gc
from typing import Any

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig, load


def _cfg() -> AppConfig:
    return load([], ["hardware.kind=sim", "log.enabled=false", "loop.duration=0.05"], "step-10um")


def test_lockstep_run_unfreezes_what_it_froze_and_collects_its_own_cycles(
        monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[int] = []
    real_run = bringup.run

    def run(*args: Any, **kwargs: Any) -> bringup.RunOutcome:
        seen.append(gc.get_freeze_count())
        cycle: list[object] = []
        cycle.append(cycle)  # garbage made during the run ...
        del cycle
        seen.append(gc.collect())  # ... is still collected: the run's objects are not frozen
        return real_run(*args, **kwargs)

    monkeypatch.setattr(bringup, "run", run)
    gc.unfreeze()
    out = bringup.run_lockstep(_cfg())
    assert seen[0] > 1000 and seen[1] >= 1  # frozen during the run; the new cycle collected
    assert gc.get_freeze_count() == 0  # and unfrozen after it
    assert out.summary["stopped_by"] == "duration" and len(out.records) == 50


def test_lockstep_run_leaves_a_callers_freeze_alone() -> None:
    gc.freeze()
    try:
        before = gc.get_freeze_count()
        bringup.run_lockstep(_cfg())
        assert gc.get_freeze_count() >= before  # the caller froze: still frozen
    finally:
        gc.unfreeze()
