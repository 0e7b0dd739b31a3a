"""The bus layout's keys as a commissioning engineer types them: a typo is an error, never ignored."""

from __future__ import annotations

import pytest

from agc_rt.errors import ConfigError
from drivers.cia402.plugin import parse


def test_the_shipped_layout_takes_a_known_signals_scaling() -> None:
    config, layout = parse({"signals": {"p_a": {"factor": 2.0}}})
    assert layout.signals["p_a"].factor == 2.0
    assert layout.signals["p_b"].factor == 1.0  # the rest of the shipped scaling is kept


@pytest.mark.parametrize(("signals", "message"), [
    ({"pa": {"factor": 2.0}}, "hardware.signals.pa: unknown signal (known: controlword, omega, "),
    ({"statusword": {"factor": 2.0}}, "hardware.signals.statusword: statusword is carried as a raw"),
])
def test_a_scaling_for_no_signal_or_a_raw_one_is_refused(signals: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse({"signals": signals})
    assert str(info.value).startswith(message)


def test_a_new_node_without_its_eds_and_profile_names_the_missing_keys() -> None:
    with pytest.raises(ConfigError) as info:
        parse({"nodes": {"gauge": {"node_id": 9}}})
    assert str(info.value) == "hardware.nodes.gauge: missing required keys eds, profile"
