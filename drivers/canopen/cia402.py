"""CiA 402 power state machine: statusword decoding and a non-blocking controlword chooser.

The driver never waits for a state change. Each cycle it decodes the statusword that came with
the SYNC's TPDO and picks the controlword that moves the drive one step towards what it wants
(:func:`next_controlword`); the drive applies it at the next SYNC. Tables: docs/can.md 2.3
(CiA 402-2 / IEC 61800-7-201 state machine).
"""

from __future__ import annotations

import enum
from typing import Final

from agc_rt.types import DriveState

# ---- statusword ------------------------------------------------------------------------------------
SW_READY_TO_SWITCH_ON: Final = 1 << 0
SW_SWITCHED_ON: Final = 1 << 1
SW_OPERATION_ENABLED: Final = 1 << 2
SW_FAULT: Final = 1 << 3
SW_VOLTAGE_ENABLED: Final = 1 << 4
SW_QUICK_STOP: Final = 1 << 5  #: 0 = quick stop active
SW_SWITCH_ON_DISABLED: Final = 1 << 6
SW_WARNING: Final = 1 << 7
SW_REMOTE: Final = 1 << 9
SW_TARGET_REACHED: Final = 1 << 10
SW_INTERNAL_LIMIT: Final = 1 << 11
SW_CSV_FOLLOWS: Final = 1 << 12  #: CSV: the drive follows the target (PV: speed = 0)

#: (mask, value) per state, CiA 402 table; first match wins
_DECODE: Final = (
    (0x4F, 0x00, DriveState.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, DriveState.SWITCH_ON_DISABLED),
    (0x6F, 0x21, DriveState.READY_TO_SWITCH_ON),
    (0x6F, 0x23, DriveState.SWITCHED_ON),
    (0x6F, 0x27, DriveState.OPERATION_ENABLED),
    (0x6F, 0x07, DriveState.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, DriveState.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, DriveState.FAULT),
)


def decode_by_table(sw: int) -> DriveState:
    """The power state in statusword ``sw`` by the CiA 402 table (first match); UNKNOWN for a
    bit pattern no state has."""
    for mask, value, state in _DECODE:
        if sw & mask == value:
            return state
    return DriveState.UNKNOWN


#: every mask of the table lies within 0x6F: the state of each of its bit patterns, decoded once
_STATE_OF_BITS: Final = tuple(decode_by_table(bits) for bits in range(0x70))


def decode_statusword(sw: int) -> DriveState:
    """The power state in statusword ``sw`` (:func:`decode_by_table`, looked up: every cycle)."""
    return _STATE_OF_BITS[sw & 0x6F]


# ---- controlword -----------------------------------------------------------------------------------
CW_SHUTDOWN: Final = 0x0006  #: transitions 2, 6, 8
CW_SWITCH_ON: Final = 0x0007  #: transition 3 (and 5: disable operation)
CW_ENABLE_OPERATION: Final = 0x000F  #: transitions 4, 16 (and 3+4 from READY TO SWITCH ON)
CW_DISABLE_VOLTAGE: Final = 0x0000  #: transitions 7, 9, 10, 12
CW_QUICK_STOP: Final = 0x0002  #: transitions 7, 10, 11
CW_FAULT_RESET: Final = 0x0080  #: transition 15 on the 0 -> 1 edge of bit 7


class OpMode(enum.IntEnum):
    """Modes of operation (0x6060) this driver uses."""

    PROFILE_VELOCITY = 3
    CYCLIC_SYNC_VELOCITY = 9

    @property
    def supported_bit(self) -> int:
        """The bit of this mode in 0x6502 supported drive modes."""
        return {3: 1 << 2, 9: 1 << 8}[int(self)]


class Goal(enum.Enum):
    """What the driver wants from the drive."""

    ENABLED = "enabled"  #: OPERATION ENABLED, following the target
    STOPPED = "stopped"  #: quick stop, then voltage off (SWITCH ON DISABLED)
    DISABLED = "disabled"  #: voltage off at once


#: the members next_controlword compares against, as module constants: it runs every cycle, and
#: reading a member through its Enum class costs ~0.6 us on Python 3.11 (a global ~20 ns)
_FAULT = DriveState.FAULT
_FAULT_REACTION_ACTIVE = DriveState.FAULT_REACTION_ACTIVE
_NOT_READY_TO_SWITCH_ON = DriveState.NOT_READY_TO_SWITCH_ON
_SWITCH_ON_DISABLED = DriveState.SWITCH_ON_DISABLED
_QUICK_STOP_ACTIVE = DriveState.QUICK_STOP_ACTIVE
_OPERATION_ENABLED = DriveState.OPERATION_ENABLED
_ENABLED, _STOPPED = Goal.ENABLED, Goal.STOPPED


def next_controlword(state: DriveState, goal: Goal, fault_reset: bool = False) -> int:
    """The controlword that moves a drive in ``state`` one step towards ``goal``.

    Pure and non-blocking. ``fault_reset`` asks for the reset edge: a drive in FAULT gets
    ``CW_FAULT_RESET`` (the caller sends ``CW_DISABLE_VOLTAGE`` the cycle before, so bit 7 rises).
    A drive in FAULT is never reset unless asked, and never re-enabled in the same step.
    """
    if state is _FAULT:
        return CW_FAULT_RESET if fault_reset else CW_DISABLE_VOLTAGE
    if state is _FAULT_REACTION_ACTIVE or state is _NOT_READY_TO_SWITCH_ON:
        return CW_DISABLE_VOLTAGE  # automatic transitions; nothing to command
    if goal is _ENABLED:
        if state is _SWITCH_ON_DISABLED:
            return CW_SHUTDOWN  # 2
        if state is _QUICK_STOP_ACTIVE:
            return CW_DISABLE_VOLTAGE  # 12; re-enabling from quick stop goes through SOD
        return CW_ENABLE_OPERATION  # 3+4 from RTSO, 4 from SO, hold in OE
    if goal is _STOPPED:
        if state is _OPERATION_ENABLED or state is _QUICK_STOP_ACTIVE:
            return CW_QUICK_STOP  # 11, then hold until the drive has stopped
        return CW_DISABLE_VOLTAGE  # 7, 10 (nothing is moving)
    return CW_DISABLE_VOLTAGE  # 9, 7, 10, 12


def is_safe(state: DriveState) -> bool:
    """Power stage off or stopping under the drive's own control (no set-point followed)."""
    return state in (DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON,
                     DriveState.SWITCHED_ON, DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT,
                     DriveState.NOT_READY_TO_SWITCH_ON)
