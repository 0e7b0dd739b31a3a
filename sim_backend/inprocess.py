"""``SimHardware``: the plant and its sensors behind the Hardware protocol, with no CAN.

Timing matches a SYNC-driven CANopen drive exactly (and the CAN ``SimulatedMill``): at cycle
k's ``read`` the plant first advances from t_{k-1} to t_k with the command that was active over
that interval, then the command written in cycle k-1 becomes active, then the sensors sample.
Sample-to-actuation delay is therefore one period, with the command held (ZOH).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from agc_rt.errors import HardwareError
from agc_rt.interfaces import FrameTap
from agc_rt.model import CylinderParams
from agc_rt.types import Command, DriveState, Measurement, Tick
from sim_backend.plant import PumpCylinderPlant
from sim_backend.sensors import SensorParams, Sensors


@dataclass(frozen=True, slots=True)
class SensorFault:
    """Replace one measured signal by ``value`` from ``start`` to ``end`` [s] (fault injection)."""

    signal: Literal["x", "p_a", "p_b", "omega", "roll_speed"] = "x"
    value: float | str = "nan"  #: a number, or "nan" / "inf" / "-inf"
    start: float = 0.0  #: [s]
    end: float | None = None  #: [s]; None = to the end of the run

    def __post_init__(self) -> None:
        try:
            float(self.value)
        except ValueError:
            from agc_rt.errors import ConfigError

            raise ConfigError(f"hardware.sensor_fault.value: not a number: {self.value!r}") from None

    def active(self, t: float) -> bool:
        return t >= self.start and (self.end is None or t < self.end)


@dataclass(frozen=True, slots=True)
class SimOptions:
    substeps: int | None = None  #: plant sub-steps per control period (None: the plant's default)
    sensor_faults: tuple[SensorFault, ...] = field(default_factory=tuple)
    #: [-] the measured roll speed is the true one times this (a wrong roll diameter, say)
    roll_speed_gain: float = 1.0


class SimHardware:
    """In-process simulated mill. ``x0`` is the initial (equilibrium) position [m]."""

    def __init__(self, plant: PumpCylinderPlant, sensors: Sensors, dt: float, x0: float,
                 sensor_faults: tuple[SensorFault, ...] = (), roll_speed_gain: float = 1.0) -> None:
        self.plant, self.sensors, self.dt, self.x0 = plant, sensors, dt, x0
        self.sensor_faults = sensor_faults
        self.roll_speed_gain = roll_speed_gain
        self._roll_speed = plant.params.disturbance.roll_speed
        self.active_cmd = 0.0  #: [rad/s] the speed command the drive applies now
        self.pending_cmd = 0.0  #: [rad/s] written this cycle, applied at the next sample instant
        self.drive = DriveState.SWITCH_ON_DISABLED
        self.configured = False
        self.last_seq = -1

    def configure(self) -> None:
        state = self.plant.reset(self.x0)
        self.active_cmd = self.pending_cmd = state.n  # the drive starts at the holding speed
        self.configured = True
        self.last_seq = -1

    def activate(self) -> None:
        if not self.configured:
            raise HardwareError("sim: activate() before configure()")
        self.drive = DriveState.OPERATION_ENABLED

    def read(self, tick: Tick) -> Measurement:
        if self.last_seq >= 0:
            for _ in range(max(1, tick.seq - self.last_seq)):  # skipped cycles still pass in time
                self.plant.step(self.active_cmd, self.dt)
            self.active_cmd = self.pending_cmd
        self.last_seq = tick.seq
        state = self.plant.state
        x_m, p1_m, p2_m, omega_m = self.sensors.sample(state)
        # the sample instant is the tick (the SYNC); the plant clock only accumulates dt
        meas = Measurement(tick.t, x_m, p1_m, p2_m, omega_m, self.drive, x_true=state.x,
                           roll_speed=self.roll_speed_gain * self._roll_speed(self.plant.t))
        for fault in self.sensor_faults:
            if fault.active(meas.t):
                meas = _replace(meas, fault.signal, float(fault.value))
        return meas

    def write(self, cmd: Command, tick: Tick) -> None:
        if self.drive is not DriveState.OPERATION_ENABLED:
            self.pending_cmd = 0.0
            return
        if not cmd.enable:
            self.pending_cmd = 0.0
            self.drive = DriveState.SWITCH_ON_DISABLED  # quick stop, then disabled
            return
        self.pending_cmd = cmd.omega

    def deactivate(self) -> None:
        self.pending_cmd = 0.0
        self.drive = DriveState.SWITCH_ON_DISABLED

    def close(self) -> None:
        self.configured = False


def _replace(meas: Measurement, signal: str, value: float) -> Measurement:
    from dataclasses import replace

    return replace(meas, **{signal: value})


def build_hardware(cfg: Any, frame_tap: FrameTap | None = None) -> SimHardware:
    """Registry factory: the in-process mill from an :class:`agc_rt.config.AppConfig`.

    ``frame_tap`` is part of the factory contract; this hardware has no CAN, so it sees no frames.
    """
    from agc_rt.config import build

    sensor_params = build(SensorParams, {"seed": cfg.run.seed, **cfg.sensors}, "sensors")
    options = build(SimOptions, cfg.options("hardware"), "hardware")
    plant = PumpCylinderPlant(cfg.plant, substeps=options.substeps)
    return SimHardware(plant, Sensors(sensor_params), cfg.loop.dt, cfg.run.x0,
                       options.sensor_faults, options.roll_speed_gain)


__all__ = ["SimHardware", "build_hardware", "CylinderParams"]
