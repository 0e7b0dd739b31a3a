"""``agc-log``: info, cat, doctor, recover and export for agc_rt's MCAP logs.

Each function reads through :class:`agc_rt.datalog.reader.LogScan`, so finished and unfinished
(killed writer) files alike are read up to the last good byte, and damage is reported with its
offset instead of an exception. The click commands in ``agc_rt/cli.py`` only parse and print.
"""

from __future__ import annotations

import csv
import dataclasses
from collections import Counter
from pathlib import Path
from typing import IO, Any, Callable, Iterator, Sequence

from mcap.writer import CompressionType, Writer

from agc_rt.datalog import schema
from agc_rt.datalog.logfile import CYCLE_TOPIC, EVENT_TOPIC
from agc_rt.datalog.reader import LogScan, codec_for, decode_event, decode_json
from agc_rt.datalog.schema import CycleCodec, LogFormatError


def _seconds(ns: int) -> float:
    return ns * 1e-9


def damage_note(scan: LogScan) -> str | None:
    """One line saying what is wrong with the file, or None when it is whole and finished."""
    fatal = [p for p in scan.problems if p.fatal]
    other = [p for p in scan.problems if not p.fatal]
    parts = []
    if fatal:
        parts.append(f"truncated at byte {fatal[0].offset} of {scan.size}: {fatal[0].text}")
    elif not scan.finished:
        parts.append("unfinished")
    if other:
        parts.append(f"{len(other)} problem(s), the first at byte {other[0].offset}: "
                     f"{other[0].text}")
    if not parts:
        return None
    return "; ".join(parts) + f". 'agc-log recover {scan.path}' writes a finished copy."


# ---- info ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class ChannelInfo:
    topic: str
    schema: str
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclasses.dataclass
class LogInfo:
    path: Path
    size: int
    finished: bool
    library: str
    channels: list[ChannelInfo]
    chunks: int
    compressed: int
    uncompressed: int
    metadata: dict[str, dict[str, str]]
    damage: str | None

    @property
    def duration_s(self) -> float:
        starts = [c.first_ns for c in self.channels if c.first_ns is not None]
        ends = [c.last_ns for c in self.channels if c.last_ns is not None]
        return _seconds(max(ends) - min(starts)) if starts else 0.0

    @property
    def config_yaml(self) -> str | None:
        return self.metadata.get("config", {}).get("yaml")

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path), "bytes": self.size, "finished": self.finished,
            "library": self.library, "duration_s": self.duration_s, "chunks": self.chunks,
            "compression_ratio": (self.uncompressed / self.compressed) if self.compressed else None,
            "channels": [dataclasses.asdict(c) for c in self.channels],
            "run": self.metadata.get("run", {}), "config_yaml": self.config_yaml,
            "damage": self.damage,
        }

    def text(self, with_config: bool = True) -> str:
        run = self.metadata.get("run", {})
        lines = [
            f"file:     {self.path} ({self.size} bytes, "
            f"{'finished' if self.finished else 'UNFINISHED'})",
            f"library:  {self.library}",
            f"run:      " + "  ".join(f"{k}={run[k]}" for k in
                                      ("controller", "scenario", "clock", "rate_hz", "seed",
                                       "git_describe", "started_utc", "writer", "part") if k in run),
            f"duration: {self.duration_s:.3f} s",
            f"chunks:   {self.chunks} (zstd ratio "
            f"{self.uncompressed / self.compressed if self.compressed else 0:.1f})",
            "channels:",
        ]
        for c in self.channels:
            span = (f"{_seconds(c.first_ns):.3f}-{_seconds(c.last_ns):.3f} s"
                    if c.first_ns is not None and c.last_ns is not None else "-")
            lines.append(f"  {c.topic:<14} {c.messages:>9} msgs  {span:<22} {c.schema}")
        if self.damage:
            lines.append(f"damage:   {self.damage}")
        if with_config and self.config_yaml:
            lines.append("config:")
            lines += ["  " + line for line in self.config_yaml.rstrip().splitlines()]
        return "\n".join(lines)


def info(path: Path | str) -> LogInfo:
    """Channels, message counts, time span, chunking, metadata and damage of one log.

    :raises LogFormatError: not an MCAP file.
    """
    with LogScan(path) as scan:
        return _info(scan)


def _info(scan: LogScan) -> LogInfo:
    per: dict[int, ChannelInfo] = {}
    for m in scan.messages():
        c = per.get(m.channel_id)
        if c is None:
            ch = scan.channels.get(m.channel_id)
            sch = scan.schemas.get(ch.schema_id) if ch is not None else None
            c = per[m.channel_id] = ChannelInfo(scan.topic(m.channel_id),
                                                sch.name if sch is not None else "?")
        c.messages += 1
        t_ns = scan.loop_ns(m.log_time)
        if c.first_ns is None or t_ns < c.first_ns:
            c.first_ns = t_ns
        if c.last_ns is None or t_ns > c.last_ns:
            c.last_ns = t_ns
    for cid, ch in scan.channels.items():  # channels without messages still show
        if cid not in per:
            sch = scan.schemas.get(ch.schema_id)
            per[cid] = ChannelInfo(ch.topic, sch.name if sch is not None else "?")
    lib = scan.header.library if scan.header is not None else "?"
    return LogInfo(scan.path, scan.size, scan.finished, lib,
                   [per[k] for k in sorted(per)], len(scan.chunks),
                   sum(c.compressed for c in scan.chunks), sum(c.uncompressed for c in scan.chunks),
                   scan.metadata, damage_note(scan))


# ---- cat ----------------------------------------------------------------------------------------
def cat(path: Path | str, topics: Sequence[str] = (), start: float | None = None,
        end: float | None = None, out: IO[str] | None = None,
        on_damage: Callable[[str], None] | None = None) -> int:
    """Write the messages as JSON lines (``topic, sequence, log_time, data``); returns the count.
    ``log_time`` is as stored: Unix-epoch nanoseconds (the run's ``log_time_epoch_ns`` plus the
    loop time).

    :param topics: only these topics (all when empty).
    :param start: [s] loop time from (inclusive); :param end: up to (exclusive).
    """
    with LogScan(path) as scan:
        return _cat(scan, topics, start, end, out, on_damage)


def _cat(scan: LogScan, topics: Sequence[str], start: float | None, end: float | None,
         out: IO[str] | None, on_damage: Callable[[str], None] | None) -> int:
    lo = None if start is None else round(start * 1e9)
    hi = None if end is None else round(end * 1e9)
    wanted = set(topics)
    dumps = schema.DEFAULT_BACKEND.dumps
    n = 0
    for m in scan.messages():
        topic = scan.topic(m.channel_id)
        t_ns = scan.loop_ns(m.log_time)
        if (wanted and topic not in wanted) or (lo is not None and t_ns < lo) or (
                hi is not None and t_ns >= hi):
            continue
        try:
            data = decode_json(m.data)
        except LogFormatError as err:
            data = {"undecodable": str(err)}
        line = dumps({"topic": topic, "sequence": m.sequence, "log_time": m.log_time, "data": data})
        if out is not None:
            out.write(line.decode() + "\n")
        n += 1
    note = damage_note(scan)
    if note and on_damage is not None:
        on_damage(note)
    have = sorted({ch.topic for ch in scan.channels.values()})
    unknown = [t for t in topics if t not in have]
    if unknown and on_damage is not None:  # a typo printed nothing, and said nothing
        on_damage(f"no topic {', '.join(unknown)} in {scan.path}; it has {', '.join(have)}")
    return n


# ---- doctor -------------------------------------------------------------------------------------
@dataclasses.dataclass
class DoctorReport:
    path: Path
    errors: list[str] = dataclasses.field(default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)
    cycles: int = 0
    gaps: int = 0  #: cycles missing from the log (not explained by overruns)
    missed: int = 0  #: cycles the loop itself skipped (overruns), as logged

    @property
    def ok(self) -> bool:
        return not self.errors

    def text(self) -> str:
        lines = [f"{self.path}: {'OK' if self.ok else 'PROBLEMS FOUND'} ({self.cycles} cycles)"]
        lines += [f"  error:   {e}" for e in self.errors]
        lines += [f"  warning: {w}" for w in self.warnings]
        lines += [f"  ok:      {n}" for n in self.notes]
        return "\n".join(lines)


MAX_LISTED = 5  #: per kind of problem, the first few are listed and the rest counted


def doctor(path: Path | str) -> DoctorReport:
    """Structure and content check: framing, chunk CRCs, footer, metadata, schemas, every cycle
    message against the cycle schema, contiguous sequence numbers and monotonic log times.

    :raises LogFormatError: not an MCAP file.
    """
    with LogScan(path) as scan:
        return _doctor(scan)


def _doctor(scan: LogScan) -> DoctorReport:
    rep = DoctorReport(scan.path)
    listed: Counter[str] = Counter()

    def error(kind: str, text: str) -> None:
        listed[kind] += 1
        if listed[kind] <= MAX_LISTED:
            rep.errors.append(text)

    cycle_ch: int | None = None
    codec: CycleCodec | None = None
    prev_seq: int | None = None
    last_time: dict[int, int] = {}
    counts: Counter[int] = Counter()
    drops = 0
    for m in scan.messages():
        counts[m.channel_id] += 1
        if m.channel_id not in scan.channels:
            error("channel", f"message at byte {m.offset} on unknown channel {m.channel_id}")
            continue
        if m.log_time < last_time.get(m.channel_id, 0):
            error("order", f"{scan.topic(m.channel_id)}: log time goes back at byte {m.offset}")
        last_time[m.channel_id] = m.log_time
        topic = scan.topic(m.channel_id)
        if topic == EVENT_TOPIC:
            try:
                ev = decode_event(m.data)
            except LogFormatError as err:
                error("event", f"{topic}: {err}")
                continue
            if ev.kind == "log" and "dropped_cycles" in ev.fields:
                drops += int(ev.fields["dropped_cycles"])
            continue
        if topic != CYCLE_TOPIC:
            continue
        if codec is None:
            try:
                codec, cycle_ch = codec_for(scan, m.channel_id), m.channel_id
            except LogFormatError as err:
                rep.errors.append(str(err))
                break
        try:
            d = codec.loads(m.data)
        except LogFormatError as err:
            error("cycle", f"cycle message at byte {m.offset}: {err}")
            continue
        problems = codec.check(d)
        if problems:
            error("cycle", f"cycle message at byte {m.offset}: {'; '.join(problems[:3])}")
        rep.cycles += 1
        seq, missed = d.get("tick_seq"), d.get("tick_missed")
        if not (isinstance(seq, int) and isinstance(missed, int)):
            continue  # reported above; the sequence check goes on from the next good one
        rep.missed += missed
        try:
            t_ns = round(schema.to_float(d.get("tick_t")) * 1e9)
        except (LogFormatError, ValueError, OverflowError):
            t_ns = scan.loop_ns(m.log_time)  # a bad tick_t is reported by check()
        if scan.loop_ns(m.log_time) != t_ns:
            error("time", f"seq {seq}: log_time {m.log_time} ns is not the epoch "
                  f"{scan.epoch_ns} ns + tick_t {d['tick_t']} s")
        if prev_seq is not None:
            gap = seq - prev_seq - 1 - missed
            if gap > 0:
                rep.gaps += gap
                error("gap", f"sequence gap: {gap} cycle(s) missing between seq {prev_seq} and {seq}")
            elif seq <= prev_seq or gap < 0:
                error("gap", f"sequence goes from {prev_seq} to {seq} with {missed} missed")
        prev_seq = seq

    for p in scan.problems:
        error("damage", f"truncated at byte {p.offset} of {scan.size}: {p.text}; "
              f"'agc-log recover' writes a finished copy" if p.fatal else f"byte {p.offset}: {p.text}")
    for kind, n in listed.items():
        if n > MAX_LISTED:
            rep.errors.append(f"... and {n - MAX_LISTED} more {kind} problem(s)")
    for name in ("run", "config"):
        if name not in scan.metadata:
            rep.errors.append(f"metadata {name!r} is missing")
    for cid, ch in scan.channels.items():
        if ch.schema_id and ch.schema_id not in scan.schemas:
            rep.errors.append(f"channel {ch.topic} refers to a missing schema {ch.schema_id}")
        elif ch.schema_id:
            try:
                schema.STDLIB.loads(scan.schemas[ch.schema_id].data)
            except ValueError as err:
                rep.errors.append(f"schema of {ch.topic} is not valid JSON: {err}")
    if cycle_ch is None and codec is None and not rep.errors:
        rep.errors.append(f"no {CYCLE_TOPIC} messages")
    stats = scan.statistics
    if stats is not None:
        for cid, n in stats.channel_message_counts.items():
            if counts[cid] != n:
                rep.errors.append(f"{scan.topic(cid)}: statistics say {n} messages, "
                                  f"{counts[cid]} read")
    if drops:
        rep.warnings.append(f"the writer dropped {drops} cycle record(s) (queue full)")
    if rep.missed:
        rep.warnings.append(f"the loop missed {rep.missed} cycle(s) (overruns, logged in "
                            f"tick_missed)")
    if rep.ok:
        rep.notes.append(f"framing, chunk CRCs and footer; {len(scan.chunks)} chunks")
        rep.notes.append(f"{rep.cycles} cycle messages match the schema; sequence contiguous "
                         f"(overruns apart)")
    return rep


# ---- recover ------------------------------------------------------------------------------------
@dataclasses.dataclass
class RecoverReport:
    source: Path
    out: Path
    kept: Counter[str]
    lost_unknown_channel: int
    damage: str | None

    def text(self) -> str:
        kept = ", ".join(f"{t} {n}" for t, n in sorted(self.kept.items())) or "nothing"
        lines = [f"wrote {self.out}: kept {kept}"]
        if self.lost_unknown_channel:
            lines.append(f"dropped {self.lost_unknown_channel} message(s) whose channel was lost")
        lines.append(f"source: {self.damage or 'the source was whole and finished already'}")
        return "\n".join(lines)


def recover(path: Path | str, out: Path | str | None = None,
            chunk_size: int = 65536, overwrite: bool = False) -> RecoverReport:
    """Rewrite every readable record of ``path`` into a valid, finished file ``out``
    (default ``<name>.recovered.mcap``): header, metadata, attachments, schemas, channels,
    messages in file order, then a fresh summary and footer.

    :raises LogFormatError: not an MCAP file, or ``out`` is the source.
    """
    src = Path(path)
    dst = Path(out) if out is not None else src.with_name(f"{src.stem}.recovered{src.suffix}")
    if dst.resolve() == src.resolve():
        raise LogFormatError(f"{dst}: recover writes a new file; give another output name")
    if dst.exists() and not overwrite:  # it may be another run's only log
        raise LogFormatError(f"{dst}: the file exists (give another name, or --overwrite to "
                             "replace it)")
    with LogScan(src) as scan:
        return _recover(scan, src, dst, chunk_size)


def _recover(scan: LogScan, src: Path, dst: Path, chunk_size: int) -> RecoverReport:
    kept: Counter[str] = Counter()
    lost = 0
    tmp = dst.with_name(dst.name + ".part")
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            started = False
            ids: dict[int, int] = {}  # source channel id -> new channel id
            schema_ids: dict[int, int] = {}
            written_meta: set[str] = set()

            def start() -> None:
                nonlocal started
                if not started:
                    h = scan.header
                    w.start(profile=h.profile if h else "", library=(h.library if h else "")
                            + " (recovered by agc-log)")
                    started = True

            def sync_side_records() -> None:
                start()
                for name, data in scan.metadata.items():
                    if name not in written_meta:
                        w.add_metadata(name, data)
                        written_meta.add(name)

            for m in scan.messages():
                sync_side_records()
                if m.channel_id not in ids:
                    ch = scan.channels.get(m.channel_id)
                    if ch is None:
                        lost += 1
                        continue
                    sid = 0
                    if ch.schema_id:
                        if ch.schema_id not in schema_ids:
                            s = scan.schemas.get(ch.schema_id)
                            if s is None:
                                lost += 1
                                continue
                            schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                        sid = schema_ids[ch.schema_id]
                    ids[m.channel_id] = w.register_channel(ch.topic, ch.message_encoding, sid,
                                                           dict(ch.metadata))
                w.add_message(ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                kept[scan.topic(m.channel_id)] += 1
            if scan.header is None and not kept:
                raise LogFormatError(f"{src}: nothing readable to recover "
                                     f"({damage_note(scan) or 'no records'})")
            sync_side_records()
            for cid, ch in scan.channels.items():  # channels that never got a message
                if cid not in ids and (not ch.schema_id or ch.schema_id in scan.schemas):
                    sid = 0
                    if ch.schema_id:
                        if ch.schema_id not in schema_ids:
                            s = scan.schemas[ch.schema_id]
                            schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                        sid = schema_ids[ch.schema_id]
                    ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
            for a in scan.attachments:
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            w.finish()
        _check_cycles_decode(tmp, src)
        tmp.replace(dst)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise LogFormatError(f"{dst}: cannot write ({err.strerror})") from None
    except LogFormatError:
        tmp.unlink(missing_ok=True)
        raise
    return RecoverReport(src, dst, kept, lost, damage_note(scan))


def _check_cycles_decode(copy: Path, src: Path) -> None:
    """Refuse a copy whose cycles this agc_rt cannot decode.

    Metadata records carry no CRC, so a damaged ``run`` record (its schema version, its diag
    keys) is copied as read; the copy would then be a finished file that no tool can decode,
    and ``recover`` must not call that a success.
    """
    with LogScan(copy) as scan:
        try:
            next(cycle_dicts(scan), None)  # the scan reads metadata and channels as it goes
        except LogFormatError as err:
            detail = str(err).removeprefix(f"{copy}: ")
            raise LogFormatError(f"{src}: its records are readable but its cycles are "
                                 f"not ({detail}); nothing written") from None


# ---- export -------------------------------------------------------------------------------------
def cycle_dicts(scan: LogScan, start: float | None = None,
                end: float | None = None) -> Iterator[tuple[CycleCodec, dict[str, Any]]]:
    """The decoded ``/agc/cycle`` messages (floats restored: NaN for null) in file order."""
    lo = None if start is None else round(start * 1e9)
    hi = None if end is None else round(end * 1e9)
    codec: CycleCodec | None = None
    cid: int | None = None
    for m in scan.messages():
        if cid is None:
            if scan.topic(m.channel_id) != CYCLE_TOPIC:
                continue
            codec, cid = codec_for(scan, m.channel_id), m.channel_id
        if m.channel_id != cid or (lo is not None and scan.loop_ns(m.log_time) < lo) or (
                hi is not None and scan.loop_ns(m.log_time) >= hi):
            continue
        assert codec is not None
        yield codec, codec.cycle(m.data)


def export(path: Path | str, out: Path | str, fields: Sequence[str] = (),
           start: float | None = None, end: float | None = None,
           fmt: str | None = None) -> tuple[int, list[str], str | None]:
    """Chosen ``/agc/cycle`` fields to CSV or ``.npz`` (by ``fmt`` or the suffix of ``out``).

    :param fields: flat keys (``tick_t``, ``meas_x``, ``diag_e``, ...); all when empty.
    :returns: rows written, the fields, and the damage note (None if the file is whole).
    :raises LogFormatError: unknown field, unknown format, unreadable file.
    """
    out = Path(out)
    fmt = fmt or out.suffix.lstrip(".").lower()
    if fmt not in ("csv", "npz"):
        raise LogFormatError(f"{out}: export writes .csv or .npz, not {fmt!r}")
    columns: dict[str, list[Any]] = {}
    keys: list[str] = []
    with LogScan(path) as scan:
        for codec, d in cycle_dicts(scan, start, end):
            if not keys:
                keys = list(fields) or list(codec.keys)
                unknown = [k for k in keys if k not in codec.keys]
                if unknown:
                    raise LogFormatError(f"unknown field(s) {unknown}; the log has: "
                                         f"{', '.join(codec.keys)}")
                columns = {k: [] for k in keys}
            for k in keys:
                columns[k].append(d[k])
    if not keys:
        note = damage_note(scan)
        raise LogFormatError(f"{path}: no {CYCLE_TOPIC} messages to export"
                             + (f" ({note})" if note else ""))
    n = len(next(iter(columns.values())))
    try:
        if fmt == "csv":
            with open(out, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(keys)
                w.writerows(zip(*(columns[k] for k in keys)))
        else:
            import numpy as np

            np.savez_compressed(out, **{k: np.asarray(v) for k, v in columns.items()})
    except OSError as err:
        raise LogFormatError(f"{out}: cannot write ({err.strerror})") from None
    return n, keys, damage_note(scan)


def cycle_keys(path: Path | str) -> list[str]:
    """The flat keys of a log's cycle messages (for ``agc-log export --list``)."""
    with LogScan(path) as scan:
        for m in scan.messages():
            if scan.topic(m.channel_id) == CYCLE_TOPIC:
                return list(codec_for(scan, m.channel_id).keys)
    raise LogFormatError(f"{path}: no {CYCLE_TOPIC} messages")


__all__ = ["info", "cat", "doctor", "recover", "export", "cycle_dicts", "cycle_keys",
           "damage_note", "LogInfo", "DoctorReport", "RecoverReport"]
