"""Composition root: the only code that turns an :class:`AppConfig` into concrete objects."""

from __future__ import annotations

import dataclasses
import gc
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from agc_rt import registry
from agc_rt.config import AppConfig, ConfigError, build, controllers
from agc_rt.cycle.loop import ControlLoop, LoopResult
from agc_rt.cycle.metrics import MetricsAccumulator
from agc_rt.cycle.timing import HardwarePacedPacer, PeriodicPacer, SteppedPacer
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.interfaces import (
    Controller,
    CycleSink,
    FileSink,
    FrameSink,
    FrameTap,
    Hardware,
    LinkReporter,
    Pacer,
    ReferenceSource,
    SyncSource,
)
from agc_rt.types import CycleRecord


def make_controller(cfg: AppConfig) -> Controller[Any]:
    return controllers.build_controller(cfg)


def controller_factory(cfg: AppConfig) -> Callable[[str], Controller[Any]]:
    """``kind -> Controller`` for choosing the controller at run time, with the options
    :func:`agc_rt.config.controllers.options_for` gives the kind."""

    def make(kind: str) -> Controller[Any]:
        if kind == cfg.kind("controller"):
            return make_controller(cfg)
        return controllers.build_controller(cfg, kind, controllers.options_for(cfg, kind))

    return make


def make_reference(cfg: AppConfig) -> ReferenceSource:
    cls = registry.load("reference", cfg.kind("reference"))
    options = cfg.options("reference")
    names = {f.name for f in dataclasses.fields(cls)}
    if "x0" in names and "x0" not in options:
        options["x0"] = cfg.run.x0
    return build(cls, options, "reference")  # type: ignore[no-any-return]


def check_reference(cfg: AppConfig, reference: ReferenceSource) -> None:
    """Refuse a configured reference that leaves the stroke window or asks for more speed or
    acceleration than the hydraulics deliver (agc_rt.cycle.reference_limits), over the run's
    duration (or the first ``OPEN_HORIZON`` seconds of an open-ended run).

    :raises ConfigError: naming ``reference`` and what is wrong.
    """
    from agc_rt.cycle.reference_limits import OPEN_HORIZON, ReferenceLimits

    horizon = cfg.loop.duration or OPEN_HORIZON
    why = ReferenceLimits.of(cfg).violation(reference, 0.0, horizon, cfg.loop.dt)
    if why is not None:
        raise ConfigError(f"reference: refused before the start: {why}")


def make_hardware(cfg: AppConfig, frame_tap: FrameTap | None = None) -> Hardware:
    """The configured hardware; ``frame_tap`` (handed in at construction) sees every CAN frame
    of the cycle path, on hardware that has any."""
    factory = registry.load("hardware", cfg.kind("hardware"))
    return factory(cfg, frame_tap)  # type: ignore[no-any-return]


def make_pacer(cfg: AppConfig, hw: Hardware | None = None) -> Pacer:
    """Lockstep, periodic, or paced by the hardware's SYNC (``loop.pacer: hardware``).

    :raises ConfigError: a hardware pacer on hardware that is no :class:`SyncSource`.
    """
    if cfg.loop.clock == "lockstep":
        return SteppedPacer(cfg.loop.dt)
    if cfg.loop.pacer == "hardware":
        if not isinstance(hw, SyncSource):
            raise ConfigError(f"loop.pacer: hardware kind {cfg.kind('hardware')!r} has no "
                              f"kernel-timed SYNC (wait_sync); use 'periodic'")
        return HardwarePacedPacer(hw, cfg.loop.dt)
    return PeriodicPacer(cfg.loop.dt, cfg.loop.spin)


def make_sink(cfg: AppConfig, log_path: Path | None) -> CycleSink | None:
    """The log sink when logging is on (``log.enabled`` or an explicit path), else None."""
    if log_path is None and not cfg.log.get("enabled", False):
        check_log_off(cfg)
        return None
    factory = registry.load("sink", "mcap")
    return factory(cfg, log_path)  # type: ignore[no-any-return]


def check_log_off(cfg: AppConfig) -> None:
    """With logging off, the ``log`` section is still checked (a typo is an error, not ignored),
    and a live view, which the log writer serves, is refused. :raises ConfigError:"""
    from agc_rt.datalog.options import LogConfig

    if build(LogConfig, dict(cfg.log), "log").live:
        raise ConfigError("log.live: the live view is served by the log writer, and this run "
                          "writes no log (--no-log or log.enabled: false)")


def validate(cfg: AppConfig) -> None:
    """Build every plugin's config (no bus opened, nothing run). :raises ConfigError:"""
    make_controller(cfg)
    check_reference(cfg, make_reference(cfg))
    from agc_rt.datalog.options import LogConfig

    build(LogConfig, dict(cfg.log), "log")
    make_hardware(cfg).close()


class TeeSink:
    """Feeds each record to the run's metrics and to any number of other sinks."""

    def __init__(self, metrics: MetricsAccumulator, sinks: list[CycleSink]) -> None:
        self.metrics, self.sinks = metrics, sinks
        self.frame_sinks = [s for s in sinks if isinstance(s, FrameSink)]

    def put(self, rec: CycleRecord) -> None:
        self.metrics.add(rec)
        for s in self.sinks:
            s.put(rec)

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        for s in self.sinks:
            s.event(t, kind, message, **fields)

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool,
                  stamp: float = math.nan, flags: int = 0) -> None:
        for s in self.frame_sinks:
            s.put_frame(t, can_id, data, is_tx, stamp, flags)

    def frame_tap(self) -> FrameTap | None:
        """The hardware's frame tap: None when no sink records frames (the driver then does no
        per-frame bookkeeping for the record); an in-memory sink's own ``put_frame`` when it is
        the only one (a lockstep run's: several frames a cycle; a file sink rebinds its
        ``put_frame`` when it closes, so it is always called through the tee)."""
        if len(self.frame_sinks) == 1 and isinstance(self.frame_sinks[0], MemorySink):
            return self.frame_sinks[0].put_frame
        return self.put_frame if self.frame_sinks else None

    def close(self) -> None:
        for s in self.sinks:
            s.close()


@dataclass
class RunOutcome:
    result: LoopResult
    summary: dict[str, Any]
    sinks: list[CycleSink] = field(default_factory=list)

    @property
    def records(self) -> list[CycleRecord]:
        """The records of the first in-memory sink (empty if none)."""
        for s in self.sinks:
            if isinstance(s, MemorySink):
                return list(s.records)
        return []


@dataclass
class Assembly:
    """Everything :func:`assemble` built, before the run."""

    cfg: AppConfig
    loop: ControlLoop
    metrics: MetricsAccumulator
    tee: TeeSink
    sinks: list[CycleSink]
    log_path: Path | None = None  #: the first part of the run's MCAP log (None: no log)

    def summary(self, result: LoopResult) -> dict[str, Any]:
        cfg = self.cfg
        return {
            "scenario": cfg.scenario.name,
            "controller": self.loop.controller_kind or cfg.kind("controller"),
            "hardware": cfg.kind("hardware"),
            "clock": cfg.loop.clock,
            "rate_hz": cfg.loop.rate_hz,
            "duration_s": result.cycles * cfg.loop.dt,
            "stopped_by": result.stopped_by,
            "trip_reason": result.trip,
            "log": None if self.log_path is None else str(self.log_path),
            **self.metrics.summary(),
            **({"link": self.loop.hw.link_report()} if isinstance(self.loop.hw, LinkReporter)
               else {}),
        }


def assemble(cfg: AppConfig, *, sinks: list[CycleSink] | None = None,
             log_path: Path | None = None, should_stop: Callable[[], bool] | None = None,
             on_tick: Callable[[CycleRecord], None] | None = None,
             **loop_options: Any) -> Assembly:
    """Build the loop and its parts from ``cfg`` without running it (the daemon wires its
    housekeeping to the loop before the run). ``loop_options`` go to :class:`ControlLoop`.

    :raises ConfigError: a bad config (nothing started).
    """
    controller = make_controller(cfg)
    reference = make_reference(cfg)
    check_reference(cfg, reference)
    all_sinks = list(sinks or [])
    log_sink = make_sink(cfg, log_path)
    if log_sink is not None:
        all_sinks.append(log_sink)
    x_final = reference(1.0e9).x if cfg.metrics.step else None
    metrics = MetricsAccumulator(cfg.metrics, x_final)
    tee = TeeSink(metrics, all_sinks)
    try:
        hw = make_hardware(cfg, tee.frame_tap())
    except Exception:
        for s in all_sinks:  # a started log writer must still finish its file
            s.close()
        raise
    try:
        pacer = make_pacer(cfg, hw)
    except Exception:
        hw.close()
        for s in all_sinks:
            s.close()
        raise
    loop_options.setdefault("controller_kind", cfg.kind("controller"))
    loop_options.setdefault("controller_factory", controller_factory(cfg))
    loop = ControlLoop(hw, controller, reference, tee, pacer, cfg.limits, cfg.safety,
                       should_stop=should_stop, on_tick=on_tick, **loop_options)
    log_file = log_sink.path if isinstance(log_sink, FileSink) else None
    return Assembly(cfg, loop, metrics, tee, all_sinks, log_file)


def run(cfg: AppConfig, *, sinks: list[CycleSink] | None = None, log_path: Path | None = None,
        should_stop: Callable[[], bool] | None = None,
        on_tick: Callable[[CycleRecord], None] | None = None) -> RunOutcome:
    """Build everything from ``cfg`` and run the loop to its end. Returns the summary.

    :raises ConfigError: a bad config (nothing started).
    :raises HardwareError: bring-up failed (nothing driven).
    """
    parts = assemble(cfg, sinks=sinks, log_path=log_path, should_stop=should_stop,
                     on_tick=on_tick)
    result = parts.loop.run(cfg.loop.duration)
    return RunOutcome(result, parts.summary(result), parts.sinks)


def run_lockstep(cfg: AppConfig, *, sinks: list[CycleSink] | None = None) -> RunOutcome:
    """Run ``cfg`` in virtual time with an in-memory sink (tools, tests, tuning).

    The cyclic garbage collector's automatic passes are off during the run (``gc.disable``; on
    again after it, unless the caller had them off): the run keeps every record, and each pass
    walked the records kept so far again (16k of 480k instructions a cycle over CAN), while the
    loop itself makes no cyclic garbage (4822 unreachable objects after a 1 s and a 10 s run
    alike, all from bring-up and shutdown: collected after the run). ``gc.collect()`` still
    works during it."""
    lockstep = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, clock="lockstep"))
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return run(lockstep, sinks=[MemorySink(), *(sinks or [])])
    finally:
        if was_enabled:
            gc.enable()
