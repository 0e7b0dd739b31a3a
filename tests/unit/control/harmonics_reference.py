"""The harmonic terms in readable forms for test_harmonics.py to hold the generated code against.

- ARC's regressor terms (``_ArcLaw._harmonic_terms``, agc_rt.control.harmonics.arc_terms, complex
  arithmetic in one call): :func:`arc_terms_complex`, the complex algebra of docs/controllers.md
  6.2 as a loop over the orders; the generated code agrees with it to rounding. Also frozen: the
  real-arithmetic forms they replaced (the loops :func:`arc_force`, :func:`arc_adapt`, and the
  straight-line code generated from them, :func:`generated_arc_force`, :func:`generated_arc_adapt`,
  bit for bit the loops), for the closed-loop comparison and the benchmark's before/after.
- The rejection add-on's fit (the harmonic part of ``Rejecting._make_update``), as loops frozen as
  they were before agc_rt.control.harmonics wrote them out per order: the generated code is the
  same to the last bit.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from agc_rt.control.harmonics import LARGEST, _build, _names, _phasor_sum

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


def arc_terms_complex(orders: Sequence[float], gamma_h: float, h_max: float,
                      roll_speed_min: float, roll_speed_max: float, phi: float,
                      hc: tuple[complex, ...], roll_speed: float, dt: float,
                      cc: float) -> tuple[float, tuple[complex, ...] | None, float, float]:
    """ARC's regressor terms as docs/controllers.md 6.2 writes them: the force
    ``sum Re(c_k e^{j r_k phi})``, the step ``c_k += Proj(-gamma_h cc dt e^{-j r_k phi})`` onto
    ``|c_k| <= h_max`` and the computable rate ``Re(c_k' e^{j r_k phi}) + Re(j r_k w c_k
    e^{j r_k phi})``, each phasor from cos and sin of its own angle."""
    if not (roll_speed_min <= roll_speed <= roll_speed_max):
        return phi, None, 0.0, 0.0
    phi += roll_speed * dt
    rots = [complex(_cos(r * phi), _sin(r * phi)) for r in orders]
    f = sum(c * e for c, e in zip(hc, rots)).real
    g = -gamma_h * cc * dt
    new, rate = [], 0.0
    for c, e, r in zip(hc, rots, orders):
        n = c + g * e.conjugate()
        if abs(n) > h_max:
            n *= h_max / abs(n)
        new.append(n)
        rate += ((n - c) / dt * e).real + (1j * r * roll_speed * c * e).real
    return phi, tuple(new), f, rate


def generated_arc_force(orders: Sequence[float], roll_speed_min: float,
                        roll_speed_max: float = LARGEST) -> Callable[..., Any]:
    """:func:`arc_force` as straight-line code (agc_rt.control.harmonics before arc_terms)."""
    n = len(orders)
    src = ["def arc_force(phi, hc, roll_speed, dt):",
           "    if not (W_MIN <= roll_speed <= W_MAX):  # False for NaN",
           "        return phi, None, 0.0",
           "    phi += roll_speed * dt",
           f"    ({_names('c', n)}) = hc",
           "    f = 0.0"]
    src += _phasor_sum(orders, "f")
    src.append(f"    return phi, ({''.join(f'co{k}, si{k}, ' for k in range(n))}), f")
    return _build("arc_force", src, W_MIN=float(roll_speed_min), W_MAX=float(roll_speed_max))


def generated_arc_adapt(orders: Sequence[float], gamma_h: float,
                        h_max: float) -> Callable[..., Any]:
    """:func:`arc_adapt` as straight-line code (agc_rt.control.harmonics before arc_terms)."""
    n = len(orders)
    src = ["def arc_adapt(hc, rots, cc, dt, roll_speed):",
           "    g = NEG_GAMMA * cc * dt",
           f"    ({_names('c', n)}) = hc",
           f"    ({''.join(f'co{k}, si{k}, ' for k in range(n))}) = rots",
           "    rate = 0.0"]
    for k, r in enumerate(orders):
        src += [f"    cr = c{k}.real",
                f"    ci = c{k}.imag",
                f"    nr = cr + g * co{k}",
                f"    ni = ci - g * si{k}",
                "    a = _hypot(nr, ni)",
                "    if a > H_MAX:  # projection onto the disk",
                "        a = H_MAX / a",
                "        nr = nr * a",
                "        ni = ni * a",
                f"    rate += ((nr - cr) * co{k} - (ni - ci) * si{k}) / dt - {float(r)!r} * "
                f"roll_speed * (cr * si{k} + ci * co{k})",
                f"    n{k} = complex(nr, ni)"]
    src.append(f"    return ({_names('n', n)}), rate")
    return _build("arc_adapt", src, NEG_GAMMA=-float(gamma_h), H_MAX=float(h_max))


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


def _with_terms(ctrl: Any, terms: Callable[..., Any]) -> Any:
    twin = type(ctrl)(ctrl.config, ctrl.model, ctrl.dt)
    twin._harmonic_terms = terms
    twin.update = twin._make_update()
    return twin


def arc_with_loop_forms(ctrl: Any) -> Any:
    """An ARC controller of ``ctrl``'s class and config whose harmonic regressor terms are the
    real-arithmetic loops above, force and step in two calls (as they were before the generated
    code)."""
    c, top = ctrl.config, ctrl._roll_speed_top

    def terms(phi: float, hc: Any, w: float, dt: float, cc: float) -> Any:
        phi, rots, f = arc_force(c.harmonics, c.roll_speed_min, phi, hc,
                                 w if w <= top else math.nan, dt)
        if rots is None:
            return phi, None, 0.0, 0.0
        new, rate = arc_adapt(c.harmonics, c.gamma_h, c.h_max, hc, rots, cc, dt, w)
        return phi, new, f, rate

    return _with_terms(ctrl, terms)


def arc_with_generated_real_forms(ctrl: Any) -> Any:
    """The same with the straight-line real-arithmetic code of session 4 (bit for bit the loops):
    the ARC update with its harmonics as it was before they became complex (the benchmark's
    "before")."""
    c = ctrl.config
    force = generated_arc_force(c.harmonics, c.roll_speed_min, ctrl._roll_speed_top)
    adapt = generated_arc_adapt(c.harmonics, c.gamma_h, c.h_max)

    def terms(phi: float, hc: Any, w: float, dt: float, cc: float) -> Any:
        phi, rots, f = force(phi, hc, w, dt)
        if rots is None:
            return phi, None, 0.0, 0.0
        new, rate = adapt(hc, rots, cc, dt, w)
        return phi, new, f, rate

    return _with_terms(ctrl, terms)


def addon_with_loop_forms(ctrl: Any) -> Any:
    """The same add-on (and inner controller) with the loop form of its harmonic fit."""
    twin = type(ctrl)(ctrl.inner, ctrl.config, ctrl.model, ctrl.dt)
    c, orders = ctrl.config, ctrl.config.harmonics
    twin._views = lambda w: addon_views(orders, c.obs_omega, c.harm_lead, w)
    twin._fit = lambda *a: addon_fit(orders, 2.0 * c.harm_rate, c.harm_max, *a)
    twin.update = twin._make_update()
    return twin
