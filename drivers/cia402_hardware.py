"""``Cia402Hardware``: a CiA 402 servo drive and its sensor nodes behind the Hardware protocol.

Bring-up (``configure``): NMT reset communication and wait for each boot-up; NMT pre-operational;
through the canopen library, with read-back: device types, 0x1006/0x1007/0x1017, the drive's
consumer heartbeat on the master (0x1016), the layout's extra objects, mode of operation (CSV,
PV as fallback) and interpolation period, abort-connection, quick-stop and fault-reaction
options, speed and ramp limits, every PDO's COB-ID, transmission type and map; NMT start.
``activate`` walks the CiA 402 state machine to OPERATION ENABLED by SDO (no SYNC is sent, so
the plant of a simulated mill does not move while the drive is enabled).

Cycle (raw python-can frames, this thread only, no Notifier): ``write`` sends RPDO(k+1)
(controlword, target velocity) as soon as the command is known; ``read`` drains what arrived
since the last window (late TPDOs, heartbeats, EMCY, error frames), sends the master heartbeat
when due, sends SYNC(k) and collects the synchronous TPDOs of SYNC(k) until all are in or the
window (0x1007) closes. A missing or malformed frame is stale data and a health flag, never an
exception; the supervisor (agc_rt.cycle.safety) judges the facts.
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Final, Mapping

import can
import canopen

from agc_rt.config import build
from agc_rt.errors import CommTimeout, ConfigError, DriveFault, HardwareError
from agc_rt.types import Command, DriveState, Health, Measurement, Tick
from drivers.canbus import BusConfig, decode_error_frame, open_bus
from drivers.canopen import od
from drivers.canopen.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    SW_CSV_FOLLOWS,
    Goal,
    OpMode,
    decode_statusword,
    next_controlword,
)
from drivers.canopen.emcy import EmcyEvent, decode_emcy
from drivers.canopen.heartbeat import HeartbeatMonitor, HeartbeatProducer
from drivers.canopen.nmt import (
    NmtCommand,
    NmtState,
    command_frame,
    decode_heartbeat,
    heartbeat_frame,
)
from drivers.canopen.pdo import PdoCodec, int_range
from drivers.canopen.setup import SdoSession
from drivers.layout import READ_SIGNALS, Layout, NodeSpec, load_layout, load_od, pdo_codec
from drivers.scaling import RPM, Scale

#: ``(t, can_id, data, is_tx)`` for every frame the cycle path sends or receives
FrameTap = Callable[[float, int, bytes, bool], None]

#: the simulated mill behind ``hardware.simulate: true``: a plugin string (as in agc_rt.registry),
#: imported only when asked for, so the driver never depends on the simulator
SIMULATOR: Final = "sim_backend.mill:serve_virtual_bus"

_GROUP_FLAGS: Final = {"position": Health.STALE_POSITION, "pressure": Health.STALE_PRESSURE,
                       "drive": Health.STALE_DRIVE}
_NAN = math.nan
_sim_channels = itertools.count(1)


@dataclass(frozen=True, slots=True)
class Cia402HardwareConfig:
    """The ``hardware`` section for ``kind: cia402``. Layout keys override the layout file."""

    bus: BusConfig = BusConfig()
    layout: str = "mill"  #: configs/bus/NAME.yaml or a path
    simulate: bool = False  #: run a SimulatedMill behind a virtual bus in this process
    substeps: int | None = None  #: with simulate: plant integrator sub-steps (as kind sim)
    fault_reset_on_start: bool = False  #: reset a drive found in FAULT at activate()
    deactivate_cycles: int = 500  #: SYNC cycles deactivate() may take to stop and disable
    lockstep_timeout_ms: int = 1000  #: lockstep on a real bus (agc-sim on vcan0): TPDO wait
    master: dict[str, Any] = dataclasses.field(default_factory=dict)
    nodes: dict[str, Any] = dataclasses.field(default_factory=dict)
    drive: dict[str, Any] = dataclasses.field(default_factory=dict)
    signals: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.simulate and self.bus.interface != "virtual":
            raise ConfigError(f"hardware.simulate: the simulated mill needs bus.interface virtual, "
                              f"got {self.bus.interface!r}")
        if self.deactivate_cycles < 1:
            raise ConfigError(f"hardware.deactivate_cycles: must be >= 1, got {self.deactivate_cycles}")


class _Tpdo:
    """One expected synchronous TPDO: its codec, where its values go, and its freshness."""

    __slots__ = ("name", "node_id", "codec", "index", "flags", "fresh", "values", "t_fresh",
                 "missing", "bad", "late", "duplicate")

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
    """

    def __init__(self, layout: Layout, config: Cia402HardwareConfig, dt: float, *,
                 paced: bool = True,
                 bus_factory: Callable[[bool], can.BusABC] | None = None,
                 simulator: Callable[[], Any] | None = None,
                 frame_tap: FrameTap | None = None) -> None:
        self.layout, self.config, self.dt, self.paced = layout, config, dt, paced
        self.frame_tap = frame_tap
        self._bus_factory = bus_factory
        self._simulator_factory = simulator
        self.simulator: Any = None
        self._truth: Callable[[], float] | None = None
        self.stats = LinkStats()
        self.events: deque[tuple[float, str]] = deque(maxlen=256)  #: (t, text), newest last
        m = layout.master
        # in real time the master waits for the TPDOs as long as the nodes may send them (0x1007);
        # in lockstep on a real bus (another process simulates) it waits generously instead
        self._window = m.sync_window_us * 1e-6 if paced else config.lockstep_timeout_ms * 1e-3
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
        self._tpdos: list[_Tpdo] = []
        self._signal_slot: dict[str, tuple[_Tpdo, int]] = {}
        self._rpdo: PdoCodec | None = None
        for (name, kind, num), codec in self._codecs.items():
            signals = {s: i for i, s in enumerate(codec.signals) if s}
            if kind == "tpdo" and signals and layout.nodes[name].tpdo[num].transmission <= 240:
                slot = _Tpdo(name, layout.nodes[name].node_id, codec, signals)
                self._tpdos.append(slot)
                for s, i in signals.items():
                    self._signal_slot[s] = (slot, i)
            elif kind == "rpdo" and "controlword" in signals:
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
        self._ranges = tuple((s, spec.range[0], spec.range[1]) for s, spec in sig.items()
                             if spec.range is not None and s in READ_SIGNALS)
        self._node_names = {spec.node_id: name for name, spec in layout.nodes.items()}
        self._sensor_ids = frozenset(i for i, n in self._node_names.items() if n != self._drive_name)
        # dispatch: COB-ID -> (kind, object)
        self._dispatch: dict[int, tuple[int, Any]] = {}
        for slot in self._tpdos:
            self._dispatch[slot.codec.cob_id] = (0, slot)
        for nid in self._node_names:
            self._dispatch[od.EMCY_BASE + nid] = (1, nid)
            self._dispatch[od.HEARTBEAT_BASE + nid] = (2, nid)
        self._n_expected = len(self._tpdos)
        self._hb_cob = od.HEARTBEAT_BASE + m.node_id
        self._hb_data = heartbeat_frame(NmtState.OPERATIONAL)
        self._monitor = HeartbeatMonitor({spec.node_id: spec.heartbeat_timeout_ms * 1e-3
                                          for spec in layout.nodes.values()})
        self._producer = HeartbeatProducer(m.heartbeat_ms * 1e-3)
        self._threshold = layout.drive.velocity_threshold
        self._reset_cycle_state()
        self._bus: can.BusABC | None = None
        self._session: SdoSession | None = None
        self.mode: OpMode | None = None
        self.configured = False

    def _reset_cycle_state(self) -> None:
        self._pending = Health.OK  #: per-cycle facts (EMCY, BAD_FRAME, BUS_ERROR) since the last read
        self._bus_off = False
        self._node_errors: dict[int, int] = {}  #: node id -> active EMCY code
        self.emcy_code = 0
        self.last_emcy: EmcyEvent | None = None
        self._statusword = 0
        self._drive_state = DriveState.UNKNOWN
        self._cw = CW_DISABLE_VOLTAGE
        self._target_raw = 0
        self._rpdo_sent = False
        self._want_enabled = False
        self._reset_request = False
        self._armed = False
        self._t = 0.0
        self._t_frame = -math.inf  #: [s] log time of the last frame tapped
        self._seq = -1
        self._collecting = 0
        for slot in self._tpdos:
            slot.fresh, slot.values, slot.t_fresh = False, None, -math.inf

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
        if self._bus is not None:  # configured before: start over on fresh handles
            self._bus.shutdown()
            self._bus = None
        self.configured = False
        try:
            if self._simulator_factory is not None and self.simulator is None:
                self.simulator = self._simulator_factory()
                self._bus_factory = self.simulator.lockstep_bus
                # ground truth for the run's metrics only (Measurement.x_true), never for control
                self._truth = self.simulator.true_position
            cycle_ids = [0x80] + list(self._dispatch)
            self._bus = self._open(False, cycle_ids)
            self._nmt_reset()
            self._session = self._open_session()
            for name in self.layout.nodes:
                self._configure_node(name)
            for spec in self.layout.nodes.values():
                self._send_raw(od.NMT_COB, command_frame(NmtCommand.START, spec.node_id))
            self._flush()
        except BaseException:
            self.close()
            raise
        self._reset_cycle_state()
        self.configured = True

    def _open_session(self) -> SdoSession:
        nodes = {name: (spec.node_id, self.dictionaries[name])
                 for name, spec in self.layout.nodes.items()}
        sdo_ids = [od.SDO_TX_BASE + spec.node_id for spec in self.layout.nodes.values()]
        bus = self._open(True, sdo_ids)
        try:
            return SdoSession(bus, nodes, self.layout.master.sdo_timeout_ms * 1e-3)
        except BaseException:
            bus.shutdown()
            raise

    def _close_session(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def _nmt_reset(self) -> None:
        """NMT reset communication per node; wait for each boot-up; then pre-operational."""
        waiting = {spec.node_id: name for name, spec in self.layout.nodes.items()}
        self._flush()
        for nid in waiting:
            self._send_raw(od.NMT_COB, command_frame(NmtCommand.RESET_COMMUNICATION, nid))
        deadline = time.monotonic() + self.layout.master.bootup_timeout_ms * 1e-3
        bus = self._bus
        assert bus is not None
        while waiting:
            msg = bus.recv(max(0.0, deadline - time.monotonic()))
            if msg is None:
                if time.monotonic() >= deadline or _never_waits(bus):
                    missing = ", ".join(f"node {i} ({n})" for i, n in sorted(waiting.items()))
                    raise CommTimeout(f"{missing}: no boot-up message within "
                                      f"{self.layout.master.bootup_timeout_ms} ms after NMT reset "
                                      "communication")
                continue
            cob = msg.arbitration_id
            if cob & 0x780 == od.HEARTBEAT_BASE and bytes(msg.data) == b"\x00":
                waiting.pop(cob & 0x7F, None)
        for spec in self.layout.nodes.values():
            self._send_raw(od.NMT_COB, command_frame(NmtCommand.ENTER_PRE_OPERATIONAL, spec.node_id))

    def _configure_node(self, name: str) -> None:
        s = self._session
        assert s is not None
        spec = self.layout.nodes[name]
        dtype = s.read(name, od.DEVICE_TYPE)
        if dtype & 0xFFFF != spec.profile:
            raise HardwareError(f"node {spec.node_id} ({name}): {od.describe(od.DEVICE_TYPE)} is "
                                f"0x{dtype:08X}, profile {dtype & 0xFFFF}; expected CiA {spec.profile}")
        period_us = round(self.dt * 1e6)
        s.write(name, od.COMM_CYCLE_PERIOD, 0, period_us)
        s.write(name, od.SYNC_WINDOW, 0, self.layout.master.sync_window_us)
        s.write(name, od.PRODUCER_HEARTBEAT, 0, spec.heartbeat_ms)
        for entry in spec.sdo:
            s.write(name, entry.index, entry.sub_index, entry.value)
        if name == self._drive_name:
            self._configure_drive(name)
        for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
            for num in s.pdo_numbers(name, kind):
                codec = self._codecs.get((name, kind, num))
                s.configure_pdo(name, kind, num, codec, pdos[num].transmission if codec else 1)
            for num in pdos:
                if num not in s.pdo_numbers(name, kind):
                    raise HardwareError(f"node {spec.node_id} ({name}): has no {kind.upper()} {num} "
                                        f"({od.describe((od.TPDO_COMM if kind == 'tpdo' else od.RPDO_COMM) + num - 1)})")
        for entry in spec.check:
            s.expect(name, entry.index, entry.sub_index, entry.value)

    def _configure_drive(self, name: str) -> None:
        s = self._session
        assert s is not None
        d = self.layout.drive
        master = self.layout.master
        s.write(name, od.CONSUMER_HEARTBEAT, 1,
                (master.node_id << 16) | d.master_heartbeat_timeout_ms)
        supported = s.read(name, od.SUPPORTED_DRIVE_MODES)
        wanted = OpMode.CYCLIC_SYNC_VELOCITY if d.mode == "csv" else OpMode.PROFILE_VELOCITY
        mode = wanted
        if not supported & wanted.supported_bit:
            if d.fallback == "pv" and supported & OpMode.PROFILE_VELOCITY.supported_bit:
                mode = OpMode.PROFILE_VELOCITY
                self.events.append((0.0, f"node {self._drive_id} ({name}): {wanted.name} not "
                                    "supported (0x6502); falling back to PROFILE_VELOCITY"))
            else:
                raise HardwareError(f"node {self._drive_id} ({name}): {od.describe(od.SUPPORTED_DRIVE_MODES)} "
                                    f"is 0x{supported:08X}: no {wanted.name} (and no allowed fallback)")
        s.write(name, od.MODES_OF_OPERATION, 0, int(mode))
        s.expect(name, od.MODES_OF_OPERATION_DISPLAY, 0, int(mode))
        self.mode = mode
        value, exponent = _interpolation_period(self.dt)
        s.write(name, od.INTERPOLATION_PERIOD, 1, value)
        s.write(name, od.INTERPOLATION_PERIOD, 2, exponent)
        s.write(name, od.ABORT_CONNECTION_OPTION, 0, d.abort_connection_option)
        s.write(name, od.QUICK_STOP_OPTION, 0, d.quick_stop_option)
        s.write(name, od.FAULT_REACTION_OPTION, 0, d.fault_reaction_option)
        vel = self.scales["omega_cmd"].factor  # rad/s per velocity unit
        s.write(name, od.MAX_MOTOR_SPEED, 0, math.ceil(d.speed_limit / RPM - 1e-9))
        s.write(name, od.MAX_PROFILE_VELOCITY, 0, round(d.speed_limit / vel))
        s.write(name, od.PROFILE_ACCELERATION, 0, round(d.acceleration / vel))
        s.write(name, od.PROFILE_DECELERATION, 0, round(d.acceleration / vel))
        s.write(name, od.QUICK_STOP_DECELERATION, 0, round(d.quick_stop_deceleration / vel))
        s.write(name, od.VELOCITY_THRESHOLD, 0, min(0xFFFF, round(d.velocity_threshold / vel)))

    def activate(self) -> None:
        """Walk the drive to OPERATION ENABLED by SDO (bounded; nothing cyclic is sent).

        :raises DriveFault: the drive is in FAULT (and ``fault_reset_on_start`` is off) or will
            not enable. :raises CommTimeout: it did not get there in ``enable_timeout_ms``.
        """
        if not self.configured:
            raise HardwareError("cia402: activate() before configure()")
        if self._session is None:
            self._session = self._open_session()
        s, name, nid = self._session, self._drive_name, self._drive_id
        try:
            sw = s.read(name, od.STATUSWORD)
            state = decode_statusword(sw)
            if state is DriveState.FAULT:
                code = s.read(name, od.ERROR_CODE)
                if not self.config.fault_reset_on_start:
                    raise DriveFault(f"node {nid} ({name}): in FAULT ({od.describe(od.ERROR_CODE)} = "
                                     f"0x{code:04X}); reset it, or set hardware.fault_reset_on_start")
                s.write(name, od.CONTROLWORD, 0, CW_DISABLE_VOLTAGE, check=False)
                s.write(name, od.CONTROLWORD, 0, CW_FAULT_RESET, check=False)
            deadline = time.monotonic() + self.layout.master.enable_timeout_ms * 1e-3
            for _ in range(64):
                sw = s.read(name, od.STATUSWORD)
                state = decode_statusword(sw)
                if state is DriveState.OPERATION_ENABLED:
                    break
                if state is DriveState.FAULT:
                    raise DriveFault(f"node {nid} ({name}): went to FAULT while enabling "
                                     f"(statusword 0x{sw:04X}, error code 0x{s.read(name, od.ERROR_CODE):04X})")
                if time.monotonic() > deadline:
                    break
                s.write(name, od.CONTROLWORD, 0, next_controlword(state, Goal.ENABLED), check=False)
            if state is not DriveState.OPERATION_ENABLED:
                raise CommTimeout(f"node {nid} ({name}): not OPERATION ENABLED within "
                                  f"{self.layout.master.enable_timeout_ms} ms: {state.name} "
                                  f"({od.describe(od.STATUSWORD)} = 0x{sw:04X})")
            # bumpless: until the controller writes, the RPDO repeats the drive's own target
            self._target_raw = s.read(name, od.TARGET_VELOCITY)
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

    def deactivate(self) -> None:
        """Quick stop, then voltage off, over SYNC cycles until the drive reports it has stopped.

        :raises HardwareError: not confirmed within ``deactivate_cycles`` (e.g. the bus is off;
            the drive's own heartbeat watchdog then stops it).
        """
        self._want_enabled = False
        if self._bus is None:
            return
        dt = self.dt
        t_next = time.monotonic() + dt
        meas = None
        for _ in range(self.config.deactivate_cycles):
            seq = self._seq + 1
            tick = Tick(seq, self._t + dt if self._seq >= 0 else 0.0, dt)
            if self.paced:
                self._wait_until(t_next)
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
        state = meas.drive.name if meas is not None else "unknown"
        raise HardwareError(f"node {self._drive_id} ({self._drive_name}): not stopped and disabled "
                            f"after {self.config.deactivate_cycles} cycles (last state {state})")

    def close(self) -> None:
        self._close_session()
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
        if self.simulator is not None:
            self.simulator.close()
            self.simulator = None
            self._bus_factory = None
            self._truth = None
        self.configured = False

    # ---- requests (operator) -----------------------------------------------------------------------
    def request_fault_reset(self) -> None:
        """Reset a drive in FAULT over the next cycles (the 0 -> 1 edge of controlword bit 7).
        The drive then stays disabled until :meth:`request_enable` (never re-enabled by itself)."""
        self._reset_request = True

    def request_enable(self) -> None:
        """Walk the drive to OPERATION ENABLED over the next cycles (non-blocking)."""
        self._want_enabled = True

    # ---- cycle ---------------------------------------------------------------------------------------
    def write(self, cmd: Command, tick: Tick) -> None:
        """Send RPDO(k+1) now: the controlword that moves the drive towards the wanted state and
        the target velocity (held at 0 unless OPERATION ENABLED and following)."""
        if not cmd.enable:
            self._want_enabled = False
        state = self._drive_state
        goal = Goal.ENABLED if self._want_enabled else Goal.STOPPED
        cw = next_controlword(state, goal, self._reset_request)
        if cw & 0x80:
            if self._cw & 0x80:
                cw = CW_DISABLE_VOLTAGE  # re-arm the edge
            else:
                self._reset_request = False
        target = 0
        if (self._want_enabled and state is DriveState.OPERATION_ENABLED
                and (self.mode is not OpMode.CYCLIC_SYNC_VELOCITY or self._statusword & SW_CSV_FOLLOWS)):
            target, saturated = self.scales["omega_cmd"].to_raw(cmd.omega)
            if saturated:
                self.stats.saturated += 1
        self._send_rpdo(cw, target, tick.t)

    def _send_rpdo(self, cw: int, target: int, t: float) -> None:
        codec = self._rpdo
        assert codec is not None
        values = [0] * len(codec.fields)
        values[self._rpdo_cw] = cw
        values[self._rpdo_target] = target
        self._cw, self._target_raw = cw, target
        self._send(codec.cob_id, codec.encode(values), t)
        self._rpdo_sent = True

    def read(self, tick: Tick) -> Measurement:
        """SYNC(k) out, the TPDOs of SYNC(k) in (or the window closes); never raises."""
        bus = self._bus
        t = tick.t
        self._t, self._seq = t, tick.seq
        if bus is None:
            return Measurement(t, _NAN, _NAN, _NAN, _NAN, DriveState.UNKNOWN, math.inf,
                               Health.BUS_ERROR | Health.STALE_POSITION | Health.STALE_PRESSURE
                               | Health.STALE_DRIVE)
        if not self._armed:
            self._monitor.arm(t)
            self._armed = True
        self._drain(t)
        if self._producer.due(t):
            self._send(self._hb_cob, self._hb_data, t)
        if not self._rpdo_sent:
            codec = self._rpdo
            assert codec is not None
            cw = self._cw if self._want_enabled else next_controlword(self._drive_state, Goal.STOPPED)
            self._send_rpdo(cw, self._target_raw if self._want_enabled else 0, t)
            self._drain(t)
        self._rpdo_sent = False
        for slot in self._tpdos:
            slot.fresh = False
        self._collecting = self._n_expected
        self._send(od.SYNC_COB, b"", t)
        self._collect(bus, t)
        self.stats.cycles += 1
        return self._measurement(t)

    def _collect(self, bus: can.BusABC, t: float) -> None:
        deadline = time.perf_counter() + self._window
        recv = bus.recv
        while self._collecting > 0:
            remaining = deadline - time.perf_counter()
            msg = recv(remaining if remaining > 0.0 else 0.0)
            if msg is None:
                break
            self._on_frame(msg, t, True)
        self._collecting = 0

    def _drain(self, t: float) -> None:
        bus = self._bus
        assert bus is not None
        while True:
            msg = bus.recv(0.0)
            if msg is None:
                return
            self._on_frame(msg, t, False)

    def _flush(self) -> None:
        """Discard everything queued (bring-up traffic)."""
        bus = self._bus
        if bus is not None:
            while bus.recv(0.0) is not None:
                pass

    def _wait_until(self, deadline: float) -> None:
        """Real-time pacing inside deactivate(): consume frames until ``deadline`` (monotonic)."""
        bus = self._bus
        assert bus is not None
        while (remaining := deadline - time.monotonic()) > 0:
            msg = bus.recv(remaining)
            if msg is None:
                return
            self._on_frame(msg, self._t, False)

    def _send(self, can_id: int, data: bytes, t: float) -> None:
        bus = self._bus
        assert bus is not None
        try:
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except (can.CanError, OSError) as err:
            self.stats.send_errors += 1
            self._pending |= Health.BUS_ERROR
            self._event(t, f"send of 0x{can_id:03X} failed: {err}")
            return
        st = self.stats
        st.tx += 1
        st.tx_bytes += len(data)
        tap = self.frame_tap
        if tap is not None:
            tap(self._stamp(t), can_id, data, True)

    def _stamp(self, t: float) -> float:
        """[s] a frame's log time: the cycle's, never before the last frame's. deactivate()
        runs SYNC cycles of its own ahead of the loop's time, and the loop's write after it (or,
        in lockstep, its next cycles) would otherwise be logged as going back in time."""
        if t < self._t_frame:
            return self._t_frame
        self._t_frame = t
        return t

    def _send_raw(self, can_id: int, data: bytes) -> None:
        """Bring-up frames (NMT): errors are startup errors."""
        assert self._bus is not None
        try:
            self._bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except (can.CanError, OSError) as err:
            raise HardwareError(f"hardware.bus: cannot send NMT 0x{data[0]:02X}: {err}") from err

    def _event(self, t: float, text: str) -> None:
        self.events.append((t, text))

    def _on_frame(self, msg: can.Message, t: float, in_window: bool) -> None:
        """One received frame. Decodes what it knows; counts the rest. Never raises."""
        st = self.stats
        if msg.is_error_frame:
            st.error_frames += 1
            report = decode_error_frame(msg)
            if report.bus_off:
                self._bus_off = True
            if report.restarted:
                self._bus_off = False
            if report.error:
                self._pending |= Health.BUS_ERROR
            self._event(t, f"CAN controller: {report.text}")
            return
        cob = msg.arbitration_id
        entry = None if msg.is_extended_id or msg.is_remote_frame else self._dispatch.get(cob)
        if entry is None:
            st.foreign += 1
            return
        data = bytes(msg.data)
        st.rx += 1
        st.rx_bytes += len(data)
        tap = self.frame_tap
        if tap is not None:
            tap(self._stamp(t), cob, data, False)
        kind, obj = entry
        if kind == 0:
            slot: _Tpdo = obj
            values = slot.codec.decode(data)
            if values is None:
                slot.bad += 1
                st.bad += 1
                self._pending |= Health.BAD_FRAME
                return
            if not in_window:
                slot.late += 1
                st.late += 1
                return
            if slot.fresh:
                slot.duplicate += 1
                st.duplicate += 1
            else:
                self._collecting -= 1
            slot.fresh, slot.values, slot.t_fresh = True, values, t
        elif kind == 1:
            event = decode_emcy(obj, data)
            if event is None:
                st.bad += 1
                self._pending |= Health.BAD_FRAME
                return
            st.emcy += 1
            self.last_emcy = event
            self._event(t, event.describe())
            if event.is_reset:
                self._node_errors.pop(obj, None)
                self.emcy_code = next(iter(self._node_errors.values()), 0)
            else:
                self._node_errors[obj] = event.code
                self.emcy_code = event.code
                self._pending |= Health.EMCY
        else:
            state = decode_heartbeat(data)
            if state is None:
                st.bad += 1
                self._pending |= Health.BAD_FRAME
                return
            self._monitor.seen(obj, state, t)

    def _value(self, signal: str) -> float:
        """The newest SI value of a read signal (NaN if never received)."""
        slot, i = self._signal_slot[signal]
        values = slot.values
        if values is None:
            return _NAN
        return self.scales[signal].to_si(values[i])

    def _measurement(self, t: float) -> Measurement:
        health = self._pending
        self._pending = Health.OK
        if self._bus_off:
            health |= Health.BUS_OFF
        age = 0.0
        for slot in self._tpdos:
            if not slot.fresh:
                slot.missing += 1
                self.stats.missing += 1
                health |= slot.flags
                a = t - slot.t_fresh
                if a > age:
                    age = a
        sw_slot, sw_i = self._signal_slot["statusword"]
        if sw_slot.values is not None:
            sw = int(sw_slot.values[sw_i])
            self._statusword = sw
            self._drive_state = decode_statusword(sw)
        x = self._value("x")
        p_a = self._value("p_a")
        p_b = self._value("p_b")
        omega = self._value("omega")
        for signal, lo, hi in self._ranges:
            v = (x if signal == "x" else p_a if signal == "p_a" else p_b if signal == "p_b"
                 else omega if signal == "omega" else self._value(signal))
            if not lo <= v <= hi and v == v:
                health |= Health.SENSOR_FAULT
        if self._sensor_ids and not self._sensor_ids.isdisjoint(self._node_errors):
            health |= Health.SENSOR_FAULT
        if self._monitor.lost(t):
            health |= Health.HEARTBEAT_LOST
        truth = self._truth
        return Measurement(t, x, p_a, p_b, omega, self._drive_state, age, health, self.emcy_code,
                           truth() if truth is not None else _NAN)

    # ---- diagnostics -----------------------------------------------------------------------------
    def lost_nodes(self, t: float) -> list[str]:
        return [self._node_names[n] for n in self._monitor.lost(t)]

    def per_pdo(self) -> dict[str, dict[str, int]]:
        """Missing/bad/late/duplicate counts per expected TPDO (keyed ``name:0xCOB``)."""
        return {f"{s.name}:0x{s.codec.cob_id:03X}": {"missing": s.missing, "bad": s.bad,
                                                      "late": s.late, "duplicate": s.duplicate}
                for s in self._tpdos}


def _never_waits(bus: can.BusABC) -> bool:
    """A lockstep handle (sim_backend.mill.LockstepBus): an empty queue means nothing will come."""
    return bool(getattr(bus, "never_waits", False))


def _interpolation_period(dt: float) -> tuple[int, int]:
    """0x60C2 (value U8, exponent I8) for ``dt`` [s]: dt = value x 10^exponent."""
    for exponent in (-3, -4, -5, -6):
        value = dt / 10.0 ** exponent
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return round(value), exponent
    raise ConfigError(f"loop.rate_hz: period {dt} s cannot be written as 0x60C2 (1..255 x 10^-3..-6 s)")


def _load_simulator() -> Callable[..., Any]:
    module, _, attr = SIMULATOR.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"hardware.simulate: the simulated mill ({SIMULATOR}) is not available: "
                          f"{err}") from err


def parse(options: Mapping[str, Any]) -> tuple[Cia402HardwareConfig, Layout]:
    """The hardware section (without ``kind``) as config and merged layout. :raises ConfigError:"""
    config: Cia402HardwareConfig = build(Cia402HardwareConfig, dict(options), "hardware")
    overrides = {k: v for k, v in (("master", config.master), ("nodes", config.nodes),
                                   ("drive", config.drive), ("signals", config.signals)) if v}
    return config, load_layout(config.layout, overrides)


def build_hardware(cfg: Any, frame_tap: FrameTap | None = None) -> Cia402Hardware:
    """Registry factory (``hardware.kind: cia402``) from an :class:`agc_rt.config.AppConfig`.

    Opens nothing: buses (and, with ``simulate``, the simulated mill) start in ``configure``.
    """
    config, layout = parse(cfg.options("hardware"))
    simulator = None
    if config.simulate:
        serve = _load_simulator()
        channel = f"{config.bus.channel}#{next(_sim_channels)}"  # private to this instance
        ids = {name: spec.node_id for name, spec in layout.nodes.items()}
        roles = _roles(layout)
        nodes = {role: ids[name] for name, role in roles.items()}

        def simulator() -> Any:
            return serve(cfg, channel, nodes)
    elif config.substeps is not None:
        raise ConfigError("hardware.substeps: only with hardware.simulate: true")
    return Cia402Hardware(layout, config, cfg.loop.dt, paced=cfg.loop.clock == "realtime",
                          simulator=simulator, frame_tap=frame_tap)


def _roles(layout: Layout) -> dict[str, str]:
    """Node name -> simulated device kind, from the profile (402 drive, 406 encoder, 404 pressure)."""
    kinds = {402: "drive", 406: "encoder", 404: "pressure"}
    out: dict[str, str] = {}
    for name, spec in layout.nodes.items():
        kind = kinds.get(spec.profile)
        if kind is None or kind in out.values():
            raise ConfigError(f"hardware.nodes.{name}.profile: the simulated mill has one drive (402), "
                              f"one encoder (406) and one pressure node (404); got {spec.profile}")
        out[name] = kind
    return out


__all__ = ["Cia402Hardware", "Cia402HardwareConfig", "LinkStats", "build_hardware", "parse",
           "NodeSpec"]
