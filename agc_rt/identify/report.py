"""The identification report: Markdown with the estimates, the data behind them and PNGs.

PNGs (matplotlib, optional: ``pip install 'agc_rt[plot]'``): the Stribeck curve with its
measured levels and the fit, the continuity windows (pressure term against flow term: the bulk
modulus is the slope), the presliding loop, and the residuals of the curve fit. Without
matplotlib the report says so and holds the numbers only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from agc_rt.identify import fit
from agc_rt.identify.solve import TRUST, Identification


def write(ident: Identification, path: Path, wall_s: float | None = None) -> tuple[Path, str]:
    """Write the report (and its PNGs beside it). Returns the path and a note for the user."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pngs, note = _plots(ident, path)
    lines = ["# Identification report", ""]
    if note:  # how to get the plots, first
        lines += [note.strip().strip("()").capitalize() + ".", ""]
    mill = sum(log.t[-1] for log in ident.logs)
    lines += [f"{len(ident.logs)} experiment logs, {mill:.1f} s of mill time"
              + (f", fit {wall_s:.1f} s wall" if wall_s is not None else "") + ".", ""]
    lines += ["| experiment | log | duration [s] | stroke used [mm] |", "|---|---|---|---|"]
    for log in ident.logs:
        lines.append(f"| {log.experiment} | {log.path} | {log.t[-1]:.2f} | "
                     f"{(log.x.max() - log.x.min()) * 1e3:.3f} |")
    lines += ["", "## Estimates", "",
              "| parameter | value | unit | 95 % interval | trusted (limit) | configured | from |",
              "|---|---|---|---|---|---|---|"]
    conf = ident.logs[0].configured
    for e in ident.estimates.values():
        lo, hi = e.interval
        width = f"±{100 * e.rel_ci:.1f} %" if math.isfinite(e.rel_ci) else "unbounded"
        c = conf.C_t if e.name == "C_t" else getattr(conf, e.name, float("nan"))
        lines.append(f"| {e.name} | {e.value:.5g} | {e.unit} | {lo:.4g} .. {hi:.4g} ({width}) | "
                     f"{'yes' if ident.trusted(e.name) else 'NO'} "
                     f"(±{100 * TRUST.get(e.name, 0.2):.0f} %) | {c:.5g} | {e.source} |")
    if ident.motor_delay is not None:
        lines += ["", f"Command-to-speed delay: {ident.motor_delay} cycle(s)."]
    if ident.notes:
        lines += ["", "Not identified:", ""] + [f"- {n}" for n in ident.notes]
    sf = ident.stribeck
    if sf is not None:
        lines += ["", "## Steady friction (sweep levels)", "",
                  f"F0 (load at rest) {sf.F0.value:.1f} N; {len(sf.points)} levels used, "
                  f"{sf.dropped} dropped.", ""]
        for e in sf.at_top():  # tight where Fc, vs and sigma2 trade off (commissioning.md 5.1)
            width = f"±{100 * e.rel_ci:.1f} %" if math.isfinite(e.rel_ci) else "unbounded"
            lines.append(f"- {e.name} = {e.value:.5g} N, 95 % {width} ({e.source})")
        lines += ["", "| v [mm/s] | F - F0 [N] | se [N] | fit [N] |",
                  "|---|---|---|---|"]
        for v, F, se in sf.points:
            lines.append(f"| {v * 1e3:.4g} | {F - sf.F0.value:.1f} | {se:.1f} | "
                         f"{float(sf.curve(np.array([v]))[0]):.1f} |")
    lf = ident.loading
    if lf is not None:
        lines += ["", "## Loaded gap (loading holds)", "",
                  f"Ks {lf.Ks.value:.5g} N/m, preload at x_ref {lf.F_L0.value:.5g} N, friction "
                  f"holding a level {lf.friction.value:.4g} N (not written to plant:, see "
                  f"docs/commissioning.md sec. 4).", "",
                  "| x [mm] | F [kN] | dp [MPa] | leak flow [cm^3/s] | approached from |",
                  "|---|---|---|---|---|"]
        for x, F, dp, q, sgn in lf.points:
            lines.append(f"| {x * 1e3:.4f} | {F * 1e-3:.3f} | {dp * 1e-6:.3f} | {q * 1e6:.4f} | "
                         f"{'below' if sgn > 0 else 'above'} |")
    lines += [""] + [f"![{name}]({png.name})" for name, png in pngs] + [""]
    path.write_text("\n".join(lines))
    return path, note


def _plots(ident: Identification, path: Path) -> tuple[list[tuple[str, Path]], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return [], " (no plots: matplotlib is missing; pip install 'agc_rt[plot]')"
    out: list[tuple[str, Path]] = []
    stem = path.with_suffix("")
    sf = ident.stribeck
    if sf is not None:
        v, F, se = sf.points.T
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        vv = np.geomspace(np.abs(v).min() * 0.8, np.abs(v).max() * 1.2, 200)
        for sign in (1, -1):
            sel = np.sign(v) == sign
            ax.errorbar(np.abs(v[sel]) * 1e3, sign * (F[sel] - sf.F0.value), yerr=1.96 * se[sel],
                        fmt="o", label=f"levels {'+' if sign > 0 else '-'}")
        ax.plot(vv * 1e3, sf.curve(vv), "k-", label="fit")
        ax.set_xscale("log")
        ax.set_ylabel("|friction force| [N]")
        ax.legend()
        ax2.errorbar(np.abs(v) * 1e3, F - sf.F0.value - sf.curve(v), yerr=1.96 * se, fmt="o")
        ax2.axhline(0.0, color="k")
        ax2.set_xlabel("|v| [mm/s]")
        ax2.set_ylabel("residual [N]")
        out.append(_save(plt, fig, stem, "stribeck", "Stribeck curve and residuals"))
    beta = ident.estimates.get("beta_e")
    ct = ident.estimates.get("C_t")
    if beta is not None and ct is not None:
        R = np.concatenate([fit.continuity_rows(log) for log in ident.logs])
        a, y, b = R.T
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot((y - ct.value * b) * 1e6, a, ".", ms=3, label="windows")
        yy = np.linspace(y.min(), y.max(), 2)
        ax.plot(yy * 1e6, beta.value * yy, "k-", label=f"beta_e = {beta.value:.4g} Pa")
        ax.set_xlabel("Dp int w - A dx - C_t int dp  [cm^3]")
        ax.set_ylabel("V dp [m^3 Pa]")
        ax.legend()
        out.append(_save(plt, fig, stem, "continuity",
                         "Continuity windows: pressure build-up against flow"))
    pre = [log for log in ident.logs if log.experiment == "presliding"]
    if pre and sf is not None:
        log = pre[0]
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot((log.x - log.x[0]) * 1e6, log.force - sf.F0.value, ",", alpha=0.5)
        ax.set_xlabel("x - x0 [um]")
        ax.set_ylabel("F - F0 [N]")
        ax.set_title("presliding: force against displacement")
        out.append(_save(plt, fig, stem, "presliding", "Presliding loop"))
    return out, ""


def _save(plt: Any, fig: Any, stem: Path, suffix: str, title: str) -> tuple[str, Path]:
    p = stem.with_name(f"{stem.name}-{suffix}.png")
    fig.tight_layout()
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return title, p
