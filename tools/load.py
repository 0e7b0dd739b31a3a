"""Host load: N busy processes at normal priority, and optionally K agc-run daemons, for
reproducing what a loaded host does to the real-time tests and to a running daemon.

    .venv/bin/python tools/load.py --procs 8 --seconds 300 &     # load average ~8 on any host
    .venv/bin/python tools/load.py --procs 6 --daemons 3 --seconds 300 &   # a busy test host
    .venv/bin/python -m pytest -q -m realtime                      # beside it

Each process spins on arithmetic (``--kind cpu``) or alternates short bursts with short sleeps
(``--kind bursty``: many wake-ups a second, like a test suite's workers and their subprocesses,
which the scheduler treats differently from a pure spinner). All run at SCHED_OTHER nice 0 unless
``--nice`` says otherwise: ordinary work, which a SCHED_FIFO task must always preempt.
``--daemons K`` starts K ``agc-run`` daemons on the embedded default (the simulated mill in real
time at 1 kHz, no log, no control socket), each with its loop thread at SCHED_FIFO 50 as shipped
(``loop.rt``): what the parallel suite's real-time daemon tests and an engineer's trial run put
on a shared host, and what no SCHED_OTHER load can imitate (a SCHED_FIFO task is preempted only
by a higher real-time priority). They are restarted when they end.
It prints the load average at the start and every ``--report`` seconds, and stops its
processes on SIGINT/SIGTERM or after ``--seconds``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: a daemon on the embedded default, as a test worker or a user's trial runs it
DAEMON = [sys.executable, "-c", "from agc_rt.cli import agc_run_main; agc_run_main()", "--no-log",
          "--set", "control.enabled=false", "--set", "loop.status_every=0", "--duration", "60"]


def _spin(kind: str, until: float, nice: int) -> None:
    if nice:
        os.nice(nice)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    x = 0
    while time.monotonic() < until:
        if kind == "cpu":
            for i in range(100_000):
                x += i * i
        else:  # bursty: ~2 ms of work, then ~0.5 ms asleep
            end = time.monotonic() + 0.002
            while time.monotonic() < end:
                x += 1
            time.sleep(0.0005)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--procs", type=int, default=os.cpu_count() or 2,
                    help="busy processes (default: one per CPU)")
    ap.add_argument("--seconds", type=float, default=60.0, help="how long (default 60)")
    ap.add_argument("--kind", choices=["cpu", "bursty"], default="cpu")
    ap.add_argument("--nice", type=int, default=0, help="nice value of the busy processes")
    ap.add_argument("--daemons", type=int, default=0,
                    help="agc-run daemons on the embedded default beside them (default 0)")
    ap.add_argument("--report", type=float, default=30.0, help="load average every N s (0: off)")
    args = ap.parse_args(argv)
    if args.procs < 0 or args.daemons < 0 or not args.seconds > 0:
        ap.error("--procs and --daemons must be >= 0 and --seconds > 0")
    until = time.monotonic() + args.seconds
    procs = [mp.Process(target=_spin, args=(args.kind, until, args.nice), daemon=True)
             for _ in range(args.procs)]
    for p in procs:
        p.start()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def daemon() -> subprocess.Popen[bytes]:
        return subprocess.Popen(DAEMON, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)

    daemons = [daemon() for _ in range(args.daemons)]
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"load: {args.procs} {args.kind} processes (nice {args.nice}), {args.daemons} agc-run "
          f"daemons, for {args.seconds:g} s; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    next_report = time.monotonic() + args.report
    while not stopping and time.monotonic() < until:
        time.sleep(0.2)
        daemons = [d if d.poll() is None else daemon() for d in daemons]
        if args.report and time.monotonic() >= next_report:
            next_report += args.report
            print(f"load: load average {' '.join(f'{v:.1f}' for v in os.getloadavg())}", flush=True)
    for d in daemons:
        d.terminate()
    for p in procs:
        p.terminate()
    for d in daemons:
        try:
            d.wait(10.0)
        except subprocess.TimeoutExpired:
            d.kill()
    for p in procs:
        p.join(5.0)
    print(f"load: stopped; load average {os.getloadavg()[0]:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
