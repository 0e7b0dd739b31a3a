"""McapSink with both writers: what reaches the file (checked with mcap's own seeking reader and
the JSON Schemas stored in the file), drops, rotation, and what a SIGKILL leaves behind."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import jsonschema
import pytest
from mcap.reader import make_reader

from agc_rt.config import ConfigError, load, yaml_dump, yaml_load
from agc_rt.datalog.logtools import doctor, recover
from agc_rt.datalog.mcap_sink import McapSink
from agc_rt.datalog.plugin import build_sink
from agc_rt.datalog.options import LogConfig
from agc_rt.datalog.reader import LogScan
from agc_rt.types import Tick
from tests.replay.logkit import DIAG, record

ROOT = Path(__file__).resolve().parents[3]
WRITERS = ["thread", "process"]


def wait_until(pred: Callable[[], bool], timeout: float = 20.0) -> None:
    """Wait for another process or thread to get somewhere (bounded; asserts nothing on time)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError("gave up waiting")
        time.sleep(0.002)


def read_back(path: Path) -> dict[str, list[tuple[Any, Any]]]:
    """Messages per topic through mcap's seeking reader (needs a finished, indexed file),
    each validated against the JSON Schema stored beside it in the file."""
    out: dict[str, list[tuple[Any, Any]]] = {}
    validators: dict[int, Any] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for sch, ch, msg in reader.iter_messages(log_time_order=False):
            data = json.loads(msg.data)
            if sch.id not in validators:
                validators[sch.id] = jsonschema.Draft202012Validator(json.loads(sch.data))
            validators[sch.id].validate(data)
            out.setdefault(ch.topic, []).append((msg, data))
    return out


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


@pytest.mark.parametrize("writer", WRITERS)
def test_every_record_event_and_frame_reaches_the_file(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "run.mcap"
    tree = load([], ["loop.clock=lockstep"]).tree
    sink = McapSink(path, LogConfig(writer=writer), config_yaml=yaml_dump(tree),  # type: ignore[arg-type]
                    meta={"seed": "7"}, diag_fields=DIAG)
    sink.event(0.0, "lifecycle", "active", detail={"a": 1})
    recs = [record(k) for k in range(2500)]
    for k, r in enumerate(recs):
        sink.put(r)
        if k % 10 == 0:
            sink.put_frame(r.tick.t, 0x181, bytes([k % 256, 1, 2]), k % 20 == 0, 1000.0 + k,
                           1 if k % 30 == 0 else 0)  # own time; every third one extended
    sink.event(2.5, "trip", "stale data for 4 cycles", cycles=4)
    sink.close()
    sink.close()  # idempotent
    sink.event(3.0, "ignored", "after close")

    got = read_back(path)
    with open(path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    epoch = int(meta["run"]["log_time_epoch_ns"])  # the wall clock when the sink was made
    assert abs(epoch - time.time_ns()) < 60e9
    cycles = got["/agc/cycle"]
    assert [d["tick_seq"] for _, d in cycles] == list(range(2500))
    for (msg, d), r in zip(cycles, recs):
        assert msg.log_time == epoch + round(r.tick.t * 1e9)  # Unix time; loop time exact
        assert d["tick_t"] == r.tick.t
        assert bits(d["meas_x"]) == bits(r.meas.x) and bits(d["raw_omega"]) == bits(r.raw.omega)
        assert (d["meas_x_true"] is None) == math.isnan(r.meas.x_true)
    assert [d["kind"] for _, d in got["/agc/events"]] == ["lifecycle", "trip"]
    trip = got["/agc/events"][1][1]["fields"]
    assert trip["cycles"] == 4 and abs(trip["unix_time"] - time.time()) < 3600
    frames = got["/can/frames"]
    assert len(frames) == 250 and frames[1][1] == {"t": 0.01, "id": 0x181, "data": "0a0102",
                                                   "tx": False, "ext": False, "rtr": False,
                                                   "err": False, "stamp": 1010.0}
    assert frames[3][1]["ext"] and frames[3][1]["stamp"] == 1030.0
    assert frames[1][0].log_time == epoch + 10_000_000
    # the events again as foxglove.Log, stamped with their log time, trips at level ERROR
    logs = got["/agc/log"]
    assert [(d["name"], d["level"], d["message"]) for _, d in logs] == [
        ("lifecycle", 2, "active"), ("trip", 4, "stale data for 4 cycles")]
    for msg, d in logs:
        assert d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"] == msg.log_time
    assert logs[1][0].log_time == epoch + 2_500_000_000
    assert meta["run"]["seed"] == "7" and meta["run"]["writer"] == writer
    assert yaml_load(meta["config"]["yaml"]) == tree
    s = sink.stats()
    assert (s.drops, s.cycles, s.flushed, s.parts) == (0, 2500, 2500, 1)


def test_the_event_log_messages_are_what_foxglove_sdk_builds_a_log_from(tmp_path: Path) -> None:
    """The /agc/log messages fit foxglove-sdk's own foxglove.Log type (names, ranges, enum)."""
    messages = pytest.importorskip("foxglove.messages")
    levels = {int(m.value): m for m in (messages.LogLevel.Unknown, messages.LogLevel.Debug,
                                        messages.LogLevel.Info, messages.LogLevel.Warning,
                                        messages.LogLevel.Error, messages.LogLevel.Fatal)}
    path = tmp_path / "ev.mcap"
    sink = McapSink(path, LogConfig(writer="thread"), diag_fields=DIAG)
    for kind in ("lifecycle", "trip", "error", "overrun", "operator"):
        sink.event(1.25, kind, f"{kind} happened")
    sink.close()
    for msg, d in read_back(path)["/agc/log"]:
        fields = dict(d, timestamp=messages.Timestamp(**d["timestamp"]), level=levels[d["level"]])
        text = repr(messages.Log(**fields))
        assert f"level={d['level']}" in text and d["message"] in text


@pytest.mark.parametrize("writer", WRITERS)
def test_a_full_queue_drops_counts_and_logs_the_drops(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "drops.mcap"
    cap = 64
    sink = McapSink(path, LogConfig(writer=writer, queue_size=cap), diag_fields=DIAG)  # type: ignore[arg-type]
    release, k0 = stall_writer(sink)
    for k in range(k0, k0 + cap + 10):  # the last 10 find the hand-off full
        sink.put(record(k))
    release()
    wait_until(lambda: sink.stats().cycles >= k0 + cap)
    for k in range(k0 + cap + 10, k0 + cap + 20):
        sink.put(record(k))
    sink.close()
    assert sink.stats().drops == 10
    got = read_back(path)
    seqs = [d["tick_seq"] for _, d in got["/agc/cycle"]]
    assert seqs == list(range(k0 + cap)) + list(range(k0 + cap + 10, k0 + cap + 20))
    (ev,) = [d for _, d in got["/agc/events"] if d["kind"] == "log"]
    assert ev["fields"]["dropped_cycles"] == 10
    rep = doctor(path)
    assert any("gap" in e and "10 cycle" in e for e in rep.errors)


@pytest.mark.parametrize("writer", WRITERS)
def test_in_lockstep_a_full_queue_waits_and_loses_nothing(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "wait.mcap"
    cap = 32
    sink = McapSink(path, LogConfig(writer=writer, queue_size=cap, when_full="wait"),  # type: ignore[arg-type]
                    diag_fields=DIAG)
    release, k0 = stall_writer(sink)
    producer = threading.Thread(target=lambda: [sink.put(record(k)) for k in range(k0, k0 + 3 * cap)])
    producer.start()
    wait_until(lambda: queued(sink) >= cap)  # the producer now waits for room
    assert producer.is_alive()
    release()
    producer.join(timeout=20.0)
    sink.close()
    assert sink.stats().drops == 0
    assert [d["tick_seq"] for _, d in read_back(path)["/agc/cycle"]] == list(range(3 * cap + k0))


def queued(sink: McapSink) -> int:
    w = sink._writer
    return w.cycles.pending() if sink.cfg.writer == "process" else w.q.qsize()  # type: ignore[union-attr]


def test_build_sink_waits_in_lockstep_and_drops_in_real_time(tmp_path: Path) -> None:
    for clock, mode in (("lockstep", True), ("realtime", False)):
        sink = build_sink(load([], [f"loop.clock={clock}", "log.writer=thread"]), tmp_path / f"{clock}.mcap")
        assert sink.wait_when_full is mode
        sink.close()


def stall_writer(sink: McapSink) -> tuple[Callable[[], None], int]:
    """Hold the writer still so the hand-off fills up; the release and the next cycle number."""
    w = sink._writer
    if sink.cfg.writer == "process":
        os.kill(w.pid, signal.SIGSTOP)  # type: ignore[arg-type]
        return (lambda: os.kill(w.pid, signal.SIGCONT)), 0  # type: ignore[arg-type]
    gate, entered = threading.Event(), threading.Event()
    inner = w.lf.cycle  # type: ignore[union-attr]

    def cycle(rec: Any) -> None:
        entered.set()
        gate.wait(20.0)
        inner(rec)

    w.lf.cycle = cycle  # type: ignore[union-attr]
    sink.put(record(0))  # taken by the writer, which then waits at the gate
    entered.wait(20.0)
    return gate.set, 1


@pytest.mark.parametrize("writer, rotate", [("thread", {"rotate_mb": 0.03}),
                                            ("process", {"rotate_mb": 0.03}),
                                            ("process", {"rotate_s": 0.9, "rotate_mb": None})])
def test_rotation_finishes_each_part_and_loses_nothing(tmp_path: Path, writer: str,
                                                      rotate: dict[str, Any]) -> None:
    path = tmp_path / "rot.mcap"
    sink = McapSink(path, LogConfig(writer=writer, **rotate), diag_fields=DIAG,  # type: ignore[arg-type]
                    config_yaml="a: 1\n")
    for k in range(3000):
        sink.put(record(k))
    sink.close()
    parts = sorted(tmp_path.glob("rot*.mcap"), key=lambda p: (len(p.name), p.name))
    assert len(parts) >= 3 and sink.stats().parts == len(parts)
    seqs: list[int] = []
    for i, p in enumerate(parts):
        assert p.name == ("rot.mcap" if i == 0 else f"rot.{i}.mcap")
        with open(p, "rb") as f:
            r = make_reader(f)
            meta = {m.name: m.metadata for m in r.iter_metadata()}
        assert meta["run"]["part"] == str(i) and meta["config"]["yaml"] == "a: 1\n"
        seqs += [d["tick_seq"] for _, d in read_back(p)["/agc/cycle"]]
    assert seqs == list(range(3000))


@pytest.mark.parametrize("writer", WRITERS)
def test_diag_keys_are_learnt_from_the_first_record(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "learn.mcap"
    sink = McapSink(path, LogConfig(writer=writer))  # type: ignore[arg-type]
    for k in range(20):
        sink.put(record(k))
    sink.close()
    (msg, d), *_ = read_back(path)["/agc/cycle"]
    assert [k for k in d if k.startswith("diag_")] == [f"diag_{k}" for k in DIAG]


@pytest.mark.parametrize("writer", WRITERS)
def test_put_never_raises_and_is_ignored_after_close(tmp_path: Path, writer: str) -> None:
    path = tmp_path / "odd.mcap"
    sink = McapSink(path, LogConfig(writer=writer), diag_fields=DIAG)  # type: ignore[arg-type]
    odd = dataclasses.replace(record(1), tick=Tick(2**70, 1e-3, 1e-3))  # fits no int64 slot
    for rec in (record(0), odd, record(2)):
        sink.put(rec)
    sink.close()
    sink.put(record(3))
    sink.put_frame(0.0, 0x181, b"\x00", False)
    seqs = [d["tick_seq"] for _, d in read_back(path)["/agc/cycle"]]
    assert seqs[0] == 0 and seqs[-1] == 2 and 3 not in seqs


@pytest.mark.parametrize("writer", WRITERS)
def test_an_unwritable_path_is_a_clear_error(tmp_path: Path, writer: str) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OSError):
        McapSink(blocker / "x.mcap", LogConfig(writer=writer))  # type: ignore[arg-type]
    cfg = load([], ["loop.clock=lockstep", f"log.writer={writer}"])
    with pytest.raises(ConfigError, match="log.path"):
        build_sink(cfg, blocker / "y.mcap")


def test_build_sink_names_the_file_after_the_start_time(tmp_path: Path) -> None:
    cfg = load([], ["loop.clock=lockstep", "controller.kind=pid", f"log.dir={tmp_path / 'logs'}"])
    sink = build_sink(cfg)
    sink.put(record(0))
    sink.close()
    (f,) = (tmp_path / "logs").glob("agc-*.mcap")
    assert len(f.stem) == len("agc-20260101-120000")
    with open(f, "rb") as fh:
        run = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}["run"]
    assert run["controller"] == "pid" and run["seed"] == "1" and run["clock"] == "lockstep"
    assert run["diag_fields"].split(",")[0] == "e" and run["git_describe"]
    with pytest.raises(ConfigError, match="log.queue_size"):
        build_sink(load([], ["log.queue_size=3"]))
    with pytest.raises(ConfigError, match="log.writr"):
        build_sink(load([], ["log.writr=thread"]))


# ---- crash survival ------------------------------------------------------------------------------
def start_writer(path: Path, writer: str) -> tuple[subprocess.Popen[str], int | None]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "tests.replay.logkit", str(path), writer],
                            stdout=subprocess.PIPE, text=True, env=env)
    child = None
    if writer == "process":
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line.startswith("writer "), line
        child = int(line.split()[1])
    return proc, child


def stop(proc: subprocess.Popen[str]) -> None:
    proc.kill()
    proc.wait(timeout=20)
    proc.stdout.close()  # type: ignore[union-attr]


def flushed_after(proc: subprocess.Popen[str], n_flushes: int) -> int:
    """Read the helper's reports until ``n_flushes`` flushes happened; the last count."""
    last = 0
    for _ in range(n_flushes):
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line.startswith("flushed "), line
        last = int(line.split()[1])
    return last


def recovered_seqs(path: Path, tmp_path: Path) -> list[int]:
    out = tmp_path / "recovered.mcap"
    rep = recover(path, out)
    assert rep.kept["/agc/cycle"] > 0
    assert doctor(out).ok, doctor(out).text()
    return [d["tick_seq"] for _, d in read_back(out)["/agc/cycle"]]


@pytest.mark.parametrize("victim", ["thread-writer process", "writer child process"])
def test_sigkill_of_the_writer_loses_at_most_the_last_flush_interval(tmp_path: Path,
                                                                    victim: str) -> None:
    path = tmp_path / "killed.mcap"
    proc, child = start_writer(path, "thread" if victim.startswith("thread") else "process")
    try:
        flushed = flushed_after(proc, 5)
        os.kill(child if child is not None else proc.pid, signal.SIGKILL)
    finally:
        stop(proc)
    scan = LogScan(path)
    list(scan.messages())
    assert not scan.finished and scan.problems[-1].fatal
    seqs = recovered_seqs(path, tmp_path)
    assert seqs == list(range(len(seqs)))  # nothing lost in the middle
    assert len(seqs) >= flushed  # everything flushed before the kill is kept


def test_sigkill_of_the_control_process_leaves_a_finished_log(tmp_path: Path) -> None:
    """The writer child notices its stdin close and finishes the file itself."""
    path = tmp_path / "parent-killed.mcap"
    proc, child = start_writer(path, "process")
    try:
        flushed = flushed_after(proc, 3)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=20)

        def finished() -> bool:
            scan = LogScan(path)
            list(scan.messages())
            return scan.finished

        wait_until(finished)
    finally:
        stop(proc)
    rep = doctor(path)
    assert rep.ok, rep.text()
    seqs = [d["tick_seq"] for _, d in read_back(path)["/agc/cycle"]]
    assert seqs == list(range(len(seqs))) and len(seqs) >= flushed
