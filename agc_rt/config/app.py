"""The application config: the merged tree resolved into one frozen :class:`AppConfig`.

Plugin sections (controller, hardware, reference, sensors, log) keep their raw mapping here and
are parsed by the plugin's own ``Config`` with :func:`~agc_rt.config.builder.build`, so each
plugin owns its schema.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from pathlib import Path
from typing import Any, Mapping

from agc_rt.config.builder import build
from agc_rt.config.files import deep_merge, load_tree
from agc_rt.config.sections import (
    ControlConfig,
    LimitsConfig,
    LoopConfig,
    MetricsConfig,
    ModelConfig,
    RunConfig,
    SafetyConfig,
    ScenarioConfig,
)
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams, preset


@dataclasses.dataclass(frozen=True, slots=True)
class AppConfig:
    """The resolved configuration of one run."""

    loop: LoopConfig
    limits: LimitsConfig
    safety: SafetyConfig
    plant: CylinderParams
    model: ModelConfig
    run: RunConfig
    metrics: MetricsConfig
    scenario: ScenarioConfig
    controller: Mapping[str, Any]  #: {kind: ..., <the controller's Config fields>}
    reference: Mapping[str, Any]  #: {kind: ..., <the reference's fields>}
    hardware: Mapping[str, Any]  #: {kind: ..., ...}
    sensors: Mapping[str, Any]  #: the simulated sensors' SensorParams
    log: Mapping[str, Any]  #: {enabled: bool, dir: ..., <sink options>}
    control: ControlConfig  #: operator control socket options
    tree: Mapping[str, Any]  #: the whole merged tree (what --check prints and the log embeds)
    #: the OPC UA server's options (parsed by agc_rt.daemon.opcua_link.parse_config)
    opcua: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def nominal_model(self) -> CylinderParams:
        return self.plant.scaled(self.model.mismatch)

    def kind(self, section: str) -> str:
        data = getattr(self, section)
        kind = data.get("kind")
        if not isinstance(kind, str):
            raise ConfigError(f"{section}.kind: missing or not a string, got {kind!r}")
        return kind

    def options(self, section: str) -> dict[str, Any]:
        """The selected plugin's options, ready for :func:`build`.

        A plugin section may hold options for several kinds side by side, so that switching
        ``kind`` (``--controller``, ``--set hardware.kind=sim``) never leaves another kind's keys
        behind: ``{kind: K, <flat options of K>, K: {...}, OTHER: {...}}``. The ``K`` sub-mapping
        holds the shipped defaults (base.yaml); flat keys, as site files and ``--set`` write
        them, override it; other kinds' sub-mappings are ignored.
        """
        from agc_rt.registry import TABLES  # the kind names; registry imports nothing of ours

        data = getattr(self, section)
        kind = self.kind(section)
        kinds = set(TABLES.get(section, {}))
        flat = {k: v for k, v in data.items() if k != "kind" and k not in kinds}
        nested = data.get(kind) or {}
        if not isinstance(nested, Mapping):
            raise ConfigError(f"{section}.{kind}: expected a mapping, got {nested!r}")
        return deep_merge(nested, flat)


_SECTIONS = {"loop", "limits", "safety", "plant", "model", "run", "metrics", "scenario", "controller",
             "reference", "hardware", "sensors", "log", "control", "opcua"}


def _plant(data: Any) -> CylinderParams:
    if not isinstance(data, Mapping):
        raise ConfigError(f"plant: expected a mapping, got {data!r}")
    merged = {**preset(str(data.get("preset", "S"))), **data}
    return build(CylinderParams, merged, "plant")


def resolve(tree: Mapping[str, Any]) -> AppConfig:
    """Turn a merged tree into an :class:`AppConfig`. :raises ConfigError: with the dotted key."""
    unknown = sorted(set(tree) - _SECTIONS)
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown section (known: {', '.join(sorted(_SECTIONS))})")

    def section(name: str) -> dict[str, Any]:
        value = tree.get(name) or {}
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name}: expected a mapping, got {value!r}")
        return dict(value)

    cfg = AppConfig(
        loop=build(LoopConfig, section("loop"), "loop"),
        limits=build(LimitsConfig, section("limits"), "limits"),
        safety=build(SafetyConfig, section("safety"), "safety"),
        plant=_plant(section("plant")),
        model=build(ModelConfig, section("model"), "model"),
        run=build(RunConfig, section("run"), "run"),
        metrics=build(MetricsConfig, section("metrics"), "metrics"),
        scenario=build(ScenarioConfig, section("scenario"), "scenario"),
        controller=section("controller"),
        reference=section("reference"),
        hardware=section("hardware"),
        sensors=section("sensors"),
        log=section("log"),
        control=build(ControlConfig, section("control"), "control"),
        tree=copy.deepcopy(dict(tree)),
        opcua=section("opcua"),
    )
    cfg.nominal_model  # validates the mismatch keys
    return cfg


def load(files: typing.Sequence[Path | str] = (), sets: typing.Sequence[str] = (),
         scenario: str | None = None) -> AppConfig:
    """Load, merge and resolve. :raises ConfigError: on any problem, naming the key."""
    return resolve(load_tree(files, sets, scenario))

