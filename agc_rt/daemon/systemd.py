"""systemd readiness and watchdog over ``$NOTIFY_SOCKET``, without the python-systemd package.

The protocol (sd_notify(3)) is one datagram of ``KEY=value`` lines to the AF_UNIX socket named by
``$NOTIFY_SOCKET`` (a leading ``@`` means the abstract namespace). ``READY=1`` is sent after
bring-up, ``WATCHDOG=1`` at half of ``$WATCHDOG_USEC`` (only if ``$WATCHDOG_PID`` is unset or
ours), ``STATUS=...`` with the status line, ``STOPPING=1`` at shutdown. Without
``$NOTIFY_SOCKET`` every call is a no-op, so the daemon runs the same without systemd.

The watchdog is petted from the control loop's own housekeeping (:class:`WatchdogGate`), never
from a helper thread: a loop that hangs stops petting, and systemd restarts the service.
"""

from __future__ import annotations

import os
import socket
from typing import Mapping


class SystemdNotifier:
    """Sends sd_notify datagrams; inert when not started by systemd with ``Type=notify``."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        address = env.get("NOTIFY_SOCKET", "")
        self.address: str | None = None
        if address.startswith("@"):
            self.address = "\0" + address[1:]
        elif address.startswith("/"):
            self.address = address
        self.watchdog_interval: float | None = None  #: [s] pet at least this often
        usec, pid = env.get("WATCHDOG_USEC", ""), env.get("WATCHDOG_PID", "")
        if self.address and usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_interval = int(usec) * 1e-6 / 2.0
        self.sock: socket.socket | None = None
        self.errors = 0  #: datagrams that could not be sent

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def notify(self, *lines: str) -> bool:
        """Send one datagram of ``lines``; False if not under systemd or it failed (counted)."""
        if self.address is None:
            return False
        try:
            if self.sock is None:
                self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self.sock.setblocking(False)
            self.sock.sendto("\n".join(lines).encode(), self.address)
            return True
        except OSError:
            self.errors += 1
            return False

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str = "") -> bool:
        return self.notify("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class WatchdogGate:
    """Decides, from the loop's own ticks, when to pet the watchdog.

    A pet is due every ``interval`` of loop time, and is sent only if the loop was healthy since
    the previous one: fewer than ``max_missed_fraction`` of the periods were missed. A loop that
    no longer cycles never reaches this code, so it never pets.
    """

    def __init__(self, interval: float, dt: float, max_missed_fraction: float = 0.5) -> None:
        self.interval, self.dt, self.max_missed = interval, dt, max_missed_fraction
        self.t_next = 0.0
        self.periods = 0
        self.missed = 0
        self.withheld = 0  #: pets skipped because the loop was unhealthy

    def tick(self, t: float, missed: int) -> bool:
        """Account one cycle at loop time ``t`` [s]; True when a pet should be sent now."""
        self.periods += 1 + missed
        self.missed += missed
        if t < self.t_next - 0.5 * self.dt:  # half a period of slack against rounding
            return False
        healthy = self.missed < self.max_missed * self.periods
        self.t_next = t + self.interval
        self.periods = self.missed = 0
        if not healthy:
            self.withheld += 1
        return healthy
