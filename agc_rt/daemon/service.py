"""``agc-run`` as a daemon: signals, real-time setup, systemd, the control socket, housekeeping.

:func:`serve` wraps :func:`agc_rt.bringup.assemble`'s loop with

* a :class:`~agc_rt.cycle.lifecycle.StopLatch` on SIGTERM and SIGINT, installed first, so a signal
  at any moment takes the documented path: the first ramps the speed to zero and disables the
  drive, the second quick-stops;
* real-time setup (:mod:`agc_rt.daemon.rt`) after bring-up, then ``READY=1`` to systemd;
* housekeeping on the loop's ticks (uvicorn's ``on_tick``): the control socket, the status line
  every ``loop.status_every`` seconds, a throttled overrun event, the systemd watchdog petted
  from the loop's health, and the garbage collector in ``gc: manual`` mode.

Nothing here runs on another thread; the loop's cycle stays the only place that touches the
hardware or the loop's state.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import logging
import os
import threading
from pathlib import Path
from typing import IO, Any, Callable, Mapping

from agc_rt import bringup, journal, registry
from agc_rt.bringup import Assembly, RunOutcome
from agc_rt.config import AppConfig, ConfigError, controllers
from agc_rt.cycle.lifecycle import StopLatch
from agc_rt.cycle.loop import ControlLoop
from agc_rt.daemon import rt
from agc_rt.daemon.control_socket import ControlServer, ControlSocketError, default_socket_path
from agc_rt.daemon.operator import Operator
from agc_rt.daemon.systemd import SystemdNotifier, WatchdogGate
from agc_rt.interfaces import CycleSink
from agc_rt.cycle.reference_limits import ReferenceLimits, default_v_max  # noqa: F401
from agc_rt.daemon.opcua_link import OpcUaLink, parse_config
from agc_rt.daemon.params import RuntimeParams
from agc_rt.datalog.mcap_sink import McapSink
from agc_rt.types import CycleRecord

_GC_EVERY = 1.0  #: [s] loop time between collections in ``gc: manual`` mode
_MISSED_STORM = 0.01  #: a status window that missed this fraction of its periods warns


def control_enabled(cfg: AppConfig) -> bool:
    """``control.enabled``: ``auto`` means on with the realtime clock, off in lockstep."""
    enabled = cfg.control.enabled
    return cfg.loop.clock == "realtime" if enabled == "auto" else bool(enabled)


def stays_tripped(cfg: AppConfig) -> bool:
    """``loop.on_trip``: ``auto`` waits for an operator reset when the socket is on."""
    if cfg.loop.on_trip == "auto":
        return control_enabled(cfg)
    return cfg.loop.on_trip == "wait"


#: [s] of loop time between two looks at the log writer's health (a waitpid and a few reads)
LOG_CHECK_EVERY = 0.5


class Housekeeping:
    """Everything the daemon does between cycles, driven by loop time (``tick.t``)."""

    def __init__(self, cfg: AppConfig, loop: ControlLoop, *, server: ControlServer | None = None,
                 notifier: SystemdNotifier | None = None, out: IO[str] | None = None,
                 user_tick: Callable[[CycleRecord], None] | None = None,
                 opcua: OpcUaLink | None = None) -> None:
        notifier = notifier or SystemdNotifier({})
        self.cfg, self.loop = cfg, loop
        self.server, self.notifier, self.out = server, notifier, out
        self.user_tick = user_tick
        self.poll_every = cfg.control.poll_every
        self.status_every = cfg.loop.status_every
        self.gc_manual = cfg.loop.rt.enabled and cfg.loop.rt.gc == "manual" \
            and cfg.loop.clock == "realtime"
        self.gate = (WatchdogGate(notifier.watchdog_interval, cfg.loop.dt)
                     if notifier.watchdog_interval else None)
        self.t_poll = self.t_status = self.t_gc = self.t_opcua = 0.0
        self.opcua = opcua
        self.opcua_every = 1.0 / opcua.cfg.rate_hz if opcua is not None else 0.0
        #: set by serve: the operator's handler and the status snapshot for OPC UA
        self.handle: Callable[[Any, str], Any] | None = None
        self.snapshot: Callable[[], dict[str, Any]] | None = None
        self._opcua_said = False
        self.t_poll_opcua = 0.0
        self.slack = 0.5 * cfg.loop.dt  #: [s] so that rounding of k * dt never skips a cycle
        # the window since the last status line
        self.win_late_max = 0.0
        self.win_missed = 0
        self.win_overruns = 0
        self.win_stall_max = 0.0
        self.win_compute_max = 0.0
        self.last_status = ""
        self.trips_seen = 0
        self.log_path: str | None = None  #: the run's log file, shown in the status line
        #: the run's MCAP sink, asked at each status line whether its writer still writes
        self.log_sink: McapSink | None = None
        self.log_note = ""  #: the log's state in the status line ("" while it writes)
        self.log_lost = False  #: the run is no longer logged (said once)
        self.log_restarting = False
        self.log_restarts_said = 0
        self.t_log_check = 0.0

    def on_tick(self, rec: CycleRecord) -> None:
        tick = rec.tick
        t = tick.t + self.slack  # schedules below compare against t_next with this slack
        if tick.lateness > self.win_late_max:
            self.win_late_max = tick.lateness
        if tick.missed:
            self.win_missed += tick.missed
            self.win_overruns += 1
            if tick.dt > self.win_stall_max:
                self.win_stall_max = tick.dt
        compute = rec.t_read + rec.t_update + rec.t_write
        if compute > self.win_compute_max:
            self.win_compute_max = compute
        if self.gate is not None and self.gate.tick(tick.t, tick.missed):
            self.notifier.watchdog()
        if self.server is not None and t >= self.t_poll:
            self.t_poll = tick.t + self.poll_every
            self.server.poll()
        if self.opcua is not None:
            self._serve_opcua(tick.t, t)
        if self.log_sink is not None and t >= self.t_log_check:
            self.t_log_check = tick.t + LOG_CHECK_EVERY
            self._check_log(tick.t)
        if self.status_every and t >= self.t_status:
            self.t_status = tick.t + self.status_every
            self._status(tick.t)
        if self.gc_manual and t >= self.t_gc:
            self.t_gc = tick.t + _GC_EVERY
            gc.collect()
        if len(self.loop.result.trips) != self.trips_seen:
            self._report_trips()
        if self.user_tick is not None:
            self.user_tick(rec)

    def _report_trips(self) -> None:
        """Each new trip once, at error priority (``journalctl -p err``)."""
        trips = self.loop.result.trips
        for trip in trips[self.trips_seen:]:
            journal.say(self.out, logging.ERROR, f"TRIP at t={trip.t:.3f}s [{trip.rule}, "
                        f"{trip.reaction.lower()}]: {trip.reason}")
        self.trips_seen = len(trips)

    def _serve_opcua(self, now: float, t: float) -> None:
        """Requests at the control socket's poll rate, the status at ``opcua.rate_hz``."""
        link = self.opcua
        assert link is not None
        if t >= self.t_opcua and self.snapshot is not None:
            self.t_opcua = now + self.opcua_every
            link.publish(self.snapshot())
        if self.handle is not None and t >= self.t_poll_opcua:
            self.t_poll_opcua = now + self.poll_every
            link.poll(self.handle)
        while link.notes:
            note = link.notes.pop(0)
            flood = note.get("throttled", {}) if isinstance(note, dict) else {}
            self.loop.event("request", f"opcua: refused as busy (over {note.get('limit')} "
                            f"requests/s): " + ", ".join(f"{n} from {who}" for who, n in flood.items()),
                            by=",".join(flood), throttled=flood, ok=False)
        if link.ended and not self._opcua_said:
            self._opcua_said = True
            self.loop.event("error", f"opcua: {link.ended}; the loop goes on without it")

    def timing(self) -> dict[str, Any]:
        """The current window's timing, for ``agc-ctl status``."""
        return {"rate_hz": self.cfg.loop.rate_hz, "window_lateness_max_us": self.win_late_max * 1e6,
                "window_missed": self.win_missed,
                "window_compute_max_us": self.win_compute_max * 1e6}

    def status_line(self, t: float) -> str:
        st = self.loop.status()
        meas, ref, missed = st.meas, st.x_ref, st.missed
        periods = st.cycles + missed
        parts = [f"t={t:.1f}s", st.state.value.upper(), f"ctl={st.controller}"]
        if meas is not None:
            parts += [f"x={meas.x * 1e3:.4f}mm", f"ref={ref * 1e3:.4f}mm",
                      f"e={(meas.x - ref) * 1e6:+.2f}um", f"w={st.omega or 0:.2f}rad/s"]
        parts += [f"missed={missed}({100.0 * missed / max(periods, 1):.2f}%)",
                  f"late_max={self.win_late_max * 1e6:.0f}us",
                  f"compute_max={self.win_compute_max * 1e6:.0f}us"]
        if self.log_path:
            parts.append(f"log={self.log_path}{self.log_note}")
        if st.trip is not None:
            parts.append(f"TRIP[{st.trip.rule.value}]: {st.trip.reason}")
        return " ".join(parts)

    def _check_log(self, t: float) -> None:
        """Look after the log writer: a killed one (SIGKILL, the OOM killer) is replaced by a
        new writer that continues the run in the next part, from where the rings stand (the
        loop goes on meanwhile; the cylinder's control never waits on its log). A writer that
        failed by itself (a full disk), or one that cannot be restarted, is said once at error
        priority: from there the run is not logged, which the operator must know now."""
        sink = self.log_sink
        if sink is None or self.log_lost:
            return
        if sink.restarts > self.log_restarts_said:  # by us below, or by a lockstep wait
            if not self.log_restarting:
                self.log_restarting = True
                self._log_killed(t)
            note = sink.restart_note
            if not note:
                return  # under way
            self.log_restarts_said, self.log_restarting = sink.restarts, False
            if note.startswith("failed"):
                self._log_lost(t, f"; a new writer {note}")
            else:
                self.log_note = f"(writer restarted at t={t:.1f}s)"
                journal.say(self.out, logging.WARNING, f"log: {note}; the stopped part ends "
                            f"unfinished ('agc-log recover' finishes it)")
            return
        if not sink.stats().failed:
            return
        if sink.restart(t):
            self.log_restarting = True
            self._log_killed(t)
            return
        self._log_lost(t, "")

    def _log_killed(self, t: float) -> None:
        journal.say(self.out, logging.WARNING, f"log: the writer of {self.log_path} was killed "
                    f"(found at t={t:.1f}s); starting a new one")

    def _log_lost(self, t: float, why: str) -> None:
        self.log_lost = True
        self.log_note = f"(FAILED at t={t:.1f}s)"
        journal.say(self.out, logging.ERROR,
                    f"log: the writer of {self.log_path} has stopped (t={t:.1f}s){why}; the loop "
                    f"goes on, but from here the run is not logged; the file may be "
                    f"unfinished ('agc-log recover' salvages it); restart agc-run to log again")

    def _status(self, t: float) -> None:
        line = self.status_line(t)
        self.last_status = line
        journal.say(self.out, logging.INFO, line)
        self.notifier.status(line)
        if self.win_missed >= _MISSED_STORM * self.status_every * self.cfg.loop.rate_hz:
            journal.say(self.out, logging.WARNING, f"missed-period storm: {self.win_missed} "
                        f"periods missed in {self.status_every:g} s (longest gap "
                        f"{self.win_stall_max * 1e3:.1f} ms)")
        if self.win_overruns:
            # counted and logged; what trips is the supervisor's policy, not this
            self.loop.event("overrun", f"{self.win_overruns} late wake-ups, {self.win_missed} "
                             f"periods missed, longest gap {self.win_stall_max * 1e3:.1f} ms",
                             overruns=self.win_overruns, missed=self.win_missed,
                             longest_gap=self.win_stall_max)
        self.win_late_max = self.win_stall_max = self.win_compute_max = 0.0
        self.win_missed = self.win_overruns = 0


def _writable_folder(folder: Path, key: str) -> None:
    """``folder`` exists and is writable, or can be created (its nearest existing parent is a
    writable folder). :raises ConfigError: naming ``key``."""
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{key}: {folder}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}: {folder}: {probe} is not writable")


def preflight(cfg: AppConfig, log_path: Path | None = None) -> list[str]:
    """``agc-run --check``: everything a run validates, without driving. On top of
    :func:`agc_rt.bringup.validate` (plugins, reference limits) the bus opens, the control
    socket is created and removed again and the log folder must be writable.

    :returns: what was checked, one line each. :raises ConfigError: :raises HardwareError:
    """
    bringup.validate(cfg)
    done = [f"config, controller {cfg.kind('controller')}, reference within the stroke and "
            f"the hydraulics' speed"]
    kind = cfg.kind("hardware")
    if kind in registry.HARDWARE_CHECKS:  # e.g. the CAN interface and channel open
        registry.load("hardware_check", kind)(cfg)
    done.append(f"hardware {kind}")
    if control_enabled(cfg):
        path = Path(cfg.control.socket) if cfg.control.socket else default_socket_path()
        server = ControlServer(path, lambda request: {"ok": False, "error": "checking"})
        try:
            server.open()
        except ControlSocketError as err:  # e.g. the daemon runs: a run would be refused so
            raise ConfigError(str(err)) from None
        server.close()
        done.append(f"control socket {path}")
    if log_path is not None or cfg.log.get("enabled", False):
        from agc_rt.datalog.plugin import log_config

        opts = log_config(cfg)
        target = log_path or (Path(opts.path) if opts.path else None)
        folder = target.parent if target is not None else Path(opts.dir)
        _writable_folder(folder if str(folder) else Path("."), "log.dir")
        done.append(f"log folder {folder}")
    else:
        bringup.check_log_off(cfg)
    return done


def _logging_refusals(handle: Callable[[Any], dict[str, Any]],
                      out: IO[str] | None) -> Callable[[Any], dict[str, Any]]:
    """The operator's handler, with each refused request also a warning in the journal."""

    def handled(request: Any) -> dict[str, Any]:
        reply = handle(request)
        if not reply.get("ok"):
            cmd = request.get("cmd") if isinstance(request, Mapping) else None
            journal.say(out, logging.WARNING, f"refused {cmd or 'request'}: "
                        f"{reply.get('error', '')}")
        return reply

    return handled


def serve(cfg: AppConfig, *, log_path: Path | None = None, sinks: list[CycleSink] | None = None,
          out: IO[str] | None = journal.LOG, env: Mapping[str, str] | None = None,
          should_stop: Callable[[], bool] | None = None,
          on_tick: Callable[[CycleRecord], None] | None = None,
          on_assembled: Callable[[Assembly, Operator], None] | None = None,
          notifier: SystemdNotifier | None = None) -> RunOutcome:
    """Run ``cfg`` as the daemon until stopped. Returns the outcome with its summary.

    :param on_assembled: called with the parts and the operator before the run (tests).
    :param notifier: the sd_notify sender (default: from ``env``).
    :raises ConfigError: a bad config. :raises HardwareError: bring-up failed.
    :raises ControlSocketError: the control socket cannot be created.
    """
    env = os.environ if env is None else env
    latch = StopLatch()
    with contextlib.ExitStack() as stack:  # unwinds backwards: servers, rt, notifier, signals
        if threading.current_thread() is threading.main_thread():
            stack.enter_context(latch.captured())
        notifier = notifier or SystemdNotifier(env)
        stack.callback(notifier.close)
        reports: list[rt.RtReport] = []
        stack.callback(_close_reports, reports)
        server = _control_server(cfg, env, stack)  # first: no socket, nothing started
        opcua = _opcua_link(cfg, stack)  # as early: a server that cannot serve starts nothing
        parts = bringup.assemble(cfg, sinks=sinks, log_path=log_path, should_stop=should_stop,
                                 stay_tripped=stays_tripped(cfg),
                                 autostart=cfg.control.autostart, latch=latch)
        loop = parts.loop
        house = Housekeeping(cfg, loop, server=server, notifier=notifier, out=out,
                             user_tick=on_tick, opcua=opcua)
        limits = ReferenceLimits.of(cfg)
        params = RuntimeParams(loop, cfg)
        operator = Operator(loop, cfg.control, cfg.safety, limits.v_max, timing=house.timing,
                            params=params, a_max=limits.a_max)
        if opcua is not None:
            house.handle = operator.handle
            house.snapshot = _snapshot(operator, params, log_file(parts.sinks))
        if server is not None:
            server.handler = _logging_refusals(operator.handle, out)
        house.log_path = None if parts.log_path is None else str(parts.log_path)
        house.log_sink = next((s for s in parts.sinks if isinstance(s, McapSink)), None)
        operator.log_path = house.log_path  # agc-ctl status shows it too
        operator.log_state = lambda: house.log_note.strip("()")
        loop.on_tick = house.on_tick
        loop.on_ready = functools.partial(_ready, cfg, loop, server, opcua, house, notifier, out,
                                          reports)
        if on_assembled is not None:
            on_assembled(parts, operator)
        if cfg.loop.clock == "realtime":  # before bring-up: its timing threads inherit it (rt)
            reports.append(rt.schedule(cfg.loop.rt))
        result = loop.run(cfg.loop.duration)
        notifier.stopping(f"stopped ({result.stopped_by})")
        return RunOutcome(result, parts.summary(result), parts.sinks)


def _control_server(cfg: AppConfig, env: Mapping[str, str],
                    stack: contextlib.ExitStack) -> ControlServer | None:
    """The operator's socket, open and closed with ``stack`` (None when control is off).

    :raises ControlSocketError: it cannot be created.
    """
    if not control_enabled(cfg):
        return None
    path = Path(cfg.control.socket) if cfg.control.socket else default_socket_path(env)
    server = ControlServer(path, lambda request: {"ok": False, "error": "starting"})
    stack.callback(server.close)
    server.open()
    return server


def _opcua_link(cfg: AppConfig, stack: contextlib.ExitStack) -> OpcUaLink | None:
    """The OPC UA server, open and closed with ``stack`` (None when ``opcua`` is off)."""
    opcua_cfg = parse_config(cfg.opcua)
    if not opcua_cfg.enabled:
        return None
    opcua = OpcUaLink(opcua_cfg)
    stack.callback(opcua.close)
    opcua.open()
    return opcua


def _ready(cfg: AppConfig, loop: ControlLoop, server: ControlServer | None,
           opcua: OpcUaLink | None, house: Housekeeping, notifier: SystemdNotifier,
           out: IO[str] | None, reports: list[rt.RtReport]) -> None:
    """After bring-up, before the first cycle: real-time setup, the start line, READY=1."""
    if cfg.loop.clock == "realtime":
        reports.append(rt.apply(cfg.loop.rt, scheduling=False))  # the priority came before
        for report in reports:
            for line in report.applied:
                loop.event("rt", line)
            for line in report.refused:
                loop.event("rt", f"refused: {line}")
                journal.say(out, logging.WARNING, f"real-time setup: {line} (going on)")
    where = f", control socket {server.path}" if server else ""
    where += f", OPC UA {opcua.endpoint}" if opcua else ""
    logged = f", log {house.log_path}" if house.log_path else ", no log"
    journal.say(out, logging.INFO, f"{loop.state.value}: {cfg.kind('hardware')} at "
                f"{cfg.loop.rate_hz:g} Hz ({cfg.loop.clock}), controller "
                f"{loop.controller_kind}{where}{logged}")
    if cfg.loop.rate_hz != controllers.TUNED_RATE_HZ:
        journal.say(out, logging.WARNING, f"the controllers are tuned for "
                    f"{controllers.TUNED_RATE_HZ:g} Hz, this loop runs at {cfg.loop.rate_hz:g} Hz: "
                    "retune before production (docs/controllers.md 4)")
    notifier.ready(f"{loop.state.value}, {cfg.loop.rate_hz:g} Hz")


def _close_reports(reports: list[rt.RtReport]) -> None:
    for report in reports:
        report.close()


def log_file(sinks: list[CycleSink]) -> str:
    """The path of the run's MCAP log ("" when not logging)."""
    return next((str(s.path) for s in sinks if isinstance(s, McapSink)), "")


def _snapshot(operator: Operator, params: RuntimeParams, log_path: str
              ) -> Callable[[], dict[str, Any]]:
    """The status snapshot the OPC UA server publishes (the control socket's status, the
    parameter values, the log path)."""

    def snapshot() -> dict[str, Any]:
        status = operator.status()
        status["params"] = params.all()
        status["log_path"] = log_path
        return status

    return snapshot
