"""The fast ARC update against the frozen readable form (tests/unit/control/arc_reference.py), to
the last bit: in the closed loop (both run on every cycle, each on its own state) and on random inputs that
reach every branch (bounds, saturation, non-finite values, signed zeros, the smooth robust terms,
preset R, other Stribeck exponents, every acceleration source)."""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agc_rt import bringup
from agc_rt.config import CONFIG_DIR, load
from agc_rt.control.arc import (ArcConfig, ArcLugreController, ArcLugrePaperController,
                                ArcPlusConfig, ArcState)
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Measurement, Reference
from tests.unit.control.arc_reference import reference_of
from tests.unit.control.twin import Twin, step_differences

DT = 1e-3
STATE_FIELDS = ArcState._fields[:13]  # the fields the frozen form knows


def bits(v: float) -> bytes:
    return struct.pack("<d", float(v))


def same(a: float, b: float) -> bool:
    return bits(a) == bits(b) or (a != a and b != b)


def differences(fast: Step[Any], slow: Step[Any]) -> list[str]:
    return step_differences(fast, slow, same, STATE_FIELDS)


STEP = ["reference.t0=0.2", "reference.T_r=0.5"]  # the step inside the short run
CLOSED_LOOP = [
    ("arc_lugre", "step-10um", "nominal", STEP),
    ("arc_lugre", "paper-sine", "experiment", []),
    ("arc_lugre_paper", "step-100um", "nominal", STEP),
    ("arc_lugre_paper", "paper-sine", "ideal", ["controller.robust=smooth"]),
    ("arc_lugre", "step-50um", "experiment", [*STEP, "plant.preset=R",
                                              "controller.accel_source=model", "controller.kI=50.0"]),
]


@pytest.mark.parametrize("kind, scenario, condition, sets", CLOSED_LOOP,
                         ids=[f"{k}-{s}-{c}" for k, s, c, _ in CLOSED_LOOP])
def test_closed_loop_runs_match_the_frozen_form_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch, kind: str, scenario: str, condition: str,
        sets: list[str]) -> None:
    cfg = load([CONFIG_DIR / "conditions" / f"{condition}.yaml"],
               [f"controller.kind={kind}", "loop.duration=1.2", "hardware.kind=sim", *sets],
               scenario)
    twins: list[Twin] = []
    real = bringup.make_controller

    def make(c: Any) -> Any:
        fast = real(c)
        twins.append(Twin(fast, reference_of(fast), differences))
        return twins[-1]

    monkeypatch.setattr(bringup, "make_controller", make)
    outcome = bringup.run_lockstep(cfg)
    twin = twins[0]
    assert outcome.result.trip is None
    assert twin.cycles == 1200
    assert twin.mismatches == []
    # the run moved: the comparison saw a motion, not a rest
    xs = [r.meas.x for r in outcome.records]
    assert max(xs) - min(xs) > 5e-6


# ---- random inputs ----------------------------------------------------------------------------
LOADED = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=0.08206)
MODELS = {
    "open": CylinderParams(Ks=0.0, F_L0=20e3),
    "loaded": LOADED,
    "preset-R": dataclasses.replace(LOADED, preset="R", A2=0.0424),
    "stribeck-1.5": dataclasses.replace(LOADED, stribeck_exp=1.5),
}
CONFIGS = {
    "paper": ArcConfig(),
    "paper-smooth": ArcConfig(robust="smooth"),
    "paper-no-dc": ArcConfig(dc_f3=False, dc_spring=False, k2s2=1e4, k3s2=20.0, w3=1e-12),
    "plus": ArcPlusConfig(),
    "plus-eso-kI": ArcPlusConfig(accel_source="eso", kI=30.0, dc_friction=False, vel_blend_exp=1.0),
    "plus-model-noblend": ArcPlusConfig(accel_source="model", vel_blend_omega=0.0),
    "plus-tight": ArcPlusConfig(theta_min=(0.99, 0.99, 0.99), theta_max=(1.01, 1.01, 1.01),
                                dn_bounds=(5.9e5, 6.1e5), u_max=5.0, Gamma=(1e19, 1e13, 1e13, 1e12)),
}


def controller(cfg_name: str, model_name: str) -> Any:
    cfg = CONFIGS[cfg_name]
    cls = ArcLugreController if isinstance(cfg, ArcPlusConfig) else ArcLugrePaperController
    return cls(cfg, MODELS[model_name], DT)  # type: ignore[arg-type]


edge = st.sampled_from([0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, -1e-300, 1e300])
small = st.one_of(st.floats(-1e-3, 1e-3), st.sampled_from([0.0, -0.0]))


@settings(max_examples=400, deadline=None)
@given(cfg_name=st.sampled_from(sorted(CONFIGS)), model_name=st.sampled_from(sorted(MODELS)),
       dx=st.floats(-2e-4, 2e-4), v=small, a=st.floats(-1.0, 1.0), dp=st.floats(-5e6, 5e6),
       omega=st.one_of(st.floats(-400, 400), edge), n_prev=st.floats(-400, 400),
       rv=small, ra=st.one_of(st.floats(-2.0, 2.0), st.sampled_from([0.0, -0.0])),
       rj=st.floats(-100.0, 100.0), th=st.floats(0.0, 1.0), dn=st.floats(-4e6, 4e6),
       z=st.floats(-1.2, 1.2), ie1=st.floats(-1e-5, 1e-5), vbw=small,
       dt=st.one_of(st.just(DT), st.floats(1e-4, 5e-3), st.sampled_from([0.0, -1.0, math.nan])),
       poison=st.one_of(st.none(), st.tuples(st.sampled_from(["x", "p_a", "p_b", "rx", "rv"]), edge)),
       steps=st.integers(1, 3))
def test_random_inputs_match_the_frozen_form_bit_for_bit(
        cfg_name: str, model_name: str, dx: float, v: float, a: float, dp: float, omega: float,
        n_prev: float, rv: float, ra: float, rj: float, th: float, dn: float, z: float,
        ie1: float, vbw: float, dt: float, poison: tuple[str, float] | None, steps: int) -> None:
    fast = controller(cfg_name, model_name)
    slow = reference_of(fast)
    p = fast.model
    x = 0.08206 + dx
    p_b = 1.0e6
    p_a = (p.load_force(x) + p.A2 * p_b) / p.A1 + dp
    vals = {"x": x, "p_a": p_a, "p_b": p_b, "rx": 0.08206, "rv": rv}
    if poison is not None:
        vals[poison[0]] = poison[1]
    meas = Measurement(0.0, vals["x"], vals["p_a"], vals["p_b"], omega)
    ref = Reference(vals["rx"], vals["rv"], ra, rj)
    lo, hi = fast.bounds
    thetas = [lo[j] + th * (hi[j] - lo[j]) for j in range(3)]
    zm = fast.z_max
    args = (x - DT * v, v, a, *thetas, dn, z * zm, -z * zm, ie1, False, n_prev, vbw)
    s_fast, s_slow = ArcState(*args), ArcState(*args)
    for k in range(steps):  # a few steps: the bounds and the saturation get hit on the way
        try:
            s = slow.update(s_slow, meas, ref, dt)
        except ArithmeticError as err:
            # absurd finite inputs make the frozen form raise (a gap it had: r**lambda overflows
            # for lambda != 2 at 1e300 m/s, a 1e300 m position makes g3 zero); the loop turns that
            # into a trip. The fast form must fail the same way
            with pytest.raises(type(err)):
                fast.update(s_fast, meas, ref, dt)
            return
        f = fast.update(s_fast, meas, ref, dt)
        assert differences(f, s) == [], f"step {k}"
        s_fast, s_slow = f.state, s.state
        meas = dataclasses.replace(meas, x=meas.x + 1e-6, omega=f.command.omega)


def test_random_inputs_reach_the_saturation_and_the_bounds() -> None:
    """The random test is only worth something if its inputs hit the rare branches."""
    fast = controller("plus-tight", "loaded")
    p = fast.model
    x = 0.08206
    p_a = (p.load_force(x) + p.A2 * 1e6) / p.A1 + 2e6
    step = fast.update(fast.reset(Measurement(0.0, x, p_a, 1e6, 0.0), Reference(x)),
                       Measurement(0.0, x + 5e-5, p_a, 1e6, 0.0), Reference(x, 1e-3, 1.0), DT)
    assert step.diag["saturated"] == 1.0
    lo, hi = fast.bounds
    assert step.state.th4 in (lo[3], hi[3]) or step.state.th1 in (lo[0], hi[0])
    assert differences(step, reference_of(fast).update(
        fast.reset(Measurement(0.0, x, p_a, 1e6, 0.0), Reference(x)),
        Measurement(0.0, x + 5e-5, p_a, 1e6, 0.0), Reference(x, 1e-3, 1.0), DT)) == []
