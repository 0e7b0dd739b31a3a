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

import cmath
import math
from typing import Any, Callable, Sequence

from agc_rt.errors import ConfigError

#: the largest finite float: no upper bound, yet an infinite roll speed is never usable
LARGEST = float.fromhex("0x1.fffffffffffffp+1023")
_NAMESPACE = {"_cos": math.cos, "_sin": math.sin, "_hypot": math.hypot,
              "_isfinite": math.isfinite, "_rect": cmath.rect}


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


def _phasors(orders: Sequence[float]) -> list[str]:
    """Source lines forming each order's phasor ``e_k = e^{j r_k phi}``, the lowest orders first:
    ``e_a e_b`` where ``r_k = r_a + r_b`` exactly for two orders formed before it (1.125 = 0.5625
    + 0.5625, 2 = 1 + 1, 3 = 2 + 1), else ``rect(1, r_k phi)`` (cos and sin of the angle to
    the last bit). A complex product costs half of that call; its rounding, a few ulp over a chain
    of a few products, is far below anything the loop resolves."""
    formed: dict[float, str] = {}  # order -> the name of its phasor
    lines = []
    for k in sorted(range(len(orders)), key=lambda i: orders[i]):
        r = orders[k]
        pair = next(((a, b) for a in formed for b in formed if a + b == r), None)
        if r in formed:
            expr = formed[r]
        elif pair:
            expr = f"{formed[pair[0]]} * {formed[pair[1]]}"
        else:
            expr = "_rect(1.0, phi)" if r == 1.0 else f"_rect(1.0, {r!r} * phi)"
        lines.append(f"    e{k} = {expr}")
        formed.setdefault(r, f"e{k}")
    return lines


def arc_terms(orders: Sequence[float], gamma_h: float, h_max: float, roll_speed_min: float,
              roll_speed_max: float = LARGEST) -> Callable[..., Any]:
    """``(phi, hc, roll_speed, dt, cc) -> (phi, hc_new, f, rate)``: ARC's regressor terms at the
    roll orders (docs/controllers.md 6.2) in one call, in complex arithmetic (one bytecode per
    complex operation): the angle advanced by the roll speed; the phasors ``e_k = e^{j r_k phi}``
    (:func:`_phasors`); the modelled periodic force ``f = Re sum c_k e_k`` [N]; one projected
    step of ``c_k' = -gamma_h cc conj(e_k)`` onto ``|c_k| <= h_max`` (``conj(e_k) = 1/e_k`` on the
    unit circle); the model's computable rate ``Re sum (c_k' e_k) + Re sum (j r_k w c_k e_k)``, the
    first sum ``N g / dt`` while no phasor is projected (``(n_k - c_k) e_k = g``), the second
    from the products ``c_k e_k`` the force formed. ``hc_new`` is None (and ``f``, ``rate`` 0)
    when the roll speed is not usable: NaN, or outside [``roll_speed_min``, ``roll_speed_max``].

    The same algebra as the readable loop over the orders, not the same operations: results agree
    to rounding (tests/unit/control/test_harmonics.py holds them to a relative 1e-12 against it).
    """
    n = len(orders)
    r = [float(x) for x in orders]
    src = ["def arc_terms(phi, hc, roll_speed, dt, cc):",
           "    if not (W_MIN <= roll_speed <= W_MAX):  # False for NaN",
           "        return phi, None, 0.0, 0.0",
           "    phi += roll_speed * dt",
           f"    ({_names('c', n)}) = hc"]
    src += _phasors(r)
    src += [f"    p{k} = c{k} * e{k}" for k in range(n)]
    src += [f"    f = ({' + '.join(f'p{k}' for k in range(n))}).real",
            "    g = NEG_GAMMA * cc * dt",
            f"    d = {float(n)!r} * g"]
    for k in range(n):
        src += [f"    n{k} = c{k} + g / e{k}",
                f"    a = abs(n{k})",
                "    if a > H_MAX:  # projection onto the disk",
                f"        n{k} = n{k} * (H_MAX / a)",
                f"        d += ((n{k} - c{k}) * e{k}).real - g"]
    moved = " + ".join(f"p{k}" if r[k] == 1.0 else f"{r[k]!r} * p{k}" for k in range(n))
    src += [f"    rate = d / dt - roll_speed * ({moved}).imag",
            f"    return phi, ({_names('n', n)}), f, rate"]
    return _build("arc_terms", src, W_MIN=float(roll_speed_min), W_MAX=float(roll_speed_max),
                  NEG_GAMMA=-float(gamma_h), H_MAX=float(h_max))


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


__all__ = ["arc_terms", "addon_views", "addon_fit"]
