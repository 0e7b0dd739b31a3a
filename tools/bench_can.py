"""CAN link benchmark: frames, bytes and bus load per cycle; the driver's CPU cost per cycle.

    python tools/bench_can.py [--cycles 5000] [--parts] [--hil SECONDS] [--sync SECONDS [--rate HZ]]

1. Traffic: a lockstep run of the driver against SimulatedMill on the virtual bus, every frame
   counted by a listening handle. Bus load at 1 Mbit/s from the classic 11-bit frame length:
   47 + 8n bits nominal, plus floor((34 + 8n - 1) / 4) stuff bits worst case (n data bytes).
2. Driver cost: read() + write() on a null bus (sends dropped, the TPDOs of each SYNC handed back
   pre-built, taken from its queue without python-can's generic recv), so only the driver's
   encode, decode and bookkeeping are timed. Target: <= 50 us.
3. Alternatives, as ratios in the same run: the precompiled struct codec against canopen's PdoMap
   decoding of the same TPDO; the whole lockstep cycle (driver + mill + plant + virtual bus)
   against real time.
4. Lockstep speed of the whole loop (with ``--parts``: the zero-copy cycle over CAN split into
   the loop, plant, sensors, the mill's nodes per SYNC and per RPDO, the driver, and the rest) (``agc-run --clock lockstep``'s loop: controller, supervisor,
   metrics, driver, mill, plant; no log) on step-10um, per controller: in process without CAN
   (``hardware.kind: sim``, the ceiling), over CAN on python-can's ``VirtualBus``
   (``hardware.zero_copy=false``, before) and on the zero-copy channel (after). CPU time of this
   process per cycle (one core; other load on the machine does not count), best of
   ``--repeats`` interleaved runs. The same cycle in CPU instructions (load-independent), whole
   and by part: ``tools/bench_can_ir.py``.
5. With ``--hil S``: S seconds of the real-time loop (1 kHz, PID, the master produces SYNC)
   across processes (agc-sim and agc-run on udp_multicast in a private network namespace with
   only loopback): SYNC period and SYNC -> last TPDO latency (p50/p99/max) seen by a third
   handle, and agc-run's missed periods. (In process the lockstep handle answers a SYNC inside
   its send(): there is no transport latency to compare.)
5. With ``--sync S``: the two pacers (docs/can.md 8) compared in one run, S seconds each in real
   time at ``--rate`` (default 1000 Hz, window 800 us): ``periodic`` (the loop's timer, the
   master sends each SYNC in read()), ``hardware/master`` (the master's SYNC thread) and
   ``hardware/node`` (the drive produces the SYNC), in process (the simulated mill in its own
   thread on the virtual bus; periodic: the lockstep handle) and across processes (agc-sim and
   agc-run on udp_multicast in a private network namespace; needs root). The figures are the
   driver's own (run summary ``link``, from the interfaces' frame timestamps): SYNC period
   p50/p99/max with its jitter (p99 and max minus the period), SYNC -> last TPDO p50/p99/max,
   and the loop's missed periods.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import can

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agc_rt.config import load  # noqa: E402
from agc_rt.types import Command, Tick  # noqa: E402
from drivers.canopen.cia402 import OpMode  # noqa: E402
from drivers.cia402 import Cia402Hardware, build_hardware  # noqa: E402

DT = 1e-3
BITRATE = 1_000_000


def frame_bits(n: int) -> tuple[int, int]:
    """(nominal, worst-case stuffed) bits of a classic base-format frame with n data bytes,
    interframe space included."""
    return 47 + 8 * n, 47 + 8 * n + (34 + 8 * n - 1) // 4


class NullBus(can.BusABC):
    """Drops what is sent; after a SYNC hands back the given TPDO frames (in order)."""

    def __init__(self, tpdos: list[can.Message]) -> None:
        super().__init__(channel="null")
        self._tpdos = tpdos
        self._q: deque[can.Message] = deque()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == 0x080:
            self._q.extend(self._tpdos)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self._q.popleft() if self._q else None), True

    def recv(self, timeout: float | None = None) -> can.Message | None:
        # straight from the queue, as the in-process channels do: python-can's generic
        # BusABC.recv (filter check, debug log call) is the bus's cost, not the driver's
        return self._q.popleft() if self._q else None


def traffic(cycles: int) -> dict[str, Any]:
    cfg = load(["configs/site/simulated-can.yaml"], ["loop.clock=lockstep", "log.enabled=false",
                                                     "hardware.bus.channel=bench"])
    hw = build_hardware(cfg)
    hw.configure()
    hw.activate()
    spy = can.Bus(interface="virtual", channel=hw.simulator.bus.channel_id, ignore_config=True)
    try:
        t0 = time.process_time()  # CPU of this process: other load on the machine does not count
        for k in range(cycles):
            tick = Tick(k, k * DT, DT)
            hw.read(tick)
            hw.write(Command(5.0), tick)
        elapsed = time.process_time() - t0
        frames = []
        while (m := spy.recv(0.0)) is not None:
            frames.append(len(m.data))
    finally:
        spy.shutdown()
        hw.close()
    nominal = sum(frame_bits(n)[0] for n in frames) / cycles
    worst = sum(frame_bits(n)[1] for n in frames) / cycles
    return {"frames": len(frames) / cycles, "bytes": sum(frames) / cycles,
            "bits_nominal": nominal, "bits_worst": worst,
            "load_nominal": nominal / (BITRATE * DT), "load_worst": worst / (BITRATE * DT),
            "cycle_us": elapsed / cycles * 1e6, "rtf": cycles * DT / elapsed}


def driver_cost(cycles: int) -> dict[str, float]:
    cfg = load(["configs/site/simulated-can.yaml"], ["loop.clock=lockstep", "log.enabled=false"])
    hw: Cia402Hardware = build_hardware(cfg)
    tpdos = [can.Message(arbitration_id=0x185, data=bytes.fromhex("3712e8030000c800"), is_extended_id=False),
             can.Message(arbitration_id=0x186, data=(82_060_000).to_bytes(4, "little"), is_extended_id=False),
             can.Message(arbitration_id=0x187, data=bytes.fromhex("40420f0020a10700"), is_extended_id=False)]
    hw.link.bus = NullBus(tpdos)  # timing the cycle path alone
    hw.configured, hw._want_enabled, hw.mode = True, True, OpMode.CYCLIC_SYNC_VELOCITY  # noqa: SLF001
    perf = time.perf_counter_ns
    reads, writes = [], []
    for k in range(cycles):
        tick = Tick(k, k * DT, DT)
        a = perf()
        hw.read(tick)
        b = perf()
        hw.write(Command(12.5), tick)
        c = perf()
        reads.append(b - a)
        writes.append(c - b)
    hw.link.bus.shutdown()
    hw.link.bus = None
    skip = cycles // 10  # warm-up
    r = [x / 1e3 for x in reads[skip:]]
    w = [x / 1e3 for x in writes[skip:]]
    total = [a + b for a, b in zip(r, w)]
    return {"read_p50": statistics.median(r), "write_p50": statistics.median(w),
            "total_p50": statistics.median(total), "total_p99": sorted(total)[int(0.99 * len(total))],
            "total_mean": statistics.fmean(total)}


def codec_ratio(n: int = 20000) -> tuple[float, float]:
    """(struct decode us, canopen PdoMap decode us) of the drive TPDO."""
    import canopen

    from drivers.layout import EDS_DIR
    from drivers.canopen.pdo import PdoCodec, PdoField

    codec = PdoCodec(0x185, [PdoField(0x6041, 0, 0x6), PdoField(0x606C, 0, 0x4), PdoField(0x6077, 0, 0x3)])
    data = bytes.fromhex("3712e8030000c800")
    t0 = time.perf_counter()
    for _ in range(n):
        codec.decode(data)
    t_struct = (time.perf_counter() - t0) / n * 1e6
    node = canopen.Network().add_node(5, str(EDS_DIR / "agc_drive.eds"))  # no bus: decode only
    pdo = node.tpdo[1]
    pdo.read(from_od=True)
    t0 = time.perf_counter()
    for _ in range(n):
        pdo.on_message(0x185, bytearray(data), 0.0)
        (pdo[0].raw, pdo[1].raw, pdo[2].raw)
    t_canopen = (time.perf_counter() - t0) / n * 1e6
    return t_struct, t_canopen


_CAN_SITE = ["configs/site/simulated-can.yaml"]
#: (label, config files, --set, with an in-memory sink) of the lockstep speed comparison
SPEED_VARIANTS = (("in process, no CAN (ceiling)", [], ["hardware.kind=sim"], False),
                  ("over CAN, python-can VirtualBus (before)", _CAN_SITE,
                   ["hardware.zero_copy=false"], False),
                  ("over CAN, zero-copy channel (after)", _CAN_SITE, [], False),
                  ("over CAN, zero-copy, in-memory sink", _CAN_SITE, [], True))


def lockstep_speed(controller: str, seconds: float, repeats: int) -> list[float]:
    """[us] CPU per cycle of each of :data:`SPEED_VARIANTS` (best of ``repeats``, interleaved).
    The in-memory sink is what ``bringup.run_lockstep`` adds (HIL tests, tools, studies): every
    cycle record and every frame kept."""
    from agc_rt import bringup
    from agc_rt.datalog.memory_sink import MemorySink

    best = [float("inf")] * len(SPEED_VARIANTS)
    for _ in range(repeats):
        for i, (_, files, sets, memory) in enumerate(SPEED_VARIANTS):
            cfg = load(files, ["loop.clock=lockstep", "log.enabled=false", f"loop.duration={seconds}",
                               f"controller.kind={controller}", *sets], "step-10um")
            parts = bringup.assemble(cfg, sinks=[MemorySink()] if memory else [])
            t0 = time.process_time()
            result = parts.loop.run(cfg.loop.duration)
            cpu = time.process_time() - t0
            for sink in parts.sinks:
                sink.close()
            best[i] = min(best[i], cpu / max(1, result.cycles) * 1e6)
    return best


def mill_parts(cycles: int = 2000, repeats: int = 5) -> dict[str, float]:
    """[us] CPU of the simulated mill's work alone, best of ``repeats``: one SYNC (``_on_sync``,
    its TPDOs dropped from the driver's queue), the same without the plant step and without the
    sensor sample, and one RPDO frame (``on_frame``), after a short lockstep run has brought
    the drive to OPERATION ENABLED."""
    cfg = load(_CAN_SITE, ["loop.clock=lockstep", "log.enabled=false", "hardware.bus.channel=parts"])
    hw = build_hardware(cfg)
    hw.configure()
    hw.activate()
    try:
        for k in range(300):
            tick = Tick(k, k * DT, DT)
            hw.read(tick)
            hw.write(Command(4.0), tick)
        mill, queue = hw.simulator, hw.link.bus.queue.items
        rpdo = can.Message(arbitration_id=0x205, data=bytes.fromhex("0f00a08601"), is_extended_id=False)
        rpdo.data = bytearray(hw._rpdo.encode([0x0F, 100_000]))  # noqa: SLF001 -- the RPDO as sent

        def best(f: Any) -> float:
            b = float("inf")
            for _ in range(repeats):
                t0 = time.process_time()
                for _ in range(cycles):
                    f()
                b = min(b, (time.process_time() - t0) / cycles * 1e6)
            return b

        def sync() -> None:
            mill._on_sync()  # noqa: SLF001
            queue.clear()

        out = {"sync": best(sync), "rpdo": best(lambda: mill.on_frame(rpdo))}
        step, sample = mill.plant.step, mill.sensors.sample
        mill.plant.step = lambda u, dt: None
        out["sync_no_plant"] = best(sync)
        mill.sensors.sample = lambda state: (0.08, 1e7, 1e7, 0.0)
        out["sync_no_plant_sensors"] = best(sync)
        mill.plant.step, mill.sensors.sample = step, sample
        return out
    finally:
        hw.close()


def print_parts(controller: str, in_process: float, over_can: float, repeats: int) -> None:
    """Where the zero-copy lockstep cycle over CAN goes: each part measured alone (CPU, best of
    ``repeats``), the loop's own part as the in-process cycle less the plant and sensors, and
    what is left (transport: frames built, delivered, received; the parts' cache effects)."""
    mill = mill_parts(repeats=repeats)
    driver = min((driver_cost(3000) for _ in range(repeats)), key=lambda c: c["total_p50"])
    plant = mill["sync"] - mill["sync_no_plant"]
    sensors = mill["sync_no_plant"] - mill["sync_no_plant_sensors"]
    loop = in_process - plant - sensors
    rows = [("loop: controller, supervisor, metrics, setpoint (in process less plant, sensors)", loop),
            ("plant step", plant), ("sensor sample", sensors),
            ("mill per SYNC: nodes, RPDO apply, TPDOs and heartbeats sent", mill["sync_no_plant_sensors"]),
            ("mill per RPDO frame", mill["rpdo"]),
            ("driver read + write on a null bus (median cycle)", driver["total_p50"])]
    rest = over_can - sum(u for _, u in rows)
    rows.append(("rest: transport (frames built, queued, received), cache effects", rest))
    print(f"  {controller} over CAN, {over_can:.1f} us per cycle, by part (each alone):")
    for label, u in rows:
        print(f"    {label:84s} {u:6.1f} us  {100 * u / over_can:4.0f} %")
    print(f"    {'15x real time needs':84s} {1000 / 15:6.1f} us")


# ---- the link across processes --------------------------------------------------------------------
def sync_timing(bus: can.BusABC, seconds: float) -> dict[str, list[float]]:
    """Watch ``bus`` for ``seconds``: SYNC periods and SYNC -> last TPDO latencies [us], from
    the frames' receive timestamps (the kernel's on udp_multicast, the sender's on virtual).
    The pressure TPDO (0x187) is sent last; it closes the oldest SYNC still waiting, of at most
    the last two (an answer later than the next SYNC counts; one after two more does not)."""
    periods: list[float] = []
    latency: list[float] = []
    waiting: deque[float] = deque(maxlen=2)  # an answer may come after the next SYNC, no later
    t_last: float | None = None
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg = bus.recv(0.1)
        if msg is None:
            continue
        if msg.arbitration_id == 0x080:
            if t_last is not None:
                periods.append((msg.timestamp - t_last) * 1e6)
            t_last = msg.timestamp
            waiting.append(msg.timestamp)
        elif msg.arbitration_id == 0x187 and waiting:
            latency.append((msg.timestamp - waiting.popleft()) * 1e6)
    return {"period": periods, "latency": latency}


def pct(xs: list[float]) -> str:
    if not xs:
        return "no samples"
    s = sorted(xs)
    return (f"p50 {s[len(s) // 2]:.0f}  p99 {s[min(len(s) - 1, int(0.99 * len(s)))]:.0f}  "
            f"max {s[-1]:.0f} us  (n {len(s)})")


#: heartbeat consumer times of 100 ms (30 ms shipped): a shared machine stalls the Python
#: processes for tens of ms, which would end the run in its first second
WATCHDOGS_100MS = [x for name in ("drive.master_heartbeat_timeout_ms",
                                  "nodes.drive.heartbeat_timeout_ms",
                                  "nodes.encoder.heartbeat_timeout_ms",
                                  "nodes.pressure.heartbeat_timeout_ms")
                   for x in ("--set", f"hardware.{name}=100")]


def hil_inside(group: str, seconds: float) -> int:
    """In a private namespace: agc-sim and a real-time agc-run (1 kHz, master SYNC) across
    processes on ``group``, watched by a third handle."""
    import json
    import subprocess
    import tempfile

    from drivers.canbus import BusConfig, open_bus

    root = Path(__file__).resolve().parent.parent
    site = str(root / "configs/site/hil-udp.yaml")
    chan = ["--set", f"hardware.bus.channel={group}"]
    tmp = Path(tempfile.mkdtemp(prefix="bench-can-"))
    sim = subprocess.Popen([sys.executable, "-m", "sim_backend.cli", "-c", site, *chan,
                            "--clock", "wall"], cwd=root, stderr=subprocess.PIPE)
    assert sim.stderr is not None
    sim.stderr.readline()  # "serving ..."
    watch = open_bus(BusConfig("udp_multicast", group))
    run = subprocess.Popen([sys.executable, "-c", "from agc_rt.cli import agc_run; agc_run()",
                            "-c", site, *chan, "--clock", "realtime", "--controller", "pid",
                            "--duration", str(seconds), "--no-log", "-q",
                            "--set", "control.enabled=false", *WATCHDOGS_100MS,
                            "--set", "loop.on_trip=wait",  # SYNC goes on after a trip
                            "--summary", str(tmp / "s.json")], cwd=root,
                           stderr=subprocess.DEVNULL)
    timing = sync_timing(watch, seconds + 3.0)
    run.wait(60)
    sim.terminate()
    sim.wait(10)
    watch.shutdown()
    summary = json.loads((tmp / "s.json").read_text())
    print(f"across processes, udp_multicast, agc-run realtime 1 kHz {seconds:g} s "
          f"(master SYNC, window 800 us, heartbeat timeouts 100 ms; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs):")
    print(f"  SYNC period     {pct(timing['period'])}")
    print(f"  SYNC -> TPDO    {pct(timing['latency'])}")
    print(f"  agc-run: {run_line(summary)}")
    return 0


#: the pacers compared by --sync: extra agc-run arguments
PACERS = {"periodic": [],
          "hardware/master": ["--set", "loop.pacer=hardware", "--set", "hardware.sync.producer=master"],
          "hardware/node": ["--set", "loop.pacer=hardware", "--set", "hardware.sync.producer=node"]}


def run_agc(site: str, extra: list[str], seconds: float, rate: float) -> dict[str, Any]:
    """A real-time agc-run (PID holding, no log) with ``extra`` arguments; its summary."""
    import json
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parent.parent
    out = Path(tempfile.mkdtemp(prefix="bench-can-")) / "s.json"
    subprocess.run([sys.executable, "-c", "from agc_rt.cli import agc_run; agc_run()", "-c", site,
                    *extra, "--clock", "realtime", "--controller", "pid", "--duration", str(seconds),
                    "--no-log", "-q", "--set", "control.enabled=false", "--set",
                    f"loop.rate_hz={rate:g}", "--set", "safety.max_following_error=0",
                    *WATCHDOGS_100MS, "--set", "hardware.sync.lost_periods=100",
                    "--set", "loop.on_trip=wait", "--summary", str(out)], cwd=root,
                   stderr=subprocess.DEVNULL, timeout=seconds + 120)
    return json.loads(out.read_text())  # type: ignore[no-any-return]


def sync_line(name: str, summary: dict[str, Any], rate: float) -> str:
    link = summary["link"]
    per, lat = link["period_us"], link["sync_to_last_tpdo_us"]
    period = 1e6 / rate

    def fig(d: dict[str, Any]) -> str:
        return "no samples" if not d["n"] else f"{d['p50']:.0f}/{d['p99']:.0f}/{d['max']:.0f}"

    jitter = "" if not per["n"] else f" (jitter p99 {per['p99'] - period:+.0f}, max {per['max'] - period:+.0f})"
    return (f"  {name:16s} period {fig(per)}{jitter}   SYNC->last TPDO {fig(lat)} us   "
            f"{run_line(summary)}")


def sync_in_process(seconds: float, rate: float) -> None:
    root = Path(__file__).resolve().parent.parent
    site = str(root / "configs/site/simulated-can.yaml")
    print(f"pacers in process, virtual bus, {rate:g} Hz, {seconds:g} s each (p50/p99/max us; load "
          f"average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs):")
    for name, extra in PACERS.items():
        print(sync_line(name, run_agc(site, extra, seconds, rate), rate), flush=True)


def sync_inside(group: str, seconds: float, rate: float) -> int:
    """In a private namespace: agc-sim and agc-run across processes, once per pacer."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    site = str(root / "configs/site/hil-udp.yaml")
    chan = ["--set", f"hardware.bus.channel={group}"]
    print(f"pacers across processes, udp_multicast, {rate:g} Hz, {seconds:g} s each (p50/p99/max "
          f"us; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs):")
    for name, extra in PACERS.items():
        sim = subprocess.Popen([sys.executable, "-m", "sim_backend.cli", "-c", site, *chan,
                                "--clock", "wall"], cwd=root, stderr=subprocess.PIPE)
        assert sim.stderr is not None
        sim.stderr.readline()  # "serving ..."
        try:
            summary = run_agc(site, chan + extra, seconds, rate)
        finally:
            sim.terminate()
            sim.wait(10)
        print(sync_line(name, summary, rate), flush=True)
    return 0


def in_netns(*args: str) -> bool:
    """Run this script with ``args`` in a private network namespace with only loopback."""
    import subprocess

    setup = "ip link set lo up && ip route add 239.0.0.0/8 dev lo && exec \"$@\""
    done = subprocess.run(["unshare", "-n", "sh", "-c", setup, "sh", sys.executable, __file__,
                           *args])
    return done.returncode == 0


def run_line(summary: dict[str, Any]) -> str:
    trips = summary["trips"]
    return (f"{summary['cycles']} cycles, missed {summary['missed_cycles']}, held "
            f"{summary['hold_cycles']}, trips {len(trips)}"
            + (f" (first: {trips[0]['reason']})" if trips else ""))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--seconds", type=float, default=3.0,
                    help="simulated seconds per lockstep speed run (default 3)")
    ap.add_argument("--repeats", type=int, default=3, help="lockstep speed runs per variant")
    ap.add_argument("--controllers", default="arc_lugre,pid",
                    help="controllers of the lockstep speed comparison (comma-separated)")
    ap.add_argument("--parts", action="store_true",
                    help="also split the zero-copy lockstep cycle over CAN into its parts")
    ap.add_argument("--hil", type=float, default=0.0, metavar="S",
                    help="also run S seconds in real time in process and across processes "
                         "(udp_multicast in a private network namespace; needs root)")
    ap.add_argument("--sync", type=float, default=0.0, metavar="S",
                    help="only compare the pacers: S seconds each, in process and across "
                         "processes (needs root for the namespace)")
    ap.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                    help="loop rate of --sync (default 1000)")
    ap.add_argument("--_inside", nargs=2, metavar=("GROUP", "S"), help=argparse.SUPPRESS)
    ap.add_argument("--_sync_inside", nargs=3, metavar=("GROUP", "S", "HZ"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._inside:
        return hil_inside(args._inside[0], float(args._inside[1]))
    if args._sync_inside:
        return sync_inside(args._sync_inside[0], float(args._sync_inside[1]),
                           float(args._sync_inside[2]))
    if args.sync > 0:
        sync_in_process(args.sync, args.rate)
        if not in_netns("--_sync_inside", "239.74.200.2", str(args.sync), str(args.rate)):
            print("across processes: not measured (no private network namespace: needs root "
                  "and unshare)")
        return 0
    tr = traffic(args.cycles)
    cost = driver_cost(args.cycles)
    t_struct, t_canopen = codec_ratio()
    print(f"traffic per 1 ms cycle ({args.cycles} cycles, lockstep, heartbeats included):")
    print(f"  frames {tr['frames']:.2f}   data bytes {tr['bytes']:.2f}")
    print(f"  bits {tr['bits_nominal']:.1f} nominal / {tr['bits_worst']:.1f} worst-case stuffing")
    print(f"  bus load at 1 Mbit/s: {100 * tr['load_nominal']:.1f} % nominal, "
          f"{100 * tr['load_worst']:.1f} % worst case")
    print("driver CPU per cycle on a null bus (encode, decode, bookkeeping):")
    print(f"  read p50 {cost['read_p50']:.1f} us   write p50 {cost['write_p50']:.1f} us   "
          f"total p50 {cost['total_p50']:.1f} us  p99 {cost['total_p99']:.1f} us  "
          f"mean {cost['total_mean']:.1f} us   (target <= 50 us: "
          f"{'met' if cost['total_p50'] <= 50 else 'NOT met'})")
    print("alternatives (same run):")
    print(f"  TPDO decode: struct {t_struct:.2f} us vs canopen PdoMap {t_canopen:.2f} us "
          f"= {t_canopen / t_struct:.0f}x")
    print(f"  driver + SimulatedMill + plant on the zero-copy channel, no loop: "
          f"{tr['cycle_us']:.0f} us CPU = real-time factor {tr['rtf']:.1f}; driver share "
          f"{100 * cost['total_p50'] / tr['cycle_us']:.0f} %")
    print(f"lockstep speed, whole loop, step-10um, CPU per cycle (best of {args.repeats} x "
          f"{args.seconds:g} s; real-time factor = 1000 us / CPU per cycle):")
    for controller in filter(None, args.controllers.split(",")):
        us = lockstep_speed(controller, args.seconds, args.repeats)
        for (label, *_), u in zip(SPEED_VARIANTS, us):
            print(f"  {controller:9s} {label:42s} {u:6.1f} us  = {1000.0 / u:5.1f}x real time")
        print(f"  {controller:9s} zero-copy vs VirtualBus: {us[1] / us[2]:.2f}x faster; "
              f"over CAN at {100.0 * us[0] / us[2]:.0f} % of the in-process speed")
        if args.parts:
            print_parts(controller, us[0], us[2], args.repeats)
    if args.hil > 0:
        if not in_netns("--_inside", "239.74.200.1", str(args.hil)):
            print("across processes: not measured (no private network namespace: needs root "
                  "and unshare)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
