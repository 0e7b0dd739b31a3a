"""Randomized true plants for identification studies: seeded draws around the defaults.

Every identified number is drawn log-uniformly between 0.5x and 2x its default (both leakage
coefficients separately; the Stribeck excess Fs - Fc rather than Fs, so that Fs >= Fc holds).
The geometry, the pump, the circuit settings and the Stribeck exponent stay as configured:
commissioning takes them from data sheets.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

from agc_rt.model import CylinderParams, preset

#: the drawn numbers (Fs through the excess Fs - Fc)
DRAWN = ("tau_m", "C_ip", "C_ic", "beta_e", "m", "Fc", "Fs", "vs", "sigma2", "sigma0", "sigma1")


def random_plant(seed: int, preset_name: str = "S", base: CylinderParams | None = None,
                 low: float = 0.5, high: float = 2.0) -> CylinderParams:
    """The plant of draw ``seed`` (same seed, same plant)."""
    if base is None:
        base = CylinderParams(**preset(preset_name))  # type: ignore[arg-type]
    rng = random.Random(f"agc-plant-{seed}-{preset_name}")

    def f() -> float:
        return math.exp(rng.uniform(math.log(low), math.log(high)))

    changes = {name: getattr(base, name) * f() for name in DRAWN if name not in ("Fs",)}
    changes["Fs"] = changes["Fc"] + (base.Fs - base.Fc) * f()
    return replace(base, **changes)


def restricted_plant(seed: int, preset_name: str, v_top: float, noise: float,
                     ratio: tuple[float, float] = (5.0, 8.0),
                     viscous: tuple[float, float] = (0.5, 1.0)) -> CylinderParams:
    """Draw ``seed`` with its friction where the steady curve is identifiable to the issue's
    targets (docs/commissioning.md sec. 5.1, ``tools/identify_bound.py --condition``): as
    :func:`random_plant`, except v_top/vs log-uniform in ``ratio`` and the viscous force at the
    top speed, sigma2 v_top, log-uniform in ``viscous`` x ``noise`` [N] (the force noise of one
    sample). ``v_top`` [m/s] is the sweep's top speed."""
    p = random_plant(seed, preset_name)
    rng = random.Random(f"agc-plant-restricted-{seed}-{preset_name}")

    def between(lo: float, hi: float) -> float:
        return math.exp(rng.uniform(math.log(lo), math.log(hi)))

    return replace(p, vs=v_top / between(*ratio), sigma2=between(*viscous) * noise / v_top)


def plant_overrides(p: CylinderParams) -> dict[str, float]:
    """The drawn numbers as a ``plant:`` config mapping."""
    return {name: float(getattr(p, name)) for name in DRAWN}


def random_load(seed: int, preset_name: str = "S", Ks: float = 1.5e9, F_L0: float = 600e3,
                low: float = 0.5, high: float = 2.0) -> dict[str, float]:
    """The loaded gap of draw ``seed`` for a loading test: mill stiffness and preload each
    log-uniform in [low, high] x the paper's rolling condition (1.5e9 N/m, 600 kN)."""
    rng = random.Random(f"agc-load-{seed}-{preset_name}")
    return {name: base * math.exp(rng.uniform(math.log(low), math.log(high)))
            for name, base in (("Ks", Ks), ("F_L0", F_L0))}
