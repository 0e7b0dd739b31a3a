"""The CiA 402 state machine: statusword decoding and the non-blocking controlword chooser,
checked against the state table of CiA 402-2 written out here (not the simulator's code)."""

from __future__ import annotations

import pytest

from agc_rt.types import DriveState as S
from drivers.canopen.cia402 import Goal, decode_by_table, decode_statusword, next_controlword

# (statusword bits 0-6 with noise in the don't-care bits, state)
STATUS = [(0x0000, S.NOT_READY_TO_SWITCH_ON), (0x0040, S.SWITCH_ON_DISABLED),
          (0x0060, S.SWITCH_ON_DISABLED), (0x0021, S.READY_TO_SWITCH_ON),
          (0x0033, S.SWITCHED_ON), (0x1237, S.OPERATION_ENABLED), (0x0217, S.QUICK_STOP_ACTIVE),
          (0x001F, S.FAULT_REACTION_ACTIVE), (0x0008, S.FAULT), (0x0228, S.FAULT),
          (0x0027 | 0x0040, S.UNKNOWN)]  # no state has this pattern


@pytest.mark.parametrize(("sw", "state"), STATUS)
def test_decode_statusword(sw: int, state: S) -> None:
    assert decode_statusword(sw) is state
    assert decode_by_table(sw) is state


def test_the_looked_up_state_is_the_tables_for_every_statusword() -> None:
    assert all(decode_statusword(sw) is decode_by_table(sw) for sw in range(1 << 16))


def _textbook(state: S, cw: int) -> S:
    """CiA 402-2 transitions 2-12, 15 (option 5..8 not assumed, so no 16)."""
    dv = not cw & 0x02
    qs = bool(cw & 0x02) and not cw & 0x04
    shutdown = cw & 0x87 == 0x06
    on = cw & 0x8F == 0x07
    en = cw & 0x8F == 0x0F
    table = {
        S.SWITCH_ON_DISABLED: [(shutdown, S.READY_TO_SWITCH_ON)],
        S.READY_TO_SWITCH_ON: [(dv or qs, S.SWITCH_ON_DISABLED), (on, S.SWITCHED_ON),
                               (en, S.OPERATION_ENABLED)],
        S.SWITCHED_ON: [(dv or qs, S.SWITCH_ON_DISABLED), (shutdown, S.READY_TO_SWITCH_ON),
                        (en, S.OPERATION_ENABLED)],
        S.OPERATION_ENABLED: [(dv, S.SWITCH_ON_DISABLED), (qs, S.QUICK_STOP_ACTIVE),
                              (shutdown, S.READY_TO_SWITCH_ON), (on, S.SWITCHED_ON)],
        S.QUICK_STOP_ACTIVE: [(dv, S.SWITCH_ON_DISABLED)],
        S.FAULT: [(bool(cw & 0x80), S.SWITCH_ON_DISABLED)],
    }
    for cond, nxt in table.get(state, []):
        if cond:
            return nxt
    return state


@pytest.mark.parametrize("start", [S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON,
                                   S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE])
def test_enable_reaches_operation_enabled_in_few_steps(start: S) -> None:
    state, steps = start, 0
    while state is not S.OPERATION_ENABLED:
        state = _textbook(state, next_controlword(state, Goal.ENABLED))
        steps += 1
        assert steps <= 3
    assert _textbook(state, next_controlword(state, Goal.ENABLED)) is S.OPERATION_ENABLED  # holds


def test_stop_goes_through_quick_stop_and_disable_switches_off() -> None:
    assert _textbook(S.OPERATION_ENABLED, next_controlword(S.OPERATION_ENABLED, Goal.STOPPED)) \
        is S.QUICK_STOP_ACTIVE
    assert next_controlword(S.QUICK_STOP_ACTIVE, Goal.STOPPED) == 0x0002  # hold while stopping
    assert _textbook(S.QUICK_STOP_ACTIVE, next_controlword(S.QUICK_STOP_ACTIVE, Goal.DISABLED)) \
        is S.SWITCH_ON_DISABLED
    for s in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED):
        assert _textbook(s, next_controlword(s, Goal.DISABLED)) is S.SWITCH_ON_DISABLED


def test_fault_is_reset_only_on_request_and_never_re_enabled_at_once() -> None:
    assert next_controlword(S.FAULT, Goal.ENABLED) & 0x80 == 0
    cw = next_controlword(S.FAULT, Goal.ENABLED, fault_reset=True)
    assert cw == 0x0080
    assert _textbook(S.FAULT, cw) is S.SWITCH_ON_DISABLED
    assert next_controlword(S.FAULT_REACTION_ACTIVE, Goal.ENABLED, fault_reset=True) == 0x0000
