"""Heartbeat consumer (the master watching each node) and producer (the master's own heartbeat).

canopen keeps only the last heartbeat's timestamp; the timeout logic of CiA 301 0x1016 is ours.
Time is whatever the loop passes in (``Tick.t``): virtual in lockstep, monotonic in real time.

A node is *lost* when no OPERATIONAL heartbeat came within its timeout, or when, having been
OPERATIONAL, its heartbeat reports another state (a node that reset announces a boot-up). Frames
still in flight from before the NMT start (PRE-OPERATIONAL) are not held against a node.
"""

from __future__ import annotations

import math
from typing import Mapping

from drivers.canopen.nmt import NmtState

_EPS = 1e-9  #: [s] absorbs the float drift of k * dt in virtual time


class HeartbeatMonitor:
    """Per-node heartbeat bookkeeping. ``timeouts``: node id -> [s]."""

    def __init__(self, timeouts: Mapping[int, float]) -> None:
        self.timeouts = dict(timeouts)
        self.last: dict[int, float] = {n: -math.inf for n in self.timeouts}
        self.operational: dict[int, bool] = {n: False for n in self.timeouts}
        self.left: dict[int, NmtState | None] = {n: None for n in self.timeouts}

    def arm(self, t: float) -> None:
        """Start watching at ``t``: each node must be heard from within its timeout of ``t``."""
        for n in self.timeouts:
            self.last[n] = t
            self.operational[n] = False
            self.left[n] = None

    def seen(self, node_id: int, state: NmtState, t: float) -> None:
        if node_id not in self.last:
            return
        if state is NmtState.OPERATIONAL:
            self.last[node_id] = t
            self.operational[node_id] = True
        elif self.operational[node_id] or state is NmtState.BOOT_UP:
            self.left[node_id] = state  # sticky: a node that dropped out stays lost

    def lost(self, t: float) -> list[int]:
        """The nodes that are lost at ``t`` (in node order)."""
        return [n for n, timeout in self.timeouts.items()
                if self.left[n] is not None or t - self.last[n] > timeout + _EPS]

    def any_lost(self, t: float) -> bool:
        """``bool(lost(t))`` (the same test), stopping at the first: asked every cycle."""
        left, last = self.left, self.last
        for n, timeout in self.timeouts.items():
            if left[n] is not None or t - last[n] > timeout + _EPS:
                return True
        return False


class HeartbeatProducer:
    """When the master's own heartbeat is due. It is sent by the control loop itself, so a
    stalled loop falls silent and the drive's consumer heartbeat (0x1016) stops the drive."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.next_t = -math.inf

    def due(self, t: float) -> bool:
        """True (and schedules the next one, keeping phase) when a heartbeat is due at ``t``."""
        if self.period <= 0.0 or t < self.next_t - _EPS:
            return False
        n = self.next_t if math.isfinite(self.next_t) else t
        while n <= t + _EPS:
            n += self.period
        self.next_t = n
        return True
