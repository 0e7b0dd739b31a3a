"""Every estimator over a set of logs, in dependency order: the identified model.

Order (each needs the ones before it): drive lag (all logs), steady Stribeck curve (sweep),
bulk modulus and leakage (all logs), the loaded gap's Ks, preload and leakage at several loads
(loading, if run), presliding (needs the curve), moving mass (needs the curve and sigma0). A missing experiment leaves its parameters unidentified (and says so); a
fit the data do not support does the same with the reason.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Sequence

from agc_rt.identify import data, fit
from agc_rt.identify.fit import Estimate, FitError, LoadingFit, StribeckFit

#: a parameter whose 95 % interval is wider than this (relative half-width) is not trusted
#: (the friction curve's limits are tight: its intervals come from a linearization and were
#: measured to undercover, tools/identify_study.py, docs/commissioning.md)
TRUST = {"tau_m": 0.15, "C_t": 0.25, "beta_e": 0.15, "m": 0.2, "Fc": 0.10, "Fs": 0.1,
         "vs": 0.15, "sigma2": 0.25, "sigma0": 0.3, "sigma1": 0.5, "Ks": 0.05, "F_L0": 0.05}


@dataclasses.dataclass
class Identification:
    logs: list[data.ExperimentLog]
    estimates: dict[str, Estimate]
    notes: list[str]  #: what could not be identified, and why
    stribeck: StribeckFit | None = None
    loading: LoadingFit | None = None  #: the loaded-gap holds (Ks, preload, C_t at the loads)
    motor_delay: int | None = None  #: [cycles] command to speed response

    def trusted(self, name: str, trust: dict[str, float] | None = None) -> bool:
        e = self.estimates.get(name)
        limit = (trust or TRUST).get(name, 0.2)
        return e is not None and math.isfinite(e.value) and e.value > 0 and e.rel_ci <= limit

    @property
    def known(self) -> dict[str, object]:
        return self.logs[0].known


def load_logs(paths: Sequence[Path | str]) -> list[data.ExperimentLog]:
    """:raises NotIdentificationData: a log that does not qualify, or logs of different mills."""
    logs = [data.load(p) for p in paths]
    if not logs:
        raise data.NotIdentificationData("no logs given")
    k0 = logs[0].known
    for log in logs[1:]:
        diff = [k for k in k0 if log.known[k] != k0[k]]
        if diff:
            raise data.NotIdentificationData(
                f"{log.path}: a different cylinder from {logs[0].path} ({', '.join(diff)} differ)")
    return logs


def identify(logs: Sequence[data.ExperimentLog]) -> Identification:
    """:raises FitError: nothing at all could be identified (scipy missing, or no usable data)."""
    fit.need_scipy()
    by = {}
    for log in logs:
        by.setdefault(log.experiment, []).append(log)
    est: dict[str, Estimate] = {}
    notes: list[str] = []
    out = Identification(list(logs), est, notes)

    def attempt(what: str, fn):  # type: ignore[no-untyped-def]
        try:
            return fn()
        except FitError as err:
            notes.append(f"{what}: {err}")
            return None

    r = attempt("drive lag", lambda: fit.motor_lag(logs))
    if r is not None:
        est["tau_m"], out.motor_delay = r
    if "sweep" in by:
        sf = attempt("Stribeck curve", lambda: fit.fit_stribeck(by["sweep"]))
        if sf is not None:
            out.stribeck = sf
            for e in (sf.Fc, sf.Fs, sf.vs, sf.sigma2):
                est[e.name] = e
    else:
        notes.append("Fc, Fs, vs, sigma2: no sweep experiment among the logs")
    r = attempt("bulk modulus and leakage", lambda: fit.fit_continuity(logs))
    if r is not None:
        est["beta_e"], est["C_t"] = r
    if "loading" in by:
        lf = attempt("loaded gap", lambda: fit.fit_loading(by["loading"]))
        if lf is not None:
            out.loading = lf
            est["Ks"], est["F_L0"] = lf.Ks, lf.F_L0
            # the holds' C_t where it is the better determined of the two (report: both)
            if lf.C_t.rel_ci < est.get("C_t", lf.C_t).rel_ci or "C_t" not in est:
                est["C_t"] = lf.C_t
    sf = out.stribeck
    if sf is None:
        notes.append("sigma0, sigma1, m: need the Stribeck curve from a sweep")
        return out
    if "presliding" in by:
        r = attempt("presliding", lambda: fit.fit_presliding(by["presliding"], sf))
        if r is not None:
            est["sigma0"], est["sigma1"] = r
    else:
        notes.append("sigma0, sigma1: no presliding experiment among the logs")
    if "mass" in by:
        if "sigma0" in est:
            r = attempt("mass", lambda: fit.fit_mass(by["mass"], sf, est["sigma0"].value))
            if r is not None:
                est["m"] = r
        else:
            notes.append("m: needs sigma0 from the presliding experiment")
    else:
        notes.append("m: no mass experiment among the logs")
    if not est:
        raise FitError("nothing could be identified: " + "; ".join(notes))
    return out
