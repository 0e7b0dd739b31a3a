"""Closed-loop accuracy of every controller in every paper scenario (lockstep, fixed seeds).

Each bound is about twice the value measured with seed 1 (noted beside it), so the tests are robust
to harmless changes yet catch a regression. The full matrix with more seeds and the figures is
``tools/reproduce_paper.py``; docs/controllers.md sec. 5 discusses the numbers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

from reproduce_paper import SCENARIOS, Job, Variant, config_for, run_matrix  # noqa: E402

from agc_rt import bringup  # noqa: E402
from agc_rt.config import build  # noqa: E402
from agc_rt.registry import load as load_kind  # noqa: E402

#: measured (max, rms) steady-state error [um], seed 1, tuned overlays configs/controller/*.yaml
MEASURED: dict[tuple[str, str, str], tuple[float, float]] = {
    ("paper-sine", "nominal", "pid"): (0.193, 0.034),
    ("paper-sine", "nominal", "fuzzy_imc"): (0.153, 0.036),
    ("paper-sine", "nominal", "arc_lugre_paper"): (1.466, 0.282),
    ("paper-sine", "nominal", "arc_lugre"): (0.140, 0.031),
    ("step-100um", "nominal", "pid"): (0.210, 0.062),
    ("step-100um", "nominal", "fuzzy_imc"): (0.180, 0.047),
    ("step-100um", "nominal", "arc_lugre_paper"): (1.587, 0.725),
    ("step-100um", "nominal", "arc_lugre"): (0.160, 0.042),
    ("step-50um", "nominal", "pid"): (0.204, 0.062),
    ("step-50um", "nominal", "fuzzy_imc"): (0.180, 0.047),
    ("step-50um", "nominal", "arc_lugre_paper"): (1.590, 0.726),
    ("step-50um", "nominal", "arc_lugre"): (0.152, 0.042),
    ("step-10um", "nominal", "pid"): (0.224, 0.063),
    ("step-10um", "nominal", "fuzzy_imc"): (0.191, 0.047),
    ("step-10um", "nominal", "arc_lugre_paper"): (1.591, 0.727),
    ("step-10um", "nominal", "arc_lugre"): (0.165, 0.043),
    ("paper-sine", "experiment", "pid"): (0.689, 0.184),
    ("paper-sine", "experiment", "fuzzy_imc"): (0.865, 0.210),
    ("paper-sine", "experiment", "arc_lugre_paper"): (3.075, 1.072),
    ("paper-sine", "experiment", "arc_lugre"): (0.672, 0.184),
    ("step-100um", "experiment", "pid"): (0.602, 0.295),
    ("step-100um", "experiment", "fuzzy_imc"): (0.607, 0.279),
    ("step-100um", "experiment", "arc_lugre_paper"): (1.741, 0.717),
    ("step-100um", "experiment", "arc_lugre"): (0.592, 0.266),
    ("step-50um", "experiment", "pid"): (0.632, 0.303),
    ("step-50um", "experiment", "fuzzy_imc"): (0.624, 0.279),
    ("step-50um", "experiment", "arc_lugre_paper"): (1.770, 0.719),
    ("step-50um", "experiment", "arc_lugre"): (0.614, 0.270),
    ("step-10um", "experiment", "pid"): (0.608, 0.302),
    ("step-10um", "experiment", "fuzzy_imc"): (0.602, 0.281),
    ("step-10um", "experiment", "arc_lugre_paper"): (1.784, 0.720),
    ("step-10um", "experiment", "arc_lugre"): (0.609, 0.252),
    ("paper-sine", "ideal", "arc_lugre_paper"): (0.091, 0.013),
    ("paper-sine", "ideal", "arc_lugre"): (0.080, 0.010),
}


@pytest.fixture(scope="module")
def matrix() -> dict[tuple[str, str, str], dict]:
    jobs = [Job(sc, cond, Variant(kind, kind)) for (sc, cond, kind) in MEASURED]
    return {(r["job"].scenario, r["job"].condition, r["job"].variant.kind): r
            for r in run_matrix(jobs, workers=2, show=False)}


@pytest.mark.parametrize("key", list(MEASURED), ids=lambda k: "-".join(k))
def test_steady_state_error_within_twice_the_measured_value(matrix: dict, key: tuple) -> None:
    r = matrix[key]
    assert r["error"] is None, r["error"]
    s = r["summary"]
    assert s["trips"] == [] and s["trip_reason"] is None
    max_um, rms_um = MEASURED[key]
    assert s["max_abs_error_um"] <= 2.0 * max_um
    assert s["rms_error_um"] <= 2.0 * rms_um
    assert s["p99_7_abs_error_um"] <= s["max_abs_error_um"]


def test_the_papers_ideal_sinusoid_claim_holds_for_both_arc_forms(matrix: dict) -> None:
    # the paper: +/-0.3 um steady-state on the sinusoid, exact model, no noise
    for kind in ("arc_lugre", "arc_lugre_paper"):
        assert matrix[("paper-sine", "ideal", kind)]["summary"]["max_abs_error_um"] <= 0.3


@pytest.mark.parametrize("kind", ["arc_lugre", "arc_lugre_paper"])
@pytest.mark.parametrize(("scenario", "condition"), [("paper-sine", "nominal"),
                                                      ("step-10um", "experiment")])
def test_adaptation_and_observers_stay_in_their_bounds(kind: str, scenario: str,
                                                       condition: str) -> None:
    cfg = config_for(Job(scenario, condition, Variant(kind, kind)))
    ctrl = load_kind("controller", kind)
    bounds_src = ctrl(build(ctrl.Config, cfg.options("controller"), "controller"),
                      cfg.nominal_model, cfg.loop.dt)
    lo, hi = bounds_src.bounds
    z_max = bounds_src.z_max
    recs = bringup.run_lockstep(cfg).records
    assert len(recs) == round(cfg.loop.duration / cfg.loop.dt)
    moved = [False] * 4
    for rec in recs:
        d = rec.diag
        for i in range(4):
            th = d[f"theta_hat{i + 1}"]
            assert lo[i] <= th <= hi[i]
        assert abs(d["z_hat1"]) <= z_max and abs(d["z_hat2"]) <= z_max
    first, last = recs[0].diag, recs[-1].diag
    moved = [first[f"theta_hat{i + 1}"] != last[f"theta_hat{i + 1}"] for i in range(4)]
    assert all(moved)  # the adaptation is live, not frozen at its start


#: every nominal-model number the ARC uses, mis-set by -30 % and +30 % in turn
ROBUST = ("beta_e", "C_t", "Dp", "m", "A1", "A2", "V01", "V02", "Ks", "sigma0", "sigma1", "sigma2",
          "Fc", "Fs", "vs")
NOISY = ("sensors.position_quantum=1e-7", "sensors.position_noise=5e-8",
         "sensors.pressure_noise=1e4", "sensors.pressure_bits=16")


def test_arc_lugre_survives_30_percent_errors_in_each_model_parameter() -> None:
    jobs = []
    for name in ROBUST:
        for f in (0.7, 1.3):
            v = Variant(f"{name} x{f}", "arc_lugre", NOISY + (f"model.mismatch.{name}={f}",))
            jobs.append(Job("step-10um", "ideal", v, ("loop.duration=4.0",)))
            jobs.append(Job("paper-sine", "ideal", v, ("loop.duration=6.0",
                                                        "metrics.window=[2.0, 6.0]")))
    worst = 0.0
    for r in run_matrix(jobs, workers=2, show=False):
        label = f"{r['job'].variant.label} on {r['job'].scenario}"
        assert r["error"] is None, label
        s = r["summary"]
        assert s["trips"] == [], label
        worst = max(worst, s["max_abs_error_um"])
        assert s["max_abs_error_um"] < 1.0, label  # measured worst 0.37 um (A1 x0.7, sinusoid)
    assert worst > 0.0


def test_every_scenario_runs_for_every_controller_kind() -> None:
    assert {k[0] for k in MEASURED} == set(SCENARIOS)
    assert {k[2] for k in MEASURED} == {"pid", "fuzzy_imc", "arc_lugre_paper", "arc_lugre"}


def test_the_following_error_monitor_was_on_and_far_from_tripping(matrix: dict) -> None:
    # issue 10: every shipped scenario x tuned controller, fault-free, under the default
    # following-error bound (base.yaml) -- none tripped (above); the margin, for the record:
    bound_um = config_for(Job("step-10um", "nominal", Variant("pid", "pid"))) \
        .safety.max_following_error * 1e6
    assert bound_um == 50.0
    motion = [r["summary"]["max_tracking_error_um"] for r in matrix.values()
              if r["summary"]["max_tracking_error_um"] is not None]
    assert motion and max(motion) < bound_um / 10
