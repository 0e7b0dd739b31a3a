"""Command shaping outside the control law: speed saturation and slew-rate limit.

Pure: returns the shaped command and flags saying what was clipped, so the log shows it.
"""

from __future__ import annotations

import enum
import math

from agc_rt.config import LimitsConfig
from agc_rt.types import Command


class Clip(enum.IntFlag):
    NONE = 0
    SPEED = 1  #: |omega| was above omega_max
    SLEW = 2  #: the change per cycle was above slew_max * dt
    NONFINITE = 4  #: the command was NaN or infinite (replaced by 0; the supervisor trips)


def shape(cmd: Command, last_omega: float, dt: float, cfg: LimitsConfig) -> tuple[Command, int]:
    """Saturate and rate-limit ``cmd`` relative to the last applied speed ``last_omega``."""
    omega = cmd.omega
    if not _isfinite(omega):
        return Command(0.0, enable=False), _NONFINITE
    flags = 0
    w_max = cfg.omega_max
    if omega > w_max:
        omega, flags = w_max, _SPEED
    elif omega < -w_max:
        omega, flags = -w_max, _SPEED
    step = cfg.slew_max * dt
    if omega > last_omega + step:
        omega, flags = last_omega + step, flags | _SLEW
    elif omega < last_omega - step:
        omega, flags = last_omega - step, flags | _SLEW
    return Command(omega, cmd.enable), flags


# the flags as plain ints, read once: an IntFlag's | costs ~1.7 us, a member read ~0.2 us
_SPEED, _SLEW, _NONFINITE = int(Clip.SPEED), int(Clip.SLEW), int(Clip.NONFINITE)
_isfinite = math.isfinite
