"""The one place a controller kind is resolved: its class, its options and its shipped overlay.

A ``controller`` section holds the configured kind's flat options beside one sub-mapping per kind
(``controller.<kind>``, the shipped defaults in base.yaml). The callers that need a kind resolved:

* the run (:func:`build_controller` of the configured kind);
* a run-time switch or retune (``agc-ctl controller KIND``, parameters set at run time):
  :func:`options_for` gives another kind its overlay ``configs/controller/<kind>.yaml`` (the
  tuned gains) under its own sub-mapping, and :func:`build_controller` builds it from them;
* a replay with another kind: :func:`agc_rt.config.files.with_controller`, as ``agc-run
  --controller`` (the kind with its overlay; the flat keys that tuned the logged kind go);
* the log's schema, before the first cycle (:func:`diag_fields`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from agc_rt import registry
from agc_rt.config.app import AppConfig
from agc_rt.config.builder import build
from agc_rt.config.files import deep_merge, tuned_overlay
from agc_rt.interfaces import Controller


#: [Hz] the loop rate the shipped overlays (configs/controller/*.yaml) and the Config defaults
#: were tuned at; another rate wants a retune (docs/controllers.md 4 has the figures)
TUNED_RATE_HZ = 1000.0

def controller_class(kind: str) -> Any:
    """The class registered for ``kind``. :raises ConfigError: unknown kind."""
    return registry.load("controller", kind)


def diag_fields(kind: str, options: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The keys of the kind's ``Step.diag``, in their fixed order (:class:`Controller`), with
    the rejection add-on's when ``options`` switch it on."""
    own = tuple(controller_class(kind).diag_fields)
    rejection = _rejection(options or {})
    return own + tuple(rejection[0].diag_fields_added) if rejection else own


def _rejection(options: Mapping[str, Any]) -> tuple[Any, Any] | None:
    """(wrapper class, its Config) when ``controller.rejection`` switches a feature on."""
    section = options.get("rejection")
    if section is None:
        return None
    wrapper = registry.load("addon", "rejection")
    rcfg = build(wrapper.Config, section, "controller.rejection")
    return (wrapper, rcfg) if rcfg.active else None


def config_for(kind: str, options: Mapping[str, Any]) -> Any:
    """The ``Config`` record a ``kind`` controller is built from (the ``rejection`` add-on's
    section is not the controller's). :raises ConfigError:"""
    own = {k: v for k, v in options.items() if k != "rejection"}
    return build(controller_class(kind).Config, own, "controller")


def build_controller(cfg: AppConfig, kind: str | None = None,
                     options: Mapping[str, Any] | None = None) -> Controller[Any]:
    """The configured controller, or a ``kind`` controller from ``options`` (validated like the
    config file's section), on the nominal model at the loop's period.

    :raises ConfigError: unknown kind or a bad option (the message names the key).
    """
    if kind is not None:
        cfg = dataclasses.replace(cfg, controller={"kind": kind, kind: dict(options or {})})
    kind = cfg.kind("controller")
    options = dict(cfg.options("controller"))
    rejection = _rejection(options)
    config = config_for(kind, options)
    ctrl = controller_class(kind)(config, cfg.nominal_model, cfg.loop.dt)
    if rejection is not None:  # wrapped in the disturbance rejection (agc_rt.control.rejection)
        wrapper, rcfg = rejection
        return wrapper(ctrl, rcfg, cfg.nominal_model, cfg.loop.dt)  # type: ignore[no-any-return]
    return ctrl  # type: ignore[no-any-return]


def overlay(kind: str) -> dict[str, Any]:
    """The kind's tuning ``controller/<kind>.yaml`` (without ``kind``), or {}: the working
    directory's, the site's or the shipped one (agc_rt.config.locations)."""
    return tuned_overlay(kind)[0]


def options_for(cfg: AppConfig, kind: str) -> dict[str, Any]:
    """The options ``kind`` runs with in the run ``cfg``: the configured kind its configured
    options; another kind its overlay, then its own sub-mapping of the configured section on top
    (the flat keys, the configured kind's, are left out)."""
    if kind == cfg.kind("controller"):
        return dict(cfg.options("controller"))
    options = overlay(kind)
    own = cfg.controller.get(kind)
    if isinstance(own, dict):
        options = deep_merge(options, own)
    return options
