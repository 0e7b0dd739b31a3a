"""The Protocols that the loop is written against. Fakes and sims never need to inherit."""

from __future__ import annotations

from typing import Any, Generic, Mapping, NamedTuple, Protocol, Sequence, TypeVar, runtime_checkable

from agc_rt.types import Command, CycleRecord, Measurement, Reference, Tick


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


class Pacer(Protocol):
    dt: float  #: [s] the nominal period

    def start(self) -> Tick: ...

    def next(self) -> Tick:
        """Wait for the next cycle and return its tick."""


class CycleSink(Protocol):
    def put(self, rec: CycleRecord) -> None:
        """O(1), never blocks; drops and counts when full."""

    def event(self, t: float, kind: str, message: str, **fields: object) -> None:
        """A low-rate event (lifecycle, trip, EMCY, overrun)."""

    def close(self) -> None: ...
