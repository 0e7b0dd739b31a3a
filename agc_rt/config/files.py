"""YAML files, deep merging and ``--set`` overrides: the config tree before it is typed.

Rules: files merge in order (later wins, mappings merge key by key); ``--set a.b.c=value``
overrides one value (the value is parsed as YAML); every error names the file or the dotted key.
"""

from __future__ import annotations

import copy
import re
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

from agc_rt.errors import ConfigError

#: the shipped configuration tree (base.yaml, scenarios/, controller/, plant/, site/)
CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``2.0e4`` and ``1e-6`` as floats (YAML 1.1 wants ``2.0e+4``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def yaml_load(text: str) -> Any:
    """Parse YAML text with the project's loader.

    :raises yaml.YAMLError: not YAML (a scalar the resolvers take for a number but no
        constructor can build is reported the same way).
    """
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except ValueError as err:
        raise yaml.YAMLError(str(err)) from err


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base``; mappings merge recursively, the rest replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_yaml(path: Path | str) -> dict[str, Any]:
    """One YAML file as a mapping. :raises ConfigError: unreadable or not a mapping."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(f"{p}: cannot read config file ({err.strerror})") from err
    try:
        data = yaml_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: invalid YAML: {err}".replace("\n", " ")) from err
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{p}: top level must be a mapping, got {type(data).__name__}")
    return dict(data)


def apply_set(tree: dict[str, Any], assignment: str) -> dict[str, Any]:
    """Apply one ``dotted.key=value`` override (value parsed as YAML)."""
    key, sep, raw = assignment.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {assignment!r}: expected dotted.key=value")
    try:
        value = yaml_load(raw) if raw.strip() else None
    except yaml.YAMLError as err:
        raise ConfigError(f"{key}: cannot parse value {raw!r}") from err
    parts = key.strip().split(".")
    override: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        override = {part: override}
    return deep_merge(tree, override)


def named_file(folder: str, name: str, key: str) -> Path:
    """``configs/FOLDER/NAME.yaml`` for a bare name, or ``name`` itself if it is a YAML path.

    :raises ConfigError: naming ``key``, with the shipped names to choose from.
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        if not p.exists():
            raise ConfigError(f"{key}: no such file {name!r}")
        return p
    candidate = CONFIG_DIR / folder / f"{name}.yaml"
    if not candidate.exists():
        known = sorted(f.stem for f in (CONFIG_DIR / folder).glob("*.yaml"))
        raise ConfigError(f"{key}: unknown {key.rsplit('.', 1)[-1]} {name!r}; "
                          f"choose one of {known} or a path")
    return candidate


def scenario_path(name: str) -> Path:
    """A scenario by name (``configs/scenarios/NAME.yaml``) or by file path."""
    return named_file("scenarios", name, "scenario")


def load_tree(files: typing.Sequence[Path | str] = (), sets: typing.Sequence[str] = (),
              scenario: str | None = None) -> dict[str, Any]:
    """base.yaml, then the scenario, then ``files`` in order, then ``sets``."""
    tree = read_yaml(CONFIG_DIR / "base.yaml")
    if scenario:
        tree = deep_merge(tree, read_yaml(scenario_path(scenario)))
        tree.setdefault("scenario", {})
    for f in files:
        tree = deep_merge(tree, read_yaml(f))
    for s in sets:
        tree = apply_set(tree, s)
    return tree


def yaml_dump(tree: Mapping[str, Any]) -> str:
    """The resolved tree as YAML (what ``agc-run --check`` prints and logs embed)."""
    return yaml.safe_dump(dict(tree), sort_keys=False, default_flow_style=None)
