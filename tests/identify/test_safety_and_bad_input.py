"""agc-identify when the plant misbehaves (a drive fault, a sensor fault, an end stop nearer than
the window) and when `fit` gets logs it cannot use: one line, a defined exit code, no overlay."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from agc_rt import __version__
from agc_rt.cli import agc_run
from agc_rt.config import load_tree
from agc_rt.datalog.reader import LogScan
from agc_rt.identify.cli import main
from agc_rt.identify.sequence import IdentifyAborted, Window, run_sequence
from tests.identify.conftest import NOMINAL_SENSORS, SIM


def identify(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, list(args))
    return res.exit_code, res.stdout, res.stderr


def one_error_line(stderr: str) -> str:
    errors = [line for line in stderr.splitlines() if "error" in line]
    assert len(errors) == 1, stderr
    assert "Traceback" not in stderr
    return errors[0]


RUN = ["run", "--clock", "lockstep", "--window", "70mm", "95mm"]


def sim_sets(*more: str) -> list[str]:
    out = []
    for s in [*SIM, *more]:
        out += ["--set", s]
    return out


def test_sensor_fault_during_a_sweep_ends_safe_with_no_overlay(tmp_path: Path) -> None:
    code, _, stderr = identify(*RUN, "--experiments", "motor,sweep", "--out", str(tmp_path),
                               *sim_sets("hardware.sensor_faults=[{signal: p_a, value: nan, "
                                         "start: 1.0}]"))
    assert code == 1
    line = one_error_line(stderr)
    assert "motor trip [non_finite_measurement]" in line and "no overlay written" in line
    assert not (tmp_path / "overlay.yaml").exists()
    assert not (tmp_path / "sweep.mcap").exists()  # the sequence stopped at the trip
    # the log of the tripped experiment is whole and ends in the safe state
    code, out, _ = identify("fit", str(tmp_path / "motor.mcap"), "-o", str(tmp_path / "o.yaml"))
    assert code == 3 and not (tmp_path / "o.yaml").exists()


def test_end_stop_nearer_than_the_window_aborts_on_following_error(tmp_path: Path) -> None:
    # the real stroke ends at 84 mm, the user's window says 95 mm
    code, out, stderr = identify(*RUN, "--experiments", "sweep", "--out", str(tmp_path),
                                 *sim_sets("plant.L=0.084"))
    assert code == 1
    line = one_error_line(stderr)
    assert "sweep aborted: following error" in line and "end stop" in line
    assert "the drive is disabled" in line and not (tmp_path / "overlay.yaml").exists()
    # the run ends once the stop ramp is done, not at the program's end (48 s of a sweep)
    t_abort = float(re.search(r"at t = ([\d.]+) s", line).group(1))
    mill = float(re.search(r"sweep +FAILED +([\d.]+) s mill", out + stderr).group(1))
    assert t_abort < mill < t_abort + 0.5, (t_abort, mill)


def test_drive_fault_over_can_ends_with_the_drive_disabled(tmp_path: Path) -> None:
    tree = load_tree(["configs/site/simulated-can.yaml"], [
        "loop.clock=lockstep", "run.x0=0.08", "hardware.bus.channel=identify-fault",
        *NOMINAL_SENSORS])
    mills: list[Any] = []

    def inject(name: str, parts: Any, operator: Any) -> None:
        loop = parts.loop
        house = loop.on_tick

        def tick(rec: Any) -> None:
            if rec.tick.seq == 1500:
                mill = loop.hw.simulator
                mill.drive_fault(0x2310)
                mills.append(mill)
            house(rec)

        loop.on_tick = tick

    with pytest.raises(IdentifyAborted) as err:
        run_sequence(tree, Window(0.07, 0.095, 0.01), tmp_path, experiments=("sweep",),
                     on_assembled=inject)
    r = err.value.result
    # the drive's EMCY arrives with its FAULT state: either rule trips it
    assert r.name == "sweep" and ("trip [emcy]" in r.reason or "trip [drive_fault]" in r.reason)
    assert "0x2310" in r.reason
    assert mills and mills[0].drive.state.name in ("FAULT", "SWITCH_ON_DISABLED")
    assert abs(mills[0].plant.state.n) < 1.0  # the motor has stopped


def test_fit_rejects_logs_that_are_not_identification_runs(tmp_path: Path) -> None:
    log = tmp_path / "normal.mcap"
    # the writer on a thread: a writer process may start slowly on a loaded host
    res = CliRunner().invoke(agc_run, ["--set", "hardware.kind=sim", "--clock", "lockstep",
                                       "--duration", "0.2", "--log", str(log), "-q",
                                       "--set", "log.writer=thread"])
    assert res.exit_code == 0, res.output
    code, _, stderr = identify("fit", str(log), "-o", str(tmp_path / "o.yaml"))
    assert code == 3
    assert "not an identification experiment (reference kind 'hold'" in one_error_line(stderr)
    assert not (tmp_path / "o.yaml").exists()


def test_fit_rejects_damaged_short_missing_and_foreign_files(default_logs: list[Path],
                                                            tmp_path: Path) -> None:
    sweep = next(p for p in default_logs if p.name == "sweep.mcap")
    damaged = tmp_path / "sweep.mcap"
    shutil.copy(sweep, damaged)
    data = bytearray(damaged.read_bytes())
    with LogScan(sweep) as scan:  # inside a chunk's compressed bytes, whatever the log's size
        list(scan.messages())
        chunk = scan.chunks[len(scan.chunks) // 2]
    # opcode, length, start, end, uncompressed size, CRC, compression name, records length
    records = chunk.offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8
    mid = records + chunk.compressed // 2
    data[mid:mid + min(64, chunk.compressed // 4)] = b"\xff" * min(64, chunk.compressed // 4)
    damaged.write_bytes(bytes(data))
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(sweep.read_bytes()[: len(data) // 3])
    foreign = tmp_path / "notes.mcap"
    foreign.write_text("not a log\n")
    short = tmp_path / "short.mcap"
    res = CliRunner().invoke(agc_run, [
        "--set", "hardware.kind=sim", "--clock", "lockstep", "--duration", "1.0", "--log",
        str(short), "-q", "--set", "reference.kind=identify", "--set",
        "reference.experiment=sweep", "--set", "controller.kind=pid", "--set", "log.writer=thread"])
    assert res.exit_code == 0, res.output
    for path, what in ((damaged, "damaged"), (truncated, "damaged"), (foreign, "not a readable"),
                       (short, "holds 0.999 s of the"), (tmp_path / "none.mcap", "no such file"),
                       (Path(os.devnull), "not a file")):
        out = tmp_path / "o.yaml"
        code, _, stderr = identify("fit", *map(str, default_logs[:1]), str(path), "-o", str(out))
        assert code == 3, (path, stderr)
        line = one_error_line(stderr)
        assert what in line and str(path) in line and "no overlay written" in line
        assert not out.exists()


def test_fit_needs_the_logs_of_one_cylinder(default_logs: list[Path], tmp_path: Path) -> None:
    other = tmp_path / "other"
    run_sequence(load_tree([], [*SIM, "plant.Dp=3.0e-6"]), Window(0.07, 0.095, 0.01), other,
                 experiments=("hold",), programs={"hold": {"duration_hold": 0.3}})
    code, _, stderr = identify("fit", *map(str, default_logs), str(other / "hold.mcap"),
                               "-o", str(tmp_path / "o.yaml"))
    assert code == 3 and "a different cylinder" in one_error_line(stderr)


def test_bad_window_and_values_are_usage_or_startup_errors(tmp_path: Path) -> None:
    code, _, stderr = identify("run", "--window", "95mm", "70mm", *sim_sets())
    assert code == 3 and "x_lo" in one_error_line(stderr)
    code, _, stderr = identify("run", "--window", "nan", "70mm", *sim_sets())
    assert code == 2
    code, _, stderr = identify("run", "--window", "78mm", "82mm", *sim_sets())
    assert code == 3 and "needs" in one_error_line(stderr)
    # past the cylinder's travel: refused before any experiment moves it (before: the motor
    # test ran, then the sweep's traverse to the clipped edge was refused, exit 3 mid-sequence)
    out = tmp_path / "wide"
    code, _, stderr = identify("run", "--window", "-1mm", "200mm", "--out", str(out), *sim_sets())
    assert code == 3 and "reaches past the cylinder's travel limits" in one_error_line(stderr)
    assert not out.exists() or not any(out.iterdir())


def test_a_retry_after_a_failed_bring_up_runs_and_an_old_out_is_refused_up_front(
        tmp_path: Path) -> None:
    """A bus that is not up: exit 3, and no experiment log is left to block the same --out on
    the next try (it said "motor.mcap exists ... agc-run --overwrite"). An --out that holds an
    earlier run's logs is refused before any mill time is spent."""
    out = tmp_path / "commission"
    code, _, stderr = identify(*RUN, "--out", str(out), "--set", "hardware.kind=cia402",
                               "--set", "hardware.simulate=false",
                               "--set", "hardware.bus.interface=socketcan",
                               "--set", "hardware.bus.channel=agcnone0")
    assert code == 3 and "bring-up failed: hardware.bus: cannot open socketcan channel " \
        "'agcnone0'" in one_error_line(stderr)
    assert not out.exists() or not any(out.iterdir())
    out.mkdir(exist_ok=True)
    (out / "sweep.mcap").write_bytes(b"an earlier run's log")
    code, _, stderr = identify(*RUN, "--out", str(out), *sim_sets())
    assert code == 3 and one_error_line(stderr).endswith(
        f"--out {out}: sweep.mcap is there from an earlier run, and a log is never "
        f"overwritten; give another --out")
    assert sorted(p.name for p in out.iterdir()) == ["sweep.mcap"]  # nothing ran


def test_version_and_the_console_wrapper(capsys: pytest.CaptureFixture[str]) -> None:
    from agc_rt import console

    with pytest.raises(SystemExit) as ex:
        console.main(main, "agc-identify", ["--version"])
    assert ex.value.code in (0, None)
    assert capsys.readouterr().out.startswith(f"agc-identify {__version__} (")
