"""PDO codecs against an independent little-endian packing (int.to_bytes), and their guards."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agc_rt.errors import ConfigError
from drivers.canopen.pdo import PdoCodec, PdoField, mapping_entry, parse_mapping_entry

I16, I32, U16, U8 = 0x3, 0x4, 0x6, 0x5
DRIVE_TPDO = [PdoField(0x6041, 0, U16, "statusword"), PdoField(0x606C, 0, I32, "omega"),
              PdoField(0x6077, 0, I16, "torque")]


@given(st.integers(0, 0xFFFF), st.integers(-(1 << 31), (1 << 31) - 1), st.integers(-(1 << 15), (1 << 15) - 1))
def test_drive_tpdo_round_trips_and_matches_le_bytes(sw: int, vel: int, torque: int) -> None:
    codec = PdoCodec(0x185, DRIVE_TPDO)
    data = codec.encode([sw, vel, torque])
    expected = sw.to_bytes(2, "little") + vel.to_bytes(4, "little", signed=True) \
        + torque.to_bytes(2, "little", signed=True)
    assert data == expected and codec.size == 8
    assert codec.decode(data) == (sw, vel, torque)


@pytest.mark.parametrize("n", [0, 1, 7, 9])
def test_wrong_length_decodes_to_none(n: int) -> None:
    assert PdoCodec(0x185, DRIVE_TPDO).decode(bytes(n)) is None


def test_mapping_entries_follow_cia_301() -> None:
    assert mapping_entry(0x6040, 0, 16) == 0x60400010
    assert mapping_entry(0x9130, 2, 32) == 0x91300220
    assert parse_mapping_entry(0x606C0020) == (0x606C, 0, 32)
    assert DRIVE_TPDO[1].entry == 0x606C0020


def test_more_than_eight_bytes_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="9 bytes mapped"):
        PdoCodec(0x185, DRIVE_TPDO + [PdoField(0x1001, 0, U8)])
    with pytest.raises(ConfigError, match="at least one object"):
        PdoCodec(0x185, [])
    with pytest.raises(ConfigError, match="data type 0x0009"):
        PdoField(0x1008, 0, 0x9)
