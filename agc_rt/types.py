"""Records that flow through one control cycle.

Everything is in SI units (m, m/s, Pa, rad/s, s). Raw CAN units never appear here; they live in
``drivers/scaling.py`` only. Records are frozen and slotted: cheap to build, safe to hand to the
logger thread.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, TypeVar

_T = TypeVar("_T")


def _slot_init(cls: type[_T]) -> type[_T]:
    """Give a frozen, slotted dataclass an ``__init__`` that stores each field through its slot's
    descriptor. The one ``dataclass`` writes calls ``object.__setattr__(self, name, value)`` per
    field, which looks the descriptor up every time: 2.1 against 1.2 us for a Measurement, and a
    cycle builds about six of these records. Same signature, defaults and default factories; the
    instances stay frozen (assignment still raises FrozenInstanceError)."""
    namespace: dict[str, Any] = {"_NO_VALUE": object()}
    params, body = [], []
    for k, f in enumerate(dataclasses.fields(cls)):  # type: ignore[arg-type]
        namespace[f"_set{k}"] = cls.__dict__[f.name].__set__
        if f.default is not dataclasses.MISSING:
            namespace[f"_default{k}"] = f.default
            params.append(f"{f.name}=_default{k}")
        elif f.default_factory is not dataclasses.MISSING:
            namespace[f"_factory{k}"] = f.default_factory
            params.append(f"{f.name}=_NO_VALUE")
            body.append(f"    if {f.name} is _NO_VALUE:\n        {f.name} = _factory{k}()")
        else:
            params.append(f.name)
        body.append(f"    _set{k}(self, {f.name})")
    src = f"def __init__(self, {', '.join(params)}):\n" + "\n".join(body) + "\n"
    exec(src, namespace)  # noqa: S102 - source built from the dataclass's field names only
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init  # type: ignore[method-assign]  # replaced on purpose
    return cls


class DriveState(enum.IntEnum):
    """CiA 402 power state machine states, as decoded from the statusword."""

    UNKNOWN = 0
    NOT_READY_TO_SWITCH_ON = 1
    SWITCH_ON_DISABLED = 2
    READY_TO_SWITCH_ON = 3
    SWITCHED_ON = 4
    OPERATION_ENABLED = 5
    QUICK_STOP_ACTIVE = 6
    FAULT_REACTION_ACTIVE = 7
    FAULT = 8


class Health(enum.IntFlag):
    """Facts a ``Hardware.read`` reports about the communication; the supervisor judges them."""

    OK = 0
    STALE_POSITION = 1 << 0  #: no fresh position sample this cycle
    STALE_PRESSURE = 1 << 1  #: no fresh pressure sample this cycle
    STALE_DRIVE = 1 << 2  #: no fresh drive status this cycle
    BAD_FRAME = 1 << 3  #: a frame of the wrong length or content was dropped
    EMCY = 1 << 4  #: an emergency message arrived (code in ``Measurement.emcy_code``)
    HEARTBEAT_LOST = 1 << 5  #: a node's heartbeat timed out
    BUS_ERROR = 1 << 6  #: the CAN controller reported an error (passive, overrun, send failure)
    BUS_OFF = 1 << 7  #: the CAN controller is bus-off
    SENSOR_FAULT = 1 << 8  #: a sensor flagged its own value invalid (out of range, open circuit)
    SYNC_LOST = 1 << 9  #: paced by SYNC: none came from its producer for too long


STALE_ANY = Health.STALE_POSITION | Health.STALE_PRESSURE | Health.STALE_DRIVE


class Verdict(enum.IntEnum):
    """The supervisor's decision for one cycle."""

    OK = 0  #: apply the shaped command
    HOLD = 1  #: hold the last good command this cycle (transient, e.g. one stale sample)
    TRIP = 2  #: go to the safe state and end the active phase
    IDLE = 3  #: not controlling: configured (drive disabled), stopping (ramp to zero) or tripped


@_slot_init
@dataclass(frozen=True, slots=True)
class Tick:
    """One pacer tick."""

    seq: int  #: cycle number, 0 at start, +1 per cycle (skipped cycles still count)
    t: float  #: [s] scheduled cycle time since the loop started
    dt: float  #: [s] time since the previous executed cycle (period x (1 + missed))
    lateness: float = 0.0  #: [s] wake-up time minus scheduled time (0 in lockstep)
    missed: int = 0  #: periods skipped since the previous tick (overruns)


@_slot_init
@dataclass(frozen=True, slots=True)
class Measurement:
    """The newest sample of the plant, in SI units."""

    t: float  #: [s] sample instant (the SYNC)
    x: float  #: [m] cylinder position from stroke start, + = extending, closing the gap
    p_a: float  #: [Pa] cap-side (chamber 1) pressure, absolute
    p_b: float  #: [Pa] rod-side (chamber 2) pressure, absolute
    omega: float  #: [rad/s] measured servo-motor (pump) speed
    drive: DriveState = DriveState.OPERATION_ENABLED  #: decoded CiA 402 state
    age: float = 0.0  #: [s] > 0 when any part of the sample is reused (stale)
    health: Health = Health.OK  #: communication facts for the supervisor
    emcy_code: int = 0  #: last EMCY error code (CiA 301), 0 if none
    x_true: float = math.nan  #: [m] simulation ground truth; NaN on real hardware. Never for control.
    roll_speed: float = math.nan  #: [rad/s] measured work-roll angular speed; NaN if not measured


@_slot_init
@dataclass(frozen=True, slots=True)
class Reference:
    """Desired position and its analytic derivatives (the ARC needs x_d in C^3)."""

    x: float  #: [m]
    v: float = 0.0  #: [m/s]
    a: float = 0.0  #: [m/s^2]
    j: float = 0.0  #: [m/s^3]


@_slot_init
@dataclass(frozen=True, slots=True)
class Command:
    """Motor speed command."""

    omega: float  #: [rad/s] speed set-point for the pump motor
    enable: bool = True  #: False asks the hardware for the safe state (quick stop, disable)


@_slot_init
@dataclass(frozen=True, slots=True)
class CycleRecord:
    """Everything one cycle saw and did; what the logger writes."""

    tick: Tick
    meas: Measurement
    ref: Reference
    raw: Command  #: the controller's unshaped command
    applied: Command  #: what was written to the hardware
    clipped: int  #: limits.Clip flags
    verdict: Verdict
    reason: str  #: why the verdict is not OK ("" when OK)
    diag: Mapping[str, float] = field(default_factory=dict)  #: controller internals
    t_read: float = 0.0  #: [s] duration of hw.read
    t_update: float = 0.0  #: [s] duration of controller.update + shaping + assessment
    t_write: float = 0.0  #: [s] duration of hw.write


@dataclass(frozen=True, slots=True)
class SyncEvent:
    """One SYNC as the hardware saw it."""

    t: float  #: [s] instant of the SYNC on the source's own clock
    lateness: float = 0.0  #: [s] from the SYNC instant until the loop got it
