"""Estimators of the cylinder's model from the experiments' logs (docs/commissioning.md sec. 3).

Each estimator returns :class:`Estimate` s: a value, its standard error from the residuals
(the residual variance, with the sample count reduced for the residuals' lag-1 correlation), and
the samples it used. The rules that drop samples are stated where they are applied.

=============  ==========================  ====================================================
parameter(s)   experiment(s)               estimator
=============  ==========================  ====================================================
tau_m          every log                   w[k+1] - u[k-d] = a (w[k] - u[k-d]): LS for a, the
                                           delay d (cycles) by the smallest residual; tau = -dt/ln a
Fc Fs vs       sweep                       mean force per constant-velocity level, bounded NLS of
sigma2 (F0)                                F0 + sgn v (Fc + (Fs-Fc) e^-(|v|/vs)^d) + sigma2 v
beta_e, C_t    every log                   the chambers' continuity over windows,
                                           V dp = beta (Dp int w - A dx) - beta C_t int dp dt
                                           (LS with the pressure term as the dependent variable)
m              mass                        zero-phase filtered force balance
                                           F - F_ss(v) = m a + F0
sigma0 sigma1  presliding                  LuGre bristle state along the measured path,
                                           F = F0 + sigma0 z + sigma1 z' + sigma2 v (NLS in sigma0)
=============  ==========================  ====================================================
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from agc_rt.identify.data import ExperimentLog

try:
    from scipy import optimize, signal
except ImportError:  # pragma: no cover - the optional extra
    optimize = signal = None

Z95 = 1.96


class FitError(Exception):
    """The data do not support a fit; the message says why, in one line."""


def need_scipy() -> None:
    if optimize is None:
        raise FitError("the fit needs scipy: pip install 'agc_rt[identify]'")


@dataclasses.dataclass(frozen=True)
class Estimate:
    name: str
    value: float
    se: float  #: standard error (inf: not identified)
    unit: str
    source: str  #: experiment(s) and estimator
    samples: int

    @property
    def rel_ci(self) -> float:
        """Half-width of the 95 % interval relative to |value|."""
        if not math.isfinite(self.se) or self.value == 0.0:
            return math.inf
        return Z95 * self.se / abs(self.value)

    @property
    def interval(self) -> tuple[float, float]:
        return self.value - Z95 * self.se, self.value + Z95 * self.se


def _n_eff_factor(res: np.ndarray) -> float:
    """n / n_eff for residuals with lag-1 correlation rho: (1 + rho)/(1 - rho), at least 1."""
    if len(res) < 3:
        return 1.0
    r = res - res.mean()
    den = float(np.dot(r, r))
    if den <= 0.0:
        return 1.0
    rho = float(np.dot(r[1:], r[:-1])) / den
    rho = min(max(rho, 0.0), 0.99)
    return (1.0 + rho) / (1.0 - rho)


def _ls(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear LS: (theta, covariance from the residuals, residuals).

    The columns are scaled to unit norm first: regressors of very different units (a flow
    volume ~1e-7 m^3 beside a pressure integral ~1e5 Pa s) would otherwise fall under lstsq's
    singular-value cut-off and be dropped (measured: beta_e = 0 on a long sweep)."""
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0.0] = 1.0
    As = A / scale
    theta_s, *_ = np.linalg.lstsq(As, y, rcond=None)
    theta = theta_s / scale
    res = y - A @ theta
    dof = max(len(y) - A.shape[1], 1)
    s2 = float(res @ res) / dof * _n_eff_factor(res)
    try:
        cov = s2 * np.linalg.inv(As.T @ As) / np.outer(scale, scale)
    except np.linalg.LinAlgError:
        cov = np.full((A.shape[1], A.shape[1]), np.inf)
    return theta, cov, res


def _jac_cov(jac: np.ndarray, res: np.ndarray) -> np.ndarray:
    dof = max(len(res) - jac.shape[1], 1)
    s2 = float(res @ res) / dof * _n_eff_factor(res)
    jtj = jac.T @ jac
    if not np.all(np.isfinite(jtj)) or np.linalg.cond(jtj) > 1e14:
        return np.full((jac.shape[1], jac.shape[1]), np.inf)
    return s2 * np.linalg.inv(jtj)


def _segments(log: ExperimentLog, tag: str, settled: bool = False) -> list[tuple[int, int, float]]:
    """(first index, end index, velocity) of the program's segments with ``tag`` (from the end
    of their settling time with ``settled``)."""
    out = []
    for seg in log.program.segments:
        if seg.tag == tag:
            i = int(np.searchsorted(log.t, seg.t0 + (seg.skip if settled else 0.0) - 1e-9))
            j = int(np.searchsorted(log.t, seg.t0 + seg.T - 1e-9))
            out.append((i, j, seg.v0))
    return out


# ---- motor / drive lag -------------------------------------------------------------------------
def motor_lag(logs: Sequence[ExperimentLog]) -> tuple[Estimate, int]:
    """First-order speed-loop lag and the command-to-speed delay in cycles.

    Samples kept: both cycles under control, the speed changing slower than 70 % of the drive's
    acceleration limit (that stretch is a ramp, not the lag), and |w[k] - u[k-d]| > 0.05 rad/s.
    """
    best: tuple[float, int, float, float, int] | None = None
    dt = logs[0].dt
    for d in range(4):
        rs, ys = [], []
        for log in logs:
            w, u, ok = log.w, log.u, log.ok
            k = np.arange(d, len(w) - 1)
            r = w[k] - u[k - d]
            y = w[k + 1] - u[k - d]
            keep = ok[k] & ok[k + 1] & ok[k - d] & (np.abs(r) > 0.05) & (
                np.abs(w[k + 1] - w[k]) < 0.7 * log.known["a_max"] * dt)
            rs.append(r[keep])
            ys.append(y[keep])
        r, y = np.concatenate(rs), np.concatenate(ys)
        if len(r) < 50:
            continue
        theta, cov, res = _ls(r[:, None], y)
        score = float(res @ res) / len(res)
        if best is None or score < best[0]:
            best = (score, d, float(theta[0]), float(math.sqrt(cov[0, 0])), len(r))
    if best is None or not 0.0 < best[2] < 1.0:
        raise FitError("motor lag: the logs hold too few speed changes to fit it")
    _, d, a, sa, n = best
    tau = -dt / math.log(a)
    se = dt / (a * math.log(a) ** 2) * sa
    return Estimate("tau_m", tau, se, "s", "all logs: speed-loop regression", n), d


# ---- steady Stribeck curve -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class StribeckFit:
    F0: Estimate
    Fc: Estimate
    Fs: Estimate
    vs: Estimate
    sigma2: Estimate
    exponent: float
    points: np.ndarray  #: rows (v [m/s], F [N], se [N]) of the levels used
    dropped: int
    #: covariance of (F0, Fc, Fs - Fc, ln vs, sigma2) from the residuals (inf: not bounded)
    cov: np.ndarray = dataclasses.field(default_factory=lambda: np.full((5, 5), np.inf))

    def curve(self, v: np.ndarray) -> np.ndarray:
        """[N] the fitted steady friction force at velocity ``v`` (without F0)."""
        return stribeck(v, self.Fc.value, self.Fs.value, self.vs.value, self.sigma2.value,
                        self.exponent)

    @property
    def v_top(self) -> float:
        """[m/s] the fastest level measured."""
        return float(np.abs(self.points[:, 0]).max())

    def at_top(self) -> tuple[Estimate, Estimate]:
        """The well-conditioned combinations at the top speed v_top: the steady friction
        F_ss(v_top) = Fc + (Fs - Fc) e^-(v_top/vs)^d + sigma2 v_top, and the plateau line
        Fc + sigma2 v_top. Below about twice vs, Fc and sigma2 are nearly collinear (both
        raise the curve's top end) while these stay tight (docs/commissioning.md sec. 5.1)."""
        v = self.v_top
        dF, vs, d = self.Fs.value - self.Fc.value, self.vs.value, self.exponent
        e = math.exp(-(v / vs) ** d)
        g_curve = np.array([0.0, 1.0, e, dF * e * d * (v / vs) ** d, v])
        g_line = np.array([0.0, 1.0, 0.0, 0.0, v])
        out = []
        for name, g, value in (("F_ss(v_top)", g_curve, self.Fc.value + dF * e + self.sigma2.value * v),
                               ("Fc+sigma2*v_top", g_line, self.Fc.value + self.sigma2.value * v)):
            var = float(g @ self.cov @ g) if np.all(np.isfinite(self.cov)) else math.inf
            out.append(Estimate(name, value, math.sqrt(max(var, 0.0)), "N",
                                f"sweep: at v_top = {v * 1e3:.2f} mm/s", len(self.points)))
        return out[0], out[1]


def stribeck(v: np.ndarray, Fc: float, Fs: float, vs: float, s2: float, delta: float) -> np.ndarray:
    av = np.abs(v)
    return np.sign(v) * (Fc + (Fs - Fc) * np.exp(-(av / vs) ** delta)) + s2 * v


#: a sweep level's motor speed RMS about its mean above both of these is a loop limit cycle
#: (the speed's noise at a level is ~0.3 rad/s)
SWING_MIN = 1.0  #: [rad/s]
SWING_REL = 0.15  #: [-] as piston velocity (x Dp / A1), of the level's velocity


def level_points(log: ExperimentLog) -> tuple[np.ndarray, int]:
    """(v, F, se) per sweep level and the number of levels dropped.

    Rules: the level's settling time (the program's: 0.1 s + 40 um of travel, +0.1 s after the
    reversal) is not used; the level's velocity is its displacement over the rest divided by the
    time (the position averaged over 11 samples at both ends); a level whose velocity is off the
    commanded one by more than 3 %, or with a cycle not under control, is dropped (stick-slip,
    lost track); so is a level whose motor speed swings (RMS about its mean above 1 rad/s and,
    as piston velocity Dp/A1 x RMS, above 15 % of the level's velocity): a limit cycle of the
    tracking loop (measured: 17-48 Hz on the steep drop of low-vs curves), over which the mean
    force is not the steady curve's (off by up to 9 standard errors, docs/commissioning.md 5.1).
    The swing is compared with the velocity, not the mean speed: in preset R the pump's mean
    speed while retracting is mostly the flow it pushes against the accumulator.
    """
    F = log.force
    pts, dropped = [], 0
    for a, j, v_cmd in _segments(log, "level", settled=True):
        if j - a < 40:
            dropped += 1
            continue
        if not log.ok[a:j].all():
            dropped += 1
            continue
        x0 = log.x[a:a + 11].mean()
        x1 = log.x[j - 11:j].mean()
        T = log.t[j - 6] - log.t[a + 5]
        v = (x1 - x0) / T
        if abs(v - v_cmd) > 0.03 * abs(v_cmd):
            dropped += 1
            continue
        w = log.w[a:j]
        swing = float(w.std())
        if swing > SWING_MIN and swing * log.known["Dp"] / log.known["A1"] > SWING_REL * abs(v):
            dropped += 1
            continue
        f = F[a:j]
        n = len(f)
        se = float(f.std(ddof=1)) / math.sqrt(n / _n_eff_factor(f))
        pts.append((v, float(f.mean()), se))
    return np.array(pts).reshape(-1, 3), dropped


def fit_stribeck(logs: Sequence[ExperimentLog]) -> StribeckFit:
    """Bounded NLS of the steady friction curve; vs from a log grid first, then polished."""
    need_scipy()
    pts, dropped = [], 0
    for log in logs:
        p, d = level_points(log)
        pts.append(p)
        dropped += d
    P = np.concatenate(pts)
    if len(P) < 8 or (P[:, 0] > 0).sum() < 4 or (P[:, 0] < 0).sum() < 4:
        raise FitError(f"Stribeck curve: {len(P)} usable sweep levels ({dropped} dropped); "
                       f"need at least 4 in each direction")
    v, F, se = P.T
    delta = float(logs[0].known["stribeck_exp"])
    wts = 1.0 / np.maximum(se, 1e-9)
    av = np.abs(v)

    def design(vs: float) -> np.ndarray:  # columns for [F0, Fc, Fs - Fc, sigma2]
        e = np.exp(-(av / vs) ** delta)
        return np.column_stack([np.ones_like(v), np.sign(v), np.sign(v) * e, v])

    lo_lin = np.array([-np.inf, 0.0, 0.0, 0.0])
    best = None
    for vs in np.geomspace(av.min() * 0.3, av.max() * 10.0, 80):
        A = design(vs) * wts[:, None]
        r = optimize.lsq_linear(A, F * wts, bounds=(lo_lin, np.full(4, np.inf)))
        if best is None or r.cost < best[0]:
            best = (r.cost, vs, r.x)
    _, vs0, th0 = best
    F00, Fc0, dF0, s20 = th0

    def resid(p: np.ndarray) -> np.ndarray:
        F0, Fc, dF, lvs, s2 = p
        return (F - F0 - stribeck(v, Fc, Fc + dF, math.exp(lvs), s2, delta)) * wts

    x0 = np.array([F00, max(Fc0, 1.0), dF0, math.log(vs0), s20])
    lo = np.array([-np.inf, 0.0, 0.0, math.log(av.min() * 0.1), 0.0])
    hi = np.array([np.inf, np.inf, np.inf, math.log(av.max() * 100.0), np.inf])
    x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
    sol = optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale="jac")
    F0, Fc, dF, lvs, s2 = sol.x
    cov = _jac_cov(sol.jac, sol.fun)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # Fs = Fc + dF: its variance with the covariance of the two
    se_fs = math.sqrt(max(cov[1, 1] + cov[2, 2] + 2 * cov[1, 2], 0.0))
    vs = math.exp(lvs)
    # a Stribeck velocity outside the measured speeds is not seen (the curve's drop happens
    # outside the data), nor is anything at a bound of the fit: their intervals are unbounded
    if not 2.0 * av.min() <= vs <= 2.0 * av.max() or sol.active_mask[3] != 0 \
            or sol.active_mask[2] != 0:
        sd[1] = sd[3] = math.inf
        se_fs = se_fs if dF > 0.0 else math.inf
    if sol.active_mask[4] != 0:
        sd[4] = math.inf
    # is the Stribeck drop seen at all? Against the curve without it (F0 + sgn v Fs + sigma2 v,
    # bounded LS), the drop must lower the weighted squared residuals by more than 3 sigma
    # (chi^2 with the fit's own residual variance); if not, the data are flat within the noise
    # at these speeds: Fc, vs and sigma2 are not identifiable, only the plateau Fs is
    flat = optimize.lsq_linear(np.column_stack([np.ones_like(v), np.sign(v), v]) * wts[:, None],
                               F * wts, bounds=([-np.inf, 0.0, 0.0], np.full(3, np.inf)))
    s2_fit = float(sol.fun @ sol.fun) / max(len(F) - 5, 1)
    if 2.0 * flat.cost - float(sol.fun @ sol.fun) < 9.0 * s2_fit:
        sd[1] = sd[3] = sd[4] = math.inf
    n = len(P)
    src = "sweep: steady Stribeck curve (bounded NLS)"
    return StribeckFit(Estimate("F0", F0, sd[0], "N", src, n), Estimate("Fc", Fc, sd[1], "N", src, n),
                       Estimate("Fs", Fc + dF, se_fs, "N", src, n),
                       Estimate("vs", vs, vs * sd[3], "m/s", src, n),
                       Estimate("sigma2", s2, sd[4], "N s/m", src, n), delta, P, dropped,
                       cov)


# ---- continuity: bulk modulus and leakage --------------------------------------------------------
def _smooth(a: np.ndarray, n: int = 11) -> np.ndarray:
    k = np.ones(n) / n
    out = np.convolve(a, k, mode="same")
    h = n // 2
    out[:h] = out[h]
    out[-h:] = out[-h - 1]
    return out


def _savgol(a: np.ndarray) -> np.ndarray:
    return signal.savgol_filter(a, 11, 3, mode="interp")


def _cumtrapz(a: np.ndarray, dt: float) -> np.ndarray:
    out = np.zeros_like(a)
    out[1:] = np.cumsum(0.5 * (a[1:] + a[:-1])) * dt
    return out


#: [m/s] a window spanning a reversal of the program faster than this is dropped: measured on the
#: sweep's traverses (tools/identify_study.py), the chambers' pressure change over such windows
#: is 25-60 % larger than the flows predict with the true beta_e (not understood; all other
#: windows fit within a few %), which biased beta_e +10..+14 % on two draws
REVERSAL_V = 1.0e-3


def continuity_rows(log: ExperimentLog, lengths: Sequence[int] = (40, 400)) -> np.ndarray:
    """Rows (V dp, Dp int w - A dx, int dp_leak dt) of each chamber over windows.

    ``dp_leak`` is p_a - p_b (preset S) or p_a - p_acc (preset R, whose rod side is tied to the
    accumulator: only chamber 1 is used). Rules: windows of 40 and 400 cycles, not overlapping
    within a length; a chamber's window is dropped if any cycle is not under control or its
    pressure comes within 30 kPa of the check valve's cracking pressure or 0.5 MPa of the relief
    setting (the valves' flows are not in the equation), or it spans a reversal of the
    program's velocity faster than :data:`REVERSAL_V`; no window ends within 12 cycles of a
    change of the program's velocity, so the position and the pressures at its ends can be
    smoothed (Savitzky-Golay, 11 cycles, cubic: no bias on the smooth swings, none from a
    kink) -- the position's noise is in a regressor and would bias beta low, the pressure's
    sets the interval.
    """
    k = log.known
    dt = log.dt
    xs = _savgol(log.x)
    preset_r = k["preset"] == "R"
    dp_leak = log.pa - (k["p_acc"] if preset_r else log.pb)
    iw = _cumtrapz(log.w, dt)
    idp = _cumtrapz(dp_leak, dt)
    p_lo = k["p_acc"] - k["dp_crack"] + 30e3
    p_hi = k["p_relief"] - 0.5e6
    bad = ~log.ok
    near_kink = np.zeros(len(log.t), dtype=bool)
    fast_reversal = np.zeros(len(log.t), dtype=bool)
    for seg in log.program.segments:
        c = int(np.searchsorted(log.t, seg.t0 - 1e-9))
        near_kink[max(c - 12, 0):c + 13] = True
        if seg.v0 * seg.v_end < 0.0 and max(abs(seg.v0), abs(seg.v_end)) > REVERSAL_V:
            fast_reversal[c:int(np.searchsorted(log.t, seg.t0 + seg.T))] = True
    bad = bad | fast_reversal
    cbad = np.concatenate([[0], np.cumsum(bad)])
    rows = []
    chambers = [(1, log.pa)] + ([] if preset_r else [(2, log.pb)])
    for c, p in chambers:
        ps = _savgol(p)
        out_of_band = (p < p_lo) | (p > p_hi)
        cob = np.concatenate([[0], np.cumsum(out_of_band)])
        for L in lengths:
            i = 6
            while i < len(p) - L - 6:
                j = i + L
                if near_kink[i]:
                    i += 1
                    continue
                if near_kink[j] or cbad[j + 6] - cbad[i - 5] or cob[j + 6] - cob[i - 5]:
                    i += L // 4
                    continue
                xm = 0.5 * (xs[i] + xs[j])
                V1 = k["V01"] + k["A1"] * xm
                V2 = k["V02"] + k["A2"] * (k["L"] - xm)
                flow = k["Dp"] * (iw[j] - iw[i])
                if c == 1:
                    rows.append((V1 * (ps[j] - ps[i]), flow - k["A1"] * (xs[j] - xs[i]),
                                 idp[j] - idp[i]))
                else:
                    rows.append((V2 * (ps[j] - ps[i]), -flow + k["A2"] * (xs[j] - xs[i]),
                                 -(idp[j] - idp[i])))
                i = j
    return np.array(rows).reshape(-1, 3)


def fit_continuity(logs: Sequence[ExperimentLog]) -> tuple[Estimate, Estimate]:
    """beta_e and the total leakage C_t from V dp = beta y - beta C_t b (LS, dp dependent:
    the position and speed terms are far less noisy than a pressure difference)."""
    R = np.concatenate([continuity_rows(log) for log in logs])
    if len(R) < 20:
        raise FitError(f"bulk modulus and leakage: {len(R)} usable windows; need 20")
    a, y, b = R.T
    # rows differ in scale (40 vs 400 cycles); the noise of a is the same in each, so plain LS
    th, cov, _ = _ls(np.column_stack([y, b]), a)
    beta, c = float(th[0]), float(th[1])
    if beta <= 0:
        raise FitError("bulk modulus: the pressure changes do not follow the flow (beta <= 0)")
    ct = -c / beta
    # C_t = -c/beta: delta method
    g = np.array([c / beta**2, -1.0 / beta])
    se_ct = math.sqrt(max(float(g @ cov @ g), 0.0))
    src = "all logs: chamber continuity over windows"
    return (Estimate("beta_e", beta, math.sqrt(max(cov[0, 0], 0.0)), "Pa", src, len(R)),
            Estimate("C_t", ct, se_ct, "m^3/(s Pa)", src, len(R)))


# ---- moving mass ----------------------------------------------------------------------------------
def _filtered(log: ExperimentLog, fc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Zero-phase 4th-order Butterworth at ``fc`` [Hz]: x, v, a and the force."""
    b, a = signal.butter(4, fc * 2.0 * log.dt)
    xf = signal.filtfilt(b, a, log.x)
    Ff = signal.filtfilt(b, a, log.force)
    v = np.gradient(xf, log.dt)
    acc = np.gradient(v, log.dt)
    return xf, v, acc, Ff


def fit_mass(logs: Sequence[ExperimentLog], fric: StribeckFit, sigma0: float) -> Estimate:
    """m from F - F_f = m a + F0 in the velocity swings, F_f the LuGre friction along the
    measured path (bristle state with the fitted sigma0 and static curve: the friction's lag is
    in phase with the acceleration and would bias m by ~15 % if left out). The first 1.5 periods
    and every cycle within 20 ms of one not under control are dropped; the filter is at 2.5 x
    the swing."""
    need_scipy()
    As, ys = [], []
    for log in logs:
        w = log.program.w_mass
        xf, v, acc, Ff = _filtered(log, 2.5 * w / (2 * math.pi))
        g = fric.Fc.value + (fric.Fs.value - fric.Fc.value) * np.exp(
            -(np.abs(v) / fric.vs.value) ** fric.exponent)
        f_fric = sigma0 * bristle_path(xf, v, sigma0, g) + fric.sigma2.value * v
        near_bad = np.convolve(~log.ok, np.ones(41), mode="same") > 0
        skip = int(1.5 * 2 * math.pi / w / log.dt)
        for i, j, _ in _segments(log, "swing"):
            sl = slice(i + skip, j - 10)
            keep = ~near_bad[sl]
            y = Ff[sl] - f_fric[sl]
            As.append(np.column_stack([acc[sl], np.ones_like(y)])[keep])
            ys.append(y[keep])
    if not As:
        raise FitError("mass: no velocity-swing experiment among the logs")
    A, y = np.concatenate(As), np.concatenate(ys)
    if len(y) < 200:
        raise FitError(f"mass: {len(y)} usable samples; need 200")
    th, cov, _ = _ls(A, y)
    return Estimate("m", float(th[0]), math.sqrt(max(cov[0, 0], 0.0)), "kg",
                    "mass: filtered force balance with LuGre friction (LS)", len(y))


# ---- presliding -------------------------------------------------------------------------------------
def bristle_path(x: np.ndarray, v: np.ndarray, sigma0: float, g: np.ndarray) -> np.ndarray:
    """LuGre bristle deflection along the path x: dz = dx - |dx| sigma0 z / g(v) (exact per step
    for a constant ratio, so it stays bounded by g/sigma0)."""
    z = np.empty_like(x)
    zi = 0.0
    dxs = np.diff(x, prepend=x[0])
    for k in range(len(x)):
        dx = dxs[k]
        s = abs(dx) * sigma0 / g[k]
        if s > 1e-9:
            zs = math.copysign(g[k] / sigma0, dx)
            zi = zs + (zi - zs) * math.exp(-s)
        z[k] = zi
    return z


def fit_presliding(logs: Sequence[ExperimentLog], fric: StribeckFit
                   ) -> tuple[Estimate, Estimate]:
    """sigma0 (NLS) and sigma1 (linear, given sigma0) from the slow triangle moves; the
    bristle state starts at 0 from rest, the first 0.2 s of the triangle is not scored."""
    need_scipy()
    parts = []
    for log in logs:
        xf, v, _, Ff = _filtered(log, 20.0)
        segs = _segments(log, "tri")
        if not segs:
            continue
        i0, j1 = segs[0][0], segs[-1][1]
        sl = slice(i0, j1)
        if not log.ok[sl].all():
            raise FitError(f"presliding: {log.path.name} has cycles not under control")
        g = fric.Fc.value + (fric.Fs.value - fric.Fc.value) * np.exp(
            -(np.abs(v[sl]) / fric.vs.value) ** fric.exponent)
        parts.append((xf[sl], v[sl], g, Ff[sl], int(0.2 / log.dt)))
    if not parts:
        raise FitError("presliding: no presliding experiment among the logs")
    s2 = fric.sigma2.value
    dt = logs[0].dt

    def model(sig0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sigma0 z, z' [m/s], y = F - sigma2 v) over the scored samples."""
        fz, zd, ys = [], [], []
        for x, v, g, F, skip in parts:
            z = bristle_path(x, v, sig0, g)
            fz.append(sig0 * z[skip:])
            zd.append(np.gradient(z)[skip:] / dt)
            ys.append((F - s2 * v)[skip:])
        return np.concatenate(fz), np.concatenate(zd), np.concatenate(ys)

    def resid(sig0: float) -> np.ndarray:
        fz, _, y = model(sig0)
        r = y - fz
        return r - r.mean()  # F0 is the mean

    def cost(lsig: float) -> float:
        r = resid(math.exp(lsig))
        return float(r @ r)

    fs = fric.Fs.value
    grid = np.linspace(math.log(fs / 500e-6), math.log(fs / 0.2e-6), 40)
    k = int(np.argmin([cost(g) for g in grid]))
    sol = optimize.minimize_scalar(cost, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, 39)]),
                                   method="bounded", options={"xatol": 1e-5})
    sig0 = math.exp(sol.x)
    r = resid(sig0)
    h = 1e-3
    J = (resid(sig0 * (1 + h)) - resid(sig0 * (1 - h))) / (2 * h * sig0)
    cov = _jac_cov(-J[:, None], r)
    se0 = math.sqrt(max(cov[0, 0], 0.0))
    # sigma1, linear in z' given sigma0 (with F0 again)
    _, zd, _ = model(sig0)
    th1, cov1, _ = _ls(np.column_stack([np.ones_like(zd), zd]), r + 0.0)
    n = len(r)
    src = "presliding: LuGre bristle path (NLS)"
    return (Estimate("sigma0", sig0, se0, "N/m", src, n),
            Estimate("sigma1", float(th1[1]), math.sqrt(max(cov1[1, 1], 0.0)), "N s/m",
                     "presliding: linear in z' given sigma0", n))


# ---- loaded gap: mill stiffness, preload, leakage at several loads ------------------------------
@dataclasses.dataclass(frozen=True)
class LoadingFit:
    Ks: Estimate
    F_L0: Estimate  #: the load at x_ref
    C_t: Estimate  #: total leakage from the holds' steady pump flow
    friction: Estimate  #: the friction force holding each level (half the up/down difference)
    points: np.ndarray  #: rows (x [m], F [N], dp [Pa], leak flow [m^3/s], approach sign)


def hold_points(log: ExperimentLog) -> np.ndarray:
    """Per loading hold (after its settling time): mean position, force A1 pa - A2 pb, leakage
    pressure difference (pa - pb; preset R: pa - p_acc), the leakage flow Dp w - A1 dx/dt (the
    pump's mean flow less what the piston's creep takes) and the sign of the move before it.
    A hold with a cycle not under control is dropped."""
    k = log.known
    dp_leak = log.pa - (k["p_acc"] if k["preset"] == "R" else log.pb)
    F = log.force
    rows, approach = [], 0.0
    for seg in log.program.segments:
        if seg.tag == "move":
            approach = math.copysign(1.0, seg.v0)
            continue
        if seg.tag != "hold" or approach == 0.0:
            continue
        i = int(np.searchsorted(log.t, seg.t0 + seg.skip - 1e-9))
        j = int(np.searchsorted(log.t, seg.t0 + seg.T - 1e-9))
        if j - i < 100 or not log.ok[i:j].all():
            continue
        creep = (log.x[j - 20:j].mean() - log.x[i:i + 20].mean()) / (log.t[j - 10] - log.t[i + 10])
        rows.append((log.x[i:j].mean(), F[i:j].mean(), dp_leak[i:j].mean(),
                     k["Dp"] * log.w[i:j].mean() - k["A1"] * creep, approach))
    return np.array(rows).reshape(-1, 5)


def fit_loading(logs: Sequence[ExperimentLog]) -> LoadingFit:
    """Ks and the preload from F = a + Ks x + f s over the holds (s the approach direction: the
    friction holding a level flips with it, so the up and down branches' mean cancels it, E7),
    the load at x_ref = a + Ks x_ref; the total leakage C_t from q = C_t dp + c (E2; c takes a
    speed-sensor offset). Needs at least 3 levels met from both sides."""
    P = np.concatenate([hold_points(log) for log in logs])
    if len(P) < 6 or len({round(x * 1e7) for x in P[:, 0]}) < 4:
        raise FitError(f"loaded gap: {len(P)} usable holds; need 6 at 4 or more positions")
    x, F, dp, q, s = P.T
    x_ref = float(logs[0].configured.x_ref)
    th, cov, _ = _ls(np.column_stack([np.ones_like(x), x - x_ref, s]), F)
    src = "loading: holds, F = F_L0 + Ks (x - x_ref) + f s (LS)"
    n = len(P)
    ks = Estimate("Ks", float(th[1]), math.sqrt(max(cov[1, 1], 0.0)), "N/m", src, n)
    fl = Estimate("F_L0", float(th[0]), math.sqrt(max(cov[0, 0], 0.0)), "N", src, n)
    fr = Estimate("F_hold", float(th[2]), math.sqrt(max(cov[2, 2], 0.0)), "N", src, n)
    if np.ptp(dp) < 1e5:
        ct = Estimate("C_t", math.nan, math.inf, "m^3/(s Pa)", "loading holds", n)
    else:
        thl, covl, _ = _ls(np.column_stack([dp, np.ones_like(dp)]), q)
        ct = Estimate("C_t", float(thl[0]), math.sqrt(max(covl[0, 0], 0.0)), "m^3/(s Pa)",
                      "loading: holds, Dp w - A1 dx/dt = C_t dp + c (LS)", n)
    return LoadingFit(ks, fl, ct, fr, P)
