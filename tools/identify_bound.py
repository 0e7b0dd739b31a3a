"""How well can the steady Stribeck curve be identified at the speeds the pump reaches?

    python tools/identify_bound.py                       # the default sweep, preset S
    python tools/identify_bound.py --passes 0 --passes 2 --passes 6 --omega 300 --omega 314

The Cramer-Rao bound of the sweep (docs/commissioning.md sec. 5.1): the Fisher information of
F = F0 + sgn v (Fc + (Fs - Fc) e^-(|v|/vs)^d) + sigma2 v over the program's steady samples, with
white force noise of sqrt(A1^2 + A2^2) x the pressure sensors' RMS noise per cycle (nominal
sensors: 10 kPa). Prints, per Stribeck velocity and viscous coefficient of the randomized draws
(0.5x-2x the defaults), the smallest 1-sigma relative error any unbiased estimator can have for
Fc, vs, sigma2, for Fc when sigma2 is known, and for the well-conditioned combinations
F_ss(v_top) and Fc + sigma2 v_top. It needs no simulation; the bound is a floor (the measured
errors of tools/identify_study.py are about 1-2x it, the level means carry some loop noise).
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--omega", type=float, action="append",
                    help="[rad/s] motor speed limit of the run (limits.omega_max; default 300)")
    ap.add_argument("--passes", type=int, action="append",
                    help="sweep traverses per plateau speed (default the program's)")
    ap.add_argument("--traverse", type=float, default=17.5e-3, help="[m] (default 17.5 mm)")
    ap.add_argument("--pressure-noise", type=float, default=1.0e4, help="[Pa] RMS per chamber")
    ap.add_argument("--preset", default="S", choices=("S", "R"))
    args = ap.parse_args()
    base = CylinderParams(preset=args.preset, **({"A2": 0.0424} if args.preset == "R" else {}))
    noise = math.hypot(base.A1, base.A2 if args.preset == "S" else 0.0) * args.pressure_noise
    print(f"force noise {noise:.0f} N RMS per cycle; Fc {base.Fc:.0f} N, Fs - Fc "
          f"{base.Fs - base.Fc:.0f} N; 1-sigma relative bounds [%]")
    for omega in args.omega or [300.0]:
        v_max = 0.93 * base.Dp * omega / base.A1
        for passes in args.passes or [IdentifyProgram(x0=0.08).passes]:
            prog = IdentifyProgram(x0=0.08, experiment="sweep", v_max=v_max, passes=passes,
                                   traverse=args.traverse)
            levels = steady_samples(prog, 1000.0)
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
