"""Helpers of the log tests: synthetic cycle records, a log rewriter that tampers with cycle
messages, and a writer that runs until it is killed::

    python tests/replay/logkit.py PATH thread|process

prints ``writer PID`` (process writer) and then ``flushed N`` each time the writer reports that
the first N cycles reached the OS, and keeps writing until it is killed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from agc_rt.types import Command, CycleRecord, DriveState, Health, Measurement, Reference, Tick, Verdict

DIAG = ("e", "u", "integral")
DT = 1e-3
FLUSH_EVERY = 0.05  #: [s] of log time: a flush each 50 cycles


def record(k: int, missed: int = 0) -> CycleRecord:
    """Cycle ``k``: a sine reference and a lagging position, all fields exercised."""
    t = k * DT
    x = 0.0820 + 1e-5 * math.sin(2.0 * t)
    xd = 0.0820 + 1e-5 * math.sin(2.0 * (t + 0.01))
    u = 4000.0 * (xd - x)
    health = Health.STALE_DRIVE if k % 97 == 5 else Health.OK
    verdict = Verdict.HOLD if health else Verdict.OK
    return CycleRecord(
        Tick(k, t, DT * (1 + missed), 1.5e-6 * (k % 7), missed),
        Measurement(t, x, 2.0e6 + k, 1.0e6 - k, u, DriveState.OPERATION_ENABLED, 0.0, health, 0,
                    math.nan if k % 2 else x),
        Reference(xd, 2e-5 * math.cos(2.0 * t), -4e-5 * math.sin(2.0 * t), 0.0),
        Command(u), Command(u if verdict is Verdict.OK else 0.0), 0, verdict,
        "stale data (1 cycle)" if verdict is Verdict.HOLD else "",
        {"e": xd - x, "u": u, "integral": -0.0 if k == 0 else k * 1e-9}, 1e-6, 2e-6, 3e-7)


def rewrite(src: Path, dst: Path, skip_seq: set[int] | None = None,
            patch: dict[int, dict[str, Any]] | None = None) -> Path:
    """Copy ``src`` message by message through mcap's own reader and writer, leaving out or
    changing some ``/agc/cycle`` messages (by ``tick_seq``)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as g:
        r = make_reader(f)
        w = Writer(g)
        w.start(library="tests/replay/logkit.py")
        for m in r.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        ids: dict[int, int] = {}
        for sch, ch, msg in r.iter_messages(log_time_order=False):
            if ch.id not in ids:
                sid = w.register_schema(sch.name, sch.encoding, sch.data)
                ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sid)
            data = msg.data
            if ch.topic == "/agc/cycle":
                d = json.loads(data)
                if skip_seq and d["tick_seq"] in skip_seq:
                    continue
                if patch and d["tick_seq"] in patch:
                    d.update(patch[d["tick_seq"]])
                    data = json.dumps(d).encode()
            w.add_message(ids[ch.id], msg.log_time, data, msg.publish_time, msg.sequence)
        w.finish()
    return dst


def main(path: str, writer: str) -> None:
    from agc_rt.datalog.mcap_sink import McapSink
    from agc_rt.datalog.options import LogConfig

    sink = McapSink(Path(path), LogConfig(writer=writer, flush_every_s=FLUSH_EVERY,  # type: ignore[arg-type]
                                          fsync_every_s=0.0), diag_fields=DIAG,
                    config_yaml="loop: {rate_hz: 1000.0}\n")
    if sink.writer_pid is not None:
        print(f"writer {sink.writer_pid}", flush=True)
    k = flushed = 0
    while True:
        for _ in range(60):  # more than one flush interval of log time
            sink.put(record(k))
            k += 1
        deadline = time.monotonic() + 20.0
        while sink.stats().flushed <= flushed and time.monotonic() < deadline:
            time.sleep(0.002)  # waiting for the writer, not timing anything
        flushed = sink.stats().flushed
        print(f"flushed {flushed}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
