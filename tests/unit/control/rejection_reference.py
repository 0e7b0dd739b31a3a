"""The rejection add-on's update as it was before the fast rewrite (frozen copy, for checks only).

``agc_rt.control.rejection`` computes the same thing as a closure with the constants hoisted and
the helpers inlined. This is the readable form it replaced, kept verbatim so that
tests/unit/control/test_rejection_fast.py and ``tools/bench_sim.py`` can run both on the same inputs
and demand the same command, state and diagnostics to the last bit. Do not edit it to follow later
changes.
"""

from __future__ import annotations

import math
from typing import Any

from agc_rt.control.rejection import (_ON_VALVE, REJECTION_FIELDS, Rejecting, RejectionState,
                                      _isfinite)
from agc_rt.interfaces import Step
from agc_rt.types import Command, Measurement, Reference


class ReferenceRejecting(Rejecting):
    """The wrapper with its update as it was."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.update = self.readable_update  # type: ignore[method-assign]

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

    def readable_update(self, state: RejectionState, meas: Measurement, ref: Reference,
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


def reference_of(wrapper: Rejecting) -> ReferenceRejecting:
    """The frozen-update twin of a wrapper (same inner controller, config, model and period)."""
    return ReferenceRejecting(wrapper.inner, wrapper.config, wrapper.model, wrapper.dt)
