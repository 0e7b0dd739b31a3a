"""The Protocols that the loop is written against. Fakes and sims never need to inherit.

The hardware contract is :class:`Hardware` plus small optional capabilities, each its own
runtime-checkable Protocol (:class:`SyncSource`, :class:`FaultResettable`, :class:`EventSource`);
a part that has one says so by having its methods, and callers ask ``isinstance(hw, SyncSource)``
once, never ``hasattr``. A frame tap is handed to the hardware factory at construction
(:data:`FrameTap`), and sinks that record frames are :class:`FrameSink`.
"""

from __future__ import annotations

import math
import os
from typing import (Any, Callable, Generic, Mapping, NamedTuple, Protocol, Sequence, TypeVar,
                    runtime_checkable)

from agc_rt.types import Command, CycleRecord, Measurement, Reference, SyncEvent, Tick

#: ``tap(t, can_id, data, is_tx, stamp, flags)``: called for every CAN frame the hardware sends
#: or receives; ``t`` the cycle's log time, ``stamp`` [s, Unix epoch] the frame's own time (the
#: interface's receive timestamp, or the send time), ``flags`` :data:`FRAME_EXTENDED` |
#: :data:`FRAME_REMOTE` | :data:`FRAME_ERROR`
FrameTap = Callable[[float, int, bytes, bool, float, int], None]
FRAME_EXTENDED, FRAME_REMOTE, FRAME_ERROR = 1, 2, 4  #: frame flags


class Hardware(Protocol):
    """Lifecycle as in ros2_control: configure -> activate -> (read/write)* -> deactivate -> close."""

    def configure(self) -> None:
        """Bring communication up; ``read`` is allowed afterwards.

        :raises HardwareError: a device did not answer or answered wrongly.
        """

    def activate(self) -> None:
        """Enable the drive; ``write`` is allowed afterwards."""

    def read(self, tick: Tick) -> Measurement:
        """Return the newest sample. A late or missing frame gives ``age > 0``, never an exception."""

    def write(self, cmd: Command, tick: Tick) -> None:
        """Send the speed command (applied by the drive at the next SYNC)."""

    def deactivate(self) -> None:
        """Quick stop and disable the drive; ``read`` still allowed."""

    def close(self) -> None:
        """Release the bus or the simulation."""


S = TypeVar("S")


class Step(NamedTuple, Generic[S]):
    """What a controller update returns."""

    state: S  #: the controller's next memory
    command: Command  #: unshaped command
    diag: Mapping[str, float]  #: internals for logging and plots (a fixed key set per controller)


class Controller(Protocol[S]):
    """Immutable parameters only; all memory is in the state record ``S``."""

    #: the keys of ``Step.diag``, in a fixed order (the log schema is built from them)
    diag_fields: tuple[str, ...]

    def reset(self, meas: Measurement, ref: Reference) -> S:
        """Initial state for a bumpless start at ``meas``."""

    def update(self, state: S, meas: Measurement, ref: Reference, dt: float) -> Step[S]:
        """One control step. Pure: no clock, no I/O. Never raises for numeric reasons."""


@runtime_checkable
class Retunable(Protocol[S]):
    """A controller that can take over the state of the same law with other parameters."""

    def retuned(self, old: Any, state: S) -> S:
        """``old``'s ``state`` made consistent with this controller's parameters, so that its
        first command continues ``old``'s (e.g. an integral rescaled to a new integral gain)."""


@runtime_checkable
class ReportsEvents(Protocol):
    """A controller whose state changes are worth an event (a feature switching itself off)."""

    def events(self, old: Any, new: Any) -> Sequence[tuple[str, str]]:
        """``(kind, message)`` for each change from state ``old`` to ``new`` (usually none)."""


class ReferenceSource(Protocol):
    def __call__(self, t: float) -> Reference: ...


@runtime_checkable
class SyncSource(Protocol):
    """Hardware that produces (or observes) a kernel-timed SYNC (``loop.pacer: hardware``)."""

    def wait_sync(self, timeout: float) -> SyncEvent | None:
        """Block until the next SYNC; None if none came within ``timeout`` [s]."""


@runtime_checkable
class FaultResettable(Protocol):
    """Hardware whose drive can be asked to leave FAULT (CiA 402 fault reset)."""

    def request_fault_reset(self) -> None:
        """Ask for the fault reset; the drive leaves FAULT cycles later, or not at all."""


@runtime_checkable
class EventSource(Protocol):
    """Hardware that notes what it saw (EMCY, controller errors, failed sends) for the log."""

    def drain_events(self) -> list[tuple[float, str]]:
        """The ``(t, text)`` noted since the last call, oldest first (empty: nothing new)."""


@runtime_checkable
class LinkReporter(Protocol):
    """Hardware that counts and measures its link (frames, SYNC period and latency)."""

    def link_report(self) -> dict[str, Any]:
        """JSON-ready figures of the run so far (the run summary's ``link``)."""


@runtime_checkable
class InstantBus(Protocol):
    """A bus handle whose peer answers every frame before ``send()`` returns (the simulated mill
    in lockstep): with ``never_waits`` an empty receive queue means no frame is coming."""

    never_waits: bool


class Pacer(Protocol):
    dt: float  #: [s] the nominal period
    overruns: int  #: ticks that skipped one or more periods
    missed: int  #: periods skipped in total

    def start(self) -> Tick: ...

    def next(self) -> Tick:
        """Wait for the next cycle and return its tick."""


class CycleSink(Protocol):
    def put(self, rec: CycleRecord) -> None:
        """O(1), never blocks; drops and counts when full."""

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        """A low-rate event (lifecycle, trip, EMCY, overrun)."""

    def close(self) -> None: ...


@runtime_checkable
class FileSink(Protocol):
    """A sink that writes a file (the MCAP log): its path, for the operator and the journal."""

    path: os.PathLike[str]  #: the (first part's) file


@runtime_checkable
class FrameSink(Protocol):
    """A sink that also records CAN frames (the MCAP log's ``/agc/can``)."""

    def put_frame(self, t: float, can_id: int, data: bytes, is_tx: bool,
                  stamp: float = math.nan, flags: int = 0) -> None:
        """O(1), never blocks, like :meth:`CycleSink.put` (arguments as :data:`FrameTap`)."""
