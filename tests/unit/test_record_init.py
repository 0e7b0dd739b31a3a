"""The records' fast ``__init__`` (agc_rt.types._slot_init) builds what the dataclass's own one
builds: every field, positional or by keyword, the defaults and a fresh default dict; the same
errors for missing or unknown arguments; still frozen, equal, hashable, and ``replace`` works."""

from __future__ import annotations

import dataclasses
import math
import pickle

import pytest

from agc_rt.types import (Command, CycleRecord, DriveState, Health, Measurement, Reference, Tick,
                          Verdict)


def _plain(cls: type) -> type:
    """The same fields as a dataclass with its own generated __init__ (the reference)."""
    return dataclasses.make_dataclass(
        f"Plain{cls.__name__}", [(f.name, f.type, f) for f in dataclasses.fields(cls)],
        frozen=True, slots=True)


ARGS = {
    Tick: (7, 0.007, 0.001, 2e-6, 1),
    Measurement: (0.5, 0.082, 1.1e7, 1.0e6, 3.5, DriveState.FAULT, 0.001, Health.STALE_POSITION,
                  0x2310, 0.0821, 4.44),
    Reference: (0.082, 1e-5, 2e-4, -3e-3),
    Command: (12.5, False),
}


@pytest.mark.parametrize("cls", list(ARGS), ids=lambda c: c.__name__)
def test_the_fast_init_builds_what_the_dataclass_init_builds(cls: type) -> None:
    plain = _plain(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    args = ARGS[cls]
    for n in range(len(args) + 1):  # every split of positional, keyword and default arguments
        for k in range(n + 1):
            kwargs = dict(zip(names[k:n], args[k:n]))
            if n < _required(cls):  # a required field missing: both refuse
                with pytest.raises(TypeError):
                    cls(*args[:k], **kwargs)
                with pytest.raises(TypeError):
                    plain(*args[:k], **kwargs)
                continue
            got, want = cls(*args[:k], **kwargs), plain(*args[:k], **kwargs)
            assert [getattr(got, f) for f in names] == [getattr(want, f) for f in names] or \
                [repr(getattr(got, f)) for f in names] == [repr(getattr(want, f)) for f in names]
    with pytest.raises(TypeError):
        cls(*args, nope=1)
    with pytest.raises(TypeError):
        cls(*args, *args)  # too many
    obj = cls(*args)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, names[0], 0)
    assert obj == cls(*args) and hash(obj) == hash(cls(*args))
    assert dataclasses.replace(obj, **{names[-1]: args[-1]}) == obj
    assert pickle.loads(pickle.dumps(obj)) == obj


def _required(cls: type) -> int:
    return sum(1 for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING)


def test_a_cycle_record_gets_a_fresh_diag_and_its_defaults() -> None:
    tick, meas = Tick(0, 0.0, 1e-3), Measurement(0.0, 0.08, 1e6, 1e6, 0.0)
    a = CycleRecord(tick, meas, Reference(0.08), Command(0.0), Command(0.0), 0, Verdict.OK, "")
    b = CycleRecord(tick, meas, Reference(0.08), Command(0.0), Command(0.0), 0, Verdict.OK, "")
    assert a.diag == {} and a.diag is not b.diag
    assert (a.t_read, a.t_update, a.t_write) == (0.0, 0.0, 0.0)
    assert math.isnan(meas.x_true) and math.isnan(meas.roll_speed)
    assert meas.drive is DriveState.OPERATION_ENABLED and meas.health is Health.OK
    c = CycleRecord(tick, meas, Reference(0.08), Command(0.0), Command(0.0), 0, Verdict.OK, "",
                    diag={"e": 1.0}, t_write=2e-6)
    assert c.diag == {"e": 1.0} and c.t_write == 2e-6 and c.t_read == 0.0
