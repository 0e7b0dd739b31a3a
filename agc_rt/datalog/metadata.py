"""The ``run`` metadata a log carries: who wrote it, from which source, with which config.

Kept out of the sink: the sink records what it is given; the ``sink: mcap`` plugin
(:mod:`agc_rt.datalog.plugin`) asks for the source's ``git describe`` once per run.
"""

from __future__ import annotations

import datetime
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import agc_rt
from agc_rt.datalog.logfile import EPOCH_KEY


def base_metadata(writer: str) -> dict[str, str]:
    """What every log records about the process that wrote it: version, host, Python, pid,
    writer and the wall-clock start (no subprocess, no config)."""
    now_ns = time.time_ns()
    now = now_ns / 1e9
    return {
        "agc_rt_version": agc_rt.__version__,
        "host": socket.gethostname(),
        "python": sys.version.split()[0],
        "pid": str(os.getpid()),
        "writer": writer,
        "started_unix": repr(now),
        EPOCH_KEY: str(now_ns),
        "started_utc": datetime.datetime.fromtimestamp(now, datetime.timezone.utc)
        .isoformat(timespec="milliseconds"),
    }


def run_metadata(cfg: Any | None, writer: str) -> dict[str, str]:
    """The ``run`` metadata: version, git describe, host, seed, clock, wall-clock start."""
    meta = base_metadata(writer)
    meta = {"agc_rt_version": meta.pop("agc_rt_version"), "git_describe": git_describe(), **meta}
    if cfg is not None:
        meta.update({
            "seed": str(cfg.run.seed),
            "clock": cfg.loop.clock,
            "rate_hz": repr(cfg.loop.rate_hz),
            "controller": str(cfg.controller.get("kind", "")),
            "hardware": str(cfg.hardware.get("kind", "")),
            "scenario": cfg.scenario.name,
        })
    return meta


def git_describe() -> str:
    """``git describe --always --dirty`` of the checkout agc_rt runs from, or ``unknown``."""
    from agc_rt.console import source_describe

    return source_describe() or "unknown"
