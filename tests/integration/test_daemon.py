"""The loop as a daemon, in lockstep: each trip reaction as the hardware sees it, the latch and
the operator reset, escalation, host stalls, the signal stop sequence (in process and in a
subprocess), housekeeping, systemd readiness and watchdog. Nothing sleeps.

The rig is an ideal pump and cylinder, x' = (Dp/A1) n, with the one-period command delay of a
SYNC-driven drive and a CiA 402-like enable state; faults are scripted per cycle."""

from __future__ import annotations

import io
import json
import math
import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import pytest

from agc_rt.config import AppConfig, LimitsConfig, SafetyConfig
from agc_rt.control.pid import PidConfig, PidController
from agc_rt.cycle.lifecycle import Refused, State, StopLatch
from agc_rt.cycle.loop import SAFE_COMMAND, ControlLoop
from agc_rt.cycle.reference import Hold
from agc_rt.cycle.safety import Reaction
from agc_rt.cycle.timing import SteppedPacer
from agc_rt.daemon import service as daemon
from agc_rt.daemon.systemd import SystemdNotifier
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.model import CylinderParams
from agc_rt.types import Command, DriveState, Health, Measurement, Tick, Verdict

ROOT = Path(__file__).resolve().parents[2]
DT = 1e-3
MODEL = replace(CylinderParams(), C_ip=0.0, C_ic=0.0)
KQ = MODEL.Dp / MODEL.A1
X0 = 0.082
LIMITS = LimitsConfig(omega_max=300.0, slew_max=2.0e4)
SLEW_STEP = LIMITS.slew_max * DT  # [rad/s] per cycle


class Rig:
    """Ideal integrator with an enable state; ``faults`` are (first seq, end seq, overrides)."""

    def __init__(self, x0: float = X0) -> None:
        self.x = x0
        self.active = self.pending = 0.0
        self.enabled = False
        self.seq = -1
        self.faults: list[tuple[int, int | None, dict[str, Any]]] = []
        self.raise_read_at: set[int] = set()
        self.calls: list[tuple[str, int]] = []
        self.written: list[tuple[int, Command]] = []

    def configure(self) -> None:
        self.calls.append(("configure", self.seq))

    def activate(self) -> None:
        self.calls.append(("activate", self.seq))
        self.enabled = True

    def read(self, tick: Tick) -> Measurement:
        if self.seq >= 0:
            self.x += KQ * self.active * (tick.seq - self.seq) * DT
            self.active = self.pending
        self.seq = tick.seq
        if tick.seq in self.raise_read_at:
            raise OSError("sensor cable pulled")
        drive = DriveState.OPERATION_ENABLED if self.enabled else DriveState.SWITCH_ON_DISABLED
        meas = Measurement(tick.t, self.x, 2e6, 1e6, self.active, drive)
        for first, end, overrides in self.faults:
            if first <= tick.seq and (end is None or tick.seq < end):
                meas = replace(meas, **overrides)
        return meas

    def write(self, cmd: Command, tick: Tick) -> None:
        self.written.append((tick.seq, cmd))
        if self.enabled and not cmd.enable:
            self.enabled = False  # quick stop, then the drive disables itself
        self.pending = cmd.omega if self.enabled else 0.0

    def deactivate(self) -> None:
        self.calls.append(("deactivate", self.seq))
        self.enabled = False
        self.pending = 0.0

    def close(self) -> None:
        self.calls.append(("close", self.seq))

    def omegas(self, first: int = 0) -> list[float]:
        return [c.omega for s, c in self.written if s >= first]


def make_loop(rig: Rig, target: float = X0, *, safety: SafetyConfig = SafetyConfig(),
              limits: LimitsConfig = LIMITS, **options: Any) -> tuple[ControlLoop, MemorySink]:
    sink = MemorySink()
    ctrl = PidController(PidConfig(k_ff=0.0), MODEL, DT)
    loop = ControlLoop(rig, ctrl, Hold(target), sink, options.pop("pacer", SteppedPacer(DT)),
                       limits, safety, controller_kind="pid", **options)
    return loop, sink


def at(seq: int, action: Callable[[ControlLoop], Any], loop_ref: list[ControlLoop],
       log: list[Any] | None = None) -> Callable[[Any], None]:
    """An on_tick hook running ``action(loop)`` after cycle ``seq`` (refusals go to ``log``)."""

    def hook(rec: Any) -> None:
        if rec.tick.seq == seq:
            try:
                out = action(loop_ref[0])
                if log is not None:
                    log.append(out)
            except Refused as err:
                if log is None:
                    raise
                log.append(err)

    return hook


def verdicts(sink: MemorySink) -> list[Verdict]:
    return [r.verdict for r in sink.records]


# ---- reactions ---------------------------------------------------------------------------------
def test_position_limit_ramps_to_zero_speed_with_the_drive_enabled() -> None:
    rig = Rig()
    # the set-point is beyond x_max: the controller drives into the limit, saturated
    loop, sink = make_loop(rig, 0.0830, safety=SafetyConfig(x_max=0.08210))
    result = loop.run(2.0)
    trip_rec = next(r for r in sink.records if r.verdict is Verdict.TRIP)
    assert result.trip is not None and result.trip.startswith("position 0.0821")
    assert result.trips[0].rule == "position" and result.trips[0].reaction == "ZERO_SPEED"
    k = trip_rec.tick.seq
    ramp = rig.omegas(k)
    w0 = sink.records[k - 1].applied.omega
    assert w0 > 10 * SLEW_STEP  # it was moving fast
    expected = [max(0.0, w0 - SLEW_STEP * (i + 1)) for i in range(len(ramp))]
    assert ramp[:len(expected)] == pytest.approx(expected)
    assert all(c.enable for s, c in rig.written if s >= k and c.omega > 0)
    # no deactivate until the ramp reached zero and the batch run ended
    assert [c for c in rig.calls if c[0] == "deactivate"] == [("deactivate", rig.seq)]
    assert ramp[-1] == 0.0 and result.stopped_by == "trip"
    assert all(r.verdict is Verdict.IDLE for r in sink.records[k + 1:])
    assert sink.closed


def test_nan_measurement_quick_stops_then_disables() -> None:
    rig = Rig()
    rig.faults.append((40, None, {"x": math.nan}))
    loop, sink = make_loop(rig, X0 + 1e-4)
    result = loop.run(1.0)
    assert result.trip == "non-finite measurement x=nan" and result.trips[0].reaction == "QUICK_STOP"
    assert result.cycles == 41
    assert rig.written[-1] == (40, SAFE_COMMAND)
    assert ("deactivate", 40) in rig.calls  # right after the quick-stop command, same cycle
    assert sink.records[-1].applied == SAFE_COMMAND and sink.records[-1].verdict is Verdict.TRIP


def test_drive_fault_disables_without_another_command() -> None:
    rig = Rig()
    rig.faults.append((25, None, {"drive": DriveState.FAULT, "emcy_code": 0x2310}))
    loop, sink = make_loop(rig, X0 + 1e-4)
    result = loop.run(1.0)
    assert result.trip == "drive in FAULT (error 0x2310)"
    assert result.trips[0].reaction == "DISABLE"
    deactivated = rig.calls.index(("deactivate", 25))
    assert deactivated < len(rig.calls) - 1  # before close, in the fault cycle
    # nothing but the safe command after the fault was seen
    assert all(c == SAFE_COMMAND for s, c in rig.written if s >= 25)


def test_a_stale_sample_holds_the_last_command() -> None:
    rig = Rig()
    rig.faults.append((30, 32, {"age": 1e-3, "health": Health.STALE_POSITION}))
    loop, sink = make_loop(rig, X0 + 1e-4)
    result = loop.run(0.1)
    assert result.trip is None and result.holds == 2
    recs = sink.records
    assert [recs[k].verdict for k in (29, 30, 31, 32)] == [Verdict.OK, Verdict.HOLD,
                                                            Verdict.HOLD, Verdict.OK]
    assert recs[30].applied.omega == recs[31].applied.omega == recs[29].applied.omega
    assert recs[30].reason == "stale data (1 cycle)"


class FailingController:
    """A PID that raises at one cycle (a bug in a control law)."""

    def __init__(self, fail_at: int) -> None:
        self.inner = PidController(PidConfig(k_ff=0.0), MODEL, DT)
        self.diag_fields = self.inner.diag_fields
        self.fail_at = fail_at
        self.calls = 0

    def reset(self, meas: Measurement, ref: Any) -> Any:
        return self.inner.reset(meas, ref)

    def update(self, state: Any, meas: Measurement, ref: Any, dt: float) -> Any:
        self.calls += 1
        if self.calls > self.fail_at:
            raise ZeroDivisionError("float division by zero")
        return self.inner.update(state, meas, ref, dt)


def test_an_exception_in_the_controller_ramps_to_zero_speed() -> None:
    rig = Rig()
    sink = MemorySink()
    loop = ControlLoop(rig, FailingController(20), Hold(X0 + 5e-4), sink, SteppedPacer(DT),
                       LIMITS, SafetyConfig())
    result = loop.run(1.0)
    assert result.trip == "exception in controller: ZeroDivisionError: float division by zero"
    assert result.trips[0].reaction == "ZERO_SPEED"
    w = rig.omegas(20)
    assert w[0] == pytest.approx(max(0.0, sink.records[19].applied.omega - SLEW_STEP))
    assert w[-1] == 0.0 and all(a >= b for a, b in zip(w, w[1:]))


# ---- latch, reset, start, escalation ----------------------------------------------------------
def test_a_trip_is_latched_until_reset_and_start_is_bumpless() -> None:
    rig = Rig()
    rig.faults.append((100, 150, {"p_a": 3.5e7}))  # overpressure for 50 cycles
    ref: list[ControlLoop] = []
    log: list[Any] = []
    hooks = [at(120, lambda lp: lp.reset(), ref, log),  # too early: the cause persists
             at(130, lambda lp: lp.start(), ref, log),  # not reset yet
             at(160, lambda lp: lp.reset(), ref, log),
             at(161, lambda lp: lp.start(), ref, log)]
    loop, sink = make_loop(rig, X0 + 2e-5, stay_tripped=True,
                           on_tick=lambda rec: [h(rec) for h in hooks])
    ref.append(loop)
    result = loop.run(0.5)
    assert isinstance(log[0], Refused) and "cannot reset: pressure p_a=3.5e+07 Pa above" in str(log[0])
    assert isinstance(log[1], Refused) and str(log[1]).startswith("cannot start while tripped")
    assert log[2:] == [None, None]
    states = {r.tick.seq: r for r in sink.records}
    assert states[100].verdict is Verdict.TRIP and states[100].reason.startswith("pressure p_a")
    assert all(states[k].verdict is Verdict.IDLE for k in range(101, 162))
    assert states[161].reason == "configured"
    # reset disabled the drive; start enabled it and holds where the cylinder stands
    assert ("deactivate", 160) in rig.calls and ("activate", 161) in rig.calls
    held = states[162].ref.x
    assert held == pytest.approx(states[161].meas.x)
    assert states[162].verdict is Verdict.OK and result.trip is None
    assert [t.rule for t in result.trips] == ["pressure_high"]
    assert sink.records[-1].verdict is Verdict.OK and result.stopped_by == "duration"


def test_a_worse_fault_while_tripped_escalates() -> None:
    rig = Rig()
    rig.faults.append((50, None, {"p_b": 3.2e7}))  # zero speed, drive stays enabled
    rig.faults.append((53, None, {"health": Health.HEARTBEAT_LOST}))
    loop, sink = make_loop(rig, X0 + 1e-4, stay_tripped=True)
    result = loop.run(0.2)
    assert [(t.rule, t.reaction) for t in result.trips] == [("pressure_high", "ZERO_SPEED"),
                                                            ("heartbeat_lost", "DISABLE")]
    assert ("deactivate", 53) in rig.calls
    assert all(c == SAFE_COMMAND for s, c in rig.written if s > 53)
    assert loop.trip is not None and loop.trip.reaction is Reaction.DISABLE
    assert result.trip == "heartbeat lost"


def test_operator_stop_ramps_and_disables_and_the_daemon_stays_up() -> None:
    rig = Rig()
    ref: list[ControlLoop] = []
    loop, sink = make_loop(rig, X0 + 5e-4, limits=LimitsConfig(slew_max=2000.0),
                           on_tick=at(30, lambda lp: lp.stop(), ref))
    ref.append(loop)
    result = loop.run(0.2)
    assert result.stopped_by == "duration" and loop.state is State.FINISHED
    recs = sink.records
    w30 = recs[30].applied.omega
    n = math.ceil(w30 / 2.0)  # 2 rad/s per cycle at 2000 rad/s^2
    assert [r.reason for r in recs[31:31 + n]] == ["stopping"] * n
    assert recs[31 + n].reason == "stopped" and recs[31 + n].applied == SAFE_COMMAND
    assert ("deactivate", 31 + n) in rig.calls
    assert all(r.reason == "configured" for r in recs[32 + n:])


# ---- host stalls and overruns ------------------------------------------------------------------
class StallingPacer(SteppedPacer):
    """Lockstep, but after the cycle ``seq`` the host takes ``stalls[seq]`` periods away."""

    def __init__(self, dt: float, stalls: dict[int, int]) -> None:
        super().__init__(dt)
        self.stalls = stalls

    def next(self) -> Tick:
        gap = self.stalls.get(self.seq, 0)
        self.seq += 1 + gap
        if gap:
            self.overruns += 1
            self.missed += gap
        return Tick(self.seq, self.seq * self.dt, self.dt * (1 + gap), 2e-4 if gap else 0.0, gap)


def cfg_for(cfg_factory: Callable[..., AppConfig], *sets: str) -> AppConfig:
    return cfg_factory(None, "loop.status_every=0.5", *sets)


def test_host_stalls_are_counted_and_logged_not_tripped(cfg_factory: Callable[..., AppConfig]) -> None:
    rig = Rig()
    pacer = StallingPacer(DT, {200: 45, 700: 30, 731: 12})  # 46 ms, then two late ticks in a row
    loop, sink = make_loop(rig, X0 + 1e-5, pacer=pacer)
    out = io.StringIO()
    house = daemon.Housekeeping(cfg_for(cfg_factory), loop, out=out)
    loop.on_tick = house.on_tick
    result = loop.run(1.5)
    assert result.trip is None and result.trips == []
    assert (pacer.overruns, pacer.missed) == (3, 87)
    overruns = [e for e in sink.events if e[1] == "overrun"]
    assert [e[2] for e in overruns] == [
        "1 late wake-ups, 45 periods missed, longest gap 46.0 ms",
        "2 late wake-ups, 42 periods missed, longest gap 31.0 ms"]
    lines = out.getvalue().splitlines()
    status = [line for line in lines if "ACTIVE" in line]
    assert len(status) == 3 and status[-1].startswith("agc-run: t=1.0s ACTIVE ctl=pid")
    assert "missed=87(" in status[-1]
    # each window that missed more than 1 % of its periods is also a warning (journal priority 4)
    assert [line for line in lines if "ACTIVE" not in line] == [
        "agc-run: warning: missed-period storm: 45 periods missed in 0.5 s (longest gap 46.0 ms)",
        "agc-run: warning: missed-period storm: 42 periods missed in 0.5 s (longest gap 31.0 ms)"]


def test_a_stall_beyond_the_policy_quick_stops() -> None:
    rig = Rig()
    loop, sink = make_loop(rig, X0, pacer=StallingPacer(DT, {100: 600}))
    result = loop.run(2.0)
    assert result.trips[0].rule == "stall" and result.trips[0].reaction == "QUICK_STOP"
    assert result.trip == "loop stalled for 601.0 ms (limit 500 ms)"


def test_consecutive_overruns_quick_stop() -> None:
    rig = Rig()
    pacer = StallingPacer(DT, {k: 1 for k in range(10, 400)})  # from seq 10 on every tick late
    loop, sink = make_loop(rig, X0, pacer=pacer, safety=SafetyConfig(max_consecutive_overruns=50))
    result = loop.run(1.0)
    assert result.trips[0].rule == "overruns"
    assert result.trip == "51 consecutive overruns (limit 50)"


# ---- signals -----------------------------------------------------------------------------------
def signal_at(seqs: dict[int, signal.Signals]) -> Callable[[Any], None]:
    def hook(rec: Any) -> None:
        if rec.tick.seq in seqs:
            os.kill(os.getpid(), seqs[rec.tick.seq])

    return hook


def test_first_signal_ramps_to_zero_and_disables_then_the_run_ends() -> None:
    rig = Rig()
    latch = StopLatch()
    loop, sink = make_loop(rig, X0 + 5e-4, limits=LimitsConfig(slew_max=2000.0), latch=latch,
                           on_tick=signal_at({40: signal.SIGTERM}))
    with latch.captured():
        result = loop.run(10.0)
    assert result.stopped_by == "SIGTERM" and result.trip is None
    recs = sink.records
    w40 = recs[40].applied.omega
    n = math.ceil(w40 / 2.0)
    assert w40 > 2.0 and [r.reason for r in recs[41:]] == ["stopping"] * n + ["stopped"]
    assert [r.applied.omega for r in recs[41:41 + n]] == pytest.approx(
        [max(0.0, w40 - 2.0 * (i + 1)) for i in range(n)])
    assert recs[-1].applied == SAFE_COMMAND
    assert rig.calls[-2:] == [("deactivate", 41 + n), ("close", 41 + n)]
    messages = [m for _, kind, m, _ in sink.events if kind == "lifecycle"]
    assert messages == ["unconfigured -> configured (configure)", "configured -> active (start)",
                        "stop requested (SIGTERM)", "active -> stopping (stop)",
                        "stopping -> configured (stopped)", "configured -> finished (finish)",
                        "finished (SIGTERM)"]
    assert sink.closed


def test_second_signal_quick_stops_at_once() -> None:
    rig = Rig()
    latch = StopLatch()
    loop, sink = make_loop(rig, X0 + 5e-4, limits=LimitsConfig(slew_max=200.0), latch=latch,
                           on_tick=signal_at({40: signal.SIGTERM, 43: signal.SIGINT}))
    with latch.captured():
        result = loop.run(10.0)
    assert result.stopped_by == "forced stop (SIGINT)"
    assert sink.records[-1].tick.seq == 43 and sink.records[-1].reason == "stopping"
    assert rig.written[-1] == (43, SAFE_COMMAND) and ("deactivate", 43) in rig.calls
    assert sink.closed


def test_a_signal_while_tripped_ends_the_run_tripped() -> None:
    rig = Rig()
    rig.faults.append((30, None, {"x": math.nan}))
    latch = StopLatch()
    loop, sink = make_loop(rig, X0, latch=latch, stay_tripped=True,
                           on_tick=signal_at({80: signal.SIGTERM}))
    with latch.captured():
        result = loop.run(10.0)
    assert result.cycles == 81 and result.stopped_by == "SIGTERM"
    assert result.trip == "non-finite measurement x=nan"  # -> exit code 1


# ---- the daemon entry point --------------------------------------------------------------------
class RecordingNotifier(SystemdNotifier):
    """The real notifier's logic (watchdog interval from the environment), recording what it
    would send; the datagram wire itself is tested in tests/unit/test_lifecycle.py."""

    def __init__(self, env: dict[str, str]) -> None:
        super().__init__(env)
        self.sent: list[str] = []

    def notify(self, *lines: str) -> bool:
        self.sent.append("\n".join(lines))
        return True


def test_serve_notifies_systemd_and_pets_the_watchdog_from_the_loop(
        cfg_factory: Callable[..., AppConfig]) -> None:
    notifier = RecordingNotifier({"NOTIFY_SOCKET": "@agc-test", "WATCHDOG_USEC": "200000"})
    cfg = cfg_factory(None, "loop.duration=1.0", "loop.status_every=0.25", "controller.kind=pid")
    out = io.StringIO()
    outcome = daemon.serve(cfg, out=out, notifier=notifier)
    got = notifier.sent
    assert outcome.result.stopped_by == "duration"
    assert got[0].startswith("READY=1\nSTATUS=active")
    assert got.count("WATCHDOG=1") == 10  # every 0.1 s of loop time
    assert sum(g.startswith("STATUS=t=") for g in got) == 4
    assert got[-1] == "STOPPING=1\nSTATUS=stopped (duration)"
    assert out.getvalue().splitlines()[0] == \
        "agc-run: active: sim at 1000 Hz (lockstep), controller pid, no log"


@pytest.mark.parametrize("rate", [500.0, 1000.0])
def test_a_loop_rate_other_than_the_tunings_is_warned_of(cfg_factory: Callable[..., AppConfig],
                                                         rate: float) -> None:
    # the tuned ARC rings at 234 Hz when run at 500 Hz (docs/controllers.md 4)
    cfg = cfg_factory(None, "loop.duration=0.02", "loop.status_every=0", f"loop.rate_hz={rate}")
    out = io.StringIO()
    daemon.serve(cfg, out=out)
    warned = [line for line in out.getvalue().splitlines() if "tuned for" in line]
    assert warned == ([] if rate == 1000.0 else [
        "agc-run: warning: the controllers are tuned for 1000 Hz, this loop runs at 500 Hz: "
        "retune before production (docs/controllers.md 4)"])


def test_a_loop_that_cannot_keep_its_rate_stops_petting(cfg_factory: Callable[..., AppConfig]) -> None:
    notifier = RecordingNotifier({"NOTIFY_SOCKET": "@agc-test", "WATCHDOG_USEC": "200000"})
    cfg = cfg_factory(None, "loop.status_every=0", "controller.kind=pid",
                      "safety.max_consecutive_overruns=100000", "safety.max_stall=0")
    rig = Rig()
    pacer = StallingPacer(DT, {k: 3 for k in range(300, 100000)})  # 3 of 4 periods lost after 0.3 s
    loop, _ = make_loop(rig, X0, pacer=pacer, safety=cfg.safety)
    house = daemon.Housekeeping(cfg, loop, notifier=notifier)
    loop.on_tick = house.on_tick
    loop.run(1.0)
    assert notifier.sent.count("WATCHDOG=1") == 4  # at 0, 0.1, 0.2 and 0.3 s, then withheld
    assert house.gate is not None and house.gate.withheld >= 6


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_agc_run_stops_on_sigterm_with_exit_0_and_a_finished_log(tmp_path: Path,
                                                                 sig: signal.Signals) -> None:
    """SIGTERM (systemd, kill) and SIGHUP (the terminal went away) stop the same way."""
    from agc_rt import registry
    from agc_rt.errors import NotBuilt

    try:
        registry.load("sink", "mcap")
        log_args = ["--log", str(tmp_path / "run.mcap")]
    except NotBuilt:
        log_args = ["--no-log"]  # until the MCAP sink lands; the stop sequence is still checked
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", "from agc_rt.cli import agc_run; agc_run()", "--clock", "lockstep",
         "--duration", "100000", "--set", "loop.status_every=1", "--summary",
         str(tmp_path / "s.json"), *log_args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline().decode()  # the loop is up
        assert line.startswith("agc-run: active"), line
        while "t=2.0s" not in line:
            line = proc.stderr.readline().decode()
            assert line, "agc-run ended early"
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, stderr
    assert f"({sig.name})".encode() in stdout and b"Traceback" not in stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["stopped_by"] == sig.name and summary["trips"] == []
    if log_args[0] == "--log":
        from mcap.reader import make_reader

        with open(tmp_path / "run.mcap", "rb") as f:
            reader = make_reader(f)  # raises on a file without its footer
            summary_section = reader.get_summary()
        assert summary_section is not None and summary_section.statistics is not None
        assert summary_section.statistics.message_count > 2000


def test_a_trip_during_the_stop_ramp_ends_the_run_even_when_waiting_for_reset() -> None:
    rig = Rig()
    rig.faults.append((43, None, {"health": Health.BUS_OFF}))
    latch = StopLatch()
    loop, sink = make_loop(rig, X0 + 5e-4, limits=LimitsConfig(slew_max=200.0), latch=latch,
                           stay_tripped=True, on_tick=signal_at({40: signal.SIGTERM}))
    with latch.captured():
        result = loop.run(10.0)
    assert [r.reason for r in sink.records[41:43]] == ["stopping", "stopping"]
    assert sink.records[-1].tick.seq == 43 and sink.records[-1].verdict is Verdict.TRIP
    assert result.trip == "bus-off" and ("deactivate", 43) in rig.calls


class ResettableRig(Rig):
    """A drive that stays in FAULT until it is asked for a fault reset (controlword bit 7)."""

    def __init__(self) -> None:
        super().__init__()
        self.fault_resets: list[int] = []

    def request_fault_reset(self) -> None:
        self.fault_resets.append(self.seq)
        self.faults = [(a, min(b, self.seq + 5) if b else self.seq + 5, kw)
                       for a, b, kw in self.faults]  # the drive leaves FAULT 5 cycles later


def test_reset_asks_a_faulted_drive_for_its_fault_reset() -> None:
    plain, resettable = Rig(), ResettableRig()
    outcomes = []
    for rig in (plain, resettable):
        rig.faults.append((50, None, {"drive": DriveState.FAULT, "emcy_code": 0x7500}))
        ref: list[ControlLoop] = []
        log: list[Any] = []
        hooks = [at(60, lambda lp: lp.reset(), ref, log), at(61, lambda lp: lp.start(), ref, log),
                 at(70, lambda lp: lp.start(), ref, log)]
        loop, sink = make_loop(rig, X0, stay_tripped=True,
                               on_tick=lambda rec: [h(rec) for h in hooks])
        ref.append(loop)
        loop.run(0.2)
        outcomes.append((log, sink))
    log, _ = outcomes[0]  # no fault reset in this driver: the trip stays
    assert isinstance(log[0], Refused) and "cannot reset: drive in FAULT (error 0x7500)" in str(log[0])
    log, sink = outcomes[1]
    assert log[0] is None and resettable.fault_resets == [60]
    assert isinstance(log[1], Refused) and "cannot start: drive in FAULT" in str(log[1])
    assert log[2] is None and sink.records[-1].verdict is Verdict.OK
    assert ("activate", 70) in resettable.calls


def test_choosing_another_controller_takes_its_own_options_only(
        cfg_factory: Callable[..., AppConfig]) -> None:
    from agc_rt.bringup import controller_factory

    # configured: a (not yet built) law with a flat option of its own, and pid options nested
    cfg = cfg_factory(None, "controller.kind=fuzzy_imc", "controller.lam=3", "controller.pid.wc=25")
    pid = controller_factory(cfg)("pid")  # "lam" would be an unknown key for the PID
    assert pid.kp == pytest.approx(25.0 / KQ)
    same = controller_factory(cfg_factory(None, "controller.kind=pid", "controller.wc=30"))("pid")
    assert same.kp == pytest.approx(30.0 / KQ)


class BrokenSink(MemorySink):
    def __init__(self, error: Exception, at_cycle: int) -> None:
        super().__init__()
        self.error, self.at_cycle = error, at_cycle

    def put(self, rec: Any) -> None:
        if rec.tick.seq >= self.at_cycle:
            raise self.error
        super().put(rec)


def test_a_broken_log_does_not_stop_the_control_but_a_deliberate_error_ends_the_run() -> None:
    from agc_rt.errors import AgcError

    rig = Rig()
    sink = BrokenSink(RuntimeError("disk full"), 10)
    loop = ControlLoop(rig, PidController(PidConfig(k_ff=0.0), MODEL, DT), Hold(X0), sink,
                       SteppedPacer(DT), LIMITS, SafetyConfig())
    result = loop.run(0.1)
    assert result.cycles == 100 and result.stopped_by == "duration"
    assert [m for _, k, m, _ in sink.events if k == "error"] == [
        "log sink failed: RuntimeError: disk full"]
    rig = Rig()
    sink = BrokenSink(AgcError("bad log"), 10)
    loop = ControlLoop(rig, PidController(PidConfig(k_ff=0.0), MODEL, DT), Hold(X0), sink,
                       SteppedPacer(DT), LIMITS, SafetyConfig())
    with pytest.raises(AgcError, match="bad log"):
        loop.run(0.1)
    assert rig.calls[-2:] == [("deactivate", 10), ("close", 10)] and sink.closed
