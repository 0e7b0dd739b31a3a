"""What every console script shares: the exit codes, ``--version``, ``--log-level`` and the
outermost error handler.

Exit codes (the public surface, README "Exit codes"; the systemd unit's restart policy keys on
them):

====  ==========================================================================================
0     clean stop (or the requested output was produced)
1     trip; agc-replay: the log did not reproduce; agc-log doctor: problems; agc-ctl: refused
2     usage: a bad option or argument
3     start-up failure or unreadable input (bad config, bus that does not open, damaged log)
4     internal error: an exception nobody expected. One line on stderr names it; the traceback
      goes to the journal at debug level (``--log-level debug`` shows it on a terminal)
====  ==========================================================================================

A closed stdout (``agc-log cat LOG | head``) ends the command quietly with the code it would
have had: the reader chose to stop reading, nothing failed.
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, NoReturn

import click

EXIT_OK, EXIT_TRIP, EXIT_USAGE, EXIT_STARTUP, EXIT_INTERNAL = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130  #: Ctrl-C before the loop took over the signals (nothing was driven)

log = logging.getLogger("agc_rt")


def version_text() -> str:
    """``agc_rt 0.2.0 (git v0.2.0-12-gabc1234)``: the installed version and, when agc_rt runs
    from a git checkout, its ``git describe``."""
    from importlib import metadata

    import agc_rt

    try:
        version = metadata.version("agc_rt")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        version = agc_rt.__version__
    describe = source_describe()
    return f"agc_rt {version}" + (f" (git {describe})" if describe else " (not a git checkout)")


def source_describe() -> str:
    """``git describe --always --dirty --tags`` when agc_rt runs from a git checkout, else "".
    An installed copy (site-packages) is no checkout, even inside one's folder tree."""
    import agc_rt

    src = Path(agc_rt.__file__).resolve().parent.parent
    if not (src / ".git").exists():
        return ""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=src,
                             capture_output=True, text=True, timeout=5.0, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def version_option(tool: str) -> Callable[[Any], Any]:
    """``--version`` for the click command of the console script ``tool``."""

    def show(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
        if value and not ctx.resilient_parsing:
            click.echo(f"{tool} {version_text().removeprefix('agc_rt ')}")
            ctx.exit(EXIT_OK)

    return click.option("--version", is_flag=True, expose_value=False, is_eager=True,
                        callback=show, help="Print the version (and git describe) and exit.")


LEVELS = ("debug", "info", "warning", "error")


def log_level_option(tool: str) -> Callable[[Any], Any]:
    """``--log-level`` for the command of ``tool``; sets up stdlib logging (agc_rt.journal)."""

    def setup(ctx: click.Context, _param: click.Parameter, value: str) -> str:
        from agc_rt import journal

        journal.setup(tool, value)
        return value

    return click.option("--log-level", type=click.Choice(LEVELS), default="info",
                        show_default=True, expose_value=False, is_eager=True, callback=setup,
                        help="Diagnostics at this level and above go to stderr (the journal "
                             "under systemd, with syslog priorities).")


class FiniteFloat(click.FloatRange):
    """A float option within [min, max] that is also finite (click's FloatRange lets NaN by)."""

    name = "float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return rv


def seconds(max_s: float = 1.0e9) -> FiniteFloat:
    """A duration option [s]: finite, > 0, at most ``max_s`` (1e9 s: 31 years)."""
    return FiniteFloat(min=0.0, max=max_s, min_open=True)


def quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the interpreter's final flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def echo(text: str) -> None:
    """``click.echo`` to stdout that survives a reader that went away (``| head``)."""
    try:
        click.echo(text)
    except BrokenPipeError:
        quiet_stdout()


def fail(tool: str, message: str, code: int) -> NoReturn:
    """One line on stderr, then exit with ``code``."""
    click.echo(f"{tool}: error: {message}", err=True)
    sys.exit(code)


def main(command: click.Command, name: str, args: list[str] | None = None) -> NoReturn:
    """Run a click ``command`` as the console script ``name`` with the exit codes above.

    click's own errors keep their codes (usage 2); ``SystemExit`` passes through; a broken pipe
    on stdout ends quietly; anything else is an internal error: one line, exit 4.
    """
    try:
        rc = command.main(args=args, prog_name=name, standalone_mode=False)
    except click.exceptions.Exit as ex:
        rc = ex.exit_code
    except click.UsageError as err:  # one line, not click's three
        hint = f" (see {err.ctx.command_path} --help)" if err.ctx is not None else ""
        click.echo(f"{name}: error: {err.format_message()}{hint}", err=True)
        rc = err.exit_code
    except click.ClickException as err:
        click.echo(f"{name}: error: {err.format_message()}", err=True)
        rc = err.exit_code
    except click.exceptions.Abort:  # click's own wrapping of Ctrl-C / EOF at a prompt
        click.echo(f"{name}: interrupted", err=True)
        rc = EXIT_INTERRUPTED
    except KeyboardInterrupt:
        click.echo(f"{name}: interrupted", err=True)
        rc = EXIT_INTERRUPTED
    except BrokenPipeError:
        quiet_stdout()
        rc = EXIT_OK
    except SystemExit:
        raise
    except Exception as err:  # the last line of defence: never a traceback, never exit 1
        log.debug("internal error in %s", name, exc_info=True)
        text = str(err).replace("\n", " ")
        click.echo(f"{name}: internal error: {type(err).__name__}: {text} (a bug; the traceback "
                   f"is logged at debug level: --log-level debug)", err=True)
        rc = EXIT_INTERNAL
    try:
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):
        quiet_stdout()
    sys.exit(rc if isinstance(rc, int) else EXIT_OK)
