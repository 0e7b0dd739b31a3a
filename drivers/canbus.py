"""Opening the python-can bus, and what the CAN controller reports about itself.

``open_bus`` passes explicit arguments with ``ignore_config=True`` (a stray ``~/can.conf`` or
``CAN_INTERFACE`` must not redirect a mill's drive), installs kernel filters for the frames the
caller consumes, and turns ``can.CanError`` into :class:`HardwareError` naming the channel.

Error frames follow ``linux/can/error.h`` (socketcan delivers them as ``is_error_frame``
messages with the class bits in the arbitration id and details in the data).

:class:`ZeroCopyVirtualBus` is python-can's in-process ``virtual`` channel without its deep copy
of every frame (what the simulated mill and lockstep runs use; docs/can.md 5).
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import logging
import os
import queue
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Final, Sequence

import can
from can.interfaces.virtual import VirtualBus

from agc_rt.errors import ConfigError, HardwareError

# error classes (arbitration id of an error frame), linux/can/error.h
CAN_ERR_TX_TIMEOUT: Final = 0x001
CAN_ERR_LOSTARB: Final = 0x002
CAN_ERR_CRTL: Final = 0x004
CAN_ERR_PROT: Final = 0x008
CAN_ERR_TRX: Final = 0x010
CAN_ERR_ACK: Final = 0x020
CAN_ERR_BUSOFF: Final = 0x040
CAN_ERR_BUSERROR: Final = 0x080
CAN_ERR_RESTARTED: Final = 0x100
# data[1] controller status for CAN_ERR_CRTL
CAN_ERR_CRTL_RX_OVERFLOW: Final = 0x01
CAN_ERR_CRTL_TX_OVERFLOW: Final = 0x02
CAN_ERR_CRTL_RX_WARNING: Final = 0x04
CAN_ERR_CRTL_TX_WARNING: Final = 0x08
CAN_ERR_CRTL_RX_PASSIVE: Final = 0x10
CAN_ERR_CRTL_TX_PASSIVE: Final = 0x20


@dataclass(frozen=True, slots=True)
class BusConfig:
    """``hardware.bus``: which CAN interface to open."""

    interface: str = "virtual"  #: python-can interface name (socketcan, virtual, pcan, ...)
    channel: str = "agc0"  #: e.g. can0, vcan0; a name for the virtual bus
    bitrate: int = 1_000_000  #: [bit/s] for interfaces that set it (socketcan: set with ip link)
    options: dict[str, Any] | None = None  #: extra keyword arguments for can.Bus

    def __post_init__(self) -> None:
        if not self.interface:
            raise ConfigError("hardware.bus.interface: must name a python-can interface")
        if not 10_000 <= self.bitrate <= 1_000_000:
            raise ConfigError(f"hardware.bus.bitrate: must be 10 kbit/s..1 Mbit/s, got {self.bitrate}")


def filters_for(can_ids: Sequence[int]) -> list[dict[str, Any]]:
    """Exact-match 11-bit filters for ``can_ids`` (error frames pass regardless on socketcan)."""
    return [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(set(can_ids))]


#: interfaces that hand a sender its own frames back (and take no bitrate)
ECHOING_INTERFACES: Final = frozenset({"udp_multicast"})
_NO_BITRATE: Final = frozenset({"virtual", "socketcan", "udp_multicast"})
_handles = itertools.count(1)


#: what to install when python-can says an interface's package is "not installed"
_MISSING_PACKAGE = {"udp_multicast": " (pip install 'agc_rt[hil]', or 'python-can[multicast]')"}


def open_bus(cfg: BusConfig, can_ids: Sequence[int] | None = None) -> can.BusABC:
    """A new handle on the configured bus, receiving only ``can_ids`` (all if None). On an
    interface that echoes a sender's frames back to it, the handle drops its own (:class:`NoEcho`).

    :raises HardwareError: the interface or channel cannot be opened.
    """
    kwargs: dict[str, Any] = dict(cfg.options or {})
    if cfg.interface not in _NO_BITRATE:
        kwargs.setdefault("bitrate", cfg.bitrate)
    echoing = cfg.interface in ECHOING_INTERFACES
    filters = filters_for(can_ids) if can_ids is not None and not echoing else None
    try:
        bus = can.Bus(interface=cfg.interface, channel=cfg.channel, ignore_config=True,
                      can_filters=filters, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError, TypeError, NotImplementedError) as err:
        hint = _MISSING_PACKAGE.get(cfg.interface, "") if "not installed" in str(err) else ""
        why = f"hardware.bus: cannot open {cfg.interface} channel {cfg.channel!r}: {err}{hint}"
        _free_half_open(err)
        raise HardwareError(why) from None
    if cfg.interface == "udp_multicast":
        _own_group_only(bus)
    return NoEcho(bus, can_ids) if echoing else bus


class _NotShutDownNote(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.msg != "%s was not properly shut down"


def _free_half_open(err: BaseException) -> None:
    """Free the bus object a failed ``can.Bus(...)`` left behind (its frames hold it), now and
    without python-can's "... was not properly shut down" warning: it was never opened, and
    that line after the error (at exit) only confused the one line that says why."""
    note = _NotShutDownNote()
    can_log = logging.getLogger("can.bus")  # where BusABC.__del__ says it
    can_log.addFilter(note)
    try:
        seen: BaseException | None = err
        while seen is not None:
            seen.__traceback__ = None
            seen = seen.__cause__ or seen.__context__
        gc.collect()
    finally:
        can_log.removeFilter(note)


#: Linux's IP_MULTICAST_ALL and IPV6_MULTICAST_ALL (linux/in.h, linux/in6.h; Python 3.11's
#: socket module does not name them)
_MULTICAST_ALL: Final = ((socket.IPPROTO_IP, 49), (socket.IPPROTO_IPV6, 29))


def _own_group_only(bus: can.BusABC) -> None:
    """Hear only the bus's own multicast group. python-can binds the port on every address, and
    Linux then delivers to the socket every group that any socket on the host has joined on that
    port (IP_MULTICAST_ALL is on by default): two HIL pairs on groups .2 and .3 of one port would
    each hear the other's drive. Off, a group is a bus of its own. Not Linux: nothing to do."""
    if not sys.platform.startswith("linux"):
        return
    sock = socket.socket(fileno=os.dup(bus.fileno()))  # the same socket; closing the dup is safe
    try:
        for level, option in _MULTICAST_ALL:
            with contextlib.suppress(OSError):  # the family's option only; the other is refused
                sock.setsockopt(level, option, 0)
    finally:
        sock.close()


class NoEcho(can.BusABC):
    """A handle that never receives the frames it sent itself, and filters what it receives.

    python-can's ``udp_multicast`` delivers every datagram to every member socket on the host,
    the sender's own included, and all members share one port, so the source address does not
    tell them apart. This handle writes a tag of its own into ``Message.channel`` of what it
    sends (udp_multicast carries the field) and drops received frames that carry it. Frames of
    other handles, in this process or another, pass.

    It also applies the receive filter itself (exact 11-bit ids; error frames pass, as on
    socketcan): python-can's software filtering returns from ``recv(0)`` at the first frame
    that does not match, so a drain would stop early and leave the socket's buffer full of
    other nodes' traffic (bring-up SDO), where the kernel then drops the next TPDOs.
    """

    def __init__(self, bus: can.BusABC, can_ids: Sequence[int] | None = None) -> None:
        self.tag = f"{os.getpid()}.{next(_handles)}@{bus.channel_info}"
        super().__init__(channel=self.tag)
        self.inner = bus
        self.channel_info = bus.channel_info
        self.ids = frozenset(can_ids) if can_ids is not None else None
        self.echoes = 0  #: own frames dropped

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        msg.channel = self.tag
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        ids, tag, recv = self.ids, self.tag, self.inner.recv
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            msg = recv(remaining)
            if msg is None:
                return None, True
            if msg.channel == tag:
                self.echoes += 1
            elif (ids is None or msg.is_error_frame
                  or (not msg.is_extended_id and msg.arbitration_id in ids)):
                return msg, True

    def fileno(self) -> int:
        return self.inner.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


class FrameQueue:
    """A handle's receive queue on a virtual channel: a deque, and a condition only for a reader
    that waits. The ``put``/``get`` of ``queue.Queue`` that python-can's ``VirtualBus.send`` uses
    (so plain virtual handles on the same channel deliver to it), without a lock per frame."""

    __slots__ = ("items", "maxsize", "_cond", "_waiting")

    def __init__(self, maxsize: int = 0) -> None:
        self.items: deque[can.Message] = deque()
        self.maxsize = maxsize
        self._cond = threading.Condition(threading.Lock())
        self._waiting = 0  #: readers blocked in get()

    def put(self, msg: can.Message, block: bool = True, timeout: float | None = None) -> None:
        """Queue ``msg``. A full bounded queue raises ``queue.Full`` at once (the frame is lost
        for this reader, as a real controller's overflow)."""
        if self.maxsize and len(self.items) >= self.maxsize:
            raise queue.Full
        self.items.append(msg)
        if self._waiting:  # read after the append: a reader that checks later sees the frame
            with self._cond:
                self._cond.notify()

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        """The oldest frame; waits up to ``timeout`` (forever if None) when ``block``.
        :raises queue.Empty:"""
        items = self.items
        if items:
            return items.popleft()
        if not block or (timeout is not None and timeout <= 0.0):
            raise queue.Empty
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._waiting += 1
            try:
                while not items:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0.0:
                        raise queue.Empty
                    self._cond.wait(remaining)
                return items.popleft()
            finally:
                self._waiting -= 1

    def qsize(self) -> int:
        return len(self.items)

    def empty(self) -> bool:
        return not self.items


_new_message = object.__new__


def data_frame(can_id: int, data: bytes | bytearray, error: bool = False) -> can.Message:
    """The frame ``can.Message(arbitration_id=can_id, data=data, is_extended_id=False,
    is_error_frame=error)`` builds, every slot set directly: a third of its cost (keyword
    parsing), for code that sends several frames a period (the simulated mill)."""
    msg = _new_message(can.Message)
    msg.timestamp = 0.0
    msg.arbitration_id = can_id
    msg.is_extended_id = False
    msg.is_remote_frame = False
    msg.is_error_frame = error
    msg.channel = None
    msg.is_fd = False
    msg.is_rx = True
    msg.bitrate_switch = False
    msg.error_state_indicator = False
    msg.data = bytearray(data)
    msg.dlc = len(data)
    return msg


class ZeroCopyVirtualBus(VirtualBus):
    """A handle on python-can's in-process virtual channel ``channel`` that does not deep-copy.

    ``VirtualBus.send`` deep-copies every frame for every receiver (about 7 us each), which made
    a lockstep cycle over CAN several times slower than the plant behind it. This handle makes
    one shallow copy per frame sent (the receive timestamp, channel and ``is_rx`` are the
    receivers', not the sender's) and hands that same object to every receiver, including the
    frame's ``data`` bytearray. **Frames are immutable by contract:** nobody changes a
    ``Message`` after sending it or after receiving it (the driver and the simulated mill copy
    ``data`` into ``bytes`` before they use it; tests hold them to that).

    It joins the same channels as ``can.Bus(interface="virtual")``: plain virtual handles on the
    channel (a test's listener, a canopen Network) send to it and hear it as before. ``recv``
    takes the frame straight from the queue (python-can's generic ``BusABC.recv`` loop only when
    software filters are set); frame order and contents are the virtual bus's.
    """

    def __init__(self, channel: Any = "channel-0", receive_own_messages: bool = False,
                 rx_queue_size: int = 0, preserve_timestamps: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages,
                         rx_queue_size=rx_queue_size, preserve_timestamps=preserve_timestamps,
                         **kwargs)
        with can.interfaces.virtual.channels_lock:  # swap the queue python-can made for ours
            fast = FrameQueue(rx_queue_size)
            self.channel[self.channel.index(self.queue)] = fast
            self.queue = fast  # type: ignore[assignment]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        copy = _new_message(can.Message)  # every slot set below: cheaper than Message(...)
        copy.timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        copy.arbitration_id = msg.arbitration_id
        copy.is_extended_id = msg.is_extended_id
        copy.is_remote_frame = msg.is_remote_frame
        copy.is_error_frame = msg.is_error_frame
        copy.channel = self.channel_id
        copy.dlc = msg.dlc
        copy.data = msg.data
        copy.is_fd = msg.is_fd
        copy.is_rx = True
        copy.bitrate_switch = msg.bitrate_switch
        copy.error_state_indicator = msg.error_state_indicator
        self._deliver(copy, timeout)

    def send_frame(self, can_id: int, data: bytes | bytearray, error: bool = False) -> None:
        """``send(data_frame(can_id, data, error))`` with the receivers' frame built directly,
        once (no sender-side Message to copy): for a sender that makes a new frame each time
        (the simulated mill)."""
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        msg = data_frame(can_id, data, error)
        msg.timestamp = time.time()
        msg.channel = self.channel_id
        self._deliver(msg, None)

    def _deliver(self, frame: can.Message, timeout: float | None) -> None:
        """Queue the receivers' ``frame`` for every handle on the channel (this one only with
        ``receive_own_messages``, as its own copy with ``is_rx`` False)."""
        own = self.queue
        lost = False
        for bus_queue in self.channel:
            try:
                if bus_queue is not own:
                    bus_queue.put(frame, True, timeout)
                elif self.receive_own_messages:
                    echo = can.Message(timestamp=frame.timestamp,
                                       arbitration_id=frame.arbitration_id,
                                       is_extended_id=frame.is_extended_id,
                                       is_remote_frame=frame.is_remote_frame,
                                       is_error_frame=frame.is_error_frame, channel=frame.channel,
                                       dlc=frame.dlc, data=frame.data, is_fd=frame.is_fd,
                                       is_rx=False, bitrate_switch=frame.bitrate_switch,
                                       error_state_indicator=frame.error_state_indicator)
                    bus_queue.put(echo, True, timeout)
            except queue.Full:
                lost = True
        if lost:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        if self._filters is not None:
            return super().recv(timeout)
        items = self.queue.items  # type: ignore[attr-defined]
        if items:
            return items.popleft()  # type: ignore[no-any-return]
        if timeout is not None and timeout <= 0.0:
            return None
        try:
            return self.queue.get(True, timeout)
        except queue.Empty:
            return None


@dataclass(frozen=True, slots=True)
class ControllerReport:
    """What one error frame says."""

    bus_off: bool = False
    restarted: bool = False  #: the controller left bus-off
    error: bool = False  #: any other error: passive/warning, overflow, protocol, ACK, timeout
    text: str = ""


def decode_error_frame(msg: can.Message) -> ControllerReport:
    """Decode a socketcan error frame (``msg.is_error_frame``)."""
    cls = msg.arbitration_id
    data = msg.data
    parts = []
    if cls & CAN_ERR_BUSOFF:
        parts.append("bus-off")
    if cls & CAN_ERR_RESTARTED:
        parts.append("controller restarted")
    if cls & CAN_ERR_CRTL and len(data) > 1:
        status = data[1]
        for bit, name in ((CAN_ERR_CRTL_RX_OVERFLOW, "rx overflow"),
                          (CAN_ERR_CRTL_TX_OVERFLOW, "tx overflow"),
                          (CAN_ERR_CRTL_RX_WARNING, "rx warning"),
                          (CAN_ERR_CRTL_TX_WARNING, "tx warning"),
                          (CAN_ERR_CRTL_RX_PASSIVE, "rx error passive"),
                          (CAN_ERR_CRTL_TX_PASSIVE, "tx error passive")):
            if status & bit:
                parts.append(name)
    for bit, name in ((CAN_ERR_TX_TIMEOUT, "tx timeout"), (CAN_ERR_LOSTARB, "lost arbitration"),
                      (CAN_ERR_PROT, "protocol violation"), (CAN_ERR_TRX, "transceiver"),
                      (CAN_ERR_ACK, "no ACK"), (CAN_ERR_BUSERROR, "bus error")):
        if cls & bit:
            parts.append(name)
    other = cls & ~(CAN_ERR_BUSOFF | CAN_ERR_RESTARTED)
    return ControllerReport(bus_off=bool(cls & CAN_ERR_BUSOFF),
                            restarted=bool(cls & CAN_ERR_RESTARTED), error=bool(other),
                            text=", ".join(parts) or f"error class 0x{cls:X}")
