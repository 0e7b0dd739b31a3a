"""Replay a log: its measurements and references drive a controller through the real loop.

The logged run is re-run open-loop by the same :class:`~agc_rt.cycle.loop.ControlLoop` that ran it:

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

import contextlib
import copy
import dataclasses
import gc
import math
import re
import struct
import sys
import time
from array import array
from operator import itemgetter
from pathlib import Path
from typing import Any, Generator, Iterator, Mapping, Sequence

import numpy as np

from agc_rt import bringup
from agc_rt.config import AppConfig, apply_set, resolve, yaml_load
from agc_rt.config.files import with_controller
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.metrics import MetricsAccumulator
from agc_rt.datalog.logfile import CYCLE_TOPIC
from agc_rt.cycle.lifecycle import Refused, Transition
from agc_rt.cycle.setpoint import Move, SetpointReference
from agc_rt.daemon.params import EVENT as PARAM_EVENT, RuntimeParams
from agc_rt.datalog.logfile import EVENT_TOPIC
from agc_rt.datalog.logtools import damage_note
from agc_rt.datalog.memory_sink import Event
from agc_rt.datalog.reader import LogScan, codec_for, decode_event
from agc_rt.datalog.schema import CycleCodec, LogFormatError, to_float
from agc_rt.errors import ConfigError
from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick

_D = struct.Struct("<d")
Cycle = dict  # one decoded /agc/cycle message, floats restored (CycleCodec.cycle)


def same_float(a: float, b: float) -> bool:
    """Bit-identical, except that any NaN equals any NaN (the log keeps no NaN payload)."""
    return _D.pack(a) == _D.pack(b) or (a != a and b != b)


# ---- the logged run -------------------------------------------------------------------------------
@dataclasses.dataclass
class LoggedRun:
    """What the first part of a log says about its run."""

    paths: list[Path]
    meta: dict[str, str]  #: metadata ``run``
    config_yaml: str  #: metadata ``config``
    tree: dict[str, Any]  #: the config tree parsed from it
    codec: CycleCodec  #: the cycle layout of the log

    @property
    def first_part_index(self) -> int:
        """Which part of its run the first file is (0: the run's start; metadata ``part``)."""
        try:
            return int(self.meta.get("part", 0))
        except ValueError:
            return 0


def open_run(paths: Sequence[Path | str]) -> tuple[LoggedRun, Iterator[Cycle], list[str]]:
    """The run's metadata and a lazy iterator over its logged cycles (decoded JSON objects with
    the floats restored, see :meth:`CycleCodec.cycle`), part after part. The third value
    collects damage notes as the parts are read. Close the iterator (a generator) if it is not
    read to its end.

    :raises LogFormatError: not an agc_rt log, or no config in it.
    """
    run, payloads, notes = open_payloads(paths)
    cycle = run.codec.cycle

    def all_cycles() -> Iterator[Cycle]:
        with contextlib.closing(payloads):  # type: ignore[type-var]
            for data in payloads:
                yield cycle(data)

    return run, all_cycles(), notes


def open_payloads(paths: Sequence[Path | str]) -> tuple[LoggedRun, Generator[bytes, None, None],
                                                      list[str]]:
    """As :func:`open_run`, with the cycle messages' bytes as they are in the log (the replay
    decodes them itself: :meth:`CycleCodec.loads`, then :attr:`CycleCodec.inputs_of`)."""
    if not paths:
        raise LogFormatError("no log file given")
    notes: list[str] = []
    parts = in_part_order([Path(p) for p in paths], notes)
    first = LogScan(parts[0])
    codecs: list[CycleCodec] = []
    it = _cycle_payloads(first, parts[1:], notes, codecs)
    try:
        head = next(it, None)  # metadata precedes the first cycle message
        run = _logged_run(first, parts, codecs)
        if run.first_part_index:  # from the first file's own metadata: no second open
            notes.insert(0, _LATER_PART.format(run.first_part_index))
    except BaseException:
        it.close()
        first.close()
        raise

    def all_payloads() -> Generator[bytes, None, None]:
        if head is not None:
            yield head
        yield from it  # closing this generator closes the file being read

    return run, all_payloads(), notes


def in_part_order(parts: list[Path], notes: list[str]) -> list[Path]:
    """The parts of one rotated run in the order they were written (each part's metadata
    ``run.part``), in whatever order they were given: a shell glob puts ``run.1.mcap`` before
    ``run.mcap``. Files that are not parts of one run stay as given (the cycle layout check then
    says so); a part missing in between is noted."""
    if len(parts) < 2:
        return parts
    seen: dict[Path, Path] = {}
    for p in parts:  # a file twice would replay its cycles twice over one controller
        if p.resolve() in seen:
            raise LogFormatError(f"{p}: given twice (also as {seen[p.resolve()]})")
        seen[p.resolve()] = p
    keys = [_run_part(p) for p in parts]
    if any(k is None for k in keys) or len({k[0] for k in keys if k}) != 1:
        return parts
    index = [k[1] for k in keys if k]
    twice = sorted({i for i in index if index.count(i) > 1})
    if twice:  # e.g. a recovered copy beside its original
        raise LogFormatError(f"part {twice[0]} of the run given twice: "
                             + ", ".join(str(p) for p, i in zip(parts, index) if i == twice[0]))
    order = sorted(range(len(parts)), key=index.__getitem__)
    if order != list(range(len(parts))):
        notes.append("parts given out of order; replayed in the order written: "
                     + ", ".join(parts[i].name for i in order))
    have = sorted(index)
    missing = sorted(set(range(have[0], have[-1] + 1)) - set(have))
    if missing:
        notes.append(f"part(s) {', '.join(map(str, missing))} of the run not given: the "
                     "replay jumps over their cycles")
    return [parts[i] for i in order]


_LATER_PART = ("the log starts at part {} of its run: the controller starts from its reset "
               "there, not from the logged run's state, so its commands cannot reproduce; give "
               "the parts from the first")


def _run_part(path: Path) -> tuple[str, int] | None:
    """(the first part's name, this part's index) from the metadata ``run``; None without."""
    with LogScan(path) as scan:
        next(scan.payloads(CYCLE_TOPIC), None)  # the metadata precede the first chunk
        run = scan.metadata.get("run", {})
    try:
        return str(run["first_part"]), int(run["part"])
    except (KeyError, ValueError):
        return None


def iter_records(paths: Sequence[Path | str]) -> Iterator[CycleRecord]:
    """The logged cycles as records (slower than the flat values; for tools and tests)."""
    run, cycles, _ = open_run(paths)
    with contextlib.closing(cycles):  # type: ignore[type-var]
        for d in cycles:
            yield run.codec.unflatten(d)


def _logged_run(first: LogScan, paths: list[Path], codecs: list[CycleCodec]) -> LoggedRun:
    if "config" not in first.metadata or "yaml" not in first.metadata["config"]:
        raise LogFormatError(f"{paths[0]}: the log has no metadata 'config' (not written by "
                             f"agc_rt's McapSink?)")
    if not codecs:
        raise LogFormatError(f"{paths[0]}: the log holds no cycle")
    text = first.metadata["config"]["yaml"]
    try:
        tree = yaml_load(text)
    except Exception as err:  # noqa: BLE001 - yaml errors of all kinds
        raise LogFormatError(f"{paths[0]}: the logged config is not valid YAML: {err}") from None
    if not isinstance(tree, dict):
        raise LogFormatError(f"{paths[0]}: the logged config is not a mapping")
    return LoggedRun(paths, dict(first.metadata.get("run", {})), text, tree, codecs[0])


def _cycle_payloads(first: LogScan, rest: Sequence[Path], notes: list[str],
                    codecs: list[CycleCodec]) -> Generator[bytes, None, None]:
    # the replay's hot path: only the cycle channel's records become bytes, nothing else is
    # built (a log over CAN holds about six /can/frames messages per cycle)
    for scan in (first, *(LogScan(p) for p in rest)):
        with scan:
            payloads = scan.payloads(CYCLE_TOPIC)
            head = next(payloads, None)
            if head is not None:
                cid = scan.channel_id(CYCLE_TOPIC)
                codec = codec_for(scan, cid) if cid is not None else None
                if codec is None:
                    raise LogFormatError(f"{scan.path}: /agc/cycle has no channel")
                if codecs and codec.keys != codecs[0].keys:
                    raise LogFormatError(f"{scan.path}: another cycle layout than "
                                         f"{first.path}: not a part of the same run")
                codecs.append(codec)
                yield head
                yield from payloads
        note = damage_note(scan)
        if note:
            notes.append(f"{scan.path}: {note}")


def replay_config(tree: dict[str, Any], controller: str | None = None,
                  sets: Sequence[str] = ()) -> AppConfig:
    """The logged config, with another controller kind (with its tuned overlay) and ``--set``
    overrides.

    :raises ConfigError: a bad override.
    """
    tree = copy.deepcopy(tree)
    if controller is not None:
        # the kind with its tuned overlay, as agc-run --controller; each kind's own sub-mapping
        # stays, the flat keys that tuned the logged kind do not
        tree = with_controller(tree, controller)
    for s in sets:
        tree = apply_set(tree, s)
    tree.setdefault("loop", {})
    return resolve(tree)


# ---- the loop's collaborators ---------------------------------------------------------------------
class _Feed:
    """The logged cycle the loop is at (its JSON object and the loop's inputs), and a look-ahead
    (the next message's bytes)."""

    def __init__(self, payloads: Iterator[bytes], codec: CycleCodec) -> None:
        self.it, self.loads, self.inputs_of, self.codec = (payloads, codec.loads,
                                                           codec.inputs_of, codec)
        self.cur: Cycle | None = None  #: as decoded: NaN is None, inf is "Infinity"
        self.tick: Tick | None = None
        self.meas: Measurement | None = None
        self.ref: Reference | None = None
        self.nxt: bytes | None = next(self.it, None)
        self.next_seq = -1  #: the seq the next cycle should have (less its missed periods)
        #: (first seq missing, how many) for each run of cycles the log does not hold
        self.gaps: list[tuple[int, int]] = []

    def advance(self) -> Tick:
        data = self.nxt
        if data is None:
            raise LogFormatError("replay ran past the end of the log")
        self.nxt = next(self.it, None)
        self.cur = cur = self.loads(data)
        try:
            tick, self.meas, self.ref = self.inputs_of(cur)
        except (KeyError, TypeError, ValueError) as err:
            raise bad_cycle(self.codec, cur, err) from None
        self.tick = tick
        if tick.seq != self.next_seq + tick.missed and self.next_seq >= 0:
            self.gaps.append((self.next_seq, tick.seq - tick.missed - self.next_seq))
        self.next_seq = tick.seq + 1
        return tick

    @property
    def at_end(self) -> bool:
        return self.nxt is None


def bad_cycle(codec: CycleCodec, d: Cycle | None, err: Exception) -> LogFormatError:
    problems = codec.check(d) if isinstance(d, dict) else []
    seq = d.get("tick_seq") if isinstance(d, dict) else None
    return LogFormatError(f"bad cycle message (seq {seq}): {'; '.join(problems[:3]) or err}")


class ReplayPacer:
    """The logged ticks, one per ``next``."""

    overruns = missed = 0  #: the logged ticks carry their own ``missed``; none happen here

    def __init__(self, feed: _Feed, dt: float) -> None:
        self.feed, self.dt = feed, dt
        self.start = self.next = feed.advance  # type: ignore[method-assign]

    def start(self) -> Tick:  # replaced in __init__
        return self.feed.advance()

    def next(self) -> Tick:  # replaced in __init__
        return self.feed.advance()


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
        meas = self.feed.meas
        assert meas is not None and self.feed.tick is tick
        return meas

    def write(self, cmd: Command, tick: Tick) -> None:
        self.writes += 1
        self.last = cmd

    def request_fault_reset(self) -> None:
        """A logged ``reset`` of a drive in FAULT asked the drive for its fault reset; the
        logged measurements show what the drive did next (:class:`FaultResettable`)."""

    def deactivate(self) -> None:
        pass

    def close(self) -> None:
        pass


class ReplayReference:
    """The logged reference of the tick the loop is at."""

    def __init__(self, feed: _Feed) -> None:
        self.feed = feed

    def __call__(self, t: float) -> Reference:
        assert self.feed.ref is not None
        return self.feed.ref


class LoggedSetpoint(SetpointReference):
    """The loop's set-point in a replay: always the logged reference. An operator ``start``
    (hold the measured position), ``hold`` or move made again changes nothing the loop reads:
    the log holds the set-point they produced; only the move's timing is kept (``moving``)."""

    def __init__(self, base: ReplayReference) -> None:
        super().__init__(base)
        self.feed = base.feed

    def __call__(self, t: float) -> Reference:
        return self.feed.ref  # type: ignore[return-value]  # (the segment is never set)

    def start(self, move: Move) -> None:
        self.move = move

    def hold(self, x: float) -> None:
        self.move = None


@dataclasses.dataclass
class CommandComparison:
    """Replayed against logged, cycle by cycle."""

    cycles: int = 0
    raw_equal: int = 0  #: raw commands bit-identical
    applied_equal: int = 0  #: applied speed and enable identical
    verdict_equal: int = 0
    diag_equal: int = 0  #: every diag value bit-identical (0 when the keys differ)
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


def _compute_time(v: Cycle) -> float:
    """[s] a logged cycle's read + update + write time."""
    t_read, t_update, t_write = v["t_read"], v["t_update"], v["t_write"]
    if t_read.__class__ is float and t_update.__class__ is float and t_write.__class__ is float:
        return t_read + t_update + t_write  # type: ignore[no-any-return]
    return to_float(t_read) + to_float(t_update) + to_float(t_write)


def _same_bits(a: Any, b: Any) -> Any:
    """Element-wise: identical bits, or both NaN."""
    return (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))


class ReplayComparison:
    """The replay loop's sink: compares every replayed cycle with the logged one.

    The common cycle, bit for bit the logged one, costs one comparison of two packed byte
    strings (raw and applied command, enable, verdict and every diag value); only a cycle that
    differs there (or holds a NaN, which the log keeps as null) is collected with its logged
    values restored and compared every ``BLOCK`` cycles with numpy (bounded memory)."""

    BLOCK = 8192

    def __init__(self, feed: _Feed, codec: CycleCodec, keep_series: bool,
                 metrics: MetricsAccumulator | None) -> None:
        self.feed, self.codec, self.metrics = feed, codec, metrics
        self.cmp = CommandComparison()
        self.events: list[tuple[float, str, str]] = []
        self.keep = keep_series
        self._diag_keys = [f"diag_{k}" for k in codec.diag_fields]
        self._diag_same_keys: bool | None = None
        # interned, as the controllers' own keys are (names in their source): the per-cycle
        # check that the replayed diag has the logged keys then matches by identity
        self._diag_keyset = {sys.intern(k) for k in codec.diag_fields}
        self.cols: dict[str, array] = {k: array("d") for k in  # type: ignore[type-arg]
                                       ("raw", "applied", "old_raw", "old_applied")}
        self.ints: dict[str, array] = {k: array("q") for k in  # type: ignore[type-arg]
                                       ("enable", "old_enable", "verdict", "old_verdict", "seq")}
        self.diag_new, self.diag_old = array("d"), array("d")
        self.series = {k: array("d") for k in ("t", "x", "ref_x", "logged_raw", "logged_applied",
                                               "raw", "applied")}
        self._same = 0  #: cycles found bit for bit equal, not yet folded into ``cmp``
        self._packed_diag = 0  #: diag values in the packed comparison (0: diag not compared)
        heads = ("raw_omega", "applied_omega", "applied_enable", "verdict")
        self._logged_heads = itemgetter(*heads)
        self._logged_all = itemgetter(*heads, *self._diag_keys)
        self._pack_heads = struct.Struct("<ddqq").pack
        self._pack_all = struct.Struct("<ddqq" + "d" * len(self._diag_keys)).pack

    def put(self, rec: CycleRecord) -> None:
        try:
            self._put(rec)
        except (KeyError, TypeError, ValueError) as err:
            raise bad_cycle(self.codec, self.feed.cur, err) from None

    def _put(self, rec: CycleRecord) -> None:
        v = self.feed.cur
        assert v is not None
        if self._diag_same_keys is None:
            self._diag_same_keys = tuple(rec.diag) == self.codec.diag_fields
            self._packed_diag = len(self._diag_keys) if self._diag_same_keys else 0
        raw, app = rec.raw, rec.applied
        same = False
        try:
            if self._packed_diag and rec.diag.keys() == self._diag_keyset:
                same = self._pack_all(*self._logged_all(v)) == self._pack_all(
                    raw.omega, app.omega, app.enable, rec.verdict, *rec.diag.values())
            elif not self._packed_diag:
                same = self._pack_heads(*self._logged_heads(v)) == self._pack_heads(
                    raw.omega, app.omega, app.enable, rec.verdict)
        except struct.error:  # a logged null (NaN) or "Infinity": compared value by value
            same = False
        if same:
            self._same += 1
            if self.metrics is not None:  # the logged cycle is the replayed one, but its timing
                f = self.feed
                self.metrics.add_parts(f.tick, f.meas, f.ref.x,  # type: ignore[arg-type,union-attr]
                                       v["verdict"], v["reason"], _compute_time(v))
            if self.keep:
                self._keep(rec, raw.omega, app.omega)
            return
        self._collect(rec, v)

    def _collect(self, rec: CycleRecord, v: Cycle) -> None:
        """A cycle that is not bit for bit the logged one: kept for :meth:`compare_block`."""
        c, n = self.cols, self.ints
        old_raw, old_applied = to_float(v["raw_omega"]), to_float(v["applied_omega"])
        c["raw"].append(rec.raw.omega)
        c["applied"].append(rec.applied.omega)
        c["old_raw"].append(old_raw)
        c["old_applied"].append(old_applied)
        n["enable"].append(rec.applied.enable)
        n["old_enable"].append(v["applied_enable"])
        n["verdict"].append(rec.verdict)
        n["old_verdict"].append(v["verdict"])
        n["seq"].append(rec.tick.seq)
        if self._diag_keys and self._diag_same_keys:
            if rec.diag.keys() == self._diag_keyset:
                self.diag_new.extend(rec.diag.values())
            else:  # after a controller switch: the log's layout, NaN where a key is missing
                self.diag_new.extend([rec.diag.get(k, math.nan)  # type: ignore[misc]
                                      for k in self.codec.diag_fields])
            self.diag_old.extend([to_float(v[k]) for k in self._diag_keys])
        if self.metrics is not None:  # the logged cycle, around the inputs the feed has built
            f = self.feed
            self.metrics.add(self.codec.unflatten_around(v, f.tick, f.meas, f.ref))
        if self.keep:
            self._keep(rec, old_raw, old_applied)
        if len(n["seq"]) >= self.BLOCK:
            self.compare_block()

    def _keep(self, rec: CycleRecord, logged_raw: float, logged_applied: float) -> None:
        s = self.series
        s["t"].append(rec.tick.t)
        s["x"].append(rec.meas.x)
        s["ref_x"].append(rec.ref.x)
        s["logged_raw"].append(logged_raw)
        s["logged_applied"].append(logged_applied)
        s["raw"].append(rec.raw.omega)
        s["applied"].append(rec.applied.omega)

    def compare_block(self) -> None:
        """Fold the collected cycles into the comparison and start a new block."""
        c = self.cmp
        if self._same:  # every compared value identical
            c.cycles += self._same
            c.raw_equal += self._same
            c.applied_equal += self._same
            c.verdict_equal += self._same
            if self._packed_diag:
                c.diag_equal += self._same
            self._same = 0
        seq = np.array(self.ints["seq"], dtype=np.int64)
        if not len(seq):
            return
        col = {k: np.array(a, dtype=np.float64) for k, a in self.cols.items()}
        ints = {k: np.array(a, dtype=np.int64) for k, a in self.ints.items()}
        raw_ok = _same_bits(col["raw"], col["old_raw"])
        app_ok = _same_bits(col["applied"], col["old_applied"]) & (ints["enable"] == ints["old_enable"])
        c.cycles += len(seq)
        c.raw_equal += int(raw_ok.sum())
        c.applied_equal += int(app_ok.sum())
        c.verdict_equal += int((ints["verdict"] == ints["old_verdict"]).sum())
        if self._diag_same_keys and len(self.diag_new):
            k = len(self.codec.diag_fields)
            same = _same_bits(np.array(self.diag_new).reshape(-1, k),
                              np.array(self.diag_old).reshape(-1, k))
            c.diag_equal += int(same.all(axis=1).sum())
        bad = ~(raw_ok & app_ok)
        if c.first_mismatch_seq is None and bad.any():
            c.first_mismatch_seq = int(seq[np.argmax(bad)])
        with np.errstate(invalid="ignore"):
            d_raw = np.abs(col["raw"] - col["old_raw"])
            d_app = col["applied"] - col["old_applied"]
        d_raw, d_app = d_raw[np.isfinite(d_raw)], d_app[np.isfinite(d_app)]
        if len(d_raw):
            c.max_abs_raw_diff = max(c.max_abs_raw_diff, float(d_raw.max()))
        if len(d_app):
            c.max_abs_applied_diff = max(c.max_abs_applied_diff, float(np.abs(d_app).max()))
            c.sum_sq_applied_diff += float((d_app * d_app).sum())
        for a in (*self.cols.values(), *self.ints.values(), self.diag_new, self.diag_old):
            del a[:]

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append((t, kind, message))

    def close(self) -> None:
        self.compare_block()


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
    log_metrics: dict[str, Any]  #: metrics of the logged run (agc_rt.cycle.metrics)
    log_duration_s: float
    elapsed_s: float  #: wall time of the replay
    damage: list[str]
    series: dict[str, array]  # type: ignore[type-arg]
    #: the lifecycle transitions and trips, ``(t, message)``, of the log and of the replay
    #: (None: the log is older than the loop's transition events; not compared)
    lifecycle_logged: list[tuple[float, str]] | None = None
    lifecycle_replayed: list[tuple[float, str]] = dataclasses.field(default_factory=list)

    @property
    def lifecycle_equal(self) -> bool:
        """The replay went through the logged transitions and trips at the same cycles."""
        return self.lifecycle_logged is None or self.lifecycle_logged == self.lifecycle_replayed

    def lifecycle_difference(self) -> str:
        """The first transition or trip where the replay parts from the log ('' if none)."""
        a, b = self.lifecycle_logged, self.lifecycle_replayed
        if a is None:
            return ""
        for x, y in zip(a, b):
            if x != y:
                return f"logged {x[1]!r} at t={x[0]:.6f} s, replayed {y[1]!r} at t={y[0]:.6f} s"
        if len(a) != len(b):
            longer, who = (a, "logged") if len(a) > len(b) else (b, "replayed")
            t, msg = longer[min(len(a), len(b))]
            return f"only {who}: {msg!r} at t={t:.6f} s"
        return ""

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
            "lifecycle_equal": self.lifecycle_equal,
            "lifecycle_difference": self.lifecycle_difference(),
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
        if self.same_controller and self.lifecycle_logged is None and self.run.first_part_index:
            lines.append("  the run's start is in an earlier part: lifecycle not compared")
        elif self.same_controller and self.lifecycle_logged is None:
            lines.append("  the log is older than its lifecycle events: lifecycle not compared")
        elif self.same_controller:
            lines.append("  the logged lifecycle (transitions and trips) followed at the same cycles"
                         if self.lifecycle_equal else
                         f"  LIFECYCLE MISMATCH: {self.lifecycle_difference()}")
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
    :param log_metrics: summarise the logged run with :mod:`agc_rt.cycle.metrics` on the way.
    :raises LogFormatError: the file is not an agc_rt log.
    :raises ConfigError: the logged config or an override does not resolve.
    """
    run, cycles, notes = open_payloads(paths)
    try:
        return _replay(run, cycles, notes, controller, sets, keep_series, log_metrics)
    finally:
        cycles.close()  # type: ignore[attr-defined] - a generator: releases the open file


def _replay(run: LoggedRun, cycles: Iterator[bytes], notes: list[str],
            controller: str | None, sets: Sequence[str], keep_series: bool,
            log_metrics: bool) -> ReplayResult:
    cfg = replay_config(run.tree, controller, sets)
    same = controller is None and not sets
    ctrl = bringup.make_controller(cfg)
    metrics = _logged_metrics(run) if log_metrics else None
    feed = _Feed(cycles, run.codec)
    sink = ReplayComparison(feed, run.codec, keep_series, metrics)
    # the logged controller follows the logged lifecycle to the end of the log, through trips
    # and resets; another one ends at its first trip (its commands drive nothing)
    reference = ReplayReference(feed)
    loop = ControlLoop(ReplayHardware(feed), ctrl, reference, sink,
                       ReplayPacer(feed, cfg.loop.dt), cfg.limits, cfg.safety,
                       should_stop=lambda: feed.at_end, controller_kind=cfg.kind("controller"),
                       controller_factory=bringup.controller_factory(cfg),
                       stay_tripped=same, autostart=cfg.control.autostart)
    loop.setpoint = LoggedSetpoint(reference)
    events = logged_events(run.paths)
    changes = runtime_changes(run.paths)
    actions = lifecycle_actions(events, cfg.control.autostart)
    if changes and not same:
        notes.append(f"{sum(map(len, changes.values()))} run-time change(s) in the log not "
                     f"applied: they were made to the logged controller and config")
    if changes or actions:
        params = RuntimeParams(loop, cfg) if same else None
        if params is not None:
            # a logged change was accepted when it was made: the step limit (newer than some
            # logs, and a guard for an operator's request) does not refuse it again
            params.step_max = None
        loop.on_tick = _apply_changes(loop, params, changes, actions, notes)
    t0 = time.perf_counter()
    with _young_garbage_only():
        result = loop.run(None)  # closes the sink: the last block is compared
    elapsed = time.perf_counter() - t0
    last = feed.tick
    duration = (last.t + last.dt) if last is not None else 0.0
    stopped = "end of log" if feed.at_end and (same or result.trip is None) \
        else result.stopped_by
    logged = sink.cmp.cycles + (0 if feed.at_end else _count(cycles) + 1)
    t_end = last.t + 0.5 * last.dt if last is not None else -math.inf
    lifecycles = _lifecycles(events, sink.events, t_end)
    # only where the log's cycles ran out: a replay that ended at its own trip (another
    # controller, an override) has the rest of the log unread, not lost
    beyond = len(lifecycle_record([(e.t, e.kind, e.message) for e in events if e.t > t_end])) \
        if feed.at_end else 0
    if feed.gaps:
        first, n = feed.gaps[0]
        notes.append(f"{sum(n for _, n in feed.gaps)} cycle(s) are not in the log, in "
                     f"{len(feed.gaps)} gap(s), the first {n} from seq {first} (a killed log "
                     f"writer's unflushed records, or records dropped when the log queue was "
                     f"full): a replay cannot follow a controller across a gap, so the commands "
                     f"after it differ")
    if beyond:  # the events are written ahead of the cycles: a cut file can keep them
        notes.append(f"{beyond} logged transition(s) after the last readable cycle "
                     f"(t={last.t:.6f} s) not compared: their cycles are not in the files given "
                     f"(lost to a cut, or in a later part)")
    elif feed.at_end and lifecycles[0] is not None and not run_ended(lifecycles[0]):
        notes.append("the log ends before its run did (no finish logged: the daemon was "
                     "killed, or the file cut); compared up to its last cycle")
    if same and not sink.cmp.bit_exact:
        notes += _other_build(run.meta)
    return ReplayResult(run, cfg.kind("controller"), same, sink.cmp, logged, stopped,
                        result.trip, metrics.summary() if metrics else {}, duration, elapsed,
                        notes, sink.series, *lifecycles)


def _other_build(meta: Mapping[str, str]) -> list[str]:
    """Why a log may not reproduce here: it was written by another agc_rt version (a law's
    rounding may have changed between them; the logs of one version replay bit for bit)."""
    from agc_rt import __version__

    logged = meta.get("agc_rt_version")
    if not logged or logged == __version__:
        return []
    return [f"the log was written by agc_rt {logged}; this is agc_rt {__version__}: a controller "
            f"whose arithmetic changed between versions replays differently (replay it with the "
            f"version that wrote it to reproduce it bit for bit)"]


RUNTIME_EVENTS = (PARAM_EVENT, "controller")  #: the events a replay re-applies by seq


def logged_events(paths: Sequence[Path]) -> list[Event]:
    """Every readable event of a log, part after part: a finished part is read only where its
    summary's chunk index puts events, an unfinished one by a pass that skips everything else."""
    out: list[Event] = []
    for path in paths:
        with LogScan(path) as scan:
            for m in scan.indexed_messages((EVENT_TOPIC,)):
                try:
                    out.append(decode_event(m.data))
                except LogFormatError:
                    continue  # a damaged event: doctor reports it
    return out


def runtime_changes(paths: Sequence[Path]) -> dict[int, list[Event]]:
    """The parameter changes and controller switches of a log, by the ``seq`` of the cycle
    after which the loop made them."""
    return changes_of(logged_events(paths))


def changes_of(events: Sequence[Event]) -> dict[int, list[Event]]:
    """:func:`runtime_changes` of events already read."""
    out: dict[int, list[Event]] = {}
    for ev in events:
        seq = ev.fields.get("seq")
        if ev.kind in RUNTIME_EVENTS and isinstance(seq, int):
            out.setdefault(seq, []).append(ev)
    return out


#: a lifecycle event: "<old state> -> <new state> (<transition>)"
_TRANSITION = re.compile(r"^(\w+) -> (\w+) \((\w+)\)$")
#: the loop's events for a stop request from a signal (or the latch): the first, the second
_STOP_REQUEST = re.compile(r"^stop requested \((.+)\)$")
_SECOND_STOP = re.compile(r"^second stop request \((.+)\): quick stop$")
#: the transitions an operator (or the daemon's bring-up) makes between cycles; the others
#: (trip, stopped, finish) the loop makes itself and the replay must make again on its own
_OPERATOR_TRANSITIONS = {Transition.START.value, Transition.STOP.value, Transition.RESET.value}

Action = tuple[str, str]  #: ("start" | "stop" | "reset" | "signal" | "signal2", why)


def lifecycle_actions(events: Sequence[Event], autostart: bool) -> dict[float, list[Action]]:
    """What moved the logged run through its lifecycle between cycles, by the loop time ``t``
    of the cycle after which it happened (ticks are ``seq * dt``: one cycle per ``t``; events
    carry ``t`` in every log, old ones too): operator start/stop/reset, and stop requests of
    signals (Ctrl-C, SIGTERM), which the loop then handles itself (ramp, disable, exit).

    The first start of an ``autostart`` run is the bring-up's, made again by the replay loop;
    a stop transition that follows a signal's stop request is the loop's reaction to it."""
    out: dict[float, list[Action]] = {}
    signalled: set[float] = set()
    skip_start = autostart
    for ev in events:
        if ev.kind != "lifecycle":
            continue
        t = ev.t
        m = _TRANSITION.match(ev.message)
        if m is not None and m.group(3) in _OPERATOR_TRANSITIONS:
            name = m.group(3)
            if name == Transition.START.value and skip_start:
                skip_start = False
            elif not (name == Transition.STOP.value and t in signalled):
                out.setdefault(t, []).append((name, ""))
            continue
        for pattern, action in ((_STOP_REQUEST, "signal"), (_SECOND_STOP, "signal2")):
            m = pattern.match(ev.message)
            if m is not None:
                signalled.add(t)
                out.setdefault(t, []).append((action, m.group(1)))
    return out


def lifecycle_record(events: Sequence[tuple[float, str, str]]) -> list[tuple[float, str]]:
    """The lifecycle transitions and trips of a run, ``(t, message)``: what a replay of the
    logged controller must go through again, at the same cycles."""
    return [(t, message) for t, kind, message in events
            if kind == "trip" or (kind == "lifecycle" and _TRANSITION.match(message))]


def _lifecycles(logged: Sequence[Event], replayed: Sequence[tuple[float, str, str]],
                t_end: float = math.inf
                ) -> tuple[list[tuple[float, str]] | None, list[tuple[float, str]]]:
    """The logged and the replayed :func:`lifecycle_record`, the logged one up to ``t_end``
    (the last readable cycle); logs written before the loop logged its ``configure``
    transition are compared without it, logs written before it logged transitions at all
    (``lifecycle active``) not (None)."""
    old = lifecycle_record([(e.t, e.kind, e.message) for e in logged if e.t <= t_end])
    new = lifecycle_record(replayed)
    if not any(_TRANSITION.match(m) for _, m in old):
        return None, new
    if not any(m.endswith(f"({Transition.CONFIGURE.value})") for _, m in old):
        new = [(t, m) for t, m in new if not m.endswith(f"({Transition.CONFIGURE.value})")]
    if not run_ended(old):
        # the log ends before its run did (a killed daemon, a cut file): the replay finishes
        # because the readable cycles ran out, which is not a transition the run made
        new = [(t, m) for t, m in new if not m.endswith(f"({Transition.FINISH.value})")]
    return old, new


def run_ended(record: Sequence[tuple[float, str]]) -> bool:
    """The :func:`lifecycle_record` holds the run's end (every run that ends logs its finish)."""
    return any(m.endswith(f"({Transition.FINISH.value})") for _, m in record)


def _apply_changes(loop: ControlLoop, params: RuntimeParams | None,
                   changes: dict[int, list[Event]], actions: dict[float, list[Action]],
                   notes: list[str]) -> Any:
    """The replay loop's ``on_tick``: after cycle ``seq``, make that cycle's logged changes,
    then its lifecycle actions (signals go to the loop's latch: the loop handles them after
    ``on_tick``, as it did in the logged run)."""

    def on_tick(rec: CycleRecord) -> None:
        if params is not None:
            for ev in changes.get(rec.tick.seq, ()):
                try:
                    if ev.kind == PARAM_EVENT:
                        params.set(str(ev.fields["name"]), ev.fields["value"],
                                   by=f"replay of {ev.fields.get('by', '')}")
                    else:
                        loop.set_controller(str(ev.fields["controller"]))
                except (Refused, KeyError) as err:
                    notes.append(f"seq {rec.tick.seq}: the logged change {ev.message!r} could "
                                 f"not be made again: {err}")
        for action, why in actions.get(rec.tick.t, ()):
            try:
                if action == "signal":
                    loop.latch.request(why)
                elif action == "signal2":
                    while loop.latch.count < 2:
                        loop.latch.request(why)
                else:
                    getattr(loop, action)()  # start, stop or reset
            except Refused as err:
                notes.append(f"seq {rec.tick.seq}: the logged {action} could not be made "
                             f"again: {err}")

    return on_tick


@contextlib.contextmanager
def _young_garbage_only() -> Iterator[None]:
    """The objects that exist before the loop (config, modules, the metrics' tables) frozen out of
    the collector's passes while it runs: every cycle makes and drops dozens of objects, and each
    older-generation pass would walk all of those again (about 15 % of an ARC replay). Only when
    nothing is frozen yet (the daemon freezes its own at start, and keeps them frozen)."""
    mine = gc.get_freeze_count() == 0
    if mine:
        gc.freeze()
    try:
        yield
    finally:
        if mine:
            gc.unfreeze()


def _count(it: Iterator[Any]) -> int:
    return sum(1 for _ in it)


def _logged_metrics(run: LoggedRun) -> MetricsAccumulator:
    logged_cfg = resolve(run.tree)
    x_final = None
    if logged_cfg.metrics.step:
        try:
            x_final = bringup.make_reference(logged_cfg)(1.0e9).x
        except Exception:  # noqa: BLE001 - the metrics then go without overshoot
            x_final = None
    return MetricsAccumulator(logged_cfg.metrics, x_final)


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
