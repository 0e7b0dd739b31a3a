"""Lockstep over CAN on the zero-copy virtual channel: the run python-can's VirtualBus gives.

The simulated mill's handle and the driver's lockstep handles are
:class:`drivers.canbus.ZeroCopyVirtualBus` by default (``hardware.zero_copy``); with
``hardware.zero_copy=false`` they are python-can's own ``VirtualBus``, which deep-copies every
frame. The same step-10um run both ways must be the same run: every frame on the wire (seen by a
third handle from the first SYNC of bring-up on), every frame of the driver's tap, and every
cycle's measurement, command and verdict. The zero-copy run hands one Message object to every
receiver, so it also checks the contract that makes that safe: nobody (driver, mill, canopen)
changes a frame after sending or receiving it.
"""

from __future__ import annotations

from typing import Any, Callable

import can
import pytest

import sim_backend.mill
from agc_rt import bringup
from agc_rt.config import AppConfig
from drivers.canbus import FrameQueue, ZeroCopyVirtualBus
from sim_backend.mill import CopyingLockstepBus, LockstepBus

SETS = ("loop.duration=2.2", "safety.max_following_error=0")


def _fields(msg: can.Message) -> tuple:
    return (msg.arbitration_id, bytes(msg.data), msg.dlc, msg.is_extended_id, msg.is_remote_frame,
            msg.is_error_frame)


class SnapshotQueue(FrameQueue):
    """A listener's queue that keeps each frame with a snapshot of it taken on arrival."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[can.Message, tuple]] = []

    def put(self, msg: can.Message, block: bool = True, timeout: float | None = None) -> None:
        self.seen.append((msg, _fields(msg)))


def _run(cfg: AppConfig, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, SnapshotQueue, Any]:
    """The run, a listener on the mill's channel from its start, and the mill."""
    serve = sim_backend.mill.serve_virtual_bus
    made: dict[str, Any] = {}

    def serve_and_listen(*args: Any) -> Any:
        mill = serve(*args)
        spy = ZeroCopyVirtualBus(channel=mill.bus.channel_id)
        with can.interfaces.virtual.channels_lock:
            queue = SnapshotQueue()
            spy.channel[spy.channel.index(spy.queue)] = queue
            spy.queue = queue
        mill._extra_buses.append(spy)  # noqa: SLF001 -- closed with the mill
        made.update(mill=mill, queue=queue)
        return mill

    monkeypatch.setattr(sim_backend.mill, "serve_virtual_bus", serve_and_listen)
    out = bringup.run_lockstep(cfg)
    return out, made["queue"], made["mill"]


def test_zero_copy_lockstep_gives_python_cans_virtual_bus_run_frame_for_frame(
        can_cfg: Callable[..., AppConfig], monkeypatch: pytest.MonkeyPatch) -> None:
    fast, wire_fast, mill_fast = _run(can_cfg(*SETS, scenario="step-10um"), monkeypatch)
    ref, wire_ref, mill_ref = _run(can_cfg(*SETS, "hardware.zero_copy=false", scenario="step-10um"),
                                   monkeypatch)
    assert isinstance(mill_fast.bus, ZeroCopyVirtualBus)
    assert not isinstance(mill_ref.bus, ZeroCopyVirtualBus)
    assert fast.summary["stopped_by"] == ref.summary["stopped_by"] == "duration"
    cycles = len(fast.records)
    assert cycles == len(ref.records) == 2200
    # every frame on the wire, in order (bring-up SDO, NMT, SYNC, PDOs, heartbeats)
    assert len(wire_fast.seen) > 5 * cycles
    assert [f for _, f in wire_fast.seen] == [f for _, f in wire_ref.seen]
    # the driver's tap and every cycle: what it measured, commanded and decided (each frame
    # also carries its own wall-clock time, which two runs cannot share)
    assert [f._replace(stamp=0.0) for f in fast.sinks[0].frames] == \
        [f._replace(stamp=0.0) for f in ref.sinks[0].frames]
    for a, b in zip(fast.records, ref.records):
        assert (a.tick, a.meas, a.ref, a.raw, a.applied, a.clipped, a.verdict, a.reason) == \
               (b.tick, b.meas, b.ref, b.raw, b.applied, b.clipped, b.verdict, b.reason)
    # the run did something: the piston made the 10 um step
    x_true = [r.meas.x_true for r in fast.records]
    assert abs((x_true[-1] - x_true[0]) - 10e-6) < 0.5e-6
    # frames are immutable by contract: each is as it was when it arrived, after the whole run
    changed = [f for msg, f in wire_fast.seen if _fields(msg) != f]
    assert not changed, f"{len(changed)} frames changed after sending, first {changed[0]}"


def test_zero_copy_is_refused_on_a_real_bus() -> None:
    from agc_rt.config import load
    from agc_rt.errors import ConfigError
    from drivers.cia402 import build_hardware

    cfg = load(["configs/site/stand1.yaml"], ["hardware.zero_copy=false", "log.enabled=false"])
    with pytest.raises(ConfigError, match="hardware.zero_copy: only with hardware.simulate: true"):
        build_hardware(cfg)


def test_the_lockstep_handles_follow_the_mills_transport(channel: str) -> None:
    from agc_rt.model import CylinderParams

    for zero_copy, kind in ((True, LockstepBus), (False, CopyingLockstepBus)):
        with sim_backend.mill.SimulatedMill.virtual(CylinderParams(), f"{channel}-{zero_copy}",
                                                    zero_copy=zero_copy) as mill:
            bus = mill.lockstep_bus()
            assert type(bus) is kind and bus.never_waits
            bus.send(can.Message(arbitration_id=0x000, data=b"\x01\x00", is_extended_id=False))
            assert all(node.nmt == 0x05 for node in mill.nodes)  # served inside send()


def test_the_mill_served_directly_gives_the_run_its_queue_gives(
        can_cfg: Callable[..., AppConfig], monkeypatch: pytest.MonkeyPatch) -> None:
    """With no other handle on the channel the lockstep handle gives its frame to the mill
    itself (no receivers' copy, no queue); a listener on the channel makes every frame go
    through the mill's queue again. Both runs are the same run."""
    served: list[int] = []
    serve = sim_backend.mill.SimulatedMill.serve

    def counting(self: Any, msg: can.Message) -> None:
        served.append(msg.arbitration_id)
        serve(self, msg)

    monkeypatch.setattr(sim_backend.mill.SimulatedMill, "serve", counting)
    cfg = can_cfg("loop.duration=0.6", "safety.max_following_error=0", scenario="step-10um")
    direct = bringup.run_lockstep(cfg)
    n_direct = len(served)
    queued, wire, _ = _run(cfg, monkeypatch)
    assert len(served) == n_direct  # with the listener: not once
    # every cycle's SYNC and RPDO (and the shutdown's) went straight to the mill (bring-up's SDO
    # had a second handle)
    assert served.count(0x080) >= len(direct.records) == 600 and served.count(0x205) >= 600
    assert [f._replace(stamp=0.0) for f in direct.sinks[0].frames] == \
        [f._replace(stamp=0.0) for f in queued.sinks[0].frames]
    assert len(direct.sinks[0].frames) > 5 * 600
    for a, b in zip(direct.records, queued.records, strict=True):
        assert (a.tick, a.meas, a.ref, a.raw, a.applied, a.clipped, a.verdict, a.reason) == \
               (b.tick, b.meas, b.ref, b.raw, b.applied, b.clipped, b.verdict, b.reason)
    assert len(wire.seen) > 5 * 600
