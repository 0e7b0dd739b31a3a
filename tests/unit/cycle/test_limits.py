import math

from agc_rt.config import LimitsConfig
from agc_rt.cycle.limits import Clip, shape
from agc_rt.types import Command

CFG = LimitsConfig(omega_max=100.0, slew_max=1.0e4)  # 10 rad/s per 1 ms


def test_passes_a_command_inside_the_limits() -> None:
    out, flags = shape(Command(5.0), 0.0, 1e-3, CFG)
    assert out.omega == 5.0 and flags == 0


def test_saturates_speed_then_slew() -> None:
    out, flags = shape(Command(500.0), 95.0, 1e-3, CFG)
    assert out.omega == 100.0 and flags == Clip.SPEED
    out, flags = shape(Command(500.0), 0.0, 1e-3, CFG)
    assert math.isclose(out.omega, 10.0) and flags == Clip.SPEED | Clip.SLEW
    out, flags = shape(Command(-50.0), 0.0, 1e-3, CFG)
    assert math.isclose(out.omega, -10.0) and flags == Clip.SLEW


def test_non_finite_becomes_zero_and_disable() -> None:
    for bad in (math.nan, math.inf, -math.inf):
        out, flags = shape(Command(bad), 3.0, 1e-3, CFG)
        assert out == Command(0.0, enable=False) and flags == Clip.NONFINITE
