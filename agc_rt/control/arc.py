"""Adaptive robust control (ARC) with LuGre friction compensation for the pump-driven AGC cylinder.

Design (docs/controllers.md sec. 2 states it in full, with the corrections to the paper)::

    model    x1' = x2,   m x2' = x3 - Ks (x1 - x_ref) - th1 z + th2 s(x2) z - th3 x2 - th4 - d~
             z' = x2 - s(x2) z,      x3 = A1 P1 - A2 P2,      x3' = g3 u - f3
    theta    = [sigma0, sigma1, sigma1 + sigma2, dn],         s(v) = |v|_eps / g(v)
    errors   e1 = x1 - xd,  e2 = x2 - xd' + k1 e1 (+ kI int e1),  e3 = x3 - alpha2
    step 1   alpha2 = Ks (xd - x_ref) + th^T phi + m x2eq' - (k2s1 + k2s2) e2,  phi = [z1, -s z2, v, 1]
    step 2   u = (f3(xd') + alpha2c' - (k3s1 + k3s2) e3) / g3,   alpha2c' = computable part of alpha2'
    adapt    th' = Proj(-Gamma phi c),  z1' = Proj(v - s z1 - gamma1 c),  z2' = Proj(v - s z2 + gamma2 s c)
             c = e2 - w3 (1/m) (d alpha2/d x2) e3

``v`` in the regressor is the velocity estimate x2 (published form) or xd' (full desired
compensation). Two controllers share the law (:class:`_ArcLaw`):

* :class:`ArcLugrePaperController` (kind ``arc_lugre_paper``): the published design as corrected
  in docs/controllers.md sec. 2: kinematic ESO, desired compensation of f3 and of the mill
  spring, linear robust terms, w3 = 0, the model's force balance as the estimate of x2'.
* :class:`ArcLugreController` (kind ``arc_lugre``): the same law plus the measures that let it
  beat a well-tuned PID on this plant (docs/controllers.md sec. 2.9): full desired compensation
  of friction, xd'' as the estimate of x2', a flow-domain P+I term on e1 that keeps the pump's own
  hydraulic stiffness in the loop, a weak force loop, and (sec. 2.10) the measured motor speed
  as the velocity sensor above 10 rad/s, blended with the ESO. Each is a config switch.

Per cycle everything is plain floats and ``math``: the update is a closure over the
controller's constants with the helpers inlined and the diag built as a split-table dict, 5.0-5.2
us in CPython 3.11 against 11-13 us for the readable form it replaced (``tools/bench_sim.py
--arc``; 45.3k instructions, ``--count arc`` under callgrind), to the last bit the same result
(tests/unit/control/test_arc_fast.py holds it against that form, kept in
tests/unit/control/arc_reference.py; read that one to follow the law step by step). The controllers never read ``Measurement.x_true``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Literal, NamedTuple, cast

from agc_rt.control import lugre
from agc_rt.control import estimator, harmonics
from agc_rt.control.adaptation import clip, projected_step
from agc_rt.control.filters import eso_gains
from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_sqrt = math.sqrt
_exp = math.exp
_isfinite = math.isfinite
_proj = projected_step
_tuple_new = tuple.__new__  # a NamedTuple without its Python-level __new__: all fields given


def _command_parts() -> tuple[Any, Any, Any]:
    """``object.__new__`` and the slot setters of Command's two fields: the update builds its
    Command from them (a third of the frozen dataclass's ``__init__``, one per cycle)."""
    fields = dataclasses.fields(Command) if dataclasses.is_dataclass(Command) else ()
    if tuple(f.name for f in fields) != ("omega", "enable") or fields[1].default is not True \
            or not hasattr(Command, "__slots__"):
        raise ImportError("agc_rt.types.Command is no longer a slotted (omega, enable=True); "
                          "update arc.update")
    slots: Any = vars(Command)
    return object.__new__, slots["omega"].__set__, slots["enable"].__set__


_new, _set_omega, _set_enable = _command_parts()
if Step._fields != ("state", "command", "diag"):
    raise ImportError(f"agc_rt.interfaces.Step has the fields {Step._fields}; update arc.update")


class _Diag:
    """The diag values as an instance's attributes, and the diag dict as its ``__dict__``.

    CPython 3.11 keeps an instance's attributes in a values array beside a key table its class
    shares, and the ``__dict__`` it makes of them is a split-table dict using that shared table:
    29 attribute stores and one dict, no per-key hashing or lookup, where a copy of a keyed
    template and 29 item stores cost 9.1k of the update's 52k instructions (callgrind; 4.2k
    this way). The dict is an ordinary ``dict`` in the store order (DIAG_FIELDS); a Python
    without the sharing gives the same dict, only slower."""


# ---- configuration ----------------------------------------------------------------------------
def _check(cond: bool, field: str, msg: str, value: object) -> None:
    if not cond:
        raise ConfigError(f"controller.{field}: {msg}, got {value!r}")


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and _isfinite(v)


@dataclass(frozen=True, slots=True)
class ArcConfig:
    """Gains and bounds of the published (corrected) ARC-LuGre; defaults docs/controllers.md 2.6."""

    k1: float = 40.0  #: [1/s] position error gain (e2 = e1' + k1 e1)
    k2s1: float = 2.0e5  #: [N s/m] linear stabilising gain on e2
    k2s2: float = 0.0  #: [N s/m] linear robust gain on e2 (robust: linear)
    k3s1: float = 150.0  #: [1/s] linear stabilising gain on the force error e3
    k3s2: float = 0.0  #: [1/s] linear robust gain on e3 (robust: linear)
    robust: Literal["linear", "smooth"] = "linear"  #: robust terms -k e, or -(h^2/(4 eps)) e
    eps2: float = 1.0  #: [N m/s] accuracy of the smooth robust term, step 1
    eps3: float = 1.0e3  #: [N^2/s] accuracy of the smooth robust term, step 2
    delta_d: float = 1.0e4  #: [N] bound of the lumped disturbance d~ (smooth robust terms)
    delta_f3: float = 1.0e6  #: [N/s] bound of the unmodelled x3 dynamics (smooth robust terms)
    w3: float = 0.0  #: [m^2/(N^2 s^2)] weight of e3 in the adaptation signal c (0: practical)
    gamma1: float = 0.1  #: [-] observer 1 correction gain
    gamma2: float = 0.1  #: [-] observer 2 correction gain
    #: adaptation gains for [sigma0, sigma1, sigma1 + sigma2, dn]
    Gamma: tuple[float, float, float, float] = (1.0e17, 1.0e11, 1.0e11, 1.0e9)
    #: lower bounds of [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model
    theta_min: tuple[float, float, float] = (0.3, 0.0, 0.0)
    #: upper bounds of [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model
    theta_max: tuple[float, float, float] = (3.0, 5.0, 5.0)
    dn_bounds: tuple[float, float] = (-3.0e6, 3.0e6)  #: [N] bounds of the constant load dn
    #: initial [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model (dn starts at
    #: the measured static force: bumpless)
    theta0: tuple[float, float, float] = (1.0, 1.0, 1.0)
    #: [rad/s] bandwidth of the velocity ESO. 800, not the reference's 400: in this sampled
    #: loop 400 lets the 175-220 Hz hydraulic mode grow (docs/controllers.md 2.8)
    eso_omega: float = 800.0
    v_eps: float = 1.0e-6  #: [m/s] smoothing of |v| in s(v)
    dc_f3: bool = True  #: desired compensation: f3 uses xd' instead of the velocity estimate
    dc_spring: bool = True  #: desired compensation: Ks (xd - x_ref) instead of Ks (x1 - x_ref)
    u_max: float = 300.0  #: [rad/s] command saturation (anti-windup freezes dn and integrals)
    #: [-] roll orders (turns per work-roll turn, the stand's geometry) whose periodic force the
    #: regressor carries as sine/cosine terms adapted under projection (docs/controllers.md 6.2);
    #: empty: none, the law exactly as without
    harmonics: tuple[float, ...] = ()
    #: [N/(m/s) / s] adaptation gain of each harmonic phasor (1e8 and up degrade the loop here)
    gamma_h: float = 1.0e7
    h_max: float = 2.0e4  #: [N] projection disk of each harmonic phasor
    roll_speed_min: float = 0.1  #: [rad/s] a smaller or non-finite roll speed: harmonics off
    #: on-line estimation beside the gradient law (agc_rt.control.estimator): none (as
    #: published), rls (RLS on the force balance moves sigma0, sigma1, sigma1 + sigma2) or
    #: composite (both); forgetting factor, filter time [s], initial and largest covariance
    estimator: Literal["none", "rls", "composite"] = "none"
    rls_lambda: float = 0.9995
    rls_tau: float = 0.02
    rls_p0: float = 1.0
    rls_pmax: float = 10.0

    def __post_init__(self) -> None:
        _check(0.9 <= self.rls_lambda <= 1.0 and self.rls_tau > 0.0 and 0.0 < self.rls_p0
               <= self.rls_pmax, "rls_lambda", "rls options out of range", self.rls_lambda)
        for name in ("k1", "eso_omega", "v_eps", "u_max", "eps2", "eps3"):
            v = getattr(self, name)
            _check(_finite(v) and v > 0.0, name, "must be a finite number > 0", v)
        for name in ("k2s1", "k2s2", "k3s1", "k3s2", "delta_d", "delta_f3", "w3", "gamma1",
                     "gamma2"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0.0, name, "must be a finite number >= 0", v)
        _check(len(self.Gamma) == 4 and all(_finite(g) and g >= 0.0 for g in self.Gamma), "Gamma",
               "must be 4 finite numbers >= 0", self.Gamma)
        for j, (lo, hi, t0) in enumerate(zip(self.theta_min, self.theta_max, self.theta0)):
            _check(_finite(lo) and _finite(hi) and 0.0 <= lo <= hi, f"theta_max[{j}]",
                   f"must be finite and >= theta_min[{j}] = {lo} >= 0", hi)
            _check(_finite(t0) and lo <= t0 <= hi, f"theta0[{j}]", f"must lie in [{lo}, {hi}]", t0)
        _check(self.theta_min[0] > 0.0, "theta_min[0]", "sigma0's lower bound must be > 0",
               self.theta_min[0])
        lo, hi = self.dn_bounds
        _check(_finite(lo) and _finite(hi) and lo < hi, "dn_bounds", "must be finite with lo < hi",
               self.dn_bounds)
        _check(all(_finite(r) and r > 0.0 for r in self.harmonics), "harmonics",
               "must be finite numbers > 0", self.harmonics)
        for name in ("gamma_h", "roll_speed_min"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0.0, name, "must be a finite number >= 0", v)
        _check(_finite(self.h_max) and self.h_max > 0.0, "h_max", "must be a finite number > 0",
               self.h_max)
        # the harmonic terms take their adaptation step with their force, before e3 is known
        _check(not self.harmonics or self.w3 == 0.0, "w3", "must be 0 with harmonics (their "
               "adaptation signal is e2)", self.w3)


@dataclass(frozen=True, slots=True)
class ArcPlusConfig(ArcConfig):
    """The published law plus the measures that make it win (docs/controllers.md sec. 2.9).

    Defaults are the tuned values (``tools/tune.py``; configs/controller/arc_lugre.yaml).
    """

    k3s1: float = 10.0  #: [1/s] weak force loop: a strong one cancels the hydraulic stiffness
    #: adaptation gains [sigma0, sigma1, sigma1 + sigma2, dn]; the dn gain acts as P+D on e2 and
    #: is raised from 1e9 to 2e9, which the blended (less noisy) velocity tolerates
    Gamma: tuple[float, float, float, float] = (1.0e17, 1.0e11, 1.0e11, 2.0e9)
    eso_omega: float = 400.0  #: [rad/s] velocity ESO (the weak force loop tolerates a slower one)
    kI: float = 0.0  #: [1/s^2] integral term of the first surface, e2 = e1' + k1 e1 + kI int e1
    dc_friction: bool = True  #: full desired compensation: friction regressor and observers on xd'
    #: the x2' estimate in alpha2c' (multiplies d alpha2/d x2 ~ -(m k1 + k2)): the model's force
    #: balance (published; feeds pressure noise and undoes the hydraulic stiffness), the ESO's
    #: acceleration, or the desired xd''
    accel_source: Literal["model", "eso", "desired"] = "desired"
    kp_flow: float = 200.0  #: [1/s] flow-domain P on e1: u -= (A1/Dp) (kp_flow e1 + ki_flow int e1)
    ki_flow: float = 2.0e4  #: [1/s^2] flow-domain I on e1 (also supplies the leakage flow error)
    #: [rad/s] 0: velocity from the ESO alone; > 0: complementary blend, the ESO below this
    #: frequency and the pump speed Kq_eff n (Kq_eff = Dp/A1 K_h1/(K_h1 + Ks), the quasi-static
    #: share of the pump flow that moves the piston) above it, where the ESO is quantisation noise
    vel_blend_omega: float = 10.0
    #: [-] the pump's part above the blend frequency is weighted by share**vel_blend_exp,
    #: share = K_h1/(K_h1 + Ks): 1 in the open gap, 0.09 (exp 2) on the loaded mill, where the
    #: pump mostly compresses oil against the disturbance and predicts the piston poorly
    vel_blend_exp: float = 2.0

    def __post_init__(self) -> None:
        ArcConfig.__post_init__(self)
        for name in ("kI", "kp_flow", "ki_flow", "vel_blend_omega", "vel_blend_exp"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0.0, name, "must be a finite number >= 0", v)


# ---- state -------------------------------------------------------------------------------------
class ArcState(NamedTuple):
    """All memory of the ARC between cycles (a tuple: built every cycle, so it must be cheap)."""

    xh: float  #: [m] ESO position estimate
    vh: float  #: [m/s] ESO velocity estimate
    ah: float  #: [m/s^2] ESO acceleration estimate
    th1: float  #: [N/m] sigma0 estimate
    th2: float  #: [N s/m] sigma1 estimate
    th3: float  #: [N s/m] sigma1 + sigma2 estimate
    th4: float  #: [N] dn estimate (constant load)
    z1: float  #: [m] bristle observer 1
    z2: float  #: [m] bristle observer 2
    ie1: float  #: [m s] integral of e1 (kI, ki_flow)
    saturated: bool  #: the last command was clipped at u_max
    n_prev: float = 0.0  #: [rad/s] previous measured motor speed (trapezoidal pump volume)
    vbw: float = 0.0  #: [m/s] low-passed (ESO - pump) velocity difference (vel_blend_omega)
    phi: float = 0.0  #: [rad] work-roll angle, integrated from the measured roll speed
    hc: tuple[complex, ...] = ()  #: [N] harmonic phasors: the force sum Re(c_k e^{j r_k phi})
    h_on: bool = False  #: the harmonic terms are on (a usable roll speed)


DIAG_FIELDS: tuple[str, ...] = (
    "e1", "e2", "e3", "c", "alpha2", "alpha2a", "alpha2s1", "alpha2s2", "alpha2c_dot",
    "dalpha2_dx2", "x2_hat", "a_hat", "x3", "f3", "g3", "u_a", "u_s1", "u_s2", "u_flow", "u",
    "saturated", "theta_hat1", "theta_hat2", "theta_hat3", "theta_hat4", "z_hat1", "z_hat2",
    "F_fric_hat", "v_blend",
)


# ---- the law ----------------------------------------------------------------------------------
class _ArcLaw:
    """The shared ARC-LuGre law; the two public classes differ in their Config only."""

    Config: type[ArcConfig] = ArcConfig
    diag_fields: tuple[str, ...] = DIAG_FIELDS

    def __init__(self, config: ArcConfig, model: CylinderParams, dt: float) -> None:
        if not (_isfinite(dt) and dt > 0.0):
            raise ConfigError(f"loop.rate_hz: the control period must be > 0 s, got {dt!r}")
        self.config = config
        self.model = model
        self.dt = dt
        c = config
        p = model
        self._eso = eso_gains(c.eso_omega, dt)
        # the LuGre shape (alpha0, alpha1, vs, lambda) is the nominal model's; the multipliers adapt
        self._lg = lugre.LugreParams.from_cylinder(p)
        nom = (p.sigma0, p.sigma1, p.sigma1 + p.sigma2)
        self._lo = tuple(f * n for f, n in zip(c.theta_min, nom)) + (c.dn_bounds[0],)
        self._hi = tuple(f * n for f, n in zip(c.theta_max, nom)) + (c.dn_bounds[1],)
        self._th0 = tuple(f * n for f, n in zip(c.theta0, nom))
        self._z_max = p.z_max
        self._preset_r = p.preset == "R"
        plus = c if isinstance(c, ArcPlusConfig) else None
        self._kI = plus.kI if plus else 0.0
        self._dc_friction = plus.dc_friction if plus else False
        self._accel = plus.accel_source if plus else "model"
        self._kp_flow = plus.kp_flow if plus else 0.0
        self._ki_flow = plus.ki_flow if plus else 0.0
        self._qa = p.A1 / p.Dp  # [rad/m] motor speed per piston speed
        wb = plus.vel_blend_omega if plus else 0.0
        self._vb_a = 1.0 - math.exp(-wb * dt) if wb > 0.0 else 0.0
        self._vb_exp = plus.vel_blend_exp if plus else 1.0
        # hoisted constants of update(), products formed exactly as the readable form forms them
        # (left to right), so hoisting changes no bit of the result
        e = self._eso
        self._plant_k = (p.A1, p.A2, p.m, p.Ks, p.x_ref, p.V01, p.V02, p.L, p.beta_e * p.A1,
                         p.beta_e * p.A1 * p.A1, p.beta_e * p.Dp * p.A1, p.A1 * p.A1,
                         p.A2 * p.A2, p.beta_e, p.beta_e * p.Dp, p.C_t, p.C_ip, p.C_ic, p.p_acc,
                         p.Dp * 0.5, self._preset_r)
        lo, hi = self._lo, self._hi
        G = c.Gamma
        self._law_k = (e.l1, e.l2, e.l3, self._vb_a, self._vb_exp, c.dc_f3, c.dc_spring,
                       self._dc_friction, ("model", "eso", "desired").index(self._accel), c.k1,
                       self._kI, c.w3, c.gamma1, c.gamma2, self._z_max, -G[0], -G[1], -G[2],
                       -G[3], *lo, *hi, -self._qa, self._kp_flow, self._ki_flow, -c.k3s1,
                       c.u_max, c.robust == "smooth")
        lg = self._lg
        self._fric_k = (lg.exponent == 2.0, c.v_eps, c.v_eps * c.v_eps, lg.vs, lg.Fc,
                        lg.Fs - lg.Fc, lg.sigma0, -((lg.Fs - lg.Fc) / lg.sigma0))
        k1, kI, m = c.k1, self._kI, p.m
        k2 = c.k2s1 + c.k2s2  # linear robust terms: every gain product is a constant
        self._lin_k = (c.k2s2, k2, m * k1 + k2, k1 * k2 + m * kI, -k1 * k2 - m * kI,
                       -m * k1 - k2, k2 * kI, -c.k3s2)
        self._k2s1 = c.k2s1
        self._nk2s1 = -c.k2s1
        self._mk1 = m * k1
        #: the harmonic regressor terms at the configured orders, straight-line code
        #: (agc_rt.control.harmonics; docs/controllers.md 6.2); None without ``harmonics``
        self._harmonic_terms: Callable[..., Any] | None = None
        #: [rad/s] above it the highest order would pass half the Nyquist frequency: off
        self._roll_speed_top = math.inf
        if c.harmonics:
            self._roll_speed_top = harmonics.top_roll_speed(
                c.harmonics, dt, harmonics.LARGEST, c.roll_speed_min, "controller.harmonics")
            self._harmonic_terms = harmonics.arc_terms(c.harmonics, c.gamma_h, c.h_max,
                                                       c.roll_speed_min, self._roll_speed_top)
        self.update = self._make_update()  # type: ignore[method-assign]
        if c.harmonics:  # only then does the loop ask for events (interfaces.ReportsEvents)
            self.events = self._events
        estimator.attach(self)  # wraps reset/update unless estimator: none

    @property
    def bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(theta_min, theta_max) in SI units, [sigma0, sigma1, sigma1 + sigma2, dn]."""
        return self._lo, self._hi

    @property
    def z_max(self) -> float:
        """[m] the observers' projection bound Fs/sigma0 of the nominal model."""
        return self._z_max

    # -- start ----------------------------------------------------------------------------------
    def reset(self, meas: Measurement, ref: Reference) -> ArcState:
        """Bumpless start: ESO at (x_m, 0, 0), z_hat = 0, dn_hat = the measured static force."""
        p = self.model
        ok = _isfinite(meas.p_a + meas.p_b + meas.x)
        x_spring = ref.x if self.config.dc_spring else meas.x
        th4 = (p.A1 * meas.p_a - p.A2 * meas.p_b - p.Ks * (x_spring - p.x_ref)) if ok else 0.0
        x0 = meas.x if _isfinite(meas.x) else ref.x
        return ArcState(x0, 0.0, 0.0, self._th0[0], self._th0[1], self._th0[2],
                        clip(th4, self._lo[3], self._hi[3]), 0.0, 0.0, 0.0, False,
                        meas.omega if _isfinite(meas.omega) else 0.0, 0.0, 0.0,
                        (0j,) * len(self.config.harmonics), False)

    # -- one cycle --------------------------------------------------------------------------------
    #: One control step (docs/controllers.md 2.6), ``(state, meas, ref, dt) -> Step``. Pure;
    #: never raises for numeric reasons. An instance attribute made by :meth:`_make_update`.
    update: Callable[[ArcState, Measurement, Reference, float], Step[ArcState]]

    def _make_update(self) -> Callable[[ArcState, Measurement, Reference, float], Step[ArcState]]:
        """The update as a closure over this controller's constants (budget: a few us per cycle).

        The arithmetic is that of the readable form (the helpers in ``filters``, ``lugre`` and
        ``adaptation``), operation for operation and in the same order, so the result is the same
        to the last bit; what changed is only where the numbers come from: constants (products
        formed left to right exactly as the expressions form them) are closure cells instead of
        attribute look-ups, and the helper calls are inlined. tests/unit/control/test_arc_fast.py
        holds it against the frozen readable form on closed-loop and random inputs.
        """
        (A1, A2, m, Ks, x_ref, V01, V02, L, bA1, bA1A1, bDpA1, A1A1, A2A2, beta_e, bDp, C_t,
         C_ip, C_ic, p_acc, Dp_half, preset_r) = self._plant_k
        (l1, l2, l3, vb_a, vb_exp, dc_f3, dc_spring, dc_fr, accel, k1, kI, w3, gamma1, gamma2,
         zm, ng0, ng1, ng2, ng3, lo0, lo1, lo2, lo3, hi0, hi1, hi2, hi3, nqa, kp_flow, ki_flow,
         nk3s1, u_max, smooth) = self._law_k
        lam2, v_eps, eps2, vs, Fc, dF, sigma0, na1 = self._fric_k
        lin_k, k2s1, nk2s1, mk1 = self._lin_k, self._k2s1, self._nk2s1, self._mk1
        nzm, nu_max = -zm, -u_max
        orders = self.config.harmonics
        # (None without orders: then never called)
        harmonic_terms = cast(Callable[..., Any], self._harmonic_terms)
        dt_nominal, diag_fields, lg, smooth_gains = self.dt, self.diag_fields, self._lg, \
            self._smooth_gains

        def update(state: ArcState, meas: Measurement, ref: Reference,
                   dt: float) -> Step[ArcState]:
            if not 0.0 < dt < 1.0:
                dt = dt_nominal
            y = meas.x
            pa = meas.p_a
            pb = meas.p_b
            rx, rv, ra, rj = ref.x, ref.v, ref.a, ref.j
            if not _isfinite(y + pa + pb + rx + rv + ra + rj):
                # keep the memory; a non-finite command makes the supervisor trip
                return Step(state, Command(math.nan), dict.fromkeys(diag_fields, math.nan))
            xh, vh, ah, th1, th2, th3, th4, z1, z2, ie1, _, n_prev, vbw, phi, hc, h_on = state

            # 1. velocity (and acceleration) from the measured position (+ the pump speed):
            #    filters.eso_step with a_in = 0
            acc = ah + 0.0
            xp = xh + dt * vh + 0.5 * dt * dt * acc
            vp = vh + dt * acc
            r = y - xp
            xh, vh, ah = xp + l1 * r, vp + l2 * r, ah + l3 * r
            x1 = y
            x2 = vh
            V1 = V01 + A1 * x1
            omega = meas.omega
            omega_ok = omega - omega == 0.0  # finite
            if vb_a and omega_ok:
                # quasi-static share of the pump flow that moves the piston against the mill spring;
                # chamber 1 only: chamber 2 sits at the accumulator (check valve) pressure
                kh1 = bA1A1 / V1
                share = kh1 / (kh1 + Ks)
                if preset_r:
                    q_leak = C_ip * (pa - p_acc) + C_ic * (pa - pb)
                else:
                    q_leak = C_t * (pa - pb)
                # trapezoid: the pump volume over the period (the end sample alone leads by T/2)
                v_pump = share * (Dp_half * (omega + n_prev) - q_leak) / A1
                vbw += vb_a * (vh - v_pump - vbw)
                # the ESO's content above the blend frequency is replaced by the pump's in
                # proportion to how well the pump speed predicts the piston (all of it, open gap)
                x2 = vh + share ** vb_exp * (v_pump + vbw - vh)

            # 2. force, volumes, g3 and f3 (desired compensation: K_h xd' + leakage)
            x3 = A1 * pa - A2 * pb
            if preset_r:
                kh = bA1A1 / V1
                g3 = bDpA1 / V1
                leak = bA1 / V1 * (C_ip * (pa - p_acc) + C_ic * (pa - pb))
            else:
                V2 = V02 + A2 * (L - x1)
                kh = beta_e * (A1A1 / V1 + A2A2 / V2)
                a_v = A1 / V1 + A2 / V2
                g3 = bDp * a_v
                leak = beta_e * a_v * C_t * (pa - pb)
            f3 = kh * (rv if dc_f3 else x2) + leak

            # 3. errors
            e1 = x1 - rx
            e2 = x2 - rv + k1 * e1 + kI * ie1

            # 4. friction regressor, alpha2 and its partial derivatives (lugre.s_rate, s_rate_prime)
            v_fr = rv if dc_fr else x2
            if lam2:
                sq = _sqrt(v_fr * v_fr + eps2)
                av = sq - v_eps
                rr = abs(v_fr / vs)
                ex = _exp(-(rr * rr))
                gv = (Fc + dF * ex) / sigma0
                s = av / gv
                gp = 0.0 if v_fr == 0.0 else na1 * (2.0 * rr / vs) * ex * (1.0 if v_fr > 0.0 else -1.0)
                ds = (v_fr / sq) / gv - av * gp / (gv * gv)
            else:  # a Stribeck exponent other than 2: the general helpers
                s = lugre.s_rate(v_fr, lg, v_eps)
                ds = lugre.s_rate_prime(v_fr, lg, v_eps)
            phi2 = -s * z2
            f_fric = th1 * z1 + th2 * phi2 + th3 * v_fr
            spring = Ks * ((rx if dc_spring else x1) - x_ref)
            alpha2a = spring + f_fric + th4 + m * (ra - k1 * (x2 - rv) - kI * e1)
            if orders:  # the periodic force of the roll orders, a regressor of phasors, and
                # their adaptation step, in one call: their adaptation signal c is e2 (w3 = 0)
                phi, hc_new, f_h, dh = harmonic_terms(phi, hc, meas.roll_speed, dt, e2)
                h_on = hc_new is not None
                alpha2a += f_h
            if smooth:
                k2s2, k3s2 = smooth_gains(s, x2)
                nk3s2 = -k3s2
                k2 = k2s1 + k2s2
                c_da_a = m * k1 + k2
                c_da_v = k1 * k2 + m * kI
                da_dx1 = -k1 * k2 - m * kI
                da_dx2_c = -m * k1 - k2
                k2kI = k2 * kI
            else:
                k2s2, k2, c_da_a, c_da_v, da_dx1, da_dx2_c, k2kI, nk3s2 = lin_k
            alpha2s1 = nk2s1 * e2
            alpha2s2 = -k2s2 * e2
            alpha2 = alpha2a + alpha2s1 + alpha2s2
            e3 = x3 - alpha2

            da_dt = m * rj + c_da_a * ra + c_da_v * rv
            if dc_spring:
                da_dt += Ks * rv
            else:
                da_dx1 += Ks
            if dc_fr:
                # the regressor moves with the reference: d/dt of th3 xd' and of -th2 s(xd') z2
                da_dt += (th3 - th2 * ds * z2) * ra
                da_dx2 = da_dx2_c
            else:
                da_dx2 = -th2 * ds * z2 + th3 - mk1 - k2
            if accel == 0:  # model
                x2dot_hat = (x3 - Ks * (x1 - x_ref) - f_fric - th4) / m
            elif accel == 1:  # eso
                x2dot_hat = ah
            else:  # desired
                x2dot_hat = ra

            # 5. adaptation signal, observers (exact exponential step, lugre.relax_exact, both with
            #    the same rate s), parameter rates (adaptation.projected_step). A step that ends
            #    strictly inside the bounds is exactly what the projection gives: a rate it
            #    would zero points outward from a bound and so cannot end inside; non-finite
            #    rates and values fail the comparison. Only the rest takes the full function.
            cc = e2 - w3 * da_dx2 * e3 / m
            b1 = v_fr - gamma1 * cc
            b2 = v_fr + gamma2 * s * cc
            xr = s * dt
            if xr < 1e-6:  # Taylor series, no 0/0
                h = 1.0 - 0.5 * xr
                z1n = z1 + (b1 - s * z1) * dt * h
                z2n = z2 + (b2 - s * z2) * dt * h
            else:
                ex = _exp(-xr)
                h = 1.0 - ex
                z1n = z1 * ex + b1 * h / s
                z2n = z2 * ex + b2 * h / s
            if not nzm <= z1n <= zm:
                z1n = clip(z1n, nzm, zm)
            if not nzm <= z2n <= zm:
                z2n = clip(z2n, nzm, zm)
            z1dot = (z1n - z1) / dt
            z2dot = (z2n - z2) / dt
            rate = ng0 * z1 * cc
            th1n = th1 + dt * rate
            if lo0 < th1n < hi0:
                r1 = (th1n - th1) / dt
            else:
                th1n, r1 = _proj(th1, rate, dt, lo0, hi0)
            rate = ng1 * phi2 * cc
            th2n = th2 + dt * rate
            if lo1 < th2n < hi1:
                r2 = (th2n - th2) / dt
            else:
                th2n, r2 = _proj(th2, rate, dt, lo1, hi1)
            rate = ng2 * v_fr * cc
            th3n = th3 + dt * rate
            if lo2 < th3n < hi2:
                r3 = (th3n - th3) / dt
            else:
                th3n, r3 = _proj(th3, rate, dt, lo2, hi2)
            rate = ng3 * cc
            th4n = th4 + dt * rate
            if lo3 < th4n < hi3:
                r4 = (th4n - th4) / dt
            else:
                th4n, r4 = _proj(th4, rate, dt, lo3, hi3)

            # 6. control: model compensation + linear + robust (+ flow-domain P+I on e1)
            alpha2c_base = (da_dt + da_dx1 * x2 + da_dx2 * x2dot_hat + z1 * r1 + phi2 * r2
                            + v_fr * r3 + th1 * z1dot - th2 * s * z2dot - k2kI * e1)
            if orders and h_on:
                alpha2c_base += dh
            u_s1 = nk3s1 * e3 / g3
            u_s2 = nk3s2 * e3 / g3
            u_flow = nqa * (kp_flow * e1 + ki_flow * ie1)
            alpha2c_dot = alpha2c_base + r4
            u_a = (f3 + alpha2c_dot) / g3
            u = u_a + u_s1 + u_s2 + u_flow
            ie1n = ie1 + dt * e1
            saturated = not nu_max <= u <= u_max
            if orders and h_on and not saturated:
                hc = hc_new  # (frozen under saturation: the phasors are integral-like too)
            if saturated:
                # anti-windup: freeze the integral-like states (dn, int e1) for this sample
                th4n, ie1n = th4, ie1
                alpha2c_dot = alpha2c_base
                u_a = (f3 + alpha2c_dot) / g3
                u = u_a + u_s1 + u_s2 + u_flow
                u = u_max if u > u_max else (-u_max if u < -u_max else u)

            new = _tuple_new(ArcState, (xh, vh, ah, th1n, th2n, th3n, th4n, z1n, z2n, ie1n, saturated,
                                        omega if omega_ok else n_prev, vbw, phi, hc, h_on))
            # the diag as a split-table dict (_Diag), in DIAG_FIELDS order
            d = _new(_Diag)
            d.e1 = e1
            d.e2 = e2
            d.e3 = e3
            d.c = cc
            d.alpha2 = alpha2
            d.alpha2a = alpha2a
            d.alpha2s1 = alpha2s1
            d.alpha2s2 = alpha2s2
            d.alpha2c_dot = alpha2c_dot
            d.dalpha2_dx2 = da_dx2
            d.x2_hat = x2
            d.a_hat = ah
            d.x3 = x3
            d.f3 = f3
            d.g3 = g3
            d.u_a = u_a
            d.u_s1 = u_s1
            d.u_s2 = u_s2
            d.u_flow = u_flow
            d.u = u
            d.saturated = 1.0 if saturated else 0.0
            d.theta_hat1 = th1n
            d.theta_hat2 = th2n
            d.theta_hat3 = th3n
            d.theta_hat4 = th4n
            d.z_hat1 = z1n
            d.z_hat2 = z2n
            d.F_fric_hat = f_fric
            d.v_blend = vbw
            cmd = _new(Command)
            _set_omega(cmd, u)
            _set_enable(cmd, True)
            return _tuple_new(Step, (new, cmd, d.__dict__))

        return update

    def _events(self, old: ArcState, new: ArcState) -> list[tuple[str, str]]:
        """The harmonic terms switching on or off (``interfaces.ReportsEvents``)."""
        if old.h_on == new.h_on:
            return []
        if new.h_on:
            return [("controller", "roll speed usable: harmonic regressor on")]
        return [("controller", f"roll speed missing or outside [{self.config.roll_speed_min}, "
                               f"{self._roll_speed_top:.4g}] rad/s (the top: the highest order "
                               "at half the Nyquist frequency): harmonic regressor off")]

    def _smooth_gains(self, s: float, x2: float) -> tuple[float, float]:
        """h^2/(4 eps) robust gains (docs/controllers.md 2.5), using |z~| <= 2 z_max."""
        c = self.config
        lo, hi = self._lo, self._hi
        zm = self._z_max
        span = _sqrt(sum((h - low) ** 2 for h, low in zip(hi, lo)))
        phi_norm = _sqrt(zm * zm + (s * zm) ** 2 + x2 * x2 + 1.0)
        h2 = span * phi_norm + hi[0] * 2.0 * zm + hi[1] * s * 2.0 * zm + c.delta_d
        k2s2 = h2 * h2 / (4.0 * c.eps2)
        m = self.model.m
        gain_x2 = (m * c.k1 + c.k2s1 + k2s2 + hi[2]) / m
        h3 = gain_x2 * h2 + c.delta_f3
        return k2s2, h3 * h3 / (4.0 * c.eps3)


class ArcLugrePaperController(_ArcLaw):
    """The published ARC-LuGre (Wang et al. 2023) as corrected in docs/controllers.md sec. 2."""

    Config = ArcConfig

    def __init__(self, config: ArcConfig, model: CylinderParams, dt: float) -> None:
        if type(config) is not ArcConfig:
            raise ConfigError(f"controller: arc_lugre_paper takes an ArcConfig, got "
                              f"{type(config).__name__}")
        super().__init__(config, model, dt)


class ArcLugreController(_ArcLaw):
    """The best ARC-LuGre we have: the published law plus the measures of sec. 2.9."""

    Config = ArcPlusConfig

    def __init__(self, config: ArcPlusConfig, model: CylinderParams, dt: float) -> None:
        if not isinstance(config, ArcPlusConfig):
            raise ConfigError(f"controller: arc_lugre takes an ArcPlusConfig, got "
                              f"{type(config).__name__}")
        super().__init__(config, model, dt)
