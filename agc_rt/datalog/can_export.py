"""``agc-log export --can OUT``: a log's CAN frames as a file that CAN tools read.

python-can's writers choose the format by the suffix: ``.asc`` (Vector ASCII), ``.blf`` (Vector
binary), ``.log`` (candump/canutils), ``.trc`` (PEAK), ``.csv``. Each ``/can/frames`` message
becomes one ``can.Message``: its time is the frame's own (``stamp``: the interface's receive
timestamp, or the send time); in logs from before frames had one, the run's start on the Unix
epoch (the log's ``run.log_time_epoch_ns`` metadata, 0 in logs without it) plus the frame's log
time. The direction is ``is_rx`` (``tx`` frames were sent by agc_rt); extended, remote and error
frames keep their flags (older logs: an identifier above 0x7FF is an extended one). Frames are
written in the order of their times (a stable sort: the SDO session's frames are recorded after
its transfers). ``can.LogReader`` reads the file back and ``can.player`` plays it onto a bus.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import can

from agc_rt.datalog.logfile import FRAME_TOPIC
from agc_rt.datalog.reader import LogScan, decode_frame
from agc_rt.errors import ConfigError
from agc_rt.interfaces import FRAME_ERROR, FRAME_EXTENDED, FRAME_REMOTE

#: the suffixes python-can writes (and can.LogReader reads back)
CAN_SUFFIXES = (".asc", ".blf", ".log", ".trc", ".csv")
#: frames a format cannot hold, by suffix: python-can's TRC writer has no remote or error frames
#: (the export leaves them out and counts them); .asc and .log keep an error frame as one, but
#: without its error class and data
UNWRITABLE = {".trc": ("remote", "error")}


def can_messages(path: Path | str) -> Iterator[can.Message]:
    """The log's CAN frames as python-can messages, in the order of their times."""
    out = []
    with LogScan(path) as scan:
        t0 = scan.epoch_ns * 1e-9  # [s] loop time 0 on the Unix epoch (0 in older logs)
        for m in scan.messages():
            if scan.topic(m.channel_id) != FRAME_TOPIC:
                continue
            f = decode_frame(m.data)
            out.append(can.Message(
                timestamp=f.stamp if math.isfinite(f.stamp) else t0 + f.t,
                arbitration_id=f.can_id, is_extended_id=bool(f.flags & FRAME_EXTENDED),
                is_remote_frame=bool(f.flags & FRAME_REMOTE),
                is_error_frame=bool(f.flags & FRAME_ERROR), data=f.data, is_rx=not f.is_tx,
                channel=0))
    out.sort(key=lambda msg: msg.timestamp)
    yield from out


def export_can(path: Path | str, out: Path | str) -> tuple[int, int]:
    """Write the log's CAN frames to ``out`` (format by suffix). Returns how many were written
    and how many left out (frames the format cannot hold, :data:`UNWRITABLE`).

    :raises ConfigError: an unknown suffix.
    """
    suffix = Path(out).suffix.lower()
    if suffix not in CAN_SUFFIXES:
        raise ConfigError(f"--can {out}: the suffix chooses the format, one of "
                          f"{', '.join(CAN_SUFFIXES)}")
    n = skipped = 0
    cannot = UNWRITABLE.get(suffix, ())
    writer = can.Logger(str(out))
    try:
        for msg in can_messages(path):
            if (msg.is_remote_frame and "remote" in cannot) or (msg.is_error_frame and "error" in cannot):
                skipped += 1
                continue
            writer.on_message_received(msg)
            n += 1
    finally:
        writer.stop()
    return n, skipped
