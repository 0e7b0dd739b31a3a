"""Command-line entry points. Each parses, loads config and calls into the library.

Exit codes (the public surface, :mod:`agc_rt.console`): 0 clean stop, 1 trip, 2 usage,
3 start-up failure or unreadable input, 4 internal error. The console scripts are the
``*_main`` functions: the click command run under :func:`agc_rt.console.main`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from agc_rt import console
from agc_rt.console import EXIT_OK, EXIT_STARTUP, EXIT_TRIP, EXIT_USAGE
from agc_rt.errors import AgcError, ConfigError, HardwareError, NotBuilt

__all__ = ["EXIT_OK", "EXIT_TRIP", "EXIT_USAGE", "EXIT_STARTUP", "agc_run", "agc_replay",
           "agc_log", "agc_run_main", "agc_replay_main", "agc_log_main"]


def _fail(message: str, code: int) -> None:
    console.fail("agc-run", message, code)


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}{unit}"
    return f"{value}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The one-screen summary printed at the end of a run."""
    w0, w1 = s["window_s"]
    if w0 < w1:
        window = (f"  steady-state window {w0:.2f}-{w1:.2f} s: "
                  f"max |e| {_fmt(s['max_abs_error_um'], ' um')}   "
                  f"rms {_fmt(s['rms_error_um'], ' um')}   "
                  f"p99.7 {_fmt(s['p99_7_abs_error_um'], ' um')}")
    else:  # a run shorter than the scenario's settling time (--duration, a trip)
        window = f"  steady-state window from {w0:.2f} s: not reached (the run ended at {w1:.2f} s)"
    lines = [
        f"scenario {s['scenario']}  controller {s['controller']}  hardware {s['hardware']}  "
        f"clock {s['clock']}  {s['duration_s']:.3f} s  ({s['stopped_by'] or 'startup failure'})",
        window,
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
    lines.append(f"  log {s.get('log') or '(none)'}")
    return "\n".join(lines)


def _writable_file(path: str, what: str) -> None:
    """Refuse before the run an output file that could not be written after it.

    :raises ConfigError: the folder does not exist or is not writable, or ``path`` is a folder.
    """
    import os

    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{what} {path}: is a directory")
    if not folder.is_dir():
        raise ConfigError(f"{what} {path}: no such directory {str(folder)!r}")
    if not os.access(folder, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{what} {path}: not writable")


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-run")
@console.log_level_option("agc-run")
@click.option("-c", "--config", "configs", multiple=True, type=click.Path(dir_okay=False),
              envvar="AGC_CONFIG", show_envvar=True,
              help="YAML config file, deep-merged over configs/base.yaml in the order given "
                   "(AGC_CONFIG: files separated by ':').")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override one value, e.g. --set controller.wc=30 (value parsed as YAML).")
@click.option("--scenario", default=None, help="Scenario name from configs/scenarios/ or a YAML file.")
@click.option("--controller", default=None,
              help="Controller kind (pid, arc_lugre, arc_lugre_paper, fuzzy_imc) with its tuned "
                   "overlay controller/KIND.yaml.")
@click.option("--untuned", is_flag=True,
              help="With --controller: the kind's own defaults, without the tuned overlay.")
@click.option("--config-dir", default=None, type=click.Path(file_okay=False, exists=True),
              envvar="AGC_CONFIG_DIR", show_envvar=True,
              help="The site directory searched for -c files, scenarios, overlays and bus "
                   "layouts before the shipped ones (default: $CONFIGURATION_DIRECTORY, /etc/agc).")
@click.option("--clock", type=click.Choice(["realtime", "lockstep"]), default=None,
              help="realtime: fixed-rate wall clock; lockstep: virtual time as fast as possible.")
@click.option("--duration", type=console.seconds(), default=None,
              help="Run length [s] (default: the scenario's, or until stopped).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Write the MCAP log here (refused if the file exists, see --overwrite).")
@click.option("--overwrite", is_flag=True, help="Let --log replace an existing file.")
@click.option("--log-dir", default=None, type=click.Path(file_okay=False), envvar="AGC_LOG_DIR",
              show_envvar=True, help="Folder of the start-time named logs (log.dir).")
@click.option("--no-log", is_flag=True, help="Do not write an MCAP log.")
@click.option("--control-socket", default=None, type=click.Path(dir_okay=False),
              envvar="AGC_CONTROL_SOCKET", show_envvar=True,
              help="The operator socket (control.socket; agc-ctl reads the same variable).")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False), default=None,
              help="Write the run's metrics as JSON to this file.")
@click.option("--check", is_flag=True,
              help="Validate everything a run would (config, reference, bus, control socket, log "
                   "folder, summary path) without driving; print the resolved config with where "
                   "each file came from; exit 0 or 3.")
@click.option("-q", "--quiet", is_flag=True, help="No summary on stdout.")
def agc_run(configs: tuple[str, ...], sets: tuple[str, ...], scenario: str | None,
            controller: str | None, untuned: bool, config_dir: str | None,
            clock: str | None, duration: float | None,
            log_path: str | None, overwrite: bool, log_dir: str | None, no_log: bool,
            control_socket: str | None, summary_path: str | None, check: bool,
            quiet: bool) -> None:
    """Run the AGC position loop. With no arguments: the simulated mill, in real time, until stopped."""
    from agc_rt import bringup
    from agc_rt.config import load_tree, resolve, yaml_dump

    import os

    if config_dir:
        os.environ["AGC_CONFIG_DIR"] = config_dir  # agc_rt.config.locations reads it
    overrides = list(sets)
    if clock:
        overrides.append(f"loop.clock={clock}")
    if duration is not None:
        overrides.append(f"loop.duration={duration}")
    if no_log:
        overrides.append("log.enabled=false")
    if log_dir:
        overrides.append(f"log.dir={json.dumps(log_dir)}")
    if overwrite:
        overrides.append("log.overwrite=true")
    if control_socket:
        overrides.append(f"control.socket={json.dumps(control_socket)}")
    sources: list[tuple[str, Path, str]] = []
    try:
        tree = load_tree(configs, overrides, scenario, controller=controller, tuned=not untuned,
                         sources=sources)
        cfg = resolve(tree)
        if summary_path:
            _writable_file(summary_path, "--summary")
        if log_path and not no_log:
            _writable_file(log_path, "--log")
            if Path(log_path).exists() and not overwrite:
                raise ConfigError(f"--log {log_path}: the file exists (give another name, or "
                                  f"--overwrite to replace it)")
        if check:
            from agc_rt.daemon import service

            checked = service.preflight(cfg, Path(log_path) if log_path and not no_log else None)
            _check_opcua(cfg)
            head = [f"# {role}: {path} ({origin})" for role, path, origin in sources]
            console.echo("\n".join([*head, *(f"# checked: {c}" for c in checked),
                                    yaml_dump(cfg.tree)]))
            return
    except (ConfigError, HardwareError, NotBuilt) as err:
        _fail(str(err), EXIT_STARTUP)
    from agc_rt.daemon import service

    try:
        outcome = service.serve(cfg, log_path=None if no_log or not log_path else Path(log_path))
    except (ConfigError, HardwareError, NotBuilt) as err:
        _fail(str(err), EXIT_STARTUP)
    except AgcError as err:
        _fail(str(err), EXIT_STARTUP)
    summary = outcome.summary
    code = EXIT_TRIP if outcome.result.trip else EXIT_OK
    if summary_path:
        try:
            Path(summary_path).write_text(json.dumps(summary, indent=2) + "\n")
        except OSError as err:  # checked before the run; the folder went away meanwhile
            click.echo(f"agc-run: error: --summary {summary_path}: {err.strerror}; the summary "
                       f"follows on stdout", err=True)
            quiet, code = False, max(code, EXIT_STARTUP)
    if not quiet:
        console.echo(format_summary(summary))
    sys.exit(code)


def agc_run_main() -> None:
    """The ``agc-run`` console script."""
    console.main(agc_run, "agc-run")


def _check_opcua(cfg: Any) -> None:
    """``--check`` of the ``opcua`` section: its values and, when enabled, the security rules."""
    from agc_rt.daemon.opcua_link import OpcUaError, check_security, parse_config

    opcua = parse_config(cfg.opcua)
    if opcua.enabled:
        try:
            check_security(opcua)
        except OpcUaError as err:
            raise ConfigError(str(err)) from None


EXIT_MISMATCH = 1  #: agc-replay: the logged controller did not reproduce the log; doctor: problems
EXIT_UNREADABLE = 3  #: agc-replay / agc-log: the file cannot be read as an agc_rt log


def _tool_fail(tool: str, message: str, code: int = EXIT_UNREADABLE) -> None:
    click.echo(f"{tool}: error: {message}", err=True)
    sys.exit(code)


def _warn(tool: str) -> Any:
    return lambda note: click.echo(f"{tool}: warning: {note}", err=True)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-replay")
@console.log_level_option("agc-replay")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--controller", default=None,
              help="Replay another controller kind (with its tuned overlay, as agc-run "
                   "--controller) instead of the logged one.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override one value of the logged config, e.g. --set controller.wc=30.")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False), default=None,
              help="Write the comparison and the logged run's metrics as JSON to this file.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              help="Draw position, reference, error and command to this PNG file.")
@click.option("-q", "--quiet", is_flag=True, help="No report on stdout.")
def agc_replay(logs: tuple[str, ...], controller: str | None, sets: tuple[str, ...],
               summary_path: str | None, plot_path: str | None, quiet: bool) -> None:
    """Re-run a controller on the measurements and references of LOGS (the parts of one run).

    With no override the logged controller and config must reproduce every logged command bit
    for bit (exit 1 if not); with --controller or --set the commands are compared.
    """
    from agc_rt import replay as replay_mod
    from agc_rt.datalog.schema import LogFormatError

    if plot_path:  # before the replay, not after it
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            _tool_fail("agc-replay", "--plot needs matplotlib (pip install 'agc_rt[plot]')",
                       EXIT_USAGE)
    try:
        result = replay_mod.replay(list(logs), controller=controller, sets=sets,
                                   keep_series=plot_path is not None,
                                   log_metrics=summary_path is not None)
        if plot_path:
            replay_mod.plot(result, plot_path)
        if summary_path:
            Path(summary_path).write_text(json.dumps(result.summary(), indent=2) + "\n")
    except (LogFormatError, ConfigError, NotBuilt) as err:
        _tool_fail("agc-replay", str(err))
    except BrokenPipeError:
        raise
    except OSError as err:
        _tool_fail("agc-replay", f"{err.filename or ''}: {err.strerror or err}".lstrip(": "))
    if not quiet:
        console.echo(result.text())
    if result.same_controller and not (result.comparison.bit_exact and result.lifecycle_equal):
        sys.exit(EXIT_MISMATCH)


def agc_replay_main() -> None:
    """The ``agc-replay`` console script."""
    console.main(agc_replay, "agc-replay")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-log")
@console.log_level_option("agc-log")
def agc_log() -> None:
    """Inspect, check, recover and export agc_rt MCAP logs (finished or not)."""


def agc_log_main() -> None:
    """The ``agc-log`` console script."""
    console.main(agc_log, "agc-log")


def _log_command(fn: Any) -> Any:
    """Runs a subcommand body, turning unreadable files into a one-line error (exit 3)."""
    import functools

    from agc_rt.datalog.schema import LogFormatError

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> None:
        try:
            fn(*args, **kwargs)
        except LogFormatError as err:
            _tool_fail("agc-log", str(err))
        except BrokenPipeError:  # agc-log cat ... | head: the reader is done, nothing failed
            console.quiet_stdout()
            sys.exit(0)
        except OSError as err:
            _tool_fail("agc-log", f"{err.filename or ''}: {err.strerror or err}".lstrip(": "))

    return wrapper


_LOG_ARG = click.argument("log", type=click.Path(dir_okay=False))
#: a log time [s]: finite and within what a nanosecond timestamp can hold (uint64)
_LOG_TIME = console.FiniteFloat(min=0.0, max=1.8e10)


@agc_log.command("info")
@_LOG_ARG
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.option("--no-config", is_flag=True, help="Do not print the embedded config.")
@_log_command
def log_info(log: str, as_json: bool, no_config: bool) -> None:
    """Channels, message counts, duration, run metadata and the embedded config."""
    from agc_rt.datalog import logtools

    i = logtools.info(log)
    click.echo(json.dumps(i.as_dict(), indent=2) if as_json else i.text(with_config=not no_config))
    if i.damage and not as_json:
        _warn("agc-log")(i.damage)


def _time_window(start: float | None, end: float | None) -> None:
    """--start and --end: an empty window is a usage error (it printed nothing and said nothing)."""
    if start is not None and end is not None and not start < end:
        raise click.BadParameter(f"{start:g} is not before --end {end:g}", param_hint="'--start'")


@agc_log.command("cat")
@_LOG_ARG
@click.option("--topic", "topics", multiple=True, help="Only this topic (repeatable).")
@click.option("--start", type=_LOG_TIME, default=None, help="From this log time [s].")
@click.option("--end", type=_LOG_TIME, default=None, help="Up to this log time [s] (exclusive).")
@_log_command
def log_cat(log: str, topics: tuple[str, ...], start: float | None, end: float | None) -> None:
    """Messages as JSON lines: topic, sequence, log_time [ns], data."""
    from agc_rt.datalog import logtools

    _time_window(start, end)
    logtools.cat(log, topics, start, end, out=sys.stdout, on_damage=_warn("agc-log"))


@agc_log.command("doctor")
@_LOG_ARG
@_log_command
def log_doctor(log: str) -> None:
    """Check structure, CRCs, schemas and cycle sequence numbers (exit 1 on problems)."""
    from agc_rt.datalog import logtools

    rep = logtools.doctor(log)
    click.echo(rep.text())
    if not rep.ok:
        sys.exit(EXIT_MISMATCH)


@agc_log.command("recover")
@_LOG_ARG
@click.option("-o", "--out", type=click.Path(dir_okay=False), default=None,
              help="Output file (default: NAME.recovered.mcap beside the input).")
@click.option("--overwrite", is_flag=True, help="Replace the output file if it exists.")
@_log_command
def log_recover(log: str, out: str | None, overwrite: bool) -> None:
    """Rewrite every readable record of a killed writer's file into a valid, finished file."""
    from agc_rt.datalog import logtools

    rep = logtools.recover(log, out, overwrite=overwrite)
    click.echo(rep.text())
    if not rep.kept:
        _tool_fail("agc-log", f"{log}: kept nothing: no message of the source was readable")


@agc_log.command("export")
@_LOG_ARG
@click.option("-o", "--out", type=click.Path(dir_okay=False), default=None,
              help="Output .csv or .npz file.")
@click.option("--fields", default="", help="Comma-separated cycle keys (default: all).")
@click.option("--start", type=_LOG_TIME, default=None, help="From this log time [s].")
@click.option("--end", type=_LOG_TIME, default=None, help="Up to this log time [s] (exclusive).")
@click.option("--list", "list_fields", is_flag=True, help="List the cycle keys and exit.")
@click.option("--can", "can_out", type=click.Path(dir_okay=False), default=None,
              help="Write the CAN frames instead, as .asc, .blf, .log (candump), .trc or .csv.")
@_log_command
def log_export(log: str, out: str | None, fields: str, start: float | None, end: float | None,
               list_fields: bool, can_out: str | None) -> None:
    """Chosen /agc/cycle fields as CSV or NumPy .npz columns (or, with --can, the CAN frames in
    a format CAN tools read)."""
    from agc_rt.datalog import logtools

    _time_window(start, end)
    if can_out:
        from agc_rt.datalog.can_export import CAN_SUFFIXES, export_can

        cycle_only = [name for name, given in (("-o/--out", out), ("--fields", fields),
                                               ("--start", start is not None),
                                               ("--end", end is not None),
                                               ("--list", list_fields)) if given]
        if cycle_only:  # they would be ignored: every frame of the log is written
            raise click.UsageError(f"--can writes every CAN frame of the log; "
                                   f"{', '.join(cycle_only)} are for a cycle export")
        if Path(can_out).suffix.lower() not in CAN_SUFFIXES:
            raise click.UsageError(f"--can {can_out}: the suffix chooses the format, one of "
                                   f"{', '.join(CAN_SUFFIXES)}")
        written, skipped = export_can(log, can_out)
        left_out = (f" ({skipped} remote/error frames left out: the format has none)"
                    if skipped else "")
        click.echo(f"wrote {written} CAN frames to {can_out}{left_out}")
        return
    if list_fields:
        click.echo("\n".join(logtools.cycle_keys(log)))
        return
    if not out:
        raise click.UsageError("give the output file with -o/--out (.csv or .npz)")
    keys = [k.strip() for k in fields.split(",") if k.strip()]
    n, keys, note = logtools.export(log, out, keys, start, end)
    click.echo(f"wrote {n} rows x {len(keys)} fields to {out}")
    if note:
        _warn("agc-log")(note)
