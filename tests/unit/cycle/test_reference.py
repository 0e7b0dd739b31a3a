"""Reference generators: analytic derivatives against finite differences, S-curve shape facts."""

from __future__ import annotations

import math

import pytest

from agc_rt.cycle.reference import Hold, PaperSine, SCurve
from agc_rt.errors import ConfigError
from agc_rt.types import Reference


def _central(f, t: float, h: float) -> float:
    return (f(t + h) - f(t - h)) / (2.0 * h)


GENERATORS = [
    SCurve(x0=0.08206, dx=100e-6, t0=1.0, T_r=1.0),
    SCurve(x0=0.05, dx=-2e-3, t0=0.3, T_r=0.4),
    PaperSine(x0=0.082),
    PaperSine(x0=0.0, amplitude=0.003, omega=5.0, ramp=0.2),
]


@pytest.mark.parametrize("ref", GENERATORS, ids=lambda r: repr(r))
def test_analytic_derivatives_match_central_differences(ref) -> None:
    # central difference error is h^2/6 f''' ; with h = 1e-5 s and these smooth signals the
    # truncation error is < 1e-8 of the signal scale, round-off < 1e-9
    h = 1e-5
    ts = [0.05 + 0.0137 * k for k in range(700)]  # covers the moves, ends and the sine envelope
    scale = {name: max(abs(getattr(ref(t), name)) for t in ts) for name in ("v", "a", "j")}
    for t in ts:
        r = ref(t)
        for lower, upper in (("x", "v"), ("v", "a"), ("a", "j")):
            fd = _central(lambda s: getattr(ref(s), lower), t, h)
            assert abs(fd - getattr(r, upper)) <= 1e-6 * scale[upper], (t, lower, upper)


def test_scurve_endpoints_and_peak() -> None:
    dx, T = 100e-6, 1.0
    ref = SCurve(x0=0.08206, dx=dx, t0=1.0, T_r=T)
    for t in (0.0, 1.0, 2.0, 5.0):
        r = ref(t)
        assert r.v == 0.0 and r.a == 0.0 and r.j == 0.0
    assert ref(1.0).x == 0.08206
    assert ref(2.0).x == pytest.approx(0.08206 + dx, abs=1e-15)
    # the polynomial itself reaches zero v, a, j at the ends (not only the clamps)
    for r in (1e-9, 1 - 1e-9):
        s = ref(1.0 + r * T)
        assert abs(s.v) < 1e-12 * dx and abs(s.a) < 1e-10 * dx and abs(s.j) < 1e-5 * dx
    mid = ref(1.5)
    assert mid.v == pytest.approx(2.1875 * dx / T, rel=1e-12)  # 35/16
    assert mid.x == pytest.approx(0.08206 + dx / 2, abs=1e-16)
    assert mid.j == pytest.approx(-52.5 * dx / T**3, rel=1e-12)  # extreme jerk at r = 1/2
    peak_a = max(abs(ref(1.0 + k / 20000).a) for k in range(20001))
    assert peak_a == pytest.approx(7.513 * dx / T**2, rel=1e-3)


def test_paper_sine_values() -> None:
    ref = PaperSine(x0=0.082)
    assert ref(0.0) == Reference(0.082, 0.0, 0.0, 0.0)
    # envelope 1 - exp(-0.01 t^3): 63 % at t = 0.01^(-1/3)
    t = 0.01 ** (-1 / 3)
    assert ref(t).x - 0.082 == pytest.approx(0.002 * math.sin(2 * t) * (1 - math.exp(-1)), rel=1e-12)
    # at full amplitude the velocity peak is a w = 4 mm/s
    assert max(abs(ref(20 + k * 1e-3).v) for k in range(4000)) == pytest.approx(4e-3, rel=1e-4)


def test_hold() -> None:
    assert Hold(x0=0.05)(123.0) == Reference(0.05, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (SCurve, {"x0": 0.08, "dx": 1e-5, "T_r": 0.0}, "T_r"),
        (SCurve, {"x0": float("nan"), "dx": 1e-5}, "x0"),
        (SCurve, {"x0": 0.08, "dx": "big"}, "dx"),
        (PaperSine, {"x0": 0.08, "ramp": -1.0}, "ramp"),
        (PaperSine, {"x0": 0.08, "omega": float("inf")}, "omega"),
        (Hold, {"x0": True}, "x0"),
    ],
)
def test_bad_config_is_a_config_error(cls, kwargs, field) -> None:
    with pytest.raises(ConfigError, match=rf"^reference\.{field}: "):
        cls(**kwargs)
