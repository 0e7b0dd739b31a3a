"""Projection-type parameter adaptation (Yao & Tomizuka 1997; docs/controllers.md sec. 2).

Continuous law, elementwise on a box ``lo <= theta <= hi``::

    theta_hat' = Proj(rate),  Proj_j(r) = 0  if (theta_j >= hi_j and r > 0) or (theta_j <= lo_j and r < 0)
                                        = r  otherwise

Discrete law at period T (explicit Euler, then a clip so the estimate never leaves the box, whatever
the rate or the step)::

    theta_hat(k+1) = clip(theta_hat(k) + T Proj(rate), lo, hi)

The projection keeps ``theta~^T (Gamma^-1 Proj(Gamma tau) - tau) <= 0``, which is what the Lyapunov
argument needs, and it is what guarantees robustness: a parameter can never be driven outside
bounds that the designer knows to be honest. Pure float functions, no numpy (per-cycle budget).
"""

from __future__ import annotations

import math


def project(value: float, rate: float, lo: float, hi: float) -> float:
    """The discontinuous projection of one rate: zero when it points out of ``[lo, hi]``."""
    if value >= hi and rate > 0.0:
        return 0.0
    if value <= lo and rate < 0.0:
        return 0.0
    return rate


def clip(value: float, lo: float, hi: float) -> float:
    """``value`` limited to ``[lo, hi]``; NaN maps to the midpoint so state never turns non-finite."""
    if value != value:  # NaN
        return 0.5 * (lo + hi)
    return lo if value < lo else hi if value > hi else value


def projected_step(value: float, rate: float, dt: float, lo: float, hi: float) -> tuple[float, float]:
    """One Euler step of the projected law.

    :returns: ``(new_value, effective_rate)``; the effective rate ``(new - old)/dt`` is what the
        controller feeds forward (it is zero when the bound stops the estimate).
    """
    if not math.isfinite(rate):
        return value, 0.0
    new = clip(value + dt * project(value, rate, lo, hi), lo, hi)
    return new, (new - value) / dt if dt > 0.0 else 0.0
