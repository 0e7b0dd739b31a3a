"""The ``hardware`` section of the CiA 402 driver: its own module so that the driver façade
(``hardware``) and the plugin that parses the section both import it without a circle."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from agc_rt.errors import ConfigError
from drivers.canbus import BusConfig


@dataclass(frozen=True, slots=True)
class Cia402HardwareConfig:
    """The ``hardware`` section for ``kind: cia402``. Layout keys override the layout file."""

    bus: BusConfig = BusConfig()
    layout: str = "mill"  #: configs/bus/NAME.yaml or a path
    simulate: bool = False  #: run a SimulatedMill behind a virtual bus in this process
    substeps: int | None = None  #: with simulate: plant integrator sub-steps (as kind sim)
    #: with simulate: the virtual channel without deep copies (default; false: python-can's
    #: VirtualBus, the reference)
    zero_copy: bool | None = None
    fault_reset_on_start: bool = False  #: reset a drive found in FAULT at activate()
    deactivate_cycles: int = 500  #: SYNC cycles deactivate() may take to stop and disable
    lockstep_timeout_ms: int = 1000  #: lockstep on a real bus (agc-sim on vcan0): TPDO wait
    first_sync_timeout_ms: int = 100  #: TPDO wait until each TPDO has come once (first SYNCs)
    master: dict[str, Any] = dataclasses.field(default_factory=dict)
    nodes: dict[str, Any] = dataclasses.field(default_factory=dict)
    drive: dict[str, Any] = dataclasses.field(default_factory=dict)
    signals: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.simulate and self.bus.interface != "virtual":
            raise ConfigError(f"hardware.simulate: the simulated mill needs bus.interface virtual, "
                              f"got {self.bus.interface!r}")
        if self.zero_copy is not None and not self.simulate:
            raise ConfigError("hardware.zero_copy: only with hardware.simulate: true")
        if self.deactivate_cycles < 1:
            raise ConfigError(f"hardware.deactivate_cycles: must be >= 1, got {self.deactivate_cycles}")
