"""Replay of any log ending (issue 11 item 5): a log replays bit for bit whatever moved its run
through the lifecycle or ended it: an operator stop, a controller change while stopped, a start,
a move, a trip and its reset, SIGTERM, Ctrl-C (twice: the quick stop). The replay follows the
logged lifecycle (the same transitions and trips at the same cycles) instead of running the
controller on after the operator stopped it, and inventing a trip from the drive's disabled
state. Lockstep daemon runs with real signals sent to this process; one short real-time run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pytest

from agc_rt.config import load
from agc_rt.daemon import service as daemon
from agc_rt.bringup import Assembly
from agc_rt.daemon.operator import Operator
from agc_rt.replay import replay
from agc_rt.types import CycleRecord, Verdict

#: a NaN pressure from 0.70 s to 0.75 s: a trip (the drive is disabled), then a reset and start
FAULT = "hardware.sensor_faults=[{signal: p_a, value: nan, start: 0.70, end: 0.75}]"


def _serve(path: Path, plan: dict[int, Callable[[Operator], Any]], *sets: str) -> Any:
    cfg = load([], ["loop.clock=lockstep", "hardware.kind=sim", "loop.status_every=0",
                    "controller.kind=pid", "log.writer=thread", *sets])
    box: dict[str, Operator] = {}
    replies: list[tuple[int, Any]] = []

    def on_tick(rec: CycleRecord) -> None:
        action = plan.get(rec.tick.seq)
        if action is not None:
            replies.append((rec.tick.seq, action(box["op"])))

    def assembled(parts: Assembly, op: Operator) -> None:
        box["op"] = op

    outcome = daemon.serve(cfg, log_path=path, out=None, on_tick=on_tick, on_assembled=assembled)
    return outcome, replies


def _kill(sig: int) -> Callable[[Operator], None]:
    return lambda op: os.kill(os.getpid(), sig)  # the daemon's own handler (main thread)


def _assert_replays(path: Path, cycles: int) -> Any:
    r = replay([path])
    assert r.damage == [], r.damage
    assert r.comparison.cycles == cycles == r.logged_cycles, r.text()
    assert r.comparison.bit_exact, r.text()
    assert r.comparison.verdict_equal == cycles and r.comparison.diag_equal == cycles
    assert r.lifecycle_equal, r.lifecycle_difference()
    assert r.stopped_by == "end of log"
    return r


def test_stop_switch_start_move_trip_reset_and_sigterm_replay_bit_for_bit(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    plan: dict[int, Callable[[Operator], Any]] = {
        150: lambda op: op.handle({"cmd": "stop"}),
        250: lambda op: op.handle({"cmd": "controller", "kind": "arc_lugre"}),
        300: lambda op: op.handle({"cmd": "start"}),
        400: lambda op: op.handle({"cmd": "move", "x": op.loop.setpoint(op.loop.t).x + 20e-6,
                                   "duration": 0.1}),
        800: lambda op: op.handle({"cmd": "reset"}),
        850: lambda op: op.handle({"cmd": "start"}),
        1000: _kill(signal.SIGTERM),
    }
    outcome, replies = _serve(path, plan, "loop.duration=3.0", FAULT, "loop.on_trip=wait")
    assert all(reply["ok"] for _, reply in replies if reply is not None), replies
    result = outcome.result
    assert result.stopped_by == "SIGTERM" and [t.rule for t in result.trips] != []
    n = result.cycles
    assert 1000 < n < 1100  # the stop ramp after SIGTERM, then the daemon exits
    r = _assert_replays(path, n)
    transitions = [m for _, m in r.lifecycle_replayed]
    assert transitions[:5] == ["unconfigured -> configured (configure)",
                               "configured -> active (start)", "active -> stopping (stop)", "stopping -> configured (stopped)",
                               "configured -> active (start)"]
    assert "tripped -> configured (reset)" in transitions
    assert transitions[-2:] == ["stopping -> configured (stopped)", "configured -> finished (finish)"]
    assert not any("drive left operation enabled" in m for m in transitions)


@pytest.mark.parametrize("signals", [1, 2], ids=["sigint", "sigint-twice"])
def test_a_run_ended_by_ctrl_c_replays_to_its_last_cycle(tmp_path: Path, signals: int) -> None:
    path = tmp_path / "run.mcap"
    plan: dict[int, Callable[[Operator], Any]] = {300 + k: _kill(signal.SIGINT)
                                                  for k in range(signals)}
    plan[100] = lambda op: op.handle({"cmd": "move", "x": op.loop.setpoint(op.loop.t).x - 40e-6,
                                      "duration": 0.3})  # moving at the signal: a real ramp
    outcome, _ = _serve(path, plan, "loop.duration=2.0")
    expect = "SIGINT" if signals == 1 else "forced stop (SIGINT)"
    assert outcome.result.stopped_by == expect
    r = _assert_replays(path, outcome.result.cycles)
    assert r.comparison.cycles > 300


def test_an_old_replay_would_have_invented_a_trip(tmp_path: Path) -> None:
    """The control experiment: a replay that ignores the logged stop runs the controller on,
    trips on the drive the operator disabled, and differs from the stop on."""
    from agc_rt import replay as replay_mod

    path = tmp_path / "run.mcap"
    outcome, _ = _serve(path, {200: lambda op: op.handle({"cmd": "stop"})}, "loop.duration=0.5")
    assert outcome.result.trips == []
    saved = replay_mod.lifecycle_actions
    try:
        replay_mod.lifecycle_actions = lambda events, autostart: {}  # type: ignore[assignment]
        r = replay_mod.replay([path])
    finally:
        replay_mod.lifecycle_actions = saved
    assert not r.comparison.bit_exact and r.comparison.first_mismatch_seq == 201
    assert not r.lifecycle_equal
    _assert_replays(path, outcome.result.cycles)


def test_real_time_runs_ended_by_ctrl_c_and_sigterm_replay_bit_for_bit(tmp_path: Path) -> None:
    """agc-run in real time (the process-writer log, wall-clock ticks with their lateness and
    missed periods), three at once, stopped after over half a second in the step by SIGINT, by
    SIGTERM and by SIGKILL (the log writer's own process then finishes the file: a log whose run
    has no logged end)."""
    runs = {}
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        path = tmp_path / f"rt-{sig.name}.mcap"
        runs[sig] = path, subprocess.Popen(
            [sys.executable, "-c", "from agc_rt.cli import agc_run_main; agc_run_main()",
             "--scenario", "step-10um", "--duration", "60", "--log", str(path),
             "--set", "hardware.kind=sim", "--set", "safety.max_following_error=0",
             "--set", "control.enabled=false"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for path, proc in runs.values():
            assert proc.stderr is not None
            for line in proc.stderr:  # bring-up done: the loop cycles from here on
                if "active:" in line:
                    break
        time.sleep(0.6)  # over half a second of cycles, into the step
        errs = {}
        for sig, (path, proc) in runs.items():
            proc.send_signal(sig)
        for sig, (path, proc) in runs.items():
            errs[sig] = proc.communicate(timeout=30.0)[1]
    finally:
        for _, proc in runs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    path, proc = runs.pop(signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    r = _replay_when_finished(path)
    assert r.damage == ["the log ends before its run did (no finish logged: the daemon was "
                        "killed, or the file cut); compared up to its last cycle"], r.damage
    assert r.comparison.cycles == r.logged_cycles > 200 and r.comparison.bit_exact, r.text()
    assert r.lifecycle_equal and r.lifecycle_logged[-1][1] == "configured -> active (start)"
    for sig, (path, proc) in runs.items():
        assert proc.returncode == 0, errs[sig]
        r = replay([path])
        assert r.damage == [], r.damage
        assert r.comparison.cycles == r.logged_cycles > 200, r.text()
        assert r.comparison.bit_exact, (sig.name, r.text())
        assert r.comparison.verdict_equal == r.comparison.cycles
        assert r.lifecycle_equal, (sig.name, r.lifecycle_difference())
        assert (r.lifecycle_logged[-3][1], r.lifecycle_logged[-1][1]) == (
            "active -> stopping (stop)", "configured -> finished (finish)"), r.lifecycle_logged


def _replay_when_finished(path: Path, timeout: float = 10.0) -> Any:
    """The replay of a log whose writer process may still be finishing it (its daemon was
    killed): replayed again until the file is whole."""
    deadline = time.monotonic() + timeout
    while True:
        r = replay([path])
        if not any("truncated" in d for d in r.damage) or time.monotonic() > deadline:
            return r
        time.sleep(0.2)


@pytest.mark.parametrize("writer", ["thread", "process"])
def test_a_log_cut_short_by_a_killed_writer_replays_up_to_its_last_cycle(tmp_path: Path,
                                                                         writer: str) -> None:
    """A log whose writer died (here: the file cut at two thirds) holds the run only up to a
    cycle. The replay runs out of cycles there; that is no 'finish' the run made, and a logged
    finish that survived the cut (the process writer puts events ahead of the cycles) is past
    the last readable cycle: the lifecycle still compares equal up to it (a replay that
    compared either reported LIFECYCLE MISMATCH and exit 1)."""
    path = tmp_path / "run.mcap"
    outcome, _ = _serve(path, {200: lambda op: op.handle({"cmd": "stop"}),
                               300: lambda op: op.handle({"cmd": "start"})}, "loop.duration=1.5",
                        f"log.writer={writer}")
    whole = replay([path])
    assert whole.lifecycle_equal and whole.lifecycle_replayed[-1][1].endswith("(finish)")
    assert whole.damage == []
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    r = replay([cut])
    assert any("truncated" in d for d in r.damage), r.damage
    notes = [d for d in r.damage if "ends before its run did" in d or
             "after the last readable cycle" in d]
    assert len(notes) == 1, r.damage
    assert 300 < r.comparison.cycles < outcome.result.cycles
    assert r.comparison.bit_exact, r.text()
    assert r.lifecycle_equal, r.lifecycle_difference()
    assert [m for _, m in r.lifecycle_replayed][-1] == "configured -> active (start)"


def test_a_what_if_replay_that_trips_early_says_nothing_of_lost_cycles(tmp_path: Path) -> None:
    """An override that trips the replay in its first cycle ends it there, with the rest of a
    whole log unread: no warning that cycles after it are lost or that the log ends early (the
    cut-log notes once said so of every early trip)."""
    path = tmp_path / "run.mcap"
    outcome, _ = _serve(path, {}, "loop.duration=0.5")
    r = replay([path], sets=["controller.wc=1e308"])  # kp, ki ~ 1e308: NaN at t = 0
    assert r.trip is not None and r.trip.startswith("non-finite controller output"), r.trip
    assert r.comparison.cycles == 1 and r.logged_cycles == outcome.result.cycles == 500
    assert r.damage == [], r.damage
