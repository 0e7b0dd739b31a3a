"""Reproduce the paper's comparison: 4 scenarios x controllers x 3 conditions, in lockstep.

    python tools/reproduce_paper.py                 # full matrix, table + figures in out/paper/
    python tools/reproduce_paper.py --quick         # sine + 100 um step only
    python tools/reproduce_paper.py --jobs 1 --out out/paper-serial --markdown table.md

Conditions (configs/conditions/, docs/controls.md 5.4): ideal (exact model, no noise), nominal
(friction model off by 0.7/0.5/0.6, 0.1 um + 10 kPa sensors), experiment (nominal + leakage +30 %,
bulk modulus -20 %, 1 um quantisation, 1.5 % pump ripple, rolling-force disturbance). Each
controller runs with its tuned overlay configs/controller/<kind>.yaml. The table puts the paper's
figures beside ours: its sinusoid numbers are simulations (compare with ideal/nominal), its step
numbers are mill experiments (compare with experiment). Figures: error and position plots in the
layout of the paper's Figs. 6, 7, 9 and 10, one set per condition.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agc_rt import bringup  # noqa: E402
from agc_rt.config import CONFIG_DIR, load  # noqa: E402

SCENARIOS = ("paper-sine", "step-100um", "step-50um", "step-10um")
QUICK_SCENARIOS = ("paper-sine", "step-100um")
CONDITIONS = ("ideal", "nominal", "experiment")


@dataclass(frozen=True)
class Variant:
    """One controller as the table shows it: a kind, its tuned overlay, extra --set overrides."""

    label: str
    kind: str
    sets: tuple[str, ...] = ()
    overlay: bool = True  #: apply configs/controller/<kind>.yaml

    def files(self) -> list[Path]:
        f = CONFIG_DIR / "controller" / f"{self.kind}.yaml"
        return [f] if self.overlay and f.exists() else []


VARIANTS = (
    Variant("PID traditional", "pid", ("controller.k_ff=0", "controller.wc=40"), overlay=False),
    Variant("PID + flow FF (tuned)", "pid"),
    Variant("fuzzy IMC (tuned)", "fuzzy_imc"),
    Variant("ARC-LuGre published", "arc_lugre_paper"),
    Variant("ARC-LuGre (ours)", "arc_lugre"),
)

#: the paper's claims, (scenario, variant label) -> "+/-X um (source)". Its PID figures belong
#: to its "traditional" PID; the sinusoid figures are simulations, the step figures mill tests.
_ARC = ("ARC-LuGre published", "ARC-LuGre (ours)")
PAPER: dict[tuple[str, str], str] = {
    ("paper-sine", "PID traditional"): "±2.5 (sim)",
    ("paper-sine", "fuzzy IMC (tuned)"): "±0.7 (sim)",
    **{("paper-sine", a): "±0.3 (sim)" for a in _ARC},
    ("step-100um", "PID traditional"): "±8 (mill)",
    ("step-50um", "PID traditional"): "±8 (mill)",
    ("step-10um", "PID traditional"): "±6 (mill)",
    **{(s, a): "±2 (mill)" for s in ("step-100um", "step-50um", "step-10um") for a in _ARC},
}

METRICS = (("max_abs_error_um", "max µm"), ("rms_error_um", "rms µm"),
           ("p99_7_abs_error_um", "p99.7 µm"), ("settling_time_s", "t_s s"),
           ("overshoot_um", "overshoot µm"), ("max_tracking_error_um", "motion max µm"))


@dataclass(frozen=True)
class Job:
    scenario: str
    condition: str
    variant: Variant
    sets: tuple[str, ...] = ()  #: applied after the variant's (tuning candidates, robustness)
    trace_every: int = 0  #: keep every n-th sample of t, x, x_d (0: no trace)


def config_for(job: Job) -> Any:
    files = [CONFIG_DIR / "conditions" / f"{job.condition}.yaml", *job.variant.files()]
    # the in-process plant (hardware kind sim): the same sampling and one-period actuation delay
    # as the CANopen path through a SimulatedMill, about 3x faster
    sets = ["log.enabled=false", "hardware.kind=sim", f"controller.kind={job.variant.kind}",
            *job.variant.sets, *job.sets]
    return load(files, sets, job.scenario)


def run_job(job: Job) -> dict[str, Any]:
    """One lockstep run; returns the summary (+ a decimated trace). Never raises."""
    t0 = time.perf_counter()
    try:
        out = bringup.run_lockstep(config_for(job))
    except Exception as err:  # a bad candidate must not kill a sweep
        return {"job": job, "error": f"{type(err).__name__}: {err}", "summary": None}
    res: dict[str, Any] = {"job": job, "summary": out.summary, "error": None,
                           "wall_s": time.perf_counter() - t0}
    if job.trace_every:
        recs = out.records[::job.trace_every]
        res["t"] = [r.tick.t for r in recs]
        res["x"] = [r.meas.x_true for r in recs]
        res["xd"] = [r.ref.x for r in recs]
    return res


def progress(done: int, total: int, t0: float, label: str, stream: Any = sys.stderr) -> None:
    width = 30
    fill = int(width * done / total) if total else width
    el = time.perf_counter() - t0
    eta = el / done * (total - done) if done else 0.0
    stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total}  {el:5.0f} s"
                 f"  eta {eta:4.0f} s  {label[:40]:<40}")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_matrix(jobs: Sequence[Job], workers: int = 2, show: bool = True) -> list[dict[str, Any]]:
    """All jobs in a process pool (lockstep runs are CPU-bound); results in job order."""
    t0 = time.perf_counter()
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    if workers <= 1:
        for i, job in enumerate(jobs):
            results[i] = run_job(job)
            if show:
                progress(i + 1, len(jobs), t0, f"{job.scenario} {job.condition} {job.variant.label}")
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            for n, fut in enumerate(as_completed(futures), 1):
                i = futures[fut]
                results[i] = fut.result()
                if show:
                    j = jobs[i]
                    progress(n, len(jobs), t0, f"{j.scenario} {j.condition} {j.variant.label}")
    return [r for r in results if r is not None]


def merge_seeds(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, condition, variant): metric means over seeds, with (min-max)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in results:
        j = r["job"]
        groups.setdefault((j.scenario, j.condition, j.variant.label), []).append(r)
    merged = []
    for rs in groups.values():
        first = dict(rs[0])
        if len(rs) > 1 and all(r["summary"] for r in rs):
            s = dict(first["summary"])
            for key, _ in METRICS:
                vals = [r["summary"][key] for r in rs if r["summary"].get(key) is not None]
                if vals:
                    s[key] = Spread(sum(vals) / len(vals), min(vals), max(vals))
            s["trip_reason"] = next((r["summary"]["trip_reason"] for r in rs
                                     if r["summary"].get("trip_reason")), None)
            first["summary"] = s
        merged.append(first)
    return merged


@dataclass(frozen=True)
class Spread:
    mean: float
    lo: float
    hi: float

    def __str__(self) -> str:
        return f"{self.mean:.3g} ({self.lo:.2g}-{self.hi:.2g})"


def fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown_table(results: Iterable[dict[str, Any]]) -> str:
    head = "| scenario | condition | controller | " + " | ".join(m[1] for m in METRICS) + " | paper |"
    lines = [head, "|" + "---|" * (len(METRICS) + 4)]
    for r in results:
        job: Job = r["job"]
        s = r["summary"]
        if s is None:
            cells = ["error: " + r["error"]] + [""] * (len(METRICS) - 1)
        else:
            cells = [fmt(s.get(k)) for k, _ in METRICS]
            if s.get("trip_reason"):
                cells[0] += " (TRIP)"
        paper = PAPER.get((job.scenario, job.variant.label), "")
        lines.append(f"| {job.scenario} | {job.condition} | {job.variant.label} | "
                     + " | ".join(cells) + f" | {paper} |")
    return "\n".join(lines)


def compact_table(results: Iterable[dict[str, Any]]) -> str:
    """One row per (scenario, condition), one column per controller: "max / rms" in um."""
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for r in results:
        j: Job = r["job"]
        s = r["summary"]
        txt = "error" if s is None else (f"{_mean(s['max_abs_error_um']):.3g} / "
                                         f"{_mean(s['rms_error_um']):.3g}"
                                         + (" TRIP" if s.get("trip_reason") else ""))
        cells.setdefault((j.scenario, j.condition), {})[j.variant.label] = txt
    labels = [v.label for v in VARIANTS]
    lines = ["| scenario | condition | " + " | ".join(labels) + " | paper |",
             "|" + "---|" * (len(labels) + 3)]
    for (sc, cond), row in cells.items():
        short = {"PID traditional": "PID", "fuzzy IMC (tuned)": "fuzzy IMC",
                 "ARC-LuGre published": "ARC"}
        paper = " · ".join(f"{short[lab]} {PAPER[(sc, lab)]}" for lab in short if (sc, lab) in PAPER)
        lines.append(f"| {sc} | {cond} | " + " | ".join(row.get(lab, "-") for lab in labels)
                     + f" | {paper} |")
    return "\n".join(lines)


def _mean(v: Any) -> float:
    return v.mean if isinstance(v, Spread) else float(v)


def plot_figures(results: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """Figs. 6/7 (sinusoid position and error) and 9/10 (step positions and errors) per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: list[Path] = []
    by_key = {(r["job"].scenario, r["job"].condition, r["job"].variant.label): r for r in results
              if r.get("t")}
    labels = [v.label for v in VARIANTS]
    steps = [s for s in SCENARIOS if s.startswith("step") and any(k[0] == s for k in by_key)]
    for cond in CONDITIONS:
        sine = [(lab, by_key[("paper-sine", cond, lab)]) for lab in labels
                if ("paper-sine", cond, lab) in by_key]
        if sine:
            fig, ax = plt.subplots(figsize=(9, 4))
            ax.plot(sine[0][1]["t"], [1e3 * v for v in sine[0][1]["xd"]], "k--", lw=1.0,
                    label="reference")
            for lab, r in sine:
                ax.plot(r["t"], [1e3 * v for v in r["x"]], lw=0.8, label=lab)
            ax.set(xlabel="t [s]", ylabel="x [mm]", title=f"Fig. 6 analogue: sinusoid, {cond}")
            ax.legend(fontsize=7)
            written.append(_save(fig, out / f"fig6_sine_position_{cond}.png"))
            fig, axs = plt.subplots(len(sine), 1, figsize=(9, 1.8 * len(sine)), sharex=True)
            for a, (lab, r) in zip(axs, sine):
                a.plot(r["t"], [1e6 * (x - xd) for x, xd in zip(r["x"], r["xd"])], lw=0.6)
                a.axvspan(2.0, r["t"][-1], color="0.93", zorder=0)
                a.set_ylabel("e [µm]")
                a.set_title(lab, fontsize=8, loc="left")
                a.grid(alpha=0.3)
                _limit(a, r, 2.0)
            axs[-1].set_xlabel("t [s]  (shaded: steady-state window)")
            fig.suptitle(f"Fig. 7 analogue: sinusoid tracking error, {cond}")
            written.append(_save(fig, out / f"fig7_sine_error_{cond}.png"))
        if steps:
            for fig_no, what in ((9, "position"), (10, "error")):
                fig, axs = plt.subplots(1, len(steps), figsize=(4.2 * len(steps), 3.6), squeeze=False)
                for a, sc in zip(axs[0], steps):
                    for lab in labels:
                        r = by_key.get((sc, cond, lab))
                        if r is None:
                            continue
                        if what == "position":
                            a.plot(r["t"], [1e3 * v for v in r["x"]], lw=0.8, label=lab)
                        else:
                            a.plot(r["t"], [1e6 * (x - xd) for x, xd in zip(r["x"], r["xd"])],
                                   lw=0.6, label=lab)
                    if what == "position":
                        ref = next(by_key[(sc, cond, lab)] for lab in labels
                                   if (sc, cond, lab) in by_key)
                        a.plot(ref["t"], [1e3 * v for v in ref["xd"]], "k--", lw=0.8)
                        a.set_ylabel("x [mm]")
                    else:
                        a.set_ylabel("e [µm]")
                        a.set_ylim(-3, 3)
                        a.axvspan(3.0, 6.0, color="0.93", zorder=0)
                    a.set_title(sc, fontsize=9)
                    a.set_xlabel("t [s]")
                    a.grid(alpha=0.3)
                axs[0][0].legend(fontsize=6)
                fig.suptitle(f"Fig. {fig_no} analogue: S-curve steps ({what}), {cond}")
                written.append(_save(fig, out / f"fig{fig_no}_step_{what}_{cond}.png"))
    return written


def _limit(ax: Any, r: dict[str, Any], t_from: float) -> None:
    errs = [abs(x - xd) * 1e6 for t, x, xd in zip(r["t"], r["x"], r["xd"]) if t >= t_from]
    top = max(errs) if errs else 1.0
    ax.set_ylim(-1.3 * top - 1e-3, 1.3 * top + 1e-3)


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sinusoid and 100 um step only")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "paper", help="figure directory")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--condition", action="append", choices=CONDITIONS, default=None)
    ap.add_argument("--seeds", type=int, default=1,
                    help="repeat each run with run.seed = 1..N; cells show the mean and (min-max)")
    args = ap.parse_args(argv)
    if not args.no_plots and importlib.util.find_spec("matplotlib") is None:
        # said before the work, not after it: the table does not need matplotlib
        print("reproduce_paper: matplotlib is not installed (pip install 'agc_rt[plot]'); "
              "running without the figures", file=sys.stderr, flush=True)
        args.no_plots = True
    scenarios = QUICK_SCENARIOS if args.quick else SCENARIOS
    conditions = tuple(args.condition or CONDITIONS)
    every = 0 if args.no_plots else 5
    jobs = [Job(sc, cond, v, (f"run.seed={seed}",), trace_every=every if seed == 1 else 0)
            for sc in scenarios for cond in conditions for v in VARIANTS
            for seed in range(1, args.seeds + 1)]
    t0 = time.perf_counter()
    results = run_matrix(jobs, workers=args.jobs)
    merged = merge_seeds(results)
    table = markdown_table(merged) + "\n\nmax / rms steady-state error [um]" + (
        f", mean over seeds 1-{args.seeds}" if args.seeds > 1 else "") + ":\n\n" + compact_table(merged)
    print(table)
    print(f"\n{len(jobs)} runs in {time.perf_counter() - t0:.0f} s wall ({args.jobs} workers)")
    if args.markdown:
        args.markdown.write_text(table + "\n")
    if not args.no_plots:
        for p in plot_figures(results, args.out):
            print(f"wrote {p}")
    return 1 if any(r["error"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
