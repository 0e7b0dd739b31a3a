"""The simulated mill: plant physics, sensors, in-process hardware and CANopen node emulators.

:class:`SimulatedMill` (the plant behind simulated CANopen nodes on a python-can bus) is the entry
point for hardware-in-the-loop tests.
"""

from sim_backend.mill import SimulatedMill

__all__ = ["SimulatedMill"]
