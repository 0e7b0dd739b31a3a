"""``agc-identify run``: the commissioning sequence, one ordinary logged run per experiment.

Each experiment is the user's configuration (``-c``/``--set``, as for ``agc-run``) with

* ``reference: {kind: identify, experiment: NAME, ...}`` (:mod:`agc_rt.identify.program`),
* ``controller: {kind: pid, wc: 150}`` with flow feed-forward (geometry only: A1/Dp),
* ``safety.x_min/x_max`` narrowed to the user's stroke window plus ``margin``, so the supervisor
  trips on any excursion; ``limits.omega_max`` no higher than the user's,
* ``loop.duration`` = the program's length, ``loop.on_trip: exit``, no control socket,

run through :func:`agc_rt.daemon.service.serve` (signals, supervisor, driver, MCAP log: the daemon's
path). A following-error watch on the loop's ticks stops the run the way an operator does (ramp
to zero speed, disable) when the piston does not follow: an end stop or a jam inside the window.
The sequence ends at the first trip, abort or startup failure; no overlay is written then.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import IO, Any, Callable, Mapping, Sequence

from agc_rt.config import AppConfig, ConfigError, deep_merge, resolve
from agc_rt.errors import HardwareError
from agc_rt.identify.program import EXPERIMENTS, IdentifyProgram
from agc_rt.types import CycleRecord

#: the default sequence, in order (each fit needs the ones before it: docs/commissioning.md)
SEQUENCE = ("motor", "sweep", "presliding", "mass")
#: [rad/s] the position loop's crossover per experiment (default 150)
CROSSOVER = {"mass": 30.0}


@dataclasses.dataclass(frozen=True)
class Window:
    """The user's limits for every experiment."""

    x_lo: float  #: [m] lowest position an experiment may reach
    x_hi: float  #: [m] highest position
    v_max: float  #: [m/s] fastest piston speed asked for
    margin: float = 0.5e-3  #: [m] supervisor trip limits this far outside the window
    e_max: float = 0.5e-3  #: [m] following error that aborts an experiment

    def __post_init__(self) -> None:
        for name in ("x_lo", "x_hi", "v_max", "margin", "e_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ConfigError(f"identify.{name}: must be a finite number, got {value!r}")
        if not self.x_lo < self.x_hi:
            raise ConfigError(f"identify.window: x_lo ({self.x_lo}) must be below x_hi ({self.x_hi})")
        if self.v_max <= 0 or self.e_max <= 0 or self.margin < 0:
            raise ConfigError("identify: v_max and e_max must be > 0, margin >= 0")


@dataclasses.dataclass
class ExperimentResult:
    name: str
    log: Path
    mill_s: float  #: [s] loop time the run took
    wall_s: float  #: [s]
    stroke: tuple[float, float]  #: [m] measured min and max position
    ok: bool
    reason: str = ""  #: why it failed ("" when ok)


class IdentifyAborted(Exception):
    """An experiment tripped or was aborted; the drive is in its safe state."""

    def __init__(self, result: ExperimentResult) -> None:
        self.result = result
        super().__init__(f"{result.name}: {result.reason}")


def experiment_tree(tree: Mapping[str, Any], name: str, window: Window,
                    program: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The configuration tree of experiment ``name`` (see the module docstring).

    :raises ConfigError: the program does not fit in the window from the start position.
    """
    if name not in EXPERIMENTS:
        raise ConfigError(f"identify.experiments: unknown experiment {name!r}; "
                          f"choose from {list(EXPERIMENTS)}")
    base = resolve(tree)
    x0 = base.run.x0
    lo, hi = base.safety.x_min + window.margin, base.safety.x_max - window.margin
    if window.x_lo < lo or window.x_hi > hi:  # else a traverse planned to its edge is refused
        raise ConfigError(f"identify.window: [{window.x_lo * 1e3:.3f}, {window.x_hi * 1e3:.3f}] "
                          f"mm reaches past the cylinder's travel limits (safety.x_min/x_max) "
                          f"less the {window.margin * 1e3:g} mm margin: [{lo * 1e3:.3f}, "
                          f"{hi * 1e3:.3f}] mm")
    if not window.x_lo <= x0 <= window.x_hi:
        raise ConfigError(f"run.x0: the start position {x0 * 1e3:.3f} mm is outside the stroke "
                          f"window [{window.x_lo * 1e3:.3f}, {window.x_hi * 1e3:.3f}] mm")
    m = base.nominal_model
    omega_max = base.limits.omega_max
    v_pump = 0.93 * m.Dp * omega_max / m.A1  # leave the loop room to correct
    v_max = min(window.v_max, v_pump)
    a_pump = m.Dp * base.limits.slew_max / m.A1
    options = {"x0": x0, "experiment": name, "v_max": v_max, "a_ramp": 0.5 * a_pump,
               **dict(program or {})}
    prog = _fit_in_window(options, window)
    ref = {"kind": "identify", **options, "direction": prog.direction}
    if name == "sweep":
        ref["traverse"] = prog.traverse
        ref["plateaus"] = list(prog.plateaus)
    over: dict[str, Any] = {
        "reference": ref,
        "loop": {"duration": round(prog.duration + 0.05, 3), "on_trip": "exit"},
        "safety": {"x_min": max(base.safety.x_min, window.x_lo - window.margin),
                   "x_max": min(base.safety.x_max, window.x_hi + window.margin),
                   "max_following_error": max(base.safety.max_following_error, window.e_max)},
        # the reference limits (agc_rt.cycle.reference_limits) are the user's: the window, the
        # speed they set, the acceleration the pump gives at the slew limit (the default half
        # of each is for disturbances in production; an experiment goes to the edge on purpose)
        "control": {"enabled": False, "move_margin": window.margin, "v_max": v_max * 1.0001,
                    "a_max": a_pump},
        "scenario": {"name": f"identify-{name}",
                     "description": f"agc-identify experiment {name!r}"},
        "metrics": {"window": [0.0, None], "step": None, "motion": None},
    }
    out = deep_merge(tree, over)
    # the mass swing runs on the feed-forward with a slow position loop: a crossover near the
    # swing's frequency would amplify it until the velocity reverses
    out["controller"] = {"kind": "pid", "wc": CROSSOVER.get(name, 150.0), "k_ff": 1.0}
    return out


#: [m] longest sweep traverse the runner sets (the traverses' time grows with it)
TRAVERSE_MAX = 20e-3


def _fit_in_window(options: dict[str, Any], window: Window) -> IdentifyProgram:
    """The program going the way that has room; the sweep's traverses (unless the user set
    ``traverse``) fill the room on that side, up to :data:`TRAVERSE_MAX`."""
    tried = []
    x0 = options["x0"]
    room = {1: window.x_hi - x0, -1: x0 - window.x_lo}
    auto = options["experiment"] == "sweep" and "traverse" not in options
    for direction in sorted((1, -1), key=lambda d: -room[d]) if auto else (1, -1):
        opts = {**options, "direction": direction}
        if auto:  # leave the ramps' overshoot (v^2 / 2a) and 0.3 mm inside the window
            v = options["v_max"]
            spare = room[direction] - v * v / (2.0 * options["a_ramp"]) - 0.3e-3
            opts["traverse"] = max(min(spare, TRAVERSE_MAX), 1e-3)
        prog = IdentifyProgram(**opts)
        lo, hi = prog.extent()
        tried.append((lo, hi))
        if lo >= window.x_lo and hi <= window.x_hi:
            return prog
    need = min(hi - lo for lo, hi in tried)
    raise ConfigError(f"identify.window: experiment {options['experiment']!r} needs "
                      f"{need * 1e3:.2f} mm of stroke on one side of the start position "
                      f"{options['x0'] * 1e3:.3f} mm; the window [{window.x_lo * 1e3:.3f}, "
                      f"{window.x_hi * 1e3:.3f}] mm does not have it (widen it, lower --v-max, "
                      f"or move run.x0)")


class FollowingWatch:
    """Stops the run (operator stop: ramp to zero, disable) and ends it when
    |x - x_d| > e_max."""

    def __init__(self, e_max: float) -> None:
        self.e_max = e_max
        self.loop: Any = None
        self.reason = ""
        self.x_lo = math.inf
        self.x_hi = -math.inf

    def on_tick(self, rec: CycleRecord) -> None:
        x = rec.meas.x
        if x == x:
            self.x_lo, self.x_hi = min(self.x_lo, x), max(self.x_hi, x)
        if self.reason or self.loop is None or rec.verdict != 0:
            return
        e = x - rec.ref.x
        if abs(e) > self.e_max:
            self.reason = (f"following error {e * 1e3:+.3f} mm at t = {rec.tick.t:.3f} s "
                           f"(x {x * 1e3:.3f} mm, set-point {rec.ref.x * 1e3:.3f} mm): the piston "
                           f"does not follow (an end stop or a jam inside the window?)")
            self.loop.event("identify", f"aborted: {self.reason}")
            # a stop request as from a signal: ramp to zero, disable, and end the run there
            # (a bare loop.stop() left the daemon idling to the program's end: 40 s on a sweep)
            self.loop.latch.request("following error")


def run_experiment(tree: Mapping[str, Any], name: str, window: Window, log: Path, *,
                   program: Mapping[str, Any] | None = None,
                   on_assembled: Callable[[Any, Any], None] | None = None,
                   out: IO[str] | None = None) -> ExperimentResult:
    """One experiment through the daemon. :raises ConfigError: bad config (nothing started).
    :raises HardwareError: bring-up failed."""
    from agc_rt.daemon import service

    cfg: AppConfig = resolve(experiment_tree(tree, name, window, program))
    watch = FollowingWatch(window.e_max)

    def assembled(parts: Any, operator: Any) -> None:
        watch.loop = parts.loop
        if on_assembled is not None:
            on_assembled(parts, operator)

    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        outcome = service.serve(cfg, log_path=log, out=out, on_tick=watch.on_tick,
                                on_assembled=assembled)
    except HardwareError:
        # nothing ran (the bus or a node did not come up; the exit line says why): its log
        # holds no experiment, and would only block the same --out on the next try
        log.unlink(missing_ok=True)
        raise
    wall = time.perf_counter() - t0
    res = outcome.result
    reason = ""
    if watch.reason:
        reason = f"aborted: {watch.reason}"
    elif res.trips:
        trip = res.trips[0]
        reason = f"trip [{trip.rule}] at t = {trip.t:.3f} s: {trip.reason}"
    elif res.stopped_by != "duration":
        reason = f"stopped early ({res.stopped_by})"
    return ExperimentResult(name, log, res.cycles * cfg.loop.dt, wall,
                            (watch.x_lo, watch.x_hi), not reason, reason)


def run_sequence(tree: Mapping[str, Any], window: Window, out_dir: Path, *,
                 experiments: Sequence[str] = SEQUENCE,
                 programs: Mapping[str, Mapping[str, Any]] | None = None,
                 on_assembled: Callable[[str, Any, Any], None] | None = None,
                 progress: Callable[[ExperimentResult], None] | None = None,
                 ) -> list[ExperimentResult]:
    """Every experiment in order, each logged to ``out_dir/NAME.mcap``.

    :raises IdentifyAborted: an experiment tripped or was aborted (later ones do not run).
    :raises ConfigError: (checked for every experiment before the first one starts).
    """
    programs = programs or {}
    for name in experiments:  # every window problem before anything moves
        experiment_tree(tree, name, window, programs.get(name))
    results = []
    for name in experiments:
        hook = None if on_assembled is None else (
            lambda parts, op, _n=name: on_assembled(_n, parts, op))
        r = run_experiment(tree, name, window, out_dir / f"{name}.mcap",
                           program=programs.get(name), on_assembled=hook)
        results.append(r)
        if progress is not None:
            progress(r)
        if not r.ok:
            raise IdentifyAborted(r)
    return results
