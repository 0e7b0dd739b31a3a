"""What a reference may ask of the cylinder: the stroke window, the speed and the acceleration
the hydraulics can deliver. A reference beyond them is refused before it starts (the configured
scenario at start-up and by ``agc-run --check``, an operator move when it is requested), so the
controller is never asked to drive into the end of the stroke.

Defaults come from the plant's numbers (docs/daemon.md, "Reference limits"): the window is
``[safety.x_min, safety.x_max]`` shrunk by ``control.move_margin``; the speed and acceleration
are half of what the pump gives at the speed-command limits (``Dp * omega_max / A1`` and
``Dp * slew_max / A1``), leaving the other half to the controller for disturbances and errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from agc_rt.interfaces import ReferenceSource

#: the horizon checked for a reference of a run without a duration [s] (the shipped programs
#: reach their steady shape within seconds; a sine's envelope within 15 s)
OPEN_HORIZON = 120.0
_MAX_SAMPLES = 200_000


def default_v_max(cfg: Any) -> float:
    """[m/s] half the cylinder speed the pump gives at ``limits.omega_max`` (nominal model)."""
    m = cfg.nominal_model
    return 0.5 * m.Dp * cfg.limits.omega_max / m.A1


def default_a_max(cfg: Any) -> float:
    """[m/s^2] half the cylinder acceleration the pump gives at ``limits.slew_max``."""
    m = cfg.nominal_model
    return 0.5 * m.Dp * cfg.limits.slew_max / m.A1


@dataclass(frozen=True, slots=True)
class ReferenceLimits:
    x_lo: float  #: [m]
    x_hi: float  #: [m]
    v_max: float  #: [m/s]
    a_max: float  #: [m/s^2]

    @classmethod
    def of(cls, cfg: Any) -> ReferenceLimits:
        """The limits of the run ``cfg`` (an AppConfig)."""
        c, s = cfg.control, cfg.safety
        return cls(s.x_min + c.move_margin, s.x_max - c.move_margin,
                   c.v_max or default_v_max(cfg), c.a_max or default_a_max(cfg))

    def violation(self, ref: ReferenceSource, t0: float, t1: float, dt: float) -> str | None:
        """Sample ``ref`` over ``[t0, t1]`` (at ``dt``, coarser for a long span) and say how it
        leaves the limits, or None. NaN counts as outside."""
        span = max(t1 - t0, 0.0)
        step = max(dt, span / _MAX_SAMPLES)
        n = int(span / step) + 1
        v_peak = a_peak = 0.0
        t_v = t_a = t0
        for i in range(n + 1):
            t = t0 + min(i * step, span)
            r = ref(t)
            if not self.x_lo <= r.x <= self.x_hi:
                return (f"position {r.x * 1e3:.4f} mm at t={t:.3f} s outside the window "
                        f"[{self.x_lo * 1e3:.3f}, {self.x_hi * 1e3:.3f}] mm")
            if not (math.isfinite(r.v) and math.isfinite(r.a)):
                return f"non-finite speed or acceleration at t={t:.3f} s"
            if abs(r.v) > v_peak:
                v_peak, t_v = abs(r.v), t
            if abs(r.a) > a_peak:
                a_peak, t_a = abs(r.a), t
        if v_peak > self.v_max:
            return (f"speed {v_peak * 1e3:.4g} mm/s at t={t_v:.3f} s above the "
                    f"{self.v_max * 1e3:.4g} mm/s the hydraulics deliver")
        if a_peak > self.a_max:
            return (f"acceleration {a_peak:.4g} m/s^2 at t={t_a:.3f} s above the "
                    f"{self.a_max:.4g} m/s^2 the hydraulics deliver")
        return None
