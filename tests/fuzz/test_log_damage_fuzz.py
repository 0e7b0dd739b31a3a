"""MCAP logs truncated or corrupted at random offsets into every log tool (hypothesis).

A real log (the golden lockstep run, 185 KB, chunked and compressed) is cut at a random byte,
or has random bytes overwritten at random offsets, or both; then ``agc-log info / cat / doctor /
recover / export`` and ``agc-replay`` run on it through their command lines. No exception may
escape (a traceback is a failure), the exit code must be a documented one, and a failure must be
one ``tool: error: ...`` line. Whatever ``recover`` writes must be a finished file that ``doctor``
reads, with cycles in order. tests/unit/test_logtools.py has the hand-picked cases (cut in a
chunk, a bad CRC, foreign files) with their exact messages; this is the random sweep.
"""

from __future__ import annotations

import json
import random
import tempfile
from pathlib import Path

from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agc_rt.cli import agc_log, agc_replay
from tests.reliability.logread import cycles_and_events, finished

GOLDEN = Path(__file__).resolve().parents[1] / "replay" / "golden" / "step-10um-pid.mcap"
DATA = GOLDEN.read_bytes()
#: documented exit codes: 0 done, 1 problems found (doctor) or replay mismatch, 3 unreadable
EXITS = {0, 1, 3}

damage = st.fixed_dictionaries({
    "cut": st.one_of(st.none(), st.integers(0, len(DATA))),
    "flips": st.lists(st.tuples(st.integers(0, len(DATA) - 1), st.integers(1, 255)), max_size=6),
    "span": st.one_of(st.none(), st.tuples(st.integers(0, len(DATA) - 1), st.integers(1, 4096))),
    "seed": st.integers(0, 2**32 - 1),
})


def damaged(d: dict) -> bytes:
    buf = bytearray(DATA)
    for off, x in d["flips"]:
        buf[off] ^= x
    if d["span"] is not None:
        off, n = d["span"]
        rng = random.Random(d["seed"])
        buf[off:off + n] = bytes(rng.randrange(256) for _ in range(min(n, len(buf) - off)))
    if d["cut"] is not None:
        del buf[d["cut"]:]
    return bytes(buf)


def check(result, tool: str) -> None:  # type: ignore[no-untyped-def]
    text = result.output + result.stderr
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"{tool}: {type(result.exception).__name__}: {result.exception}"
    assert "Traceback" not in text, text
    assert result.exit_code in EXITS, (tool, result.exit_code, text)
    if result.exit_code == 3:
        errors = [ln for ln in result.stderr.splitlines() if ": error: " in ln]
        assert len(errors) == 1 and errors[0].startswith(f"{tool}: error: "), result.stderr


@settings(max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(damage)
def test_damaged_logs_give_clear_errors_and_recover_to_a_valid_file(d: dict) -> None:
    runner = CliRunner()  # click >= 8.2 keeps stderr apart
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "d.mcap"
        log.write_bytes(damaged(d))
        for args in (["info", str(log)], ["info", "--json", str(log)], ["doctor", str(log)],
                     ["cat", str(log), "--topic", "/agc/events"],
                     ["export", str(log), "-o", f"{tmp}/x.csv", "--fields", "meas_x,verdict"]):
            check(runner.invoke(agc_log, args), "agc-log")
        out = Path(tmp) / "r.mcap"
        res = runner.invoke(agc_log, ["recover", str(log), "-o", str(out)])
        check(res, "agc-log")
        if res.exit_code == 0:
            assert finished(out)
            cycles, _ = cycles_and_events(out)
            seqs = [c["tick_seq"] for c in cycles]
            assert seqs == sorted(seqs)
            check(runner.invoke(agc_log, ["doctor", str(out)]), "agc-log")
        res = runner.invoke(agc_replay, [str(log), "-q", "--summary", f"{tmp}/s.json"])
        check(res, "agc-replay")
        if res.exit_code == 0:  # a bit-exact replay of whatever was readable
            assert json.loads(Path(f"{tmp}/s.json").read_text())
