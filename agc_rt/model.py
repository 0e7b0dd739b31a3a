"""Physical parameters of a pump-controlled AGC cylinder (docs/plant.md sec. 1 and
docs/controllers.md sec. 1).

One record serves twice: as the *truth* of the simulated mill (``sim_backend``) and as the
*nominal model* a controller believes (``agc_rt.control``), usually the truth with mismatch
factors applied (:meth:`CylinderParams.scaled`). Pure data: no numpy, no I/O.

Sign conventions: x is measured from stroke start, + extends the piston and closes the roll gap;
positive pump speed n pumps from line 2 into chamber 1 (cap side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Callable, Mapping

from agc_rt.errors import ConfigError
from agc_rt.mill_disturbance import ForceVariation, RollEccentricity, StripForce

#: rad/s of motor speed per rev/min
RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True, slots=True)
class Disturbance:
    """Rolling-force disturbance F_d(t) [N]: sum_i amplitude_i sin(omega_i t + phase_i), plus the
    strip's entry and exit, roll eccentricity and a random force variation
    (:mod:`agc_rt.mill_disturbance`; each off by default)."""

    amplitudes: tuple[float, ...] = ()  #: [N]
    omegas: tuple[float, ...] = ()  #: [rad/s]
    phases: tuple[float, ...] = ()  #: [rad]; missing entries are 0
    strip: StripForce = field(default_factory=StripForce)
    eccentricity: RollEccentricity = field(default_factory=RollEccentricity)
    variation: ForceVariation = field(default_factory=ForceVariation)

    def __post_init__(self) -> None:
        if len(self.amplitudes) != len(self.omegas):
            raise ConfigError("plant.disturbance: amplitudes and omegas must have the same length")
        if len(self.phases) > len(self.amplitudes):
            raise ConfigError("plant.disturbance: more phases than amplitudes")

    def __call__(self, t: float) -> float:
        f = 0.0
        for a, w, ph in self.sines():
            f += a * math.sin(w * t + ph)
        extra = self.extra()
        return f + extra(t) if extra is not None else f

    def sines(self) -> tuple[tuple[float, float, float], ...]:
        """(amplitude, omega, phase) of every fixed-frequency sinusoid (the force variation's too)."""
        own = tuple((a, w, self.phases[i] if i < len(self.phases) else 0.0)
                    for i, (a, w) in enumerate(zip(self.amplitudes, self.omegas)))
        return own + self.variation.sines

    def extra(self) -> Callable[[float], float] | None:
        """The strip and eccentricity force ``t -> F`` [N], or None when both are off."""
        strip, ecc = self.strip, self.eccentricity
        if strip.active and ecc.active:
            return lambda t: strip(t) + ecc(t)
        if strip.active:
            return strip
        return ecc if ecc.active else None

    def roll_speed(self, t: float) -> float:
        """[rad/s] the work-roll angular speed a mill measures; NaN when the rolls do not turn."""
        ecc = self.eccentricity
        return ecc.speed_at(t) if ecc.active else math.nan


@dataclass(frozen=True, slots=True)
class CylinderParams:
    """Every number of the plant model, SI units. Defaults: preset S, open gap (sec. 4)."""

    preset: str = "S"  #: "S" symmetric double-acting (the paper) or "R" single-rod, rod side at p_acc
    # geometry
    A1: float = 0.0616  #: [m^2] cap-side area (bore 0.28 m)
    A2: float = 0.0616  #: [m^2] rod-side area (= A1 in preset S; annulus 0.0424 in preset R)
    L: float = 0.10  #: [m] stroke
    V01: float = 1.0e-3  #: [m^3] dead volume, chamber 1
    V02: float = 1.0e-3  #: [m^3] dead volume, chamber 2
    # oil
    beta_e: float = 1.0e9  #: [Pa] effective bulk modulus
    # pump and motor
    Dp: float = 16e-6 / (2.0 * math.pi)  #: [m^3/rad] pump displacement (16 cc/rev)
    n_max: float = 314.0  #: [rad/s] motor speed limit (3000 rpm)
    tau_m: float = 2.5e-3  #: [s] speed-loop time constant
    a_max: float = 2.0e4  #: [rad/s^2] motor acceleration limit
    motor_order: int = 1  #: [-] speed loop: 1 = first-order lag tau_m, 2 = second-order (wn, zeta)
    motor_wn: float = 2.0 * math.pi * 60.0  #: [rad/s] natural frequency of the 2nd-order speed loop
    motor_zeta: float = 0.7  #: [-] damping ratio of the 2nd-order speed loop
    C_ip: float = 1.0e-12  #: [m^3/(s Pa)] pump cross-port leakage
    C_ic: float = 1.0e-13  #: [m^3/(s Pa)] cylinder internal leakage
    C_ec: float = 0.0  #: [m^3/(s Pa)] external leakage
    ripple: float = 0.0  #: [-] pump flow ripple eps_Q (0.01-0.02 for internal-gear pumps)
    ripple_teeth: int = 9  #: [-] ripple periods per shaft revolution
    # charge circuit and valves
    p_acc: float = 1.0e6  #: [Pa] charge accumulator pressure
    dp_crack: float = 0.05e6  #: [Pa] anti-cavitation check valve cracking pressure
    K_cv: float = 3.0e-9  #: [m^3/(s Pa)] check valve flow gain
    p_relief: float = 28e6  #: [Pa] relief valve setting
    K_rv: float = 3.0e-9  #: [m^3/(s Pa)] relief valve flow gain
    K_line: float = 1.0e-8  #: [m^3/(s Pa)] preset R: rod chamber to accumulator line
    p_floor: float = 0.0  #: [Pa] absolute pressure floor (cavitation clip)
    # mechanics and load
    m: float = 2000.0  #: [kg] moving mass
    Ks: float = 0.0  #: [N/m] mill stiffness seen by the piston (0 with the gap open)
    x_ref: float = 0.082  #: [m] position where the load equals F_L0
    F_L0: float = 20e3  #: [N] preload at x_ref (balance force open; rolling force loaded)
    disturbance: Disturbance = field(default_factory=Disturbance)
    # LuGre friction (Canudas de Wit 1995 form)
    Fc: float = 3.0e3  #: [N] Coulomb force
    Fs: float = 4.5e3  #: [N] static (break-away) force
    vs: float = 0.01  #: [m/s] Stribeck velocity
    stribeck_exp: float = 2.0  #: [-] Stribeck exponent
    sigma0: float = 3.0e8  #: [N/m] bristle stiffness
    sigma1: float = 3.0e4  #: [N s/m] bristle damping
    sigma2: float = 2.0e4  #: [N s/m] viscous friction

    def __post_init__(self) -> None:
        if self.preset not in ("S", "R"):
            raise ConfigError(f"plant.preset: must be 'S' or 'R', got {self.preset!r}")
        positive = ("A1", "A2", "L", "V01", "V02", "beta_e", "Dp", "n_max", "tau_m", "a_max", "m",
                    "motor_wn", "motor_zeta",
                    "Fc", "Fs", "vs", "stribeck_exp", "sigma0")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"plant.{name}: must be a finite number > 0, got {value!r}")
        nonneg = ("C_ip", "C_ic", "C_ec", "ripple", "p_acc", "dp_crack", "K_cv", "p_relief", "K_rv",
                  "K_line", "p_floor", "Ks", "sigma1", "sigma2")
        for name in nonneg:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"plant.{name}: must be a finite number >= 0, got {value!r}")
        if self.motor_order not in (1, 2) or isinstance(self.motor_order, bool):
            raise ConfigError(f"plant.motor_order: must be 1 or 2, got {self.motor_order!r}")
        if isinstance(self.ripple_teeth, bool) or not isinstance(self.ripple_teeth, int) \
                or self.ripple_teeth < 1:
            raise ConfigError(f"plant.ripple_teeth: must be an integer >= 1, got {self.ripple_teeth!r}")
        if self.Fs < self.Fc:
            raise ConfigError(f"plant.Fs: must be >= Fc ({self.Fc}), got {self.Fs}")
        if not 0.0 <= self.x_ref <= self.L:
            raise ConfigError(f"plant.x_ref: must lie in [0, L={self.L}], got {self.x_ref}")

    # ---- derived quantities -------------------------------------------------------------
    @property
    def C_t(self) -> float:
        """[m^3/(s Pa)] total cross-port leakage C_ip + C_ic."""
        return self.C_ip + self.C_ic

    @property
    def alpha0(self) -> float:
        """[m] Fc/sigma0."""
        return self.Fc / self.sigma0

    @property
    def alpha1(self) -> float:
        """[m] (Fs - Fc)/sigma0."""
        return (self.Fs - self.Fc) / self.sigma0

    @property
    def z_max(self) -> float:
        """[m] Fs/sigma0, the invariant bound of the bristle state."""
        return self.Fs / self.sigma0

    def volumes(self, x: float) -> tuple[float, float]:
        """[m^3] chamber volumes V1, V2 at position x."""
        return self.V01 + self.A1 * x, self.V02 + self.A2 * (self.L - x)

    def load_force(self, x: float, t: float = 0.0) -> float:
        """[N] F_L0 + Ks (x - x_ref) + F_d(t)."""
        return self.F_L0 + self.Ks * (x - self.x_ref) + self.disturbance(t)

    def hydraulic_stiffness(self, x: float) -> float:
        """[N/m] K_h = beta_e (A1^2/V1 + A2^2/V2) (preset R: chamber 1 only)."""
        v1, v2 = self.volumes(x)
        if self.preset == "R":
            return self.beta_e * self.A1**2 / v1
        return self.beta_e * (self.A1**2 / v1 + self.A2**2 / v2)

    def natural_frequency(self, x: float) -> float:
        """[rad/s] w_h = sqrt((K_h + Ks)/m)."""
        return math.sqrt((self.hydraulic_stiffness(x) + self.Ks) / self.m)

    def scaled(self, factors: Mapping[str, float]) -> "CylinderParams":
        """A copy with some numbers multiplied, e.g. ``{"beta_e": 0.8, "C_ip": 1.3}``.

        ``C_t`` scales both leakage coefficients. Used to build a controller's nominal model.
        """
        names = {f.name for f in fields(self)}
        changes: dict[str, float] = {}
        for key, factor in factors.items():
            if key == "C_t":
                changes["C_ip"] = self.C_ip * factor
                changes["C_ic"] = self.C_ic * factor
            elif key in names and isinstance(getattr(self, key), float):
                changes[key] = getattr(self, key) * factor
            else:
                raise ConfigError(f"model.mismatch.{key}: not a scalable plant parameter")
        return replace(self, **changes)


def preset(name: str) -> dict[str, object]:
    """The parameter values that a preset changes from the defaults."""
    if name == "S":
        return {"preset": "S"}
    if name == "R":
        return {"preset": "R", "A2": 0.0424}
    raise ConfigError(f"plant.preset: must be 'S' or 'R', got {name!r}")
