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

Per cycle everything is plain floats and ``math`` (budget ~30 us in CPython). The controllers
never read ``Measurement.x_true``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from agc_rt.control import lugre
from agc_rt.control.adaptation import clip, projected_step
from agc_rt.control.filters import eso_gains, eso_step
from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_sqrt = math.sqrt
_isfinite = math.isfinite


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

    def __post_init__(self) -> None:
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
@dataclass(frozen=True, slots=True)
class ArcState:
    """All memory of the ARC between cycles."""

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
                        meas.omega if _isfinite(meas.omega) else 0.0, 0.0)

    # -- one cycle --------------------------------------------------------------------------------
    def update(self, state: ArcState, meas: Measurement, ref: Reference,
               dt: float) -> Step[ArcState]:
        """One control step (docs/controllers.md 2.6). Pure; never raises for numeric reasons."""
        c = self.config
        p = self.model
        if not 0.0 < dt < 1.0:
            dt = self.dt
        y = meas.x
        if not _isfinite(y + meas.p_a + meas.p_b + ref.x + ref.v + ref.a + ref.j):
            # keep the memory; a non-finite command makes the supervisor trip
            return Step(state, Command(math.nan), dict.fromkeys(self.diag_fields, math.nan))

        # 1. velocity (and acceleration) from the measured position (+ the pump speed)
        xh, vh, ah = eso_step(state.xh, state.vh, state.ah, y, self._eso, dt)
        x1 = y
        x2 = vh
        vbw = state.vbw
        if self._vb_a and _isfinite(meas.omega):
            # quasi-static share of the pump flow that moves the piston against the mill spring;
            # chamber 1 only: chamber 2 sits at the accumulator (check valve) pressure
            kh1 = p.beta_e * p.A1 * p.A1 / (p.V01 + p.A1 * x1)
            share = kh1 / (kh1 + p.Ks)
            if self._preset_r:
                q_leak = p.C_ip * (meas.p_a - p.p_acc) + p.C_ic * (meas.p_a - meas.p_b)
            else:
                q_leak = p.C_t * (meas.p_a - meas.p_b)
            # trapezoid: the pump volume over the period (the end sample alone leads by T/2)
            v_pump = share * (p.Dp * 0.5 * (meas.omega + state.n_prev) - q_leak) / p.A1
            vbw += self._vb_a * (vh - v_pump - vbw)
            # the ESO's content above the blend frequency is replaced by the pump's in
            # proportion to how well the pump speed predicts the piston (all of it, open gap)
            x2 = vh + share ** self._vb_exp * (v_pump + vbw - vh)

        # 2. force, volumes, g3 and f3 (desired compensation: K_h xd' + leakage)
        A1, A2, m = p.A1, p.A2, p.m
        x3 = A1 * meas.p_a - A2 * meas.p_b
        V1 = p.V01 + A1 * x1
        V2 = p.V02 + A2 * (p.L - x1)
        if self._preset_r:
            kh = p.beta_e * A1 * A1 / V1
            g3 = p.beta_e * p.Dp * A1 / V1
            leak = p.beta_e * A1 / V1 * (p.C_ip * (meas.p_a - p.p_acc) + p.C_ic * (meas.p_a - meas.p_b))
        else:
            kh = p.beta_e * (A1 * A1 / V1 + A2 * A2 / V2)
            g3 = p.beta_e * p.Dp * (A1 / V1 + A2 / V2)
            leak = p.beta_e * (A1 / V1 + A2 / V2) * p.C_t * (meas.p_a - meas.p_b)
        f3 = kh * (ref.v if c.dc_f3 else x2) + leak

        # 3. errors
        k1 = c.k1
        kI = self._kI
        e1 = x1 - ref.x
        ie1 = state.ie1
        e2 = x2 - ref.v + k1 * e1 + kI * ie1

        # 4. friction regressor, alpha2 and its partial derivatives
        lg = self._lg
        dc_fr = self._dc_friction
        v_fr = ref.v if dc_fr else x2
        s = lugre.s_rate(v_fr, lg, c.v_eps)
        ds = lugre.s_rate_prime(v_fr, lg, c.v_eps)
        z1, z2 = state.z1, state.z2
        th1, th2, th3, th4 = state.th1, state.th2, state.th3, state.th4
        phi2 = -s * z2
        f_fric = th1 * z1 + th2 * phi2 + th3 * v_fr
        spring = p.Ks * ((ref.x if c.dc_spring else x1) - p.x_ref)
        alpha2a = spring + f_fric + th4 + m * (ref.a - k1 * (x2 - ref.v) - kI * e1)
        if c.robust == "smooth":
            k2s2, k3s2 = self._smooth_gains(s, x2)
        else:
            k2s2, k3s2 = c.k2s2, c.k3s2
        k2 = c.k2s1 + k2s2
        alpha2s1 = -c.k2s1 * e2
        alpha2s2 = -k2s2 * e2
        alpha2 = alpha2a + alpha2s1 + alpha2s2
        e3 = x3 - alpha2

        da_dt = m * ref.j + (m * k1 + k2) * ref.a + (k1 * k2 + m * kI) * ref.v
        da_dx1 = -k1 * k2 - m * kI
        if c.dc_spring:
            da_dt += p.Ks * ref.v
        else:
            da_dx1 += p.Ks
        if dc_fr:
            # the regressor moves with the reference: d/dt of th3 xd' and of -th2 s(xd') z2
            da_dt += (th3 - th2 * ds * z2) * ref.a
            da_dx2 = -m * k1 - k2
        else:
            da_dx2 = -th2 * ds * z2 + th3 - m * k1 - k2
        if self._accel == "model":
            x2dot_hat = (x3 - p.Ks * (x1 - p.x_ref) - f_fric - th4) / m
        elif self._accel == "eso":
            x2dot_hat = ah
        else:
            x2dot_hat = ref.a

        # 5. adaptation signal, observers (exact exponential step), parameter rates
        cc = e2 - c.w3 * da_dx2 * e3 / m
        zm = self._z_max
        z1n = clip(lugre.relax_exact(z1, v_fr - c.gamma1 * cc, s, dt), -zm, zm)
        z2n = clip(lugre.relax_exact(z2, v_fr + c.gamma2 * s * cc, s, dt), -zm, zm)
        z1dot = (z1n - z1) / dt
        z2dot = (z2n - z2) / dt
        G = c.Gamma
        lo, hi = self._lo, self._hi
        th1n, r1 = projected_step(th1, -G[0] * z1 * cc, dt, lo[0], hi[0])
        th2n, r2 = projected_step(th2, -G[1] * phi2 * cc, dt, lo[1], hi[1])
        th3n, r3 = projected_step(th3, -G[2] * v_fr * cc, dt, lo[2], hi[2])
        th4n, r4 = projected_step(th4, -G[3] * cc, dt, lo[3], hi[3])

        # 6. control: model compensation + linear + robust (+ flow-domain P+I on e1)
        alpha2c_base = (da_dt + da_dx1 * x2 + da_dx2 * x2dot_hat + z1 * r1 + phi2 * r2
                        + v_fr * r3 + th1 * z1dot - th2 * s * z2dot - k2 * kI * e1)
        u_s1 = -c.k3s1 * e3 / g3
        u_s2 = -k3s2 * e3 / g3
        u_flow = -self._qa * (self._kp_flow * e1 + self._ki_flow * ie1)
        alpha2c_dot = alpha2c_base + r4
        u_a = (f3 + alpha2c_dot) / g3
        u = u_a + u_s1 + u_s2 + u_flow
        ie1n = ie1 + dt * e1
        saturated = not -c.u_max <= u <= c.u_max
        if saturated:
            # anti-windup: freeze the integral-like states (dn, int e1) for this sample
            th4n, ie1n = th4, ie1
            alpha2c_dot = alpha2c_base
            u_a = (f3 + alpha2c_dot) / g3
            u = u_a + u_s1 + u_s2 + u_flow
            u = c.u_max if u > c.u_max else (-c.u_max if u < -c.u_max else u)
            if u != u:
                u = 0.0

        new = ArcState(xh, vh, ah, th1n, th2n, th3n, th4n, z1n, z2n, ie1n, saturated,
                       meas.omega if _isfinite(meas.omega) else state.n_prev, vbw)
        diag = {
            "e1": e1, "e2": e2, "e3": e3, "c": cc, "alpha2": alpha2, "alpha2a": alpha2a,
            "alpha2s1": alpha2s1, "alpha2s2": alpha2s2, "alpha2c_dot": alpha2c_dot,
            "dalpha2_dx2": da_dx2, "x2_hat": x2, "a_hat": ah, "x3": x3, "f3": f3, "g3": g3,
            "u_a": u_a, "u_s1": u_s1, "u_s2": u_s2, "u_flow": u_flow, "u": u,
            "saturated": 1.0 if saturated else 0.0, "theta_hat1": th1n, "theta_hat2": th2n,
            "theta_hat3": th3n, "theta_hat4": th4n, "z_hat1": z1n, "z_hat2": z2n,
            "F_fric_hat": f_fric, "v_blend": vbw,
        }
        return Step(new, Command(u), diag)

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
