"""A private network namespace for tests that put CAN frames on UDP (python-can's udp_multicast).

The namespace is held open by a sleeping process made with ``unshare -n``; it has only the
loopback interface, up, with 239.0.0.0/8 routed to it, so every datagram stays inside it. Test
processes enter it with ``nsenter --net``. Where a namespace cannot be made (not root, no
unshare/nsenter/ip, a sandbox without user namespaces), :func:`make_netns` skips the test and
says why.
"""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
_groups = itertools.count(1)

_SETUP = "ip link set lo up && ip route add 239.0.0.0/8 dev lo && echo ready && exec sleep 3600"


class Netns:
    """One private namespace (see the module docstring). :meth:`close` ends its holder."""

    def __init__(self) -> None:
        self.holder = subprocess.Popen(["unshare", "-n", "sh", "-c", _SETUP],
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        assert self.holder.stdout is not None
        line = self.holder.stdout.readline()
        if line.strip() != b"ready":
            err = self.holder.communicate(timeout=5)[1].decode().strip()
            raise OSError(f"unshare -n failed: {err or 'no output'}")
        self.net = f"/proc/{self.holder.pid}/ns/net"

    def argv(self, argv: list[str]) -> list[str]:
        return ["nsenter", f"--net={self.net}", "--", *argv]

    def popen(self, argv: list[str], **kwargs: Any) -> subprocess.Popen[bytes]:
        """Start ``argv`` inside the namespace (from the checkout, with it on PYTHONPATH)."""
        env = {**os.environ, "PYTHONPATH": str(ROOT), **kwargs.pop("env", {})}
        return subprocess.Popen(self.argv(argv), env=env, cwd=kwargs.pop("cwd", ROOT), **kwargs)

    def run(self, argv: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        return subprocess.run(self.argv(argv), env=env, cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout)

    def addresses(self) -> list[str]:
        """Every interface with its addresses, one ``name addr`` line each (``ip -o addr``)."""
        out = self.run(["ip", "-o", "addr"]).stdout.splitlines()
        return [" ".join(line.split()[1:4:2]) for line in out]

    def close(self) -> None:
        self.holder.kill()
        self.holder.communicate(timeout=5)


def make_netns() -> Netns:
    """A :class:`Netns`, or skip the test with the reason it cannot be made here."""
    missing = [t for t in ("unshare", "nsenter", "ip") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"no private network namespace: {', '.join(missing)} not installed")
    try:
        ns = Netns()
    except OSError as err:
        pytest.skip(f"no private network namespace here ({err}); udp_multicast tests need one "
                    "(run as root or where unshare -n works)")
    lines = ns.addresses()
    if any(not line.startswith("lo ") for line in lines):
        ns.close()
        pytest.fail(f"the private namespace has interfaces besides loopback: {lines}")
    return ns


def multicast_group() -> str:
    """A multicast group of this test's own (239.0.0.0/8, routed to loopback in the namespace)."""
    n = next(_groups)
    return f"239.74.{os.getpid() % 250 + 1}.{n % 250 + 1}"


PYTHON = sys.executable
