"""The click layers: agc-run's options reach the daemon, its exit codes; agc-ctl's parsing and
exit codes. The daemon itself is patched out where only parsing is under test (uvicorn style)."""

from __future__ import annotations

from pathlib import Path
from typing import Any
from unittest import mock

import click
import pytest
from click.testing import CliRunner

from agc_rt.cli import agc_run
from agc_rt.ctl import format_status, parse_position
from agc_rt.ctl import main as agc_ctl
from agc_rt.daemon import service as daemon


def run(*args: str) -> click.testing.Result:
    """agc-run on the in-process simulated mill (the CAN default is tested in tests/hil)."""
    return CliRunner().invoke(agc_run, ["--set", "hardware.kind=sim", *args])


def test_options_reach_the_daemon_as_config() -> None:
    with mock.patch.object(daemon, "serve", side_effect=SystemExit(0)) as serve:
        result = run("--clock", "lockstep", "--controller", "pid", "--duration", "2.5",
                     "--set", "control.autostart=false", "--set", "loop.rt.priority=70",
                     "--no-log")
    assert result.exit_code == 0
    cfg = serve.call_args.args[0]
    assert (cfg.loop.clock, cfg.loop.duration, cfg.kind("controller")) == ("lockstep", 2.5, "pid")
    assert cfg.control.autostart is False and cfg.loop.rt.priority == 70
    assert serve.call_args.kwargs["log_path"] is None


def test_exit_codes_clean_stop_and_trip(tmp_path: Path) -> None:
    ok = run("--clock", "lockstep", "--duration", "0.2", "--no-log", "-q")
    assert ok.exit_code == 0, ok.output
    trip = run("--clock", "lockstep", "--duration", "1", "--no-log",
               "--set", "hardware.sim.sensor_faults=[{signal: x, value: nan, start: 0.1}]")
    assert trip.exit_code == 1
    assert "TRIP at 0.100 s: non-finite measurement x=nan" in trip.stdout


@pytest.mark.parametrize(("sets", "message"), [
    (("loop.rt.priority=120",), "loop.rt.priority: must be within [1, 99], got 120"),
    (("loop.rt.gc=off",), "loop.rt.gc: must be one of ['default', 'freeze', 'manual']"),
    (("control.poll_every=0",), "control.poll_every: must be > 0 s"),
    (("safety.max_stall=-1",), "safety.max_stall: must be >= 0 s"),
    (("loop.pacer=hardware",), "loop.pacer: hardware kind 'sim' has no kernel-timed SYNC"),
])
def test_bad_daemon_settings_exit_3_naming_the_key(sets: tuple[str, ...], message: str) -> None:
    # no control socket: the default path is shared by every agc-run on the host
    args = ["--clock", "realtime" if "pacer" in sets[0] else "lockstep", "--no-log", "--duration",
            "0.1", "--set", "control.enabled=false"]
    for s in sets:
        args += ["--set", s]
    result = run(*args)
    assert result.exit_code == 3
    assert result.stderr.strip() == f"agc-run: error: {message}" or message in result.stderr


def test_a_control_socket_that_cannot_be_made_exits_3(tmp_path: Path) -> None:
    blocker = tmp_path / "agc.sock"
    blocker.write_text("a file where the socket should go")
    result = run("--clock", "lockstep", "--no-log", "--duration", "0.1",
                 "--set", "control.enabled=true", "--set", f"control.socket={blocker}")
    assert result.exit_code == 3
    assert "control.socket:" in result.stderr and "is not a socket" in result.stderr
    assert "Traceback" not in result.output


@pytest.mark.parametrize(("text", "metres"), [
    ("82.1mm", 0.0821), ("82100um", 0.0821), ("82100µm", 0.0821), ("0.0821", 0.0821),
    ("0.0821m", 0.0821), (" 8.21e1 mm", 0.0821), ("+.5mm", 0.0005),
])
def test_positions_take_units(text: str, metres: float) -> None:
    assert parse_position(text) == pytest.approx(metres, rel=1e-12)


@pytest.mark.parametrize("text", ["82,1mm", "82.1 inch", "mm", "", "1e", "nan", "inf"])
def test_bad_positions_are_usage_errors(text: str) -> None:
    result = CliRunner().invoke(agc_ctl, ["--socket", "/nonexistent.sock", "move", text])
    assert result.exit_code == 2
    assert "expected a number with an optional unit m, mm or um" in result.stderr


def test_no_daemon_is_exit_3(tmp_path: Path) -> None:
    result = CliRunner().invoke(agc_ctl, ["--socket", str(tmp_path / "none.sock"), "status"])
    assert result.exit_code == 3
    assert result.stderr.strip() == f"agc-ctl: no agc-run control socket at {tmp_path / 'none.sock'}"


def test_status_format_shows_state_position_error_trip_and_counters() -> None:
    status: dict[str, Any] = {
        "state": "tripped", "t": 12.5, "controller": "pid", "x": 0.0821, "x_ref": 0.08209,
        "error": 1.0e-5, "omega": 0.0, "p_a": 1.2e7, "p_b": 1.0e6, "drive": "OPERATION_ENABLED",
        "drive_enabled": True, "move": None,
        "trip": {"rule": "position", "reaction": "zero_speed", "reason": "position 0.1001 m ...",
                 "t": 12.1},
        "counters": {"cycles": 12000, "missed": 120, "overruns": 30, "holds": 1, "trips": 1},
    }
    text = format_status(status)
    assert "state     tripped   controller pid" in text
    assert "position  82.1000 mm   set-point 82.0900 mm   error +10.00 um" in text
    assert "TRIP      position 0.1001 m ...  [position, zero_speed] at t=12.100 s" in text
    assert "missed 120 (0.99 %)" in text and "pressure  12.000 / 1.000 MPa" in text


def test_a_site_directory_that_is_not_there_is_a_usage_error(tmp_path: Path) -> None:
    """--config-dir (or AGC_CONFIG_DIR) naming no folder, a typo, was taken without a word and
    the shipped files served instead; the default /etc/agc may be absent (a laptop)."""
    missing = tmp_path / "etc-agcc"
    for result in (run("--check", "--config-dir", str(missing)),
                   CliRunner().invoke(agc_run, ["--check"], env={"AGC_CONFIG_DIR": str(missing)})):
        assert result.exit_code == 2, result.output
        assert f"Directory '{missing}' does not exist" in result.output
