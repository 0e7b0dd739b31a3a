"""``agc-sim``: the simulated mill as its own process on a named CAN bus.

    agc-sim --interface socketcan --channel vcan0            # serve until Ctrl-C
    agc-run -c configs/site/simulated-can.yaml --set hardware.simulate=false \\
        --set hardware.bus.interface=socketcan --set hardware.bus.channel=vcan0 --clock lockstep

The plant, sensors, seed and initial position come from the same config files as ``agc-run``
(``-c``/``--set``/``--scenario``), and the node ids from its ``hardware`` layout, so both sides
agree. The mill serves the bus from a thread (threaded mode); ``--clock sync`` (default) runs
its clock on the SYNC, so an ``agc-run --clock lockstep`` against it is deterministic.
The bus is the one the options name, else the config's ``hardware.bus``, so one site file serves
both sides (``--bus-option key=value`` adds interface arguments). On ``udp_multicast`` the mill
never hears its own frames back (:class:`drivers.canbus.NoEcho`). ``--record FILE`` writes what
the mill did at every SYNC (drive state, output, speed, position) when it stops. SIGUSR1 makes
the drive fault (EMCY 0x2310, FAULT) at once, for fault and reset drills. A node the master made
SYNC producer (0x1005 bit 30, ``hardware.sync.producer: node``) sends the SYNC on the wall clock;
SIGUSR2 silences that producer while the nodes live on.

The devices agc-sim stands in for have processors of their own: their heartbeats, TPDOs and
SYNC keep time whatever the controller's host is doing. So agc-sim takes SCHED_FIFO
``--priority`` (default 60, above agc-run's loop at 50: neither the controller under test nor the
host's other work can starve the simulated devices) and locks its memory, before its threads
start, so they all inherit it. Where the host refuses (no CAP_SYS_NICE) it says so once and
serves on at the default policy; ``--priority 0`` keeps the default policy on purpose.
Before it serves, agc-sim asks each of its node ids for its device type and listens for
``PROBE_S``: a node that answers, or sends a heartbeat or EMCY, means another device has that id
(a second agc-sim on the channel, or the stand's real drive), and agc-sim refuses to serve.
Exit codes: 0 stopped, 2 usage, 3 the bus, config or record file could not be opened, or a
node id is taken, 4 internal error.
"""

from __future__ import annotations

import csv
import signal
import sys
import threading
import time
from typing import Any

import can
import click

import agc_rt.console as console
from agc_rt.config import RtConfig, apply_set, build, load
from agc_rt.daemon import rt
from agc_rt.errors import AgcError, ConfigError
from drivers.canbus import BusConfig, open_bus
from sim_backend.mill import MillNodes, SimulatedMill, SyncRecord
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


def _bus(cfg: Any, interface: str | None, channel: str | None,
         bus_options: tuple[str, ...]) -> BusConfig:
    """The bus to serve: the options given, else the config's ``hardware.bus`` (so agc-sim and
    agc-run read one file), else socketcan vcan0. :raises ConfigError:"""
    shared: dict[str, Any] = {}
    if cfg.hardware.get("kind") == "cia402":
        from drivers.cia402.plugin import parse

        conf, _ = parse(cfg.options("hardware"))
        if conf.bus.interface != "virtual":  # an in-process channel is no use to another process
            shared = {"interface": conf.bus.interface, "channel": conf.bus.channel,
                      "bitrate": conf.bus.bitrate, "options": dict(conf.bus.options or {})}
    options: dict[str, Any] = dict(shared.get("options", {}))
    for assignment in bus_options:  # each checked by _key_value as the command line is read
        options = apply_set(options, assignment)
    return build(BusConfig, {"interface": interface or shared.get("interface", "socketcan"),
                             "channel": channel or shared.get("channel", "vcan0"),
                             "bitrate": shared.get("bitrate", 1_000_000),
                             "options": options or None}, "bus")


#: [s] how long agc-sim listens for another device with one of its node ids before serving
PROBE_S = 0.25


def _nodes_already_on(bus: can.BusABC, nodes: MillNodes) -> list[str]:
    """The simulated nodes whose id another device on this bus already has: a second agc-sim on
    the same channel, or, on a stand's bus, the real drive or sensor. Two nodes of one id would
    both answer every SDO and send every PDO; the master would read either. Each node is asked
    for its device type (SDO upload 0x1000:00, which any CANopen device answers), and whatever
    a node of that id sends meanwhile (an SDO answer, a heartbeat or boot-up, an EMCY) claims it."""
    ids = {nid: name for name, nid in nodes.items()}
    for nid in ids:
        bus.send(can.Message(arbitration_id=0x600 + nid, is_extended_id=False,
                             data=bytes([0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0])))
    seen: set[int] = set()
    deadline = time.monotonic() + PROBE_S
    while (left := deadline - time.monotonic()) > 0:
        msg = bus.recv(left)
        if msg is None or msg.is_extended_id or msg.is_error_frame:
            continue
        function, nid = msg.arbitration_id & 0x780, msg.arbitration_id & 0x7F
        if nid in ids and function in (0x580, 0x700, 0x080):
            seen.add(nid)
    return [f"{ids[n]} {n}" for n in sorted(seen)]


def _key_value(assignment: str) -> str:
    """A ``--bus-option`` as typed, checked for its form (a usage error, exit 2)."""
    key, sep, _ = assignment.partition("=")
    if not sep or not key.strip() or "." in key:
        raise click.BadParameter(f"{assignment!r}: expected key=value")
    return assignment


def _realtime(priority: int) -> None:
    """SCHED_FIFO ``priority`` and locked memory for this thread and every thread started after
    it (the mill's); a refusal is said once, and the mill serves on."""
    if not priority:
        return
    report = rt.apply(RtConfig(priority=priority, mlockall=True, gc="default",
                               switch_interval=None, timer_slack_ns=None, cpu_dma_latency=False))
    for line in report.refused:
        click.echo(f"agc-sim: warning: real-time setup: {line}; the simulated devices' timing "
                   "now depends on the host's load (going on)", err=True)


def _write_record(path: str, history: list[SyncRecord]) -> None:
    """The mill's record, one line per SYNC (and per free-run step), as CSV."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["k", "t_s", "synced", "drive", "u_rad_s", "n_rad_s", "x_m"])
        for r in history:
            out.writerow([r.k, repr(r.t), int(r.synced), r.drive.name, repr(r.u), repr(r.n),
                          repr(r.x)])


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-sim")
@console.log_level_option("agc-sim")
@click.option("-c", "--config", "configs", multiple=True, type=click.Path(dir_okay=False),
              help="YAML config file(s), as for agc-run (plant, sensors, run.seed, run.x0, layout, bus).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override one value.")
@click.option("--scenario", default=None, help="Scenario (its plant and disturbance).")
@click.option("--interface", default=None,
              help="python-can interface (default: the config's hardware.bus, else socketcan).")
@click.option("--channel", default=None,
              help="CAN channel, e.g. vcan0 (default: the config's hardware.bus, else vcan0).")
@click.option("--bus-option", "bus_options", multiple=True, metavar="KEY=VALUE",
              callback=lambda ctx, param, values: tuple(_key_value(v) for v in values),
              help="Extra keyword argument for can.Bus, e.g. port=43114 (value parsed as YAML).")
@click.option("--clock", type=click.Choice(["sync", "wall"]), default="sync", show_default=True,
              help="sync: simulation time = SYNC count x period; wall: heartbeats, the drive's "
                   "watchdog and, when no SYNC comes, the plant on the wall clock.")
@click.option("--duration", type=console.seconds(), default=None,
              help="Stop after this many wall-clock seconds.")
@click.option("--priority", type=click.IntRange(0, 99), default=60, show_default=True,
              help="SCHED_FIFO priority of the simulated devices (0: keep the default policy).")
@click.option("--record", "record", type=click.Path(dir_okay=False), default=None,
              help="Write the mill's record (one CSV line per SYNC) here when it stops.")
def main(configs: tuple[str, ...], sets: tuple[str, ...], scenario: str | None,
         interface: str | None, channel: str | None, bus_options: tuple[str, ...], clock: str,
         duration: float | None, priority: int, record: str | None) -> None:
    """Serve the simulated mill (CiA 402 drive, CiA 406 encoder, CiA 404 pressures) on a CAN bus."""
    try:
        cfg = load(configs, sets, scenario)
        sensors = build(SensorParams, {"seed": cfg.run.seed, **cfg.sensors}, "sensors")
        nodes = _node_ids(cfg)
        bus_cfg = _bus(cfg, interface, channel, bus_options)
        if record is not None:
            open(record, "w").close()  # a record that cannot be written fails now, not at the end
        bus = open_bus(bus_cfg)
    except OSError as err:
        click.echo(f"agc-sim: error: cannot write the record {record}: {err.strerror}", err=True)
        sys.exit(3)
    except AgcError as err:
        click.echo(f"agc-sim: error: {err}", err=True)
        sys.exit(3)
    try:
        taken = _nodes_already_on(bus, nodes)
    except can.CanError as err:
        bus.shutdown()
        click.echo(f"agc-sim: error: cannot probe {bus_cfg.interface} {bus_cfg.channel}: {err}",
                   err=True)
        sys.exit(3)
    if taken:
        bus.shutdown()
        click.echo(f"agc-sim: error: {', '.join(taken)} already answer(s) on {bus_cfg.interface} "
                   f"{bus_cfg.channel}: another agc-sim, or the real device, is on this bus; "
                   f"serve on a channel of its own", err=True)
        sys.exit(3)
    _realtime(priority)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if sig != signal.SIGHUP or signal.getsignal(sig) != signal.SIG_IGN:  # as agc-run: nohup
            signal.signal(sig, lambda *_: stop.set())
    try:
        mill = SimulatedMill(cfg.plant, bus, sensors=sensors, x0=cfg.run.x0, nodes=nodes,
                             period=cfg.loop.dt, clock=clock,  # type: ignore[arg-type]
                             substeps=cfg.options("hardware").get("substeps"), own_bus=True,
                             record=record is not None, free_run=clock == "wall")
    except (ConfigError, ValueError) as err:
        bus.shutdown()
        click.echo(f"agc-sim: error: {err}", err=True)
        sys.exit(3)
    # SIGUSR1: the drive faults now (EMCY 0x2310, then FAULT), for fault/reset drills
    signal.signal(signal.SIGUSR1, lambda *_: mill.drive_fault(0x2310))
    # SIGUSR2: the SYNC producer fails, the nodes live on (a master's lost-SYNC drill)
    signal.signal(signal.SIGUSR2, lambda *_: mill.silence_sync())
    with mill:
        mill.start()
        ids = ", ".join(f"{n} {i}" for n, i in nodes.items())
        click.echo(f"agc-sim: serving {ids} on {bus_cfg.interface} {bus_cfg.channel} "
                   f"(clock {clock}, {rt.describe()['policy']})", err=True)
        stop.wait(duration)
    if record is not None:
        try:
            _write_record(record, mill.history)
        except OSError as err:
            click.echo(f"agc-sim: error: cannot write the record {record}: {err}", err=True)
            sys.exit(3)
    produced = f" ({mill.syncs_produced} produced here)" if mill.syncs_produced else ""
    click.echo(f"agc-sim: stopped after {mill.sync_count} SYNCs{produced}", err=True)


def console_main() -> None:
    """The ``agc-sim`` console script."""
    console.main(main, "agc-sim")


if __name__ == "__main__":
    console_main()
