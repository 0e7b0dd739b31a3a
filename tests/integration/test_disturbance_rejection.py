"""The disturbance scenarios in the closed loop (lockstep, in-process mill): bounds for every
controller with and without the rejection features, the observer's force estimate against the
plant's true load, the harmonic compensation's convergence and its behaviour with a wrong or a
missing roll speed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import signal

from agc_rt import bringup
from agc_rt.control.rejection import Rejecting, RejectionConfig
from agc_rt.interfaces import Step
from agc_rt.model import CylinderParams
from agc_rt.types import Command, Measurement, Reference
from agc_rt.config import CONFIG_DIR, load
from agc_rt.datalog.memory_sink import MemorySink

OBSERVER = "controller.rejection.observer=true"
HARMONIC = "controller.rejection.harmonic=true"


def run(scenario: str, kind: str, *sets: str, duration: float | None = None) -> Any:
    """A lockstep run with the kind's tuned overlay, as tools/disturbance_table.py runs it."""
    extra = [f"loop.duration={duration}"] if duration else []
    tuned = CONFIG_DIR / "controller" / f"{kind}.yaml"
    cfg = load([tuned] if tuned.exists() else [],
               ["hardware.kind=sim", f"controller.kind={kind}", *extra, *sets], scenario)
    memory = MemorySink()
    out = bringup.run_lockstep(cfg, sinks=[memory])
    return cfg, out, memory


# (scenario, kind, sets) -> (figure, bound [um]): about twice the value measured with
# `pytest --bounds-report` style runs of this test (seed 1, shortened runs: strip entry 3.5 s with
# the exit at 3 s, the others 3 s; docs/controllers.md sec. 6 has the full-length figures)
SHORT = {"strip-entry": 3.5, "eccentricity": 3.0, "force-variation": 3.0}
BOUNDS: dict[tuple[str, str, tuple[str, ...]], tuple[str, float]] = {
    # measured 162.6 um / 139 ms, 162.0 um / 140 ms, 160.8 um / 179 ms; the pump's limit is
    # 121 um and 71 ms for any controller (tools/disturbance_table.py limits)
    ("strip-entry", "pid", (OBSERVER,)): ("entry", 330.0),
    ("strip-entry", "fuzzy_imc", (OBSERVER,)): ("entry", 330.0),
    # 164.0 um / 141 ms: without the observer the exit's limit cycle was the acceleration's
    ("strip-entry", "fuzzy_imc", ()): ("entry", 330.0),
    ("strip-entry", "arc_lugre", (OBSERVER,)): ("entry", 330.0),
    ("eccentricity", "pid", ()): ("max", 0.13),  # measured 0.0648 um
    ("eccentricity", "fuzzy_imc", ()): ("max", 0.15),  # 0.0749
    ("eccentricity", "arc_lugre", ()): ("max", 0.17),  # 0.0869
    ("eccentricity", "arc_lugre", (OBSERVER, HARMONIC)): ("max", 0.19),  # 0.0937
    ("force-variation", "pid", (OBSERVER,)): ("max", 0.29),  # 0.147
    ("force-variation", "fuzzy_imc", (OBSERVER,)): ("max", 0.25),  # 0.123
    ("force-variation", "arc_lugre", (OBSERVER,)): ("max", 0.27),  # 0.134
}
#: [s] recovery to +-1 um after the entry and after the exit, about twice the measured (entry
#: 139, 140, 179 ms; exit 94, 117, 121 ms). Without its authority bound the fuzzy IMC recovered
#: from neither: the edges drove it into a +-45 um limit cycle at the pump's command and
#: acceleration limits that it did not leave (docs/controllers.md sec. 6.3)
RECOVERY = {"pid": (0.28, 0.19), "fuzzy_imc": (0.28, 0.24), "arc_lugre": (0.36, 0.24)}


@pytest.mark.slow
@pytest.mark.parametrize("scenario, kind, sets", list(BOUNDS),
                         ids=[f"{s}-{k}-{'+'.join(x.split('.')[-1] for x in z) or 'plain'}"
                              for s, k, z in BOUNDS])
def test_closed_loop_bounds(scenario: str, kind: str, sets: tuple[str, ...]) -> None:
    _, out, _ = run(scenario, kind, *sets, duration=SHORT[scenario])
    s = out.summary
    assert not s["trips"]
    what, bound = BOUNDS[(scenario, kind, sets)]
    if what == "entry":
        entry, exit_ = s["edges"][:2]
        print(f"BOUND {scenario} {kind} {sets} entry {entry['peak_deviation_um']:.4g} "
              f"recovery {entry['recovery_s']} exit {exit_['peak_deviation_um']:.4g} "
              f"recovery {exit_['recovery_s']}")
        assert entry["peak_deviation_um"] <= bound
        for edge, limit in zip((entry, exit_), RECOVERY[kind]):
            assert edge["recovery_s"] is not None and edge["recovery_s"] <= limit, edge
    else:
        print(f"BOUND {scenario} {kind} {sets} max {s['max_abs_error_um']:.4g}")
        assert s["max_abs_error_um"] <= bound


def test_the_observer_estimates_the_plant_load_within_its_filter() -> None:
    """F_d_hat against the plant's true disturbance force run through the observer's own
    double-pole filter by scipy (an independent discretisation): within 6 kN everywhere, strip
    entry and exit included (friction, up to Fs = 4.5 kN, is left in the estimate by design; the
    10 kPa pressure noise is 0.9 kN per sample before the filter; measured 4.7 kN); and within
    6 kN of the unfiltered truth outside the edges."""
    cfg, out, memory = run("strip-entry", "pid", OBSERVER, duration=3.5)
    t = np.array([r.tick.t for r in memory.records])
    est = np.array([r.diag["F_d_hat"] for r in memory.records])
    truth = np.array([cfg.plant.disturbance(x) for x in t])
    w = 300.0
    sys_d = signal.cont2discrete(([w * w], [1.0, 2.0 * w, w * w]), cfg.loop.dt, method="zoh")
    filtered = signal.lfilter(sys_d[0].ravel(), sys_d[1], truth)
    # lfilter's ZOH answers sample k's input at k + 1; the observer takes sample k as the input
    # held over the step that ends at k, so it is one sample ahead of that
    err = np.abs(est[:-1] - filtered[1:])[t[:-1] > 0.05]
    assert err.max() < 6.0e3, err.max()
    calm = (np.abs(t - 1.02) > 0.08) & (np.abs(t - 3.02) > 0.08) & (t > 0.05)
    assert np.abs(est - truth)[calm].max() < 6.0e3


class _Silent:
    """An inner controller that commands nothing: the estimator alone is under test."""

    diag_fields: tuple[str, ...] = ()

    def reset(self, meas: Measurement, ref: Reference) -> None:
        return None

    def update(self, state: None, meas: Measurement, ref: Reference, dt: float) -> Step[None]:
        return Step(None, Command(0.0), {})


def _estimator_run(gain: float, turns: float, gamma: float = 2.0) -> tuple[Any, list[complex]]:
    """Feed the wrapper pressures holding three roll-locked force components at a constant
    roll speed of 10 rad/s (measured as ``gain`` times that) for ``turns`` work-roll turns."""
    model = CylinderParams(Ks=1.5e9, F_L0=600e3, x_ref=0.08206)
    cfg = RejectionConfig(harmonic=True, harmonics=(1.0, 2.0, 3.0), harm_rate=gamma)
    rej = Rejecting(_Silent(), cfg, model, 1e-3)
    w, comps = 10.0, ((1.0, 3000.0, 0.5), (2.0, 1500.0, 2.0), (3.0, 500.0, 4.0))
    truth = [a * complex(math.cos(ph - math.pi / 2), math.sin(ph - math.pi / 2))
             for _, a, ph in comps]  # a sin(r phi + ph) = Re(c e^{j r phi})
    x, p_b = 0.08206, 1.4e6

    def meas(k: int) -> Measurement:
        phi = w * k * 1e-3
        f = sum(a * math.sin(r * phi + ph) for r, a, ph in comps)
        return Measurement(k * 1e-3, x, (600e3 + f + model.A2 * p_b) / model.A1, p_b, 0.0,
                           roll_speed=gain * w)

    state = rej.reset(meas(0), Reference(x))
    for k in range(1, int(turns * 2 * math.pi / w / 1e-3) + 1):
        step = rej.update(state, meas(k), Reference(x), 1e-3)
        state = step.state
    q = [(300.0 / (complex(0.0, r * w) + 300.0)) ** 2 for r, _, _ in comps]
    return state, [c / qk - t for c, qk, t in zip(state.c, q, truth)]


def test_harmonic_estimate_converges_within_a_stated_number_of_roll_turns() -> None:
    """Each phasor converges as exp(-gamma t): with gamma = 2 1/s to 5 % in 3/gamma = 1.5 s,
    2.4 turns of a work roll at 10 rad/s; the fitted force (divided by the observer's filter)
    is within 2 % of the largest component (60 N) after 3 turns, for every component."""
    _, errors = _estimator_run(1.0, turns=3.0)
    for err in errors:
        assert abs(err) < 0.02 * 3000.0, errors
    _, early = _estimator_run(1.0, turns=0.5)  # and not before: the rate is what is stated
    assert abs(early[0]) > 0.2 * 3000.0


@pytest.mark.parametrize("k", [1, 2, 3])
def test_harmonic_estimate_decays_at_the_derived_rate(k: int) -> None:
    """docs/controllers.md sec. 6.2: each phasor's error decays as exp(-gamma t), i.e. by e per
    w/(2 pi gamma) work-roll revolutions (gamma = 0.5 1/s at 10 rad/s: 3.2 revolutions), while
    gamma is small against the orders' separation (here 0.05 of it). Measured against the
    truth lagged by the half-sample floor the derivation states: 1.05-1.5 times exp(-k)."""
    gamma, w = 0.5, 10.0
    revolutions = k * w / (2.0 * math.pi * gamma)
    state, errors = _estimator_run(1.0, turns=revolutions, gamma=gamma)
    for (r, amplitude), err, c in zip(((1.0, 3000.0), (2.0, 1500.0), (3.0, 500.0)), errors,
                                      state.c):
        truth = c / (300.0 / (complex(0.0, r * w) + 300.0)) ** 2 - err
        floor = truth * (1.0 - complex(math.cos(r * w * 5e-4), -math.sin(r * w * 5e-4)))
        ratio = abs(err + floor) / amplitude / math.exp(-k)
        assert 0.8 <= ratio <= 1.6, (r, ratio)


def test_harmonic_estimate_stays_bounded_with_a_wrong_roll_speed() -> None:
    """10 % off: the components slip against the phasors, the fit cannot lock, and the
    projection keeps every phasor inside its disk (harm_max), so the output stays bounded."""
    state, _ = _estimator_run(1.1, turns=20.0, gamma=20.0)
    assert all(abs(c) <= 2.0e4 * (1 + 1e-12) for c in state.c)
    state, errors = _estimator_run(1.1, turns=20.0)
    assert all(abs(c) <= 2.0e4 * (1 + 1e-12) for c in state.c)
    assert max(abs(e) for e in errors) > 0.2 * 3000.0  # it did not (and could not) converge


def test_a_wrong_roll_speed_stays_bounded_and_a_missing_one_switches_off_with_an_event() -> None:
    base = ("loop.duration=3.0",)
    _, ref, _ = run("eccentricity", "pid", OBSERVER, *base)
    _, wrong, _ = run("eccentricity", "pid", OBSERVER, HARMONIC, "hardware.roll_speed_gain=1.1",
                      *base)
    assert not wrong.summary["trips"]
    # measured 1.3x the run without the harmonic part (docs/controllers.md sec. 6)
    assert wrong.summary["max_abs_error_um"] <= 3.0 * ref.summary["max_abs_error_um"]
    fault = ("hardware.sensor_faults=[{signal: roll_speed, value: nan, start: 1.5, end: 2.5}]",)
    _, missing, memory = run("eccentricity", "pid", OBSERVER, HARMONIC, *base, *fault)
    assert not missing.summary["trips"]
    notes = [(e.t, e.message) for e in memory.events if e.kind == "rejection"]
    assert [(m.endswith(" on"), round(t, 2)) for t, m in notes] == [
        (True, 0.0), (False, 1.5), (True, 2.5)], notes
    during = [r.diag for r in memory.records if 1.6 <= r.tick.t <= 2.4]
    assert all(d["harm_active"] == 0.0 and d["u_harm"] == 0.0 for d in during)
    assert missing.summary["max_abs_error_um"] <= 3.0 * ref.summary["max_abs_error_um"]


@pytest.mark.parametrize("estimator", ["rls", "composite"])
def test_arc_harmonic_regressor_with_an_on_line_estimator_reports_its_events(
        estimator: str) -> None:
    """The estimator wraps the ARC's state; the harmonic terms' events read the ARC's own part
    of it (before: an AttributeError in the first cycle, a trip at t = 0)."""
    fault = "hardware.sensor_faults=[{signal: roll_speed, value: nan, start: 1.0, end: 1.5}]"
    _, out, memory = run("eccentricity", "arc_lugre", "loop.duration=2.0", fault,
                         "controller.harmonics=[0.5625, 1.125, 1.0, 2.0, 3.0]",
                         f"controller.estimator={estimator}")
    assert not out.summary["trips"], out.summary["trips"]
    notes = [(round(e.t, 2), e.message.endswith(" on")) for e in memory.events
             if "harmonic regressor" in e.message]
    assert notes == [(0.0, True), (1.0, False), (1.5, True)], notes
    assert out.summary["max_abs_error_um"] <= 0.17  # the eccentricity bound of arc_lugre


def test_an_order_past_half_the_nyquist_frequency_keeps_the_harmonic_part_off() -> None:
    """An order the loop cannot follow at the roll's speed (1000 turns per work-roll turn at
    ~5 rad/s: 800 Hz, past the 500 Hz Nyquist frequency, so it aliases) leaves the harmonic
    part off instead of fitting an aliased force into the loop. Before: 77 um max error (PID)
    against 0.06 um; measured now 0.061 um. An order no roll speed could use is refused."""
    from agc_rt.errors import ConfigError

    base = ("loop.duration=3.0", "controller.rejection.harmonics=[1.0, 2.0, 1000.0]")
    _, out, memory = run("eccentricity", "pid", OBSERVER, HARMONIC, *base)
    assert not out.summary["trips"]
    assert out.summary["max_abs_error_um"] <= 0.13  # the eccentricity bound without the add-on
    assert all(r.diag["harm_active"] == 0.0 and r.diag["u_harm"] == 0.0 for r in memory.records)
    _, arc, memory = run("eccentricity", "arc_lugre", "loop.duration=3.0",
                         "controller.harmonics=[1.0, 2.0, 1000.0]")
    assert not arc.summary["trips"] and arc.summary["max_abs_error_um"] <= 0.17
    assert not any(e.message.endswith("harmonic regressor on") for e in memory.events)
    for key in ("controller.rejection.harmonics", "controller.harmonics"):
        with pytest.raises(ConfigError, match=f"{key}: order 1e\\+09 passes 0.5 x the Nyquist"):
            run("eccentricity", "pid" if "rejection" in key else "arc_lugre", HARMONIC,
                f"{key}=[1e9]", "loop.duration=0.01")


def test_a_run_with_the_rejection_logs_the_roll_speed_and_replays_bit_for_bit(
        tmp_path: Any) -> None:
    from agc_rt.replay import iter_records, replay

    path = tmp_path / "rej.mcap"
    cfg = load([], ["hardware.kind=sim", "controller.kind=arc_lugre", "loop.duration=0.4",
                    "loop.clock=lockstep", "log.writer=thread", OBSERVER, HARMONIC],
               "eccentricity")
    bringup.run(cfg, log_path=path)
    r = replay([path])
    assert r.comparison.bit_exact and r.comparison.diag_equal == r.comparison.cycles == 400
    recs = list(iter_records([path]))
    assert recs[10].meas.roll_speed == pytest.approx(4.44)
    assert "F_d_hat" in recs[10].diag and recs[10].diag["harm_active"] == 1.0


def test_arc_harmonic_regressor_stays_bounded_and_switches_off_without_a_roll_speed() -> None:
    """The ARC form (sine/cosine terms in the regressor, controller.harmonics): with the roll
    speed 10 % off it stays bounded (measured 0.124 um max with the true speed, 0.126 without the
    terms); a missing speed switches the terms off and on again with an event each."""
    orders = "controller.harmonics=[0.5625, 1.125, 1.0, 2.0, 3.0]"
    base = ("loop.duration=3.0",)
    _, plain, _ = run("eccentricity", "arc_lugre", *base)
    _, wrong, _ = run("eccentricity", "arc_lugre", orders, "hardware.roll_speed_gain=1.1", *base)
    assert not wrong.summary["trips"]
    assert wrong.summary["max_abs_error_um"] <= 2.0 * plain.summary["max_abs_error_um"]
    fault = ("hardware.sensor_faults=[{signal: roll_speed, value: nan, start: 1.5, end: 2.5}]",)
    _, missing, memory = run("eccentricity", "arc_lugre", orders, *base, *fault)
    assert not missing.summary["trips"]
    notes = [(round(e.t, 2), e.message.endswith(" on")) for e in memory.events
             if "harmonic regressor" in e.message]
    assert notes == [(0.0, True), (1.5, False), (2.5, True)], notes
    assert missing.summary["max_abs_error_um"] <= 2.0 * plain.summary["max_abs_error_um"]


@pytest.mark.slow
def test_over_canopen_the_roll_speed_arrives_and_the_harmonic_compensation_meets_its_bound() -> None:
    """The eccentricity scenario over CANopen (hardware.kind cia402: the CiA 402 driver and a
    SimulatedMill on the in-process bus; the roll speed in the drive's TPDO2 as 0x60E5:1 in
    0.001 rpm, decoded to rad/s at the driver's boundary): every cycle's speed is the plant's to
    within half a count (plus the ramp over one period), the harmonic part is on in every cycle,
    and the closed loop meets the bound of the in-process run (BOUNDS)."""
    cfg, out, memory = run("eccentricity", "arc_lugre", OBSERVER, HARMONIC, "hardware.kind=cia402",
                           duration=SHORT["eccentricity"])
    assert cfg.kind("hardware") == "cia402"
    count = 2.0 * math.pi / 60.0 / 1000.0  # [rad/s] one 0.001 rpm
    ramp = (6.67 - 4.44) / 2.0 * cfg.loop.dt  # [rad/s] the speed's change over one period
    speed = cfg.plant.disturbance.roll_speed
    worst = max(abs(r.meas.roll_speed - speed(r.tick.t)) for r in memory.records)
    assert worst <= 0.5 * count + ramp + 1e-12, worst
    assert all(r.diag["harm_active"] == 1.0 for r in memory.records)
    s = out.summary
    assert not s["trips"]
    print(f"BOUND eccentricity over CAN max {s['max_abs_error_um']:.4g}")
    assert s["max_abs_error_um"] <= BOUNDS[("eccentricity", "arc_lugre", (OBSERVER, HARMONIC))][1]


@pytest.mark.slow
def test_over_canopen_a_stopping_roll_switches_the_harmonic_part_off_with_an_event() -> None:
    """The roll stops (speed ramps 4.44 -> 0 rad/s over 0.5-0.6 s): the speed the drive's
    TPDO2 carries falls below roll_speed_min = 0.1 rad/s, and the add-on switches its harmonic
    part off with an event at the cycle the decoded speed crosses it; no trip."""
    cfg, out, memory = run("eccentricity", "pid", HARMONIC, "hardware.kind=cia402",
                           "plant.disturbance.eccentricity.speed_end=0.0",
                           "plant.disturbance.eccentricity.ramp=[0.5, 0.6]", duration=0.7)
    assert not out.summary["trips"]
    notes = [(round(e.t, 3), e.message.endswith(" on")) for e in memory.events
             if e.kind == "rejection"]
    below = next(r.tick.t for r in memory.records if r.meas.roll_speed < 0.1)
    assert 0.597 <= below <= 0.6  # 0.1 rad/s is reached 2.3 ms before the ramp's end
    assert notes == [(0.0, True), (round(below, 3), False)], notes
    assert all(r.diag["u_harm"] == 0.0 for r in memory.records if r.tick.t >= below)


def _over_can(cfg: Any, on_first_cycle: Any = None) -> tuple[Any, Any, MemorySink]:
    """``cfg`` over CANopen in lockstep (the CiA 402 driver, a SimulatedMill on the in-process
    bus) through the real loop; ``on_first_cycle(mill)`` reaches into the mill once."""
    from agc_rt.cycle.loop import ControlLoop
    from agc_rt.cycle.timing import SteppedPacer
    from drivers.cia402 import build_hardware

    hw = build_hardware(cfg)
    memory = MemorySink()

    def on_tick(rec: Any) -> None:
        if rec.tick.seq == 0 and on_first_cycle is not None:
            on_first_cycle(hw.simulator)

    loop = ControlLoop(hw, bringup.make_controller(cfg), bringup.make_reference(cfg), memory,
                       SteppedPacer(cfg.loop.dt), cfg.limits, cfg.safety, on_tick=on_tick,
                       controller_kind=cfg.kind("controller"))
    return loop, loop.run(cfg.loop.duration), memory


ROLL_FACTOR = 2.0 * math.pi / 60.0 / 1000.0  #: [rad/s] per 0.001 rpm, the scenario's scaling


@pytest.mark.slow
def test_over_canopen_a_roll_speed_scaled_10_percent_wrong_stays_bounded() -> None:
    """A commissioning error on the wire: the roll speed's scaling in the layout 10 % high, so
    every decoded speed is 1.1 times the plant's. The add-on's phasors slip and cannot lock; the
    projection keeps each inside its disk (harm_max), nothing trips, and the error stays within
    the bound of the in-process test of a wrong speed (3x the run without the harmonic part)."""
    from agc_rt.cycle.metrics import summarize

    _, ref, _ = run("eccentricity", "pid", OBSERVER, duration=2.0)
    cfg = load([CONFIG_DIR / "controller" / "pid.yaml"],
               ["controller.kind=pid", "loop.duration=2.0", "hardware.kind=cia402", OBSERVER,
                HARMONIC, f"hardware.cia402.signals.roll_speed.factor={1.1 * ROLL_FACTOR!r}"],
               "eccentricity")
    loop, result, memory = _over_can(cfg)
    assert result.trip is None and result.cycles == 2000
    speed = cfg.plant.disturbance.roll_speed
    ratios = [r.meas.roll_speed / speed(r.tick.t) for r in memory.records[1:]]
    assert all(abs(q - 1.1) <= 1e-4 for q in ratios), (min(ratios), max(ratios))
    assert all(r.diag["harm_active"] == 1.0 for r in memory.records)
    c = loop.ctrl_state.c  # the fitted phasors at the end
    assert len(c) == 5 and all(abs(ck) <= RejectionConfig().harm_max * (1 + 1e-12) for ck in c)
    wrong = summarize(memory.records, cfg.metrics)["max_abs_error_um"]
    print(f"BOUND eccentricity over CAN, roll speed 10 % high: max {wrong:.4g} um; in-process "
          f"without the harmonic part {ref.summary['max_abs_error_um']:.4g} um")
    assert wrong <= 3.0 * ref.summary["max_abs_error_um"]


@pytest.mark.slow
def test_over_canopen_a_missing_roll_speed_tpdo_switches_the_harmonic_part_off_and_on() -> None:
    """The drive's TPDO2 (0x60E5:1, the roll speed alone) vanishes from the wire for 0.6-1.0 s:
    the driver decodes no speed (NaN: the slot is not fresh), the add-on switches its harmonic
    part off with an event at the first cycle without it and on again at the first cycle with
    it; the rest of the drive's data keeps coming, so nothing is stale and nothing trips."""
    cfg = load([], ["controller.kind=pid", "loop.duration=1.3", "hardware.kind=cia402",
                    OBSERVER, HARMONIC], "eccentricity")
    dropped: list[float] = []

    def drop_tpdo2(mill: Any) -> None:
        send = mill.transmit

        def transmit(node: Any, kind: str, can_id: int, data: bytes) -> None:
            if (kind == "tpdo" and node is not None and node.name == "drive"
                    and can_id == 0x280 + node.node_id and 0.6 <= mill.now() < 1.0):
                dropped.append(mill.now())
                return  # the frame never reaches the bus
            send(node, kind, can_id, data)

        mill.transmit = transmit

    _, result, memory = _over_can(cfg, drop_tpdo2)
    assert result.trip is None and result.cycles == 1300
    assert 390 <= len(dropped) <= 410  # one TPDO2 a SYNC for 0.4 s
    gap = [r for r in memory.records if math.isnan(r.meas.roll_speed)]
    t_off, t_on = gap[0].tick.t, gap[-1].tick.t + cfg.loop.dt
    assert 0.599 <= t_off <= 0.602 and 0.999 <= t_on <= 1.002, (t_off, t_on)
    assert len(gap) == round((t_on - t_off) / cfg.loop.dt)  # one gap, no stray NaN elsewhere
    assert all(r.meas.health == 0 for r in memory.records[1:]), "the drive's other data is fresh"
    notes = [(round(e.t, 3), e.message.endswith(" on")) for e in memory.events
             if e.kind == "rejection"]
    assert notes == [(0.0, True), (round(t_off, 3), False), (round(t_on, 3), True)], notes
    assert all(r.diag["u_harm"] == 0.0 and r.diag["harm_active"] == 0.0 for r in gap)
