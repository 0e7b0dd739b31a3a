"""The reader's limited passes: one topic's messages by a pass that skips the rest, and a rare
topic through the summary's chunk index, each giving exactly what the full pass gives, on whole,
truncated and damaged files."""

from __future__ import annotations

from pathlib import Path

import pytest

from agc_rt.datalog.mcap_sink import McapSink
from agc_rt.datalog.options import LogConfig
from agc_rt.datalog.reader import LogScan
from tests.replay.logkit import DIAG, record

N = 900
#: the cycles after which an event is logged: the events sit in a few of the many chunks
EVENT_SEQS = (0, 450, 899)


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "run.mcap"
    sink = McapSink(path, LogConfig(writer="thread", chunk_size=4096), diag_fields=DIAG,
                    config_yaml="controller: {kind: pid}\n", meta={"controller": "pid"})
    for k in range(N):
        sink.put(record(k))
        sink.put_frame(k * 1e-3, 0x181, bytes([k & 0xFF, 1, 2]), False)
        if k in EVENT_SEQS:
            sink.event(k * 1e-3, "lifecycle", f"event after {k}")
    sink.close()
    return path


def _full(path: Path, topic: str) -> list[tuple[int, int, bytes]]:
    with LogScan(path) as scan:
        return [(m.sequence, m.log_time, m.data) for m in scan.messages()
                if scan.topic(m.channel_id) == topic]


def test_a_limited_pass_gives_what_the_full_pass_gives_for_its_topic(log: Path) -> None:
    for topic in ("/agc/cycle", "/can/frames", "/agc/events"):
        want = _full(log, topic)
        with LogScan(log) as scan:
            got = [(m.sequence, m.log_time, m.data) for m in scan.messages((topic,))]
            assert {scan.topic(m) for m in scan.channels} >= {topic}
        assert got == want and len(want) == {"/agc/events": 3}.get(topic, N)
        with LogScan(log) as scan:
            assert list(scan.payloads(topic)) == [d for _, _, d in want]


def test_the_events_come_from_few_chunks_through_the_summary(log: Path) -> None:
    want = _full(log, "/agc/events")
    with LogScan(log) as scan:
        got = [(m.sequence, m.log_time, m.data) for m in scan.indexed_messages(["/agc/events"])]
        read = len(scan.chunks)
    with LogScan(log) as scan:
        list(scan.messages())
        every = len(scan.chunks)
    assert got == want and [m[2].count(b"event after") for m in got] == [1, 1, 1]
    assert every > 20 and read <= len(EVENT_SEQS)  # only the chunks that hold an event


@pytest.mark.parametrize("damage", ["truncated", "summary byte", "footer"])
def test_without_a_usable_summary_the_events_come_from_the_full_pass(
        log: Path, tmp_path: Path, damage: str) -> None:
    data = bytearray(log.read_bytes())
    with LogScan(log) as scan:
        list(scan.messages())
        data_end = scan.end_offset  # the whole file was read: the summary starts before it
    if damage == "truncated":
        data = data[: len(data) * 2 // 3]
    elif damage == "summary byte":  # the summary's CRC no longer checks
        footer = len(data) - 8 - 29
        summary_start = int.from_bytes(data[footer + 9: footer + 17], "little")
        assert 0 < summary_start < footer < data_end
        data[summary_start + 20] ^= 0xFF
    else:
        data[-8 - 29] = 0x55  # the footer's opcode
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with LogScan(bad) as scan:
        got = [m.data for m in scan.indexed_messages(["/agc/events"])]
    with LogScan(bad) as scan:
        want = [m.data for m in scan.messages() if scan.topic(m.channel_id) == "/agc/events"]
    assert got == want and len(want) == (2 if damage == "truncated" else 3)
