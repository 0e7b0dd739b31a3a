"""Issue 10, the console scripts as a user meets them: every bad input gives one line on stderr
and its exit code (0 clean, 1 trip, 2 usage, 3 start-up failure or unreadable input, 4 internal
error), nothing already on disk is lost, and a closed stdout ends quietly.

The scripts run in-process through :func:`agc_rt.console.main`, the same function the installed
entry points call (tests/test_wheel.py runs the installed ones).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import click
import pytest

from agc_rt import __version__, console
from agc_rt.cli import agc_log, agc_run
from agc_rt.ctl import main as agc_ctl

ROOT = Path(__file__).resolve().parents[1]
SIM = ("--set", "hardware.kind=sim", "--clock", "lockstep")


def call(command: click.Command, name: str, *args: str,
         capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as ex:
        console.main(command, name, list(args))
    out, err = capsys.readouterr()
    return int(ex.value.code or 0), out, err


def one_line(err: str, prefix: str) -> str:
    lines = [line for line in err.splitlines() if not line.startswith(f"{prefix}: t=")
             and ": active:" not in line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prefix}: error: ") or lines[0].startswith(f"{prefix}: internal")
    assert "Traceback" not in err
    return lines[0]


def test_an_unexpected_exception_is_one_line_and_exit_4(capsys: pytest.CaptureFixture[str]) -> None:
    @click.command()
    def broken() -> None:
        raise KeyError("the bug")

    code, _, err = call(broken, "agc-run", capsys=capsys)
    assert code == console.EXIT_INTERNAL == 4
    line = one_line(err, "agc-run")
    assert line.startswith("agc-run: internal error: KeyError: 'the bug'")


def test_version_on_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    from sim_backend.cli import main as agc_sim

    from agc_rt.cli import agc_replay

    for command, name in ((agc_run, "agc-run"), (agc_log, "agc-log"), (agc_replay, "agc-replay"),
                          (agc_ctl, "agc-ctl"), (agc_sim, "agc-sim")):
        code, out, _ = call(command, name, "--version", capsys=capsys)
        assert code == 0
        # version, then git describe or "not a checkout"
        assert out.startswith(f"{name} {__version__} (")


def test_every_console_script_runs_under_the_exit_code_wrapper(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """Each script pyproject.toml installs answers --version the same way and has --log-level
    (a script outside agc_rt.console.main would have no --version and no exit code 4)."""
    import importlib
    import tomllib

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml")
                            .read_text())["project"]["scripts"]
    assert {"agc-run", "agc-ctl", "agc-opcua", "agc-identify"} <= set(scripts)
    for name, target in scripts.items():
        module, _, attr = target.partition(":")
        script = getattr(importlib.import_module(module), attr)
        assert not isinstance(script, click.Command), f"{name}: a bare click command, no wrapper"
        monkeypatch.setattr("sys.argv", [name, "--version"])
        with pytest.raises(SystemExit) as ex:
            script()
        assert ex.value.code == 0, name
        assert capsys.readouterr().out.startswith(f"{name} {__version__} ("), name
        monkeypatch.setattr("sys.argv", [name, "--help"])
        with pytest.raises(SystemExit) as ex:
            script()
        assert ex.value.code == 0 and "--log-level" in capsys.readouterr().out, name


def test_undocumented_environment_variables_change_nothing(capsys: pytest.CaptureFixture[str],
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AGC_CHECK", "1")  # click's auto_envvar_prefix made this a --check
    monkeypatch.setenv("AGC_QUIET", "1")
    code, out, _ = call(agc_run, "agc-run", *SIM, "--duration", "0.2", "--no-log", capsys=capsys)
    assert code == 0 and out.startswith("scenario hold")  # a run with its summary, not a check


@pytest.mark.parametrize(("args", "code", "needle"), [
    (("--duration", "1e308"), 2, "--duration"),
    (("--duration", "nan"), 2, "not a finite number"),
    (("--set", "reference={kind: sine, amplitude: 1.0e9}", "--duration", "1"), 3,
     "reference: refused before the start: position"),
    (("--set", "run.x0=0.5", "--duration", "1"), 3, "outside the window [1.000, 99.000] mm"),
    (("--summary", "no/such/dir/s.json", "--duration", "0.1"), 3, "no such directory"),
])
def test_bad_run_input_is_one_line_with_its_code(args: tuple[str, ...], code: int, needle: str,
                                                 capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    got, out, err = call(agc_run, "agc-run", *SIM, "--no-log", *args, capsys=capsys)
    assert got == code, err
    assert needle in one_line(err, "agc-run")
    assert out == ""  # refused before the start: no run, no summary


def test_check_refuses_what_the_run_refuses(capsys: pytest.CaptureFixture[str]) -> None:
    for sets in (["reference={kind: sine, amplitude: 1.0e9}"], ["run.x0=0.5"]):
        code, _, err = call(agc_run, "agc-run", "--check", "--set", sets[0], capsys=capsys)
        assert code == 3 and "reference: refused before the start" in one_line(err, "agc-run")


def test_a_diverging_controller_trips_on_the_following_error(capsys: pytest.CaptureFixture[str],
                                                             tmp_path: Path) -> None:
    summary = tmp_path / "s.json"
    code, out, err = call(agc_run, "agc-run", *SIM, "--no-log", "--duration", "3", "--set",
                          "controller.kp_flow=1e30", "--summary", str(summary), capsys=capsys)
    assert code == 1  # a trip, not a clean stop at 142 um
    trips = json.loads(summary.read_text())["trips"]
    assert len(trips) == 1 and trips[0]["reason"].startswith("following error")
    assert trips[0]["t"] < 0.5 and "does not follow its reference" in trips[0]["reason"]
    assert "agc-run: error: TRIP at t=" in err  # the journal's error priority


def test_log_files_are_never_overwritten(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    code, out, err = call(agc_run, "agc-run", *SIM, "--duration", "0.2", "--log", str(log),
                          capsys=capsys)
    assert code == 0 and f"log {log}" in out and f"log {log}" in err  # summary and start line
    before = log.read_bytes()
    code, out, err = call(agc_run, "agc-run", *SIM, "--duration", "0.2", "--log", str(log),
                          capsys=capsys)
    assert code == 3 and "the file exists" in one_line(err, "agc-run")
    assert log.read_bytes() == before
    code, _, _ = call(agc_run, "agc-run", *SIM, "--duration", "0.3", "--log", str(log),
                      "--overwrite", "-q", capsys=capsys)
    assert code == 0 and log.read_bytes() != before


def test_default_names_never_collide_even_in_the_same_second(tmp_path: Path) -> None:
    from agc_rt.datalog.plugin import reserve_name

    now = 1.8e9
    names = [reserve_name(tmp_path, now) for _ in range(3)]
    assert len(set(names)) == 3 and all(p.exists() for p in names)
    assert [p.name for p in names][1:] == [names[0].stem + "-2.mcap", names[0].stem + "-3.mcap"]


def test_two_processes_started_together_write_two_whole_logs(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", "from agc_rt.cli import agc_run_main; agc_run_main()", *SIM,
           "--duration", "0.3", "-q"]
    procs = [subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    errs = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert len(logs) == 2
    from agc_rt.datalog import logtools

    for log in logs:
        info = logtools.info(str(log))
        assert info.finished
        assert [c.messages for c in info.channels if c.topic == "/agc/cycle"] == [300]


def test_log_tools_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    assert call(agc_run, "agc-run", *SIM, "--duration", "0.2", "--log", str(log), "-q",
                capsys=capsys)[0] == 0
    code, _, err = call(agc_log, "agc-log", "cat", str(log), "--end", "1e300", capsys=capsys)
    assert code == 2 and "--end" in one_line(err, "agc-log")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:600])  # the header and metadata, no message
    code, out, err = call(agc_log, "agc-log", "recover", str(cut), capsys=capsys)
    assert code == 3 and "kept nothing" in out and "kept nothing" in one_line(err, "agc-log")


def test_a_closed_stdout_ends_quietly(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = tmp_path / "run.mcap"
    subprocess.run([sys.executable, "-c", "from agc_rt.cli import agc_run_main; agc_run_main()",
                    *SIM, "--duration", "0.5", "--log", str(log), "-q"], env=env, check=True,
                   capture_output=True)
    r = subprocess.run(f"{sys.executable} -c 'from agc_rt.cli import agc_log_main; agc_log_main()'"
                       f" cat {log} | head -2", shell=True, env=env, capture_output=True,
                       text=True, executable="/bin/bash")
    assert len(r.stdout.splitlines()) == 2 and r.stderr == ""
    r = subprocess.run(f"set -o pipefail; {sys.executable} -c 'from agc_rt.cli import "
                       f"agc_log_main; agc_log_main()' cat {log} | head -2 >/dev/null",
                       shell=True, env=env, capture_output=True, text=True,
                       executable="/bin/bash")
    assert r.returncode == 0 and r.stderr == ""


def test_agc_ctl_refuses_a_non_finite_duration(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = call(agc_ctl, "agc-ctl", "move", "82.1mm", "-d", "nan", capsys=capsys)
    assert code == 2 and "not a finite number" in one_line(err, "agc-ctl")


def test_agc_sim_on_an_unknown_interface_is_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    from sim_backend.cli import main as agc_sim

    code, _, err = call(agc_sim, "agc-sim", "--interface", "bogus", "--duration", "0.1",
                        capsys=capsys)
    assert code == 3 and "cannot open bogus" in one_line(err, "agc-sim")


def test_agc_sim_bus_option_without_key_value_is_a_usage_error(
        capsys: pytest.CaptureFixture[str]) -> None:
    from sim_backend.cli import main as agc_sim

    for bad in ("port", "=1", "a.b=1"):
        code, _, err = call(agc_sim, "agc-sim", "--bus-option", bad, "--duration", "0.1",
                            capsys=capsys)
        assert code == 2 and "expected key=value" in one_line(err, "agc-sim"), (bad, err)


def test_agc_sim_without_real_time_priority_says_so_once_and_serves() -> None:
    # a child process (the priority would stay with this one), without CAP_SYS_NICE
    setpriv = shutil.which("setpriv")
    if setpriv is None or os.geteuid() != 0:
        pytest.skip("needs setpriv and root to take CAP_SYS_NICE away")
    sim = [sys.executable, "-m", "sim_backend.cli", "--interface", "virtual", "--channel",
           "agc-sim-rt", "--duration", "0.2"]
    out = subprocess.run([setpriv, "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--", *sim],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    warned = [line for line in out.stderr.splitlines() if "warning" in line]
    assert warned == ["agc-sim: warning: real-time setup: scheduling: Operation not permitted; "
                      "the simulated devices' timing now depends on the host's load (going on)"]
    assert "(clock sync, SCHED_OTHER)" in out.stderr and "stopped after 0 SYNCs" in out.stderr
    # with the capability, the priority is taken (where the host has it at all)
    out = subprocess.run(sim, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "(clock sync, SCHED_FIFO 60)" in out.stderr, out.stderr


# ---- config files: where they come from, what --check says, what they may not contain --------
def test_a_duplicate_key_names_file_line_and_key(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    site = tmp_path / "site.yaml"
    site.write_text("run:\n  seed: 1\n  x0: 0.08\n  seed: 2\n")
    code, _, err = call(agc_run, "agc-run", "--check", "-c", str(site), capsys=capsys)
    assert code == 3
    assert one_line(err, "agc-run") == \
        f"agc-run: error: {site}: line 4: duplicate key 'seed' (first at line 2)"


def test_a_binary_config_file_is_exit_3(capsys: pytest.CaptureFixture[str],
                                        tmp_path: Path) -> None:
    binary = tmp_path / "x.yaml"
    binary.write_bytes(bytes(range(256)))
    code, _, err = call(agc_run, "agc-run", "--check", "-c", str(binary), capsys=capsys)
    assert code == 3 and "not a YAML text file" in one_line(err, "agc-run")


def test_check_opens_the_bus_it_would_run_on(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = call(agc_run, "agc-run", "--check", "--set", "hardware.cia402.simulate=false",
                        "--set", "hardware.cia402.bus.interface=bogus", capsys=capsys)
    assert code == 3 and "cannot open bogus channel 'agc0'" in one_line(err, "agc-run")


def test_check_says_where_each_file_came_from_and_what_it_checked(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from agc_rt.config import CONFIG_DIR

    site = tmp_path / "etc"
    (site / "scenarios").mkdir(parents=True)
    (site / "agc.yaml").write_text("run: {seed: 5}\n")
    (site / "scenarios" / "my-step.yaml").write_text(
        "scenario: {name: my-step}\nreference: {kind: scurve, x0: 0.08206, dx: 2.0e-5}\n")
    monkeypatch.setenv("AGC_CONFIG_DIR", str(site))
    monkeypatch.chdir(tmp_path)
    code, out, err = call(agc_run, "agc-run", "--check", "-c", "agc.yaml", "--scenario",
                          "my-step", "--controller", "fuzzy_imc", "--log-dir", "out/logs",
                          capsys=capsys)
    assert code == 0, err
    head = [line for line in out.splitlines() if line.startswith("# ")]
    assert head[:4] == [f"# base: {CONFIG_DIR / 'base.yaml'} (shipped)",
                        f"# scenario: {site / 'scenarios' / 'my-step.yaml'} (site)",
                        f"# -c: {site / 'agc.yaml'} (site)",
                        f"# controller: {CONFIG_DIR / 'controller' / 'fuzzy_imc.yaml'} (shipped)"]
    assert "# checked: log folder out/logs" in head and "seed: 5" in out



def test_check_while_a_daemon_listens_says_a_run_would_be_refused(
        capsys: pytest.CaptureFixture[str]) -> None:
    """--check beside a running agc-run (the default control socket answers): one line, exit 3;
    it was an 'internal error' (exit 4), and the running daemon's socket is left alone."""
    from agc_rt.daemon.control_socket import ControlServer, default_socket_path, request

    path = default_socket_path()
    running = ControlServer(path, lambda req: {"ok": True, "message": "running"})
    running.open()
    stop = threading.Event()

    def serve() -> None:
        while not stop.wait(0.005):  # as the loop serves it, between cycles
            running.poll()

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    try:
        code, _, err = call(agc_run, "agc-run", "--check", capsys=capsys)
        assert code == 3, err
        assert err.strip().splitlines() == [
            f"agc-run: error: control.socket: another agc-run is listening on {path}"]
        assert request(path, {"cmd": "status"}, timeout=5.0)["message"] == "running"
    finally:
        stop.set()
        server.join(5)
        running.close()


def test_a_shipped_site_file_is_found_from_any_directory_and_a_site_copy_wins(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from agc_rt.config import CONFIG_DIR

    site = tmp_path / "etc"
    (site / "site").mkdir(parents=True)
    monkeypatch.setenv("AGC_CONFIG_DIR", str(site))
    monkeypatch.chdir(tmp_path)  # no configs/ here: what a wheel install sees
    shipped = CONFIG_DIR / "site" / "simulated-can.yaml"
    for name in ("configs/site/simulated-can.yaml", "site/simulated-can.yaml"):
        code, out, err = call(agc_run, "agc-run", "--check", "-c", name, capsys=capsys)
        assert code == 0, err
        assert f"# -c: {shipped} (shipped)" in out.splitlines()
    (site / "site" / "simulated-can.yaml").write_text("run: {seed: 7}\n")
    code, out, err = call(agc_run, "agc-run", "--check", "-c", "site/simulated-can.yaml",
                          capsys=capsys)
    assert code == 0 and f"# -c: {site / 'site' / 'simulated-can.yaml'} (site)" in out
    code, _, err = call(agc_run, "agc-run", "--check", "-c", "configs/site/nope.yaml",
                        capsys=capsys)
    assert code == 3 and "among the shipped ones" in one_line(err, "agc-run")

def test_controller_kind_means_its_tuned_overlay(capsys: pytest.CaptureFixture[str]) -> None:
    from agc_rt.config import load_tree, read_yaml, resolve, tuned_overlay

    tuned = resolve(load_tree(controller="pid"))
    options, path = tuned_overlay("pid")
    assert path is not None and options == {k: v for k, v in
                                            read_yaml(path)["controller"].items() if k != "kind"}
    assert tuned.options("controller")["wc"] == options["wc"] == 200.0
    untuned = resolve(load_tree(controller="pid", tuned=False))
    assert "wc" not in untuned.options("controller")
    # --set still wins over the overlay
    assert resolve(load_tree(controller="pid", sets=["controller.wc=150"])) \
        .options("controller")["wc"] == 150.0
    # agc-replay --controller builds the same options
    from agc_rt.replay import replay_config

    assert replay_config(dict(resolve(load_tree()).tree), "pid").options("controller") \
        == tuned.options("controller")


# ---- the journal ----------------------------------------------------------------------------
def test_under_journald_each_line_carries_its_syslog_priority(tmp_path: Path) -> None:
    # stderr is the journal's stream when JOURNAL_STREAM names its device and inode (systemd)
    err_file = tmp_path / "stderr"
    err_file.touch()
    st = err_file.stat()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}
    with open(err_file, "w") as err:
        r = subprocess.run([sys.executable, "-c",
                            "from agc_rt.cli import agc_run_main; agc_run_main()", *SIM,
                            "--no-log", "--duration", "1.5", "--set", "loop.status_every=0.5",
                            "--set", "controller.kp_flow=1e30", "-q"],
                           env=env, stderr=err, cwd=tmp_path, timeout=120)
    assert r.returncode == 1
    lines = err_file.read_text().splitlines()
    assert lines[0].startswith("<6>agc-run: active: sim at 1000 Hz (lockstep)")
    assert any(line.startswith("<6>agc-run: t=0.0s ACTIVE") for line in lines)
    trips = [line for line in lines if "TRIP at" in line]
    assert len(trips) == 1 and trips[0].startswith("<3>agc-run: error: TRIP at t=0.1")
    assert all(line[:3] in ("<6>", "<3>", "<4>") for line in lines), lines


def test_on_a_terminal_the_lines_are_plain_and_log_level_filters(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "JOURNAL_STREAM"}
    env["PYTHONPATH"] = str(ROOT)
    r = subprocess.run([sys.executable, "-c", "from agc_rt.cli import agc_run_main; agc_run_main()",
                        *SIM, "--no-log", "--duration", "1.0", "--set", "controller.kp_flow=1e30",
                        "-q", "--log-level", "warning"],
                       env=env, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 1
    # no start or status line at warning; the trip (error) stays
    assert r.stderr.splitlines() == [line for line in r.stderr.splitlines()
                                     if line.startswith("agc-run: error: TRIP at t=0.1")]
    assert len(r.stderr.splitlines()) == 1


@pytest.mark.parametrize(("sets", "needle"), [
    (("loop.duration=1e308",), "loop.duration: must be within (0, 1e9] s"),
    (("hardware.cia402.simulate=false", "hardware.cia402.bus.interface=bogus"),
     "cannot open bogus channel"),
])
def test_bad_values_in_a_real_run_are_exit_3(sets: tuple[str, ...], needle: str,
                                            capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    args = [a for s in sets for a in ("--set", s)]
    code, out, err = call(agc_run, "agc-run", "--clock", "lockstep", "--log",
                          str(tmp_path / "r.mcap"), *args, capsys=capsys)
    assert code == 3 and needle in one_line(err, "agc-run")
    code, _, err = call(agc_run, "agc-run", "--check", *args, capsys=capsys)
    assert code == 3 and needle in one_line(err, "agc-run")  # --check refuses it too


def test_the_log_path_is_in_the_operator_status(tmp_path: Path, cfg_factory) -> None:
    from agc_rt.ctl import format_status
    from agc_rt.daemon import service

    cfg = cfg_factory(None, "loop.duration=0.05", "log.writer=thread")
    seen: list[dict] = []
    outcome = service.serve(cfg, log_path=tmp_path / "r.mcap", out=None,
                            on_assembled=lambda parts, op: seen.append(op.status()))
    assert outcome.summary["log"] == str(tmp_path / "r.mcap")
    assert seen[0]["log"] == str(tmp_path / "r.mcap")
    assert f"log       {tmp_path / 'r.mcap'}" in format_status(seen[0]).splitlines()
