"""The local control socket: a Unix-domain stream socket, owner-only, served from the loop.

Transport only: newline-delimited JSON, one request per line, one reply line per request, on a
connection that may carry many. The server never blocks and starts no thread: the loop's
housekeeping calls :meth:`ControlServer.poll` every ``control.poll_every`` seconds, which accepts
waiting clients, reads what they sent and answers complete lines through ``handler`` (the
:class:`~agc_rt.daemon.operator.Operator`), so every request runs on the loop thread between cycles.

Only the owner can connect: the socket file is created mode 0600 in a directory that is not
world-writable, and the peer's uid (SO_PEERCRED) must be ours or root's.
"""

from __future__ import annotations

import errno
import json
import os
import select
import socket
import stat
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from agc_rt.errors import AgcError

MAX_LINE = 4096  #: [bytes] a longer request is refused and the connection closed
MAX_CLIENTS = 8
MAX_REQUESTS_PER_POLL = 16  #: bounds the work one poll can add to a cycle
_MAX_PENDING_OUT = 1 << 20  #: a client that does not read its replies is dropped


class ControlSocketError(AgcError):
    """The control socket cannot be created (path, permissions, another daemon)."""


def _user_tmp_socket() -> Path:
    """The last resort: a per-user folder in the temporary directory ($TMPDIR, usually /tmp)."""
    return Path(tempfile.gettempdir()) / f"agc-run-{os.getuid()}" / "control.sock"


def default_socket_path(env: Mapping[str, str] | None = None) -> Path:
    """Where the daemon listens when ``control.socket`` is not set.

    ``$RUNTIME_DIRECTORY`` (systemd's ``RuntimeDirectory=agc`` gives /run/agc), else
    ``$XDG_RUNTIME_DIR/agc-run``, else ``$TMPDIR/agc-run-<uid>``; the file is ``control.sock``.
    """
    env = os.environ if env is None else env
    if env.get("RUNTIME_DIRECTORY"):
        return Path(env["RUNTIME_DIRECTORY"].split(":")[0]) / "control.sock"
    if env.get("XDG_RUNTIME_DIR"):
        return Path(env["XDG_RUNTIME_DIR"]) / "agc-run" / "control.sock"
    return _user_tmp_socket()


def client_socket_paths(env: Mapping[str, str] | None = None) -> list[Path]:
    """Where ``agc-ctl`` looks, in order: ``$AGC_CONTROL_SOCKET``, the systemd unit's
    /run/agc/control.sock, then the daemon's defaults for this user."""
    env = os.environ if env is None else env
    if env.get("AGC_CONTROL_SOCKET"):
        return [Path(env["AGC_CONTROL_SOCKET"])]
    paths = [Path("/run/agc/control.sock")]
    if env.get("XDG_RUNTIME_DIR"):
        paths.append(Path(env["XDG_RUNTIME_DIR"]) / "agc-run" / "control.sock")
    paths.append(_user_tmp_socket())
    return paths


def encode(message: Mapping[str, Any]) -> bytes:
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode() + b"\n"


@dataclass
class _Client:
    sock: socket.socket
    inbox: bytearray = field(default_factory=bytearray)
    outbox: bytearray = field(default_factory=bytearray)
    closing: bool = False


class ControlServer:
    """Non-blocking server of the control socket.

    :param handler: ``request -> reply`` (a JSON object each way); must not raise.
    """

    def __init__(self, path: Path | str, handler: Callable[[Any], Mapping[str, Any]]) -> None:
        self.path = Path(path)
        self.handler = handler
        self.listener: socket.socket | None = None
        self.clients: list[_Client] = []
        self.requests = 0  #: answered requests
        self.rejected = 0  #: connections refused (foreign uid, too many clients)
        self._inode: int | None = None

    # ---- set-up and tear-down ----------------------------------------------------------------
    def open(self) -> None:
        """Create the socket. :raises ControlSocketError: with the reason."""
        path = self.path
        if len(os.fsencode(path)) >= 107:
            raise ControlSocketError(f"control.socket: path too long for a Unix socket: {path}")
        self._prepare_directory(path.parent)
        if path.exists() or path.is_symlink():
            self._remove_stale(path)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old_umask = os.umask(0o177)  # the file is born 0600: no window with wider permissions
        try:
            sock.bind(str(path))
        except OSError as err:
            sock.close()
            raise ControlSocketError(f"control.socket: cannot bind {path}: {err.strerror}") from err
        finally:
            os.umask(old_umask)
        os.chmod(path, 0o600)
        sock.listen(MAX_CLIENTS)
        sock.setblocking(False)
        self.listener = sock
        self._inode = path.stat().st_ino

    @staticmethod
    def _prepare_directory(directory: Path) -> None:
        try:
            if not directory.exists():
                directory.mkdir(mode=0o700, parents=True)
            st = directory.stat()
        except OSError as err:
            raise ControlSocketError(f"control.socket: cannot create {directory}: "
                                     f"{err.strerror}") from err
        if not stat.S_ISDIR(st.st_mode):
            raise ControlSocketError(f"control.socket: {directory} is not a directory")
        if st.st_mode & stat.S_IWOTH and not st.st_mode & stat.S_ISVTX:
            raise ControlSocketError(f"control.socket: {directory} is world-writable")

    @staticmethod
    def _remove_stale(path: Path) -> None:
        """Remove a socket left by a dead daemon; refuse if one is alive or it is no socket."""
        if not stat.S_ISSOCK(path.lstat().st_mode):
            raise ControlSocketError(f"control.socket: {path} exists and is not a socket")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        probe.settimeout(0.5)
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()  # nobody listens: left over from a crash
            return
        finally:
            probe.close()
        raise ControlSocketError(f"control.socket: another agc-run is listening on {path}")

    def close(self) -> None:
        for c in self.clients:
            self._flush(c)
            c.sock.close()
        self.clients.clear()
        if self.listener is not None:
            self.listener.close()
            self.listener = None
            try:  # remove the file only if it is still ours
                if self.path.stat().st_ino == self._inode:
                    self.path.unlink()
            except OSError:
                pass

    # ---- serving -----------------------------------------------------------------------------
    def poll(self) -> int:
        """Serve what is waiting, without blocking. Returns the number of requests answered."""
        if self.listener is None:
            return 0
        socks = [self.listener] + [c.sock for c in self.clients]
        try:
            readable, _, _ = select.select(socks, [], [], 0.0)
        except (OSError, ValueError):
            return 0
        answered = 0
        if self.listener in readable:
            self._accept()
        for c in list(self.clients):
            if c.sock in readable:
                self._receive(c)
            while answered < MAX_REQUESTS_PER_POLL and not c.closing:
                line_end = c.inbox.find(b"\n")
                if line_end < 0:
                    if len(c.inbox) > MAX_LINE:
                        self._reply(c, {"ok": False, "error": f"bad request: line longer than "
                                        f"{MAX_LINE} bytes"})
                        c.closing = True
                    break
                line = bytes(c.inbox[:line_end])
                del c.inbox[:line_end + 1]
                if line.strip():
                    self._answer(c, line)
                    answered += 1
            self._flush(c)
            if c.closing and not c.outbox:
                self._drop(c)
        self.requests += answered
        return answered

    def _accept(self) -> None:
        assert self.listener is not None
        for _ in range(MAX_CLIENTS):
            try:
                conn, _ = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            conn.setblocking(False)
            client = _Client(conn)
            why = self._refusal(conn)
            if why:
                self.rejected += 1
                self._reply(client, {"ok": False, "error": why})
                self._flush(client)
                conn.close()
                continue
            self.clients.append(client)

    def _refusal(self, conn: socket.socket) -> str:
        if len(self.clients) >= MAX_CLIENTS:
            return f"too many clients (at most {MAX_CLIENTS})"
        try:
            creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
            _, uid, _ = struct.unpack("3i", creds)
        except (OSError, AttributeError):
            return ""  # no SO_PEERCRED on this OS: the file mode 0600 is the guard
        if uid not in (os.getuid(), 0):
            return f"permission denied: uid {uid} is not the daemon's owner"
        return ""

    def _receive(self, c: _Client) -> None:
        try:
            data = c.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            c.closing = True
            c.inbox.clear()
            return
        c.inbox += data

    def _answer(self, c: _Client, line: bytes) -> None:
        try:
            request = json.loads(line)
        except (ValueError, UnicodeDecodeError) as err:
            self._reply(c, {"ok": False, "error": f"bad request: not JSON ({err})"})
            return
        self._reply(c, self.handler(request))

    def _reply(self, c: _Client, reply: Mapping[str, Any]) -> None:
        try:
            c.outbox += encode(reply)
        except (TypeError, ValueError) as err:
            c.outbox += encode({"ok": False, "error": f"internal error: reply not JSON ({err})"})

    def _flush(self, c: _Client) -> None:
        while c.outbox:
            try:
                sent = c.sock.send(c.outbox, socket.MSG_DONTWAIT | socket.MSG_NOSIGNAL)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                c.outbox.clear()
                c.closing = True
                return
            del c.outbox[:sent]
        if len(c.outbox) > _MAX_PENDING_OUT:
            c.outbox.clear()
            c.closing = True

    def _drop(self, c: _Client) -> None:
        c.sock.close()
        if c in self.clients:
            self.clients.remove(c)


# ---- the client side (agc-ctl, tests) ---------------------------------------------------------
class ControlClientError(AgcError):
    """No daemon at the socket, or no (valid) answer."""


def request(path: Path | str, message: Mapping[str, Any], timeout: float = 5.0) -> dict[str, Any]:
    """Send one request and return the reply. :raises ControlClientError:"""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    sock.settimeout(timeout)
    try:
        try:
            sock.connect(str(path))
        except FileNotFoundError as err:
            raise ControlClientError(f"no agc-run control socket at {path}") from err
        except OSError as err:
            why = "no agc-run listening" if err.errno == errno.ECONNREFUSED else err.strerror
            raise ControlClientError(f"cannot connect to {path}: {why}") from err
        try:
            sock.sendall(encode(message))
        except (BrokenPipeError, ConnectionResetError):
            pass  # a refused client is answered and closed before it sends: read the reason
        buf = bytearray()
        while not buf.endswith(b"\n"):
            try:
                chunk = sock.recv(65536)
            except TimeoutError as err:
                raise ControlClientError(f"no answer from {path} within {timeout:g} s") from err
            if not chunk:
                raise ControlClientError(f"{path}: connection closed without an answer")
            buf += chunk
    finally:
        sock.close()
    try:
        reply = json.loads(bytes(buf.splitlines()[0]))
    except ValueError as err:
        raise ControlClientError(f"{path}: the answer is not JSON: {err}") from err
    if not isinstance(reply, dict):
        raise ControlClientError(f"{path}: the answer is not a JSON object")
    return reply
