"""The cycle codec: keys follow types.py, floats survive bit for bit (NaN and infinities too),
every message validates against its JSON Schema, bad messages give LogFormatError."""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agc_rt.datalog import schema
from agc_rt.datalog.schema import CycleCodec, LogFormatError
from agc_rt.types import (
    Command,
    CycleRecord,
    DriveState,
    Health,
    Measurement,
    Reference,
    Tick,
    Verdict,
)

DIAG = ("e", "u_p", "integral", "saturated")
BACKENDS = [b for b in (schema.STDLIB, schema.ORJSON) if b is not None]


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def same(a: float, b: float) -> bool:
    """Bit-identical; NaN stands for every NaN (JSON keeps no payload)."""
    return bits(a) == bits(b) or (math.isnan(a) and math.isnan(b))


any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(0, 2**64 - 1).map(lambda i: struct.unpack("<d", struct.pack("<Q", i))[0]),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e308, math.inf, -math.inf, math.nan, 0.1]),
)


@st.composite
def records(draw: Any) -> CycleRecord:
    f = lambda: draw(any_float)  # noqa: E731
    tick = Tick(draw(st.integers(0, 2**40)), f(), f(), f(), draw(st.integers(0, 1000)))
    meas = Measurement(f(), f(), f(), f(), f(), draw(st.sampled_from(list(DriveState))), f(),
                       Health(draw(st.integers(0, 511))), draw(st.integers(0, 0xFFFF)), f())
    ref = Reference(f(), f(), f(), f())
    return CycleRecord(tick, meas, ref, Command(f(), draw(st.booleans())),
                       Command(f(), draw(st.booleans())), draw(st.integers(0, 7)),
                       draw(st.sampled_from(list(Verdict))), draw(st.text(max_size=40)),
                       {k: f() for k in DIAG}, f(), f(), f())


def float_values(rec: CycleRecord, codec: CycleCodec) -> list[float]:
    values = codec.flatten(rec)
    return [v for v, fld in zip(values, codec.fields) if fld.kind is float]


def test_keys_follow_the_record_types() -> None:
    codec = CycleCodec(DIAG)
    expected_count = 5 + 11 + 4 + 2 + 2 + 3 + len(DIAG) + 3  # Tick, Measurement, Reference, ...
    assert len(codec.keys) == expected_count
    for key in ("tick_seq", "tick_t", "tick_lateness", "meas_x", "meas_p_a", "meas_drive",
                "meas_x_true", "ref_x", "ref_j", "raw_omega", "applied_enable", "clipped",
                "verdict", "reason", "diag_e", "diag_saturated", "t_read", "t_write"):
        assert key in codec.keys
    assert codec.keys[:2] == ("tick_seq", "tick_t")  # the writer relies on seq and t first
    props = codec.json_schema()["properties"]
    assert "[m]" in props["meas_x"]["description"]  # units come from the types.py comments
    assert "OPERATION_ENABLED" in props["meas_drive"]["description"]


@pytest.mark.parametrize("backend", BACKENDS, ids=lambda b: b.name)
@settings(max_examples=120, deadline=None)
@given(rec=records())
def test_every_float_round_trips_bit_for_bit(backend: schema.JsonBackend, rec: CycleRecord) -> None:
    codec = CycleCodec(DIAG, backend)
    back = codec.decode(codec.encode(rec))
    for a, b in zip(float_values(rec, codec), float_values(back, codec)):
        assert same(a, b), (a, b)
    assert back.tick.seq == rec.tick.seq and back.meas.health == rec.meas.health
    assert back.meas.drive is rec.meas.drive and back.verdict is rec.verdict
    assert back.raw.enable is rec.raw.enable and back.reason == rec.reason
    assert list(back.diag) == list(DIAG)


@settings(max_examples=60, deadline=None)
@given(rec=records())
def test_every_message_validates_against_its_schema(rec: CycleRecord) -> None:
    codec = CycleCodec(DIAG)
    validator = jsonschema.Draft202012Validator(codec.json_schema())
    validator.validate(json.loads(codec.encode(rec)))


def test_non_finite_floats_are_null_and_infinity_strings() -> None:
    codec = CycleCodec(DIAG)
    rec = CycleRecord(Tick(0, 0.0, 1e-3), Measurement(0.0, math.nan, 1.0, 2.0, -math.inf),
                      Reference(math.inf), Command(-0.0), Command(0.0), 0, Verdict.OK, "",
                      dict.fromkeys(DIAG, 0.0))
    d = json.loads(codec.encode(rec))
    assert d["meas_x"] is None and d["meas_x_true"] is None
    assert d["meas_omega"] == "-Infinity" and d["ref_x"] == "Infinity"
    assert bits(codec.decode(codec.encode(rec)).raw.omega) == bits(-0.0)


def test_schemas_have_no_refs() -> None:
    def walk(node: Any) -> None:
        if isinstance(node, dict):
            assert "$ref" not in node
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    for s in (CycleCodec(DIAG).json_schema(), schema.event_schema(), schema.frame_schema()):
        jsonschema.Draft202012Validator.check_schema(s)
        walk(s)


def test_events_and_frames_validate() -> None:
    ev = schema.event_dict(math.nan, "trip", "stale", {"n": 3, "x": math.inf, "raw": b"\x01"})
    jsonschema.validate(ev, schema.event_schema())
    assert ev["t"] is None and ev["fields"] == {"n": 3, "x": "Infinity", "raw": "01"}
    fr = schema.frame_dict(0.001, 0x181, b"\x00\xff", True)
    jsonschema.validate(fr, schema.frame_schema())
    assert fr["data"] == "00ff"


def test_missing_or_bad_diag_values_become_nan_not_an_exception() -> None:
    codec = CycleCodec(DIAG)
    rec = CycleRecord(Tick(0, 0.0, 1e-3), Measurement(0.0, 0.08, 1.0, 2.0, 0.0), Reference(0.08),
                      Command(1.0), Command(1.0), 0, Verdict.OK, "", {"e": "oops", "u_p": 1.0})
    values = dict(zip(codec.keys, codec.flatten(rec)))
    assert math.isnan(values["diag_e"]) and values["diag_u_p"] == 1.0
    assert math.isnan(values["diag_integral"])


@pytest.mark.parametrize("data, words", [
    (b"{not json", "not valid JSON"),
    (b"[1, 2]", "not a JSON object"),
    (b'{"tick_seq": 1}', "lacks the key"),
])
def test_bad_messages_raise_log_format_error(data: bytes, words: str) -> None:
    with pytest.raises(LogFormatError, match=words):
        CycleCodec(DIAG).decode(data)


@pytest.mark.parametrize("key, value", [("meas_drive", 99), ("meas_x", "abc"), ("tick_seq", "1")])
def test_wrong_values_are_named(key: str, value: Any) -> None:
    codec = CycleCodec(DIAG)
    rec = CycleRecord(Tick(0, 0.0, 1e-3), Measurement(0.0, 0.08, 1.0, 2.0, 0.0), Reference(0.08),
                      Command(1.0), Command(1.0), 0, Verdict.OK, "", dict.fromkeys(DIAG, 0.0))
    d = json.loads(codec.encode(rec))
    d[key] = value
    assert any(p.startswith(key) for p in codec.check(d))
    if key != "tick_seq":  # an int field holding a str is only caught by check()
        with pytest.raises(LogFormatError, match=key):
            codec.decode(json.dumps(d))


def test_packed_layout_round_trips_and_cuts_long_reasons() -> None:
    codec = CycleCodec(DIAG)
    rec = CycleRecord(Tick(7, 0.007, 1e-3, 2e-6, 1), Measurement(0.007, 0.08, 1.0, 2.0, 3.0),
                      Reference(0.08), Command(1.5), Command(1.25), 2, Verdict.HOLD, "é" * 300,
                      dict.fromkeys(DIAG, 0.5))
    fmt = struct.Struct(codec.pack_format(255))
    packed = fmt.pack(*codec.make_flatten(text_as_bytes=True)(rec))
    values = codec.from_packed(fmt.unpack(packed))
    back = codec.unflatten(codec.to_dict(values))
    assert back.tick == rec.tick and back.applied == rec.applied and back.diag == rec.diag
    assert 0 < len(back.reason.encode()) <= 255 and back.reason.startswith("é")
