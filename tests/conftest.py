"""Shared fixtures. No test sleeps: time comes from SteppedPacer or the simulated SYNC."""

from __future__ import annotations

from typing import Any, Callable

import pytest

from agc_rt.config import AppConfig, load


@pytest.fixture
def cfg_factory() -> Callable[..., AppConfig]:
    """``cfg_factory(scenario=None, *sets)``: a resolved config in lockstep with logging off, on the
    in-process simulated mill (``hardware.kind=sim``; pass ``"hardware.kind=cia402"`` for CAN)."""

    def make(scenario: str | None = None, *sets: str, files: tuple[Any, ...] = ()) -> AppConfig:
        base = ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim"]
        return load(files, [*base, *sets], scenario)

    return make
