"""Figures of merit of a run (docs/controllers.md sec. 5), accumulated cycle by cycle.

    e(t) = x(t) - x_d(t)         (true position in simulation, measured position on hardware)
    max_abs_error_um   = max |e| over the steady-state window W
    rms_error_um       = sqrt(mean e^2) over W
    p99_7_abs_error_um = 99.7th percentile of |e| over W
    settling_time_s    = inf{t >= t_ref : |e(tau)| <= band for all tau in [t, T_end]} - t_ref
    overshoot_um       = max(x - x_final) over the run, for a positive step (0 if none)
    max_tracking_error_um = max |e| over the motion window

Streaming and bounded in memory, so a daemon that runs for weeks can still summarise: the
percentiles come from a log-spaced histogram (bins 0.5 % wide), exact to that resolution.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

from agc_rt.config import MetricsConfig
from agc_rt.types import CycleRecord, Measurement, Tick, Verdict

_TRIP, _HOLD = Verdict.TRIP, Verdict.HOLD  # an enum member read through its class costs ~0.2 us
_isfinite, _log = math.isfinite, math.log


class LogHistogram:
    """Percentiles of positive values to 0.5 % resolution in bounded memory."""

    def __init__(self, lo: float, hi: float, ratio: float = 1.005) -> None:
        self.lo, self.log_ratio = lo, math.log(ratio)
        self.n_bins = int(math.log(hi / lo) / self.log_ratio) + 2
        self.counts = [0] * self.n_bins
        self.count = 0
        self.max = 0.0

    def add(self, value: float) -> None:
        self.count += 1
        if value > self.max:
            self.max = value
        if value <= self.lo:
            self.counts[0] += 1
            return
        self.counts[min(self.n_bins - 1, int(_log(value / self.lo) / self.log_ratio) + 1)] += 1

    def percentile(self, q: float) -> float | None:
        """The value below which a fraction ``q/100`` of the samples lie (bin upper edge)."""
        if self.count == 0:
            return None
        target = q / 100.0 * self.count
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= target and c:
                return min(self.max, self.lo * math.exp(i * self.log_ratio)) if i else min(self.lo, self.max)
        return self.max


class MetricsAccumulator:
    """Feed every cycle with :meth:`add`; read the figures with :meth:`summary`."""

    def __init__(self, cfg: MetricsConfig, x_final: float | None = None) -> None:
        self.cfg = cfg
        self.x_final = x_final
        self.w_start, self.w_end = cfg.window
        self.err_hist = LogHistogram(1e-12, 1.0)
        self.late_hist = LogHistogram(1e-9, 10.0)
        self.compute_hist = LogHistogram(1e-9, 10.0)
        self.sum_sq = 0.0
        self.max_abs = 0.0
        self.n_window = 0
        self.last_violation: float | None = None
        self.settle_started = False
        self.overshoot = 0.0
        self.max_tracking = 0.0
        self.cycles = 0
        self.missed = 0
        self.t_end = 0.0
        self.dt = 0.0
        self.trips: list[dict[str, Any]] = []
        self.holds = 0
        self.edges = sorted(cfg.edges)
        self.edge_peak = [0.0] * len(self.edges)  #: [m] max |e| from each edge to the next
        self.edge_last_out: list[float | None] = [None] * len(self.edges)  #: last |e| > band
        self.roll_angle = 0.0  #: [rad] integrated measured roll speed (orders)
        self.order_sums = [0j] * len(cfg.orders)  #: [m s] int e exp(-j r phi) dt over the window
        self.order_time = 0.0  #: [s] window time the sums cover

    def add(self, rec: CycleRecord) -> None:
        self.add_parts(rec.tick, rec.meas, rec.ref.x, rec.verdict, rec.reason,
                       rec.t_read + rec.t_update + rec.t_write)

    def add_parts(self, tick: Tick, meas: Measurement, x_ref: float, verdict: int, reason: str,
                  compute: float) -> None:
        """:meth:`add` from a record's parts (a replay has them without building the record).

        :param verdict: a :class:`Verdict` or its integer value.
        :param compute: [s] the cycle's read + update + write time.
        """
        t = tick.t
        self.cycles += 1
        self.missed += tick.missed
        self.t_end, self.dt = t, tick.dt
        self.late_hist.add(max(tick.lateness, 0.0))
        self.compute_hist.add(compute)
        if verdict == _TRIP:
            self.trips.append({"t": t, "reason": reason})
        elif verdict == _HOLD:
            self.holds += 1
        x = meas.x_true if _isfinite(meas.x_true) else meas.x
        e = x - x_ref
        if not _isfinite(e):
            return
        ae = abs(e)
        if t >= self.w_start and (self.w_end is None or t <= self.w_end):
            self.n_window += 1
            self.sum_sq += e * e
            if ae > self.max_abs:
                self.max_abs = ae
            self.err_hist.add(ae)
        cfg = self.cfg
        if t >= cfg.settle_from and ae > cfg.band:
            self.last_violation = t
        if cfg.motion is not None and cfg.motion[0] <= t <= cfg.motion[1]:
            self.max_tracking = max(self.max_tracking, ae)
        if self.x_final is not None and cfg.step and cfg.step > 0:
            self.overshoot = max(self.overshoot, x - self.x_final)
        if self.edges:
            self._add_edges(t, ae)
        if self.order_sums:
            self._add_orders(t, e, meas.roll_speed, tick.dt)

    def _add_edges(self, t: float, ae: float) -> None:
        edges = self.edges
        i = len(edges) - 1
        while i >= 0 and t < edges[i]:
            i -= 1
        if i < 0:
            return
        if ae > self.edge_peak[i]:
            self.edge_peak[i] = ae
        if ae > self.cfg.recovery_band:
            self.edge_last_out[i] = t

    def _add_orders(self, t: float, e: float, roll_speed: float, dt: float) -> None:
        if not math.isfinite(roll_speed):
            return
        self.roll_angle += roll_speed * dt
        if t >= self.w_start and (self.w_end is None or t <= self.w_end):
            phi = self.roll_angle
            for k, r in enumerate(self.cfg.orders):
                self.order_sums[k] += e * dt * complex(math.cos(r * phi), -math.sin(r * phi))
            self.order_time += dt

    def _edge_summary(self) -> list[dict[str, Any]]:
        out = []
        for i, t_edge in enumerate(self.edges):
            if t_edge > self.t_end:  # the run ended before this edge
                out.append({"t": t_edge, "peak_deviation_um": None, "recovery_s": None})
                continue
            last = self.edge_last_out[i]
            end = self.edges[i + 1] if i + 1 < len(self.edges) else self.t_end
            recovered = last is None or last + self.dt < end
            out.append({"t": t_edge, "peak_deviation_um": self.edge_peak[i] * 1e6,
                        "recovery_s": (0.0 if last is None else last + self.dt - t_edge)
                        if recovered else None})
        return out

    def summary(self) -> dict[str, Any]:
        um = 1e6
        us = 1e6
        n = self.n_window
        settling: float | None
        if self.t_end < self.cfg.settle_from:
            settling = None
        elif self.last_violation is None:
            settling = 0.0
        elif self.last_violation >= self.t_end:
            settling = None  # never settled within the run
        else:
            settling = self.last_violation + self.dt - self.cfg.settle_from

        def pct(h: LogHistogram, q: float, scale: float) -> float | None:
            v = h.percentile(q)
            return None if v is None else v * scale

        return {
            "max_abs_error_um": self.max_abs * um if n else None,
            "rms_error_um": math.sqrt(self.sum_sq / n) * um if n else None,
            "p99_7_abs_error_um": pct(self.err_hist, 99.7, um),
            "settling_time_s": settling,
            "settling_band_um": self.cfg.band * um,
            "overshoot_um": self.overshoot * um if self.cfg.step else None,
            "max_tracking_error_um": self.max_tracking * um if self.cfg.motion else None,
            "window_s": [self.w_start, self.w_end if self.w_end is not None else self.t_end],
            "window_samples": n,
            "cycles": self.cycles,
            "missed_cycles": self.missed,
            "hold_cycles": self.holds,
            "lateness_p50_us": pct(self.late_hist, 50, us),
            "lateness_p99_us": pct(self.late_hist, 99, us),
            "lateness_max_us": self.late_hist.max * us if self.cycles else None,
            "compute_p50_us": pct(self.compute_hist, 50, us),
            "compute_p99_us": pct(self.compute_hist, 99, us),
            "trips": list(self.trips),
            **({"edges": self._edge_summary()} if self.edges else {}),
            **({"orders_um": {f"{r:g}": 2.0 * abs(s) / self.order_time * um
                              if self.order_time > 0 else None
                              for r, s in zip(self.cfg.orders, self.order_sums)}}
               if self.cfg.orders else {}),
        }


def summarize(records: Iterable[CycleRecord], cfg: MetricsConfig,
              x_final: float | None = None) -> dict[str, Any]:
    """Figures of a finished list of records."""
    acc = MetricsAccumulator(cfg, x_final)
    for rec in records:
        acc.add(rec)
    return acc.summary()
