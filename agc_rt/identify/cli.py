"""``agc-identify``: commission a cylinder (``run``) or fit logs again offline (``fit``).

Exit codes (agc_rt.console): 0 done (overlay written), 1 an experiment tripped or was aborted
(drive in its safe state, no overlay), 2 usage, 3 start-up failure or unusable input (bad
config, bring-up, logs that are not identification runs, damaged, too short, or that support no
fit; no overlay), 4 internal error.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import click

from agc_rt import console
from agc_rt.errors import AgcError, ConfigError, HardwareError

EXIT_OK, EXIT_ABORTED, EXIT_USAGE, EXIT_STARTUP = 0, 1, 2, 3
EXIT_FIT = EXIT_STARTUP  #: unusable input: the project's code for unreadable input


def _fail(message: str, code: int) -> None:
    click.echo(f"agc-identify: error: {message}", err=True)
    sys.exit(code)


def _length(text: str, what: str) -> float:
    """A length in m, or with a unit: '82.2mm', '50um'."""
    t = text.strip().lower()
    scale = 1.0
    for unit, f in (("mm/s", 1e-3), ("um/s", 1e-6), ("m/s", 1.0), ("mm", 1e-3), ("um", 1e-6),
                    ("m", 1.0)):
        if t.endswith(unit):
            t, scale = t[: -len(unit)], f
            break
    try:
        value = float(t) * scale
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a number (m, or with mm/um)", param_hint=what)
    if value != value or value in (float("inf"), float("-inf")):
        raise click.BadParameter(f"{text!r} must be finite", param_hint=what)
    return value


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-identify")
@console.log_level_option("agc-identify")
def main() -> None:
    """Identify the cylinder's model on the mill (docs/commissioning.md)."""


def console_main() -> None:
    """The ``agc-identify`` console script."""
    console.main(main, "agc-identify")


def fit_and_write(paths: Sequence[Path], overlay: Path, report: Path | None,
                  started: float) -> None:
    from agc_rt.identify import data, fit, overlay as ov, solve

    try:
        logs = solve.load_logs(paths)
        ident = solve.identify(logs)
        text, values = ov.render(ident)
    except data.NotIdentificationData as err:
        _fail(f"{err}; no overlay written", EXIT_FIT)
    except fit.FitError as err:
        _fail(f"{err}; no overlay written", EXIT_FIT)
    except ConfigError as err:
        _fail(f"the identified model is not a valid configuration ({err}); no overlay written",
              EXIT_FIT)
    if not values:
        _fail("no parameter was identified well enough to write; no overlay written "
              "(see the report for the intervals)" if report else
              "no parameter was identified well enough to write; no overlay written", EXIT_FIT)
    ov.write(overlay, text)
    wall = time.perf_counter() - started
    click.echo(f"agc-identify: {len(values)} plant values -> {overlay} (fit {wall:.1f} s)")
    for e in ident.estimates.values():
        mark = "" if ident.trusted(e.name) else "   NOT TRUSTED (configured value kept)"
        width = f"+-{100 * e.rel_ci:.1f} %" if e.rel_ci < 1e3 else "unbounded"
        click.echo(f"  {e.name:<7} {e.value:12.6g} {e.unit:<11} 95 % {width}{mark}")
    for note in ident.notes:
        click.echo(f"  not identified: {note}")
    if report is not None:
        from agc_rt.identify import report as rep

        path, note = rep.write(ident, report, wall_s=wall)
        click.echo(f"agc-identify: report -> {path}{note}")


@main.command("fit")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--overlay", "overlay", default="identified.yaml", show_default=True,
              type=click.Path(dir_okay=False), help="Write the site overlay here.")
@click.option("--report", "report", default=None, type=click.Path(dir_okay=False),
              help="Also write a Markdown report (with PNGs beside it if matplotlib is there).")
def fit_cmd(logs: tuple[str, ...], overlay: str, report: str | None) -> None:
    """Fit the model from experiment logs (made by `agc-identify run`)."""
    fit_and_write([Path(p) for p in logs], Path(overlay), Path(report) if report else None,
                  time.perf_counter())


@main.command("run")
@click.option("-c", "--config", "configs", multiple=True, type=click.Path(dir_okay=False),
              help="YAML config file, as for agc-run (site, plant model, hardware).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override one value.")
@click.option("--window", nargs=2, required=True, metavar="LO HI",
              help="Stroke window every experiment stays in, e.g. 75mm 95mm (m without a unit).")
@click.option("--v-max", "v_max", default="10mm/s", show_default=True,
              help="Fastest piston speed an experiment asks for.")
@click.option("--e-max", "e_max", default="0.5mm", show_default=True,
              help="Following error that aborts an experiment (an end stop or jam).")
@click.option("--experiments", default="motor,sweep,presliding,mass", show_default=True,
              help="Comma-separated experiments, in order.")
@click.option("--clock", type=click.Choice(["realtime", "lockstep"]), default=None,
              help="lockstep only with a simulated mill.")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Folder for the logs, overlay and report (default logs/identify-<time>).")
def run_cmd(configs: tuple[str, ...], sets: tuple[str, ...], window: tuple[str, str],
            v_max: str, e_max: str, experiments: str, clock: str | None,
            out_dir: str | None) -> None:
    """Run the commissioning sequence through the daemon, then fit and write the overlay."""
    from agc_rt.config import load_tree
    from agc_rt.identify import fit, sequence

    try:  # before any mill time is spent
        fit.need_scipy()
    except fit.FitError as err:
        _fail(str(err), EXIT_STARTUP)
    w_lo, w_hi = _length(window[0], "--window"), _length(window[1], "--window")
    overrides = list(sets) + ([f"loop.clock={clock}"] if clock else [])
    names = [n.strip() for n in experiments.split(",") if n.strip()]
    try:
        win = sequence.Window(w_lo, w_hi, _length(v_max, "--v-max"),
                              e_max=_length(e_max, "--e-max"))
        tree = load_tree(configs, overrides)
        out = Path(out_dir) if out_dir else Path(tree.get("log", {}).get("dir", "logs")) / (
            "identify-" + _dt.datetime.now().strftime("%Y%m%d-%H%M%S"))
        for name in names:
            sequence.experiment_tree(tree, name, win)
            if (out / f"{name}.mcap").exists():  # before any mill time is spent
                raise ConfigError(f"--out {out}: {name}.mcap is there from an earlier run, and "
                                  f"a log is never overwritten; give another --out")
    except ConfigError as err:
        _fail(str(err), EXIT_STARTUP)
    except OSError as err:
        _fail(f"cannot read a config file: {err}", EXIT_STARTUP)

    def progress(r: Any) -> None:
        state = "ok" if r.ok else "FAILED"
        click.echo(f"agc-identify: {r.name:<11} {state}  {r.mill_s:6.2f} s mill, "
                   f"{r.wall_s:6.2f} s wall, stroke {r.stroke[0] * 1e3:.3f}-"
                   f"{r.stroke[1] * 1e3:.3f} mm -> {r.log}", err=True)

    try:
        results = sequence.run_sequence(tree, win, out, experiments=names, progress=progress)
    except sequence.IdentifyAborted as err:
        r = err.result
        _fail(f"{r.name} {r.reason}; the drive is disabled, the sequence stopped, no overlay "
              f"written (log: {r.log})", EXIT_ABORTED)
    except ConfigError as err:
        _fail(str(err), EXIT_STARTUP)
    except HardwareError as err:
        _fail(f"bring-up failed: {err}", EXIT_STARTUP)
    except AgcError as err:
        _fail(str(err), EXIT_STARTUP)
    mill = sum(r.mill_s for r in results)
    lo = min(r.stroke[0] for r in results)
    hi = max(r.stroke[1] for r in results)
    click.echo(f"agc-identify: sequence done: {mill:.1f} s of mill time, stroke used "
               f"{lo * 1e3:.3f}-{hi * 1e3:.3f} mm ({(hi - lo) * 1e3:.2f} mm)", err=True)
    fit_and_write([r.log for r in results], out / "overlay.yaml", out / "report.md",
                  time.perf_counter())
