"""agc-log on whole, truncated, corrupted and foreign files: the right figures, and for damage a
clear one-line message and exit code from every command, never a traceback."""

from __future__ import annotations

import csv
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader

from agc_rt.cli import agc_log, agc_replay
from agc_rt.datalog.logtools import cat, doctor, export, info, recover
from agc_rt.datalog.mcap_sink import McapSink
from agc_rt.datalog.options import LogConfig
from agc_rt.datalog.reader import LogScan
from agc_rt.datalog.schema import LogFormatError
from tests.replay.logkit import DIAG, record, rewrite

GOLDEN_PID = Path(__file__).resolve().parents[2] / "replay" / "golden" / "step-10um-pid.mcap"

N = 1200
#: the logged cycle numbers: the loop skipped seq 600 and 601 (an overrun of 2 periods)
SEQS = list(range(600)) + list(range(602, N + 2))


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "run.mcap"
    sink = McapSink(path, LogConfig(writer="thread", chunk_size=4096), diag_fields=DIAG,
                    config_yaml="controller: {kind: pid}\n", meta={"controller": "pid"})
    sink.event(0.0, "lifecycle", "active")
    for k in SEQS:
        sink.put(record(k, missed=2 if k == 602 else 0))
    sink.put_frame(0.5, 0x701, b"\x05", False)
    sink.event(1.2, "lifecycle", "stopped")
    sink.close()
    return path


def cut(src: Path, dst: Path, n_bytes: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n_bytes])
    return dst


def test_info_counts_channels_and_duration(log: Path) -> None:
    i = info(log)
    counts = {c.topic: c.messages for c in i.channels}
    assert counts == {"/agc/cycle": N, "/agc/events": 2, "/agc/log": 2, "/can/frames": 1}
    assert i.finished and i.damage is None
    assert i.duration_s == pytest.approx(SEQS[-1] * 1e-3, abs=1e-9)
    assert i.config_yaml == "controller: {kind: pid}\n"
    assert "controller=pid" in i.text() and "config:" in i.text()


def test_cat_filters_topics_and_time(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "cat.jsonl"
    with open(out, "w") as f:
        n = cat(log, ["/agc/cycle"], start=0.1, end=0.2, out=f)
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert n == len(lines) == 100
    assert {x["topic"] for x in lines} == {"/agc/cycle"}
    assert [x["data"]["tick_seq"] for x in lines] == list(range(100, 200))
    epoch = int(info(log).metadata["run"]["log_time_epoch_ns"])
    assert lines[0]["log_time"] == epoch + 100_000_000  # stored on the Unix epoch


def test_doctor_passes_a_whole_log_and_counts_overruns_apart_from_gaps(log: Path) -> None:
    rep = doctor(log)
    assert rep.ok, rep.text()
    assert rep.cycles == N and rep.gaps == 0 and rep.missed == 2


def test_doctor_finds_sequence_gaps_and_schema_violations(log: Path, tmp_path: Path) -> None:
    bad = rewrite(log, tmp_path / "bad.mcap", skip_seq={300, 301, 302},
                  patch={700: {"meas_x": "x"}, 701: {"verdict": 9}})
    rep = doctor(bad)
    assert not rep.ok and rep.gaps == 3
    assert str(bad) in rep.text()
    text = rep.text().replace(str(bad), "LOG")  # the tmp path may hold any number (pytest-602)
    # the overrun at 600-601 (tick_missed 2) is no gap
    assert "3 cycle(s) missing between seq 299 and 303" in text and "602" not in text
    assert "meas_x: bad value 'x'" in text and "verdict: bad value 9" in text


def test_export_csv_and_npz_hold_the_exact_values(log: Path, tmp_path: Path) -> None:
    n, keys, note = export(log, tmp_path / "a.csv", ["tick_t", "meas_x", "meas_x_true", "verdict"])
    assert n == N and note is None
    with open(tmp_path / "a.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == keys and len(rows) == N + 1
    assert float(rows[11][1]) == record(10).meas.x  # repr text: bit-exact
    assert float(rows[-1][0]) == record(SEQS[-1]).tick.t
    assert math.isnan(float(rows[2][2]))  # odd cycles have no ground truth
    n, keys, _ = export(log, tmp_path / "a.npz")
    with np.load(tmp_path / "a.npz") as npz:
        z = {k: npz[k] for k in npz.files}
    assert set(z) == set(keys) and len(z["meas_x"]) == N
    assert z["tick_seq"].dtype.kind == "i" and z["reason"].dtype.kind == "U"
    np.testing.assert_array_equal(z["diag_u"], [record(k).diag["u"] for k in SEQS])
    with pytest.raises(Exception, match="unknown field"):
        export(log, tmp_path / "b.csv", ["meas_nope"])


def test_recover_of_a_truncated_log_keeps_every_whole_chunk(log: Path, tmp_path: Path) -> None:
    size = log.stat().st_size
    scan = LogScan(log)
    list(scan.messages())
    mid = scan.chunks[len(scan.chunks) // 2]
    truncated = cut(log, tmp_path / "t.mcap", mid.offset + 20)  # inside a chunk
    assert truncated.stat().st_size < size
    rep = recover(truncated, tmp_path / "r.mcap")
    with open(tmp_path / "r.mcap", "rb") as f:
        r = make_reader(f)  # finished and indexed: the seeking reader accepts it
        seqs = [json.loads(m.data)["tick_seq"] for _, ch, m in r.iter_messages()
                if ch.topic == "/agc/cycle"]
        meta = {m.name for m in r.iter_metadata()}
    expected = sum(c.messages for c in scan.chunks[:len(scan.chunks) // 2])
    assert len(seqs) >= expected - 3 and seqs == list(range(len(seqs)))  # -3: events share chunks
    assert {"run", "config"} <= meta and rep.kept["/agc/cycle"] == len(seqs)
    assert "truncated" in (rep.damage or "")
    assert doctor(tmp_path / "r.mcap").ok


def test_recover_refuses_a_copy_whose_cycles_cannot_be_decoded(tmp_path: Path) -> None:
    """A damaged length inside the ``run`` metadata (no CRC guards it) garbles the schema
    version: recover once copied it and exited 0 with a file no tool could decode (found by
    tests/fuzz/test_log_damage_fuzz.py)."""
    data = bytearray(GOLDEN_PID.read_bytes())
    at = data.find(b"schema_version") + len(b"schema_version") + 1  # the value length's 2nd byte
    data[at] ^= 4
    damaged = tmp_path / "d.mcap"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "r.mcap"
    with pytest.raises(LogFormatError, match="records are readable but its cycles are not"):
        recover(damaged, out)
    assert not out.exists() and not list(tmp_path.glob("r.mcap*"))
    res = CliRunner().invoke(agc_log, ["recover", str(damaged), "-o", str(out)])
    assert res.exit_code == 3 and res.stderr.count("agc-log: error: ") == 1, res.stderr
    assert recover(GOLDEN_PID, tmp_path / "ok.mcap").kept["/agc/cycle"] == 1000  # whole log: kept


def test_a_damaged_chunk_in_the_middle_is_skipped_and_reported(log: Path, tmp_path: Path) -> None:
    scan = LogScan(log)
    list(scan.messages())
    victim = scan.chunks[3]
    data = bytearray(log.read_bytes())
    data[victim.offset + 80] ^= 0xFF  # inside the compressed payload
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    rep = doctor(bad)
    assert not rep.ok and any("damaged chunk" in e for e in rep.errors)
    rec = recover(bad, tmp_path / "flip.recovered.mcap")
    assert N - 2 * victim.messages <= rec.kept["/agc/cycle"] < N


@pytest.fixture
def damaged(log: Path, tmp_path: Path) -> dict[str, Path]:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not a log at all" * 10)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    return {"truncated": cut(log, tmp_path / "trunc.mcap", log.stat().st_size // 2),
            "header only": cut(log, tmp_path / "head.mcap", 12),
            "garbage": garbage, "empty": empty, "missing": tmp_path / "nope.mcap"}


COMMANDS = [["info"], ["cat"], ["doctor"], ["recover"], ["export", "-o", "{tmp}/x.csv"]]
#: exit code and words per kind of damage and command (the readable part of a truncated file
#: is used, with a warning; a file with nothing readable is an error)
EXPECTED = {
    "truncated": {"info": (0, "truncated"), "cat": (0, "truncated"), "doctor": (1, "truncated"),
                  "recover": (0, "truncated"), "export": (0, "truncated")},
    "header only": {"info": (0, "truncated"), "cat": (0, "truncated"), "doctor": (1, "truncated"),
                    "recover": (3, "nothing readable"), "export": (3, "no /agc/cycle")},
    **{kind: {cmd[0]: (3, "error") for cmd in COMMANDS}
       for kind in ("garbage", "empty", "missing")},
}


@pytest.mark.parametrize("args", COMMANDS, ids=lambda a: a[0])
def test_every_command_gives_a_clear_message_never_a_traceback(damaged: dict[str, Path],
                                                             tmp_path: Path, args: list[str]) -> None:
    runner = CliRunner()
    for kind, path in damaged.items():
        argv = [args[0], str(path), *(a.format(tmp=tmp_path) for a in args[1:])]
        res = runner.invoke(agc_log, argv)
        assert res.exception is None or isinstance(res.exception, SystemExit), (kind, res.output)
        assert "Traceback" not in res.output
        code, words = EXPECTED[kind][args[0]]
        assert res.exit_code == code and words in res.output, (kind, args, res.output)
    res = runner.invoke(agc_replay, [str(damaged["garbage"])])
    assert res.exit_code == 3 and "not an MCAP file" in res.output


def test_cli_info_doctor_and_export_on_a_whole_log(log: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(agc_log, ["info", "--json", str(log)])
    assert res.exit_code == 0 and json.loads(res.output)["finished"] is True
    res = runner.invoke(agc_log, ["doctor", str(log)])
    assert res.exit_code == 0 and "OK" in res.output
    res = runner.invoke(agc_log, ["export", str(log), "--list"])
    assert res.exit_code == 0 and "meas_x" in res.output.split()
    res = runner.invoke(agc_log, ["cat", str(log), "--topic", "/can/frames"])
    assert res.exit_code == 0 and json.loads(res.output)["data"]["id"] == 0x701
    res = runner.invoke(agc_log, ["export", str(log)])
    assert res.exit_code == 2 and "-o/--out" in res.output
    # a typo'd topic or an empty window printed nothing and said nothing
    res = runner.invoke(agc_log, ["cat", str(log), "--topic", "/can/frame"])
    assert res.exit_code == 0 and res.stdout == ""
    assert f"warning: no topic /can/frame in {log}; it has " in res.stderr
    assert "/can/frames" in res.stderr.split("it has ")[1]
    for command in (["cat", str(log)], ["export", str(log), "-o", str(tmp_path / "x.csv")]):
        res = runner.invoke(agc_log, [*command, "--start", "2", "--end", "1"])
        assert res.exit_code == 2 and "2 is not before --end 1" in res.output, command
    # options of a cycle export with --can would be ignored: refused, nothing written
    res = runner.invoke(agc_log, ["export", str(log), "--can", str(tmp_path / "f.asc"),
                                  "-o", str(tmp_path / "x.csv"), "--fields", "meas_x"])
    assert res.exit_code == 2 and "-o/--out, --fields are for a cycle export" in res.output
    assert not (tmp_path / "f.asc").exists() and not (tmp_path / "x.csv").exists()


def test_unknown_opcodes_in_the_private_range_are_skipped(log: Path, tmp_path: Path) -> None:
    data = log.read_bytes()
    scan = LogScan(log)
    list(scan.messages())
    at = scan.chunks[0].offset
    private = struct.pack("<BQ", 0x90, 3) + b"abc"
    odd = tmp_path / "private.mcap"
    odd.write_bytes(data[:at] + private + data[at:])
    assert info(odd).channels == info(log).channels


def test_bytes_after_the_closing_magic_are_a_problem_and_recover_strips_them(
        log: Path, tmp_path: Path) -> None:
    """A file with bytes appended after its closing magic (a bad copy, a concatenation) reads
    forward well, but the mcap library and Foxglove start from the end and cannot open it:
    doctor says so (it said ok), and recover writes a copy they can."""
    tail = tmp_path / "tail.mcap"
    tail.write_bytes(log.read_bytes() + b"garbage")
    with open(tail, "rb") as f, pytest.raises(Exception):  # the end-first reader's failure
        make_reader(f).get_summary()
    rep = doctor(tail)
    assert not rep.ok
    assert any("7 byte(s) after the closing magic" in e for e in rep.errors), rep.errors
    out = tmp_path / "clean.mcap"
    recover(tail, out)
    with open(out, "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert doctor(out).ok


def test_recover_never_replaces_an_existing_file_unless_told(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "another-runs-log.mcap"
    out.write_bytes(b"the only copy")
    res = CliRunner().invoke(agc_log, ["recover", str(log), "-o", str(out)])
    assert res.exit_code == 3 and "the file exists (give another name, or --overwrite" in res.output
    assert out.read_bytes() == b"the only copy"
    res = CliRunner().invoke(agc_log, ["recover", str(log), "-o", str(out), "--overwrite"])
    assert res.exit_code == 0 and doctor(out).ok
