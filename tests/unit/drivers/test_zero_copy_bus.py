"""``ZeroCopyVirtualBus``: python-can's virtual channel without the deep copy, same frames.

Held against python-can's own ``VirtualBus`` on the same channel: what one sends the other
receives field for field, both ways; the receive side's timestamp, channel and direction are
the receiver's; the sender's Message is never touched; blocking, time-outs, filters, a bounded
queue and a closed handle behave as python-can's.
"""

from __future__ import annotations

import itertools
import threading
import time

import can
import can.interfaces.virtual as virtual
import pytest

from drivers.canbus import ZeroCopyVirtualBus

_ids = itertools.count()


@pytest.fixture
def channel() -> str:
    name = f"zc-{next(_ids)}"
    yield name
    with virtual.channels_lock:
        assert name not in virtual.channels, "a handle was left open"


def fields(msg: can.Message) -> tuple:
    return (msg.arbitration_id, bytes(msg.data), msg.dlc, msg.is_extended_id, msg.is_remote_frame,
            msg.is_error_frame, msg.is_fd, msg.bitrate_switch, msg.error_state_indicator)


FRAMES = [can.Message(arbitration_id=0x185, data=bytes.fromhex("3712e8030000c800"), is_extended_id=False),
          can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
          can.Message(arbitration_id=0x1ABCDE0, data=b"\x01\x02", is_extended_id=True),
          can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False),
          can.Message(arbitration_id=0x040, data=bytes(8), is_error_frame=True, is_extended_id=False)]


@pytest.mark.parametrize("sender_fast", [True, False], ids=["zero-copy sends", "VirtualBus sends"])
def test_frames_cross_between_zero_copy_and_plain_virtual_handles_unchanged(channel: str,
                                                                           sender_fast: bool) -> None:
    fast = ZeroCopyVirtualBus(channel=channel)
    plain = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        tx, rx = (fast, plain) if sender_fast else (plain, fast)
        before = time.time()
        for m in FRAMES:
            tx.send(m)
        got = [rx.recv(0.0) for _ in FRAMES]
        assert rx.recv(0.0) is None and tx.recv(0.0) is None  # nothing extra, no echo
        assert [fields(m) for m in got] == [fields(m) for m in FRAMES]
        for g, sent in zip(got, FRAMES):
            assert g is not sent
            assert g.is_rx and g.channel == channel
            assert before <= g.timestamp <= time.time()
            assert sent.timestamp == 0.0 and sent.channel is None  # the sender's object untouched
    finally:
        fast.shutdown()
        plain.shutdown()


def test_every_receiver_gets_one_shared_copy_and_own_frames_only_on_request(channel: str) -> None:
    a = ZeroCopyVirtualBus(channel=channel, receive_own_messages=True)
    b = ZeroCopyVirtualBus(channel=channel)
    c = ZeroCopyVirtualBus(channel=channel)
    try:
        msg = FRAMES[0]
        a.send(msg)
        rb, rc, own = b.recv(0.0), c.recv(0.0), a.recv(0.0)
        assert rb is rc and rb is not msg  # one copy for every receiver: no per-receiver copy
        assert own is not rb and fields(own) == fields(msg) and own.is_rx is False
        b.send(msg)
        assert b.recv(0.0) is None  # no echo without receive_own_messages
        assert fields(a.recv(0.0)) == fields(msg)
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_a_blocking_receive_wakes_on_a_frame_from_another_thread_and_times_out_empty(channel: str) -> None:
    rx = ZeroCopyVirtualBus(channel=channel)
    tx = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        t0 = time.monotonic()
        assert rx.recv(0.05) is None
        assert time.monotonic() - t0 >= 0.05
        timer = threading.Timer(0.05, tx.send, (FRAMES[0],))
        timer.start()
        got = rx.recv(5.0)  # blocks until the frame comes (not the 5 s)
        timer.join()
        assert got is not None and fields(got) == fields(FRAMES[0])
    finally:
        rx.shutdown()
        tx.shutdown()


def test_software_filters_pass_only_the_wanted_ids(channel: str) -> None:
    rx = ZeroCopyVirtualBus(channel=channel, can_filters=[{"can_id": 0x185, "can_mask": 0x7FF,
                                                           "extended": False}])
    tx = ZeroCopyVirtualBus(channel=channel)
    try:
        for m in FRAMES:
            tx.send(m)
        got = []
        while (m := rx.recv(0.01)) is not None:
            got.append(m.arbitration_id)
        assert got == [0x185]
    finally:
        rx.shutdown()
        tx.shutdown()


def test_a_full_bounded_queue_and_a_closed_handle_are_errors(channel: str) -> None:
    rx = ZeroCopyVirtualBus(channel=channel, rx_queue_size=2)
    tx = ZeroCopyVirtualBus(channel=channel)
    try:
        tx.send(FRAMES[0])
        tx.send(FRAMES[1])
        with pytest.raises(can.CanOperationError, match="one or more recipients"):
            tx.send(FRAMES[2])
        assert [rx.recv(0.0).arbitration_id, rx.recv(0.0).arbitration_id] == [0x185, 0x080]
    finally:
        rx.shutdown()
        tx.shutdown()
    with pytest.raises(can.CanOperationError):
        tx.send(FRAMES[0])
    with pytest.raises(can.CanOperationError):
        rx.recv(0.0)


SLOTS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
         "channel", "dlc", "data", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator")


@pytest.mark.parametrize("data, error", [(b"\x01\x02\x03", False), (b"", False), (bytes(8), True)])
def test_data_frame_is_the_message_pythons_constructor_builds(data: bytes, error: bool) -> None:
    from drivers.canbus import data_frame

    fast = data_frame(0x187, data, error)
    ref = can.Message(arbitration_id=0x187, data=data, is_extended_id=False, is_error_frame=error)
    assert {s: getattr(fast, s) for s in SLOTS} == {s: getattr(ref, s) for s in SLOTS}
    assert type(fast.data) is bytearray and fast.equals(ref)


def test_send_frame_delivers_what_send_of_the_same_frame_delivers(channel: str) -> None:
    from drivers.canbus import data_frame

    tx = ZeroCopyVirtualBus(channel=channel)
    rx = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        tx.send_frame(0x186, b"\x10\x20\x30\x40")
        tx.send(data_frame(0x186, b"\x10\x20\x30\x40"))
        a, b = rx.recv(0.0), rx.recv(0.0)
        assert a is not None and b is not None and rx.recv(0.0) is None
        assert fields(a) == fields(b) and a.channel == b.channel == channel and a.is_rx
        assert 0.0 < a.timestamp <= b.timestamp
    finally:
        tx.shutdown()
        rx.shutdown()
    with pytest.raises(can.CanOperationError):
        tx.send_frame(0x186, b"")
