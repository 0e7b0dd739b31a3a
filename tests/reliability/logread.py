"""Reading a run's MCAP log back for the reliability checks (agc_rt's tolerant reader)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from agc_rt.datalog import logtools
from agc_rt.datalog.reader import LogScan, decode_event


def cycles_and_events(path: Path) -> tuple[list[dict[str, Any]], list[Any]]:
    """Every ``/agc/cycle`` message (decoded) and every ``/agc/events`` event, in file order."""
    with LogScan(path) as scan:
        cycles = [c for _, c in logtools.cycle_dicts(scan)]
    with LogScan(path) as scan:
        events = [decode_event(m.data) for m in scan.messages()
                  if scan.topic(m.channel_id) == "/agc/events"]
    return cycles, events


def finished(path: Path) -> bool:
    """The file has its footer and summary (``mcap``'s own seeking reader accepts it)."""
    with open(path, "rb") as f:
        try:
            return make_reader(f).get_summary() is not None
        except Exception:  # no footer: a killed writer's file
            return False
