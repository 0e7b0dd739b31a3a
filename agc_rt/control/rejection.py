"""Disturbance rejection for any controller: a load-force observer feeding forward through the flow
equation, and adaptive harmonic compensation at the roll-speed frequencies.

Both act beside the controller they wrap (:class:`Rejecting`), so PID, fuzzy IMC and ARC get the
same features (a fair comparison). docs/controllers.md sec. 6 states the design and its figures.

**Load-force observer.** The force the nominal model does not explain, from the chamber pressures
and the position (force balance with the model's areas and mass; friction, at most Fs, is left in
the estimate)::

    F_raw = A1 p_a - A2 p_b - F_L0 - Ks (x - x_ref)                         [N]
    F_d   = Q F_raw - m Q s^2 x,   Q(s) = w_o^2/(s + w_o)^2                 (exact ZOH steps)

The rate of the estimate comes out of the filter's second state. Fed forward through the flow
equation, it is the pump speed that supplies the compression flow (and the leakage) of that load
change at a standing piston::

    n_ff = k_obs (dF_d/dt / g3(x) + C_t F_d /(A1 Dp)),   g3 = beta Dp (A1/V1 + A2/V2)  (R: A1/V1)

**Harmonic compensation.** The roll speed w (``Measurement.roll_speed``, the work roll) gives the
angle phi = int w dt and the component angles r_k phi (``harmonics``: turns per work-roll turn).
An LMS fit of the observer's estimate on a bias and the phasors e^{j r_k phi},

    c_k += 2 gamma T e e^{-j r_k phi},  e = F_d - b - sum Re(c_k e^{j r_k phi}),  |c_k| <= c_max

converges as e^{-gamma t} (time constant 1/gamma, i.e. r_k w/(2 pi gamma) turns of the component),
and its projection onto the disk |c_k| <= ``harm_max`` keeps it bounded whatever the roll speed
says. The fitted phasors describe Q F_d; divided by Q(j w_k) and advanced by the loop's delay
(one period plus the motor lag) they predict the true periodic force, whose rate feeds forward
through the same flow equation (replacing the observer's lagged view of that part). Without a
usable roll speed (NaN, or below ``roll_speed_min``) the harmonic part switches itself off, keeps
its phasors, and the loop reports the change as an event; it switches back on when the speed
returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_isfinite = math.isfinite
_ON_VALVE = 0.0  #: [Pa] chamber 2 at or below the accumulator pressure is on its check valve

#: diag keys the wrapper adds to its controller's
REJECTION_FIELDS: tuple[str, ...] = ("F_d_hat", "dF_d_hat", "u_obs", "u_harm", "harm_active",
                                     "harm_amp", "u_inner")


def _num(name: str, v: object, lo: float, strict: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and _isfinite(v) and (
        v > lo if strict else v >= lo)
    if not ok:
        raise ConfigError(f"controller.rejection.{name}: must be a finite number "
                          f"{'>' if strict else '>='} {lo}, got {v!r}")


@dataclass(frozen=True, slots=True)
class RejectionConfig:
    """``controller.rejection``: which features, and their rates and bounds."""

    observer: bool = False  #: feed the observed load's rate forward through the flow equation
    harmonic: bool = False  #: cancel the periodic force at ``harmonics`` of the roll speed
    obs_omega: float = 300.0  #: [rad/s] observer bandwidth (double pole): noise vs lag
    obs_gain: float = 1.0  #: [-] share of the observed flow fed forward
    #: [N/s] rates below this are not fed forward (pressure noise through the filter's rate is
    #: about 0.1 MN/s rms at 300 rad/s; a strip edge reaches 20 MN/s, eccentricity 0.1 MN/s)
    obs_deadband: float = 1.5e6
    #: [s] lead of the fed-forward rate (the loop's delay: one period + the motor lag; 0: none)
    obs_lead: float = 3.5e-3
    #: turns per work-roll turn of each periodic component (the stand's roll diameters and the
    #: harmonic orders; a scenario or site file gives them)
    harmonics: tuple[float, ...] = ()
    harm_rate: float = 0.5  #: [1/s] gamma: each phasor converges as exp(-gamma t)
    harm_max: float = 2.0e4  #: [N] bound of each component's amplitude (the projection's disk)
    roll_speed_min: float = 0.1  #: [rad/s] a smaller (or non-finite) roll speed counts as missing
    #: [s] phase lead of the harmonic prediction: the loop's delay (one period + the motor lag)
    harm_lead: float = 3.5e-3

    def __post_init__(self) -> None:
        _num("obs_omega", self.obs_omega, 0.0, strict=True)
        _num("obs_gain", self.obs_gain, 0.0)
        _num("obs_lead", self.obs_lead, 0.0)
        _num("obs_deadband", self.obs_deadband, 0.0)
        _num("harm_rate", self.harm_rate, 0.0, strict=True)
        _num("harm_max", self.harm_max, 0.0, strict=True)
        _num("roll_speed_min", self.roll_speed_min, 0.0)
        _num("harm_lead", self.harm_lead, 0.0)
        for j, r in enumerate(self.harmonics):
            _num(f"harmonics[{j}]", r, 0.0, strict=True)

    @property
    def active(self) -> bool:
        return self.observer or self.harmonic


class RejectionState(NamedTuple):
    """The wrapper's memory beside its controller's."""

    inner: Any  #: the wrapped controller's state
    f: float  #: [N] Q F_raw
    r: float  #: [N/s] its rate
    xf: float  #: [m] Q x
    vf: float  #: [m/s] its rate
    phi: float  #: [rad] work-roll angle, integrated from the measured speed
    bias: float  #: [N] the LMS fit's bias
    c: tuple[complex, ...]  #: [N] fitted phasors of Q F_d at the harmonics
    harm_active: bool  #: the harmonic part is on (a usable roll speed)


class Rejecting:
    """A controller with the rejection features added to its command (see the module doc)."""

    Config = RejectionConfig
    diag_fields_added = REJECTION_FIELDS  #: the keys it adds to its controller's diag

    def __init__(self, inner: Any, config: RejectionConfig, model: CylinderParams,
                 dt: float) -> None:
        if not (_isfinite(dt) and dt > 0.0):
            raise ConfigError(f"loop.rate_hz: the control period must be > 0 s, got {dt!r}")
        self.inner, self.config, self.model, self.dt = inner, config, model, dt
        self.diag_fields = tuple(inner.diag_fields) + REJECTION_FIELDS
        p = model
        self._preset_r = p.preset == "R"
        self._leak = p.C_t / (p.A1 * p.Dp)  # [rad/s per N] leakage speed per load force
        self._orders = config.harmonics if config.harmonic else ()
        if config.harmonic and not config.harmonics:
            raise ConfigError("controller.rejection.harmonics: the harmonic compensation needs the "
                              "components' turns per work-roll turn (the stand's geometry)")

    # -- the observer's exact step (critically damped double pole, ZOH input)
    def _q_step(self, y: float, yd: float, u: float, dt: float) -> tuple[float, float]:
        w = self.config.obs_omega
        e = math.exp(-w * dt)
        wt = w * dt
        d, dd = y - u, yd
        return (u + e * ((1.0 + wt) * d + dt * dd), e * (-w * w * dt * d + (1.0 - wt) * dd))

    def _g3(self, x: float, p_b: float) -> float:
        """[N/s per rad/s] force rate per pump speed. Chamber 2 counts only off its check valve:
        on the loaded mill it sits at the accumulator, and the pump compresses chamber 1 alone."""
        p = self.model
        v1 = p.V01 + p.A1 * x
        if self._preset_r or p_b <= p.p_acc + _ON_VALVE:
            return p.beta_e * p.Dp * p.A1 / v1
        return p.beta_e * p.Dp * (p.A1 / v1 + p.A2 / (p.V02 + p.A2 * (p.L - x)))

    def _f_raw(self, meas: Measurement) -> float:
        p = self.model
        return p.A1 * meas.p_a - p.A2 * meas.p_b - p.F_L0 - p.Ks * (meas.x - p.x_ref)

    def reset(self, meas: Measurement, ref: Reference) -> RejectionState:
        inner = self.inner.reset(meas, ref)
        f = self._f_raw(meas)
        if not _isfinite(f):
            f = 0.0
        x = meas.x if _isfinite(meas.x) else ref.x
        zeros = (0j,) * len(self._orders)
        return RejectionState(inner, f, 0.0, x, 0.0, 0.0, f, zeros, False)

    def update(self, state: RejectionState, meas: Measurement, ref: Reference,
               dt: float) -> Step[RejectionState]:
        step = self.inner.update(state.inner, meas, ref, dt)
        cfg = self.config
        if not 0.0 < dt < 1.0:
            dt = self.dt
        f_raw = self._f_raw(meas)
        u_in = step.command.omega
        if not (_isfinite(f_raw) and _isfinite(u_in)):
            diag = dict(step.diag)
            diag.update(dict.fromkeys(REJECTION_FIELDS, math.nan))
            return Step(state._replace(inner=step.state), step.command, diag)
        w_o = cfg.obs_omega
        # observer: Q F_raw and Q x (its acceleration is the filter's own, w^2 (x - xf) - 2 w vf)
        acc = w_o * w_o * (meas.x - state.xf) - 2.0 * w_o * state.vf
        f, r = self._q_step(state.f, state.r, f_raw, dt)
        r_dot = w_o * w_o * (f_raw - f) - 2.0 * w_o * r  # [N/s^2] the estimate's curvature
        xf, vf = self._q_step(state.xf, state.vf, meas.x, dt)
        m = self.model.m
        f_d = f - m * acc
        g3 = self._g3(meas.x, meas.p_b)

        # harmonic part: phasors of the components, LMS fit of the estimate, predicted force rate
        w_roll = meas.roll_speed
        usable = _isfinite(w_roll) and w_roll >= cfg.roll_speed_min
        phi, bias, cs = state.phi, state.bias, state.c
        h_rate_q = h_rate = 0.0
        amp = 0.0
        orders = self._orders
        if orders and usable:
            phi = phi + w_roll * dt
            y = bias
            rots = []
            for k, ratio in enumerate(orders):
                rot = complex(math.cos(ratio * phi), math.sin(ratio * phi))
                rots.append(rot)
                y += (cs[k] * rot).real
            err = f_d - y
            g = 2.0 * cfg.harm_rate * dt
            bias += 0.5 * g * err
            new_c = []
            for k, ratio in enumerate(orders):
                rot = rots[k]
                c = cs[k] + g * err * rot.conjugate()
                a = abs(c)
                if a > cfg.harm_max:  # projection onto the disk |c| <= harm_max
                    c *= cfg.harm_max / a
                new_c.append(c)
                wk = ratio * w_roll
                jw = complex(0.0, wk)
                q = (w_o / (jw + w_o)) ** 2  # the observer's view of this component
                lead = complex(math.cos(wk * cfg.harm_lead), math.sin(wk * cfg.harm_lead))
                h_rate_q += (jw * c * rot).real
                h_rate += (jw * c / q * rot * lead).real
                amp = max(amp, abs(c / q))
            cs = tuple(new_c)
        # the rate, led by the loop's delay (one period + the motor lag), through the flow equation
        rate = r + cfg.obs_lead * r_dot - h_rate_q
        db = cfg.obs_deadband
        rate -= db if rate > db else -db if rate < -db else rate  # the part beyond the deadband
        u_obs = cfg.obs_gain * (rate / g3 + self._leak * f_d) if cfg.observer else 0.0
        u_harm = h_rate / g3
        u = u_in + u_obs + u_harm
        new = RejectionState(step.state, f, r, xf, vf, phi, bias, cs, bool(orders) and usable)
        diag = dict(step.diag)
        diag.update({"F_d_hat": f_d, "dF_d_hat": r, "u_obs": u_obs, "u_harm": u_harm,
                     "harm_active": 1.0 if new.harm_active else 0.0, "harm_amp": amp,
                     "u_inner": u_in})
        return Step(new, Command(u, step.command.enable), diag)

    def events(self, old: RejectionState, new: RejectionState) -> list[tuple[str, str]]:
        """What the loop reports when the state changes: the harmonic part on or off."""
        if not self._orders or old.harm_active == new.harm_active:
            return []
        if new.harm_active:
            return [("rejection", "roll speed usable: harmonic compensation on")]
        return [("rejection", "roll speed missing or below "
                              f"{self.config.roll_speed_min} rad/s: harmonic compensation off")]
