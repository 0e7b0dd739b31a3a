"""Baseline PID: position error -> motor speed command (docs/controllers.md sec. 4 and 5).

    e   = x_d - x_m
    D_k = (D_{k-1} + N (e_k - e_{k-1})) / (1 + N T)          filtered derivative [m/s]
    u   = k_ff (A1/Dp) x_d' + Kp e + Ki I + Kd D + n_fric     [rad/s]
    I  += T e   only while u is not saturated                  conditional-integration anti-windup

The loop is about Kq/s with Kq = Dp/A1 [m/rad], so a crossover wc gives Kp = wc/Kq and, with
Ti = 4/wc, Ki = Kp/Ti. ``k_ff = 1`` adds the flow feed-forward; ``k_ff = 0`` is the "traditional"
PID. The optional friction feed-forward is the compressibility flow that builds the friction
force F_ff = kc Fc tanh(x_d'/v_eps) + sigma2 x_d' in the chambers: n_fric = dF_ff/dt / g3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference


@dataclass(frozen=True, slots=True)
class PidState:
    e_prev: float  #: [m] previous error
    d: float  #: [m/s] filtered error derivative
    i: float  #: [m s] error integral
    f_ff_prev: float  #: [N] previous friction feed-forward force


@dataclass(frozen=True, slots=True)
class PidConfig:
    wc: float = 40.0  #: [rad/s] design crossover (sets Kp and Ki unless given)
    kp: float | None = None  #: [(rad/s)/m]; default wc/Kq
    ki: float | None = None  #: [(rad/s)/(m s)]; default Kp wc/4
    kd: float = 0.0  #: [(rad/s)/(m/s)]
    n_filter: float = 200.0  #: [rad/s] derivative filter bandwidth N
    k_ff: float = 1.0  #: [-] flow feed-forward weight (0 = traditional PID)
    friction_ff: bool = False  #: add the friction feed-forward flow
    kc: float = 0.8  #: [-] share of Coulomb friction in the feed-forward
    v_eps: float = 2.0e-4  #: [m/s] tanh smoothing of sgn(x_d')
    u_max: float | None = None  #: [rad/s] saturation for anti-windup; default model.n_max

    def __post_init__(self) -> None:
        for name in ("wc", "n_filter", "v_eps"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"controller.{name}: must be > 0, got {getattr(self, name)}")
        for name in ("kp", "ki", "u_max"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ConfigError(f"controller.{name}: must be >= 0, got {value}")
        if self.kd < 0 or self.k_ff < 0:
            raise ConfigError("controller.kd/k_ff: must be >= 0")


class PidController:
    """The baseline PID (PID-A), behind the :class:`~agc_rt.interfaces.Controller` protocol."""

    Config = PidConfig
    diag_fields = ("e", "u_p", "u_i", "u_d", "u_ff", "u_fric", "integral", "saturated")

    def __init__(self, config: PidConfig, model: CylinderParams, dt: float) -> None:
        self.cfg = config
        self.model = model
        kq = model.Dp / model.A1
        self.kp = config.kp if config.kp is not None else config.wc / kq
        self.ki = config.ki if config.ki is not None else self.kp * config.wc / 4.0
        self.ff_gain = config.k_ff * model.A1 / model.Dp
        self.u_max = config.u_max if config.u_max is not None else model.n_max

    def _friction_ff(self, v_d: float) -> float:
        m = self.model
        return self.cfg.kc * m.Fc * math.tanh(v_d / self.cfg.v_eps) + m.sigma2 * v_d

    def _g3(self, x: float) -> float:
        m = self.model
        v1, v2 = m.volumes(x)
        return m.beta_e * m.Dp * (m.A1 / v1 + (0.0 if m.preset == "R" else m.A2 / v2))

    def retuned(self, old: PidController, state: PidState) -> PidState:
        """Bumpless gain change (:class:`~agc_rt.interfaces.Retunable`): the integral is rescaled
        so that the command on the last error is unchanged,
        ``ki' I' = ki I + (kp - kp') e + (kd - kd') D`` (``I`` kept when ``ki' = 0``)."""
        if self.ki <= 0.0:
            return state
        i = (old.ki * state.i + (old.kp - self.kp) * state.e_prev
             + (old.cfg.kd - self.cfg.kd) * state.d) / self.ki
        return PidState(state.e_prev, state.d, i, state.f_ff_prev)

    def reset(self, meas: Measurement, ref: Reference) -> PidState:
        # bumpless: the integral starts at the speed that feeds the leakage at this load
        dp = meas.p_a - (self.model.p_acc if self.model.preset == "R" else meas.p_b)
        n_hold = self.model.C_t * dp / self.model.Dp
        i0 = n_hold / self.ki if self.ki > 0 else 0.0
        if not math.isfinite(i0):
            i0 = 0.0
        return PidState(e_prev=ref.x - meas.x, d=0.0, i=i0, f_ff_prev=self._friction_ff(ref.v))

    def update(self, state: PidState, meas: Measurement, ref: Reference, dt: float) -> Step[PidState]:
        cfg = self.cfg
        e = ref.x - meas.x
        d = (state.d + cfg.n_filter * (e - state.e_prev)) / (1.0 + cfg.n_filter * dt)
        u_p = self.kp * e
        u_i = self.ki * state.i
        u_d = cfg.kd * d
        u_ff = self.ff_gain * ref.v
        f_ff = state.f_ff_prev
        u_fric = 0.0
        if cfg.friction_ff:
            f_ff = self._friction_ff(ref.v)
            u_fric = (f_ff - state.f_ff_prev) / (dt * self._g3(meas.x))
        u = u_ff + u_p + u_i + u_d + u_fric
        saturated = abs(u) > self.u_max
        integral = state.i
        # conditional integration: stop integrating while saturated in the direction of e
        if not saturated or (u > 0) != (e > 0):
            integral += dt * e
        if saturated:
            u = math.copysign(self.u_max, u)
        diag = {"e": e, "u_p": u_p, "u_i": u_i, "u_d": u_d, "u_ff": u_ff, "u_fric": u_fric,
                "integral": integral, "saturated": 1.0 if saturated else 0.0}
        return Step(PidState(e, d, integral, f_ff), Command(u), diag)
