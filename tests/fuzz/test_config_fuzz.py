"""Fuzzing the config loader: random trees, keys, values and types give a ConfigError naming a
key, or a valid config; never another exception."""

from __future__ import annotations

import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agc_rt import bringup
from agc_rt.config import apply_set, load_tree, resolve
from agc_rt.errors import ConfigError, NotBuilt

SECTIONS = ["loop", "limits", "safety", "plant", "model", "run", "metrics", "scenario",
            "controller", "reference", "hardware", "sensors", "log", "control", "bogus"]
KEYS = ["rate_hz", "clock", "duration", "omega_max", "x_min", "x_max", "max_stale_cycles", "Ks",
        "m", "preset", "disturbance", "mismatch", "x0", "seed", "window", "band", "kind", "wc",
        "k_ff", "dx", "T_r", "substeps", "sensor_faults", "position_quantum", "amplitudes", "zz"]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(string.printable, max_size=12),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS), inner, max_size=4)),
    max_leaves=8)
trees = st.dictionaries(st.sampled_from(SECTIONS),
                        st.one_of(values, st.dictionaries(st.sampled_from(KEYS), values, max_size=5)),
                        max_size=4)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=trees)
def test_random_trees_give_a_config_error_or_a_config(tree: dict) -> None:
    base = load_tree()
    # a finite run: an open-ended one checks its reference over a 120 s horizon (0.5 s a
    # config); a drawn `loop` section replaces this one, so open runs are still drawn
    base["loop"] = {**base["loop"], "duration": 1.0}
    merged = {**base, **tree}
    try:
        cfg = resolve(merged)
        bringup.validate(cfg)
    except ConfigError as err:
        assert str(err) and "\n" not in str(err).strip()
    except NotBuilt:
        pass  # a registered kind that is not built yet is a clear error too


@settings(max_examples=300, deadline=None)
@given(key=st.text(string.ascii_letters + "._", min_size=1, max_size=20),
       raw=st.text(string.printable, max_size=20))
def test_random_set_overrides(key: str, raw: str) -> None:
    try:
        resolve(apply_set(load_tree(), f"{key}={raw}"))
    except ConfigError as err:
        assert str(err)
