"""``MemorySink``: keeps every record, event and frame in lists (tests, tuning, summaries)."""

from __future__ import annotations

from typing import Any

from agc_rt.types import CycleRecord


class MemorySink:
    def __init__(self) -> None:
        self.records: list[CycleRecord] = []
        self.events: list[tuple[float, str, str, dict[str, object]]] = []
        self.frames: list[tuple[float, int, bytes, bool]] = []
        self.closed = False

    def put(self, rec: CycleRecord) -> None:
        self.records.append(rec)

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append((t, kind, message, fields))

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool) -> None:
        self.frames.append((t, can_id, bytes(data), is_tx))

    def close(self) -> None:
        self.closed = True


def build_sink(cfg: Any, path: Any = None) -> MemorySink:
    return MemorySink()
