"""The generated straight-line harmonic terms (agc_rt.control.harmonics) against the loops they
replace (tests/unit/control/harmonics_reference.py), to the last bit: on random inputs that reach
the projection, a missing roll speed and non-finite values, and in the closed loop (ARC's
regressor form and the add-on on the eccentricity scenario, each twin on its own state)."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agc_rt import bringup
from agc_rt.config import load
from agc_rt.control import harmonics
from agc_rt.interfaces import Step
from tests.unit.control import harmonics_reference as ref
from tests.unit.control.twin import Twin, step_differences

ORDERS = (0.5625, 1.125, 1.0, 2.0, 3.0)  # the eccentricity scenario's
DT = 1e-3


def bits(v: Any) -> bytes:
    if isinstance(v, complex):
        return bits(v.real) + bits(v.imag)
    if isinstance(v, (tuple, list)):
        return b"|".join(bits(x) for x in v)
    return b"N" if v is None else struct.pack("<d", float(v))


def flat(rots: Any) -> Any:
    return None if rots is None else tuple(x for pair in rots for x in pair)


phasors = st.lists(st.complex_numbers(max_magnitude=3e4, allow_nan=False), min_size=5,
                   max_size=5).map(tuple)
speeds = st.one_of(st.floats(0.0, 50.0), st.sampled_from([math.nan, math.inf, 0.1, 0.0999]))


def scale_of(orders: tuple[float, ...], phi: float, hc: tuple[complex, ...], g: float,
             roll: float) -> tuple[float, float, float]:
    """The tolerances of the force, each phasor and the rate against the readable complex form:
    a relative RTOL of their magnitudes' sum, plus the rounding of the largest angle the
    readable form takes (r phi to half an ulp; the generated code forms 3 phi as phi + 2 phi)."""
    tol = RTOL + 2.0 ** -52 * max(orders) * phi
    size = sum(abs(c) for c in hc)
    return (tol * size, tol * (max(map(abs, hc)) + abs(g)),
            tol * ((size + len(hc) * abs(g)) / DT + roll * sum(r * abs(c) for r, c in zip(orders, hc))))


RTOL = 1e-12  #: ARC's regressor terms against their readable complex algebra


@settings(max_examples=300, deadline=None)
@given(phi=st.floats(0.0, 1e3), hc=phasors, roll=speeds, cc=st.floats(-1e-2, 1e-2),
       h_max=st.sampled_from([2e4, 50.0]), gamma=st.sampled_from([1e7, 3.3e5]),
       orders=st.sampled_from([ORDERS, (0.5625, 1.0, 3.0), (2.0,), (1.0, 1.0, 2.5), (0.7, 1.4)]))
def test_arc_terms_match_the_complex_algebra(phi: float, hc: tuple[complex, ...], roll: float,
                                             cc: float, h_max: float, gamma: float,
                                             orders: tuple[float, ...]) -> None:
    hc = hc[:len(orders)]
    terms = harmonics.arc_terms(orders, gamma, h_max, 0.1, 40.0)
    got = terms(phi, hc, roll, DT, cc)
    want = ref.arc_terms_complex(orders, gamma, h_max, 0.1, 40.0, phi, hc, roll, DT, cc)
    assert bits(got[0]) == bits(want[0])  # the angle: the same operation
    if want[1] is None:  # NaN, inf, below roll_speed_min or above the top: off
        assert got == (phi, None, 0.0, 0.0)
        return
    tol_f, tol_c, tol_rate = scale_of(orders, want[0], hc, gamma * cc * DT, roll)
    assert abs(got[2] - want[2]) <= tol_f
    assert len(got[1]) == len(orders)
    assert all(abs(n - m) <= tol_c for n, m in zip(got[1], want[1]))
    assert all(abs(n) <= h_max * (1 + 1e-12) for n in got[1])
    assert abs(got[3] - want[3]) <= tol_rate, (got[3], want[3], tol_rate)


def test_arc_terms_fail_on_a_wrong_formula() -> None:
    """The tolerance above is tight enough to tell a wrong rate or step from rounding: a rate
    without its moving-phasor part, or a step along e_k instead of its conjugate, is far out."""
    hc, phi, roll, cc = (3e3 + 1e3j, -5e2 + 2e3j), 12.3, 5.0, 2e-3
    want = ref.arc_terms_complex((1.0, 2.0), 1e7, 2e4, 0.1, 40.0, phi, hc, roll, DT, cc)
    _, tol_c, tol_rate = scale_of((1.0, 2.0), want[0], hc, 1e7 * cc * DT, roll)
    wrong_rate = ref.arc_terms_complex((1.0, 2.0), 1e7, 2e4, 0.1, 40.0, phi, hc, 0.0, DT, cc)[3]
    assert abs(wrong_rate - want[3]) > 1e3 * tol_rate
    e = complex(math.cos(want[0]), math.sin(want[0]))
    assert abs(hc[0] - 1e7 * cc * DT * e - want[1][0]) > 1e3 * tol_c


@settings(max_examples=100, deadline=None)
@given(phi=st.floats(0.0, 1e3), hc=phasors, roll=speeds, cc=st.floats(-1e-2, 1e-2),
       h_max=st.sampled_from([2e4, 50.0]))
def test_the_frozen_generated_real_forms_are_the_loops_bit_for_bit(
        phi: float, hc: tuple[complex, ...], roll: float, cc: float, h_max: float) -> None:
    """The benchmark's "before" (tools/bench_sim.py --arc) is what ARC ran until the complex form."""
    force, adapt = ref.generated_arc_force(ORDERS, 0.1), ref.generated_arc_adapt(ORDERS, 1e7, h_max)
    got, want = force(phi, hc, roll, DT), ref.arc_force(ORDERS, 0.1, phi, hc, roll, DT)
    assert bits(got[0]) == bits(want[0]) and bits(got[2]) == bits(want[2])
    assert got[1] == flat(want[1]) or bits(got[1]) == bits(flat(want[1]))
    if want[1] is not None:
        new, rate = adapt(hc, got[1], cc, DT, roll)
        new_ref, rate_ref = ref.arc_adapt(ORDERS, 1e7, h_max, hc, want[1], cc, DT, roll)
        assert bits(new) == bits(new_ref) and bits(rate) == bits(rate_ref)


@settings(max_examples=150, deadline=None)
@given(phi=st.floats(0.0, 1e3), cs=phasors, bias=st.floats(-1e4, 1e4),
       w=st.floats(0.1, 1000.0), f_d=st.one_of(st.floats(-1e5, 1e5), st.just(math.inf)),
       h_max=st.sampled_from([2e4, 50.0]), lead=st.sampled_from([0.0, 5e-3]),
       rate=st.sampled_from([0.25, 20.0]))
def test_addon_fit_matches_the_loop_form_bit_for_bit(phi: float, cs: tuple[complex, ...],
                                                      bias: float, w: float, f_d: float,
                                                      h_max: float, lead: float,
                                                      rate: float) -> None:
    views = harmonics.addon_views(ORDERS, 300.0, lead)(w)
    views_ref = ref.addon_views(ORDERS, 300.0, lead, w)
    assert bits(views) == bits(flat(views_ref))
    got = harmonics.addon_fit(ORDERS, 2.0 * rate, h_max)(phi, cs, bias, w, DT, f_d, views)
    want = ref.addon_fit(ORDERS, 2.0 * rate, h_max, phi, cs, bias, w, DT, f_d, views_ref)
    assert [bits(v) for v in got] == [bits(v) for v in want]


def test_one_order_and_the_orders_as_written() -> None:
    """One order gives one-element tuples; an order given as an int is the same float; a base
    order's phasor is cos and sin of its angle to the last bit."""
    phi, new, f, _ = harmonics.arc_terms((2,), 1e7, 1.0, 0.1)(0.0, (3 + 4j,), 10.0, DT, 0.0)
    assert phi == 10.0 * DT and f == 3.0 * math.cos(2 * phi) - 4.0 * math.sin(2 * phi)
    assert len(new) == 1 and abs(abs(new[0]) - 1.0) < 1e-15  # projected onto |c| = 1


def test_harmonics_need_w3_zero() -> None:
    """Their step is taken with their force, before e3 exists: the adaptation signal is e2."""
    from agc_rt.control.arc import ArcPlusConfig
    from agc_rt.errors import ConfigError

    with pytest.raises(ConfigError, match="controller.w3: must be 0 with harmonics"):
        ArcPlusConfig(harmonics=(1.0,), w3=1e-12)
    assert ArcPlusConfig(w3=1e-12).w3 == 1e-12 and ArcPlusConfig(harmonics=(1.0,)).w3 == 0.0


def test_phasors_come_from_products_of_lower_orders() -> None:
    lines = harmonics._phasors([0.5625, 1.125, 1.0, 2.0, 3.0, 2.0])
    assert lines == ["    e0 = _rect(1.0, 0.5625 * phi)", "    e2 = _rect(1.0, phi)",
                     "    e1 = e0 * e0", "    e3 = e2 * e2", "    e5 = e3", "    e4 = e2 * e3"]


def _same(a: float, b: float) -> bool:
    return struct.pack("<d", a) == struct.pack("<d", b) or (a != a and b != b)


def _twin_run(monkeypatch: pytest.MonkeyPatch, cfg: Any, slow_of: Any,
              differences: Any) -> tuple[list[Twin], Any]:
    """A lockstep run whose controller is a Twin: the fast one drives, ``slow_of(fast)`` (the
    loop forms) runs beside it on its own state, every step compared by ``differences``."""
    twins: list[Twin] = []
    real = bringup.make_controller

    def make(c: Any) -> Any:
        fast = real(c)
        twins.append(Twin(fast, slow_of(fast), differences))
        return twins[-1]

    monkeypatch.setattr(bringup, "make_controller", make)
    return twins, bringup.run_lockstep(cfg)


CLOSED_RTOL = 1e-9  #: the complex form against the real loops over a closed-loop run


def test_arc_closed_loop_on_eccentricity_matches_the_loop_form_to_rounding(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The complex form drives, the real-arithmetic loops run beside it on their own state: every
    diag value, state field and phasor within a relative CLOSED_RTOL over the run (rounding does
    not grow: the loop and the projections contract it)."""
    cfg = load([], ["controller.kind=arc_lugre", "loop.duration=0.4", "hardware.kind=sim",
                    "controller.harmonics=[0.5625,1.125,1.0,2.0,3.0]"], "eccentricity")
    twins, outcome = _twin_run(monkeypatch, cfg, ref.arc_with_loop_forms, _close_differences)
    assert outcome.result.trip is None and twins[0].cycles == 400
    assert twins[0].mismatches == []
    assert all(r.diag["alpha2a"] == r.diag["alpha2a"] for r in outcome.records)
    assert outcome.records[-1].meas.roll_speed > 0  # the terms were on
    assert abs(outcome.records[-1].diag["alpha2c_dot"]) > 0.0


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, tuple):
        return len(a) == len(b) and all(map(_close, a, b))
    return bits(a) == bits(b) or abs(a - b) <= CLOSED_RTOL * max(abs(a), abs(b), 1e-6)


def _close_differences(fast: Step[Any], slow: Step[Any]) -> list[str]:
    # e3 = x3 - alpha2 and alpha2's parts are differences of forces near 1e6 N: held to the
    # force's scale (CLOSED_RTOL x 1 MN), not to their own
    forces = {"e3", "alpha2", "alpha2a", "alpha2s1", "x3"}
    out = step_differences(fast, slow, _close, ("xh", "vh", "th1", "th2", "th3", "th4", "z1",
                                                 "z2", "phi", "hc", "h_on"))
    return [d for d in out if not (d.split()[1] in forces and _close_force(fast, slow, d.split()[1]))]


def _close_force(fast: Step[Any], slow: Step[Any], key: str) -> bool:
    return abs(fast.diag[key] - slow.diag[key]) <= CLOSED_RTOL * 1e6


def _addon_differences(fast: Step[Any], slow: Step[Any]) -> list[str]:
    out = step_differences(fast, slow, _same, ("f", "r", "phi", "bias"))
    if bits(fast.state.c) != bits(slow.state.c):
        out.append(f"c {fast.state.c} vs {slow.state.c}")
    return out


@pytest.mark.parametrize("kind", ["arc_lugre", "pid"])
def test_addon_closed_loop_on_eccentricity_matches_the_loop_form_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    cfg = load([], [f"controller.kind={kind}", "loop.duration=0.4", "hardware.kind=sim",
                    "controller.rejection.observer=true", "controller.rejection.harmonic=true",
                    "controller.rejection.harm_rate=20.0"], "eccentricity")
    twins, outcome = _twin_run(monkeypatch, cfg, ref.addon_with_loop_forms, _addon_differences)
    assert outcome.result.trip is None and twins[0].cycles == 400
    assert twins[0].mismatches == []
    assert max(abs(r.diag["u_harm"]) for r in outcome.records) > 1e-3  # the fit was acting
