"""EMCY decoding and the CiA 301 error classes."""

from __future__ import annotations

import pytest

from drivers.canopen.emcy import decode_emcy, encode_emcy, error_class


@pytest.mark.parametrize(("code", "cls"), [
    (0x0000, "error reset or no error"), (0x1000, "generic error"),
    (0x2310, "current, device output side"), (0x2100, "current, device input side"),
    (0x3210, "voltage inside the device"), (0x4310, "temperature"), (0x4210, "device temperature"),
    (0x5000, "device hardware"), (0x6100, "internal software"), (0x8130, "communication"),
    (0x8210, "protocol error"), (0x8F00, "monitoring"), (0x9000, "external error"),
    (0xFF01, "device specific"),
])
def test_classes(code: int, cls: str) -> None:
    assert error_class(code) == cls


def test_decode_a_heartbeat_error_frame() -> None:
    data = bytes([0x30, 0x81, 0x11, 1, 2, 3, 4, 5])  # 0x8130, register 0x11
    ev = decode_emcy(5, data)
    assert ev is not None and ev.code == 0x8130 and ev.register == 0x11
    assert ev.manufacturer == b"\x01\x02\x03\x04\x05" and not ev.is_reset
    assert ev.describe() == ("node 5: EMCY 0x8130 life guard error or heartbeat error "
                             "[communication], error register 0x11")
    assert encode_emcy(0x8130, 0x11, b"\x01\x02\x03\x04\x05") == data


@pytest.mark.parametrize("n", [0, 7, 9])
def test_wrong_length_is_not_an_emcy(n: int) -> None:
    assert decode_emcy(5, bytes(n)) is None


def test_reset() -> None:
    ev = decode_emcy(6, bytes(8))
    assert ev is not None and ev.is_reset
