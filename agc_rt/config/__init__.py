"""Configuration: YAML files -> deep-merged tree -> frozen, validated records.

``builder`` (the strict mapping -> dataclass builder), ``sections`` (the runtime's own section
records), ``files`` (YAML, merging, ``--set``), ``app`` (:class:`AppConfig`, the resolved run) and
``controllers`` (a controller kind's class, options and overlay). The names most callers need are
re-exported here; the YAML side is imported on first use, so the cycle, which needs only the
section records, never loads a YAML parser.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from agc_rt.config.builder import build
from agc_rt.config.sections import (ControlConfig, LimitsConfig, LoopConfig, MetricsConfig,
                                    ModelConfig, RtConfig, RunConfig, SafetyConfig,
                                    ScenarioConfig)
from agc_rt.errors import ConfigError
from agc_rt.model import Disturbance

if TYPE_CHECKING:
    from agc_rt.config.app import AppConfig, load, resolve
    from agc_rt.config.files import (CONFIG_DIR, apply_set, deep_merge, load_tree, named_file,
                                     read_yaml, scenario_path, tuned_overlay, with_controller,
                                     yaml_dump, yaml_load)

#: name -> the submodule that defines it (imported when the name is first asked for)
_LAZY = {"AppConfig": "app", "load": "app", "resolve": "app", "CONFIG_DIR": "files",
         "apply_set": "files", "deep_merge": "files", "load_tree": "files", "named_file": "files",
         "read_yaml": "files", "scenario_path": "files", "yaml_dump": "files",
         "yaml_load": "files", "tuned_overlay": "files", "with_controller": "files"}


def __getattr__(name: str) -> Any:  # PEP 562: the YAML side on first use
    if name not in _LAZY:
        raise AttributeError(f"module 'agc_rt.config' has no attribute {name!r}")
    value = vars(importlib.import_module(f"agc_rt.config.{_LAZY[name]}"))[name]
    globals()[name] = value
    return value


__all__ = ["AppConfig", "ConfigError", "build", "load", "load_tree", "resolve", "deep_merge",
           "apply_set", "read_yaml", "yaml_load", "yaml_dump", "named_file", "scenario_path",
           "tuned_overlay", "with_controller",
           "CONFIG_DIR", "Disturbance", "ControlConfig", "LimitsConfig", "LoopConfig",
           "MetricsConfig", "ModelConfig", "RtConfig", "RunConfig", "SafetyConfig",
           "ScenarioConfig"]
