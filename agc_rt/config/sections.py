"""The runtime's own config sections: frozen records that validate themselves (no YAML here).

Each record checks its own ranges in ``__post_init__`` and names the dotted key it came from; the
loop, the supervisor, the limits, the pacers, the metrics and the real-time setup import these
records and nothing of the file handling.
"""

from __future__ import annotations

import dataclasses
import typing

from agc_rt.errors import ConfigError


@dataclasses.dataclass(frozen=True, slots=True)
class RtConfig:
    """Real-time process setup, applied once after bring-up (realtime clock only). Each item is
    optional; one the OS refuses gives a warning and the daemon goes on (docs/daemon.md)."""

    enabled: bool = True  #: apply any of this at all
    priority: int | None = 50  #: SCHED_FIFO priority of the loop thread (None: keep the policy)
    cpus: tuple[int, ...] | None = None  #: pin the loop thread here, helpers elsewhere (None: leave)
    mlockall: bool = True  #: lock current and future memory (no page faults in the loop)
    gc: typing.Literal["default", "freeze", "manual"] = "freeze"  #: see docs/daemon.md
    switch_interval: float | None = 5.0e-4  #: [s] GIL switch interval (None: keep 5 ms)
    timer_slack_ns: int | None = 1  #: [ns] timer slack of the loop thread (None: keep 50 us)
    cpu_dma_latency: bool = True  #: hold /dev/cpu_dma_latency at 0 (no deep C-states)

    def __post_init__(self) -> None:
        if self.priority is not None and not 1 <= self.priority <= 99:
            raise ConfigError(f"loop.rt.priority: must be within [1, 99], got {self.priority}")
        if self.cpus is not None and (not self.cpus or min(self.cpus) < 0):
            raise ConfigError(f"loop.rt.cpus: must be a non-empty list of CPU numbers >= 0, "
                              f"got {list(self.cpus)}")
        if self.switch_interval is not None and not 1e-6 <= self.switch_interval <= 0.1:
            raise ConfigError(f"loop.rt.switch_interval: must be within [1e-6, 0.1] s, "
                              f"got {self.switch_interval}")
        if self.timer_slack_ns is not None and self.timer_slack_ns < 1:
            raise ConfigError(f"loop.rt.timer_slack_ns: must be >= 1, got {self.timer_slack_ns}")


@dataclasses.dataclass(frozen=True, slots=True)
class LoopConfig:
    rate_hz: float = 1000.0  #: [Hz] control rate
    clock: typing.Literal["realtime", "lockstep"] = "realtime"
    duration: float | None = None  #: [s] run length; None runs until stopped
    status_every: float = 1.0  #: [s] status line period (0 = off)
    pacer: typing.Literal["periodic", "hardware"] = "periodic"  #: realtime pacing (docs/daemon.md)
    spin: float = 1.0e-4  #: [s] busy-wait this long before each deadline (periodic pacer)
    on_trip: typing.Literal["auto", "exit", "wait"] = "auto"  #: auto: wait if the socket is on
    rt: RtConfig = RtConfig()

    def __post_init__(self) -> None:
        if not 1.0 <= self.rate_hz <= 20000.0:
            raise ConfigError(f"loop.rate_hz: must be within [1, 20000] Hz, got {self.rate_hz}")
        if self.duration is not None and not 0 < self.duration <= 1.0e9:  # 1e9 s: 31 years
            raise ConfigError(f"loop.duration: must be within (0, 1e9] s, got {self.duration}")
        if self.status_every < 0:
            raise ConfigError(f"loop.status_every: must be >= 0 s, got {self.status_every}")
        if not 0.0 <= self.spin < 1.0 / self.rate_hz:
            raise ConfigError(f"loop.spin: must be within [0, period) s, got {self.spin}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


@dataclasses.dataclass(frozen=True, slots=True)
class LimitsConfig:
    omega_max: float = 300.0  #: [rad/s] speed command saturation
    slew_max: float = 2.0e4  #: [rad/s^2] speed command rate limit

    def __post_init__(self) -> None:
        for name in ("omega_max", "slew_max"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"limits.{name}: must be > 0, got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True, slots=True)
class SafetyConfig:
    x_min: float = 0.0  #: [m] lowest plausible/allowed position
    x_max: float = 0.100  #: [m] highest plausible/allowed position
    p_min: float = -1.0e5  #: [Pa] below this a pressure reading is implausible (open circuit)
    p_max: float = 3.0e7  #: [Pa] chamber pressure limit
    max_stale_cycles: int = 3  #: consecutive stale samples before a trip
    max_consecutive_overruns: int = 50  #: consecutive late ticks (each skipped periods) before a trip
    omega_max: float = 330.0  #: [rad/s] measured motor speed above this is overspeed
    max_saturated_cycles: int = 3000  #: consecutive cycles of a saturated controller (0 = off)
    max_stall: float = 0.5  #: [s] one gap between cycles longer than this trips (0 = off)
    #: [m] |reference - position| beyond this for ``following_time`` trips (0 = off);
    #: docs/daemon.md "Following error" has how the default follows from the plant's numbers
    max_following_error: float = 50.0e-6
    following_time: float = 0.05  #: [s] how long the error may stay beyond the bound

    def __post_init__(self) -> None:
        if self.max_following_error < 0:
            raise ConfigError(f"safety.max_following_error: must be >= 0 m, "
                              f"got {self.max_following_error}")
        if not 0 <= self.following_time <= 10.0:
            raise ConfigError(f"safety.following_time: must be within [0, 10] s, "
                              f"got {self.following_time}")
        if not self.x_min < self.x_max:
            raise ConfigError(f"safety.x_max: must be > x_min ({self.x_min}), got {self.x_max}")
        if not self.p_min < self.p_max:
            raise ConfigError(f"safety.p_max: must be > p_min ({self.p_min}), got {self.p_max}")
        if self.max_stale_cycles < 1:
            raise ConfigError(f"safety.max_stale_cycles: must be >= 1, got {self.max_stale_cycles}")
        if self.max_consecutive_overruns < 1:
            raise ConfigError(f"safety.max_consecutive_overruns: must be >= 1, "
                              f"got {self.max_consecutive_overruns}")
        if self.omega_max <= 0:
            raise ConfigError(f"safety.omega_max: must be > 0, got {self.omega_max}")
        if self.max_saturated_cycles < 0:
            raise ConfigError(f"safety.max_saturated_cycles: must be >= 0, "
                              f"got {self.max_saturated_cycles}")
        if self.max_stall < 0:
            raise ConfigError(f"safety.max_stall: must be >= 0 s, got {self.max_stall}")


@dataclasses.dataclass(frozen=True, slots=True)
class ControlConfig:
    """The operator control socket and what it accepts (docs/daemon.md, "Control protocol")."""

    enabled: bool | typing.Literal["auto"] = "auto"  #: auto: on with the realtime clock
    socket: str | None = None  #: socket path; None: $RUNTIME_DIRECTORY, $XDG_RUNTIME_DIR or /tmp
    autostart: bool = True  #: enable the drive after bring-up (False: wait for `agc-ctl start`)
    poll_every: float = 0.01  #: [s] how often the loop serves the socket
    move_margin: float = 1.0e-3  #: [m] moves must end this far inside [safety.x_min, x_max]
    v_max: float | None = None  #: [m/s] peak speed of a move; None: half the pump's at omega_max
    #: [m/s^2] peak acceleration of a reference or move; None: half the pump's at slew_max
    a_max: float | None = None
    min_duration: float = 0.01  #: [s] shortest move
    max_duration: float = 3600.0  #: [s] longest move
    #: [-] a run-time controller value may change by at most this factor in one request, up or
    #: down (a typo guard: an extra zero is 10x); None: no limit
    param_step_max: float | None = 4.0

    def __post_init__(self) -> None:
        if self.poll_every <= 0:
            raise ConfigError(f"control.poll_every: must be > 0 s, got {self.poll_every}")
        if self.move_margin < 0:
            raise ConfigError(f"control.move_margin: must be >= 0 m, got {self.move_margin}")
        if self.v_max is not None and self.v_max <= 0:
            raise ConfigError(f"control.v_max: must be > 0 m/s, got {self.v_max}")
        if self.a_max is not None and self.a_max <= 0:
            raise ConfigError(f"control.a_max: must be > 0 m/s^2, got {self.a_max}")
        if not 0 < self.min_duration <= self.max_duration:
            raise ConfigError(f"control.max_duration: must be >= min_duration "
                              f"({self.min_duration}) > 0, got {self.max_duration}")
        if self.param_step_max is not None and not self.param_step_max > 1.0:
            raise ConfigError(f"control.param_step_max: must be > 1 (or null: no limit), "
                              f"got {self.param_step_max}")


@dataclasses.dataclass(frozen=True, slots=True)
class ModelConfig:
    """The controllers' nominal model: the plant's numbers times these mismatch factors."""

    mismatch: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, slots=True)
class RunConfig:
    x0: float = 0.08206  #: [m] initial position (the paper's 82.06 mm)
    seed: int = 1  #: master seed (sensor noise)


@dataclasses.dataclass(frozen=True, slots=True)
class MetricsConfig:
    """Steady-state window and bands for the summary (docs/controllers.md sec. 5)."""

    window: tuple[float, float | None] = (2.0, None)  #: [s] steady-state window (None = end)
    settle_from: float = 0.0  #: [s] t_ref for settling times
    band: float = 2.0e-6  #: [m] settling band of the scenario
    motion: tuple[float, float] | None = None  #: [s] window of "tracking error during motion"
    step: float | None = None  #: [m] commanded step size (for overshoot), None for no step
    #: [s] disturbance edges (strip entry, exit): peak deviation after each, and the time until
    #: the error stays inside ``recovery_band`` (up to the next edge or the end)
    edges: tuple[float, ...] = ()
    recovery_band: float = 1.0e-6  #: [m]
    #: [-] error amplitude at these multiples of the measured roll speed (order tracking over
    #: the window; the frequencies move with the speed)
    orders: tuple[float, ...] = ()


@dataclasses.dataclass(frozen=True, slots=True)
class ScenarioConfig:
    name: str = "hold"
    description: str = ""

