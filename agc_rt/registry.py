"""Plugin tables: kind -> "module:attribute", imported lazily.

``agc_rt`` reaches ``drivers`` and ``sim_backend`` only through these strings, so the runtime
never imports a device stack it does not use.
"""

from __future__ import annotations

import importlib
from typing import Any

from agc_rt.errors import ConfigError, NotBuilt

#: each entry is a class with a nested frozen dataclass ``Config`` (built from the controller
#: section without ``kind``) and ``__init__(self, config, model: CylinderParams, dt: float)``;
#: it satisfies :class:`agc_rt.interfaces.Controller`.
CONTROLLERS: dict[str, str] = {
    "pid": "agc_rt.control.pid:PidController",
    "arc_lugre": "agc_rt.control.arc:ArcLugreController",
    "arc_lugre_paper": "agc_rt.control.arc:ArcLugrePaperController",
    "fuzzy_imc": "agc_rt.control.fuzzy_imc:FuzzyImcController",
}

#: each entry is a factory ``build(cfg: AppConfig, frame_tap: FrameTap | None) -> Hardware``
HARDWARE: dict[str, str] = {
    "sim": "sim_backend.inprocess:build_hardware",
    "cia402": "drivers.cia402.plugin:build_hardware",
}

#: each entry is ``check(cfg: AppConfig) -> None`` for ``agc-run --check``: what the hardware
#: would open (a bus), opened and closed, nothing sent; raises HardwareError or ConfigError
HARDWARE_CHECKS: dict[str, str] = {
    "cia402": "drivers.cia402.plugin:check_hardware",
}

REFERENCES: dict[str, str] = {
    "hold": "agc_rt.cycle.reference:Hold",
    "scurve": "agc_rt.cycle.reference:SCurve",
    "sine": "agc_rt.cycle.reference:PaperSine",
    "identify": "agc_rt.identify.program:IdentifyProgram",  # commissioning excitation
    "multisine": "agc_rt.identify.program:Multisine",  # persistent excitation (on-line study)
}

#: each entry is a factory ``build(cfg: AppConfig, path: str | None) -> CycleSink``
SINKS: dict[str, str] = {
    "memory": "agc_rt.datalog.memory_sink:build_sink",
    "mcap": "agc_rt.datalog.plugin:build_sink",
}

#: features that wrap any controller; each a class with a nested frozen ``Config`` and
#: ``__init__(self, inner, config, model, dt)``, itself a Controller
ADDONS: dict[str, str] = {
    "rejection": "agc_rt.control.rejection:Rejecting",
}

TABLES = {"controller": CONTROLLERS, "addon": ADDONS, "hardware": HARDWARE,
          "reference": REFERENCES, "sink": SINKS, "hardware_check": HARDWARE_CHECKS}


def load(table: str, kind: str) -> Any:
    """Import and return the object registered as ``kind`` in ``table``.

    :raises ConfigError: the kind is unknown.
    :raises NotBuilt: the kind is registered but its module does not exist yet.
    """
    entries = TABLES[table]
    if kind not in entries:
        raise ConfigError(f"{table}.kind: unknown kind {kind!r}; choose one of {sorted(entries)}")
    module_name, _, attr = entries[kind].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name and module_name.startswith(err.name):
            raise NotBuilt(f"{table} kind {kind!r} ({module_name}) is not built yet") from err
        raise
    try:
        return getattr(module, attr)
    except AttributeError as err:
        raise NotBuilt(f"{table} kind {kind!r} ({entries[kind]}) is not built yet") from err
