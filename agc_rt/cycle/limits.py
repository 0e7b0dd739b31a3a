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
    if not math.isfinite(omega):
        return Command(0.0, enable=False), int(Clip.NONFINITE)
    flags = 0
    if omega > cfg.omega_max:
        omega, flags = cfg.omega_max, flags | Clip.SPEED
    elif omega < -cfg.omega_max:
        omega, flags = -cfg.omega_max, flags | Clip.SPEED
    step = cfg.slew_max * dt
    if omega > last_omega + step:
        omega, flags = last_omega + step, flags | Clip.SLEW
    elif omega < last_omega - step:
        omega, flags = last_omega - step, flags | Clip.SLEW
    return Command(omega, cmd.enable), int(flags)
