"""Configuration: YAML files -> deep-merged tree -> frozen, validated records.

``builder`` (the strict mapping -> dataclass builder), ``files`` (YAML, merging, ``--set``),
``sections`` (the runtime's own section records, no YAML) and ``app`` (:class:`AppConfig`, the
resolved run). The names most callers need are re-exported here.
"""

from agc_rt.config.app import AppConfig, load, resolve
from agc_rt.config.builder import build
from agc_rt.config.files import (
                                 CONFIG_DIR,
                                 apply_set,
                                 deep_merge,
                                 load_tree,
                                 named_file,
                                 read_yaml,
                                 scenario_path,
                                 yaml_dump,
                                 yaml_load,
)
from agc_rt.config.sections import (
                                 ControlConfig,
                                 LimitsConfig,
                                 LoopConfig,
                                 MetricsConfig,
                                 ModelConfig,
                                 RtConfig,
                                 RunConfig,
                                 SafetyConfig,
                                 ScenarioConfig,
)
from agc_rt.errors import ConfigError
from agc_rt.model import Disturbance

__all__ = ["AppConfig", "ConfigError", "build", "load", "load_tree", "resolve", "deep_merge",
           "apply_set", "read_yaml", "yaml_load", "yaml_dump", "named_file", "scenario_path",
           "CONFIG_DIR", "Disturbance", "ControlConfig", "LimitsConfig", "LoopConfig",
           "MetricsConfig", "ModelConfig", "RtConfig", "RunConfig", "SafetyConfig",
           "ScenarioConfig"]
