"""Replay a log: its measurements and references drive a controller through the real loop.

The logged run is re-run open-loop by the same :class:`~agc_rt.loop.ControlLoop` that ran it:

* :class:`ReplayPacer` returns the logged ticks (sequence, time, dt, lateness, missed), so the
  supervisor counts overruns exactly as it did;
* :class:`ReplayHardware` returns the logged measurement of each tick and takes the commands;
* :class:`ReplayReference` returns the logged reference of each tick;
* :class:`ReplayComparison` is the sink: it compares every cycle the loop produces with the
  logged one (raw command, applied command, enable, verdict, diag).

The controller is built from the config the log carries (metadata ``config``) by the same
``bringup.make_controller`` as ``agc-run``, with optional overrides (another controller kind,
``--set`` values). Because the loop code, the limits, the supervisor and the controller are the
same, the logged controller reproduces every logged command bit for bit (NaN matches NaN: JSON
keeps no NaN payload). The plant does not answer the new commands: a different controller is
compared on the same inputs, which is what "try a change on yesterday's data" means.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import struct
import time
from array import array
from pathlib import Path
from typing import Any, Iterator, Sequence

from agc_rt import bringup
from agc_rt.config import AppConfig, apply_set, resolve, yaml_load
from agc_rt.datalog.logfile import CYCLE_TOPIC
from agc_rt.datalog.reader import LogScan, codec_for
from agc_rt.datalog.schema import LogFormatError
from agc_rt.errors import ConfigError
from agc_rt.logtools import damage_note
from agc_rt.loop import ControlLoop
from agc_rt.metrics import MetricsAccumulator
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick

_D = struct.Struct("<d")


def same_float(a: float, b: float) -> bool:
    """Bit-identical, except that any NaN equals any NaN (the log keeps no NaN payload)."""
    return _D.pack(a) == _D.pack(b) or (a != a and b != b)


def _same_diag(new: Any, old: Any) -> bool:
    if new == old:  # the common case; == alone would let 0.0 match -0.0, so check the bits too
        try:
            n = len(old)
            return struct.pack(f"<{n}d", *new.values()) == struct.pack(f"<{n}d", *old.values())
        except (struct.error, TypeError):
            pass
    return bool(new.keys() == old.keys() and all(same_float(float(v), old[k])
                                                   for k, v in new.items()))


# ---- the logged run -------------------------------------------------------------------------------
@dataclasses.dataclass
class LoggedRun:
    """What the first part of a log says about its run."""

    paths: list[Path]
    meta: dict[str, str]  #: metadata ``run``
    config_yaml: str  #: metadata ``config``
    tree: dict[str, Any]  #: the config tree parsed from it


def open_run(paths: Sequence[Path | str]) -> tuple[LoggedRun, Iterator[CycleRecord], list[str]]:
    """The run's metadata and a lazy iterator over its logged cycles, part after part.

    The third value collects damage notes as the parts are read (filled while iterating).

    :raises LogFormatError: not an agc_rt log, or no config in it.
    """
    if not paths:
        raise LogFormatError("no log file given")
    paths = [Path(p) for p in paths]
    first = LogScan(paths[0])
    notes: list[str] = []
    it = _cycles(first, paths[1:], notes)
    try:
        return _open_run(first, it, paths, notes)
    except BaseException:
        it.close()  # type: ignore[attr-defined]
        first.close()
        raise


def _open_run(first: LogScan, it: Iterator[CycleRecord], paths: list[Path],
              notes: list[str]) -> tuple[LoggedRun, Iterator[CycleRecord], list[str]]:
    head = next(it, None)  # metadata precedes the first cycle message
    if "config" not in first.metadata or "yaml" not in first.metadata["config"]:
        raise LogFormatError(f"{paths[0]}: the log has no metadata 'config' (not written by "
                             f"agc_rt's McapSink?)")
    text = first.metadata["config"]["yaml"]
    try:
        tree = yaml_load(text)
    except Exception as err:  # noqa: BLE001 - yaml errors of all kinds
        raise LogFormatError(f"{paths[0]}: the logged config is not valid YAML: {err}") from None
    if not isinstance(tree, dict):
        raise LogFormatError(f"{paths[0]}: the logged config is not a mapping")
    run = LoggedRun(paths, dict(first.metadata.get("run", {})), text, tree)

    def all_cycles() -> Iterator[CycleRecord]:
        if head is not None:
            yield head
        yield from it  # closing this generator closes the file being read

    return run, all_cycles(), notes


def _cycles(first: LogScan, rest: Sequence[Path], notes: list[str]) -> Iterator[CycleRecord]:
    for scan in (first, *(LogScan(p) for p in rest)):
        with scan:
            yield from _scan_cycles(scan)
        note = damage_note(scan)
        if note:
            notes.append(f"{scan.path}: {note}")


def _scan_cycles(scan: LogScan) -> Iterator[CycleRecord]:
    codec = None
    cid = None
    for m in scan.messages():
        if cid is None:
            if scan.topic(m.channel_id) != CYCLE_TOPIC:
                continue
            codec, cid = codec_for(scan, m.channel_id), m.channel_id
        if m.channel_id == cid:
            assert codec is not None
            yield codec.decode(m.data)


def replay_config(tree: dict[str, Any], controller: str | None = None,
                  sets: Sequence[str] = ()) -> AppConfig:
    """The logged config, with another controller kind (its defaults) and ``--set`` overrides.

    :raises ConfigError: a bad override.
    """
    tree = copy.deepcopy(tree)
    if controller is not None:
        tree["controller"] = {"kind": controller}
    for s in sets:
        tree = apply_set(tree, s)
    tree.setdefault("loop", {})
    return resolve(tree)


# ---- the loop's collaborators ---------------------------------------------------------------------
class _Feed:
    """The logged cycle the loop is at, and a look-ahead to know when the log ends."""

    def __init__(self, cycles: Iterator[CycleRecord]) -> None:
        self.it = cycles
        self.cur: CycleRecord | None = None
        self.nxt: CycleRecord | None = next(self.it, None)

    def advance(self) -> CycleRecord:
        if self.nxt is None:
            raise LogFormatError("replay ran past the end of the log")
        self.cur, self.nxt = self.nxt, next(self.it, None)
        return self.cur

    @property
    def at_end(self) -> bool:
        return self.nxt is None


class ReplayPacer:
    """The logged ticks, one per ``next``."""

    virtual = True

    def __init__(self, feed: _Feed, dt: float) -> None:
        self.feed, self.dt = feed, dt

    def start(self) -> Tick:
        return self.feed.advance().tick

    def next(self) -> Tick:
        return self.feed.advance().tick


class ReplayHardware:
    """Serves the logged measurement of each tick; counts and keeps the last written command."""

    def __init__(self, feed: _Feed) -> None:
        self.feed = feed
        self.writes = 0
        self.last: Command | None = None

    def configure(self) -> None:
        pass

    def activate(self) -> None:
        pass

    def read(self, tick: Tick) -> Measurement:
        cur = self.feed.cur
        assert cur is not None and cur.tick.seq == tick.seq
        return cur.meas

    def write(self, cmd: Command, tick: Tick) -> None:
        self.writes += 1
        self.last = cmd

    def deactivate(self) -> None:
        pass

    def close(self) -> None:
        pass


class ReplayReference:
    """The logged reference of the tick the loop is at."""

    def __init__(self, feed: _Feed) -> None:
        self.feed = feed

    def __call__(self, t: float) -> Reference:
        assert self.feed.cur is not None
        return self.feed.cur.ref


@dataclasses.dataclass
class CommandComparison:
    """Replayed against logged, cycle by cycle."""

    cycles: int = 0
    raw_equal: int = 0  #: raw commands bit-identical
    applied_equal: int = 0  #: applied speed and enable identical
    verdict_equal: int = 0
    diag_equal: int = 0  #: every diag value bit-identical (same keys)
    max_abs_raw_diff: float = 0.0  #: [rad/s] over the cycles where both are finite
    max_abs_applied_diff: float = 0.0  #: [rad/s]
    sum_sq_applied_diff: float = 0.0
    first_mismatch_seq: int | None = None  #: the first cycle whose raw or applied differs

    @property
    def bit_exact(self) -> bool:
        return self.cycles > 0 and self.raw_equal == self.applied_equal == self.cycles

    @property
    def rms_applied_diff(self) -> float:
        return math.sqrt(self.sum_sq_applied_diff / self.cycles) if self.cycles else 0.0

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        del d["sum_sq_applied_diff"]
        d["rms_applied_diff"] = self.rms_applied_diff
        d["bit_exact"] = self.bit_exact
        return d


class ReplayComparison:
    """The replay loop's sink: compares each produced cycle with the logged one."""

    def __init__(self, feed: _Feed, keep_series: bool) -> None:
        self.feed = feed
        self.cmp = CommandComparison()
        self.events: list[tuple[float, str, str]] = []
        self.keep = keep_series
        self.series = {k: array("d") for k in ("t", "x", "ref_x", "logged_raw", "logged_applied",
                                               "raw", "applied")}

    def put(self, rec: CycleRecord) -> None:
        logged = self.feed.cur
        assert logged is not None
        c = self.cmp
        c.cycles += 1
        raw_ok = same_float(rec.raw.omega, logged.raw.omega)
        app_ok = (same_float(rec.applied.omega, logged.applied.omega)
                  and rec.applied.enable == logged.applied.enable)
        c.raw_equal += raw_ok
        c.applied_equal += app_ok
        c.verdict_equal += rec.verdict == logged.verdict
        c.diag_equal += _same_diag(rec.diag, logged.diag)
        if not (raw_ok and app_ok) and c.first_mismatch_seq is None:
            c.first_mismatch_seq = rec.tick.seq
        d_raw = abs(rec.raw.omega - logged.raw.omega)
        if d_raw > c.max_abs_raw_diff:  # NaN compares False and is left out
            c.max_abs_raw_diff = d_raw
        d_app = rec.applied.omega - logged.applied.omega
        if math.isfinite(d_app):
            c.max_abs_applied_diff = max(c.max_abs_applied_diff, abs(d_app))
            c.sum_sq_applied_diff += d_app * d_app
        if self.keep:
            s = self.series
            s["t"].append(rec.tick.t)
            s["x"].append(logged.meas.x)
            s["ref_x"].append(logged.ref.x)
            s["logged_raw"].append(logged.raw.omega)
            s["logged_applied"].append(logged.applied.omega)
            s["raw"].append(rec.raw.omega)
            s["applied"].append(rec.applied.omega)

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append((t, kind, message))

    def close(self) -> None:
        pass


# ---- the replay ---------------------------------------------------------------------------------
@dataclasses.dataclass
class ReplayResult:
    run: LoggedRun
    controller: str  #: kind of the replayed controller
    same_controller: bool  #: no override: the logged controller and config
    comparison: CommandComparison
    logged_cycles: int  #: cycles the log holds (up to where the replay stopped reading)
    stopped_by: str
    trip: str | None
    log_metrics: dict[str, Any]  #: metrics of the logged run (agc_rt.metrics)
    log_duration_s: float
    elapsed_s: float  #: wall time of the replay
    damage: list[str]
    series: dict[str, array]  # type: ignore[type-arg]

    @property
    def speed(self) -> float:
        """How many times faster than real time the replay ran."""
        return self.log_duration_s / self.elapsed_s if self.elapsed_s > 0 else math.inf

    def summary(self) -> dict[str, Any]:
        return {
            "log": [str(p) for p in self.run.paths],
            "logged_controller": self.run.tree.get("controller", {}).get("kind"),
            "replayed_controller": self.controller,
            "same_controller": self.same_controller,
            "cycles_logged": self.logged_cycles,
            "cycles_replayed": self.comparison.cycles,
            "stopped_by": self.stopped_by,
            "trip_reason": self.trip,
            "commands": self.comparison.as_dict(),
            "log_duration_s": self.log_duration_s,
            "replay_elapsed_s": self.elapsed_s,
            "replay_speed_x_realtime": self.speed,
            "log_metrics": self.log_metrics,
            "damage": self.damage,
        }

    def text(self) -> str:
        c = self.comparison
        head = (f"replayed {c.cycles} of {self.logged_cycles} logged cycles with "
                f"{self.controller}{' (the logged controller and config)' if self.same_controller else ''}"
                f" in {self.elapsed_s:.2f} s ({self.speed:.0f}x real time)")
        if self.same_controller:
            verdict = ("every raw and applied command reproduced bit for bit" if c.bit_exact else
                       f"MISMATCH: raw {c.raw_equal}/{c.cycles}, applied {c.applied_equal}/"
                       f"{c.cycles} identical; first difference at seq {c.first_mismatch_seq}")
        else:
            verdict = (f"applied command vs logged: max |diff| {c.max_abs_applied_diff:.4g} rad/s, "
                       f"rms {c.rms_applied_diff:.4g} rad/s; raw max |diff| "
                       f"{c.max_abs_raw_diff:.4g} rad/s; identical cycles {c.applied_equal}/{c.cycles}")
        lines = [head, "  " + verdict]
        if self.trip:
            lines.append(f"  the replay tripped: {self.trip}")
        lines += [f"  warning: {d}" for d in self.damage]
        return "\n".join(lines)


def replay(paths: Sequence[Path | str], *, controller: str | None = None,
           sets: Sequence[str] = (), keep_series: bool = True,
           log_metrics: bool = True) -> ReplayResult:
    """Re-run a controller over the log ``paths`` (the parts of one run, in order).

    :param controller: another controller kind (with its default config) instead of the logged one.
    :param sets: ``dotted.key=value`` overrides of the logged config.
    :param keep_series: keep t, x, x_d and the commands for :func:`plot`.
    :param log_metrics: summarise the logged run with :mod:`agc_rt.metrics` on the way.
    :raises LogFormatError: the file is not an agc_rt log.
    :raises ConfigError: the logged config or an override does not resolve.
    """
    run, cycles, notes = open_run(paths)
    try:
        return _replay(run, cycles, notes, controller, sets, keep_series, log_metrics)
    finally:
        cycles.close()  # type: ignore[attr-defined] - a generator: releases the open file


def _replay(run: LoggedRun, cycles: Iterator[CycleRecord], notes: list[str],
            controller: str | None, sets: Sequence[str], keep_series: bool,
            log_metrics: bool) -> ReplayResult:
    cfg = replay_config(run.tree, controller, sets)
    same = controller is None and not sets
    ctrl = bringup.make_controller(cfg)
    logged_metrics = _logged_metrics(run) if log_metrics else None
    counted = _Counting(cycles, logged_metrics)
    feed = _Feed(iter(counted))
    if feed.at_end:
        raise LogFormatError(f"{run.paths[0]}: the log holds no cycle")
    sink = ReplayComparison(feed, keep_series)
    loop = ControlLoop(ReplayHardware(feed), ctrl, ReplayReference(feed), sink,
                       ReplayPacer(feed, cfg.loop.dt), cfg.limits, cfg.safety,
                       should_stop=lambda: feed.at_end)
    t0 = time.perf_counter()
    result = loop.run(None)
    elapsed = time.perf_counter() - t0
    last = feed.cur
    duration = (last.tick.t + last.tick.dt) if last is not None else 0.0
    stopped = "end of log" if feed.at_end and result.trip is None else result.stopped_by
    return ReplayResult(run, cfg.kind("controller"), same, sink.cmp, counted.n, stopped,
                        result.trip, logged_metrics.summary() if logged_metrics else {},
                        duration, elapsed, notes, sink.series)


def _logged_metrics(run: LoggedRun) -> MetricsAccumulator:
    logged_cfg = resolve(run.tree)
    x_final = None
    if logged_cfg.metrics.step:
        try:
            x_final = bringup.make_reference(logged_cfg)(1.0e9).x
        except (ConfigError, Exception):  # noqa: BLE001 - metrics without overshoot then
            x_final = None
    return MetricsAccumulator(logged_cfg.metrics, x_final)


class _Counting:
    """Passes the logged cycles through, counting them into the logged run's metrics."""

    def __init__(self, cycles: Iterator[CycleRecord], metrics: MetricsAccumulator | None) -> None:
        self.cycles, self.metrics, self.n = cycles, metrics, 0

    def __iter__(self) -> Iterator[CycleRecord]:
        add = self.metrics.add if self.metrics is not None else None
        for rec in self.cycles:
            self.n += 1
            if add is not None:
                add(rec)
            yield rec


# ---- the plot -----------------------------------------------------------------------------------
def plot(result: ReplayResult, out: Path | str) -> Path:
    """Position and reference, tracking error, and command (logged vs replayed), as in the
    paper's figures. :raises ConfigError: matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ConfigError("--plot needs matplotlib (pip install 'agc_rt[plot]')") from err
    import numpy as np

    s = {k: np.frombuffer(v, dtype=float) if len(v) else np.zeros(0) for k, v in result.series.items()}
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8.0, 7.5))
    ax = axes[0]
    ax.plot(s["t"], s["ref_x"] * 1e3, "k--", lw=1.0, label="reference $x_d$")
    ax.plot(s["t"], s["x"] * 1e3, "C0", lw=1.0, label="position $x$ (logged)")
    ax.set_ylabel("position [mm]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    ax.plot(s["t"], (s["x"] - s["ref_x"]) * 1e6, "C3", lw=0.8)
    ax.set_ylabel("error $x - x_d$ [µm]")
    ax = axes[2]
    ax.plot(s["t"], s["logged_applied"], "C0", lw=1.0, label=f"logged ({result.run.tree.get('controller', {}).get('kind')})")
    ax.plot(s["t"], s["applied"], "C1", lw=0.8, ls="--" if result.same_controller else "-",
            label=f"replayed ({result.controller})")
    ax.set_ylabel("speed command [rad/s]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="best", fontsize=8)
    name = result.run.meta.get("scenario", "")
    fig.suptitle(f"{result.run.paths[0].name}  {name}".strip(), fontsize=10)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


__all__ = ["replay", "plot", "open_run", "replay_config", "ReplayResult", "ReplayHardware",
           "ReplayPacer", "ReplayReference", "ReplayComparison", "CommandComparison", "same_float"]
