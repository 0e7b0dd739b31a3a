"""EMCY frames (CiA 301 7.2.7): decoding, with the error-code classes of CiA 301 table 21.

Frame: COB-ID 0x080 + node, 8 bytes: error code U16 LE, error register (0x1001) U8, 5 bytes
manufacturer-specific. Code 0x0000 means "error reset / no error".
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

_EMCY = struct.Struct("<HB5s")

#: specific codes worth naming (CiA 301 table 21, CiA 402 annex)
CODES: Final[dict[int, str]] = {
    0x0000: "error reset or no error",
    0x1000: "generic error",
    0x2310: "continuous over-current (device output side)",
    0x3210: "DC link over-voltage",
    0x4310: "drive temperature too high",
    0x5000: "device hardware",
    0x6000: "device software",
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard error or heartbeat error",
    0x8140: "recovered from bus off",
    0x8150: "CAN-ID collision",
    0x8210: "PDO not processed due to length error",
    0x8220: "PDO length exceeded",
    0x8240: "unexpected SYNC data length",
    0x8250: "RPDO timeout",
    0xFF01: "measured value out of range (device specific)",
    0xFF02: "measured value frozen (device specific)",
}

#: (code prefix, prefix length in hex digits, class name), most specific first
_CLASSES: Final = (
    (0x00, 2, "error reset or no error"),
    (0x10, 2, "generic error"),
    (0x21, 2, "current, device input side"),
    (0x22, 2, "current inside the device"),
    (0x23, 2, "current, device output side"),
    (0x2, 1, "current"),
    (0x31, 2, "mains voltage"),
    (0x32, 2, "voltage inside the device"),
    (0x33, 2, "output voltage"),
    (0x3, 1, "voltage"),
    (0x41, 2, "ambient temperature"),
    (0x42, 2, "device temperature"),
    (0x4, 1, "temperature"),
    (0x5, 1, "device hardware"),
    (0x61, 2, "internal software"),
    (0x62, 2, "user software"),
    (0x63, 2, "data set"),
    (0x6, 1, "device software"),
    (0x7, 1, "additional modules"),
    (0x81, 2, "communication"),
    (0x82, 2, "protocol error"),
    (0x8, 1, "monitoring"),
    (0x90, 2, "external error"),
    (0xF0, 2, "additional functions"),
    (0xFF, 2, "device specific"),
)


def error_class(code: int) -> str:
    """The CiA 301 class of an EMCY error code, e.g. 0x8130 -> "communication"."""
    for prefix, digits, name in _CLASSES:
        if code >> (16 - 4 * digits) == prefix:
            return name
    return "unknown class"


@dataclass(frozen=True, slots=True)
class EmcyEvent:
    node_id: int
    code: int  #: CiA 301 error code
    register: int  #: the node's error register 0x1001
    manufacturer: bytes  #: 5 bytes

    @property
    def is_reset(self) -> bool:
        return self.code == 0

    @property
    def error_class(self) -> str:
        return error_class(self.code)

    def describe(self) -> str:
        name = CODES.get(self.code, self.error_class)
        return (f"node {self.node_id}: EMCY 0x{self.code:04X} {name} "
                f"[{self.error_class}], error register 0x{self.register:02X}")


def decode_emcy(node_id: int, data: bytes | bytearray) -> EmcyEvent | None:
    """The EMCY in ``data``; None if the frame is not 8 bytes long."""
    if len(data) != 8:
        return None
    code, register, mfr = _EMCY.unpack(data)
    return EmcyEvent(node_id, code, register, mfr)


def encode_emcy(code: int, register: int, manufacturer: bytes = b"") -> bytes:
    return _EMCY.pack(code, register, manufacturer[:5].ljust(5, b"\0"))
