"""``agc-log export --can OUT``: a log's CAN frames as a file that CAN tools read.

python-can's writers choose the format by the suffix: ``.asc`` (Vector ASCII), ``.blf`` (Vector
binary), ``.log`` (candump/canutils), ``.trc`` (PEAK), ``.csv``. Each ``/can/frames`` message
becomes one ``can.Message``: its time is the run's start on the Unix epoch (the log's
``run.log_time_epoch_ns`` metadata, 0 in logs without it) plus the frame's log time, the
direction is ``is_rx`` (``tx`` frames were sent by agc_rt), an identifier above 0x7FF is an
extended one. ``can.LogReader`` reads the file back and ``can.player`` plays it onto a bus.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import can

from agc_rt.datalog.logfile import FRAME_TOPIC
from agc_rt.datalog.reader import LogScan, decode_frame
from agc_rt.errors import ConfigError

#: the suffixes python-can writes (and can.LogReader reads back)
CAN_SUFFIXES = (".asc", ".blf", ".log", ".trc", ".csv")


def can_messages(path: Path | str) -> Iterator[can.Message]:
    """The log's CAN frames as python-can messages, in log order."""
    with LogScan(path) as scan:
        t0 = scan.epoch_ns * 1e-9  # [s] loop time 0 on the Unix epoch (0 in older logs)
        for m in scan.messages():
            if scan.topic(m.channel_id) != FRAME_TOPIC:
                continue
            f = decode_frame(m.data)
            yield can.Message(timestamp=t0 + f.t, arbitration_id=f.can_id,
                              is_extended_id=f.can_id > 0x7FF, data=f.data, is_rx=not f.is_tx,
                              channel=0)


def export_can(path: Path | str, out: Path | str) -> int:
    """Write the log's CAN frames to ``out`` (format by suffix). Returns how many.

    :raises ConfigError: an unknown suffix.
    """
    suffix = Path(out).suffix.lower()
    if suffix not in CAN_SUFFIXES:
        raise ConfigError(f"--can {out}: the suffix chooses the format, one of "
                          f"{', '.join(CAN_SUFFIXES)}")
    n = 0
    writer = can.Logger(str(out))
    try:
        for msg in can_messages(path):
            writer.on_message_received(msg)
            n += 1
    finally:
        writer.stop()
    return n
