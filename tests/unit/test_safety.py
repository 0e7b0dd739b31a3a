import math

import pytest

from agc_rt.config import SafetyConfig
from agc_rt.safety import Counters, assess
from agc_rt.types import Command, DriveState, Health, Measurement, Tick, Verdict

CFG = SafetyConfig(max_stale_cycles=3, max_consecutive_overruns=5)
TICK = Tick(10, 0.01, 1e-3)
GOOD = Measurement(0.01, 0.082, 10e6, 1e6, 4.0)


def judge(meas: Measurement = GOOD, cmd: Command = Command(1.0), tick: Tick = TICK,
          counters: Counters = Counters()) -> tuple[Verdict, str, Counters]:
    return assess(meas, cmd, tick, counters, CFG)


def with_(**kw: object) -> Measurement:
    fields = {f: getattr(GOOD, f) for f in GOOD.__slots__}  # type: ignore[attr-defined]
    fields.update(kw)
    return Measurement(**fields)  # type: ignore[arg-type]


def test_good_cycle_is_ok() -> None:
    assert judge()[:2] == (Verdict.OK, "")


@pytest.mark.parametrize(
    ("meas", "reason"),
    [
        (with_(x=math.nan), "non-finite measurement x=nan"),
        (with_(p_b=math.inf), "non-finite measurement p_b=inf"),
        (with_(x=0.2), "position 0.200000 m outside"),
        (with_(p_a=35e6), "pressure p_a=3.5e+07 Pa outside"),
        (with_(p_b=-2e5), "pressure p_b=-2e+05 Pa outside"),
        (with_(drive=DriveState.FAULT, emcy_code=0x2310), "drive in FAULT (error 0x2310)"),
        (with_(health=Health.EMCY, emcy_code=0x8130), "emergency message (EMCY 0x8130)"),
        (with_(health=Health.HEARTBEAT_LOST), "heartbeat lost"),
        (with_(health=Health.BUS_OFF), "bus-off"),
        (with_(health=Health.SENSOR_FAULT), "sensor reports its value invalid"),
    ],
)
def test_each_rule_trips_with_its_reason(meas: Measurement, reason: str) -> None:
    verdict, text, _ = judge(meas)
    assert verdict is Verdict.TRIP
    assert text.startswith(reason)


def test_non_finite_command_trips() -> None:
    verdict, text, _ = judge(cmd=Command(math.nan))
    assert verdict is Verdict.TRIP and "non-finite controller output" in text


def test_stale_holds_then_trips_after_the_limit() -> None:
    counters = Counters()
    stale = with_(age=1e-3, health=Health.STALE_POSITION)
    verdicts = []
    for _ in range(4):
        verdict, _, counters = judge(stale, counters=counters)
        verdicts.append(verdict)
    assert verdicts == [Verdict.HOLD, Verdict.HOLD, Verdict.HOLD, Verdict.TRIP]
    # a fresh sample resets the count
    verdict, _, counters = judge(GOOD, counters=Counters(stale=2))
    assert verdict is Verdict.OK and counters.stale == 0


def test_consecutive_overruns_trip_only_past_the_limit() -> None:
    counters = Counters()
    late = Tick(10, 0.01, 2e-3, 0.0, 1)
    for i in range(6):
        verdict, _, counters = judge(tick=late, counters=counters)
        assert verdict is (Verdict.TRIP if i == 5 else Verdict.OK)
