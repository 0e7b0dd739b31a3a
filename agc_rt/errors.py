"""The exception tree. Builtins are mixed into the leaves so callers can catch either.

::

    AgcError
     +-- ConfigError(ValueError)        bad YAML, key or value   -> exit 3
     +-- HardwareError                  wraps can.CanError        -> exit 3 at start-up
     |    +-- CommTimeout(TimeoutError) configure/activate/SDO time-outs
     |    +-- SdoAbort                  an SDO aborted, with its code and text
     |    +-- DriveFault                CiA 402 FAULT or EMCY during bring-up
     +-- NotBuilt(NotImplementedError)  a part of agc_rt that does not exist yet
"""

from __future__ import annotations


class AgcError(Exception):
    """Base of every error agc_rt raises on purpose."""


class ConfigError(AgcError, ValueError):
    """A configuration file, key or value is wrong. The message starts with the dotted key."""


class HardwareError(AgcError):
    """Communication with the hardware failed."""


class CommTimeout(HardwareError, TimeoutError):
    """A device did not answer in time (SDO, NMT, state change)."""


class SdoAbort(HardwareError):
    """A device aborted an SDO transfer."""

    def __init__(self, node_id: int, index: int, subindex: int, code: int, text: str = "") -> None:
        self.node_id, self.index, self.subindex, self.code = node_id, index, subindex, code
        super().__init__(
            f"node {node_id}: SDO 0x{index:04X}:{subindex} aborted with 0x{code:08X} {text}".rstrip()
        )


class DriveFault(HardwareError):
    """The drive reported FAULT or an EMCY during bring-up."""


class NotBuilt(AgcError, NotImplementedError):
    """The requested part of agc_rt has not been built yet."""
