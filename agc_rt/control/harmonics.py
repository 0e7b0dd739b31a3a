"""Straight-line code for the harmonic terms at the configured roll orders.

ARC's regressor harmonics (``controller.harmonics``, docs/controllers.md 6.2) and the rejection
add-on's harmonic fit (``controller.rejection``) each do, per order, a handful of float operations
and two or three math calls. Written as a loop over the orders, CPython spends most of the time on
the loop itself: ``zip``, tuple packing and unpacking, list appends. The functions here are
generated for one tuple of orders, with the orders as literals and every per-order step written
out, and do the loop form's operations in its order, so each result is the same to the last bit
(tests/unit/control/test_harmonics.py holds them against the loop forms, frozen in
tests/unit/control/harmonics_reference.py).

The phasors ``e^{j r phi}`` are taken from cos and sin of the angle each cycle, not advanced by a
recursion (one complex multiply per order): in CPython a math call costs about what the multiply
costs, the recursion would need re-normalising, and it would change every logged value.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from agc_rt.errors import ConfigError

#: the largest finite float: no upper bound, yet an infinite roll speed is never usable
LARGEST = float.fromhex("0x1.fffffffffffffp+1023")
_NAMESPACE = {"_cos": math.cos, "_sin": math.sin, "_hypot": math.hypot,
              "_isfinite": math.isfinite}


def _build(name: str, lines: list[str], **constants: float) -> Callable[..., Any]:
    namespace: dict[str, Any] = {**_NAMESPACE, **constants}
    exec("\n".join(lines) + "\n", namespace)  # noqa: S102 - source built from float literals
    return namespace[name]  # type: ignore[no-any-return]


def _phasor_sum(orders: Sequence[float], total: str) -> list[str]:
    """Source lines: per order the phasor ``co_k, si_k`` of ``r_k phi``, and
    ``Re(c_k e^{j r_k phi})`` added to ``total``."""
    lines: list[str] = []
    for k, r in enumerate(orders):
        lines += [f"    ang = {float(r)!r} * phi",
                  f"    co{k} = _cos(ang)",
                  f"    si{k} = _sin(ang)",
                  f"    {total} += c{k}.real * co{k} - c{k}.imag * si{k}"]
    return lines


def _names(prefix: str, n: int) -> str:
    return "".join(f"{prefix}{k}, " for k in range(n))


#: [-] the highest component frequency a harmonic term follows, as a fraction of the Nyquist
#: frequency: above half of it the phasor turns by over a quarter turn a sample, and a component
#: near or past Nyquist aliases, so the fit would drive the loop at another frequency (measured on
#: the eccentricity scenario with the add-on on PID: orders 1, 2, 1000 gave 77 um max error
#: against 0.08 um; an order of 1e9 tripped on following error)
BAND = 0.5


def top_roll_speed(orders: Sequence[float], dt: float, roll_speed_max: float,
                   roll_speed_min: float, key: str) -> float:
    """[rad/s] the largest usable roll speed: ``roll_speed_max``, or lower where the highest
    order would pass :data:`BAND` x the Nyquist frequency ``pi / dt``.

    :raises ConfigError: not even ``roll_speed_min`` keeps the highest order below that.
    """
    r = max(orders)
    top = min(roll_speed_max, BAND * math.pi / dt / r)
    if not top > roll_speed_min:
        raise ConfigError(f"{key}: order {r:g} passes {BAND:g} x the Nyquist frequency "
                          f"({BAND * 0.5 / dt:g} Hz at this loop rate) above a roll speed of "
                          f"{top:.3g} rad/s, below roll_speed_min ({roll_speed_min:g}): no roll "
                          f"speed could use it")
    return top


def arc_force(orders: Sequence[float], roll_speed_min: float,
              roll_speed_max: float = LARGEST) -> Callable[..., Any]:
    """``(phi, hc, roll_speed, dt) -> (phi, rots, f)``: the angle advanced by the roll speed, the
    phasors ``(cos, sin)`` of each order as one flat tuple (None when the roll speed is not
    usable: NaN, or outside [``roll_speed_min``, ``roll_speed_max``]), and the modelled periodic
    force ``sum Re(c_k e^{j r_k phi})`` [N]."""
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


def arc_adapt(orders: Sequence[float], gamma_h: float, h_max: float) -> Callable[..., Any]:
    """``(hc, rots, cc, dt, roll_speed) -> (hc, rate)``: one projected step of
    ``c_k' = -gamma_h c e^{-j r_k phi}``, each phasor kept in ``|c_k| <= h_max``, and the model's
    computable rate ``Re(c_k' e^{j theta}) + Re(j r_k w c_k e^{j theta})``."""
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


def addon_views(orders: Sequence[float], w_o: float, lead: float) -> Callable[..., Any]:
    """``w_roll -> views``: per order, as one flat tuple, ``wk``, ``Z = e^{j wk lead} / Q(j wk)``
    (real, imaginary) with ``1/Q(j wk) = (1 + j wk/w_o)^2``, and ``|1/Q|``."""
    src = ["def addon_views(w_roll):"]
    for k, r in enumerate(orders):
        src += [f"    wk{k} = {float(r)!r} * w_roll",
                f"    A = wk{k} / W_O",
                "    qr = 1.0 - A * A",
                "    qi = 2.0 * A",
                f"    cl = _cos(wk{k} * LEAD)",
                f"    sl = _sin(wk{k} * LEAD)",
                f"    zr{k} = qr * cl - qi * sl",
                f"    zi{k} = qr * sl + qi * cl",
                f"    g{k} = 1.0 + A * A"]
    src.append(f"    return ({''.join(f'wk{k}, zr{k}, zi{k}, g{k}, ' for k in range(len(orders)))})")
    return _build("addon_views", src, W_O=float(w_o), LEAD=float(lead))


def addon_fit(orders: Sequence[float], two_rate: float, h_max: float) -> Callable[..., Any]:
    """``(phi, cs, bias, w_roll, dt, f_d, views) -> (phi, cs, bias, h_rate_q, h_rate, amp)``:
    the add-on's LMS fit of the force estimate ``f_d`` by ``bias + sum Re(c_k e^{j r_k phi})``
    with each phasor projected onto ``|c_k| <= h_max``; the rate of the fitted components as the
    observer sees them (``h_rate_q``) and as the plant feels them, led (``h_rate``), and the
    largest fitted amplitude ``|c_k / Q|`` (``views``: :func:`addon_views` of the roll speed)."""
    n = len(orders)
    src = ["def addon_fit(phi, cs, bias, w_roll, dt, f_d, views):",
           "    phi = phi + w_roll * dt",
           f"    ({_names('c', n)}) = cs",
           "    y = bias"]
    src += _phasor_sum(orders, "y")
    src += ["    err = f_d - y",
            "    g = TWO_RATE * dt",
            "    bias += 0.5 * g * err",
            "    ge = g * err",
            f"    ({''.join(f'wk{k}, zr{k}, zi{k}, g{k}, ' for k in range(n))}) = views",
            "    h_rate_q = h_rate = amp = 0.0"]
    for k in range(n):
        src += [f"    cr = c{k}.real + ge * co{k}",
                f"    ci = c{k}.imag - ge * si{k}",
                "    a = _hypot(cr, ci)",
                "    if a > H_MAX:  # projection onto the disk",
                "        s = H_MAX / a",
                "        cr = cr * s",
                "        ci = ci * s",
                "        a = _hypot(cr, ci)",
                f"    n{k} = complex(cr, ci)",
                f"    pr = cr * co{k} - ci * si{k}",
                f"    pi = cr * si{k} + ci * co{k}",
                f"    h_rate_q -= wk{k} * pi",
                f"    h_rate -= wk{k} * (pr * zi{k} + pi * zr{k})",
                f"    a *= g{k}",
                "    if a > amp:",
                "        amp = a"]
    src.append(f"    return phi, ({_names('n', n)}), bias, h_rate_q, h_rate, amp")
    return _build("addon_fit", src, TWO_RATE=float(two_rate), H_MAX=float(h_max))


__all__ = ["arc_force", "arc_adapt", "addon_views", "addon_fit"]
