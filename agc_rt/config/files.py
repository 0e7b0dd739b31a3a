"""YAML files, deep merging and ``--set`` overrides: the config tree before it is typed.

Rules: files merge in order (later wins, mappings merge key by key); ``--set a.b.c=value``
overrides one value (the value is parsed as YAML); every error names the file or the dotted key.
"""

from __future__ import annotations

import copy
import functools
import re
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

import agc_rt.config.locations as locations
from agc_rt.errors import ConfigError

#: the shipped configuration tree (base.yaml, scenarios/, controller/, site/, bus/): package data
CONFIG_DIR = locations.shipped_dir()


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``2.0e4`` and ``1e-6`` as floats (YAML 1.1 wants ``2.0e+4``)
    and refuses a key given twice in one mapping (YAML resolves it silently to the last)."""


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _unique_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> Any:
    first: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:  # "<<: *anchor" merges; its keys may be overridden
            continue
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        try:
            if key in first:
                raise yaml.constructor.ConstructorError(
                    None, None, f"line {line}: duplicate key {key!r} (first at line {first[key]})",
                    key_node.start_mark)
            first[key] = line
        except TypeError:  # an unhashable key: the base constructor reports it
            break
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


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
    # a copy: callers merge into what they get; the parse is kept because every run, check and
    # test reads the same files again (PyYAML's pure-Python parser: ~50 ms for a bus layout)
    return copy.deepcopy(_parsed(text))


@functools.lru_cache(maxsize=64)
def _parsed(text: str) -> Any:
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
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{p}: cannot read config file ({err.strerror})") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{p}: not a YAML text file (byte {err.start} is not UTF-8)") from None
    try:
        data = yaml_load(text)
    except yaml.constructor.ConstructorError as err:
        if err.problem and "duplicate key" in err.problem:
            raise ConfigError(f"{p}: {err.problem}") from None
        raise ConfigError(f"{p}: invalid YAML: {err}".replace("\n", " ")) from err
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
    """``FOLDER/NAME.yaml`` along the search path (:mod:`agc_rt.config.locations`: working
    directory, site directory, shipped) for a bare name, or ``name`` itself if it is a YAML path.

    :raises ConfigError: naming ``key``, with the names to choose from.
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        if not p.exists():
            raise ConfigError(f"{key}: no such file {name!r}")
        return p
    return locations.find(folder, name, key)


def scenario_path(name: str) -> Path:
    """A scenario by name (``configs/scenarios/NAME.yaml``) or by file path."""
    return named_file("scenarios", name, "scenario")


def tuned_overlay(kind: str) -> tuple[dict[str, Any], Path | None]:
    """The options of ``controller/KIND.yaml`` (the shipped tuned gains, or the site's), without
    ``kind``, and the file; ``({}, None)`` for a kind without one."""
    try:
        path = locations.find("controller", kind, "controller")
    except ConfigError:
        return {}, None
    data = read_yaml(path)
    options = dict(data.get("controller", data))
    options.pop("kind", None)
    return options, path


def with_controller(tree: Mapping[str, Any], kind: str, tuned: bool = True) -> dict[str, Any]:
    """``tree`` with controller ``kind``: its tuned overlay (unless ``tuned`` is False) under
    ``controller.KIND``, overridden by what the tree already has there. Flat keys stay when the
    kind does not change (a site file tuned this kind); they belong to the old kind otherwise."""
    from agc_rt.registry import CONTROLLERS  # the kind names (registry imports nothing of ours)

    out = copy.deepcopy(dict(tree))
    section = dict(out.get("controller") or {})
    if section.get("kind") != kind:
        section = {k: v for k, v in section.items() if k in CONTROLLERS and isinstance(v, Mapping)}
    section["kind"] = kind
    if tuned:
        options, _ = tuned_overlay(kind)
        own = section.get(kind)
        section[kind] = deep_merge(options, own) if isinstance(own, Mapping) else options
    out["controller"] = section
    return out


def load_tree(files: typing.Sequence[Path | str] = (), sets: typing.Sequence[str] = (),
              scenario: str | None = None, *, controller: str | None = None,
              tuned: bool = True, sources: list[tuple[str, Path, str]] | None = None
              ) -> dict[str, Any]:
    """base.yaml, then the scenario, then ``files`` in order, then ``controller`` (the kind with
    its tuned overlay, :func:`with_controller`), then ``sets``.

    :param sources: if given, gets ``(role, path, origin)`` of every file read, in order.
    """
    def read(role: str, path: Path) -> dict[str, Any]:
        if sources is not None:
            sources.append((role, path, locations.origin_of(path)))
        return read_yaml(path)

    tree = read("base", CONFIG_DIR / "base.yaml")
    if scenario:
        tree = deep_merge(tree, read("scenario", scenario_path(scenario)))
        tree.setdefault("scenario", {})
    for f in files:
        tree = deep_merge(tree, read("-c", locations.config_file(f)))
    if controller:
        overlay = tuned_overlay(controller)[1] if tuned else None
        if overlay is not None and sources is not None:
            sources.append(("controller", overlay, locations.origin_of(overlay)))
        tree = with_controller(tree, controller, tuned)
    for s in sets:
        tree = apply_set(tree, s)
    return tree


def yaml_dump(tree: Mapping[str, Any]) -> str:
    """The resolved tree as YAML (what ``agc-run --check`` prints and logs embed)."""
    return yaml.safe_dump(dict(tree), sort_keys=False, default_flow_style=None)
