"""The OPC UA server process: ``python -m agc_rt.daemon.opcua_server FD`` (started by OpcUaLink).

``FD`` is its end of a ``SOCK_SEQPACKET`` pair with the daemon: the first datagram is
``{"start": <opcua config>}``, answered ``{"ready": endpoint}`` or ``{"error": reason}``; then
the daemon sends ``{"status": {...}}`` snapshots and ``{"id", "reply"}`` answers, and this
process sends ``{"id", "request", "by"}`` for every method call and parameter write. It stops on
``{"stop"}`` or when the daemon's end closes (the daemon died), and ignores SIGINT (the daemon
decides when to stop it).

The address space (namespace ``urn:agc-rt``, string node ids, docs/opcua.md)::

    Objects/AGC                                   ns=2;s=AGC
      Status/<State, Position, ...>               ns=2;s=AGC.Status.<name>     read-only
      Parameters/<controller.k1, ...>             ns=2;s=AGC.Parameters.<name> operator-writable
      Move(Target, Duration), Hold, Stop, Start, Reset, SelectController(Kind),
      SetParameter(Name, Value)                   ns=2;s=AGC.<method>          operator only
                                                  -> (Ok: Boolean, Message: String)
"""

from __future__ import annotations

import asyncio
import contextvars
import itertools
import json
import logging
import math
import os
import signal
import time
import socket
import sys
from pathlib import Path
from typing import Any

from asyncua import Server, ua
from asyncua.crypto.permission_rules import PermissionRuleset, SimpleRoleRuleset, User, UserRole
from asyncua.server.user_managers import UserManager

from agc_rt.daemon.opcua_link import (MAX_DATAGRAM, OpcUaConfig, OpcUaError, OpcUaUser,
                                      check_password, check_security, encode, endpoint_host)
from agc_rt.daemon.params import CONTROLLER, SUPERVISOR

NAMESPACE = "urn:agc-rt"
REPLY_TIMEOUT = 5.0  #: [s] a request the daemon does not answer in time fails with BadTimeout
MAX_PENDING = 32  #: requests in flight; more are refused at once (a flooding client)

#: Status variable -> (status key path, OPC UA type, description)
STATUS: dict[str, tuple[tuple[str, ...], ua.VariantType, str]] = {
    "State": (("state",), ua.VariantType.String, "lifecycle state"),
    "Position": (("x",), ua.VariantType.Double, "[m] measured cylinder position"),
    "Reference": (("x_ref",), ua.VariantType.Double, "[m] set-point"),
    "Error": (("error",), ua.VariantType.Double, "[m] position - set-point"),
    "PressureA": (("p_a",), ua.VariantType.Double, "[Pa] chamber A"),
    "PressureB": (("p_b",), ua.VariantType.Double, "[Pa] chamber B"),
    "MotorSpeed": (("omega",), ua.VariantType.Double, "[rad/s] applied speed command"),
    "MotorSpeedMeasured": (("omega_meas",), ua.VariantType.Double, "[rad/s] measured speed"),
    "Controller": (("controller",), ua.VariantType.String, "controller kind"),
    "DriveEnabled": (("drive_enabled",), ua.VariantType.Boolean, "drive operation enabled"),
    "TripReason": (("trip", "reason"), ua.VariantType.String, "latched trip ('' if none)"),
    "LoopTime": (("t",), ua.VariantType.Double, "[s] loop time of the snapshot"),
    "Cycles": (("counters", "cycles"), ua.VariantType.Int64, "cycles run"),
    "Missed": (("counters", "missed"), ua.VariantType.Int64, "periods missed (overruns)"),
    "Overruns": (("counters", "overruns"), ua.VariantType.Int64, "late wake-ups"),
    "Holds": (("counters", "holds"), ua.VariantType.Int64, "cycles held by the supervisor"),
    "Trips": (("counters", "trips"), ua.VariantType.Int64, "trips of the run"),
    "LogPath": (("log_path",), ua.VariantType.String, "the run's log file"),
    "LogState": (("log_state",), ua.VariantType.String,
                 "'' while logging; 'writer restarted at t=...' or 'FAILED at t=...'"),
}
PARAMETERS: tuple[str, ...] = tuple(dict.fromkeys(
    [f"controller.{n}" for names in CONTROLLER.values() for n in names] + list(SUPERVISOR)))

#: who made the request being processed: set by the ruleset, read by the handlers (the same task)
_CALLER: contextvars.ContextVar[User | None] = contextvars.ContextVar("agc_opcua_caller",
                                                                      default=None)
_CALL = ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)
_WRITE = ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)

log = logging.getLogger("agc_rt.opcua")


class Users(UserManager):
    """The configured users (role ``operator`` or ``read``) and, where allowed, anonymous."""

    def __init__(self, users: dict[str, OpcUaUser], anonymous: str) -> None:
        self.users, self.anonymous = users, anonymous

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        if username is None:
            return User(role=UserRole.User, name="anonymous") if self.anonymous == "read" else None
        user = self.users.get(username)
        if user is None or not check_password(user.password, password or ""):
            return None  # BadUserAccessDenied
        return User(role=UserRole.User, name=username)


class Roles(PermissionRuleset):
    """SimpleRoleRuleset plus: only operators call methods and write. Remembers the caller."""

    def __init__(self, users: dict[str, OpcUaUser]) -> None:
        self.simple, self.users = SimpleRoleRuleset(), users

    def check_validity(self, user: User, action_type_id: Any, body: Any) -> bool:
        _CALLER.set(user)
        if action_type_id in (_CALL, _WRITE) and not self.is_operator(user):
            return False
        return bool(self.simple.check_validity(user, action_type_id, body))

    def is_operator(self, user: User | None) -> bool:
        if user is None or user.role is UserRole.Admin:
            return user is not None
        entry = self.users.get(user.name or "")
        return entry is not None and entry.role == "operator"


def _lookup(status: dict[str, Any], path: tuple[str, ...]) -> Any:
    value: Any = status
    for key in path:
        value = value.get(key) if isinstance(value, dict) else None
    return value


class PlantServer:
    """The asyncua server, fed by the daemon's snapshots, forwarding requests to it."""

    def __init__(self, cfg: OpcUaConfig, sock: socket.socket) -> None:
        self.cfg, self.sock = cfg, sock
        self.server = Server(user_manager=Users(dict(cfg.users), cfg.effective_anonymous()))
        self.roles = Roles(dict(cfg.users))
        self.vars: dict[str, Any] = {}
        self.params: dict[str, Any] = {}
        self.pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self.ids = itertools.count(1)
        self.stopped = asyncio.Event()
        self.idx = 0
        self._internal = False  #: publishing a parameter's value (not a client's write)
        self.tokens, self.t_tokens = cfg.max_requests_per_s, time.monotonic()
        self.throttled: dict[str, int] = {}
        self.t_note = 0.0
        self._shown: dict[str, Any] = {}

    # ---- set-up ---------------------------------------------------------------------------------
    async def setup(self) -> None:
        cfg, s = self.cfg, self.server
        check_security(cfg)
        await s.init()
        s.set_endpoint(cfg.endpoint)
        s.set_server_name("agc_rt roll-gap controller")
        s.allow_remote_admin(False)  # asyncua's default grants Admin to the user name 'admin'
        await s.set_application_uri(cfg.application_uri)
        if cfg.certificate and cfg.private_key:
            await s.load_certificate(cfg.certificate)
            await s.load_private_key(cfg.private_key)
            policies = [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt]
            if cfg.trusted_clients:
                from asyncua.crypto.truststore import TrustStore
                from asyncua.crypto.validator import CertificateValidator

                store = TrustStore([Path(p) for p in cfg.trusted_clients], [])
                await store.load()
                s.set_certificate_validator(CertificateValidator(trust_store=store))
        else:
            policies = [ua.SecurityPolicyType.NoSecurity]  # loopback only (check_security)
        s.set_security_policy(policies, permission_ruleset=self.roles)
        tokens: list[type] = [ua.UserNameIdentityToken]
        if cfg.effective_anonymous() != "none":
            tokens.append(ua.AnonymousIdentityToken)
        s.set_identity_tokens(tokens)
        self.idx = await s.register_namespace(NAMESPACE)
        await self._address_space()

    def node_id(self, name: str) -> ua.NodeId:
        return ua.NodeId(name, self.idx)

    async def _address_space(self) -> None:
        idx = self.idx
        agc = await self.server.nodes.objects.add_object(self.node_id("AGC"), ua.QualifiedName("AGC", idx))
        status = await agc.add_object(self.node_id("AGC.Status"), ua.QualifiedName("Status", idx))
        for name, (_, vtype, desc) in STATUS.items():
            var = await status.add_variable(self.node_id(f"AGC.Status.{name}"),
                                            ua.QualifiedName(name, idx),
                                            ua.Variant(_INITIAL[vtype], vtype),
                                            datatype=_datatype(vtype))
            await var.write_attribute(ua.AttributeIds.Description,
                                      ua.DataValue(ua.Variant(ua.LocalizedText(desc))))
            # until the daemon's first snapshot a client reads no value, not "" or NaN as if
            # they were the state and the position
            await var.write_attribute(ua.AttributeIds.Value, _WAITING)
            self.vars[name] = var
        params = await agc.add_object(self.node_id("AGC.Parameters"),
                                      ua.QualifiedName("Parameters", idx))
        for name in PARAMETERS:
            var = await params.add_variable(self.node_id(f"AGC.Parameters.{name}"),
                                            ua.QualifiedName(name, idx), math.nan,
                                            varianttype=ua.VariantType.Double)
            await var.set_writable()
            self.server.iserver.aspace.set_attribute_value_setter(
                var.nodeid, ua.AttributeIds.Value, self._param_setter(name))
            self.params[name] = var
        double, string, boolean = (ua.NodeId(ua.ObjectIds.Double), ua.NodeId(ua.ObjectIds.String),
                                   ua.NodeId(ua.ObjectIds.Boolean))
        out = [_arg("Ok", boolean, "the request was done"),
               _arg("Message", string, "what was done, or why it was refused")]
        methods = {
            "Move": ([_arg("Target", double, "[m] target position"),
                      _arg("Duration", double, "[s] S-curve duration")],
                     lambda a: {"cmd": "move", "x": a[0], "duration": a[1]}),
            "Hold": ([], lambda a: {"cmd": "hold"}),
            "Stop": ([], lambda a: {"cmd": "stop"}),
            "Start": ([], lambda a: {"cmd": "start"}),
            "Reset": ([], lambda a: {"cmd": "reset"}),
            "SelectController": ([_arg("Kind", string, "controller kind, e.g. arc_lugre")],
                                 lambda a: {"cmd": "controller", "kind": a[0]}),
            "SetParameter": ([_arg("Name", string, "e.g. controller.kp_flow"),
                              _arg("Value", double, "the new value")],
                             lambda a: {"cmd": "set", "name": a[0], "value": a[1]}),
        }
        for name, (inputs, make) in methods.items():
            await agc.add_method(self.node_id(f"AGC.{name}"), ua.QualifiedName(name, idx),
                                 self._method(name, make, len(inputs)), inputs, out)

    # ---- requests to the daemon -----------------------------------------------------------------
    def _method(self, name: str, make: Any, n_args: int) -> Any:
        async def call(parent: ua.NodeId, *args: ua.Variant) -> list[ua.Variant] | ua.StatusCode:
            values = [a.Value for a in args]
            if len(values) != n_args:
                return ua.StatusCode(ua.StatusCodes.BadArgumentsMissing)
            try:
                request = make(values)
            except (TypeError, IndexError):
                return ua.StatusCode(ua.StatusCodes.BadInvalidArgument)
            reply = await self.request(request)
            if reply is None:
                return ua.StatusCode(ua.StatusCodes.BadTimeout)
            ok = bool(reply.get("ok"))
            text = str(reply.get("message") if ok else reply.get("error", ""))
            return [ua.Variant(ok, ua.VariantType.Boolean), ua.Variant(text, ua.VariantType.String)]

        call.__name__ = name
        return call

    def who(self) -> str:
        user = _CALLER.get()
        return f"opcua:{(user.name if user is not None else None) or 'anonymous'}"

    def _admit(self) -> bool:
        """Token bucket: at most ``max_requests_per_s`` reach the daemon (bursts of as many)."""
        now = time.monotonic()
        rate = self.cfg.max_requests_per_s
        self.tokens = min(rate, self.tokens + (now - self.t_tokens) * rate)
        self.t_tokens = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.throttled[self.who()] = self.throttled.get(self.who(), 0) + 1
        if now >= self.t_note:  # the log gets one line a second about the refused flood
            self.t_note = now + 1.0
            self.sock.send(encode({"note": {"throttled": dict(self.throttled),
                                            "limit": rate}}))
            self.throttled.clear()
        return False

    async def request(self, request: dict[str, Any]) -> dict[str, Any] | None:
        """Send one request to the daemon and wait for its answer (None: no answer in time)."""
        if not self._admit():
            return {"ok": False, "error": f"busy: more than {self.cfg.max_requests_per_s:g} "
                                          f"requests a second (opcua.max_requests_per_s)"}
        if len(self.pending) >= MAX_PENDING:
            return {"ok": False, "error": f"busy: {MAX_PENDING} requests are waiting"}
        rid = next(self.ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self.pending[rid] = fut
        try:
            self.sock.send(encode({"id": rid, "request": request, "by": self.who()}))
            return await asyncio.wait_for(fut, REPLY_TIMEOUT)
        except (asyncio.TimeoutError, OSError):
            return None
        finally:
            self.pending.pop(rid, None)

    def _param_setter(self, name: str) -> Any:
        """A write to a parameter node: a ``set`` request, answered before the write returns
        (the setter is synchronous, so this process waits for the daemon's answer here)."""

        def setter(node: Any, attr: Any, value: ua.DataValue) -> None:
            if self._internal:  # the daemon's value, published
                node.attributes[attr].value = value
                return
            if not self._admit():
                raise ua.uaerrors.BadTooManyOperations()
            v = value.Value.Value if value.Value is not None else None
            rid = next(self.ids)
            self.sock.send(encode({"id": rid, "request": {"cmd": "set", "name": name, "value": v},
                                   "by": self.who()}))
            reply = self._wait_blocking(rid)
            if reply is None:
                raise ua.uaerrors.BadTimeout()
            if not reply.get("ok"):
                raise ua.uaerrors.BadOutOfRange()  # the reason is in the log's request event
            node.attributes[attr].value = ua.DataValue(
                ua.Variant(float(v), ua.VariantType.Double), ua.StatusCode(),
                SourceTimestamp=value.SourceTimestamp, ServerTimestamp=value.ServerTimestamp)

        return setter

    def _wait_blocking(self, rid: int) -> dict[str, Any] | None:
        """Read the socket until the answer ``rid`` arrives, handling the rest on the way."""
        self.sock.settimeout(REPLY_TIMEOUT)
        try:
            while True:
                data = self.sock.recv(MAX_DATAGRAM)
                if not data:
                    self.stopped.set()
                    return None
                msg = json.loads(data)
                if msg.get("id") == rid:
                    return msg.get("reply")  # type: ignore[no-any-return]
                self._dispatch(msg)
        except (OSError, ValueError):
            return None
        finally:
            self.sock.setblocking(False)

    # ---- messages from the daemon ----------------------------------------------------------------
    def on_readable(self) -> None:
        while True:
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.stopped.set()
                return
            if not data:
                self.stopped.set()
                return
            try:
                self._dispatch(json.loads(data))
            except ValueError:
                continue

    def _dispatch(self, msg: dict[str, Any]) -> None:
        if "status" in msg:
            asyncio.get_running_loop().create_task(self._publish(msg["status"]))
        elif "id" in msg:
            fut = self.pending.get(msg["id"])
            if fut is not None and not fut.done():
                fut.set_result(msg.get("reply") or {})
        elif "stop" in msg:
            self.stopped.set()

    async def _publish(self, status: dict[str, Any]) -> None:
        write = self.server.iserver.aspace.write_attribute_value
        value_id = ua.AttributeIds.Value
        for name, (path, vtype, _) in STATUS.items():
            value = _lookup(status, path)
            if name == "TripReason" and value is None:
                value = ""
            dv = ua.DataValue(ua.Variant(value, vtype)) if value is not None else _WAITING
            await write(self.vars[name].nodeid, value_id, dv)
        params = status.get("params") or {}
        for name, var in self.params.items():
            value = params.get(name, math.nan) if name in params else None
            if name in self._shown and self._shown[name] == value:
                continue  # unchanged: no notification
            self._shown[name] = value
            dv = (ua.DataValue(ua.Variant(math.nan if value is None else float(value),
                                          ua.VariantType.Double)) if name in params else
                  ua.DataValue(StatusCode=ua.StatusCode(ua.StatusCodes.BadNotReadable)))
            self._internal = True
            try:
                await write(var.nodeid, value_id, dv)
            finally:
                self._internal = False


_WAITING = ua.DataValue(StatusCode=ua.StatusCode(ua.StatusCodes.BadWaitingForInitialData))
_INITIAL = {ua.VariantType.String: "", ua.VariantType.Double: math.nan,
            ua.VariantType.Boolean: False, ua.VariantType.Int64: 0}


def _datatype(vtype: ua.VariantType) -> ua.NodeId:
    return ua.NodeId({ua.VariantType.String: ua.ObjectIds.String,
                      ua.VariantType.Double: ua.ObjectIds.Double,
                      ua.VariantType.Boolean: ua.ObjectIds.Boolean,
                      ua.VariantType.Int64: ua.ObjectIds.Int64}[vtype])


def _arg(name: str, datatype: ua.NodeId, description: str) -> ua.Argument:
    arg = ua.Argument()
    arg.Name, arg.DataType, arg.ValueRank = name, datatype, -1
    arg.Description = ua.LocalizedText(description)
    return arg


async def serve(sock: socket.socket) -> int:
    sock.settimeout(30.0)
    start = json.loads(sock.recv(MAX_DATAGRAM))["start"]
    from agc_rt.daemon.opcua_link import parse_config

    try:
        cfg = parse_config(start)
        plant = PlantServer(cfg, sock)
        await plant.setup()
        await plant.server.start()
    except (OpcUaError, Exception) as err:  # noqa: BLE001 - the daemon prints the reason
        host, port = endpoint_host(start.get("endpoint", "opc.tcp://?:0"))
        why = str(err) if isinstance(err, OpcUaError) else f"cannot serve {start.get('endpoint')}: " \
            f"{type(err).__name__}: {err}"
        if isinstance(err, OSError) and err.errno == 98:
            why = f"opcua.endpoint: port {port} on {host} is in use"
        sock.send(encode({"error": why}))
        return 3
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    loop.add_reader(sock.fileno(), plant.on_readable)
    sock.send(encode({"ready": cfg.endpoint}))
    try:
        await plant.stopped.wait()
    finally:
        loop.remove_reader(sock.fileno())
        await plant.server.stop()
    return 0


def _low_priority() -> None:
    """Below the loop: SCHED_OTHER (a SCHED_FIFO parent hands its policy down) and nice 10."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.nice(10)
    except (OSError, AttributeError):
        pass


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _low_priority()
    logging.basicConfig(level=logging.WARNING, format="agc-opcua: %(levelname)s %(message)s")
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)  # refusals are the daemon's to log
    sock = socket.socket(fileno=int(argv[1]))
    try:
        return asyncio.run(serve(sock))
    finally:
        sock.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
