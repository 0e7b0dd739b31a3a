"""Bad input on the bus never raises out of the driver (hypothesis, > 10,000 random frames), and
a TPDO of the wrong length is counted and treated as missing."""

from __future__ import annotations

import math
from typing import Callable

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agc_rt.types import Command, Health, Measurement, Tick
from drivers.cia402 import Cia402Hardware

DT = 1e-3
INTERESTING = [0x000, 0x080, 0x085, 0x086, 0x087, 0x185, 0x186, 0x187, 0x205, 0x585, 0x605,
               0x705, 0x706, 0x707, 0x701]

frames = st.builds(
    lambda cob, ext, data, rtr, err: can.Message(
        arbitration_id=cob if not ext else cob | 0x1000_0000, data=b"" if rtr else data,
        is_extended_id=ext, is_remote_frame=rtr and not err, is_error_frame=err,
        dlc=len(data) if not rtr else min(len(data), 8)),
    st.one_of(st.sampled_from(INTERESTING), st.integers(0, 0x7FF)),
    st.sampled_from([False] * 7 + [True]),  # extended id
    st.binary(min_size=0, max_size=8),
    st.sampled_from([False] * 7 + [True]),  # remote frame
    st.sampled_from([False] * 15 + [True]),  # error frame (class bits in the id, e.g. bus-off)
)
FRAMES_PER_EXAMPLE = 50
EXAMPLES = 210  # x 50 = 10,500 frames


@pytest.fixture
def running(hw_factory: Callable[..., Cia402Hardware]) -> Cia402Hardware:
    hw = hw_factory()
    hw.configure()
    hw.activate()
    return hw


def test_random_frames_never_raise(running: Cia402Hardware) -> None:
    hw = running
    mill = hw.simulator
    spy = can.Bus(interface="virtual", channel=mill.bus.channel_id, ignore_config=True)
    seen = {"frames": 0, "k": 0}

    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(st.lists(frames, min_size=FRAMES_PER_EXAMPLE, max_size=FRAMES_PER_EXAMPLE),
           st.floats(allow_nan=True, allow_infinity=True))
    def cycle(batch: list[can.Message], omega: float) -> None:
        for msg in batch:
            spy.send(msg)
        seen["frames"] += len(batch)
        k = seen["k"]
        seen["k"] += 1
        tick = Tick(k, k * DT, DT)
        m = hw.read(tick)
        assert isinstance(m, Measurement) and isinstance(m.health, Health)
        assert m.t == tick.t and m.age >= 0.0
        hw.write(Command(omega), tick)

    try:
        cycle()
    finally:
        spy.shutdown()
    assert seen["frames"] >= 10_000
    assert hw.stats.foreign + hw.stats.bad + hw.stats.rx > 10_000


def test_wrong_length_tpdo_is_counted_and_treated_as_missing(running: Cia402Hardware) -> None:
    hw = running
    mill = hw.simulator
    m0 = hw.read(Tick(0, 0.0, DT))
    hw.write(Command(0.0), Tick(0, 0.0, DT))
    assert m0.health is Health.OK
    mill.corrupt("encoder", "truncate", at=0.0005, until=0.0015)  # only SYNC 1's TPDO
    m1 = hw.read(Tick(1, DT, DT))
    assert m1.health & Health.BAD_FRAME and m1.health & Health.STALE_POSITION
    assert not m1.health & Health.STALE_PRESSURE
    assert m1.x == m0.x and m1.age == pytest.approx(DT)  # the last good sample, aged
    assert hw.per_pdo()["encoder:0x186"] == {"missing": 1, "bad": 1, "late": 0, "duplicate": 0}
    hw.write(Command(0.0), Tick(1, DT, DT))
    m2 = hw.read(Tick(2, 2 * DT, DT))
    assert m2.health is Health.OK and m2.age == 0.0 and math.isfinite(m2.x)
