"""LuGre friction (Canudas de Wit et al. 1995) as pure float functions.

Shared by the simulated plant (``sim_backend.plant``) and the controllers' observers, so both
sides use the same equations. SI units: v [m/s], z [m], forces [N].

Equations::

    G(v)   = Fc + (Fs - Fc) exp(-|v/vs|^lambda)        Stribeck curve [N]
    g(v)   = G(v)/sigma0                               normalised curve [m] (alpha0 + alpha1 exp(...))
    z'     = v - |v| z / g(v)                          bristle state [m/s]
    F      = sigma0 z + sigma1 z' + sigma2 v           friction force [N], opposing motion
    F_ss(v)= G(v) sgn(v) + sigma2 v                    steady sliding force [N]

``|z| <= Fs/sigma0`` is invariant. For constant v over a step T the bristle equation is linear,
z' = b - a z with a = |v|/g(v) >= 0 and b = v, and has the exact solution used by
:func:`relax_exact` and :func:`z_step_exact`::

    z(T) = z e^{-aT} + b (1 - e^{-aT})/a               (a T small: Taylor series, no 0/0)

Controllers need a smooth rate s(v) = |v|_eps / g(v) with |v|_eps = sqrt(v^2 + eps^2) - eps,
and its derivative s'(v), given here analytically (docs/plant.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams

_exp = math.exp
_sqrt = math.sqrt

#: default smoothing velocity of |v|_eps [m/s]
V_EPS = 1e-6


@dataclass(frozen=True, slots=True)
class LugreParams:
    """The seven LuGre numbers (SI)."""

    sigma0: float  #: [N/m] bristle stiffness
    sigma1: float  #: [N s/m] bristle damping
    sigma2: float  #: [N s/m] viscous friction
    Fc: float  #: [N] Coulomb force
    Fs: float  #: [N] static force (>= Fc)
    vs: float  #: [m/s] Stribeck velocity
    exponent: float = 2.0  #: [-] Stribeck exponent lambda

    def __post_init__(self) -> None:
        for name in ("sigma0", "Fc", "Fs", "vs", "exponent"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"lugre.{name}: must be a finite number > 0, got {value!r}")
        for name in ("sigma1", "sigma2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"lugre.{name}: must be a finite number >= 0, got {value!r}")
        if self.Fs < self.Fc:
            raise ConfigError(f"lugre.Fs: must be >= Fc ({self.Fc}), got {self.Fs}")

    @classmethod
    def from_cylinder(cls, p: CylinderParams) -> "LugreParams":
        return cls(sigma0=p.sigma0, sigma1=p.sigma1, sigma2=p.sigma2, Fc=p.Fc, Fs=p.Fs, vs=p.vs,
                   exponent=p.stribeck_exp)

    @property
    def z_max(self) -> float:
        """[m] Fs/sigma0, the invariant bound of |z|."""
        return self.Fs / self.sigma0


def stribeck(v: float, p: LugreParams) -> float:
    """[N] G(v) = Fc + (Fs - Fc) exp(-|v/vs|^lambda)."""
    r = abs(v / p.vs)
    e = r * r if p.exponent == 2.0 else r ** p.exponent
    return p.Fc + (p.Fs - p.Fc) * _exp(-e)


def g(v: float, p: LugreParams) -> float:
    """[m] g(v) = G(v)/sigma0, the steady-state bristle deflection."""
    return stribeck(v, p) / p.sigma0


def g_prime(v: float, p: LugreParams) -> float:
    """[s] dg/dv = -alpha1 lambda |v/vs|^(lambda-1) sgn(v)/vs exp(-|v/vs|^lambda)."""
    if v == 0.0:
        return 0.0
    r = abs(v / p.vs)
    lam = p.exponent
    e = r * r if lam == 2.0 else r ** lam
    slope = lam * (r if lam == 2.0 else r ** (lam - 1.0)) / p.vs
    alpha1 = (p.Fs - p.Fc) / p.sigma0
    return -alpha1 * slope * _exp(-e) * (1.0 if v > 0.0 else -1.0)


def z_dot(v: float, z: float, p: LugreParams) -> float:
    """[m/s] z' = v - |v| z / g(v)."""
    return v - abs(v) * z / g(v, p)


def friction_force(v: float, z: float, p: LugreParams) -> float:
    """[N] F = sigma0 z + sigma1 z' + sigma2 v (positive opposes positive motion)."""
    return p.sigma0 * z + p.sigma1 * z_dot(v, z, p) + p.sigma2 * v


def steady_state_force(v: float, p: LugreParams) -> float:
    """[N] F_ss(v) = G(v) sgn(v) + sigma2 v (z at its steady value g(v) sgn(v))."""
    if v == 0.0:
        return 0.0
    return math.copysign(stribeck(v, p), v) + p.sigma2 * v


def z_steady(v: float, p: LugreParams) -> float:
    """[m] steady bristle deflection g(v) sgn(v) (0 at v = 0)."""
    return 0.0 if v == 0.0 else math.copysign(g(v, p), v)


def abs_smooth(v: float, eps: float = V_EPS) -> float:
    """[m/s] |v|_eps = sqrt(v^2 + eps^2) - eps: smooth, >= 0, exact 0 at v = 0."""
    return _sqrt(v * v + eps * eps) - eps


def abs_smooth_prime(v: float, eps: float = V_EPS) -> float:
    """[-] d|v|_eps/dv = v / sqrt(v^2 + eps^2)."""
    return v / _sqrt(v * v + eps * eps)


def s_rate(v: float, p: LugreParams, eps: float = V_EPS) -> float:
    """[1/s] s(v) = |v|_eps / g(v), the bristle relaxation rate (smooth)."""
    return abs_smooth(v, eps) / g(v, p)


def s_rate_prime(v: float, p: LugreParams, eps: float = V_EPS) -> float:
    """[1/m] ds/dv = (v/sqrt(v^2+eps^2))/g - |v|_eps g'/g^2."""
    gv = g(v, p)
    return abs_smooth_prime(v, eps) / gv - abs_smooth(v, eps) * g_prime(v, p) / (gv * gv)


def relax_exact(z: float, b: float, a: float, dt: float) -> float:
    """Exact solution after ``dt`` of z' = b - a z with constant a >= 0, b.

    z+ = z e^{-a dt} + b (1 - e^{-a dt})/a; for a dt < 1e-6 a Taylor series is used (relative
    error < 1e-12), so a = 0 gives z + b dt. Observers pass b = v_hat + correction, a = s(v_hat).
    """
    x = a * dt
    if x < 1e-6:
        return z + (b - a * z) * dt * (1.0 - 0.5 * x)
    e = _exp(-x)
    return z * e + b * (1.0 - e) / a


def z_step_exact(z: float, v: float, dt: float, p: LugreParams) -> float:
    """Exact LuGre bristle update for velocity v held constant over dt (a = |v|/g(v), b = v)."""
    return relax_exact(z, v, abs(v) / g(v, p), dt)


def relax_integral_exact(z: float, b: float, a: float, dt: float) -> float:
    """The integral of z over the step of :func:`relax_exact` (for mean friction forces)."""
    x = a * dt
    if x < 1e-6:
        return dt * (z + 0.5 * (b - a * z) * dt)
    e = _exp(-x)
    zss = b / a
    return zss * dt + (z - zss) * (1.0 - e) / a
