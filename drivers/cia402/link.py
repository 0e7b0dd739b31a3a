"""The cyclic link: one bus handle, the expected TPDOs, frame dispatch, counters and the frame tap.

Raw python-can frames on the control thread only (no Notifier). The link sends what the façade
(:mod:`drivers.cia402.hardware`) asks for, drains and collects what arrives, and keeps the facts a
measurement is made of: which synchronous TPDOs are fresh, the EMCY codes active per node, the
heartbeats seen, error frames and bad frames. A missing or malformed frame is stale data and a
health flag, never an exception.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Final, Mapping

import can

from agc_rt.errors import HardwareError
from agc_rt.interfaces import FRAME_ERROR, FRAME_EXTENDED, FRAME_REMOTE, FrameTap
from agc_rt.types import Health
from drivers.canbus import data_frame, decode_error_frame
from drivers.canopen import od
from drivers.canopen.emcy import EmcyEvent, decode_emcy
from drivers.canopen.heartbeat import HeartbeatMonitor, HeartbeatProducer
from drivers.canopen.nmt import NmtState, decode_heartbeat, heartbeat_frame
from drivers.canopen.pdo import PdoCodec
from drivers.layout import READ_SIGNALS, Layout


def frame_flags(msg: can.Message) -> int:
    """A frame's flags for the record (agc_rt.interfaces.FRAME_*)."""
    return ((FRAME_EXTENDED if msg.is_extended_id else 0) | (FRAME_REMOTE if msg.is_remote_frame else 0)
            | (FRAME_ERROR if msg.is_error_frame else 0))


class RecordingBus(can.BusABC):
    """A handle that keeps what it sends and receives of ``ids`` (with the send time or the
    interface's receive timestamp), from whatever thread, until :meth:`CyclicLink.take` hands it
    to the frame tap on the control thread. For the SDO session, whose canopen Notifier thread
    must not call the log's sinks."""

    def __init__(self, bus: can.BusABC, ids: frozenset[int]) -> None:
        super().__init__(channel=bus.channel_info)
        self.inner, self.ids = bus, ids
        self.channel_info = bus.channel_info
        self.kept: deque[tuple[float, can.Message, bool]] = deque()  #: (stamp, frame, is_tx)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        stamp = time.time()
        self.inner.send(msg, timeout)
        if msg.arbitration_id in self.ids:
            self.kept.append((stamp, msg, True))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self.inner.recv(timeout)
        if msg is not None and msg.arbitration_id in self.ids:
            self.kept.append((msg.timestamp, msg, False))
        return msg, True

    def shutdown(self) -> None:  # the session's close() shuts the handle it was given
        super().shutdown()
        self.inner.shutdown()


_GROUP_FLAGS: Final = {"position": Health.STALE_POSITION, "pressure": Health.STALE_PRESSURE,
                       "drive": Health.STALE_DRIVE,
                       "roll": Health.OK}  # a missing roll speed is NaN, no health fact


class FrameKind(enum.Enum):
    """What a received COB-ID is to the driver."""

    TPDO = enum.auto()  #: an expected synchronous TPDO (the object is its :class:`TpdoSlot`)
    EMCY = enum.auto()  #: a node's emergency message (the object is the node id)
    HEARTBEAT = enum.auto()  #: a node's heartbeat or boot-up (the object is the node id)
    SYNC = enum.auto()  #: the SYNC of the next cycle (paced by SYNC: from its producer)
    OWN = enum.auto()  #: the master's own scheduled frame, back from the scheduler's handle


#: FrameKind members as module constants for on_frame (an Enum member read through its class
#: costs ~0.2-0.6 us on Python 3.11; several per frame)
_TPDO, _EMCY, _HEARTBEAT, _SYNC, _OWN = (FrameKind.TPDO, FrameKind.EMCY, FrameKind.HEARTBEAT,
                                         FrameKind.SYNC, FrameKind.OWN)
_HEALTH_OK: Final = Health.OK


class TpdoSlot:
    """One expected synchronous TPDO: its codec, where its values go, and its freshness."""

    __slots__ = ("name", "node_id", "codec", "index", "flags", "fresh", "values", "t_fresh",
                 "stamp", "missing", "bad", "late", "duplicate")

    def __init__(self, name: str, node_id: int, codec: PdoCodec, index: dict[str, int]) -> None:
        self.name, self.node_id, self.codec = name, node_id, codec
        self.index = index  #: signal -> position in the decoded tuple
        flags = Health.OK
        for s in index:
            flags |= _GROUP_FLAGS[READ_SIGNALS[s]]
        self.flags = flags  #: stale flags when this TPDO is missing
        self.fresh = False
        self.values: tuple[Any, ...] | None = None
        self.t_fresh = -math.inf
        self.stamp = math.nan  #: [s] the interface's receive time of the fresh value
        self.missing = self.bad = self.late = self.duplicate = 0


@dataclass
class LinkStats:
    """Counters of the cycle path (for diagnostics, the benchmark and tests)."""

    cycles: int = 0
    tx: int = 0
    rx: int = 0
    tx_bytes: int = 0
    rx_bytes: int = 0
    late: int = 0  #: TPDOs that arrived after their window (discarded)
    missing: int = 0  #: TPDOs absent from their window
    bad: int = 0  #: frames of a known COB-ID with the wrong length
    duplicate: int = 0  #: a TPDO seen twice in one window (the last one is used)
    foreign: int = 0  #: frames this driver does not consume
    emcy: int = 0
    error_frames: int = 0
    send_errors: int = 0
    saturated: int = 0  #: commands clipped to the target velocity's integer range


class SyncProducer:
    """The master's SYNC on a bus without a kernel timer: a thread on absolute deadlines that
    skips periods already gone (keeping the phase) instead of bursting to catch up, as
    python-can's thread-based ``send_periodic`` does after a stall. Same ``stop()`` as a
    send_periodic task."""

    def __init__(self, bus: can.BusABC, msg: can.Message, period: float) -> None:
        self.bus, self.msg, self.period = bus, msg, period
        self.skipped = 0  #: periods not sent because the thread woke too late
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="SYNC producer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period, due = self.period, time.monotonic()
        while not self._stop.is_set():
            try:
                self.bus.send(self.msg)
            except (can.CanError, OSError):
                pass  # the cycle sees the missing SYNC; a send error is the bus's to report
            due += period
            late = time.monotonic() - due
            if late > 0.0:
                missed = int(late // period) + 1
                self.skipped += missed
                due += missed * period
            self._stop.wait(max(0.0, due - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


_TIMING_KEEP: Final = 1 << 16  #: samples kept per timing series (the newest)


def percentiles_us(samples: deque[float] | list[float]) -> dict[str, float | int | None]:
    """n, p50, p99 and max of ``samples`` [s], in microseconds (None when there are none)."""
    s = sorted(samples)
    n = len(s)
    if not n:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    return {"n": n, "p50": s[n // 2] * 1e6, "p99": s[min(n - 1, int(0.99 * n))] * 1e6,
            "max": s[-1] * 1e6}


class SyncTiming:
    """What the SYNCs and their answers took, on the interface's own frame timestamps (kernel
    receive times on socketcan and udp_multicast): the SYNC period and the latency from a SYNC
    to the last TPDO that answered it (cycles where every TPDO came). The newest
    ``_TIMING_KEEP`` of each are kept."""

    def __init__(self) -> None:
        self.period: deque[float] = deque(maxlen=_TIMING_KEEP)
        self.latency: deque[float] = deque(maxlen=_TIMING_KEEP)
        self.syncs = 0  #: SYNCs seen (received, or sent by the master's cycle)
        self.superseded = 0  #: SYNCs whose cycle was skipped: a newer one was already queued
        self.timeouts = 0  #: waits for a SYNC that ended with none
        self.t_last = math.nan

    def restart(self) -> None:
        """Forget what bring-up saw (the cycle starts now); the last SYNC's time stays."""
        self.period.clear()
        self.latency.clear()
        self.syncs = self.superseded = self.timeouts = 0

    def sync(self, stamp: float) -> None:
        if stamp - self.t_last > 0.0:  # NaN before the first
            self.period.append(stamp - self.t_last)
        self.t_last = stamp
        self.syncs += 1

    def summary(self) -> dict[str, object]:
        return {"syncs": self.syncs, "superseded": self.superseded, "timeouts": self.timeouts,
                "period_us": percentiles_us(self.period),
                "sync_to_last_tpdo_us": percentiles_us(self.latency)}


class CyclicLink:
    """The cycle path of the layout's bus.

    :param layout: the bus layout (node ids, heartbeat timing).
    :param codecs: every PDO codec, keyed ``(node name, "rpdo"|"tpdo", number)``.
    :param window: [s] how long :meth:`collect` waits for the TPDOs of one SYNC.
    :param first_window: [s] the wait until every TPDO has been received once.
    :param frame_tap: called for every frame of the cycle path.
    :param sync_paced: the SYNC comes from a producer (``loop.pacer: hardware``): received
        SYNCs open the cycle's window (:meth:`wait_sync`).
    """

    def __init__(self, layout: Layout, codecs: Mapping[tuple[str, str, int], PdoCodec],
                 window: float, first_window: float = 0.0,
                 frame_tap: FrameTap | None = None, sync_paced: bool = False) -> None:
        self.window, self.first_window = window, first_window
        self.frame_tap = frame_tap
        self.bus: can.BusABC | None = None
        #: a second handle that only sends what is scheduled (master heartbeat, the master's
        #: SYNC): its frames reach :attr:`bus` as any node's do, with the interface's timestamp
        self.scheduler_bus: can.BusABC | None = None
        self.timing = SyncTiming()
        self.stats = LinkStats()
        self.events: deque[tuple[float, str]] = deque(maxlen=256)  #: (t, text), newest last
        self.tpdos: list[TpdoSlot] = []
        self.signal_slot: dict[str, tuple[TpdoSlot, int]] = {}
        for (name, kind, num), codec in codecs.items():
            signals = {s: i for i, s in enumerate(codec.signals) if s}
            if kind == "tpdo" and signals and layout.nodes[name].tpdo[num].transmission <= 240:
                slot = TpdoSlot(name, layout.nodes[name].node_id, codec, signals)
                self.tpdos.append(slot)
                for s, i in signals.items():
                    self.signal_slot[s] = (slot, i)
        node_ids = [spec.node_id for spec in layout.nodes.values()]
        #: the SDO session's COB-IDs: its own handle records them (:class:`RecordingBus`)
        self.sdo_cobs = frozenset([od.SDO_TX_BASE + n for n in node_ids]
                                  + [od.SDO_RX_BASE + n for n in node_ids])
        self.dispatch: dict[int, tuple[FrameKind, Any]] = {}
        for slot in self.tpdos:
            self.dispatch[slot.codec.cob_id] = (FrameKind.TPDO, slot)
        for nid in node_ids:
            self.dispatch[od.EMCY_BASE + nid] = (FrameKind.EMCY, nid)
            self.dispatch[od.HEARTBEAT_BASE + nid] = (FrameKind.HEARTBEAT, nid)
        self.n_expected = len(self.tpdos)
        m = layout.master
        self._hb_cob = od.HEARTBEAT_BASE + m.node_id
        self.dispatch[self._hb_cob] = (FrameKind.OWN, None)
        if sync_paced:
            self.dispatch[od.SYNC_COB] = (FrameKind.SYNC, None)
        self.own_sync = False  #: the SYNCs received are the master's (its scheduler sends them)
        self.sync_producer = "master (each read)" if not sync_paced else "none"  #: for reports
        self._hb_data = heartbeat_frame(NmtState.OPERATIONAL)
        self.monitor = HeartbeatMonitor({spec.node_id: spec.heartbeat_timeout_ms * 1e-3
                                         for spec in layout.nodes.values()})
        self._producer = HeartbeatProducer(m.heartbeat_ms * 1e-3)
        self._hb_task: can.broadcastmanager.CyclicSendTaskABC | None = None
        self._sync_task: can.broadcastmanager.CyclicSendTaskABC | SyncProducer | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the per-run facts (a new bring-up starts from nothing)."""
        self.pending = Health.OK  #: per-cycle facts (EMCY, BAD_FRAME, BUS_ERROR) since the last read
        self.bus_off = False
        self.node_errors: dict[int, int] = {}  #: node id -> active EMCY code
        self.emcy_code = 0
        self.last_emcy: EmcyEvent | None = None
        self.armed = False
        self.t_frame = -math.inf  #: [s] log time of the last frame tapped
        self.collecting = 0
        self.primed = False  #: every expected TPDO has been received once
        self.sync_stamp = math.nan  #: [s] interface time of the SYNC of the open window
        self.window_open = False  #: a SYNC opened a window that no read has closed yet
        self._window_mono = 0.0  #: monotonic time that SYNC corresponds to
        self.pending_sync: can.Message | None = None  #: a SYNC that came during another wait
        for slot in self.tpdos:
            slot.fresh, slot.values, slot.t_fresh = False, None, -math.inf

    def cycle_ids(self) -> list[int]:
        """The COB-IDs the cycle path consumes (SYNC first), for the bus's receive filters."""
        return [od.SYNC_COB] + [i for i in self.dispatch if i != od.SYNC_COB]

    # ---- one cycle ----------------------------------------------------------------------------------
    def heartbeat_if_due(self, t: float) -> None:
        """The master's own heartbeat, when due at ``t`` (unless :meth:`start_heartbeat` runs it)."""
        if self._hb_task is None and self._producer.due(t):
            self.send(self._hb_cob, self._hb_data, t)

    def start_heartbeat(self) -> None:
        """Produce the master heartbeat with ``send_periodic`` from now on, whatever the cycle
        does (kernel-timed by the broadcast manager on socketcan, a python-can thread
        elsewhere), on :attr:`scheduler_bus`. In lockstep the cycle produces it on virtual time
        instead."""
        bus = self.scheduler_bus
        assert bus is not None
        if self._hb_task is None and self._producer.period > 0.0:
            msg = can.Message(arbitration_id=self._hb_cob, data=self._hb_data, is_extended_id=False)
            self._hb_task = bus.send_periodic(msg, self._producer.period)

    def start_sync(self, period: float, kernel_timer: bool) -> None:
        """The master is the SYNC producer: SYNC every ``period`` [s] from
        :attr:`scheduler_bus`, by ``send_periodic`` where that is a kernel timer (CAN_BCM on
        socketcan), else by a :class:`SyncProducer` thread. The cycle wakes on these SYNCs as
        it would on any other producer's."""
        bus = self.scheduler_bus
        assert bus is not None
        if self._sync_task is None:
            msg = can.Message(arbitration_id=od.SYNC_COB, data=b"", is_extended_id=False)
            self._sync_task = (bus.send_periodic(msg, period) if kernel_timer
                               else SyncProducer(bus, msg, period))
            self.own_sync = True
            self.sync_producer = "master (kernel CAN_BCM timer)" if kernel_timer else "master (thread)"

    def stop_heartbeat(self) -> None:
        """Stop everything scheduled (the heartbeat and the master's SYNC)."""
        for task in (self._hb_task, self._sync_task):
            if task is not None:
                task.stop()
        self._hb_task = self._sync_task = None

    def close_buses(self) -> None:
        """Stop the scheduled frames and shut both handles."""
        self.stop_heartbeat()
        for bus in (self.scheduler_bus, self.bus):
            if bus is not None:
                bus.shutdown()
        self.bus = self.scheduler_bus = None

    def drain_scheduler(self) -> None:
        """Discard what the scheduler's handle received (it only sends; its queue must not grow)."""
        bus = self.scheduler_bus
        if bus is not None:
            while bus.recv(0.0) is not None:
                pass

    def open_window(self, stamp: float | None = None) -> None:
        """Every expected TPDO is outstanding again: just before the master sends SYNC, or
        when a producer's SYNC (interface time ``stamp``) has been received."""
        for slot in self.tpdos:
            slot.fresh = False
        self.collecting = self.n_expected
        now = time.time()
        self.sync_stamp = now if stamp is None or not stamp > 0.0 else stamp
        self._window_mono = time.monotonic() - max(0.0, now - self.sync_stamp)
        self.window_open = True
        self.timing.sync(self.sync_stamp)

    def wait_sync(self, timeout: float, t: float) -> bool:
        """Paced by SYNC: handle frames (at log time ``t``) until a SYNC comes or ``timeout``
        [s] passes, then what is queued already. The newest queued SYNC opens the window (an
        older one's cycle is lost: counted as superseded). False: no SYNC came."""
        bus = self.bus
        assert bus is not None
        deadline = time.monotonic() + timeout
        synced = False
        recv = bus.recv
        while True:
            sync = self.pending_sync
            if sync is not None:
                self.pending_sync = None
                if synced and self.armed:
                    self.timing.superseded += 1
                self.open_window(sync.timestamp)
                synced = True
            remaining = 0.0 if synced else deadline - time.monotonic()
            msg = recv(remaining if remaining > 0.0 else 0.0)
            if msg is None:
                if synced:
                    return True
                if time.monotonic() >= deadline:
                    self.timing.timeouts += 1
                    return False
                continue
            self.on_frame(msg, t, synced)

    def window_deadline(self) -> float:
        """[perf_counter s] when the open window closes: the SYNC window after its SYNC."""
        return time.perf_counter() + (self._window_mono + self._window() - time.monotonic())

    def _window(self) -> float:
        """[s] this cycle's window: until every TPDO has been heard from once it is
        :attr:`first_window` (a device's first answer after NMT start may be slow; without
        any value the loop could only trip)."""
        if not self.primed:
            self.primed = all(slot.values is not None for slot in self.tpdos)
            if not self.primed:
                return max(self.window, self.first_window)
        return self.window

    def collect(self, bus: can.BusABC, t: float, deadline: float | None = None) -> None:
        """Receive until every expected TPDO is in, the window closes (at ``deadline``,
        perf_counter; default the window from now) or the next SYNC comes."""
        if deadline is None:
            deadline = time.perf_counter() + self._window()
        recv = bus.recv
        while self.collecting > 0:
            remaining = deadline - time.perf_counter()
            msg = recv(remaining if remaining > 0.0 else 0.0)
            if msg is None:
                break
            self.on_frame(msg, t, True)
            if self.pending_sync is not None:
                break  # the next cycle's SYNC: this window is over
        self.collecting = 0

    def drain(self, t: float) -> None:
        """Handle everything queued now (late TPDOs, EMCY, heartbeats, error frames)."""
        bus = self.bus
        assert bus is not None
        while True:
            msg = bus.recv(0.0)
            if msg is None:
                return
            self.on_frame(msg, t, False)

    def flush(self) -> None:
        """Discard everything queued (bring-up traffic), on record."""
        bus = self.bus
        if bus is not None:
            while (msg := bus.recv(0.0)) is not None:
                self.note(msg)

    def note(self, msg: can.Message, t: float = 0.0) -> None:
        """Put a received frame on record without acting on it (bring-up's boot-ups, flushes)."""
        tap = self.frame_tap
        if tap is not None and (msg.arbitration_id not in self.sdo_cobs or msg.is_extended_id):
            tap(self.stamp(t), msg.arbitration_id, bytes(msg.data), self.is_own(msg),
                msg.timestamp, frame_flags(msg))

    def is_own(self, msg: can.Message) -> bool:
        """The master's own scheduled frame, back through this handle (heartbeat, its SYNC)."""
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return False
        cob = msg.arbitration_id
        return cob == self._hb_cob or (cob == od.SYNC_COB and self.own_sync)

    def take(self, recorder: RecordingBus, t: float = 0.0) -> None:
        """Put what ``recorder`` kept on record (on the control thread)."""
        tap, kept = self.frame_tap, recorder.kept
        while kept:
            stamp, msg, is_tx = kept.popleft()
            if tap is not None:
                tap(self.stamp(t), msg.arbitration_id, bytes(msg.data), is_tx, stamp,
                    frame_flags(msg))

    def wait_until(self, deadline: float, t: float) -> None:
        """Real-time pacing: handle frames (at log time ``t``) until ``deadline`` (monotonic)."""
        bus = self.bus
        assert bus is not None
        while (remaining := deadline - time.monotonic()) > 0:
            msg = bus.recv(remaining)
            if msg is None:
                return
            self.on_frame(msg, t, False)

    def close_window(self, t: float) -> tuple[Health, float]:
        """The health facts of the cycle at ``t`` and the age [s] of the oldest stale TPDO;
        counts the TPDOs that did not come."""
        health = self.pending
        self.pending = _HEALTH_OK
        if self.bus_off:
            health |= Health.BUS_OFF
        age = 0.0
        last = -math.inf
        for slot in self.tpdos:
            if not slot.fresh:
                slot.missing += 1
                self.stats.missing += 1
                if slot.flags:  # a TPDO of optional signals only (the roll speed) ages nothing
                    health |= slot.flags
                    a = t - slot.t_fresh
                    if a > age:
                        age = a
            elif slot.stamp > last:
                last = slot.stamp
        if self.window_open and age == 0.0 and last > -math.inf:
            self.timing.latency.append(last - self.sync_stamp)
        self.window_open = False
        return health, age

    # ---- sending ------------------------------------------------------------------------------------
    def send(self, can_id: int, data: bytes, t: float) -> None:
        """A cycle frame: a failure is a health fact and an event, never an exception."""
        bus = self.bus
        assert bus is not None
        stamp = time.time()  # before: a lockstep peer answers inside send()
        try:
            bus.send(data_frame(can_id, data))  # the same Message, without keyword parsing
        except (can.CanError, OSError) as err:
            self.stats.send_errors += 1
            self.pending |= Health.BUS_ERROR
            self.event(t, f"send of 0x{can_id:03X} failed: {err}")
            return
        st = self.stats
        st.tx += 1
        st.tx_bytes += len(data)
        tap = self.frame_tap
        if tap is not None:
            tap(self.stamp(t), can_id, data, True, stamp, 0)

    def send_raw(self, can_id: int, data: bytes) -> None:
        """Bring-up frames (NMT): errors are startup errors."""
        assert self.bus is not None
        stamp = time.time()
        try:
            self.bus.send(data_frame(can_id, data))
        except (can.CanError, OSError) as err:
            raise HardwareError(f"hardware.bus: cannot send NMT 0x{data[0]:02X}: {err}") from err
        if self.frame_tap is not None:
            self.frame_tap(self.stamp(0.0), can_id, data, True, stamp, 0)

    def stamp(self, t: float) -> float:
        """[s] a frame's log time: the cycle's, never before the last frame's. deactivate()
        runs SYNC cycles of its own ahead of the loop's time, and the loop's write after it (or,
        in lockstep, its next cycles) would otherwise be logged as going back in time."""
        if t < self.t_frame:
            return self.t_frame
        self.t_frame = t
        return t

    def event(self, t: float, text: str) -> None:
        self.events.append((t, text))

    # ---- receiving ----------------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, t: float, in_window: bool) -> None:
        """One received frame, on record. Decodes what it knows; counts the rest. Never raises."""
        st = self.stats
        tap = self.frame_tap
        if msg.is_error_frame:
            if tap is not None:
                tap(self.stamp(t), msg.arbitration_id, bytes(msg.data), False, msg.timestamp,
                    frame_flags(msg))
            st.error_frames += 1
            report = decode_error_frame(msg)
            if report.bus_off:
                self.bus_off = True
            if report.restarted:
                self.bus_off = False
            if report.error:
                self.pending |= Health.BUS_ERROR
            self.event(t, f"CAN controller: {report.text}")
            return
        cob = msg.arbitration_id
        entry = None if msg.is_extended_id or msg.is_remote_frame else self.dispatch.get(cob)
        if entry is None:
            st.foreign += 1
            if tap is not None:
                self.note(msg, t)
            return
        data = bytes(msg.data)
        st.rx += 1
        st.rx_bytes += len(data)
        kind, obj = entry
        if tap is not None:
            # is_own() for a standard data frame with an entry: the heartbeat's or the SYNC's
            own = kind is _OWN or (kind is _SYNC and self.own_sync)
            tap(self.stamp(t), cob, data, own, msg.timestamp, 0)
        if kind is _TPDO:
            self._on_tpdo(obj, data, t, in_window, msg.timestamp)
        elif kind is _EMCY:
            self._on_emcy(obj, data, t)
        elif kind is _HEARTBEAT:
            self._on_heartbeat(obj, data, t)
        elif kind is _SYNC:
            self.pending_sync = msg

    def _on_tpdo(self, slot: TpdoSlot, data: bytes, t: float, in_window: bool,
                 stamp: float = math.nan) -> None:
        st = self.stats
        codec = slot.codec  # codec.decode(data), without the call (three TPDOs a cycle)
        values = codec.struct.unpack(data) if len(data) == codec.size else None
        if values is None:
            slot.bad += 1
            st.bad += 1
            self.pending |= Health.BAD_FRAME
            return
        if not in_window:
            slot.late += 1
            st.late += 1
            return
        if slot.fresh:
            slot.duplicate += 1
            st.duplicate += 1
        else:
            self.collecting -= 1
        slot.fresh, slot.values, slot.t_fresh, slot.stamp = True, values, t, stamp

    def _on_emcy(self, node_id: int, data: bytes, t: float) -> None:
        event = decode_emcy(node_id, data)
        if event is None:
            self.stats.bad += 1
            self.pending |= Health.BAD_FRAME
            return
        self.stats.emcy += 1
        self.last_emcy = event
        self.event(t, event.describe())
        if event.is_reset:
            self.node_errors.pop(node_id, None)
            self.emcy_code = next(iter(self.node_errors.values()), 0)
        else:
            self.node_errors[node_id] = event.code
            self.emcy_code = event.code
            self.pending |= Health.EMCY

    def _on_heartbeat(self, node_id: int, data: bytes, t: float) -> None:
        state = decode_heartbeat(data)
        if state is None:
            self.stats.bad += 1
            self.pending |= Health.BAD_FRAME
            return
        self.monitor.seen(node_id, state, t)

    # ---- diagnostics --------------------------------------------------------------------------------
    def per_pdo(self) -> dict[str, dict[str, int]]:
        """Missing/bad/late/duplicate counts per expected TPDO (keyed ``name:0xCOB``)."""
        return {f"{s.name}:0x{s.codec.cob_id:03X}": {"missing": s.missing, "bad": s.bad,
                                                      "late": s.late, "duplicate": s.duplicate}
                for s in self.tpdos}
