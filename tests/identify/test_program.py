"""The excitation programs: kinematics in closed form, the window check, config errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_rt.config import load_tree
from agc_rt.errors import ConfigError
from agc_rt.identify.program import EXPERIMENTS, IdentifyProgram, sweep_speeds
from agc_rt.identify.sequence import Window, experiment_tree
from tests.identify.conftest import SIM


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_programs_start_and_end_at_rest_at_x0_and_v_is_dx_dt(name: str) -> None:
    p = IdentifyProgram(0.08, name, v_max=0.011)
    t = np.arange(0.0, p.duration + 0.2, 5e-4)
    ref = [p(ti) for ti in t]
    x = np.array([r.x for r in ref])
    v = np.array([r.v for r in ref])
    assert x[0] == pytest.approx(0.08, abs=1e-12) and v[0] == 0.0
    assert x[-1] == pytest.approx(0.08, abs=1e-9) and v[-1] == 0.0
    # position is continuous (no jump bigger than v_max dt) and v integrates to x
    assert np.abs(np.diff(x)).max() <= 0.011 * 5e-4 * 1.001
    integral = 0.08 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 5e-4)])
    # the trapezoid errs by |jump| dt/2 at each velocity step between segments
    assert np.abs(integral - x).max() < 2e-8 + len(p.segments) * 0.011 * 5e-4
    lo, hi = p.extent()
    assert lo <= x.min() + 1e-9 and hi >= x.max() - 1e-9
    assert np.abs(v).max() <= 0.011 * 1.0001


def test_sweep_levels_are_log_spaced_over_the_range() -> None:
    p = IdentifyProgram(0.08, "sweep", v_max=0.01, v_min=1e-4, levels=5)
    s = sweep_speeds(p)
    assert s[0] == pytest.approx(1e-4) and s[-1] == pytest.approx(0.01)
    assert np.allclose(np.diff(np.log(s)), math.log(10.0) / 2)
    # each level's velocity is held: ascending one way, descending the other
    levels = [seg for seg in p.segments if seg.tag == "level"]
    assert [abs(seg.v0) for seg in levels[:10]] == pytest.approx(s + s[::-1])
    assert {math.copysign(1, seg.v0) for seg in levels[:5]} == {1.0}
    assert {math.copysign(1, seg.v0) for seg in levels[5:10]} == {-1.0}
    # then out and back at each plateau speed, passes times, the same travel each way
    plateau = levels[10:]
    assert len(plateau) == 2 * p.passes * len(p.plateaus)
    assert [seg.v0 for seg in plateau[:8]] == pytest.approx(
        [s * f * 0.01 for f in p.plateaus for s in (1, -1)])
    assert all(abs(seg.x_end - seg.x0) == pytest.approx(p.traverse) for seg in plateau)


def test_the_sweep_traverses_fill_the_window_on_the_side_with_room() -> None:
    tree = load_tree([], SIM)
    for lo, hi, way, room in ((0.065, 0.098, 1, 0.018), (0.050, 0.085, -1, 0.030)):
        t = experiment_tree(tree, "sweep", Window(lo, hi, 0.011))
        ref = t["reference"]
        assert ref["direction"] == way
        # the room on that side less the ramps' overshoot and 0.3 mm; at most 20 mm
        assert min(room, 0.020) - 0.6e-3 < ref["traverse"] <= min(room - 0.3e-3, 0.020)
        p = IdentifyProgram(**{k: v for k, v in ref.items() if k != "kind"})
        x_lo, x_hi = p.extent()
        assert lo <= x_lo and x_hi <= hi


def test_the_window_is_checked_before_anything_moves() -> None:
    tree = load_tree([], SIM)
    small = Window(0.078, 0.083, 0.011)
    with pytest.raises(ConfigError, match="needs .* mm of stroke"):
        experiment_tree(tree, "sweep", small)
    with pytest.raises(ConfigError, match="start position 80.000 mm is outside"):
        experiment_tree(tree, "motor", Window(0.081, 0.09, 0.01))
    # the runner goes the way that has room, and narrows the supervisor's limits to the window
    t = experiment_tree(tree, "sweep", Window(0.060, 0.0805, 0.011))
    assert t["reference"]["direction"] == -1
    assert t["safety"]["x_min"] == pytest.approx(0.0595) and t["safety"]["x_max"] == pytest.approx(0.081)
    assert t["controller"] == {"kind": "pid", "wc": 150.0, "k_ff": 1.0}


def test_bad_program_options_name_the_key() -> None:
    with pytest.raises(ConfigError, match="reference.experiment"):
        IdentifyProgram(0.08, "dance")
    with pytest.raises(ConfigError, match="reference.v_max"):
        IdentifyProgram(0.08, "sweep", v_max=float("nan"))
    with pytest.raises(ConfigError, match="reference.levels"):
        IdentifyProgram(0.08, "sweep", levels=0)
