"""A reference that can change at run time: the configured program until the operator commands
a move or a hold, then the operator's segments.

A move is an S-curve (``agc_rt.cycle.reference.SCurve``: position in C^3, velocity, acceleration and
jerk zero at both ends) from the current set-point to the target, starting at the loop time of the
request. Validation (state, range, speed) is the loop's; this class only does the arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

from agc_rt.cycle.reference import Hold, SCurve
from agc_rt.interfaces import ReferenceSource
from agc_rt.types import Reference

#: peak |velocity| of the septic S-curve is this times |dx| / T
SCURVE_PEAK_SPEED = 2.1875
#: peak |acceleration| is this times |dx| / T^2: max of p''(r) = 420 r^2 (1 - r)^2 (1 - 2r),
#: at r = (1 - 1/sqrt(5)) / 2
SCURVE_PEAK_ACCELERATION = 7.513188404399293


@dataclass(frozen=True, slots=True)
class Move:
    x_from: float  #: [m]
    x_to: float  #: [m]
    t0: float  #: [s] loop time of the start
    duration: float  #: [s]

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    @property
    def peak_speed(self) -> float:
        """[m/s]"""
        return SCURVE_PEAK_SPEED * abs(self.x_to - self.x_from) / self.duration


class SetpointReference:
    """``t -> Reference``: ``base`` until the first operator segment, then that segment."""

    def __init__(self, base: ReferenceSource) -> None:
        self.base = base
        self.segment: ReferenceSource | None = None
        self.move: Move | None = None  #: the last operator move (also once it has ended)

    def __call__(self, t: float) -> Reference:
        return (self.segment or self.base)(t)

    def moving(self, t: float) -> bool:
        """The set-point is changing at ``t`` (an operator move or the configured program)."""
        ref = self(t)
        return ref.v != 0.0 or ref.a != 0.0 or (self.move is not None and t < self.move.t_end)

    def plan(self, x: float, duration: float, t: float) -> Move:
        """The move from the current set-point to ``x`` [m] over ``duration`` [s] from ``t``."""
        return Move(self(t).x, x, t, duration)

    def start(self, move: Move) -> None:
        self.segment = SCurve(move.x_from, move.x_to - move.x_from, move.t0, move.duration)
        self.move = move

    def hold(self, x: float) -> None:
        """Hold ``x`` [m] from now on (ends any move; the set-point velocity steps to zero)."""
        self.segment = Hold(x)
        if self.move is not None:
            self.move = None
