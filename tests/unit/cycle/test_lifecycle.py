"""The lifecycle table, the stop latch on real signals, the watchdog gate, the sd_notify wire."""

from __future__ import annotations

import os
import signal
import socket
from pathlib import Path

import pytest

from agc_rt.cycle.lifecycle import TABLE, Lifecycle, Refused, State, StopLatch, Transition
from agc_rt.daemon.systemd import SystemdNotifier, WatchdogGate


def test_the_documented_paths_are_legal() -> None:
    seen: list[tuple[str, str, str]] = []
    lc = Lifecycle(lambda old, new, tr: seen.append((old.value, new.value, tr.value)))
    for tr in (Transition.CONFIGURE, Transition.START, Transition.STOP, Transition.STOPPED,
               Transition.START, Transition.TRIP, Transition.RESET, Transition.START,
               Transition.STOP, Transition.TRIP, Transition.FINISH):
        lc.fire(tr)
    assert lc.state is State.FINISHED
    assert seen[:4] == [("unconfigured", "configured", "configure"),
                        ("configured", "active", "start"), ("active", "stopping", "stop"),
                        ("stopping", "configured", "stopped")]
    assert seen[-2:] == [("stopping", "tripped", "trip"), ("tripped", "finished", "finish")]


@pytest.mark.parametrize(("path", "refused", "message"), [
    ((), Transition.START, "cannot start while unconfigured (allowed now: configure, finish)"),
    ((Transition.CONFIGURE, Transition.START), Transition.RESET,
     "cannot reset while active (allowed now: finish, stop, trip)"),
    ((Transition.CONFIGURE, Transition.START, Transition.TRIP), Transition.START,
     "cannot start while tripped (allowed now: finish, reset)"),
    ((Transition.CONFIGURE,), Transition.STOP, "cannot stop while configured"),
])
def test_illegal_transitions_are_refused_and_change_nothing(
        path: tuple[Transition, ...], refused: Transition, message: str) -> None:
    lc = Lifecycle()
    for tr in path:
        lc.fire(tr)
    before = lc.state
    with pytest.raises(Refused, match=message.replace("(", r"\(").replace(")", r"\)")):
        lc.fire(refused)
    assert lc.state is before


def test_a_trip_can_only_be_left_by_reset_or_finish() -> None:
    assert {tr for (s, tr) in TABLE if s is State.TRIPPED} == {Transition.RESET, Transition.FINISH}
    assert TABLE[(State.TRIPPED, Transition.RESET)] is State.CONFIGURED  # drive stays disabled
    assert State.FINISHED not in {s for (s, _) in TABLE}  # terminal


def test_stop_latch_counts_real_signals_and_restores_the_handlers() -> None:
    before = {sig: signal.getsignal(sig) for sig in StopLatch.SIGNALS}
    latch = StopLatch()
    with latch.captured():
        os.kill(os.getpid(), signal.SIGTERM)  # handled before the next bytecode
        assert (latch.count, latch.signals) == (1, ["SIGTERM"])
        os.kill(os.getpid(), signal.SIGINT)
        assert (latch.count, latch.signals) == (2, ["SIGTERM", "SIGINT"])
        os.kill(os.getpid(), signal.SIGHUP)  # a hang-up is a stop request, not the end
        assert (latch.count, latch.signals) == (3, ["SIGTERM", "SIGINT", "SIGHUP"])
    assert {sig: signal.getsignal(sig) for sig in StopLatch.SIGNALS} == before


def test_stop_latch_leaves_an_ignored_hangup_ignored() -> None:
    """Under ``nohup`` SIGHUP is ignored on purpose: the latch keeps it so."""
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        latch = StopLatch()
        with latch.captured():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
            assert latch.count == 0
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_watchdog_gate_pets_on_schedule_only_while_healthy() -> None:
    gate = WatchdogGate(interval=0.1, dt=1e-3)
    pets = [k for k in range(1000) if gate.tick(k * 1e-3, 0)]
    assert pets == [0, 100, 200, 300, 400, 500, 600, 700, 800, 900]
    # a window where most periods are missed: the pet is withheld, then resumes
    gate = WatchdogGate(interval=0.1, dt=1e-3)
    assert gate.tick(0.0, 0)
    assert not gate.tick(0.1, 150)  # one tick that skipped 150 periods since the last pet
    assert gate.withheld == 1
    assert [k for k in range(101, 302) if gate.tick(k * 1e-3, 0)] == [200, 300]


def test_notifier_speaks_sd_notify_on_a_real_socket(tmp_path: Path) -> None:
    path = tmp_path / "notify"
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(str(path))
    rx.settimeout(5.0)
    try:
        n = SystemdNotifier({"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "2000000",
                             "WATCHDOG_PID": str(os.getpid())})
        assert n.enabled and n.watchdog_interval == pytest.approx(1.0)
        assert n.ready("active, 1000 Hz") and n.watchdog() and n.stopping()
        assert rx.recv(4096) == b"READY=1\nSTATUS=active, 1000 Hz"
        assert rx.recv(4096) == b"WATCHDOG=1"
        assert rx.recv(4096) == b"STOPPING=1"
        n.close()
    finally:
        rx.close()


def test_notifier_is_inert_without_systemd_and_honours_watchdog_pid() -> None:
    n = SystemdNotifier({})
    assert not n.enabled and not n.ready() and n.watchdog_interval is None
    other = SystemdNotifier({"NOTIFY_SOCKET": "@agc-test", "WATCHDOG_USEC": "1000000",
                             "WATCHDOG_PID": "1"})
    assert other.address == "\0agc-test" and other.watchdog_interval is None
