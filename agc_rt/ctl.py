"""``agc-ctl``: the operator's client of a running ``agc-run`` (docs/daemon.md).

Positions take a unit suffix (``82.1mm``, ``82100um``, ``0.0821m``; a bare number is metres);
everything on the wire is SI. Exit codes: 0 done, 1 refused by the daemon, 2 usage,
3 no daemon or no answer, 4 internal error (:mod:`agc_rt.console`).
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path
from typing import Any

import click

from agc_rt import console
from agc_rt.daemon.control_socket import ControlClientError, client_socket_paths, request

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_DAEMON = 0, 1, 2, 3
_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6}
_POSITION = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(m|mm|um|µm)?\s*$")


def parse_position(text: str) -> float:
    """``"82.1mm"`` -> 0.0821 [m]. :raises click.BadParameter:"""
    m = _POSITION.match(text)
    if not m:
        raise click.BadParameter(f"{text!r}: expected a number with an optional unit m, mm or um "
                                 f"(e.g. 82.1mm)")
    return float(m.group(1)) * _UNITS[m.group(2) or "m"]


class _Position(click.ParamType):
    name = "POSITION"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        if isinstance(value, float):
            return value
        try:
            return parse_position(str(value))
        except click.BadParameter as err:
            self.fail(err.message, param, ctx)


def _socket(ctx: click.Context) -> Path:
    chosen = ctx.obj["socket"]
    if chosen:
        return Path(chosen)
    candidates = client_socket_paths()
    return next((p for p in candidates if p.exists()), candidates[-1])


def _send(ctx: click.Context, message: dict[str, Any]) -> dict[str, Any]:
    path = _socket(ctx)
    try:
        return request(path, message, timeout=ctx.obj["timeout"])
    except ControlClientError as err:
        click.echo(f"agc-ctl: {err}", err=True)
        sys.exit(EXIT_NO_DAEMON)


def _mm(x: Any, digits: int = 4) -> str:
    return "-" if x is None else f"{x * 1e3:.{digits}f} mm"


def format_status(s: dict[str, Any]) -> str:
    """The human view of a status reply."""
    c = s.get("counters") or {}
    periods = c.get("cycles", 0) + c.get("missed", 0)
    err = s.get("error")
    lines = [
        f"state     {s['state']}   controller {s.get('controller') or '-'}   t {s.get('t', 0):.3f} s",
        f"position  {_mm(s.get('x'))}   set-point {_mm(s.get('x_ref'))}   error "
        f"{'-' if err is None else f'{err * 1e6:+.2f} um'}",
        f"speed     {'-' if s.get('omega') is None else format(s['omega'], '.2f')} rad/s command   "
        f"drive {s.get('drive') or '-'}{' (enabled)' if s.get('drive_enabled') else ''}",
    ]
    if s.get("p_a") is not None and s.get("p_b") is not None:
        lines.append(f"pressure  {s['p_a'] / 1e6:.3f} / {s['p_b'] / 1e6:.3f} MPa")
    move = s.get("move")
    if move:
        lines.append(f"move      {_mm(move['x_from'])} -> {_mm(move['x_to'])} in "
                     f"{move['duration']:g} s, {move['remaining']:.3f} s left")
    trip = s.get("trip")
    if trip:
        lines.append(f"TRIP      {trip['reason']}  [{trip['rule']}, {trip['reaction']}] at "
                     f"t={trip['t']:.3f} s  (agc-ctl reset, then agc-ctl start)")
    lines.append(f"counters  cycles {c.get('cycles', 0)}   missed {c.get('missed', 0)} "
                 f"({100.0 * c.get('missed', 0) / max(periods, 1):.2f} %)   overruns "
                 f"{c.get('overruns', 0)}   holds {c.get('holds', 0)}   trips {c.get('trips', 0)}")
    timing = s.get("timing")
    if timing:
        lines.append(f"timing    {timing['rate_hz']:g} Hz   this window: lateness max "
                     f"{timing['window_lateness_max_us']:.0f} us, compute max "
                     f"{timing['window_compute_max_us']:.0f} us, missed {timing['window_missed']}")
    state = f"  ({s['log_state']})" if s.get("log_state") else ""
    lines.append(f"log       {s.get('log') or '(none)'}{state}")
    return "\n".join(lines)


def _finish(ctx: click.Context, reply: dict[str, Any]) -> None:
    if ctx.obj["json"]:
        click.echo(json.dumps(reply, indent=2))
    elif reply.get("ok"):
        click.echo(reply.get("message", "ok"))
    if not reply.get("ok"):
        if not ctx.obj["json"]:
            click.echo(f"agc-ctl: refused: {reply.get('error', 'no reason given')}", err=True)
        sys.exit(EXIT_REFUSED)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-ctl")
@console.log_level_option("agc-ctl")
@click.option("--socket", "socket_path", default=None, type=click.Path(dir_okay=False),
              help="The daemon's control socket (default: $AGC_CONTROL_SOCKET, "
                   "/run/agc/control.sock, $XDG_RUNTIME_DIR/agc-run/control.sock, "
                   "$TMPDIR/agc-run-$UID/control.sock: the first that exists).")
@click.option("--json", "as_json", is_flag=True, help="Print the daemon's raw JSON reply.")
@click.option("--timeout", default=5.0, show_default=True, type=click.FloatRange(min=0.01),
              help="Seconds to wait for an answer.")
@click.pass_context
def main(ctx: click.Context, socket_path: str | None, as_json: bool, timeout: float) -> None:
    """Command a running agc-run: status, move, hold, stop, start, reset, controller, get, set."""
    ctx.obj = {"socket": socket_path, "json": as_json, "timeout": timeout}


@main.command()
@click.option("--watch", type=click.FloatRange(min=0.1), default=None, metavar="SECONDS",
              help="Repeat every SECONDS until interrupted.")
@click.pass_context
def status(ctx: click.Context, watch: float | None) -> None:
    """State, position, error, controller and counters."""
    while True:
        reply = _send(ctx, {"cmd": "status"})
        if ctx.obj["json"]:
            click.echo(json.dumps(reply, indent=2))
        elif reply.get("status"):
            click.echo(format_status(reply["status"]))
        if not reply.get("ok"):
            _finish(ctx, reply)
        if watch is None:
            return
        click.echo("")
        time.sleep(watch)


@main.command()
@click.argument("position", type=_Position())
@click.option("-d", "--duration", type=console.seconds(),
              default=1.0, show_default=True, help="Length of the S-curve [s].")
@click.option("--wait", is_flag=True, help="Wait until the move is done and print the status.")
@click.pass_context
def move(ctx: click.Context, position: float, duration: float, wait: bool) -> None:
    """Move to POSITION by an S-curve of the given duration (e.g. agc-ctl move 82.1mm -d 2)."""
    reply = _send(ctx, {"cmd": "move", "x": position, "duration": duration})
    _finish(ctx, reply)
    if wait:
        t_end = time.monotonic() + duration * 10.0 + ctx.obj["timeout"]
        while time.monotonic() < t_end:
            s = _send(ctx, {"cmd": "status"}).get("status") or {}
            m = s.get("move")
            if s.get("state") != "active" or not m or m.get("remaining", 0.0) <= 0.0:
                if not ctx.obj["json"]:
                    click.echo(format_status(s))
                if s.get("state") != "active":
                    click.echo(f"agc-ctl: the move did not finish: {s.get('state')}", err=True)
                    sys.exit(EXIT_REFUSED)
                return
            time.sleep(min(0.1, max(duration / 20.0, 0.01)))
        click.echo("agc-ctl: gave up waiting for the move", err=True)
        sys.exit(EXIT_NO_DAEMON)


def _simple(name: str, text: str) -> None:
    @main.command(name=name, help=text)
    @click.pass_context
    def command(ctx: click.Context) -> None:
        _finish(ctx, _send(ctx, {"cmd": name}))


_simple("hold", "Hold the current set-point (ends a move).")
_simple("stop", "Ramp the speed to zero and disable the drive; the daemon stays up.")
_simple("start", "Enable the drive and hold the measured position.")
_simple("reset", "Clear a trip (the drive stays disabled until start).")


@main.command()
@click.argument("kind")
@click.pass_context
def controller(ctx: click.Context, kind: str) -> None:
    """Choose the controller for the next run (while stopped or tripped)."""
    _finish(ctx, _send(ctx, {"cmd": "controller", "kind": kind}))


@main.command()
@click.argument("name", required=False)
@click.pass_context
def get(ctx: click.Context, name: str | None) -> None:
    """Print a run-time parameter (e.g. controller.k1), or all that can be set now."""
    reply = _send(ctx, {"cmd": "get", "name": name} if name else {"cmd": "params"})
    if reply.get("ok") and not ctx.obj["json"]:
        value = reply.get("message")
        if isinstance(value, dict):
            click.echo("\n".join(f"{k:<28} {'derived' if v is None else format(v, '.6g')}"
                                  for k, v in value.items()))
        else:
            click.echo("derived" if value is None else format(value, ".6g"))
        return
    _finish(ctx, reply)


# ignore_unknown_options: a negative value (``safety.x_min -0.001``) is a value, not an option
@main.command(name="set", context_settings={"ignore_unknown_options": True})
@click.argument("name")
@click.argument("value", required=False)
@click.pass_context
def set_param(ctx: click.Context, name: str, value: str | None) -> None:
    """Set a run-time parameter from the next cycle (e.g. agc-ctl set controller.kp_flow 250, or
    controller.kp_flow=250 as agc-run's --set writes it)."""
    if value is None and "=" in name:
        name, _, value = name.partition("=")
    if value is None:
        raise click.UsageError("Missing argument 'VALUE'.")
    number = console.FiniteFloat().convert(value, None, ctx)
    _finish(ctx, _send(ctx, {"cmd": "set", "name": name, "value": number}))


def console_main() -> None:
    """The ``agc-ctl`` console script."""
    console.main(main, "agc-ctl")
