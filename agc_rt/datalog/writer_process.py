"""The log writer process: ``python -m agc_rt.datalog.writer_process FD`` (started by McapSink).

``FD`` is the shared-memory file holding the cycle and frame rings. Its stdin carries
length-prefixed pickles from the control process: the start message, then events (and the diag
keys when the sink had to learn them). It answers ``ok`` (or ``error: ...``) on stdout once the log
file is open. It ignores SIGINT and SIGTERM (a Ctrl-C or ``systemctl stop`` reaches the whole
process group, and the file must outlive the control process): it finishes the file when its
stdin reaches end-of-file, which happens on ``McapSink.close`` and when the control process dies
in any way, SIGKILL included.
"""

from __future__ import annotations

import mmap
import os
import pickle
import select
import signal
import struct
import sys
import time
from typing import Any

from agc_rt.datalog.logfile import LogFile
from agc_rt.datalog.mcap_sink import (
    REASON_BYTES, STAT_BYTES, STAT_CYCLES, STAT_DONE, STAT_EVENTS, STAT_FAILED, STAT_FLUSHED,
    STAT_FLUSHES, STAT_FRAMES, STAT_PARTS, _report_drops)
from agc_rt.datalog.options import LogConfig
from agc_rt.datalog.ring import Ring
from agc_rt.datalog.schema import CycleCodec

_LEN = struct.Struct("<I")
BATCH = 512  #: records taken per ring per pass (bounds the time between event/stat updates)


class _Pipe:
    """Reads length-prefixed pickles from stdin without blocking."""

    def __init__(self, fd: int) -> None:
        self.fd, self.buf, self.eof = fd, bytearray(), False

    def read_blocking(self) -> Any:
        while True:
            msg = self._take()
            if msg is not None:
                return msg
            chunk = os.read(self.fd, 65536)
            if not chunk:
                raise EOFError("the control process closed the pipe before the start message")
            self.buf += chunk

    def poll(self) -> list[Any]:
        if not self.eof:
            while True:
                try:
                    chunk = os.read(self.fd, 65536)
                except BlockingIOError:
                    break
                if not chunk:
                    self.eof = True
                    break
                self.buf += chunk
        out = []
        while (msg := self._take()) is not None:
            out.append(msg)
        return out

    def _take(self) -> Any:
        if len(self.buf) < 4:
            return None
        (n,) = _LEN.unpack_from(self.buf)
        if len(self.buf) < 4 + n:
            return None
        data = bytes(self.buf[4:4 + n])
        del self.buf[:4 + n]
        return pickle.loads(data)  # noqa: S301 - our own parent process, over our own pipe


class WriterProcess:
    def __init__(self, start: dict[str, Any], shm: mmap.mmap) -> None:
        self.cfg = LogConfig(**start["cfg"])
        self.lf = LogFile(start["path"], self.cfg, start["meta"], start["config_yaml"],
                          start["diag_fields"], first_part=int(start.get("first_part", 0)))
        self.shm = shm
        self.cycle_offset, self.cap = start["cycle_ring"]
        off, fcap, ffmt = start["frame_ring"]
        self.frames = Ring(shm, off, struct.Struct(ffmt), fcap)
        self.cycles: Ring | None = None
        self.codec: CycleCodec | None = None
        self.reason_bytes = int(start.get("reason_bytes", REASON_BYTES))
        self.reported = [0, 0]
        self.last_t = 0.0
        self.bad = 0  #: records skipped because they could not be encoded
        if start["diag_fields"] is not None:
            self._set_diag(start["diag_fields"])

    def _set_diag(self, keys: tuple[str, ...]) -> None:
        self.lf.set_diag_fields(keys)
        self.codec = CycleCodec(keys)
        slot = struct.Struct(self.codec.pack_format(self.reason_bytes))
        self.cycles = Ring(self.shm, self.cycle_offset, slot, self.cap)

    def handle(self, msg: Any) -> None:
        if msg[0] == "event":
            _, t, kind, message, fields = msg
            self.lf.event(t, kind, message, fields)
        elif msg[0] == "diag":
            self._set_diag(tuple(msg[1]))

    def drain(self) -> int:
        """Write what waits in the rings; returns how many records were taken."""
        n = 0
        lf = self.lf
        if self.cycles is not None and self.codec is not None:
            from_packed = self.codec.from_packed
            for values in self.cycles.drain(BATCH):
                try:
                    lf.cycle_values(from_packed(values))
                except (TypeError, ValueError, OverflowError) as err:  # skip it, go on
                    self.bad += 1
                    if self.bad == 1:
                        print(f"agc_rt log writer: skipped a record: {err}", file=sys.stderr)
                self.last_t = values[1]
                n += 1
        for t, can_id, is_tx, length, data, stamp, flags in self.frames.drain(BATCH * 4):
            lf.frame(t, can_id, data[:length], is_tx, stamp, flags)
            n += 1
        drops = [self.cycles.producer_drops if self.cycles is not None else 0,
                 self.frames.producer_drops]
        if drops != self.reported:
            _report_drops(lf, self.last_t, drops, self.reported)
        return n

    def pending(self) -> int:
        return (self.cycles.pending() if self.cycles is not None else 0) + self.frames.pending()

    def publish(self, done: bool = False, failed: bool = False) -> None:
        s, r = self.lf.stats, self.frames
        for word, value in ((STAT_CYCLES, s.cycles), (STAT_FLUSHED, s.flushed),
                            (STAT_FLUSHES, s.flushes), (STAT_BYTES, s.bytes),
                            (STAT_PARTS, s.parts), (STAT_EVENTS, s.events),
                            (STAT_FRAMES, s.frames), (STAT_FAILED, int(failed)),
                            (STAT_DONE, int(done))):
            r.set_stat(word, value)


def lower_priority() -> None:
    """nice 10 under SCHED_OTHER: a waking control loop preempts the writer at once, yet the
    writer still gets its share when a CPU is contended (SCHED_IDLE starves it behind a busy
    lockstep loop). A control process under SCHED_FIFO would also hand that policy down."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(10)
    except OSError:
        pass


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from agc_rt import journal

    journal.setup("agc-run log writer", "info")  # retention deletions reach the journal too
    pipe = _Pipe(sys.stdin.fileno())
    try:
        start = pipe.read_blocking()
        shm = mmap.mmap(int(argv[1]), start["size"])
        writer = WriterProcess(start, shm)
    except Exception as err:  # noqa: BLE001 - reported to the parent, which raises it
        print(f"error: {type(err).__name__}: {err}", flush=True)
        return 1
    if writer.cfg.writer_priority == "low":
        lower_priority()
    print("ok", flush=True)
    os.set_blocking(pipe.fd, False)
    poll_s = min(0.005, writer.cfg.flush_every_s / 4)
    try:
        while True:
            for msg in pipe.poll():
                writer.handle(msg)
            n = writer.drain()
            writer.publish()
            if pipe.eof and writer.pending() == 0:
                break
            if n == 0:
                writer.lf.poll()
                if pipe.eof:
                    time.sleep(poll_s)  # the producer is gone; the rings are all that is left
                else:
                    select.select([pipe.fd], [], [], poll_s)
        writer.lf.close()
        writer.publish(done=True)
    except Exception as err:  # noqa: BLE001 - disk full and the like: say so, keep what is there
        print(f"agc_rt log writer: {type(err).__name__}: {err}", file=sys.stderr, flush=True)
        writer.publish(failed=True)
        try:
            writer.lf.close()
        except Exception:  # noqa: BLE001
            pass
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
