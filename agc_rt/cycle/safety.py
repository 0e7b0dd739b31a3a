"""The supervisor: every rule that can stop the cylinder, pure and in one place.

Drivers report facts (``Measurement.age``, ``health``, ``drive``, ``emcy_code``; ``Tick.missed``);
this module judges them, and the controller's command, against ``SafetyConfig`` and
``LimitsConfig``. Each rule has one reaction, by severity (``REACTIONS``, docs/daemon.md):

* ``HOLD``       repeat the last good command for this cycle (a transient, e.g. one stale sample)
* ``ZERO_SPEED`` trip: ramp the speed to zero at the slew limit, drive stays enabled (the pump
  holds pressure; for faults of the control, not of the plant's instruments or the link)
* ``QUICK_STOP`` trip: zero speed with the drive's quick stop, then disable (the loop can no
  longer trust what it sees or its own timing)
* ``DISABLE``    trip: disable the drive at once, no further commands (the drive or the link
  itself is in fault)

Rules are checked from the most severe down, so a cycle reports its worst finding. The supervisor
holds no state: the consecutive-cycle counters go in and come out. A trip is latched by the loop
and cleared only by an explicit operator reset.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from agc_rt.config import LimitsConfig, SafetyConfig
from agc_rt.types import STALE_ANY, Command, DriveState, Health, Measurement, Tick, Verdict

_isfinite = math.isfinite


class Reaction(enum.IntEnum):
    """What the loop does about a finding, in increasing severity."""

    NONE = 0
    HOLD = 1
    ZERO_SPEED = 2
    QUICK_STOP = 3
    DISABLE = 4


class Rule(enum.Enum):
    """Every supervisor rule; the value is the name used in logs and on the control socket."""

    BUS_OFF = "bus_off"
    HEARTBEAT_LOST = "heartbeat_lost"
    SYNC_LOST = "sync_lost"
    EMCY = "emcy"
    DRIVE_FAULT = "drive_fault"
    DRIVE_NOT_ENABLED = "drive_not_enabled"
    NON_FINITE_MEASUREMENT = "non_finite_measurement"
    SENSOR_FAULT = "sensor_fault"
    PRESSURE_IMPLAUSIBLE = "pressure_implausible"
    OVERSPEED = "overspeed"
    STALE_LIMIT = "stale_limit"
    OVERRUNS = "overruns"
    STALL = "stall"
    COMMAND_LIMIT = "command_limit"
    COMMAND_RATE = "command_rate"
    NON_FINITE_COMMAND = "non_finite_command"
    POSITION = "position"
    FOLLOWING_ERROR = "following_error"
    PRESSURE_HIGH = "pressure_high"
    SATURATED = "saturated"
    STALE = "stale"
    EXCEPTION_READ = "exception_in_read"
    EXCEPTION_REFERENCE = "exception_in_reference"
    EXCEPTION_CONTROLLER = "exception_in_controller"
    EXCEPTION_SUPERVISOR = "exception_in_supervisor"
    EXCEPTION_WRITE = "exception_in_write"


#: the policy: one reaction per rule (docs/daemon.md has this table with the reasons)
REACTIONS: dict[Rule, Reaction] = {
    Rule.BUS_OFF: Reaction.DISABLE,
    Rule.HEARTBEAT_LOST: Reaction.DISABLE,
    Rule.SYNC_LOST: Reaction.DISABLE,
    Rule.EMCY: Reaction.DISABLE,
    Rule.DRIVE_FAULT: Reaction.DISABLE,
    Rule.DRIVE_NOT_ENABLED: Reaction.DISABLE,
    Rule.EXCEPTION_WRITE: Reaction.DISABLE,
    Rule.NON_FINITE_MEASUREMENT: Reaction.QUICK_STOP,
    Rule.SENSOR_FAULT: Reaction.QUICK_STOP,
    Rule.PRESSURE_IMPLAUSIBLE: Reaction.QUICK_STOP,
    Rule.OVERSPEED: Reaction.QUICK_STOP,
    Rule.STALE_LIMIT: Reaction.QUICK_STOP,
    Rule.OVERRUNS: Reaction.QUICK_STOP,
    Rule.STALL: Reaction.QUICK_STOP,
    Rule.COMMAND_LIMIT: Reaction.QUICK_STOP,
    Rule.COMMAND_RATE: Reaction.QUICK_STOP,
    Rule.EXCEPTION_READ: Reaction.QUICK_STOP,
    Rule.EXCEPTION_SUPERVISOR: Reaction.QUICK_STOP,
    Rule.NON_FINITE_COMMAND: Reaction.ZERO_SPEED,
    Rule.POSITION: Reaction.ZERO_SPEED,
    Rule.FOLLOWING_ERROR: Reaction.ZERO_SPEED,
    Rule.PRESSURE_HIGH: Reaction.ZERO_SPEED,
    Rule.SATURATED: Reaction.ZERO_SPEED,
    Rule.EXCEPTION_REFERENCE: Reaction.ZERO_SPEED,
    Rule.EXCEPTION_CONTROLLER: Reaction.ZERO_SPEED,
    Rule.STALE: Reaction.HOLD,
}

class Stage(enum.StrEnum):
    """The part of a cycle that was running when an exception came (names the rule)."""

    READ = "read"
    REFERENCE = "reference"
    CONTROLLER = "controller"
    SUPERVISOR = "supervisor"
    WRITE = "write"


_STAGE_RULES = {
    Stage.READ: Rule.EXCEPTION_READ, Stage.REFERENCE: Rule.EXCEPTION_REFERENCE,
    Stage.CONTROLLER: Rule.EXCEPTION_CONTROLLER, Stage.SUPERVISOR: Rule.EXCEPTION_SUPERVISOR,
    Stage.WRITE: Rule.EXCEPTION_WRITE,
}
_FAULT_STATES = (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)
#: states a drive must not be in while the loop commands it (UNKNOWN is judged by staleness)
_NOT_ENABLED = (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED,
                DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON, DriveState.QUICK_STOP_ACTIVE)
_REL_TOL = 1e-9  #: shaping rounds; a command this close to a limit is within it
_ENABLED = DriveState.OPERATION_ENABLED
_STALE_MASK = int(STALE_ANY)
_BAD_FRAME = int(Health.BAD_FRAME)
#: health facts that are findings by themselves (anything else is only counted)
_BUS_OFF, _HEARTBEAT_LOST = int(Health.BUS_OFF), int(Health.HEARTBEAT_LOST)
_EMCY, _SENSOR_FAULT = int(Health.EMCY), int(Health.SENSOR_FAULT)
_SYNC_LOST = int(Health.SYNC_LOST)
_ALARM_MASK = int(Health.BUS_OFF | Health.HEARTBEAT_LOST | Health.SYNC_LOST | Health.EMCY
                  | Health.SENSOR_FAULT)


@dataclass(frozen=True, slots=True)
class Finding:
    """One rule that fired: what, how bad, and why in words."""

    rule: Rule
    reason: str

    @property
    def reaction(self) -> Reaction:
        return REACTIONS[self.rule]

    @property
    def verdict(self) -> Verdict:
        return Verdict.HOLD if self.reaction is Reaction.HOLD else Verdict.TRIP


@dataclass(frozen=True, slots=True)
class Counters:
    stale: int = 0  #: consecutive cycles with stale data
    overruns: int = 0  #: consecutive ticks that skipped periods
    saturated: int = 0  #: consecutive cycles the controller asked for more than omega_max
    bad_frames: int = 0  #: total malformed frames reported
    #: [s] time |reference - position| was beyond the bound minus the time it was within
    #: since the count last was zero
    following: float = 0.0


class Supervisor:
    """Judges one cycle. Pure: the same inputs give the same finding and counters."""

    def __init__(self, safety: SafetyConfig, limits: LimitsConfig) -> None:
        self.cfg, self.limits = safety, limits
        self._omega_lim = limits.omega_max  #: a raw command beyond this is saturated
        self._omega_hi = limits.omega_max * (1.0 + _REL_TOL)
        self._slew_hi = limits.slew_max * (1.0 + _REL_TOL)
        self._max_saturated = safety.max_saturated_cycles
        #: |x_ref - x| beyond this [m] for longer than ``following_time`` trips (inf: off)
        self._fe_max = safety.max_following_error or math.inf
        # the count sums tick.dt: a tolerance so that 50 x 1 ms is not "more than 50 ms"
        self._fe_time = (safety.following_time * (1.0 + _REL_TOL) + 1e-12
                         if safety.max_following_error else math.inf)

    def exception(self, stage: Stage | str, err: BaseException) -> Finding:
        """The finding for an exception raised in a stage of the cycle."""
        return Finding(_STAGE_RULES.get(stage, Rule.EXCEPTION_SUPERVISOR),
                       f"exception in {stage}: {type(err).__name__}: {err}")

    def check_measurement(self, meas: Measurement, *, enabled: bool = True) -> Finding | None:
        """The rules on the measurement alone (no command, no history), most severe first.

        :param enabled: the drive is supposed to be operation-enabled (the loop commands it).
        """
        cfg = self.cfg
        health = int(meas.health)
        if health & _ALARM_MASK:
            if health & _BUS_OFF:
                return Finding(Rule.BUS_OFF, "bus-off")
            if health & _HEARTBEAT_LOST:
                return Finding(Rule.HEARTBEAT_LOST, "heartbeat lost")
            if health & _SYNC_LOST:
                return Finding(Rule.SYNC_LOST, "SYNC lost: none from its producer for "
                               "hardware.sync.lost_periods periods")
            if health & _EMCY:
                return Finding(Rule.EMCY, f"emergency message (EMCY 0x{meas.emcy_code:04X})")
        drive = meas.drive
        if drive in _FAULT_STATES:
            return Finding(Rule.DRIVE_FAULT, f"drive in {drive.name} (error 0x{meas.emcy_code:04X})")
        if enabled and drive in _NOT_ENABLED:
            return Finding(Rule.DRIVE_NOT_ENABLED, f"drive left operation enabled ({drive.name})")
        x, p_a, p_b, omega = meas.x, meas.p_a, meas.p_b, meas.omega
        if not (_isfinite(x) and _isfinite(p_a) and _isfinite(p_b) and _isfinite(omega)):
            name, value = next((n, v) for n, v in (("x", x), ("p_a", p_a), ("p_b", p_b),
                                                   ("omega", omega)) if not _isfinite(v))
            return Finding(Rule.NON_FINITE_MEASUREMENT, f"non-finite measurement {name}={value}")
        if health & _SENSOR_FAULT:
            return Finding(Rule.SENSOR_FAULT, "sensor reports its value invalid")
        if p_a < cfg.p_min or p_b < cfg.p_min:
            name, p = ("p_a", p_a) if p_a < cfg.p_min else ("p_b", p_b)
            return Finding(Rule.PRESSURE_IMPLAUSIBLE,
                           f"pressure {name}={p:.4g} Pa below {cfg.p_min:.3g} (open circuit?)")
        if abs(omega) > cfg.omega_max:
            return Finding(Rule.OVERSPEED, f"motor speed {omega:.4g} rad/s beyond "
                           f"{cfg.omega_max:.4g} (drive not following its command)")
        if not cfg.x_min <= x <= cfg.x_max:
            return Finding(Rule.POSITION, f"position {x:.6f} m outside [{cfg.x_min}, {cfg.x_max}]")
        if p_a > cfg.p_max or p_b > cfg.p_max:
            name, p = ("p_a", p_a) if p_a > cfg.p_max else ("p_b", p_b)
            return Finding(Rule.PRESSURE_HIGH, f"pressure {name}={p:.4g} Pa above {cfg.p_max:.3g}")
        return None

    def assess(self, meas: Measurement, raw: Command, applied: Command, last_omega: float,
               tick: Tick, counters: Counters,
               x_ref: float | None = None) -> tuple[Finding | None, Counters]:
        """Judge one active cycle.

        The common, healthy cycle costs a handful of float and int comparisons (IntFlag
        operators cost microseconds each, so health is tested as a plain int); the rules are
        walked and reasons formatted only when something is off. NaN fails every comparison,
        so it always takes the slow path.

        :param raw: the controller's unshaped command.
        :param applied: the shaped command about to be written.
        :param last_omega: [rad/s] the speed applied in the previous cycle.
        :param x_ref: [m] this cycle's reference position (None: no following-error check).
        :returns: the worst finding (None when the cycle is OK) and the new counters.
        """
        cfg = self.cfg
        health = int(meas.health)
        stale = counters.stale + 1 if (health & _STALE_MASK or meas.age > 0.0) else 0
        overruns = counters.overruns + 1 if tick.missed > 0 else 0
        omega_raw = raw.omega
        saturated = counters.saturated + 1 if abs(omega_raw) > self._omega_lim else 0
        bad = counters.bad_frames + 1 if health & _BAD_FRAME else counters.bad_frames
        # an up/down count of the time beyond the bound: an error that oscillates through zero
        # (a controller in a limit cycle) still trips once it is beyond more than within.
        # NaN counts as beyond (not <=); the measurement rules catch a NaN position first
        following = counters.following
        if x_ref is None:
            following = 0.0
        elif not abs(x_ref - meas.x) <= self._fe_max:
            following += tick.dt
        elif following:
            following = max(0.0, following - tick.dt)
        if (stale, overruns, saturated, bad, following) == (
                counters.stale, counters.overruns, counters.saturated, counters.bad_frames,
                counters.following):
            new = counters
        else:
            new = Counters(stale, overruns, saturated, bad, following)
        omega = applied.omega
        p_lo, p_hi = cfg.p_min, cfg.p_max
        if (not health & _ALARM_MASK
                and meas.drive is _ENABLED
                and cfg.x_min <= meas.x <= cfg.x_max
                and p_lo <= meas.p_a <= p_hi and p_lo <= meas.p_b <= p_hi
                and -cfg.omega_max <= meas.omega <= cfg.omega_max
                and -1e300 < omega_raw < 1e300
                and stale <= cfg.max_stale_cycles
                and overruns <= cfg.max_consecutive_overruns
                and (not cfg.max_stall or tick.dt <= cfg.max_stall)
                and (not self._max_saturated or saturated <= self._max_saturated)
                and following <= self._fe_time
                and (not applied.enable or (
                    -self._omega_hi <= omega <= self._omega_hi
                    and abs(omega - last_omega) <= self._slew_hi * tick.dt + 1e-9))):
            if stale:
                return Finding(Rule.STALE, f"stale data ({stale} cycle"
                               f"{'s' if stale > 1 else ''})"), new
            return None, new
        return self._walk(meas, raw, applied, last_omega, tick, new, x_ref), new

    def _walk(self, meas: Measurement, raw: Command, applied: Command, last_omega: float,
              tick: Tick, new: Counters, x_ref: float | None = None) -> Finding | None:
        """The slow path: every rule in order of severity; the first that fires."""
        cfg, lim = self.cfg, self.limits
        stale, overruns, saturated = new.stale, new.overruns, new.saturated
        found = self.check_measurement(meas)
        if found is not None and found.reaction >= Reaction.QUICK_STOP:
            return found
        if stale > cfg.max_stale_cycles:
            return Finding(Rule.STALE_LIMIT,
                           f"stale data for {stale} cycles (limit {cfg.max_stale_cycles})")
        if overruns > cfg.max_consecutive_overruns:
            return Finding(Rule.OVERRUNS, f"{overruns} consecutive overruns "
                           f"(limit {cfg.max_consecutive_overruns})")
        if cfg.max_stall and tick.dt > cfg.max_stall:
            return Finding(Rule.STALL, f"loop stalled for {tick.dt * 1e3:.1f} ms "
                           f"(limit {cfg.max_stall * 1e3:.0f} ms)")
        if applied.enable:
            omega = applied.omega
            if abs(omega) > self._omega_hi:
                return Finding(Rule.COMMAND_LIMIT, f"applied speed {omega:.6g} rad/s beyond "
                               f"{lim.omega_max:.6g}")
            if abs(omega - last_omega) > self._slew_hi * tick.dt + 1e-9:
                rate = (omega - last_omega) / tick.dt
                return Finding(Rule.COMMAND_RATE, f"applied speed changes at {rate:.6g} rad/s^2 "
                               f"beyond {lim.slew_max:.6g}")
        if not _isfinite(raw.omega):
            return Finding(Rule.NON_FINITE_COMMAND, f"non-finite controller output omega={raw.omega}")
        if found is not None:
            return found
        if new.following > self._fe_time and x_ref is not None:
            return Finding(Rule.FOLLOWING_ERROR, f"following error {(meas.x - x_ref) * 1e6:+.1f} um: "
                           f"beyond {self._fe_max * 1e6:.4g} um for {new.following * 1e3:.0f} ms "
                           f"more than within (limit {self._fe_time * 1e3:.0f} ms): the cylinder "
                           f"does not follow its reference")
        if self._max_saturated and saturated > self._max_saturated:
            return Finding(Rule.SATURATED, f"controller saturated for {saturated} cycles "
                           f"(limit {self._max_saturated}): the target cannot be reached")
        if stale:
            return Finding(Rule.STALE, f"stale data ({stale} cycle{'s' if stale > 1 else ''})")
        return None
