"""Adaptive robust control (ARC) with LuGre friction compensation for the pump-driven AGC cylinder.

Design (docs/controllers.md sec. 2 states it in full, with the corrections to the paper)::

    model    x1' = x2,   m x2' = x3 - Ks (x1 - x_ref) - th1 z + th2 s(x2) z - th3 x2 - th4 - d~
             z' = x2 - s(x2) z,      x3 = A1 P1 - A2 P2,      x3' = g3 u - f3
    theta    = [sigma0, sigma1, sigma1 + sigma2, dn]          s(v) = |v|_eps / g(v)
    errors   e1 = x1 - xd,  e2 = x2 - xd' + k1 e1 (+ kI int e1),  e3 = x3 - alpha2
    step 1   alpha2 = Ks (xd - x_ref) + th^T phi + m x2eq' - k2 e2,   phi = [z1, -s z2, x2, 1]
    step 2   u = (f3(xd') + alpha2c' - k3 e3) / g3,   alpha2c' the computable part of alpha2'
    adapt    th' = Proj(-Gamma phi c),  z1' = Proj(x2 - s z1 - gamma1 c),  z2' = Proj(x2 - s z2 + gamma2 s c)
             c = e2 - w3 (1/m) (d alpha2/d x2) e3

Two controllers share the law (:class:`_ArcLaw`):

* :class:`ArcLugrePaperController` (kind ``arc_lugre_paper``): the published design as corrected
  in docs/controllers.md sec. 2, with its defaults (kinematic ESO at 400 rad/s, desired
  compensation of f3 and of the mill spring, linear robust terms, w3 = 0).
* :class:`ArcLugreController` (kind ``arc_lugre``): the same law plus the measures found to make it
  win (docs/controllers.md sec. 2.9), each behind a config switch.

Everything per cycle is plain floats and ``math`` (the update budget is ~30 us in CPython).
The controllers never read ``Measurement.x_true``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

from agc_rt.control import lugre
from agc_rt.control.adaptation import clip, projected_step
from agc_rt.control.filters import bias_observer_gains, bias_observer_step, eso_gains, eso_step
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


@dataclass(frozen=True, slots=True)
class ArcConfig:
    """Gains and bounds of the published (corrected) ARC-LuGre. Defaults: docs/controllers.md 2.6."""

    k1: float = 40.0  #: [1/s] position error gain (e2 = e1' + k1 e1)
    k2s1: float = 2.0e5  #: [N s/m] linear stabilising gain on e2
    k2s2: float = 0.0  #: [N s/m] linear robust gain on e2 (robust: linear)
    k3s1: float = 150.0  #: [1/s] linear stabilising gain on the force error e3
    k3s2: float = 0.0  #: [1/s] linear robust gain on e3 (robust: linear)
    robust: Literal["linear", "smooth"] = "linear"  #: robust terms: -k e, or -(h^2/(4 eps)) e
    eps2: float = 1.0  #: [N m/s] smooth robust term accuracy, step 1
    eps3: float = 1.0e3  #: [N^2/s] smooth robust term accuracy, step 2
    delta_d: float = 1.0e4  #: [N] bound on the lumped disturbance d~ (smooth robust terms)
    delta_f3: float = 1.0e6  #: [N/s] bound on unmodelled x3 dynamics (smooth robust terms)
    w3: float = 0.0  #: [m^2/(N^2 s^2)]... weight of e3 in the adaptation signal c (0 = practical)
    gamma1: float = 0.1  #: [-] observer 1 correction gain
    gamma2: float = 0.1  #: [-] observer 2 correction gain
    #: adaptation gains for [sigma0, sigma1, sigma1 + sigma2, dn]
    Gamma: tuple[float, float, float, float] = (1.0e17, 1.0e11, 1.0e11, 1.0e9)
    #: lower bounds of [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model
    theta_min: tuple[float, float, float] = (0.3, 0.0, 0.0)
    #: upper bounds of [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model
    theta_max: tuple[float, float, float] = (3.0, 5.0, 5.0)
    dn_bounds: tuple[float, float] = (-3.0e6, 3.0e6)  #: [N] bounds of the constant load dn
    #: initial [sigma0, sigma1, sigma1 + sigma2] as factors of the nominal model (dn starts at the
    #: measured static force, bumpless)
    theta0: tuple[float, float, float] = (1.0, 1.0, 1.0)
    eso_omega: float = 400.0  #: [rad/s] bandwidth of the velocity ESO
    v_eps: float = 1.0e-6  #: [m/s] smoothing of |v| in s(v)
    dc_f3: bool = True  #: desired compensation: f3 uses xd' instead of the velocity estimate
    dc_spring: bool = True  #: desired compensation: Ks (xd - x_ref) instead of Ks (x1 - x_ref)
    u_max: float = 300.0  #: [rad/s] command saturation (anti-windup freezes dn and integrals)

    def __post_init__(self) -> None:
        for name in ("k1", "k2s1", "k3s1", "eso_omega", "v_eps", "u_max", "eps2", "eps3"):
            v = getattr(self, name)
            _check(_isfinite(v) and v > 0.0, name, "must be a finite number > 0", v)
        for name in ("k2s2", "k3s2", "delta_d", "delta_f3", "w3", "gamma1", "gamma2"):
            v = getattr(self, name)
            _check(_isfinite(v) and v >= 0.0, name, "must be a finite number >= 0", v)
        _check(all(_isfinite(g) and g >= 0.0 for g in self.Gamma), "Gamma",
               "entries must be finite numbers >= 0", self.Gamma)
        for j, (lo, hi, t0) in enumerate(zip(self.theta_min, self.theta_max, self.theta0)):
            _check(_isfinite(lo) and _isfinite(hi) and 0.0 <= lo <= hi, f"theta_max[{j}]",
                   f"must be finite and >= theta_min[{j}] = {lo} >= 0", hi)
            _check(lo <= t0 <= hi, f"theta0[{j}]", f"must lie in [{lo}, {hi}]", t0)
        _check(self.theta_min[0] > 0.0, "theta_min[0]", "sigma0's lower bound must be > 0",
               self.theta_min[0])
        lo, hi = self.dn_bounds
        _check(_isfinite(lo) and _isfinite(hi) and lo < hi, "dn_bounds", "must be finite, lo < hi",
               self.dn_bounds)


@dataclass(frozen=True, slots=True)
class ArcPlusConfig(ArcConfig):
    """The published law plus the measures that make it win (docs/controllers.md sec. 2.9).

    Defaults are the tuned values (configs/controller/arc_lugre.yaml carries the same numbers).
    """

    kI: float = 0.0  #: [1/s^2] integral term of the first surface, e2 = e1' + k1 e1 + kI int e1
    dc_friction: bool = False  #: full desired compensation: friction regressor on xd'
    #: the acceleration that multiplies d alpha2/d x2 in alpha2c': the model's force balance
    #: (published), the ESO's estimate, or the desired xd''
    accel_source: Literal["model", "eso", "desired"] = "model"
    #: velocity (and position) source: the kinematic ESO on the measured position (published), or
    #: the flow observer: pump displacement from the measured motor speed, minus leakage and
    #: oil compression from the measured pressures, corrected by the measured position at
    #: ``flow_omega`` with a velocity-bias state (docs/controllers.md 2.9)
    velocity: Literal["eso", "flow"] = "eso"
    flow_omega: float = 20.0  #: [rad/s] bandwidth of the flow observer's position correction
    flow_position: bool = True  #: with velocity: flow, use the observer's position for e1
    #: force-disturbance observer: the load force not explained by the model,
    #: d = x3 - Ks (x1 - x_ref) - F_fric_hat - m xd'', low-passed at ``dob_omega``; its rate
    #: is fed forward as the compression flow that keeps the position (d'/g3) times ``dob_gain``
    dob_gain: float = 0.0
    dob_omega: float = 100.0  #: [rad/s] bandwidth of the disturbance observer
    kp_flow: float = 0.0  #: [1/s] flow-domain proportional gain on e1: u -= (A1/Dp) kp_flow e1
    ki_flow: float = 0.0  #: [1/s^2] flow-domain integral gain: u -= (A1/Dp) ki_flow int e1

    def __post_init__(self) -> None:
        ArcConfig.__post_init__(self)
        _check(_isfinite(self.kI) and self.kI >= 0.0, "kI", "must be a finite number >= 0", self.kI)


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
    ie1: float  #: [m s] integral of e1 (kI > 0)
    xf: float  #: [m] flow observer position
    bf: float  #: [m/s] flow observer velocity bias (leakage and displacement errors)
    w_prev: float  #: [rad/s] motor speed of the previous sample
    p1_prev: float  #: [Pa] chamber 1 pressure of the previous sample
    p2_prev: float  #: [Pa] chamber 2 pressure of the previous sample
    d_hat: float  #: [N] low-passed load force not explained by the model (disturbance observer)
    saturated: bool  #: the last command was clipped at u_max


DIAG_FIELDS: tuple[str, ...] = (
    "e1", "e2", "e3", "c", "alpha2", "alpha2a", "alpha2s1", "alpha2s2", "alpha2c_dot",
    "dalpha2_dx2", "x2_hat", "a_hat", "x3", "f3", "g3", "u_a", "u_s1", "u_s2", "u", "saturated",
    "theta_hat1", "theta_hat2", "theta_hat3", "theta_hat4", "z_hat1", "z_hat2", "F_fric_hat",
)


# ---- the law ----------------------------------------------------------------------------------
class _ArcLaw:
    """The shared ARC-LuGre law; subclasses only choose the Config class."""

    Config: type[ArcConfig] = ArcConfig
    diag_fields: tuple[str, ...] = DIAG_FIELDS

    def __init__(self, config: ArcConfig, model: CylinderParams, dt: float) -> None:
        if not isinstance(config, ArcConfig):
            raise ConfigError(f"controller: expected a {self.Config.__name__}, got {config!r}")
        if not (_isfinite(dt) and dt > 0.0):
            raise ConfigError(f"loop.rate_hz: the control period must be > 0 s, got {dt!r}")
        self.config = config
        self.model = model
        self.dt = dt
        c = config
        p = model
        self._eso = eso_gains(c.eso_omega, dt)
        # LuGre shape (alpha0, alpha1, vs, lambda) from the nominal model; multipliers adapted
        self._lg = lugre.LugreParams.from_cylinder(p)
        nom = (p.sigma0, p.sigma1, p.sigma1 + p.sigma2)
        self._lo = tuple(f * n for f, n in zip(c.theta_min, nom)) + (c.dn_bounds[0],)
        self._hi = tuple(f * n for f, n in zip(c.theta_max, nom)) + (c.dn_bounds[1],)
        self._th0 = tuple(f * n for f, n in zip(c.theta0, nom))
        self._z_max = p.z_max
        self._preset_r = p.preset == "R"
        extra = c if isinstance(c, ArcPlusConfig) else ArcPlusConfig()
        self._kI = extra.kI if isinstance(c, ArcPlusConfig) else 0.0
        self._dc_friction = extra.dc_friction if isinstance(c, ArcPlusConfig) else False
        self._accel = extra.accel_source if isinstance(c, ArcPlusConfig) else "model"
        self._kp_flow = extra.kp_flow if isinstance(c, ArcPlusConfig) else 0.0
        self._ki_flow = extra.ki_flow if isinstance(c, ArcPlusConfig) else 0.0
        self._qa = p.A1 / p.Dp
        self._dob_gain = extra.dob_gain if isinstance(c, ArcPlusConfig) else 0.0
        self._dob_a = math.exp(-extra.dob_omega * dt) if isinstance(c, ArcPlusConfig) else 0.0
        self._flow = extra.velocity == "flow" if isinstance(c, ArcPlusConfig) else False
        self._flow_pos = self._flow and extra.flow_position
        if self._flow:
            self._fo = bias_observer_gains(extra.flow_omega, dt)

    # -- helpers --------------------------------------------------------------------------------
    def _static_force(self, meas: Measurement, ref: Reference) -> float:
        p = self.model
        x3 = p.A1 * meas.p_a - p.A2 * meas.p_b
        x_spring = ref.x if self.config.dc_spring else meas.x
        return x3 - p.Ks * (x_spring - p.x_ref)

    def reset(self, meas: Measurement, ref: Reference) -> ArcState:
        """Bumpless start: ESO at (x_m, 0, 0), z_hat = 0, dn_hat = the measured static force."""
        lo4, hi4 = self._lo[3], self._hi[3]
        th4 = self._static_force(meas, ref) if _isfinite(meas.p_a + meas.p_b + meas.x) else 0.0
        x0 = meas.x if _isfinite(meas.x) else ref.x
        # flow observer: at rest the pump speed feeds the leakage; the bias takes the model's error
        w0 = meas.omega if _isfinite(meas.omega) else 0.0
        b0 = -self._pump_velocity(w0, meas.p_a, meas.p_b, x0) if _isfinite(meas.p_a + meas.p_b) else 0.0
        return ArcState(x0, 0.0, 0.0, self._th0[0], self._th0[1], self._th0[2], clip(th4, lo4, hi4),
                        0.0, 0.0, 0.0, x0, b0, w0, meas.p_a, meas.p_b, th4, False)

    def _leak(self, p1: float, p2: float) -> float:
        """[m^3/s] modelled leakage out of the pump-cylinder path."""
        p = self.model
        if self._preset_r:
            return p.C_ip * (p1 - p.p_acc) + p.C_ic * (p1 - p2) + p.C_ec * p1
        return p.C_t * (p1 - p2)

    def _pump_velocity(self, w: float, p1: float, p2: float, x: float) -> float:
        """[m/s] piston speed the net pump flow would give with incompressible oil."""
        p = self.model
        return (p.Dp * w - self._leak(p1, p2)) / p.A1

    def _flow_displacement(self, state: ArcState, meas: Measurement, dt: float) -> float:
        """[m] piston travel over the last step from continuity: pump volume - leakage - compression.

        Preset S combines both chambers' continuity equations with weights that minimise the
        pressure-noise gain; preset R uses chamber 1 only.
        """
        p = self.model
        A1, A2 = p.A1, p.A2
        V1 = p.V01 + A1 * state.xf
        V2 = p.V02 + A2 * (p.L - state.xf)
        q = p.Dp * 0.5 * (meas.omega + state.w_prev) * dt \
            - 0.5 * (self._leak(meas.p_a, meas.p_b) + self._leak(state.p1_prev, state.p2_prev)) * dt
        d1 = (meas.p_a - state.p1_prev) / p.beta_e
        if self._preset_r:
            return (q - V1 * d1) / A1
        d2 = (meas.p_b - state.p2_prev) / p.beta_e
        w1 = (A1 / V1) ** 2
        w2 = (A2 / V2) ** 2
        return (w1 * (q - V1 * d1) / A1 + w2 * (q + V2 * d2) / A2) / (w1 + w2)

    # -- one cycle --------------------------------------------------------------------------------
    def update(self, state: ArcState, meas: Measurement, ref: Reference,
               dt: float) -> Step[ArcState]:
        """One control step (docs/controllers.md 2.6). Pure; never raises for numeric reasons."""
        c = self.config
        p = self.model
        if not (dt > 0.0 and dt < 1.0):
            dt = self.dt
        y = meas.x
        if not _isfinite(y + meas.p_a + meas.p_b + ref.x + ref.v + ref.a + ref.j):
            return Step(state, Command(math.nan), self._nan_diag())

        # 1. velocity (and acceleration) from position
        xh, vh, ah = eso_step(state.xh, state.vh, state.ah, y, self._eso, dt)
        x1 = y
        x2 = vh
        xf, bf = state.xf, state.bf
        if self._flow and _isfinite(meas.omega):
            dxf = self._flow_displacement(state, meas, dt)
            xf, bf = bias_observer_step(xf, bf, y, dxf, self._fo, dt)
            x2 = dxf / dt + bf
            if self._flow_pos:
                x1 = xf

        # 2. force, volumes, g3, f3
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
        v_fr = ref.v if self._dc_friction else x2
        s = lugre.s_rate(v_fr, lg, c.v_eps)
        ds = lugre.s_rate_prime(v_fr, lg, c.v_eps) if not self._dc_friction else 0.0
        z1, z2 = state.z1, state.z2
        th1, th2, th3, th4 = state.th1, state.th2, state.th3, state.th4
        phi2 = -s * z2
        f_fric = th1 * z1 + th2 * phi2 + th3 * v_fr
        x_spring = ref.x if c.dc_spring else x1
        spring = p.Ks * (x_spring - p.x_ref)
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
        if self._dc_friction:
            da_dx2 = -m * k1 - k2
            # the regressor moves with the reference: d/dt of th3 xd' and of s(xd') z2
            da_dt += th3 * ref.a - th2 * lugre.s_rate_prime(ref.v, lg, c.v_eps) * ref.a * z2
        else:
            da_dx2 = -th2 * ds * z2 + th3 - m * k1 - k2
        da_die1 = -k2 * kI
        if self._accel == "model":
            x2dot_hat = (x3 - p.Ks * (x1 - p.x_ref) - f_fric - th4) / m
        elif self._accel == "eso":
            x2dot_hat = ah
        else:
            x2dot_hat = ref.a

        # 5. adaptation signal, observers, parameter rates
        cc = e2 - c.w3 * da_dx2 * e3 / m
        zm = self._z_max
        # the observers run on the same velocity as the regressor (xd' under full desired
        # compensation, so the friction prediction carries no velocity-estimate noise)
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

        # 6. control
        base = (da_dt + da_dx1 * x2 + da_dx2 * x2dot_hat + z1 * r1 + phi2 * r2 + v_fr * r3
                + th1 * z1dot - th2 * s * z2dot)
        k3s1 = c.k3s1
        u_s1 = -k3s1 * e3 / g3
        u_s2 = -k3s2 * e3 / g3
        ie1n = ie1 + dt * e1
        d_hat = state.d_hat
        if self._dob_gain:
            raw = x3 - p.Ks * (x1 - p.x_ref) - f_fric - m * ref.a
            d_new = raw + (d_hat - raw) * self._dob_a
            u_s1 += self._dob_gain * (d_new - d_hat) / (dt * g3)
            d_hat = d_new
        alpha2c_dot = base + r4 + da_die1 * e1
        u_a = (f3 + alpha2c_dot) / g3
        u_s1 -= self._qa * (self._kp_flow * e1 + self._ki_flow * ie1)
        u = u_a + u_s1 + u_s2
        saturated = not (-c.u_max <= u <= c.u_max)
        if saturated:
            # anti-windup: freeze the integral-like states (dn, int e1) this sample
            th4n, r4, ie1n = th4, 0.0, ie1
            alpha2c_dot = base + da_die1 * e1
            u_a = (f3 + alpha2c_dot) / g3
            u = u_a + u_s1 + u_s2
            u = c.u_max if u > c.u_max else (-c.u_max if u < -c.u_max else u)
            if u != u:
                u = 0.0

        new = ArcState(xh, vh, ah, th1n, th2n, th3n, th4n, z1n, z2n, ie1n, xf, bf, meas.omega,
                       meas.p_a, meas.p_b, d_hat, saturated)
        diag = {
            "e1": e1, "e2": e2, "e3": e3, "c": cc, "alpha2": alpha2, "alpha2a": alpha2a,
            "alpha2s1": alpha2s1, "alpha2s2": alpha2s2, "alpha2c_dot": alpha2c_dot,
            "dalpha2_dx2": da_dx2, "x2_hat": x2, "a_hat": ah, "x3": x3, "f3": f3, "g3": g3,
            "u_a": u_a, "u_s1": u_s1, "u_s2": u_s2, "u": u, "saturated": 1.0 if saturated else 0.0,
            "theta_hat1": th1n, "theta_hat2": th2n, "theta_hat3": th3n, "theta_hat4": th4n,
            "z_hat1": z1n, "z_hat2": z2n, "F_fric_hat": f_fric,
        }
        return Step(new, Command(u), diag)

    def _smooth_gains(self, s: float, x2: float) -> tuple[float, float]:
        """h^2/(4 eps) robust gains (docs/controllers.md 2.5), with |z~| <= 2 z_max."""
        c = self.config
        lo, hi = self._lo, self._hi
        zm = self._z_max
        span = _sqrt(sum((h - l) ** 2 for h, l in zip(hi, lo)))
        phi_norm = _sqrt(zm * zm + (s * zm) ** 2 + x2 * x2 + 1.0)
        h2 = span * phi_norm + hi[0] * 2.0 * zm + hi[1] * s * 2.0 * zm + c.delta_d
        k2s2 = h2 * h2 / (4.0 * c.eps2)
        gain_x2 = (self.model.m * c.k1 + c.k2s1 + k2s2 + hi[2]) / self.model.m
        h3 = gain_x2 * h2 + c.delta_f3
        return k2s2, h3 * h3 / (4.0 * c.eps3)

    def _nan_diag(self) -> dict[str, float]:
        return {k: math.nan for k in self.diag_fields}


class ArcLugrePaperController(_ArcLaw):
    """The published ARC-LuGre (Wang et al. 2023), as corrected in docs/controllers.md sec. 2."""

    Config = ArcConfig

    def __init__(self, config: ArcConfig, model: CylinderParams, dt: float) -> None:
        if isinstance(config, ArcPlusConfig):
            raise ConfigError("controller: arc_lugre_paper takes the published design's keys only")
        super().__init__(config, model, dt)


class ArcLugreController(_ArcLaw):
    """The best ARC-LuGre we have: the published law plus the measures of sec. 2.9."""

    Config = ArcPlusConfig

    def __init__(self, config: ArcPlusConfig, model: CylinderParams, dt: float) -> None:
        if not isinstance(config, ArcPlusConfig):
            raise ConfigError(f"controller: expected an ArcPlusConfig, got {type(config).__name__}")
        super().__init__(config, model, dt)


def config_fields(cls: type) -> tuple[str, ...]:
    """The config keys of a controller class (for docs and tools)."""
    return tuple(f.name for f in fields(cls.Config))
