"""agc-run end to end in lockstep on the in-process simulated mill (CliRunner, no subprocess)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from agc_rt import bringup
from agc_rt.cli import agc_run
from agc_rt.cycle.loop import SAFE_COMMAND
from agc_rt.types import Verdict


def invoke(*args: str) -> tuple[int, str, str]:
    """agc-run on the in-process simulated mill (the CAN default is tested in tests/hil)."""
    result = CliRunner().invoke(agc_run, ["--set", "hardware.kind=sim", *args])
    return result.exit_code, result.stdout, result.stderr


def test_step_10um_pid_summary(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    code, stdout, _ = invoke("--clock", "lockstep", "--scenario", "step-10um", "--controller", "pid",
                             "--duration", "4", "--no-log", "--summary", str(out))
    assert code == 0, stdout
    s = json.loads(out.read_text())
    assert s["scenario"] == "step-10um" and s["controller"] == "pid" and s["cycles"] == 4000
    assert s["trips"] == [] and s["missed_cycles"] == 0
    # measured 0.66 / 0.35 um (the prototype of docs/controls.md 2.8: 0.66 / 0.34): bound ~2x
    assert 0.1 < s["max_abs_error_um"] < 1.4
    assert s["rms_error_um"] < 0.7
    assert s["p99_7_abs_error_um"] <= s["max_abs_error_um"]
    assert s["settling_time_s"] is not None and s["settling_time_s"] < 1.0
    assert "max |e|" in stdout and "steady-state window" in stdout


def test_flow_feed_forward_is_what_makes_pid_track_the_sine(cfg_factory) -> None:
    trad = bringup.run_lockstep(cfg_factory("paper-sine", "controller.kind=pid", "controller.k_ff=0",
                                            "loop.duration=4"))
    ff = bringup.run_lockstep(cfg_factory("paper-sine", "controller.kind=pid", "controller.k_ff=1",
                                          "loop.duration=4"))
    # measured over [2, 4] s: 10 um without feed-forward, 0.4 um with it
    assert trad.summary["max_abs_error_um"] > 5.0
    assert ff.summary["max_abs_error_um"] < 1.5
    assert ff.summary["rms_error_um"] < 0.5


def test_nan_sensor_trips_to_zero_speed_with_the_reason(tmp_path: Path, cfg_factory) -> None:
    out = tmp_path / "s.json"
    code, stdout, stderr = invoke(
        "--clock", "lockstep", "--scenario", "step-10um", "--no-log", "--summary", str(out),
        "--set", "hardware.sensor_faults=[{signal: p_a, value: nan, start: 1.5}]")
    assert code == 1
    s = json.loads(out.read_text())
    assert s["stopped_by"] == "trip"
    assert s["trips"] == [{"t": pytest.approx(1.5), "reason": "non-finite measurement p_a=nan"}]
    assert "Traceback" not in stdout + stderr and "TRIP at 1.500 s" in stdout
    outcome = bringup.run_lockstep(cfg_factory(
        "step-10um", "hardware.sensor_faults=[{signal: x, value: nan, start: 0.2}]"))
    last = outcome.records[-1]
    assert last.verdict is Verdict.TRIP and last.applied == SAFE_COMMAND
    assert outcome.records[-2].verdict is Verdict.OK and len(outcome.records) == 201


def test_malformed_config_exits_3_with_one_line_naming_the_key(tmp_path: Path) -> None:
    code, _, stderr = invoke("--clock", "lockstep", "--set", "plant.Kss=3")
    assert code == 3
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("agc-run: error: plant.Kss: unknown key")
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: {kind: pid, wc: fast}\n")
    code, _, stderr = invoke("--check", "-c", str(bad))
    assert code == 3 and "controller.wc: expected a number, got 'fast'" in stderr
    code, _, stderr = invoke("--check", "--controller", "nope")
    assert code == 3 and "controller.kind: unknown kind 'nope'" in stderr


def test_check_prints_the_resolved_config() -> None:
    code, stdout, _ = invoke("--check", "--scenario", "step-50um", "--controller", "pid",
                             "--set", "controller.wc=30")
    assert code == 0
    assert "wc: 30" in stdout and "Ks: 1500000000.0" in stdout and "kind: scurve" in stdout
