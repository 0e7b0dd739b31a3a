"""agc-identify end to end on randomized true plants: the sequence through the daemon on the
simulated mill (in-process and over CAN), the fit, the overlay that agc-run takes unchanged.

Bounds are those of tools/identify_study.py (20 draws per preset, docs/commissioning.md): each
about twice the worst relative error measured among the draws where the parameter was trusted.
A parameter the fit does not trust must be flagged and left out of the overlay: never silently
used. Plants: every identified number drawn 0.5x-2x its default (sim_backend.randomize).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from agc_rt import bringup
from agc_rt.cli import agc_run
from agc_rt.config import load, load_tree
from agc_rt.identify import overlay, solve
from agc_rt.identify.sequence import Window, run_sequence
from sim_backend.randomize import plant_overrides, random_load, random_plant, restricted_plant
from tests.identify.conftest import NOMINAL_SENSORS, SIM, WINDOW

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))

#: relative error bounds on trusted estimates: about twice the worst of 20 draws (10 per preset,
#: tools/identify_study.py, docs/commissioning.md sec. 5.1): tau_m 0.0 %, Fs 0.8 %, beta_e 7.5 %,
#: C_t 4.3 %, m 4.9 %, sigma0 6.3 %, vs 16.1 % (trusted 5 times), Fc 4.7 % (trusted once: its
#: bound is its trust limit). sigma2 was never trusted (its Cramer-Rao bound is 40-70 % at these
#: speeds): its bound is its trust limit.
BOUNDS = {"tau_m": 0.01, "Fs": 0.016, "Fc": 0.10, "vs": 0.32, "sigma2": 0.25, "beta_e": 0.15,
          "C_t": 0.09, "m": 0.10, "sigma0": 0.13}


#: the sweep with one traverse pass per plateau speed (the default is two)
ONE_PASS = {"sweep": {"passes": 1}}


def plant_sets(seed: int, preset: str) -> list[str]:
    p = random_plant(seed, preset)
    sets = [f"plant.preset={preset}", f"run.seed={seed}"]
    if preset == "R":
        sets.append("plant.A2=0.0424")
    return sets + [f"plant.{k}={v!r}" for k, v in plant_overrides(p).items()]


def check_draw(seed: int, preset: str, logs: list[Path]) -> solve.Identification:
    truth = random_plant(seed, preset)
    ident = solve.identify(solve.load_logs(logs))
    text, values = overlay.render(ident)
    for name, bound in BOUNDS.items():
        e = ident.estimates.get(name)
        if e is None and name == "m" and not any(p.name == "mass.mcap" for p in logs):
            assert any(n.startswith("m: no mass") for n in ident.notes)
            continue
        assert e is not None, (name, ident.notes)
        true = truth.C_t if name == "C_t" else getattr(truth, name)
        err = e.value / true - 1.0
        if ident.trusted(name):
            assert abs(err) < bound, f"{preset}{seed} {name}: {100 * err:+.1f} % (trusted)"
            key = "C_ip" if name == "C_t" else name
            assert key in values or name in ("Fs", "Fc")  # (an Fs/Fc pair may be inconsistent)
        else:
            assert name not in values and f"{name}: identified" in text
    # sigma1 is reported with its interval, never trusted from these experiments
    s1 = ident.estimates["sigma1"]
    assert not ident.trusted("sigma1") and "sigma1" not in values and math.isfinite(s1.se)
    return ident


@pytest.mark.slow
@pytest.mark.parametrize("seed,preset,v_max", [(11, "S", 0.012), (12, "R", 0.006)])
def test_randomized_plant_in_process(seed: int, preset: str, v_max: float,
                                     tmp_path: Path) -> None:
    tree = load_tree([], [*SIM, *plant_sets(seed, preset)])
    # one traverse pass instead of two keeps the suite short (the bounds hold for either)
    results = run_sequence(tree, Window(0.065, 0.098, v_max), tmp_path, programs=ONE_PASS)
    assert [r.name for r in results] == ["motor", "sweep", "presliding", "mass"]
    assert all(r.ok for r in results)
    ident = check_draw(seed, preset, [r.log for r in results])
    # the parameters with the tightest bounds are identified on these draws
    for name in ("tau_m", "Fs", "beta_e", "sigma0", "m"):
        assert ident.trusted(name), (name, ident.estimates[name])


#: the steady curve where the Cramer-Rao bound allows the issue's targets (Fc, Fs 5 %, vs 20 %,
#: sigma2 15 %; docs/commissioning.md 5.1, tools/identify_study.py --restricted): about twice
#: the worst of the 20 restricted draws where trusted (Fs 0.6 %, 1.0 % over CAN; vs 6.2 %),
#: the target where twice the worst exceeds it (Fc 3.1 %, sigma2 14.1 %)
RESTRICTED_BOUNDS = {"Fc": 0.05, "Fs": 0.015, "vs": 0.13, "sigma2": 0.15}


@pytest.mark.slow
def test_stribeck_curve_to_the_issues_targets_where_the_bound_allows(tmp_path: Path) -> None:
    """A draw restricted to the identifiable region (v_top/vs 5-8, sigma2 v_top 0.5-1x the
    force noise of one sample; the rest in the issue's box), the sweep alone: Fc, Fs, vs and
    sigma2 are all trusted, within the targets, and written to the overlay."""
    import identify_bound

    seed, preset = 31, "S"
    base = random_plant(seed, preset)
    truth = restricted_plant(seed, preset, identify_bound.top_speed(base),
                             identify_bound.force_noise(base))
    sets = [*SIM, f"run.seed={seed}",
            *(f"plant.{k}={v!r}" for k, v in plant_overrides(truth).items())]
    results = run_sequence(load_tree([], sets), Window(0.065, 0.098, 0.012), tmp_path,
                           experiments=("sweep",))
    assert results[0].ok
    ident = solve.identify(solve.load_logs([results[0].log]))
    _, values = overlay.render(ident)
    for name, bound in RESTRICTED_BOUNDS.items():
        e = ident.estimates[name]
        assert ident.trusted(name), e
        assert abs(e.value / getattr(truth, name) - 1.0) < bound, (name, e.value, truth)
        assert values[name] == pytest.approx(e.value)


#: a shorter sequence for the CAN run (about 15 s of mill time instead of 30)
QUICK = {"motor": {"repeats": 1}, "sweep": {"levels": 6, "t_level": 0.15, "passes": 0},
         "presliding": {"cycles_pre": 1}, "mass": {"cycles_mass": 20}}


@pytest.mark.slow
def test_randomized_plant_over_can_through_simulated_mill(tmp_path: Path) -> None:
    seed, preset = 13, "S"
    sets = ["loop.clock=lockstep", "run.x0=0.08", "hardware.kind=cia402",
            f"hardware.bus.channel=identify-can-{seed}", *NOMINAL_SENSORS,
            *plant_sets(seed, preset)]
    tree = load_tree(["configs/site/simulated-can.yaml"], sets)
    # the mass swing is left to the in-process draws: CAN lockstep costs ~2 s wall per mill s
    results = run_sequence(tree, WINDOW, tmp_path, programs=QUICK,
                           experiments=("motor", "sweep", "presliding"))
    assert all(r.ok for r in results)
    assert sum(r.mill_s for r in results) < 15.0  # 14.16 s
    ident = check_draw(seed, preset, [r.log for r in results])
    assert ident.motor_delay is not None
    for name in ("tau_m", "Fs", "beta_e", "sigma0"):
        assert ident.trusted(name), (name, ident.estimates[name])


def test_overlay_is_taken_by_agc_run_unchanged(default_logs: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "site.yaml"
    report = tmp_path / "report.md"
    from agc_rt.identify.cli import main

    res = CliRunner().invoke(main, ["fit", *map(str, default_logs), "-o", str(out),
                                    "--report", str(report)])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    head = [line for line in text.splitlines() if line.startswith("#")]
    assert all(any(str(p) in line for line in head) for p in default_logs)  # sources in header
    plant = yaml.safe_load(text)["plant"]
    assert {"tau_m", "beta_e", "C_ip", "C_ic", "Fs", "sigma0"} <= set(plant)
    assert "sigma1" not in plant and "sigma1: identified" in text  # flagged, default kept
    # every written value carries its interval as a comment
    assert all("95 %" in line for line in text.splitlines() if line.startswith("  "))
    # agc-run takes it as it is: --check, then a short run with it
    res = CliRunner().invoke(agc_run, ["--check", "-c", str(out), "--set", "hardware.kind=sim"])
    assert res.exit_code == 0, res.output
    cfg = load([out], ["hardware.kind=sim", "loop.clock=lockstep", "log.enabled=false",
                       "loop.duration=0.5"])
    assert cfg.plant.beta_e == pytest.approx(plant["beta_e"])
    outcome = bringup.run(cfg)
    assert outcome.result.trips == [] and outcome.result.cycles == 500
    assert "| beta_e |" in report.read_text()


def test_a_trusted_fs_below_the_kept_fc_is_written_with_a_consistent_stand_in(
        default_logs: list[Path]) -> None:
    """The default site (Fc 3000, Fs 4500 N) and a plant with ~0.6x its friction: Fs trusted at
    2600 N, Fc not trusted. The overlay keeps the trusted Fs and writes Fc as the configured
    ratio times it, flagged as a stand-in, and the file resolves (Fs >= Fc) -- instead of
    dropping Fs and leaving the friction level at the defaults (docs/commissioning.md 5.3)."""
    from agc_rt.identify.fit import Estimate

    logs = solve.load_logs(default_logs[:1])
    conf = logs[0].configured
    assert (conf.Fc, conf.Fs) == (3000.0, 4500.0)
    ident = solve.Identification(logs, {
        "Fs": Estimate("Fs", 2600.0, 10.0, "N", "sweep", 40),
        "Fc": Estimate("Fc", 1500.0, 1500.0, "N", "sweep", 40)}, [])
    text, values = overlay.render(ident)  # resolves over the runs' configuration
    assert values["Fs"] == 2600.0 and values["Fc"] == pytest.approx(2600.0 * 3000.0 / 4500.0)
    assert "Fc: 1733.33  # [N] NOT TRUSTED: a consistent stand-in" in text
    assert "Fc: identified 1500 N" in text and "a consistent stand-in is written" in text
    plant = yaml.safe_load(text)["plant"]
    assert plant["Fc"] <= plant["Fs"]
    # consistent as configured: nothing added; a trusted Fc above the kept Fs: Fs scaled with it
    assert overlay.consistent_friction({"Fs": 4000.0}, conf)[0] == {"Fs": 4000.0}
    out, _, stand_in = overlay.consistent_friction({"Fc": 5000.0}, conf)
    assert out["Fs"] == pytest.approx(7500.0) and stand_in == {"Fs"}
    # both trusted but inconsistent (the fit bounds Fs - Fc >= 0, so not from it): both left out
    assert overlay.consistent_friction({"Fc": 5000.0, "Fs": 4000.0}, conf)[0] == {}


#: loaded-gap bounds: about twice the worst of 20 draws (tools/identify_study.py --loaded,
#: docs/commissioning.md sec. 5.4: Ks 0.5 %, F_L0 0.4 %, C_t 0.2 %, beta_e 0.3 %)
LOADED_BOUNDS = {"Ks": 0.01, "F_L0": 0.01, "C_t": 0.01, "beta_e": 0.01}


@pytest.mark.slow
def test_loading_test_on_a_randomized_loaded_gap(tmp_path: Path) -> None:
    """Preset R, whose leakage the open gap hardly shows (the cap side sits ~13 kPa above the
    accumulator): the loading staircase identifies Ks, the preload and the leakage at the loads;
    Ks and the preload are reported for the loaded-mill file, not written to plant: (they would
    override an open-gap scenario's Ks = 0)."""
    seed, preset = 14, "R"
    load = random_load(seed, preset)
    sets = [*SIM, *plant_sets(seed, preset), "run.x0=0.08206", "plant.x_ref=0.08206",
            *(f"plant.{k}={v!r}" for k, v in load.items())]
    results = run_sequence(load_tree([], sets), Window(0.080, 0.090, 0.006), tmp_path,
                           experiments=("loading",))
    assert results[0].ok and results[0].mill_s < 11.0
    ident = solve.identify(solve.load_logs([results[0].log]))
    truth = random_plant(seed, preset)
    true = {"Ks": load["Ks"], "F_L0": load["F_L0"], "C_t": truth.C_t, "beta_e": truth.beta_e}
    for name, bound in LOADED_BOUNDS.items():
        e = ident.estimates[name]
        assert ident.trusted(name), e
        assert abs(e.value / true[name] - 1.0) < bound, (name, e.value, true[name])
    assert ident.loading is not None and len(ident.loading.points) == 8
    text, values = overlay.render(ident)
    assert "Ks" not in values and "F_L0" not in values and "# Loaded gap" in text
    assert "C_ip" in values
    from agc_rt.identify import report

    path, _ = report.write(ident, tmp_path / "report.md", wall_s=1.0)
    assert "## Loaded gap" in path.read_text() and "| below |" in path.read_text()
