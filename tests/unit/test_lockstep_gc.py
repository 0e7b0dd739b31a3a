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


def test_a_lockstep_run_freezes_the_records_it_keeps_every_thousand_cycles(
        monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[int, int] = {}
    real_run = bringup.run

    def run(*args: Any, on_tick: Any = None, **kwargs: Any) -> bringup.RunOutcome:
        def tick(rec: Any) -> None:
            on_tick(rec)
            seq = rec.tick.seq
            if seq in (999, 1000, 1999, 2000):
                seen[seq] = gc.get_freeze_count()
            if seq == 1500:
                cycle: list[object] = []
                cycle.append(cycle)  # garbage made and dropped within the run ...
                del cycle
                seen[-1] = gc.collect()  # ... is collected: not frozen

        return real_run(*args, on_tick=tick, **kwargs)

    monkeypatch.setattr(bringup, "run", run)
    gc.unfreeze()
    cfg = load([], ["hardware.kind=sim", "log.enabled=false", "loop.duration=2.1"], "step-10um")
    out = bringup.run_lockstep(cfg)
    assert bringup.LOCKSTEP_FREEZE_CYCLES == 1000 and len(out.records) == 2100
    # at cycles 1000 and 2000 what the run made since (its records, several objects a cycle)
    # is frozen too; in between nothing is
    assert seen[1000] > seen[999] + 2000 and seen[2000] > seen[1999] + 2000
    assert seen[1999] <= seen[1000]  # (a frozen object that dies leaves the count)
    assert seen[-1] >= 1
    assert gc.get_freeze_count() == 0  # all unfrozen after the run
