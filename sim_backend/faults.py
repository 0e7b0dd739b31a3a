"""Fault injection for the simulated mill: what goes wrong, on which node, from when to when.

A :class:`FaultPlan` is a list of :class:`Fault` records on the simulation clock (seconds since the
first SYNC; in lockstep that is SYNC count x period, so a fault hits the same cycle on every run).
The mill asks the plan, frame by frame and SYNC by SYNC, what is active. Kinds:

=================  ==============================================================================
``drop``           the node's frames of the given kinds vanish (``kinds``: tpdo, heartbeat, emcy,
                   sdo, all)
``delay``          the node's TPDOs arrive ``cycles`` SYNC periods late (after the master's window)
``corrupt``        the node's TPDOs are damaged: ``mode`` truncate (one byte short), extend (one
                   byte long) or garbage (seeded random bytes of the right length)
``heartbeat_stop`` the node stops producing heartbeats
``drive_fault``    the drive enters FAULT REACTION ACTIVE -> FAULT with EMCY ``code``
``sensor_stuck``   the sensor repeats its last value; with ``emcy`` it says so (EMCY 0xFF02)
``out_of_range``   the sensor reports ``value`` [SI] on ``channel`` with its status bit and EMCY
                   0xFF01 (a transducer over its range, or an open circuit)
``bus_off``        the bus fails: an error frame (CAN_ERR_BUSOFF) reaches the master, then no frame
                   passes either way until ``stop`` (the SYNC still clocks the plant)
``misreport``      the node answers SDO reads of ``index:subindex`` with ``value`` (a device that
                   answers wrongly at bring-up)
=================  ==============================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator, Literal

FaultKind = Literal["drop", "delay", "corrupt", "heartbeat_stop", "drive_fault", "sensor_stuck",
                    "out_of_range", "bus_off", "misreport"]
FrameKind = Literal["tpdo", "heartbeat", "emcy", "sdo", "all"]

KINDS: tuple[str, ...] = ("drop", "delay", "corrupt", "heartbeat_stop", "drive_fault",
                          "sensor_stuck", "out_of_range", "bus_off", "misreport")


@dataclass(frozen=True)
class Fault:
    """One fault. ``node`` is a node name of the mill ("drive", "encoder", "pressure") or ""."""

    kind: FaultKind
    node: str = ""
    start: float = 0.0  #: [s] simulation time it begins
    stop: float = math.inf  #: [s] simulation time it ends (inf: never)
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"fault kind {self.kind!r}: choose one of {KINDS}")
        if not self.stop > self.start:
            raise ValueError(f"fault {self.kind}: stop ({self.stop}) must be after start ({self.start})")

    def active(self, t: float) -> bool:
        return self.start <= t + 1e-12 < self.stop

    def get(self, key: str, default: Any = None) -> Any:
        return self.params.get(key, default)


class FaultPlan:
    """The mill's faults. ``add`` returns the fault so a test can ``remove`` it again."""

    def __init__(self, faults: list[Fault] | None = None) -> None:
        self.faults: list[Fault] = list(faults or [])

    def add(self, fault: Fault) -> Fault:
        self.faults.append(fault)
        return fault

    def remove(self, fault: Fault) -> None:
        self.faults.remove(fault)

    def clear(self) -> None:
        self.faults.clear()

    def active(self, kind: str, node: str, t: float) -> Iterator[Fault]:
        """The active faults of ``kind`` on ``node`` (or on every node, for ``node=""`` faults)."""
        if not self.faults:
            return
        for f in self.faults:
            if f.kind == kind and (f.node == node or f.node == "") and f.active(t):
                yield f

    def first(self, kind: str, node: str, t: float) -> Fault | None:
        if not self.faults:  # the common case, asked several times per SYNC
            return None
        return next(self.active(kind, node, t), None)

    def drops(self, node: str, frame: str, t: float) -> bool:
        if not self.faults:
            return False
        for f in self.active("drop", node, t):
            kinds = f.get("kinds", ("all",))
            if "all" in kinds or frame in kinds:
                return True
        return False

    def misreported(self, node: str, index: int, subindex: int, t: float) -> Any:
        """The wrong SDO answer injected for ``node``'s object ``index:subindex`` at ``t``, or
        None (answer truthfully)."""
        if not self.faults:
            return None
        for f in self.active("misreport", node, t):
            if f.get("index") == index and f.get("subindex") == subindex:
                return f.get("value")
        return None

    def __bool__(self) -> bool:
        return bool(self.faults)
