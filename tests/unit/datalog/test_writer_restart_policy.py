"""A writer restarted under a running loop starts below it: the restart thread is made by the
loop thread and inherits its SCHED_FIFO, which a child it starts would inherit too (measured:
the new writer began at SCHED_FIFO, importing at the loop's priority)."""

from __future__ import annotations

import os
import threading

import pytest

from agc_rt.datalog.mcap_sink import _below_the_loop


def test_the_restart_thread_leaves_the_loops_real_time_policy() -> None:
    seen: dict[str, int] = {}

    def as_the_loop_made_it() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        except OSError as err:
            seen["skip"] = err.errno
            return
        seen["before"] = os.sched_getscheduler(0)
        _below_the_loop()
        seen["after"] = os.sched_getscheduler(0)

    t = threading.Thread(target=as_the_loop_made_it)
    t.start()
    t.join(10)
    if "skip" in seen:
        pytest.skip(f"no SCHED_FIFO here (errno {seen['skip']}): nothing to lower")
    assert seen == {"before": os.SCHED_FIFO, "after": os.SCHED_OTHER}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the test's own thread was never changed
