"""The operator interface: agc-ctl over the real Unix socket moves the simulated cylinder along
the S-curve; every bad request is refused with its reason and changes nothing; the socket is
owner-only. The daemon runs in lockstep (virtual time); waits are bounded, nothing sleeps."""

from __future__ import annotations

import json
import os
import shutil
import socket
import stat
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

import pytest
from click.testing import CliRunner

from agc_rt.bringup import Assembly
from agc_rt.config import AppConfig
from agc_rt.ctl import main as agc_ctl
from agc_rt.cycle.lifecycle import State
from agc_rt.daemon import service as daemon
from agc_rt.daemon.control_socket import ControlServer, ControlSocketError, encode, request
from agc_rt.daemon.operator import Operator
from agc_rt.types import CycleRecord

X0 = 0.08206


class Trace:
    """A compact sink: (t, x_ref, x_true, verdict) per cycle (the daemon may run 10^5 cycles)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, int]] = []
        self.events: list[tuple[float, str, str]] = []
        self.closed = False

    def put(self, rec: CycleRecord) -> None:
        self.rows.append((rec.tick.t, rec.ref.x, rec.meas.x_true, int(rec.verdict)))

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append((t, kind, message))

    def close(self) -> None:
        self.closed = True


def septic(r: float) -> float:
    """The S-curve's shape, written out independently: 35 r^4 - 84 r^5 + 70 r^6 - 20 r^7."""
    r = min(max(r, 0.0), 1.0)
    return 35 * r**4 - 84 * r**5 + 70 * r**6 - 20 * r**7


class Daemon:
    """``daemon.serve`` on a background thread (lockstep, control socket on) until stopped."""

    def __init__(self, cfg: AppConfig) -> None:
        self.cfg = cfg
        self.trace = Trace()
        self.stop = threading.Event()
        self.up = threading.Event()
        self.outcome: Any = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            self.outcome = daemon.serve(self.cfg, sinks=[self.trace], out=None,
                                        should_stop=self.stop.is_set,
                                        on_tick=lambda rec: self.up.set())
        except BaseException as err:  # reported by the test
            self.error = err
            self.up.set()

    def __enter__(self) -> Daemon:
        self.thread.start()
        assert self.up.wait(30), "the daemon did not come up"
        assert self.error is None, self.error
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(30)
        assert not self.thread.is_alive()


@pytest.fixture
def sock_path(tmp_path: Path) -> Path:
    return tmp_path / "ctl" / "agc.sock"


def daemon_cfg(cfg_factory: Callable[..., AppConfig], sock_path: Path, *sets: str) -> AppConfig:
    return cfg_factory(None, "control.enabled=true", f"control.socket={sock_path}",
                       "loop.status_every=0", "controller.kind=pid", *sets)


def ctl(sock_path: Path, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(agc_ctl, ["--socket", str(sock_path), *args])
    return result.exit_code, result.stdout, result.stderr


def wait_status(sock_path: Path, done: Callable[[dict[str, Any]], bool],
                limit: int = 20000) -> dict[str, Any]:
    """Poll the status until ``done`` (bounded by a request count, not by time)."""
    for _ in range(limit):
        status = request(sock_path, {"cmd": "status"})["status"]
        if done(status):
            return status
    raise AssertionError(f"condition not reached; last status {status}")


def test_agc_ctl_moves_the_simulated_cylinder_along_the_s_curve(
        cfg_factory: Callable[..., AppConfig], sock_path: Path) -> None:
    target, duration = 0.08226, 0.5  # +200 um
    with Daemon(daemon_cfg(cfg_factory, sock_path)) as d:
        code, out, err = ctl(sock_path, "status")
        assert code == 0, err
        assert "state     active   controller pid" in out and "position  82.0" in out
        code, out, err = ctl(sock_path, "move", "82.26mm", "--duration", str(duration))
        assert code == 0, err
        assert out.startswith("moving 82.0600 -> 82.2600 mm in 0.5 s (peak 0.875 mm/s)")
        status = wait_status(sock_path, lambda s: s["move"]["remaining"] == 0.0
                             and s["t"] > s["move"]["t0"] + duration + 1.0)
        move = status["move"]
        assert move["x_to"] == pytest.approx(target)
        assert status["x"] == pytest.approx(target, abs=1.0e-6)
        code, out, _ = ctl(sock_path, "--json", "status")
        assert code == 0 and json.loads(out)["status"]["state"] == "active"
    rows = d.trace.rows
    t0 = move["t0"]
    during = [r for r in rows if t0 <= r[0] <= t0 + duration]
    assert len(during) > 400
    for t, x_ref, _, _ in during:  # the set-point is the septic S-curve from the old set-point
        assert x_ref == pytest.approx(X0 + (target - X0) * septic((t - t0) / duration), abs=1e-12)
    # the cylinder itself (the plant's true position) followed it and arrived
    assert max(abs(x - xr) for _, xr, x, _ in during) < 20e-6
    settled = [x for t, _, x, _ in rows if t0 + duration + 0.5 <= t <= t0 + duration + 1.0]
    assert settled and max(abs(x - target) for x in settled) < 2e-6
    assert d.outcome.result.trips == [] and d.trace.closed


def test_stop_reset_start_and_controller_choice_over_the_socket(
        cfg_factory: Callable[..., AppConfig], sock_path: Path) -> None:
    with Daemon(daemon_cfg(cfg_factory, sock_path, "hardware.sensor_faults=[{signal: p_a, "
                           "value: 4.0e7, start: 0.3, end: 0.31}]")) as d:
        tripped = wait_status(sock_path, lambda s: s["state"] == "tripped")
        assert tripped["trip"]["rule"] == "pressure_high"
        assert tripped["trip"]["reaction"] == "zero_speed"
        code, out, _ = ctl(sock_path, "status")
        assert "TRIP      pressure p_a=4e+07 Pa above 3e+07  [pressure_high, zero_speed]" in out
        code, _, err = ctl(sock_path, "move", "82.1mm")
        assert code == 1 and "refused: cannot move while tripped (reset, then start)" in err
        code, out, _ = ctl(sock_path, "reset")
        assert code == 0 and out.startswith("trip cleared")
        code, _, err = ctl(sock_path, "controller", "no_such_law")
        assert code == 1 and "controller.kind: unknown kind 'no_such_law'" in err
        code, out, _ = ctl(sock_path, "controller", "pid")
        assert code == 0 and "chosen for the next run" in out, err
        code, out, _ = ctl(sock_path, "start")
        assert code == 0 and out.startswith("active: holding ")  # where the cylinder stands
        code, out, err = ctl(sock_path, "controller", "fuzzy_imc")  # holding: hands over now
        assert code == 0 and "takes over at the next cycle" in out, err
        code, out, _ = ctl(sock_path, "stop")
        assert code == 0 and out.startswith("stopping")
        stopped = wait_status(sock_path, lambda s: s["state"] == "configured")
        assert stopped["drive_enabled"] is False and stopped["trip"] is None
    assert [k for _, k, m in d.trace.events if k == "trip"] == ["trip"]
    lifecycle = [m for _, k, m in d.trace.events if k == "lifecycle" and "->" in m]
    assert lifecycle[2:] == ["active -> tripped (trip)", "tripped -> configured (reset)",
                             "configured -> active (start)", "active -> stopping (stop)",
                             "stopping -> configured (stopped)", "configured -> finished (finish)"]


# ---- bad requests, deterministically on the loop thread -----------------------------------------
BAD = [
    ("not an object", ["move"], "bad request: expected a JSON object, got list"),
    ("unknown cmd", {"cmd": "jump"}, "bad request: unknown cmd 'jump'"),
    ("no cmd", {"x": 0.08}, "bad request: unknown cmd None"),
    ("extra key", {"cmd": "move", "x": 0.08, "duration": 1.0, "speed": 3},
     "bad request: move takes no argument 'speed' (takes: x, duration)"),
    ("missing", {"cmd": "move", "x": 0.08}, "bad request: move needs 'duration'"),
    ("string x", {"cmd": "move", "x": "82mm", "duration": 1.0},
     "bad request: move.x must be a finite number, got '82mm'"),
    ("bool x", {"cmd": "move", "x": True, "duration": 1.0}, "move.x must be a finite number"),
    ("nan x", {"cmd": "move", "x": float("nan"), "duration": 1.0}, "move.x must be a finite number"),
    ("too high", {"cmd": "move", "x": 0.0995, "duration": 5.0},
     "target 99.5000 mm outside the allowed range [1.000, 99.000] mm"),
    ("too low", {"cmd": "move", "x": 0.0, "duration": 5.0}, "outside the allowed range"),
    ("absurd", {"cmd": "move", "x": -1e300, "duration": 5.0},  # one short line, not 300 digits
     "target -1e+303 mm outside the allowed range [1.000, 99.000] mm"),
    ("too fast", {"cmd": "move", "x": 0.090, "duration": 1.0},
     "too fast: peak speed 17.4 mm/s above 6.2 mm/s; take at least 2.8 s"),
    ("too short", {"cmd": "move", "x": 0.0821, "duration": 0.001},
     "duration 0.001 s outside [0.01, 3600] s"),
    ("too long", {"cmd": "move", "x": 0.0821, "duration": 1e5}, "duration 100000 s outside"),
    ("reset active", {"cmd": "reset"}, "cannot reset while active"),
    ("start active", {"cmd": "start"}, "cannot start while active"),
    ("empty kind", {"cmd": "controller", "kind": ""},
     "bad request: controller.kind must be a non-empty string"),
]


def snapshot(op: Operator) -> tuple[Any, ...]:
    lp = op.loop
    return (lp.state, lp.setpoint.segment, lp.setpoint.move, lp.controller, lp.controller_kind,
            lp.hw_enabled, lp.trip, lp.stay_tripped)


def test_bad_requests_are_refused_with_a_reason_and_change_nothing(
        cfg_factory: Callable[..., AppConfig]) -> None:
    cfg = cfg_factory(None, "loop.duration=1.5", "loop.status_every=0")
    replies: dict[str, tuple[dict[str, Any], tuple[Any, ...], tuple[Any, ...]]] = {}
    box: dict[str, Operator] = {}

    def on_tick(rec: CycleRecord) -> None:
        op = box["op"]
        if rec.tick.seq == 200:
            for name, req, _ in BAD:
                before = snapshot(op)
                replies[name] = (op.handle(req), before, snapshot(op))
        if rec.tick.seq == 300:  # a valid move, then requests that are bad only now
            replies["valid"] = (op.handle({"cmd": "move", "x": 0.0822, "duration": 0.5, "id": 7}),
                                (), ())
            before = snapshot(op)
            replies["while moving"] = (op.handle({"cmd": "move", "x": 0.0823, "duration": 0.5}),
                                       before, snapshot(op))
            before = snapshot(op)
            replies["controller while moving"] = (op.handle({"cmd": "controller", "kind": "pid"}),
                                                  before, snapshot(op))

    def assembled(parts: Assembly, op: Operator) -> None:
        box["op"] = op

    outcome = daemon.serve(cfg, out=None, on_tick=on_tick, on_assembled=assembled)
    for name, _, message in BAD:
        reply, before, after = replies[name]
        assert reply["ok"] is False, name
        assert message in reply["error"], (name, reply["error"])
        assert before == after, f"{name} changed the loop"
        assert reply["status"]["state"] == "active"
    valid = replies["valid"][0]
    assert valid["ok"] and valid["id"] == 7 and valid["status"]["move"]["x_to"] == 0.0822
    moving, before, after = replies["while moving"]
    assert not moving["ok"] and before == after
    assert moving["error"].startswith("the set-point is moving for 0.5 s more; wait, or send hold")
    switch, before, after = replies["controller while moving"]
    assert not switch["ok"] and before == after
    assert switch["error"] == ("cannot change the controller while the set-point is moving; "
                               "wait, or send hold")
    assert outcome.result.trips == []


def test_move_stop_and_hold_are_refused_when_not_active(cfg_factory: Callable[..., AppConfig]) -> None:
    cfg = cfg_factory(None, "loop.duration=0.3", "loop.status_every=0", "control.autostart=false")
    got: dict[str, dict[str, Any]] = {}
    box: dict[str, Operator] = {}

    def on_tick(rec: CycleRecord) -> None:
        if rec.tick.seq == 100:
            for req in ({"cmd": "move", "x": 0.0822, "duration": 1.0}, {"cmd": "hold"},
                        {"cmd": "stop"}, {"cmd": "reset"}):
                got[str(req["cmd"])] = box["op"].handle(req)

    outcome = daemon.serve(cfg, out=None, on_tick=on_tick,
                           on_assembled=lambda parts, op: box.update(op=op))
    assert got["move"]["error"] == "cannot move while configured (start first)"
    assert got["hold"]["error"] == "cannot hold while configured"
    assert got["stop"]["error"].startswith("cannot stop while configured")
    assert got["reset"]["error"].startswith("cannot reset while configured")
    assert all(not r["ok"] and r["status"]["drive_enabled"] is False for r in got.values())
    assert outcome.result.stopped_by == "duration" and outcome.result.trips == []


# ---- the transport ----------------------------------------------------------------------------
def echo_server(path: Path) -> ControlServer:
    server = ControlServer(path, lambda req: {"ok": True, "echo": req})
    server.open()
    return server


def exchange(server: ControlServer, client: socket.socket, payload: bytes,
             replies: int = 1) -> list[dict[str, Any]]:
    client.sendall(payload)
    buf = b""
    for _ in range(10000):
        server.poll()
        try:
            buf += client.recv(65536)
        except BlockingIOError:
            pass
        if buf.count(b"\n") >= replies:
            break
    return [json.loads(line) for line in buf.splitlines()]


def test_transport_lines_garbage_and_overlong_requests(sock_path: Path) -> None:
    server = echo_server(sock_path)
    client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    client.connect(str(sock_path))
    client.setblocking(False)
    try:
        two = exchange(server, client, b'{"cmd": "a"}\n{"cmd": "b"}\n', replies=2)
        assert [r["echo"]["cmd"] for r in two] == ["a", "b"]
        assert exchange(server, client, b"{not json\n")[0]["error"].startswith(
            "bad request: not JSON")
        long = exchange(server, client, b"x" * 5000)
        assert long[0]["error"] == "bad request: line longer than 4096 bytes"
    finally:
        client.close()
        server.close()
    assert not sock_path.exists()


def test_socket_is_owner_only_and_a_leftover_is_replaced(sock_path: Path) -> None:
    server = echo_server(sock_path)
    try:
        assert stat.S_IMODE(sock_path.stat().st_mode) == 0o600
        assert stat.S_IMODE(sock_path.parent.stat().st_mode) == 0o700
        with pytest.raises(ControlSocketError, match="another agc-run is listening"):
            ControlServer(sock_path, lambda r: {}).open()
    finally:
        server.close()
    # a socket file left behind by a killed daemon is removed; a regular file is not touched
    leftover = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    leftover.bind(str(sock_path))
    leftover.close()
    echo_server(sock_path).close()
    sock_path.write_text("not a socket")
    with pytest.raises(ControlSocketError, match="exists and is not a socket"):
        ControlServer(sock_path, lambda r: {}).open()


@pytest.mark.skipif(os.getuid() != 0, reason="needs root to connect as another user")
def test_another_user_is_refused_even_if_the_file_mode_allowed_it() -> None:
    where = Path(tempfile.mkdtemp(prefix="agc-peer-"))  # pytest's tmp tree is 0700 for root
    os.chmod(where, 0o755)
    path = where / "agc.sock"
    server = echo_server(path)
    try:
        r, w = os.pipe()
        go_r, go_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: become nobody and ask, once with the file mode 0600 ...
            os.close(r)
            os.close(go_w)
            os.setuid(65534)
            for attempt in range(2):
                try:
                    answer = request(path, {"cmd": "status"}, timeout=10)["error"]
                except Exception as err:
                    answer = str(err)
                os.write(w, (json.dumps(answer) + "\n").encode())
                if attempt == 0:
                    os.read(go_r, 1)  # wait for the parent to open the file mode
            os._exit(0)
        os.close(w)
        os.close(go_r)
        replies = os.fdopen(r)
        first = json.loads(replies.readline())
        os.chmod(path, 0o666)  # ... then with the file opened to everyone
        os.write(go_w, b"g")
        done = False
        for _ in range(10**6):
            server.poll()
            if os.waitpid(pid, os.WNOHANG)[0]:
                done = True
                break
        assert done
        answers = [first, json.loads(replies.readline())]
        replies.close()
    finally:
        server.close()
        shutil.rmtree(where, ignore_errors=True)
    assert "Permission denied" in answers[0] or "permission denied" in answers[0]
    assert answers[1] == "permission denied: uid 65534 is not the daemon's owner"
    assert server.rejected >= 1


def test_encode_refuses_nan() -> None:
    with pytest.raises(ValueError):
        encode({"x": float("nan")})


def test_state_names_match_the_documented_protocol() -> None:
    assert [s.value for s in State] == ["unconfigured", "configured", "active", "stopping",
                                        "tripped", "finished"]
