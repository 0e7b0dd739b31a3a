"""``agc-log export --can``: the logged CAN frames through python-can's writers, read back by
python-can's ``can.LogReader`` (an independent reader) and played by ``can.player`` onto a
virtual bus where a listener receives every one."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import can
import pytest
from click.testing import CliRunner

from agc_rt.cli import agc_log, agc_run
from agc_rt.datalog.logfile import FRAME_TOPIC
from agc_rt.datalog.reader import LogScan, decode_frame

SITE = "configs/site/simulated-can.yaml"
#: per format: does it keep the direction, and its time resolution [s]
FORMATS = {".asc": (True, 1e-6), ".blf": (True, 1e-6), ".log": (True, 1e-6),
           ".trc": (True, 1e-6), ".csv": (False, 1e-6)}


@pytest.fixture(scope="module")
def can_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 60-cycle lockstep run over the simulated CAN bus with its frames logged."""
    path = tmp_path_factory.mktemp("export") / "run.mcap"
    result = CliRunner().invoke(agc_run, ["-c", SITE, "--clock", "lockstep", "--duration", "0.06",
                                          "--set", "hardware.bus.channel=export-test",
                                          "--set", "control.enabled=false",
                                          "--log", str(path), "-q"])
    assert result.exit_code == 0, result.output
    return path


def logged(path: Path) -> list[tuple[float, int, bytes, bool]]:
    """The log's frames with their own times, in the order of those times (as exported)."""
    with LogScan(path) as scan:
        frames = [(f.stamp, f.can_id, f.data, f.is_tx)
                  for f in (decode_frame(m.data) for m in scan.messages()
                            if scan.topic(m.channel_id) == FRAME_TOPIC)]
    return sorted(frames, key=lambda f: f[0])


@pytest.mark.parametrize("suffix", sorted(FORMATS))
def test_export_reads_back_frame_for_frame(can_log: Path, tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"frames{suffix}"
    result = CliRunner().invoke(agc_log, ["export", str(can_log), "--can", str(out)])
    assert result.exit_code == 0, result.output
    want = logged(can_log)
    assert len(want) > 5 * 60  # SYNC, RPDO, 3 TPDOs per cycle, heartbeats
    assert f"wrote {len(want)} CAN frames" in result.output
    got = list(can.LogReader(str(out)))
    assert len(got) == len(want)
    keeps_direction, resolution = FORMATS[suffix]
    for (t, can_id, data, is_tx), msg in zip(want, got):
        assert (msg.arbitration_id, bytes(msg.data), msg.is_extended_id) == (can_id, data, False)
        if keeps_direction:
            assert msg.is_rx is (not is_tx)
    # relative times survive every format (some write times relative to the first frame)
    for (t, *_), msg in zip(want, got):
        assert abs((msg.timestamp - got[0].timestamp) - (t - want[0][0])) <= resolution + 1e-9


def test_export_refuses_an_unknown_suffix(can_log: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(agc_log, ["export", str(can_log), "--can", str(tmp_path / "x.txt")])
    assert result.exit_code != 0 and "one of .asc, .blf, .log, .trc, .csv" in result.output
    assert not (tmp_path / "x.txt").exists()


def test_can_player_plays_the_export_onto_a_bus(can_log: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from can import player

    out = tmp_path / "frames.blf"
    assert CliRunner().invoke(agc_log, ["export", str(can_log), "--can", str(out)]).exit_code == 0
    want = logged(can_log)
    channel = f"player-{tmp_path.name}"
    listener = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        monkeypatch.setattr(sys, "argv", ["can.player", "-i", "virtual", "-c", channel,
                                          "--ignore-timestamps", "-g", "0", str(out)])
        done = threading.Event()

        def play() -> None:
            try:
                player.main()
            finally:
                done.set()

        threading.Thread(target=play, daemon=True).start()
        got = []
        while len(got) < len(want):
            msg = listener.recv(10.0)
            if msg is None:
                break
            got.append(msg)
        assert done.wait(10.0)
    finally:
        listener.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(i, d) for _, i, d, _ in want]
