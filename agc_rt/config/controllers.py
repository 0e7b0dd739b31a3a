"""The one place a controller kind is resolved: its class, its options and its shipped overlay.

A ``controller`` section holds the configured kind's flat options beside one sub-mapping per kind
(``controller.<kind>``, the shipped defaults in base.yaml). Three callers need a kind resolved:

* the run (:func:`build_controller`): the configured kind with its options;
* a run-time switch (``agc-ctl controller KIND``, :func:`switch_section`): another kind gets its
  overlay ``configs/controller/<kind>.yaml`` (the tuned gains) under its own sub-mapping;
* a replay with another kind (:func:`defaults_section`): that kind's sub-mapping only, without
  the flat keys that tuned the logged kind;

and the log's schema needs the kind's ``diag_fields`` before the first cycle (:func:`diag_fields`).
"""

from __future__ import annotations

from typing import Any, Mapping

from agc_rt import registry
from agc_rt.config.app import AppConfig
from agc_rt.config.builder import build
from agc_rt.config.files import CONFIG_DIR, deep_merge, read_yaml
from agc_rt.interfaces import Controller


def controller_class(kind: str) -> Any:
    """The class registered for ``kind``. :raises ConfigError: unknown kind."""
    return registry.load("controller", kind)


def diag_fields(kind: str) -> tuple[str, ...]:
    """The keys of the kind's ``Step.diag``, in their fixed order (:class:`Controller`)."""
    return tuple(controller_class(kind).diag_fields)


def build_controller(cfg: AppConfig) -> Controller[Any]:
    """The configured controller, on the nominal model, at the loop's period."""
    cls = controller_class(cfg.kind("controller"))
    config = build(cls.Config, cfg.options("controller"), "controller")
    return cls(config, cfg.nominal_model, cfg.loop.dt)  # type: ignore[no-any-return]


def overlay(kind: str) -> dict[str, Any]:
    """The kind's shipped tuning ``configs/controller/<kind>.yaml`` (without ``kind``), or {}."""
    path = CONFIG_DIR / "controller" / f"{kind}.yaml"
    options: dict[str, Any] = read_yaml(path) if path.exists() else {}
    options = dict(options.get("controller", options))
    options.pop("kind", None)
    return options


def switch_section(cfg: AppConfig, kind: str) -> dict[str, Any]:
    """The ``controller`` section for switching a run to another ``kind``: its overlay, then its
    own sub-mapping of the configured section on top; the flat keys (the configured kind's) are
    left out."""
    options = overlay(kind)
    own = cfg.controller.get(kind)
    if isinstance(own, dict):
        options = deep_merge(options, own)
    return {"kind": kind, kind: options}


def defaults_section(section: Mapping[str, Any], kind: str) -> dict[str, Any]:
    """The ``controller`` section for ``kind`` with each kind's own defaults (the side-by-side
    sub-mappings of ``section``), not the flat keys that tuned the configured kind."""
    return {"kind": kind, **{k: v for k, v in section.items()
                             if k in registry.CONTROLLERS and isinstance(v, dict)}}
