"""Benchmark: agc-run's real-time loop against a bare reference loop, in the same run.

    python tools/bench_loop.py [--seconds 60] [--block 10] [--rates 1000 2000] [--hardware sim]
                               [--writer process|thread] [--set key=value ...]

For each rate, alternating blocks of ``--block`` seconds until each variant has ``--seconds``:

* ``bare``: the same PeriodicPacer (absolute deadlines, sleep then spin) with no work at all,
  the floor this host gives any loop;
* ``agc-run``: the daemon itself (``agc_rt.daemon.service.serve``) on its embedded default: the CiA 402
  driver against a SimulatedMill on a virtual CAN bus (``--hardware sim``: the plant in-process,
  no CAN), the PID, the supervisor, the metrics, the MCAP log (``log.writer``), the control
  socket and the housekeeping, at real time.

With ``--opcua`` a third variant, ``+opcua``, is agc-run with its OPC UA server on (its own
process) and ``tools/opcua_load.py`` in another process: a subscription to every status variable
at 10 ms, a flood of (refused) method calls, a session that stops reading, and a connection that
never speaks. The ratio ``+opcua / agc-run`` is the server's effect on the loop.

All run after the same real-time setup (``loop.rt``: SCHED_FIFO, mlockall, gc freeze, timer
slack, switch interval, cpu_dma_latency; whatever the OS refuses is printed). Printed per rate
and variant: wake-up lateness p50 / p99 / p99.9 / max, missed periods, compute time p99 (read +
update + write, what the cycle record logs) and busy p99 (the whole cycle from wake-up to the next
sleep, log hand-off and housekeeping included), CPU use of the process (one core = 100 %), and
the ratios agc-run / bare with the targets at 1 kHz. Blocks alternate so slow drifts of the host
hit both variants alike. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt.bringup import Assembly  # noqa: E402
from agc_rt.config import load  # noqa: E402
from agc_rt.cycle.metrics import LogHistogram  # noqa: E402
from agc_rt.cycle.timing import PeriodicPacer  # noqa: E402
from agc_rt.daemon import rt, service  # noqa: E402
from agc_rt.daemon.operator import Operator  # noqa: E402
from agc_rt.types import Tick  # noqa: E402


def hist() -> LogHistogram:
    return LogHistogram(1e-9, 10.0)


@dataclass
class Figures:
    """One variant at one rate, summed over its blocks."""

    late: LogHistogram = field(default_factory=hist)
    compute: LogHistogram = field(default_factory=hist)
    busy: LogHistogram = field(default_factory=hist)
    cycles: int = 0
    missed: int = 0
    wall: float = 0.0
    cpu: float = 0.0
    trips: int = 0
    drops: int = 0
    notes: list[str] = field(default_factory=list)

    def row(self, name: str) -> str:
        us = 1e6

        def p(h: LogHistogram, q: float) -> str:
            v = h.percentile(q)
            return "-" if v is None else f"{v * us:.2f}" if v * us < 10 else f"{v * us:.1f}"

        periods = self.cycles + self.missed
        return (f"  {name:8s} {self.wall:6.1f} {self.cycles:8d}   "
                f"{p(self.late, 50):>6s} {p(self.late, 99):>7s} {p(self.late, 99.9):>8s} "
                f"{self.late.max * us:8.0f}   {self.missed:6d} ({100.0 * self.missed / max(periods, 1):.2f} %)"
                f"   {p(self.compute, 99):>7s} {p(self.busy, 99):>7s}   "
                f"{100.0 * self.cpu / max(self.wall, 1e-9):5.1f}")


class MeasuredPacer(PeriodicPacer):
    """PeriodicPacer that also measures the busy time between its wake-up and the next call."""

    def __init__(self, dt: float, spin: float, figures: Figures) -> None:
        super().__init__(dt, spin)
        self.figures = figures
        self._woke = 0

    def start(self) -> Tick:
        tick = super().start()
        self._woke = time.monotonic_ns()
        return tick

    def next(self) -> Tick:
        now = time.monotonic_ns()
        self.figures.busy.add((now - self._woke) * 1e-9)
        tick = super().next()
        self._woke = time.monotonic_ns()
        self.figures.late.add(max(tick.lateness, 0.0))
        return tick


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def bare_block(rate: float, spin: float, seconds: float, fig: Figures) -> None:
    pacer = MeasuredPacer(1.0 / rate, spin, fig)
    n = round(seconds * rate)
    c0, w0 = cpu_seconds(), time.monotonic()
    tick = pacer.start()
    while tick.seq + 1 < n:
        tick = pacer.next()
        fig.cycles += 1
        fig.compute.add(0.0)
    fig.cycles += 1
    fig.missed += pacer.missed
    fig.wall += time.monotonic() - w0
    fig.cpu += cpu_seconds() - c0


OPCUA_USER, OPCUA_PASSWORD = "bench", "bench-password"


def opcua_sets(port: int) -> list[str]:
    from agc_rt.daemon.opcua_link import hash_password

    pw = hash_password(OPCUA_PASSWORD, iterations=1000)
    return ["opcua.enabled=true", f"opcua.endpoint=opc.tcp://127.0.0.1:{port}/agc/",
            f"opcua.users={{{OPCUA_USER}: {{role: operator, password: '{pw}'}}}}"]


def start_load(port: int) -> Any:
    import subprocess

    return subprocess.Popen([sys.executable, str(Path(__file__).with_name("opcua_load.py")),
                             f"opc.tcp://127.0.0.1:{port}/agc/", OPCUA_USER, OPCUA_PASSWORD],
                            stdout=subprocess.PIPE, text=True)


def loop_block(rate: float, seconds: float, fig: Figures, sets: list[str], sock: Path,
               log_dir: Path, opcua_port: int | None = None) -> None:
    extra = opcua_sets(opcua_port) if opcua_port else []
    cfg = load([], [f"loop.rate_hz={rate}", f"loop.duration={seconds}", "loop.clock=realtime",
                    "loop.status_every=0", "control.enabled=true", f"control.socket={sock}",
                    "log.enabled=true", f"log.dir={log_dir}", *sets, *extra])
    load_proc = start_load(opcua_port) if opcua_port else None
    box: dict[str, Any] = {}

    def assembled(parts: Assembly, op: Operator) -> None:
        parts.loop.pacer = MeasuredPacer(cfg.loop.dt, cfg.loop.spin, fig)
        box["parts"] = parts
        if load_proc is not None:  # the loop starts once the hostile clients are in place
            line = load_proc.stdout.readline()
            if "connected" not in line:
                raise RuntimeError(f"opcua_load did not connect: {line!r}")

    c0, w0 = cpu_seconds(), time.monotonic()
    try:
        outcome = service.serve(cfg, out=None, on_assembled=assembled)
    finally:
        if load_proc is not None:
            load_proc.kill()
            out, _ = load_proc.communicate(timeout=10)
            lines = out.strip().splitlines()
            fig.notes.append(lines[-1] if lines else "opcua_load: no report (it never connected?)")
    fig.wall += time.monotonic() - w0
    fig.cpu += cpu_seconds() - c0
    metrics = box["parts"].metrics
    for b, c in enumerate(metrics.compute_hist.counts):  # merge the run's compute histogram
        if c:
            fig.compute.counts[b] += c
            fig.compute.count += c
    fig.compute.max = max(fig.compute.max, metrics.compute_hist.max)
    fig.cycles += outcome.result.cycles
    fig.missed += int(box["parts"].loop.pacer.missed)
    fig.trips += len(outcome.result.trips)
    for s in outcome.sinks:
        stats = getattr(s, "stats", None)
        if callable(stats):
            fig.drops += int(getattr(stats(), "drops", 0))


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="per variant and rate")
    ap.add_argument("--block", type=float, default=10.0, help="length of one alternating block")
    ap.add_argument("--rates", type=float, nargs="+", default=[1000.0, 2000.0])
    ap.add_argument("--hardware", default=None,
                    help="hardware.kind (default: the config's, the CAN driver on a SimulatedMill)")
    ap.add_argument("--writer", choices=["process", "thread"], default=None,
                    help="log.writer (default: the config's)")
    ap.add_argument("--opcua", action="store_true",
                    help="add the variant with the OPC UA server and a hostile client")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="extra config overrides for agc-run (e.g. loop.spin=2e-4)")
    args = ap.parse_args()
    sets = list(args.sets) + ([f"log.writer={args.writer}"] if args.writer else []) \
        + ([f"hardware.kind={args.hardware}"] if args.hardware else [])

    base = load([], ["loop.clock=realtime", *sets])
    report = rt.apply(base.loop.rt)  # the same setup for both variants, once
    facts = rt.describe()
    print(f"kernel {facts['kernel']} ({facts['preempt']}), Python {facts['python']}, "
          f"{os.cpu_count()} CPUs; loop thread {facts['policy']} on CPUs {facts['cpus']}; "
          f"gc {facts['gc']}")
    print("rt setup: " + "; ".join(report.applied))
    for line in report.refused:
        print(f"rt setup refused: {line}")
    print(f"agc-run: hardware {base.kind('hardware')}, controller {base.kind('controller')}, "
          f"log {base.log.get('writer', '?')} writer, spin {base.loop.spin * 1e6:.0f} us; "
          f"{args.seconds:g} s per variant in {args.block:g} s blocks\n")

    tmp = Path(tempfile.mkdtemp(prefix="agc-bench-"))
    results: dict[float, dict[str, Figures]] = {}
    for rate in args.rates:
        figs = {"bare": Figures(), "agc-run": Figures()}
        if args.opcua:
            figs["+opcua"] = Figures()
        results[rate] = figs
        done = 0.0
        k = 0
        while done < args.seconds - 1e-9:
            block = min(args.block, args.seconds - done)
            names = list(figs)
            order = names if k % 2 == 0 else names[::-1]
            for name in order:
                if name == "bare":
                    bare_block(rate, base.loop.spin, block, figs[name])
                else:
                    loop_block(rate, block, figs[name], sets, tmp / "ctl.sock", tmp / "logs",
                               free_port() if name == "+opcua" else None)
            done += block
            k += 1
        print(f"{rate:g} Hz"
              f"            wall   cycles   lateness [us]: p50     p99    p99.9      max   "
              f"missed              compute busy p99 [us]  CPU %")
        for name, fig in figs.items():
            print(fig.row(name))
        loop, bare = figs["agc-run"], figs["bare"]
        lp, bp = loop.late.percentile(99) or 0.0, bare.late.percentile(99) or 0.0
        l50 = loop.late.percentile(50) or 0.0
        miss_ratio = loop.missed / max(bare.missed, 1)
        p99_ratio = lp / bp if bp else float("inf")
        print(f"  agc-run / bare: missed x{miss_ratio:.2f}, p99 lateness x{p99_ratio:.2f}; "
              f"trips {loop.trips}, log drops {loop.drops}")
        if "+opcua" in figs:
            op = figs["+opcua"]
            o99 = op.late.percentile(99) or 0.0
            o999, l999 = op.late.percentile(99.9) or 0.0, loop.late.percentile(99.9) or 0.0
            print(f"  +opcua / agc-run: missed x{op.missed / max(loop.missed, 1):.2f}, p99 "
                  f"lateness x{o99 / lp if lp else float('inf'):.2f}, p99.9 x"
                  f"{o999 / l999 if l999 else float('inf'):.2f}, busy p99 x"
                  f"{(op.busy.percentile(99) or 0) / (loop.busy.percentile(99) or 1):.2f}; "
                  f"trips {op.trips}; load: {'; '.join(op.notes)}")
        if rate == 1000.0:
            verdict = [("p50 lateness < 5 us", l50 < 5e-6), ("missed <= 1.5 x bare", miss_ratio <= 1.5),
                       ("p99 lateness <= 1.5 x bare", p99_ratio <= 1.5)]
            print("  targets: " + ", ".join(f"{n}: {'yes' if ok else 'NO'}" for n, ok in verdict))
        print()
    report.close()


if __name__ == "__main__":
    main()
