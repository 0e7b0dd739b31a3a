"""The daemon's runtime states as a transition table, and the signal latch.

::

    UNCONFIGURED --configure--> CONFIGURED --start--> ACTIVE --stop--> STOPPING --stopped--> CONFIGURED
                                    ^                   |                  |
                                    |                 trip               trip
                                    |                   v                  v
                                    +------reset------ TRIPPED <-----------+
    CONFIGURED / TRIPPED / STOPPING --finish--> FINISHED;  ACTIVE --finish--> FINISHED (duration)

CONFIGURED means the bus is up and the drive disabled: the loop still reads, logs and serves the
operator, and commands nothing. A trip is latched in TRIPPED until an operator ``reset``, which
leaves the drive disabled (CONFIGURED); ``start`` enables it again. ``stop`` (the first SIGTERM,
SIGINT or SIGHUP, or ``agc-ctl stop``) ramps the speed to zero and disables the drive.
"""

from __future__ import annotations

import enum
import signal
from contextlib import contextmanager
from types import FrameType
from typing import Any, Callable, Iterator

from agc_rt.errors import AgcError


class State(enum.Enum):
    UNCONFIGURED = "unconfigured"
    CONFIGURED = "configured"
    ACTIVE = "active"
    STOPPING = "stopping"
    TRIPPED = "tripped"
    FINISHED = "finished"


class Transition(enum.Enum):
    CONFIGURE = "configure"
    START = "start"
    STOP = "stop"
    STOPPED = "stopped"
    TRIP = "trip"
    RESET = "reset"
    FINISH = "finish"


S, T = State, Transition
#: (state, transition) -> next state; anything else is refused
TABLE: dict[tuple[State, Transition], State] = {
    (S.UNCONFIGURED, T.CONFIGURE): S.CONFIGURED,
    (S.UNCONFIGURED, T.FINISH): S.FINISHED,
    (S.CONFIGURED, T.START): S.ACTIVE,
    (S.CONFIGURED, T.FINISH): S.FINISHED,
    (S.ACTIVE, T.STOP): S.STOPPING,
    (S.ACTIVE, T.TRIP): S.TRIPPED,
    (S.ACTIVE, T.FINISH): S.FINISHED,
    (S.STOPPING, T.STOPPED): S.CONFIGURED,
    (S.STOPPING, T.TRIP): S.TRIPPED,
    (S.STOPPING, T.FINISH): S.FINISHED,
    (S.TRIPPED, T.RESET): S.CONFIGURED,
    (S.TRIPPED, T.FINISH): S.FINISHED,
}
del S, T


class Refused(AgcError, ValueError):
    """A request that is not allowed now or not valid; nothing was changed."""


class Lifecycle:
    """The current state and its legal moves. ``on_change(old, new, transition)`` is told."""

    def __init__(self, on_change: Callable[[State, State, Transition], None] | None = None) -> None:
        self.state = State.UNCONFIGURED
        self.on_change = on_change

    def allowed(self, transition: Transition) -> bool:
        return (self.state, transition) in TABLE

    def check(self, transition: Transition) -> None:
        """:raises Refused: the transition is not allowed in the current state."""
        if (self.state, transition) not in TABLE:
            legal = sorted(t.value for (s, t) in TABLE if s is self.state)
            raise Refused(f"cannot {transition.value} while {self.state.value} "
                          f"(allowed now: {', '.join(legal) or 'nothing'})")

    def fire(self, transition: Transition) -> State:
        """Take ``transition``. :raises Refused: it is not allowed in the current state."""
        self.check(transition)
        old = self.state
        self.state = TABLE[(old, transition)]
        if self.on_change is not None:
            self.on_change(old, self.state, transition)
        return self.state


class StopLatch:
    """Counts stop requests: 1 = stop gracefully, 2 or more = quick stop now (uvicorn's policy).

    Signal handlers only increment the count; the loop reads it once per cycle.
    """

    #: SIGHUP too: the terminal of a foreground agc-run went away (an ssh session dropped); its
    #: default action would end the process without the stop ramp. Left ignored where it is
    #: (``nohup agc-run``).
    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.count = 0
        self.signals: list[str] = []

    def request(self, why: str = "request") -> None:
        self.count += 1
        self.signals.append(why)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.request(signal.Signals(signum).name)

    @contextmanager
    def captured(self) -> Iterator[StopLatch]:
        """Install handlers for :data:`SIGNALS`; restore the previous ones on exit."""
        previous: dict[int, Any] = {}
        try:
            for sig in self.SIGNALS:
                if sig == signal.SIGHUP and signal.getsignal(sig) == signal.SIG_IGN:
                    continue
                previous[sig] = signal.signal(sig, self._handler)
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
