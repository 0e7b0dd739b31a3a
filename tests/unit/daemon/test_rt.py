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



#: in a child process (this one must stay ordinary): a thread started before the scheduling step
#: (as the log writer's), one started after it (as bring-up's heartbeat), then the rest of the
#: setup without the priority; each thread's [policy, priority]
SCHEDULE = """
import json, os, threading
from agc_rt.config import RtConfig
from agc_rt.daemon import rt
stop = threading.Event()
pol = lambda tid: [os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority]
before = threading.Thread(target=stop.wait); before.start()
early = rt.schedule(RtConfig(priority=7))
after = threading.Thread(target=stop.wait); after.start()
rest = rt.apply(RtConfig(priority=9, cpus=None, mlockall=False, gc="default",
                         switch_interval=2e-4, timer_slack_ns=None, cpu_dma_latency=False),
                scheduling=False)
print(json.dumps({"early": early.applied, "refused": early.refused, "rest": rest.applied,
                  "loop": pol(0), "before": pol(before.native_id), "after": pol(after.native_id)}))
stop.set()
"""


def test_the_priority_taken_before_bring_up_is_inherited_by_the_threads_it_starts() -> None:
    import json

    out = subprocess.run([sys.executable, "-c", SCHEDULE], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    if r["refused"]:
        pytest.skip(f"SCHED_FIFO refused here: {r['refused']}")
    assert r["early"] == ["scheduling: SCHED_FIFO 7"]
    assert r["loop"] == r["after"] == [os.SCHED_FIFO, 7]  # the later apply left the priority
    assert r["before"] == [os.SCHED_OTHER, 0]
    assert r["rest"] == ["GIL switch interval: 200 us"]
