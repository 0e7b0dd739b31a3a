"""NMT commands and heartbeat frames (CiA 301 7.2.8), as raw bytes for the loop thread.

NMT command frame: COB-ID 0x000, data ``[command, node_id]`` (node 0 = all nodes).
Heartbeat frame: COB-ID 0x700 + node, one byte: the NMT state (0x00 boot-up).
"""

from __future__ import annotations

import enum
from typing import Final


class NmtCommand(enum.IntEnum):
    START = 0x01
    STOP = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(enum.IntEnum):
    BOOT_UP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


_STATES: Final = frozenset(int(s) for s in NmtState)


def command_frame(command: NmtCommand, node_id: int = 0) -> bytes:
    """The 2 data bytes of an NMT command to ``node_id`` (0: broadcast)."""
    return bytes((int(command), node_id))


def heartbeat_frame(state: NmtState) -> bytes:
    return bytes((int(state),))


def decode_heartbeat(data: bytes | bytearray) -> NmtState | None:
    """The state in a heartbeat frame; None if the frame is malformed (length or value)."""
    if len(data) != 1:
        return None
    value = data[0] & 0x7F  # bit 7 is the node-guarding toggle bit
    return NmtState(value) if value in _STATES else None
