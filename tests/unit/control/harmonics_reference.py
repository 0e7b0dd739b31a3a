"""The harmonic terms as loops over the orders, frozen as they were before agc_rt.control.harmonics
wrote them out per order: ARC's regressor terms (``_ArcLaw._harmonic_force`` and
``_harmonic_adapt``) and the rejection add-on's fit (the harmonic part of
``Rejecting._make_update``). test_harmonics.py holds the generated code against them, bit for bit.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

_isfinite, _cos, _sin, _hypot = math.isfinite, math.cos, math.sin, math.hypot


def arc_force(orders: Sequence[float], roll_speed_min: float, phi: float,
              hc: tuple[complex, ...], roll_speed: float,
              dt: float) -> tuple[float, list[tuple[float, float]] | None, float]:
    if not (_isfinite(roll_speed) and roll_speed >= roll_speed_min):
        return phi, None, 0.0
    phi += roll_speed * dt
    rots = []
    f = 0.0
    for r, c in zip(orders, hc):
        ang = r * phi
        co, si = _cos(ang), _sin(ang)
        rots.append((co, si))
        f += c.real * co - c.imag * si
    return phi, rots, f


def arc_adapt(orders: Sequence[float], gamma_h: float, h_max: float, hc: tuple[complex, ...],
              rots: list[tuple[float, float]], cc: float, dt: float,
              roll_speed: float) -> tuple[tuple[complex, ...], float]:
    g = -gamma_h * cc * dt
    out = []
    rate = 0.0
    for ck, (co, si), r in zip(hc, rots, orders):
        cr, ci = ck.real, ck.imag
        nr, ni = cr + g * co, ci - g * si
        a = _hypot(nr, ni)
        if a > h_max:
            a = h_max / a
            nr, ni = nr * a, ni * a
        rate += ((nr - cr) * co - (ni - ci) * si) / dt - r * roll_speed * (cr * si + ci * co)
        out.append(complex(nr, ni))
    return tuple(out), rate


def addon_views(orders: Sequence[float], w_o: float, lead_t: float,
                w_roll: float) -> tuple[tuple[float, float, float, float], ...]:
    out = []
    for ratio in orders:
        wk = ratio * w_roll
        A = wk / w_o
        qr, qi = 1.0 - A * A, 2.0 * A
        cl, sl = _cos(wk * lead_t), _sin(wk * lead_t)
        out.append((wk, qr * cl - qi * sl, qr * sl + qi * cl, 1.0 + A * A))
    return tuple(out)


def addon_fit(orders: Sequence[float], two_rate: float, hmax: float, phi: float,
              cs: tuple[complex, ...], bias: float, w_roll: float, dt: float, f_d: float,
              views: Any) -> tuple[float, tuple[complex, ...], float, float, float, float]:
    h_rate_q = h_rate = amp = 0.0
    phi = phi + w_roll * dt
    y = bias
    rots = []
    for ratio, c in zip(orders, cs):
        ang = ratio * phi
        co, si = _cos(ang), _sin(ang)
        rots.append((co, si))
        y += c.real * co - c.imag * si
    err = f_d - y
    g = two_rate * dt
    bias += 0.5 * g * err
    ge = g * err
    new_c = []
    for c, (co, si), (wk, zr, zi, gain) in zip(cs, rots, views):
        cr, ci = c.real + ge * co, c.imag - ge * si
        a = _hypot(cr, ci)
        if a > hmax:
            s = hmax / a
            cr, ci = cr * s, ci * s
            a = _hypot(cr, ci)
        new_c.append(complex(cr, ci))
        pr, pi = cr * co - ci * si, cr * si + ci * co
        h_rate_q -= wk * pi
        h_rate -= wk * (pr * zi + pi * zr)
        a *= gain
        if a > amp:
            amp = a
    return phi, tuple(new_c), bias, h_rate_q, h_rate, amp


def _flat(rots: Any) -> Any:
    return None if rots is None else tuple(x for pair in rots for x in pair)


def arc_with_loop_forms(ctrl: Any) -> Any:
    """An ARC controller of ``ctrl``'s class and config whose harmonic regressor terms are the
    loop forms above (the update as it was before the generated code)."""
    twin = type(ctrl)(ctrl.config, ctrl.model, ctrl.dt)
    c = ctrl.config

    def force(phi: float, hc: Any, w: float, dt: float) -> Any:
        phi, rots, f = arc_force(c.harmonics, c.roll_speed_min, phi, hc, w, dt)
        return phi, _flat(rots), f

    twin._harmonic_force = force
    twin._harmonic_adapt = lambda hc, rots, cc, dt, w: arc_adapt(
        c.harmonics, c.gamma_h, c.h_max, hc, list(zip(rots[::2], rots[1::2])), cc, dt, w)
    twin.update = twin._make_update()
    return twin


def addon_with_loop_forms(ctrl: Any) -> Any:
    """The same add-on (and inner controller) with the loop form of its harmonic fit."""
    twin = type(ctrl)(ctrl.inner, ctrl.config, ctrl.model, ctrl.dt)
    c, orders = ctrl.config, ctrl.config.harmonics
    twin._views = lambda w: addon_views(orders, c.obs_omega, c.harm_lead, w)
    twin._fit = lambda *a: addon_fit(orders, 2.0 * c.harm_rate, c.harm_max, *a)
    twin.update = twin._make_update()
    return twin
