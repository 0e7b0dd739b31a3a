"""After a fault clears, the operator's ``reset`` then ``start`` (through the same
:class:`agc_rt.daemon.operator.Operator` the control socket uses) bring the CAN mill back to control:
no second trip, the drive stays OPERATION ENABLED, and the piston holds the measured position.

Found by the soak (tools/soak.py): a restart tripped again at once (``drive_not_enabled``)
because the RPDO written by the last disabled cycle was applied after the SDO enable; and a
sensor fault could never be reset because the simulated sensor nodes did not send the CiA 301
error-reset EMCY when the condition cleared.
"""

from __future__ import annotations

from typing import Any, Callable

import pytest

from agc_rt import bringup
from agc_rt.config import AppConfig
from agc_rt.cycle.lifecycle import State
from agc_rt.daemon import service as daemon
from agc_rt.daemon.operator import Operator
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.types import DriveState, Verdict
from sim_backend.mill import SimulatedMill
from tests.hil.test_faults import SETS

K_FAULT, K_CLEAR, K_RESET, N = 100, 200, 300, 800

FAULTS: list[tuple[str, Callable[[SimulatedMill], Any], str]] = [
    ("encoder TPDO corrupt", lambda m: m.corrupt("encoder", "truncate"), "stale_limit"),
    ("drive fault + EMCY", lambda m: m.drive_fault(0x2310), "emcy"),
    ("encoder out of range", lambda m: m.sensor_out_of_range("encoder", 0.2), "emcy"),
    ("pressure stuck", lambda m: m.sensor_stuck("pressure"), "emcy"),
    ("pressure heartbeat lost", lambda m: m.stop_heartbeat("pressure"), "heartbeat_lost"),
]


@pytest.mark.parametrize(("name", "inject", "rule"), FAULTS, ids=[f[0] for f in FAULTS])
def test_reset_and_start_after_the_fault_clears_resume_control(
        can_cfg: Callable[..., AppConfig], name: str, inject: Callable[[SimulatedMill], Any],
        rule: str) -> None:
    cfg = can_cfg(*[s for s in SETS if not s.startswith("loop.duration")],
                  f"loop.duration={N * 1e-3}", "loop.on_trip=wait")
    replies: list[dict[str, Any]] = []
    fault: list[Any] = []

    def on_tick(rec: Any) -> None:
        loop, k = parts.loop, rec.tick.seq
        mill = loop.hw.simulator  # type: ignore[attr-defined]
        if k == K_FAULT:
            fault.append(inject(mill))
        elif k == K_CLEAR:
            mill.faults.remove(fault[0])
        elif k >= K_RESET and loop.state is State.TRIPPED:
            replies.append(op.handle({"cmd": "reset"}))
        elif k >= K_RESET and loop.state is State.CONFIGURED and k % 5 == 0:
            replies.append(op.handle({"cmd": "start"}))  # a drive leaves FAULT over a few cycles

    mem = MemorySink()
    parts = bringup.assemble(cfg, sinks=[mem], on_tick=on_tick, stay_tripped=True)
    op = Operator(parts.loop, cfg.control, cfg.safety, daemon.default_v_max(cfg))
    result = parts.loop.run(cfg.loop.duration)
    assert [t.rule for t in result.trips][:1] == [rule], result.trips
    assert all(t.t < K_CLEAR * 1e-3 for t in result.trips), result.trips  # nothing after
    assert any(r["ok"] and "active" in r["message"] for r in replies), replies
    recs = mem.records
    k_start = next(r.tick.seq for r in recs if r.tick.seq > K_RESET and r.verdict is Verdict.OK)
    after = [r for r in recs if r.tick.seq > k_start]
    assert len(after) > 300 and all(r.verdict is Verdict.OK for r in after)
    assert all(r.meas.drive is DriveState.OPERATION_ENABLED for r in after)
    # holds the position it restarted at (bumpless): within 20 um at the end
    x_hold = after[0].ref.x
    assert abs(after[-1].meas.x - x_hold) < 20e-6, (after[-1].meas.x, x_hold)
