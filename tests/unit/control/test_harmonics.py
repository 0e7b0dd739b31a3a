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


@settings(max_examples=150, deadline=None)
@given(phi=st.floats(0.0, 1e3), hc=phasors, roll=speeds, cc=st.floats(-1e-2, 1e-2),
       h_max=st.sampled_from([2e4, 50.0]), gamma=st.sampled_from([1e7, 3.3e5]))
def test_arc_terms_match_the_loop_form_bit_for_bit(phi: float, hc: tuple[complex, ...],
                                                    roll: float, cc: float, h_max: float,
                                                    gamma: float) -> None:
    force, adapt = harmonics.arc_force(ORDERS, 0.1), harmonics.arc_adapt(ORDERS, gamma, h_max)
    got, want = force(phi, hc, roll, DT), ref.arc_force(ORDERS, 0.1, phi, hc, roll, DT)
    assert bits(got[0]) == bits(want[0]) and bits(got[2]) == bits(want[2])
    assert got[1] == flat(want[1]) or bits(got[1]) == bits(flat(want[1]))
    if want[1] is None:
        return
    new, rate = adapt(hc, got[1], cc, DT, roll)
    new_ref, rate_ref = ref.arc_adapt(ORDERS, gamma, h_max, hc, want[1], cc, DT, roll)
    assert bits(new) == bits(new_ref) and bits(rate) == bits(rate_ref)
    assert all(abs(c) <= h_max * (1 + 1e-12) for c in new)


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
    """One order gives one-element tuples; an order given as an int is the same float."""
    force = harmonics.arc_force((2,), 0.1)
    phi, rots, f = force(0.0, (3 + 4j,), 10.0, DT)
    assert phi == 10.0 * DT and rots == (math.cos(2 * phi), math.sin(2 * phi))
    assert f == 3.0 * math.cos(2 * phi) - 4.0 * math.sin(2 * phi)
    new, _ = harmonics.arc_adapt((2,), 1e7, 1.0)((3 + 4j,), rots, 0.0, DT, 10.0)
    assert len(new) == 1 and abs(abs(new[0]) - 1.0) < 1e-15  # projected onto |c| = 1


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


def test_arc_closed_loop_on_eccentricity_matches_the_loop_form_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load([], ["controller.kind=arc_lugre", "loop.duration=0.4", "hardware.kind=sim",
                    "controller.harmonics=[0.5625,1.125,1.0,2.0,3.0]"], "eccentricity")
    twins, outcome = _twin_run(monkeypatch, cfg, ref.arc_with_loop_forms, _differences)
    assert outcome.result.trip is None and twins[0].cycles == 400
    assert twins[0].mismatches == []
    assert all(r.diag["alpha2a"] == r.diag["alpha2a"] for r in outcome.records)
    assert outcome.records[-1].meas.roll_speed > 0  # the terms were on


def _differences(fast: Step[Any], slow: Step[Any]) -> list[str]:
    out = step_differences(fast, slow, _same, ("xh", "vh", "th4", "phi"))
    if bits(fast.state.hc) != bits(slow.state.hc):
        out.append(f"hc {fast.state.hc} vs {slow.state.hc}")
    return out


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
