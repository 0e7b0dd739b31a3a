"""The ARC-LuGre update as it was before the fast rewrite (frozen copy, for checks only).

``agc_rt.control.arc`` computes the same law with the constants hoisted and the helper calls
inlined. This is the readable form it replaced, kept verbatim so that the tests
(tests/unit/control/test_arc_fast.py) and ``tools/bench_sim.py`` can run both on the same inputs and
demand the same command, state and diagnostics to the last bit. Do not edit it to follow later
changes of the law: with the features added since switched off, the fast form must still agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc_rt.control import lugre
from agc_rt.control.adaptation import clip, projected_step
from agc_rt.control.arc import (ArcConfig, ArcLugreController, ArcLugrePaperController,
                                ArcPlusConfig, _ArcLaw)
from agc_rt.control.filters import eso_gains, eso_step
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference

_sqrt = math.sqrt
_isfinite = math.isfinite


@dataclass(frozen=True, slots=True)
class ArcStateV0:
    """The state record as it was (a frozen dataclass); same fields, in the same order."""

    xh: float
    vh: float
    ah: float
    th1: float
    th2: float
    th3: float
    th4: float
    z1: float
    z2: float
    ie1: float
    saturated: bool
    n_prev: float = 0.0
    vbw: float = 0.0


class _ReferenceLaw:
    """Mixin: the frozen setup, update and smooth-gain functions, over an ``_ArcLaw``."""

    def __init__(self, config: ArcConfig, model: CylinderParams, dt: float) -> None:
        super().__init__(config, model, dt)  # type: ignore[call-arg]
        del self.update  # the fast closure; the class's frozen method below serves instead
        # the setup the frozen update reads, as it was (the fast form may keep other names)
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

    def reset(self, meas: Measurement, ref: Reference) -> ArcStateV0:
        """Bumpless start: ESO at (x_m, 0, 0), z_hat = 0, dn_hat = the measured static force."""
        p = self.model
        ok = _isfinite(meas.p_a + meas.p_b + meas.x)
        x_spring = ref.x if self.config.dc_spring else meas.x
        th4 = (p.A1 * meas.p_a - p.A2 * meas.p_b - p.Ks * (x_spring - p.x_ref)) if ok else 0.0
        x0 = meas.x if _isfinite(meas.x) else ref.x
        return ArcStateV0(x0, 0.0, 0.0, self._th0[0], self._th0[1], self._th0[2],
                        clip(th4, self._lo[3], self._hi[3]), 0.0, 0.0, 0.0, False,
                        meas.omega if _isfinite(meas.omega) else 0.0, 0.0)

    def update(self, state: ArcStateV0, meas: Measurement, ref: Reference,
               dt: float) -> Step[ArcStateV0]:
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

        new = ArcStateV0(xh, vh, ah, th1n, th2n, th3n, th4n, z1n, z2n, ie1n, saturated,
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


class ReferenceArcLugre(_ReferenceLaw, ArcLugreController):
    """``arc_lugre`` with the frozen update."""


class ReferenceArcLugrePaper(_ReferenceLaw, ArcLugrePaperController):
    """``arc_lugre_paper`` with the frozen update."""


def reference_of(ctrl: _ArcLaw) -> _ArcLaw:
    """The frozen-update twin of an ARC controller (same config, model and period)."""
    cls = ReferenceArcLugre if isinstance(ctrl, ArcLugreController) else ReferenceArcLugrePaper
    return cls(ctrl.config, ctrl.model, ctrl.dt)  # type: ignore[arg-type]
