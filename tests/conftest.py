"""Shared fixtures. No test sleeps: time comes from SteppedPacer or the simulated SYNC."""

from __future__ import annotations

import shutil
import tempfile
from typing import Any, Callable, Iterator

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


@pytest.fixture(autouse=True)
def private_runtime_dir(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """Each test's default control socket is its own ($XDG_RUNTIME_DIR/agc-run/control.sock in a
    fresh short folder: a Unix socket path has 108 bytes): an agc-run on the host, or a test on
    another worker, listening on the shared default would refuse a test's daemon or --check."""
    folder = tempfile.mkdtemp(prefix="agc-rt-")
    monkeypatch.setenv("XDG_RUNTIME_DIR", folder)
    monkeypatch.delenv("RUNTIME_DIRECTORY", raising=False)
    monkeypatch.delenv("AGC_CONTROL_SOCKET", raising=False)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)
