"""``SimulatedMill``: the plant behind simulated CANopen nodes on a python-can bus (the HIL entry point).

The mill listens on one bus handle. Each frame it receives is handled at once, in order: NMT,
SDO (answered from the nodes' object dictionaries), heartbeats (the drive's consumer watches the
master), RPDOs (synchronous ones latched until the next SYNC) and SYNC. At SYNC(k) the mill

1. advances the plant from t_{k-1} to t_k with the drive output of that period (not at k = 0),
2. actuates the RPDOs received since SYNC(k-1) (controlword, target velocity),
3. runs the drive's watchdog, the injected faults and its state machine: the output for the
   next period,
4. samples the sensors once (one noise draw per SYNC, as the in-process ``SimHardware``),
5. sends heartbeats that are due, then the synchronous TPDOs (drive, encoder, pressure).

So the command of cycle k-1 acts over [t_k, t_k+1] and the TPDOs of SYNC(k) carry the state at
t_k: the same one-period, zero-order-hold timing as ``sim_backend.inprocess.SimHardware``.

Two ways to run it (docs/can.md 5):

* **Lockstep** (tests, ``agc-run --clock lockstep``): no thread. A :class:`LockstepBus` handle
  from :meth:`SimulatedMill.lockstep_bus` makes the mill serve every frame in the sender's own
  ``send()``, so when ``send(SYNC)`` returns, the TPDOs of that SYNC are already queued for the
  master. Deterministic, no wake-up latency, no waiting for frames that will never come (a
  dropped TPDO is simply absent). :meth:`service` does the same by hand for a plain bus.
* **Threaded** (:meth:`start`; ``agc-sim`` on vcan0, any master that is not ours): a thread
  blocks on the bus and serves frames as they arrive.

**SYNC producer** (threaded mode): a node whose 0x1005 has bit 30 set (the master writes it at
bring-up when it wants the node to produce the SYNC) sends SYNC every 0x1006 on the monotonic
clock, in PRE-OPERATIONAL and OPERATIONAL, and acts on its own SYNC as on any other (a sender
never receives its own frame back). :meth:`SimulatedMill.silence_sync` stops it, as a
producer that fails while the node lives on.

``clock="sync"`` (default) runs the simulation clock on the SYNC: t_k = k x period, and
heartbeats and faults follow it, so a run is the same however fast it goes. ``clock="wall"``
takes heartbeat and fault times from the monotonic clock (a master that stalls is noticed even
though no SYNC comes); the plant still steps one period per SYNC.
"""

from __future__ import annotations

import math
import random
import threading
import time
from dataclasses import dataclass
from typing import Any, Literal, Mapping, NamedTuple

import can
import canopen
from can.interfaces.virtual import VirtualBus

from agc_rt.model import CylinderParams
from drivers.canbus import ZeroCopyVirtualBus, data_frame
from sim_backend.faults import Fault, FaultPlan
from sim_backend.nodes import DriveNode, DriveState, EncoderNode, Nmt, PressureNode, SimNode
from sim_backend.plant import PumpCylinderPlant
from sim_backend.sensors import SensorParams, Sensors

SYNC_COB = 0x080
SYNC_PRODUCER_BIT = 1 << 30  #: 0x1005 bit 30 (CiA 301): this node produces the SYNC
#: socketcan error-frame classes (linux/can/error.h) the mill can report
CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x040, 0x100

#: Nmt members read per frame (a member read through its Enum class costs ~0.6 us on Python 3.11)
_INITIALISING, _PRE_OPERATIONAL = Nmt.INITIALISING, Nmt.PRE_OPERATIONAL
_OPERATIONAL = Nmt.OPERATIONAL


@dataclass(frozen=True, slots=True)
class MillNodes:
    """Node ids of the simulated devices (None: the mill has no such device)."""

    drive: int | None = 5
    encoder: int | None = 6
    pressure: int | None = 7

    def items(self) -> list[tuple[str, int]]:
        return [(name, nid) for name, nid in (("drive", self.drive), ("encoder", self.encoder),
                                              ("pressure", self.pressure)) if nid is not None]


class SyncRecord(NamedTuple):
    """What the mill did at one SYNC (``record=True``)."""

    k: int  #: SYNC index
    t: float  #: [s] simulation time of the SYNC
    drive: DriveState  #: drive state after the SYNC
    u: float  #: [rad/s] drive output for the coming period
    n: float  #: [rad/s] true motor speed at the SYNC
    x: float  #: [m] true piston position at the SYNC
    synced: bool = True  #: False: a step of the drive's own clock while no SYNC came (free run)


class _MillNetwork(canopen.Network):
    """canopen's Network without a Notifier: the mill feeds it frames and it sends through the mill
    (so the fault plan also applies to SDO answers)."""

    def __init__(self, mill: SimulatedMill) -> None:
        super().__init__(None)
        self._mill = mill

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        node = self._mill.node_by_id.get(can_id & 0x7F)
        self._mill.transmit(node, "sdo", can_id, bytes(data))


class _ServedBySend:
    """The lockstep behaviour (see :class:`LockstepBus`), on top of a virtual-bus handle class."""

    def __init__(self, mill: SimulatedMill, channel: Any, wait: bool = False, **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)  # type: ignore[call-arg]
        self._mill = mill
        self._wait = wait
        #: agc_rt.interfaces.InstantBus: an empty queue here means no frame is coming
        self.never_waits = not wait

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        super().send(msg, timeout)  # type: ignore[misc]
        self._mill.service()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return super().recv(timeout if self._wait else 0.0)  # type: ignore[misc,no-any-return]


class LockstepBus(_ServedBySend, ZeroCopyVirtualBus):
    """A virtual-bus handle whose frames the mill serves before ``send()`` returns.

    :param wait: False (for a control loop): ``recv`` never blocks, because in lockstep nothing
        can arrive later than the send that caused it. True (for a canopen Network's Notifier
        thread): ``recv`` blocks with its timeout as usual.

    Frames are not deep-copied (:class:`drivers.canbus.ZeroCopyVirtualBus`);
    :class:`CopyingLockstepBus` is the same on python-can's own ``VirtualBus``. When the mill is
    the frame's only receiver (no other handle on the channel, the common case of a run), the
    mill reads the sent frame itself (:meth:`SimulatedMill.serve`): no receivers' copy, no
    queue. It reads the identifier, flags and data, which sender and receivers share.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        mill = self._mill
        if len(self.channel) == 2 and self._open and mill.bus._open and not self.receive_own_messages:
            # the channel holds this handle's queue and the mill's: nobody else to deliver to
            mill.serve(msg)
        else:
            super().send(msg, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._wait or self._filters is not None or not self._open:
            return super().recv(timeout)
        items = self.queue.items  # type: ignore[attr-defined]
        return items.popleft() if items else None  # ZeroCopyVirtualBus.recv(0.0), one call less


class CopyingLockstepBus(_ServedBySend, VirtualBus):
    """:class:`LockstepBus` on python-can's ``VirtualBus`` as it is (a deep copy per frame and
    receiver): the reference a zero-copy run is held against (``zero_copy=False``)."""


class SimulatedMill:  # the sim_backend.nodes.NodeHost of its nodes
    """The plant and its CANopen nodes on ``bus``. Use as a context manager, or call :meth:`close`.

    :param params: the plant's truth.
    :param bus: the handle the mill listens and sends on (virtual for :meth:`lockstep_bus`).
    :param sensors: transducer model (its seed fixes the noise); default ``SensorParams()``.
    :param x0: [m] initial piston position (static equilibrium there); default ``params.x_ref``.
    :param nodes: node ids of the drive, encoder and pressure node.
    :param period: [s] SYNC period used until the master writes 0x1006 to the drive.
    :param clock: "sync" (simulation time = SYNC count x period) or "wall".
    :param substeps: plant integrator sub-steps per period (None: automatic).
    :param record: keep a :class:`SyncRecord` per SYNC in :attr:`history`.
    :param free_run: with ``clock="wall"`` in threaded mode: when no SYNC has come for two
        periods (a master that died), the drive's own control keeps running and the plant
        advances one period per period of wall time, without PDO exchange, as a real drive
        and cylinder would.
    :param own_bus: close ``bus`` in :meth:`close`.
    """

    def __init__(self, params: CylinderParams, bus: can.BusABC, *,
                 sensors: SensorParams | None = None, x0: float | None = None,
                 nodes: MillNodes = MillNodes(), period: float = 1e-3,
                 clock: Literal["sync", "wall"] = "sync", substeps: int | None = None,
                 record: bool = False, own_bus: bool = False, seed: int = 0,
                 free_run: bool = False) -> None:
        if clock not in ("sync", "wall"):
            raise ValueError(f"clock: must be 'sync' or 'wall', got {clock!r}")
        if not period > 0:
            raise ValueError(f"period: must be > 0 s, got {period}")
        self.plant = PumpCylinderPlant(params, substeps)
        self.plant.reset(params.x_ref if x0 is None else x0)
        self.sensors = Sensors(sensors or SensorParams())
        self.bus, self.own_bus = bus, own_bus
        #: the zero-copy channel builds the receivers' frame itself (one Message per frame)
        self._send_frame = bus.send_frame if isinstance(bus, ZeroCopyVirtualBus) else None
        self.period, self.clock = period, clock
        self.faults = FaultPlan()
        self.network = _MillNetwork(self)
        self.node_by_id: dict[int, SimNode] = {}
        self.drive: DriveNode | None = None
        self.encoder: EncoderNode | None = None
        self.pressure: PressureNode | None = None
        classes = {"drive": DriveNode, "encoder": EncoderNode, "pressure": PressureNode}
        for name, nid in nodes.items():
            node = classes[name](name, nid, self)
            setattr(self, name, node)
            self.node_by_id[nid] = node
        self.nodes: tuple[SimNode, ...] = tuple(self.node_by_id.values())
        self.sync_count = 0  #: SYNCs received
        self.t = 0.0  #: [s] simulation time (of the last SYNC, in clock "sync")
        self.record = record
        self.free_run = free_run
        self._t_step_wall = 0.0  #: monotonic time of the last plant step (free run)
        self.history: list[SyncRecord] = []
        self.frames_sent = 0
        self.frames_received = 0
        self.frames_blocked = 0  #: not sent because of an injected fault
        self._delayed: list[tuple[int, int, bytes]] = []  #: (release at SYNC count, COB-ID, data)
        self._bus_off = False
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0_wall = time.monotonic()
        self._extra_buses: list[can.BusABC] = []
        self._next_sync: float | None = None  #: monotonic deadline of the SYNC we produce
        self.sync_silenced = False  #: the SYNC producer has failed (silence_sync)
        self.syncs_produced = 0
        if self.drive is not None:
            # The drive was holding the cylinder before the master connected: its target is the
            # holding speed (in-process SimHardware starts the same way).
            d = self.drive
            d.target = round(self.plant.holding_speed / d.velocity_factor)
        for node in self.nodes:
            node.boot()

    # ---- construction helpers ---------------------------------------------------------------------
    @classmethod
    def virtual(cls, params: CylinderParams, channel: str, zero_copy: bool = True,
                **kwargs: Any) -> SimulatedMill:
        """A mill on its own handle of the in-process virtual bus ``channel`` (owned, closed with
        it). ``zero_copy``: its handle and its :meth:`lockstep_bus` handles do not deep-copy
        frames (:class:`~drivers.canbus.ZeroCopyVirtualBus`); False: python-can's ``VirtualBus``."""
        bus = ZeroCopyVirtualBus(channel=channel) if zero_copy else VirtualBus(channel=channel)
        try:
            return cls(params, bus, own_bus=True, **kwargs)
        except BaseException:
            bus.shutdown()
            raise

    def lockstep_bus(self, wait: bool = False, **kwargs: Any) -> LockstepBus | CopyingLockstepBus:
        """A new master-side handle on the mill's virtual channel whose sends the mill serves at
        once (see :class:`LockstepBus`; zero-copy if the mill's own handle is). Closed by
        :meth:`close` if still open."""
        if not isinstance(self.bus, VirtualBus):
            raise TypeError("lockstep_bus needs the mill on a virtual bus")
        if self._thread is not None:
            raise RuntimeError("lockstep_bus: the mill is running in its own thread; use a plain bus")
        kind = LockstepBus if isinstance(self.bus, ZeroCopyVirtualBus) else CopyingLockstepBus
        bus = kind(self, self.bus.channel_id, wait=wait, **kwargs)
        self._extra_buses.append(bus)
        return bus

    # ---- running ----------------------------------------------------------------------------------
    def service(self) -> int:
        """Serve every frame waiting on the mill's bus, now. Returns how many."""
        n = 0
        recv, on_frame = self.bus.recv, self.on_frame
        with self._lock:
            while (msg := recv(0.0)) is not None:
                on_frame(msg)
                n += 1
        return n

    def serve(self, msg: can.Message) -> None:
        """Handle ``msg`` now, after every frame already waiting on the mill's bus (in order):
        a lockstep sender's frame of which the mill is the only receiver."""
        with self._lock:
            if self.bus.queue.items:  # type: ignore[attr-defined]  (a ZeroCopyVirtualBus's FrameQueue)
                self.service()
            self.on_frame(msg)

    def start(self) -> SimulatedMill:
        """Serve the bus from a thread until :meth:`stop` (threaded mode)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="SimulatedMill", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(5.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        for bus in self._extra_buses:
            bus.shutdown()
        self._extra_buses.clear()
        if self.own_bus:
            self.bus.shutdown()

    def __enter__(self) -> SimulatedMill:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = 0.005 if self.clock == "wall" else 0.05
            wait = self._produce_sync_if_due()
            if wait is not None:
                timeout = min(timeout, wait)
            msg = self.bus.recv(timeout)
            with self._lock:
                if msg is not None:
                    self.on_frame(msg)
                if self.clock == "wall":
                    self._wall_tick()
                    if self.free_run:
                        self._free_steps()

    def sync_period(self) -> float | None:
        """[s] the period of the SYNC this mill produces: a node's 0x1005 has bit 30 (CiA 301)
        and it may send (pre-operational or operational); None: it produces none."""
        if self.sync_silenced:
            return None
        for node in self.nodes:
            if node.nmt in (Nmt.PRE_OPERATIONAL, Nmt.OPERATIONAL) and node.has(0x1005) \
                    and int(node.param(0x1005)) & SYNC_PRODUCER_BIT:
                us = node.param(0x1006)
                return us * 1e-6 if us > 0 else None
        return None

    def _produce_sync_if_due(self) -> float | None:
        """Produce the SYNC when it is due (absolute deadlines on the monotonic clock; periods
        already gone are skipped, the phase kept). Returns [s] until the next one, or None."""
        period = self.sync_period()
        if period is None:
            self._next_sync = None
            return None
        now = time.monotonic()
        if self._next_sync is None:
            self._next_sync = now + period
        if now < self._next_sync:
            return self._next_sync - now
        with self._lock:
            blocked = self._check_bus_off()
            if not blocked:
                self._send(SYNC_COB, b"")
            self.syncs_produced += 1
            self._on_sync(blocked=blocked)  # a node acts on the SYNC it sends, too
        late = time.monotonic() - self._next_sync
        self._next_sync += period * (1 + int(late // period))
        return max(0.0, self._next_sync - time.monotonic())

    def silence_sync(self) -> None:
        """The SYNC producer fails (the node itself lives on): no more SYNC from this mill."""
        self.sync_silenced = True

    def _wall_tick(self) -> None:
        t = self.now()
        self.t = t
        for node in self.nodes:
            node.heartbeat_due(t)
        if self.drive is not None and self.drive.nmt is not _INITIALISING:
            self.drive._check_master_heartbeat(t)

    def motor_angle(self) -> float:
        """[rad] the motor shaft's angle (the drive's position encoder reads it)."""
        return self.plant.state.theta

    def pump_displacement(self) -> float:
        """[m^3/rad] (the drive's torque reading)."""
        return self.plant.params.Dp

    def roll_speed(self) -> float:
        """[rad/s] the work roll's speed now (the drive's second encoder reads it, 0x60E5:1)."""
        return self.plant.params.disturbance.roll_speed(self.plant.t)

    def _free_steps(self) -> None:
        """Free run (see the class docstring): catch the plant up with the wall clock."""
        drive = self.drive
        if drive is None or self.sync_count == 0:
            return  # nothing moves before the master first synchronised the mill
        dt = self.dt
        now = time.monotonic()
        if now - self._t_step_wall < 2.0 * dt:
            return
        while self._t_step_wall + dt <= now:
            self._t_step_wall += dt
            self.plant.step(drive.u, dt)
            state = self.plant.state
            t = self.now()
            drive.update(t, dt, state.n)
            if self.record:
                self.history.append(SyncRecord(self.sync_count - 1, t, drive.state, drive.u,
                                               state.n, state.x, False))

    def now(self) -> float:
        """[s] the simulation clock."""
        if self.clock == "wall":
            return time.monotonic() - self._t0_wall
        return self.t

    def true_position(self) -> float:
        """[m] the plant's true piston position at the last SYNC (for metrics, not for control)."""
        return self.plant.state.x

    @property
    def dt(self) -> float:
        """[s] the SYNC period: the drive's 0x1006 once the master set it, else ``period``."""
        if self.drive is not None:
            us = self.drive.param(0x1006, 0)
            if us > 0:
                return us / 1e6
        return self.period

    # ---- frames in --------------------------------------------------------------------------------
    def on_frame(self, msg: can.Message) -> None:
        """Handle one received frame (what :meth:`service` and the thread do per frame)."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        self.frames_received += 1
        if self._delayed:
            self._release_delayed()
        cob = msg.arbitration_id
        data = bytes(msg.data)
        if (self._bus_off or self.faults.faults) and self._check_bus_off():
            if cob == SYNC_COB:
                self._on_sync(blocked=True)  # the SYNC is the simulation's clock, too
            return
        if cob == SYNC_COB:
            if len(data) <= 1:
                self._on_sync()
            return
        if cob == 0x000:
            if len(data) == 2:
                for node in self.nodes:
                    if data[1] in (0, node.node_id):
                        node.nmt_command(data[0])
            return
        fn, nid = cob & 0x780, cob & 0x7F
        if fn == 0x700:
            if self.drive is not None:
                self.drive.master_heartbeat(nid, self.now())
            return
        if fn == 0x600:
            node = self.node_by_id.get(nid)
            if node is not None and node.nmt in (_PRE_OPERATIONAL, _OPERATIONAL) and data:
                if not self.faults.drops(node.name, "sdo", self.now()):
                    self.network.notify(cob, bytearray(data), self.now())
                    self._events()
            return
        for node in self.nodes:
            rpdo = node.rpdos.get(cob)
            if rpdo is not None and node.nmt is _OPERATIONAL:
                node.on_rpdo(rpdo, data)
                self._events()
                return

    def _events(self) -> None:
        t = self.now()
        for node in self.nodes:
            node.send_event_tpdos(t)

    def _on_sync(self, blocked: bool = False) -> None:
        dt = self.dt
        k = self.sync_count
        drive = self.drive
        if k > 0:
            self.plant.step(drive.u if drive is not None else 0.0, dt)
        self.sync_count = k + 1
        self._t_step_wall = time.monotonic()
        if self.clock == "sync":
            t = self.t = k * dt  # what now() gives on this clock
        else:
            t = self.now()
        if not blocked:
            for node in self.nodes:
                if node.rpdos:  # (the sensor nodes receive none)
                    node.apply_sync_rpdos()
        state = self.plant.state
        if drive is not None:
            drive.update(t, dt, state.n)
        x, p1, p2, omega = self.sensors.sample(state)
        for node in self.nodes:
            node.sample(x, p1, p2, omega, t)
        if self.clock == "sync":
            for node in self.nodes:
                node.heartbeat_due(t)
        for node in self.nodes:
            node.send_event_tpdos(t)
        for node in self.nodes:
            node.send_sync_tpdos()
        if self.record:
            self.history.append(SyncRecord(k, t, drive.state if drive else DriveState.NOT_READY,
                                           drive.u if drive else 0.0, state.n, state.x))

    # ---- frames out -------------------------------------------------------------------------------
    def transmit(self, node: SimNode | None, kind: str, can_id: int, data: bytes) -> None:
        """Send a node's frame through the fault plan. ``kind``: tpdo, heartbeat, emcy, sdo."""
        plan = self.faults
        if not plan.faults:  # the common case, several frames per SYNC: what _send does
            send = self._send_frame
            if send is not None:
                send(can_id, data)
            else:
                self.bus.send(data_frame(can_id, data))
            self.frames_sent += 1
            return
        t = self.now()
        if self._check_bus_off():
            self.frames_blocked += 1
            return
        name = node.name if node is not None else ""
        if plan.drops(name, kind, t):
            self.frames_blocked += 1
            return
        if kind == "tpdo":
            bad = plan.first("corrupt", name, t)
            if bad is not None:
                data = self._corrupt(data, str(bad.get("mode", "truncate")))
            late = plan.first("delay", name, t)
            if late is not None:
                # produced at SYNC index sync_count-1, released by the first frame the mill
                # receives once `cycles` more SYNCs have passed (after the master's window)
                self._delayed.append((self.sync_count - 1 + int(late.get("cycles", 1)),
                                      can_id, data))
                return
        self._send(can_id, data)

    def _send(self, can_id: int, data: bytes, error: bool = False) -> None:
        if self._send_frame is not None:
            self._send_frame(can_id, data, error)
        else:
            self.bus.send(data_frame(can_id, data, error))
        self.frames_sent += 1

    def _release_delayed(self) -> None:
        ready = [d for d in self._delayed if d[0] <= self.sync_count]
        if ready:
            self._delayed = [d for d in self._delayed if d[0] > self.sync_count]
            for _, can_id, data in ready:
                self._send(can_id, data)

    def _corrupt(self, data: bytes, mode: str) -> bytes:
        if mode == "truncate":
            return data[:-1]
        if mode == "extend":
            return data + b"\xa5" if len(data) < 8 else data[:-1]
        return bytes(self._rng.randrange(256) for _ in data)  # garbage, same length

    def _check_bus_off(self) -> bool:
        active = self.faults.first("bus_off", "", self.now()) is not None if self.faults.faults else False
        if active != self._bus_off:
            self._bus_off = active
            # what the master's CAN controller reports (socketcan error frame)
            cls = CAN_ERR_BUSOFF if active else CAN_ERR_RESTARTED
            self._send(cls, bytes(8), error=True)
        return active

    # ---- fault injection (see sim_backend.faults) ---------------------------------------------------
    def _at(self, at: float | None) -> float:
        return self.now() if at is None else at

    def inject(self, fault: Fault) -> Fault:
        """Add a fault to the plan; returns it (for :meth:`FaultPlan.remove`)."""
        with self._lock:
            return self.faults.add(fault)

    def drop(self, node: str, kinds: tuple[str, ...] = ("tpdo",), at: float | None = None,
             until: float = math.inf) -> Fault:
        return self.inject(Fault("drop", node, self._at(at), until, {"kinds": kinds}))

    def delay(self, node: str, cycles: int = 1, at: float | None = None,
              until: float = math.inf) -> Fault:
        return self.inject(Fault("delay", node, self._at(at), until, {"cycles": cycles}))

    def corrupt(self, node: str, mode: str = "truncate", at: float | None = None,
                until: float = math.inf) -> Fault:
        return self.inject(Fault("corrupt", node, self._at(at), until, {"mode": mode}))

    def stop_heartbeat(self, node: str, at: float | None = None, until: float = math.inf) -> Fault:
        return self.inject(Fault("heartbeat_stop", node, self._at(at), until))

    def drive_fault(self, code: int = 0x2310, at: float | None = None) -> Fault:
        return self.inject(Fault("drive_fault", "drive", self._at(at), math.inf, {"code": code}))

    def sensor_stuck(self, node: str, at: float | None = None, until: float = math.inf,
                     emcy: bool = True, channel: int | None = None) -> Fault:
        params: dict[str, Any] = {"emcy": emcy}
        if channel is not None:
            params["channel"] = channel
        return self.inject(Fault("sensor_stuck", node, self._at(at), until, params))

    def sensor_out_of_range(self, node: str, value: float, at: float | None = None,
                            until: float = math.inf, channel: int | None = None) -> Fault:
        params: dict[str, Any] = {"value": value}
        if channel is not None:
            params["channel"] = channel
        return self.inject(Fault("out_of_range", node, self._at(at), until, params))

    def bus_off(self, at: float | None = None, until: float = math.inf) -> Fault:
        return self.inject(Fault("bus_off", "", self._at(at), until))

    def misreport(self, node: str, index: int, subindex: int = 0, value: Any = None,
                  at: float | None = None) -> Any:
        """With ``value``: inject a wrong SDO answer. Without: the active wrong answer or None."""
        if value is not None:
            return self.inject(Fault("misreport", node, self._at(at), math.inf,
                                     {"index": index, "subindex": subindex, "value": value}))
        return self.faults.misreported(node, index, subindex, self.now())


def serve_virtual_bus(cfg: Any, channel: str, nodes: Mapping[str, int],
                      clock: Literal["sync", "wall"] = "sync") -> SimulatedMill:
    """The mill behind ``hardware.simulate: true`` (loaded by the driver from a plugin string);
    ``clock`` as for :class:`SimulatedMill`.

    Same plant, sensors, seed, initial position and sub-steps as the in-process simulation of
    ``cfg`` (an :class:`agc_rt.config.AppConfig`), so both trace the same trajectory.
    """
    from agc_rt.config import build

    sensor_params = build(SensorParams, {"seed": cfg.run.seed, **cfg.sensors}, "sensors")
    ids = MillNodes(drive=nodes.get("drive"), encoder=nodes.get("encoder"),
                    pressure=nodes.get("pressure"))
    return SimulatedMill.virtual(cfg.plant, channel, sensors=sensor_params, x0=cfg.run.x0,
                                 nodes=ids, period=cfg.loop.dt, clock=clock,
                                 substeps=cfg.options("hardware").get("substeps"),
                                 zero_copy=cfg.options("hardware").get("zero_copy") is not False)


__all__ = ["SimulatedMill", "MillNodes", "LockstepBus", "CopyingLockstepBus", "SyncRecord",
           "serve_virtual_bus", "Fault", "FaultPlan"]
