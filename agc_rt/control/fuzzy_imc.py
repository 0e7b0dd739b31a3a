"""Fuzzy IMC compensation control (docs/controllers.md sec. 3.2; our reading of the paper's baseline).

Internal model and IMC design (Morari & Zafiriou 1989; Rivera, Morari, Skogestad 1986)::

    Gm(s) = Kq / (s (tau_m s + 1)),   Kq = Dp / A1          speed command -> position
    Q(s)  = Gm^-1(s) F(s),   F(s) = (3 lambda s + 1) / (lambda s + 1)^3    type-2 filter (zero offset
                                                                          for ramps and leakage)
    C(s)  = Q / (1 - Gm Q) = (tau_m s + 1)(3 lambda s + 1) / (Kq lambda^2 s (lambda s + 3))

The classical feedback form C(s) is used (the parallel-model IMC is not internally stable for an
integrating model). Partial fractions give a realisation whose states are in command units, so a
change of lambda moves no state (bumpless)::

    C(s) = Ki/s + Kd0 + Kf/(lambda s + 3)
    Ki = 1/(3 Kq lambda^2),  Kd0 = 3 tau_m/(Kq lambda^2),  Kf = 8 (lambda - 3 tau_m)/(3 Kq lambda^2)

    u = u_ff + I + Kd0 e + f (+ n_fric),   e = x_d - x_m
    I' = Ki e (conditional integration),   lambda f' = Kf e - 3 f   (exact step)
    u_ff = (x_d' + tau_m x_d'')/Kq                          (2-DOF: exact model inverse)
    n_fric = (F_ff(k) - F_ff(k-1))/(T g3),  F_ff = kc Fc tanh(x_d'/v_eps) + sigma2 x_d'

Fuzzy scheduling of lambda (Sugeno, every sample): inputs E = clip(|e|/e_N, 0, 1) and
R = clip(e e'/(e_N ed_N), -1, 1) (e' from an ESO on the measured position); five triangular sets
on E, three on R, product t-norm, weighted average of the singleton table ``kappa``;
lambda = lambda0 kappa, then a first-order filter and a rate limit.

The schedule is bounded by the pump's authority: the proportional command Kd0(lambda) e may
neither exceed the speed limit nor change faster than the motor can accelerate,
Kd0 |e| <= u_max and Kd0 |e'| <= a_max, i.e. lambda >= sqrt(3 tau_m |e| / (Kq u_max)) and
lambda >= sqrt(3 tau_m |e'| / (Kq a_max)) (then clipped to the table's range as before). Below
that bound the rules' "faster for large errors" asks for a loop the pump cannot run: after a
strip entry or exit it held the loop in a limit cycle at the command and acceleration limits
that it never left (docs/controllers.md sec. 6.3). For the errors of the paper's cases (a few
um, a few mm/s) the bound is not reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.control.filters import eso_gains, eso_step
from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_isfinite = math.isfinite
_exp = math.exp
_tanh = math.tanh

#: kappa singletons, rows E = Z, S, M, B, VB; columns R = N (converging), Z, P (diverging)
KAPPA_TABLE: tuple[float, ...] = (
    2.0, 1.6, 1.2,
    1.6, 1.2, 1.0,
    1.2, 1.0, 0.8,
    1.0, 0.8, 0.6,
    0.8, 0.6, 0.5,
)


@dataclass(frozen=True, slots=True)
class FuzzyImcConfig:
    """Fuzzy IMC gains (defaults: tuned, configs/controller/fuzzy_imc.yaml)."""

    lambda0: float = 0.003  #: [s] nominal IMC filter time constant (tuned; the reference: 0.03)
    kappa: tuple[float, ...] = KAPPA_TABLE  #: [-] 15 singletons, E rows x R columns
    e_norm: float = 5.0e-6  #: [m] e_N, error normalisation
    ed_norm: float = 1.0e-4  #: [m/s] ed_N, error-rate normalisation
    lambda_tau: float = 0.02  #: [s] first-order filter on the scheduled lambda
    lambda_rate: float = 1.0  #: [s/s] rate limit of lambda
    eso_omega: float = 400.0  #: [rad/s] ESO bandwidth for e'
    k_ff: float = 1.0  #: [-] weight of the model-inverse feed-forward
    friction_ff: bool = False  #: add the friction feed-forward flow ("compensation")
    kc: float = 0.8  #: [-] share of Coulomb friction in the feed-forward
    v_eps: float = 2.0e-4  #: [m/s] tanh smoothing of sgn(x_d')
    fuzzy: bool = True  #: schedule lambda (False: fixed lambda0, plain IMC)
    u_max: float = 300.0  #: [rad/s] saturation for anti-windup
    #: bound lambda below by the pump's authority (False: the table alone, as before issue 15)
    authority_bound: bool = True

    def __post_init__(self) -> None:
        for name in ("lambda0", "e_norm", "ed_norm", "lambda_tau", "lambda_rate", "eso_omega",
                     "v_eps", "u_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not _isfinite(v) or v <= 0:
                raise ConfigError(f"controller.{name}: must be a finite number > 0, got {v!r}")
        for name in ("k_ff", "kc"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not _isfinite(v) or v < 0:
                raise ConfigError(f"controller.{name}: must be a finite number >= 0, got {v!r}")
        if len(self.kappa) != 15 or not all(_isfinite(k) and k > 0 for k in self.kappa):
            raise ConfigError(f"controller.kappa: must be 15 finite numbers > 0 (5 E rows x 3 R "
                              f"columns), got {self.kappa!r}")


@dataclass(frozen=True, slots=True)
class FuzzyImcState:
    xh: float  #: [m] ESO position
    vh: float  #: [m/s] ESO velocity
    ah: float  #: [m/s^2] ESO acceleration
    integral: float  #: [rad/s] integral part I of C(s)
    lowpass: float  #: [rad/s] state f of Kf/(lambda s + 3)
    lam: float  #: [s] the scheduled lambda
    f_ff_prev: float  #: [N] previous friction feed-forward force


def _tri(x: float, a: float, b: float, c: float) -> float:
    """Triangle membership peaking at b, zero outside (a, c)."""
    if x <= a or x >= c:
        return 0.0
    return (x - a) / (b - a) if x <= b else (c - x) / (c - b)


def _memberships_e(e: float) -> tuple[float, float, float, float, float]:
    """Z, S, M, B, VB on [0, 1]: triangles at 0, .25, .5, .75, 1 with shoulders at the ends."""
    z = 1.0 - 4.0 * e if e < 0.25 else 0.0
    vb = 4.0 * e - 3.0 if e > 0.75 else 0.0
    return z, _tri(e, 0.0, 0.25, 0.5), _tri(e, 0.25, 0.5, 0.75), _tri(e, 0.5, 0.75, 1.0), vb


def _memberships_r(r: float) -> tuple[float, float, float]:
    """N, Z, P on [-1, 1]: triangles at -1, 0, +1 (shoulders at the ends)."""
    return (-r if r < 0.0 else 0.0), 1.0 - abs(r), (r if r > 0.0 else 0.0)


def kappa_of(E: float, R: float, table: tuple[float, ...]) -> float:
    """Sugeno output: product t-norm, weighted average of the singletons."""
    me = _memberships_e(E)
    mr = _memberships_r(R)
    num = den = 0.0
    for i, a in enumerate(me):
        if a == 0.0:
            continue
        for j, b in enumerate(mr):
            w = a * b
            num += w * table[3 * i + j]
            den += w
    return num / den if den > 0.0 else table[7]


class FuzzyImcController:
    """Fuzzy-scheduled IMC with a type-2 filter, behind the Controller protocol (kind fuzzy_imc)."""

    Config = FuzzyImcConfig
    diag_fields = ("e", "e_dot", "E", "R", "kappa", "lambda", "u_ff", "u_i", "u_d0", "u_f",
                   "u_fric", "u", "saturated")

    def __init__(self, config: FuzzyImcConfig, model: CylinderParams, dt: float) -> None:
        if not (_isfinite(dt) and dt > 0.0):
            raise ConfigError(f"loop.rate_hz: the control period must be > 0 s, got {dt!r}")
        self.config = config
        self.model = model
        self.dt = dt
        self.kq = model.Dp / model.A1
        self.tau = model.tau_m
        self._eso = eso_gains(config.eso_omega, dt)
        self._lam_min = config.lambda0 * min(config.kappa)
        if self._lam_min < dt:  # a filter faster than the sampling (and 1/lambda^2 overflows)
            raise ConfigError(f"controller.lambda0: the fastest scheduled lambda, lambda0 x "
                              f"min(kappa) = {self._lam_min:.3g} s, is below the control period "
                              f"{dt:.3g} s")
        self._lam_max = config.lambda0 * max(config.kappa)
        # the pump's authority: lambda^2 >= _auth_e |e| <=> Kd0(lambda) |e| <= u_max, and
        # lambda^2 >= _auth_rate |e'| <=> Kd0(lambda) |e'| <= a_max (Kd0 = 3 tau_m/(Kq lambda^2))
        on = 3.0 * self.tau / self.kq if config.authority_bound else 0.0
        self._auth_e = on / config.u_max
        self._auth_rate = on / model.a_max

    def gains(self, lam: float) -> tuple[float, float, float]:
        """(Ki, Kd0, Kf) of C(s) = Ki/s + Kd0 + Kf/(lambda s + 3) at this lambda."""
        d = self.kq * lam * lam
        return 1.0 / (3.0 * d), 3.0 * self.tau / d, 8.0 * (lam - 3.0 * self.tau) / (3.0 * d)

    def _friction_ff(self, v_d: float) -> float:
        c, m = self.config, self.model
        return c.kc * m.Fc * _tanh(v_d / c.v_eps) + m.sigma2 * v_d

    def _g3(self, x: float) -> float:
        m = self.model
        v1, v2 = m.volumes(x)
        return m.beta_e * m.Dp * (m.A1 / v1 + (0.0 if m.preset == "R" else m.A2 / v2))

    def reset(self, meas: Measurement, ref: Reference) -> FuzzyImcState:
        """Bumpless: the integral starts at the speed that feeds the modelled leakage."""
        m = self.model
        dp = meas.p_a - (m.p_acc if m.preset == "R" else meas.p_b)
        n_hold = m.C_t * dp / m.Dp
        x0 = meas.x if _isfinite(meas.x) else ref.x
        return FuzzyImcState(x0, 0.0, 0.0, n_hold if _isfinite(n_hold) else 0.0, 0.0,
                             self.config.lambda0, self._friction_ff(ref.v))

    def update(self, state: FuzzyImcState, meas: Measurement, ref: Reference,
               dt: float) -> Step[FuzzyImcState]:
        c = self.config
        if not 0.0 < dt < 1.0:
            dt = self.dt
        if not _isfinite(meas.x + ref.x + ref.v + ref.a):
            return Step(state, Command(math.nan), dict.fromkeys(self.diag_fields, math.nan))
        xh, vh, ah = eso_step(state.xh, state.vh, state.ah, meas.x, self._eso, dt)
        e = ref.x - meas.x
        e_dot = ref.v - vh

        # fuzzy scheduling of lambda, then its filter and rate limit
        E = min(abs(e) / c.e_norm, 1.0)
        R = e * e_dot / (c.e_norm * c.ed_norm)
        R = -1.0 if R < -1.0 else (1.0 if R > 1.0 else R)
        kappa = kappa_of(E, R, c.kappa) if c.fuzzy else 1.0
        target = c.lambda0 * kappa
        bound = max(self._auth_e * abs(e), self._auth_rate * abs(e_dot))
        if bound > target * target:
            target = math.sqrt(bound)  # no faster than the pump can follow
        lam = target + (state.lam - target) * _exp(-dt / c.lambda_tau)
        step = c.lambda_rate * dt
        lam = min(max(lam, state.lam - step), state.lam + step)
        lam = min(max(lam, self._lam_min), self._lam_max) if c.fuzzy else c.lambda0

        ki, kd0, kf = self.gains(lam)
        a = _exp(-3.0 * dt / lam)
        lowpass = state.lowpass * a + (kf * e / 3.0) * (1.0 - a)
        u_ff = c.k_ff * (ref.v + self.tau * ref.a) / self.kq
        f_ff = state.f_ff_prev
        u_fric = 0.0
        if c.friction_ff:
            f_ff = self._friction_ff(ref.v)
            u_fric = (f_ff - state.f_ff_prev) / (dt * self._g3(meas.x))
        u_d0 = kd0 * e
        u = u_ff + state.integral + u_d0 + lowpass + u_fric
        saturated = not -c.u_max <= u <= c.u_max
        integral = state.integral
        if not saturated or (u > 0.0) != (e > 0.0):
            integral += dt * ki * e
        if saturated:
            u = c.u_max if u > 0.0 else -c.u_max
        diag = {"e": e, "e_dot": e_dot, "E": E, "R": R, "kappa": kappa, "lambda": lam,
                "u_ff": u_ff, "u_i": state.integral, "u_d0": u_d0, "u_f": lowpass,
                "u_fric": u_fric, "u": u, "saturated": 1.0 if saturated else 0.0}
        return Step(FuzzyImcState(xh, vh, ah, integral, lowpass, lam, f_ff), Command(u), diag)
