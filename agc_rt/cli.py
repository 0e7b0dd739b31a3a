"""Command-line entry points. Each parses, loads config and calls into the library.

Exit codes (the public surface): 0 clean stop, 1 trip, 2 usage, 3 startup failure.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from agc_rt.errors import AgcError, ConfigError, HardwareError, NotBuilt

EXIT_OK, EXIT_TRIP, EXIT_USAGE, EXIT_STARTUP = 0, 1, 2, 3


def _fail(message: str, code: int) -> None:
    click.echo(f"agc-run: error: {message}", err=True)
    sys.exit(code)


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}{unit}"
    return f"{value}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The one-screen summary printed at the end of a run."""
    lines = [
        f"scenario {s['scenario']}  controller {s['controller']}  hardware {s['hardware']}  "
        f"clock {s['clock']}  {s['duration_s']:.3f} s  ({s['stopped_by'] or 'startup failure'})",
        f"  steady-state window {s['window_s'][0]:.2f}-{s['window_s'][1]:.2f} s: "
        f"max |e| {_fmt(s['max_abs_error_um'], ' um')}   rms {_fmt(s['rms_error_um'], ' um')}   "
        f"p99.7 {_fmt(s['p99_7_abs_error_um'], ' um')}",
        f"  settling to +/-{_fmt(s['settling_band_um'], ' um')}: {_fmt(s['settling_time_s'], ' s')}   "
        f"overshoot {_fmt(s['overshoot_um'], ' um')}   max tracking error "
        f"{_fmt(s['max_tracking_error_um'], ' um')}",
        f"  cycles {s['cycles']}  missed {s['missed_cycles']}  held {s['hold_cycles']}  "
        f"lateness p50/p99/max {_fmt(s['lateness_p50_us'])}/{_fmt(s['lateness_p99_us'])}/"
        f"{_fmt(s['lateness_max_us'])} us  compute p50/p99 {_fmt(s['compute_p50_us'])}/"
        f"{_fmt(s['compute_p99_us'])} us",
    ]
    for trip in s["trips"]:
        lines.append(f"  TRIP at {trip['t']:.3f} s: {trip['reason']}")
    return "\n".join(lines)


@click.command(context_settings={"auto_envvar_prefix": "AGC", "help_option_names": ["-h", "--help"]})
@click.option("-c", "--config", "configs", multiple=True, type=click.Path(dir_okay=False),
              help="YAML config file, deep-merged over configs/base.yaml in the order given.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override one value, e.g. --set controller.wc=30 (value parsed as YAML).")
@click.option("--scenario", default=None, help="Scenario name from configs/scenarios/ or a YAML file.")
@click.option("--controller", default=None, help="Controller kind (pid, arc_lugre, arc_lugre_paper, fuzzy_imc).")
@click.option("--clock", type=click.Choice(["realtime", "lockstep"]), default=None,
              help="realtime: fixed-rate wall clock; lockstep: virtual time as fast as possible.")
@click.option("--duration", type=float, default=None, help="Run length [s] (default: the scenario's, or until stopped).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None, help="Write the MCAP log here.")
@click.option("--no-log", is_flag=True, help="Do not write an MCAP log.")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False), default=None,
              help="Write the run's metrics as JSON to this file.")
@click.option("--check", is_flag=True, help="Validate the config, print it resolved, and exit (0 or 3).")
@click.option("-q", "--quiet", is_flag=True, help="No summary on stdout.")
def agc_run(configs: tuple[str, ...], sets: tuple[str, ...], scenario: str | None,
            controller: str | None, clock: str | None, duration: float | None,
            log_path: str | None, no_log: bool, summary_path: str | None, check: bool,
            quiet: bool) -> None:
    """Run the AGC position loop. With no arguments: the simulated mill, in real time, until stopped."""
    from agc_rt import bringup
    from agc_rt.config import load, resolve, load_tree
    from agc_rt.config import yaml_dump

    overrides = list(sets)
    if controller:
        overrides.append(f"controller.kind={controller}")
    if clock:
        overrides.append(f"loop.clock={clock}")
    if duration is not None:
        overrides.append(f"loop.duration={duration}")
    if no_log:
        overrides.append("log.enabled=false")
    try:
        tree = load_tree(configs, overrides, scenario)
        cfg = resolve(tree)
        if check:
            bringup.validate(cfg)
            click.echo(yaml_dump(cfg.tree))
            return
    except (ConfigError, NotBuilt) as err:
        _fail(str(err), EXIT_STARTUP)
    from agc_rt import daemon

    try:
        outcome = daemon.serve(cfg, log_path=None if no_log or not log_path else Path(log_path))
    except (ConfigError, HardwareError, NotBuilt) as err:
        _fail(str(err), EXIT_STARTUP)
    except AgcError as err:
        _fail(str(err), EXIT_STARTUP)
    summary = outcome.summary
    if summary_path:
        Path(summary_path).write_text(json.dumps(summary, indent=2) + "\n")
    if not quiet:
        click.echo(format_summary(summary))
    sys.exit(EXIT_TRIP if outcome.result.trip else EXIT_OK)


def _not_built(name: str, issue: str) -> None:
    click.echo(f"{name}: not built yet ({issue})", err=True)
    sys.exit(EXIT_USAGE)


@click.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def agc_replay() -> None:
    """Re-run a controller on a logged run."""
    _not_built("agc-replay", "MCAP logging and replay, issue 5")


@click.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def agc_log() -> None:
    """Inspect, check, recover and export MCAP logs."""
    _not_built("agc-log", "MCAP logging and replay, issue 5")
