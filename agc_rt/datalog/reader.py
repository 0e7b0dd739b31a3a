"""Read agc_rt MCAP logs, finished or not, record by record, without ever raising on bad bytes.

``mcap.reader.make_reader`` needs the footer and summary, which a killed writer never wrote, and
the stream reader stops with an exception at the first bad byte. This reader walks the records
itself (using the ``mcap`` package's record classes), so it can tell a cleanly finished file from
one that ends mid-record (a killed writer) or has a damaged chunk in the middle, skip what is
damaged and go on, and report each problem with its byte offset. Every tool (``agc-log``,
``agc-replay``) reads through it.
"""

from __future__ import annotations

import dataclasses
import io
import struct
import zlib
from pathlib import Path
from typing import Any, Collection, Iterator, NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Attachment, Channel, Chunk, DataEnd, Footer, Header, Metadata, Schema,
                          Statistics)

from agc_rt.datalog import schema
from agc_rt.datalog.logfile import CYCLE_TOPIC, EPOCH_KEY, EVENT_TOPIC, FRAME_TOPIC
from agc_rt.datalog.memory_sink import Event, Frame
from agc_rt.datalog.schema import CycleCodec, LogFormatError, to_float

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHANNEL_ID = struct.Struct("<H")  # a message record's first field
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc
_OPCODES = {int(o) for o in Opcode}
_MESSAGE = int(Opcode.MESSAGE)  # an IntEnum member read through its class costs ~0.5 us


class RawMessage(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int  #: [ns]
    publish_time: int  #: [ns]
    data: bytes
    offset: int  #: byte offset of the record (of its chunk, for chunked messages)


class Problem(NamedTuple):
    offset: int  #: byte offset in the file
    text: str
    fatal: bool  #: nothing after it could be read


@dataclasses.dataclass
class ChunkInfo:
    offset: int
    compression: str
    compressed: int
    uncompressed: int
    messages: int
    start_ns: int
    end_ns: int


_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end time, uncompressed size and crc, compression
_U64 = struct.Struct("<Q")
_INDEX_HEAD = struct.Struct("<QQQQI")  # start, end time, chunk offset, its length, offsets' length
_INDEX_ENTRY = struct.Struct("<HQ")  # channel id, its message index's offset


def _read_chunk(body: bytes) -> Chunk:
    """A chunk record's body (what ``Chunk.read`` gives, without its stream per field).

    :raises ValueError: it is shorter than its fields say (struct.error is one)."""
    start, end, usize, crc, n = _CHUNK_HEAD.unpack_from(body)
    pos = _CHUNK_HEAD.size + n
    compression = body[_CHUNK_HEAD.size:pos].decode()
    (length,) = _U64.unpack_from(body, pos)
    data = body[pos + 8:pos + 8 + length]
    if len(data) != length:
        raise ValueError(f"the chunk's records run past its end ({len(data)} of {length} bytes)")
    return Chunk(compression=compression, data=data, message_end_time=end,
                 message_start_time=start, uncompressed_crc=crc, uncompressed_size=usize)


class _IndexedChunk(NamedTuple):
    offset: int  #: of the chunk record in the file
    length: int  #: of the chunk record, with its opcode and length
    channels: frozenset[int]  #: the channels with messages in it


def _read_chunk_index(body: bytes) -> _IndexedChunk:
    """What a chunk index record says the replay needs. :raises struct.error: too short."""
    _, _, offset, length, n = _INDEX_HEAD.unpack_from(body)
    pos = _INDEX_HEAD.size
    if n % _INDEX_ENTRY.size or pos + n > len(body):
        raise ValueError("damaged chunk index")
    ids = frozenset(cid for cid, _ in _INDEX_ENTRY.iter_unpack(body[pos:pos + n]))
    return _IndexedChunk(offset, length, ids)


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode 0x{opcode:02x}"


class LogScan:
    """One forward pass over a log file. Iterate :meth:`messages`; the other attributes fill in
    as the pass goes (metadata, schemas and channels come before the messages that use them).

    :raises LogFormatError: the file cannot be opened or is not an MCAP file at all.
    """

    def __init__(self, path: Path | str, *, validate_crcs: bool = True) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "rb")  # noqa: SIM115 - closed at the end of the pass
        except OSError as err:
            raise LogFormatError(f"{self.path}: cannot open ({err.strerror})") from None
        self.size = self.path.stat().st_size
        magic = self._f.read(len(MAGIC))
        if magic != MAGIC:
            self._f.close()
            what = "an empty file" if not magic else f"starts with {magic[:8]!r}"
            raise LogFormatError(f"{self.path}: not an MCAP file ({what})")
        self.validate_crcs = validate_crcs
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[Attachment] = []
        self.statistics: Statistics | None = None
        self.chunks: list[ChunkInfo] = []
        self.problems: list[Problem] = []
        self.finished = False  #: the footer and the closing magic were read
        self.data_end = False
        self.summary_records = 0
        self.end_offset = len(MAGIC)  #: where the last good record ended
        self._topics: frozenset[str] | None = None  #: the topics a pass is limited to
        self._wanted: set[int] = set()  #: their channel ids, as their channels are read
        self._zstd: zstandard.ZstdDecompressor | None = None

    def close(self) -> None:
        """Release the file (a pass that was not read to its end keeps it open until then)."""
        self._f.close()

    def __enter__(self) -> LogScan:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def epoch_ns(self) -> int:
        """[ns] the Unix time that this log's ``log_time`` counts loop time from (metadata
        ``run.log_time_epoch_ns``; 0 for logs written before log times were on the epoch)."""
        try:
            return int(self.metadata.get("run", {}).get(EPOCH_KEY, 0))
        except ValueError:
            return 0

    def loop_ns(self, log_time: int) -> int:
        """[ns] the loop time a message's ``log_time`` stands for."""
        return log_time - self.epoch_ns

    # ---- topics
    def topic(self, channel_id: int) -> str:
        ch = self.channels.get(channel_id)
        return ch.topic if ch is not None else f"<channel {channel_id}>"

    def channel_id(self, topic: str) -> int | None:
        for cid, ch in self.channels.items():
            if ch.topic == topic:
                return cid
        return None

    # ---- the pass
    def messages(self, topics: Collection[str] | None = None) -> Iterator[RawMessage]:
        """Every readable message in file order. Damage becomes a :class:`Problem`.

        :param topics: only the messages of these topics; the others are skipped by their
            channel id before anything is built from them.
        """
        return self._pass(topics, False)  # type: ignore[return-value]

    def payloads(self, topic: str) -> Iterator[bytes]:
        """The data of every readable message of ``topic``, in file order: the pass of
        :meth:`messages` without a :class:`RawMessage` per message (the replay's hot path)."""
        return self._pass((topic,), True)  # type: ignore[return-value]

    def _pass(self, topics: Collection[str] | None, data_only: bool) -> Iterator[Any]:
        self._topics = None if topics is None else frozenset(topics)
        self._wanted = {cid for cid, ch in self.channels.items()
                        if self._topics is not None and ch.topic in self._topics}
        f, size = self._f, self.size
        off = len(MAGIC)
        try:
            f.seek(off)  # (a look at the summary may have moved it)
            while True:
                head = f.read(9)
                if len(head) < 9:
                    if self.finished:
                        break
                    self._problem(off, "the file ends without a footer: the writer did not "
                                  "finish it (killed?)" if not head else
                                  f"the file ends inside a record header ({len(head)} of 9 bytes)",
                                  fatal=True)
                    break
                opcode, length = _HEAD.unpack(head)
                if length > size - off - 9:
                    self._problem(off, f"the file ends inside a {_name(opcode)} record: it needs "
                                  f"{length} bytes, {size - off - 9} remain (killed writer?)",
                                  fatal=True)
                    break
                body = f.read(length)
                if opcode == Opcode.CHUNK:
                    yield from self._chunk(off, body, data_only)
                elif opcode == Opcode.MESSAGE:
                    m = self._message(off, body)
                    if m is not None and (self._topics is None or m.channel_id in self._wanted):
                        yield m.data if data_only else m
                elif opcode == Opcode.FOOTER:
                    self._record(off, opcode, body)
                    tail = f.read(len(MAGIC))
                    if tail != MAGIC:
                        self._problem(off, "the footer is not followed by the closing magic",
                                      fatal=True)
                    else:
                        self.finished = True
                    self.end_offset = off + 9 + length + len(tail)
                    if self.finished and self.end_offset < self.size:
                        # MCAP readers find the summary from the end of the file: these
                        # cannot open it at all (the mcap library: EndOfFile)
                        self._problem(self.end_offset, f"{self.size - self.end_offset} byte(s) "
                                      "after the closing magic: readers that start from the end "
                                      "(Foxglove, the mcap library) cannot open the file")
                    break
                else:
                    self._record(off, opcode, body)
                off += 9 + length
                self.end_offset = off
        finally:
            f.close()

    def indexed_messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """The messages of ``topics`` of a finished file, read only from the chunks that its
        summary's chunk indexes say hold them (a rare topic, such as the events, costs a few
        chunks instead of the whole file). A file without a usable summary (unfinished, damaged
        at its end, not chunked) gets the full pass of :meth:`messages`, limited to ``topics``.
        Damaged chunks are skipped and noted in :attr:`problems`, as in a full pass."""
        index = self._summary_chunks()
        if index is None:
            yield from self.messages(topics)
            return
        self._topics = frozenset(topics)
        self._wanted = {cid for cid, ch in self.channels.items() if ch.topic in self._topics}
        f = self._f
        try:
            for ci in index:
                if self._wanted.isdisjoint(ci.channels):
                    continue
                f.seek(ci.offset)
                head = f.read(9)
                opcode, length = _HEAD.unpack(head) if len(head) == 9 else (None, 0)
                if opcode != Opcode.CHUNK or 9 + length != ci.length:  # with its head
                    self._problem(ci.offset, "the summary's chunk index points at no chunk: "
                                  "chunk skipped")
                    continue
                yield from self._chunk(ci.offset, f.read(length), False)
        finally:
            f.close()

    def _summary_chunks(self) -> list[_IndexedChunk] | None:
        """The chunk indexes of the file's summary (its channels and schemas are read too), or
        None: no footer, no summary, or a summary that does not check (CRC, records)."""
        f, size = self._f, self.size
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at <= len(MAGIC):
            return None
        f.seek(footer_at)
        tail = f.read(_FOOTER.size + len(MAGIC))
        if tail[_FOOTER.size:] != MAGIC:
            return None
        opcode, length, start, _, crc = _FOOTER.unpack_from(tail)
        if opcode != Opcode.FOOTER or length != 20 or not len(MAGIC) < start < footer_at:
            return None
        f.seek(start)
        summary = f.read(footer_at - start)
        if crc and zlib.crc32(tail[:_FOOTER.size - 4], zlib.crc32(summary)) != crc:
            return None
        out: list[_IndexedChunk] = []
        pos = 0
        try:
            while pos < len(summary):
                opcode, length = _HEAD.unpack_from(summary, pos)
                body = summary[pos + 9:pos + 9 + length]
                pos += 9 + length
                if len(body) != length:
                    return None
                stream = ReadDataStream(io.BytesIO(body))
                if opcode == Opcode.CHUNK_INDEX:
                    out.append(_read_chunk_index(body))
                elif opcode == Opcode.CHANNEL:
                    c = Channel.read(stream)
                    self.channels[c.id] = c
                elif opcode == Opcode.SCHEMA:
                    sc = Schema.read(stream)
                    self.schemas[sc.id] = sc
        except Exception:  # noqa: BLE001 - a summary that does not parse is not used
            return None
        return sorted(out) or None

    def _problem(self, offset: int, text: str, fatal: bool = False) -> None:
        self.problems.append(Problem(offset, text, fatal))

    def _record(self, off: int, opcode: int, body: bytes) -> None:
        """A top-level or in-chunk record other than a message or chunk."""
        if opcode not in _OPCODES:
            if opcode < 0x80:  # 0x80-0xff are private extensions any reader must skip
                self._problem(off, f"unknown record opcode 0x{opcode:02x} ({len(body)} bytes)")
            return
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.HEADER:
                self.header = Header.read(stream)
            elif opcode == Opcode.SCHEMA:
                s = Schema.read(stream)
                self.schemas[s.id] = s
            elif opcode == Opcode.CHANNEL:
                c = Channel.read(stream)
                self.channels[c.id] = c
                if self._topics is not None and c.topic in self._topics:
                    self._wanted.add(c.id)
            elif opcode == Opcode.METADATA:
                md = Metadata.read(stream)
                self.metadata[md.name] = dict(md.metadata)
            elif opcode == Opcode.ATTACHMENT:
                self.attachments.append(Attachment.read(stream))
            elif opcode == Opcode.STATISTICS:
                self.statistics = Statistics.read(stream)
            elif opcode == Opcode.DATA_END:
                DataEnd.read(stream)
                self.data_end = True
            elif opcode == Opcode.FOOTER:
                Footer.read(stream)
            else:  # indexes and summary offsets: rebuilt by any writer, only counted here
                self.summary_records += 1
        except Exception as err:  # noqa: BLE001 - any parse failure is damage, reported
            self._problem(off, f"damaged {_name(opcode)} record ({type(err).__name__}: {err})")

    def _message(self, off: int, body: bytes) -> RawMessage | None:
        if len(body) < _MSG.size:
            self._problem(off, f"damaged message record ({len(body)} bytes)")
            return None
        cid, seq, lt, pt = _MSG.unpack_from(body)
        return RawMessage(cid, seq, lt, pt, body[_MSG.size:], off)

    def _chunk(self, off: int, body: bytes, data_only: bool) -> Iterator[Any]:
        try:
            chunk = _read_chunk(body)
            if chunk.compression == "zstd":
                if self._zstd is None:
                    self._zstd = zstandard.ZstdDecompressor()  # reused: one per chunk is slower
                data = self._zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
            elif chunk.compression == "lz4":
                import lz4.frame  # an optional dependency of mcap

                data = lz4.frame.decompress(chunk.data)
            elif chunk.compression == "":
                data = chunk.data
            else:
                raise LogFormatError(f"unknown compression {chunk.compression!r}")
        except Exception as err:  # noqa: BLE001 - zstd, struct, unicode errors alike
            self._problem(off, f"damaged chunk skipped ({len(body)} bytes; "
                          f"{type(err).__name__}: {err})")
            return
        if len(data) != chunk.uncompressed_size:
            self._problem(off, f"damaged chunk skipped: {len(data)} bytes after decompression, "
                          f"{chunk.uncompressed_size} expected")
            return
        if self.validate_crcs and chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            self._problem(off, "damaged chunk skipped: its CRC does not match")
            return
        info = ChunkInfo(off, chunk.compression, len(chunk.data), len(data), 0,
                         chunk.message_start_time, chunk.message_end_time)
        self.chunks.append(info)
        pos, end = 0, len(data)
        unpack_head, unpack_msg, msize = _HEAD.unpack_from, _MSG.unpack_from, _MSG.size
        unpack_cid, wanted, every = _CHANNEL_ID.unpack_from, self._wanted, self._topics is None
        while pos < end:
            if end - pos < 9:
                self._problem(off, "damaged chunk: it ends inside a record header")
                return
            opcode, length = unpack_head(data, pos)
            start = pos + 9
            pos = start + length
            if pos > end:
                self._problem(off, f"damaged chunk: a {_name(opcode)} record runs past its end")
                return
            if opcode == _MESSAGE and length >= msize:
                info.messages += 1
                if not (every or unpack_cid(data, start)[0] in wanted):
                    continue  # another topic: skipped before anything is built
                if data_only:
                    yield data[start + msize:pos]
                else:
                    cid, seq, lt, pt = unpack_msg(data, start)
                    yield RawMessage(cid, seq, lt, pt, data[start + msize:pos], off)
            else:
                self._record(off, opcode, data[start:pos])


# ---- decoding agc_rt's topics ---------------------------------------------------------------------
def codec_for(scan: LogScan, channel_id: int) -> CycleCodec:
    """The cycle codec for the log's ``/agc/cycle`` channel, from its JSON Schema's keys.

    :raises LogFormatError: the channel has no agc.Cycle schema, or one of another version.
    """
    ch = scan.channels.get(channel_id)
    s = scan.schemas.get(ch.schema_id) if ch is not None else None
    if s is None or s.name != schema.CYCLE_SCHEMA_NAME:
        raise LogFormatError(f"{scan.path}: /agc/cycle has no {schema.CYCLE_SCHEMA_NAME} schema")
    try:
        keys = list(schema.STDLIB.loads(s.data)["properties"])
    except (ValueError, KeyError, TypeError) as err:
        raise LogFormatError(f"{scan.path}: the {s.name} schema is not valid JSON Schema: {err}") from None
    version = scan.metadata.get("run", {}).get("schema_version", str(schema.SCHEMA_VERSION))
    if version != str(schema.SCHEMA_VERSION):
        raise LogFormatError(f"{scan.path}: log schema version {version}, this agc_rt reads "
                             f"{schema.SCHEMA_VERSION}")
    diag = [k[len("diag_"):] for k in keys if k.startswith("diag_")]
    codec = CycleCodec(diag)
    absent = [k for k in schema.ADDED_LATER if k in codec.keys and k not in keys]
    if absent:  # a log from before those fields were added
        codec = CycleCodec(diag, absent=absent)
    if list(codec.keys) != keys:
        missing = sorted(set(codec.keys) - set(keys))
        extra = sorted(set(keys) - set(codec.keys))
        raise LogFormatError(f"{scan.path}: the /agc/cycle keys do not match this agc_rt's "
                             f"records (missing {missing}, unknown {extra})")
    return codec


def decode_event(data: bytes) -> Event:
    try:
        d = schema.DEFAULT_BACKEND.loads(data)
        return Event(to_float(d["t"]), str(d["kind"]), str(d["message"]), dict(d["fields"]))
    except (ValueError, KeyError, TypeError) as err:
        raise LogFormatError(f"bad event message: {err}") from None


def decode_frame(data: bytes) -> Frame:
    """One ``/can/frames`` message. Logs from before frames had their own time and flags give
    NaN for ``stamp`` and, as flags, extended for an id above 0x7FF."""
    try:
        d = schema.DEFAULT_BACKEND.loads(data)
        can_id = int(d["id"])
        if "ext" in d:
            flags = sum(bit for key, bit in schema.FRAME_FLAG_KEYS if d.get(key))
        else:
            flags = 1 if can_id > 0x7FF else 0
        return Frame(to_float(d["t"]), can_id, bytes.fromhex(d["data"]), bool(d["tx"]),
                     to_float(d.get("stamp")), flags)
    except (ValueError, KeyError, TypeError) as err:
        raise LogFormatError(f"bad CAN frame message: {err}") from None


def decode_json(data: bytes) -> Any:
    """Any message of the log as JSON (for ``agc-log cat``)."""
    try:
        return schema.DEFAULT_BACKEND.loads(data)
    except ValueError as err:
        raise LogFormatError(f"message is not valid JSON: {err}") from None


__all__ = ["LogScan", "RawMessage", "Problem", "ChunkInfo", "codec_for", "decode_event",
           "decode_frame", "decode_json", "CYCLE_TOPIC", "EVENT_TOPIC", "FRAME_TOPIC", "MAGIC"]
