"""The CiA 402 driver (``hardware.kind: cia402``), split by object.

* :mod:`~drivers.cia402.link`: the cyclic link (bus handle, TPDO slots, frame dispatch, counters,
  frame tap, master heartbeat);
* :mod:`~drivers.cia402.bringup`: NMT, SDO configuration with read-back, the SDO enable walk;
* :mod:`~drivers.cia402.hardware`: :class:`Cia402Hardware`, the façade behind the Hardware protocol;
* :mod:`~drivers.cia402.plugin`: the config section, the registry factory, the simulated-mill roles.

The CANopen services themselves (NMT, SDO, PDO, EMCY, heartbeat, the CiA 402 state machine) are
in :mod:`drivers.canopen`.
"""

from drivers.cia402.hardware import Cia402Hardware
from drivers.cia402.link import LinkStats
from drivers.cia402.plugin import Cia402HardwareConfig, build_hardware, parse

__all__ = ["Cia402Hardware", "Cia402HardwareConfig", "LinkStats", "build_hardware", "parse"]
