"""YAML files -> deep-merged dict -> frozen, validated config records.

Rules: files merge in order (later wins, mappings merge key by key); ``--set a.b.c=value``
overrides one value (the value is parsed as YAML); unknown keys are errors; every error names the
dotted key and the bad value. Plugin sections (controller, hardware, reference, sensors, log) keep
their raw mapping here and are parsed by the plugin's own ``Config`` with :func:`build`, so each
plugin owns its schema.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams, Disturbance, preset

#: the shipped configuration tree (base.yaml, scenarios/, controller/, plant/, site/)
CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


# ---- generic dataclass builder ----------------------------------------------------------------
def build(cls: type, data: Any, path: str) -> Any:
    """Build the (frozen) dataclass ``cls`` from a mapping, strictly.

    :raises ConfigError: unknown key, missing key, or a value of the wrong type; the message
        starts with the dotted key.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{_join(path, unknown[0])}: unknown key (known: {', '.join(sorted(known))})")
    kwargs = {name: _coerce(hints[name], data[name], _join(path, name)) for name in data}
    try:
        return cls(**kwargs)
    except TypeError as err:  # a required field is missing
        raise ConfigError(f"{path}: {err}") from err


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _coerce(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(option, value, path)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{path}: bad value {value!r}")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{path}: must be one of {list(typing.get_args(tp))}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be finite, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path}: expected {len(args)} items, got {len(value)}")
        return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (dict, Mapping, typing.Mapping) or tp is dict:
        args = typing.get_args(tp) or (str, Any)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return {_coerce(args[0], k, path): _coerce(args[1], v, _join(path, str(k)))
                for k, v in value.items()}
    raise ConfigError(f"{path}: unsupported config type {tp!r}")  # a bug in a Config class


# ---- files, merging, overrides -----------------------------------------------------------------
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


# ---- the runtime's own sections ------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, slots=True)
class RtConfig:
    """Real-time process setup, applied once after bring-up (realtime clock only). Each item is
    optional; one the OS refuses gives a warning and the daemon goes on (docs/daemon.md)."""

    enabled: bool = True  #: apply any of this at all
    priority: int | None = 50  #: SCHED_FIFO priority of the loop thread (None: keep the policy)
    cpus: tuple[int, ...] | None = None  #: pin the loop thread here, helpers elsewhere (None: leave)
    mlockall: bool = True  #: lock current and future memory (no page faults in the loop)
    gc: typing.Literal["default", "freeze", "manual"] = "freeze"  #: see docs/daemon.md
    switch_interval: float | None = 5.0e-4  #: [s] GIL switch interval (None: keep 5 ms)
    timer_slack_ns: int | None = 1  #: [ns] timer slack of the loop thread (None: keep 50 us)
    cpu_dma_latency: bool = True  #: hold /dev/cpu_dma_latency at 0 (no deep C-states)

    def __post_init__(self) -> None:
        if self.priority is not None and not 1 <= self.priority <= 99:
            raise ConfigError(f"loop.rt.priority: must be within [1, 99], got {self.priority}")
        if self.cpus is not None and (not self.cpus or min(self.cpus) < 0):
            raise ConfigError(f"loop.rt.cpus: must be a non-empty list of CPU numbers >= 0, "
                              f"got {list(self.cpus)}")
        if self.switch_interval is not None and not 1e-6 <= self.switch_interval <= 0.1:
            raise ConfigError(f"loop.rt.switch_interval: must be within [1e-6, 0.1] s, "
                              f"got {self.switch_interval}")
        if self.timer_slack_ns is not None and self.timer_slack_ns < 1:
            raise ConfigError(f"loop.rt.timer_slack_ns: must be >= 1, got {self.timer_slack_ns}")


@dataclasses.dataclass(frozen=True, slots=True)
class LoopConfig:
    rate_hz: float = 1000.0  #: [Hz] control rate
    clock: typing.Literal["realtime", "lockstep"] = "realtime"
    duration: float | None = None  #: [s] run length; None runs until stopped
    status_every: float = 1.0  #: [s] status line period (0 = off)
    pacer: typing.Literal["periodic", "hardware"] = "periodic"  #: realtime pacing (docs/daemon.md)
    spin: float = 1.0e-4  #: [s] busy-wait this long before each deadline (periodic pacer)
    on_trip: typing.Literal["auto", "exit", "wait"] = "auto"  #: auto: wait if the socket is on
    rt: RtConfig = RtConfig()

    def __post_init__(self) -> None:
        if not 1.0 <= self.rate_hz <= 20000.0:
            raise ConfigError(f"loop.rate_hz: must be within [1, 20000] Hz, got {self.rate_hz}")
        if self.duration is not None and self.duration <= 0:
            raise ConfigError(f"loop.duration: must be > 0 s, got {self.duration}")
        if self.status_every < 0:
            raise ConfigError(f"loop.status_every: must be >= 0 s, got {self.status_every}")
        if not 0.0 <= self.spin < 1.0 / self.rate_hz:
            raise ConfigError(f"loop.spin: must be within [0, period) s, got {self.spin}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


@dataclasses.dataclass(frozen=True, slots=True)
class LimitsConfig:
    omega_max: float = 300.0  #: [rad/s] speed command saturation
    slew_max: float = 2.0e4  #: [rad/s^2] speed command rate limit

    def __post_init__(self) -> None:
        for name in ("omega_max", "slew_max"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"limits.{name}: must be > 0, got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True, slots=True)
class SafetyConfig:
    x_min: float = 0.0  #: [m] lowest plausible/allowed position
    x_max: float = 0.100  #: [m] highest plausible/allowed position
    p_min: float = -1.0e5  #: [Pa] below this a pressure reading is implausible (open circuit)
    p_max: float = 3.0e7  #: [Pa] chamber pressure limit
    max_stale_cycles: int = 3  #: consecutive stale samples before a trip
    max_consecutive_overruns: int = 50  #: consecutive late ticks (each skipped periods) before a trip
    omega_max: float = 330.0  #: [rad/s] measured motor speed above this is overspeed
    max_saturated_cycles: int = 3000  #: consecutive cycles of a saturated controller (0 = off)
    max_stall: float = 0.5  #: [s] one gap between cycles longer than this trips (0 = off)
    #: [m] |reference - position| beyond this for ``following_time`` trips (0 = off);
    #: docs/daemon.md "Following error" has how the default follows from the plant's numbers
    max_following_error: float = 50.0e-6
    following_time: float = 0.05  #: [s] how long the error may stay beyond the bound

    def __post_init__(self) -> None:
        if self.max_following_error < 0:
            raise ConfigError(f"safety.max_following_error: must be >= 0 m, "
                              f"got {self.max_following_error}")
        if not 0 <= self.following_time <= 10.0:
            raise ConfigError(f"safety.following_time: must be within [0, 10] s, "
                              f"got {self.following_time}")
        if not self.x_min < self.x_max:
            raise ConfigError(f"safety.x_max: must be > x_min ({self.x_min}), got {self.x_max}")
        if not self.p_min < self.p_max:
            raise ConfigError(f"safety.p_max: must be > p_min ({self.p_min}), got {self.p_max}")
        if self.max_stale_cycles < 1:
            raise ConfigError(f"safety.max_stale_cycles: must be >= 1, got {self.max_stale_cycles}")
        if self.max_consecutive_overruns < 1:
            raise ConfigError(f"safety.max_consecutive_overruns: must be >= 1, "
                              f"got {self.max_consecutive_overruns}")
        if self.omega_max <= 0:
            raise ConfigError(f"safety.omega_max: must be > 0, got {self.omega_max}")
        if self.max_saturated_cycles < 0:
            raise ConfigError(f"safety.max_saturated_cycles: must be >= 0, "
                              f"got {self.max_saturated_cycles}")
        if self.max_stall < 0:
            raise ConfigError(f"safety.max_stall: must be >= 0 s, got {self.max_stall}")


@dataclasses.dataclass(frozen=True, slots=True)
class ControlConfig:
    """The operator control socket and what it accepts (docs/daemon.md, "Control protocol")."""

    enabled: bool | typing.Literal["auto"] = "auto"  #: auto: on with the realtime clock
    socket: str | None = None  #: socket path; None: $RUNTIME_DIRECTORY, $XDG_RUNTIME_DIR or /tmp
    autostart: bool = True  #: enable the drive after bring-up (False: wait for `agc-ctl start`)
    poll_every: float = 0.01  #: [s] how often the loop serves the socket
    move_margin: float = 1.0e-3  #: [m] moves must end this far inside [safety.x_min, x_max]
    v_max: float | None = None  #: [m/s] peak speed of a move; None: half the pump's at omega_max
    #: [m/s^2] peak acceleration of a reference or move; None: half the pump's at slew_max
    a_max: float | None = None
    min_duration: float = 0.01  #: [s] shortest move
    max_duration: float = 3600.0  #: [s] longest move

    def __post_init__(self) -> None:
        if self.poll_every <= 0:
            raise ConfigError(f"control.poll_every: must be > 0 s, got {self.poll_every}")
        if self.move_margin < 0:
            raise ConfigError(f"control.move_margin: must be >= 0 m, got {self.move_margin}")
        if self.v_max is not None and self.v_max <= 0:
            raise ConfigError(f"control.v_max: must be > 0 m/s, got {self.v_max}")
        if self.a_max is not None and self.a_max <= 0:
            raise ConfigError(f"control.a_max: must be > 0 m/s^2, got {self.a_max}")
        if not 0 < self.min_duration <= self.max_duration:
            raise ConfigError(f"control.max_duration: must be >= min_duration "
                              f"({self.min_duration}) > 0, got {self.max_duration}")


@dataclasses.dataclass(frozen=True, slots=True)
class ModelConfig:
    """The controllers' nominal model: the plant's numbers times these mismatch factors."""

    mismatch: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, slots=True)
class RunConfig:
    x0: float = 0.08206  #: [m] initial position (the paper's 82.06 mm)
    seed: int = 1  #: master seed (sensor noise)


@dataclasses.dataclass(frozen=True, slots=True)
class MetricsConfig:
    """Steady-state window and bands for the summary (docs/controls.md 5.3)."""

    window: tuple[float, float | None] = (2.0, None)  #: [s] steady-state window (None = end)
    settle_from: float = 0.0  #: [s] t_ref for settling times
    band: float = 2.0e-6  #: [m] settling band of the scenario
    motion: tuple[float, float] | None = None  #: [s] window of "tracking error during motion"
    step: float | None = None  #: [m] commanded step size (for overshoot), None for no step


@dataclasses.dataclass(frozen=True, slots=True)
class ScenarioConfig:
    name: str = "hold"
    description: str = ""


@dataclasses.dataclass(frozen=True, slots=True)
class AppConfig:
    """The resolved configuration of one run."""

    loop: LoopConfig
    limits: LimitsConfig
    safety: SafetyConfig
    plant: CylinderParams
    model: ModelConfig
    run: RunConfig
    metrics: MetricsConfig
    scenario: ScenarioConfig
    controller: Mapping[str, Any]  #: {kind: ..., <the controller's Config fields>}
    reference: Mapping[str, Any]  #: {kind: ..., <the reference's fields>}
    hardware: Mapping[str, Any]  #: {kind: ..., ...}
    sensors: Mapping[str, Any]  #: the simulated sensors' SensorParams
    log: Mapping[str, Any]  #: {enabled: bool, dir: ..., <sink options>}
    control: ControlConfig  #: operator control socket options
    tree: Mapping[str, Any]  #: the whole merged tree (what --check prints and the log embeds)

    @property
    def nominal_model(self) -> CylinderParams:
        return self.plant.scaled(self.model.mismatch)

    def kind(self, section: str) -> str:
        data = getattr(self, section)
        kind = data.get("kind")
        if not isinstance(kind, str):
            raise ConfigError(f"{section}.kind: missing or not a string, got {kind!r}")
        return kind

    def options(self, section: str) -> dict[str, Any]:
        """The selected plugin's options, ready for :func:`build`.

        A plugin section may hold options for several kinds side by side, so that switching
        ``kind`` (``--controller``, ``--set hardware.kind=sim``) never leaves another kind's keys
        behind: ``{kind: K, <flat options of K>, K: {...}, OTHER: {...}}``. The ``K`` sub-mapping
        holds the shipped defaults (base.yaml); flat keys, as site files and ``--set`` write
        them, override it; other kinds' sub-mappings are ignored.
        """
        from agc_rt.registry import TABLES  # the kind names; registry imports nothing of ours

        data = getattr(self, section)
        kind = self.kind(section)
        kinds = set(TABLES.get(section, {}))
        flat = {k: v for k, v in data.items() if k != "kind" and k not in kinds}
        nested = data.get(kind) or {}
        if not isinstance(nested, Mapping):
            raise ConfigError(f"{section}.{kind}: expected a mapping, got {nested!r}")
        return deep_merge(nested, flat)


_SECTIONS = {"loop", "limits", "safety", "plant", "model", "run", "metrics", "scenario", "controller",
             "reference", "hardware", "sensors", "log", "control"}


def _plant(data: Any) -> CylinderParams:
    if not isinstance(data, Mapping):
        raise ConfigError(f"plant: expected a mapping, got {data!r}")
    merged = {**preset(str(data.get("preset", "S"))), **data}
    return build(CylinderParams, merged, "plant")


def resolve(tree: Mapping[str, Any]) -> AppConfig:
    """Turn a merged tree into an :class:`AppConfig`. :raises ConfigError: with the dotted key."""
    unknown = sorted(set(tree) - _SECTIONS)
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown section (known: {', '.join(sorted(_SECTIONS))})")

    def section(name: str) -> dict[str, Any]:
        value = tree.get(name) or {}
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name}: expected a mapping, got {value!r}")
        return dict(value)

    cfg = AppConfig(
        loop=build(LoopConfig, section("loop"), "loop"),
        limits=build(LimitsConfig, section("limits"), "limits"),
        safety=build(SafetyConfig, section("safety"), "safety"),
        plant=_plant(section("plant")),
        model=build(ModelConfig, section("model"), "model"),
        run=build(RunConfig, section("run"), "run"),
        metrics=build(MetricsConfig, section("metrics"), "metrics"),
        scenario=build(ScenarioConfig, section("scenario"), "scenario"),
        controller=section("controller"),
        reference=section("reference"),
        hardware=section("hardware"),
        sensors=section("sensors"),
        log=section("log"),
        control=build(ControlConfig, section("control"), "control"),
        tree=copy.deepcopy(dict(tree)),
    )
    cfg.nominal_model  # validates the mismatch keys
    return cfg


def load(files: typing.Sequence[Path | str] = (), sets: typing.Sequence[str] = (),
         scenario: str | None = None) -> AppConfig:
    """Load, merge and resolve. :raises ConfigError: on any problem, naming the key."""
    return resolve(load_tree(files, sets, scenario))


__all__ = ["AppConfig", "ConfigError", "build", "load", "load_tree", "resolve", "deep_merge",
           "apply_set", "read_yaml", "CONFIG_DIR", "Disturbance"]


def yaml_dump(tree: Mapping[str, Any]) -> str:
    """The resolved tree as YAML (what ``agc-run --check`` prints and logs embed)."""
    return yaml.safe_dump(dict(tree), sort_keys=False, default_flow_style=None)
