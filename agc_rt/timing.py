"""Pacers: the only code that sleeps. Time is passed into everything else.

* :class:`SteppedPacer` - virtual time, ``t += dt``; lockstep tests and simulations.
* :class:`PeriodicPacer` - absolute deadlines on the monotonic clock; sleeps to just before the
  deadline, then busy-waits the last stretch; after an overrun it skips the periods already gone
  keeping phase (never bursts to catch up) and reports them in ``Tick.missed``.
"""

from __future__ import annotations

import time

from agc_rt.types import Tick


class SteppedPacer:
    """Lockstep virtual time: every ``next()`` advances by exactly one period, instantly."""

    virtual = True

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.seq = 0

    def start(self) -> Tick:
        self.seq = 0
        return Tick(0, 0.0, self.dt)

    def next(self) -> Tick:
        self.seq += 1
        return Tick(self.seq, self.seq * self.dt, self.dt)


class PeriodicPacer:
    """Real time at a fixed rate with absolute deadlines (like ros2_control's sleeping policy)."""

    virtual = False

    def __init__(self, dt: float, spin: float = 2.0e-4) -> None:
        self.dt = dt
        self.period_ns = round(dt * 1e9)
        self.spin_ns = round(spin * 1e9)  #: busy-wait this long before the deadline
        self.t0_ns = 0
        self.seq = 0

    def start(self) -> Tick:
        self.t0_ns = time.monotonic_ns()
        self.seq = 0
        return Tick(0, 0.0, self.dt)

    def next(self) -> Tick:
        deadline = self.t0_ns + (self.seq + 1) * self.period_ns
        now = time.monotonic_ns()
        missed = 0
        if now > deadline:
            # late: skip the whole periods already gone (keeping the phase, never bursting to
            # catch up) and run the newest one at once, with its lateness measured
            missed = (now - deadline) // self.period_ns
            deadline += missed * self.period_ns
        else:
            remaining = deadline - now - self.spin_ns
            if remaining > 0:
                time.sleep(remaining * 1e-9)
            while (now := time.monotonic_ns()) < deadline:
                pass
        self.seq += 1 + missed
        return Tick(self.seq, self.seq * self.dt, self.dt * (1 + missed), (now - deadline) * 1e-9, missed)
