"""Integer scaling at the driver boundary: rounding to the nearest count, saturation, NaN."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agc_rt.errors import ConfigError
from drivers.scaling import RPM, Scale

VEL = Scale(RPM * 1e-3)  # 0.001 rpm per count, INTEGER32


@given(st.floats(-314.0, 314.0))
def test_round_trip_is_within_half_a_count(omega: float) -> None:
    raw, saturated = VEL.to_raw(omega)
    assert not saturated and isinstance(raw, int)
    assert abs(VEL.to_si(raw) - omega) <= 0.5 * VEL.resolution * (1 + 1e-9)


def test_saturates_at_the_integer_range_instead_of_wrapping() -> None:
    assert VEL.to_raw(1e9) == ((1 << 31) - 1, True)
    assert VEL.to_raw(-1e9) == (-(1 << 31), True)
    assert VEL.to_raw(math.inf) == ((1 << 31) - 1, True)
    assert VEL.to_raw(math.nan) == (0, True)
    u16 = Scale(1.0, raw_min=0, raw_max=0xFFFF)
    assert u16.to_raw(-3.0) == (0, True) and u16.to_raw(70000.0) == (0xFFFF, True)


def test_offset_and_known_values() -> None:
    nm = Scale(1e-9)
    assert nm.to_raw(0.08206) == (82_060_000, False)
    assert Scale(10.0, offset=-1e5).to_si(2) == pytest.approx(-99980.0)
    assert VEL.to_raw(2 * math.pi / 60) == (1000, False)  # 1 rpm = 1000 counts


def test_bad_scaling_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        Scale(0.0)
    with pytest.raises(ConfigError):
        Scale(math.nan)
