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


def _first_trip(meas: Measurement, cmd: Command, stale: int, overruns: int,
                cfg: SafetyConfig) -> str:
    """The reason of the first rule that trips, or "" (the slow path, taken only when needed)."""
    for name in ("x", "p_a", "p_b", "omega"):
        value = getattr(meas, name)
        if not math.isfinite(value):
            return f"non-finite measurement {name}={value}"
    health = Health(meas.health)
    for flag, text in _TRIP_FLAGS:
        if health & flag:
            return text + (f" (EMCY 0x{meas.emcy_code:04X})" if flag is Health.EMCY else "")
    if meas.drive in _FAULT_STATES:
        return f"drive in {meas.drive.name} (error 0x{meas.emcy_code:04X})"
    if not math.isfinite(cmd.omega):
        return f"non-finite controller output omega={cmd.omega}"
    if stale > cfg.max_stale_cycles:
        return f"stale data for {stale} cycles (limit {cfg.max_stale_cycles})"
    if overruns > cfg.max_consecutive_overruns:
        return f"{overruns} consecutive overruns (limit {cfg.max_consecutive_overruns})"
    if not cfg.x_min <= meas.x <= cfg.x_max:
        return f"position {meas.x:.6f} m outside [{cfg.x_min}, {cfg.x_max}]"
    for name in ("p_a", "p_b"):
        p = getattr(meas, name)
        if not cfg.p_min <= p <= cfg.p_max:
            return f"pressure {name}={p:.4g} Pa outside [{cfg.p_min:.3g}, {cfg.p_max:.3g}]"
    return ""


_TRIP_MASK = int(Health.BUS_OFF | Health.HEARTBEAT_LOST | Health.EMCY | Health.SENSOR_FAULT)
_STALE_MASK = int(STALE_ANY)
_BAD_FRAME = int(Health.BAD_FRAME)


def assess(meas: Measurement, cmd: Command, tick: Tick, counters: Counters,
           cfg: SafetyConfig) -> tuple[Verdict, str, Counters]:
    """Judge one cycle. Returns the verdict, its reason ("" if OK) and the new counters.

    The common, healthy cycle costs a handful of comparisons; the reasons are only formatted
    when a rule fires (NaN fails every comparison, so it always takes the slow path).
    """
    health = int(meas.health)
    stale = counters.stale + 1 if (health & _STALE_MASK or meas.age > 0.0) else 0
    overruns = counters.overruns + 1 if tick.missed > 0 else 0
    bad = counters.bad_frames + 1 if health & _BAD_FRAME else counters.bad_frames
    unchanged = (stale, overruns, bad) == (counters.stale, counters.overruns, counters.bad_frames)
    new = counters if unchanged else Counters(stale, overruns, bad)
    x, pa, pb = meas.x, meas.p_a, meas.p_b
    healthy = (
        not health & _TRIP_MASK
        and meas.drive not in _FAULT_STATES
        and cfg.x_min <= x <= cfg.x_max
        and cfg.p_min <= pa <= cfg.p_max
        and cfg.p_min <= pb <= cfg.p_max
        and -1e300 < meas.omega < 1e300
        and -1e300 < cmd.omega < 1e300
        and stale <= cfg.max_stale_cycles
        and overruns <= cfg.max_consecutive_overruns
    )
    if not healthy:
        reason = _first_trip(meas, cmd, stale, overruns, cfg)
        if reason:
            return Verdict.TRIP, reason, new
    if stale:
        return Verdict.HOLD, f"stale data ({stale} cycle{'s' if stale > 1 else ''})", new
    return Verdict.OK, "", new
