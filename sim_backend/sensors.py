"""Simulated transducers: seeded white noise, quantisation and range clipping on the plant state.

Position: x + N(0, position_noise^2), rounded to ``position_quantum``. Pressures: p + N(0,
pressure_noise^2), clipped to [pressure_min, pressure_max] and rounded to the 2^bits - 1 steps of
that range (a 16-bit transducer channel). Motor speed: n + N(0, omega_noise^2) (a >= 20-bit encoder
is not quantised here). Noise comes from ``numpy.random.Generator`` seeded by ``seed`` and is drawn
in blocks so one sample costs about a microsecond of plain-float work; the same seed gives the
same sequence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agc_rt.errors import ConfigError
from sim_backend.plant import PlantState

_floor = math.floor

#: standard-normal draws per refill (4 channels per sample)
BLOCK = 4096


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Transducer model (SI units)."""

    position_quantum: float = 1e-7  #: [m] position resolution (0 = not quantised)
    position_noise: float = 5e-8  #: [m] RMS white position noise
    pressure_noise: float = 1e4  #: [Pa] RMS white noise per pressure channel
    pressure_min: float = 0.0  #: [Pa] lower end of the transducer range
    pressure_max: float = 4e7  #: [Pa] upper end of the transducer range
    pressure_bits: int = 16  #: [-] resolution of the pressure channels over the range
    omega_noise: float = 0.0  #: [rad/s] RMS white motor-speed noise
    seed: int = 1  #: noise generator seed

    def __post_init__(self) -> None:
        for name in ("position_quantum", "position_noise", "pressure_noise", "omega_noise"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ConfigError(f"sensors.{name}: must be a finite number >= 0, got {value!r}")
        for name in ("pressure_min", "pressure_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"sensors.{name}: must be a finite number, got {value!r}")
        if self.pressure_max <= self.pressure_min:
            raise ConfigError(f"sensors.pressure_max: must exceed pressure_min ({self.pressure_min}),"
                              f" got {self.pressure_max}")
        bits = self.pressure_bits
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32:
            raise ConfigError(f"sensors.pressure_bits: must be an integer in 1..32, got {bits!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"sensors.seed: must be an integer >= 0, got {self.seed!r}")

    @property
    def pressure_quantum(self) -> float:
        """[Pa] one count of the pressure channels."""
        return (self.pressure_max - self.pressure_min) / (2 ** self.pressure_bits - 1)


class Sensors:
    """Samples the plant state as the transducers would report it."""

    def __init__(self, params: SensorParams | None = None) -> None:
        self.params = params if params is not None else SensorParams()
        self._rng = np.random.default_rng(self.params.seed)
        self._buf: list[float] = []
        self._i = 0
        p = self.params
        self._qx = p.position_quantum
        self._qp = p.pressure_quantum
        self._codes = 2 ** p.pressure_bits - 1

    def _refill(self) -> None:
        self._buf = self._rng.standard_normal(4 * BLOCK).tolist()
        self._i = 0

    def sample(self, state: PlantState) -> tuple[float, float, float, float]:
        """(x_m [m], p1_m [Pa], p2_m [Pa], omega_m [rad/s]) for the true ``state``."""
        i = self._i
        if i >= len(self._buf):
            self._refill()
            i = 0
        buf = self._buf
        self._i = i + 4
        p = self.params
        x = state.x + p.position_noise * buf[i]
        qx = self._qx
        if qx > 0.0:
            x = _floor(x / qx + 0.5) * qx
        qp = self._qp
        pmin = p.pressure_min
        top = self._codes
        c1 = _floor((state.p1 + p.pressure_noise * buf[i + 1] - pmin) / qp + 0.5)
        c2 = _floor((state.p2 + p.pressure_noise * buf[i + 2] - pmin) / qp + 0.5)
        c1 = 0 if c1 < 0 else (top if c1 > top else c1)
        c2 = 0 if c2 < 0 else (top if c2 > top else c2)
        omega = state.n + p.omega_noise * buf[i + 3]
        return x, pmin + c1 * qp, pmin + c2 * qp, omega
