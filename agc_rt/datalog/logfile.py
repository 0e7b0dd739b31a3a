"""``LogFile``: one run's MCAP file(s), written by the writer thread or the writer process.

Never called on the control thread. Per part file: the header, metadata ``run`` and ``config``,
the schemas and channels (``/agc/cycle``, ``/agc/events``, ``/agc/log`` and ``/can/frames`` from
the first frame on), then zstd chunks of at most ``chunk_size`` bytes, flushed to the OS every
``flush_every_s`` of log time (or of wall time when the loop is idle), fsync'd every
``fsync_every_s``. A part is finished (summary, index, footer) at rotation and on ``close``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from pathlib import Path
from typing import IO, Any, Callable, Mapping, Sequence

from mcap.writer import CompressionType, Writer

from agc_rt.datalog import retention, schema
from agc_rt.datalog.live import LiveView
from agc_rt.datalog.options import LogConfig
from agc_rt.types import CycleRecord

log = logging.getLogger(__name__)

CYCLE_TOPIC = "/agc/cycle"
EVENT_TOPIC = "/agc/events"
LOG_TOPIC = "/agc/log"  #: the events again, as ``foxglove.Log`` for Foxglove's Log panel
FRAME_TOPIC = "/can/frames"
PROFILE = ""  #: no well-known MCAP profile fits; readers key on the schema names
ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
RETENTION_EVERY = 1.0  #: [s] wall time between retention checks while a part is written
#: [B] low free space rotates only a part at least this big (a disk that stays full must not
#: turn into a rotation every second)
MIN_PART_FOR_SPACE = 1_000_000


#: metadata ``run`` key: the wall clock [ns since the Unix epoch] at the start of the run. Every
#: message's ``log_time`` is this plus its loop time, so Foxglove's timeline shows the real date
#: while ``log_time - epoch`` gives the loop time back exactly (integer nanoseconds).
EPOCH_KEY = "log_time_epoch_ns"


def part_path(first: Path, part: int) -> Path:
    """``run.mcap`` for part 0, then ``run.1.mcap``, ``run.2.mcap``, ..."""
    return first if part == 0 else first.with_name(f"{first.stem}.{part}{first.suffix}")


def _ns(t: float) -> int:
    return round(t * 1e9) if math.isfinite(t) and t >= 0.0 else 0


@dataclasses.dataclass
class LogStats:
    """Counters of the writer side (published to the sink's ``stats()``)."""

    cycles: int = 0  #: cycle messages written (into the current chunk or earlier)
    flushed: int = 0  #: cycle messages handed to the OS at the last flush
    flushes: int = 0
    events: int = 0
    frames: int = 0
    parts: int = 1
    bytes: int = 0  #: bytes in finished parts plus the current part's size at the last flush


class LogFile:
    """Writes cycles, events and frames into rotating MCAP parts.

    :param path: the first part's file name (its folder is created).
    :param cfg: chunking, flushing and rotation options.
    :param meta: the ``run`` metadata (string values), copied into every part.
    :param config_yaml: the resolved config, stored as metadata ``config`` in every part.
    :param diag_fields: the controller's diag keys; None to learn them from the first record.
    :param clock: wall clock for the idle flush (a parameter so tests can drive it).
    :raises OSError: the file cannot be created.
    """

    def __init__(self, path: Path | str, cfg: LogConfig, meta: Mapping[str, str],
                 config_yaml: str | None, diag_fields: Sequence[str] | None,
                 clock: Callable[[], float] = time.monotonic, first_part: int = 0) -> None:
        """:param first_part: the part to open first: 0 for a new run; a restarted writer
            (``McapSink``) continues the run in the next part that does not exist yet."""
        self.first = Path(path)
        self.cfg, self.meta, self.config_yaml, self.clock = cfg, dict(meta), config_yaml, clock
        self.meta.setdefault(EPOCH_KEY, str(time.time_ns()))
        self.epoch_ns = int(self.meta[EPOCH_KEY])
        self.codec = schema.CycleCodec(diag_fields) if diag_fields is not None else None
        self.stats = LogStats(parts=first_part)
        while first_part and part_path(self.first, self.stats.parts).exists():
            self.stats.parts += 1  # a part the stopped writer had opened without saying so
        self.paths: list[Path] = []
        self._stream: IO[bytes] | None = None
        self._writer: Writer | None = None
        self.first.parent.mkdir(parents=True, exist_ok=True)
        self._t_last = 0.0  #: [s] log time of the last cycle (retention events carry it)
        policy = retention.Retention(
            self.first.parent, cfg.keep_gb, cfg.keep_days, cfg.min_free_gb,
            None if cfg.rotate_mb is None else cfg.rotate_mb * 1e6, self._deleted)
        self.retention = policy if policy.active else None
        self._retention_wall = clock()
        self.live: LiveView | None = None
        if cfg.live:
            self.live = LiveView(cfg.live_host, cfg.live_port, cfg.live_decimate, CYCLE_TOPIC)
        try:
            self._open_part()
        except BaseException:
            self._close_live()
            raise
        if self.live is not None:
            self.event(0.0, "log", f"live view at {self.live.url}", {"live_url": self.live.url})

    # ---- parts
    def _open_part(self) -> None:
        part = self.stats.parts
        path = part_path(self.first, part)
        # part 0 was created exclusively by the control side (McapSink); a later part must not
        # replace a file either, unless the user asked to overwrite
        mode = "wb" if part == 0 or self.cfg.overwrite else "xb"
        stream = open(path, mode)  # noqa: SIM115 - closed in _finish_part
        w = Writer(stream, chunk_size=self.cfg.chunk_size, compression=CompressionType.ZSTD)
        w.start(profile=PROFILE, library=f"agc_rt {self.meta.get('agc_rt_version', '')}".strip())
        run = {**self.meta, "part": str(part), "first_part": self.first.name,
               "schema_version": str(schema.SCHEMA_VERSION)}
        if self.codec is not None:
            run["diag_fields"] = ",".join(self.codec.diag_fields)
        w.add_metadata("run", run)
        if self.config_yaml is not None:
            w.add_metadata("config", {"yaml": self.config_yaml})
        self._writer, self._stream = w, stream
        self.paths.append(path)
        self.stats.parts = part + 1
        self._events_ch = self._register(EVENT_TOPIC, schema.EVENT_SCHEMA_NAME, schema.event_schema())
        self._log_ch = self._register(LOG_TOPIC, schema.FOXGLOVE_LOG_SCHEMA_NAME,
                                      schema.foxglove_log_schema())
        self._frames_ch: int | None = None
        self._cycle_ch: int | None = None
        if self.codec is not None:
            self._register_cycle()
        self._part_t0: float | None = None
        self._part_bytes0 = self.stats.bytes
        self._last_flush_t: float | None = None
        self._last_flush_wall = self._last_fsync_wall = self.clock()
        retention.hold(stream)  # retention (here or in another run) never deletes this part
        self.flush()  # header, metadata and schemas reach the disk before any cycle
        if self.retention is not None:
            self.retention.check(opening=True)

    def _deleted(self, d: retention.Deletion) -> None:
        """Each file retention deleted is an event in the current part (and a journal line)."""
        log.info("log retention: deleted %s (%.1f MB) for log.%s", d.path, d.size / 1e6, d.why)
        self.event(self._t_last, "retention",
                   f"deleted {d.path.name} ({d.size / 1e6:.1f} MB, {d.age_s / 86400:.2f} days "
                   f"old) for log.{d.why}", {"file": d.path.name, "bytes": d.size,
                                              "age_s": d.age_s, "rule": d.why})
    def _register(self, topic: str, name: str, json_schema: dict[str, Any]) -> int:
        assert self._writer is not None
        data = schema.STDLIB.dumps(json_schema)
        sid = self._writer.register_schema(name=name, encoding=SCHEMA_ENCODING, data=data)
        if self.live is not None:
            self.live.channel(topic, name, data)
        return int(self._writer.register_channel(topic=topic, message_encoding=ENCODING,
                                                 schema_id=sid))

    def _register_cycle(self) -> None:
        assert self.codec is not None
        self._cycle_ch = self._register(CYCLE_TOPIC, schema.CYCLE_SCHEMA_NAME, self.codec.json_schema())

    def _finish_part(self) -> None:
        if self._writer is None or self._stream is None:
            return
        self._writer.finish()
        self._stream.flush()
        if self.cfg.fsync_every_s > 0:
            os.fsync(self._stream.fileno())
        self.stats.bytes = self._part_bytes0 + self._stream.tell()
        self._stream.close()
        self._writer = self._stream = None
        self.stats.flushed = self.stats.cycles

    def _maybe_rotate(self, t: float) -> None:
        assert self._stream is not None
        cfg = self.cfg
        too_big = cfg.rotate_mb is not None and self._stream.tell() >= cfg.rotate_mb * 1e6
        too_long = (cfg.rotate_s is not None and self._part_t0 is not None
                    and t - self._part_t0 >= cfg.rotate_s)
        low_space = False
        if self.retention is not None and self.clock() - self._retention_wall >= RETENTION_EVERY:
            self._retention_wall = self.clock()
            low_space = self.retention.check() and self._stream.tell() >= MIN_PART_FOR_SPACE
        if too_big or too_long or low_space:
            self._finish_part()
            self._open_part()

    # ---- messages
    def set_diag_fields(self, keys: Sequence[str]) -> None:
        """Fix the cycle layout (when the sink had to learn the diag keys from a record)."""
        if self.codec is None:
            self.codec = schema.CycleCodec(keys)
            self._register_cycle()

    def cycle(self, rec: CycleRecord) -> None:
        if self.codec is None:  # learn the diag keys from the first record
            self.set_diag_fields(tuple(rec.diag))
        assert self.codec is not None
        self.cycle_values(self.codec.flatten(rec))

    def cycle_values(self, values: Sequence[Any]) -> None:
        """One cycle from its flat values (``CycleCodec.keys`` order: seq and t first)."""
        assert self._writer is not None and self.codec is not None and self._cycle_ch is not None
        seq, t = int(values[0]), float(values[1])
        self._t_last = t
        if self._part_t0 is None:
            self._part_t0 = t
        ns = self.epoch_ns + _ns(t)
        data = self.codec.encode_values(values)
        self._writer.add_message(self._cycle_ch, ns, data, ns, seq & 0xFFFFFFFF)
        if self.live is not None:
            self.live.message(CYCLE_TOPIC, ns, data)
        self.stats.cycles += 1
        if self._last_flush_t is None:
            self._last_flush_t = t
        elif t - self._last_flush_t >= self.cfg.flush_every_s:
            self._last_flush_t = t
            self.flush()
            self._maybe_rotate(t)

    def event(self, t: float, kind: str, message: str, fields: Mapping[str, Any]) -> None:
        assert self._writer is not None
        dumps = schema.DEFAULT_BACKEND.dumps
        data = dumps(schema.event_dict(t, kind, message, fields))
        ns = self.epoch_ns + _ns(t)
        seq = self.stats.events & 0xFFFFFFFF
        fox = dumps(schema.foxglove_log_dict(ns, kind, message))
        self._writer.add_message(self._events_ch, ns, data, ns, seq)
        self._writer.add_message(self._log_ch, ns, fox, ns, seq)
        if self.live is not None:
            self.live.message(EVENT_TOPIC, ns, data)
            self.live.message(LOG_TOPIC, ns, fox)
        self.stats.events += 1

    def frame(self, t: float, can_id: int, data: bytes, is_tx: bool,
              stamp: float = math.nan, flags: int = 0) -> None:
        assert self._writer is not None
        if self._frames_ch is None:
            self._frames_ch = self._register(FRAME_TOPIC, schema.FRAME_SCHEMA_NAME,
                                             schema.frame_schema())
        payload = schema.DEFAULT_BACKEND.dumps(schema.frame_dict(t, can_id, data, is_tx, stamp,
                                                                 flags))
        ns = self.epoch_ns + _ns(t)
        self._writer.add_message(self._frames_ch, ns, payload, ns, self.stats.frames & 0xFFFFFFFF)
        if self.live is not None:
            self.live.message(FRAME_TOPIC, ns, payload)
        self.stats.frames += 1

    # ---- durability
    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (fsync on its own cadence)."""
        assert self._writer is not None and self._stream is not None
        self._writer.flush()
        now = self.clock()
        self._last_flush_wall = now
        if self.cfg.fsync_every_s > 0 and now - self._last_fsync_wall >= self.cfg.fsync_every_s:
            os.fsync(self._stream.fileno())
            self._last_fsync_wall = now
        self.stats.flushed = self.stats.cycles
        self._n_at_flush = self.stats.cycles + self.stats.events + self.stats.frames
        self.stats.flushes += 1
        self.stats.bytes = self._part_bytes0 + self._stream.tell()

    def poll(self) -> None:
        """Called when the writer is idle: flush what waits if the wall-clock interval passed."""
        if self._writer is None:
            return
        if self.clock() - self._last_flush_wall >= self.cfg.flush_every_s and self._unflushed():
            self.flush()

    def _unflushed(self) -> bool:
        s = self.stats
        return s.cycles + s.events + s.frames != self._n_at_flush

    def close(self) -> None:
        """Finish the current part (summary, index, footer). Idempotent."""
        self._finish_part()
        self._close_live()

    def _close_live(self) -> None:
        if self.live is not None:
            self.live.close()
            self.live = None
