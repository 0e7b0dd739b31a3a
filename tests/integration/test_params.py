"""Parameters at run time: set between cycles on the simulated mill, validated like the config,
refused with a reason when unsafe (changing nothing), handed over bumplessly, logged, and replayed
bit for bit together with a controller switch made while active. Lockstep; nothing sleeps."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import pytest

from agc_rt.daemon import service as daemon
from agc_rt.bringup import Assembly
from agc_rt.config import AppConfig
from agc_rt.datalog.reader import LogScan, decode_event
from agc_rt.daemon.operator import Operator
from agc_rt.replay import replay
from agc_rt.types import CycleRecord

#: (seq after which the request is made, request)
PLAN: list[tuple[int, dict[str, Any]]] = [
    (300, {"cmd": "set", "name": "controller.kp", "value": 4.0e4}),
    (300, {"cmd": "set", "name": "controller.ki", "value": 2.0e6}),
    (600, {"cmd": "move", "x": 0.08226, "duration": 0.3}),
    (1100, {"cmd": "controller", "kind": "arc_lugre"}),
    (1400, {"cmd": "set", "name": "controller.kp_flow", "value": 300.0}),
    (1400, {"cmd": "set", "name": "limits.omega_max", "value": 250.0}),
]
#: requests refused when made (seq 650: the set-point is moving), with the reason
REFUSED: list[tuple[int, dict[str, Any], str]] = [
    (200, {"cmd": "set", "name": "controller.friction_ff", "value": 1.0},
     "'controller.friction_ff' cannot be set at run time (settable now: controller.wc"),
    (200, {"cmd": "set", "name": "controller.kp", "value": -5.0},
     "controller.kp: must be >= 0, got -5.0"),
    (200, {"cmd": "set", "name": "controller.kp", "value": float("inf")},
     "bad request: set.value must be a finite number"),
    # within the config's ranges, but the law overflows (kp, ki ~ 1e308): the dry run catches
    # it before the drive sees a NaN
    (200, {"cmd": "set", "name": "controller.wc", "value": 1.0e308},
     "controller.wc = 1e+308 refused: the controller's next command would be nan rad/s"),
    # a typo's factor (an extra zero) from the value in force: refused, where 4x is taken
    # (PLAN: kp_flow 250 -> 300 after the switch); a derived value (kp from wc) has no scale
    (200, {"cmd": "set", "name": "controller.wc", "value": 400.0},
     "controller.wc = 400 refused: a step of more than 4x from the value in force (40) in one "
     "request (control.param_step_max); change it in steps"),
    (200, {"cmd": "set", "name": "controller.wc", "value": 4.0},
     "controller.wc = 4 refused: a step of more than 4x from the value in force (40)"),
    (200, {"cmd": "set", "name": "controller.wc", "value": -40.0}, "controller.wc: must be > 0"),
    (200, {"cmd": "set", "name": "safety.x_max", "value": 0.080},
     "safety.x_max = 0.08 refused: the set-point 82.0600 mm would be outside the allowed range"),
    (200, {"cmd": "set", "name": "safety.p_max", "value": 1.0e5},
     "above the new pressure limit"),
    (200, {"cmd": "set", "name": "limits.omega_max", "value": 400.0},
     "must stay below the overspeed limit safety.omega_max 330 rad/s"),
    (200, {"cmd": "set", "name": "limits.slew_max", "value": 0.0},
     "limits.slew_max: must be > 0, got 0.0"),
    (650, {"cmd": "set", "name": "controller.kp", "value": 3.0e4},
     "cannot set controller.kp while the set-point is moving; wait, or send hold"),
    (650, {"cmd": "controller", "kind": "fuzzy_imc"},
     "cannot change the controller while the set-point is moving"),
]


def snapshot(op: Operator) -> tuple[Any, ...]:
    lp = op.loop
    return (lp.controller, lp.controller_kind, lp.ctrl_state, lp.limits, lp.safety,
            lp.setpoint.move, op.params.all() if op.params else None)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from agc_rt.config import load

    path = tmp_path_factory.mktemp("params") / "run.mcap"
    cfg: AppConfig = load([], ["loop.clock=lockstep", "hardware.kind=sim", "loop.duration=1.8",
                               "loop.status_every=0", "controller.kind=pid", "log.writer=thread"])
    box: dict[str, Operator] = {}
    got: dict[str, Any] = {"replies": [], "refused": [], "records": []}

    def on_tick(rec: CycleRecord) -> None:
        got["records"].append(rec)
        op = box["op"]
        for seq, req, why in REFUSED:
            if seq == rec.tick.seq:
                before = snapshot(op)
                got["refused"].append((req, why, op.handle(req), before, snapshot(op)))
        for seq, req in PLAN:
            if seq == rec.tick.seq:
                got["replies"].append((seq, req, op.handle(req, by="test")))

    def assembled(parts: Assembly, op: Operator) -> None:
        box["op"] = op

    got["outcome"] = daemon.serve(cfg, log_path=path, out=None, on_tick=on_tick,
                                  on_assembled=assembled)
    got["path"] = path
    return got


def test_each_change_is_applied_and_logged(run: dict[str, Any]) -> None:
    for seq, req, reply in run["replies"]:
        assert reply["ok"], (seq, req, reply)
    assert run["outcome"].result.trips == []
    with LogScan(run["path"]) as scan:
        events = [decode_event(m.data) for m in scan.messages()
                  if scan.topic(m.channel_id) == "/agc/events"]
    params = [e for e in events if e.kind == "param"]
    assert [(e.fields["name"], e.fields["value"], e.fields["seq"], e.fields["by"]) for e in params] \
        == [("controller.kp", 4.0e4, 300, "test"), ("controller.ki", 2.0e6, 300, "test"),
            ("controller.kp_flow", 300.0, 1400, "test"), ("limits.omega_max", 250.0, 1400, "test")]
    assert params[0].fields["old"] is None  # PID kp was derived from wc
    assert params[3].fields["old"] == 300.0
    (switch,) = [e for e in events if e.kind == "controller"]
    assert switch.fields["controller"] == "arc_lugre" and switch.fields["seq"] == 1100
    assert switch.fields["active"] is True
    requests = [e for e in events if e.kind == "request"]
    assert len(requests) == len(PLAN) and all(e.fields["by"] == "test" for e in requests)


def test_unsafe_or_invalid_changes_are_refused_with_the_reason_and_change_nothing(
        run: dict[str, Any]) -> None:
    assert len(run["refused"]) == len(REFUSED)
    for req, why, reply, before, after in run["refused"]:
        assert not reply["ok"], req
        assert why in reply["error"], (req, reply["error"])
        assert before == after, f"{req} changed the loop"


def test_gain_changes_and_the_switch_are_bumpless(run: dict[str, Any]) -> None:
    recs = {r.tick.seq: r for r in run["records"]}
    # the command of the first cycle with the doubled PID gains continues the old one: the
    # integral is rescaled (without it the jump would be (kp' - kp) e + (ki' - ki) I)
    jump = abs(recs[301].applied.omega - recs[300].applied.omega)
    steady = max(abs(recs[k + 1].applied.omega - recs[k].applied.omega) for k in range(250, 300))
    assert jump <= 3 * steady + 1e-3, (jump, steady)
    # a controller switch while holding: the new law starts from the measured state and the
    # old command fades into the new one: the first command is the last one (to rounding)...
    assert recs[1101].diag.keys() != recs[1099].diag.keys()  # arc_lugre's internals now
    assert recs[1101].applied.omega == pytest.approx(recs[1100].applied.omega, abs=1e-12)
    # ...and the cylinder, still settling from the move under PID, only gets closer to the hold
    hold = recs[1100].ref.x
    at_switch = abs(recs[1100].meas.x_true - hold)
    assert max(abs(recs[k].meas.x_true - hold) for k in range(1101, 1400)) <= at_switch + 1e-7
    assert max(abs(recs[k].meas.x_true - hold) for k in range(1300, 1800)) < 0.2e-6


def test_a_log_with_changes_and_a_switch_replays_bit_for_bit(run: dict[str, Any]) -> None:
    r = replay([run["path"]])
    assert r.damage == [], r.damage
    assert r.comparison.cycles == 1800
    assert r.comparison.bit_exact, r.text()
    assert r.comparison.diag_equal == 1800  # the switched-to law's internals too (log layout)


def test_replay_without_the_changes_differs_from_the_first_change_on(run: dict[str, Any],
                                                                     monkeypatch: Any) -> None:
    """The control experiment: the same replay with the logged changes left out."""
    from agc_rt import replay as replay_mod

    monkeypatch.setattr(replay_mod, "runtime_changes", lambda paths: {})
    r = replay_mod.replay([run["path"]])
    assert not r.comparison.bit_exact
    assert r.comparison.first_mismatch_seq == 301


def test_a_logged_change_larger_than_the_step_limit_replays(tmp_path: Path,
                                                            monkeypatch: Any) -> None:
    """A log from before control.param_step_max (or made with it off) holds a 10x change; the
    replay makes it again, though today's default would refuse it as a request."""
    from agc_rt.config import load
    from agc_rt.daemon import params as params_mod

    path = tmp_path / "big-step.mcap"
    cfg = load([], ["loop.clock=lockstep", "hardware.kind=sim", "loop.duration=0.6",
                    "loop.status_every=0", "controller.kind=pid", "log.writer=thread",
                    "control.param_step_max=null"])
    box: dict[str, Operator] = {}

    def on_tick(rec: CycleRecord) -> None:
        if rec.tick.seq == 200:
            assert box["op"].handle({"cmd": "set", "name": "controller.wc", "value": 400.0})["ok"]

    daemon.serve(cfg, log_path=path, out=None, on_tick=on_tick,
                 on_assembled=lambda parts, op: box.__setitem__("op", op))
    real_init = params_mod.RuntimeParams.__init__

    def as_an_old_log(self: Any, loop: Any, cfg: AppConfig) -> None:
        real_init(self, loop, cfg)
        self.step_max = 4.0  # what an old log's config (no such key) resolves to today

    monkeypatch.setattr(params_mod.RuntimeParams, "__init__", as_an_old_log)
    r = replay([path])
    assert r.damage == [], r.damage
    assert r.comparison.cycles == 600 and r.comparison.bit_exact, r.text()


def test_a_replay_with_another_controller_says_the_changes_were_not_applied(
        run: dict[str, Any]) -> None:
    r = replay([run["path"]], controller="fuzzy_imc")
    assert any("run-time change(s) in the log not applied" in d for d in r.damage)


def test_agc_ctl_get_and_set_over_the_socket(cfg_factory: Callable[..., AppConfig],
                                              tmp_path: Path) -> None:
    from tests.integration.test_control_socket import Daemon, ctl, daemon_cfg

    sock = tmp_path / "ctl" / "agc.sock"
    with Daemon(daemon_cfg(cfg_factory, sock)):
        code, out, err = ctl(sock, "get")
        assert code == 0, err
        assert "controller.wc" in out and "controller.kp                derived" in out
        assert "safety.x_max                 0.1" in out
        code, out, err = ctl(sock, "set", "controller.wc", "50")
        assert code == 0 and out.startswith("controller.wc = 50 from the next cycle"), err
        code, out, _ = ctl(sock, "get", "controller.wc")
        assert code == 0 and out.strip() == "50"
        code, _, err = ctl(sock, "set", "safety.x_min", "0.09")
        assert code == 1 and "refused: safety.x_min = 0.09 refused: the set-point" in err
        code, out, err = ctl(sock, "set", "controller.wc=60")  # agc-run's --set form
        assert code == 0 and out.startswith("controller.wc = 60 from the next cycle"), err
        code, out, err = ctl(sock, "set", "safety.x_min", "-0.001")  # a value, not an option
        assert code == 0 and out.startswith("safety.x_min = -0.001 from the next cycle"), err
        code, _, err = ctl(sock, "get", "controller.k1")
        assert code == 1 and "'controller.k1' cannot be set at run time" in err
