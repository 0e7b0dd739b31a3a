"""Hostile and busy OPC UA clients for ``tools/bench_loop.py --opcua`` (run as its own process).

    python tools/opcua_load.py opc.tcp://127.0.0.1:4841/agc/ USER PASSWORD

Until killed, at once: a subscription to every status variable at a 10 ms publishing interval;
a flood of method calls (``Reset``, refused while active, so the mill is not disturbed) as fast
as the server answers; a second session that subscribes and never reads its socket again; and a
raw TCP connection that never sends a byte. Prints what it did every 5 s.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import sys
import time
from urllib.parse import urlsplit

from asyncua import Client, ua

NS = "urn:agc-rt"


async def connect(url: str, user: str, password: str) -> Client:
    while True:
        client = Client(url, timeout=10)
        client.set_user(user)
        client.set_password(password)
        try:
            await client.connect()
            return client
        except (OSError, asyncio.TimeoutError, ua.UaError):
            await asyncio.sleep(0.2)


async def main(url: str, user: str, password: str) -> None:
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)
    parts = urlsplit(url)
    client = await connect(url, user, password)
    idx = await client.get_namespace_index(NS)
    status = client.get_node(ua.NodeId("AGC.Status", idx))
    variables = await status.get_children()
    got = [0]

    class Handler:
        def datachange_notification(self, node: object, val: object, data: object) -> None:
            got[0] += 1

    sub = await client.create_subscription(10, Handler())
    await sub.subscribe_data_change(variables)
    silent = await connect(url, user, password)  # subscribes, then its reader is stalled
    sub2 = await silent.create_subscription(10, Handler())
    await sub2.subscribe_data_change(variables)
    silent.uaclient.protocol.transport.pause_reading()
    raw = socket.create_connection((parts.hostname, parts.port or 4840))  # never speaks
    agc = client.get_node(ua.NodeId("AGC", idx))
    reset = ua.QualifiedName("Reset", idx)
    print("opcua_load: connected", flush=True)  # bench_loop.py starts the loop now
    calls, t_print = 0, time.monotonic() + 5.0
    refused = 0
    while True:
        try:
            await agc.call_method(reset)
        except ua.UaStatusCodeError:
            refused += 1
        calls += 1
        if time.monotonic() >= t_print:
            print(f"opcua_load: {calls} calls ({refused} refused by the server), {got[0]} "
                  f"notifications", flush=True)
            t_print += 5.0
    raw.close()


if __name__ == "__main__":
    try:  # a client on another machine would not share the loop's real-time priority
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    try:
        asyncio.run(main(*sys.argv[1:4]))
    except (ConnectionError, ua.UaError, OSError, asyncio.TimeoutError):
        pass  # the server went away at the end of a block
