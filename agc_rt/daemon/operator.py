"""Operator requests: validate, apply to the loop, answer. Runs on the loop thread.

A request is a mapping ``{"cmd": NAME, ...arguments, "id": optional}``; the answer is
``{"ok": true, "message": ..., "status": {...}}`` or ``{"ok": false, "error": ..., "status":
{...}}``. A refused request changes nothing. Units are SI (m, s, rad/s, Pa) on the wire;
``agc-ctl`` converts what the operator types. docs/daemon.md documents the protocol.
"""

from __future__ import annotations

import json
import math
from typing import Any, Callable, Mapping

from agc_rt.config import ControlConfig, SafetyConfig
from agc_rt.cycle.lifecycle import Refused, State
from agc_rt.cycle.loop import ControlLoop
from agc_rt.cycle.setpoint import SCURVE_PEAK_ACCELERATION, SCURVE_PEAK_SPEED
from agc_rt.daemon.params import RuntimeParams

PROTOCOL = 1

#: command -> its arguments and their kinds ("number" or "string"); all are required
COMMANDS: dict[str, dict[str, str]] = {
    "status": {},
    "move": {"x": "number", "duration": "number"},
    "hold": {},
    "stop": {},
    "start": {},
    "reset": {},
    "controller": {"kind": "string"},
    "params": {},
    "get": {"name": "string"},
    "set": {"name": "string", "value": "number"},
}


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: report them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_safe(value: Any) -> bool:
    """``value`` encodes as strict JSON (no NaN or infinity anywhere inside)."""
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


class Operator:
    """The operator's view of one :class:`ControlLoop`.

    :param v_max: [m/s] peak speed of a move (``control.v_max`` or its default).
    :param timing: extra status fields from the daemon's housekeeping (window lateness etc.).
    :param a_max: [m/s^2] peak acceleration of a move (None: not checked).
    :param params: the run-time parameters (``get``, ``set``, ``params``); None refuses them.
    """

    def __init__(self, loop: ControlLoop, control: ControlConfig, safety: SafetyConfig,
                 v_max: float, timing: Callable[[], dict[str, Any]] | None = None,
                 params: RuntimeParams | None = None,
                 a_max: float | None = None) -> None:
        self.loop, self.control, self.safety = loop, control, safety
        self.v_max, self.a_max = v_max, a_max
        self.timing = timing
        self.params = params
        self._by = ""
        self.log_path: str | None = None  #: the run's log file (first part), in the status
        #: how the log writer is ("" writing; "FAILED at t=..."; "writer restarted at t=...")
        self.log_state: Callable[[], str] = lambda: ""

    @property
    def x_lo(self) -> float:
        """[m] lowest move target (the position limits can change at run time)."""
        return self.loop.safety.x_min + self.control.move_margin

    @property
    def x_hi(self) -> float:
        return self.loop.safety.x_max - self.control.move_margin

    # ---- the entry point -------------------------------------------------------------------
    def handle(self, request: Any, by: str = "") -> dict[str, Any]:
        """Answer one request. Never raises.

        :param by: who asks (e.g. ``opcua:alice@127.0.0.1:50123``); when given, the request and
            its outcome are logged as a ``request`` event with it.
        """
        rid = request.get("id") if isinstance(request, Mapping) else None
        cmd: Any = request.get("cmd") if isinstance(request, Mapping) else None
        self._by = by
        try:
            cmd, args = self.parse(request)
            message = getattr(self, f"do_{cmd}")(**args)
            reply: dict[str, Any] = {"ok": True, "message": message}
        except Refused as err:
            reply = {"ok": False, "error": str(err)}
        except Exception as err:  # a bug must not take the loop down
            reply = {"ok": False, "error": f"internal error: {type(err).__name__}: {err}"}
        finally:
            self._by = ""
        if by:
            self._log_request(by, cmd, request, reply)
        try:
            reply["status"] = self.status()
        except Exception as err:
            reply["status"] = None
            reply.setdefault("error", f"status failed: {err}")
        reply["protocol"] = PROTOCOL
        if rid is not None:
            reply["id"] = rid if _json_safe(rid) else None  # NaN/inf cannot be echoed in JSON
        return reply

    def _log_request(self, by: str, cmd: Any, request: Any, reply: Mapping[str, Any]) -> None:
        args = {k: v for k, v in request.items() if k not in ("cmd", "id")} \
            if isinstance(request, Mapping) else {}
        outcome = "done" if reply["ok"] else f"refused: {reply['error']}"
        self.loop.event("request", f"{cmd} by {by}: {outcome}", by=by, cmd=str(cmd),
                        args=args if _json_safe(args) else str(args), ok=bool(reply["ok"]),
                        error=reply.get("error", ""))

    @staticmethod
    def parse(request: Any) -> tuple[str, dict[str, Any]]:
        """:raises Refused: not a mapping, unknown command, missing/unknown/ill-typed argument."""
        if not isinstance(request, Mapping):
            raise Refused(f"bad request: expected a JSON object, got {type(request).__name__}")
        cmd = request.get("cmd")
        if not isinstance(cmd, str) or cmd not in COMMANDS:  # a list or object is no name
            raise Refused(f"bad request: unknown cmd {cmd!r} (known: {', '.join(COMMANDS)})")
        spec = COMMANDS[cmd]
        extra = sorted(set(request) - set(spec) - {"cmd", "id"})
        if extra:
            raise Refused(f"bad request: {cmd} takes no argument {extra[0]!r}"
                          f"{' (takes: ' + ', '.join(spec) + ')' if spec else ''}")
        args: dict[str, Any] = {}
        for name, kind in spec.items():
            if name not in request:
                raise Refused(f"bad request: {cmd} needs {name!r}")
            value = request[name]
            if kind == "number":
                if isinstance(value, bool) or not isinstance(value, (int, float)) \
                        or not math.isfinite(value):
                    raise Refused(f"bad request: {cmd}.{name} must be a finite number, "
                                  f"got {value!r}")
                value = float(value)
            elif not isinstance(value, str) or not value:
                raise Refused(f"bad request: {cmd}.{name} must be a non-empty string, "
                              f"got {value!r}")
            args[name] = value
        return cmd, args

    # ---- commands ----------------------------------------------------------------------------
    def do_status(self) -> str:
        return self.loop.state.value

    def do_move(self, x: float, duration: float) -> str:
        loop, c = self.loop, self.control
        if loop.state is not State.ACTIVE:
            raise Refused(f"cannot move while {loop.state.value}"
                          f"{' (reset, then start)' if loop.state is State.TRIPPED else ''}"
                          f"{' (start first)' if loop.state is State.CONFIGURED else ''}")
        if not c.min_duration <= duration <= c.max_duration:
            raise Refused(f"duration {duration:g} s outside [{c.min_duration:g}, "
                          f"{c.max_duration:g}] s")
        if not self.x_lo <= x <= self.x_hi:
            # 1e300 m: one short line, not 300 digits
            shown = f"{x * 1e3:.4f}" if abs(x) < 1.0 else f"{x * 1e3:.4g}"
            raise Refused(f"target {shown} mm outside the allowed range "
                          f"[{self.x_lo * 1e3:.3f}, {self.x_hi * 1e3:.3f}] mm")
        t = loop.t
        if loop.setpoint.moving(t):
            move = loop.setpoint.move
            until = f" for {move.t_end - t:.3g} s more" if move and move.t_end > t else ""
            raise Refused(f"the set-point is moving{until}; wait, or send hold first")
        move = loop.setpoint.plan(x, duration, t)
        if move.peak_speed > self.v_max:
            t_min = SCURVE_PEAK_SPEED * abs(move.x_to - move.x_from) / self.v_max
            raise Refused(f"too fast: peak speed {move.peak_speed * 1e3:.3g} mm/s above "
                          f"{self.v_max * 1e3:.3g} mm/s; take at least {t_min:.3g} s")
        a_peak = SCURVE_PEAK_ACCELERATION * abs(move.x_to - move.x_from) / duration ** 2
        if self.a_max is not None and a_peak > self.a_max:
            t_min = math.sqrt(SCURVE_PEAK_ACCELERATION * abs(move.x_to - move.x_from) / self.a_max)
            raise Refused(f"too fast: peak acceleration {a_peak:.3g} m/s^2 above "
                          f"{self.a_max:.3g} m/s^2; take at least {t_min:.3g} s")
        loop.begin_move(move)
        return (f"moving {move.x_from * 1e3:.4f} -> {x * 1e3:.4f} mm in {duration:g} s "
                f"(peak {move.peak_speed * 1e3:.3g} mm/s)")

    def do_hold(self) -> str:
        return f"holding {self.loop.hold() * 1e3:.4f} mm"

    def do_stop(self) -> str:
        self.loop.stop()
        return "stopping: speed ramps to zero, then the drive is disabled"

    def do_start(self) -> str:
        self.loop.start()
        return f"active: holding {self.loop.setpoint(self.loop.t).x * 1e3:.4f} mm"

    def do_reset(self) -> str:
        self.loop.reset()
        return "trip cleared; the drive is disabled (send start to enable it)"

    def do_controller(self, kind: str) -> str:
        self.loop.set_controller(kind)
        if self.loop.state is State.ACTIVE:
            return f"controller {kind} takes over at the next cycle, holding the set-point"
        return f"controller {kind} chosen for the next run (send start)"

    def _params(self) -> RuntimeParams:
        if self.params is None:
            raise Refused("run-time parameters are not available here")
        return self.params

    def do_params(self) -> dict[str, float | None]:
        return self._params().all()

    def do_get(self, name: str) -> float | None:
        return self._params().get(name)

    def do_set(self, name: str, value: float) -> str:
        return self._params().set(name, value, by=self._by or "control socket")

    # ---- status ------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        st = self.loop.status()
        meas, move, trip, t = st.meas, st.move, st.trip, st.t
        out: dict[str, Any] = {
            "state": st.state.value,
            "t": t,
            "controller": st.controller,
            "x": meas.x if meas else None,
            "x_ref": st.x_ref,
            "error": (meas.x - st.x_ref) if meas else None,
            "omega": st.omega,
            "omega_meas": meas.omega if meas else None,
            "p_a": meas.p_a if meas else None,
            "p_b": meas.p_b if meas else None,
            "drive": meas.drive.name if meas else None,
            "drive_enabled": st.drive_enabled,
            "move": None if move is None else {
                "x_from": move.x_from, "x_to": move.x_to, "t0": move.t0,
                "duration": move.duration, "remaining": max(0.0, move.t_end - t)},
            "trip": None if trip is None else {
                "rule": trip.rule.value, "reaction": trip.reaction.name.lower(),
                "reason": trip.reason, "t": st.trip_t},
            "counters": {
                "cycles": st.cycles,
                "missed": st.missed,
                "overruns": st.overruns,
                "holds": st.holds,
                "trips": st.trips,
                "stale": st.stale,
            },
            "log": self.log_path,
            "log_state": self.log_state(),
        }
        if self.timing is not None:
            out["timing"] = self.timing()
        return {k: (_finite(v) if not isinstance(v, dict) else
                    {kk: _finite(vv) for kk, vv in v.items()}) for k, v in out.items()}
