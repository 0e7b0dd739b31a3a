"""The supervisor: one pure function decides, every cycle, whether the loop may go on.

Drivers report facts (``Measurement.age``, ``health``, ``drive``, ``emcy_code``); this module
judges them against ``SafetyConfig`` in one place. A TRIP ends the active phase: the loop sends
zero speed with the drive disabled and keeps the log. HOLD repeats the last good command for a
cycle (a transient such as one stale sample). Recovery from a TRIP needs an explicit reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.config import SafetyConfig
from agc_rt.types import STALE_ANY, Command, DriveState, Health, Measurement, Tick, Verdict

#: health facts that trip at once (communication loss or a device's own alarm)
_TRIP_FLAGS = (
    (Health.BUS_OFF, "bus-off"),
    (Health.HEARTBEAT_LOST, "heartbeat lost"),
    (Health.EMCY, "emergency message"),
    (Health.SENSOR_FAULT, "sensor reports its value invalid"),
)
_FAULT_STATES = (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)


@dataclass(frozen=True, slots=True)
class Counters:
    stale: int = 0  #: consecutive cycles with stale data
    overruns: int = 0  #: consecutive ticks that skipped periods
    bad_frames: int = 0  #: total malformed frames reported


def assess(meas: Measurement, cmd: Command, tick: Tick, counters: Counters,
           cfg: SafetyConfig) -> tuple[Verdict, str, Counters]:
    """Judge one cycle. Returns the verdict, its reason ("" if OK) and the new counters."""
    stale = counters.stale + 1 if (meas.health & STALE_ANY or meas.age > 0.0) else 0
    overruns = counters.overruns + 1 if tick.missed > 0 else 0
    bad = counters.bad_frames + (1 if meas.health & Health.BAD_FRAME else 0)
    new = Counters(stale, overruns, bad)

    for name in ("x", "p_a", "p_b", "omega"):
        value = getattr(meas, name)
        if not math.isfinite(value):
            return Verdict.TRIP, f"non-finite measurement {name}={value}", new
    for flag, text in _TRIP_FLAGS:
        if meas.health & flag:
            code = f" (EMCY 0x{meas.emcy_code:04X})" if flag is Health.EMCY else ""
            return Verdict.TRIP, f"{text}{code}", new
    if meas.drive in _FAULT_STATES:
        return Verdict.TRIP, f"drive in {meas.drive.name} (error 0x{meas.emcy_code:04X})", new
    if not math.isfinite(cmd.omega):
        return Verdict.TRIP, f"non-finite controller output omega={cmd.omega}", new
    if stale > cfg.max_stale_cycles:
        return Verdict.TRIP, f"stale data for {stale} cycles (limit {cfg.max_stale_cycles})", new
    if overruns > cfg.max_consecutive_overruns:
        return Verdict.TRIP, f"{overruns} consecutive overruns (limit {cfg.max_consecutive_overruns})", new
    if not cfg.x_min <= meas.x <= cfg.x_max:
        return Verdict.TRIP, f"position {meas.x:.6f} m outside [{cfg.x_min}, {cfg.x_max}]", new
    for name in ("p_a", "p_b"):
        p = getattr(meas, name)
        if not cfg.p_min <= p <= cfg.p_max:
            return Verdict.TRIP, f"pressure {name}={p:.4g} Pa outside [{cfg.p_min:.3g}, {cfg.p_max:.3g}]", new
    if stale:
        return Verdict.HOLD, f"stale data ({stale} cycle{'s' if stale > 1 else ''})", new
    return Verdict.OK, "", new
