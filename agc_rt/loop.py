"""One control cycle, and the lifecycle calls around it.

    tick = pacer.next()
    meas = hw.read(tick)                    drivers: SYNC/TPDO; sims: plant sample
    ref  = reference(tick.t)
    step = controller.update(state, meas, ref, tick.dt)
    applied, clipped = limits.shape(step.command, last_applied, dt)
    verdict = safety.assess(meas, step.command, tick, counters)
    hw.write(applied | last good | zero-and-disable, tick)
    sink.put(CycleRecord(...))

The loop never dies of an exception: anything raised inside a cycle becomes a TRIP with the
stage and the error as its reason; the ``finally`` path always sends zero speed with the drive
disabled, deactivates and closes the hardware, and closes the sink, so the log is kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

from agc_rt import limits as limits_mod
from agc_rt import safety as safety_mod
from agc_rt.config import LimitsConfig, SafetyConfig
from agc_rt.interfaces import Controller, CycleSink, Hardware, Pacer, ReferenceSource
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick, Verdict

SAFE_COMMAND = Command(0.0, enable=False)


@dataclass
class LoopResult:
    cycles: int = 0  #: cycles executed
    trip: str | None = None  #: reason of the trip that ended the run, None if it did not trip
    stopped_by: str = ""  #: "duration", "stop request", "trip"
    last: CycleRecord | None = None  #: the final cycle
    holds: int = 0
    events: list[tuple[float, str, str]] = field(default_factory=list)


class ControlLoop:
    """Runs ``controller`` on ``hw`` at the pace of ``pacer``, logging every cycle to ``sink``."""

    def __init__(self, hw: Hardware, controller: Controller[Any], reference: ReferenceSource,
                 sink: CycleSink, pacer: Pacer, limits: LimitsConfig, safety: SafetyConfig, *,
                 should_stop: Callable[[], bool] | None = None,
                 on_tick: Callable[[CycleRecord], None] | None = None) -> None:
        self.hw, self.controller, self.reference = hw, controller, reference
        self.sink, self.pacer = sink, pacer
        self.limits, self.safety = limits, safety
        self.should_stop = should_stop or (lambda: False)
        self.on_tick = on_tick

    def _event(self, result: LoopResult, t: float, kind: str, message: str) -> None:
        result.events.append((t, kind, message))
        try:
            self.sink.event(t, kind, message)
        except Exception:  # the log must never take the loop down
            pass

    def run(self, duration: float | None = None) -> LoopResult:
        """Configure, activate and run until ``duration`` [s], a stop request or a trip.

        :raises HardwareError: bring-up failed (nothing was driven; hardware and sink are closed).
        """
        result = LoopResult()
        hw = self.hw
        active = False
        try:
            hw.configure()
            hw.activate()
            active = True
            self._event(result, 0.0, "lifecycle", "active")
            self._cycles(result, duration)
        finally:
            self._shutdown(result, active)
        return result

    def _cycles(self, result: LoopResult, duration: float | None) -> None:
        hw, ctrl, sink = self.hw, self.controller, self.sink
        shape, assess = limits_mod.shape, safety_mod.assess
        lim, saf = self.limits, self.safety
        perf = time.perf_counter
        counters = safety_mod.Counters()
        state: Any = None
        last_applied = 0.0
        n_max = None if duration is None else round(duration / self.pacer_dt())
        tick = self.pacer.start()
        while True:
            stage = "read"
            meas: Measurement | None = None
            ref: Reference | None = None
            try:
                t0 = perf()
                meas = hw.read(tick)
                t1 = perf()
                stage = "reference"
                ref = self.reference(tick.t)
                stage = "controller"
                if state is None:
                    state = ctrl.reset(meas, ref)
                step = ctrl.update(state, meas, ref, tick.dt)
                stage = "supervisor"
                applied, clipped = shape(step.command, last_applied, tick.dt, lim)
                verdict, reason, counters = assess(meas, step.command, tick, counters, saf)
                if verdict is Verdict.OK:
                    out, state, last_applied = applied, step.state, applied.omega
                elif verdict is Verdict.HOLD:
                    out = Command(last_applied)
                else:
                    out = SAFE_COMMAND
                t2 = perf()
                stage = "write"
                hw.write(out, tick)
                t3 = perf()
                rec = CycleRecord(tick, meas, ref, step.command, out, clipped, verdict, reason,
                                  step.diag, t1 - t0, t2 - t1, t3 - t2)
            except Exception as err:  # never die of an exception: trip to the safe state
                reason = f"exception in {stage}: {type(err).__name__}: {err}"
                rec = self._trip_record(tick, meas, ref, reason)
                verdict = Verdict.TRIP
            sink.put(rec)
            result.cycles += 1
            result.last = rec
            if self.on_tick is not None:
                self.on_tick(rec)
            if verdict is Verdict.TRIP:
                result.trip, result.stopped_by = rec.reason, "trip"
                self._event(result, tick.t, "trip", rec.reason)
                return
            if verdict is Verdict.HOLD:
                result.holds += 1
            if n_max is not None and result.cycles >= n_max:
                result.stopped_by = "duration"
                return
            if self.should_stop():
                result.stopped_by = "stop request"
                self._event(result, tick.t, "lifecycle", "stop requested")
                return
            tick = self.pacer.next()

    def pacer_dt(self) -> float:
        return float(getattr(self.pacer, "dt"))

    def _trip_record(self, tick: Tick, meas: Measurement | None, ref: Reference | None,
                     reason: str) -> CycleRecord:
        nan = float("nan")
        try:
            self.hw.write(SAFE_COMMAND, tick)
        except Exception:
            pass
        meas = meas or Measurement(tick.t, nan, nan, nan, nan)
        ref = ref or Reference(nan)
        return CycleRecord(tick, meas, ref, Command(nan), SAFE_COMMAND, 0, Verdict.TRIP, reason)

    def _shutdown(self, result: LoopResult, active: bool) -> None:
        t = result.last.tick.t if result.last else 0.0
        tick = result.last.tick if result.last else Tick(0, 0.0, 0.0)
        for action in ("write", "deactivate", "close"):
            try:
                if action == "write" and active:
                    self.hw.write(SAFE_COMMAND, tick)
                elif action == "deactivate" and active:
                    self.hw.deactivate()
                elif action == "close":
                    self.hw.close()
            except Exception as err:
                self._event(result, t, "error", f"{action} during shutdown failed: {err}")
        self._event(result, t, "lifecycle", f"stopped ({result.stopped_by or 'startup failure'})")
        try:
            self.sink.close()
        except Exception:
            pass
