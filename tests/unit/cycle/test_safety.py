"""Every supervisor rule fires with its reason and its reaction; the table covers every rule."""

import math

import pytest

from agc_rt.config import LimitsConfig, SafetyConfig
from agc_rt.cycle.safety import REACTIONS, Counters, Finding, Reaction, Rule, Supervisor
from agc_rt.types import Command, DriveState, Health, Measurement, Tick, Verdict

CFG = SafetyConfig(max_stale_cycles=3, max_consecutive_overruns=5, omega_max=330.0,
                   max_saturated_cycles=4, max_stall=0.2)
LIM = LimitsConfig(omega_max=300.0, slew_max=2.0e4)
SUP = Supervisor(CFG, LIM)
DT = 1e-3
TICK = Tick(10, 0.01, DT)
GOOD = Measurement(0.01, 0.082, 10e6, 1e6, 4.0)


def judge(meas: Measurement = GOOD, raw: Command = Command(1.0), applied: Command | None = None,
          last: float = 1.0, tick: Tick = TICK,
          counters: Counters = Counters()) -> tuple[Finding | None, Counters]:
    return SUP.assess(meas, raw, raw if applied is None else applied, last, tick, counters)


def with_(**kw: object) -> Measurement:
    fields = {f: getattr(GOOD, f) for f in GOOD.__slots__}  # type: ignore[attr-defined]
    fields.update(kw)
    return Measurement(**fields)  # type: ignore[arg-type]


def test_good_cycle_is_ok() -> None:
    finding, counters = judge()
    assert finding is None and counters == Counters()


def test_every_rule_has_a_reaction() -> None:
    assert set(REACTIONS) == set(Rule)
    assert Reaction.NONE not in REACTIONS.values()


@pytest.mark.parametrize(
    ("meas", "rule", "reaction", "reason"),
    [
        (with_(health=Health.BUS_OFF), Rule.BUS_OFF, Reaction.DISABLE, "bus-off"),
        (with_(health=Health.HEARTBEAT_LOST), Rule.HEARTBEAT_LOST, Reaction.DISABLE,
         "heartbeat lost"),
        (with_(health=Health.EMCY, emcy_code=0x8130), Rule.EMCY, Reaction.DISABLE,
         "emergency message (EMCY 0x8130)"),
        (with_(drive=DriveState.FAULT, emcy_code=0x2310), Rule.DRIVE_FAULT, Reaction.DISABLE,
         "drive in FAULT (error 0x2310)"),
        (with_(drive=DriveState.FAULT_REACTION_ACTIVE), Rule.DRIVE_FAULT, Reaction.DISABLE,
         "drive in FAULT_REACTION_ACTIVE"),
        (with_(drive=DriveState.QUICK_STOP_ACTIVE), Rule.DRIVE_NOT_ENABLED, Reaction.DISABLE,
         "drive left operation enabled (QUICK_STOP_ACTIVE)"),
        (with_(drive=DriveState.SWITCH_ON_DISABLED), Rule.DRIVE_NOT_ENABLED, Reaction.DISABLE,
         "drive left operation enabled (SWITCH_ON_DISABLED)"),
        (with_(x=math.nan), Rule.NON_FINITE_MEASUREMENT, Reaction.QUICK_STOP,
         "non-finite measurement x=nan"),
        (with_(p_b=math.inf), Rule.NON_FINITE_MEASUREMENT, Reaction.QUICK_STOP,
         "non-finite measurement p_b=inf"),
        (with_(omega=-math.inf), Rule.NON_FINITE_MEASUREMENT, Reaction.QUICK_STOP,
         "non-finite measurement omega=-inf"),
        (with_(health=Health.SENSOR_FAULT), Rule.SENSOR_FAULT, Reaction.QUICK_STOP,
         "sensor reports its value invalid"),
        (with_(p_b=-2e5), Rule.PRESSURE_IMPLAUSIBLE, Reaction.QUICK_STOP,
         "pressure p_b=-2e+05 Pa below -1e+05"),
        (with_(omega=331.0), Rule.OVERSPEED, Reaction.QUICK_STOP, "motor speed 331 rad/s beyond 330"),
        (with_(omega=-400.0), Rule.OVERSPEED, Reaction.QUICK_STOP, "motor speed -400 rad/s"),
        (with_(x=0.2), Rule.POSITION, Reaction.ZERO_SPEED, "position 0.200000 m outside [0.0, 0.1]"),
        (with_(x=-1e-6), Rule.POSITION, Reaction.ZERO_SPEED, "position -0.000001 m outside"),
        (with_(p_a=35e6), Rule.PRESSURE_HIGH, Reaction.ZERO_SPEED, "pressure p_a=3.5e+07 Pa above 3e+07"),
    ],
)
def test_each_measurement_rule_trips_with_its_reason_and_reaction(
        meas: Measurement, rule: Rule, reaction: Reaction, reason: str) -> None:
    finding, _ = judge(meas)
    assert finding is not None
    assert (finding.rule, finding.reaction, finding.verdict) == (rule, reaction, Verdict.TRIP)
    assert finding.reason.startswith(reason)


def test_limits_are_inclusive() -> None:
    edge = with_(x=CFG.x_max, p_a=CFG.p_max, p_b=CFG.p_min, omega=CFG.omega_max)
    assert judge(edge)[0] is None


def test_the_most_severe_finding_wins() -> None:
    # out of range, over pressure, a NaN speed and a drive fault all at once: the drive fault
    worst = with_(x=0.5, p_a=4e7, omega=math.nan, drive=DriveState.FAULT)
    finding, _ = judge(worst)
    assert finding is not None and finding.rule is Rule.DRIVE_FAULT
    finding, _ = judge(with_(x=0.5, omega=math.nan))
    assert finding is not None and finding.rule is Rule.NON_FINITE_MEASUREMENT
    # a position fault (zero speed) loses against a bad command (quick stop)
    finding, _ = judge(with_(x=0.5), applied=Command(301.0), last=300.0)
    assert finding is not None and finding.rule is Rule.COMMAND_LIMIT


def test_non_finite_command_ramps_to_zero_speed() -> None:
    finding, _ = judge(raw=Command(math.nan), applied=Command(0.0, enable=False))
    assert finding is not None
    assert (finding.rule, finding.reaction) == (Rule.NON_FINITE_COMMAND, Reaction.ZERO_SPEED)
    assert "non-finite controller output omega=nan" in finding.reason


def test_applied_command_beyond_the_limits_quick_stops() -> None:
    finding, _ = judge(raw=Command(400.0), applied=Command(300.5), last=300.0)
    assert finding is not None and finding.rule is Rule.COMMAND_LIMIT
    assert finding.reaction is Reaction.QUICK_STOP
    assert finding.reason == "applied speed 300.5 rad/s beyond 300"
    # one step of slew_max * dt is allowed, a bit more is not
    assert judge(applied=Command(21.0), last=1.0)[0] is None
    finding, _ = judge(applied=Command(21.1), last=1.0)
    assert finding is not None and finding.rule is Rule.COMMAND_RATE
    assert finding.reason.startswith("applied speed changes at 20100 rad/s^2 beyond 20000")
    # a disabled (safe) command is never judged against the slew
    assert judge(applied=Command(0.0, enable=False), last=250.0)[0] is None


def test_stale_holds_then_quick_stops_after_the_limit() -> None:
    counters = Counters()
    stale = with_(age=1e-3, health=Health.STALE_POSITION)
    findings = []
    for _ in range(4):
        finding, counters = judge(stale, counters=counters)
        assert finding is not None
        findings.append((finding.rule, finding.reaction, finding.verdict))
    assert findings == [(Rule.STALE, Reaction.HOLD, Verdict.HOLD)] * 3 + [
        (Rule.STALE_LIMIT, Reaction.QUICK_STOP, Verdict.TRIP)]
    assert "stale data for 4 cycles (limit 3)" in judge(stale, counters=Counters(stale=3))[0].reason  # type: ignore[union-attr]
    # a fresh sample resets the count
    finding, counters = judge(GOOD, counters=Counters(stale=2))
    assert finding is None and counters.stale == 0


def test_age_alone_counts_as_stale() -> None:
    finding, counters = judge(with_(age=2e-3))
    assert finding is not None and finding.rule is Rule.STALE and counters.stale == 1


def test_consecutive_overruns_trip_only_past_the_limit() -> None:
    counters = Counters()
    late = Tick(10, 0.01, 2e-3, 0.0, 1)
    for i in range(6):
        finding, counters = judge(tick=late, counters=counters)
        if i < 5:
            assert finding is None
        else:
            assert finding is not None and finding.rule is Rule.OVERRUNS
            assert finding.reaction is Reaction.QUICK_STOP
            assert finding.reason == "6 consecutive overruns (limit 5)"
    # one tick on time resets the streak
    assert judge(counters=counters)[1].overruns == 0


def test_a_host_stall_of_tens_of_ms_is_counted_not_tripped() -> None:
    stall = Tick(100, 0.1, 0.05, 3e-4, 49)  # 50 ms between two cycles
    finding, counters = judge(tick=stall)
    assert finding is None and counters.overruns == 1
    # the slew budget grows with the gap, so the command after a stall is within its rate
    assert judge(applied=Command(300.0), last=0.0, tick=stall)[0] is None


def test_a_stall_beyond_max_stall_quick_stops() -> None:
    finding, _ = judge(tick=Tick(300, 0.3, 0.25, 0.0, 249))
    assert finding is not None and finding.rule is Rule.STALL
    assert finding.reaction is Reaction.QUICK_STOP
    assert finding.reason == "loop stalled for 250.0 ms (limit 200 ms)"


def test_saturated_controller_trips_to_zero_speed_after_the_limit() -> None:
    counters = Counters()
    for i in range(5):
        finding, counters = judge(raw=Command(500.0), applied=Command(300.0), last=300.0,
                                  counters=counters)
        assert (finding is None) == (i < 4)
    assert finding is not None and finding.rule is Rule.SATURATED
    assert finding.reaction is Reaction.ZERO_SPEED
    assert finding.reason.startswith("controller saturated for 5 cycles (limit 4)")
    off = Supervisor(SafetyConfig(max_saturated_cycles=0), LIM)
    assert off.assess(GOOD, Command(500.0), Command(300.0), 300.0, TICK,
                      Counters(saturated=10**6))[0] is None


def test_bad_frames_are_counted() -> None:
    _, counters = judge(with_(health=Health.BAD_FRAME), counters=Counters(bad_frames=2))
    assert counters.bad_frames == 3


def test_idle_check_ignores_the_disabled_drive_but_not_its_fault() -> None:
    disabled = with_(drive=DriveState.SWITCH_ON_DISABLED)
    assert SUP.check_measurement(disabled, enabled=False) is None
    fault = SUP.check_measurement(with_(drive=DriveState.FAULT), enabled=False)
    assert fault is not None and fault.rule is Rule.DRIVE_FAULT


@pytest.mark.parametrize(
    ("stage", "rule", "reaction"),
    [
        ("read", Rule.EXCEPTION_READ, Reaction.QUICK_STOP),
        ("reference", Rule.EXCEPTION_REFERENCE, Reaction.ZERO_SPEED),
        ("controller", Rule.EXCEPTION_CONTROLLER, Reaction.ZERO_SPEED),
        ("supervisor", Rule.EXCEPTION_SUPERVISOR, Reaction.QUICK_STOP),
        ("write", Rule.EXCEPTION_WRITE, Reaction.DISABLE),
    ],
)
def test_exceptions_map_to_their_stage_rule(stage: str, rule: Rule, reaction: Reaction) -> None:
    finding = SUP.exception(stage, OSError("cable"))
    assert (finding.rule, finding.reaction) == (rule, reaction)
    assert finding.reason == f"exception in {stage}: OSError: cable"


# ---- following error (issue 10) ------------------------------------------------------------
FE = SafetyConfig(max_following_error=50e-6, following_time=0.05)
FE_SUP = Supervisor(FE, LIM)


def follow(errors_um: list[float]) -> tuple[int | None, Finding | None]:
    """Feed one error per 1 ms cycle; the cycle index of the first finding and the finding."""
    counters = Counters()
    for i, e in enumerate(errors_um):
        meas = with_(x=GOOD.x + e * 1e-6)
        finding, counters = FE_SUP.assess(meas, Command(1.0), Command(1.0), 1.0, Tick(i, i * DT, DT),
                                          counters, GOOD.x)
        if finding is not None:
            return i, finding
    return None, None


def test_following_error_beyond_the_bound_for_the_time_trips_to_zero_speed() -> None:
    at, finding = follow([10.0] * 100 + [60.0] * 200)
    # 50 ms beyond the bound are tolerated; the 51st cycle beyond trips
    assert at == 100 + 50 and finding is not None
    assert finding.rule is Rule.FOLLOWING_ERROR and finding.reaction is Reaction.ZERO_SPEED
    assert finding.reason.startswith("following error +60.0 um: beyond 50 um for 51 ms")


def test_following_error_within_the_bound_or_briefly_beyond_never_trips() -> None:
    assert follow([49.9, -49.9] * 500) == (None, None)
    assert follow(([80.0] * 40 + [0.0] * 40) * 20) == (None, None)  # bursts shorter than the time


def test_an_error_oscillating_through_zero_still_trips() -> None:
    # a limit cycle of +-142 um (the kp_flow=1e30): beyond 50 um 77 % of the time
    errors = [142.0 * math.sin(2 * math.pi * 13.0 * i * DT) for i in range(2000)]
    at, finding = follow(errors)
    assert finding is not None and finding.rule is Rule.FOLLOWING_ERROR
    assert at is not None and at < 200


def test_following_error_off_and_without_a_reference() -> None:
    off = Supervisor(SafetyConfig(max_following_error=0.0), LIM)
    far = with_(x=GOOD.x + 0.01)
    assert off.assess(far, Command(1.0), Command(1.0), 1.0, TICK, Counters(following=9.0),
                      GOOD.x)[0] is None
    assert FE_SUP.assess(far, Command(1.0), Command(1.0), 1.0, TICK, Counters(following=9.0))[0] \
        is None  # no reference given (not an active cycle): nothing to follow
