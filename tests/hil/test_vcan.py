"""Across processes on socketcan vcan0: ``agc-sim`` serves the mill, ``agc-run --clock lockstep``
drives it. Needs a vcan0 interface and AGC_TEST_VCAN=1 (modprobe vcan; ip link add dev vcan0
type vcan; ip link set up vcan0)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HAVE_VCAN = Path("/sys/class/net/vcan0").exists()
pytestmark = [
    pytest.mark.vcan,
    pytest.mark.skipif(os.environ.get("AGC_TEST_VCAN") != "1",
                       reason="vcan tests are off: set AGC_TEST_VCAN=1 on a machine with vcan0"),
    pytest.mark.skipif(not HAVE_VCAN, reason="no socketcan vcan0 interface on this machine "
                                              "(modprobe vcan; ip link add dev vcan0 type vcan)"),
]


def test_agc_run_lockstep_against_agc_sim_on_vcan0(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sim = subprocess.Popen([sys.executable, "-m", "sim_backend.cli", "--interface", "socketcan",
                            "--channel", "vcan0", "--duration", "60"], cwd=ROOT, env=env,
                           stderr=subprocess.PIPE, text=True)
    try:
        assert sim.stderr is not None
        assert "serving" in sim.stderr.readline()  # the mill is listening
        summary = tmp_path / "summary.json"
        run = subprocess.run(
            [sys.executable, "-c", "from agc_rt.cli import agc_run; agc_run()",
             "-c", "configs/site/simulated-can.yaml", "--set", "hardware.simulate=false",
             "--set", "hardware.bus.interface=socketcan", "--set", "hardware.bus.channel=vcan0",
             "--clock", "lockstep", "--duration", "0.5", "--no-log", "--summary", str(summary)],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        assert '"trips": []' in summary.read_text()
    finally:
        sim.terminate()
        sim.wait(10)
