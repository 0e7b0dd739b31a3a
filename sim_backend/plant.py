"""The simulated pump-controlled AGC cylinder: motor, pump, two chambers, valves, mass, mill, LuGre.

Model (docs/plant.md has the full statement): a servo motor with a first-order speed loop
(speed and acceleration limits) drives a fixed-displacement pump between the two cylinder lines
(preset S) or between the accumulator line and the cap side (preset R, rod side tied to the
accumulator). Chambers obey compressible continuity with position-dependent volumes, cross-port and
internal leakage, anti-cavitation check valves from the accumulator, relief valves and a pressure
floor. The moving mass sees the hydraulic force, the mill spring Ks with preload F_L0, the rolling
disturbance F_d(t) and LuGre friction (``agc_rt.control.lugre``).

Integration (why: a 1 ms plant step must cost ~20 us in CPython, and the model is stiff): a fixed
number of kick-drift-kick (Stoermer-Verlet) sub-steps. The velocity is the "momentum"; position,
pressures and the bristle state drift with the half-step velocity, the bristle state and the valve
and accumulator-line relaxations with their exact exponential solutions, the motor speed and the
displaced pump volume in closed form. The hydraulic/bristle oscillator is then integrated to second
order with a stability limit w h < 2 independent of how small Fc/sigma0 is.

:class:`PumpCylinderPlant.derivatives` is the same model as a plain ODE right-hand side, for
independent integrators (scipy) in the tests.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import agc_rt.control.lugre as lugre
from agc_rt.errors import ConfigError
from agc_rt.model import CylinderParams

_exp = math.exp
_cos = math.cos
_sin = math.sin
_TWO_PI = 2.0 * math.pi


class PlantState(NamedTuple):
    """The plant's state, SI units."""

    x: float  #: [m] piston position from stroke start (+ closes the gap)
    v: float  #: [m/s] piston velocity
    z: float  #: [m] LuGre bristle deflection
    p1: float  #: [Pa] cap-side (chamber 1) pressure, absolute
    p2: float  #: [Pa] rod-side (chamber 2) pressure, absolute
    n: float  #: [rad/s] motor/pump speed
    a_m: float  #: [rad/s^2] motor acceleration state (2nd-order motor model; 0 for 1st order)
    theta: float  #: [rad] pump shaft angle modulo 2 pi (flow ripple phase)


class PumpCylinderPlant:
    """The plant stepped in lockstep with a zero-order-hold motor speed command.

    :param params: the plant's truth.
    :param substeps: sub-steps per :meth:`step`; ``None`` picks enough for ``w_max h <= 0.3``
        at the stiffest point of the stroke (see :meth:`substeps_for`).
    """

    def __init__(self, params: CylinderParams, substeps: int | None = None) -> None:
        if substeps is not None and (isinstance(substeps, bool) or not isinstance(substeps, int)
                                     or substeps < 1):
            raise ValueError(f"plant.substeps: must be an integer >= 1 or None, got {substeps!r}")
        self.params = params
        self.substeps = substeps
        p = params
        self._preset_r = p.preset == "R"
        self._lugre = lugre.LugreParams.from_cylinder(p)
        self._dist = tuple(s for s in p.disturbance.sines() if s[0] != 0.0)
        #: strip entry/exit and eccentricity force, t -> F [N] (None: off)
        self._extra = p.disturbance.extra()
        self._auto: dict[float, int] = {}
        self._per_dt: dict[float, tuple] = {}
        self._k = (
            p.A1, p.A2, p.beta_e, p.Dp, p.C_ip, p.C_ic, p.C_ec, p.V01, p.V02 + p.A2 * p.L, p.L,
            p.sigma0, p.sigma1, p.Fc, p.Fs - p.Fc, 1.0 / p.vs, p.stribeck_exp, p.stribeck_exp == 2.0,
            p.sigma1 + p.sigma2, p.F_L0 - p.Ks * p.x_ref, p.Ks, p.p_acc - p.dp_crack, p.p_relief,
            p.p_floor, p.p_acc, p.K_cv, p.K_rv, p.K_line, self._preset_r, p.ripple * p.Dp,
            p.ripple_teeth, p.n_max, p.tau_m, p.a_max, p.a_max * p.tau_m, p.motor_order == 2,
            p.motor_wn**2, 2.0 * p.motor_zeta * p.motor_wn,
        )
        self._t = 0.0
        self._s_last = 0.0  # LuGre rate |v|/g of the last drift (lagged into the node force)
        self._state = PlantState(p.x_ref, 0.0, 0.0, p.p_acc, p.p_acc, 0.0, 0.0, 0.0)
        self.holding_speed = 0.0  #: [rad/s] the motor speed that holds the state of the last reset
        try:
            self.reset(p.x_ref)
        except ConfigError:  # no equilibrium at x_ref: the caller's reset(x0) decides
            pass

    # ---- properties ---------------------------------------------------------------------
    @property
    def t(self) -> float:
        """[s] simulation time."""
        return self._t

    @property
    def state(self) -> PlantState:
        return self._state

    def substeps_for(self, dt: float) -> int:
        """Sub-steps per ``dt``: the given number, or enough for w_max h <= 0.3 (w_max: the
        stiffest hydraulic + mill + bristle mode over the stroke) and h <= 250 us."""
        if self.substeps is not None:
            return self.substeps
        n = self._auto.get(dt)
        if n is None:
            p = self.params
            k_h = max(p.hydraulic_stiffness(0.0), p.hydraulic_stiffness(p.L))
            w_max = math.sqrt((k_h + p.Ks + p.sigma0) / p.m)
            h_max = min(0.3 / w_max, 250e-6)
            n = max(1, math.ceil(dt / h_max - 1e-9))
            self._auto[dt] = n
        return n

    # ---- equilibrium ----------------------------------------------------------------------
    def equilibrium(self, x0: float, t0: float = 0.0) -> tuple[PlantState, float]:
        """Static rest at ``x0`` and the motor speed that holds it.

        v = 0, z = 0 (no friction force), A1 p1 - A2 p2 = F_L0 + Ks (x0 - x_ref) + F_d(t0) with the
        low-pressure side at the accumulator pressure, and the speed that feeds the leakage.
        """
        p = self.params
        load = p.load_force(x0, t0)
        if self._preset_r:
            # A1 p1 - A2 p2 = load and (K_line + C_ic + C_ec) p2 = K_line p_acc + C_ic p1 (rod side)
            k = p.K_line + p.C_ic + p.C_ec
            if k > 0.0:
                c2 = p.C_ic / k
                p1 = (load + p.A2 * p.K_line * p.p_acc / k) / (p.A1 - p.A2 * c2)
                p2 = (p.K_line * p.p_acc + p.C_ic * p1) / k
            else:
                p2 = p.p_acc
                p1 = (load + p.A2 * p2) / p.A1
            flow = p.C_ip * (p1 - p.p_acc) + p.C_ic * (p1 - p2) + p.C_ec * p1
            n0 = flow / p.Dp
        else:
            low = p.p_acc
            if p.C_ec > 0.0 and p.K_cv > 0.0:
                # external leakage drains the low side until its check valve feeds it
                pc = p.p_acc - p.dp_crack
                low = pc
                for _ in range(50):
                    high = (abs(load) + p.A2 * low) / p.A1 if load >= 0 else (abs(load) + p.A1 * low) / p.A2
                    low = pc - p.C_ec * (high + low) / p.K_cv
            if load >= 0.0:
                p2 = low
                p1 = (load + p.A2 * p2) / p.A1
            else:
                p1 = low
                p2 = (p.A1 * p1 - load) / p.A2
            dp = p1 - p2
            # chamber 1 balance: Dp n - C_t dp - C_ec p1 (+ valve) = 0
            n0 = (p.C_t * dp + p.C_ec * p1) / p.Dp
        if max(p1, p2) > p.p_relief or min(p1, p2) < p.p_floor or abs(n0) > p.n_max:
            raise ConfigError(
                f"run.x0: no static equilibrium at x0 = {x0} m: the load {load:.6g} N needs "
                f"p1 = {p1:.6g} Pa, p2 = {p2:.6g} Pa and {n0:.3g} rad/s (check plant.F_L0, plant.Ks, "
                f"plant.x_ref, plant.p_relief)")
        return PlantState(x0, 0.0, 0.0, p1, p2, n0, 0.0, 0.0), n0

    def reset(self, x0: float, t0: float = 0.0) -> PlantState:
        """Put the plant at static equilibrium at ``x0`` (see :meth:`equilibrium`)."""
        p = self.params
        if not (isinstance(x0, (int, float)) and math.isfinite(x0) and 0.0 <= x0 <= p.L):
            raise ConfigError(f"run.x0: must lie in the stroke [0, L={p.L}] m, got {x0!r}")
        self._state, self.holding_speed = self.equilibrium(x0, t0)
        self._t = float(t0)
        self._s_last = 0.0
        return self._state

    # ---- the model as an ODE right-hand side ------------------------------------------------
    def derivatives(self, t: float, x: Sequence[float], u: float) -> list[float]:
        """d/dt of the state vector ``x`` (PlantState field order) under motor command ``u``.

        Pure; the same physics as :meth:`step` except the inelastic stroke-end stops and the
        pressure floor, which become "no further decrease below p_floor" here.
        """
        p = self.params
        xp, v, z, p1, p2, n, a_m, th = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
        # motor
        nc = max(-p.n_max, min(p.n_max, u))
        if p.motor_order == 2:
            dn = a_m
            da = p.motor_wn**2 * (nc - n) - 2.0 * p.motor_zeta * p.motor_wn * a_m
            if (a_m >= p.a_max and da > 0.0) or (a_m <= -p.a_max and da < 0.0):
                da = 0.0
        else:
            dn = max(-p.a_max, min(p.a_max, (nc - n) / p.tau_m))
            da = 0.0
        # pump
        ripple = p.ripple * p.Dp * abs(n) * _sin(p.ripple_teeth * th) if p.ripple else 0.0
        v1, v2 = p.volumes(xp)
        pc = p.p_acc - p.dp_crack
        if self._preset_r:
            qp = p.Dp * n - p.C_ip * (p1 - p.p_acc) + ripple
            qcv1 = p.K_cv * max(0.0, pc - p1)
            qrv1 = p.K_rv * max(0.0, p1 - p.p_relief)
            dp1 = p.beta_e / v1 * (qp - p.A1 * v - p.C_ic * (p1 - p2) - p.C_ec * p1 + qcv1 - qrv1)
            dp2 = p.beta_e / v2 * (p.A2 * v + p.C_ic * (p1 - p2) - p.C_ec * p2
                                   - p.K_line * (p2 - p.p_acc))
        else:
            qp = p.Dp * n - p.C_ip * (p1 - p2) + ripple
            qi = p.C_ic * (p1 - p2)
            q1 = qp - p.A1 * v - qi - p.C_ec * p1
            q1 += p.K_cv * max(0.0, pc - p1) - p.K_rv * max(0.0, p1 - p.p_relief)
            q2 = -qp + p.A2 * v + qi - p.C_ec * p2
            q2 += p.K_cv * max(0.0, pc - p2) - p.K_rv * max(0.0, p2 - p.p_relief)
            dp1 = p.beta_e / v1 * q1
            dp2 = p.beta_e / v2 * q2
        if p1 <= p.p_floor and dp1 < 0.0:
            dp1 = 0.0
        if p2 <= p.p_floor and dp2 < 0.0:
            dp2 = 0.0
        # LuGre, through the shared functions (step() inlines the same equations for speed)
        dz = lugre.z_dot(v, z, self._lugre)
        f_fric = lugre.friction_force(v, z, self._lugre)
        acc = (p.A1 * p1 - p.A2 * p2 - f_fric - p.load_force(xp, t)) / p.m
        return [v, acc, dz, dp1, dp2, dn, da, n]

    # ---- the fixed-step integrator ----------------------------------------------------------
    def _constants_for(self, dt: float) -> tuple:
        """Per-``dt`` constants of the scheme (cached: dt is the same every call in practice)."""
        c = self._per_dt.get(dt)
        if c is None:
            p = self.params
            nsub = self.substeps_for(dt)
            h = dt / nsub
            hh_m = 0.5 * h / p.m
            kick2 = 1.0 / (1.0 + hh_m * (p.sigma1 + p.sigma2))
            decay = _exp(-h / p.tau_m)
            # 2nd-order motor: e = n - n_c, a = n'; exact transition over h and the integral of e
            wn, zeta = p.motor_wn, p.motor_zeta
            phi = _expm([[0.0, h, 0.0], [-wn * wn * h, -2.0 * zeta * wn * h, 0.0], [h, 0.0, 0.0]])
            motor2 = (phi[0][0], phi[0][1], phi[1][0], phi[1][1], phi[2][0], phi[2][1])
            c = (nsub, h, hh_m, kick2, decay, motor2)
            if len(self._per_dt) > 16:
                self._per_dt.clear()
            self._per_dt[dt] = c
        return c

    def step(self, u: float, dt: float) -> PlantState:
        """Advance by ``dt`` [s] with the motor speed command ``u`` [rad/s] held constant."""
        if not 0.0 < dt < math.inf:
            raise ValueError(f"plant.step: dt must be a finite number > 0, got {dt!r}")
        if u != u:
            raise ValueError("plant.step: the motor speed command is NaN")
        nsub, h, hh_m, kick2, decay, (f11, f12, f21, f22, g1, g2) = self._constants_for(dt)
        (A1, A2, beta, Dp, C_ip, C_ic, C_ec, V01, V02L, L, sig0, sig1, Fc, dF, inv_vs, lam, quad,
         damp, F_L0x, Ks, pc, prel, pfloor, p_acc, K_cv, K_rv, K_line, preset_r, ripple, teeth,
         n_max, tau, amax, band, motor2, wn2, zw2) = self._k
        dist = self._dist
        extra = self._extra
        x, v, z, p1, p2, n, a_m, th = self._state
        t = self._t
        nc = u if -n_max <= u <= n_max else (n_max if u > 0.0 else -n_max)
        cos_prev = _cos(teeth * th) if ripple else 0.0
        s = self._s_last

        # node force without the damping term: hydraulic - bristle spring (+ lagged sigma1 s z)
        # - mill spring and preload - disturbance
        fd = 0.0 if extra is None else extra(t)
        for a_i, w_i, ph_i in dist:
            fd += a_i * _sin(w_i * t + ph_i)
        fn = A1 * p1 - A2 * p2 - sig0 * z + sig1 * s * z - F_L0x - Ks * x - fd

        for i in range(nsub):
            # --- half kick (explicit)
            vh = v + hh_m * (fn - damp * v)
            # --- motor speed and displaced angle over h, in closed form
            if motor2:
                e = n - nc
                a_lin = -wn2 * e - zw2 * a_m
                if (a_m >= amax and a_lin > 0.0) or (a_m <= -amax and a_lin < 0.0):
                    n_int = n * h + 0.5 * a_m * h * h  # acceleration-limited ramp
                    n_new = n + a_m * h
                else:
                    a_new = f21 * e + f22 * a_m
                    if -amax <= a_new <= amax:
                        n_int = nc * h + g1 * e + g2 * a_m
                        n_new = nc + f11 * e + f12 * a_m
                    else:  # reaches the limit within h: acceleration taken linear up to it
                        a_new = amax if a_new > 0.0 else -amax
                        n_new = n + 0.5 * (a_m + a_new) * h
                        n_int = n * h + h * h * (2.0 * a_m + a_new) / 6.0
                    a_m = a_new
            else:
                e = nc - n
                if -band <= e <= band:
                    n_new = nc - e * decay
                    n_int = nc * h - e * tau * (1.0 - decay)
                else:
                    n_new, n_int = _motor_ramp(n, nc, h, tau, amax, band)
            # --- bristle state: exact for constant vh
            r = vh * inv_vs
            if r < 0.0:
                r = -r
            ex = _exp(-(r * r if quad else r ** lam))
            s = (vh if vh >= 0.0 else -vh) * sig0 / (Fc + dF * ex)
            sh = s * h
            if sh < 1e-6:
                z = z + (vh - s * z) * h * (1.0 - 0.5 * sh)
            else:
                ez = _exp(-sh)
                z = z * ez + vh * (1.0 - ez) / s
            # --- position, and chamber volumes at the mid-point
            dx = h * vh
            xm = x + 0.5 * dx
            x = x + dx
            V1 = V01 + A1 * xm
            V2 = V02L - A2 * xm
            # --- pump volume over h (ripple exact in the shaft angle: |n| dt = |d theta|)
            vol = Dp * n_int
            th += n_int
            if ripple:
                cos_new = _cos(teeth * th)
                if n_int >= 0.0:
                    vol += ripple * (cos_prev - cos_new) / teeth
                else:
                    vol -= ripple * (cos_prev - cos_new) / teeth
                cos_prev = cos_new
            n = n_new
            # --- chamber pressures (volumes of oil over h)
            if preset_r:
                q1 = vol - C_ip * (p1 - p_acc) * h - A1 * dx - (C_ic * (p1 - p2) + C_ec * p1) * h
                q2 = A2 * dx + (C_ic * (p1 - p2) - C_ec * p2) * h
                p1n = p1 + beta * q1 / V1
                if p1n < pc or p1n > prel or p1 < pc or p1 > prel:
                    p1n = _valves(p1, beta * q1 / (V1 * h), h, beta / V1, pc, K_cv, prel, K_rv)
                if K_line > 0.0:  # rod line: exact relaxation towards p_acc (+ its flow)
                    eq = p_acc + q2 / (h * K_line)
                    p2 = eq + (p2 - eq) * _exp(-beta * K_line / V2 * h)
                else:
                    p2 = p2 + beta * q2 / V2
                p1 = p1n
            else:
                dp = p1 - p2
                qpv = vol - C_ip * dp * h
                qi = C_ic * dp * h
                q1 = qpv - A1 * dx - qi - C_ec * p1 * h
                q2 = -qpv + A2 * dx + qi - C_ec * p2 * h
                p1n = p1 + beta * q1 / V1
                p2n = p2 + beta * q2 / V2
                if p1n < pc or p1n > prel or p1 < pc or p1 > prel:
                    p1n = _valves(p1, beta * q1 / (V1 * h), h, beta / V1, pc, K_cv, prel, K_rv)
                if p2n < pc or p2n > prel or p2 < pc or p2 > prel:
                    p2n = _valves(p2, beta * q2 / (V2 * h), h, beta / V2, pc, K_cv, prel, K_rv)
                p1 = p1n
                p2 = p2n
            if p1 < pfloor:
                p1 = pfloor
            if p2 < pfloor:
                p2 = pfloor
            # --- stroke-end stops (inelastic)
            if x < 0.0 or x > L:
                x = 0.0 if x < 0.0 else L
                vh = 0.0
            # --- node force at the end of the sub-step, then the second half kick
            fd = 0.0
            if dist or extra is not None:
                t_node = t + (i + 1) * h
                if extra is not None:
                    fd = extra(t_node)
                for a_i, w_i, ph_i in dist:
                    fd += a_i * _sin(w_i * t_node + ph_i)
            fn = A1 * p1 - A2 * p2 - sig0 * z + sig1 * s * z - F_L0x - Ks * x - fd
            v = (vh + hh_m * fn) * kick2
            if (x <= 0.0 and v < 0.0) or (x >= L and v > 0.0):
                v = 0.0  # resting against a stroke-end stop

        self._s_last = s
        self._t = t + dt
        if th >= _TWO_PI or th < 0.0:
            th %= _TWO_PI
        self._state = PlantState(x, v, z, p1, p2, n, a_m, th)
        return self._state


def _expm(a: list[list[float]]) -> list[list[float]]:
    """Matrix exponential of a small matrix: scaling and squaring with a 14-term Taylor series
    (plain floats; used once per step size for the motor transition)."""
    size = len(a)
    norm = max(sum(abs(x) for x in row) for row in a)
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    scale = 2.0 ** -squarings
    m = [[x * scale for x in row] for row in a]

    def mul(b: list[list[float]], c: list[list[float]]) -> list[list[float]]:
        return [[sum(b[i][k] * c[k][j] for k in range(size)) for j in range(size)] for i in range(size)]

    result = [[1.0 if i == j else 0.0 for j in range(size)] for i in range(size)]
    term = [row[:] for row in result]
    for k in range(1, 15):
        term = [[x / k for x in row] for row in mul(term, m)]
        result = [[x + y for x, y in zip(r1, r2)] for r1, r2 in zip(result, term)]
    for _ in range(squarings):
        result = mul(result, result)
    return result


def _motor_ramp(n: float, nc: float, h: float, tau: float, amax: float,
                band: float) -> tuple[float, float]:
    """Motor speed after h and its integral when the acceleration limit is active at the start:
    a ramp at +-a_max until |nc - n| = a_max tau, then the exponential of the linear lag."""
    sgn = 1.0 if nc > n else -1.0
    t1 = (abs(nc - n) - band) / amax
    if t1 >= h:
        return n + sgn * amax * h, n * h + 0.5 * sgn * amax * h * h
    n1 = n + sgn * amax * t1
    e1 = nc - n1
    rest = h - t1
    decay = _exp(-rest / tau)
    return nc - e1 * decay, n * t1 + 0.5 * sgn * amax * t1 * t1 + nc * rest - e1 * tau * (1.0 - decay)


def _valves(p: float, r: float, h: float, k_v: float, pc: float, K_cv: float, prel: float,
            K_rv: float) -> float:
    """Pressure after h of p' = r + k_v (K_cv max(0, pc - p) - K_rv max(0, p - prel)).

    Piecewise-exact for constant r (``k_v`` = beta/V): a linear drift between the thresholds, the
    exponential approach to the valve's equilibrium pressure inside a valve region (check valve
    below pc, relief above prel), with the exact crossing times between the segments. With r
    fixed the motion is monotone, so there are at most three segments.
    """
    kc = k_v * K_cv
    kr = k_v * K_rv
    region = -1 if (p < pc and kc > 0.0) else (1 if (p > prel and kr > 0.0) else 0)
    t_left = h
    for _ in range(4):
        if region == -1:
            eq = pc + r / kc
            if r > 0.0:  # rises out of the valve region at pc?
                t_cross = math.log((eq - p) / (eq - pc)) / kc
                if t_cross < t_left:
                    p, t_left, region = pc, t_left - t_cross, 0
                    continue
            return eq + (p - eq) * _exp(-kc * t_left)
        if region == 1:
            eq = prel + r / kr
            if r < 0.0:  # falls out of the relief region at prel?
                t_cross = math.log((p - eq) / (prel - eq)) / kr
                if t_cross < t_left:
                    p, t_left, region = prel, t_left - t_cross, 0
                    continue
            return eq + (p - eq) * _exp(-kr * t_left)
        p_end = p + r * t_left
        if r < 0.0 and kc > 0.0 and p_end < pc:
            p, t_left, region = pc, t_left - (pc - p) / r, -1
            continue
        if r > 0.0 and kr > 0.0 and p_end > prel:
            p, t_left, region = prel, t_left - (prel - p) / r, 1
            continue
        return p_end
    return p
