"""``McapSink``: the run's log. ``put`` is a hand-off; encoding and writing happen elsewhere.

Two writers, chosen by ``log.writer`` (``tools/bench_log.py`` measures both):

* ``process`` (default): a child process (:mod:`agc_rt.datalog.writer_process`) owns the file.
  ``put`` packs the record's flat values into a shared-memory ring with one precompiled
  ``struct`` call (no system call, no lock, no thread in the control process). Events go to the
  child's stdin. The child ignores SIGINT/SIGTERM and finishes the file when its stdin closes,
  which also happens when the control process is killed, so even ``kill -9`` of ``agc-run``
  leaves a finished log.
* ``thread``: a writer thread in the control process fed by a ``queue.SimpleQueue``. ``put``
  enqueues the frozen record itself (~0.2 us), but encoding then runs in the same interpreter
  and competes for the GIL with the loop.

Both bound the hand-off at ``log.queue_size`` records: when it is full ``put`` drops the record,
counts it, and the writer records the count as a ``log`` event on ``/agc/events``. Nothing on
the control thread blocks, raises, or touches the disk.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import logging
import math
import mmap
import os
import pickle
import queue
import select
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from agc_rt.datalog.live import LiveViewError
from agc_rt.datalog.logfile import EPOCH_KEY, LogFile, part_path
from agc_rt.datalog.metadata import base_metadata
from agc_rt.datalog.options import LogConfig
from agc_rt.datalog.ring import Ring
from agc_rt.datalog.schema import CycleCodec, json_safe
from agc_rt.types import CycleRecord

log = logging.getLogger("agc_rt.datalog")

#: t, can_id, is_tx, length, data (CAN FD payloads up to 64 bytes)
#: t, id, tx, length, data, stamp, flags (agc_rt.interfaces.FrameTap)
FRAME_RECORD = struct.Struct("<dI?B64sdB")
#: a Pascal string holds at most this many bytes of ``reason`` (the trip event has it in full)
REASON_BYTES = 255
#: diag keys the process writer's ring slots can hold when they are learnt from the first record
MAX_LEARNT_DIAG = 64
#: the child's largest pipe message; events beyond it are shortened
PIPE_MESSAGE_MAX = 4096
_CLOSE = object()

#: stat words the writer process publishes in the frame ring's header
STAT_CYCLES, STAT_FLUSHED, STAT_FLUSHES, STAT_BYTES, STAT_PARTS, STAT_EVENTS, STAT_FRAMES, \
    STAT_FAILED, STAT_DONE = range(9)


@dataclasses.dataclass(frozen=True)
class SinkStats:
    """What the sink and its writer have done so far."""

    writer: str  #: thread or process
    drops: int  #: cycle records refused because the hand-off was full
    frame_drops: int  #: CAN frames refused
    cycles: int  #: cycle messages written by the writer
    flushed: int  #: cycle messages handed to the OS at the writer's last flush
    flushes: int
    parts: int  #: files of this run (rotation)
    bytes: int  #: bytes on disk at the last flush
    failed: bool  #: the writer hit an error (see the log)
    paths: tuple[Path, ...]  #: the part files known to the control side


class McapSink:
    """The MCAP :class:`~agc_rt.interfaces.CycleSink`.

    :param path: the first part's file name.
    :param cfg: the ``log`` options.
    :param meta: ``run`` metadata (see :mod:`agc_rt.datalog.metadata`); strings. Without
        it the log gets :func:`~agc_rt.datalog.metadata.base_metadata` (no git describe).
    :param config_yaml: the resolved config to embed (metadata ``config``).
    :param diag_fields: the controller's diag keys (learnt from the first record if None).
    :param reserved: ``path`` was already created empty (``datalog.plugin.reserve_name``).
    :raises FileExistsError: ``path`` exists and ``cfg.overwrite`` is off (nothing is replaced).
    :raises OSError: the log file cannot be created (or the writer process did not start).
    """

    def __init__(self, path: Path | str, cfg: LogConfig | None = None, *,
                 meta: dict[str, str] | None = None, config_yaml: str | None = None,
                 diag_fields: Sequence[str] | None = None, reserved: bool = False) -> None:
        self.cfg = cfg = cfg or LogConfig()
        self.path = Path(path)
        if not reserved:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            create_empty(self.path, exclusive=not cfg.overwrite)
        meta = dict(meta if meta is not None else base_metadata(cfg.writer))
        meta.setdefault(EPOCH_KEY, str(time.time_ns()))
        meta["writer"] = cfg.writer
        #: wait for room instead of dropping (lockstep: virtual time has no deadline)
        self.wait_when_full = cfg.when_full == "wait"
        diag = tuple(diag_fields) if diag_fields is not None else None
        self._writer: _ThreadWriter | _ProcessWriter
        try:
            if cfg.writer == "thread":
                self._writer = _ThreadWriter(LogFile(self.path, cfg, meta, config_yaml, diag),
                                             cfg, self.wait_when_full)
            else:
                self._writer = _ProcessWriter(self.path, cfg, meta, config_yaml, diag,
                                              self.wait_when_full)
        except BaseException:
            # nothing was written (a live port in use, a writer that cannot start): the empty
            # file would only block the same --log on the next try ("exists")
            with contextlib.suppress(OSError):
                if self.path.stat().st_size == 0:
                    self.path.unlink()
            raise
        #: O(1) hand-offs, bound once so the control thread pays one call
        self.put: Callable[[CycleRecord], None] = self._writer.put  # type: ignore[method-assign]
        self.put_frame: Callable[..., None] = (  # type: ignore[method-assign]
            self._writer.put_frame if cfg.frames else _ignore_frame)
        self.closed = False
        atexit.register(self.close)

    def put(self, rec: CycleRecord) -> None:  # replaced per instance in __init__
        """Hand one record to the writer; O(1), never blocks, drops and counts when full
        (``when_full: wait``, for lockstep runs only, waits for room instead)."""

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool,  # replaced
                  stamp: float = math.nan, flags: int = 0) -> None:
        """Hand one CAN frame to the writer (the driver calls this for every frame)."""

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        """A low-rate event on ``/agc/events``; never raises. Each event carries the wall clock
        of the call as ``unix_time``, so the loop's ``active`` event at t = 0 dates the run."""
        if not self.closed:
            fields.setdefault("unix_time", time.time())
            self._writer.event(float(t), str(kind), str(message), fields)

    def stats(self) -> SinkStats:
        return self._writer.stats()

    @property
    def restarts(self) -> int:
        """Writers started after a killed one (by :meth:`restart`, or by a lockstep loop's
        wait for room)."""
        w = self._writer
        return w.restarts if isinstance(w, _ProcessWriter) else 0

    def restart(self, t: float) -> bool:
        """Start a new writer process when this one was killed (see ``_ProcessWriter.restart``);
        False for the thread writer, a writer that failed by itself, or too many restarts."""
        return isinstance(self._writer, _ProcessWriter) and self._writer.restart(t)

    @property
    def restart_note(self) -> str:
        """How the last :meth:`restart` went ("" none yet, or still under way)."""
        w = self._writer
        return w.restart_note if isinstance(w, _ProcessWriter) else ""

    @property
    def writer_pid(self) -> int | None:
        """The writer process's pid (None for the thread writer)."""
        return self._writer.pid

    def close(self) -> None:
        """Finish the file (waits for the writer to drain). Idempotent; never raises."""
        if self.closed:
            return
        self.closed = True
        atexit.unregister(self.close)
        self.put, self.put_frame = _ignore_put, _ignore_frame  # type: ignore[method-assign]
        try:
            self._writer.close()
        except Exception as err:  # the loop's shutdown path must go on
            log.error("log writer did not close cleanly: %s", err)
        s = self._writer.stats()
        if s.drops or s.frame_drops:
            log.warning("log: %d cycle records and %d frames were dropped (queue full)",
                        s.drops, s.frame_drops)


def _ignore_frame(t: float, can_id: int, data: bytes, is_tx: bool,
                  stamp: float = math.nan, flags: int = 0) -> None:
    pass


def _ignore_put(rec: CycleRecord) -> None:
    pass


# ---- the thread writer ---------------------------------------------------------------------------
class _ThreadWriter:
    pid = None

    def __init__(self, logfile: LogFile, cfg: LogConfig, wait: bool) -> None:
        self.lf, self.cfg = logfile, cfg
        self.q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.drops = [0, 0]  #: cycles, frames (mutated by the control thread only)
        self.failed = False
        self.bad = 0  #: messages skipped because they could not be encoded
        cap, q, drops = cfg.queue_size, self.q, self.drops
        qsize, qput = q.qsize, q.put

        def put(rec: CycleRecord) -> None:
            if qsize() < cap or (wait and self._room()):
                qput(rec)
            else:
                drops[0] += 1

        def put_frame(t: float, can_id: int, data: bytes, is_tx: bool,
                      stamp: float = math.nan, flags: int = 0) -> None:
            if qsize() < cap or (wait and self._room()):
                qput((1, t, can_id, bytes(data), is_tx, stamp, flags))
            else:
                drops[1] += 1

        self.put, self.put_frame = put, put_frame
        self.thread = threading.Thread(target=self._run, name="agc-log-writer", daemon=True)
        self.thread.start()

    def _room(self) -> bool:
        """Wait until the queue has room (False if the writer has failed or stopped)."""
        while self.q.qsize() >= self.cfg.queue_size:
            if self.failed or not self.thread.is_alive():
                return False
            time.sleep(0.0005)
        return True

    def event(self, t: float, kind: str, message: str, fields: dict[str, Any]) -> None:
        self.q.put((0, t, kind, message, fields))  # events are rare: never dropped

    def _run(self) -> None:
        lf, q = self.lf, self.q
        poll = min(0.05, self.cfg.flush_every_s / 2)
        reported = [0, 0]
        sleep = time.sleep
        while True:
            try:
                item = q.get(timeout=poll)
            except queue.Empty:
                if not self.failed:
                    self._guard(lf.poll)
                continue
            if item is _CLOSE:
                break
            if self.failed:
                continue  # keep draining so memory stays bounded; the error is reported
            self._guard(self._write, item, reported)
            sleep(0)  # hand the GIL to the control thread if it is waiting for it
        if not self.failed:
            self._guard(lf.close)

    def _write(self, item: Any, reported: list[int]) -> None:
        lf = self.lf
        if item.__class__ is CycleRecord:
            if self.drops != reported:
                _report_drops(lf, item.tick.t, self.drops, reported)
            lf.cycle(item)
        elif item[0] == 0:
            lf.event(item[1], item[2], item[3], item[4])
        else:
            lf.frame(item[1], item[2], item[3], item[4], item[5], item[6])

    def _guard(self, fn: Callable[..., None], *args: Any) -> None:
        try:
            fn(*args)
        except OSError as err:  # disk full, permissions: stop writing, keep the loop alive
            self.failed = True
            log.error("log writer failed, the log ends here: %s: %s", type(err).__name__, err)
        except Exception as err:  # one message that cannot be encoded: skip it, go on
            self.bad += 1
            if self.bad == 1:
                log.error("log writer skipped a message it cannot encode: %s: %s",
                          type(err).__name__, err)

    def stats(self) -> SinkStats:
        s = self.lf.stats
        return SinkStats("thread", self.drops[0], self.drops[1], s.cycles, s.flushed, s.flushes,
                         s.parts, s.bytes, self.failed, tuple(self.lf.paths))

    def close(self) -> None:
        self.q.put(_CLOSE)
        self.thread.join(timeout=60.0)
        if self.thread.is_alive():
            raise TimeoutError("the log writer thread did not finish within 60 s")


def _report_drops(lf: LogFile, t: float, drops: list[int], reported: list[int]) -> None:
    new = [d - r for d, r in zip(drops, reported)]
    reported[:] = drops
    lf.event(t, "log", f"dropped {new[0]} cycle records and {new[1]} CAN frames: the log "
             f"queue was full", {"dropped_cycles": new[0], "dropped_frames": new[1],
                                 "total_dropped_cycles": drops[0], "total_dropped_frames": drops[1]})


# ---- the process writer --------------------------------------------------------------------------
def _shared_fd(size: int) -> int:
    """An anonymous shared-memory file of ``size`` bytes (memfd on Linux, else an unlinked file)."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("agc-log-ring", 0)
    else:  # pragma: no cover - other POSIX systems
        with tempfile.TemporaryFile() as f:
            fd = os.dup(f.fileno())
    os.ftruncate(fd, size)
    return fd


def _prefault(mm: mmap.mmap, step: int = 1 << 20) -> None:
    """Touch every page now, so no ``put`` takes a page fault on a fresh slot."""
    zeros = bytes(min(step, len(mm)))
    for start in range(0, len(mm), step):
        end = min(start + step, len(mm))
        mm[start:end] = zeros[:end - start]


#: writers started after the first one was killed, per run (the cause may persist)
MAX_RESTARTS = 3


def _below_the_loop() -> None:
    """This thread (and so the writer process it starts, until that lowers itself) at the
    normal policy: a thread started by the loop thread inherits its SCHED_FIFO, and a new
    writer importing at the loop's priority could hold a CPU the loop needs for hundreds of ms."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # 0: this thread (Linux)
    except (AttributeError, OSError):
        pass


def _reply(proc: subprocess.Popen[bytes], timeout: float) -> str:
    """The writer's first line (``ok`` or ``error: ...``)."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        return f"no answer within {timeout:.0f} s"
    line = proc.stdout.readline().decode(errors="replace").strip()
    return line or f"it exited with code {proc.wait(timeout=5.0)}"


def send_message(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    os.write(fd, struct.pack("<I", len(data)) + data)


class _ProcessWriter:
    def __init__(self, path: Path, cfg: LogConfig, meta: dict[str, str], config_yaml: str | None,
                 diag_fields: tuple[str, ...] | None, wait: bool) -> None:
        self.cfg, self.wait = cfg, wait
        self.paths = [path]
        # the cycle ring's slot layout follows the diag keys; unknown keys get room for the most
        n_diag = len(diag_fields) if diag_fields is not None else MAX_LEARNT_DIAG
        widest = struct.Struct(CycleCodec([f"d{i}" for i in range(n_diag)]).pack_format(REASON_BYTES))
        self.cap, fcap = cfg.queue_size, cfg.queue_size * 4
        cyc_bytes = Ring.nbytes(widest, self.cap)
        size = cyc_bytes + Ring.nbytes(FRAME_RECORD, fcap)
        self.fd = _shared_fd(size)
        self.mm = mmap.mmap(self.fd, size)
        _prefault(self.mm)
        #: the start message; a restarted writer gets it again, with the part to continue in
        self._start: dict[str, Any] = {
            "path": str(path), "cfg": dataclasses.asdict(cfg), "meta": meta,
            "config_yaml": config_yaml, "diag_fields": diag_fields, "size": size,
            "cycle_ring": (0, self.cap), "frame_ring": (cyc_bytes, fcap, FRAME_RECORD.format),
            "reason_bytes": REASON_BYTES,
        }
        self.restarts = 0  #: writers started after the first one stopped
        self.restart_note = ""  #: what the last restart did ("" none yet)
        self._restarter: threading.Thread | None = None
        self._before: list[int] = [0] * (STAT_DONE + 1)  #: the stopped writers' counters, summed
        try:
            self.proc, self.pipe = self._spawn(self._start)
        except OSError as err:
            self._release_rings()
            self.mm.close()
            os.close(self.fd)
            live = "error: LiveViewError: "
            if str(err).startswith(live):  # the live view's own one-line reason, not the writer's
                raise LiveViewError(str(err)[len(live):]) from None
            raise OSError(f"log writer process failed to start: {err}") from None
        self.pid = self.proc.pid
        self.frames = Ring(self.mm, cyc_bytes, FRAME_RECORD, fcap, self._room if wait else None)
        self.cycles: Ring | None = None
        self._learnt: Callable[[CycleRecord], None] | None = None
        self._diag_keys = diag_fields  #: given, or learnt from the first record
        self.put = self._first_put if diag_fields is None else self._make_put(diag_fields)
        push_frame = self.frames.push

        frames = self.frames

        def put_frame(t: float, can_id: int, data: bytes, is_tx: bool,
                      stamp: float = math.nan, flags: int = 0) -> None:
            try:
                push_frame((t, can_id, is_tx, len(data), data, stamp, flags))
            except (struct.error, TypeError, ValueError, OverflowError):
                frames.drops += 1

        self.put_frame = put_frame

    def _make_put(self, diag_fields: Sequence[str]) -> Callable[[CycleRecord], None]:
        codec = CycleCodec(diag_fields)
        self.cycles = Ring(self.mm, 0, struct.Struct(codec.pack_format(REASON_BYTES)), self.cap,
                           self._room if self.wait else None)
        ring = self.cycles
        flatten, push = codec.make_flatten(text_as_bytes=True), ring.push

        def put(rec: CycleRecord) -> None:
            try:
                push(flatten(rec))
            except (struct.error, TypeError, ValueError, OverflowError):
                ring.drops += 1  # a value that fits no slot (e.g. seq >= 2**63): never raise

        return put

    def _first_put(self, rec: CycleRecord) -> None:
        """Learn the diag keys from the first record (a one-time cost on the control thread;
        give the sink its ``diag_fields`` to avoid it)."""
        if self._learnt is None:
            keys = tuple(str(k) for k in rec.diag)[:MAX_LEARNT_DIAG]
            self._send(("diag", keys))  # reaches the writer before the first slot is read
            self._diag_keys = keys
            self._learnt = self._make_put(keys)
        self._learnt(rec)

    def _room(self, ring: Ring) -> bool:
        """Wait until ``ring`` has room (False if the writer process is gone and no new one is
        on its way)."""
        while ring.full():
            if self.proc.poll() is not None and not self.restarting and not self.restart(None):
                return False  # (a killed writer is replaced first: lockstep waits for it)
            time.sleep(0.0005)
        return True

    def _spawn(self, start: dict[str, Any]) -> tuple[subprocess.Popen[bytes], int]:
        """A writer process on the shared rings, started and answered ``ok``; its stdin's fd.
        :raises OSError: with the writer's answer."""
        proc = subprocess.Popen(
            [sys.executable, "-m", "agc_rt.datalog.writer_process", str(self.fd)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(self.fd,), close_fds=True)
        assert proc.stdin is not None and proc.stdout is not None
        pipe = proc.stdin.fileno()
        send_message(pipe, start)
        reply = _reply(proc, timeout=30.0)
        if reply != "ok":
            proc.kill()
            proc.wait(timeout=5.0)
            proc.stdin.close()
            proc.stdout.close()
            raise OSError(reply)
        os.set_blocking(pipe, False)  # an event never blocks the loop (<= PIPE_BUF: atomic)
        return proc, pipe

    @property
    def restarting(self) -> bool:
        return self._restarter is not None and self._restarter.is_alive()

    def restart(self, t: float | None) -> bool:
        """Start a new writer in the background when this one was killed (a signal: SIGKILL,
        the OOM killer). It takes the rings where the dead one stopped, so what the loop handed
        over meanwhile is kept (the ring holds ``queue_size`` cycles), and it continues the run
        in the next part file; the stopped part is left unfinished (``agc-log recover``). A
        writer that failed by itself (a full disk) is not restarted: it would fail again.
        Returns whether a restart was started; :attr:`restart_note` says how it went."""
        code = self.proc.poll()
        if code is None or code >= 0 or self.restarting or self.restarts >= MAX_RESTARTS:
            return False
        self.restarts += 1
        self.restart_note = ""
        self._restarter = threading.Thread(target=self._respawn, args=(t, code),
                                           name="agc-log-restart", daemon=True)
        self._restarter.start()
        return True

    def _respawn(self, t: float | None, code: int) -> None:
        _below_the_loop()
        st = [self.frames.stat(i) for i in range(STAT_DONE + 1)]
        part = max(1, st[STAT_PARTS])  # the next part (a new LogFile skips one that exists)
        start = {**self._start, "first_part": part, "diag_fields": self._diag_keys}
        try:
            proc, pipe = self._spawn(start)
        except OSError as err:
            self.restart_note = f"failed: {err}"
            return
        old = self.proc
        self._before = [a + b for a, b in zip(self._before, st)]
        self.proc, self.pipe, self.pid = proc, pipe, proc.pid  # the loop's next send goes here
        for stream in (old.stdin, old.stdout):
            if stream is not None:
                stream.close()
        self.restart_note = f"a new writer continues the run in part {part}"
        if t is None:  # started from the loop's wait for room: the time of what comes next
            head = self.cycles.oldest() if self.cycles is not None else None
            t = float(head[1]) if head is not None else 0.0
        why = (f"log writer restarted: the previous one was killed (signal {-code}); this part "
               f"continues the run, the previous part ends unfinished ('agc-log recover' "
               f"finishes it)")
        self.event(t, "log", why, {"restart": self.restarts, "signal": -code,
                                   "unix_time": time.time()})

    def _release_rings(self) -> None:
        """The rings' header views hold exports of the mapping: drop them before closing it."""
        for ring in (getattr(self, "cycles", None), getattr(self, "frames", None)):
            if ring is not None:
                ring.release()

    def _send(self, obj: Any) -> None:
        try:
            data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
            if len(data) + 4 > PIPE_MESSAGE_MAX:  # keep the write atomic: shorten the event
                obj = (obj[0], obj[1], obj[2], obj[3][:1000], {"truncated": True})
                data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
            os.write(self.pipe, struct.pack("<I", len(data)) + data)
        except (BlockingIOError, BrokenPipeError, OSError) as err:
            log.error("log: event lost (%s): %s", type(err).__name__, obj[:4])

    def event(self, t: float, kind: str, message: str, fields: dict[str, Any]) -> None:
        self._send(("event", t, kind, message, json_safe(fields)))

    def stats(self) -> SinkStats:
        r = self.frames  # the writer publishes its counters in the frame ring's header
        st = [a + r.stat(i) for i, a in enumerate(self._before)]  # plus the stopped writers'
        if self._before[STAT_PARTS]:
            st[STAT_PARTS] = r.stat(STAT_PARTS)  # a restarted writer counts from the run's start
        paths = tuple(part_path(self.paths[0], i) for i in range(max(1, st[STAT_PARTS])))
        drops = self.cycles.drops if self.cycles is not None else 0
        return SinkStats("process", drops, self.frames.drops, st[STAT_CYCLES],
                         st[STAT_FLUSHED], st[STAT_FLUSHES], st[STAT_PARTS], st[STAT_BYTES],
                         bool(st[STAT_FAILED]) or self.proc.poll() not in (None, 0), paths)

    def close(self) -> None:
        if self._restarter is not None:
            self._restarter.join(timeout=60.0)  # a writer on its way takes the rest
        if self.cycles is not None:
            self.cycles.close()
        self.frames.close()
        try:
            os.set_blocking(self.pipe, True)
            self.proc.stdin.close()  # type: ignore[union-attr] - EOF: drain, finish, exit
        except OSError:
            pass
        try:
            code = self.proc.wait(timeout=120.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(timeout=5.0)
            log.error("log writer process did not finish within 120 s and was killed")
        if code != 0:
            log.error("log writer process exited with code %s; the log may be unfinished "
                      "(agc-log recover)", code)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self.final = self.stats()
        self.stats = lambda: self.final  # type: ignore[method-assign]
        self._release_rings()
        self.mm.close()
        os.close(self.fd)


def create_empty(path: Path, exclusive: bool) -> None:
    """Create ``path`` empty; ``exclusive``: fail if it exists (O_EXCL: atomic, also between
    processes and, on NFS v3 and later, between hosts)."""
    flags = os.O_WRONLY | os.O_CREAT | (os.O_EXCL if exclusive else os.O_TRUNC)
    os.close(os.open(path, flags, 0o644))
