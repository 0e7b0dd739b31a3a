"""A run without a log (--no-log, log.enabled: false) still checks the log section, and refuses
the live view that only the log writer serves (it once started without either, silently)."""

from __future__ import annotations

import pytest

from agc_rt import bringup
from agc_rt.config import load
from agc_rt.errors import ConfigError


@pytest.mark.parametrize(("sets", "message"), [
    (["log.live=true"], "log.live: the live view is served by the log writer, and this run "
                        "writes no log"),
    (["log.live_port=80000"], "log.live_port: must be within [0, 65535], got 80000"),
    (["log.bogus=1"], "log.bogus: unknown key"),
])
def test_without_a_log_the_log_section_is_still_checked(sets: list[str], message: str) -> None:
    cfg = load([], ["hardware.kind=sim", "log.enabled=false", "loop.clock=lockstep", "loop.duration=0.01", *sets])
    with pytest.raises(ConfigError) as info:
        bringup.run(cfg)
    assert str(info.value).startswith(message)


def test_without_a_log_a_plain_run_goes_on() -> None:
    cfg = load([], ["hardware.kind=sim", "log.enabled=false", "loop.clock=lockstep", "loop.duration=0.01"])
    assert bringup.make_sink(cfg, None) is None
    assert bringup.run(cfg).result.cycles == 10
