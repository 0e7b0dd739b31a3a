"""Soak: the daemon in real time on the simulated CAN mill, logging, for a given duration.

    .venv/bin/python tools/soak.py --minutes 10                     # fault-free
    .venv/bin/python tools/soak.py --minutes 3 --faults --seed 7    # random faults with resets

It runs :func:`agc_rt.daemon.service.serve` (real-time pacer, CiA 402 driver, SimulatedMill on a
virtual bus, MCAP log with the writer process) and, from the loop's housekeeping hook, plays an operator:
random moves through :class:`agc_rt.daemon.operator.Operator` (the control socket's own validation), and
with ``--faults`` random faults injected into the mill, each removed after a random time and
followed by ``reset`` and ``start``. It then reports cycles, missed periods, trips (expected: while
a fault is active or within ``--grace`` s after it; unexpected: any other), memory growth (RSS of
the control process and of the log writer, from ``--warmup`` s to the end), log size, and checks
the log with ``agc-log doctor``. Exit 1 if there was an unexpected trip, an undetected fault, a
log problem or memory growth of ``--max-growth-mb`` or more.

Moves and faults run on the loop thread between cycles (like every operator request).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agc_rt.bringup import Assembly  # noqa: E402
from agc_rt.config import load  # noqa: E402
from agc_rt.cycle.lifecycle import State  # noqa: E402
from agc_rt.daemon import service  # noqa: E402
from agc_rt.daemon.operator import Operator  # noqa: E402
from agc_rt.datalog import logtools  # noqa: E402
from agc_rt.datalog.options import LogConfig  # noqa: E402
from agc_rt.types import CycleRecord  # noqa: E402

#: (name, injector(mill, start) -> Fault); each stays active until the soak removes it
NODES = ("drive", "encoder", "pressure")
FAULTS: list[tuple[str, Any]] = [
    *[(f"{n} TPDO lost", lambda m, n=n: m.drop(n)) for n in NODES],
    *[(f"{n} TPDO late", lambda m, n=n: m.delay(n, 1)) for n in NODES],
    *[(f"{n} TPDO truncated", lambda m, n=n: m.corrupt(n, "truncate")) for n in NODES],
    *[(f"{n} heartbeat lost", lambda m, n=n: m.stop_heartbeat(n)) for n in NODES],
    ("drive fault + EMCY", lambda m: m.drive_fault(0x2310)),
    ("encoder stuck", lambda m: m.sensor_stuck("encoder")),
    ("encoder out of range", lambda m: m.sensor_out_of_range("encoder", 0.2)),
    ("pressure open circuit", lambda m: m.sensor_out_of_range("pressure", -5e5, channel=1)),
    ("bus-off", lambda m: m.bus_off()),
]


def rss_kib(pid: int | str = "self") -> int:
    """Resident set size [KiB] from /proc (0 if the process is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


@dataclasses.dataclass
class InjectedFault:
    name: str
    t_start: float  #: [s] loop time
    t_end: float = math.inf
    tripped: str = ""  #: the rule of the trip it caused ("" = not detected)
    recovered: bool = False


class SoakOperator:
    """Random moves and faults, on the loop thread (the daemon's ``on_tick`` hook)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = random.Random(args.seed)
        self.parts: Assembly | None = None
        self.op: Operator | None = None
        self.t_next_move = 2.0
        self.t_next_fault = args.first_fault
        self.fault: InjectedFault | None = None
        self.fault_obj: Any = None
        self.faults: list[InjectedFault] = []
        self.moves = self.refused_moves = 0
        self.recover_tries = 0
        self.rss: list[tuple[float, int, int]] = []  #: (t, control KiB, writer KiB)
        self.t_rss = 0.0
        self.t_print = 0.0
        self.wall0 = time.monotonic()

    def assembled(self, parts: Assembly, op: Operator) -> None:
        self.parts, self.op = parts, op

    def writer_pid(self) -> int | None:
        assert self.parts is not None
        for s in self.parts.sinks:
            pid = getattr(s, "writer_pid", None)
            if pid:
                return int(pid)
        return None

    def request(self, **req: Any) -> dict[str, Any]:
        assert self.op is not None
        return self.op.handle(req)

    def on_tick(self, rec: CycleRecord) -> None:
        t = rec.tick.t
        if t >= self.t_rss:
            self.t_rss = t + self.args.sample_every
            wpid = self.writer_pid()
            self.rss.append((t, rss_kib(), rss_kib(wpid) if wpid else 0))
        if t >= self.t_print:
            self.t_print = t + 60.0
            loop = self.parts.loop if self.parts else None
            if loop is not None:
                print(f"soak: t={t:.0f}s {loop.state.value} cycles={loop.result.cycles} "
                      f"missed={getattr(loop.pacer, 'missed', 0)} trips={len(loop.result.trips)} "
                      f"rss={self.rss[-1][1] / 1024:.1f}MB", file=sys.stderr, flush=True)
        if self.args.faults:
            self._faults(t)
        self._moves(t)

    def _moves(self, t: float) -> None:
        assert self.parts is not None
        loop = self.parts.loop
        if t < self.t_next_move or loop.state is not State.ACTIVE or loop.setpoint.moving(t):
            return
        x_to = self.rng.uniform(0.060, 0.095)
        dx = abs(x_to - loop.setpoint(t).x)
        assert self.op is not None
        t_min = 2.1875 * dx / self.op.v_max
        duration = min(max(t_min * self.rng.uniform(1.05, 3.0), 0.5), 30.0)
        reply = self.request(cmd="move", x=x_to, duration=duration)
        self.moves += 1
        if not reply["ok"]:
            self.refused_moves += 1
            print(f"soak: move refused: {reply['error']}", file=sys.stderr)
        self.t_next_move = t + duration + self.rng.uniform(0.2, 3.0)

    def _faults(self, t: float) -> None:
        assert self.parts is not None
        loop = self.parts.loop
        mill = getattr(loop.hw, "simulator", None)
        if mill is None:
            return
        f = self.fault
        if f is None:
            if t >= self.t_next_fault and loop.state is State.ACTIVE:
                name, inject = self.rng.choice(FAULTS)
                self.fault_obj = inject(mill)
                self.fault = InjectedFault(name, t)
                self.faults.append(self.fault)
                self._t_remove = t + self.rng.uniform(0.15, 0.5)  # past every detection time
            return
        if not f.tripped and loop.trip is not None:
            f.tripped = loop.trip.rule.value
        if f.t_end == math.inf and t >= self._t_remove:
            mill.faults.remove(self.fault_obj)
            f.t_end = t
            self._t_recover = t + 0.2
        if f.t_end < math.inf and t >= self._t_recover:
            self._recover(t, loop)

    def _recover(self, t: float, loop: Any) -> None:
        """reset, then start; retried every 50 ms (a drive leaves FAULT over a few cycles)."""
        assert self.fault is not None
        self._t_recover = t + 0.05
        self.recover_tries += 1
        if loop.state is State.TRIPPED:
            self.request(cmd="reset")
        if loop.state is State.CONFIGURED:
            self.request(cmd="start")
        if loop.state is State.ACTIVE:
            self.fault.recovered = True
        if self.fault.recovered or t > self.fault.t_end + 5.0:
            self.fault = None
            self.recover_tries = 0
            self.t_next_fault = t + self.rng.uniform(self.args.fault_gap / 2, self.args.fault_gap * 1.5)


def cfg_sets(args: argparse.Namespace) -> list[str]:
    return [f"loop.duration={args.minutes * 60.0}", "loop.status_every=0", "control.enabled=false",
            "loop.on_trip=wait", "log.enabled=true", f"hardware.cia402.bus.channel=soak-{args.seed}",
            *args.sets]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--faults", action="store_true", help="inject random faults with resets")
    ap.add_argument("--fault-gap", type=float, default=4.0, help="[s] mean time between faults")
    ap.add_argument("--first-fault", type=float, default=5.0, help="[s] loop time of the first")
    ap.add_argument("--grace", type=float, default=1.0,
                    help="[s] a trip this long after a fault ended is still expected")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--hb-timeout-ms", type=int, default=100,
                    help="the master's heartbeat consumer timeout per node (0: the layout's 30 ms)")
    ap.add_argument("--warmup", type=float, default=30.0, help="[s] memory baseline after this")
    ap.add_argument("--sample-every", type=float, default=5.0, help="[s] RSS sampling period")
    ap.add_argument("--max-growth-mb", type=float, default=5.0)
    ap.add_argument("--log", type=Path, default=None, help="log file (default: a temporary one)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="config override")
    args = ap.parse_args(argv)

    tmp = tempfile.TemporaryDirectory(prefix="agc-soak-")
    log = args.log or Path(tmp.name) / "soak.mcap"
    cfg = load([], cfg_sets(args))
    if args.hb_timeout_ms:
        # The simulated nodes are clocked by the SYNCs: while the loop is stalled (a host hiccup,
        # or `start` enabling the drive by SDO, ~25 ms) they send no heartbeat, where real nodes
        # would go on and their heartbeats would wait in the receive queue. The master's 30 ms
        # consumer timeout then sees a loss that exists only in the simulation.
        cfg = load([], [*cfg_sets(args), *(f"hardware.cia402.nodes.{n}.heartbeat_timeout_ms="
                                           f"{args.hb_timeout_ms}" for n in NODES)])
    soak = SoakOperator(args)
    wall0 = time.monotonic()
    outcome = service.serve(cfg, log_path=log, on_tick=soak.on_tick, on_assembled=soak.assembled,
                           out=sys.stderr)
    wall = time.monotonic() - wall0
    res = outcome.result
    pacer = soak.parts.loop.pacer if soak.parts else None
    missed = int(getattr(pacer, "missed", 0))

    def expected(trip_t: float) -> bool:
        return any(f.t_start <= trip_t <= f.t_end + args.grace for f in soak.faults)

    unexpected = [dataclasses.asdict(tr) for tr in res.trips if not expected(tr.t)]
    n_expected = len(res.trips) - len(unexpected)
    base = [r for r in soak.rss if r[0] >= args.warmup] or soak.rss
    growth_ctl = (base[-1][1] - base[0][1]) / 1024 if base else math.nan
    growth_wr = (base[-1][2] - base[0][2]) / 1024 if base else math.nan
    parts = [p for p in sorted(log.parent.glob(log.stem + "*.mcap"))
             if p == log or p.name[len(log.stem) + 1:-5].isdigit()]  # run.mcap, run.1.mcap, ...
    size = sum(p.stat().st_size for p in parts)
    reps = [logtools.doctor(p) for p in parts]  # every rotated part is a finished file
    log_cycles = sum(r.cycles for r in reps)
    log_gaps = sum(r.gaps for r in reps)
    log_errors = [e for r in reps for e in r.errors]
    undetected = [f.name for f in soak.faults if not f.tripped]
    unrecovered = [f.name for f in soak.faults if not f.recovered]
    figures = {
        "minutes": args.minutes, "wall_s": round(wall, 1), "faults_on": args.faults,
        "hb_timeout_ms": args.hb_timeout_ms or 30, "rotate_mb": cfg.log.get("rotate_mb", LogConfig().rotate_mb),
        "seed": args.seed, "cycles": res.cycles, "missed_periods": missed,
        "missed_pct": round(100.0 * missed / max(res.cycles + missed, 1), 4),
        "stopped_by": res.stopped_by, "trips": len(res.trips), "trips_expected": n_expected,
        "trips_unexpected": unexpected, "faults_injected": len(soak.faults),
        "faults_undetected": undetected, "faults_unrecovered": unrecovered,
        "fault_kinds": sorted({f.name for f in soak.faults}),
        "fault_log": [f"{f.name} t={f.t_start:.3f}..{f.t_end:.3f}s -> {f.tripped or 'NOT DETECTED'}"
                      f"{'' if f.recovered else ' (not recovered)'}" for f in soak.faults],
        "trip_log": [f"t={tr.t:.3f}s {tr.rule} {tr.reaction}: {tr.reason}" for tr in res.trips],
        "moves": soak.moves, "moves_refused": soak.refused_moves,
        "rss_control_mb": [round(base[0][1] / 1024, 2), round(base[-1][1] / 1024, 2)] if base else None,
        "rss_writer_mb": [round(base[0][2] / 1024, 2), round(base[-1][2] / 1024, 2)] if base else None,
        "memory_growth_mb": {"control": round(growth_ctl, 3), "writer": round(growth_wr, 3)},
        "log_parts": len(parts), "log_bytes": size,
        "log_bytes_per_cycle": round(size / max(res.cycles, 1), 1),
        "log_cycles": log_cycles, "log_gaps": log_gaps, "log_ok": not log_errors,
        "log_errors": log_errors[:5],
        "rss_every_60s_mb": [(round(t), round(c / 1024, 2), round(w / 1024, 2))
                             for t, c, w in soak.rss if round(t) % 60 == 0],
    }
    print(json.dumps(figures, indent=2))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    bad = (unexpected or undetected or unrecovered or log_errors or log_cycles != res.cycles
           or max(growth_ctl, growth_wr) >= args.max_growth_mb)
    tmp.cleanup()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
