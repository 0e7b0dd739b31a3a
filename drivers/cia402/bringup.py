"""Bring-up: NMT reset and boot-up, SDO configuration with read-back, the SDO enable walk.

NMT reset communication per node and wait for each boot-up; NMT pre-operational; then, through
the canopen library (:class:`drivers.canopen.setup.SdoSession`), per node: device type, 0x1006,
0x1007, 0x1017, the layout's extra objects and every PDO's COB-ID, transmission type and map
(paced by SYNC also 0x1005, the SYNC producer);
for the drive also its consumer heartbeat on the master (0x1016), mode of operation (CSV, PV as
fallback), interpolation period, abort-connection, quick-stop and fault-reaction options, speed
and ramp limits. Every write is read back; a node that answers wrongly is a HardwareError that
names the node and the object. Nothing here runs inside the cycle.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Mapping

import can

from agc_rt.errors import CommTimeout, ConfigError, DriveFault, HardwareError
from agc_rt.interfaces import InstantBus
from agc_rt.types import DriveState
from drivers.canopen import od
from drivers.canopen.cia402 import CW_DISABLE_VOLTAGE, CW_FAULT_RESET, Goal, OpMode, \
    decode_statusword, next_controlword
from drivers.canopen.nmt import NmtCommand, command_frame
from drivers.canopen.pdo import PdoCodec
from drivers.canopen.setup import SdoSession
from drivers.cia402.link import CyclicLink
from drivers.layout import Layout
from drivers.scaling import RPM


def no_other_master(bus: can.BusABC, layout: Layout, where: str) -> None:
    """Listen before the first NMT command: another master on this bus (a second agc-run, an
    agc-identify beside a running daemon) would be knocked out by our reset of its nodes, and
    its drive would stop under it. A master is known by what only a master sends: a heartbeat
    with our master's node id (every ``heartbeat_ms``) or an NMT command. SYNC is no sign: a node
    can produce it, and our reset ends that. ``bus`` receives at least those two ids.

    :raises HardwareError: another master was heard.
    """
    heartbeat = od.HEARTBEAT_BASE + layout.master.node_id
    deadline = time.monotonic() + 3 * layout.master.heartbeat_ms * 1e-3 + 0.01
    while (left := deadline - time.monotonic()) > 0:
        msg = bus.recv(left)
        if msg is None or msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            continue
        if msg.arbitration_id in (heartbeat, od.NMT_COB):
            what = (f"a heartbeat of master node {layout.master.node_id} (0x{heartbeat:03X})"
                    if msg.arbitration_id == heartbeat else "an NMT command")
            raise HardwareError(f"hardware.bus: another CANopen master is running on {where} "
                                f"({what} before bring-up): one master per bus; stop the other "
                                f"one first (agc-ctl stop, or its service)")


def reset_nodes(link: CyclicLink, layout: Layout) -> None:
    """NMT reset communication per node; wait for each boot-up; then pre-operational.

    :raises CommTimeout: a node sent no boot-up within ``bootup_timeout_ms``.
    """
    waiting = {spec.node_id: name for name, spec in layout.nodes.items()}
    link.flush()
    for nid in waiting:
        link.send_raw(od.NMT_COB, command_frame(NmtCommand.RESET_COMMUNICATION, nid))
    deadline = time.monotonic() + layout.master.bootup_timeout_ms * 1e-3
    bus = link.bus
    assert bus is not None
    while waiting:
        msg = bus.recv(max(0.0, deadline - time.monotonic()))
        if msg is None:
            if time.monotonic() >= deadline or _never_waits(bus):
                missing = ", ".join(f"node {i} ({n})" for i, n in sorted(waiting.items()))
                raise CommTimeout(f"{missing}: no boot-up message within "
                                  f"{layout.master.bootup_timeout_ms} ms after NMT reset "
                                  "communication")
            continue
        link.note(msg)
        cob = msg.arbitration_id
        if cob & 0x780 == od.HEARTBEAT_BASE and bytes(msg.data) == b"\x00":
            waiting.pop(cob & 0x7F, None)
    for spec in layout.nodes.values():
        link.send_raw(od.NMT_COB, command_frame(NmtCommand.ENTER_PRE_OPERATIONAL, spec.node_id))


def start_nodes(link: CyclicLink, layout: Layout) -> None:
    """NMT start every node."""
    for spec in layout.nodes.values():
        link.send_raw(od.NMT_COB, command_frame(NmtCommand.START, spec.node_id))


def configure_node(s: SdoSession, layout: Layout, name: str,
                   codecs: Mapping[tuple[str, str, int], PdoCodec], dt: float,
                   velocity_unit: float, events: deque[tuple[float, str]]) -> OpMode | None:
    """Configure one node and check it; the drive's mode of operation for the drive, else None.

    :param velocity_unit: [rad/s] per unit of the drive's velocity objects.
    """
    spec = layout.nodes[name]
    dtype = s.read(name, od.DEVICE_TYPE)
    if dtype & 0xFFFF != spec.profile:
        raise HardwareError(f"node {spec.node_id} ({name}): {od.describe(od.DEVICE_TYPE)} is "
                            f"0x{dtype:08X}, profile {dtype & 0xFFFF}; expected CiA {spec.profile}")
    period_us = round(dt * 1e6)
    s.write(name, od.COMM_CYCLE_PERIOD, 0, period_us)
    s.write(name, od.SYNC_WINDOW, 0, layout.master.sync_window_us)
    s.write(name, od.PRODUCER_HEARTBEAT, 0, spec.heartbeat_ms)
    for entry in spec.sdo:
        s.write(name, entry.index, entry.sub_index, entry.value)
    mode = None
    if name == layout.drive.node:
        mode = configure_drive(s, layout, dt, velocity_unit, events)
    for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
        for num in s.pdo_numbers(name, kind):
            codec = codecs.get((name, kind, num))
            s.configure_pdo(name, kind, num, codec, pdos[num].transmission if codec else 1)
        for num in pdos:
            if num not in s.pdo_numbers(name, kind):
                raise HardwareError(f"node {spec.node_id} ({name}): has no {kind.upper()} {num} "
                                    f"({od.describe((od.TPDO_COMM if kind == 'tpdo' else od.RPDO_COMM) + num - 1)})")
    for entry in spec.check:
        s.expect(name, entry.index, entry.sub_index, entry.value)
    return mode


def configure_drive(s: SdoSession, layout: Layout, dt: float, velocity_unit: float,
                    events: deque[tuple[float, str]]) -> OpMode:
    """The drive's CiA 402 objects; returns the mode of operation it was put in."""
    d = layout.drive
    name = d.node
    nid = layout.nodes[name].node_id
    master = layout.master
    s.write(name, od.CONSUMER_HEARTBEAT, 1,
            (master.node_id << 16) | d.master_heartbeat_timeout_ms)
    supported = s.read(name, od.SUPPORTED_DRIVE_MODES)
    wanted = OpMode.CYCLIC_SYNC_VELOCITY if d.mode == "csv" else OpMode.PROFILE_VELOCITY
    mode = wanted
    if not supported & wanted.supported_bit:
        if d.fallback == "pv" and supported & OpMode.PROFILE_VELOCITY.supported_bit:
            mode = OpMode.PROFILE_VELOCITY
            events.append((0.0, f"node {nid} ({name}): {wanted.name} not "
                           "supported (0x6502); falling back to PROFILE_VELOCITY"))
        else:
            raise HardwareError(f"node {nid} ({name}): {od.describe(od.SUPPORTED_DRIVE_MODES)} "
                                f"is 0x{supported:08X}: no {wanted.name} (and no allowed fallback)")
    s.write(name, od.MODES_OF_OPERATION, 0, int(mode))
    s.expect(name, od.MODES_OF_OPERATION_DISPLAY, 0, int(mode))
    value, exponent = interpolation_period(dt)
    s.write(name, od.INTERPOLATION_PERIOD, 1, value)
    s.write(name, od.INTERPOLATION_PERIOD, 2, exponent)
    s.write(name, od.ABORT_CONNECTION_OPTION, 0, d.abort_connection_option)
    s.write(name, od.QUICK_STOP_OPTION, 0, d.quick_stop_option)
    s.write(name, od.FAULT_REACTION_OPTION, 0, d.fault_reaction_option)
    vel = velocity_unit
    s.write(name, od.MAX_MOTOR_SPEED, 0, math.ceil(d.speed_limit / RPM - 1e-9))
    s.write(name, od.MAX_PROFILE_VELOCITY, 0, round(d.speed_limit / vel))
    s.write(name, od.PROFILE_ACCELERATION, 0, round(d.acceleration / vel))
    s.write(name, od.PROFILE_DECELERATION, 0, round(d.acceleration / vel))
    s.write(name, od.QUICK_STOP_DECELERATION, 0, round(d.quick_stop_deceleration / vel))
    s.write(name, od.VELOCITY_THRESHOLD, 0, min(0xFFFF, round(d.velocity_threshold / vel)))
    return mode


#: 0x1005 bit 30: the node produces the SYNC (CiA 301 7.5.2.6); the low bits are its COB-ID
SYNC_PRODUCER_BIT = 1 << 30


def assign_sync_producer(s: SdoSession, layout: Layout, producer: str | None) -> None:
    """Paced by SYNC: 0x1005 on every node, so that exactly ``producer`` produces the SYNC
    (at its 0x1006 period, written before), or none does (None: the master produces it). The
    producer starts at once, in PRE-OPERATIONAL already, as CiA 301 has it."""
    for name in layout.nodes:
        value = od.SYNC_COB | (SYNC_PRODUCER_BIT if name == producer else 0)
        s.write(name, od.COB_ID_SYNC, 0, value)


def enable_by_sdo(s: SdoSession, layout: Layout, fault_reset: bool) -> tuple[int, DriveState, int]:
    """Walk the drive to OPERATION ENABLED by SDO, one transition per round trip (bounded by
    ``enable_timeout_ms``). Returns (statusword, state, the drive's own target velocity).

    :raises DriveFault: in FAULT (and not ``fault_reset``) or went to FAULT while enabling.
    :raises CommTimeout: not OPERATION ENABLED in time.
    """
    name = layout.drive.node
    nid = layout.nodes[name].node_id
    sw = s.read(name, od.STATUSWORD)
    state = decode_statusword(sw)
    if state is DriveState.FAULT:
        code = s.read(name, od.ERROR_CODE)
        if not fault_reset:
            raise DriveFault(f"node {nid} ({name}): in FAULT ({od.describe(od.ERROR_CODE)} = "
                             f"0x{code:04X}); reset it, or set hardware.fault_reset_on_start")
        s.write(name, od.CONTROLWORD, 0, CW_DISABLE_VOLTAGE, check=False)
        s.write(name, od.CONTROLWORD, 0, CW_FAULT_RESET, check=False)
    deadline = time.monotonic() + layout.master.enable_timeout_ms * 1e-3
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
                          f"{layout.master.enable_timeout_ms} ms: {state.name} "
                          f"({od.describe(od.STATUSWORD)} = 0x{sw:04X})")
    # bumpless: until the controller writes, the RPDO repeats the drive's own target
    return sw, state, s.read(name, od.TARGET_VELOCITY)


def interpolation_period(dt: float) -> tuple[int, int]:
    """0x60C2 (value U8, exponent I8) for ``dt`` [s]: dt = value x 10^exponent."""
    for exponent in (-3, -4, -5, -6):
        value = dt / 10.0 ** exponent
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return round(value), exponent
    raise ConfigError(f"loop.rate_hz: period {dt} s cannot be written as 0x60C2 (1..255 x 10^-3..-6 s)")


def _never_waits(bus: can.BusABC) -> bool:
    """A lockstep handle (:class:`~agc_rt.interfaces.InstantBus`): an empty queue means nothing
    will come."""
    return isinstance(bus, InstantBus) and bus.never_waits


__all__ = ["no_other_master", "reset_nodes", "start_nodes", "configure_node", "configure_drive",
           "enable_by_sdo",
           "assign_sync_producer", "interpolation_period"]
