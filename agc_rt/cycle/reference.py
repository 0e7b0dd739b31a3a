"""Reference generators: callables ``t -> Reference(x, v, a, j)`` with analytic derivatives.

The ARC needs x_d in C^3, so every generator returns position, velocity, acceleration and jerk
computed in closed form (no numerical differentiation). Each generator is a frozen dataclass whose
fields are its configuration, so ``Cls(**mapping)`` builds it from the ``reference:`` config section.
SI units: t [s], x [m], v [m/s], a [m/s^2], j [m/s^3].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from agc_rt.errors import ConfigError
from agc_rt.types import Reference

_sin = math.sin
_cos = math.cos
_exp = math.exp


def _check_finite(obj: object, positive: tuple[str, ...] = ()) -> None:
    """Every field must be a finite real number; those in ``positive`` also > 0."""
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"reference.{f.name}: must be a finite number, got {value!r}")
        if f.name in positive and value <= 0:
            raise ConfigError(f"reference.{f.name}: must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class Hold:
    """Hold a constant position x0."""

    x0: float  #: [m]

    def __post_init__(self) -> None:
        _check_finite(self)

    def __call__(self, t: float) -> Reference:
        return Reference(self.x0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class SCurve:
    """Septic smoothstep from x0 to x0 + dx over [t0, t0 + T_r]; v, a, j are 0 at both ends.

    p(r) = 35 r^4 - 84 r^5 + 70 r^6 - 20 r^7 with r = (t - t0)/T_r; peak velocity 2.1875 dx/T_r
    at r = 1/2.
    """

    x0: float  #: [m] start position
    dx: float  #: [m] step size (signed)
    t0: float = 1.0  #: [s] start of the move
    T_r: float = 1.0  #: [s] duration of the move

    def __post_init__(self) -> None:
        _check_finite(self, positive=("T_r",))

    def __call__(self, t: float) -> Reference:
        r = (t - self.t0) / self.T_r
        if r <= 0.0:
            return Reference(self.x0, 0.0, 0.0, 0.0)
        if r >= 1.0:
            return Reference(self.x0 + self.dx, 0.0, 0.0, 0.0)
        T = self.T_r
        dx = self.dx
        r2 = r * r
        r3 = r2 * r
        r4 = r3 * r
        # Horner-like forms of p, p', p'', p''' (p' = 140 r^3 (1 - r)^3 etc.)
        p = r4 * (35.0 + r * (-84.0 + r * (70.0 - 20.0 * r)))
        dp = r3 * (140.0 + r * (-420.0 + r * (420.0 - 140.0 * r)))
        ddp = r2 * (420.0 + r * (-1680.0 + r * (2100.0 - 840.0 * r)))
        dddp = r * (840.0 + r * (-5040.0 + r * (8400.0 - 4200.0 * r)))
        return Reference(self.x0 + dx * p, dx * dp / T, dx * ddp / (T * T), dx * dddp / (T * T * T))


@dataclass(frozen=True, slots=True)
class PaperSine:
    """The paper's tracking test: x_d = x0 + a sin(w t) (1 - exp(-c t^3)) (x0 for t <= 0).

    With q = exp(-c t^3) and E = 1 - q (re-derived; matches the reference notes)::

        E'   = 3c t^2 q
        E''  = (6c t - 9c^2 t^4) q
        E''' = (6c - 36 c^2 t^3 - 3c t^2 (6c t - 9c^2 t^4)) q
        x'   = a (w cos E + sin E')
        x''  = a (-w^2 sin E + 2w cos E' + sin E'')
        x''' = a (-w^3 cos E - 3w^2 sin E' + 3w cos E'' + sin E''')

    (sin, cos of w t). The envelope reaches 63 % at t = c^(-1/3) = 4.6 s for c = 0.01.
    """

    x0: float  #: [m] centre position
    amplitude: float = 0.002  #: [m]
    omega: float = 2.0  #: [rad/s]
    ramp: float = 0.01  #: [1/s^3] envelope rate c

    def __post_init__(self) -> None:
        _check_finite(self, positive=("ramp",))

    def __call__(self, t: float) -> Reference:
        if t <= 0.0:
            return Reference(self.x0, 0.0, 0.0, 0.0)
        a = self.amplitude
        w = self.omega
        c = self.ramp
        t2 = t * t
        q = _exp(-c * t2 * t)
        e0 = 1.0 - q
        e1 = 3.0 * c * t2 * q
        inner = 6.0 * c * t - 9.0 * c * c * t2 * t2
        e2 = inner * q
        e3 = (6.0 * c - 36.0 * c * c * t2 * t - 3.0 * c * t2 * inner) * q
        s = _sin(w * t)
        co = _cos(w * t)
        w2 = w * w
        return Reference(
            self.x0 + a * s * e0,
            a * (w * co * e0 + s * e1),
            a * (-w2 * s * e0 + 2.0 * w * co * e1 + s * e2),
            a * (-w2 * w * co * e0 - 3.0 * w2 * s * e1 + 3.0 * w * co * e2 + s * e3),
        )
