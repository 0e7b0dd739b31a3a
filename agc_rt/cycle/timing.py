"""Pacers: the only code that sleeps. Time is passed into everything else.

* :class:`SteppedPacer` - virtual time, ``t += dt``; lockstep tests and simulations.
* :class:`PeriodicPacer` - absolute deadlines ``t0 + k T`` on CLOCK_MONOTONIC. It sleeps with
  ``clock_nanosleep(TIMER_ABSTIME)`` (through ctypes: ``time.sleep`` only takes a relative
  interval) to ``spin`` before the deadline, then busy-waits the last stretch, because a wake-up
  from a sleep is tens of microseconds late on a stock kernel and the busy-wait is not. After an
  overrun it skips the periods already gone, keeping the phase (never bursting to catch up, the
  ros2_control policy), and reports them in ``Tick.missed``.
* :class:`HardwarePacedPacer` - the cycle follows a SYNC timed by someone else (a kernel CAN_BCM
  timer on socketcan): it blocks in ``source.wait_sync()`` and derives sequence numbers and
  missed cycles from the SYNC instants.

Wake-up lateness is measured on every tick (``Tick.lateness``); the loop measures compute time.
Both clocks and the sleep are injectable, so the pacing logic is tested with a fake clock.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from typing import Callable

from agc_rt.errors import CommTimeout
from agc_rt.interfaces import SyncSource
from agc_rt.types import Tick

_CLOCK_MONOTONIC = 1  #: <time.h>; the clock time.monotonic_ns() reads on Linux
_TIMER_ABSTIME = 1
_EINTR = 4

ClockNs = Callable[[], int]
SleepUntil = Callable[[int], None]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def absolute_sleeper() -> SleepUntil | None:
    """``sleep_until(deadline_ns)`` on CLOCK_MONOTONIC with TIMER_ABSTIME, or None without libc.

    An interrupting signal (EINTR) resumes the same absolute sleep after Python ran its handler.
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.clock_nanosleep
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    ts = _Timespec()
    ref = ctypes.byref(ts)

    def sleep_until(deadline_ns: int) -> None:
        ts.tv_sec, ts.tv_nsec = divmod(deadline_ns, 1_000_000_000)
        while fn(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ref, None) == _EINTR:
            pass  # the signal handler has run between the two calls

    return sleep_until


def relative_sleeper(clock_ns: ClockNs = time.monotonic_ns) -> SleepUntil:
    """The portable fallback: ``time.sleep`` of the time left (a few us less exact)."""

    def sleep_until(deadline_ns: int) -> None:
        left = deadline_ns - clock_ns()
        if left > 0:
            time.sleep(left * 1e-9)

    return sleep_until


class SteppedPacer:
    """Lockstep virtual time: every ``next()`` advances by exactly one period, instantly."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.seq = 0
        self.overruns = 0
        self.missed = 0

    def start(self) -> Tick:
        self.seq = 0
        return Tick(0, 0.0, self.dt)

    def next(self) -> Tick:
        self.seq += 1
        return Tick(self.seq, self.seq * self.dt, self.dt)


class PeriodicPacer:
    """Real time at a fixed rate with absolute deadlines.

    :param dt: [s] period.
    :param spin: [s] busy-wait this long before each deadline (0: sleep only).
    :param clock_ns: the monotonic clock in ns (injectable for tests).
    :param sleep_until: ``f(deadline_ns)`` sleeping until that instant of ``clock_ns``; default
        ``clock_nanosleep`` with TIMER_ABSTIME, else ``time.sleep``.
    """

    def __init__(self, dt: float, spin: float = 1.0e-4, *, clock_ns: ClockNs = time.monotonic_ns,
                 sleep_until: SleepUntil | None = None) -> None:
        self.dt = dt
        self.period_ns = round(dt * 1e9)
        self.spin_ns = round(spin * 1e9)
        self.clock_ns = clock_ns
        if sleep_until is None:
            sleep_until = absolute_sleeper() if clock_ns is time.monotonic_ns else None
            sleep_until = sleep_until or relative_sleeper(clock_ns)
        self.sleep_until = sleep_until
        self.t0_ns = 0
        self.seq = 0
        self.overruns = 0  #: ticks that skipped one or more periods
        self.missed = 0  #: periods skipped in total

    def start(self) -> Tick:
        self.t0_ns = self.clock_ns()
        self.seq = self.overruns = self.missed = 0
        return Tick(0, 0.0, self.dt)

    def next(self) -> Tick:
        clock, period = self.clock_ns, self.period_ns
        deadline = self.t0_ns + (self.seq + 1) * period
        wake = deadline - self.spin_ns
        if clock() < wake:
            self.sleep_until(wake)
        now = clock()
        while now < deadline:
            now = clock()
        late = now - deadline
        missed = 0
        if late >= period:
            # the host or the last cycle took whole periods: skip them, keep the phase, and run
            # the newest one now (its lateness is measured from its own deadline)
            missed = late // period
            late -= missed * period
            self.overruns += 1
            self.missed += missed
        self.seq += 1 + missed
        return Tick(self.seq, self.seq * self.dt, self.dt * (1 + missed), late * 1e-9, missed)


class HardwarePacedPacer:
    """Cycles follow the hardware's SYNC (e.g. a CAN_BCM timer), so sampling carries no Python
    jitter; the loop only has to finish within the period.

    The sequence number advances by the number of periods between consecutive SYNC instants
    (rounded), so a lost SYNC shows as ``missed`` and slow clock drift never accumulates. When no
    SYNC comes for ``timeout_periods`` periods the pacer still returns a tick, so the loop runs
    and the supervisor sees the stale data rather than the loop hanging.

    :raises CommTimeout: from :meth:`start` if the first SYNC does not come.
    """

    def __init__(self, source: SyncSource, dt: float, timeout_periods: float = 3.0) -> None:
        self.source, self.dt = source, dt
        self.timeout = timeout_periods * dt
        self.seq = 0
        self.t_last = 0.0
        self.overruns = 0
        self.missed = 0

    def start(self) -> Tick:
        ev = self.source.wait_sync(max(self.timeout, 0.5))
        if ev is None:
            raise CommTimeout(f"no SYNC from the hardware within {max(self.timeout, 0.5):.3g} s")
        self.seq = self.overruns = self.missed = 0
        self.t_last = ev.t
        return Tick(0, 0.0, self.dt, ev.lateness)

    def next(self) -> Tick:
        ev = self.source.wait_sync(self.timeout)
        if ev is None:
            steps = max(1, round(self.timeout / self.dt))
            lateness = self.timeout - self.dt
            self.t_last += steps * self.dt
        else:
            steps = max(1, round((ev.t - self.t_last) / self.dt))
            lateness = ev.lateness
            self.t_last = ev.t
        missed = steps - 1
        if missed:
            self.overruns += 1
            self.missed += missed
        self.seq += steps
        return Tick(self.seq, self.seq * self.dt, self.dt * steps, lateness, missed)
