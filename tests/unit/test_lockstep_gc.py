"""A lockstep run turns the cyclic collector's automatic passes off while it runs, and only then."""

from __future__ import annotations

import gc
from typing import Any

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig, load


def _cfg(duration: float = 0.05) -> AppConfig:
    return load([], ["hardware.kind=sim", "log.enabled=false", f"loop.duration={duration}"],
                "step-10um")


def test_a_lockstep_run_has_no_automatic_collection_and_gets_it_back_after(
        monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}
    real_run = bringup.run

    def run(*args: Any, **kwargs: Any) -> bringup.RunOutcome:
        def tick(rec: Any) -> None:
            if rec.tick.seq == 30:
                seen["enabled"] = gc.isenabled()
                cycle: list[object] = []
                cycle.append(cycle)  # garbage made during the run ...
                del cycle
                seen["collected"] = gc.collect()  # ... an explicit pass still collects

        return real_run(*args, on_tick=tick, **kwargs)

    monkeypatch.setattr(bringup, "run", run)
    freeze = gc.get_freeze_count()
    assert gc.isenabled()
    out = bringup.run_lockstep(_cfg())
    assert seen["enabled"] is False and seen["collected"] >= 1
    assert gc.isenabled()  # on again after the run
    assert gc.get_freeze_count() == freeze  # nothing frozen or unfrozen
    assert out.summary["stopped_by"] == "duration" and len(out.records) == 50


def test_a_lockstep_run_that_fails_still_turns_collection_back_on(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: Any, **kwargs: Any) -> bringup.RunOutcome:
        raise RuntimeError("bring-up failed")

    monkeypatch.setattr(bringup, "run", broken)
    with pytest.raises(RuntimeError):
        bringup.run_lockstep(_cfg())
    assert gc.isenabled()


def test_a_lockstep_run_leaves_a_callers_collection_off() -> None:
    gc.disable()
    try:
        bringup.run_lockstep(_cfg())
        assert not gc.isenabled()  # the caller turned it off: still off
    finally:
        gc.enable()


def test_the_loop_makes_no_cyclic_garbage_a_cycle() -> None:
    """What the run leaves for the collector does not grow with its length (so turning the
    automatic passes off for it keeps no more memory for a long run than for a short one)."""
    left = []
    for duration in (0.2, 1.0):
        gc.collect()
        out = bringup.run_lockstep(_cfg(duration))
        left.append(gc.collect())  # (the outcome, holding the records, still referenced)
        assert len(out.records) == round(duration * 1000)
    assert left[1] <= left[0] + 50, left
