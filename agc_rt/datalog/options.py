"""The ``log`` config section: where and how the MCAP log is written."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from agc_rt.errors import ConfigError


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Built strictly from the ``log`` section with :func:`agc_rt.config.build`."""

    enabled: bool = True  #: agc-run writes a log unless --no-log or false here
    dir: str = "logs"  #: folder of the start-time named files (relative to the working dir)
    path: str | None = None  #: an explicit file name instead (rotated parts get .1, .2, ...)
    chunk_size: int = 65536  #: [B] uncompressed chunk size before zstd (64 KiB: short stalls)
    flush_every_s: float = 0.1  #: [s] a killed writer loses at most this much of the log
    fsync_every_s: float = 1.0  #: [s] fsync cadence against power loss (0 = never)
    #: [MB] start a new part past this size (None = never). 100 MB is ~3 min of the CAN default
    #: with frames; it also bounds the writer: mcap keeps one index entry per chunk until a part
    #: is finished (~19 MB per 10^6 cycles), so a longer part grows the writer past 5 MB
    rotate_mb: float | None = 100.0
    rotate_s: float | None = None  #: [s] of log time per part (None = never)
    queue_size: int = 16384  #: cycle records the hand-off holds (16 s at 1 kHz) before dropping
    writer: Literal["thread", "process"] = "process"  #: where encoding runs (tools/bench_log.py)
    #: the writer process's scheduling: low = nice 10 and SCHED_OTHER (a waking loop goes
    #: first; a policy like SCHED_FIFO is not handed down), normal = as the control process
    writer_priority: Literal["low", "normal"] = "low"
    #: a full hand-off: drop (and count) the record, or wait for room; auto waits in lockstep
    #: (virtual time has no deadline to miss) and drops in real time
    when_full: Literal["auto", "drop", "wait"] = "auto"
    frames: bool = True  #: log every CAN frame on /can/frames when the hardware has a bus
    overwrite: bool = False  #: replace existing files (agc-run --overwrite); else never
    #: retention of the log folder (agc_rt.datalog.retention; None = no bound): the folder's
    #: total [GB], the age of a finished part [days], the free space kept on its disk [GB]
    keep_gb: float | None = None
    keep_days: float | None = None
    min_free_gb: float | None = 1.0
    #: the live view: a Foxglove WebSocket server fed by the writer with the log's messages
    live: bool = False
    live_host: str = "127.0.0.1"  #: no authentication in the protocol: keep it on loopback
    live_port: int = 8765  #: 0 picks a free port (the log's first event says which)
    live_decimate: int = 1  #: send every N-th cycle (events and frames all)

    def __post_init__(self) -> None:
        if not 1024 <= self.chunk_size <= 64 * 2**20:
            raise ConfigError(f"log.chunk_size: must be within [1 KiB, 64 MiB], got {self.chunk_size}")
        if not 0.0 < self.flush_every_s <= 60.0:
            raise ConfigError(f"log.flush_every_s: must be within (0, 60] s, got {self.flush_every_s}")
        if self.fsync_every_s < 0.0:
            raise ConfigError(f"log.fsync_every_s: must be >= 0, got {self.fsync_every_s}")
        for name in ("rotate_mb", "rotate_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"log.{name}: must be > 0 or null, got {value}")
        if not 16 <= self.queue_size <= 2**22:
            raise ConfigError(f"log.queue_size: must be within [16, 4194304], got {self.queue_size}")
        for name in ("keep_gb", "keep_days", "min_free_gb"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"log.{name}: must be > 0 or null, got {value}")
        if self.keep_gb is not None and (
                self.rotate_mb is None or self.rotate_mb * 1e6 * 3 > self.keep_gb * 1e9):
            raise ConfigError(f"log.keep_gb: must hold at least 3 parts of log.rotate_mb "
                              f"({self.rotate_mb} MB), got {self.keep_gb} GB")
        if not 0 <= self.live_port < 65536:
            raise ConfigError(f"log.live_port: must be within [0, 65535], got {self.live_port}")
        if not 1 <= self.live_decimate <= 100_000:
            raise ConfigError(f"log.live_decimate: must be within [1, 100000], "
                              f"got {self.live_decimate}")
        if self.path is not None and not self.path.strip():
            raise ConfigError("log.path: must not be empty (use null for a start-time name)")
