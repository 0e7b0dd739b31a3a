"""``agc-sim``: the simulated mill as its own process on a named CAN bus.

    agc-sim --interface socketcan --channel vcan0            # serve until Ctrl-C
    agc-run -c configs/site/simulated-can.yaml --set hardware.simulate=false \\
        --set hardware.bus.interface=socketcan --set hardware.bus.channel=vcan0 --clock lockstep

The plant, sensors, seed and initial position come from the same config files as ``agc-run``
(``-c``/``--set``/``--scenario``), and the node ids from its ``hardware`` layout, so both sides
agree. The mill serves the bus from a thread (threaded mode); ``--clock sync`` (default) runs
its clock on the SYNC, so an ``agc-run --clock lockstep`` against it is deterministic.
Exit codes: 0 stopped, 2 usage, 3 the bus or config could not be opened.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

import can
import click

from agc_rt.config import build, load
from agc_rt.errors import AgcError, ConfigError
from sim_backend.mill import MillNodes, SimulatedMill
from sim_backend.sensors import SensorParams


def _node_ids(cfg: Any) -> MillNodes:
    """Node ids from the cia402 layout (the mill's defaults when the config uses another kind)."""
    if cfg.hardware.get("kind") != "cia402":
        return MillNodes()
    from drivers.cia402.plugin import ROLES_BY_PROFILE, parse

    _, layout = parse(cfg.options("hardware"))
    ids = {ROLES_BY_PROFILE[s.profile]: s.node_id for s in layout.nodes.values()
           if s.profile in ROLES_BY_PROFILE}
    return MillNodes(drive=ids.get("drive"), encoder=ids.get("encoder"), pressure=ids.get("pressure"))


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-c", "--config", "configs", multiple=True, type=click.Path(dir_okay=False),
              help="YAML config file(s), as for agc-run (plant, sensors, run.seed, run.x0, layout).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override one value.")
@click.option("--scenario", default=None, help="Scenario (its plant and disturbance).")
@click.option("--interface", default="socketcan", show_default=True, help="python-can interface.")
@click.option("--channel", default="vcan0", show_default=True, help="CAN channel, e.g. vcan0.")
@click.option("--clock", type=click.Choice(["sync", "wall"]), default="sync", show_default=True,
              help="sync: simulation time = SYNC count x period; wall: heartbeats on the wall clock.")
@click.option("--duration", type=float, default=None, help="Stop after this many wall-clock seconds.")
def main(configs: tuple[str, ...], sets: tuple[str, ...], scenario: str | None, interface: str,
         channel: str, clock: str, duration: float | None) -> None:
    """Serve the simulated mill (CiA 402 drive, CiA 406 encoder, CiA 404 pressures) on a CAN bus."""
    try:
        cfg = load(configs, sets, scenario)
        sensors = build(SensorParams, {"seed": cfg.run.seed, **cfg.sensors}, "sensors")
        nodes = _node_ids(cfg)
    except AgcError as err:
        click.echo(f"agc-sim: error: {err}", err=True)
        sys.exit(3)
    try:
        bus = can.Bus(interface=interface, channel=channel, ignore_config=True)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        click.echo(f"agc-sim: error: cannot open {interface} channel {channel!r}: {err}", err=True)
        sys.exit(3)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        mill = SimulatedMill(cfg.plant, bus, sensors=sensors, x0=cfg.run.x0, nodes=nodes,
                             period=cfg.loop.dt, clock=clock,  # type: ignore[arg-type]
                             substeps=cfg.options("hardware").get("substeps"), own_bus=True)
    except (ConfigError, ValueError) as err:
        bus.shutdown()
        click.echo(f"agc-sim: error: {err}", err=True)
        sys.exit(3)
    with mill:
        mill.start()
        ids = ", ".join(f"{n} {i}" for n, i in nodes.items())
        click.echo(f"agc-sim: serving {ids} on {interface} {channel} (clock {clock})", err=True)
        stop.wait(duration)
    click.echo(f"agc-sim: stopped after {mill.sync_count} SYNCs", err=True)


if __name__ == "__main__":
    main()
