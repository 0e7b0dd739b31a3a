"""Pacers on a fake clock: absolute deadlines, the spin tail, skipping missed periods keeping the
phase, overrun counts; the hardware-paced pacer on scripted SYNCs. Nothing sleeps."""

from __future__ import annotations

import time
from collections import deque

import pytest

from agc_rt.cycle.timing import (
    HardwarePacedPacer,
    PeriodicPacer,
    SteppedPacer,
    absolute_sleeper,
)
from agc_rt.errors import CommTimeout
from agc_rt.types import SyncEvent

T_NS = 1_000_000  # 1 ms
SPIN_NS = 100_000
T0 = 5_000_000_000


class FakeClock:
    """Monotonic ns that advances ``step`` per read (so a busy-wait ends) and jumps on sleeps."""

    def __init__(self, step: int = 50) -> None:
        self.now = T0
        self.step = step
        self.sleeps: list[int] = []
        self.oversleep: deque[int] = deque()  #: extra ns per sleep (wake-up latency)

    def clock(self) -> int:
        self.now += self.step
        return self.now

    def sleep_until(self, deadline: int) -> None:
        self.sleeps.append(deadline)
        self.now = max(self.now, deadline) + (self.oversleep.popleft() if self.oversleep else 0)

    def work(self, ns: int) -> None:
        """Compute time, or the host taking the CPU away, between two ticks."""
        self.now += ns


def pacer(fake: FakeClock) -> PeriodicPacer:
    return PeriodicPacer(T_NS * 1e-9, SPIN_NS * 1e-9, clock_ns=fake.clock,
                         sleep_until=fake.sleep_until)


def test_stepped_pacer_is_virtual_time() -> None:
    p = SteppedPacer(1e-3)
    ticks = [p.start()] + [p.next() for _ in range(3)]
    assert [(t.seq, t.t, t.dt, t.lateness, t.missed) for t in ticks] == [
        (k, k * 1e-3, 1e-3, 0.0, 0) for k in range(4)]


def test_deadlines_are_absolute_whatever_the_compute_time() -> None:
    fake = FakeClock()
    p = pacer(fake)
    p.start()
    t_start = fake.now
    wake_times = []
    for k in range(1, 51):
        fake.work(300_000 + 7_919 * (k % 5))  # uneven compute, always < period - spin
        tick = p.next()
        wake_times.append(fake.now)
        assert (tick.seq, tick.missed) == (k, 0)
        assert tick.t == pytest.approx(k * 1e-3)
    # each sleep aims at deadline - spin on the grid from the start; no drift accumulates
    assert fake.sleeps == [t_start + k * T_NS - SPIN_NS for k in range(1, 51)]
    for k, woke in enumerate(wake_times, start=1):
        assert 0 <= woke - (t_start + k * T_NS) <= fake.step  # the spin ends at the deadline


def test_busy_wait_absorbs_an_early_wake_and_a_late_wake_is_measured() -> None:
    fake = FakeClock()
    p = pacer(fake)
    p.start()
    fake.oversleep.extend([60_000, 130_000])  # 40 us early of the deadline, then 30 us after it
    first, second = p.next(), p.next()
    assert first.lateness <= fake.step * 1e-9
    assert second.lateness == pytest.approx(30e-6, abs=2 * fake.step * 1e-9)
    assert second.missed == 0 and p.overruns == 0


def test_an_overrun_skips_whole_periods_and_keeps_the_phase() -> None:
    fake = FakeClock()
    p = pacer(fake)
    p.start()
    t_start = fake.now
    p.next()  # at 1 ms
    fake.work(3 * T_NS + T_NS // 2)  # the host takes the CPU away until 4.5 ms
    late = p.next()  # the deadlines at 2 and 3 ms are gone: run the 4 ms cycle now
    assert (late.seq, late.missed) == (4, 2)
    assert late.dt == pytest.approx(3e-3) and late.t == pytest.approx(4e-3)
    assert late.lateness == pytest.approx(0.5e-3, abs=1e-6)  # from the newest deadline gone
    assert (p.overruns, p.missed) == (1, 2)
    after = p.next()  # back on the original grid, no burst of catch-up cycles
    assert (after.seq, after.missed) == (5, 0)
    assert fake.sleeps[-1] == t_start + 5 * T_NS - SPIN_NS


def test_a_stall_of_tens_of_milliseconds_is_one_counted_tick() -> None:
    fake = FakeClock()
    p = pacer(fake)
    p.start()
    fake.work(47 * T_NS + 200_000)  # 47.2 ms without the CPU
    tick = p.next()
    assert tick.missed == 46 and tick.seq == 47 and tick.dt == pytest.approx(47e-3)
    assert (p.overruns, p.missed) == (1, 46)


def test_no_sleep_when_already_inside_the_spin_window() -> None:
    fake = FakeClock()
    p = pacer(fake)
    p.start()
    fake.work(T_NS - SPIN_NS // 2)
    p.next()
    assert fake.sleeps == []


def test_the_absolute_sleeper_returns_at_once_for_a_past_deadline() -> None:
    sleep_until = absolute_sleeper()
    assert sleep_until is not None  # Linux with a libc
    before = time.monotonic_ns()
    sleep_until(before - 1_000_000_000)  # a deadline one second ago: no sleep at all
    assert time.monotonic_ns() >= before


class FakeSync:
    def __init__(self, events: list[SyncEvent | None]) -> None:
        self.events = deque(events)
        self.timeouts: list[float] = []

    def wait_sync(self, timeout: float) -> SyncEvent | None:
        self.timeouts.append(timeout)
        return self.events.popleft()


def test_hardware_paced_pacer_follows_the_sync_and_counts_lost_ones() -> None:
    dt = 1e-3
    base = 1700000000.0  # the source's own clock (socketcan: CLOCK_REALTIME)
    sync = FakeSync([SyncEvent(base, 20e-6), SyncEvent(base + 1.00001e-3, 15e-6),
                     SyncEvent(base + 3.0e-3, 40e-6),  # one SYNC lost
                     None,  # silent for the timeout
                     SyncEvent(base + 7.0e-3, 10e-6)])
    p = HardwarePacedPacer(sync, dt, timeout_periods=3.0)
    ticks = [p.start()] + [p.next() for _ in range(4)]
    assert [(t.seq, t.missed) for t in ticks] == [(0, 0), (1, 0), (3, 1), (6, 2), (7, 0)]
    assert [t.lateness for t in ticks] == pytest.approx([20e-6, 15e-6, 40e-6, 2e-3, 10e-6])
    assert ticks[2].dt == pytest.approx(2e-3)
    assert (p.overruns, p.missed) == (2, 3)
    assert sync.timeouts[1:] == [pytest.approx(3e-3)] * 4


def test_hardware_paced_pacer_drift_does_not_accumulate() -> None:
    dt = 1e-3
    period = dt * (1 + 2e-4)  # the SYNC timer runs 200 ppm slow against nominal
    sync = FakeSync([SyncEvent(k * period) for k in range(5001)])
    p = HardwarePacedPacer(sync, dt)
    p.start()
    ticks = [p.next() for _ in range(5000)]
    assert sum(t.missed for t in ticks) == 0 and ticks[-1].seq == 5000


def test_hardware_paced_pacer_without_a_first_sync_is_a_timeout() -> None:
    with pytest.raises(CommTimeout, match="no SYNC from the hardware"):
        HardwarePacedPacer(FakeSync([None]), 1e-3).start()
