"""Every shipped YAML overlay resolves and validates on top of base.yaml (what --check does)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agc_rt import bringup
from agc_rt.config import CONFIG_DIR, load

OVERLAYS = sorted(p for sub in ("site", "controller", "conditions")
                  for p in (CONFIG_DIR / sub).glob("*.yaml"))
SCENARIOS = sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("overlay", OVERLAYS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_overlay_validates(overlay: Path) -> None:
    bringup.validate(load([overlay], ["log.enabled=false"]))


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", ["pid", "arc_lugre", "arc_lugre_paper", "fuzzy_imc"])
def test_scenario_with_each_controller_validates(scenario: str, controller: str) -> None:
    tuned = CONFIG_DIR / "controller" / f"{controller}.yaml"
    files = [tuned] if tuned.exists() else []
    bringup.validate(load(files, ["log.enabled=false", f"controller.kind={controller}"], scenario))
