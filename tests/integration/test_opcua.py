"""The OPC UA server against asyncua's own client: a running daemon on the simulated mill (lockstep),
the server bound to 127.0.0.1, in its own process. Browse, read, subscribe, call, write; roles;
refusals that change nothing; the security rules at start-up; every call and write an event
with the user."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import pytest

# the test extra installs it: a missing one is a broken install, to fail on, not to skip
import asyncua  # noqa: E402
from asyncua import Client, ua  # noqa: E402

from agc_rt.config import AppConfig, load  # noqa: E402
from agc_rt.daemon import service  # noqa: E402
from agc_rt.daemon.opcua_link import OpcUaError, hash_password  # noqa: E402
from agc_rt.types import CycleRecord  # noqa: E402

PASSWORDS = {"op": "op-secret", "viewer": "view-secret"}
HASHES = {k: hash_password(v, iterations=1000) for k, v in PASSWORDS.items()}
NS = "urn:agc-rt"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Events:
    """A sink keeping only the events (a lockstep daemon runs 10^4 cycles a second)."""

    def __init__(self) -> None:
        self.events: list[tuple[float, str, str, dict[str, Any]]] = []

    def put(self, rec: CycleRecord) -> None:
        pass

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.events.append((t, kind, message, dict(fields)))

    def close(self) -> None:
        pass


class Daemon:
    """``service.serve`` on a thread until stopped; lockstep paced to ~1/4 of real time so that
    a client sees the cylinder move (the loop time still comes from the stepped pacer)."""

    def __init__(self, cfg: AppConfig) -> None:
        self.cfg, self.sink = cfg, Events()
        self.stop = threading.Event()
        self.up = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _tick(self, rec: CycleRecord) -> None:
        self.up.set()
        if rec.tick.seq % 50 == 0:
            time.sleep(0.01)  # 50 cycles (50 ms of loop time) per 10 ms: 5x real time at most

    def _run(self) -> None:
        try:
            service.serve(self.cfg, sinks=[self.sink], out=None, should_stop=self.stop.is_set,
                          on_tick=self._tick)
        except BaseException as err:  # reported by the test
            self.error = err
            self.up.set()

    def __enter__(self) -> Daemon:
        self.thread.start()
        assert self.up.wait(60), "the daemon did not come up"
        assert self.error is None, self.error
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(60)
        assert not self.thread.is_alive()


def opcua_cfg(port: int, *sets: str) -> AppConfig:
    users = ("opcua.users={op: {role: operator, password: '%s'}, viewer: {role: read, "
             "password: '%s'}}" % (HASHES["op"], HASHES["viewer"]))
    return load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim",
                     "loop.status_every=0", "controller.kind=pid", "opcua.enabled=true",
                     f"opcua.endpoint=opc.tcp://127.0.0.1:{port}/agc/", "opcua.rate_hz=50",
                     users, *sets])


@pytest.fixture(scope="module")
def daemon() -> Any:
    port = free_port()
    with Daemon(opcua_cfg(port)) as d:
        d.url = f"opc.tcp://127.0.0.1:{port}/agc/"
        yield d


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 120))


async def connect(url: str, user: str | None = "op") -> Client:
    client = Client(url, timeout=10)
    if user is not None:
        client.set_user(user)
        client.set_password(PASSWORDS[user])
    await client.connect()
    return client


async def node(client: Client, name: str) -> Any:
    idx = await client.get_namespace_index(NS)
    return client.get_node(ua.NodeId(name, idx))


async def read(client: Client, name: str) -> Any:
    return await (await node(client, f"AGC.Status.{name}")).read_value()


async def call(client: Client, method: str, *args: Any) -> tuple[bool, str]:
    agc = await node(client, "AGC")
    idx = await client.get_namespace_index(NS)
    ok, message = await agc.call_method(ua.QualifiedName(method, idx), *args)
    return ok, message


async def wait_for(client: Client, name: str, done: Callable[[Any], bool], limit: float = 60.0
                   ) -> Any:
    t_end = time.monotonic() + limit
    while time.monotonic() < t_end:
        value = await read(client, name)
        if done(value):
            return value
        await asyncio.sleep(0.02)
    raise AssertionError(f"{name} never satisfied the condition; last {value!r}")


def test_browse_the_address_space(daemon: Daemon) -> None:
    async def go() -> None:
        client = await connect(daemon.url, "viewer")
        try:
            agc = await node(client, "AGC")
            names = {(await c.read_browse_name()).Name for c in await agc.get_children()}
            assert {"Status", "Parameters", "Move", "Hold", "Stop", "Start", "Reset",
                    "SelectController", "SetParameter"} <= names
            status = await node(client, "AGC.Status")
            fields = {(await c.read_browse_name()).Name for c in await status.get_children()}
            assert {"State", "Position", "Reference", "Error", "PressureA", "PressureB",
                    "MotorSpeed", "Controller", "TripReason", "Cycles", "Missed", "LogPath",
                    "LogState"} <= fields
            params = await node(client, "AGC.Parameters")
            pnames = {(await c.read_browse_name()).Name for c in await params.get_children()}
            assert {"controller.kp", "controller.kp_flow", "safety.x_max"} <= pnames
            move = await node(client, "AGC.Move")
            assert await move.read_node_class() == ua.NodeClass.Method
        finally:
            await client.disconnect()

    run(go())


def test_read_status_and_subscribe(daemon: Daemon) -> None:
    async def go() -> None:
        client = await connect(daemon.url, "viewer")
        try:
            assert await read(client, "State") == "active"
            assert await read(client, "Controller") == "pid"
            assert await read(client, "LogState") == ""  # (this daemon logs nothing: no writer)
            x = await read(client, "Position")
            assert 0.08 < x < 0.085  # the simulated cylinder's open-gap hold (SI metres)
            got: list[int] = []

            class Handler:
                def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
                    got.append(val)

            sub = await client.create_subscription(20, Handler())
            await sub.subscribe_data_change(await node(client, "AGC.Status.Cycles"))
            t_end = time.monotonic() + 30
            while len(got) < 5 and time.monotonic() < t_end:
                await asyncio.sleep(0.05)
            await sub.delete()
            assert len(got) >= 5 and got == sorted(got) and got[-1] > got[0]
        finally:
            await client.disconnect()

    run(go())


def test_move_then_stop_reset_start_and_refusals_change_nothing(daemon: Daemon) -> None:
    async def go() -> None:
        client = await connect(daemon.url, "op")
        try:
            x0 = await read(client, "Reference")
            target = round(x0 + 100e-6, 7)
            ok, msg = await call(client, "Move", target, 0.3)
            assert ok, msg
            assert msg.startswith(f"moving {x0 * 1e3:.4f} -> {target * 1e3:.4f} mm in 0.3 s")
            # the move's end (the position can come within 2 um before the reference's tail)
            await wait_for(client, "Reference", lambda x: abs(x - target) < 1e-9)
            await wait_for(client, "Position", lambda x: abs(x - target) < 2e-6)
            # refused exactly like the control socket, changing nothing
            ok, msg = await call(client, "Move", 0.5, 1.0)
            assert not ok and "target 500.0000 mm outside the allowed range" in msg
            assert await read(client, "Reference") == pytest.approx(target, abs=1e-9)
            ok, msg = await call(client, "Move", float("nan"), 1.0)
            assert (ok, msg) == (False, "bad request: move.x must be a finite number, got nan")
            ok, msg = await call(client, "Reset")
            assert not ok and msg.startswith("cannot reset while active")
            ok, msg = await call(client, "Stop")
            assert ok and msg.startswith("stopping")
            await wait_for(client, "State", lambda s: s == "configured")
            assert await read(client, "DriveEnabled") is False
            ok, msg = await call(client, "Move", target, 1.0)
            assert (ok, msg) == (False, "cannot move while configured (start first)")
            ok, msg = await call(client, "SelectController", "no_such_law")
            assert not ok and "unknown kind 'no_such_law'" in msg
            assert await read(client, "Controller") == "pid"
            ok, msg = await call(client, "Start")
            assert ok and msg.startswith("active: holding")
            await wait_for(client, "State", lambda s: s == "active")
        finally:
            await client.disconnect()

    run(go())
    calls = [f for _, k, _, f in daemon.sink.events if k == "request"]
    assert {(f["cmd"], f["ok"]) for f in calls} >= {("move", True), ("move", False),
                                                    ("reset", False), ("stop", True),
                                                    ("start", True), ("controller", False)}
    assert all(f["by"] == "opcua:op" for f in calls)


def test_a_read_only_user_is_refused_a_method_and_a_write(daemon: Daemon) -> None:
    async def go() -> None:
        client = await connect(daemon.url, "viewer")
        try:
            before = len(daemon.sink.events)
            with pytest.raises(ua.UaStatusCodeError) as err:
                await call(client, "Stop")
            assert err.value.code == ua.StatusCodes.BadUserAccessDenied
            param = await node(client, "AGC.Parameters.controller.wc")
            with pytest.raises(ua.UaStatusCodeError) as err:
                await param.write_value(ua.DataValue(ua.Variant(99.0, ua.VariantType.Double)))
            assert err.value.code == ua.StatusCodes.BadUserAccessDenied
            assert await read(client, "State") == "active"
            assert not [e for e in daemon.sink.events[before:] if e[1] == "request"]
        finally:
            await client.disconnect()

    run(go())


def test_a_parameter_write_is_applied_and_logged_a_bad_one_refused(daemon: Daemon) -> None:
    async def go() -> None:
        client = await connect(daemon.url, "op")
        try:
            wc = await node(client, "AGC.Parameters.controller.wc")
            await wc.write_value(ua.DataValue(ua.Variant(55.0, ua.VariantType.Double)))
            assert await wc.read_value() == 55.0
            x_max = await node(client, "AGC.Parameters.safety.x_max")
            with pytest.raises(ua.UaStatusCodeError) as err:
                await x_max.write_value(ua.DataValue(ua.Variant(0.05, ua.VariantType.Double)))
            assert err.value.code == ua.StatusCodes.BadOutOfRange
            assert await x_max.read_value() == 0.1
            ok, msg = await call(client, "SetParameter", "controller.kd", 0.5)
            assert ok and msg.startswith("controller.kd = 0.5 from the next cycle"), msg
            ok, msg = await call(client, "SetParameter", "controller.kd", -1.0)
            assert not ok and msg == "controller.kd/k_ff: must be >= 0"
            # within the config's range, but it overflows the law: refused by the dry run
            ok, msg = await call(client, "SetParameter", "controller.wc", 1.0e308)
            assert not ok and msg.startswith(
                "controller.wc = 1e+308 refused: the controller's next command would be nan"), msg
        finally:
            await client.disconnect()

    run(go())
    params = [f for _, k, _, f in daemon.sink.events if k == "param"]
    assert [(f["name"], f["value"], f["by"]) for f in params] == [
        ("controller.wc", 55.0, "opcua:op"), ("controller.kd", 0.5, "opcua:op")]
    refused = [f for _, k, _, f in daemon.sink.events if k == "request" and not f["ok"]
               and f["cmd"] == "set"]
    assert any("safety.x_max" in f["error"] for f in refused)


def test_a_flood_of_calls_is_throttled_in_the_server_and_summarised_in_the_log(
        daemon: Daemon) -> None:
    elapsed = [0.0]

    async def go() -> list[tuple[bool, str]]:
        client = await connect(daemon.url, "op")
        try:
            t0 = time.monotonic()
            out = list(await asyncio.gather(*[call(client, "Reset") for _ in range(80)]))
            elapsed[0] = time.monotonic() - t0
            return out
        finally:
            await client.disconnect()

    before = len(daemon.sink.events)
    answers = run(go())
    busy = [m for ok, m in answers if m.startswith("busy: more than 20 requests a second")]
    refused = [m for ok, m in answers if m.startswith("cannot reset while active")]
    assert busy and refused and len(busy) + len(refused) == 80
    # what reached the loop: the bucket's burst of 20 plus its refill at 20/s meanwhile
    assert len(refused) <= 20 + 20 * elapsed[0] + 1
    new = [f for _, k, _, f in daemon.sink.events[before:] if k == "request"]
    assert sum(1 for f in new if f.get("cmd") == "reset") == len(refused)
    time.sleep(1.5)  # the next summary goes out with the next refused call; give it a second
    run(go())
    summaries = [f for _, k, _, f in daemon.sink.events[before:] if k == "request" and "throttled" in f]
    assert summaries and all(set(f["throttled"]) == {"opcua:op"} for f in summaries)
    time.sleep(1.5)  # let the bucket refill for the other tests


def test_anonymous_and_wrong_passwords_are_refused_when_users_are_configured(
        daemon: Daemon) -> None:
    async def go() -> None:
        for user, password in ((None, None), ("op", "wrong"), ("nobody", "x")):
            client = Client(daemon.url, timeout=10)
            if user is not None:
                client.set_user(user)
                client.set_password(password)
            with pytest.raises(Exception) as err:  # BadIdentityTokenRejected / BadUserAccessDenied
                await client.connect()
            assert "Bad" in type(err.value).__name__ or "Bad" in str(err.value)
            try:
                await client.disconnect()
            except Exception:  # noqa: BLE001 - the session was never made
                pass

    run(go())


def test_a_non_loopback_endpoint_without_certificates_is_refused_at_startup() -> None:
    cfg = opcua_cfg(free_port(), f"opcua.endpoint=opc.tcp://0.0.0.0:{free_port()}/agc/")
    with pytest.raises(OpcUaError) as err:
        service.serve(cfg, out=None, should_stop=lambda: True)
    text = str(err.value)
    assert "is not loopback: it needs Sign&Encrypt" in text
    assert "opcua.certificate, opcua.private_key" in text and "agc-opcua certs" in text
    no_users = load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim",
                         "opcua.enabled=true", "opcua.endpoint=opc.tcp://10.1.2.3:4840/",
                         "opcua.certificate=/nonexistent.der", "opcua.private_key=/nonexistent.pem"])
    with pytest.raises(OpcUaError, match="missing opcua.users"):
        service.serve(no_users, out=None, should_stop=lambda: True)


def test_a_port_in_use_is_refused_before_the_server_process_starts(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A second agc-run on the same endpoint: one line naming the port, and no server process
    was started (it used to take seconds to say so, after asyncua had built its tree)."""
    from agc_rt.daemon import opcua_link

    started: list[Any] = []
    monkeypatch.setattr(opcua_link.subprocess, "Popen", lambda *a, **k: started.append(a))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(OpcUaError) as err:
            service.serve(opcua_cfg(port), out=None, should_stop=lambda: True)
    assert str(err.value) == f"opcua.endpoint: port {port} on 127.0.0.1 is in use"
    assert started == []


def test_sign_and_encrypt_with_certificates_from_the_documented_command(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "agc_rt.daemon.opcua_cli", "certs", str(tmp_path),
                          "--host", "127.0.0.1"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    cert, key = tmp_path / "server-cert.der", tmp_path / "server-key.pem"
    assert cert.is_file() and key.is_file()
    assert key.stat().st_mode & 0o777 == 0o600 and cert.stat().st_mode & 0o777 == 0o644
    # made again in the same folder: refused, the certificate the clients trust is kept
    before = cert.read_bytes()
    again = subprocess.run([sys.executable, "-m", "agc_rt.daemon.opcua_cli", "certs",
                            str(tmp_path), "--host", "127.0.0.1"], capture_output=True, text=True,
                           timeout=120)
    assert again.returncode == 3 and "exists" in again.stderr and "--overwrite" in again.stderr
    assert cert.read_bytes() == before
    port = free_port()
    cfg = opcua_cfg(port, f"opcua.certificate={cert}", f"opcua.private_key={key}")

    async def go(url: str) -> None:
        plain = Client(url, timeout=10)
        plain.set_user("op")
        plain.set_password(PASSWORDS["op"])
        with pytest.raises(Exception):  # the NoSecurity endpoint is not offered
            await plain.connect()
        client = Client(url, timeout=10)
        client.set_user("op")
        client.set_password(PASSWORDS["op"])
        await client.set_security_string(
            f"Basic256Sha256,SignAndEncrypt,{tmp_path / 'client-cert.der'},"
            f"{tmp_path / 'client-key.pem'}")
        await client.connect()
        try:
            assert await read(client, "State") == "active"
        finally:
            await client.disconnect()

    with Daemon(cfg):
        run(go(f"opc.tcp://127.0.0.1:{port}/agc/"))


def test_status_reads_waiting_for_initial_data_until_the_first_snapshot() -> None:
    """A client that connects before the daemon's first snapshot (the server process starts
    first) reads no value rather than "" and NaN dressed as the state and the position; the
    first snapshot makes them good."""
    from agc_rt.daemon.opcua_link import OpcUaConfig
    from agc_rt.daemon.opcua_server import PlantServer

    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/agc/"
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)

    async def scenario() -> tuple[Any, Any, Any]:
        plant = PlantServer(OpcUaConfig(enabled=True, endpoint=endpoint), b)
        await plant.setup()
        await plant.server.start()
        try:
            async with Client(endpoint) as c:
                ns = await c.get_namespace_index(NS)
                state = c.get_node(f"ns={ns};s=AGC.Status.State")
                pos = c.get_node(f"ns={ns};s=AGC.Status.Position")
                before = (await state.read_data_value(raise_on_bad_status=False),
                          await pos.read_data_value(raise_on_bad_status=False))
                await plant._publish({"state": "active", "x": 0.08206})
                after = await state.read_data_value(), await pos.read_data_value()
                return before, after, ns
        finally:
            await plant.server.stop()

    try:
        before, after, _ = asyncio.run(scenario())
    finally:
        a.close(), b.close()
    for dv in before:
        assert dv.StatusCode.value == ua.StatusCodes.BadWaitingForInitialData, dv
    assert after[0].StatusCode.is_good() and after[0].Value.Value == "active"
    assert after[1].Value.Value == 0.08206
