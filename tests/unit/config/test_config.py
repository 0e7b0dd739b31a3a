from __future__ import annotations

from pathlib import Path

import pytest

from agc_rt.config import CONFIG_DIR, apply_set, deep_merge, load, yaml_load
from agc_rt.errors import ConfigError


def test_deep_merge_later_wins_and_mappings_merge() -> None:
    base = {"a": {"b": 1, "c": 2}, "d": [1, 2]}
    out = deep_merge(base, {"a": {"c": 3}, "d": [9]})
    assert out == {"a": {"b": 1, "c": 3}, "d": [9]}
    assert base == {"a": {"b": 1, "c": 2}, "d": [1, 2]}  # input untouched


def test_set_parses_yaml_values_and_creates_paths() -> None:
    tree = apply_set({"controller": {"kind": "pid"}}, "controller.wc=30")
    assert tree["controller"] == {"kind": "pid", "wc": 30}
    assert apply_set({}, "plant.beta_e=8e8")["plant"]["beta_e"] == pytest.approx(8e8)


def test_yaml_reads_exponent_floats() -> None:
    assert yaml_load("a: 2.0e4\nb: 1e-6\nc: -3E+2") == {"a": 20000.0, "b": 1e-6, "c": -300.0}


def test_files_merge_in_order(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("plant: {Ks: 1.0e9, m: 1500.0}\n")
    b.write_text("plant: {Ks: 2.0e9}\n")
    cfg = load([a, b], ["plant.F_L0=1000"])
    assert (cfg.plant.Ks, cfg.plant.m, cfg.plant.F_L0) == (2.0e9, 1500.0, 1000.0)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("plant.Kss=1", "plant.Kss: unknown key"),
        ("plant.Ks=abc", "plant.Ks: expected a number, got 'abc'"),
        ("plant.m=-5", "plant.m: must be a finite number > 0"),
        ("loop.rate_hz=0", "loop.rate_hz: must be within"),
        ("loop.clock=fast", "loop.clock: must be one of"),
        ("safety.max_stale_cycles=true", "safety.max_stale_cycles: expected an integer"),
        ("bogus.key=1", "bogus: unknown section"),
        ("model.mismatch.flux=2", "model.mismatch.flux: not a scalable plant parameter"),
        ("plant.preset=Q", "plant.preset: must be 'S' or 'R'"),
        ("control.param_step_max=1", "control.param_step_max: must be > 1 (or null: no limit)"),
    ],
)
def test_bad_values_name_the_dotted_key(override: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        load([], [override])
    assert message in str(info.value)


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read config file"):
        load([tmp_path / "missing.yaml"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: [1, 2\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load([bad])
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load([scalar])


def test_scenarios_ship_and_resolve() -> None:
    names = sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.yaml"))
    assert {"paper-sine", "step-100um", "step-50um", "step-10um"} <= set(names)
    cfg = load([], [], "step-50um")
    assert cfg.plant.Ks == 1.5e9 and cfg.plant.F_L0 == 600e3
    assert cfg.reference["dx"] == pytest.approx(50e-6)
    assert cfg.metrics.window == (3.0, None)
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load([], [], "nope")


def test_nominal_model_applies_mismatch() -> None:
    cfg = load([], ["model.mismatch={beta_e: 0.8, C_t: 1.3}"])
    assert cfg.nominal_model.beta_e == pytest.approx(0.8 * cfg.plant.beta_e)
    assert cfg.nominal_model.C_t == pytest.approx(1.3 * cfg.plant.C_t)
    assert cfg.plant.beta_e == 1.0e9  # the truth is untouched


def test_plugin_options_per_kind_side_by_side() -> None:
    """Switching kind never leaves another kind's keys behind; flat keys override the
    kind's sub-mapping (the shipped defaults)."""
    tree = {"hardware": {"kind": "cia402", "cia402": {"simulate": True, "bus": {"channel": "a"}},
                         "sim": {"substeps": 8}}}
    cfg = load([], ["hardware.kind=sim"])
    assert cfg.kind("hardware") == "sim" and "simulate" not in cfg.options("hardware")
    from agc_rt.config import deep_merge, load_tree, resolve

    cfg = resolve(deep_merge(load_tree(), tree))
    assert cfg.options("hardware")["bus"] == {"interface": "virtual", "channel": "a"}
    cfg = resolve(deep_merge(deep_merge(load_tree(), tree), {"hardware": {"bus": {"channel": "b"}}}))
    assert cfg.options("hardware")["bus"]["channel"] == "b"
    assert cfg.options("hardware")["simulate"] is True
    cfg = resolve(deep_merge(deep_merge(load_tree(), tree), {"hardware": {"kind": "sim"}}))
    assert cfg.options("hardware") == {"substeps": 8}


def test_a_parsed_yaml_text_is_each_callers_own() -> None:
    from agc_rt.config.files import yaml_load

    text = "loop:\n  rate_hz: 1000\n  limits: [1, 2]\n"
    first = yaml_load(text)
    first["loop"]["rate_hz"] = 5
    first["loop"]["limits"].append(3)
    assert yaml_load(text) == {"loop": {"rate_hz": 1000, "limits": [1, 2]}}
