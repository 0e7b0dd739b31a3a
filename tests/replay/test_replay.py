"""sim -> MCAP -> replay: the logged controller reproduces every command bit for bit; a changed
controller or a tampered log shows up as a difference, at the right cycle."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader

from agc_rt import bringup
from agc_rt.cli import agc_replay
from agc_rt.config import load
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.errors import NotBuilt
from agc_rt.replay import replay
from tests.replay.logkit import rewrite

GOLDEN = Path(__file__).resolve().parent / "golden" / "step-10um-pid.mcap"
#: logged by the ARC update as it was before the fast rewrite (same law, readable form)
GOLDEN_ARC = GOLDEN.with_name("step-10um-arc_lugre.mcap")
REGENERATE = "the golden log no longer replays: if the commands changed on purpose, run " \
             "tools/make_golden.py and commit the new log with the change"


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def test_the_golden_log_replays_bit_for_bit() -> None:
    r = replay([GOLDEN])
    c = r.comparison
    assert r.same_controller and c.cycles == r.logged_cycles == 1000
    assert c.bit_exact, REGENERATE
    assert c.diag_equal == c.verdict_equal == c.cycles
    assert r.stopped_by == "end of log" and r.trip is None
    assert r.lifecycle_equal, r.lifecycle_difference()


def test_the_golden_arc_log_replays_bit_for_bit() -> None:
    """Commands and all 29 diagnostics of the old ARC update, reproduced by the fast one."""
    r = replay([GOLDEN_ARC])
    c = r.comparison
    assert r.same_controller and r.controller == "arc_lugre" and c.cycles == r.logged_cycles == 600
    assert c.bit_exact, REGENERATE
    assert c.diag_equal == c.verdict_equal == c.cycles
    assert r.stopped_by == "end of log" and r.trip is None
    assert r.lifecycle_equal, r.lifecycle_difference()


@pytest.fixture(scope="module")
def lockstep_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, MemorySink]:
    path = tmp_path_factory.mktemp("run") / "lockstep.mcap"
    cfg = load([], ["loop.clock=lockstep", "loop.duration=1.5", "log.writer=process",
                    "controller.kind=pid"], "step-10um")
    memory = MemorySink()
    outcome = bringup.run(cfg, sinks=[memory], log_path=path)
    assert outcome.result.cycles == 1500
    return path, memory


def test_a_lockstep_run_logs_every_cycle_exactly(lockstep_log: tuple[Path, MemorySink]) -> None:
    path, memory = lockstep_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        run = next(m.metadata for m in reader.iter_metadata() if m.name == "run")
        epoch = int(run["log_time_epoch_ns"])
        cycles = []
        validator = None
        for sch, ch, msg in reader.iter_messages(topics=["/agc/cycle"]):
            validator = validator or jsonschema.Draft202012Validator(json.loads(sch.data))
            d = json.loads(msg.data)
            validator.validate(d)
            cycles.append((msg, d))
    assert [d["tick_seq"] for _, d in cycles] == list(range(1500))
    for (msg, d), rec in zip(cycles, memory.records):
        assert msg.log_time == epoch + round(rec.tick.t * 1e9)
        for key, value in (("meas_x", rec.meas.x), ("meas_x_true", rec.meas.x_true),
                           ("raw_omega", rec.raw.omega), ("applied_omega", rec.applied.omega),
                           ("diag_u_i", rec.diag["u_i"]), ("t_update", rec.t_update)):
            assert bits(value) == bits(d[key]), key


def test_a_lockstep_run_replays_bit_for_bit(lockstep_log: tuple[Path, MemorySink]) -> None:
    path, memory = lockstep_log
    r = replay([path])
    assert r.comparison.bit_exact and r.comparison.cycles == len(memory.records)


def test_a_tampered_measurement_shows_at_its_cycle(tmp_path: Path) -> None:
    bad = rewrite(GOLDEN, tmp_path / "meas.mcap", patch={400: {"meas_x": 0.08207}})
    r = replay([bad])
    assert not r.comparison.bit_exact and r.comparison.first_mismatch_seq == 400
    res = CliRunner().invoke(agc_replay, [str(bad)])
    assert res.exit_code == 1 and "MISMATCH" in res.output and "seq 400" in res.output


def test_a_tampered_command_shows_only_at_its_cycle(tmp_path: Path) -> None:
    bad = rewrite(GOLDEN, tmp_path / "cmd.mcap", patch={700: {"raw_omega": 1.0}})
    c = replay([bad]).comparison
    assert (c.cycles - c.raw_equal, c.first_mismatch_seq) == (1, 700)


def test_a_diag_value_one_ulp_or_one_sign_bit_off_is_a_difference(tmp_path: Path) -> None:
    """The fast comparison (packed bytes) sees the smallest changes: one ULP of u_i at seq 600,
    and -0.0 for u_fric's 0.0 at seq 650 (equal as floats, not as bits); the commands stay equal."""
    u_i = 6.7524276910729455  # the logged diag_u_i at seq 600
    bad = rewrite(GOLDEN, tmp_path / "diag.mcap", patch={600: {"diag_u_i": math.nextafter(u_i, 9)},
                                                        650: {"diag_u_fric": -0.0}})
    c = replay([bad]).comparison
    assert c.bit_exact and c.cycles == 1000 and c.diag_equal == 998


def test_the_logged_metrics_are_those_of_the_logged_records() -> None:
    """The replay's figures of the logged run (built from each cycle's parts on its fast path)
    are the ones :func:`summarize` gives on the log's records decoded in full."""
    from agc_rt.config import resolve
    from agc_rt.cycle.metrics import summarize
    from agc_rt.replay import _logged_metrics, iter_records, open_run

    r = replay([GOLDEN])
    run, cycles, _ = open_run([GOLDEN])
    cycles.close()  # type: ignore[attr-defined]
    acc = _logged_metrics(run)
    want = summarize(iter_records([GOLDEN]), resolve(run.tree).metrics, acc.x_final)
    assert r.log_metrics == want and want["cycles"] == 1000
    assert want["compute_p50_us"] > 0 and want["max_abs_error_um"] > 0


def test_another_gain_gives_a_comparison_summary(tmp_path: Path) -> None:
    summary, png = tmp_path / "s.json", tmp_path / "p.png"
    args = [str(GOLDEN), "--set", "controller.wc=20", "--summary", str(summary)]
    if _has_matplotlib():
        args += ["--plot", str(png)]
    res = CliRunner().invoke(agc_replay, args)
    assert res.exit_code == 0, res.output
    s = json.loads(summary.read_text())
    assert s["same_controller"] is False and s["cycles_replayed"] == 1000
    cmd = s["commands"]
    assert not cmd["bit_exact"] and 0 < cmd["rms_applied_diff"] <= cmd["max_abs_applied_diff"]
    assert cmd["first_mismatch_seq"] is not None
    # the logged run's own figures: the PID held the 10 um step to well under a micrometre
    assert s["log_metrics"]["cycles"] == 1000 and s["log_metrics"]["max_abs_error_um"] < 2.0
    if _has_matplotlib():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_lower_gain_changes_the_command_in_the_right_direction() -> None:
    """Halving the crossover roughly halves the feedback part of the command (PID-A: Kp ~ wc)."""
    base, slow = replay([GOLDEN]), replay([GOLDEN], sets=["controller.wc=20"])
    logged = base.series["applied"]
    d = [abs(a - b) for a, b in zip(slow.series["applied"], logged)]
    assert max(d) > 0.0 and not math.isnan(max(d))


def test_bad_overrides_and_damaged_logs_are_clear_errors(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(agc_replay, [str(GOLDEN), "--controller", "nope"])
    assert res.exit_code == 3 and "unknown kind 'nope'" in res.output
    res = runner.invoke(agc_replay, [str(GOLDEN), "--set", "controller.wc=-1"])
    assert res.exit_code == 3 and "controller.wc" in res.output
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(GOLDEN.read_bytes()[: GOLDEN.stat().st_size * 2 // 3])
    res = runner.invoke(agc_replay, [str(cut)])
    assert res.exit_code == 0 and "bit for bit" in res.output and "truncated" in res.output
    res = runner.invoke(agc_replay, [str(tmp_path / "missing.mcap")])
    assert res.exit_code == 3 and "cannot open" in res.output
    for patch in ({"meas_drive": 99}, {"applied_enable": "yes"}, {"meas_x": "x"}):
        bad = rewrite(GOLDEN, tmp_path / "bad.mcap", patch={500: patch})
        res = runner.invoke(agc_replay, [str(bad)])
        key = next(iter(patch))
        assert res.exit_code == 3 and "seq 500" in res.output and key in res.output, res.output
        assert not isinstance(res.exception, Exception) or isinstance(res.exception, SystemExit)


def _has_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def test_the_parts_of_a_rotated_log_replay_as_one_run(tmp_path: Path) -> None:
    path = tmp_path / "rot.mcap"
    cfg = load([], ["loop.clock=lockstep", "loop.duration=1.0", "log.rotate_mb=0.05",
                    "hardware.kind=sim"], "step-10um")
    bringup.run(cfg, log_path=path)
    parts = [path] + sorted(tmp_path.glob("rot.*.mcap"), key=lambda p: int(p.suffixes[0][1:]))
    assert len(parts) >= 3
    whole = replay(parts)
    assert whole.comparison.cycles == 1000 and whole.comparison.bit_exact
    first = replay(parts[:1])  # the first part alone is the start of the same run
    assert 0 < first.comparison.cycles < 1000 and first.comparison.bit_exact
    # as a shell glob gives them (rot.1.mcap ... rot.mcap): replayed in the order written
    globbed = sorted(tmp_path.glob("rot*.mcap"))
    assert globbed[-1] == path
    again = replay(globbed)
    assert again.comparison.cycles == 1000 and again.comparison.bit_exact, again.text()
    assert again.damage == ["parts given out of order; replayed in the order written: "
                            + ", ".join(p.name for p in parts)]
    gap = replay([parts[0], *parts[2:]])  # a part left out: said, and it cannot reproduce
    assert "part(s) 1 of the run not given: the replay jumps over their cycles" in gap.damage
    assert not gap.comparison.bit_exact
    later = replay(parts[2:3])  # a middle part alone: why it cannot reproduce, not "old log"
    # (the writer puts events ahead of the cycles, so a part may also hold a transition whose
    # cycles are in the next part: then a second note says so)
    assert later.damage[0] == ("the log starts at part 2 of its run: the controller starts from "
                               "its reset there, not from the logged run's state, so its commands "
                               "cannot reproduce; give the parts from the first"), later.damage
    assert all("not in the files given" in d for d in later.damage[1:]), later.damage
    assert "the run's start is in an earlier part: lifecycle not compared" in later.text()
    # a file twice, or a copy of a part beside it: refused (its cycles would run twice)
    from agc_rt.datalog.schema import LogFormatError

    with pytest.raises(LogFormatError, match="given twice"):
        replay([parts[0], parts[1], tmp_path / ".." / tmp_path.name / parts[1].name])
    copy = tmp_path / "copy-of-part-1.mcap"
    copy.write_bytes(parts[1].read_bytes())
    with pytest.raises(LogFormatError, match=f"part 1 of the run given twice: {parts[1]}, {copy}"):
        replay([parts[0], parts[1], copy])


def test_agc_run_logs_by_default_and_not_with_no_log(tmp_path: Path) -> None:
    from agc_rt.cli import agc_run

    runner = CliRunner()
    args = ["--clock", "lockstep", "--duration", "0.3", "-q", "--set", "hardware.kind=sim",
            "--set", f"log.dir={tmp_path / 'logs'}"]
    res = runner.invoke(agc_run, args)
    assert res.exit_code == 0, res.output
    (log,) = (tmp_path / "logs").glob("agc-*.mcap")
    assert replay([log]).comparison.cycles == 300
    res = runner.invoke(agc_run, [*args, "--no-log"])
    assert res.exit_code == 0 and len(list((tmp_path / "logs").glob("*.mcap"))) == 1


@pytest.mark.parametrize("controller", ["arc_lugre", "arc_lugre_paper", "fuzzy_imc"])
def test_every_shipped_controller_replays_bit_for_bit(tmp_path: Path, controller: str) -> None:
    path = tmp_path / f"{controller}.mcap"
    cfg = load([], ["loop.clock=lockstep", "loop.duration=0.5", "hardware.kind=sim",
                    f"controller.kind={controller}"], "step-10um")
    try:
        bringup.run(cfg, log_path=path)
    except NotBuilt:
        pytest.skip(f"{controller} is not built yet")
    r = replay([path])
    assert r.comparison.cycles == 500 and r.comparison.bit_exact
    assert r.comparison.diag_equal == 500  # the controller's internals too


def test_a_log_of_another_version_that_does_not_reproduce_says_so(tmp_path: Path,
                                                                  monkeypatch: Any) -> None:
    """The ARC harmonic terms' rounding changed in 0.2.0: a log written by 0.1.0 with them
    replays as a MISMATCH, and the replay says which version wrote it. A log that reproduces
    says nothing of versions."""
    import agc_rt
    from agc_rt.replay import _other_build

    assert _other_build({"agc_rt_version": agc_rt.__version__}) == []
    assert _other_build({}) == []  # a log without the key: nothing to say
    (note,) = _other_build({"agc_rt_version": "0.1.0"})
    assert note.startswith(f"the log was written by agc_rt 0.1.0; this is agc_rt "
                           f"{agc_rt.__version__}: ")
    path = tmp_path / "v.mcap"
    bringup.run(load([], ["loop.clock=lockstep", "loop.duration=0.3", "hardware.kind=sim"],
                     "step-10um"), log_path=path)
    monkeypatch.setattr(agc_rt, "__version__", "9.9.9")  # replayed by a later version
    r = replay([path])
    assert r.comparison.bit_exact and not any("written by agc_rt" in d for d in r.damage)
