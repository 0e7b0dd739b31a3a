"""Simulated CANopen devices of the mill: a CiA 402 drive, a CiA 406 encoder, a CiA 404 node.

Each node keeps its object dictionary in a ``canopen.LocalNode`` (loaded from the device's EDS),
whose SDO server answers the master's uploads and downloads. Everything canopen leaves out for a
device (docs/can.md 4.1) is here: NMT with boot-up, heartbeats and EMCY on the simulation clock,
PDO maps read from the node's own mapping objects as the master wrote them, synchronous RPDOs
latched until the next SYNC and TPDOs sampled at each SYNC, the drive's consumer heartbeat on the
master (0x1016) with its abort-connection reaction (0x6007), and the CiA 402 state machine with
cyclic synchronous velocity (CSV, mode 9) and profile velocity (PV, mode 3).

This is an independent implementation: it shares no code with ``drivers`` (frame layouts, the
statusword table and the units are written out again here), so a HIL test of the driver against
these nodes checks one reading of the standards against another.
"""

from __future__ import annotations

import enum
import math
import struct
from pathlib import Path
from functools import partial
from typing import Any, Callable, ClassVar, Protocol

import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from sim_backend.faults import FaultPlan

#: the EDS files that ship with the project (one per device kind)
EDS_DIR = Path(__file__).resolve().parent.parent / "drivers" / "eds"

_TWO_PI = 2.0 * math.pi


class NodeHost(Protocol):
    """What a simulated node needs of the mill that hosts it, and nothing more of it."""

    network: canopen.Network  #: where the node's object dictionary is served
    faults: FaultPlan  #: the injected faults

    def now(self) -> float:
        """[s] the simulation clock."""

    def transmit(self, node: SimNode | None, kind: str, can_id: int, data: bytes) -> None:
        """Send a frame of ``kind`` (``tpdo``, ``heartbeat``, ``emcy``, ``sdo``) through the
        injected faults."""

    def motor_angle(self) -> float:
        """[rad] the motor shaft's angle now."""

    def pump_displacement(self) -> float:
        """[m^3/rad] the pump's displacement (its torque per pressure difference)."""

    def roll_speed(self) -> float:
        """[rad/s] the work roll's angular speed now (NaN when the rolls do not turn)."""

# CiA 301 data types -> struct format
_FMT = {0x1: "?", 0x2: "b", 0x3: "h", 0x4: "i", 0x5: "B", 0x6: "H", 0x7: "I", 0x8: "f",
        0x11: "d", 0x15: "q", 0x1B: "Q"}
_INT_LIMITS = {"b": 7, "h": 15, "i": 31, "q": 63, "B": 8, "H": 16, "I": 32, "Q": 64}
#: struct format -> (lowest, highest) value of the integer type
_INT_RANGE = {fmt: ((-(1 << bits), (1 << bits) - 1) if fmt.islower() else (0, (1 << bits) - 1))
              for fmt, bits in _INT_LIMITS.items()}

# SDO abort codes (CiA 301 table 22)
ABORT_VALUE_RANGE = 0x06090030
ABORT_NOT_IN_STATE = 0x08000022  #: data cannot be transferred because of the device state


_floor, _isfinite = math.floor, math.isfinite


def clamp_int(value: float, fmt: str) -> int:
    """Round and saturate to the integer type of struct format ``fmt`` (NaN -> 0)."""
    lo, hi = _INT_RANGE[fmt]
    if value != value:
        return 0
    r = _floor(value + 0.5) if _isfinite(value) else (hi if value > 0 else lo)
    return lo if r < lo else (hi if r > hi else r)


def _clamp_to(fmt: str) -> Callable[[float], int]:
    """``clamp_int(value, fmt)`` with the range bound once (several calls per SYNC); floor
    raises on infinity, the rare case."""
    lo, hi = _INT_RANGE[fmt]

    def clamp(value: float) -> int:
        if value != value:
            return 0  # NaN (e.g. no roll speed): common enough not to go through the exception
        try:
            r = _floor(value + 0.5)
        except OverflowError:
            return hi if value > 0 else lo
        return lo if r < lo else (hi if r > hi else r)
    return clamp


_clamp_i32, _clamp_i16 = _clamp_to("i"), _clamp_to("h")


class Nmt(enum.IntEnum):
    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


#: Nmt members as module constants (used in the per-SYNC path instead of ``Nmt.X``): reading a
#: member through its Enum class costs ~0.6 us on Python 3.11, a module global ~20 ns
_INITIALISING, _STOPPED, _OPERATIONAL, _PRE_OPERATIONAL = (
    Nmt.INITIALISING, Nmt.STOPPED, Nmt.OPERATIONAL, Nmt.PRE_OPERATIONAL)


#: the parameter cache's key of 0x1017:0, the producer heartbeat time (see SimNode.param)
_PRODUCER_HEARTBEAT_KEY = 0x1017 << 8

#: a zero-argument reader of one mapped object's current value
Reader = Callable[[], Any]


def _packer(fmt: struct.Struct, readers: tuple[Reader, ...]) -> Callable[[], bytes]:
    """``fmt.pack`` of what ``readers`` read now, as one call (built once per mapping: at each
    SYNC a comprehension and a star-call would cost as much again as the packing)."""
    pack = fmt.pack
    if len(readers) == 1:
        (a,) = readers
        return lambda: pack(a())
    if len(readers) == 2:
        a, b = readers
        return lambda: pack(a(), b())
    if len(readers) == 3:
        a, b, c = readers
        return lambda: pack(a(), b(), c())
    return lambda: pack(*[read() for read in readers])


class _Tpdo:
    __slots__ = ("num", "cob_id", "trans_type", "objects", "fmt", "count", "last", "event_ms",
                 "t_last", "readers", "data")

    def __init__(self, num: int, cob_id: int, trans_type: int, objects: list[tuple[int, int]],
                 fmt: str, event_ms: int) -> None:
        self.num, self.cob_id, self.trans_type = num, cob_id, trans_type
        self.objects, self.fmt = objects, struct.Struct("<" + fmt)
        self.count = 0  #: SYNCs since the last transmission
        self.last: bytes | None = None
        self.event_ms = event_ms
        self.t_last = -math.inf
        self.readers: tuple[Reader, ...] = ()
        self.data: Callable[[], bytes] = bytes  #: the data field now (set with the readers)

    def read_with(self, readers: tuple[Reader, ...]) -> None:
        """Read the mapped objects with ``readers`` (one per object, in map order)."""
        self.readers = readers
        self.data = _packer(self.fmt, readers)


class _Rpdo:
    __slots__ = ("num", "cob_id", "trans_type", "objects", "fmt", "latched")

    def __init__(self, num: int, cob_id: int, trans_type: int, objects: list[tuple[int, int]],
                 fmt: str) -> None:
        self.num, self.cob_id, self.trans_type = num, cob_id, trans_type
        self.objects, self.fmt = objects, struct.Struct("<" + fmt)
        self.latched: tuple[Any, ...] | None = None  #: received, waiting for the next SYNC


class SimNode:
    """What every simulated device does: OD, SDO, NMT, heartbeat, EMCY and PDOs."""

    profile: ClassVar[int] = 0
    eds_name: ClassVar[str] = ""

    def __init__(self, name: str, node_id: int, host: NodeHost, eds: Path | None = None) -> None:
        self.name, self.node_id, self.host = name, node_id, host
        od = canopen.import_od(str(eds or EDS_DIR / self.eds_name), node_id)
        self.local = canopen.LocalNode(node_id, od)
        host.network.add_node(self.local)
        # NMT and the heartbeat are ours: canopen's NmtSlave sends no boot-up on a reset command
        # and runs its heartbeat as a python-can periodic task in wall time, off the SYNC clock.
        host.network.unsubscribe(0, self.local.nmt.on_command)
        self.local.nmt.start_heartbeat = self._no_periodic_task  # type: ignore[method-assign]
        self.local.nmt.stop_heartbeat = self._no_periodic_task  # type: ignore[method-assign]
        self.local.add_read_callback(self._on_sdo_read)
        self.local.add_write_callback(self._on_sdo_write)
        self.nmt = _INITIALISING
        self._cache: dict[int, Any] = {}  #: index << 8 | subindex -> value (no tuple per lookup)
        #: values computed from parameters (asked every SYNC), forgotten whenever one changes
        self._derived: dict[str, Any] = {}
        self.tpdos: list[_Tpdo] = []
        self._sync_tpdos: list[_Tpdo] = []  #: transmission types 0-240
        self._event_tpdos: list[_Tpdo] = []  #: 254, 255
        self.rpdos: dict[int, _Rpdo] = {}
        self._pdo_stale = True
        self.hb_next = -math.inf
        self.emcy_count = 0
        self.error_register = 0
        self.rpdo_errors = 0

    # ---- object dictionary ----------------------------------------------------------------------
    @staticmethod
    def _no_periodic_task(*_args: Any) -> None:
        return None

    def _var(self, index: int, subindex: int) -> ODVariable:
        obj = self.local.object_dictionary[index]
        return obj if isinstance(obj, ODVariable) else obj[subindex]

    def param(self, index: int, subindex: int = 0) -> Any:
        """A parameter's current value (what the master wrote, else the EDS default)."""
        key = index << 8 | subindex
        try:
            return self._cache[key]
        except KeyError:
            pass
        var = self._var(index, subindex)
        value = var.decode_raw(self.local.get_data(index, subindex))
        self._cache[key] = value
        return value

    def has(self, index: int, subindex: int = 0) -> bool:
        od = self.local.object_dictionary
        if index not in od:
            return False
        obj = od[index]
        return isinstance(obj, ODVariable) or subindex in obj

    def value(self, index: int, subindex: int) -> int | float | None:
        """A process value (served live to SDO and TPDOs); None: not a process object."""
        read = self.reader(index, subindex)
        return None if read is None else read()

    def reader(self, index: int, subindex: int) -> Reader | None:
        """The reader of a process object's live value (None: not a process object, its value is
        the parameter). The one table of process objects: SDO uploads and TPDOs both use it."""
        if index == 0x1001:
            return lambda: self.error_register
        return None

    def _mapped_reader(self, index: int, subindex: int) -> Reader:
        """What a TPDO reads for a mapped object: the live value, else the parameter (read
        each time: the master may write it)."""
        return self.reader(index, subindex) or partial(self.param, index, subindex)

    def write_value(self, index: int, subindex: int, value: Any) -> None:
        """Apply a written process value (RPDO or SDO). May raise SdoAbortedError."""

    def _on_sdo_read(self, index: int, subindex: int, od: ODVariable) -> Any:
        fault = self.host.faults.misreported(self.name, index, subindex, self.host.now())
        if fault is not None:
            return fault
        return self.value(index, subindex)

    def _on_sdo_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        self._cache.pop(index << 8 | subindex, None)
        self._derived.clear()
        if 0x1400 <= index < 0x1C00:
            if self.nmt is _OPERATIONAL and not self._mapping_change_allowed(index, subindex, data):
                raise SdoAbortedError(ABORT_NOT_IN_STATE)
            self._pdo_stale = True
        self.write_value(index, subindex, od.decode_raw(data))

    def _mapping_change_allowed(self, index: int, subindex: int, data: bytes) -> bool:
        # CiA 301: a PDO's map or transmission type changes only while its COB-ID is invalid
        return True

    # ---- NMT --------------------------------------------------------------------------------------
    def boot(self, reset_application: bool = False) -> None:
        """Power-on / reset: restore the communication (and application) objects, boot up."""
        keep = {i: s for i, s in self.local.data_store.items()
                if not reset_application and not 0x1000 <= i < 0x2000}
        self.local.data_store.clear()
        self.local.data_store.update(keep)
        self._cache.clear()
        self._derived.clear()
        self._pdo_stale = True
        self.hb_next = -math.inf
        if reset_application:
            self.reset_application()
        self.nmt = _PRE_OPERATIONAL
        self.host.transmit(self, "heartbeat", 0x700 + self.node_id, b"\x00")  # boot-up

    def reset_application(self) -> None:
        """Back to power-on values of the profile objects."""

    def nmt_command(self, command: int) -> None:
        if command == 0x01:
            self.nmt = _OPERATIONAL
            self._compile_pdos()
        elif command == 0x02:
            self.nmt = _STOPPED
        elif command == 0x80:
            self.nmt = _PRE_OPERATIONAL
        elif command == 0x81:
            self.boot(reset_application=True)
        elif command == 0x82:
            self.boot()

    # ---- PDOs -------------------------------------------------------------------------------------
    def _read_map(self, map_index: int) -> tuple[list[tuple[int, int]], str] | None:
        n = self.param(map_index, 0)
        objects, fmt = [], ""
        for sub in range(1, n + 1):
            entry = self.param(map_index, sub)
            index, subindex, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            if not self.has(index, subindex):
                return None
            code = _FMT.get(self._var(index, subindex).data_type)
            if code is None or struct.calcsize("<" + code) * 8 != bits:
                return None
            objects.append((index, subindex))
            fmt += code
        return objects, fmt

    def _compile_pdos(self) -> None:
        """Build the PDO codecs from the node's own communication and mapping objects."""
        self.tpdos, self.rpdos = [], {}
        for num in range(1, 513):
            if not self.has(0x1800 + num - 1, 1):
                break
            cob = self.param(0x1800 + num - 1, 1)
            if cob & 0x80000000:
                continue
            mapped = self._read_map(0x1A00 + num - 1)
            if mapped is None:
                continue
            event = self.param(0x1800 + num - 1, 5) if self.has(0x1800 + num - 1, 5) else 0
            tpdo = _Tpdo(num, cob & 0x7FF, self.param(0x1800 + num - 1, 2), *mapped, event_ms=event)
            tpdo.read_with(tuple(self._mapped_reader(i, s) for i, s in tpdo.objects))
            self.tpdos.append(tpdo)
        for num in range(1, 513):
            if not self.has(0x1400 + num - 1, 1):
                break
            cob = self.param(0x1400 + num - 1, 1)
            if cob & 0x80000000:
                continue
            mapped = self._read_map(0x1600 + num - 1)
            if mapped is not None:
                self.rpdos[cob & 0x7FF] = _Rpdo(num, cob & 0x7FF, self.param(0x1400 + num - 1, 2),
                                                *mapped)
        self._sync_tpdos = [tpdo for tpdo in self.tpdos if tpdo.trans_type <= 240]
        self._event_tpdos = [tpdo for tpdo in self.tpdos if tpdo.trans_type >= 254]
        self._pdo_stale = False

    def on_rpdo(self, rpdo: _Rpdo, data: bytes) -> None:
        if len(data) != rpdo.fmt.size:
            self.rpdo_errors += 1
            self.emcy(0x8210, 0x10, bytes((rpdo.num,)))  # PDO not processed due to length error
            return
        values = rpdo.fmt.unpack(data)
        if rpdo.trans_type <= 240:
            rpdo.latched = values  # synchronous: actuated at the next SYNC
        else:
            self._apply_rpdo(rpdo, values)

    def _apply_rpdo(self, rpdo: _Rpdo, values: tuple[Any, ...]) -> None:
        for (index, subindex), value in zip(rpdo.objects, values):
            try:
                self.write_value(index, subindex, value)
            except SdoAbortedError:
                pass  # a value the device refuses is ignored, as the object would refuse it

    def apply_sync_rpdos(self) -> None:
        for rpdo in self.rpdos.values():
            if rpdo.latched is not None:
                values, rpdo.latched = rpdo.latched, None
                self._apply_rpdo(rpdo, values)

    def send_sync_tpdos(self) -> None:
        if self.nmt is not _OPERATIONAL:
            return
        if self._pdo_stale:
            self._compile_pdos()
        for tpdo in self._sync_tpdos:
            tt = tpdo.trans_type
            tpdo.count += 1
            if tt == 0:  # acyclic synchronous: at the SYNC, if the data changed
                data = tpdo.data()
                if data != tpdo.last:
                    tpdo.last = data
                    self.host.transmit(self, "tpdo", tpdo.cob_id, data)
            elif tpdo.count >= tt:
                tpdo.count = 0
                self.host.transmit(self, "tpdo", tpdo.cob_id, tpdo.data())

    def send_event_tpdos(self, t: float) -> None:
        """Event-driven TPDOs (254/255): on change of their data, or when the event timer runs out."""
        if not self._event_tpdos and not self._pdo_stale or self.nmt is not _OPERATIONAL:
            return  # (the common case first: asked at every SYNC and every RPDO, mostly for none)
        if self._pdo_stale:
            self._compile_pdos()
        for tpdo in self._event_tpdos:
            data = tpdo.data()
            timer = tpdo.event_ms > 0 and t - tpdo.t_last >= tpdo.event_ms * 1e-3 - 1e-12
            if data != tpdo.last or timer:
                tpdo.last, tpdo.t_last = data, t
                self.host.transmit(self, "tpdo", tpdo.cob_id, data)

    # ---- heartbeat and EMCY ---------------------------------------------------------------------
    def heartbeat_due(self, t: float) -> None:
        if self.nmt is _INITIALISING:
            period_ms = 0
        else:  # param(0x1017, 0), its cached value read here (three nodes ask at every SYNC)
            period_ms = self._cache.get(_PRODUCER_HEARTBEAT_KEY)
            if period_ms is None:
                period_ms = self.param(0x1017, 0)
        if period_ms <= 0:
            self.hb_next = -math.inf
            return
        if t + 1e-12 < self.hb_next:
            return
        period = period_ms * 1e-3
        self.hb_next = t + period if not math.isfinite(self.hb_next) else self.hb_next + period
        if self.hb_next <= t:
            self.hb_next = t + period  # a long pause: keep the period, drop the phase
        if self.host.faults.first("heartbeat_stop", self.name, t) is None:
            self.host.transmit(self, "heartbeat", 0x700 + self.node_id, bytes((int(self.nmt),)))

    def emcy(self, code: int, register: int, manufacturer: bytes = b"") -> None:
        """Send an EMCY (COB-ID from 0x1014) and update the error register."""
        self.error_register = register if code else 0
        self.emcy_count += 1
        cob = self.param(0x1014, 0) if self.has(0x1014) else 0x80 + self.node_id
        if cob & 0x80000000 or self.nmt is _STOPPED:
            return
        data = struct.pack("<HB5s", code, register, manufacturer[:5].ljust(5, b"\0"))
        self.host.transmit(self, "emcy", cob & 0x7FF, data)

    # ---- the cycle (called by the mill at each SYNC, after the plant step) -----------------------------
    def sample(self, x: float, p1: float, p2: float, omega: float, t: float) -> None:
        """Take this SYNC's sensor sample (all nodes see the same one)."""


def error_register_for(code: int) -> int:
    """CiA 301 error register bits for an EMCY code: generic + the class bit."""
    reg = 0x01
    top = code >> 12
    if top == 0x2:
        reg |= 0x02
    elif top == 0x3:
        reg |= 0x04
    elif top == 0x4:
        reg |= 0x08
    elif code >> 8 in (0x81, 0x82):
        reg |= 0x10
    elif code >> 8 == 0xFF:
        reg |= 0x80
    return reg


class DriveState(enum.IntEnum):
    """CiA 402 power states (the sim's own numbering)."""

    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


#: DriveState members as module constants (see the Nmt ones above)
_NOT_READY, _SWITCH_ON_DISABLED = DriveState.NOT_READY, DriveState.SWITCH_ON_DISABLED
_READY_TO_SWITCH_ON, _SWITCHED_ON = DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON
_OPERATION_ENABLED, _QUICK_STOP_ACTIVE = DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE
_FAULT_REACTION_ACTIVE, _FAULT = DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT

#: statusword bits 0-6 per state (CiA 402 table), plus bit 4 voltage enabled where powered
_SW = {
    _NOT_READY: 0x0000,
    _SWITCH_ON_DISABLED: 0x0040,
    _READY_TO_SWITCH_ON: 0x0021,
    _SWITCHED_ON: 0x0033,
    _OPERATION_ENABLED: 0x0037,
    _QUICK_STOP_ACTIVE: 0x0017,
    _FAULT_REACTION_ACTIVE: 0x001F,
    _FAULT: 0x0008,
}
SW_REMOTE, SW_TARGET_REACHED, SW_INTERNAL_LIMIT, SW_FOLLOWS = 0x0200, 0x0400, 0x0800, 0x1000

CSV, PV = 9, 3


class DriveNode(SimNode):
    """The pump's servo drive (CiA 402), velocity units from 0x60A9 (0xFDB44700 = 0.001 rpm).

    The drive's output ``u`` [rad/s] is the motor speed command the plant integrates over the
    next period: CSV follows 0x60FF at each SYNC; PV ramps to it with 0x6083/0x6084; quick stop
    and fault reactions ramp to zero with 0x6085; any other state drives nothing (u = 0).
    """

    profile = 402
    eds_name = "agc_drive.eds"

    def __init__(self, name: str, node_id: int, host: NodeHost, eds: Path | None = None) -> None:
        super().__init__(name, node_id, host, eds)
        self.state = _SWITCH_ON_DISABLED
        self.controlword = 0
        self.target = 0  #: [velocity units] 0x60FF
        self.mode = 0  #: 0x6060
        self.u = 0.0  #: [rad/s] output over the coming period
        self.error_code = 0  #: 0x603F
        self.limited = False
        #: the last SYNC's sample (x, p1, p2, omega, velocity factor); None before the first
        self._sample: tuple[float, float, float, float, float] | None = None
        self.master_hb_last = -math.inf  #: [s] when the master's heartbeat was last seen
        self.master_hb_lost = False
        self.n = 0.0  #: [rad/s] true motor speed at the last SYNC
        self._fired: set[int] = set()

    def reset_application(self) -> None:
        self.state = _SWITCH_ON_DISABLED
        self.controlword = self.target = self.mode = self.error_code = 0
        self.u = 0.0

    def boot(self, reset_application: bool = False) -> None:
        # CiA 301: a reset restores 0x1016 and the consumer starts again with the first
        # heartbeat it receives; the last session's master (its time, its loss) is forgotten
        self.master_hb_last, self.master_hb_lost = -math.inf, False
        super().boot(reset_application)

    # ---- units --------------------------------------------------------------------------------------
    @property
    def velocity_factor(self) -> float:
        """[rad/s] per velocity unit, from 0x60A9 (prefix, unit, denominator)."""
        factor = self._derived.get("velocity_factor")  # asked several times per SYNC
        if factor is None:
            factor = self._derived["velocity_factor"] = _velocity_factor(self.param(0x60A9, 0))
        return factor  # type: ignore[no-any-return]

    def speed_limit(self) -> float:
        """[rad/s] from 0x6080 (rpm) and 0x607F (velocity units)."""
        limit = self._derived.get("speed_limit")
        if limit is None:
            limit = self._derived["speed_limit"] = min(self.param(0x6080, 0) * _TWO_PI / 60.0,
                                                       self.param(0x607F, 0) * self.velocity_factor)
        return limit  # type: ignore[no-any-return]

    # ---- process image ----------------------------------------------------------------------------
    def statusword(self) -> int:
        sw = _SW[self.state] | SW_REMOTE
        if self.state is _OPERATION_ENABLED:
            if self.mode == CSV:
                sw |= SW_FOLLOWS
            elif self.mode == PV and abs(self.u - self.target * self.velocity_factor) < 1e-9:
                sw |= SW_TARGET_REACHED
            if self.limited:
                sw |= SW_INTERNAL_LIMIT
        return sw

    def reader(self, index: int, subindex: int) -> Reader | None:
        if index == 0x6041:
            return self.statusword
        if index == 0x606C:
            return self._vel_raw
        if index == 0x6077:
            return self._torque_raw
        if index == 0x6061:
            return lambda: self.mode
        if index == 0x6064:
            return self._pos_raw
        if index == 0x60FF:
            return lambda: self.target
        if index == 0x6040:
            return lambda: self.controlword
        if index == 0x603F:
            return lambda: self.error_code
        if index == 0x2110:
            return self._ext_pos_raw
        if index == 0x2111 and subindex in (1, 2):
            return lambda: self.ext_p_raw[subindex - 1]
        if index == 0x60E5 and subindex == 1:
            return self._roll_raw
        return super().reader(index, subindex)

    def write_value(self, index: int, subindex: int, value: Any) -> None:
        if index == 0x6040:
            self.apply_controlword(int(value))
        elif index == 0x60FF:
            self.target = int(value)
        elif index == 0x6060:
            supported = self.param(0x6502, 0)
            bit = {CSV: 1 << 8, PV: 1 << 2}.get(int(value))
            if bit is None or not supported & bit:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self.mode = int(value)

    # ---- CiA 402 state machine ------------------------------------------------------------------
    def apply_controlword(self, cw: int) -> None:
        """Transitions 2-12, 15, 16 of CiA 402 on a new controlword (bits 0-3 and 7)."""
        if self.state is _OPERATION_ENABLED and cw & 0x0F == 0x0F:
            self.controlword = cw  # enable operation, held (every SYNC of a run): no transition
            return
        rising_reset = bool(cw & 0x80) and not self.controlword & 0x80
        self.controlword = cw
        s = self.state
        if s is _FAULT:
            if rising_reset:
                self.state = _SWITCH_ON_DISABLED  # 15
                self.error_code = 0
                self.emcy(0x0000, 0x00)  # error reset
            return
        if s in (_NOT_READY, _FAULT_REACTION_ACTIVE):
            return
        disable_voltage = not cw & 0x02
        quick_stop = bool(cw & 0x02) and not cw & 0x04
        shutdown = cw & 0x07 == 0x06
        switch_on = cw & 0x0F == 0x07
        enable = cw & 0x0F == 0x0F
        if s is _SWITCH_ON_DISABLED:
            if shutdown:
                self.state = _READY_TO_SWITCH_ON  # 2
        elif s is _READY_TO_SWITCH_ON:
            if disable_voltage or quick_stop:
                self.state = _SWITCH_ON_DISABLED  # 7
            elif switch_on:
                self.state = _SWITCHED_ON  # 3
            elif enable:
                self.state = _OPERATION_ENABLED  # 3 + 4
                self._on_enable()
        elif s is _SWITCHED_ON:
            if disable_voltage or quick_stop:
                self.state = _SWITCH_ON_DISABLED  # 10
            elif shutdown:
                self.state = _READY_TO_SWITCH_ON  # 6
            elif enable:
                self.state = _OPERATION_ENABLED  # 4
                self._on_enable()
        elif s is _OPERATION_ENABLED:
            if disable_voltage:
                self.state = _SWITCH_ON_DISABLED  # 9
            elif quick_stop:
                self.state = _QUICK_STOP_ACTIVE  # 11
                self._quick_stop_entered()
            elif shutdown:
                self.state = _READY_TO_SWITCH_ON  # 8
            elif switch_on:
                self.state = _SWITCHED_ON  # 5
        elif s is _QUICK_STOP_ACTIVE:
            if disable_voltage:
                self.state = _SWITCH_ON_DISABLED  # 12
            elif enable and 5 <= self.param(0x605A, 0) <= 8:
                self.state = _OPERATION_ENABLED  # 16
        if self.state not in (_OPERATION_ENABLED, _QUICK_STOP_ACTIVE,
                              _FAULT_REACTION_ACTIVE):
            self.u = 0.0  # power stage off: nothing driven

    def _on_enable(self) -> None:
        # PV starts its ramp from the motor's present speed; CSV takes the target at the SYNC
        self.u = self.n

    def _quick_stop_entered(self) -> None:
        if self.param(0x605A, 0) == 0:
            self.state = _SWITCH_ON_DISABLED  # option 0: disable drive function
            self.u = 0.0

    def fault(self, code: int) -> None:
        """An internal fault: EMCY, then FAULT REACTION ACTIVE (13) and FAULT once stopped (14)."""
        if self.state in (_FAULT, _FAULT_REACTION_ACTIVE):
            return
        self.error_code = code
        self.emcy(code, error_register_for(code))
        self.state = _FAULT_REACTION_ACTIVE
        if self.param(0x605E, 0) == 0:
            self.state = _FAULT  # reaction 0: disable drive, motor coasts
            self.u = 0.0

    def master_heartbeat(self, node_id: int, t: float) -> None:
        entry = self.param(0x1016, 1)
        if (entry >> 16) & 0x7F == node_id:
            self.master_hb_last = t
            self.master_hb_lost = False

    def _check_master_heartbeat(self, t: float) -> None:
        entry = self.param(0x1016, 1)
        timeout = (entry & 0xFFFF) * 1e-3
        if timeout <= 0 or not math.isfinite(self.master_hb_last) or self.master_hb_lost:
            return  # consumption starts with the first heartbeat received
        if t - self.master_hb_last <= timeout + 1e-12:
            return
        self.master_hb_lost = True
        self.emcy(0x8130, 0x11)  # life guard / heartbeat error
        behaviour = self.param(0x1029, 1) if self.has(0x1029, 1) else 0
        reaction = self.param(0x6007, 0)
        if reaction == 1:
            self.fault(0x8130)
        elif reaction == 2:
            self.apply_controlword(0x0000)
        elif reaction == 3 and self.state is _OPERATION_ENABLED:
            self.apply_controlword(0x0002)
        if behaviour == 0 and self.nmt is _OPERATIONAL:
            self.nmt = _PRE_OPERATIONAL
        elif behaviour == 2:
            self.nmt = _STOPPED

    def update(self, t: float, dt: float, n: float) -> None:
        """At the SYNC: watchdog, injected faults, then the output for the next period."""
        self.n = n
        if self.nmt is not _INITIALISING:
            self._check_master_heartbeat(t)
        faults = self.host.faults
        if faults.faults:  # (no generator to make for an empty plan: every SYNC)
            for f in faults.active("drive_fault", self.name, t):
                if id(f) not in self._fired:  # a fault fires once, at its start; a later one too
                    self._fired.add(id(f))
                    self.fault(int(f.get("code", 0x2310)))
                    break
        s = self.state
        factor = self.velocity_factor
        vmax = self.speed_limit()
        if s is _OPERATION_ENABLED:
            target = self.target * factor
            self.limited = abs(target) > vmax
            target = max(-vmax, min(vmax, target))
            if self.mode == CSV:
                self.u = target
            elif self.mode == PV:
                rate = self.param(0x6083 if abs(target) > abs(self.u) else 0x6084, 0) * factor
                self.u = _ramp(self.u, target, rate * dt)
            else:
                self.u = 0.0
        elif s in (_QUICK_STOP_ACTIVE, _FAULT_REACTION_ACTIVE):
            self.u = _ramp(self.u, 0.0, self.param(0x6085, 0) * factor * dt)
            stopped = self.u == 0.0 and abs(n) <= self.param(0x606F, 0) * factor
            if stopped and s is _FAULT_REACTION_ACTIVE:
                self.state = _FAULT  # 14
            elif stopped and self.param(0x605A, 0) <= 4:
                self.state = _SWITCH_ON_DISABLED  # 12 (automatic after the stop)
        else:
            self.u = 0.0

    def sample(self, x: float, p1: float, p2: float, omega: float, t: float) -> None:
        """Keep this SYNC's sample with this SYNC's velocity unit. The raw process values are
        computed from it when a TPDO or an SDO upload reads them (most are mapped in no TPDO):
        the values a computation at the sample gives, since the plant does not move before the
        next SYNC (in a free run without SYNC, the shaft angle and roll speed are read as they
        are then)."""
        self._sample = (x, p1, p2, omega, self.velocity_factor)

    # ---- the raw process values of the last sample (0 before the first) -------------------------
    def _vel_raw(self) -> int:
        """0x606C velocity actual value [velocity units]."""
        s = self._sample
        return 0 if s is None else _clamp_i32(s[3] / s[4])

    def _torque_raw(self) -> int:
        """0x6077 torque actual value [per mille of 0x6076], the ideal pump torque."""
        s = self._sample
        if s is None:
            return 0
        rated = self.param(0x6076, 0) * 1e-3  # [N m]
        torque = self.host.pump_displacement() * (s[1] - s[2])  # [N m]
        return _clamp_i16(1000.0 * torque / rated) if rated > 0 else 0

    def _pos_raw(self) -> int:
        """0x6064 position actual value [1/65536 revolution], the motor shaft's angle."""
        return 0 if self._sample is None else _clamp_i32(self.host.motor_angle() / _TWO_PI * 65536.0)

    def _ext_pos_raw(self) -> int:
        """0x2110 the cylinder's position from the drive's external input [nm]."""
        s = self._sample
        return 0 if s is None else _clamp_i32(s[0] * 1e9)

    def _roll_raw(self) -> int:
        """0x60E5:1 the second encoder, the work roll [velocity units] (no roll: NaN -> 0)."""
        s = self._sample
        return 0 if s is None else _clamp_i32(self.host.roll_speed() / s[4])

    vel_raw = property(_vel_raw)
    torque_raw = property(_torque_raw)
    pos_raw = property(_pos_raw)
    ext_pos_raw = property(_ext_pos_raw)
    roll_raw = property(_roll_raw)

    @property
    def ext_p_raw(self) -> tuple[int, int]:
        """0x2111:1, 2 both chamber pressures from the drive's external inputs [Pa]."""
        s = self._sample
        return (0, 0) if s is None else (_clamp_i32(s[1]), _clamp_i32(s[2]))


def _velocity_factor(code: int) -> float:
    """[rad/s] per velocity unit of a 0x60A9 code (prefix, unit, denominator)."""
    prefix = struct.unpack("b", bytes((code >> 24,)))[0]
    per_rev = _TWO_PI if (code >> 16) & 0xFF == 0xB4 else 1.0  # 0xB4: revolution
    per_time = 60.0 if (code >> 8) & 0xFF == 0x47 else 1.0  # 0x47: minute
    return 10.0 ** prefix * per_rev / per_time


def _ramp(u: float, target: float, step: float) -> float:
    if step <= 0.0:
        return u
    if target > u:
        return min(target, u + step)
    return max(target, u - step)


class EncoderNode(SimNode):
    """The cylinder's absolute linear encoder (CiA 406): 0x6004 in steps of 0x6005:1 nm."""

    profile = 406
    eds_name = "agc_encoder.eds"

    def __init__(self, name: str, node_id: int, host: NodeHost, eds: Path | None = None) -> None:
        super().__init__(name, node_id, host, eds)
        self.position_raw = 0
        self.alarms = 0
        self._stuck_reported = False
        self._range_reported = False

    def reader(self, index: int, subindex: int) -> Reader | None:
        if index == 0x6004:
            return lambda: self.position_raw
        if index == 0x6503:
            return lambda: self.alarms
        return super().reader(index, subindex)

    def sample(self, x: float, p1: float, p2: float, omega: float, t: float) -> None:
        step = self._derived.get("step")
        if step is None:
            step = self._derived["step"] = self.param(0x6005, 1) * 1e-9  # [m]
        faults = self.host.faults
        if not faults.faults and not self._stuck_reported and not self._range_reported:
            self.position_raw = _clamp_i32(x / step)  # the common case: what the end below does
            return
        stuck = faults.first("sensor_stuck", self.name, t)
        wild = faults.first("out_of_range", self.name, t)
        if stuck is None and self._stuck_reported:
            self._stuck_reported = False
            self._clear_alarm(0x0001)
        if wild is None and self._range_reported:
            self._range_reported = False
            self._clear_alarm(0x0002)
        if stuck is not None:
            if stuck.get("emcy", True) and not self._stuck_reported:
                self.alarms |= 0x0001
                self.emcy(0xFF02, error_register_for(0xFF02), b"\x01")
            self._stuck_reported = True
            return  # the position value stays frozen
        if wild is not None:
            self.position_raw = clamp_int(float(wild.get("value", -1.0)) / step, "i")
            if not self._range_reported:
                self.alarms |= 0x0002
                self.emcy(0xFF01, error_register_for(0xFF01), b"\x01")
            self._range_reported = True
            return
        self.position_raw = _clamp_i32(x / step)

    def _clear_alarm(self, bit: int) -> None:
        """The condition is gone: clear its alarm; with none left, EMCY error reset (CiA 301)."""
        self.alarms &= ~bit
        if not self.alarms:
            self.emcy(0x0000, 0x00)


#: CiA 303-2 unit codes of 0x6131 that the pressure node knows: unit -> Pa per unit
_PRESSURE_UNITS = {0x22: 1.0, 0x4E: 1.0e5}  # Pa, bar


class PressureNode(SimNode):
    """Two chamber pressure transducers behind one CiA 404 analog input node.

    Channel 1 = cap side (p_a), channel 2 = rod side (p_b). Process values: 0x9130 INTEGER32 and
    0x6130 REAL32 in the unit of 0x6131 (prefix and unit, CiA 303-2) with 0x6132 decimal digits.
    """

    profile = 404
    eds_name = "agc_pressure.eds"

    def __init__(self, name: str, node_id: int, host: NodeHost, eds: Path | None = None) -> None:
        super().__init__(name, node_id, host, eds)
        self.pv = [0.0, 0.0]  #: in the physical unit (with decimal digits applied)
        self._units: dict[tuple[int, int], float] = {}  #: (0x6131, 0x6132) -> Pa per count
        self.status = [0, 0]
        self._reported = [False, False]

    def _unit(self, ch: int) -> float:
        """[Pa] per count of the integer PV of channel ``ch`` (1 or 2)."""
        key = (self.param(0x6131, ch), self.param(0x6132, ch))
        unit = self._units.get(key)  # asked per channel per SYNC; the unit objects rarely change
        if unit is None:
            code, digits = key
            prefix = struct.unpack("b", bytes((code >> 24,)))[0]
            per_unit = _PRESSURE_UNITS.get((code >> 16) & 0xFF, 1.0)
            unit = self._units[key] = per_unit * 10.0 ** prefix / 10.0 ** digits
        return unit

    def reader(self, index: int, subindex: int) -> Reader | None:
        if subindex in (1, 2):
            ch = subindex - 1
            if index == 0x9130:
                return lambda: _clamp_i32(self.pv[ch])
            if index == 0x6130:
                return lambda: self.pv[ch] / 10.0 ** self.param(0x6132, subindex)
            if index == 0x6150:
                return lambda: self.status[ch]
        return super().reader(index, subindex)

    def sample(self, x: float, p1: float, p2: float, omega: float, t: float) -> None:
        faults = self.host.faults
        reported = self._reported
        if not faults.faults and not reported[0] and not reported[1]:
            pv = self.pv  # the common case: what the loop below does without faults
            units = self._derived.get("units")
            if units is None:
                units = self._derived["units"] = (self._unit(1), self._unit(2))
            pv[0] = p1 / units[0]
            pv[1] = p2 / units[1]
            return
        stuck = faults.first("sensor_stuck", self.name, t)
        wild = faults.first("out_of_range", self.name, t)
        if stuck is None and wild is None and any(self._reported):
            self._reported = [False, False]
            self.status = [v & ~0x07 for v in self.status]  # over/under range, invalid: gone
            self.emcy(0x0000, 0x00)  # error reset (CiA 301)
        for ch, p in ((1, p1), (2, p2)):
            if stuck is not None and stuck.get("channel", ch) == ch:
                if stuck.get("emcy", True) and not self._reported[ch - 1]:
                    self.status[ch - 1] |= 0x01
                    self.emcy(0xFF02, error_register_for(0xFF02), bytes((ch,)))
                self._reported[ch - 1] = True
                continue
            if wild is not None and wild.get("channel", ch) == ch:
                p = float(wild.get("value", 4.5e7))
                if not self._reported[ch - 1]:
                    self.status[ch - 1] |= 0x02 if p > 0 else 0x04
                    self.emcy(0xFF01, error_register_for(0xFF01), bytes((ch,)))
                self._reported[ch - 1] = True
            self.pv[ch - 1] = p / self._unit(ch)
