"""HIL across processes: ``agc-sim`` and ``agc-run`` as separate processes on python-can's
``udp_multicast`` interface, in a private network namespace with only loopback (tests/hil/netns.py),
one multicast group per test. Runs are short: lockstep where the test allows, a few seconds of
real time where it needs the wall clock."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import textwrap
import time
from pathlib import Path
from typing import IO, Any, Iterator

import pytest

from agc_rt.types import DriveState
from tests.hil.netns import PYTHON, ROOT, Netns, make_netns, multicast_group
from tests.reliability.logread import cycles_and_events

pytest.importorskip("msgpack", reason="udp_multicast needs msgpack (pip install 'python-can[multicast]')")

HIL = str(ROOT / "configs/site/hil-udp.yaml")
SIM = str(ROOT / "configs/site/simulated-can.yaml")
AGC_RUN = "from agc_rt.cli import agc_run; agc_run()"
OE = DriveState.OPERATION_ENABLED


@pytest.fixture
def ns() -> Iterator[Netns]:
    space = make_netns()
    yield space
    space.close()


@pytest.fixture
def group() -> str:
    return multicast_group()


class Peer:
    """One process in the namespace; killed at teardown if still running."""

    def __init__(self, proc: subprocess.Popen[bytes]) -> None:
        self.proc = proc

    def wait_line(self, stream: IO[bytes] | None, text: str, timeout: float = 30.0) -> str:
        assert stream is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = stream.readline().decode()
            if not line:
                raise AssertionError(f"process ended before {text!r}: {self.finish()}")
            if text in line:
                return line
        raise AssertionError(f"no {text!r} within {timeout} s")

    def finish(self, timeout: float = 60.0) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out.decode(), err.decode()


@pytest.fixture
def peers() -> Iterator[list[Peer]]:
    made: list[Peer] = []
    yield made
    for p in made:
        if p.proc.poll() is None:
            p.proc.kill()
            p.proc.communicate(timeout=10)


def start_sim(ns: Netns, peers: list[Peer], group: str, tmp: Path, *args: str) -> Peer:
    """agc-sim on ``group``, serving once it says so; its record goes to tmp/sim.csv."""
    proc = ns.popen([PYTHON, "-m", "sim_backend.cli", "-c", HIL,
                     "--set", f"hardware.bus.channel={group}", "--record", str(tmp / "sim.csv"),
                     *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    peer = Peer(proc)
    peers.append(peer)
    peer.wait_line(proc.stderr, "agc-sim: serving")
    return peer


def start_run(ns: Netns, peers: list[Peer], group: str, tmp: Path, *args: str) -> Peer:
    proc = ns.popen([PYTHON, "-c", AGC_RUN, "-c", HIL, "--set", f"hardware.bus.channel={group}",
                     "--log", str(tmp / "run.mcap"), "--summary", str(tmp / "run.json"), *args],
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    peer = Peer(proc)
    peers.append(peer)
    return peer


def sim_record(tmp: Path) -> list[dict[str, Any]]:
    with open(tmp / "sim.csv", newline="") as f:
        return [{"k": int(r["k"]), "t": float(r["t_s"]), "synced": r["synced"] == "1",
                 "drive": r["drive"], "u": float(r["u_rad_s"]), "n": float(r["n_rad_s"])}
                for r in csv.DictReader(f)]


def stop(peer: Peer) -> tuple[int, str, str]:
    peer.proc.send_signal(signal.SIGTERM)
    return peer.finish()


def test_own_frames_never_come_back_and_a_drain_empties_the_socket(ns: Netns, group: str) -> None:
    # two handles of drivers.canbus.open_bus in one process in the namespace: what A sends, B
    # gets and A does not; 400 frames A does not consume (more than the socket buffer holds
    # at once is not needed: a drain must not stop at the first one) are gone after recv(0)
    script = textwrap.dedent(f"""
        import can, json, time
        from drivers.canbus import BusConfig, open_bus
        cfg = BusConfig("udp_multicast", "{group}")
        a, b = open_bus(cfg, [0x185]), open_bus(cfg)
        for i in range(3):
            a.send(can.Message(arbitration_id=0x80 + i, data=bytes([i]), is_extended_id=False))
        got_b = [b.recv(1.0) for _ in range(3)]
        time.sleep(0.05)
        own = a.recv(0.0)
        for i in range(150):
            b.send(can.Message(arbitration_id=0x585, data=bytes(8), is_extended_id=False))
        b.send(can.Message(arbitration_id=0x185, data=b"\\x01\\x02", is_extended_id=False))
        time.sleep(0.2)
        first = a.recv(0.0)
        after = a.recv(0.0)
        print(json.dumps({{"b": [m.arbitration_id for m in got_b if m is not None],
                          "own": own is not None, "echoes": a.echoes,
                          "first": [first.arbitration_id, first.data.hex()] if first else None,
                          "after": after is not None}}))
        a.shutdown(); b.shutdown()
    """)
    out = ns.run([PYTHON, "-c", script])
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["b"] == [0x80, 0x81, 0x82]
    assert not r["own"] and r["echoes"] == 3  # A's three frames came back to A and were dropped
    assert r["first"] == [0x185, "0102"] and not r["after"]


def test_bringup_across_processes_reaches_operation_enabled(ns: Netns, peers: list[Peer],
                                                            group: str, tmp_path: Path) -> None:
    sim = start_sim(ns, peers, group, tmp_path)
    code, out, err = start_run(ns, peers, group, tmp_path, "--clock", "lockstep",
                               "--duration", "0.3", "-q").finish()
    assert code == 0, err
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["stopped_by"] == "duration" and summary["trips"] == []
    cycles, _ = cycles_and_events(tmp_path / "run.mcap")
    assert len(cycles) == 300
    assert {c["meas_drive"] for c in cycles} == {int(OE)}
    assert all(c["meas_health"] == 0 and c["meas_age"] == 0.0 for c in cycles)
    stop(sim)
    rec = sim_record(tmp_path)
    # every SYNC the master sent (300 cycles + the deactivate() ones) reached the mill once
    synced = [r for r in rec if r["synced"]]
    assert [r["k"] for r in synced] == list(range(len(synced)))
    assert all(r["drive"] == "OPERATION_ENABLED" for r in synced[:300])
    assert synced[-1]["drive"] == "SWITCH_ON_DISABLED" and abs(synced[-1]["u"]) == 0.0


def test_step_in_lockstep_across_processes_matches_the_in_process_run(
        ns: Netns, peers: list[Peer], group: str, tmp_path: Path) -> None:
    duration = "2.2"  # the S-curve runs over [1, 2] s
    sim = start_sim(ns, peers, group, tmp_path, "--scenario", "step-10um")  # its plant, too
    code, _, err = start_run(ns, peers, group, tmp_path, "--clock", "lockstep",
                             "--scenario", "step-10um", "--duration", duration, "-q").finish()
    assert code == 0, err
    stop(sim)
    local = tmp_path / "local"
    local.mkdir()
    ref = subprocess.run([PYTHON, "-c", AGC_RUN, "-c", SIM, "--clock", "lockstep",
                          "--set", f"hardware.bus.channel=xproc-{group}",
                          "--scenario", "step-10um", "--duration", duration, "-q",
                          "--log", str(local / "run.mcap")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert ref.returncode == 0, ref.stderr
    across, _ = cycles_and_events(tmp_path / "run.mcap")
    inproc, _ = cycles_and_events(local / "run.mcap")
    assert len(across) == len(inproc) == 2200
    dx = max(abs(a["meas_x"] - b["meas_x"]) for a, b in zip(across, inproc))
    assert dx <= 10e-9, f"max |x_across - x_in_process| = {dx * 1e9:.3f} nm"
    # and the step happened: the piston followed the reference by 10 um
    assert across[-1]["meas_x"] - across[0]["meas_x"] == pytest.approx(10e-6, abs=1e-6)
