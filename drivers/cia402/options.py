"""The ``hardware`` section of the CiA 402 driver: its own module so that the driver façade
(``hardware``) and the plugin that parses the section both import it without a circle."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from agc_rt.errors import ConfigError
from drivers.canbus import BusConfig


@dataclass(frozen=True, slots=True)
class SyncConfig:
    """``hardware.sync``: who produces the SYNC when the loop is paced by it
    (``loop.pacer: hardware``, real time). The window the master waits for the TPDOs after
    each SYNC is the layout's ``master.sync_window_us`` (0x1007 on every node)."""

    #: master: the driver's own ``send_periodic`` task (a kernel CAN_BCM timer on socketcan);
    #: node: a node of the layout (0x1005 bit 30, CiA 301), e.g. the drive
    producer: Literal["master", "node"] = "master"
    node: str = ""  #: with producer node: the producing node's name (default: the drive)
    #: no SYNC for more than this many periods: the SYNC is lost (a trip, rule sync_lost)
    lost_periods: int = 10

    def __post_init__(self) -> None:
        if self.lost_periods < 2:
            raise ConfigError(f"hardware.sync.lost_periods: must be >= 2, got {self.lost_periods}")
        if self.node and self.producer != "node":
            raise ConfigError("hardware.sync.node: only with hardware.sync.producer: node")


@dataclass(frozen=True, slots=True)
class Cia402HardwareConfig:
    """The ``hardware`` section for ``kind: cia402``. Layout keys override the layout file."""

    bus: BusConfig = BusConfig()
    sync: SyncConfig = SyncConfig()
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
    #: the cycle's handle receives (and so records) every frame on the bus, unknown ids too,
    #: not only the ids it consumes and error frames (more work on a busy bus)
    receive_all: bool = False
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
