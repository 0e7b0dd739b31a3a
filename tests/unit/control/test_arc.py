"""ARC-LuGre on frozen inputs: projection, bumpless start, the model compensation against closed
forms, the corrected observer laws, the exact bristle update against scipy, anti-windup, bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from agc_rt.config import CONFIG_DIR, build, read_yaml
from agc_rt.control import lugre
from agc_rt.control.adaptation import clip, project, projected_step
from agc_rt.control.arc import (
    ArcConfig,
    ArcLugreController,
    ArcLugrePaperController,
    ArcPlusConfig,
    ArcState,
)
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams
from agc_rt.types import Measurement, Reference

DT = 1e-3
OPEN = CylinderParams(Ks=0.0, F_L0=20e3)
LOADED = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=0.08206)
X0 = 0.08206


def rest_measurement(p: CylinderParams, x: float = X0, p_b: float = 1.0e6) -> Measurement:
    """Static balance A1 p_a - A2 p_b = load at x, the motor at the leakage holding speed."""
    p_a = (p.load_force(x) + p.A2 * p_b) / p.A1
    return Measurement(0.0, x, p_a, p_b, p.C_t * (p_a - p_b) / p.Dp)


# ---- projection ---------------------------------------------------------------------------------
def test_projection_zeroes_only_the_outward_rates() -> None:
    assert project(1.0, 5.0, 0.0, 1.0) == 0.0
    assert project(1.0, -5.0, 0.0, 1.0) == -5.0
    assert project(0.0, -5.0, 0.0, 1.0) == 0.0
    assert project(0.0, 5.0, 0.0, 1.0) == 5.0
    assert project(0.5, -5.0, 0.0, 1.0) == -5.0
    assert projected_step(0.5, math.nan, DT, 0.0, 1.0) == (0.5, 0.0)
    assert clip(math.nan, 0.0, 2.0) == 1.0


@settings(max_examples=300, deadline=None)
@given(lo=st.floats(-1e6, 1e6), width=st.floats(1e-6, 1e6), a=st.floats(0, 1), b=st.floats(0, 1),
       rate=st.floats(-1e12, 1e12), dt=st.floats(1e-5, 1e-1))
def test_projected_step_stays_in_the_box_and_keeps_the_lyapunov_inequality(
        lo: float, width: float, a: float, b: float, rate: float, dt: float) -> None:
    hi = lo + width
    theta_hat, theta_true = lo + a * width, lo + b * width
    new, eff = projected_step(theta_hat, rate, dt, lo, hi)
    assert lo <= new <= hi
    # theta~ (Proj(tau) - tau) <= 0: the property the proof of sec. 2.4 uses
    assert (theta_hat - theta_true) * (project(theta_hat, rate, lo, hi) - rate) <= 0.0
    assert eff * rate >= 0.0  # the effective rate never points against the demanded one


# ---- start and equilibrium ----------------------------------------------------------------------
@pytest.mark.parametrize("cls", [ArcLugreController, ArcLugrePaperController])
@pytest.mark.parametrize("model", [OPEN, LOADED], ids=["open", "loaded"])
def test_start_at_rest_is_bumpless_at_the_leakage_holding_speed(cls: type, model: CylinderParams) -> None:
    ctrl = cls(cls.Config(), model, DT)
    m = rest_measurement(model)
    ref = Reference(X0)
    state = ctrl.reset(m, ref)
    # dn starts at the measured static force, so no start-up transient
    x3 = model.A1 * m.p_a - model.A2 * m.p_b
    assert state.th4 == pytest.approx(x3 - model.Ks * (X0 - model.x_ref))
    step = ctrl.update(state, m, ref, DT)
    n_hold = model.C_t * (m.p_a - m.p_b) / model.Dp
    assert step.command.omega == pytest.approx(n_hold, rel=1e-9)
    assert step.diag["e1"] == 0.0 and step.diag["e3"] == pytest.approx(0.0, abs=1e-6)
    assert set(step.diag) == set(ctrl.diag_fields)
    assert all(math.isfinite(v) for v in step.diag.values())


def test_preset_r_holds_with_the_single_chamber_leakage() -> None:
    p = dataclasses.replace(OPEN, preset="R", A2=0.0424)
    ctrl = ArcLugreController(ArcPlusConfig(), p, DT)
    m = rest_measurement(p)
    step = ctrl.update(ctrl.reset(m, Reference(X0)), m, Reference(X0), DT)
    flow = p.C_ip * (m.p_a - p.p_acc) + p.C_ic * (m.p_a - m.p_b)
    assert step.command.omega == pytest.approx(flow / p.Dp, rel=1e-9)


def test_model_compensation_is_the_compression_flow_of_the_desired_force_rate() -> None:
    # On the reference at a velocity reversal (xd' = 0, xd'' = a, xd''' = j), with the force at
    # alpha2 and no adaptation, the desired-compensation ARC must command exactly the pump flow that
    # builds the force rate m xd''' + (sigma1 + sigma2) xd'' in the chambers, plus the leakage.
    p = LOADED
    # (velocity from the ESO alone: the pump-speed blend is tested on its own below)
    cfg = ArcPlusConfig(Gamma=(0.0, 0.0, 0.0, 0.0), gamma1=0.0, gamma2=0.0, vel_blend_omega=0.0)
    ctrl = ArcLugreController(cfg, p, DT)
    a, j = 2.0e-3, -5.0e-2
    ref = Reference(X0, 0.0, a, j)
    th4 = 600e3
    force = p.Ks * (X0 - p.x_ref) + th4 + p.m * a  # alpha2 on the reference
    p_b = 1.0e6
    p_a = (force + p.A2 * p_b) / p.A1
    meas = Measurement(0.0, X0, p_a, p_b, 0.0)
    # ESO state whose prediction lands exactly on the sample: velocity 0, acceleration a
    state = ArcState(X0 + 0.5 * DT * DT * a, -DT * a, a, p.sigma0, p.sigma1, p.sigma1 + p.sigma2,
                     th4, 0.0, 0.0, 0.0, False)
    step = ctrl.update(state, meas, ref, DT)
    V1, V2 = p.volumes(X0)
    g3 = p.beta_e * p.Dp * (p.A1 / V1 + p.A2 / V2)
    leak = p.C_t * (p_a - p_b) / p.Dp
    expected = leak + (p.m * j + (p.sigma1 + p.sigma2) * a) / g3
    assert step.diag["e1"] == 0.0 and step.diag["e2"] == pytest.approx(0.0, abs=1e-15)
    assert step.command.omega == pytest.approx(expected, rel=1e-9)


# ---- observers ---------------------------------------------------------------------------------
def test_observer_corrections_have_the_corrected_signs() -> None:
    # sec. 2.4: z1' = v - s z1 - gamma1 c, but z2' = v - s z2 + gamma2 s c (the paper has -gamma2)
    p = OPEN
    v = 2.0e-3
    y = X0 + 1e-6  # e1 > 0 and the ESO at v: c = e2 = k1 e1 > 0
    ref = Reference(X0, v, 0.0, 0.0)
    meas = dataclasses.replace(rest_measurement(p), x=y)
    z0 = 3.0e-6
    base = ArcState(y - DT * v, v, 0.0, p.sigma0, p.sigma1, p.sigma1 + p.sigma2, 20e3, z0, z0, 0.0,
                    False)
    outs = {}
    for g in (0.0, 0.1):
        cfg = ArcConfig(gamma1=g, gamma2=g, Gamma=(0.0, 0.0, 0.0, 0.0))
        outs[g] = ArcLugrePaperController(cfg, p, DT).update(base, meas, ref, DT)
    c = outs[0.1].diag["c"]
    assert c > 0.0
    lg = lugre.LugreParams.from_cylinder(p)
    s = lugre.s_rate(v, lg, 1e-6)
    e = math.exp(-s * DT)

    def closed(b: float) -> float:  # z' = b - s z over DT, from z0
        return z0 * e + b / s * (1.0 - e)

    assert outs[0.0].state.z1 == pytest.approx(closed(v), rel=1e-12)
    assert outs[0.1].state.z1 == pytest.approx(closed(v - 0.1 * c), rel=1e-9)
    assert outs[0.1].state.z2 == pytest.approx(closed(v + 0.1 * s * c), rel=1e-9)
    assert outs[0.1].state.z1 < outs[0.0].state.z1 < outs[0.1].state.z2


def test_open_loop_observer_follows_the_lugre_ode_at_high_speed() -> None:
    # s T = |v| T / g = 1.3 at 13 mm/s: explicit Euler would be inaccurate; the exact step is not
    p = OPEN
    v = 13e-3
    cfg = ArcPlusConfig(Gamma=(0.0, 0.0, 0.0, 0.0), gamma1=0.0, gamma2=0.0, dc_friction=True)
    ctrl = ArcLugreController(cfg, p, DT)
    lg = lugre.LugreParams.from_cylinder(p)
    state = ctrl.reset(rest_measurement(p), Reference(X0))
    state = state._replace(z1=-1.0e-5, z2=-1.0e-5)
    meas = rest_measurement(p)
    n = 5
    for k in range(n):
        state = ctrl.update(state, meas, Reference(X0, v), DT).state

    def rhs(t: float, z: list[float]) -> list[float]:
        return [v - (math.sqrt(v * v + 1e-12) - 1e-6) / lugre.g(v, lg) * z[0]]

    ref = solve_ivp(rhs, (0.0, n * DT), [-1.0e-5], method="Radau", rtol=1e-11, atol=1e-16)
    assert state.z1 == pytest.approx(ref.y[0, -1], rel=1e-7)
    assert abs(state.z1) <= p.z_max


@settings(max_examples=60, deadline=None)
@given(dx=st.floats(-50e-6, 50e-6), v=st.floats(-0.02, 0.02), a=st.floats(-1.0, 1.0),
       dp=st.floats(-2e6, 2e6), steps=st.integers(1, 30))
def test_estimates_stay_in_their_bounds_for_any_input(dx: float, v: float, a: float, dp: float,
                                                     steps: int) -> None:
    p = LOADED
    for cls in (ArcLugreController, ArcLugrePaperController):
        ctrl = cls(cls.Config(Gamma=(1e19, 1e13, 1e13, 1e11), gamma1=10.0, gamma2=10.0), p, DT)
        m0 = rest_measurement(p)
        state = ctrl.reset(m0, Reference(X0))
        meas = dataclasses.replace(m0, x=X0 + dx, p_a=m0.p_a + dp)
        lo, hi = ctrl.bounds
        for _ in range(steps):
            step = ctrl.update(state, meas, Reference(X0, v, a), DT)
            state = step.state
            ths = (state.th1, state.th2, state.th3, state.th4)
            assert all(lo[i] <= ths[i] <= hi[i] for i in range(4))
            assert abs(state.z1) <= ctrl.z_max and abs(state.z2) <= ctrl.z_max
            assert abs(step.command.omega) <= ctrl.config.u_max


# ---- saturation, bad input, config -------------------------------------------------------------
def test_anti_windup_freezes_dn_and_the_integral_when_saturated() -> None:
    p = LOADED
    ctrl = ArcLugreController(ArcPlusConfig(), p, DT)
    m = rest_measurement(p)
    state = ctrl.reset(m, Reference(X0))
    far = Reference(X0 + 5e-3)  # 5 mm: saturates
    for _ in range(3):
        step = ctrl.update(state, m, far, DT)
        assert step.command.omega == pytest.approx(300.0)
        assert step.diag["saturated"] == 1.0
        assert step.state.th4 == state.th4 and step.state.ie1 == state.ie1
        state = step.state


def test_non_finite_input_keeps_the_memory_and_asks_for_a_trip() -> None:
    ctrl = ArcLugreController(ArcPlusConfig(), OPEN, DT)
    m = rest_measurement(OPEN)
    state = ctrl.reset(m, Reference(X0))
    step = ctrl.update(state, dataclasses.replace(m, p_a=math.nan), Reference(X0), DT)
    assert step.state is state
    assert math.isnan(step.command.omega)
    assert set(step.diag) == set(ctrl.diag_fields)
    # a bad dt falls back to the nominal period
    assert math.isfinite(ctrl.update(state, m, Reference(X0), -1.0).command.omega)


@pytest.mark.parametrize("cls", [ArcLugreController, ArcLugrePaperController])
def test_a_law_that_overflows_asks_for_a_trip_never_a_quiet_zero(cls: type) -> None:
    # k1 = 1e308 is a finite config value; on a 1 um error the law's products overflow to
    # inf - inf. The command must be NaN (the supervisor trips at once, saying why), not the
    # 0 rad/s a saturation clip once turned it into while the gap sagged for seconds.
    ctrl = cls(dataclasses.replace(cls.Config(), k1=1e308), LOADED, DT)
    m = rest_measurement(LOADED)
    state = ctrl.reset(m, Reference(X0))
    step = ctrl.update(state, m, Reference(X0 + 1e-6), DT)
    assert math.isnan(step.command.omega)


def test_smooth_robust_terms_are_dissipative() -> None:
    p = OPEN
    ctrl = ArcLugrePaperController(ArcConfig(robust="smooth"), p, DT)
    m = rest_measurement(p)
    state = ctrl.reset(m, Reference(X0))
    step = ctrl.update(state, dataclasses.replace(m, p_a=m.p_a + 1e4), Reference(X0), DT)
    d = step.diag
    assert d["e3"] > 0.0 and d["u_s2"] < 0.0  # e3 u_s2 <= 0
    assert d["alpha2s2"] * d["e2"] <= 0.0


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"k1": 0.0}, "controller.k1"),
    ({"k3s1": -1.0}, "controller.k3s1"),
    ({"Gamma": (1.0, -1.0, 0.0, 0.0)}, "controller.Gamma"),
    ({"theta0": (5.0, 1.0, 1.0)}, r"controller.theta0\[0\]"),
    ({"theta_min": (0.0, 0.0, 0.0)}, r"controller.theta_min\[0\]"),
    ({"dn_bounds": (1.0, -1.0)}, "controller.dn_bounds"),
    ({"eso_omega": 1e5}, "controller.eso_omega"),
    ({"vel_blend_omega": -1.0}, "controller.vel_blend_omega"),
    ({"vel_blend_exp": math.nan}, "controller.vel_blend_exp"),
])
def test_bad_config_names_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        ArcLugreController(ArcPlusConfig(**kwargs), OPEN, DT)


def test_each_kind_takes_its_own_config_and_the_shipped_overlays_parse() -> None:
    with pytest.raises(ConfigError, match="arc_lugre_paper"):
        ArcLugrePaperController(ArcPlusConfig(), OPEN, DT)
    with pytest.raises(ConfigError, match="arc_lugre"):
        ArcLugreController(ArcConfig(), OPEN, DT)
    with pytest.raises(ConfigError, match="controller.kp_flow"):
        ArcPlusConfig(kp_flow=-1.0)
    for cls, name in ((ArcLugreController, "arc_lugre"), (ArcLugrePaperController, "arc_lugre_paper")):
        data = read_yaml(CONFIG_DIR / "controller" / f"{name}.yaml")["controller"]
        cfg = build(cls.Config, {k: v for k, v in data.items() if k != "kind"}, "controller")
        assert cls(cfg, OPEN, DT).config == cfg
    # the tuned overlay and the dataclass defaults agree (the defaults ARE the tuned values)
    tuned = read_yaml(CONFIG_DIR / "controller" / "arc_lugre.yaml")["controller"]
    for key, value in tuned.items():
        if key != "kind":
            expected = tuple(value) if isinstance(value, list) else value
            assert getattr(ArcPlusConfig(), key) == expected, key


# ---- velocity blend with the pump speed (docs/controllers.md 2.10) -------------------------------
def _share(p: CylinderParams, x: float) -> float:
    """Quasi-static share of the pump flow that moves the piston: K_h1/(K_h1 + Ks), chamber 1."""
    kh1 = p.beta_e * p.A1 ** 2 / (p.V01 + p.A1 * x)
    return kh1 / (kh1 + p.Ks)


@pytest.mark.parametrize("model", [OPEN, LOADED], ids=["open", "loaded"])
def test_velocity_blend_answers_a_pump_speed_step_before_the_position_moves(
        model: CylinderParams) -> None:
    wb, ex, dn = 10.0, 2.0, 3.0
    ctl = ArcLugreController(ArcPlusConfig(vel_blend_omega=wb, vel_blend_exp=ex), model, DT)
    meas = rest_measurement(model)
    ref = Reference(X0)
    state = ctl.reset(meas, ref)
    # the motor speeds up by dn while the sensor still shows the old position: the ESO sees
    # nothing yet; the blend sees share^ex of the pump's piston speed (half of it: trapezoid),
    # less the 10 rad/s low-pass's first step
    step = ctl.update(state, dataclasses.replace(meas, omega=meas.omega + dn), ref, DT)
    share = _share(model, X0)
    v_pump = share * model.Dp * 0.5 * dn / model.A1
    expected = share ** ex * v_pump * math.exp(-wb * DT)
    assert step.diag["x2_hat"] == pytest.approx(expected, rel=1e-9)
    assert step.diag["x2_hat"] != 0.0
    # without the blend the same input gives the ESO's zero
    plain = ArcLugreController(ArcPlusConfig(vel_blend_omega=0.0), model, DT)
    s0 = plain.reset(meas, ref)
    assert plain.update(s0, dataclasses.replace(meas, omega=meas.omega + dn), ref, DT
                        ).diag["x2_hat"] == 0.0


def test_velocity_blend_is_unbiased_when_pump_and_sensor_agree() -> None:
    # open gap: a steady ramp at v with the pump delivering A1 v plus the leakage; the blend
    # must converge to v exactly (the complementary filter adds nothing where both agree)
    p, v = OPEN, 2.0e-3
    ctl = ArcLugreController(ArcPlusConfig(vel_blend_omega=10.0), p, DT)
    meas = rest_measurement(p)
    state = ctl.reset(meas, Reference(X0))
    n_run = (p.A1 * v + p.C_t * (meas.p_a - meas.p_b)) / p.Dp
    step = None
    for k in range(1, 4001):
        x = X0 + v * k * DT
        step = ctl.update(state, dataclasses.replace(meas, x=x, omega=n_run),
                          Reference(x, v), DT)
        state = step.state
    assert step is not None
    assert step.diag["x2_hat"] == pytest.approx(v, rel=1e-6)
    assert step.diag["v_blend"] == pytest.approx(0.0, abs=1e-9)
