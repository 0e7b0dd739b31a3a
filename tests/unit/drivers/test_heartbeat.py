"""The heartbeat consumer's per-cycle question (any node lost?) against its full answer."""

from __future__ import annotations

import math

from drivers.canopen.heartbeat import HeartbeatMonitor
from drivers.canopen.nmt import NmtState


def test_any_lost_is_true_exactly_when_lost_names_a_node() -> None:
    mon = HeartbeatMonitor({5: 0.03, 6: 0.1, 7: 0.1})
    mon.arm(0.0)
    answers = []
    for k in range(400):  # node 6 falls silent at 0.2 s, node 7 resets at 0.3 s
        t = k * 1e-3
        if k % 10 == 0:
            mon.seen(5, NmtState.OPERATIONAL, t)
            if t < 0.2:
                mon.seen(6, NmtState.OPERATIONAL, t)
            mon.seen(7, NmtState.BOOT_UP if k == 300 else NmtState.OPERATIONAL, t)
        answers.append((mon.any_lost(t), mon.lost(t)))
    assert all(any_lost == bool(lost) for any_lost, lost in answers)
    # node 6, last heard at 0.19 s, is lost once its 100 ms are over; node 7 when it resets
    assert answers[290] == (False, []) and answers[291] == (True, [6])
    assert answers[299] == (True, [6]) and answers[300] == (True, [6, 7]) == answers[399]
    assert math.isclose(mon.last[6], 0.19)
