"""Velocity from position: a discrete 3rd-order extended-state observer (docs/controllers.md sec. 2.5).

Model: the position is a triple integrator of the jerk, with an optional known acceleration input
``a_in`` (zero for the kinematic ESO)::

    x' = v,   v' = a + a_in,   a' = (unknown, slowly varying)

The observer is a predictor-corrector ("current estimator") at period T::

    predict   x- = x + T v + T^2/2 (a + a_in),   v- = v + T (a + a_in),   a- = a
    correct   r = y - x-;   x = x- + l1 r,   v = v- + l2 r,   a = a- + l3 r

so the estimate at sample k already uses the measurement of sample k. The gains put all three
poles of the estimation-error dynamics ``(I - L C) Phi`` at ``exp(-omega_o T)``, the discrete image
of the continuous ESO with bandwidth ``omega_o`` (characteristic polynomial ``(s + omega_o)^3``).
They are found once, at construction, by solving the three affine equations "characteristic
polynomial = (z - p)^3" for ``l1, l2, l3`` (pure Python, no numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.errors import ConfigError


@dataclass(frozen=True, slots=True)
class EsoGains:
    """Corrector gains of :func:`eso_step` for one sampling period."""

    l1: float  #: [-] position correction per metre of residual
    l2: float  #: [1/s] velocity correction per metre of residual
    l3: float  #: [1/s^2] acceleration correction per metre of residual
    T: float  #: [s] the period the gains were designed for
    omega_o: float  #: [rad/s] the design bandwidth


def _error_matrix(l: tuple[float, float, float], T: float) -> list[list[float]]:
    """(I - L C) Phi for the triple integrator, C = [1, 0, 0]."""
    phi = [[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]]
    row = phi[0]  # C Phi
    return [[phi[i][j] - l[i] * row[j] for j in range(3)] for i in range(3)]


def _charpoly(m: list[list[float]]) -> tuple[float, float, float]:
    """(trace, sum of principal 2x2 minors, determinant) of a 3x3 matrix."""
    tr = m[0][0] + m[1][1] + m[2][2]
    c2 = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) + (m[0][0] * m[2][2] - m[0][2] * m[2][0]) \
        + (m[1][1] * m[2][2] - m[1][2] * m[2][1])
    det = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
           - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
           + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    return tr, c2, det


def _solve3(a: list[list[float]], b: list[float]) -> list[float]:
    """Cramer's rule for a 3x3 system."""
    def det3(m: list[list[float]]) -> float:
        return _charpoly(m)[2]

    d = det3(a)
    out = []
    for k in range(3):
        mk = [[b[i] if j == k else a[i][j] for j in range(3)] for i in range(3)]
        out.append(det3(mk) / d)
    return out


def eso_gains(omega_o: float, T: float) -> EsoGains:
    """Gains placing the three error poles at ``exp(-omega_o T)``.

    :raises ConfigError: ``omega_o`` or ``T`` not positive, or ``omega_o T`` so large that the
        design is meaningless (> 3).
    """
    if not (math.isfinite(omega_o) and omega_o > 0.0):
        raise ConfigError(f"controller.eso_omega: must be > 0 rad/s, got {omega_o!r}")
    if not (math.isfinite(T) and T > 0.0):
        raise ConfigError(f"loop.rate_hz: the control period must be > 0 s, got {T!r}")
    if omega_o * T > 3.0:
        raise ConfigError(f"controller.eso_omega: {omega_o} rad/s is too fast for a {T} s period "
                          "(omega_o T must be <= 3)")
    p = math.exp(-omega_o * T)
    target = (3.0 * p, 3.0 * p * p, p ** 3)
    # The coefficients are affine in L (rank-one update): c(L) = c0 + J L.
    c0 = _charpoly(_error_matrix((0.0, 0.0, 0.0), T))
    cols = []
    for k in range(3):
        unit = tuple(1.0 if i == k else 0.0 for i in range(3))
        ck = _charpoly(_error_matrix(unit, T))  # type: ignore[arg-type]
        cols.append([ck[i] - c0[i] for i in range(3)])
    jac = [[cols[j][i] for j in range(3)] for i in range(3)]
    l1, l2, l3 = _solve3(jac, [target[i] - c0[i] for i in range(3)])
    return EsoGains(l1=l1, l2=l2, l3=l3, T=T, omega_o=omega_o)


def eso_step(x: float, v: float, a: float, y: float, gains: EsoGains, dt: float,
             a_in: float = 0.0) -> tuple[float, float, float]:
    """One predictor-corrector step; returns the new ``(x, v, a)`` estimate.

    :param y: the measured position of this sample
    :param dt: the actual step (the tick's dt; the gains stay those of ``gains.T``)
    :param a_in: known acceleration input (0 for the purely kinematic ESO)
    """
    acc = a + a_in
    xp = x + dt * v + 0.5 * dt * dt * acc
    vp = v + dt * acc
    r = y - xp
    return xp + gains.l1 * r, vp + gains.l2 * r, a + gains.l3 * r


def lowpass_step(y: float, u: float, tau: float, dt: float) -> float:
    """Exact first-order low-pass step ``y' = (u - y)/tau`` for constant ``u`` over ``dt``."""
    if tau <= 0.0:
        return u
    return u + (y - u) * math.exp(-dt / tau)

