"""Real-time setup: refused steps are reported and never raise; pinning moves the helpers off.

Scheduling policy and mlockall are not applied here (the test process must stay ordinary)."""

from __future__ import annotations

import gc
import os
import subprocess
import sys

import pytest

from agc_rt.config import RtConfig
from agc_rt.daemon import rt

NOTHING = dict(priority=None, cpus=None, mlockall=False, gc="default", switch_interval=None,
               timer_slack_ns=None, cpu_dma_latency=False)


def test_a_refused_step_is_reported_and_the_rest_applies() -> None:
    before = sys.getswitchinterval()
    try:
        report = rt.apply(RtConfig(**{**NOTHING, "cpus": (4096,), "switch_interval": 2e-4}))
    finally:
        sys.setswitchinterval(before)
    assert len(report.refused) == 1 and report.refused[0].startswith("affinity: ")
    assert report.applied == ["GIL switch interval: 200 us"]


def test_disabled_does_nothing() -> None:
    report = rt.apply(RtConfig(enabled=False))
    assert report.applied == [] and report.refused == []


def test_gc_freeze_moves_the_heap_to_the_permanent_generation() -> None:
    try:
        report = rt.apply(RtConfig(**{**NOTHING, "gc": "freeze"}))
        assert report.applied[0].startswith("gc: ") and gc.get_freeze_count() > 1000
        assert gc.isenabled()
    finally:
        gc.unfreeze()


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_pinning_the_loop_moves_child_processes_to_the_other_cpus() -> None:
    allowed = sorted(os.sched_getaffinity(0))
    loop_cpu = allowed[-1]
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)
    try:
        report = rt.apply(RtConfig(**{**NOTHING, "cpus": (loop_cpu,)}))
        assert os.sched_getaffinity(0) == {loop_cpu}
        assert loop_cpu not in os.sched_getaffinity(child.pid)
        assert "helper threads/processes moved" in report.applied[0]
    finally:
        os.sched_setaffinity(0, set(allowed))
        child.communicate(b"")


def test_describe_names_kernel_and_policy() -> None:
    facts = rt.describe()
    assert facts["policy"].startswith("SCHED_") and facts["kernel"]
