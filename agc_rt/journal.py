"""Diagnostics through stdlib :mod:`logging`: plain lines on a terminal, syslog priorities under
systemd.

journald reads a ``<N>`` prefix on each stderr line as the syslog priority when the service's
stderr is its stream (systemd sets ``JOURNAL_STREAM=<dev>:<inode>`` to that stream), so
``journalctl -p warning -u agc-run`` shows the warnings and trips. Priorities: error 3 (a trip,
a failure), warning 4 (a refused request, a missed-period storm, a refused real-time step),
info 6 (the status line, start and stop), debug 7 (tracebacks of internal errors).
"""

from __future__ import annotations

import logging
import os
import sys
from typing import IO, Mapping

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3,
             logging.CRITICAL: 2}
_HANDLER_NAME = "agc_rt.journal"


def under_journal(env: Mapping[str, str] | None = None, stream: IO[str] | None = None) -> bool:
    """stderr is the journal's stream (``JOURNAL_STREAM`` names its device and inode)."""
    env = os.environ if env is None else env
    value = env.get("JOURNAL_STREAM", "")
    dev, sep, ino = value.partition(":")
    if not sep:
        return False
    try:
        st = os.fstat((stream or sys.stderr).fileno())
        return (st.st_dev, st.st_ino) == (int(dev), int(ino))
    except (OSError, ValueError, AttributeError):
        return False


class _Formatter(logging.Formatter):
    def __init__(self, tool: str, journal: bool) -> None:
        super().__init__()
        self.tool, self.journal = tool, journal

    def format(self, record: logging.LogRecord) -> str:
        message = record.getMessage()
        if record.levelno >= logging.WARNING or record.levelno <= logging.DEBUG:
            message = f"{record.levelname.lower()}: {message}"
        text = f"{self.tool}: {message}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        if not self.journal:
            return text
        prio = _PRIORITY.get(record.levelno, 6)
        return "\n".join(f"<{prio}>{line}" for line in text.splitlines())


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to the *current* ``sys.stderr`` (test runners swap it) and never raises."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        try:
            super().emit(record)
        except Exception:  # a closed stderr must not reach the loop
            pass

    def handleError(self, record: logging.LogRecord) -> None:
        pass


def setup(tool: str, level: str = "info", env: Mapping[str, str] | None = None) -> logging.Logger:
    """Route the ``agc_rt`` logger to stderr at ``level`` (idempotent: replaces its handler)."""
    logger = logging.getLogger("agc_rt")
    for h in list(logger.handlers):
        if h.get_name() == _HANDLER_NAME:
            logger.removeHandler(h)
    handler = _StderrHandler()
    handler.set_name(_HANDLER_NAME)
    handler.setFormatter(_Formatter(tool, under_journal(env)))
    logger.addHandler(handler)
    logger.setLevel(getattr(logging, level.upper()))
    logger.propagate = False
    return logger


class _ToLog:
    def __repr__(self) -> str:
        return "LOG"


#: ``out=LOG``: a diagnostic goes to the ``agc_rt`` logger (the default of the daemon)
LOG: IO[str] = _ToLog()  # type: ignore[assignment]
_PREFIX = {logging.WARNING: "warning: ", logging.ERROR: "error: "}


def say(out: IO[str] | None, level: int, text: str, tool: str = "agc-run") -> None:
    """One diagnostic line: to the ``agc_rt`` logger (``out is LOG``), to the stream ``out`` in
    the same words as on a terminal, or nowhere (``None``). Never raises."""
    if out is None:
        return
    if out is LOG:
        logging.getLogger("agc_rt").log(level, text)
        return
    try:
        print(f"{tool}: {_PREFIX.get(level, '')}{text}", file=out, flush=True)
    except (OSError, ValueError):
        pass
