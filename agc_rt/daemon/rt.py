"""Real-time process setup on the loop thread (docs/daemon.md): the scheduling priority just
before bring-up (:func:`schedule`), the rest once after it (:func:`apply`).

Each step is optional and independent: SCHED_FIFO priority, CPU affinity, ``mlockall``, timer
slack, ``/dev/cpu_dma_latency``, the GIL switch interval and the garbage collector. A step the OS
refuses (no CAP_SYS_NICE, no memlock limit, not Linux) is reported as a warning and the daemon
goes on: a slower loop is better than none, and the benchmark and the per-cycle log show the cost.

Scheduling calls use pid 0, which on Linux means the calling *thread*: threads started before
this (the log writer, the control socket's and OPC UA servers) keep the normal policy, threads
started after inherit it. That is why the priority comes before bring-up: the threads it starts
keep the bus's timing (the master's heartbeat and its SYNC where no kernel timer sends them, an
in-process simulated mill), and at the default policy a busy host starves them while the loop
runs on, until the drive's heartbeat consumer (0x1016) stops the drive. With ``cpus``
set, the loop thread is pinned there and the process's other threads and child processes are
moved to the remaining CPUs, so the loop's CPU is its own.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import platform
import struct
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable

from agc_rt.config import RtConfig

_MCL_CURRENT, _MCL_FUTURE = 1, 2
_PR_SET_TIMERSLACK = 29
_DMA_LATENCY = "/dev/cpu_dma_latency"


@dataclass
class RtReport:
    """What :func:`apply` did: ``applied`` and ``refused`` hold one line per step."""

    applied: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    keep_open: list[IO[bytes]] = field(default_factory=list)  #: fds that must stay open

    def close(self) -> None:
        for f in self.keep_open:
            try:
                f.close()
            except OSError:
                pass
        self.keep_open.clear()


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


def _step(report: RtReport, what: str, action: Callable[[], str | None]) -> None:
    try:
        detail = action()
    except (OSError, AttributeError, ValueError, PermissionError) as err:
        text = getattr(err, "strerror", None) or str(err)
        report.refused.append(f"{what}: {text}")
        return
    report.applied.append(f"{what}{': ' + detail if detail else ''}")


def schedule(cfg: RtConfig) -> RtReport:
    """The scheduling step alone: SCHED_FIFO ``cfg.priority`` for the calling thread and the
    threads it starts from now on (see the module docstring). Never raises."""
    report = RtReport()
    if cfg.enabled and cfg.priority is not None:
        priority = cfg.priority

        def fifo() -> str:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return f"SCHED_FIFO {priority}"
        _step(report, "scheduling", fifo)
    return report


def apply(cfg: RtConfig, scheduling: bool = True) -> RtReport:
    """Apply the real-time setup to the calling thread and process (``scheduling=False``: all
    but the priority, which :func:`schedule` took before bring-up). Never raises."""
    report = schedule(cfg) if scheduling else RtReport()
    if not cfg.enabled:
        return report
    libc = _libc()

    if cfg.mlockall:
        def lock() -> str:
            if libc is None or libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
                errno = ctypes.get_errno() if libc is not None else 0
                raise OSError(errno, os.strerror(errno) if errno else "no libc")
            return "current and future pages"
        _step(report, "mlockall", lock)

    if cfg.cpus is not None:
        def pin() -> str:
            cpus = set(cfg.cpus or ())
            others = set(os.sched_getaffinity(0)) - cpus
            os.sched_setaffinity(0, cpus)
            moved = move_helpers(others) if others else 0
            return f"CPUs {sorted(cpus)}" + (f"; {moved} helper threads/processes moved to "
                                             f"CPUs {sorted(others)}" if moved else "")
        _step(report, "affinity", pin)

    if cfg.timer_slack_ns is not None:
        def slack() -> str:
            if libc is None or libc.prctl(_PR_SET_TIMERSLACK, cfg.timer_slack_ns, 0, 0, 0) != 0:
                errno = ctypes.get_errno() if libc is not None else 0
                raise OSError(errno, os.strerror(errno) if errno else "no libc")
            return f"{cfg.timer_slack_ns} ns"
        _step(report, "timer slack", slack)

    if cfg.cpu_dma_latency:
        def dma() -> str:
            f = open(_DMA_LATENCY, "wb", buffering=0)  # noqa: SIM115 - held open on purpose
            f.write(struct.pack("i", 0))
            report.keep_open.append(f)
            return "0 us (deep C-states off while running)"
        _step(report, "cpu_dma_latency", dma)

    if cfg.switch_interval is not None:
        def switch() -> str:
            sys.setswitchinterval(cfg.switch_interval)
            return f"{sys.getswitchinterval() * 1e6:.0f} us"
        _step(report, "GIL switch interval", switch)

    if cfg.gc != "default":
        def freeze() -> str:
            gc.collect()
            gc.freeze()
            if cfg.gc == "manual":
                gc.disable()
                return f"{gc.get_freeze_count()} objects frozen; automatic collection off"
            return f"{gc.get_freeze_count()} objects frozen"
        _step(report, "gc", freeze)
    return report


def move_helpers(cpus: set[int]) -> int:
    """Move this process's other threads and its child processes (the log writer) to ``cpus``,
    so the loop's CPU is its own. Returns how many were moved; tasks that vanished are skipped."""
    me = threading.get_native_id()
    tasks: list[int] = []
    try:
        own = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return 0
    for tid in own:
        if tid != me:
            tasks.append(tid)
        try:
            children = Path(f"/proc/self/task/{tid}/children").read_text().split()
        except OSError:
            continue
        for child in children:
            try:
                tasks += [int(t) for t in os.listdir(f"/proc/{child}/task")]
            except OSError:
                continue
    moved = 0
    for tid in tasks:
        try:
            os.sched_setaffinity(tid, cpus)
            moved += 1
        except OSError:
            pass
    return moved


def describe() -> dict[str, str]:
    """Kernel and scheduling facts of the calling thread, for logs and benchmarks."""
    policy = "unknown"
    try:
        pol = os.sched_getscheduler(0)
        names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
        policy = names.get(pol, str(pol))
        if pol in (os.SCHED_FIFO, os.SCHED_RR):
            policy += f" {os.sched_getparam(0).sched_priority}"
    except (OSError, AttributeError):
        pass
    try:
        cpus = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    except (OSError, AttributeError):
        cpus = "?"
    version = platform.version()
    preempt = next((w for w in ("PREEMPT_RT", "PREEMPT_DYNAMIC", "PREEMPT") if w in version), "none")
    return {"kernel": platform.release(), "preempt": preempt, "policy": policy, "cpus": cpus,
            "python": platform.python_version(), "gc": "disabled" if not gc.isenabled() else
            f"enabled, {gc.get_freeze_count()} frozen"}
