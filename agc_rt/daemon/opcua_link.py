"""The control process's side of the OPC UA server: config, the child process, the hand-offs.

The server (asyncua, :mod:`agc_rt.daemon.opcua_server`) runs in its own process, so neither its
event loop nor a slow, silent or flooding client can take the GIL or time from the control
loop. The two talk over one ``AF_UNIX``/``SOCK_SEQPACKET`` socket pair (one JSON object per
datagram), both ends non-blocking on the control side:

* ``publish(snapshot)``: the loop's housekeeping sends the status (and the parameter values) at
  ``opcua.rate_hz`` of loop time; when the child is behind, the snapshot is dropped and counted;
* ``poll(handler)``: every ``control.poll_every`` the housekeeping takes at most
  ``MAX_REQUESTS_PER_POLL`` requests (``{"id", "request", "by"}``) and answers each with
  ``handler(request, by)`` (the :class:`~agc_rt.daemon.operator.Operator`: the same validation
  and the same refusals as the control socket), on the loop thread between cycles.

Nothing here imports asyncua: the control process stays free of it.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import hmac
import ipaddress
import json
import secrets
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Literal, Mapping
from urllib.parse import urlsplit

from agc_rt.config import ConfigError, build
from agc_rt.errors import AgcError

MAX_REQUESTS_PER_POLL = 4  #: bounds the work one poll can add to a cycle
MAX_DATAGRAM = 1 << 16
STARTUP_TIMEOUT = 60.0  #: [s] asyncua builds its address space in about a second
PBKDF2_ITERATIONS = 200_000  #: ~0.1 s per login on this host: slows guessing, not operators


class OpcUaError(AgcError):
    """The OPC UA server cannot start (bad endpoint, missing certificates, busy port, ...)."""


@dataclasses.dataclass(frozen=True, slots=True)
class OpcUaUser:
    role: Literal["operator", "read"]  #: operator: methods and writes; read: browse, read, subscribe
    password: str  #: ``pbkdf2_sha256$ITERATIONS$SALT_HEX$HASH_HEX`` (``agc-opcua passwd``)


@dataclasses.dataclass(frozen=True, slots=True)
class OpcUaConfig:
    """The ``opcua`` section (docs/opcua.md)."""

    enabled: bool = False
    endpoint: str = "opc.tcp://127.0.0.1:4840/agc/"
    rate_hz: float = 20.0  #: [Hz of loop time] status variables update rate
    certificate: str | None = None  #: server certificate (DER), ``agc-opcua certs``
    private_key: str | None = None  #: its private key (PEM)
    #: client certificates (DER files or folders of them) that Sign&Encrypt accepts; empty: any
    trusted_clients: tuple[str, ...] = ()
    users: Mapping[str, OpcUaUser] = dataclasses.field(default_factory=dict)
    #: what an anonymous session may do: "read", or "none" (refused). Always "none" when users
    #: are configured or the endpoint is not loopback.
    anonymous: Literal["read", "none"] = "read"
    application_uri: str = "urn:agc-rt:server"
    #: method calls and writes passed to the loop per second (all clients); more are refused
    #: at once with "busy" and counted in one log event a second, so a flood costs the loop
    #: and the log a bounded amount
    max_requests_per_s: float = 20.0

    def __post_init__(self) -> None:
        if not 0.1 <= self.max_requests_per_s <= 1000.0:
            raise ConfigError(f"opcua.max_requests_per_s: must be in [0.1, 1000], "
                              f"got {self.max_requests_per_s}")
        if not 0.1 <= self.rate_hz <= 1000.0:
            raise ConfigError(f"opcua.rate_hz: must be in [0.1, 1000] Hz, got {self.rate_hz}")
        host, port = endpoint_host(self.endpoint)
        if not 0 < port < 65536:
            raise ConfigError(f"opcua.endpoint: bad port in {self.endpoint!r}")
        for name, user in self.users.items():
            if not name or not isinstance(user, OpcUaUser):
                raise ConfigError(f"opcua.users.{name}: expected {{role, password}}")
            if not user.password.startswith("pbkdf2_sha256$") or user.password.count("$") != 3:
                raise ConfigError(f"opcua.users.{name}.password: not a hash from 'agc-opcua "
                                  f"passwd' (pbkdf2_sha256$ITERATIONS$SALT$HASH)")

    @property
    def loopback(self) -> bool:
        return is_loopback(endpoint_host(self.endpoint)[0])

    def effective_anonymous(self) -> str:
        return "none" if self.users or not self.loopback else self.anonymous


def endpoint_host(endpoint: str) -> tuple[str, int]:
    """``opc.tcp://HOST:PORT/path`` -> (HOST, PORT). :raises ConfigError:"""
    parts = urlsplit(endpoint)
    if parts.scheme != "opc.tcp" or not parts.hostname:
        raise ConfigError(f"opcua.endpoint: expected opc.tcp://HOST:PORT/PATH, got {endpoint!r}")
    try:
        port = parts.port or 4840
    except ValueError:
        raise ConfigError(f"opcua.endpoint: bad port in {endpoint!r}") from None
    return parts.hostname, port


def _port_free(endpoint: str) -> None:
    """Fail at once when the endpoint's port is taken (a second agc-run, another server), not
    after the server process has imported asyncua and built its address space (seconds). The
    server's own bind stays the authority: this only answers the common case early.

    :raises OpcUaError: the port is in use.
    """
    host, port = endpoint_host(endpoint)
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError:
        return  # an unresolvable host: the server's start says so
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            probe.bind(address)
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                raise OpcUaError(f"opcua.endpoint: port {port} on {host} is in use") from None


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def parse_config(section: Mapping[str, Any]) -> OpcUaConfig:
    """The ``opcua`` section, validated. :raises ConfigError: naming the key."""
    data = dict(section or {})
    users = data.pop("users", None) or {}
    if not isinstance(users, Mapping):
        raise ConfigError("opcua.users: expected a mapping of name -> {role, password}")
    built = {str(k): build(OpcUaUser, v, f"opcua.users.{k}") for k, v in users.items()}
    cfg: OpcUaConfig = build(OpcUaConfig, data, "opcua")
    return dataclasses.replace(cfg, users=built)


def check_security(cfg: OpcUaConfig) -> None:
    """The rules a non-loopback endpoint must meet (docs/opcua.md). :raises OpcUaError:"""
    if cfg.loopback:
        if (cfg.certificate is None) != (cfg.private_key is None):
            raise OpcUaError("opcua: give both certificate and private_key, or neither")
    else:
        missing = [k for k in ("certificate", "private_key") if getattr(cfg, k) is None]
        if missing or not cfg.users:
            need = [f"opcua.{k}" for k in missing] + ([] if cfg.users else ["opcua.users"])
            raise OpcUaError(
                f"opcua.endpoint {cfg.endpoint} is not loopback: it needs Sign&Encrypt with a "
                f"server certificate and user authentication; missing {', '.join(need)} "
                f"(make them with 'agc-opcua certs DIR --host HOST' and 'agc-opcua passwd')")
    for key in ("certificate", "private_key"):
        path = getattr(cfg, key)
        if path is not None and not Path(path).is_file():
            raise OpcUaError(f"opcua.{key}: no such file {path} (make it with 'agc-opcua certs')")


# ---- passwords ---------------------------------------------------------------------------------
def hash_password(password: str, iterations: int = PBKDF2_ITERATIONS) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations)
    return f"pbkdf2_sha256${iterations}${salt.hex()}${digest.hex()}"


def check_password(stored: str, password: str) -> bool:
    try:
        _, iterations, salt, digest = stored.split("$")
        got = hashlib.pbkdf2_hmac("sha256", password.encode(), bytes.fromhex(salt), int(iterations))
    except (ValueError, TypeError):
        return False
    return hmac.compare_digest(got.hex(), digest)


# ---- the link ----------------------------------------------------------------------------------
def encode(message: Mapping[str, Any]) -> bytes:
    # NaN passes (both ends are Python json): a NaN argument is refused by the Operator with
    # the control socket's reason, not lost in encoding
    return json.dumps(message, separators=(",", ":"), default=str).encode()


class OpcUaLink:
    """Starts the server process and serves it from the loop's housekeeping.

    :raises OpcUaError: from :meth:`open`, with the child's reason.
    """

    def __init__(self, cfg: OpcUaConfig) -> None:
        self.cfg = cfg
        self.sock: socket.socket | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.published = 0
        self.dropped = 0  #: snapshots not sent because the child was behind
        self.requests = 0
        self.ended = ""  #: why the child is gone ("" while it runs)
        self.endpoint = cfg.endpoint  #: as the child reports it
        self.notes: list[Any] = []  #: the child's reports (throttled floods), for the log

    def open(self) -> None:
        check_security(self.cfg)
        _port_free(self.cfg.endpoint)
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "agc_rt.daemon.opcua_server", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                start_new_session=True)  # a Ctrl-C to the daemon's group is the daemon's to handle
        except OSError as err:
            ours.close()
            raise OpcUaError(f"opcua: cannot start the server process: {err}") from err
        finally:
            theirs.close()
        self.sock = ours
        cfg = dataclasses.asdict(self.cfg)
        ours.send(encode({"start": cfg}))
        ours.settimeout(STARTUP_TIMEOUT)
        try:
            first = json.loads(ours.recv(MAX_DATAGRAM) or b"null")
        except (OSError, ValueError) as err:
            self.close()
            raise OpcUaError(f"opcua: the server process did not start: {err}") from err
        if not isinstance(first, dict) or "ready" not in first:
            why = first.get("error") if isinstance(first, dict) else "it exited"
            self.close()
            raise OpcUaError(f"opcua: {why}")
        self.endpoint = str(first["ready"])
        ours.setblocking(False)

    def publish(self, snapshot: Mapping[str, Any]) -> None:
        """Send the newest status; never blocks (drops it when the child is behind)."""
        if self.sock is None or self.ended:
            return
        try:
            self.sock.send(encode({"status": snapshot}), socket.MSG_DONTWAIT)
            self.published += 1
        except (BlockingIOError, InterruptedError):
            self.dropped += 1
        except OSError as err:
            self._end(f"the OPC UA server process is gone ({err.strerror})")

    def poll(self, handler: Callable[[Any, str], Mapping[str, Any]]) -> int:
        """Answer waiting requests (at most ``MAX_REQUESTS_PER_POLL``); never blocks."""
        if self.sock is None or self.ended:
            return 0
        n = 0
        while n < MAX_REQUESTS_PER_POLL:
            try:
                data = self.sock.recv(MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                self._end(f"the OPC UA server process is gone ({err.strerror})")
                break
            if not data:
                self._end("the OPC UA server process ended")
                break
            try:
                msg = json.loads(data)
                if "note" in msg:
                    self.notes.append(msg["note"])
                    continue
                rid, request, by = msg["id"], msg["request"], str(msg["by"])
            except (ValueError, KeyError, TypeError):
                continue  # not from our child: ignore
            reply = handler(request, by)
            try:
                self.sock.send(encode({"id": rid, "reply": reply}), socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                self.dropped += 1  # the caller times out and says so
            except OSError:
                pass
            n += 1
        self.requests += n
        return n

    def _end(self, why: str) -> None:
        if not self.ended:
            self.ended = why

    def close(self) -> None:
        """Stop the server process (it also stops when this socket closes). Idempotent."""
        if self.sock is not None:
            try:
                self.sock.send(encode({"stop": True}), socket.MSG_DONTWAIT)
            except OSError:
                pass
            self.sock.close()
            self.sock = None
        if self.proc is not None:
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
            self.proc = None


__all__ = ["OpcUaConfig", "OpcUaUser", "OpcUaLink", "OpcUaError", "parse_config", "check_security",
           "hash_password", "check_password", "is_loopback", "endpoint_host"]
