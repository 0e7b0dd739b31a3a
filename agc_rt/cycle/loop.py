"""One control cycle, the lifecycle around it, and the actions an operator may take.

Every cycle, in every state, read -> decide -> write (as ros2_control's read -> update -> write)::

    tick = pacer.next()
    meas = hw.read(tick)
    decision = the state's handler:
      ACTIVE:    ref = setpoint(t); step = controller.update(...); applied = limits.shape(...)
                 finding = supervisor.assess(...)      OK -> applied, HOLD -> last, else trip
      STOPPING:  ramp the speed to zero at the slew limit, then disable the drive
      CONFIGURED / TRIPPED: the safe command (or, after a ZERO_SPEED trip, zero speed with the
                 drive still enabled); instrument faults still escalate a trip
    hw.write(decision.out, tick); the reaction's follow-up (disable after a quick stop)
    sink.put(CycleRecord(...)); driver events to the log; on_tick(record)   (housekeeping)

Each handler returns a :class:`Decision` and writes nothing; :meth:`ControlLoop._cycle` is the
one tail that writes and records it, and :meth:`ControlLoop._latch` the one place a trip is
latched.

The loop never dies of an exception: an exception in a stage becomes that stage's supervisor
finding; the ``finally`` path always sends the safe command, deactivates and closes the hardware
and closes the sink, so the log is finished on every exit path.

The operator actions (:meth:`ControlLoop.start`, ``stop``, ``reset``, ``hold``, ``begin_move``,
``set_controller``) are called on the loop thread between cycles (from ``on_tick``); each checks
the lifecycle and raises :class:`~agc_rt.cycle.lifecycle.Refused` having changed nothing.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple, Sequence

from agc_rt.config import LimitsConfig, SafetyConfig
from agc_rt.cycle import limits as limits_mod
from agc_rt.cycle.lifecycle import Lifecycle, Refused, State, StopLatch, Transition
from agc_rt.cycle.safety import Counters, Finding, Reaction, Rule, Stage, Supervisor
from agc_rt.cycle.setpoint import Move, SetpointReference
from agc_rt.errors import AgcError
from agc_rt.interfaces import (
    Controller,
    CycleSink,
    EventSource,
    FaultResettable,
    Hardware,
    Pacer,
    ReferenceSource,
    ReportsEvents,
)
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick, Verdict

SAFE_COMMAND = Command(0.0, enable=False)
#: [s] a controller switch while active fades the old command into the new one with this time
#: constant (bumpless hand-over; ``set_controller``), until the difference is below HANDOVER_END
HANDOVER_TAU = 0.05
HANDOVER_END = 1.0e-6  #: [rad/s]
_NO_COMMAND = Command(math.nan, enable=False)  #: "raw" of a cycle without a controller update
_NAN = math.nan
_READ, _REFERENCE, _CONTROLLER = Stage.READ, Stage.REFERENCE, Stage.CONTROLLER
_SUPERVISOR, _WRITE = Stage.SUPERVISOR, Stage.WRITE
# the members every cycle tests, read once: a member read through its Enum class costs ~0.2 us
_ACTIVE, _STOPPING, _TRIPPED = State.ACTIVE, State.STOPPING, State.TRIPPED
_OK, _TRIP = Verdict.OK, Verdict.TRIP


@dataclass(frozen=True, slots=True)
class TripInfo:
    t: float  #: [s] loop time of the trip
    rule: str
    reaction: str
    reason: str


class Decision(NamedTuple):
    """What a state's handler decided for one cycle; the cycle's tail writes and records it."""

    ref: Reference
    raw: Command  #: the controller's unshaped command (NaN without a controller update)
    out: Command  #: what is written to the hardware
    clipped: int  #: the limits' clip flags
    verdict: Verdict
    reason: str
    diag: Mapping[str, float]
    stopped: bool = False  #: the stop ramp reached zero: disable the drive after this write


@dataclass
class LoopResult:
    cycles: int = 0  #: cycles executed
    trip: str | None = None  #: reason of the trip latched at the end, None if not tripped then
    stopped_by: str = ""  #: "duration", "trip", "stop request", "SIGTERM", "forced stop (SIGINT)"
    last: CycleRecord | None = None  #: the final cycle
    holds: int = 0
    trips: list[TripInfo] = field(default_factory=list)  #: every trip of the run, in order
    events: list[tuple[float, str, str]] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class LoopStatus:
    """What the loop is doing as of its last cycle: the one source of the operator's ``status``
    reply and the daemon's status line."""

    t: float  #: [s] loop time of the last cycle
    state: State
    controller: str  #: the running controller's kind
    meas: Measurement | None  #: the last measurement (None before the first cycle)
    x_ref: float  #: [m] the set-point at ``t``
    omega: float | None  #: [rad/s] the speed written in the last cycle (None before it)
    drive_enabled: bool
    move: Move | None  #: the operator's move in progress
    trip: Finding | None  #: the latched trip
    trip_t: float | None  #: [s] when the last trip happened
    cycles: int
    missed: int  #: periods the pacer skipped in total
    overruns: int  #: ticks that skipped one or more periods
    holds: int
    trips: int  #: trips in this run
    stale: int  #: consecutive stale samples now


class ControlLoop:
    """Runs ``controller`` on ``hw`` at the pace of ``pacer``, logging every cycle to ``sink``.

    :param should_stop: polled every cycle; True ends the run after this cycle (replay, tools,
        tests), through the shutdown path (safe command, deactivate). Signals and the operator
        use the graceful path instead (:attr:`latch`, :meth:`stop`).
    :param on_tick: housekeeping, called with each cycle's record (operator requests, status,
        watchdog); an exception in it is logged, never fatal.
    :param on_ready: called once after bring-up, before the first cycle (real-time setup,
        readiness notification).
    :param stay_tripped: after a trip keep cycling in TRIPPED until a reset or a stop request
        (the daemon); False ends the run once the trip reaction is done (batch runs).
    :param autostart: enable the drive right after bring-up (False: wait for :meth:`start`).
    :param controller_factory: builds a controller by kind, for :meth:`set_controller`.
    """

    def __init__(self, hw: Hardware, controller: Controller[Any], reference: ReferenceSource,
                 sink: CycleSink, pacer: Pacer, limits: LimitsConfig, safety: SafetyConfig, *,
                 should_stop: Callable[[], bool] | None = None,
                 on_tick: Callable[[CycleRecord], None] | None = None,
                 on_ready: Callable[[], None] | None = None,
                 stay_tripped: bool = False, autostart: bool = True,
                 controller_kind: str = "",
                 controller_factory: Callable[[str], Controller[Any]] | None = None,
                 latch: StopLatch | None = None) -> None:
        self.hw, self.reference, self.sink, self.pacer = hw, reference, sink, pacer
        self.limits, self.safety = limits, safety
        self.should_stop = should_stop
        self.on_tick, self.on_ready = on_tick, on_ready
        self.stay_tripped, self.autostart = stay_tripped, autostart
        self.controller_factory = controller_factory
        self.latch = latch or StopLatch()
        self.supervisor = Supervisor(safety, limits)
        self.setpoint = SetpointReference(reference)
        self.lifecycle = Lifecycle(self._on_change)
        self.result = LoopResult()
        self.controller: Controller[Any] = controller
        self.controller_kind = controller_kind
        self._controller_events = _events_of(controller)
        self._diag_nan = self._nan_diag(controller)
        self.ctrl_state: Any = None  #: None: reset (bumpless) at the next active cycle
        self.counters = Counters()
        self.last_applied = 0.0  #: [rad/s] the speed written in the last cycle
        self.hw_enabled = False  #: activate() done and no deactivate() since
        self.trip: Finding | None = None
        self.t = 0.0  #: [s] loop time of the last cycle
        self.tick = Tick(0, 0.0, 0.0)  #: the last cycle's tick
        self.last_meas: Measurement | None = None
        self._stage = _READ
        self._exit_after_stop = False
        self._handled_stops = 0
        self._errors_seen: set[str] = set()
        self._driver_seen: set[str] = set()
        self._event_source = hw if isinstance(hw, EventSource) else None
        self._deactivate_failed = False
        #: [rad/s] after a controller switch while active: the old command minus the new one,
        #: added to the new controller's command and faded out (None: no hand-over running;
        #: nan: to be measured at the first cycle of the new controller)
        self._handover: float | None = None

    # ---- the run ---------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> LoopResult:
        """Configure, (activate,) and cycle until ``duration`` [s], a stop request, or a trip
        that is not waited on.

        :raises HardwareError: bring-up failed (nothing was driven; hardware and sink are closed).
        """
        try:
            try:
                self.hw.configure()
                self.lifecycle.fire(Transition.CONFIGURE)
                if self.autostart:
                    self._activate()
                    self.lifecycle.fire(Transition.START)
            except Exception as err:
                # the log of a run that never started says why (as the exit line does)
                self.event("error", f"bring-up failed: {err}")
                raise
            if self.on_ready is not None:
                self.on_ready()
            self._cycles(duration)
        finally:
            self._shutdown()
        return self.result

    def _cycles(self, duration: float | None) -> None:
        sink, result = self.sink, self.result
        n_max = None if duration is None else round(duration / self.pacer_dt())
        tick = self.pacer.start()
        while True:
            rec = self._cycle(tick)
            try:
                sink.put(rec)
            except AgcError:  # raised on purpose (replay: the log is bad): end the run, safely
                raise
            except Exception as err:  # a broken log must not stop the cylinder's control
                self._error_once(f"log sink failed: {type(err).__name__}: {err}")
            if self._event_source is not None:
                self._drain_driver_events(self._event_source)
            result.cycles += 1
            result.last = rec
            if self.on_tick is not None:
                try:
                    self.on_tick(rec)
                except Exception as err:  # housekeeping must never take the loop down
                    self._error_once(f"housekeeping failed: {type(err).__name__}: {err}")
            if self._finished(tick, n_max):
                return
            tick = self.pacer.next()

    def _finished(self, tick: Tick, n_max: int | None) -> bool:
        """Handle stop requests and decide whether the run ends after this cycle."""
        result, state = self.result, self.lifecycle.state
        if self.should_stop is not None and self.should_stop():
            result.stopped_by = "stop request"
            self.event("lifecycle", "stop requested")
            return True
        requests = self.latch.count
        if requests > self._handled_stops:
            self._handled_stops = requests
            why = self.latch.signals[-1] if self.latch.signals else "stop request"
            if requests >= 2:
                self.event("lifecycle", f"second stop request ({why}): quick stop")
                self._quick_stop()
                result.stopped_by = f"forced stop ({why})"
                return True
            self.event("lifecycle", f"stop requested ({why})")
            result.stopped_by = why
            self._exit_after_stop = True
            if state is State.ACTIVE:
                self.lifecycle.fire(Transition.STOP)
                return False
            if state is State.STOPPING:
                return False
            return True
        if self._exit_after_stop and (state is State.CONFIGURED or (
                state is State.TRIPPED and self._reaction_done())):
            return True  # the stop ramp is done (or a trip took over) and the drive is safe
        if state is _TRIPPED and not self.stay_tripped and self._reaction_done():
            result.stopped_by = "trip"
            return True
        if n_max is not None and tick.seq + 1 >= n_max:
            result.stopped_by = result.stopped_by or "duration"
            return True
        return False

    def _reaction_done(self) -> bool:
        return not (self.trip is not None and self.trip.reaction is Reaction.ZERO_SPEED
                    and self.last_applied != 0.0)

    def pacer_dt(self) -> float:
        return self.pacer.dt

    # ---- one cycle ---------------------------------------------------------------------------
    def _cycle(self, tick: Tick) -> CycleRecord:
        """read -> decide -> write, and the record of it (the one tail of every state)."""
        perf = time.perf_counter
        self._stage = _READ
        meas: Measurement | None = None
        self.t, self.tick = tick.t, tick
        try:
            t0 = perf()
            meas = self.hw.read(tick)
            t1 = perf()
            self.last_meas = meas
            state = self.lifecycle.state
            if state is _ACTIVE:
                d = self._control(tick, meas)
            elif state is _STOPPING:
                d = self._stopping(tick, meas)
            else:
                d = self._idle(tick, meas)
            t2 = perf()
            self._stage = _WRITE
            self.hw.write(d.out, tick)
            if d.verdict is _TRIP:
                self._after_trip_write()
            elif d.stopped:
                self._deactivate()
                self.lifecycle.fire(Transition.STOPPED)
            t3 = perf()
        except Exception as err:  # never die of an exception: the stage's rule decides
            return self._failed(tick, meas, self.supervisor.exception(self._stage, err))
        return CycleRecord(tick, meas, d.ref, d.raw, d.out, d.clipped, d.verdict, d.reason, d.diag,
                           t1 - t0, t2 - t1, t3 - t2)

    def _control(self, tick: Tick, meas: Measurement) -> Decision:
        self._stage = _REFERENCE
        ref = self.setpoint(tick.t)
        self._stage = _CONTROLLER
        if self.ctrl_state is None:
            self.ctrl_state = self.controller.reset(meas, ref)
        step = self.controller.update(self.ctrl_state, meas, ref, tick.dt)
        if self._handover is not None:
            step = step._replace(command=self._handover_command(step.command))
        self._stage = _SUPERVISOR
        applied, clipped = limits_mod.shape(step.command, self.last_applied, tick.dt, self.limits)
        finding, self.counters = self.supervisor.assess(meas, step.command, applied,
                                                        self.last_applied, tick, self.counters,
                                                        ref.x)
        if finding is None:
            out, verdict, reason = applied, _OK, ""
            if self._controller_events is not None:
                self._report_controller_events(self.ctrl_state, step.state)
            self.ctrl_state, self.last_applied = step.state, applied.omega
        elif finding.reaction is Reaction.HOLD:
            out, verdict, reason = Command(self.last_applied), Verdict.HOLD, finding.reason
            self.result.holds += 1
        else:
            out, verdict, reason = self._begin_trip(finding), Verdict.TRIP, finding.reason
        return Decision(ref, step.command, out, clipped, verdict, reason, step.diag)

    def _report_controller_events(self, old: Any, new: Any) -> None:
        assert self._controller_events is not None
        for kind, message in self._controller_events(old, new):
            self.event(kind, message)

    def _stopping(self, tick: Tick, meas: Measurement) -> Decision:
        self._stage = _SUPERVISOR
        ref = self.setpoint(tick.t)
        finding = self.supervisor.check_measurement(meas)
        stopped = False
        if finding is not None and finding.reaction >= Reaction.QUICK_STOP:
            out, verdict, reason = self._begin_trip(finding), Verdict.TRIP, finding.reason
        elif self.last_applied == 0.0:
            # zero speed was written last cycle: now disable the drive and go idle
            out, verdict, reason, stopped = SAFE_COMMAND, Verdict.IDLE, "stopped", True
        else:
            out = Command(self._ramp(self.last_applied, tick.dt))
            verdict, reason = Verdict.IDLE, "stopping"
            self.last_applied = out.omega
        return Decision(ref, _NO_COMMAND, out, 0, verdict, reason, self._diag_nan, stopped)

    def _idle(self, tick: Tick, meas: Measurement) -> Decision:
        self._stage = _SUPERVISOR
        ref = self.setpoint(tick.t)
        trip = self.trip
        if self.lifecycle.state is State.TRIPPED and trip is not None:
            worse = self.supervisor.check_measurement(meas, enabled=self.hw_enabled)
            if worse is not None and worse.reaction > trip.reaction \
                    and worse.reaction >= Reaction.QUICK_STOP:
                self._escalate(worse)
            reason = f"tripped: {self.trip.reason if self.trip else ''}"
        else:
            reason = "configured"
        if self.hw_enabled:  # after a ZERO_SPEED trip: ramp down and keep zero speed
            out = Command(self._ramp(self.last_applied, tick.dt))
            self.last_applied = out.omega
        else:
            out = SAFE_COMMAND
        return Decision(ref, _NO_COMMAND, out, 0, Verdict.IDLE, reason, self._diag_nan)

    def _failed(self, tick: Tick, meas: Measurement | None, finding: Finding) -> CycleRecord:
        """The record of a cycle in which a stage raised: the exceptional tail, whose safe
        command may itself fail (then only logged) and whose record has no timings."""
        meas = meas or Measurement(tick.t, _NAN, _NAN, _NAN, _NAN)
        ref = Reference(_NAN)
        state = self.lifecycle.state
        if state in (State.ACTIVE, State.STOPPING):
            out = self._begin_trip(finding)
            verdict, reason = Verdict.TRIP, finding.reason
            if finding.reaction < Reaction.DISABLE:
                self._try_write(out, tick)
            self._after_trip_write()
        else:
            if state is State.TRIPPED and self.trip is not None \
                    and finding.reaction > self.trip.reaction:
                self._escalate(finding)
            self._error_once(finding.reason)
            out = SAFE_COMMAND if not self.hw_enabled else Command(self.last_applied)
            verdict, reason = Verdict.IDLE, finding.reason
            if not self.hw_enabled:
                self._try_write(out, tick)
        return CycleRecord(tick, meas, ref, _NO_COMMAND, out, 0, verdict, reason, self._diag_nan)

    # ---- trips and reactions -------------------------------------------------------------------
    def _latch(self, finding: Finding, note: str = "") -> None:
        """The one place a trip is latched: the loop's trip, the run's record, the log event."""
        self.trip = finding
        self.result.trip = finding.reason
        self.result.trips.append(TripInfo(self.t, finding.rule.value, finding.reaction.name,
                                          finding.reason))
        self.event("trip", note + finding.reason, rule=finding.rule.value,
                   reaction=finding.reaction.name)

    def _begin_trip(self, finding: Finding) -> Command:
        """Latch ``finding`` and return the first command of its reaction."""
        self.lifecycle.fire(Transition.TRIP)
        self._latch(finding)
        if finding.reaction is Reaction.ZERO_SPEED:
            self.last_applied = self._ramp(self.last_applied, self.pacer_dt())
            return Command(self.last_applied)
        self.last_applied = 0.0
        if finding.reaction is Reaction.DISABLE:
            self._deactivate()  # no further commands to a drive or link in fault
        return SAFE_COMMAND

    def _after_trip_write(self) -> None:
        """After the quick-stop command went out: disable the drive (ZERO_SPEED keeps it on)."""
        if self.trip is not None and self.trip.reaction >= Reaction.QUICK_STOP:
            self._deactivate()

    def _escalate(self, finding: Finding) -> None:
        """A worse fault while tripped: take the harsher reaction at once."""
        self._latch(finding, "escalated: ")
        self.last_applied = 0.0
        if finding.reaction is Reaction.QUICK_STOP:
            self._try_write(SAFE_COMMAND, self.tick)
        self._deactivate()

    def _ramp(self, omega: float, dt: float) -> float:
        """One step of ``omega`` toward zero at the slew limit."""
        step = self.limits.slew_max * dt
        if abs(omega) <= step:
            return 0.0
        return omega - math.copysign(step, omega)

    def _quick_stop(self) -> None:
        """The forced stop (a second signal): safe command and disable, now."""
        self.last_applied = 0.0
        if self.hw_enabled:
            self._try_write(SAFE_COMMAND, self.tick)
            self._deactivate()

    # ---- hardware calls ----------------------------------------------------------------------
    def _try_write(self, out: Command, tick: Tick) -> None:
        try:
            self.hw.write(out, tick)
        except Exception as err:
            self._error_once(f"write of the safe command failed: {type(err).__name__}: {err}")

    def _activate(self) -> None:
        self.hw.activate()
        self.hw_enabled = True

    def _deactivate(self, when: str = "") -> None:
        if not (self.hw_enabled or (when == "shutdown" and self._deactivate_failed)):
            return
        self.hw_enabled = False
        try:
            self.hw.deactivate()
            self._deactivate_failed = False
        except Exception as err:  # e.g. bus-off: the drive's heartbeat watchdog stops it
            self._deactivate_failed = True  # try once more at shutdown
            where = f" during {when}" if when else f" ({self.lifecycle.state.value})"
            self.event("error", f"deactivate{where} failed: {type(err).__name__}: {err}")

    def _shutdown(self) -> None:
        if self.hw_enabled:
            self._try_write(SAFE_COMMAND, self.tick)
        self._deactivate("shutdown")
        try:
            self.hw.close()
        except Exception as err:
            self.event("error", f"close during shutdown failed: {type(err).__name__}: {err}")
        if self.lifecycle.allowed(Transition.FINISH):
            self.lifecycle.fire(Transition.FINISH)
        self.event("lifecycle", f"finished ({self.result.stopped_by or 'startup failure'})")
        try:
            self.sink.close()
        except Exception:  # nothing left to tell it to
            pass

    # ---- events --------------------------------------------------------------------------------
    def _on_change(self, old: State, new: State, transition: Transition) -> None:
        self.event("lifecycle", f"{old.value} -> {new.value} ({transition.value})",
                    state=new.value)

    def event(self, kind: str, message: str, **fields: object) -> None:
        self.result.events.append((self.t, kind, message))
        try:
            self.sink.event(self.t, kind, message, **fields)
        except Exception:  # the log must never take the loop down
            pass

    def _error_once(self, message: str) -> None:
        """Log an error event the first time this message occurs (no flood from a stuck fault)."""
        if message not in self._errors_seen and len(self._errors_seen) < 1000:
            self._errors_seen.add(message)
            self.event("error", message)

    def _drain_driver_events(self, source: EventSource) -> None:
        """The driver's notes into the log, each distinct text once (a stuck fault repeats)."""
        try:
            noted = source.drain_events()
        except Exception as err:  # the log must never take the loop down
            self._error_once(f"driver events failed: {type(err).__name__}: {err}")
            return
        for t, text in noted:
            if text not in self._driver_seen and len(self._driver_seen) < 1000:
                self._driver_seen.add(text)
                self.event("driver", text, t_driver=t)

    @staticmethod
    def _nan_diag(controller: Controller[Any]) -> dict[str, float]:
        return {k: _NAN for k in controller.diag_fields}

    # ---- operator actions (loop thread, between cycles) ----------------------------------------
    @property
    def state(self) -> State:
        return self.lifecycle.state

    def status(self) -> LoopStatus:
        result, rec = self.result, self.result.last
        return LoopStatus(
            t=self.t, state=self.lifecycle.state, controller=self.controller_kind,
            meas=self.last_meas, x_ref=self.setpoint(self.t).x,
            omega=rec.applied.omega if rec else None, drive_enabled=self.hw_enabled,
            move=self.setpoint.move, trip=self.trip,
            trip_t=result.trips[-1].t if result.trips else None, cycles=result.cycles,
            missed=self.pacer.missed, overruns=self.pacer.overruns, holds=result.holds,
            trips=len(result.trips), stale=self.counters.stale)

    def start(self) -> None:
        """CONFIGURED -> ACTIVE: enable the drive and hold the measured position (bumpless).

        :raises Refused: not CONFIGURED, a fault persists, or the drive did not enable.
        """
        self.lifecycle.check(Transition.START)
        meas = self._fault_free("start")
        try:
            self._activate()
        except Exception as err:
            raise Refused(f"start failed, drive stays disabled: {type(err).__name__}: {err}") \
                from err
        self.setpoint.hold(meas.x)
        self.ctrl_state, self.counters, self.last_applied = None, Counters(), 0.0
        self._handover = None
        self.lifecycle.fire(Transition.START)

    def stop(self) -> None:
        """ACTIVE -> STOPPING: ramp to zero speed, then disable; the daemon stays up.

        :raises Refused: not ACTIVE.
        """
        self.lifecycle.check(Transition.STOP)
        self.lifecycle.fire(Transition.STOP)

    def reset(self) -> None:
        """TRIPPED -> CONFIGURED: clear the trip; the drive is (left) disabled.

        A drive in FAULT is asked for its fault reset (where the hardware is
        :class:`~agc_rt.interfaces.FaultResettable`); ``start`` then waits for it to leave FAULT.

        :raises Refused: not TRIPPED, or the cause is still present.
        """
        self.lifecycle.check(Transition.RESET)
        try:
            self._fault_free("reset")
        except Refused:
            meas = self.last_meas
            finding = None if meas is None else self.supervisor.check_measurement(
                meas, enabled=False)
            if finding is None or finding.rule is not Rule.DRIVE_FAULT \
                    or not isinstance(self.hw, FaultResettable):
                raise
            self.hw.request_fault_reset()
            self.event("operator", "drive fault reset requested")
        self._deactivate()
        self.last_applied = 0.0
        self.trip = None
        self.result.trip = None
        self.counters = Counters()
        self.lifecycle.fire(Transition.RESET)

    def hold(self) -> float:
        """Hold the current set-point (ends a move). Returns it [m]. :raises Refused: not ACTIVE."""
        if self.lifecycle.state is not State.ACTIVE:
            raise Refused(f"cannot hold while {self.lifecycle.state.value}")
        x = self.setpoint(self.t).x
        self.setpoint.hold(x)
        self.event("operator", f"hold at {x:.6f} m")
        return x

    def begin_move(self, move: Move) -> None:
        """Start a validated move. :raises Refused: not ACTIVE."""
        if self.lifecycle.state is not State.ACTIVE:
            raise Refused(f"cannot move while {self.lifecycle.state.value}")
        self.setpoint.start(move)
        self.event("operator", f"move {move.x_from:.6f} -> {move.x_to:.6f} m in "
                    f"{move.duration:g} s", x_to=move.x_to, duration=move.duration)

    def set_controller(self, kind: str) -> None:
        """Choose the controller: for the next run, or, while ACTIVE and holding (the set-point
        at rest), from the next cycle on: the new controller starts from the measured state as
        at ``start`` (its ``reset``: bumpless at rest).

        :raises Refused: stopping, moving, or an unknown kind.
        """
        state = self.lifecycle.state
        if state is State.ACTIVE and self.setpoint.moving(self.t):
            raise Refused("cannot change the controller while the set-point is moving; wait, "
                          "or send hold")
        if state not in (State.CONFIGURED, State.TRIPPED, State.ACTIVE):
            raise Refused(f"cannot change the controller while {state.value}")
        if self.controller_factory is None:
            raise Refused("this loop cannot build controllers")
        try:
            controller = self.controller_factory(kind)
        except Exception as err:
            raise Refused(f"controller {kind!r}: {err}") from err
        self.controller, self.controller_kind = controller, kind
        self._controller_events = _events_of(controller)
        self._diag_nan = self._nan_diag(controller)
        self.ctrl_state = None
        self._handover = _NAN if state is State.ACTIVE else None
        now = " (active: takes over at the next cycle)" if state is State.ACTIVE else ""
        self.event("controller", f"controller {kind}{now}", controller=kind,
                    diag_fields=list(controller.diag_fields),
                    seq=self.tick.seq, active=state is State.ACTIVE)

    def _handover_command(self, cmd: Command) -> Command:
        """The new controller's command plus the fading difference to the old one's."""
        offset = self._handover
        assert offset is not None
        if offset != offset:  # the first cycle: continue from the last applied command
            offset = self.last_applied - cmd.omega if math.isfinite(cmd.omega) else 0.0
        else:
            offset *= math.exp(-self.pacer_dt() / HANDOVER_TAU)
        self._handover = offset if abs(offset) > HANDOVER_END else None
        return Command(cmd.omega + offset, cmd.enable)

    def retune(self, controller: Controller[Any], state: Any) -> None:
        """Run ``controller`` (same kind, new parameters) from the next cycle, continuing from
        ``state`` (see :mod:`agc_rt.daemon.params`); while active the step between the old and
        the new command fades out as after a switch. Between cycles only."""
        self.controller, self.ctrl_state = controller, state
        if self.lifecycle.state is State.ACTIVE and state is not None:
            self._handover = _NAN

    def _fault_free(self, action: str) -> Measurement:
        meas = self.last_meas
        if meas is None:
            raise Refused(f"cannot {action}: no measurement yet")
        finding = self.supervisor.check_measurement(meas, enabled=False)
        if finding is not None:
            raise Refused(f"cannot {action}: {finding.reason}")
        return meas


def _events_of(controller: Controller[Any]) -> Callable[[Any, Any], Sequence[tuple[str, str]]] | None:
    """The controller's state-change reporter, if it declares one (:class:`ReportsEvents`)."""
    return controller.events if isinstance(controller, ReportsEvents) else None
