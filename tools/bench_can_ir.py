"""The lockstep cycle over CAN in CPU instructions (valgrind callgrind), whole and by part.

    python tools/bench_can_ir.py [--controller pid] [--parts] [--memory-sink]

Instruction counts do not depend on the machine's load, as CPU time does (this host's swings
+-10 % with other work), so two versions of the code can be compared run against run. Each
figure is the difference between a 0.7 s and a 0.2 s lockstep run of step-10um (``agc-run
--clock lockstep``'s loop, no log), over the 500 cycles between them: start-up, bring-up and
the shutdown cancel. Needs ``valgrind`` (Debian: ``apt-get install valgrind``); each run takes
~20-60 s under it.

1. The cycle: in process without CAN (``hardware.kind: sim``), over CAN on the zero-copy
   channel, and (``--memory-sink``) over CAN through ``bringup.run_lockstep`` (HIL tests,
   studies: its in-memory sink keeps every record and frame).
2. With ``--parts``, the CAN cycle by part. A part (a function) is called through a C function
   of its own (``operator.call``, ``functools.reduce``, ...), so callgrind's inclusive count of
   that C function is the part's count; each set holds parts that do not call one another. What
   the trampoline itself costs (measured on an empty function) is taken off per call.
"""

from __future__ import annotations

import argparse
import collections
import functools
import importlib
import itertools
import json
import operator
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parent.parent
SHORT, LONG = 0.2, 0.7  #: [s] the two runs; their difference is 500 cycles
_SENT = object()

#: (callgrind's name of the C function, a call of f with args through it)
TRAMPOLINES: tuple[tuple[str, Callable[[Callable[..., Any], tuple[Any, ...]], Any]], ...] = (
    ("_operator_call", lambda f, a: operator.call(f, *a)),
    ("functools_reduce", lambda f, a: functools.reduce(lambda _x, _y: f(*a), (0, 0))),
    ("map_next", lambda f, a: next(map(f, *[(x,) for x in a]))),
    ("starmap_next", lambda f, a: next(itertools.starmap(f, (a,)))),
    ("calliter_iternext", lambda f, a: next(iter(lambda: f(*a), _SENT))),
    ("accumulate_next", lambda f, a: list(itertools.accumulate((0, 0), lambda _x, _y: f(*a)))[1]),
    ("defdict_missing", lambda f, a: collections.defaultdict(lambda: f(*a))[0]),
    ("methodcaller_call", lambda f, a: operator.methodcaller("__call__", *a)(f)),
)

#: sets of parts ("module:qualname"), none calling another of its set, in the table's order
PART_SETS: dict[str, tuple[str, ...]] = {
    "cycle": ("drivers.cia402.hardware:Cia402Hardware.read",
              "drivers.cia402.hardware:Cia402Hardware.write",
              "agc_rt.control.pid:PidController.update", "agc_rt.cycle.safety:Supervisor.assess",
              "agc_rt.bringup:TeeSink.put", "agc_rt.cycle.limits:shape",
              "agc_rt.cycle.setpoint:SetpointReference.__call__",
              "agc_rt.cycle.timing:SteppedPacer.next"),
    "driver": ("sim_backend.mill:SimulatedMill.serve", "drivers.cia402.link:CyclicLink.collect",
               "drivers.cia402.hardware:Cia402Hardware._measurement",
               "drivers.cia402.link:CyclicLink.open_window", "drivers.cia402.link:CyclicLink.drain",
               "drivers.cia402.link:CyclicLink.heartbeat_if_due", "drivers.scaling:Scale.to_raw",
               "drivers.canopen.cia402:next_controlword"),
    "mill": ("sim_backend.plant:PumpCylinderPlant.step", "sim_backend.sensors:Sensors.sample",
             "drivers.canbus:ZeroCopyVirtualBus.send_frame", "sim_backend.nodes:DriveNode.update",
             "sim_backend.nodes:SimNode.apply_sync_rpdos", "sim_backend.nodes:DriveNode.sample",
             "sim_backend.nodes:PressureNode.sample", "sim_backend.nodes:EncoderNode.sample"),
    "nodes": ("sim_backend.nodes:SimNode.send_sync_tpdos", "sim_backend.nodes:SimNode.heartbeat_due",
              "sim_backend.nodes:SimNode.send_event_tpdos", "sim_backend.nodes:SimNode.on_rpdo",
              "drivers.cia402.link:CyclicLink.on_frame", "sim_backend.mill:LockstepBus.recv",
              "drivers.cia402.link:CyclicLink.close_window",
              "agc_rt.cycle.metrics:MetricsAccumulator.add_parts"),
    "frames": ("drivers.canbus:data_frame", "drivers.canbus:FrameQueue.put",
               "drivers.canopen.heartbeat:HeartbeatMonitor.any_lost",
               "sim_backend.mill:SimulatedMill._on_sync", "drivers.cia402.link:CyclicLink.send"),
    "calibrate": (),
}

#: the lockstep variants: (label, config files, --set, in-memory sink)
VARIANTS = {"inprocess": ("in process, no CAN", [], ["hardware.kind=sim"], False),
            "can": ("over CAN, zero-copy", ["configs/site/simulated-can.yaml"], [], False),
            "can+memory": ("over CAN, zero-copy, run_lockstep (in-memory sink)",
                           ["configs/site/simulated-can.yaml"], [], True)}


# ---- inside valgrind ----------------------------------------------------------------------------
def _wrap(spec: str, trampoline: Callable[..., Any], calls: collections.Counter[str]) -> None:
    """Call ``spec`` through ``trampoline`` from now on, counting the calls."""
    module_name, name = spec.split(":")
    module = importlib.import_module(module_name)
    if "." in name:
        owner_name, attr = name.split(".")
        owner: Any = getattr(module, owner_name)
        original = owner.__dict__[attr]
    else:
        owner, attr, original = None, name, getattr(module, name)

    def through(*args: Any) -> Any:
        calls[spec] += 1
        return trampoline(original, args)

    if owner is not None:
        setattr(owner, attr, through)
        return
    for mod in list(sys.modules.values()):  # a function imported by name into other modules
        if getattr(mod, "__name__", "").startswith(("agc_rt", "drivers", "sim_backend")) \
                and getattr(mod, attr, None) is original:
            setattr(mod, attr, through)


def run_inside(variant: str, controller: str, seconds: float, part_set: str,
               calls_file: str) -> None:
    """One lockstep run (under valgrind), with the parts of ``part_set`` wrapped."""
    sys.path.insert(0, str(ROOT))
    from agc_rt import bringup
    from agc_rt.config import load

    calls: collections.Counter[str] = collections.Counter()
    if part_set == "calibrate":  # the trampolines on an empty function, 1000 calls a second
        def empty(*_args: Any) -> None:
            return None
        for name, trampoline in TRAMPOLINES:
            for _ in range(round(seconds * 1000)):
                trampoline(empty, (1, 2))
            calls[name] = round(seconds * 1000)
    else:
        for module in ("sim_backend.mill", "sim_backend.nodes", "drivers.cia402.hardware",
                       "agc_rt.cycle.loop"):
            importlib.import_module(module)
        for spec, (_, trampoline) in zip(PART_SETS.get(part_set, ()), TRAMPOLINES):
            _wrap(spec, trampoline, calls)
        _, files, sets, memory = VARIANTS[variant]
        cfg = load(files, ["loop.clock=lockstep", "log.enabled=false", f"loop.duration={seconds}",
                           f"controller.kind={controller}", *sets], "step-10um")
        if memory:  # what HIL tests and studies run: bringup.run_lockstep, its sink and gc freeze
            bringup.run_lockstep(cfg)
        else:
            bringup.assemble(cfg, sinks=[]).loop.run(cfg.loop.duration)
    Path(calls_file).write_text(json.dumps(calls))


# ---- outside ----------------------------------------------------------------------------------------
def _callgrind(args: list[str], out: Path) -> tuple[int, dict[str, int], dict[str, int]]:
    """Run this script with ``args`` under callgrind: (total instructions, each C function's
    inclusive instructions, the wrapped parts' calls)."""
    calls_file = out.with_suffix(".calls")
    env = dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1")
    subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=no",
                    f"--callgrind-out-file={out}", sys.executable, __file__, *args, str(calls_file)],
                   cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    total = int(re.search(r"^summary: (\d+)", out.read_text(), re.M).group(1))  # type: ignore[union-attr]
    wanted = {name for name, _ in TRAMPOLINES}
    inclusive: dict[str, int] = {}
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
                          capture_output=True, text=True, check=True).stdout
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+)\s+(?:\([^)]*\)\s+)?\S*:(\w+)\s", line + " ")
        if m and m.group(2) in wanted:
            inclusive[m.group(2)] = max(inclusive.get(m.group(2), 0), int(m.group(1).replace(",", "")))
    return total, inclusive, json.loads(calls_file.read_text())


def per_cycle(variant: str, controller: str, part_set: str,
              tmp: Path) -> tuple[float, dict[str, float], dict[str, float]]:
    """(instructions a cycle, each trampoline's inclusive a cycle, calls a cycle per part)."""
    runs = [_callgrind(["--_inside", variant, controller, str(s), part_set],
                       tmp / f"{variant}-{part_set}-{s}") for s in (SHORT, LONG)]
    cycles = round((LONG - SHORT) * 1000)
    (t0, inc0, calls0), (t1, inc1, calls1) = runs
    return ((t1 - t0) / cycles, {k: (inc1.get(k, 0) - inc0.get(k, 0)) / cycles for k in inc1},
            {k: (calls1.get(k, 0) - calls0.get(k, 0)) / cycles for k in calls1})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="pid", help="controller kind (default pid)")
    ap.add_argument("--parts", action="store_true", help="also the CAN cycle by part")
    ap.add_argument("--memory-sink", action="store_true",
                    help="also over CAN with run_lockstep's in-memory sink")
    ap.add_argument("--_inside", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._inside:
        variant, controller, seconds, part_set, calls_file = args._inside
        run_inside(variant, controller, float(seconds), part_set, calls_file)
        return 0
    ctl = args.controller
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        print("bench_can_ir: needs valgrind and callgrind_annotate (apt-get install valgrind)",
              file=sys.stderr)
        return 3
    tmp = Path(tempfile.mkdtemp(prefix="bench-can-ir-"))
    print(f"instructions per lockstep cycle, {ctl}, step-10um ({LONG:g} s run less {SHORT:g} s run):")
    whole = {}
    for variant in ("inprocess", "can", *(("can+memory",) if args.memory_sink else ())):
        whole[variant] = per_cycle(variant, ctl, "none", tmp)[0]
        print(f"  {VARIANTS[variant][0]:52s} {whole[variant] / 1e3:8.1f}k", flush=True)
    print(f"  {'CAN path (over CAN less in process)':52s} {(whole['can'] - whole['inprocess']) / 1e3:8.1f}k")
    if args.parts:
        _, cost, calls = per_cycle("can", ctl, "calibrate", tmp)
        unit = {name: cost[name] / calls[name] for name, _ in TRAMPOLINES}  # per call
        print("the CAN cycle by part (inclusive, each part's trampoline taken off; per cycle):")
        for part_set, specs in PART_SETS.items():
            if not specs:
                continue
            _, inclusive, calls = per_cycle("can", ctl, part_set, tmp)
            print(f"  [{part_set}]")
            for spec, (name, _) in zip(specs, TRAMPOLINES):
                n = calls.get(spec, 0.0)
                own = inclusive.get(name, 0.0) - n * unit[name]
                print(f"    {spec.split(':')[1]:44s} {n:5.2f} calls {own / 1e3:8.1f}k", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
