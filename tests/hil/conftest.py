"""HIL fixtures: the driver against SimulatedMill on the in-process virtual bus, in lockstep.

Every test gets its own virtual channel and must close every bus it opened on it (checked after
the test, like python-can's own leak checks).
"""

from __future__ import annotations

import itertools
from typing import Any, Callable, Iterator

import can.interfaces.virtual as virtual
import pytest

from agc_rt.config import AppConfig, load
from drivers.cia402 import Cia402Hardware, build_hardware

_ids = itertools.count()
SITE = "configs/site/simulated-can.yaml"


@pytest.fixture
def channel(request: pytest.FixtureRequest) -> Iterator[str]:
    """A virtual channel name private to this test; no handle may stay open on it afterwards."""
    name = f"hil-{request.node.name}-{next(_ids)}"
    yield name
    with virtual.channels_lock:
        leaked = {ch: len(qs) for ch, qs in virtual.channels.items() if str(ch).startswith(name)}
    assert not leaked, f"bus handles left open: {leaked}"


@pytest.fixture
def can_cfg(channel: str) -> Callable[..., AppConfig]:
    """``can_cfg(*sets, scenario=None)``: simulated-CAN config in lockstep on this test's channel."""

    def make(*sets: str, scenario: str | None = None) -> AppConfig:
        return load([SITE], ["loop.clock=lockstep", "log.enabled=false",
                             f"hardware.bus.channel={channel}", *sets], scenario)

    return make


@pytest.fixture
def hw_factory(can_cfg: Callable[..., AppConfig]) -> Iterator[Callable[..., Cia402Hardware]]:
    """Builds simulated-CAN hardware (closed after the test)."""
    made: list[Cia402Hardware] = []

    def make(*sets: str, **kwargs: Any) -> Cia402Hardware:
        hw = build_hardware(can_cfg(*sets), **kwargs)
        made.append(hw)
        return hw

    yield make
    for hw in made:
        hw.close()
