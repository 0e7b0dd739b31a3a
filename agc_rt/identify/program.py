"""Excitation programs of the commissioning experiments, as a reference kind (``identify``).

Each experiment is an ordinary run of the position loop: a PID with flow feed-forward tracks
the program's reference, so the drive, the supervisor, the limits and the log are those of any
run. A program is a list of :class:`Segment` s, each a constant velocity with an optional
sinusoidal velocity swing::

    v(tau) = v0 + dv sin(w tau),  x(tau) = x_start + v0 tau + (dv/w)(1 - cos(w tau))

Between two velocities the programs ramp at ``a_ramp`` (the runner sets half the acceleration
the pump gives at the slew limit), so the reference stays one the cylinder can follow; only the
``motor`` program steps its velocity, on purpose: the flow feed-forward turns the steps into
motor speed steps (the drive lag) and the friction into sharp force steps (the bulk modulus:
with ramps instead, measured, its windows gave beta 35 % high on one plant, not understood).

Programs (docs/commissioning.md):

``motor``       velocity steps of +-30 % and +-60 % of ``v_max`` with holds in between
``sweep``       a pre-roll, then constant velocities on a log grid from ``v_min`` to ``v_max``
                ascending in one direction and descending in the other (the Stribeck curve),
                then ``passes`` out-and-back traverses of ``traverse`` at each fraction
                ``plateaus`` of ``v_max`` (the curve's plateau and slope: Fc, vs, sigma2 need
                most of their information at the top speeds, docs/commissioning.md sec. 5.1)
``mass``        a velocity swing v_c +- dv at ``w_mass`` in each direction, never reversing
``presliding``  a slow triangle of +-``a_pre`` around the start (presliding and break-away)
``hold``        hold the start position (leakage at the present load; a loaded gap)
``loading``     with the gap loaded (rolls kissed): a staircase of ``load_levels`` holds
                ``load_step`` apart toward +x (closing the gap) and back down, each level held
                ``t_load`` (mill stiffness Ks, preload, leakage at several loads)

Every program starts and ends at rest at its start position; :meth:`IdentifyProgram.extent`
gives the stroke it uses, which the runner checks against the user's window before starting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from agc_rt.errors import ConfigError
from agc_rt.types import Reference

EXPERIMENTS = ("motor", "sweep", "mass", "presliding", "hold", "loading")


class Segment(NamedTuple):
    t0: float  #: [s] start time
    T: float  #: [s] duration
    x0: float  #: [m] position at t0
    v0: float  #: [m/s] velocity at t0 (constant unless ``a0`` or ``dv``)
    dv: float = 0.0  #: [m/s] sinusoidal velocity swing
    w: float = 0.0  #: [rad/s] its frequency
    tag: str = ""  #: what the segment is for (the fit reads the program back from the config)
    skip: float = 0.0  #: [s] settling time at the start that the fit does not use
    a0: float = 0.0  #: [m/s^2] constant acceleration (the ramps between velocities)

    def at(self, tau: float) -> Reference:
        if self.dv == 0.0:
            return Reference(self.x0 + (self.v0 + 0.5 * self.a0 * tau) * tau,
                             self.v0 + self.a0 * tau, self.a0, 0.0)
        s, c = math.sin(self.w * tau), math.cos(self.w * tau)
        return Reference(self.x0 + self.v0 * tau + self.dv / self.w * (1.0 - c),
                         self.v0 + self.dv * s, self.dv * self.w * c,
                         -self.dv * self.w * self.w * s)

    @property
    def x_end(self) -> float:
        return self.at(self.T).x

    @property
    def v_end(self) -> float:
        return self.at(self.T).v


@dataclass(frozen=True, slots=True)
class IdentifyProgram:
    """``reference.kind: identify``: the excitation of one commissioning experiment.

    ``direction`` (+1/-1) is the way the one-sided programs (sweep, mass) go first; the runner
    picks the side of the start position that has room.
    """

    x0: float  #: [m] start (and end) position
    experiment: str = "hold"
    v_max: float = 0.010  #: [m/s] fastest velocity of the program
    v_min: float = 5.0e-5  #: [m/s] slowest level of the sweep
    levels: int = 10  #: sweep levels (log-spaced)
    t_level: float = 0.4  #: [s] steady time at each sweep level (after settling)
    plateaus: tuple[float, ...] = (0.5, 0.7, 0.85, 1.0)  #: sweep traverse speeds / v_max
    passes: int = 2  #: out-and-back traverses per plateau speed (0: none)
    traverse: float = 10e-3  #: [m] length of each traverse (the runner fills the window)
    t_hold: float = 0.3  #: [s] rest before, between (motor) and after the moves
    t_step: float = 0.15  #: [s] duration of each motor velocity step
    repeats: int = 2  #: repetitions of the motor program's steps
    w_mass: float = 150.0  #: [rad/s] frequency of the mass program's velocity swing
    cycles_mass: int = 40  #: swing periods per direction
    a_pre: float = 30e-6  #: [m] presliding triangle amplitude
    v_pre: float = 60e-6  #: [m/s] presliding triangle speed
    cycles_pre: int = 2  #: presliding triangle periods
    duration_hold: float = 3.0  #: [s] the hold program's length
    load_step: float = 50e-6  #: [m] loading staircase step
    load_levels: int = 4  #: loading staircase levels above the start
    t_load: float = 1.2  #: [s] each loading level's hold (the first 0.4 s settles)
    v_load: float = 0.5e-3  #: [m/s] speed between the loading levels
    a_ramp: float = 0.4  #: [m/s^2] acceleration of the ramps between velocities
    direction: int = 1
    segments: tuple[Segment, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.experiment not in EXPERIMENTS:
            raise ConfigError(f"reference.experiment: must be one of {list(EXPERIMENTS)}, "
                              f"got {self.experiment!r}")
        for name in ("x0", "v_max", "v_min", "t_level", "t_hold", "t_step", "w_mass", "a_pre",
                     "v_pre", "duration_hold", "a_ramp", "traverse", "load_step", "t_load",
                     "v_load"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f"reference.{name}: must be a finite number, got {value!r}")
            if name != "x0" and value <= 0:
                raise ConfigError(f"reference.{name}: must be > 0, got {value!r}")
        if not self.v_min < self.v_max:
            raise ConfigError(f"reference.v_min: must be below v_max ({self.v_max}), "
                              f"got {self.v_min}")
        for name in ("levels", "cycles_mass", "cycles_pre", "repeats", "passes", "load_levels"):
            value = getattr(self, name)
            least = 0 if name == "passes" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ConfigError(f"reference.{name}: must be an integer >= {least}, "
                                  f"got {value!r}")
        object.__setattr__(self, "plateaus", tuple(self.plateaus))
        for value in self.plateaus:
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not 0.0 < value <= 1.0:
                raise ConfigError(f"reference.plateaus: fractions of v_max in (0, 1], "
                                  f"got {value!r}")
        if self.direction not in (1, -1):
            raise ConfigError(f"reference.direction: must be 1 or -1, got {self.direction!r}")
        object.__setattr__(self, "segments", tuple(_build(self)))

    # ---- the reference ---------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """[s] the program's length (it holds the final position afterwards)."""
        last = self.segments[-1]
        return last.t0 + last.T

    def __call__(self, t: float) -> Reference:
        segs = self.segments
        lo, hi = 0, len(segs) - 1
        if t >= segs[hi].t0 + segs[hi].T:
            return Reference(segs[hi].x_end)
        while lo < hi:  # the last segment starting at or before t
            mid = (lo + hi + 1) // 2
            if segs[mid].t0 <= t:
                lo = mid
            else:
                hi = mid - 1
        seg = segs[lo]
        return seg.at(max(0.0, t - seg.t0))

    def extent(self) -> tuple[float, float]:
        """[m] lowest and highest position the program asks for."""
        lo = hi = self.x0
        for seg in self.segments:
            n = max(2, int(seg.T * max(seg.w, 1.0) * 4))
            for i in range(n + 1):
                x = seg.at(seg.T * i / n).x
                lo, hi = min(lo, x), max(hi, x)
        return lo, hi


def sweep_speeds(p: IdentifyProgram) -> list[float]:
    """[m/s] the sweep's levels, log-spaced from v_min to v_max."""
    n = p.levels
    if n == 1:
        return [p.v_max]
    r = (p.v_max / p.v_min) ** (1.0 / (n - 1))
    return [p.v_min * r**i for i in range(n)]


def level_time(p: IdentifyProgram, v: float, reversal: bool) -> tuple[float, float, float, str, float]:
    """Duration and settling time of sweep level ``v`` [m/s]: settling 0.1 s + 40 um of travel
    (the bristles' memory spans ~Fs/sigma0 of travel, slow in time at low speed; +0.1 s after
    the reversal), then ``t_level`` of steady motion, shortened at the fast levels to at most
    1.5 mm but never below 0.15 s."""
    settle = 0.1 + 40e-6 / v + (0.1 if reversal else 0.0)
    steady = max(min(0.15, p.t_level), min(p.t_level, 1.5e-3 / v))
    return settle + steady, 0.0, 0.0, "level", settle


def _build(p: IdentifyProgram) -> list[Segment]:
    segs: list[Segment] = []
    t, x = 0.0, p.x0

    def add(T: float, v: float, dv: float = 0.0, w: float = 0.0, tag: str = "",
            skip: float = 0.0) -> None:
        nonlocal t, x
        v_now = segs[-1].v_end if segs else 0.0
        if v != v_now and p.experiment != "motor":  # ramp there first (travel in the extent)
            a = math.copysign(p.a_ramp, v - v_now)
            ramp = Segment(t, (v - v_now) / a, x, v_now, tag="ramp", a0=a)
            segs.append(ramp)
            t, x = t + ramp.T, ramp.x_end
        seg = Segment(t, T, x, v, dv, w, tag, skip)
        segs.append(seg)
        t, x = t + T, seg.x_end

    add(p.t_hold, 0.0, tag="rest")
    d = p.direction
    if p.experiment == "motor":
        for frac in (0.3, 0.6) * p.repeats:
            for sign in (1, -1):
                add(p.t_step, sign * frac * p.v_max, tag="step")
                add(p.t_step, 0.0, tag="rest")
                add(p.t_step, -sign * frac * p.v_max, tag="step")
                add(p.t_step, 0.0, tag="rest")
    elif p.experiment == "sweep":
        v_roll = min(10.0 * p.v_min, p.v_max)
        add(0.3e-3 / v_roll, d * v_roll, tag="preroll")  # saturates the bristles first
        speeds = sweep_speeds(p)
        for i, v in enumerate(speeds):  # the top level as long as its return (same travel)
            T, _, _, tag, settle = level_time(p, v, i == len(speeds) - 1)
            add(T, d * v, tag=tag, skip=settle)
        for i, v in enumerate(reversed(speeds)):
            T, _, _, tag, settle = level_time(p, v, i == 0)
            add(T, -d * v, tag=tag, skip=settle)
        add(0.3e-3 / v_roll, -d * v_roll, tag="preroll")  # back to the start
        for _ in range(p.passes):  # out and back at each plateau speed: same time each way
            for f in p.plateaus:
                v = f * p.v_max
                for sign in (d, -d):
                    settle = 0.2 + 40e-6 / v  # after a reversal (0.1 s + 0.1 s, as above)
                    add(p.traverse / v, sign * v, tag="level", skip=settle)
    elif p.experiment == "mass":
        vc, dv = 0.55 * p.v_max, 0.4 * p.v_max
        T = p.cycles_mass * 2.0 * math.pi / p.w_mass
        for sign in (d, -d):  # out and back: the swing's mean displacement is vc T
            add(T, sign * vc, sign * dv, p.w_mass, tag="swing")
            add(p.t_step, 0.0, tag="rest")
    elif p.experiment == "presliding":
        T = p.a_pre / p.v_pre
        add(T, p.v_pre, tag="tri")
        for _ in range(p.cycles_pre):
            add(2 * T, -p.v_pre, tag="tri")
            add(2 * T, p.v_pre, tag="tri")
        add(T, -p.v_pre, tag="tri")
    elif p.experiment == "loading":  # up the staircase and down: each load from both sides
        steps = [1] * p.load_levels + [-1] * p.load_levels
        for k, up in enumerate(steps):
            add(p.load_step / p.v_load, up * p.v_load, tag="move")
            if k < len(steps) - 1:  # the last hold is the program's final rest
                add(p.t_load, 0.0, tag="hold", skip=min(0.4, 0.5 * p.t_load))
        add(p.t_load, 0.0, tag="hold", skip=min(0.4, 0.5 * p.t_load))
        return segs
    elif p.experiment == "hold":
        add(p.duration_hold, 0.0, tag="rest")
        return segs
    add(p.t_hold, 0.0, tag="rest")
    return segs


@dataclass(frozen=True, slots=True)
class Multisine:
    """``reference.kind: multisine``: a persistently exciting reference in C^3 for the on-line
    estimation study, x = x0 + sum_i a_i (1 - cos(w_i t)) (x, v = 0 at t = 0; the acceleration
    starts at sum a_i w_i^2, a few N of force)."""

    x0: float  #: [m]
    amplitudes: tuple[float, ...] = (1.0e-3, 0.3e-3, 0.05e-3)  #: [m]
    omegas: tuple[float, ...] = (2.0, 7.3, 31.0)  #: [rad/s]

    def __post_init__(self) -> None:
        if len(self.amplitudes) != len(self.omegas) or not self.amplitudes:
            raise ConfigError("reference.amplitudes: as many as omegas, at least one")
        for name in ("amplitudes", "omegas"):
            for value in getattr(self, name):
                if isinstance(value, bool) or not isinstance(value, (int, float)) \
                        or not math.isfinite(value) or value <= 0:
                    raise ConfigError(f"reference.{name}: finite numbers > 0, got {value!r}")

    def __call__(self, t: float) -> Reference:
        x = v = a = j = 0.0
        for ai, wi in zip(self.amplitudes, self.omegas):
            s, c = math.sin(wi * t), math.cos(wi * t)
            x += ai * (1.0 - c)
            v += ai * wi * s
            a += ai * wi * wi * c
            j -= ai * wi * wi * wi * s
        return Reference(self.x0 + x, v, a, j)
