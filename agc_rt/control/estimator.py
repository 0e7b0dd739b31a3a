"""On-line parameter estimation that converges: RLS on the measured force balance.

The ARC's own update (``adaptation.projected_step`` driven by the tracking error c) is a gradient
law that serves tracking: once c is small or noise-dominated it stops, and it corrects only the
excited directions (docs/controllers.md, "On-line estimation"). This module adds the indirect
estimator the ARC literature pairs with it (Yao & Palmer 2002; Mohanty & Yao 2011): recursive
least squares with a forgetting factor and projection on the prediction error of the measured
force balance

    x3 - Ks (x1 - x_ref) - m x2' = theta^T phi,   phi = [z1, -s z2, v, 1]

(the ARC's regressor and parameters: sigma0, sigma1, sigma1 + sigma2, dn), filtered by
H = 1/(tau_f s + 1) on both sides so that no acceleration is differentiated:
H[m x2'] = m (x2 - H[x2]) / tau_f. Per cycle, in scaled parameters (theta_j = scale_j t_j)::

    y_f   = H[x3 - Ks (x1 - x_ref)] - m (x2 - H[x2]) / tau_f,   phi_f = H[phi] * scale
    eps   = y_f - t^T phi_f
    k     = P phi_f / (lambda + phi_f^T P phi_f)
    t    += k eps               (then clipped to the ARC's bounds: projection)
    P     = (P - k phi_f^T P) / lambda,  trace(P) <= p_max  (scaled down when larger)

Plain floats (4 parameters, the symmetric P as 10 numbers): no numpy in the cycle. The robust
part and the gradient law of the ARC are unchanged; the controller adds this estimate's step to
its own when ``estimator: rls`` (default ``none`` keeps today's output bit for bit).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from agc_rt.control.adaptation import clip

_IDX = ((0, 1, 2, 3), (1, 4, 5, 6), (2, 5, 7, 8), (3, 6, 8, 9))  #: symmetric 4x4 -> 10 entries


class RlsState(NamedTuple):
    yf: float  #: [N] filtered x3 - Ks (x1 - x_ref)
    vf: float  #: [m/s] filtered velocity
    f0: float  #: filtered regressor, scaled
    f1: float
    f2: float
    f3: float
    P: tuple[float, ...]  #: the covariance, upper triangle row by row (10 entries)
    eps: float = 0.0  #: [N] last prediction error (diagnostics)


def rls_reset(p0: float) -> RlsState:
    P = tuple(p0 if i in (0, 4, 7, 9) else 0.0 for i in range(10))
    return RlsState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, P, 0.0)


def rls_step(st: RlsState, theta: tuple[float, float, float, float],
             phi: tuple[float, float, float, float], force: float, v: float, m: float,
             a_f: float, tau_f: float, lam: float, p_max: float,
             scale: tuple[float, float, float, float], lo: tuple[float, ...],
             hi: tuple[float, ...], warm: bool) -> tuple[RlsState, tuple[float, float, float, float]]:
    """One RLS step. ``a_f`` = exp(-dt/tau_f); ``warm``: the filters have settled (before that
    the filters run and the estimate is not moved). Returns the new state and estimate."""
    b = 1.0 - a_f
    yf = a_f * st.yf + b * force
    vf = a_f * st.vf + b * v
    f = (a_f * st.f0 + b * phi[0] * scale[0], a_f * st.f1 + b * phi[1] * scale[1],
         a_f * st.f2 + b * phi[2] * scale[2], a_f * st.f3 + b * phi[3] * scale[3])
    if not warm:
        return RlsState(yf, vf, *f, st.P, 0.0), theta
    y = yf - m * (v - vf) / tau_f
    t = [theta[j] / scale[j] for j in range(4)]
    eps = y - (t[0] * f[0] + t[1] * f[1] + t[2] * f[2] + t[3] * f[3])
    P = st.P
    Pf = [sum(P[_IDX[i][j]] * f[j] for j in range(4)) for i in range(4)]
    den = lam + f[0] * Pf[0] + f[1] * Pf[1] + f[2] * Pf[2] + f[3] * Pf[3]
    if not (den > 0.0 and math.isfinite(den) and math.isfinite(eps)):
        return RlsState(yf, vf, *f, P, 0.0), theta
    k = [pf / den for pf in Pf]
    new = tuple(clip((t[j] + k[j] * eps) * scale[j], lo[j], hi[j]) for j in range(4))
    Pn = [0.0] * 10
    for i in range(4):
        for j in range(i, 4):
            Pn[_IDX[i][j]] = (P[_IDX[i][j]] - k[i] * Pf[j]) / lam
    tr = Pn[0] + Pn[4] + Pn[7] + Pn[9]
    if tr > p_max:  # bounded covariance: no wind-up while the excitation is poor
        g = p_max / tr
        Pn = [x * g for x in Pn]
    return RlsState(yf, vf, *f, tuple(Pn), eps), new  # type: ignore[return-value]


# ---- the ARC hook ------------------------------------------------------------------------------
class EstimatedState(NamedTuple):
    """The ARC's state and the estimator's, side by side."""

    arc: Any  #: the ARC's own state (agc_rt.control.arc.ArcState)
    rls: RlsState
    k: int  #: cycles since the start (the filters' warm-up)


ESTIMATORS = ("none", "rls", "composite")


def attach(law: Any) -> None:
    """Wrap ``law.reset`` and ``law.update`` (an ARC law, :mod:`agc_rt.control.arc`) with the
    force-balance RLS when its config asks for it (``estimator: rls`` or ``composite``).

    ``rls``: the RLS alone moves sigma0, sigma1 and sigma1 + sigma2 (indirect adaptation; the
    gradient still moves dn, which is also the law's integral action); ``composite``: the RLS
    correction is added to the gradient's step. The command of a cycle is the ARC's, computed
    with the estimates of the cycle before (as the gradient law's own are); the robust part is
    untouched. ``none`` leaves the law as it is (bit for bit).
    """
    c = law.config
    mode = c.estimator
    if mode == "none":
        return
    from agc_rt.control import lugre

    p = law.model
    base_reset, base_update = law.reset, law.update
    lo, hi = law.bounds
    nom = (p.sigma0, p.sigma1, p.sigma1 + p.sigma2, max(abs(p.F_L0), 1.0e3))
    a_f = math.exp(-law.dt / c.rls_tau)
    warm_up = int(5.0 * c.rls_tau / law.dt)
    lg = lugre.LugreParams.from_cylinder(p)
    dc_friction = bool(law._dc_friction)  # the law resolved it from its config kind
    v_eps = c.v_eps
    Ks, x_ref, m = p.Ks, p.x_ref, p.m
    lam, p_max, tau = c.rls_lambda, c.rls_pmax, c.rls_tau

    def reset(meas: Any, ref: Any) -> EstimatedState:
        return EstimatedState(base_reset(meas, ref), rls_reset(c.rls_p0), 0)

    def update(state: EstimatedState, meas: Any, ref: Any, dt: float) -> Any:
        old = state.arc
        step = base_update(old, meas, ref, dt)
        new, diag = step.state, step.diag
        x3, x2 = diag["x3"], diag["x2_hat"]
        if not (math.isfinite(x3) and math.isfinite(x2)):
            return step._replace(state=EstimatedState(new, state.rls, state.k + 1))
        v_fr = ref.v if dc_friction else x2
        s = lugre.s_rate(v_fr, lg, v_eps)
        phi = (old.z1, -s * old.z2, v_fr, 1.0)
        start = (new.th1, new.th2, new.th3, new.th4) if mode == "composite" else \
            (old.th1, old.th2, old.th3, new.th4)
        force = x3 - Ks * (meas.x - x_ref)
        rls, th = rls_step(state.rls, start, phi, force, x2, m, a_f, tau, lam, p_max, nom, lo,
                           hi, state.k >= warm_up)
        new = new._replace(th1=th[0], th2=th[1], th3=th[2])
        return step._replace(state=EstimatedState(new, rls, state.k + 1))

    law.reset, law.update = reset, update
    if c.harmonics:  # the harmonic terms' on/off events (law._events) read the ARC's own state
        arc_events = law._events
        law.events = lambda old, new: arc_events(old.arc, new.arc)
