"""Configure-time services through the ``canopen`` library: SDO with read-back, PDO map download.

Never called inside the cycle. One :class:`SdoSession` owns a canopen ``Network`` (and its
Notifier thread) on its own bus handle for bring-up and enabling, and is closed before the first
SYNC, so no thread competes with the control loop for the GIL. Every failure becomes a
:class:`HardwareError` that names the node and the object (``node 5 (drive): ...
0x6060:00 (modes of operation) ...``).
"""

from __future__ import annotations

import math
import struct
from typing import Any, Mapping

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from agc_rt.errors import CommTimeout, HardwareError, SdoAbort
from drivers.canopen import od
from drivers.canopen.pdo import PdoCodec


def _var(node: canopen.RemoteNode, index: int, subindex: int) -> Any:
    obj = node.object_dictionary[index]
    return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[subindex]


class SdoSession:
    """SDO access to the layout's nodes. ``nodes``: name -> (node id, object dictionary)."""

    def __init__(self, bus: can.BusABC, nodes: Mapping[str, tuple[int, canopen.ObjectDictionary]],
                 timeout: float) -> None:
        self.bus = bus
        self.network = canopen.Network(bus)
        # the Notifier thread checks for stop once per cycle: keep close() quick
        self.network.NOTIFIER_CYCLE = 0.02
        self.names: dict[int, str] = {}
        self.nodes: dict[str, canopen.RemoteNode] = {}
        for name, (node_id, dictionary) in nodes.items():
            node = canopen.RemoteNode(node_id, dictionary)
            node.sdo.RESPONSE_TIMEOUT = timeout
            node.sdo.MAX_RETRIES = 0  # a retry would hide a slow device; time-outs are clear errors
            self.network.add_node(node)
            self.nodes[name] = node
            self.names[node_id] = name
        self.timeout = timeout
        self.network.connect()

    def close(self) -> None:
        """Stop the Notifier and release the bus handle."""
        try:
            self.network.disconnect()
        except Exception:  # the Notifier may already have died with the bus; nothing to keep
            self.bus.shutdown()

    def who(self, name: str) -> str:
        return f"node {self.nodes[name].id} ({name})"

    # ---- SDO -------------------------------------------------------------------------------------
    def _call(self, name: str, index: int, subindex: int, verb: str, action: Any) -> Any:
        """Run one SDO transfer; every failure becomes an error naming node and object."""
        node = self.nodes[name]
        what = od.describe(index, subindex)
        try:
            return action()
        except SdoAbortedError as err:
            raise SdoAbort(node.id, index, subindex, err.code, f"{what} on {name} ({verb}): {err}") from err
        except SdoCommunicationError as err:
            raise CommTimeout(f"{self.who(name)}: no SDO answer {verb} {what} within "
                              f"{self.timeout * 1e3:.0f} ms ({err})") from err
        except (can.CanError, OSError) as err:
            raise HardwareError(f"{self.who(name)}: CAN error {verb} {what}: {err}") from err

    def _od_var(self, name: str, index: int, subindex: int) -> Any:
        try:
            return _var(self.nodes[name], index, subindex)
        except KeyError:
            raise HardwareError(f"{self.who(name)}: {od.describe(index, subindex)} is not in its "
                                "EDS") from None

    def read(self, name: str, index: int, subindex: int = 0) -> Any:
        """Upload one object. :raises CommTimeout, SdoAbort, HardwareError:"""
        var = self._od_var(name, index, subindex)
        sdo = self.nodes[name].sdo
        return var.decode_raw(self._call(name, index, subindex, "reading",
                                         lambda: sdo.upload(index, subindex)))

    def write(self, name: str, index: int, subindex: int, value: Any, check: bool = True) -> None:
        """Download one object and, with ``check``, read it back and compare."""
        var = self._od_var(name, index, subindex)
        try:
            data = var.encode_raw(value)
        except (ValueError, TypeError, OverflowError, struct.error) as err:
            raise HardwareError(f"{self.who(name)}: value {value!r} does not fit "
                                f"{od.describe(index, subindex)}: {err}") from err
        sdo = self.nodes[name].sdo
        self._call(name, index, subindex, f"writing {value!r} to",
                   lambda: sdo.download(index, subindex, data))
        if check:
            self.expect(name, index, subindex, value, wrote=True)

    def expect(self, name: str, index: int, subindex: int, value: Any, wrote: bool = False) -> None:
        """Read an object and require ``value``. :raises HardwareError: it holds something else."""
        got = self.read(name, index, subindex)
        same = (math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-9)
                if isinstance(got, float) or isinstance(value, float) else got == value)
        if not same:
            verb = "wrote" if wrote else "expected"
            raise HardwareError(f"{self.who(name)}: {od.describe(index, subindex)} reads back "
                                f"{_show(got)}, {verb} {_show(value)}")

    # ---- PDO maps ----------------------------------------------------------------------------------
    def configure_pdo(self, name: str, kind: str, num: int, codec: PdoCodec | None,
                      transmission: int = 1) -> None:
        """Download one PDO's COB-ID, transmission type and map (``codec`` None: disable it), then
        read the configuration back and compare. Only in PRE-OPERATIONAL."""
        node = self.nodes[name]
        maps = node.tpdo if kind == "tpdo" else node.rpdo
        comm = (od.TPDO_COMM if kind == "tpdo" else od.RPDO_COMM) + num - 1
        pdo = maps[num]
        try:
            pdo.clear()
            if codec is None:
                base = od.TPDO_BASE if kind == "tpdo" else od.RPDO_BASE
                pdo.cob_id = (base[num - 1] if num <= 4 else base[0]) + node.id
                pdo.enabled = False
                pdo.trans_type = None
            else:
                for f in codec.fields:
                    if pdo.add_variable(f.index, f.subindex) is None:
                        raise HardwareError(f"{self.who(name)}: {od.describe(f.index, f.subindex)} "
                                            "cannot be mapped")
                pdo.cob_id = codec.cob_id
                pdo.trans_type = transmission
                pdo.enabled = True
            pdo.save()
        except SdoAbortedError as err:
            raise SdoAbort(node.id, comm, 0, err.code,
                           f"{od.describe(comm)} on {name}: {err}") from err
        except SdoCommunicationError as err:
            raise CommTimeout(f"{self.who(name)}: no SDO answer configuring "
                              f"{od.describe(comm)} ({err})") from err
        if codec is None:
            self.expect_pdo_disabled(name, kind, num)
            return
        cob = self.read(name, comm, 1)
        if cob & 0x7FF != codec.cob_id or cob & od.PDO_INVALID:
            raise HardwareError(f"{self.who(name)}: {od.describe(comm, 1)} reads back 0x{cob:08X}, "
                                f"wrote 0x{codec.cob_id:03X} (valid)")
        self.expect(name, comm, 2, transmission, wrote=True)
        mapping = comm + (od.TPDO_MAP - od.TPDO_COMM)
        self.expect(name, mapping, 0, len(codec.fields), wrote=True)
        for i, f in enumerate(codec.fields, start=1):
            self.expect(name, mapping, i, f.entry, wrote=True)

    def expect_pdo_disabled(self, name: str, kind: str, num: int) -> None:
        comm = (od.TPDO_COMM if kind == "tpdo" else od.RPDO_COMM) + num - 1
        cob = self.read(name, comm, 1)
        if not cob & od.PDO_INVALID:
            raise HardwareError(f"{self.who(name)}: {od.describe(comm, 1)} reads back 0x{cob:08X}; "
                                "this PDO should be disabled (bit 31 set)")

    def pdo_numbers(self, name: str, kind: str) -> list[int]:
        maps = self.nodes[name].tpdo if kind == "tpdo" else self.nodes[name].rpdo
        return sorted(maps.map) if maps.map else []


def _show(v: Any) -> str:
    return f"0x{v:X} ({v})" if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 9 else repr(v)
