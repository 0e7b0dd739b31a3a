"""The bus layout: nodes, EDS files, PDO maps, configure-time SDO writes and the integer scaling.

A YAML description in the spirit of ros2_canopen's ``bus.yml`` (``configs/bus/*.yaml``), named by
``hardware.layout`` and overridable key by key from the ``hardware`` section (so
``--set hardware.nodes.drive.node_id=9`` works). Every signal the driver reads or writes is named
in a PDO map; where it sits (which node, which PDO) is configuration, so a drive that carries the
sensors is a layout, not code. Parsing is strict: unknown keys and bad values are ConfigErrors
naming the dotted key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping

import canopen

from agc_rt.config import build, deep_merge, named_file, read_yaml
from agc_rt.errors import ConfigError
from drivers.canopen import od
from drivers.canopen.eds_cache import import_od
from drivers.canopen.pdo import DATA_TYPES, PdoCodec, PdoField

#: the shipped EDS files
EDS_DIR = Path(__file__).resolve().parent / "eds"

#: signals the driver reads (TPDO) and the staleness group each belongs to
READ_SIGNALS = {"x": "position", "p_a": "pressure", "p_b": "pressure", "omega": "drive",
                "statusword": "drive", "torque": "drive",
                # optional: the work roll's speed (e.g. the drive's second encoder, 0x60E5:1), for
                # the eccentricity compensation; its own group, so a missing one stops nothing
                "roll_speed": "roll"}
#: signals the driver writes (RPDO of the drive)
WRITE_SIGNALS = ("controlword", "omega_cmd")
REQUIRED = ("x", "p_a", "p_b", "omega", "statusword", "controlword", "omega_cmd")
_RAW_SIGNALS = ("statusword", "controlword")  # carried as raw integers, no scaling


@dataclass(frozen=True, slots=True)
class MasterConfig:
    node_id: int = 1  #: the master's node id (its heartbeat is 0x700 + node_id)
    heartbeat_ms: int = 10  #: master heartbeat period, produced by the control loop
    sync_window_us: int = 800  #: 0x1007 on every node; the master collects TPDOs this long
    sdo_timeout_ms: int = 300
    bootup_timeout_ms: int = 2000  #: how long to wait for the boot-ups after NMT reset
    enable_timeout_ms: int = 2000  #: how long activate() may take to reach OPERATION ENABLED

    def __post_init__(self) -> None:
        if not 1 <= self.node_id <= 127:
            raise ConfigError(f"hardware.master.node_id: must be 1..127, got {self.node_id}")
        for name in ("heartbeat_ms", "sync_window_us", "sdo_timeout_ms", "bootup_timeout_ms",
                     "enable_timeout_ms"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"hardware.master.{name}: must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class MapEntry:
    index: int
    sub_index: int = 0
    signal: str = ""  #: the driver's name for the value; "" = carried, unused


@dataclass(frozen=True, slots=True)
class PdoSpec:
    mapping: tuple[MapEntry, ...]
    transmission: int = 1  #: 1..240: every n-th SYNC (the cycle needs 1), 254/255: event
    cob_id: int | None = None  #: default: the pre-defined connection set


@dataclass(frozen=True, slots=True)
class SdoEntry:
    index: int
    sub_index: int = 0
    value: int | float = 0


@dataclass(frozen=True, slots=True)
class NodeSpec:
    node_id: int
    eds: str  #: a file in drivers/eds/, or a path
    profile: int  #: device profile expected in 0x1000 (402, 404, 406)
    heartbeat_ms: int = 10  #: the node's producer heartbeat 0x1017
    heartbeat_timeout_ms: int = 30  #: the master's consumer timeout for this node
    sdo: tuple[SdoEntry, ...] = ()  #: extra writes at bring-up, in order, each read back
    check: tuple[SdoEntry, ...] = ()  #: read-only objects that must hold these values
    rpdo: dict[int, PdoSpec] = field(default_factory=dict)
    tpdo: dict[int, PdoSpec] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class DriveSpec:
    """The CiA 402 settings the driver writes at bring-up (SI units; converted with omega_cmd)."""

    node: str = "drive"  #: which node of ``nodes`` is the drive
    mode: Literal["csv", "pv"] = "csv"
    fallback: Literal["pv", "none"] = "pv"  #: used when the drive lacks ``mode`` (0x6502)
    speed_limit: float = 314.0  #: [rad/s] 0x6080 max motor speed and 0x607F
    acceleration: float = 2.0e4  #: [rad/s^2] PV profile acceleration/deceleration 0x6083/0x6084
    quick_stop_deceleration: float = 2.0e4  #: [rad/s^2] 0x6085
    velocity_threshold: float = 0.105  #: [rad/s] 0x606F: "stopped" below this (1 rpm)
    quick_stop_option: int = 2  #: 0x605A: 2 = quick-stop ramp, then SWITCH ON DISABLED
    fault_reaction_option: int = 2  #: 0x605E: 2 = quick-stop ramp
    abort_connection_option: int = 3  #: 0x6007: 3 = quick stop when the master falls silent
    master_heartbeat_timeout_ms: int = 30  #: 0x1016 on the drive, watching the master

    def __post_init__(self) -> None:
        for name in ("speed_limit", "acceleration", "quick_stop_deceleration", "velocity_threshold"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"hardware.drive.{name}: must be a finite number > 0, got {v}")
        if self.quick_stop_option not in range(0, 9):
            raise ConfigError(f"hardware.drive.quick_stop_option: must be 0..8, got {self.quick_stop_option}")
        if self.abort_connection_option not in range(0, 4):
            raise ConfigError("hardware.drive.abort_connection_option: must be 0..3, got "
                              f"{self.abort_connection_option}")
        if not 0 < self.master_heartbeat_timeout_ms <= 0xFFFF:
            raise ConfigError("hardware.drive.master_heartbeat_timeout_ms: must be 1..65535, got "
                              f"{self.master_heartbeat_timeout_ms}")


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """``si = factor * raw + offset``; ``range``: the sensor's measuring range [SI]."""

    factor: float = 1.0
    offset: float = 0.0
    range: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Layout:
    nodes: dict[str, NodeSpec]
    master: MasterConfig = MasterConfig()
    drive: DriveSpec = DriveSpec()
    signals: dict[str, SignalSpec] = field(default_factory=dict)


# ---- loading ---------------------------------------------------------------------------------------
def layout_path(name: str) -> Path:
    """``configs/bus/NAME.yaml``, or a file path."""
    return named_file("bus", name, "hardware.layout")


def load_layout(name: str, overrides: Mapping[str, Any] | None = None) -> Layout:
    """The layout file ``name`` with ``overrides`` (the hardware section's keys) merged over it."""
    tree = deep_merge(read_yaml(layout_path(name)), dict(overrides or {}))
    layout: Layout = build(Layout, tree, "hardware")
    validate(layout)
    return layout


def eds_path(spec: NodeSpec) -> Path:
    p = Path(spec.eds)
    return p if p.is_absolute() or p.exists() else EDS_DIR / spec.eds


def load_od(name: str, spec: NodeSpec) -> canopen.ObjectDictionary:
    """The node's object dictionary from its EDS. :raises ConfigError: unreadable EDS."""
    path = eds_path(spec)
    if not path.exists():
        raise ConfigError(f"hardware.nodes.{name}.eds: no such EDS file {str(path)!r}")
    try:
        return import_od(str(path), spec.node_id)
    except Exception as err:  # canopen raises assorted errors on a malformed file
        raise ConfigError(f"hardware.nodes.{name}.eds: cannot read {path.name}: {err}") from err


def validate(layout: Layout) -> None:
    """Cross-field rules: ids unique, the drive exists, every required signal is mapped once."""
    ids: dict[int, str] = {}
    for name, spec in layout.nodes.items():
        if not 1 <= spec.node_id <= 127:
            raise ConfigError(f"hardware.nodes.{name}.node_id: must be 1..127, got {spec.node_id}")
        if spec.node_id == layout.master.node_id or spec.node_id in ids:
            other = ids.get(spec.node_id, "master")
            raise ConfigError(f"hardware.nodes.{name}.node_id: {spec.node_id} is taken by {other}")
        ids[spec.node_id] = name
        for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
            for num, pdo in pdos.items():
                if not 1 <= num <= 512:
                    raise ConfigError(f"hardware.nodes.{name}.{kind}.{num}: PDO number must be 1..512")
                if not (1 <= pdo.transmission <= 240 or pdo.transmission in (0, 254, 255)):
                    raise ConfigError(f"hardware.nodes.{name}.{kind}.{num}.transmission: must be "
                                      f"0..240, 254 or 255, got {pdo.transmission}")
    if layout.drive.node not in layout.nodes:
        raise ConfigError(f"hardware.drive.node: {layout.drive.node!r} is not one of the nodes "
                          f"{sorted(layout.nodes)}")
    seen: dict[str, str] = {}
    for name, spec in layout.nodes.items():
        for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
            for num, pdo in pdos.items():
                for e in pdo.mapping:
                    if not e.signal:
                        continue
                    where = f"hardware.nodes.{name}.{kind}.{num}"
                    allowed = WRITE_SIGNALS if kind == "rpdo" else tuple(READ_SIGNALS)
                    if e.signal not in allowed:
                        raise ConfigError(f"{where}: signal {e.signal!r} cannot be in a {kind}; "
                                          f"choose one of {list(allowed)}")
                    if kind == "rpdo" and name != layout.drive.node:
                        raise ConfigError(f"{where}: {e.signal!r} must go to the drive "
                                          f"({layout.drive.node})")
                    if e.signal in seen:
                        raise ConfigError(f"{where}: signal {e.signal!r} is already mapped in "
                                          f"{seen[e.signal]}")
                    seen[e.signal] = where
    for s in layout.signals:  # a misspelt signal's scaling would be silently ignored
        if s not in READ_SIGNALS and s not in WRITE_SIGNALS:
            raise ConfigError(f"hardware.signals.{s}: unknown signal (known: "
                              f"{', '.join(sorted(set(READ_SIGNALS) | set(WRITE_SIGNALS)))})")
        if s in _RAW_SIGNALS:
            raise ConfigError(f"hardware.signals.{s}: {s} is carried as a raw integer and "
                              "takes no scaling")
    missing = [s for s in REQUIRED if s not in seen]
    if missing:
        raise ConfigError(f"hardware.nodes: signals {missing} are not mapped in any PDO")
    for s in seen:
        if s not in _RAW_SIGNALS and s not in layout.signals:
            raise ConfigError(f"hardware.signals.{s}: missing scaling (factor, offset) for a mapped signal")


def default_cob_id(kind: str, num: int, node_id: int) -> int:
    base = od.TPDO_BASE if kind == "tpdo" else od.RPDO_BASE
    if num > 4:
        raise ConfigError(f"{kind} {num} of node {node_id}: give cob_id (no pre-defined COB-ID past 4)")
    return base[num - 1] + node_id


def pdo_codec(name: str, kind: str, num: int, spec: NodeSpec, pdo: PdoSpec,
              dictionary: canopen.ObjectDictionary) -> PdoCodec:
    """The codec of one PDO, with data types from the node's EDS. :raises ConfigError:"""
    where = f"hardware.nodes.{name}.{kind}.{num}"
    fields = []
    for e in pdo.mapping:
        try:
            obj = dictionary[e.index]
            var = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[e.sub_index]
        except KeyError:
            raise ConfigError(f"{where}: {od.describe(e.index, e.sub_index)} is not in "
                              f"{eds_path(spec).name}") from None
        if not var.pdo_mappable:
            raise ConfigError(f"{where}: {od.describe(e.index, e.sub_index)} is not PDO-mappable "
                              f"in {eds_path(spec).name}")
        if var.data_type not in DATA_TYPES:
            raise ConfigError(f"{where}: {od.describe(e.index, e.sub_index)} has data type "
                              f"0x{var.data_type:04X}, which this driver cannot map")
        fields.append(PdoField(e.index, e.sub_index, var.data_type, e.signal))
    cob = pdo.cob_id if pdo.cob_id is not None else default_cob_id(kind, num, spec.node_id)
    return PdoCodec(cob, fields)
