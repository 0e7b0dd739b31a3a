"""The logs of commissioning experiments as arrays, with what the fit may know about the mill.

A log qualifies when its embedded configuration has ``reference.kind: identify`` (it was made
by ``agc-identify run`` or by ``agc-run`` with that reference), it is whole (no damage, a
finished file) and it holds the whole program. The fit takes from the configuration only what
a commissioning engineer knows before identifying: the geometry, the pump displacement, the
charge and relief settings, the drive's acceleration limit, the Stribeck exponent
(:data:`KNOWN`), and the program that was run. It never reads the numbers it identifies.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from agc_rt.config import resolve, yaml_load
from agc_rt.datalog.reader import LogScan
from agc_rt.datalog.schema import LogFormatError
from agc_rt.identify.program import IdentifyProgram
from agc_rt.datalog.logtools import cycle_dicts, damage_note
from agc_rt.model import CylinderParams

#: plant numbers the fit takes as known (data sheets, drawings, settings)
KNOWN = ("preset", "A1", "A2", "L", "V01", "V02", "Dp", "p_acc", "dp_crack", "p_relief", "a_max",
         "n_max", "stribeck_exp")
#: plant numbers the fit identifies (and the overlay may write)
IDENTIFIED = ("tau_m", "C_ip", "C_ic", "beta_e", "m", "Fc", "Fs", "vs", "sigma2", "sigma0",
              "sigma1")


class NotIdentificationData(Exception):
    """A log that the fit cannot use; the message says which and why, in one line."""


@dataclasses.dataclass
class ExperimentLog:
    path: Path
    experiment: str
    program: IdentifyProgram
    known: dict[str, Any]  #: the :data:`KNOWN` plant numbers
    configured: CylinderParams  #: the model the run was configured with (overlay comments only)
    tree: dict[str, Any]  #: the run's configuration tree (to check an overlay against)
    dt: float
    t: np.ndarray
    x: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    w: np.ndarray  #: [rad/s] measured motor speed
    u: np.ndarray  #: [rad/s] speed command written
    xr: np.ndarray  #: [m] set-point
    ok: np.ndarray  #: bool: the cycle ran under control with a fresh, healthy sample

    @property
    def force(self) -> np.ndarray:
        """[N] the hydraulic force A1 pa - A2 pb."""
        return self.known["A1"] * self.pa - self.known["A2"] * self.pb


_FIELDS = ("tick_t", "meas_x", "meas_p_a", "meas_p_b", "meas_omega", "applied_omega", "ref_x",
           "verdict", "meas_health", "meas_age")


def load(path: Path | str) -> ExperimentLog:
    """:raises NotIdentificationData: not an identification run, damaged, or too short."""
    path = Path(path)
    if not path.is_file():
        raise NotIdentificationData(f"{path}: {'not a file' if path.exists() else 'no such file'}")
    try:
        with LogScan(path) as scan:
            rows = [[d[k] for k in _FIELDS] for _, d in cycle_dicts(scan)]
            note = damage_note(scan)
            finished = scan.finished
            tree_yaml = scan.metadata.get("config", {}).get("yaml")
    except (LogFormatError, OSError) as err:
        raise NotIdentificationData(f"{path}: not a readable agc_rt log ({err})") from None
    if note or not finished:
        raise NotIdentificationData(f"{path}: the log is damaged ({note or 'not finished'}); "
                                    f"re-run the experiment")
    if not tree_yaml:
        raise NotIdentificationData(f"{path}: the log has no embedded configuration")
    try:
        tree = yaml_load(tree_yaml)
        cfg = resolve(tree)
    except Exception as err:  # a config this version cannot resolve
        raise NotIdentificationData(f"{path}: its configuration does not resolve ({err})") from None
    ref = dict(cfg.reference)
    if ref.get("kind") != "identify":
        raise NotIdentificationData(f"{path}: not an identification experiment (reference kind "
                                    f"{ref.get('kind')!r}; make one with agc-identify run)")
    ref.pop("kind")
    try:
        program = IdentifyProgram(**{"x0": cfg.run.x0, **ref})
    except Exception as err:
        raise NotIdentificationData(f"{path}: its identification program is invalid ({err})") \
            from None
    arr = np.array(rows, dtype=float) if rows else np.zeros((0, len(_FIELDS)))
    need = program.duration
    have = arr[-1, 0] - arr[0, 0] if len(arr) else 0.0
    if len(arr) < 10 or have < 0.98 * need - 2 * cfg.loop.dt:
        raise NotIdentificationData(f"{path}: holds {max(have, 0.0):.3f} s of the {need:.3f} s "
                                    f"experiment {program.experiment!r} (tripped or cut short)")
    t, x, pa, pb, w, u, xr, verdict, health, age = arr.T
    finite = np.isfinite(x) & np.isfinite(pa) & np.isfinite(pb) & np.isfinite(w) & np.isfinite(u)
    ok = (verdict == 0) & (health == 0) & (age == 0) & finite
    if ok.mean() < 0.95:
        raise NotIdentificationData(f"{path}: only {100 * ok.mean():.0f} % of its cycles ran "
                                    f"under control with healthy samples")
    for a in (x, pa, pb, w, u):
        a[~finite] = 0.0
    known = {k: getattr(cfg.plant, k) for k in KNOWN}
    return ExperimentLog(path, program.experiment, program, known, cfg.plant, tree, cfg.loop.dt,
                         t - t[0], x, pa, pb, w, u, xr, ok)
