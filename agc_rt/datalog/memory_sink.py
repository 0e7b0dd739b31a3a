"""``MemorySink``: keeps every record, event and CAN frame in lists (tests, tuning, replay)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

from agc_rt.types import CycleRecord


class Event(NamedTuple):
    """A low-rate event as the loop reported it (a tuple: ``t, kind, message, fields``)."""

    t: float  #: [s] cycle time of the event
    kind: str  #: lifecycle, trip, error, overrun, log, ...
    message: str
    fields: dict[str, Any]


class Frame(NamedTuple):
    """One CAN frame seen or sent by the driver."""

    t: float  #: [s] on the cycle timebase
    can_id: int
    data: bytes
    is_tx: bool
    stamp: float = math.nan  #: [s, Unix epoch] the frame's own receive/send time (NaN: unknown)
    flags: int = 0  #: agc_rt.interfaces.FRAME_EXTENDED | FRAME_REMOTE | FRAME_ERROR


_tuple_new = tuple.__new__


class MemorySink:
    """A :class:`~agc_rt.interfaces.CycleSink` that holds everything in memory. Never drops."""

    def __init__(self) -> None:
        self.records: list[CycleRecord] = []
        self.events: list[Event] = []
        self.frames: list[Frame] = []
        self.closed = False

    def put(self, rec: CycleRecord) -> None:
        self.records.append(rec)

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append(Event(t, kind, message, dict(fields)))

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool,
                  stamp: float = math.nan, flags: int = 0) -> None:
        # Frame(...) itself, without NamedTuple's keyword-handling __new__ (several per cycle)
        self.frames.append(_tuple_new(Frame, (t, can_id, bytes(data), is_tx, stamp, flags)))

    def close(self) -> None:
        self.closed = True


def build_sink(cfg: Any, path: Path | str | None = None) -> MemorySink:
    """Registry factory (``sink: memory``); the config and path are not needed."""
    return MemorySink()
