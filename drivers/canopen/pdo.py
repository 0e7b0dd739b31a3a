"""PDO maps as precompiled ``struct`` codecs (the cyclic path never touches the canopen library).

A PDO carries the mapped objects back to back, little-endian, in map order (CiA 301 7.2.2).
Mapping entry (0x1600+/0x1A00+ sub n): ``index << 16 | subindex << 8 | length_bits``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final, Sequence

from agc_rt.errors import ConfigError

#: CiA 301 data type code -> (struct format, bits)
DATA_TYPES: Final[dict[int, tuple[str, int]]] = {
    0x0001: ("?", 8),  # BOOLEAN (mapped as one byte)
    0x0002: ("b", 8),  # INTEGER8
    0x0003: ("h", 16),  # INTEGER16
    0x0004: ("i", 32),  # INTEGER32
    0x0005: ("B", 8),  # UNSIGNED8
    0x0006: ("H", 16),  # UNSIGNED16
    0x0007: ("I", 32),  # UNSIGNED32
    0x0008: ("f", 32),  # REAL32
    0x0011: ("d", 64),  # REAL64
    0x0015: ("q", 64),  # INTEGER64
    0x001B: ("Q", 64),  # UNSIGNED64
}


def int_range(dtype: int) -> tuple[int, int] | None:
    """(min, max) of an integer data type; None for BOOLEAN and floats."""
    fmt, bits = DATA_TYPES[dtype]
    if fmt in "bhiq":
        return -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    if fmt in "BHIQ":
        return 0, (1 << bits) - 1
    return None


def mapping_entry(index: int, subindex: int, bits: int) -> int:
    return (index << 16) | (subindex << 8) | bits


def parse_mapping_entry(value: int) -> tuple[int, int, int]:
    """(index, subindex, bits) of a mapping entry."""
    return value >> 16, (value >> 8) & 0xFF, value & 0xFF


@dataclass(frozen=True, slots=True)
class PdoField:
    index: int
    subindex: int
    dtype: int  #: CiA 301 data type code
    signal: str = ""  #: the driver's name for the value ("" = carried but unused)

    def __post_init__(self) -> None:
        if self.dtype not in DATA_TYPES:
            raise ConfigError(f"PDO object 0x{self.index:04X}:{self.subindex:02X}: data type "
                              f"0x{self.dtype:04X} cannot be mapped by this driver")

    @property
    def bits(self) -> int:
        return DATA_TYPES[self.dtype][1]

    @property
    def entry(self) -> int:
        return mapping_entry(self.index, self.subindex, self.bits)


class PdoCodec:
    """Encoder/decoder of one PDO's data field."""

    __slots__ = ("cob_id", "fields", "struct", "size", "signals")

    def __init__(self, cob_id: int, fields: Sequence[PdoField]) -> None:
        if not fields:
            raise ConfigError(f"PDO 0x{cob_id:03X}: an enabled PDO must map at least one object")
        self.cob_id = cob_id
        self.fields = tuple(fields)
        self.struct = struct.Struct("<" + "".join(DATA_TYPES[f.dtype][0] for f in self.fields))
        self.size = self.struct.size
        if self.size > 8:
            raise ConfigError(f"PDO 0x{cob_id:03X}: {self.size} bytes mapped, a CAN PDO holds 8")
        self.signals = tuple(f.signal for f in self.fields)

    def encode(self, values: Sequence[int | float]) -> bytes:
        """The data bytes for ``values`` (in map order, already in raw units and range)."""
        return self.struct.pack(*values)

    def decode(self, data: bytes | bytearray) -> tuple[int | float, ...] | None:
        """The raw values in ``data``; None when the length is not the mapped length."""
        if len(data) != self.size:
            return None
        return self.struct.unpack(data)
