"""The rolling-force disturbances of a running mill, as functions of time (SI units).

Three parts add to the plant's load (``CylinderParams.load_force``), each off by default:

* :class:`StripForce`: the strip entering the bite and leaving it. The force rises from the
  threading force (the plant's ``F_L0``) by ``force`` over ``rise`` seconds with a half-cosine
  (continuous rate, a finite jerk), holds, and falls over ``fall`` at exit::

      F_s(t) = force (r((t - t_entry)/rise) - r((t - t_exit)/fall)),  r(u) = (1 - cos(pi clip(u, 0, 1)))/2

* :class:`RollEccentricity`: roll eccentricity seen as force at the roll rotation frequencies and
  their harmonics. The work roll turns at ``speed`` [rad/s], ramped linearly to ``speed_end``
  over ``ramp`` (so the frequencies move); each component turns at ``ratio`` times the work roll
  (a backup roll of diameter D_b at D_w/D_b, its k-th harmonic at k D_w/D_b)::

      F_e(t) = sum_i a_i sin(ratio_i phi(t) + phase_i),   phi(t) = int_0^t speed(s) ds (closed form)

  The work-roll speed is what a mill measures (drive encoder); the simulated mill reports it as
  ``Measurement.roll_speed``.
* :class:`ForceVariation`: band-limited random rolling-force variation (coating weight, tension):
  a random-phase multisine of ``components`` sinusoids, log-spaced over ``band`` with the
  frequencies jittered, amplitudes equal and scaled to ``rms``; seeded, so a run is reproducible,
  and smooth, so the plant's integrator sees no steps.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from agc_rt.errors import ConfigError

_sin = math.sin
_cos = math.cos


def _finite(name: str, value: float, lo: float = -math.inf) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= lo):
        raise ConfigError(f"plant.disturbance.{name}: must be a finite number >= {lo}, got {value!r}")


@dataclass(frozen=True, slots=True)
class StripForce:
    """The strip's rolling force above the threading force (half-cosine rise and fall)."""

    force: float = 0.0  #: [N] rolling force the strip adds while in the bite
    t_entry: float = 1.0e9  #: [s] the head end reaches the bite (default: never)
    t_exit: float = 2.0e9  #: [s] the tail end leaves it
    rise: float = 0.03  #: [s] 0 -> force at entry
    fall: float = 0.03  #: [s] force -> 0 at exit

    def __post_init__(self) -> None:
        for name in ("force", "t_entry", "t_exit"):
            _finite(f"strip.{name}", getattr(self, name))
        for name in ("rise", "fall"):
            _finite(f"strip.{name}", getattr(self, name), 1e-6)
        if self.t_exit < self.t_entry + self.rise:
            raise ConfigError(f"plant.disturbance.strip.t_exit: must be >= t_entry + rise = "
                              f"{self.t_entry + self.rise}, got {self.t_exit}")

    @property
    def active(self) -> bool:
        return self.force != 0.0

    def __call__(self, t: float) -> float:
        if t <= self.t_entry:
            return 0.0
        u = (t - self.t_entry) / self.rise
        up = 1.0 if u >= 1.0 else 0.5 * (1.0 - _cos(math.pi * u))
        if t <= self.t_exit:
            return self.force * up
        u = (t - self.t_exit) / self.fall
        down = 1.0 if u >= 1.0 else 0.5 * (1.0 - _cos(math.pi * u))
        return self.force * (up - down)

    def max_rate(self) -> float:
        """[N/s] the steepest force rate, pi/2 force/rise (half-cosine)."""
        return 0.5 * math.pi * abs(self.force) / min(self.rise, self.fall)


@dataclass(frozen=True, slots=True)
class EccentricityComponent:
    """One sinusoid locked to the work-roll angle."""

    ratio: float  #: [-] turns per work-roll turn (roll diameter ratio x harmonic order)
    amplitude: float  #: [N]
    phase: float = 0.0  #: [rad]

    def __post_init__(self) -> None:
        _finite("eccentricity.components.ratio", self.ratio, 1e-6)
        _finite("eccentricity.components.amplitude", self.amplitude)
        _finite("eccentricity.components.phase", self.phase)


@dataclass(frozen=True, slots=True)
class RollEccentricity:
    """Force components at the roll rotation frequencies; the work-roll speed may ramp."""

    speed: float = 0.0  #: [rad/s] work-roll angular speed up to ``ramp[0]`` (0: not rolling)
    speed_end: float | None = None  #: [rad/s] after ``ramp[1]``; None: constant ``speed``
    ramp: tuple[float, float] = (0.0, 0.0)  #: [s] start and end of the linear speed ramp
    components: tuple[EccentricityComponent, ...] = ()

    def __post_init__(self) -> None:
        _finite("eccentricity.speed", self.speed, 0.0)
        if self.speed_end is not None:
            _finite("eccentricity.speed_end", self.speed_end, 0.0)
        t0, t1 = self.ramp
        _finite("eccentricity.ramp[0]", t0, 0.0)
        _finite("eccentricity.ramp[1]", t1, t0)

    @property
    def active(self) -> bool:
        return self.speed > 0.0 or (self.speed_end or 0.0) > 0.0

    def speed_at(self, t: float) -> float:
        """[rad/s] the work-roll angular speed."""
        w0 = self.speed
        w1 = w0 if self.speed_end is None else self.speed_end
        t0, t1 = self.ramp
        if t <= t0 or w1 == w0:
            return w0
        if t >= t1:
            return w1
        return w0 + (w1 - w0) * (t - t0) / (t1 - t0)

    def angle_at(self, t: float) -> float:
        """[rad] the work-roll angle, the integral of :meth:`speed_at` from 0 (exact)."""
        w0 = self.speed
        w1 = w0 if self.speed_end is None else self.speed_end
        t0, t1 = self.ramp
        if t <= t0 or w1 == w0:
            return w0 * t
        if t >= t1:
            return w0 * t0 + 0.5 * (w0 + w1) * (t1 - t0) + w1 * (t - t1)
        w = w0 + (w1 - w0) * (t - t0) / (t1 - t0)
        return w0 * t0 + 0.5 * (w0 + w) * (t - t0)

    def __call__(self, t: float) -> float:
        phi = self.angle_at(t)
        f = 0.0
        for c in self.components:
            f += c.amplitude * _sin(c.ratio * phi + c.phase)
        return f


@dataclass(frozen=True, slots=True)
class ForceVariation:
    """Band-limited random force: a seeded random-phase multisine."""

    rms: float = 0.0  #: [N] rms of the variation (0: off)
    band: tuple[float, float] = (1.0, 20.0)  #: [rad/s] lowest and highest frequency
    components: int = 16  #: sinusoids, log-spaced over the band
    seed: int = 1  #: the draw of frequencies and phases
    #: (amplitude [N], omega [rad/s], phase [rad]) per sinusoid, drawn from the numbers above
    sines: tuple[tuple[float, float, float], ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        _finite("variation.rms", self.rms, 0.0)
        lo, hi = self.band
        _finite("variation.band[0]", lo, 1e-6)
        _finite("variation.band[1]", hi, lo)
        if isinstance(self.components, bool) or not isinstance(self.components, int) \
                or not 1 <= self.components <= 200:
            raise ConfigError(f"plant.disturbance.variation.components: must be an integer in "
                              f"[1, 200], got {self.components!r}")
        if self.rms == 0.0:
            return
        rng = random.Random(self.seed)
        n = self.components
        amp = self.rms * math.sqrt(2.0 / n)  # n equal sinusoids of rms amp/sqrt(2)
        out = []
        for k in range(n):
            # log-spaced cells over the band, one frequency drawn uniformly inside each cell
            u = (k + rng.random()) / n
            out.append((amp, lo * (hi / lo) ** u, rng.uniform(0.0, 2.0 * math.pi)))
        object.__setattr__(self, "sines", tuple(out))
