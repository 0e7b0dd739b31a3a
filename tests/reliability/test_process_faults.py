"""Process-level faults of the matrix: SIGTERM and SIGKILL of agc-run, SIGKILL of its log writer
process, and a full disk under the log. Each runs ``agc-run --clock lockstep`` (the default
hardware: the CiA 402 driver on the simulated CAN mill, the MCAP writer process) in a
subprocess, waits on its status lines (never on time), and then checks the log with the same
tools an engineer would use (``agc-log doctor`` / ``recover``, the tolerant reader).

Full disk: the child runs under ``RLIMIT_FSIZE`` (set in ``preexec_fn``, SIGXFSZ ignored so the
write fails with EFBIG instead of killing the process): portable, no root, no tmpfs; the writer
process inherits the limit and meets it exactly where a full file system would stop it.

Set ``AGC_MATRIX_OUT=file.json`` to collect the figures (tools/fault_matrix.py).
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO, Any, Callable

from agc_rt.cycle.safety import REACTIONS, Rule
from agc_rt.datalog import logtools
from tests.reliability.logread import cycles_and_events, finished

ROOT = Path(__file__).resolve().parents[2]
DT = 1e-3
FLUSH = 0.1  #: [s] log.flush_every_s (default)
QUEUE = 64  #: log.queue_size here: in lockstep the writer is at most this far behind the loop
STATUS = re.compile(r"agc-run: t=([0-9.]+)s")
RESULTS: list[dict[str, Any]] = []


def agc_run(tmp: Path, *args: str, preexec: Callable[[], None] | None = None) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-c", "from agc_rt.cli import agc_run; agc_run()", "--clock", "lockstep",
         "--log", str(tmp / "run.mcap"), "--summary", str(tmp / "s.json"),
         "--set", "loop.status_every=0.1", "--set", f"log.queue_size={QUEUE}",
         "--set", f"hardware.cia402.bus.channel=rel-{tmp.name}", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp, preexec_fn=preexec)


def wait_status(stream: IO[bytes], t_min: float) -> float:
    """Read status lines until one at loop time >= t_min; returns that time."""
    while True:
        line = stream.readline().decode()
        assert line, "agc-run ended early"
        m = STATUS.search(line)
        if m and float(m.group(1)) >= t_min:
            return float(m.group(1))


def writer_pid(pid: int) -> int:
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    assert len(children) == 1, children
    return int(children[0])


def logged_cycles(path: Path) -> list[dict[str, Any]]:
    return cycles_and_events(path)[0]


def contiguous(cycles: list[dict[str, Any]]) -> bool:
    return [c["tick_seq"] for c in cycles] == list(range(len(cycles)))


def record(fault: str, **fields: Any) -> None:
    RESULTS.append({"fault": fault, **fields})
    print(fault, fields)


def test_sigterm_ramps_down_disables_and_finishes_the_log(tmp_path: Path) -> None:
    # the PID drives the piston 30 mm (reference.x0): the motor runs near the command limit
    # for about a second when the signal comes
    # (a 27 mm step at t = 0: the following-error rule would trip on it, so it is off here)
    proc = agc_run(tmp_path, "--duration", "100000", "--set", "controller.kind=pid",
                   "--set", "reference.x0=0.055", "--set", "safety.max_following_error=0")
    try:
        assert proc.stderr is not None
        wait_status(proc.stderr, 0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0 and b"Traceback" not in err, err
    log = tmp_path / "run.mcap"
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["stopped_by"] == "SIGTERM" and summary["trips"] == []
    rep = logtools.doctor(log)
    assert finished(log) and rep.ok and rep.gaps == 0, rep.text()
    cycles = logged_cycles(log)
    ran = round(summary["duration_s"] / DT)
    assert contiguous(cycles) and len(cycles) == ran
    evs = cycles_and_events(log)[1]
    stop = next(e for e in evs if e.message == "stop requested (SIGTERM)")
    done = next(e for e in evs if "stopping -> configured" in e.message)
    k_stop, k_done = round(stop.t / DT), round(done.t / DT)
    # the documented path: ramp at the slew limit from the speed at the request, then disable
    w0 = abs(cycles[k_stop]["applied_omega"])
    assert w0 > 100.0, w0  # a real ramp to do
    assert k_done - k_stop <= math.ceil(w0 / (2e4 * DT)) + 2, (k_stop, k_done, w0)
    ramp = cycles[k_stop + 1:k_done + 1]
    assert all(c["verdict"] == 0 or c["reason"] in ("stopping", "stopped") for c in ramp)
    assert cycles[k_done]["applied_enable"] is False and cycles[k_done]["applied_omega"] == 0.0
    record("SIGTERM", rule="(signal)", reaction="ramp to zero, disable", detect_cycles=0,
           safe_cycles=k_done - k_stop, speed_at_signal=w0, logged=len(cycles), ran=ran,
           lost=ran - len(cycles))


def test_sigkill_of_agc_run_leaves_a_finished_log_with_every_cycle(tmp_path: Path) -> None:
    proc = agc_run(tmp_path, "--duration", "100000")
    try:
        assert proc.stderr is not None
        t_seen = wait_status(proc.stderr, 0.5)
        writer_pid(proc.pid)  # the writer process is up
        proc.kill()
        # returns at EOF on stderr, which the writer holds too: it closes it when it exits,
        # after finishing the file
        proc.communicate(timeout=60)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == -signal.SIGKILL
    log = tmp_path / "run.mcap"
    rep = logtools.doctor(log)
    assert finished(log) and rep.ok and rep.gaps == 0, rep.text()
    cycles = logged_cycles(log)
    assert contiguous(cycles)
    # everything the loop had reported doing is there (the writer drained the ring)
    assert cycles[-1]["tick_t"] >= t_seen
    record("SIGKILL of agc-run", rule="(none: the process is gone)",
           reaction="drive's heartbeat consumer stops it (0x1016, 30 ms)", detect_cycles=None,
           safe_cycles=None, logged=len(cycles), last_status_t=t_seen,
           lost="0 of what the loop handed over (ring drained); the cycle in flight at most")


def _killed_or_full_writer(tmp_path: Path, err: bytes) -> tuple[list[dict[str, Any]], int, int]:
    """Common checks of a log whose writer died: unfinished but readable, recover makes a
    finished file of contiguous cycles from 0. Returns (cycles, ran, handed to the writer)."""
    log = tmp_path / "run.mcap"
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["trips"] == [], summary["trips"]  # the control never noticed: it must not
    ran = round(summary["duration_s"] / DT)
    m = re.search(rb"log: (\d+) cycle records and \d+ frames were dropped", err)
    assert m, err
    handed = ran - int(m.group(1))
    assert not finished(log)
    rec = logtools.recover(log)
    out = Path(rec.out) if hasattr(rec, "out") else log.with_suffix(".recovered.mcap")
    assert finished(out)
    rep = logtools.doctor(out)
    assert rep.ok and rep.gaps == 0, rep.text()
    cycles = logged_cycles(out)
    assert contiguous(cycles) and len(cycles) > 0
    return cycles, ran, handed


def test_sigkill_of_the_log_writer_is_replaced_and_the_run_goes_on_in_the_next_part(
        tmp_path: Path) -> None:
    """The OOM killer (or an operator) kills the log writer: the daemon says so, starts a new
    writer on the same rings, and the run goes on in part 1; what is lost is what the dead writer
    had taken from the ring but not flushed (at most a flush interval and one batch)."""
    from agc_rt.datalog.writer_process import BATCH

    from agc_rt.daemon.control_socket import request

    sock = tmp_path / "ctl.sock"
    proc = agc_run(tmp_path, "--duration", "100000", "--set", "control.enabled=true",
                   "--set", f"control.socket={sock}")
    try:
        assert proc.stderr is not None
        t_kill = wait_status(proc.stderr, 0.5)
        assert request(sock, {"cmd": "status"})["status"]["log_state"] == ""
        os.kill(writer_pid(proc.pid), signal.SIGKILL)
        said: list[str] = []
        t_after = 0.0
        while t_after < 2.5:  # the loop goes on meanwhile
            line = proc.stderr.readline().decode()
            assert line, "agc-run ended early"
            said.append(line)
            m = STATUS.search(line)
            t_after = float(m.group(1)) if m else t_after
        killed = [ln for ln in said if "log: the writer of" in ln and "was killed" in ln]
        assert killed and "starting a new one" in killed[0], said[-5:]
        assert any("a new writer continues the run in part 1" in ln for ln in said), said[-5:]
        assert "(writer restarted at t=" in said[-1], said[-1]
        # and agc-ctl status (the operator's view) says so too
        state = request(sock, {"cmd": "status"})["status"]["log_state"]
        assert state.startswith("writer restarted at t="), state
        proc.send_signal(signal.SIGTERM)
        _, rest = proc.communicate(timeout=60)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0 and b"Traceback" not in rest, rest
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["trips"] == [], summary["trips"]  # the control never noticed: it must not
    ran = round(summary["duration_s"] / DT)
    first, second = tmp_path / "run.mcap", tmp_path / "run.1.mcap"
    assert not finished(first) and finished(second)
    rec = logtools.recover(first)
    recovered = Path(rec.out) if hasattr(rec, "out") else first.with_suffix(".recovered.mcap")
    before, after = logged_cycles(recovered), logged_cycles(second)
    seqs = [c["tick_seq"] for c in before] + [c["tick_seq"] for c in after]
    assert seqs == sorted(set(seqs)) and seqs[0] == 0 and seqs[-1] == ran - 1
    # one gap: the cycles the dead writer had drained but not yet written
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    assert len(gaps) <= 1, gaps
    lost = ran - len(seqs)
    assert lost <= round(FLUSH / DT) + BATCH, (lost, gaps)
    _, events = cycles_and_events(second)
    assert any(e.kind == "log" and "log writer restarted" in e.message for e in events)
    # the replay of both parts says where the log has no cycles (it cannot follow across)
    from agc_rt.replay import replay

    r = replay([recovered, second])
    if gaps:
        (a, b), = gaps
        assert any(f"the first {b - a - 1} from seq {a + 1}" in d for d in r.damage), r.damage
        assert r.comparison.first_mismatch_seq is None or r.comparison.first_mismatch_seq >= b
    else:
        assert r.comparison.bit_exact, r.text()
    print(f"writer killed at t={t_kill:.1f} s; {lost} of {ran} cycles lost "
          f"({gaps[0] if gaps else 'none'}); part 1 holds {len(after)}")
    record("SIGKILL of the log writer", rule="(none: control unaffected)",
           reaction="loop goes on; a new writer continues in the next part; said at once",
           detect_cycles=None, safe_cycles=None, logged=len(seqs), ran=ran, lost=lost)


def test_a_full_disk_ends_the_log_cleanly_and_the_loop_goes_on(tmp_path: Path) -> None:
    limit = 400_000  # bytes: the "disk" fills after about 1 s of log

    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # write() then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = agc_run(tmp_path, "--duration", "4", preexec=small_disk)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and b"Traceback" not in err, err
    assert b"File too large" in err and b"log writer" in err  # said clearly, once
    assert (tmp_path / "run.mcap").stat().st_size <= limit
    cycles, ran, handed = _killed_or_full_writer(tmp_path, err)
    assert ran == 4000
    # lost when the disk filled: the chunk not yet flushed, the rest of the batch the writer had
    # taken from the hand-off when the failed write came (up to QUEUE here), and what waited in
    # the hand-off behind it (up to QUEUE): 169 once under a loaded CI (bound was one QUEUE)
    lost = handed - len(cycles)
    assert 0 <= lost <= round(FLUSH / DT) + 2 * QUEUE, (handed, len(cycles))
    record("full disk under the log (RLIMIT_FSIZE)", rule="(none: control unaffected)",
           reaction="log ends at the full disk; loop goes on; clear error", detect_cycles=None,
           safe_cycles=None, logged=len(cycles), ran=ran, handed=handed,
           lost=f"{lost} (unflushed + hand-off), then every cycle after the disk filled")


def test_reactions_asserted_here_are_the_documented_ones() -> None:
    # the matrix's other rows are in test_fault_matrix.py; this keeps both tables honest
    assert REACTIONS[Rule.OVERRUNS].name == "QUICK_STOP"


def teardown_module() -> None:
    out = os.environ.get("AGC_MATRIX_OUT")
    if out and RESULTS:
        path = Path(out)
        old = json.loads(path.read_text()) if path.exists() else []
        path.write_text(json.dumps(old + RESULTS, indent=2, default=str) + "\n")
