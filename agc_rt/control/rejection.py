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

converges as e^{-gamma t} (time constant 1/gamma, i.e. w/(2 pi gamma) work-roll revolutions, while
gamma is small against the orders' separation; docs/controllers.md sec. 6.2 derives it),
and its projection onto the disk |c_k| <= ``harm_max`` keeps it bounded whatever the roll speed
says. The fitted phasors describe Q F_d; divided by Q(j w_k) and advanced by the loop's delay
(one period plus the motor lag) they predict the true periodic force, whose rate feeds forward
through the same flow equation (replacing the observer's lagged view of that part). Without a
usable roll speed (NaN, or outside [``roll_speed_min``, ``roll_speed_max``], or so fast that the highest
order would pass half the Nyquist frequency) the harmonic part switches itself off, keeps
its phasors, and the loop reports the change as an event; it switches back on when the speed
returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, cast

from agc_rt.control import harmonics
from agc_rt.errors import ConfigError
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_isfinite = math.isfinite
_ON_VALVE = 0.0  #: [Pa] chamber 2 at or below the accumulator pressure is on its check valve

#: diag keys the wrapper adds to its controller's
REJECTION_FIELDS: tuple[str, ...] = ("F_d_hat", "dF_d_hat", "u_obs", "u_harm", "harm_active",
                                     "harm_amp", "u_inner")


def _num(name: str, v: object, lo: float, strict: bool = False, hi: float = math.inf) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and _isfinite(v) and (
        v > lo if strict else v >= lo) and v <= hi
    if not ok:
        top = f" and <= {hi}" if hi < math.inf else ""
        raise ConfigError(f"controller.rejection.{name}: must be a finite number "
                          f"{'>' if strict else '>='} {lo}{top}, got {v!r}")


#: [s] the largest phase lead: the loop's delay is milliseconds; a lead of seconds predicts the
#: force from its curvature far ahead and drove the loop off (obs_lead 1e9: following-error trip)
MAX_LEAD = 1.0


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
    #: [s] lead of the fed-forward rate (about the loop's delay, one period + the motor lag: 3.5
    #: ms; 5 ms is what tools/tune.py --addon rejection picked for every kind; 0: none)
    obs_lead: float = 5.0e-3
    #: turns per work-roll turn of each periodic component (the stand's roll diameters and the
    #: harmonic orders; a scenario or site file gives them)
    harmonics: tuple[float, ...] = ()
    #: [1/s] gamma: each phasor converges as exp(-gamma t) (tools/tune.py --addon rejection
    #: picked 0.25 for every kind; it must stay well below the closest orders' separation)
    harm_rate: float = 0.25
    harm_max: float = 2.0e4  #: [N] bound of each component's amplitude (the projection's disk)
    roll_speed_min: float = 0.1  #: [rad/s] a smaller (or non-finite) roll speed counts as missing
    #: [rad/s] so does a larger one (no roll turns that fast: a damaged reading; at 1e300 the
    #: observer's view of a component underflows and the prediction would divide by zero)
    roll_speed_max: float = 1.0e3
    #: [s] phase lead of the harmonic prediction: the loop's delay (one period + the motor lag)
    harm_lead: float = 3.5e-3

    def __post_init__(self) -> None:
        _num("obs_omega", self.obs_omega, 0.0, strict=True)
        _num("obs_gain", self.obs_gain, 0.0)
        _num("obs_lead", self.obs_lead, 0.0, hi=MAX_LEAD)
        _num("obs_deadband", self.obs_deadband, 0.0)
        _num("harm_rate", self.harm_rate, 0.0, strict=True)
        _num("harm_max", self.harm_max, 0.0, strict=True)
        _num("roll_speed_min", self.roll_speed_min, 0.0)
        _num("roll_speed_max", self.roll_speed_max, self.roll_speed_min, strict=True)
        _num("harm_lead", self.harm_lead, 0.0, hi=MAX_LEAD)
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
        # the sampled loop bounds the rates: a filter past the Nyquist frequency, or an LMS step
        # 2 gamma T of 1 or more, make the first command NaN (1e308: a non-finite-command trip)
        if config.obs_omega * dt > math.pi:
            raise ConfigError(f"controller.rejection.obs_omega: {config.obs_omega:g} rad/s is "
                              f"past the loop's Nyquist frequency pi/T = {math.pi / dt:.4g} rad/s")
        if 2.0 * config.harm_rate * dt >= 1.0:
            raise ConfigError(f"controller.rejection.harm_rate: {config.harm_rate:g} 1/s makes "
                              f"the fit's step 2 x harm_rate x T >= 1 at this loop rate (below "
                              f"{0.5 / dt:.4g} 1/s; it must stay well below the orders' "
                              f"separation anyway)")
        self.diag_fields = tuple(inner.diag_fields) + REJECTION_FIELDS
        p = model
        self._preset_r = p.preset == "R"
        self._leak = p.C_t / (p.A1 * p.Dp)  # [rad/s per N] leakage speed per load force
        self._orders = config.harmonics if config.harmonic else ()
        if config.harmonic and not config.harmonics:
            raise ConfigError("controller.rejection.harmonics: the harmonic compensation needs the "
                              "components' turns per work-roll turn (the stand's geometry)")
        #: the harmonic part at the configured orders, straight-line code (control.harmonics):
        #: ``views(w_roll)`` and the fit (None without orders)
        self._views: Callable[..., Any] | None = None
        self._fit: Callable[..., Any] | None = None
        #: [rad/s] the largest usable roll speed: roll_speed_max, or where the highest order
        #: would pass half the Nyquist frequency
        self._roll_speed_top = config.roll_speed_max
        if self._orders:
            c = config
            self._roll_speed_top = harmonics.top_roll_speed(
                self._orders, dt, c.roll_speed_max, c.roll_speed_min,
                "controller.rejection.harmonics")
            self._views = harmonics.addon_views(self._orders, c.obs_omega, c.harm_lead)
            self._fit = harmonics.addon_fit(self._orders, 2.0 * c.harm_rate, c.harm_max)
        self.update = self._make_update()  # type: ignore[method-assign]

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

    #: One step, ``(state, meas, ref, dt) -> Step``: an instance attribute made by
    #: :meth:`_make_update`.
    update: Callable[[RejectionState, Measurement, Reference, float], Step[RejectionState]]

    def _make_update(self) -> Callable[[RejectionState, Measurement, Reference, float],
                                       Step[RejectionState]]:
        """The update as a closure over the wrapper's constants (the wrapper's own share of a
        cycle is a few us beside its controller's).

        The observer's arithmetic is that of the readable form (its exact ZOH step, g3, F_raw),
        operation for operation and in the same order, so with the harmonic part off the result is
        the same to the last bit: constants are formed once, left to right as the expressions
        form them, the helper calls are inlined, and the exponential both observer steps share is
        taken once. The harmonic part does the readable form's complex algebra in real arithmetic
        (1/Q in closed form instead of a complex power and two divisions): the same to rounding,
        not to the bit. tests/unit/control/test_rejection_fast.py holds both against the frozen
        readable form (tests/unit/control/rejection_reference.py).
        """
        cfg, p = self.config, self.model
        inner_update = self.inner.update
        dt_nominal = self.dt
        A1, A2, F_L0, Ks, x_ref, m = p.A1, p.A2, p.F_L0, p.Ks, p.x_ref, p.m
        V01, V02, L = p.V01, p.V02, p.L
        bDp = p.beta_e * p.Dp
        bDpA1 = bDp * A1  # beta_e * Dp * A1, as the readable form groups it
        one_chamber_below = p.p_acc + _ON_VALVE
        preset_r, leak = self._preset_r, self._leak
        w_o = cfg.obs_omega
        nw, ww, tw = -w_o, w_o * w_o, 2.0 * w_o
        nww = nw * w_o  # -w*w, as -w * w * dt * d groups it
        obs_lead, db, obs_gain, observer = cfg.obs_lead, cfg.obs_deadband, cfg.obs_gain, \
            cfg.observer
        orders = self._orders
        w_min, w_max = cfg.roll_speed_min, self._roll_speed_top
        has_orders = bool(orders)
        nan_fields = dict.fromkeys(REJECTION_FIELDS, math.nan)
        exp = math.exp
        tnew = tuple.__new__

        # (None without orders: then never called)
        views, fit = cast(Callable[..., Any], self._views), cast(Callable[..., Any], self._fit)

        cache: list[Any] = [math.nan, ()]

        def update(state: RejectionState, meas: Measurement, ref: Reference,
                   dt: float) -> Step[RejectionState]:
            step = inner_update(state.inner, meas, ref, dt)
            if not 0.0 < dt < 1.0:
                dt = dt_nominal
            x = meas.x
            pb = meas.p_b
            f_raw = A1 * meas.p_a - A2 * pb - F_L0 - Ks * (x - x_ref)
            command = step.command
            u_in = command.omega
            if not (_isfinite(f_raw) and _isfinite(u_in)):
                return Step(state._replace(inner=step.state), command,
                            {**step.diag, **nan_fields})
            _, f0, r0, xf0, vf0, phi, bias, cs, _ = state
            # observer: Q F_raw and Q x (its acceleration is the filter's own), exact steps
            acc = ww * (x - xf0) - tw * vf0
            e = exp(nw * dt)
            wt = w_o * dt
            a_wt, b_wt, nwwdt = 1.0 + wt, 1.0 - wt, nww * dt
            d = f0 - f_raw
            f = f_raw + e * (a_wt * d + dt * r0)
            r = e * (nwwdt * d + b_wt * r0)
            r_dot = ww * (f_raw - f) - tw * r  # [N/s^2] the estimate's curvature
            d = xf0 - x
            xf = x + e * (a_wt * d + dt * vf0)
            vf = e * (nwwdt * d + b_wt * vf0)
            f_d = f - m * acc
            # g3 [N/s per rad/s], force rate per pump speed: chamber 2 counts only off its check
            # valve (on the loaded mill it sits at the accumulator; the pump compresses chamber 1)
            v1 = V01 + A1 * x
            if preset_r or pb <= one_chamber_below:
                g3 = bDpA1 / v1
            else:
                g3 = bDp * (A1 / v1 + A2 / (V02 + A2 * (L - x)))

            # harmonic part: phasors of the components, LMS fit of the estimate, predicted rate
            w_roll = meas.roll_speed
            usable = w_min <= w_roll <= w_max  # False for NaN
            h_rate_q = h_rate = amp = 0.0
            if has_orders and usable:
                # in real arithmetic (the readable form's complex algebra, ~3x dearer):
                # rot = e^{j r phi} = co + j si, P = c rot, 1/Q(j wk) = (1 + j wk/w_o)^2, lead
                # e^{j wk tau}, Re(j wk P) = -wk Im P, Re(j wk P lead/Q) = -wk Im(P Z)
                if w_roll != cache[0]:  # a pure function of the roll speed: one-entry memo
                    cache[0], cache[1] = w_roll, views(w_roll)
                phi, cs, bias, h_rate_q, h_rate, amp = fit(phi, cs, bias, w_roll, dt, f_d,
                                                           cache[1])
            # the rate, led by the loop's delay, through the flow equation
            rate = r + obs_lead * r_dot - h_rate_q
            rate -= db if rate > db else -db if rate < -db else rate  # the part beyond it
            u_obs = obs_gain * (rate / g3 + leak * f_d) if observer else 0.0
            u_harm = h_rate / g3
            on = has_orders and usable
            return Step(tnew(RejectionState, (step.state, f, r, xf, vf, phi, bias, cs, on)),
                        Command(u_in + u_obs + u_harm, command.enable),
                        {**step.diag, "F_d_hat": f_d, "dF_d_hat": r, "u_obs": u_obs,
                         "u_harm": u_harm, "harm_active": 1.0 if on else 0.0, "harm_amp": amp,
                         "u_inner": u_in})

        return update

    def events(self, old: RejectionState, new: RejectionState) -> list[tuple[str, str]]:
        """What the loop reports when the state changes: the harmonic part on or off."""
        if not self._orders or old.harm_active == new.harm_active:
            return []
        if new.harm_active:
            return [("rejection", "roll speed usable: harmonic compensation on")]
        return [("rejection", "roll speed missing or outside "
                              f"[{self.config.roll_speed_min}, {self._roll_speed_top:.4g}] rad/s"
                              " (the top: roll_speed_max, or the highest order at half the "
                              "Nyquist frequency): harmonic compensation off")]
