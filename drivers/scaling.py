"""Raw CAN integers <-> SI units: the driver's transmission (like ros2_control's).

``si = factor * raw + offset``. Conversions to raw round to the nearest count and saturate at the
integer type's range, reporting it, so a wild command can never wrap around to the other sign.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Scale:
    """One signal's scaling. ``factor``: SI units per count (e.g. 1e-9 m for a nm encoder)."""

    factor: float
    offset: float = 0.0  #: [SI] value at raw 0
    raw_min: int = -(1 << 31)  #: integer range of the CAN field (saturation limits)
    raw_max: int = (1 << 31) - 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor != 0.0):
            raise ConfigError(f"scaling.factor: must be a finite non-zero number, got {self.factor}")
        if not math.isfinite(self.offset):
            raise ConfigError(f"scaling.offset: must be finite, got {self.offset}")
        if self.raw_min >= self.raw_max:
            raise ConfigError(f"scaling: raw_min {self.raw_min} must be below raw_max {self.raw_max}")

    def to_si(self, raw: int | float) -> float:
        return self.factor * raw + self.offset

    def to_raw(self, si: float) -> tuple[int, bool]:
        """(raw, saturated). NaN maps to raw 0 and counts as saturated."""
        x = (si - self.offset) / self.factor
        if x != x:
            return 0, True
        if x >= self.raw_max:
            return self.raw_max, x > self.raw_max
        if x <= self.raw_min:
            return self.raw_min, x < self.raw_min
        return math.floor(x + 0.5), False

    @property
    def resolution(self) -> float:
        """[SI] one count."""
        return abs(self.factor)


#: rad/s per rpm
RPM = 2.0 * math.pi / 60.0
