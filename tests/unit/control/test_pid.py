import math

import pytest

from agc_rt.control.pid import PidConfig, PidController
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams
from agc_rt.types import Measurement, Reference

MODEL = CylinderParams()
DT = 1e-3


def meas(x: float, p_a: float = 10e6, p_b: float = 1e6) -> Measurement:
    return Measurement(0.0, x, p_a, p_b, 0.0)


def test_gains_follow_the_crossover_design() -> None:
    ctrl = PidController(PidConfig(wc=40.0), MODEL, DT)
    kq = MODEL.Dp / MODEL.A1
    assert ctrl.kp == pytest.approx(40.0 / kq)  # 9.7e5 (rad/s)/m in docs/controls.md 3.1
    assert ctrl.kp == pytest.approx(9.67e5, rel=1e-2)
    assert ctrl.ki == pytest.approx(ctrl.kp * 40.0 / 4.0)


def test_reset_is_bumpless_at_the_leakage_holding_speed() -> None:
    ctrl = PidController(PidConfig(), MODEL, DT)
    m = meas(0.082)
    state = ctrl.reset(m, Reference(0.082))
    step = ctrl.update(state, m, Reference(0.082), DT)
    n_hold = MODEL.C_t * 9e6 / MODEL.Dp  # flow that feeds C_t (p_a - p_b)
    assert step.command.omega == pytest.approx(n_hold, rel=1e-6)


def test_flow_feed_forward_is_a1_over_dp_times_velocity() -> None:
    ctrl = PidController(PidConfig(ki=0.0), MODEL, DT)
    m = meas(0.082, 1e6, 1e6)
    state = ctrl.reset(m, Reference(0.082))
    step = ctrl.update(state, m, Reference(0.082, v=1e-3), DT)
    assert step.diag["u_ff"] == pytest.approx(MODEL.A1 / MODEL.Dp * 1e-3)
    assert step.command.omega == pytest.approx(step.diag["u_ff"])


def test_saturation_stops_the_integral() -> None:
    ctrl = PidController(PidConfig(), MODEL, DT)
    m = meas(0.080, 1e6, 1e6)
    state = ctrl.reset(m, Reference(0.080))
    big = Reference(0.090)  # 10 mm error: saturates
    for _ in range(5):
        step = ctrl.update(state, m, big, DT)
        state = step.state
        assert step.command.omega == pytest.approx(MODEL.n_max)
        assert step.diag["saturated"] == 1.0
    assert state.i == pytest.approx(0.0)


def test_bad_config_names_the_key() -> None:
    with pytest.raises(ConfigError, match="controller.wc"):
        PidConfig(wc=0.0)
    assert math.isfinite(PidController(PidConfig(kp=1.0, ki=0.0), MODEL, DT).kp)
