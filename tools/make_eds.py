"""Write the EDS files of the mill's CANopen devices (drivers/eds/*.eds) from one table.

The files are committed; this script is how they were made. Re-run it after changing a device
and check the result with ``dcfchk`` (lely dcf-tools) and ``tests/unit/test_eds.py``::

    python tools/make_eds.py            # rewrites drivers/eds/
    python tools/make_eds.py --check    # exit 1 if the committed files differ

Object types: 7 VAR, 8 ARRAY, 9 RECORD. Data types (CiA 301): 2 I8, 3 I16, 4 I32, 5 U8, 6 U16,
7 U32, 8 REAL32.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

EDS_DIR = Path(__file__).resolve().parent.parent / "drivers" / "eds"

I8, I16, I32, U8, U16, U32, REAL32 = 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8


@dataclass
class Var:
    name: str
    dtype: int
    access: str = "rw"
    default: str = "0"
    pdo: bool = False


@dataclass
class Obj:
    index: int
    name: str
    kind: int  #: 7 VAR, 8 ARRAY, 9 RECORD
    var: Var | None = None  #: for VAR
    subs: dict[int, Var] = field(default_factory=dict)  #: for ARRAY/RECORD (sub 0 included)


def var(index: int, name: str, dtype: int, access: str = "rw", default: str = "0",
        pdo: bool = False) -> Obj:
    return Obj(index, name, 7, Var(name, dtype, access, default, pdo))


def array(index: int, name: str, entries: list[Var], kind: int = 8) -> Obj:
    subs = {0: Var("Highest sub-index supported", U8, "ro", str(len(entries)))}
    subs.update({i + 1: e for i, e in enumerate(entries)})
    return Obj(index, name, kind, subs=subs)


def record(index: int, name: str, entries: dict[int, Var]) -> Obj:
    subs = {0: Var("Highest sub-index supported", U8, "ro", str(max(entries)))}
    subs.update(entries)
    return Obj(index, name, 9, subs=subs)


# ---- objects every device has -----------------------------------------------------------------
def communication(device_type: str, product: int, name: str, n_rpdo: int, n_tpdo: int,
                  rpdo_maps: list[list[str]], tpdo_maps: list[list[str]],
                  consumer_heartbeat: bool) -> list[Obj]:
    objs = [
        var(0x1000, "Device type", U32, "ro", device_type),
        var(0x1001, "Error register", U8, "ro", "0", pdo=True),
        var(0x1005, "COB-ID SYNC", U32, "rw", "0x00000080"),
        var(0x1006, "Communication cycle period", U32, "rw", "0"),
        var(0x1007, "Synchronous window length", U32, "rw", "0"),
        var(0x1014, "COB-ID EMCY", U32, "rw", "$NODEID+0x80"),
        var(0x1017, "Producer heartbeat time", U16, "rw", "0"),
        record(0x1018, "Identity object", {
            1: Var("Vendor-ID", U32, "ro", "0x00000000"),
            2: Var("Product code", U32, "ro", f"0x{product:08X}"),
            3: Var("Revision number", U32, "ro", "0x00010000"),
            4: Var("Serial number", U32, "ro", "0x00000001"),
        }),
        array(0x1029, "Error behavior", [Var("Communication error", U8, "rw", "0")]),
    ]
    if consumer_heartbeat:
        objs.append(array(0x1016, "Consumer heartbeat time",
                          [Var("Consumer heartbeat time 1", U32, "rw", "0")]))
    for i in range(n_rpdo):
        enabled = i < len(rpdo_maps)
        cob = f"$NODEID+0x{0x200 + 0x100 * i:X}" if enabled else f"$NODEID+0x{0x80000200 + 0x100 * i:X}"
        objs.append(record(0x1400 + i, f"RPDO {i + 1} communication parameter", {
            1: Var("COB-ID used by RPDO", U32, "rw", cob),
            2: Var("Transmission type", U8, "rw", "1"),
        }))
        mapping = rpdo_maps[i] if enabled else []
        objs.append(mapping_obj(0x1600 + i, f"RPDO {i + 1} mapping parameter", mapping))
    for i in range(n_tpdo):
        enabled = i < len(tpdo_maps)
        cob = f"$NODEID+0x{0x180 + 0x100 * i:X}" if enabled else f"$NODEID+0x{0x80000180 + 0x100 * i:X}"
        objs.append(record(0x1800 + i, f"TPDO {i + 1} communication parameter", {
            1: Var("COB-ID used by TPDO", U32, "rw", cob),
            2: Var("Transmission type", U8, "rw", "1"),
            3: Var("Inhibit time", U16, "rw", "0"),
            5: Var("Event timer", U16, "rw", "0"),
            6: Var("SYNC start value", U8, "rw", "0"),
        }))
        mapping = tpdo_maps[i] if enabled else []
        objs.append(mapping_obj(0x1A00 + i, f"TPDO {i + 1} mapping parameter", mapping))
    return objs


def mapping_obj(index: int, name: str, mapping: list[str]) -> Obj:
    subs = {0: Var("Number of mapped objects", U8, "rw", str(len(mapping)))}
    for i in range(8):
        subs[i + 1] = Var(f"Mapped object {i + 1}", U32, "rw",
                          mapping[i] if i < len(mapping) else "0x00000000")
    return Obj(index, name, 9, subs=subs)


# ---- the three devices ----------------------------------------------------------------------------
def drive() -> list[Obj]:
    """CiA 402 servo drive of the pump motor (velocity: 0.001 rpm, 0x60A9 = 0xFDB44700)."""
    return communication(
        "0x00020192", 0x402, "drive", 2, 2,
        rpdo_maps=[["0x60400010", "0x60FF0020"]],
        tpdo_maps=[["0x60410010", "0x606C0020", "0x60770010"]],
        consumer_heartbeat=True,
    ) + [
        var(0x2110, "External position input", I32, "ro", "0", pdo=True),
        array(0x2111, "External pressure inputs", [
            Var("Pressure input 1", I32, "ro", "0", pdo=True),
            Var("Pressure input 2", I32, "ro", "0", pdo=True),
        ]),
        var(0x603F, "Error code", U16, "ro", "0", pdo=True),
        var(0x6007, "Abort connection option code", I16, "rw", "1"),
        var(0x6040, "Controlword", U16, "rw", "0", pdo=True),
        var(0x6041, "Statusword", U16, "ro", "0", pdo=True),
        var(0x605A, "Quick stop option code", I16, "rw", "2"),
        var(0x605E, "Fault reaction option code", I16, "rw", "2"),
        var(0x6060, "Modes of operation", I8, "rw", "0", pdo=True),
        var(0x6061, "Modes of operation display", I8, "ro", "0", pdo=True),
        var(0x6064, "Position actual value", I32, "ro", "0", pdo=True),
        var(0x606C, "Velocity actual value", I32, "ro", "0", pdo=True),
        var(0x606F, "Velocity threshold", U16, "rw", "1000"),
        var(0x6076, "Motor rated torque", U32, "rw", "50000"),
        var(0x6077, "Torque actual value", I16, "ro", "0", pdo=True),
        var(0x607F, "Max profile velocity", U32, "rw", "3000000"),
        var(0x6080, "Max motor speed", U32, "rw", "3000"),
        var(0x6083, "Profile acceleration", U32, "rw", "190985932"),
        var(0x6084, "Profile deceleration", U32, "rw", "190985932"),
        var(0x6085, "Quick stop deceleration", U32, "rw", "190985932"),
        var(0x60A9, "SI unit velocity", U32, "rw", "0xFDB44700"),
        record(0x60C2, "Interpolation time period", {
            1: Var("Interpolation time period value", U8, "rw", "1"),
            2: Var("Interpolation time index", I8, "rw", "-3"),
        }),
        # CiA 402 additional velocity actual value: the drive's second encoder input, here the
        # work roll's encoder (the roll speed the eccentricity compensation needs), velocity units
        array(0x60E5, "Additional velocity actual value", [
            Var("Additional velocity actual value 1", I32, "ro", "0", pdo=True),
        ]),
        var(0x60FF, "Target velocity", I32, "rw", "0", pdo=True),
        var(0x6502, "Supported drive modes", U32, "ro", "0x00000104"),
    ]


def encoder() -> list[Obj]:
    """CiA 406 absolute linear encoder of the cylinder (position in nm, 0x6005:1 = 1 nm)."""
    return communication(
        "0x00070196", 0x406, "encoder", 0, 1, rpdo_maps=[], tpdo_maps=[["0x60040020"]],
        consumer_heartbeat=False,
    ) + [
        var(0x6000, "Operating parameters", U16, "rw", "0"),
        var(0x6004, "Position value", I32, "ro", "0", pdo=True),
        array(0x6005, "Linear encoder measuring step settings", [
            Var("Position step setting", U32, "ro", "1"),
            Var("Speed step setting", U32, "ro", "10"),
        ]),
        var(0x6503, "Alarms", U16, "ro", "0", pdo=True),
    ]


def pressure() -> list[Obj]:
    """CiA 404 analog input node with the two chamber pressure transducers (PV in Pa)."""
    two = ["Analog input 1", "Analog input 2"]
    return communication(
        "0x00020194", 0x404, "pressure", 0, 1, rpdo_maps=[],
        tpdo_maps=[["0x91300120", "0x91300220"]], consumer_heartbeat=False,
    ) + [
        array(0x6130, "AI input PV", [Var(n, REAL32, "ro", "0", pdo=True) for n in two]),
        array(0x6131, "AI physical unit PV", [Var(n, U32, "rw", "0x00220000") for n in two]),
        array(0x6132, "AI decimal digits PV", [Var(n, U8, "rw", "0") for n in two]),
        array(0x6150, "AI status", [Var(n, U8, "ro", "0", pdo=True) for n in two]),
        array(0x9130, "AI input PV integer32", [Var(n, I32, "ro", "0", pdo=True) for n in two]),
    ]


DEVICES = {
    "agc_drive.eds": ("AGC pump servo drive (CiA 402, simulated)", 0x402, drive),
    "agc_encoder.eds": ("AGC cylinder linear encoder (CiA 406, simulated)", 0x406, encoder),
    "agc_pressure.eds": ("AGC chamber pressure node (CiA 404, simulated)", 0x404, pressure),
}


# ---- EDS text ---------------------------------------------------------------------------------------
def _var_lines(section: str, v: Var) -> list[str]:
    return [f"[{section}]", f"ParameterName={v.name}", "ObjectType=0x7", f"DataType=0x{v.dtype:04X}",
            f"AccessType={v.access}", f"DefaultValue={v.default}", f"PDOMapping={int(v.pdo)}", ""]


def render(filename: str, description: str, product: int, objs: list[Obj]) -> str:
    n_rpdo = sum(1 for o in objs if 0x1400 <= o.index < 0x1600)
    n_tpdo = sum(1 for o in objs if 0x1800 <= o.index < 0x1A00)
    out = [
        "[FileInfo]", f"FileName={filename}", "FileVersion=1", "FileRevision=0", "EDSVersion=4.0",
        f"Description={description}", "CreationTime=12:00PM", "CreationDate=01-01-2026",
        "CreatedBy=agc_rt tools/make_eds.py", "ModificationTime=12:00PM",
        "ModificationDate=01-01-2026", "ModifiedBy=agc_rt tools/make_eds.py", "",
        "[DeviceInfo]", "VendorName=agc_rt", "VendorNumber=0x00000000", f"ProductName={description}",
        f"ProductNumber=0x{product:08X}", "RevisionNumber=0x00010000", "OrderCode=",
        *(f"BaudRate_{b}={int(b in (250, 500, 1000))}" for b in (10, 20, 50, 125, 250, 500, 800, 1000)),
        "SimpleBootUpMaster=0", "SimpleBootUpSlave=1", "Granularity=8",
        "DynamicChannelsSupported=0", "GroupMessaging=0", f"NrOfRXPDO={n_rpdo}",
        f"NrOfTXPDO={n_tpdo}", "LSS_Supported=0", "",
        "[DummyUsage]", *(f"Dummy000{i}=0" for i in range(1, 8)), "",
        "[Comments]", "Lines=1", f"Line1=Generated by tools/make_eds.py; see docs/can.md.", "",
    ]
    mandatory = [o for o in objs if o.index in (0x1000, 0x1001, 0x1018)]
    optional = [o for o in objs if o not in mandatory and (o.index < 0x2000 or o.index >= 0x6000)]
    manufacturer = [o for o in objs if 0x2000 <= o.index < 0x6000]
    for title, group in (("MandatoryObjects", mandatory), ("OptionalObjects", optional),
                         ("ManufacturerObjects", manufacturer)):
        out += [f"[{title}]", f"SupportedObjects={len(group)}"]
        out += [f"{i + 1}=0x{o.index:04X}" for i, o in enumerate(sorted(group, key=lambda o: o.index))]
        out.append("")
    for o in sorted(objs, key=lambda o: o.index):
        if o.kind == 7:
            assert o.var is not None
            out += _var_lines(f"{o.index:04X}", o.var)
            continue
        out += [f"[{o.index:04X}]", f"ParameterName={o.name}", f"ObjectType=0x{o.kind:X}",
                f"SubNumber={len(o.subs)}", ""]
        for sub, v in sorted(o.subs.items()):
            out += _var_lines(f"{o.index:04X}sub{sub:X}", v)
    return "\r\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    args = ap.parse_args()
    stale = []
    for filename, (description, product, make) in DEVICES.items():
        text = render(filename, description, product, make())
        path = EDS_DIR / filename
        if args.check:
            if not path.exists() or path.read_bytes() != text.encode():
                stale.append(filename)
        else:
            EDS_DIR.mkdir(parents=True, exist_ok=True)
            path.write_bytes(text.encode())
            print(f"wrote {path}")
    if stale:
        print(f"out of date: {', '.join(stale)} (run python tools/make_eds.py)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
