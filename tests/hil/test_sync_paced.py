"""Cycles paced by SYNC (``loop.pacer: hardware``), in process: the simulated mill serves its
virtual channel from its own thread and the loop wakes on the SYNC of the configured producer,
the master's own SYNC thread or the drive (0x1005 bit 30). Real time at 250 Hz for about a
second; host timing is measured and printed, never asserted.

The loop runs as agc-run runs it: on a thread of its own that takes ``loop.rt.priority``
(SCHED_FIFO 50) before bring-up, so that the threads bring-up starts (the master's heartbeat and
SYNC, the mill's) inherit it and the host's other work cannot starve them; only the scheduling
step is taken (mlockall and the rest would outlive the test in this process)."""

from __future__ import annotations

import os
import threading
from typing import Any, Callable

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.timing import HardwarePacedPacer
from agc_rt.daemon import rt
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.errors import ConfigError
from agc_rt.types import DriveState, Health
from drivers.cia402 import Cia402Hardware, build_hardware
from sim_backend.mill import SimulatedMill
from sim_backend.nodes import DriveState as SimDriveState

#: timing is the subject: run alone after the parallel suite (README), not beside a busy worker
pytestmark = pytest.mark.realtime

#: real time on a shared, loaded CI host: 250 Hz, a 3.5 ms window, and watchdogs and limits of
#: 200-250 ms, so that host stalls do not end the run; what is tested is who produces the SYNC
#: and what the loop does
PACED = ("loop.clock=realtime", "loop.pacer=hardware", "loop.rate_hz=250",
         "controller.kind=pid", "reference.kind=hold", "safety.max_following_error=0",
         "safety.max_stale_cycles=50",
         "hardware.master.sync_window_us=3500", "hardware.sync.lost_periods=50",
         "hardware.drive.master_heartbeat_timeout_ms=250",
         "hardware.nodes.drive.heartbeat_timeout_ms=250",
         "hardware.nodes.encoder.heartbeat_timeout_ms=250",
         "hardware.nodes.pressure.heartbeat_timeout_ms=250")


def run_paced(cfg: AppConfig, duration: float,
              on_tick: Callable[[Any, SimulatedMill], None] | None = None
              ) -> tuple[Any, MemorySink, Cia402Hardware, SimulatedMill, rt.RtReport]:
    sink = MemorySink()
    hw = build_hardware(cfg, sink.put_frame)
    pacer = bringup.make_pacer(cfg, hw)
    assert isinstance(pacer, HardwarePacedPacer)
    mills: list[SimulatedMill] = []

    def tick(rec: Any) -> None:
        if not mills:
            mills.append(hw.simulator)
            hw.simulator.record = True
        if on_tick is not None:
            on_tick(rec, mills[0])

    loop = ControlLoop(hw, bringup.make_controller(cfg), bringup.make_reference(cfg), sink,
                       pacer, cfg.limits, cfg.safety, on_tick=tick)
    results: list[Any] = []

    def run() -> None:  # as agc-run: the priority first, then bring-up and the cycles
        results.append(rt.schedule(cfg.loop.rt))
        try:
            results.append(loop.run(duration))
        except BaseException as err:  # noqa: BLE001 - raised again on the test's thread
            results.append(err)

    runner = threading.Thread(target=run, name="loop")
    try:
        runner.start()
        runner.join()
    finally:
        hw.close()
    setup, result = results
    if isinstance(result, BaseException):
        raise result
    return result, sink, hw, mills[0], setup


def policies(names: tuple[str, ...]) -> dict[str, list[int]]:
    """[policy, priority] of each running thread of this process whose name starts with one of
    ``names``."""
    return {t.name: [os.sched_getscheduler(t.native_id), os.sched_getparam(t.native_id).sched_priority]
            for t in threading.enumerate()
            if t.native_id is not None and t.name.startswith(names)}


@pytest.mark.parametrize("producer", ["master", "node"])
def test_the_loop_runs_on_the_producers_sync(can_cfg: Callable[..., AppConfig],
                                              producer: str) -> None:
    cfg = can_cfg(*PACED, f"hardware.sync.producer={producer}")
    seen: list[dict[str, list[int]]] = []

    def look(rec: Any, mill: SimulatedMill) -> None:
        if not seen and rec.tick.t >= 0.1:
            seen.append(policies(("Cyclic send task for 0x701", "SYNC producer", "SimulatedMill")))

    result, sink, hw, mill, setup = run_paced(cfg, 1.0, look)
    records = sink.records
    # the bus timing threads bring-up started run at the loop's priority: the master's
    # heartbeat (python-can's send_periodic thread), the mill's thread and the master's SYNC
    names = {"Cyclic send task for 0x701", "SimulatedMill"} | (
        {"SYNC producer"} if producer == "master" else set())
    assert set(seen[0]) == names, seen
    if setup.refused:  # the host has no SCHED_FIFO for us: the run depends on its load
        print(f"real-time setup refused here: {setup.refused}")
    else:
        assert setup.applied == ["scheduling: SCHED_FIFO 50"]
        assert all(p == [os.SCHED_FIFO, 50] for p in seen[0].values()), seen
    assert result.stopped_by == "duration" and result.trips == [], result.trips
    assert {r.meas.drive for r in records} == {DriveState.OPERATION_ENABLED}
    assert not any(r.meas.health & Health.SYNC_LOST for r in records)
    report = hw.link_report()
    if producer == "node":
        # every SYNC the mill acted on was the drive's own: the master sent none
        assert report["sync_producer"] == "node drive"
        assert mill.syncs_produced == mill.sync_count > 0
    else:
        assert report["sync_producer"] == "master (thread)"
        assert mill.syncs_produced == 0 and mill.sync_count > 0
    # each cycle of the link (the loop's and the shutdown's) woke on one SYNC, or on none
    # within the pacer's timeout; the first SYNC came before the counts started
    woke = report["syncs"] - report["superseded"] + report["timeouts"] + 1
    assert report["cycles"] == woke, report
    # a TPDO cannot arrive before the SYNC it answers: the measured latency is never negative
    lat = list(hw.link.timing.latency)
    assert lat and min(lat) >= 0.0
    # what the master schedules is on record as sent, at the times it went out on the bus
    # (received back from the scheduler's handle): its heartbeat, and its SYNC when it produces
    beats = [f.stamp for f in sink.frames if f.can_id == 0x701]
    assert beats and all(f.is_tx for f in sink.frames if f.can_id == 0x701)
    assert all(b > a for a, b in zip(beats, beats[1:]))
    syncs = [f for f in sink.frames if f.can_id == 0x080]
    assert syncs and all(f.is_tx == (producer == "master") for f in syncs)
    gaps = sorted(b - a for a, b in zip(beats, beats[1:]))
    print(f"{producer}: master heartbeat gap p50 {gaps[len(gaps) // 2] * 1e3:.1f} ms")
    print(f"{producer}: {len(records)} cycles, missed {sum(r.tick.missed for r in records)}; SYNC period "
          f"{report['period_us']}; SYNC->last TPDO {report['sync_to_last_tpdo_us']} us")


def test_a_silent_sync_producer_trips_to_a_safe_state(can_cfg: Callable[..., AppConfig]) -> None:
    cfg = can_cfg(*PACED, "hardware.sync.producer=node", "hardware.sync.lost_periods=15")
    silenced: list[float] = []

    def silence(rec: Any, mill: SimulatedMill) -> None:
        if rec.tick.t >= 0.3 and not silenced:
            mill.silence_sync()  # the producer fails; the drive itself lives on
            silenced.append(rec.tick.t)

    result, sink, hw, mill, _ = run_paced(cfg, 3.0, silence)
    records = sink.records
    assert [t.rule for t in result.trips] == ["sync_lost"], result.trips
    assert "SYNC lost" in result.trip
    trip_t = result.trips[0].t
    assert silenced and trip_t > silenced[0]
    after = [r for r in records if r.tick.t >= trip_t]
    assert after and all(r.applied.omega == 0.0 and not r.applied.enable for r in after)
    # the shutdown could not wait for a SYNC: the master sent them, the drive stopped and
    # switched off (the mill's own record of its last SYNC)
    noted = [e.message for e in sink.events] + [text for _, text in hw.link.events]
    assert any("sends the SYNCs of the drive's shutdown" in m for m in noted), noted
    last = mill.history[-1]
    assert last.drive is SimDriveState.SWITCH_ON_DISABLED and last.u == 0.0, last
    print(f"silenced at {silenced[0]:.3f} s, trip at {trip_t:.3f} s: {result.trip}")


@pytest.mark.parametrize(("sets", "message"), [
    (("loop.clock=realtime", "hardware.sync.producer=node"),
     "hardware.sync.producer: node needs loop.pacer: hardware"),
    (("loop.clock=realtime", "loop.pacer=hardware", "hardware.sync.producer=node",
      "hardware.sync.node=gearbox"), "hardware.sync.node: no node 'gearbox'"),
    (("hardware.sync.lost_periods=1",), "hardware.sync.lost_periods: must be >= 2"),
    (("hardware.sync.node=drive",), "hardware.sync.node: only with hardware.sync.producer: node"),
    (("hardware.sync.producer=drive",), "hardware.sync.producer"),
], ids=["node-without-hardware-pacer", "unknown-node", "lost-periods", "node-without-producer",
        "unknown-producer"])
def test_a_bad_sync_section_is_refused(can_cfg: Callable[..., AppConfig], sets: tuple[str, ...],
                                       message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build_hardware(can_cfg(*sets)).close()
