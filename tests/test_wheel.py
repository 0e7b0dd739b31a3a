"""Issue 10: agc_rt as a plant installs it. Build the wheel, install it with its dependencies into
a fresh venv outside the checkout, and from a directory outside the checkout run what
docs/daemon.md and the README show: ``--version``, ``agc-run --check`` (the shipped configs come
from the installed package data, a site file from the site directory), a 2 s lockstep run over
CANopen that logs, ``agc-log info`` on that log and ``agc-replay`` bit for bit.

One wheel and one venv serve the module. pip installs the dependencies from its cache (or the
index); without either the test skips and says so.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agc_rt import __version__

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

_SKIP_COPY = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__",
                                    "logs", "out", ".pytest_cache", ".hypothesis", "*.mcap")


class Installed:
    def __init__(self, venv: Path, work: Path) -> None:
        self.venv, self.work = venv, work
        self.bin = venv / "bin"
        # nothing of the checkout may leak in: no PYTHONPATH, a clean working directory
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ("PYTHONPATH", "VIRTUAL_ENV", "AGC_CONFIG_DIR", "JOURNAL_STREAM")}
        self.env["AGC_CONFIG_DIR"] = str(work / "etc-agc")

    def run(self, tool: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(self.bin / tool), *args], cwd=self.work, env=self.env,
                              capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=_SKIP_COPY)  # build/ never lands in ROOT
    dist = base / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                            "--no-build-isolation", "-w", str(dist), str(src)],
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr
    wheel = next(dist.glob("agc_rt-*.whl"))
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    # --no-compile: byte-compiling every dependency (numpy, scipy...) costs more than the test
    pip = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q",
                          "--no-compile", "--disable-pip-version-check", str(wheel)],
                         capture_output=True, text=True, timeout=600)
    if pip.returncode != 0:
        if "Could not find a version" in pip.stderr or "No matching distribution" in pip.stderr:
            pytest.skip(f"the wheel's dependencies are neither in pip's cache nor on an index: "
                        f"{pip.stderr.strip().splitlines()[-1]}")
        raise AssertionError(pip.stderr)
    work = base / "plant"
    (work / "etc-agc").mkdir(parents=True)
    return Installed(venv, work)


def test_the_wheel_carries_the_shipped_configs_and_eds_files(installed: Installed) -> None:
    probe = subprocess.run(
        [str(installed.bin / "python"), "-c",
         "import agc_rt, drivers, pathlib; from agc_rt.config import CONFIG_DIR; "
         "print(pathlib.Path(agc_rt.__file__).parent); print(CONFIG_DIR); "
         "print(sorted(p.name for p in (pathlib.Path(drivers.__file__).parent / 'eds').iterdir()))"],
        cwd=installed.work, env=installed.env, capture_output=True, text=True, check=True)
    pkg, config_dir, eds = probe.stdout.splitlines()
    assert "site-packages" in pkg and not pkg.startswith(str(ROOT))
    assert Path(config_dir) == Path(pkg) / "shipped"
    for name in ("base.yaml", "scenarios/step-10um.yaml", "controller/pid.yaml", "bus/mill.yaml",
                 "site/stand1.yaml", "conditions/nominal.yaml"):
        assert (Path(config_dir) / name).is_file(), name
    assert eds == "['agc_drive.eds', 'agc_encoder.eds', 'agc_pressure.eds']"


def test_version(installed: Installed) -> None:
    for tool in ("agc-run", "agc-log", "agc-replay", "agc-ctl", "agc-sim"):
        r = installed.run(tool, "--version")
        # an installed wheel is no git checkout: it says so instead of guessing
        assert r.returncode == 0, r
        assert r.stdout.strip() == f"{tool} {__version__} (not a git checkout)", r


def test_check_run_log_info_and_replay_from_outside_the_checkout(installed: Installed) -> None:
    check = installed.run("agc-run", "--check", "--scenario", "step-10um")
    assert check.returncode == 0, check.stderr
    assert "# base: " in check.stdout and "(shipped)" in check.stdout
    assert "kind: cia402" in check.stdout

    site = installed.work / "etc-agc" / "agc.yaml"
    site.write_text("run: {seed: 7}\n")
    check = installed.run("agc-run", "--check", "-c", "agc.yaml")  # found in the site directory
    assert check.returncode == 0, check.stderr
    assert f"# -c: {site} (site)" in check.stdout and "seed: 7" in check.stdout

    run = installed.run("agc-run", "--clock", "lockstep", "--scenario", "step-10um",
                        "--duration", "2", "--log", "run.mcap", "--controller", "pid",
                        "--summary", "s.json")
    assert run.returncode == 0, run.stderr
    assert "log run.mcap" in run.stdout and "log run.mcap" in run.stderr

    info = installed.run("agc-log", "info", "run.mcap", "--no-config")
    assert info.returncode == 0, info.stderr
    assert "finished" in info.stdout and "2000 msgs" in info.stdout

    replay = installed.run("agc-replay", "run.mcap")
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "bit for bit" in replay.stdout or "bit-exact" in replay.stdout, replay.stdout


def test_bad_input_to_the_installed_commands(installed: Installed) -> None:
    bad = installed.run("agc-run", "--check", "--set", "hardware.cia402.simulate=false",
                        "--set", "hardware.cia402.bus.interface=bogus")
    assert bad.returncode == 3 and bad.stderr.count("\n") == 1, bad.stderr
    assert "cannot open bogus" in bad.stderr and "Traceback" not in bad.stderr
    missing = installed.run("agc-run", "--check", "-c", "nowhere.yaml")
    assert missing.returncode == 3 and "nowhere.yaml" in missing.stderr


def test_the_unit_file_verifies_with_the_installed_command(installed: Installed) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed: the unit file cannot be verified here")
    unit = (ROOT / "packaging" / "agc-run.service").read_text()
    assert "RestartPreventExitStatus=1 2 4" in unit  # trip, usage, internal error: no restart
    exec_start = next(line for line in unit.splitlines() if line.startswith("ExecStart="))
    local = installed.work / "agc-run.service"
    local.write_text(unit.replace(exec_start.split()[0],
                                  f"ExecStart={installed.bin / 'agc-run'}"))
    r = subprocess.run([analyze, "verify", str(local)], capture_output=True, text=True,
                       timeout=60)
    problems = [line for line in (r.stdout + r.stderr).splitlines()
                if "agc-run.service" in line and "Documentation" not in line]
    assert r.returncode == 0 and problems == [], r.stdout + r.stderr
