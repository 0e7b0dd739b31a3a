"""``Cia402Hardware``: a CiA 402 servo drive and its sensor nodes behind the Hardware protocol.

Bring-up (``configure``, :mod:`drivers.cia402.bringup`): NMT reset communication and wait for
each boot-up; NMT pre-operational; every node configured by SDO with read-back; NMT start.
``activate`` walks the CiA 402 state machine to OPERATION ENABLED by SDO (no SYNC is sent, so
the plant of a simulated mill does not move while the drive is enabled).

Cycle (:mod:`drivers.cia402.link`, raw python-can frames on this thread only): ``write`` sends
RPDO(k+1) (controlword, target velocity) as soon as the command is known; ``read`` drains what
arrived since the last window (late TPDOs, heartbeats, EMCY, error frames), sends the master
heartbeat when due, sends SYNC(k) and collects the synchronous TPDOs of SYNC(k) until all are in
or the window (0x1007) closes, then turns them into a :class:`Measurement` in SI units. A missing
or malformed frame is stale data and a health flag, never an exception; the supervisor
(agc_rt.cycle.safety) judges the facts.

Paced by SYNC (``loop.pacer: hardware`` in real time, docs/can.md 8): the master sends no SYNC
in ``read``. The SYNC comes from a producer (``hardware.sync.producer``): the master's own
``send_periodic`` task, or a node the master made producer by 0x1005 bit 30 at bring-up.
:meth:`Cia402Hardware.wait_sync` (the loop's pacer) blocks until it arrives and opens its window;
``read`` collects the TPDOs until the window after that SYNC closes. No SYNC for
``hardware.sync.lost_periods`` periods is ``Health.SYNC_LOST`` (a trip); the shutdown after it
sends its own SYNCs when the producer stays silent.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import TYPE_CHECKING, Any, Callable, Final

import can
import canopen

from agc_rt.errors import CommTimeout, ConfigError, DriveFault, HardwareError
from agc_rt.types import Command, DriveState, Health, Measurement, SyncEvent, Tick
from drivers.canbus import BusConfig, open_bus
from drivers.canopen import od
from drivers.canopen.cia402 import (CW_DISABLE_VOLTAGE, CW_ENABLE_OPERATION, SW_CSV_FOLLOWS, Goal,
                                    OpMode, next_controlword, decode_statusword)
from drivers.canopen.emcy import EmcyEvent
from drivers.canopen.pdo import PdoCodec, int_range
from drivers.canopen.setup import SdoSession
import drivers.cia402.bringup as bringup
from drivers.cia402.link import CyclicLink, FrameTap, LinkStats, RecordingBus
from drivers.layout import READ_SIGNALS, Layout, load_od, pdo_codec
from drivers.scaling import Scale

if TYPE_CHECKING:
    from drivers.cia402.options import Cia402HardwareConfig

_NAN = math.nan
#: members read every cycle, as module constants (an Enum member read through its class costs
#: ~0.2-0.6 us on Python 3.11)
_GOAL_ENABLED, _GOAL_STOPPED = Goal.ENABLED, Goal.STOPPED
_OPERATION_ENABLED, _CSV = DriveState.OPERATION_ENABLED, OpMode.CYCLIC_SYNC_VELOCITY


#: the read signals every layout maps, in Measurement order
_CORE: Final = ("x", "p_a", "p_b", "omega")


class Cia402Hardware:
    """The real (or simulated) mill over CANopen. See the module docstring for the sequence.

    :param layout: the bus layout.
    :param config: the hardware section (bus, options).
    :param dt: [s] the control period (= SYNC period, 0x1006).
    :param paced: True in real time: :meth:`deactivate` spaces its SYNCs by ``dt``.
    :param bus_factory: ``(wait) -> can.BusABC`` opening a handle on the bus (default: open the
        configured interface; the simulator supplies its lockstep handles).
    :param simulator: a factory for the simulated mill, started in :meth:`configure`.
    :param frame_tap: called for every frame of the cycle path.
    :param sync_paced: real time paced by the SYNC of ``config.sync.producer`` (the loop's
        pacer calls :meth:`wait_sync`); False: ``read`` sends each SYNC itself.
    """

    def __init__(self, layout: Layout, config: Cia402HardwareConfig, dt: float, *,
                 paced: bool = True,
                 bus_factory: Callable[[bool], can.BusABC] | None = None,
                 simulator: Callable[[], Any] | None = None,
                 frame_tap: FrameTap | None = None, sync_paced: bool = False) -> None:
        self.layout, self.config, self.dt, self.paced = layout, config, dt, paced
        self.sync_paced = sync_paced and paced
        sync = config.sync
        #: the node made SYNC producer at bring-up (None: the master produces, or sends each SYNC)
        self.sync_node: str | None = None
        if self.sync_paced and sync.producer == "node":
            self.sync_node = sync.node or layout.drive.node
            if self.sync_node not in layout.nodes:
                raise ConfigError(f"hardware.sync.node: no node {self.sync_node!r} in the layout "
                                  f"(nodes: {', '.join(layout.nodes)})")
        self._sync_lost_after = sync.lost_periods * dt
        self._t_sync = 0.0  #: monotonic time of the last SYNC the cycle woke on
        self._fallback_sync = False  #: the producer is silent: the shutdown sends its own SYNCs
        self._bus_factory = bus_factory
        self._simulator_factory = simulator
        self.simulator: Any = None
        self._truth: Callable[[], float] | None = None
        # ---- static compilation of the layout (EDS data types, codecs, dispatch) ----
        self.dictionaries: dict[str, canopen.ObjectDictionary] = {
            name: load_od(name, spec) for name, spec in layout.nodes.items()}
        self._drive_name = layout.drive.node
        self._drive_id = layout.nodes[self._drive_name].node_id
        self._codecs: dict[tuple[str, str, int], PdoCodec] = {}
        for name, spec in layout.nodes.items():
            for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
                for num, pdo in pdos.items():
                    self._codecs[(name, kind, num)] = pdo_codec(
                        name, kind, num, spec, pdo, self.dictionaries[name])
        # in real time the master waits for the TPDOs as long as the nodes may send them (0x1007);
        # in lockstep on a real bus (another process simulates) it waits generously instead
        window = layout.master.sync_window_us * 1e-6 if paced else config.lockstep_timeout_ms * 1e-3
        self.link = CyclicLink(layout, self._codecs, window, config.first_sync_timeout_ms * 1e-3,
                               frame_tap, sync_paced=self.sync_paced)
        self._rpdo: PdoCodec | None = None
        for (name, kind, num), codec in self._codecs.items():
            if kind == "rpdo" and "controlword" in codec.signals:
                self._rpdo = codec
        if self._rpdo is None:
            raise ConfigError("hardware.nodes: no RPDO carries the drive's controlword")
        self._rpdo_cw = self._rpdo.signals.index("controlword")
        self._rpdo_target = self._rpdo.signals.index("omega_cmd")
        target_field = self._rpdo.fields[self._rpdo_target]
        lo, hi = int_range(target_field.dtype) or (-(1 << 31), (1 << 31) - 1)
        sig = layout.signals
        self.scales: dict[str, Scale] = {
            s: Scale(spec.factor, spec.offset, lo, hi) if s == "omega_cmd" else Scale(spec.factor, spec.offset)
            for s, spec in sig.items()}
        self._omega_cmd = self.scales["omega_cmd"]
        #: signal -> (its TPDO slot, position in the slot's values, SI factor, SI offset); the
        #: statusword has no scale (factor 1, offset 0: its raw value)
        unscaled = Scale(1.0)
        self._sources = {s: (slot, i, self.scales.get(s, unscaled).factor,
                             self.scales.get(s, unscaled).offset)
                         for s, (slot, i) in self.link.signal_slot.items()}
        #: where x, p_a, p_b and omega come from (every layout maps them), and the statusword
        self._core_sources = tuple(self._sources[s] for s in _CORE)
        self._sw_source = self._sources["statusword"][:2]
        #: the range checks: (signal, lo, hi, position in (x, p_a, p_b, omega) or -1)
        self._ranges = tuple((s, spec.range[0], spec.range[1], _CORE.index(s) if s in _CORE else -1)
                             for s, spec in sig.items()
                             if spec.range is not None and s in READ_SIGNALS)
        self._node_names = {spec.node_id: name for name, spec in layout.nodes.items()}
        self._sensor_ids = frozenset(i for i, n in self._node_names.items() if n != self._drive_name)
        self._threshold = layout.drive.velocity_threshold
        self._reset_cycle_state()
        self._session: SdoSession | None = None
        self._session_bus: RecordingBus | None = None
        self.mode: OpMode | None = None
        self.configured = False

    # ---- what the link holds, as the driver's own surface ------------------------------------------
    @property
    def frame_tap(self) -> FrameTap | None:
        """Called for every frame of the cycle path."""
        return self.link.frame_tap

    @frame_tap.setter
    def frame_tap(self, tap: FrameTap | None) -> None:
        self.link.frame_tap = tap

    @property
    def stats(self) -> LinkStats:
        return self.link.stats

    @property
    def events(self) -> deque[tuple[float, str]]:
        """(t, text) of what the driver noticed, newest last."""
        return self.link.events

    def drain_events(self) -> list[tuple[float, str]]:
        """:class:`~agc_rt.interfaces.EventSource`: what the driver noticed since the last call
        (the loop writes them to the log as ``driver`` events)."""
        events = self.link.events
        if not events:
            return []
        out = list(events)
        events.clear()
        return out

    @property
    def emcy_code(self) -> int:
        return self.link.emcy_code

    @property
    def last_emcy(self) -> EmcyEvent | None:
        return self.link.last_emcy

    def _reset_cycle_state(self) -> None:
        self.link.reset()
        self._statusword = 0
        self._drive_state = DriveState.UNKNOWN
        self._cw = CW_DISABLE_VOLTAGE
        self._target_raw = 0
        self._rpdo_sent = False
        self._want_enabled = False
        self._reset_request = False
        self._t = 0.0
        self._seq = -1
        self._t_sync = time.monotonic()
        self._fallback_sync = False

    # ---- lifecycle ----------------------------------------------------------------------------------
    def _open(self, wait: bool, can_ids: list[int] | None) -> can.BusABC:
        if self._bus_factory is not None:
            return self._bus_factory(wait)
        return open_bus(self.config.bus, can_ids)

    def configure(self) -> None:
        """Bring the bus up and every node to OPERATIONAL, configured and checked.

        :raises HardwareError: a node did not answer or answered wrongly (names node and object).
        """
        self._close_session()
        link = self.link
        link.close_buses()  # configured before: start over on fresh handles
        self.configured = False
        try:
            if self._simulator_factory is not None and self.simulator is None:
                self.simulator = self._simulator_factory()
                self._bus_factory = (self._threaded_simulator() if self.sync_paced
                                     else self.simulator.lockstep_bus)
                # ground truth for the run's metrics only (Measurement.x_true), never for control
                self._truth = self.simulator.true_position
            if self._bus_factory is None:  # a real bus, shared with whoever else is on it
                self._no_other_master()
            link.bus = self._open(False, None if self.config.receive_all else link.cycle_ids())
            bringup.reset_nodes(link, self.layout)
            self._session = self._open_session()
            velocity_unit = self.scales["omega_cmd"].factor  # rad/s per velocity unit
            for name in self.layout.nodes:
                mode = bringup.configure_node(self._session, self.layout, name, self._codecs,
                                              self.dt, velocity_unit, link.events)
                if mode is not None:
                    self.mode = mode
            if self.sync_paced:
                bringup.assign_sync_producer(self._session, self.layout, self.sync_node)
            bringup.start_nodes(link, self.layout)
            if self.paced and (self.simulator is None or self.sync_paced):
                # a bus with a peer of its own timing, in real time: what is scheduled goes out
                # independent of the cycle, from a handle of its own
                link.scheduler_bus = self._open(False, [])
                link.start_heartbeat()
                if self.sync_paced and self.sync_node is None:
                    link.start_sync(self.dt, kernel_timer=self.config.bus.interface == "socketcan")
            link.flush()
            self._record_session()
        except BaseException:
            self.close()
            raise
        self._reset_cycle_state()
        self.configured = True

    def _no_other_master(self) -> None:
        master = od.HEARTBEAT_BASE + self.layout.master.node_id
        probe = self._open(False, [master, od.NMT_COB])
        try:
            bus = self.config.bus
            bringup.no_other_master(probe, self.layout, f"{bus.interface} {bus.channel}")
        finally:
            probe.shutdown()

    def _threaded_simulator(self) -> Callable[[bool], can.BusABC]:
        """Paced by SYNC in process: the simulated mill serves its virtual channel from its own
        thread, as agc-sim does on a real bus, and the master opens plain handles on it (the
        lockstep handle answers inside send(): there would be no SYNC to wait for)."""
        sim = self.simulator
        assert sim is not None
        sim.start()
        bus = BusConfig("virtual", sim.bus.channel_id)
        return lambda wait: open_bus(bus)

    def _open_session(self) -> SdoSession:
        nodes = {name: (spec.node_id, self.dictionaries[name])
                 for name, spec in self.layout.nodes.items()}
        sdo_ids = [od.SDO_TX_BASE + spec.node_id for spec in self.layout.nodes.values()]
        bus = RecordingBus(self._open(True, sdo_ids), self.link.sdo_cobs)
        self._session_bus = bus
        try:
            return SdoSession(bus, nodes, self.layout.master.sdo_timeout_ms * 1e-3)
        except BaseException:
            bus.shutdown()
            raise

    def _close_session(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None
        self._record_session()

    def _record_session(self) -> None:
        """The SDO session's frames so far, on record (from the control thread)."""
        if self._session_bus is not None:
            self.link.take(self._session_bus, self._t)

    def activate(self) -> None:
        """Walk the drive to OPERATION ENABLED by SDO (bounded; nothing cyclic is sent).

        :raises DriveFault: the drive is in FAULT (and ``fault_reset_on_start`` is off) or will
            not enable. :raises CommTimeout: it did not get there in ``enable_timeout_ms``.
        """
        if not self.configured:
            raise HardwareError("cia402: activate() before configure()")
        if self._seq >= 0:  # the cycle has run: enable through it, never by SDO
            self._enable_cyclic()
            return
        if self._session is None:
            self._session = self._open_session()
        try:
            sw, state, self._target_raw = bringup.enable_by_sdo(
                self._session, self.layout, self.config.fault_reset_on_start)
        finally:
            self._close_session()
        self._statusword, self._drive_state = sw, state
        self._cw = CW_ENABLE_OPERATION
        self._want_enabled = True
        self._reset_request = False
        if self._rpdo_sent and self._rpdo is not None:
            # an RPDO written before this (re)activation (a disabled loop's "stay off") would be
            # applied at the next SYNC and switch the drive off again: replace it
            self._send_rpdo(CW_ENABLE_OPERATION, self._target_raw, self._t)
        if self.sync_paced:
            # the producer's SYNCs went on during the walk: the first cycle must wake on one
            # whose TPDOs were sampled after the drive reported OPERATION ENABLED
            self.link.drain(self._t)
            self.link.pending_sync = None

    def _enable_cyclic(self) -> None:
        """Enable again after a stop or reset: SYNC cycles (paced by ``dt`` in real time) whose
        RPDO carries the controlword one transition further each, until the drive reports
        OPERATION ENABLED. The drive's watchdogs see the cycle and the master heartbeat all
        along; the target velocity stays 0 until the loop's first write.

        :raises DriveFault: in FAULT without a reset requested (and ``fault_reset_on_start``
            off), or in FAULT again after the reset. :raises CommTimeout: not enabled within
            ``enable_timeout_ms``.
        """
        name, nid, dt = self._drive_name, self._drive_id, self.dt
        if self._drive_state is DriveState.FAULT and not self._reset_request:
            if not self.config.fault_reset_on_start:
                raise DriveFault(f"node {nid} ({name}): in FAULT (error code 0x{self.link.emcy_code:04X}); "
                                 "reset it, or set hardware.fault_reset_on_start")
            self._reset_request = True
        self._want_enabled = True
        resetting = self._reset_request  # then FAULT may persist a cycle or two: time out
        t_next = time.monotonic() + dt
        cycles = max(1, math.ceil(self.layout.master.enable_timeout_ms * 1e-3 / dt))
        state = self._drive_state
        for _ in range(cycles):
            tick = Tick(self._seq + 1, self._t + dt, dt)
            if self.sync_paced:
                if not self.wait_sync(self._sync_lost_after):
                    self._want_enabled = False
                    raise CommTimeout(f"no SYNC from its producer for {self._sync_lost_after * 1e3:.0f} ms "
                                      f"while enabling node {nid} ({name})")
            elif self.paced:
                self.link.wait_until(t_next, self._t)
                t_next += dt
            self._send_rpdo(self._controlword(Goal.ENABLED), 0, tick.t)
            meas = self.read(tick)
            state = meas.drive
            if state is DriveState.OPERATION_ENABLED and not meas.health & Health.STALE_DRIVE:
                self._reset_request = False
                return
            if state is DriveState.FAULT and not resetting:
                self._want_enabled = False
                raise DriveFault(f"node {nid} ({name}): went to FAULT while enabling "
                                 f"(statusword 0x{self._statusword:04X}, error code "
                                 f"0x{self.link.emcy_code:04X})")
        self._want_enabled = False
        raise CommTimeout(f"node {nid} ({name}): not OPERATION ENABLED within "
                          f"{self.layout.master.enable_timeout_ms} ms: {state.name} "
                          f"(statusword 0x{self._statusword:04X})")

    def deactivate(self) -> None:
        """Quick stop, then voltage off, over SYNC cycles until the drive reports it has stopped.

        :raises HardwareError: not confirmed within ``deactivate_cycles``, or the drive has not
            answered for as long as its heartbeat consumer time covers (a dead drive or bus: its
            own heartbeat watchdog stops it, and the loop is not held up for
            ``deactivate_cycles`` periods).
        """
        self._want_enabled = False
        if self.link.bus is None:
            return
        dt = self.dt
        try:
            self._stop_cycles(dt, time.monotonic() + dt)
        finally:
            self._fallback_sync = False

    def _stop_cycles(self, dt: float, t_next: float) -> None:
        """deactivate()'s SYNC cycles: paced by the producer's SYNC while it comes; once it is
        silent for ``hardware.sync.lost_periods``, by the master's own deadlines and SYNCs (a
        quick stop needs the cycle)."""
        meas = None
        silent = 0  #: consecutive cycles without the drive's status
        spec = self.layout.nodes[self._drive_name]
        # in real time only: in lockstep the cycles cost no wall time, and the SYNCs are the
        # simulated mill's clock, on which the drive's own watchdog has to run out
        give_up = max(3, math.ceil(spec.heartbeat_timeout_ms * 1e-3 / dt)) if self.paced \
            else self.config.deactivate_cycles + 1
        for _ in range(self.config.deactivate_cycles):
            seq = self._seq + 1
            tick = Tick(seq, self._t + dt if self._seq >= 0 else 0.0, dt)
            if self.sync_paced and not self._fallback_sync:
                if not self.wait_sync(self._sync_lost_after):
                    self._fallback_sync = True
                    t_next = time.monotonic() + dt
                    self.link.event(self._t, "no SYNC from its producer: the master sends the "
                                    "SYNCs of the drive's shutdown itself")
            elif self.paced:
                self.link.wait_until(t_next, self._t)
                t_next += dt
            stopped = abs(self._value("omega")) <= self._threshold
            goal = Goal.DISABLED if self._drive_state is DriveState.QUICK_STOP_ACTIVE and stopped \
                else Goal.STOPPED
            self._send_rpdo(next_controlword(self._drive_state, goal), 0, tick.t)
            meas = self.read(tick)
            if (meas.drive in (DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON,
                               DriveState.SWITCHED_ON, DriveState.FAULT)
                    and not meas.health & Health.STALE_DRIVE and abs(meas.omega) <= self._threshold):
                self._send_rpdo(CW_DISABLE_VOLTAGE, 0, tick.t)  # stay off
                return
            silent = silent + 1 if meas.health & Health.STALE_DRIVE else 0
            if silent >= give_up:
                raise HardwareError(f"node {self._drive_id} ({self._drive_name}): no answer for "
                                    f"{silent} cycles while stopping it (its heartbeat watchdog "
                                    "stops it)")
        state = meas.drive.name if meas is not None else "unknown"
        raise HardwareError(f"node {self._drive_id} ({self._drive_name}): not stopped and disabled "
                            f"after {self.config.deactivate_cycles} cycles (last state {state})")

    def close(self) -> None:
        self._close_session()
        self.link.close_buses()
        if self.simulator is not None:
            self.simulator.close()
            self.simulator = None
            self._bus_factory = None
            self._truth = None
        self.configured = False

    # ---- requests (operator) -----------------------------------------------------------------------
    # ---- paced by SYNC (agc_rt.interfaces.SyncSource) ----------------------------------------------
    def wait_sync(self, timeout: float) -> SyncEvent | None:
        """Block until the producer's next SYNC (handling every other frame meanwhile) and open
        its window; None if none came within ``timeout`` [s]. The event's time is the
        interface's receive timestamp of the SYNC."""
        link = self.link
        if link.bus is None:
            time.sleep(timeout)
            return None
        link.drain_scheduler()
        if not link.wait_sync(timeout, self._t):
            return None
        self._t_sync = time.monotonic()
        stamp = link.sync_stamp
        return SyncEvent(stamp, max(0.0, time.time() - stamp))

    def link_report(self) -> dict[str, Any]:
        """What the link counted and measured (:class:`agc_rt.interfaces.LinkReporter`)."""
        st = self.link.stats
        producer = f"node {self.sync_node}" if self.sync_node else self.link.sync_producer
        return {"sync_producer": producer, "sync_window_us": self.layout.master.sync_window_us,
                "cycles": st.cycles, "frames_tx": st.tx, "frames_rx": st.rx,
                "tpdo_missing": st.missing, "tpdo_late": st.late, "bad_frames": st.bad,
                "error_frames": st.error_frames, **self.link.timing.summary()}

    def request_fault_reset(self) -> None:
        """Reset a drive in FAULT over the next cycles (the 0 -> 1 edge of controlword bit 7).
        The drive then stays disabled until :meth:`activate` (never re-enabled by itself)."""
        self._reset_request = True

    # ---- cycle ---------------------------------------------------------------------------------------
    def write(self, cmd: Command, tick: Tick) -> None:
        """Send RPDO(k+1) now: the controlword that moves the drive towards the wanted state and
        the target velocity (held at 0 unless OPERATION ENABLED and following)."""
        if not cmd.enable:
            self._want_enabled = False
        state = self._drive_state
        cw = self._controlword(_GOAL_ENABLED if self._want_enabled else _GOAL_STOPPED)
        target = 0
        if (self._want_enabled and state is _OPERATION_ENABLED
                and (self.mode is not _CSV or self._statusword & SW_CSV_FOLLOWS)):
            target, saturated = self._omega_cmd.to_raw(cmd.omega)
            if saturated:
                self.link.stats.saturated += 1
        self._send_rpdo(cw, target, tick.t)

    def _controlword(self, goal: Goal) -> int:
        """The controlword one transition towards ``goal`` (with a requested fault reset as
        the 0 -> 1 edge of bit 7: one cycle without the bit first if the last one had it)."""
        cw = next_controlword(self._drive_state, goal, self._reset_request)
        if cw & 0x80:
            if self._cw & 0x80:
                cw = CW_DISABLE_VOLTAGE  # re-arm the edge
            else:
                self._reset_request = False
        return cw

    def _send_rpdo(self, cw: int, target: int, t: float) -> None:
        codec = self._rpdo
        assert codec is not None
        values = [0] * len(codec.fields)
        values[self._rpdo_cw] = cw
        values[self._rpdo_target] = target
        self._cw, self._target_raw = cw, target
        self.link.send(codec.cob_id, codec.encode(values), t)
        self._rpdo_sent = True

    def read(self, tick: Tick) -> Measurement:
        """SYNC(k) out, the TPDOs of SYNC(k) in (or the window closes); never raises."""
        link = self.link
        bus = link.bus
        t = tick.t
        self._t, self._seq = t, tick.seq
        if bus is None:
            return Measurement(t, _NAN, _NAN, _NAN, _NAN, DriveState.UNKNOWN, math.inf,
                               Health.BUS_ERROR | Health.STALE_POSITION | Health.STALE_PRESSURE
                               | Health.STALE_DRIVE)
        if not link.armed:
            link.monitor.arm(t)
            link.armed = True
            link.timing.restart()
        if self.sync_paced and not self._fallback_sync:
            # the pacer's wait_sync() received the SYNC and opened its window (or none came)
            if link.window_open:
                link.collect(bus, t, link.window_deadline())
            self._rpdo_sent = False
            link.stats.cycles += 1
            return self._measurement(t)
        link.drain(t)
        link.heartbeat_if_due(t)
        if not self._rpdo_sent:
            cw = self._cw if self._want_enabled else next_controlword(self._drive_state, _GOAL_STOPPED)
            self._send_rpdo(cw, self._target_raw if self._want_enabled else 0, t)
            link.drain(t)
        self._rpdo_sent = False
        link.open_window()
        link.send(od.SYNC_COB, b"", t)
        link.collect(bus, t)
        link.stats.cycles += 1
        return self._measurement(t)

    def _value(self, signal: str) -> float:
        """The newest SI value of a read signal (NaN if never received)."""
        slot, i, factor, offset = self._sources[signal]
        values = slot.values
        if values is None:
            return _NAN
        return factor * values[i] + offset  # Scale.to_si

    def _measurement(self, t: float) -> Measurement:
        link = self.link
        health, age = link.close_window(t)
        sw_slot, sw_i = self._sw_source
        if sw_slot.values is not None:
            sw = int(sw_slot.values[sw_i])
            self._statusword = sw
            self._drive_state = decode_statusword(sw)
        core = []  # _value() of each, without a call per signal
        for slot, i, factor, offset in self._core_sources:
            values = slot.values
            core.append(_NAN if values is None else factor * values[i] + offset)
        value = self._value
        for signal, lo, hi, at in self._ranges:
            v = core[at] if at >= 0 else value(signal)
            if not lo <= v <= hi and v == v:
                health |= Health.SENSOR_FAULT
        if self._sensor_ids and not self._sensor_ids.isdisjoint(link.node_errors):
            health |= Health.SENSOR_FAULT
        if link.monitor.any_lost(t):
            health |= Health.HEARTBEAT_LOST
        if self.sync_paced and time.monotonic() - self._t_sync > self._sync_lost_after:
            health |= Health.SYNC_LOST
        truth = self._truth
        x, p_a, p_b, omega = core
        return Measurement(t, x, p_a, p_b, omega, self._drive_state, age, health, link.emcy_code,
                           truth() if truth is not None else _NAN, self._roll_speed())

    def _roll_speed(self) -> float:
        """[rad/s] the work roll's speed when the layout maps it and it came this cycle, else NaN
        (the eccentricity compensation then switches itself off; nothing else depends on it)."""
        where = self._sources.get("roll_speed")
        if where is None or not where[0].fresh:
            return _NAN
        return self._value("roll_speed")

    # ---- diagnostics -----------------------------------------------------------------------------
    def lost_nodes(self, t: float) -> list[str]:
        return [self._node_names[n] for n in self.link.monitor.lost(t)]

    def per_pdo(self) -> dict[str, dict[str, int]]:
        """Missing/bad/late/duplicate counts per expected TPDO (keyed ``name:0xCOB``)."""
        return self.link.per_pdo()
