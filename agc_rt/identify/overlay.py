"""The site overlay: the identified ``plant:`` numbers as a YAML file ``agc-run -c`` takes.

Trusted estimates are written with their 95 % interval and the configured value as comments;
the logs they came from are in the header. A parameter whose interval is too wide (see
:data:`agc_rt.identify.solve.TRUST`) is listed in the header as not trusted and left out of
``plant:``, so the configured value stays in force -- except where that would put Fs below Fc
(:func:`consistent_friction`: a consistent stand-in, flagged). The total leakage C_t is written
as C_ip and C_ic in the configured ratio (only their sum is identifiable without a valve that
isolates the pump). The file is checked by resolving it over the runs' configuration before
it is written.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
import os
from pathlib import Path
from typing import Any

from agc_rt import __version__
from agc_rt.config import deep_merge, resolve, yaml_load
from agc_rt.identify.fit import Estimate
from agc_rt.identify.solve import TRUST, Identification
from agc_rt.model import CylinderParams

#: the order of the plant keys in the overlay
ORDER = ("tau_m", "beta_e", "C_t", "m", "Fc", "Fs", "vs", "sigma2", "sigma0", "sigma1")


def _num(v: float) -> str:
    return f"{v:.6g}"


def _sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def plant_values(ident: Identification, trust: dict[str, float] | None = None
                 ) -> tuple[dict[str, float], list[str]]:
    """The ``plant:`` mapping to write and the lines about what was left out."""
    conf = ident.logs[0].configured
    out: dict[str, float] = {}
    left: list[str] = []
    limits = trust or TRUST
    for name in ORDER:
        e = ident.estimates.get(name)
        if e is None:
            continue
        if not ident.trusted(name, limits):
            width = "unbounded" if not math.isfinite(e.rel_ci) else f"+-{100 * e.rel_ci:.0f} %"
            left.append(f"{name}: identified {_num(e.value)} {e.unit}, 95 % interval {width} "
                        f"(limit +-{100 * limits.get(name, 0.2):.0f} %): NOT TRUSTED, the "
                        f"configured value stays")
            continue
        if name == "C_t":
            share = conf.C_ip / conf.C_t if conf.C_t > 0 else 1.0
            out["C_ip"] = e.value * share
            out["C_ic"] = e.value * (1.0 - share)
        else:
            out[name] = e.value
    out, notes, stand_in = consistent_friction(out, conf)
    left = [line.replace("the configured value stays", "a consistent stand-in is written")
            if line.split(":")[0] in stand_in else line for line in left]
    return out, left + notes


def consistent_friction(values: dict[str, float], conf: CylinderParams
                        ) -> tuple[dict[str, float], list[str], set[str]]:
    """Fs >= Fc between the written and the configured numbers that stay: the values, the lines
    about what changed, and the names written as stand-ins (not estimates).

    A trusted Fs below a configured Fc that stays (Fc not trusted) is kept, and Fc is written as
    the configured ratio Fc/Fs times it: dropping the trusted Fs would leave the whole friction
    level at the configuration, which on a plant with ~0.6x the default friction cost the ARC
    2x its tracking error (docs/commissioning.md 5.3, plants R1/R2). Likewise a trusted Fc above
    a configured Fs that stays. Both trusted and inconsistent cannot come out of the fit (it
    bounds Fs - Fc >= 0); should it, the pair is left out."""
    out = dict(values)
    notes: list[str] = []
    stand_in: set[str] = set()
    fc, fs = out.get("Fc", conf.Fc), out.get("Fs", conf.Fs)
    if fs >= fc:
        return out, notes, stand_in
    for known, kept in (("Fs", "Fc"), ("Fc", "Fs")):
        if known in out and kept not in out:
            ratio = getattr(conf, kept) / getattr(conf, known)
            out[kept] = ratio * out[known]
            stand_in.add(kept)
            notes.append(f"{kept}: the configured {_num(getattr(conf, kept))} N is "
                         f"{'above' if kept == 'Fc' else 'below'} the identified {known} "
                         f"{_num(out[known])} N: written as the configured {kept}/{known} "
                         f"({ratio:.3g}) x the identified {known} = {_num(out[kept])} N, a "
                         f"consistent stand-in, not an estimate")
            return out, notes, stand_in
    notes.append(f"Fc, Fs: identified {_num(out.pop('Fc'))} N above {_num(out.pop('Fs'))} N: "
                 f"left out, the configured values stay")
    return out, notes, stand_in


def render(ident: Identification, trust: dict[str, float] | None = None,
           now: _dt.datetime | None = None) -> tuple[str, dict[str, float]]:
    """The overlay's text and its ``plant:`` values. :raises ConfigError: it would not resolve."""
    values, left = plant_values(ident, trust)
    conf = ident.logs[0].configured
    now = now or _dt.datetime.now(_dt.timezone.utc)
    lines = [
        f"# agc_rt site overlay: the cylinder's model identified by agc-identify "
        f"(agc_rt {__version__}), {now.strftime('%Y-%m-%dT%H:%M:%SZ')}",
        "# Use it as it is, after the site's other files: agc-run -c SITE.yaml -c THIS.yaml",
        "# From the logs (experiment, file, bytes, sha256/16):",
    ]
    for log in ident.logs:
        lines.append(f"#   {log.experiment:<11} {log.path}  {os.path.getsize(log.path)}  "
                     f"{_sha(log.path)}")
    lines.append("# Each value: the 95 % interval from the fit's residuals; the value configured "
                 "when identified.")
    if left:
        lines.append("# Left out (the configured values stay in force):")
        lines += [f"#   {line}" for line in left]
    for note in ident.notes:
        lines.append(f"#   not identified: {note}")
    lines += _curve_lines(ident) + _loaded_lines(ident)
    lines.append("plant:")
    for name in ORDER:
        keys = ("C_ip", "C_ic") if name == "C_t" else (name,)
        e = ident.estimates.get(name)
        for key in keys:
            if key in values and not ident.trusted(name, trust or TRUST) and key in ("Fc", "Fs"):
                lines.append(f"  {key}: {_num(values[key])}  # [N] NOT TRUSTED: a consistent "
                             f"stand-in (see above); configured {_num(getattr(conf, key))}")
                continue
            if key not in values or e is None:
                continue
            lo, hi = e.interval
            scale = values[key] / e.value if e.value else 1.0
            lines.append(f"  {key}: {_num(values[key])}  # [{e.unit}] 95 %: {_num(lo * scale)} .. "
                         f"{_num(hi * scale)} (+-{100 * e.rel_ci:.1f} %); configured "
                         f"{_num(getattr(conf, key))}; {e.source}")
    text = "\n".join(lines) + "\n"
    check(ident, text)
    return text, values


def _curve_lines(ident: Identification) -> list[str]:
    """What the sweep pins down even where Fc, vs, sigma2 are not separable (a comment: the
    controllers take the separate numbers, so these are for the engineer)."""
    sf = ident.stribeck
    if sf is None:
        return []
    out = ["# Steady friction at the top speed measured (well conditioned, docs/commissioning.md "
           "5.1):"]
    for e in sf.at_top():
        width = "unbounded" if not math.isfinite(e.rel_ci) else f"+-{100 * e.rel_ci:.1f} %"
        out.append(f"#   {e.name} = {_num(e.value)} N (95 % {width}; {e.source})")
    return out


def _loaded_lines(ident: Identification) -> list[str]:
    """Ks and the preload describe the loaded mill, not the cylinder: an overlay taken by every
    run would override an open-gap scenario's Ks = 0, so they are comments for the site's
    loaded configuration."""
    if ident.loading is None:
        return []
    out = ["# Loaded gap (for the site's loaded-mill file; not written to plant:):"]
    for e in (ident.loading.Ks, ident.loading.F_L0):
        width = "unbounded" if not math.isfinite(e.rel_ci) else f"+-{100 * e.rel_ci:.2f} %"
        out.append(f"#   {e.name}: {_num(e.value)}  # [{e.unit}] 95 % {width}; {e.source}")
    return out


def check(ident: Identification, text: str) -> None:
    """The overlay over the first run's configuration must resolve. :raises ConfigError:"""
    over: Any = yaml_load(text)
    resolve(deep_merge(ident.logs[0].tree, over))


def write(path: Path, text: str) -> None:
    """Write atomically (a partial overlay never exists under the final name)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
