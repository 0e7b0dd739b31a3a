"""The rejection add-on's fast update against its frozen readable form
(tests/unit/control/rejection_reference.py): in closed loops (both run on every cycle, each on its
own state) and on random inputs that reach every branch (the deadband, the projection, chamber 2
on and off its check valve, preset R, a missing or too slow roll speed, non-finite inputs, odd
periods). With the harmonic part off they must agree to the last bit; with it on, to rounding
(the fast form does the complex algebra in real arithmetic): a relative 1e-9."""

from __future__ import annotations

import cmath
import dataclasses
import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agc_rt import bringup
from agc_rt.config import CONFIG_DIR, load
from agc_rt.control.pid import PidConfig, PidController
from agc_rt.control.rejection import Rejecting, RejectionConfig, RejectionState
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Measurement, Reference
from tests.unit.control.rejection_reference import reference_of
from tests.unit.control.twin import Twin, step_differences

DT = 1e-3
ORDERS = (0.5625, 1.125, 1.0, 2.0, 3.0)


def bits(v: complex | float) -> bytes:
    v = complex(v)
    return struct.pack("<dd", v.real, v.imag)


RTOL = 1e-9  #: with the harmonic part on (0: to the last bit)


def same_within(a: Any, b: Any, rtol: float = 0.0) -> bool:
    if isinstance(a, tuple):
        return len(a) == len(b) and all(same_within(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if bits(a) == bits(b) or (a != a and b != b):
        return True
    if rtol == 0.0:
        return False
    if not (cmath.isfinite(a) or cmath.isfinite(b)):  # inf against nan on absurd inputs: the
        return True  # supervisor trips on either
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-3)


def differences(fast: Step[Any], slow: Step[Any], rtol: float = 0.0) -> list[str]:
    return step_differences(fast, slow, lambda a, b: same_within(a, b, rtol),
                            RejectionState._fields[1:])


OBS, HARM = "controller.rejection.observer=true", "controller.rejection.harmonic=true"
CLOSED_LOOP = [
    ("arc_lugre", "eccentricity", [OBS, HARM], 1.2),
    ("pid", "eccentricity", [HARM, "controller.rejection.harm_rate=20.0"], 1.2),
    ("pid", "strip-entry", [OBS], 1.3),  # through the entry: beyond the deadband, saturated
    ("fuzzy_imc", "force-variation", [OBS, "plant.preset=R"], 1.0),
]


@pytest.mark.parametrize("kind, scenario, sets, duration", CLOSED_LOOP,
                         ids=[f"{k}-{s}" for k, s, _, _ in CLOSED_LOOP])
def test_closed_loop_runs_match_the_frozen_form_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch, kind: str, scenario: str, sets: list[str],
        duration: float) -> None:
    tuned = CONFIG_DIR / "controller" / f"{kind}.yaml"
    cfg = load([tuned] if tuned.exists() else [],
               [f"controller.kind={kind}", f"loop.duration={duration}", "hardware.kind=sim",
                *sets], scenario)
    twins: list[Twin] = []
    real = bringup.make_controller

    def make(c: Any) -> Any:
        fast = real(c)
        rtol = RTOL if fast.config.harmonic else 0.0
        twins.append(Twin(fast, reference_of(fast), lambda f, s: differences(f, s, rtol)))
        return twins[-1]

    monkeypatch.setattr(bringup, "make_controller", make)
    outcome = bringup.run_lockstep(cfg)
    twin = twins[0]
    assert twin.cycles == round(duration * 1000)
    assert twin.mismatches == []
    u_obs = [r.diag["u_obs"] for r in outcome.records]
    if OBS in sets:  # the comparison saw the observer act, not only its deadband
        assert max(map(abs, u_obs)) > 0.01  # [rad/s]
    if HARM in sets:
        assert all(r.diag["harm_active"] == 1.0 for r in outcome.records)
        assert max(abs(r.diag["u_harm"]) for r in outcome.records) > 1e-3


# ---- random inputs ------------------------------------------------------------------------------
LOADED = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=0.08206)
MODELS = {"loaded": LOADED, "preset-R": dataclasses.replace(LOADED, preset="R", A2=0.0424),
          "open": CylinderParams(Ks=0.0, F_L0=20e3)}
CONFIGS = {
    "observer": RejectionConfig(observer=True),
    "both": RejectionConfig(observer=True, harmonic=True, harmonics=ORDERS),
    "harmonic-tight": RejectionConfig(harmonic=True, harmonics=ORDERS, harm_max=50.0,
                                      harm_rate=300.0, roll_speed_min=0.0),
    "no-deadband": RejectionConfig(observer=True, harmonic=True, harmonics=(1.0,),
                                   obs_deadband=0.0, obs_lead=0.0, harm_lead=0.0, obs_gain=0.3),
}
edge = st.sampled_from([0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, 1e300])


def wrapper(cfg_name: str, model_name: str) -> Rejecting:
    inner = PidController(PidConfig(), MODELS[model_name], DT)  # type: ignore[arg-type]
    return Rejecting(inner, CONFIGS[cfg_name], MODELS[model_name], DT)


@settings(max_examples=300, deadline=None)
@given(cfg_name=st.sampled_from(sorted(CONFIGS)), model_name=st.sampled_from(sorted(MODELS)),
       dx=st.floats(-2e-4, 2e-4), dp=st.floats(-5e6, 5e6), p_b=st.sampled_from([1.0e5, 1.0e6]),
       roll=st.one_of(st.floats(0.0, 40.0), edge, st.sampled_from([0.05, -1.0])),
       f=st.floats(-2e6, 2e6), r=st.floats(-3e7, 3e7), dxf=st.floats(-1e-5, 1e-5),
       vf=st.floats(-1e-3, 1e-3), phi=st.floats(0.0, 1e3), bias=st.floats(-1e4, 1e4),
       c=st.lists(st.complex_numbers(max_magnitude=3e4, allow_nan=False), min_size=5,
                  max_size=5),
       dt=st.one_of(st.just(DT), st.floats(1e-4, 5e-3), st.sampled_from([0.0, -1.0, math.nan])),
       poison=st.one_of(st.none(), st.tuples(st.sampled_from(["x", "p_a", "p_b"]), edge)),
       steps=st.integers(1, 3))
def test_random_inputs_match_the_frozen_form_bit_for_bit(
        cfg_name: str, model_name: str, dx: float, dp: float, p_b: float, roll: float,
        f: float, r: float, dxf: float, vf: float, phi: float, bias: float, c: list[complex],
        dt: float, poison: tuple[str, float] | None, steps: int) -> None:
    fast = wrapper(cfg_name, model_name)
    slow = reference_of(fast)
    p = fast.model
    x = 0.08206 + dx
    vals = {"x": x, "p_a": (p.load_force(x) + p.A2 * p_b) / p.A1 + dp, "p_b": p_b}
    if poison is not None:
        vals[poison[0]] = poison[1]
    meas = Measurement(0.0, vals["x"], vals["p_a"], vals["p_b"], 0.0, roll_speed=roll)
    ref = Reference(0.08206)
    # beyond roll_speed_max the fast form counts the speed as missing (the frozen form divided by
    # an underflowed complex there): the same as the frozen form without a roll speed
    seen = dataclasses.replace(meas, roll_speed=math.nan) if roll > fast.config.roll_speed_max \
        else meas
    start = fast.reset(meas, ref)
    s_fast = s_slow = start._replace(f=f, r=r, xf=x + dxf, vf=vf, phi=phi, bias=bias,
                                     c=tuple(c[:len(start.c)]))
    for k in range(steps):
        s = slow.update(s_slow, seen, ref, dt)
        fa = fast.update(s_fast, meas, ref, dt)
        assert differences(fa, s, RTOL if fast.config.harmonic else 0.0) == [], f"step {k}"
        s_fast, s_slow = fa.state, s.state
        meas, seen = (dataclasses.replace(m, x=m.x + 1e-6, p_a=m.p_a + 3e5) for m in (meas, seen))


def test_random_inputs_reach_the_projection_and_the_deadband() -> None:
    """The random test is only worth something if its inputs hit the rare branches."""
    x = 0.08206
    p_a = (LOADED.load_force(x) + LOADED.A2 * 1e6) / LOADED.A1
    before = Measurement(0.0, x, p_a, 1e6, 0.0, roll_speed=10.0)
    after = dataclasses.replace(before, p_a=p_a + 1e6)  # a 1 MPa jump
    fast = wrapper("harmonic-tight", "loaded")
    step = fast.update(fast.reset(before, Reference(x)), after, Reference(x), DT)
    assert max(abs(c) for c in step.state.c) == pytest.approx(50.0)  # on the disk's edge
    obs = wrapper("observer", "loaded")
    jump = obs.update(obs.reset(before, Reference(x)), after, Reference(x), DT)
    assert abs(jump.diag["dF_d_hat"]) > obs.config.obs_deadband  # beyond the deadband
    assert jump.diag["u_obs"] != 0.0


@pytest.mark.parametrize("field, value, says", [
    ("obs_omega", 3200.0, "past the loop's Nyquist frequency pi/T = 3142 rad/s"),
    ("harm_rate", 500.0, "2 x harm_rate x T >= 1"),
])
def test_rates_the_sampled_loop_cannot_take_are_refused(field: str, value: float,
                                                       says: str) -> None:
    """At 1 kHz an observer past Nyquist or an LMS step of 1 made the first command NaN (a
    non-finite-command trip at t = 0); just below each limit the add-on is built."""
    from agc_rt.errors import ConfigError

    model = CylinderParams()
    pid = PidController(PidConfig(), model, 1e-3)
    base = {"observer": True, "harmonic": True, "harmonics": (1.0,)}
    Rejecting(pid, RejectionConfig(**base, **{field: value * 0.98}), model, 1e-3)
    with pytest.raises(ConfigError, match=f"controller.rejection.{field}: .*{says}"):
        Rejecting(pid, RejectionConfig(**base, **{field: value}), model, 1e-3)


def test_a_lead_of_more_than_a_second_is_refused() -> None:
    from agc_rt.errors import ConfigError

    for field in ("obs_lead", "harm_lead"):
        RejectionConfig(**{field: 1.0})
        with pytest.raises(ConfigError, match=f"{field}: must be a finite number >= 0.0 and <= 1.0"):
            RejectionConfig(**{field: 1.0001})
