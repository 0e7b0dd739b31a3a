"""How well can the steady Stribeck curve be identified at the speeds the pump reaches?

    python tools/identify_bound.py                       # the default sweep, preset S
    python tools/identify_bound.py --passes 0 --passes 2 --passes 6 --omega 300 --omega 314
    python tools/identify_bound.py --condition --preset S   # where the targets are reachable

The Cramer-Rao bound of the sweep (docs/commissioning.md sec. 5.1): the Fisher information of
F = F0 + sgn v (Fc + (Fs - Fc) e^-(|v|/vs)^d) + sigma2 v over the program's steady samples, with
white force noise of sqrt(A1^2 + A2^2) x the pressure sensors' RMS noise per cycle (nominal
sensors: 10 kPa). Prints, per Stribeck velocity and viscous coefficient of the randomized draws
(0.5x-2x the defaults), the smallest 1-sigma relative error any unbiased estimator can have for
Fc, vs, sigma2, for Fc when sigma2 is known, and for the well-conditioned combinations
F_ss(v_top) and Fc + sigma2 v_top. It needs no simulation; the bound is a floor (the measured
errors of tools/identify_study.py are about 1-2x it, the level means carry some loop noise).

``--condition``: where the issue's targets (Fc, Fs 5 %; vs 20 %; sigma2 15 %) are reachable. The
bound of Fc, Fs and sigma2 in newtons (N s/m) does not depend on Fc, Fs - Fc or sigma2 (the
curve is linear in them, and Fs - Fc only scales the vs column), only on v_top/vs; vs's
relative bound scales as 1/(Fs - Fc). So "the target at 95 %" (1-sigma bound <= target/2) is a
floor on Fc, Fs, Fs - Fc and sigma2 v_top for each v_top/vs, which the table prints.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agc_rt.identify.program import IdentifyProgram  # noqa: E402
from agc_rt.model import CylinderParams  # noqa: E402


def force_noise(base: CylinderParams, pressure_noise: float = 1.0e4) -> float:
    """[N] RMS force noise of one sample from the chamber pressures (preset R: the rod side sits
    on the accumulator and its pressure is not measured into the force)."""
    return math.hypot(base.A1, base.A2 if base.preset == "S" else 0.0) * pressure_noise


def top_speed(base: CylinderParams, omega: float = 300.0) -> float:
    """[m/s] the sweep's top speed: 93 % of the pump's flow at ``omega`` (limits.omega_max);
    preset R retracts on its load alone, the study runs it at 6 mm/s."""
    return 0.006 if base.preset == "R" else 0.93 * base.Dp * omega / base.A1


def steady_samples(prog: IdentifyProgram, rate: float) -> list[tuple[float, float]]:
    """(velocity, steady sample count) of every sweep level the fit uses."""
    return [(seg.v0, (seg.T - seg.skip) * rate) for seg in prog.segments
            if seg.tag == "level" and seg.T > seg.skip]


def fisher(levels: list[tuple[float, float]], noise: float, Fc: float, dF: float, vs: float,
           s2: float, d: float) -> np.ndarray:
    """Information matrix of (F0, Fc, Fs - Fc, vs, sigma2)."""
    info = np.zeros((5, 5))
    for v, n in levels:
        av, sg = abs(v), math.copysign(1.0, v)
        e = math.exp(-(av / vs) ** d)
        j = np.array([1.0, sg, sg * e, sg * dF * e * d * (av / vs) ** d / vs, v])
        info += n / noise**2 * np.outer(j, j)
    return info


def bounds(levels: list[tuple[float, float]], noise: float, Fc: float, dF: float, vs: float,
           s2: float, d: float, v_top: float) -> dict[str, float]:
    info = fisher(levels, noise, Fc, dF, vs, s2, d)
    cov = np.linalg.inv(info)
    known_s2 = np.linalg.inv(info[:4, :4])
    e = math.exp(-(v_top / vs) ** d)
    g_curve = np.array([0.0, 1.0, e, dF * e * d * (v_top / vs) ** d / vs, v_top])
    g_line = np.array([0.0, 1.0, 0.0, 0.0, v_top])
    return {"Fc": math.sqrt(cov[1, 1]) / Fc, "vs": math.sqrt(cov[3, 3]) / vs,
            "sigma2": math.sqrt(cov[4, 4]) / s2, "Fc (sigma2 known)": math.sqrt(known_s2[1, 1]) / Fc,
            "F_ss(v_top)": math.sqrt(g_curve @ cov @ g_curve) / (Fc + dF * e + s2 * v_top),
            "Fc + sigma2 v_top": math.sqrt(g_line @ cov @ g_line) / (Fc + s2 * v_top)}


#: the issue's relative error targets
TARGETS = {"Fc": 0.05, "Fs": 0.05, "vs": 0.20, "sigma2": 0.15}


def absolute_bounds(levels: list[tuple[float, float]], noise: float, vs: float, d: float,
                    v_top: float, dF: float = 1.0) -> dict[str, float]:
    """1-sigma bounds [N] of Fc, Fs and sigma2 v_top, and of vs (Fs - Fc) / vs, at ``vs``:
    independent of Fc, Fs - Fc and sigma2 (see the module's doc)."""
    cov = np.linalg.inv(fisher(levels, noise, 1.0, dF, vs, 1.0, d))
    g_fs = np.array([0.0, 1.0, 1.0, 0.0, 0.0])
    return {"Fc": math.sqrt(cov[1, 1]), "Fs": math.sqrt(g_fs @ cov @ g_fs),
            "vs": math.sqrt(cov[3, 3]) / vs * dF, "sigma2": math.sqrt(cov[4, 4]) * v_top}


def condition_table(levels: list[tuple[float, float]], noise: float, d: float, v_top: float,
                    ratios: tuple[float, ...]) -> list[str]:
    """Markdown rows: per v_top/vs the floors of Fc, Fs, Fs - Fc and sigma2 v_top [N] above
    which each target is met at 95 % (1-sigma bound <= target / 2) by an efficient estimator."""
    rows = ["| v_top/vs | vs [mm/s] | Fc >= [N] | Fs >= [N] | Fs - Fc >= [N] (vs 20 %) | "
            "sigma2 v_top >= [N] | = x force noise per cycle |", "|---|---|---|---|---|---|---|"]
    for r in ratios:
        vs = v_top / r
        b = absolute_bounds(levels, noise, vs, d, v_top)
        floor = {k: 2.0 * b[k] / TARGETS[k] for k in TARGETS}
        rows.append(f"| {r:g} | {vs * 1e3:.2f} | {floor['Fc']:.0f} | {floor['Fs']:.0f} | "
                    f"{floor['vs']:.0f} | {floor['sigma2']:.0f} | {floor['sigma2'] / noise:.2f} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--omega", type=float, action="append",
                    help="[rad/s] motor speed limit of the run (limits.omega_max; default 300)")
    ap.add_argument("--passes", type=int, action="append",
                    help="sweep traverses per plateau speed (default the program's)")
    ap.add_argument("--traverse", type=float, default=17.5e-3, help="[m] (default 17.5 mm)")
    ap.add_argument("--pressure-noise", type=float, default=1.0e4, help="[Pa] RMS per chamber")
    ap.add_argument("--preset", default="S", choices=("S", "R"))
    ap.add_argument("--v-top", type=float, default=None,
                    help="[m/s] top speed of the sweep (default: what omega gives; R: 6 mm/s)")
    ap.add_argument("--condition", action="store_true",
                    help="the floors above which the issue's targets are reachable")
    args = ap.parse_args()
    base = CylinderParams(preset=args.preset, **({"A2": 0.0424} if args.preset == "R" else {}))
    noise = force_noise(base, args.pressure_noise)
    print(f"force noise {noise:.0f} N RMS per cycle; Fc {base.Fc:.0f} N, Fs - Fc "
          f"{base.Fs - base.Fc:.0f} N; 1-sigma relative bounds [%]")
    for omega in args.omega or [300.0]:
        v_max = args.v_top or top_speed(base, omega)
        for passes in args.passes or [IdentifyProgram(x0=0.08).passes]:
            prog = IdentifyProgram(x0=0.08, experiment="sweep", v_max=v_max, passes=passes,
                                   traverse=args.traverse)
            levels = steady_samples(prog, 1000.0)
            if args.condition:
                print(f"\nv_top {v_max * 1e3:.2f} mm/s, passes {passes}, sweep "
                      f"{prog.duration:.1f} s, force noise {noise:.0f} N per cycle")
                print("\n".join(condition_table(levels, noise, base.stribeck_exp, v_max,
                                                (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0))))
                continue
            print(f"\nomega {omega:.0f} rad/s: v_top {v_max * 1e3:.2f} mm/s, passes {passes}, "
                  f"sweep {prog.duration:.1f} s")
            cols = ("Fc", "vs", "sigma2", "Fc (sigma2 known)", "F_ss(v_top)", "Fc + sigma2 v_top")
            print("| vs [mm/s] | v_top/vs | sigma2 [N s/m] | " + " | ".join(cols) + " |")
            print("|---" * (3 + len(cols)) + "|")
            for vs in (0.005, 0.007, 0.010, 0.014, 0.020):
                for s2 in (1.0e4, 2.0e4, 4.0e4):
                    b = bounds(levels, noise, base.Fc, base.Fs - base.Fc, vs, s2,
                               base.stribeck_exp, v_max)
                    print(f"| {vs * 1e3:.0f} | {v_max / vs:.2f} | {s2:.0e} | "
                          + " | ".join(f"{100 * b[c]:.1f}" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
