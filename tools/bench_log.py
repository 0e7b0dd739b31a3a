"""What logging costs the 1 kHz loop: put cost, wake-up lateness, missed cycles, drops, bytes
per cycle, and replay speed. Run on the target, not in CI::

    .venv/bin/python tools/bench_log.py                      # 4 reps x 4 conditions x 6 s
    .venv/bin/python tools/bench_log.py --reps 6 --seconds 10 --json out/bench_log.json

The real loop (ControlLoop on the in-process simulated mill, PID, a sine reference) runs in real
time at ``loop.rate_hz`` under these conditions, interleaved within one run so that the host's
drift hits them alike, each repetition in a rotated order:

* ``off``           no log (a sink that does nothing, behind the same probe)
* ``process``       McapSink, writer process fed by the shared-memory ring (the default),
                    at nice 10
* ``process-normal`` the same with the writer at the control process's own priority
* ``thread``        McapSink, writer thread in the control process (orjson)
* ``thread-json``   the same with the standard library's json (what orjson replaced)

A probe around the sink times each ``put`` on the control thread (perf_counter_ns) and collects
each tick's lateness and missed periods. The first 200 cycles of a segment are left out (start-up).
Afterwards the last ``process`` log is replayed (agc-replay's code path) for its speed and to check
that a real-time log reproduces bit for bit, and the two JSON backends are timed on its records.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import tempfile
import time
from array import array
from pathlib import Path
from typing import Any

from agc_rt import bringup
from agc_rt.config import load, yaml_dump
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.timing import PeriodicPacer
from agc_rt.datalog import schema
from agc_rt.datalog.mcap_sink import McapSink
from agc_rt.datalog.metadata import run_metadata
from agc_rt.datalog.options import LogConfig
from agc_rt.replay import iter_records, replay
from agc_rt.types import CycleRecord

CONDITIONS = ("off", "process", "process-normal", "thread", "thread-json")
WARMUP = 200  #: cycles left out at the start of each segment
SETTINGS = ["reference.kind=sine", "loop.clock=realtime", "hardware.kind=sim"]  # no bus: the log alone


class NullSink:
    def put(self, rec: CycleRecord) -> None:
        pass

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        pass

    def close(self) -> None:
        pass


class Probe:
    """Times ``put`` and keeps each tick's lateness and missed periods."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.put_ns = array("q")
        self.lateness = array("d")
        self.missed = array("q")
        clock, put = time.perf_counter_ns, inner.put
        put_ns, late, missed = self.put_ns, self.lateness, self.missed

        def timed_put(rec: CycleRecord) -> None:
            t0 = clock()
            put(rec)
            put_ns.append(clock() - t0)
            late.append(rec.tick.lateness)
            missed.append(rec.tick.missed)

        self.put = timed_put

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        self.inner.event(t, kind, message, **fields)

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool,
                  stamp: float = float("nan"), flags: int = 0) -> None:
        self.inner.put_frame(t, can_id, data, is_tx, stamp, flags)

    def close(self) -> None:
        self.inner.close()


def pct(values: Any, q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q / 100.0 * len(s)))] if s else float("nan")


def segment(cond: str, seconds: float, folder: Path, rep: int, sets: list[str]) -> dict[str, Any]:
    cfg = load([], SETTINGS + sets)
    ctrl = bringup.make_controller(cfg)
    path = folder / f"{cond}-{rep}.mcap"
    saved = schema.DEFAULT_BACKEND
    if cond == "off":
        inner: Any = NullSink()
    else:
        if cond == "thread-json":
            schema.DEFAULT_BACKEND = schema.STDLIB  # the thread writer's codec picks it up
        opts = LogConfig(writer="process" if cond.startswith("process") else "thread",
                         writer_priority="normal" if cond == "process-normal" else "low")
        inner = McapSink(path, opts, meta=run_metadata(cfg, opts.writer),
                         config_yaml=yaml_dump(cfg.tree), diag_fields=ctrl.diag_fields)
    probe = Probe(inner)
    loop = ControlLoop(bringup.make_hardware(cfg), ctrl, bringup.make_reference(cfg), probe,
                       PeriodicPacer(cfg.loop.dt), cfg.limits, cfg.safety)
    gc.collect()
    result = loop.run(seconds)  # closes the sink: the writer drains outside the timed cycles
    schema.DEFAULT_BACKEND = saved
    n = len(probe.put_ns)
    late = probe.lateness[WARMUP:]
    out: dict[str, Any] = {
        "cond": cond, "rep": rep, "cycles": n, "trip": result.trip,
        "put_p50_us": pct(probe.put_ns[WARMUP:], 50) / 1e3,
        "put_p99_us": pct(probe.put_ns[WARMUP:], 99) / 1e3,
        "put_max_us": max(probe.put_ns[WARMUP:], default=0) / 1e3,
        "late_p50_us": pct(late, 50) * 1e6, "late_p99_us": pct(late, 99) * 1e6,
        "missed": sum(probe.missed[WARMUP:]),
        "miss_events": sum(1 for m in probe.missed[WARMUP:] if m),
        "periods": n - WARMUP + sum(probe.missed[WARMUP:]),
    }
    if cond != "off":
        s = inner.stats()
        out.update(drops=s.drops, bytes=s.bytes, bytes_per_cycle=s.bytes / max(1, s.cycles),
                   path=str(path))
    return out


def codec_costs(path: Path, n: int = 3000) -> dict[str, float]:
    """Per-record encode and decode cost of the two JSON backends, on logged records."""
    it = iter_records([path])
    recs = [r for _, r in zip(range(n), it)]
    it.close()  # type: ignore[attr-defined]
    diag = tuple(recs[0].diag)
    out = {}
    for backend in (schema.STDLIB, schema.ORJSON):
        if backend is None:
            continue
        codec = schema.CycleCodec(diag, backend)
        best_enc = best_dec = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            data = [codec.encode(r) for r in recs]
            t1 = time.perf_counter()
            for d in data:
                codec.decode(d)
            t2 = time.perf_counter()
            best_enc, best_dec = min(best_enc, t1 - t0), min(best_dec, t2 - t1)
        out[f"{backend.name}_encode_us"] = best_enc / len(recs) * 1e6
        out[f"{backend.name}_decode_us"] = best_dec / len(recs) * 1e6
    return out


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    by: dict[str, list[dict[str, Any]]] = {c: [r for r in rows if r["cond"] == c] for c in CONDITIONS}
    table = {}
    for cond, rs in by.items():
        if not rs:
            continue
        table[cond] = {
            "segments": len(rs),
            "cycles": sum(r["cycles"] for r in rs),
            "put_p50_us": statistics.median(r["put_p50_us"] for r in rs),
            "put_p99_us": statistics.median(r["put_p99_us"] for r in rs),
            "put_max_us": max(r["put_max_us"] for r in rs),
            "median_late_p50_us": statistics.median(r["late_p50_us"] for r in rs),
            "median_late_p99_us": statistics.median(r["late_p99_us"] for r in rs),
            "missed": sum(r["missed"] for r in rs),
            "missed_pct": 100.0 * sum(r["missed"] for r in rs) / max(1, sum(r["periods"] for r in rs)),
            # a host stall of 300 ms is 300 missed periods but one event: the median over
            # segments of events per 1000 cycles is what the host's noise disturbs least
            "miss_events": sum(r["miss_events"] for r in rs),
            "median_miss_events_per_1000": statistics.median(
                1000.0 * r["miss_events"] / max(1, r["cycles"] - WARMUP) for r in rs),
            "drops": sum(r.get("drops", 0) for r in rs),
            "bytes_per_cycle": statistics.median(r["bytes_per_cycle"] for r in rs) if cond != "off" else None,
        }
    off = table.get("off")
    if off:
        for cond, t in table.items():
            t["late_p50_minus_off_us"] = t["median_late_p50_us"] - off["median_late_p50_us"]
            t["missed_vs_off"] = t["missed"] / off["missed"] if off["missed"] else None
            base = off["median_miss_events_per_1000"]
            t["miss_events_vs_off"] = t["median_miss_events_per_1000"] / base if base else None
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=4, help="repetitions of every condition")
    ap.add_argument("--seconds", type=float, default=6.0, help="length of one segment [s]")
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--set", dest="sets", action="append", default=[], help="config override")
    ap.add_argument("--keep", type=Path, default=None, help="keep the logs in this folder")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args()
    conds = [c for c in args.conditions.split(",") if c]
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench_log-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"{args.reps} reps x {len(conds)} conditions x {args.seconds:.0f} s at 1 kHz "
          f"(switch interval {sys.getswitchinterval() * 1e3:.1f} ms); logs in {folder}", flush=True)
    rows = []
    for rep in range(args.reps):
        order = conds[rep % len(conds):] + conds[:rep % len(conds)]  # rotate: no fixed position
        for cond in order:
            row = segment(cond, args.seconds, folder, rep, args.sets)
            rows.append(row)
            print(f"  rep {rep} {cond:<14} put p50/p99 {row['put_p50_us']:6.2f}/{row['put_p99_us']:6.2f} us"
                  f"  late p50/p99 {row['late_p50_us']:6.2f}/{row['late_p99_us']:8.1f} us"
                  f"  missed {row['missed']:4d} in {row['miss_events']:3d} events"
                  f"  drops {row.get('drops', '-')}", flush=True)
    table = summarise(rows)
    print("\ncondition       put p50/p99 [us]  late p50/p99 [us]  d(late p50)  missed periods  "
          "miss events/1000 (vs off)  drops  B/cycle")
    for cond, t in table.items():
        ratio = f"{t['miss_events_vs_off']:.2f}" if t.get("miss_events_vs_off") is not None else "-"
        bpc = f"{t['bytes_per_cycle']:.0f}" if t["bytes_per_cycle"] is not None else "-"
        print(f"{cond:<14} {t['put_p50_us']:7.2f}/{t['put_p99_us']:7.2f}  "
              f"{t['median_late_p50_us']:7.2f}/{t['median_late_p99_us']:8.1f}  "
              f"{t['late_p50_minus_off_us']:+10.2f}  {t['missed']:6d} ({t['missed_pct']:.2f} %)  "
              f"{t['median_miss_events_per_1000']:8.2f} ({ratio:>5})  {t['drops']:5d}  {bpc:>7}")
    result: dict[str, Any] = {"segments": rows, "table": table}
    logs = [r["path"] for r in rows if r["cond"] == "process"]
    if logs:
        best = None
        for _ in range(3):  # the host is noisy: the best of three
            r = replay([logs[-1]], keep_series=False, log_metrics=False)
            best = r if best is None or r.elapsed_s < best.elapsed_s else best
        assert best is not None
        result["replay"] = {"cycles": best.comparison.cycles, "elapsed_s": best.elapsed_s,
                            "speed_x_realtime": best.speed, "bit_exact": best.comparison.bit_exact}
        print(f"\nreplay of {Path(logs[-1]).name}: {best.comparison.cycles} cycles in "
              f"{best.elapsed_s:.3f} s = {best.speed:.0f}x real time, bit-exact "
              f"{best.comparison.bit_exact}")
        costs = codec_costs(Path(logs[-1]))
        result["codec"] = costs
        if "orjson_encode_us" in costs:
            print(f"codec per record: encode json {costs['json_encode_us']:.1f} us, orjson "
                  f"{costs['orjson_encode_us']:.1f} us ({costs['json_encode_us'] / costs['orjson_encode_us']:.1f}x); "
                  f"decode json {costs['json_decode_us']:.1f} us, orjson {costs['orjson_decode_us']:.1f} us "
                  f"({costs['json_decode_us'] / costs['orjson_decode_us']:.1f}x)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
