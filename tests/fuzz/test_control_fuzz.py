"""Operator requests fuzzed into the running daemon's control socket (hypothesis).

One daemon (``daemon.serve`` in lockstep on the in-process mill, control socket on; the same
harness as tests/integration/test_control_socket.py) takes random lines over the real Unix
socket: requests with known and unknown commands and arguments of every JSON type (NaN and
infinities included), arbitrary JSON values, and raw bytes. Every line gets exactly one answer,
a JSON object with ``ok``; a refusal has a non-empty reason and is never an internal error; the
daemon never dies and nothing a request does makes the supervisor trip. Valid requests do act
(stop, start, moves, controller choice): the state wanders, and each state is fuzzed in turn.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any, Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agc_rt.config import load
from agc_rt.daemon.operator import COMMANDS
from tests.integration.test_control_socket import Daemon

leaf = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                 st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
value = st.recursive(leaf, lambda kids: st.one_of(st.lists(kids, max_size=3),
                                                  st.dictionaries(st.text(max_size=6), kids,
                                                                  max_size=3)), max_leaves=8)
number = st.one_of(st.floats(0.0, 0.1), st.floats(0.0, 60.0), value)
request = st.fixed_dictionaries(
    {"cmd": st.one_of(st.sampled_from(sorted(COMMANDS)), value)},
    optional={"x": number, "duration": number, "id": value,
              "kind": st.one_of(st.sampled_from(["pid", "arc_lugre", "fuzzy_imc", "nope", ""]), value),
              "extra": value})
line = st.one_of(
    request.map(lambda r: json.dumps(r, allow_nan=True).encode()),
    value.map(lambda v: json.dumps(v, allow_nan=True).encode()),
    st.binary(min_size=1, max_size=300).filter(lambda b: b"\n" not in b and b.strip() != b""),
)


@pytest.fixture(scope="module")
def running(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Daemon, Path]]:
    sock = tmp_path_factory.mktemp("ctl") / "agc.sock"
    cfg = load([], ["loop.clock=lockstep", "log.enabled=false", "hardware.kind=sim",
                    "control.enabled=true", f"control.socket={sock}", "loop.status_every=0",
                    "controller.kind=pid", "loop.on_trip=wait"])
    with Daemon(cfg) as d:
        yield d, sock
    assert d.error is None, d.error


def exchange(conn: socket.socket, lines: list[bytes]) -> list[Any]:
    conn.sendall(b"".join(ln + b"\n" for ln in lines))
    buf = b""
    while buf.count(b"\n") < len(lines):
        chunk = conn.recv(65536)
        assert chunk, f"the daemon closed the connection after {buf!r}"
        buf += chunk
    return [json.loads(ln) for ln in buf.splitlines()]


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(line, min_size=1, max_size=4))
def test_every_request_gets_one_clear_answer(running: tuple[Daemon, Path],
                                             lines: list[bytes]) -> None:
    d, sock = running
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.settimeout(10.0)
        conn.connect(str(sock))
        replies = exchange(conn, lines)
    assert len(replies) == len(lines)
    for raw, reply in zip(lines, replies):
        assert isinstance(reply, dict) and isinstance(reply.get("ok"), bool), reply
        if not reply["ok"]:
            err = reply.get("error")
            assert isinstance(err, str) and err.strip(), reply
            assert not err.startswith("internal error") and "Traceback" not in err, (raw, err)
        if reply.get("status") is not None:
            assert reply["status"]["state"] in ("configured", "active", "stopping", "tripped")
    assert d.thread.is_alive() and d.error is None


def test_after_the_fuzzing_the_daemon_still_answers_and_never_tripped(
        running: tuple[Daemon, Path]) -> None:
    d, sock = running
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.settimeout(10.0)
        conn.connect(str(sock))
        (status,) = exchange(conn, [b'{"cmd": "status"}'])
    assert status["ok"] and status["protocol"] == 1
    trips = [e for e in d.trace.events if e[1] == "trip"]
    assert trips == [], trips


@pytest.mark.parametrize("cmd", [[], {}, [1, 2], {"a": 1}])
def test_an_unhashable_cmd_is_refused_as_unknown(cmd: Any) -> None:
    """Found by the fuzzing above: ``{"cmd": []}`` was an internal error (TypeError)."""
    from agc_rt.cycle.lifecycle import Refused
    from agc_rt.daemon.operator import Operator

    with pytest.raises(Refused, match="bad request: unknown cmd"):
        Operator.parse({"cmd": cmd})


@pytest.mark.parametrize("rid", [float("inf"), float("nan"), [1.0, float("-inf")]])
def test_an_id_that_is_not_json_is_not_echoed(rid: Any) -> None:
    """Found by the fuzzing above: ``"id": Infinity`` made the reply itself unencodable."""
    from agc_rt.daemon.control_socket import encode
    from agc_rt.daemon.operator import Operator

    op = Operator.__new__(Operator)  # parse and answer only; status() fails and says so
    reply = op.handle({"cmd": "nope", "id": rid})
    assert reply["id"] is None and reply["error"].startswith("bad request: unknown cmd")
    encode(reply)  # strict JSON
