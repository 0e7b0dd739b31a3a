"""HIL across processes: ``agc-sim`` and ``agc-run`` as separate processes on python-can's
``udp_multicast`` interface, in a private network namespace with only loopback (tests/hil/netns.py),
one multicast group per test. Runs are short: lockstep where the test allows, a few seconds of
real time where it needs the wall clock."""

from __future__ import annotations

import csv
import json
import shutil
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

#: timing is the subject: run alone after the parallel suite (README), not beside a busy worker
pytestmark = pytest.mark.realtime

# udp_multicast needs msgpack, which the test extra installs (agc_rt[hil]): a missing one is a
# broken install, to fail on; a silent skip once left this phase green with 8 of its 17 tests
import msgpack  # noqa: E402,F401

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
        self.serving = ""  #: agc-sim's "serving" line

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
            p.proc.wait(timeout=10)
        for stream in (p.proc.stdout, p.proc.stderr):
            if stream is not None:
                stream.close()


def _fifo(priority: int) -> list[str]:
    """``chrt -f PRIORITY`` where the host allows SCHED_FIFO, else nothing: for the wire
    listener, which stands in for a bus analyser (hardware of its own). agc-sim and agc-run take
    their priorities themselves (agc-sim ``--priority``, 60; agc-run ``loop.rt``, 50, for its
    loop and bus timing threads), as they do on a stand."""
    chrt = shutil.which("chrt")
    if chrt is None or subprocess.run([chrt, "-f", str(priority), "true"],
                                      capture_output=True).returncode:
        return []
    return [chrt, "-f", str(priority)]


def start_sim(ns: Netns, peers: list[Peer], group: str, tmp: Path, *args: str) -> Peer:
    """agc-sim on ``group``, serving once it says so; its record goes to tmp/sim.csv."""
    proc = ns.popen([PYTHON, "-m", "sim_backend.cli", "-c", HIL,
                     "--set", f"hardware.bus.channel={group}", "--record", str(tmp / "sim.csv"),
                     *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    peer = Peer(proc)
    peers.append(peer)
    peer.serving = peer.wait_line(proc.stderr, "agc-sim: serving")
    return peer


def start_run(ns: Netns, peers: list[Peer], group: str, tmp: Path, *args: str) -> Peer:
    proc = ns.popen([PYTHON, "-c", AGC_RUN, "-c", HIL,
                     "--set", f"hardware.bus.channel={group}", "--log", str(tmp / "run.mcap"), "--summary", str(tmp / "run.json"), *args],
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


WIRE = textwrap.dedent("""
    import can, sys
    from drivers.canbus import BusConfig, open_bus
    bus = open_bus(BusConfig("udp_multicast", sys.argv[1]))
    print("listening", flush=True)
    with open(sys.argv[2], "w") as f:
        while True:
            m = bus.recv(0.5)
            if m is not None:
                f.write(f"{m.timestamp:.6f} {m.arbitration_id:03X} {m.data.hex()}\\n")
                f.flush()
""")


def start_wire(ns: Netns, peers: list[Peer], group: str, path: Path) -> Peer:
    """A listener in the namespace writing every frame on ``group`` (time, id, data) to ``path``."""
    proc = ns.popen([*_fifo(60), PYTHON, "-c", WIRE, group, str(path)], stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE)
    peer = Peer(proc)
    peers.append(peer)
    peer.wait_line(proc.stdout, "listening")
    return peer


def wire(path: Path) -> list[tuple[float, int, str]]:
    out = []
    for line in path.read_text().splitlines():
        t, cob, data = (line.split() + [""])[:3]
        out.append((float(t), int(cob, 16), data))
    return out


# real time on a shared 2-core CI host: 250 Hz with a 3.5 ms SYNC window, and watchdog timeouts
# of 100 ms, so that host stalls do not trip the run; what is tested is the link's behaviour
SLOW_RT = ["--clock", "realtime", "--controller", "pid", "--set", "loop.rate_hz=250",
           "--set", "hardware.master.sync_window_us=3500",
           "--set", "hardware.drive.master_heartbeat_timeout_ms=100",
           "--set", "hardware.nodes.drive.heartbeat_timeout_ms=100",
           "--set", "hardware.nodes.encoder.heartbeat_timeout_ms=100",
           "--set", "hardware.nodes.pressure.heartbeat_timeout_ms=100",
           "--set", "safety.max_stale_cycles=10",
           # the tuned PID (wc 200, for 1 kHz) is unstable at 250 Hz over CAN: a synchronous
           # RPDO applies at the next SYNC, 1-2 periods (4-8 ms) of loop delay; at wc 120 it
           # holds, so the following-error rule (50 um) stays on as a real closed-loop check
           "--set", "controller.wc=120"]


#: a real-time agc-run opens the host's default control socket unless told otherwise
NO_SOCKET = ["--set", "control.enabled=false"]


def status(sock: Path) -> dict[str, Any]:
    from agc_rt.daemon.control_socket import request

    return request(sock, {"cmd": "status"})["status"]  # type: ignore[no-any-return]


def command(sock: Path, cmd: str) -> dict[str, Any]:
    from agc_rt.daemon.control_socket import request

    reply = request(sock, {"cmd": cmd})
    assert reply.get("ok"), reply
    return reply


def wait_state(sock: Path, state: str, timeout: float = 20.0, starting: bool = False
               ) -> dict[str, Any]:
    """Poll the status until ``state``. ``starting``: agc-run has just been started; its socket
    exists from the start, but the loop's housekeeping answers it only once bring-up is done
    (docs/daemon.md), which on a busy host takes longer than one request's 5 s."""
    from agc_rt.daemon.control_socket import ControlClientError

    deadline = time.monotonic() + timeout
    s: dict[str, Any] = {}
    while time.monotonic() < deadline:
        try:
            s = status(sock)
        except ControlClientError:
            if not starting:
                raise
            continue
        if s["state"] == state:
            return s
        time.sleep(0.01)
    raise AssertionError(f"not {state} within {timeout} s: {s}")


@pytest.mark.slow
def test_twenty_stop_start_and_reset_start_cycles_never_trip_a_healthy_drive(
        ns: Netns, peers: list[Peer], group: str, tmp_path: Path) -> None:
    sock = tmp_path / "control.sock"
    listener = start_wire(ns, peers, group, tmp_path / "wire.txt")
    sim = start_sim(ns, peers, group, tmp_path, "--clock", "wall")
    run = start_run(ns, peers, group, tmp_path, *SLOW_RT, "--set", "control.enabled=true",
                    "--set", f"control.socket={sock}", "--set", "loop.status_every=0")
    deadline = time.monotonic() + 30
    while not sock.exists() and run.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sock.exists(), f"agc-run did not open its control socket: {run.finish()}"
    wait_state(sock, "active", timeout=60.0, starting=True)
    for _ in range(20):
        command(sock, "stop")
        wait_state(sock, "configured")
        command(sock, "start")
        assert status(sock)["state"] == "active"
    for _ in range(20):
        sim.proc.send_signal(signal.SIGUSR1)  # the drive faults: EMCY, FAULT; the master trips
        tripped = wait_state(sock, "tripped")
        assert tripped["trip"]["rule"] in ("emcy", "drive_fault"), tripped["trip"]
        command(sock, "reset")  # the drive's fault reset: the bit-7 edge over the next cycles
        deadline = time.monotonic() + 10
        while status(sock)["drive"] == "FAULT" and time.monotonic() < deadline:
            time.sleep(0.01)  # start waits for the drive to leave FAULT (docs/daemon.md)
        command(sock, "start")  # the enable walk, through the cycle
        assert status(sock)["state"] == "active"
    time.sleep(0.2)
    final = status(sock)
    run.proc.send_signal(signal.SIGTERM)
    code, _, err = run.finish()
    stop(sim)
    listener.proc.kill()
    listener.finish()
    assert final["state"] == "active", final
    summary = json.loads((tmp_path / "run.json").read_text())
    rules = [t["reason"] for t in summary["trips"]]
    assert len(rules) == 20 and all("EMCY 0x2310" in r or "FAULT" in r for r in rules), rules
    frames = wire(tmp_path / "wire.txt")
    first_sync = next(i for i, f in enumerate(frames) if f[1] == 0x080)
    sdo = [f for f in frames[first_sync:] if 0x600 <= f[1] <= 0x67F]
    assert sdo == [], f"SDO requests on the control thread after the first SYNC: {sdo[:5]}"
    # the master heartbeat never paused while the loop stopped, started and reset
    hb = [t for t, cob, _ in frames if cob == 0x701]
    gaps = sorted(b - a for a, b in zip(hb, hb[1:]))
    print(f"master heartbeats {len(hb)}: gap p50 {gaps[len(gaps) // 2] * 1e3:.1f} ms, "
          f"max {gaps[-1] * 1e3:.1f} ms; run {summary['cycles']} cycles, "
          f"missed {summary['missed_cycles']}")


def wait_active(run: Peer, t_min: float) -> None:
    """Read agc-run's status lines until it reports ACTIVE at loop time >= ``t_min``."""
    assert run.proc.stderr is not None
    while True:
        line = run.wait_line(run.proc.stderr, "agc-run: t=")
        assert "TRIPPED" not in line, line
        if "ACTIVE" in line and float(line.split("t=")[1].split("s")[0]) >= t_min:
            return


#: paced by the SYNC of a producer (docs/can.md 8); lost after 15 periods (60 ms), before the
#: heartbeat consumers (100 ms) and the stale-data limit notice a dead producer
PACED_BY = {"periodic": [],
            "master": ["--set", "loop.pacer=hardware", "--set", "hardware.sync.producer=master",
                       "--set", "hardware.sync.lost_periods=15"],
            "node": ["--set", "loop.pacer=hardware", "--set", "hardware.sync.producer=node",
                     "--set", "hardware.sync.lost_periods=15"]}


@pytest.mark.parametrize("producer", ["master", "node"])
def test_cycles_paced_by_the_sync_across_processes(ns: Netns, peers: list[Peer], group: str,
                                                   tmp_path: Path, producer: str) -> None:
    from agc_rt.types import Health

    sim = start_sim(ns, peers, group, tmp_path, "--clock", "wall")
    # a healthy run: the SYNC counts as lost only after 200 ms (a loaded host starves the
    # producer thread for tens of ms; the killed-producer test below keeps 60 ms)
    code, _, err = start_run(ns, peers, group, tmp_path, *SLOW_RT, *NO_SOCKET, *PACED_BY[producer],
                             "--set", "hardware.sync.lost_periods=50",
                             "--duration", "2", "-q").finish()
    _, _, sim_err = stop(sim)
    assert code == 0, err
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["stopped_by"] == "duration" and summary["trips"] == [], summary["trips"]
    link = summary["link"]
    cycles, events = cycles_and_events(tmp_path / "run.mcap")
    # both took their real-time priorities themselves (the devices' above the controller's),
    # where the host has them to give
    setup = [e.message for e in events if e.kind == "rt"]
    if _fifo(1):
        assert "(clock wall, SCHED_FIFO 60)" in sim.serving, sim.serving
        assert "scheduling: SCHED_FIFO 50" in setup, setup
    else:
        print(f"no SCHED_FIFO on this host: {sim.serving.strip()}; agc-run: {setup}")
    assert {c["meas_drive"] for c in cycles} == {int(OE)}
    assert not any(c["meas_health"] & int(Health.SYNC_LOST) for c in cycles)
    rec = [r for r in sim_record(tmp_path) if r["synced"]]
    assert [r["k"] for r in rec] == list(range(len(rec)))  # every SYNC reached the mill once
    if producer == "node":
        # the drive produced every SYNC the mill acted on; the master sent none
        assert link["sync_producer"] == "node drive"
        assert f"stopped after {len(rec)} SYNCs ({len(rec)} produced here)" in sim_err, sim_err
    else:
        assert link["sync_producer"] == "master (thread)" and "produced here" not in sim_err
    # each cycle of the master woke on one SYNC, or on none within the pacer's timeout
    assert link["cycles"] == link["syncs"] - link["superseded"] + link["timeouts"] + 1, link
    print(f"SYNC from {link['sync_producer']}: {len(cycles)} cycles, missed "
          f"{summary['missed_cycles']}; SYNC period {link['period_us']}; SYNC -> last TPDO "
          f"{link['sync_to_last_tpdo_us']} (us)")


@pytest.mark.parametrize("pacer", ["periodic", "node"])
def test_killed_sim_trips_the_master_to_a_safe_state(ns: Netns, peers: list[Peer], group: str,
                                                      tmp_path: Path, pacer: str) -> None:
    from agc_rt.types import Health

    sim = start_sim(ns, peers, group, tmp_path, "--clock", "wall")
    run = start_run(ns, peers, group, tmp_path, *SLOW_RT, *NO_SOCKET, *PACED_BY[pacer],
                    "--duration", "3",
                    "--set", "loop.status_every=0.2",
                    "--set", "loop.on_trip=wait")  # keep cycling (and logging) after the trip
    wait_active(run, 0.4)
    sim.proc.kill()
    sim.proc.communicate(timeout=10)
    code, _, err = run.finish()
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["trips"] and code != 0, (code, summary["trips"])
    if pacer == "node":  # the SYNC producer died with it: the first thing the master notices
        assert summary["trips"][0]["reason"].startswith("SYNC lost"), summary["trips"]
    cycles, events = cycles_and_events(tmp_path / "run.mcap")
    # the dead drive's shutdown gave up once the drive had been silent for its heartbeat
    # consumer time (100 ms = 25 cycles here), not after hardware.deactivate_cycles (500 = 2 s)
    said = [e.message for e in events if "while stopping it" in e.message]
    assert said and "no answer for 25 cycles" in said[0], [e.message for e in events]
    t_trip = next(e.t for e in events if e.kind == "trip")
    first = next(c for c in cycles if c["tick_t"] >= t_trip)
    after = cycles[cycles.index(first):]
    # from the trip on: zero speed, the drive no longer enabled
    assert all(c["applied_omega"] == 0.0 and not c["applied_enable"] for c in after)
    # the nodes' heartbeats stopped: the master flags them lost (consumer time 100 ms here)
    lost = [c for c in after if c["meas_health"] & int(Health.HEARTBEAT_LOST)]
    assert lost, "heartbeat loss never flagged"
    print(f"trip at {first['tick_t']:.3f} s: {summary['trip_reason']}; heartbeat lost flagged "
          f"{lost[0]['tick_t'] - first['tick_t']:.3f} s later; agc-run exit {code}")


def test_killed_master_lets_the_drive_watchdog_stop_the_motor(
        ns: Netns, peers: list[Peer], group: str, tmp_path: Path) -> None:
    sim = start_sim(ns, peers, group, tmp_path, "--clock", "wall")
    run = start_run(ns, peers, group, tmp_path, *SLOW_RT, *NO_SOCKET,
                    "--duration", "20", "--set", "loop.status_every=0.2")
    wait_active(run, 1.0)  # holding: the motor runs at the leakage's speed
    run.proc.kill()
    # the process, not its pipes: the log writer it started holds them until it has finished
    # the log, at nice 10, which on a busy host takes seconds
    run.proc.wait(timeout=10)
    time.sleep(0.6)  # the drive's 100 ms consumer time, its quick stop, on the wall clock
    stop(sim)
    rec = sim_record(tmp_path)
    last_sync = max(i for i, r in enumerate(rec) if r["synced"])
    free = rec[last_sync + 1:]
    assert rec[last_sync]["drive"] == "OPERATION_ENABLED"
    assert free and not any(r["synced"] for r in free), "no free-running steps after the master died"
    states = [r["drive"] for r in free]
    assert "QUICK_STOP_ACTIVE" in states and states[-1] == "SWITCH_ON_DISABLED", states[-5:]
    t_qs = next(r["t"] for r in free if r["drive"] == "QUICK_STOP_ACTIVE")
    assert free[-1]["u"] == 0.0 and abs(free[-1]["n"]) <= 0.11  # below 1 rpm
    print(f"master gone after {rec[last_sync]['t']:.3f} s (mill clock); quick stop "
          f"{(t_qs - rec[last_sync]['t']) * 1e3:.0f} ms later; motor "
          f"{rec[last_sync]['n']:.2f} -> {free[-1]['n']:.3f} rad/s")


def test_a_second_master_is_refused_and_the_running_one_keeps_its_drive(
        ns: Netns, peers: list[Peer], group: str, tmp_path: Path) -> None:
    """A second agc-run on a bus that a running one drives: before its first NMT command it
    hears the running master's heartbeat and refuses (exit 3), so it never resets the nodes
    under the running loop (before the check, the running one tripped 'heartbeat lost')."""
    sim = start_sim(ns, peers, group, tmp_path, "--clock", "wall")
    run = start_run(ns, peers, group, tmp_path, *SLOW_RT, *NO_SOCKET, "--duration", "30",
                    "--set", "loop.status_every=0.2")
    wait_active(run, 0.5)
    second = tmp_path / "second"
    second.mkdir()
    code2, _, err2 = start_run(ns, peers, group, second, *SLOW_RT, *NO_SOCKET,
                               "--duration", "1").finish()
    time.sleep(0.5)  # the running loop goes on past the refused one's start
    code, _, err = stop(run)
    stop(sim)
    assert code2 == 3, err2
    assert err2.strip().splitlines()[-1] == (
        f"agc-run: error: hardware.bus: another CANopen master is running on udp_multicast "
        f"{group} (a heartbeat of master node 1 (0x701) before bring-up): one master per bus; "
        f"stop the other one first (agc-ctl stop, or its service)")
    # the refused run's log says why it never started
    _, refused_events = cycles_and_events(second / "run.mcap")
    assert any(e.kind == "error" and "another CANopen master is running" in e.message
               for e in refused_events), [e.message for e in refused_events]
    summary = json.loads((tmp_path / "run.json").read_text())
    assert code == 0 and summary["stopped_by"] == "SIGTERM", (code, err[-500:])
    assert summary["trips"] == [], summary["trips"]
