"""Parameters changed at run time: a whitelist, validated like the config, applied between cycles.

A name is the dotted config key: ``controller.<option>`` for the running controller's options,
``limits.<field>`` and ``safety.<field>`` for the supervisor's (:data:`SUPERVISOR`). Only the
names in :data:`CONTROLLER` (per kind) and :data:`SUPERVISOR` can be set; docs/daemon.md lists
them with their rules.

:meth:`RuntimeParams.set` runs on the loop thread between two cycles (the operator's requests
do), so a change takes effect at the next cycle boundary. It

1. checks the name against the whitelist and the value (a finite number);
2. builds the new controller (``config.controllers.build_controller``) or the new ``limits`` / ``safety``
   section (``dataclasses.replace``, which runs the section's own checks), so a value is
   accepted or refused by exactly the rules a config file meets;
3. refuses what is unsafe now, with the reason: any change while the set-point is moving (the
   integral hand-over below assumes a resting reference), a position limit that the set-point
   or the cylinder is beyond, a pressure limit below a chamber's pressure, a command limit below
   the running command or above the overspeed limit;
4. hands the controller's state over bumplessly: the state record carries over unchanged
   (observers, estimates, filters); a law that knows how (:class:`~agc_rt.interfaces.Retunable`:
   PID rescales its integral, ``ki' I' = ki I + (kp - kp') e + (kd - kd') D``) makes it
   consistent with the new gains; and the loop fades whatever step is left between the old
   command and the new one out over ``HANDOVER_TAU`` (:meth:`ControlLoop.retune`), as for a
   controller switch;
5. logs an event ``param`` with ``name, value, old, seq`` (the last cycle before the change)
   and who asked (``by``), which ``agc-replay`` applies after the same cycle, so a log with
   changes still replays bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from agc_rt.config import AppConfig, ConfigError, controllers
from agc_rt.cycle.lifecycle import Refused, State
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.safety import Supervisor
from agc_rt.interfaces import Retunable

#: controller kind -> the options that can be set while running (all numbers)
CONTROLLER: dict[str, tuple[str, ...]] = {
    "pid": ("wc", "kp", "ki", "kd", "n_filter", "k_ff", "u_max"),
    "arc_lugre": ("k1", "k2s1", "k3s1", "kp_flow", "ki_flow", "eso_omega", "gamma1", "gamma2",
                  "u_max"),
    "arc_lugre_paper": ("k1", "k2s1", "k3s1", "eso_omega", "gamma1", "gamma2", "u_max"),
    "fuzzy_imc": ("lambda0", "e_norm", "ed_norm", "lambda_tau", "eso_omega", "u_max"),
}
#: the supervisor's parameters that can be set while running
SUPERVISOR: tuple[str, ...] = ("limits.omega_max", "limits.slew_max", "safety.x_min",
                               "safety.x_max", "safety.p_max", "safety.omega_max")

EVENT = "param"  #: the kind of the event each change logs


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise Refused(f"{name}: must be a finite number, got {value!r}")
    return float(value)


class RuntimeParams:
    """Reads and sets the whitelisted parameters of one running :class:`ControlLoop`.

    :param cfg: the resolved config the loop was built from (the controllers' options).
    :param move_margin: [m] ``control.move_margin``: moves end this far inside the position
        limits, so a new limit must leave the set-point that far inside too.
    """

    def __init__(self, loop: ControlLoop, cfg: AppConfig) -> None:
        self.loop, self.cfg = loop, cfg
        self.move_margin = cfg.control.move_margin
        self.step_max = cfg.control.param_step_max
        #: kind -> its options as changed at run time (a switched-to kind starts from its preset)
        self._options: dict[str, dict[str, Any]] = {}
        self._built: dict[str, Any] = {}

    # ---- reading -------------------------------------------------------------------------------
    def names(self) -> list[str]:
        """What can be set now (the running controller's whitelist, then the supervisor's)."""
        kind = self.loop.controller_kind
        return [f"controller.{k}" for k in CONTROLLER.get(kind, ())] + list(SUPERVISOR)

    def get(self, name: str) -> float | None:
        """The value in force (None: derived, e.g. PID ``kp`` from ``wc``). :raises Refused:"""
        section, field = self._split(name)
        if section == "controller":
            value = getattr(self._config(), field, None)
        else:
            value = getattr(getattr(self.loop, section), field)
        return None if value is None else float(value)

    def all(self) -> dict[str, float | None]:
        return {n: self.get(n) for n in self.names()}

    def options(self) -> dict[str, Any]:
        """The running controller's options (config, then the changes made at run time)."""
        kind = self.loop.controller_kind
        if kind not in self._options:
            self._options[kind] = controllers.options_for(self.cfg, kind)
        return self._options[kind]

    def _config(self) -> Any:
        """The running controller's Config record (options and the class defaults), cached."""
        kind = self.loop.controller_kind
        if self._built.get(kind) is None:
            self._built[kind] = controllers.config_for(kind, self.options())
        return self._built[kind]

    def _split(self, name: str) -> tuple[str, str]:
        if not isinstance(name, str) or name not in self.names():
            raise Refused(f"{name!r} cannot be set at run time (settable now: "
                          f"{', '.join(self.names())})")
        section, _, field = name.partition(".")
        return section, field

    # ---- setting -------------------------------------------------------------------------------
    def set(self, name: str, value: Any, by: str = "") -> str:
        """Apply ``name = value`` from the next cycle on. Returns what was done.

        :raises Refused: not whitelisted, not valid, or unsafe now; nothing was changed.
        """
        section, field = self._split(name)
        value = _number(name, value)
        loop = self.loop
        if loop.state is State.ACTIVE and loop.setpoint.moving(loop.t):
            raise Refused(f"cannot set {name} while the set-point is moving; wait, or send hold")
        old = self.get(name)
        if section == "controller":
            self._set_controller(field, value, old)
        else:
            self._set_supervisor(section, field, value)
        loop.event(EVENT, f"{name} = {value:g} (was {'derived' if old is None else f'{old:g}'})",
                   name=name, value=value, old=old, seq=loop.tick.seq,
                   controller=loop.controller_kind, by=by)
        was = "derived" if old is None else f"{old:g}"
        return f"{name} = {value:g} from the next cycle (was {was})"

    def _set_controller(self, field: str, value: float, old: float | None) -> None:
        loop, kind = self.loop, self.loop.controller_kind
        options = {**self.options(), field: value}
        try:
            new = controllers.build_controller(self.cfg, kind, options)
        except ConfigError as err:
            raise Refused(str(err)) from None
        state = loop.ctrl_state
        if state is not None and isinstance(new, Retunable):
            state = new.retuned(loop.controller, state)
        why = self._unusable(new, state) or self._too_large_a_step(old, value)
        if why:
            raise Refused(f"controller.{field} = {value:g} refused: {why}")
        loop.retune(new, state)
        self._options[kind] = options
        self._built[kind] = None

    def _unusable(self, controller: Any, state: Any) -> str:
        """Why ``controller`` cannot take over: its next command, from ``state`` on the last
        measurement (a dry run: updates are pure), is not a finite number. A gain the config's
        ranges allow can still overflow the law (k1 = 1e308); caught here, it never reaches the
        drive, instead of tripping the loop (or worse, a law that maps its NaN to a quiet zero)."""
        loop, meas = self.loop, self.loop.last_meas
        if state is None or meas is None:
            return ""  # not running: a non-finite first command trips at the start, saying so
        try:
            step = controller.update(state, meas, loop.setpoint(loop.t), loop.pacer_dt())
            omega = step.command.omega
        except Exception as err:  # a law that raises would trip the loop on its next cycle
            return f"the controller fails on the current measurement ({type(err).__name__}: {err})"
        if not math.isfinite(omega):
            return f"the controller's next command would be {omega} rad/s on the current measurement"
        return ""

    def _too_large_a_step(self, old: float | None, value: float) -> str:
        """Why ``old -> value`` is more than ``control.param_step_max`` in one request. A value
        that was derived (PID ``kp`` from ``wc``) or zero has no scale to compare with."""
        k = self.step_max
        if k is None or old is None or old == 0.0:
            return ""
        ratio = value / old
        if 1.0 / k <= ratio <= k:
            return ""
        return (f"a step of more than {k:g}x from the value in force ({old:g}) in one request "
                f"(control.param_step_max); change it in steps")

    def _set_supervisor(self, section: str, field: str, value: float) -> None:
        loop = self.loop
        try:
            new = dataclasses.replace(getattr(loop, section), **{field: value})
        except ConfigError as err:
            raise Refused(str(err)) from None
        limits = new if section == "limits" else loop.limits
        safety = new if section == "safety" else loop.safety
        why = self._unsafe(limits, safety)
        if why:
            raise Refused(f"{section}.{field} = {value:g} refused: {why}")
        loop.limits, loop.safety = limits, safety
        loop.supervisor = Supervisor(safety, limits)

    def _unsafe(self, limits: Any, safety: Any) -> str:
        loop, meas = self.loop, self.loop.last_meas
        ref = loop.setpoint(loop.t).x
        lo, hi = safety.x_min + self.move_margin, safety.x_max - self.move_margin
        if not lo <= ref <= hi:
            return (f"the set-point {ref * 1e3:.4f} mm would be outside the allowed range "
                    f"[{lo * 1e3:.4f}, {hi * 1e3:.4f}] mm")
        if meas is not None:
            if not safety.x_min <= meas.x <= safety.x_max:
                return f"the cylinder is at {meas.x * 1e3:.4f} mm, outside the new limits"
            p = max(meas.p_a, meas.p_b)
            if p >= safety.p_max:
                return f"a chamber is at {p / 1e6:.3f} MPa, above the new pressure limit"
        if abs(loop.last_applied) > limits.omega_max:
            return (f"the running command {loop.last_applied:.2f} rad/s is above the new "
                    f"command limit")
        if limits.omega_max >= safety.omega_max:
            return (f"the command limit {limits.omega_max:g} rad/s must stay below the overspeed "
                    f"limit safety.omega_max {safety.omega_max:g} rad/s")
        return ""
