"""The log's messages: ``CycleRecord`` <-> flat tuple/dict <-> JSON bytes, and their JSON Schemas.

The cycle message is one flat JSON object per cycle. Its keys are derived from ``agc_rt/types.py``,
never listed by hand:

* ``<record field>_<sub-field>`` for the nested records: ``tick_seq``, ``tick_t``, ``meas_x``,
  ``meas_p_a``, ``ref_v``, ``raw_omega``, ``applied_enable``, ...
* the plain name for the scalars: ``clipped``, ``verdict``, ``reason``, ``t_read``, ...
* ``diag_<key>`` for each of the controller's ``diag_fields`` (fixed when the codec is made).

Enums (``DriveState``, ``Health``, ``Verdict``) are written as their integer values.

Floats are written with the shortest text that reads back to the same double (Python's ``repr``,
orjson's Ryu), so ``decode(encode(x))`` is bit-exact. JSON has no NaN or infinity: **NaN is written
as ``null``** (plotting tools show a gap, which is what ``meas_x_true`` on hardware should look
like) and **+inf / -inf as the strings ``"Infinity"`` / ``"-Infinity"``** (what Python's ``float()``
and JavaScript's ``Number()`` parse). The JSON Schemas say exactly that and use no ``$ref``.

orjson encodes and decodes about 10 times faster than the standard library (see
``tools/bench_log.py``); it is used when installed, with :mod:`json` as the fallback. Both write
the same values.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import json
import math
import re
import typing
from operator import itemgetter
from typing import Any, Callable, Iterable, Mapping, Sequence

from agc_rt.errors import AgcError
from agc_rt.types import Command, CycleRecord, DriveState, Health, Measurement, Reference, Tick, Verdict

try:  # the fast path; the standard library is the fallback
    import orjson as _orjson
except ImportError:  # pragma: no cover - exercised by the backend-parametrised tests
    _orjson = None

#: bump when the message layout changes incompatibly (readers check it)
SCHEMA_VERSION = 1
#: keys added to the records after the logs of this schema version began, each the last field of
#: its record with a default: a log without them still reads (logs written since carry them)
ADDED_LATER: tuple[str, ...] = ("meas_roll_speed",)

CYCLE_SCHEMA_NAME = "agc.Cycle"
EVENT_SCHEMA_NAME = "agc.Event"
FRAME_SCHEMA_NAME = "can.Frame"
FOXGLOVE_LOG_SCHEMA_NAME = "foxglove.Log"  #: the name Foxglove's Log panel looks for

NAN = math.nan
INF_TEXT = {math.inf: "Infinity", -math.inf: "-Infinity"}
_TEXT_INF = {"Infinity": math.inf, "-Infinity": -math.inf}


class LogFormatError(AgcError, ValueError):
    """A log file or one of its messages is not what agc_rt writes (truncated, corrupt, foreign)."""


# ---- JSON backend --------------------------------------------------------------------------------
class JsonBackend(typing.NamedTuple):
    name: str
    dumps: Callable[[Any], bytes]
    loads: Callable[[bytes | str], Any]


def _std_dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=str).encode()


STDLIB = JsonBackend("json", _std_dumps, json.loads)
ORJSON = (JsonBackend("orjson", lambda obj: _orjson.dumps(obj, default=str), _orjson.loads)
          if _orjson is not None else None)
#: the backend used unless a codec is given another one
DEFAULT_BACKEND: JsonBackend = ORJSON or STDLIB


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced (NaN -> None, +-inf -> text) and bytes as hex, so
    any JSON encoder accepts it. Used on the low-rate paths (events, metadata)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else (None if value != value else INF_TEXT[value])
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).hex()
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def to_float(value: Any) -> float:
    """The float a JSON value stands for: ``None`` -> NaN, ``"Infinity"`` -> inf, numbers as is.

    :raises LogFormatError: anything else.
    """
    if value is None:
        return NAN
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str) and value in _TEXT_INF:
        return _TEXT_INF[value]
    raise LogFormatError(f"expected a number, null or \"Infinity\", got {value!r}")


# ---- field list, derived from types.py -----------------------------------------------------------
@dataclasses.dataclass(frozen=True, slots=True)
class Field:
    """One key of the flat cycle message."""

    key: str  #: flat JSON key
    kind: type  #: float, int, bool or str
    path: tuple[str, ...]  #: attribute path in CycleRecord, e.g. ("meas", "x") or ("diag", "e")
    enum: type[enum.Enum] | None  #: the enum the integer stands for, if any
    description: str  #: the ``#:`` comment of the field in types.py (units)


_COMMENT = re.compile(r"^\s+(\w+)\s*:[^#]*#:\s*(.*)$")


def _comments(cls: type) -> dict[str, str]:
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):  # pragma: no cover - frozen installs without sources
        return {}
    return {m.group(1): m.group(2).strip() for line in source.splitlines()
            if (m := _COMMENT.match(line))}


def _kind(tp: Any) -> tuple[type, type[enum.Enum] | None]:
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return int, tp
    if tp in (float, int, bool, str):
        return tp, None
    raise TypeError(f"no log encoding for field type {tp!r}")  # a types.py change needs one


def _record_fields(diag_fields: Sequence[str]) -> tuple[Field, ...]:
    out: list[Field] = []
    top_hints = typing.get_type_hints(CycleRecord)
    top_docs = _comments(CycleRecord)
    for f in dataclasses.fields(CycleRecord):
        tp = top_hints[f.name]
        if f.name == "diag":
            out += [Field(f"diag_{k}", float, ("diag", k), None, f"controller internal {k!r}")
                    for k in diag_fields]
        elif dataclasses.is_dataclass(tp):
            hints, docs = typing.get_type_hints(tp), _comments(tp)
            for sub in dataclasses.fields(tp):
                kind, en = _kind(hints[sub.name])
                doc = docs.get(sub.name, "")
                if f.name in ("raw", "applied"):
                    doc = f"{top_docs.get(f.name, f.name)}: {doc}"
                out.append(Field(f"{f.name}_{sub.name}", kind, (f.name, sub.name), en, doc))
        else:
            kind, en = _kind(tp)
            out.append(Field(f.name, kind, (f.name,), en, top_docs.get(f.name, "")))
    keys = [f.key for f in out]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"diag_fields give duplicate log keys {dup}")
    return tuple(out)


# ---- the cycle codec -----------------------------------------------------------------------------
_SUB_TYPES: dict[str, type] = {"tick": Tick, "meas": Measurement, "ref": Reference,
                               "raw": Command, "applied": Command}


class _EnumTable(dict):  # type: ignore[type-arg]
    """value -> enum member, filled on first use (``Health`` flags combine freely)."""

    def __init__(self, cls: type[enum.Enum]) -> None:
        super().__init__()
        self.cls = cls

    def __missing__(self, value: Any) -> enum.Enum:
        if not isinstance(value, int) or isinstance(value, bool):
            raise TypeError(f"{self.cls.__name__}: expected an integer, got {value!r}")
        member = self.cls(value)  # raises ValueError for a value the enum does not have
        self[value] = member
        return member


_ENUMS: dict[str, _EnumTable] = {c.__name__: _EnumTable(c) for c in (DriveState, Health, Verdict)}


class CycleCodec:
    """Encodes and decodes ``/agc/cycle`` messages for one controller's ``diag_fields``.

    :param diag_fields: the controller's diag keys, in its fixed order.
    :param backend: the JSON implementation (default: orjson if installed, else :mod:`json`).
    """

    def __init__(self, diag_fields: Iterable[str] = (), backend: JsonBackend | None = None,
                 absent: Iterable[str] = ()) -> None:
        self.diag_fields = tuple(str(k) for k in diag_fields)
        self.backend = backend or DEFAULT_BACKEND
        every = _record_fields(self.diag_fields)
        #: keys of :data:`ADDED_LATER` that the log being read does not have (decoded as their
        #: defaults: each is the last field of its record, so the records are built without it)
        self.absent = frozenset(absent)
        if not self.absent <= set(ADDED_LATER):
            raise ValueError(f"only {sorted(ADDED_LATER)} may be absent, got {sorted(self.absent)}")
        self.fields = tuple(f for f in every if f.key not in self.absent)
        self.keys = tuple(f.key for f in self.fields)
        self._float_idx = tuple(i for i, f in enumerate(self.fields) if f.kind is float)
        self._floats_of = itemgetter(*self._float_idx)
        #: record -> tuple in ``keys`` order (the writer thread's hand-off)
        self.flatten: Callable[[CycleRecord], tuple[Any, ...]] = self.make_flatten()
        self._unflatten: Callable[[dict[str, Any]], CycleRecord] = self._make_unflatten()
        self._float_keys = tuple(f.key for f in self.fields if f.kind is float)
        #: (a :meth:`cycle` dict, its Tick, Measurement, Reference) -> CycleRecord with an empty
        #: ``diag``: what a replay's metrics read (the controller's internals are not decoded twice,
        #: and the inputs the replay has already built are used as they are)
        self.unflatten_around: Callable[[dict[str, Any], Tick, Measurement, Reference],
                                        CycleRecord] = self._make_unflatten(False, around=True)
        #: a :meth:`cycle` dict, or the message's JSON object as it is (floats restored inline)
        #: -> (Tick, Measurement, Reference): what a replay feeds the loop
        self.inputs_of: Callable[[dict[str, Any]], tuple[Tick, Measurement, Reference]] = (
            self._make_inputs_of())

    # -- code generation: straight-line attribute access is ~5x faster than a loop over paths
    def make_flatten(self, text_as_bytes: bool = False) -> Callable[[CycleRecord], tuple[Any, ...]]:
        """A record -> tuple function; ``text_as_bytes`` gives UTF-8 bytes for the str fields
        (what :meth:`pack_format` packs)."""
        exprs = [f"float(d[{f.path[1]!r}])" if f.path[0] == "diag" else "r." + ".".join(f.path)
                 for f in self.fields]
        if text_as_bytes:
            exprs = [e + ".encode()" if f.kind is str else e for e, f in zip(exprs, self.fields)]
        src = "def flatten(r):\n    d = r.diag\n    return (" + ", ".join(exprs) + ",)\n"
        namespace: dict[str, Any] = {}
        exec(src, namespace)  # noqa: S102 - source built from dataclass field names only
        fast = namespace["flatten"]
        fields = self.fields

        def flatten(rec: CycleRecord) -> tuple[Any, ...]:
            """The record as a tuple in ``keys`` order (a missing diag key becomes NaN)."""
            try:
                return fast(rec)  # type: ignore[no-any-return]
            except (KeyError, TypeError, ValueError, AttributeError):
                return tuple(_flatten_slow(rec, fields, text_as_bytes))

        return flatten

    def pack_format(self, text_bytes: int = 255) -> str:
        """A :mod:`struct` format for the flat tuple (text as a Pascal string of at most
        ``text_bytes`` bytes, longer text is cut)."""
        codes = {float: "d", int: "q", bool: "?", str: f"{text_bytes + 1}p"}
        return "<" + "".join(codes[f.kind] for f in self.fields)

    def from_packed(self, values: Sequence[Any]) -> list[Any]:
        """Packed values back to flat values (bytes -> str)."""
        out = list(values)
        for i, f in enumerate(self.fields):
            if f.kind is str:
                out[i] = bytes(out[i]).decode("utf-8", "ignore")  # a cut character goes
        return out

    def _make_unflatten(self, with_diag: bool = True,
                        around: bool = False) -> Callable[..., CycleRecord]:
        def value(f: Field) -> str:
            v = f"d[{f.key!r}]"
            if f.kind is float:  # inline fast path: a float stays as it is
                return f"(v if (v := {v}).__class__ is float else F(v))"
            if f.enum is not None:  # a dict lookup is 10x cheaper than calling the enum
                return f"{f.enum.__name__}[{v}]"
            return v

        by_top = {f.path[0]: [] for f in self.fields}  # type: dict[str, list[Field]]
        for f in self.fields:
            by_top[f.path[0]].append(f)
        args = []  # positional, in CycleRecord's field order: cheaper than keywords
        for top in (f.name for f in dataclasses.fields(CycleRecord)):
            group = by_top.get(top, [])
            if top == "diag":
                args.append("{" + ", ".join(f"{f.path[1]!r}: {value(f)}" for f in group
                                            if with_diag) + "}")
            elif around and top in ("tick", "meas", "ref"):
                args.append(top)
            elif top in _SUB_TYPES:
                args.append(f"{_SUB_TYPES[top].__name__}({', '.join(value(f) for f in group)})")
            else:
                args.append(value(group[0]))
        src = (f"def unflatten(d{', tick, meas, ref' if around else ''}):\n"
               "    return CycleRecord(" + ", ".join(args) + ")\n")
        namespace: dict[str, Any] = {"CycleRecord": CycleRecord, "F": to_float, **_ENUMS,
                                     **{t.__name__: t for t in _SUB_TYPES.values()}}
        exec(src, namespace)  # noqa: S102 - source built from dataclass field names only
        return namespace["unflatten"]  # type: ignore[no-any-return]

    def _make_inputs_of(self) -> Callable[[dict[str, Any]], tuple[Tick, Measurement, Reference]]:
        kinds = {f.key: f for f in self.fields}

        def args(prefix: str, cls: type) -> str:
            out = []
            for sub in dataclasses.fields(cls):
                if f"{prefix}_{sub.name}" in self.absent:
                    break  # a trailing field the log predates: the record's default
                f = kinds[f"{prefix}_{sub.name}"]
                v = f"d[{f.key!r}]"
                if f.enum is not None:
                    v = f"{f.enum.__name__}[{v}]"
                elif f.kind is float:  # null and "Infinity" restored inline (as in unflatten)
                    v = f"(v if (v := {v}).__class__ is float else F(v))"
                out.append(v)
            return ", ".join(out)

        src = ("def inputs_of(d):\n    return (Tick(" + args("tick", Tick) + "), Measurement("
               + args("meas", Measurement) + "), Reference(" + args("ref", Reference) + "))\n")
        namespace: dict[str, Any] = {"Tick": Tick, "Measurement": Measurement,
                                     "Reference": Reference, "F": to_float, **_ENUMS}
        exec(src, namespace)  # noqa: S102 - source built from dataclass field names only
        return namespace["inputs_of"]  # type: ignore[no-any-return]

    def cycle(self, data: bytes | str) -> dict[str, Any]:
        """A ``/agc/cycle`` message as its JSON object with every float restored (null -> NaN,
        "Infinity" -> inf); enums stay integers.

        :raises LogFormatError: as :meth:`decode`.
        """
        d = self.loads(data)
        fix = to_float
        for k in self._float_keys:
            try:
                if d[k].__class__ is not float:
                    d[k] = fix(d[k])
            except KeyError:
                raise LogFormatError(f"cycle message (seq {d.get('tick_seq')}) lacks the key "
                                     f"{k!r}") from None
            except LogFormatError as err:
                raise LogFormatError(f"bad cycle message (seq {d.get('tick_seq')}): {k}: "
                                     f"{err}") from None
        return d

    # -- values <-> JSON
    def to_dict(self, values: Sequence[Any]) -> dict[str, Any]:
        """A flat tuple as the JSON-ready dict (non-finite floats replaced, see the module doc)."""
        if not all(map(math.isfinite, self._floats_of(values))):
            fixed = list(values)
            for i in self._float_idx:
                v = fixed[i]
                if not math.isfinite(v):
                    fixed[i] = None if v != v else INF_TEXT[v]
            values = fixed
        return dict(zip(self.keys, values))

    def encode_values(self, values: Sequence[Any]) -> bytes:
        return self.backend.dumps(self.to_dict(values))

    def encode(self, rec: CycleRecord) -> bytes:
        """One record as the bytes of its ``/agc/cycle`` message."""
        return self.encode_values(self.flatten(rec))

    def decode(self, data: bytes | str) -> CycleRecord:
        """The record a ``/agc/cycle`` message holds.

        :raises LogFormatError: not JSON, or a key missing, or a value of the wrong type.
        """
        return self.unflatten(self.loads(data))

    def loads(self, data: bytes | str) -> dict[str, Any]:
        try:
            d = self.backend.loads(data)
        except ValueError as err:  # json.JSONDecodeError and orjson.JSONDecodeError
            raise LogFormatError(f"cycle message is not valid JSON: {err}") from None
        if not isinstance(d, dict):
            raise LogFormatError(f"cycle message is not a JSON object: {str(data)[:60]}")
        return d

    def unflatten(self, d: dict[str, Any]) -> CycleRecord:
        try:
            return self._unflatten(d)
        except KeyError as err:
            raise LogFormatError(f"cycle message lacks the key {err.args[0]!r}") from None
        except (TypeError, ValueError) as err:
            problems = self.check(d)
            raise LogFormatError(f"bad cycle message: {'; '.join(problems) or err}") from None

    def check(self, d: Mapping[str, Any]) -> list[str]:
        """What is wrong with a decoded cycle message (empty when it matches the schema)."""
        problems = []
        for f in self.fields:
            if f.key not in d:
                problems.append(f"{f.key}: missing")
                continue
            v = d[f.key]
            if f.kind is float:
                ok = (v is None or v in _TEXT_INF if isinstance(v, (str, type(None)))
                      else isinstance(v, (int, float)) and not isinstance(v, bool))
            elif f.kind is int:
                ok = isinstance(v, int) and not isinstance(v, bool)
                if ok and f.enum is not None and f.enum not in (Health,):
                    ok = v in {m.value for m in f.enum}  # type: ignore[attr-defined]
            else:
                ok = isinstance(v, f.kind)
            if not ok:
                problems.append(f"{f.key}: bad value {v!r}")
        extra = sorted(set(d) - set(self.keys))
        if extra:
            problems.append(f"unknown keys {extra}")
        return problems

    # -- schema
    def json_schema(self) -> dict[str, Any]:
        """The JSON Schema (draft 2020-12, no ``$ref``) every cycle message validates against."""
        props = {f.key: _property(f) for f in self.fields}
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": CYCLE_SCHEMA_NAME,
            "description": "One control cycle of agc_rt (SI units). NaN is null, +-inf is the "
                           "string \"Infinity\" / \"-Infinity\".",
            "type": "object",
            "properties": props,
            "required": list(self.keys),
            "additionalProperties": False,
        }


def _flatten_slow(rec: CycleRecord, fields: Sequence[Field], text_as_bytes: bool) -> Iterable[Any]:
    """Field by field; diag keys the controller did not report are NaN, so are non-numbers."""
    for f in fields:
        if f.path[0] == "diag":
            try:
                yield float(rec.diag.get(f.path[1], NAN))
            except (TypeError, ValueError, AttributeError):
                yield NAN
        else:
            obj: Any = rec
            for part in f.path:
                obj = getattr(obj, part)
            if f.kind is str:
                obj = str(obj)
                yield obj.encode() if text_as_bytes else obj
            else:
                yield obj


_FLOAT_PROPERTY = {"type": ["number", "null", "string"], "pattern": "^-?Infinity$"}


def _property(f: Field) -> dict[str, Any]:
    if f.kind is float:
        prop: dict[str, Any] = dict(_FLOAT_PROPERTY)
    elif f.kind is int:
        prop = {"type": "integer"}
        if f.enum is not None and not issubclass(f.enum, enum.IntFlag):
            prop["enum"] = [m.value for m in f.enum]  # type: ignore[attr-defined]
    elif f.kind is bool:
        prop = {"type": "boolean"}
    else:
        prop = {"type": "string"}
    desc = f.description
    if f.enum is not None:
        names = ", ".join(f"{m.value} {m.name}" for m in f.enum)  # type: ignore[attr-defined]
        desc = f"{desc} ({f.enum.__name__}: {names})".strip()
    if desc:
        prop["description"] = desc
    return prop


# ---- events and CAN frames -----------------------------------------------------------------------
def event_schema() -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": EVENT_SCHEMA_NAME,
        "description": "A low-rate event: lifecycle, trip, error, overrun, dropped log records.",
        "type": "object",
        "properties": {
            "t": {**_FLOAT_PROPERTY, "description": "[s] cycle time of the event"},
            "kind": {"type": "string"},
            "message": {"type": "string"},
            "fields": {"type": "object", "description": "event-specific values"},
        },
        "required": ["t", "kind", "message", "fields"],
        "additionalProperties": False,
    }


def frame_schema() -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FRAME_SCHEMA_NAME,
        "description": "One classic CAN frame seen (rx) or sent (tx) by the driver.",
        "type": "object",
        "properties": {
            "t": {**_FLOAT_PROPERTY, "description": "[s] on the cycle timebase"},
            "id": {"type": "integer", "minimum": 0, "maximum": 0x1FFFFFFF},
            "data": {"type": "string", "pattern": "^([0-9a-f]{2}){0,64}$",
                     "description": "payload bytes as lowercase hex"},
            "tx": {"type": "boolean", "description": "true if sent by agc_rt"},
            # added later: logs from before have none of these (see reader.decode_frame)
            "stamp": {"type": "number", "description": "[s] the frame's own time on the Unix "
                      "epoch: the interface's receive timestamp, or the send time"},
            "ext": {"type": "boolean", "description": "29-bit (extended) identifier"},
            "rtr": {"type": "boolean", "description": "remote transmission request"},
            "err": {"type": "boolean", "description": "an error frame of the CAN controller "
                    "(the id holds the error class, linux/can/error.h)"},
        },
        "required": ["t", "id", "data", "tx"],
        "additionalProperties": False,
    }


def event_dict(t: float, kind: str, message: str, fields: Mapping[str, Any]) -> dict[str, Any]:
    return {"t": json_safe(float(t)), "kind": str(kind), "message": str(message),
            "fields": json_safe(dict(fields))}


#: frame flags (agc_rt.interfaces.FRAME_EXTENDED, FRAME_REMOTE, FRAME_ERROR) as /can/frames keys
FRAME_FLAG_KEYS = (("ext", 1), ("rtr", 2), ("err", 4))


def frame_dict(t: float, can_id: int, data: bytes, is_tx: bool, stamp: float = NAN,
               flags: int = 0) -> dict[str, Any]:
    d = {"t": json_safe(float(t)), "id": int(can_id), "data": bytes(data).hex(),
         "tx": bool(is_tx), **{key: bool(flags & bit) for key, bit in FRAME_FLAG_KEYS}}
    if math.isfinite(stamp):
        d["stamp"] = float(stamp)
    return d


# ---- events for Foxglove's Log panel -------------------------------------------------------------
#: foxglove.Log levels (UNKNOWN 0, DEBUG 1, INFO 2, WARNING 3, ERROR 4, FATAL 5) by event kind
LOG_LEVELS = {"trip": 4, "error": 4, "overrun": 3, "log": 3, "refused": 3}
LOG_LEVEL_INFO = 2


def foxglove_log_schema() -> dict[str, Any]:
    """The JSON Schema of Foxglove's ``foxglove.Log`` message (all fields required)."""
    uint32 = {"type": "integer", "minimum": 0, "maximum": 0xFFFFFFFF}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FOXGLOVE_LOG_SCHEMA_NAME,
        "description": "A log message (an agc_rt event, for Foxglove's Log panel)",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "title": "time",
                          "properties": {"sec": uint32,
                                         "nsec": {"type": "integer", "minimum": 0,
                                                  "maximum": 999_999_999}},
                          "required": ["sec", "nsec"]},
            "level": {"type": "integer", "minimum": 0, "maximum": 5,
                      "description": "UNKNOWN 0, DEBUG 1, INFO 2, WARNING 3, ERROR 4, FATAL 5"},
            "message": {"type": "string"},
            "name": {"type": "string", "description": "the event kind (agc.Event.kind)"},
            "file": {"type": "string"},
            "line": uint32,
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"],
    }


def foxglove_log_dict(unix_ns: int, kind: str, message: str) -> dict[str, Any]:
    """An event as a ``foxglove.Log`` message stamped ``unix_ns`` (its log time)."""
    sec, nsec = divmod(max(int(unix_ns), 0), 1_000_000_000)
    return {"timestamp": {"sec": sec, "nsec": nsec},
            "level": LOG_LEVELS.get(str(kind), LOG_LEVEL_INFO), "message": str(message),
            "name": str(kind), "file": "", "line": 0}
