"""The ``hardware.kind: cia402`` plugin: its config section, the factory, the simulated-mill roles.

``build_hardware`` is what :mod:`agc_rt.registry` names. With ``hardware.simulate: true`` it puts
a simulated mill (imported by name, so the driver never depends on the simulator) behind a
private virtual channel; :data:`ROLES_BY_PROFILE` is the map from a node's CiA profile to the
simulated device that plays it, shared with ``agc-sim``.
"""

from __future__ import annotations

import importlib
import itertools
from typing import Any, Callable, Final, Mapping

from agc_rt.config import build
from agc_rt.errors import ConfigError
from drivers.canbus import open_bus
from drivers.cia402.hardware import Cia402Hardware
from drivers.cia402.options import Cia402HardwareConfig
from drivers.cia402.link import FrameTap
from drivers.layout import Layout, load_layout

#: the simulated mill behind ``hardware.simulate: true``: a plugin string (as in agc_rt.registry),
#: imported only when asked for, so the driver never depends on the simulator
SIMULATOR: Final = "sim_backend.mill:serve_virtual_bus"

#: CiA device profile -> the simulated mill's device kind (402 drive, 406 encoder, 404 pressure)
ROLES_BY_PROFILE: Final = {402: "drive", 406: "encoder", 404: "pressure"}

_sim_channels = itertools.count(1)


def parse(options: Mapping[str, Any]) -> tuple[Cia402HardwareConfig, Layout]:
    """The hardware section (without ``kind``) as config and merged layout. :raises ConfigError:"""
    config: Cia402HardwareConfig = build(Cia402HardwareConfig, dict(options), "hardware")
    overrides = {k: v for k, v in (("master", config.master), ("nodes", config.nodes),
                                   ("drive", config.drive), ("signals", config.signals)) if v}
    return config, load_layout(config.layout, overrides)


def build_hardware(cfg: Any, frame_tap: FrameTap | None = None) -> Cia402Hardware:
    """Registry factory (``hardware.kind: cia402``) from an :class:`agc_rt.config.AppConfig`.

    Opens nothing: buses (and, with ``simulate``, the simulated mill) start in ``configure``.
    """
    config, layout = parse(cfg.options("hardware"))
    simulator = None
    by_sync = cfg.loop.pacer == "hardware"
    if config.simulate:
        serve = _load_simulator()
        channel = f"{config.bus.channel}#{next(_sim_channels)}"  # private to this instance
        ids = {name: spec.node_id for name, spec in layout.nodes.items()}
        nodes = {role: ids[name] for name, role in roles(layout).items()}

        # paced by SYNC the mill runs in its own thread: heartbeats on the wall clock, as a
        # device's own timers (a silent SYNC producer then stops the SYNC and nothing else)
        clock = "wall" if by_sync and cfg.loop.clock == "realtime" else "sync"

        def simulator() -> Any:
            return serve(cfg, channel, nodes, clock)
    elif config.substeps is not None:
        raise ConfigError("hardware.substeps: only with hardware.simulate: true")
    if config.sync.producer == "node" and not by_sync:
        raise ConfigError("hardware.sync.producer: node needs loop.pacer: hardware (the loop "
                          "then wakes on the node's SYNC)")
    return Cia402Hardware(layout, config, cfg.loop.dt, paced=cfg.loop.clock == "realtime",
                          simulator=simulator, frame_tap=frame_tap, sync_paced=by_sync)


def roles(layout: Layout) -> dict[str, str]:
    """Node name -> simulated device kind; the simulated mill has exactly one of each.

    :raises ConfigError: a node whose profile the simulated mill cannot play, or a second one.
    """
    out: dict[str, str] = {}
    for name, spec in layout.nodes.items():
        kind = ROLES_BY_PROFILE.get(spec.profile)
        if kind is None or kind in out.values():
            raise ConfigError(f"hardware.nodes.{name}.profile: the simulated mill has one drive (402), "
                              f"one encoder (406) and one pressure node (404); got {spec.profile}")
        out[name] = kind
    return out


def _load_simulator() -> Callable[..., Any]:
    module, _, attr = SIMULATOR.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"hardware.simulate: the simulated mill ({SIMULATOR}) is not available: "
                          f"{err}") from err


def check_hardware(cfg: Any) -> None:
    """``agc-run --check`` (registry ``hardware_check``): the section parses and, on a real bus,
    the interface and channel open; nothing is sent, the simulated mill is not started.

    :raises ConfigError: a bad section. :raises HardwareError: the bus does not open.
    """
    config, _ = parse(cfg.options("hardware"))
    if not config.simulate:
        open_bus(config.bus).shutdown()
