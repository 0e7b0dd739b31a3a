"""Every frame on record: ``/can/frames`` holds each frame the driver sends and receives (NMT,
SDO, SYNC, PDOs, EMCY, heartbeats, error frames, unknown and extended ids, remote frames) with
its own time and flags, and each export format gives them back to ``can.LogReader``."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import can
import pytest

from agc_rt import bringup
from agc_rt.config import load
from agc_rt.datalog.can_export import export_can
from agc_rt.datalog.memory_sink import Frame, MemorySink
from agc_rt.interfaces import FRAME_ERROR, FRAME_EXTENDED, FRAME_REMOTE

SITE = "configs/site/simulated-can.yaml"
#: frames a foreign node puts on the bus at cycle 5: an id nobody consumes, an extended id, a
#: remote request, an EMCY reset of the drive, and an error frame of the CAN controller
#: (CAN_ERR_CRTL, rx warning)
INJECTED = [can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False),
            can.Message(arbitration_id=0x1ABCDEF0, data=b"\xaa", is_extended_id=True),
            can.Message(arbitration_id=0x124, is_remote_frame=True, dlc=0, is_extended_id=False),
            can.Message(arbitration_id=0x085, data=bytes(8), is_extended_id=False),
            can.Message(arbitration_id=0x004, data=b"\x00\x04" + bytes(6), is_error_frame=True,
                        is_extended_id=False)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 30-cycle lockstep run over CAN with an MCAP log, a memory sink and a handle that hears
    everything on the channel; the foreign frames go out at cycle 5."""
    tmp = tmp_path_factory.mktemp("frames")
    cfg = load([SITE], ["loop.clock=lockstep", "hardware.bus.channel=record-frames",
                        "log.writer=thread"])
    memory = MemorySink()
    asm = bringup.assemble(cfg, sinks=[memory], log_path=tmp / "run.mcap")
    hw = asm.loop.hw
    spy: list[can.BusABC] = []
    make_mill = hw._simulator_factory  # noqa: SLF001 - the wire listener must see bring-up too

    def mill_with_a_listener() -> Any:
        mill = make_mill()
        spy.append(can.Bus(interface="virtual", channel=mill.bus.channel_id, ignore_config=True))
        return mill

    hw._simulator_factory = mill_with_a_listener  # noqa: SLF001

    def inject(rec: Any) -> None:
        if rec.tick.seq == 5:
            for msg in INJECTED:
                spy[0].send(msg)

    asm.loop.on_tick = inject
    asm.loop.run(0.03)
    wire = []
    while (msg := spy[0].recv(0.0)) is not None:
        wire.append(msg)
    spy[0].shutdown()
    return {"memory": memory.frames, "wire": wire, "log": tmp / "run.mcap", "tmp": tmp}


def key(can_id: int, data: bytes, flags: int) -> tuple[int, bytes, int]:
    return can_id, bytes(data), flags


def test_every_frame_on_the_wire_is_on_record(recorded: dict[str, Any]) -> None:
    frames: list[Frame] = recorded["memory"]
    # everything the listener heard, each as often: the master's and the nodes' frames
    heard = Counter(key(m.arbitration_id, m.data, 0) for m in recorded["wire"])
    sent_by_others = Counter(key(m.arbitration_id, m.data, 0) for m in INJECTED)
    on_record = Counter(key(f.can_id, f.data, 0) for f in frames) - sent_by_others
    assert on_record == heard, (on_record - heard, heard - on_record)
    kinds = {f.can_id & 0x780 if not f.flags else f.can_id for f in frames}
    # NMT, SYNC, EMCY, TPDO1..3, RPDO1, SDO both ways, heartbeats: all there
    for cob in (0x000, 0x080, 0x180, 0x200, 0x580, 0x600, 0x700):
        assert cob in kinds, hex(cob)
    by_id = {(f.can_id, f.flags): f for f in frames}
    assert (0x1ABCDEF0, FRAME_EXTENDED) in by_id and (0x124, FRAME_REMOTE) in by_id
    err = by_id[(0x004, FRAME_ERROR)]
    assert err.data[:2] == b"\x00\x04" and not err.is_tx
    assert not by_id[(0x123, 0)].is_tx and by_id[(0x085, 0)].data == bytes(8)
    # every frame has its own time: sent ones their send time, received ones the interface's
    stamps = [f.stamp for f in frames]
    assert all(math.isfinite(s) for s in stamps)
    tx = [f for f in frames if f.is_tx]
    assert {f.can_id for f in tx} >= {0x000, 0x080, 0x205, 0x605, 0x701}
    # a SYNC's TPDOs are answered after it was sent (the lockstep mill answers inside send())
    syncs = [f.stamp for f in frames if f.can_id == 0x080]
    tpdos = [f.stamp for f in frames if f.can_id == 0x185]
    assert len(tpdos) >= 30 and all(any(s <= t for s in syncs) for t in tpdos)


#: formats whose error-frame record has no room for the error class and data (python-can writes
#: and reads an error frame there as just that: id 0, no data)
NO_ERROR_DETAIL = {".asc", ".log"}


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log", ".trc", ".csv"])
def test_the_export_reads_back_identical_with_times_and_flags(recorded: dict[str, Any],
                                                               suffix: str) -> None:
    out = recorded["tmp"] / f"frames{suffix}"
    mine = sorted(recorded["memory"], key=lambda f: f.stamp)
    n, skipped = export_can(recorded["log"], out)
    if suffix == ".trc":  # python-can's TRC has no remote or error frames: left out, counted
        kept = [f for f in mine if not f.flags & (FRAME_REMOTE | FRAME_ERROR)]
        assert skipped == len(mine) - len(kept) == 2
        mine = kept
    back = list(can.LogReader(str(out)))
    assert n == len(mine) == len(back)
    for f, m in zip(mine, back):
        flags = ((FRAME_EXTENDED if m.is_extended_id else 0) | (FRAME_REMOTE if m.is_remote_frame else 0)
                 | (FRAME_ERROR if m.is_error_frame else 0))
        if f.flags & FRAME_ERROR and suffix in NO_ERROR_DETAIL:
            assert m.is_error_frame, (f, m)
        else:
            assert (m.arbitration_id, bytes(m.data), flags) == (f.can_id, f.data, f.flags), (f, m)
        # some formats keep times relative to the file's start (.asc): compare from the first
        assert m.timestamp - back[0].timestamp == pytest.approx(f.stamp - mine[0].stamp,
                                                                abs=1.5e-6), (f, m)
        if suffix != ".csv":  # python-can's CSV has no direction column
            assert m.is_rx == (not f.is_tx), (f, m)


def test_frames_of_older_logs_still_read() -> None:
    from agc_rt.datalog.reader import decode_frame

    old = decode_frame(b'{"t":0.5,"id":2048,"data":"01","tx":false}')  # before stamp and flags
    assert (old.t, old.can_id, old.data, old.is_tx, old.flags) == (0.5, 2048, b"\x01", False,
                                                                     FRAME_EXTENDED)
    assert math.isnan(old.stamp)
    new = decode_frame(b'{"t":0.5,"id":4,"data":"","tx":false,"ext":false,"rtr":false,'
                       b'"err":true,"stamp":1.25}')
    assert (new.flags, new.stamp) == (FRAME_ERROR, 1.25)
