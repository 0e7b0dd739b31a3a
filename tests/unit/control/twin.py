"""A controller that runs a fast update and its frozen readable form side by side in the closed
loop (each on its own state, the plant driven by the fast one) and notes where they part."""

from __future__ import annotations

import math
from typing import Any, Callable

from agc_rt.interfaces import Step
from agc_rt.types import Measurement, Reference


class Twin:
    def __init__(self, fast: Any, slow: Any,
                 differences: Callable[[Step[Any], Step[Any]], list[str]]) -> None:
        self.fast, self.slow, self.differences = fast, slow, differences
        self.diag_fields = fast.diag_fields
        self.cycles = 0
        self.mismatches: list[str] = []  #: the first five cycles that differ

    def reset(self, meas: Measurement, ref: Reference) -> tuple[Any, Any]:
        return self.fast.reset(meas, ref), self.slow.reset(meas, ref)

    def update(self, state: tuple[Any, Any], meas: Measurement, ref: Reference,
               dt: float) -> Step[Any]:
        f = self.fast.update(state[0], meas, ref, dt)
        s = self.slow.update(state[1], meas, ref, dt)
        self.cycles += 1
        diff = self.differences(f, s)
        if diff and len(self.mismatches) < 5:
            self.mismatches.append(f"t={meas.t:.4f}: " + "; ".join(diff[:4]))
        return Step((f.state, s.state), f.command, f.diag)


def step_differences(fast: Step[Any], slow: Step[Any], same: Callable[[Any, Any], bool],
                     state_fields: tuple[str, ...]) -> list[str]:
    """Where two steps part: the command, the diag keys and values, the named state fields."""
    out = []
    if not same(fast.command.omega, slow.command.omega):
        out.append(f"omega {fast.command.omega!r} vs {slow.command.omega!r}")
    if fast.command.enable != slow.command.enable:
        out.append("enable")
    if tuple(fast.diag) != tuple(slow.diag):
        out.append("diag keys")
    out += [f"diag {k} {fast.diag[k]!r} vs {v!r}" for k, v in slow.diag.items()
            if not same(fast.diag.get(k, math.nan), v)]
    out += [f"state {k} {getattr(fast.state, k)!r} vs {getattr(slow.state, k)!r}"
            for k in state_fields if not same(getattr(fast.state, k), getattr(slow.state, k))]
    return out
