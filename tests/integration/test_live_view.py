"""The live view: a plain WebSocket client (the Foxglove protocol, subprotocol foxglove.sdk.v1)
subscribes to the live server of a lockstep run and receives cycle messages whose bytes are the
log's, with the log's schemas, topics and log times; decimation thins /agc/cycle only."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import pytest

# the test extra installs both: a missing one is a broken install, to fail on, not to skip
import foxglove  # noqa: E402,F401
import websockets  # noqa: E402

from agc_rt import bringup  # noqa: E402
from agc_rt.config import load  # noqa: E402
from agc_rt.datalog.reader import LogScan  # noqa: E402
from agc_rt.types import CycleRecord  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01  #: binary opcode: u8 op, u32 subscription id, u64 log time, payload


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def receive(url: str, want: int, got: dict[str, Any], ready: threading.Event) -> None:
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        channels: dict[int, dict[str, Any]] = {}
        subs: dict[int, str] = {}
        got["channels"] = channels
        got["messages"] = []
        while len(got["messages"]) < want:
            frame = await asyncio.wait_for(ws.recv(), 60)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        sid = len(subs) + 1
                        subs[sid] = ch["topic"]
                        new.append({"id": sid, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    if "/agc/cycle" in subs.values():
                        ready.set()
                continue
            if frame[0] != MESSAGE_DATA:
                continue
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            got["messages"].append((subs[sid], log_time, bytes(frame[13:])))


def run_with_client(tmp_path: Path, decimate: int, want: int) -> tuple[dict[str, Any], Path]:
    port = free_port()
    path = tmp_path / f"live-{decimate}.mcap"
    cfg = load([], ["loop.clock=lockstep", "hardware.kind=sim", "loop.duration=3.0",
                    "controller.kind=pid", "log.writer=process", "log.live=true",
                    f"log.live_port={port}", f"log.live_decimate={decimate}"], "step-10um")
    got: dict[str, Any] = {}
    ready = threading.Event()
    client = threading.Thread(target=lambda: asyncio.run(
        receive(f"ws://127.0.0.1:{port}", want, got, ready)), daemon=True)
    started = threading.Event()

    def on_tick(rec: CycleRecord) -> None:
        if not started.is_set():  # the first cycle waits for the viewer (virtual time)
            started.set()
            client.start()
            assert ready.wait(60), "the WebSocket client never saw /agc/cycle advertised"
        elif rec.tick.seq % 50 == 0:
            time.sleep(0.005)  # at most ~10x real time: a viewer keeps up

    bringup.run(cfg, log_path=path, on_tick=on_tick)
    client.join(60)
    assert not client.is_alive(), "the client did not receive the messages"
    return got, path


def logged(path: Path) -> dict[str, dict[int, bytes]]:
    """topic -> log_time -> message bytes, from the MCAP file."""
    out: dict[str, dict[int, bytes]] = {}
    with LogScan(path) as scan:
        for m in scan.messages():
            out.setdefault(scan.topic(m.channel_id), {})[m.log_time] = m.data
    return out


def test_live_cycle_messages_are_the_logs_bytes(tmp_path: Path) -> None:
    got, path = run_with_client(tmp_path, decimate=1, want=500)
    log = logged(path)
    cycles = [(t, data) for topic, t, data in got["messages"] if topic == "/agc/cycle"]
    assert len(cycles) >= 300
    for t, data in cycles:
        assert log["/agc/cycle"][t] == data  # same bytes at the same (Unix epoch) log time
    seqs = [json.loads(d)["tick_seq"] for _, d in cycles]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # contiguous: nothing dropped
    with LogScan(path) as scan:
        for _ in scan.messages():  # channels and schemas fill in as the pass goes
            pass
        schemas = {ch.topic: scan.schemas[ch.schema_id] for ch in scan.channels.values()}
    for ch in got["channels"].values():  # the live channels carry the log's schemas
        sch = schemas[ch["topic"]]
        assert (ch["schemaName"], ch["encoding"]) == (sch.name, "json")
        assert json.loads(ch["schema"]) == json.loads(sch.data)
    assert {"/agc/cycle", "/agc/events", "/agc/log"} <= {c["topic"] for c in got["channels"].values()}


def test_decimation_thins_the_cycles(tmp_path: Path) -> None:
    got, path = run_with_client(tmp_path, decimate=10, want=100)
    seqs = [json.loads(d)["tick_seq"] for topic, _, d in got["messages"] if topic == "/agc/cycle"]
    assert len(seqs) >= 50
    assert all(b - a == 10 for a, b in zip(seqs, seqs[1:]))
    assert len(logged(path)["/agc/cycle"]) == 3000  # the log keeps every cycle


@pytest.mark.parametrize("writer", ["process", "thread"])
def test_a_live_port_in_use_is_one_line_naming_the_port(tmp_path: Path, writer: str) -> None:
    """A second agc-run with the live view on the same port fails at start-up (exit 3) with the
    live view's reason, not the log writer's wrapping of it."""
    from click.testing import CliRunner

    from agc_rt.cli import agc_run

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = CliRunner().invoke(agc_run, [
            "--clock", "lockstep", "--duration", "0.1", "--set", "hardware.kind=sim",
            "--set", "log.live=true", "--set", f"log.live_port={port}",
            "--set", f"log.writer={writer}", "--log", str(tmp_path / "x.mcap")])
    assert res.exit_code == 3, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert lines[-1] == (f"agc-run: error: log.live: cannot serve ws://127.0.0.1:{port}: port "
                         f"{port} on 127.0.0.1 is in use (another agc-run's live view?); set "
                         f"log.live_port"), res.output
    assert not (tmp_path / "x.mcap").exists()
