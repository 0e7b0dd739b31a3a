"""Named CANopen objects (CiA 301, 402, 404, 406) and the pre-defined connection set.

Code says ``od.CONTROLWORD``, never a bare ``0x6040``. Reference: docs/can.md section 2.
"""

from __future__ import annotations

from typing import Final

# ---- CiA 301 communication profile --------------------------------------------------------------
DEVICE_TYPE: Final = 0x1000  #: U32; low 16 bits = device profile number
ERROR_REGISTER: Final = 0x1001  #: U8
COB_ID_SYNC: Final = 0x1005  #: U32
COMM_CYCLE_PERIOD: Final = 0x1006  #: U32 [us]
SYNC_WINDOW: Final = 0x1007  #: U32 [us]
COB_ID_EMCY: Final = 0x1014  #: U32
CONSUMER_HEARTBEAT: Final = 0x1016  #: ARRAY U32: (node_id << 16) | time_ms
PRODUCER_HEARTBEAT: Final = 0x1017  #: U16 [ms]
IDENTITY: Final = 0x1018  #: RECORD vendor, product, revision, serial
ERROR_BEHAVIOUR: Final = 0x1029  #: ARRAY U8; sub 1: 0 pre-op, 1 no change, 2 stopped
RPDO_COMM: Final = 0x1400  #: + n-1
RPDO_MAP: Final = 0x1600
TPDO_COMM: Final = 0x1800
TPDO_MAP: Final = 0x1A00

# ---- CiA 402 drive profile ------------------------------------------------------------------------
ABORT_CONNECTION_OPTION: Final = 0x6007  #: I16: 0 none, 1 fault, 2 disable voltage, 3 quick stop
ERROR_CODE: Final = 0x603F  #: U16
CONTROLWORD: Final = 0x6040  #: U16
STATUSWORD: Final = 0x6041  #: U16
QUICK_STOP_OPTION: Final = 0x605A  #: I16
FAULT_REACTION_OPTION: Final = 0x605E  #: I16
MODES_OF_OPERATION: Final = 0x6060  #: I8
MODES_OF_OPERATION_DISPLAY: Final = 0x6061  #: I8
POSITION_ACTUAL: Final = 0x6064  #: I32
VELOCITY_ACTUAL: Final = 0x606C  #: I32 [velocity units]
VELOCITY_THRESHOLD: Final = 0x606F  #: U16 [velocity units]
RATED_TORQUE: Final = 0x6076  #: U32 [mN m]
TORQUE_ACTUAL: Final = 0x6077  #: I16 [per mille of rated torque]
MAX_PROFILE_VELOCITY: Final = 0x607F  #: U32 [velocity units]
MAX_MOTOR_SPEED: Final = 0x6080  #: U32 [rpm]
PROFILE_ACCELERATION: Final = 0x6083  #: U32 [velocity units/s]
PROFILE_DECELERATION: Final = 0x6084  #: U32 [velocity units/s]
QUICK_STOP_DECELERATION: Final = 0x6085  #: U32 [velocity units/s]
SI_UNIT_VELOCITY: Final = 0x60A9  #: U32: prefix << 24 | unit << 16 | denominator << 8
INTERPOLATION_PERIOD: Final = 0x60C2  #: RECORD sub1 U8 value, sub2 I8 exponent
TARGET_VELOCITY: Final = 0x60FF  #: I32 [velocity units]
SUPPORTED_DRIVE_MODES: Final = 0x6502  #: U32 bitmask (bit 8 CSV, bit 2 PV)

# ---- CiA 406 encoder --------------------------------------------------------------------------------
ENCODER_OPERATING_PARAMETERS: Final = 0x6000
POSITION_VALUE: Final = 0x6004  #: I32 [position steps]
MEASURING_STEP: Final = 0x6005  #: ARRAY U32; sub 1 position step [nm]
ENCODER_ALARMS: Final = 0x6503  #: U16

# ---- CiA 404 analog inputs ---------------------------------------------------------------------------
AI_INPUT_PV_REAL: Final = 0x6130  #: ARRAY REAL32, process value in the physical unit
AI_PHYSICAL_UNIT: Final = 0x6131  #: ARRAY U32 (CiA 303-2 coding; Pa = 0x00220000)
AI_DECIMAL_DIGITS: Final = 0x6132  #: ARRAY U8
AI_STATUS: Final = 0x6150  #: ARRAY U8: bit 0 not valid, 1 over-range, 2 under-range
AI_INPUT_PV_I32: Final = 0x9130  #: ARRAY I32

# ---- manufacturer objects of the shipped drive EDS (a drive that carries the sensors) ----------------
EXTERNAL_POSITION: Final = 0x2110  #: I32 [nm]
EXTERNAL_PRESSURES: Final = 0x2111  #: ARRAY I32 [Pa]

#: device profile numbers (low word of 0x1000)
PROFILE_DRIVE: Final = 402
PROFILE_ANALOG_IO: Final = 404
PROFILE_ENCODER: Final = 406

# ---- pre-defined connection set (CiA 301 7.3.5) -------------------------------------------------------
NMT_COB: Final = 0x000
SYNC_COB: Final = 0x080
EMCY_BASE: Final = 0x080  #: + node id
TPDO_BASE: Final = (0x180, 0x280, 0x380, 0x480)  #: TPDO1..4 + node id
RPDO_BASE: Final = (0x200, 0x300, 0x400, 0x500)  #: RPDO1..4 + node id
SDO_TX_BASE: Final = 0x580  #: server -> client, + node id
SDO_RX_BASE: Final = 0x600  #: client -> server, + node id
HEARTBEAT_BASE: Final = 0x700  #: + node id

#: PDO COB-ID flags
PDO_INVALID: Final = 0x80000000
PDO_NO_RTR: Final = 0x40000000

NAMES: Final[dict[int, str]] = {
    DEVICE_TYPE: "device type", ERROR_REGISTER: "error register", COB_ID_SYNC: "COB-ID SYNC",
    COMM_CYCLE_PERIOD: "communication cycle period", SYNC_WINDOW: "synchronous window length",
    COB_ID_EMCY: "COB-ID EMCY", CONSUMER_HEARTBEAT: "consumer heartbeat time",
    PRODUCER_HEARTBEAT: "producer heartbeat time", IDENTITY: "identity",
    ERROR_BEHAVIOUR: "error behaviour", ABORT_CONNECTION_OPTION: "abort connection option code",
    ERROR_CODE: "error code", CONTROLWORD: "controlword", STATUSWORD: "statusword",
    QUICK_STOP_OPTION: "quick stop option code", FAULT_REACTION_OPTION: "fault reaction option code",
    MODES_OF_OPERATION: "modes of operation",
    MODES_OF_OPERATION_DISPLAY: "modes of operation display",
    POSITION_ACTUAL: "position actual value", VELOCITY_ACTUAL: "velocity actual value",
    VELOCITY_THRESHOLD: "velocity threshold", RATED_TORQUE: "motor rated torque",
    TORQUE_ACTUAL: "torque actual value", MAX_PROFILE_VELOCITY: "max profile velocity",
    MAX_MOTOR_SPEED: "max motor speed", PROFILE_ACCELERATION: "profile acceleration",
    PROFILE_DECELERATION: "profile deceleration", QUICK_STOP_DECELERATION: "quick stop deceleration",
    SI_UNIT_VELOCITY: "SI unit velocity", INTERPOLATION_PERIOD: "interpolation time period",
    TARGET_VELOCITY: "target velocity", SUPPORTED_DRIVE_MODES: "supported drive modes",
    POSITION_VALUE: "position value", MEASURING_STEP: "measuring step settings",
    ENCODER_ALARMS: "encoder alarms", AI_INPUT_PV_REAL: "AI input PV",
    AI_PHYSICAL_UNIT: "AI physical unit PV", AI_DECIMAL_DIGITS: "AI decimal digits PV",
    AI_STATUS: "AI status", AI_INPUT_PV_I32: "AI input PV (integer32)",
    EXTERNAL_POSITION: "external position input", EXTERNAL_PRESSURES: "external pressure inputs",
}


def describe(index: int, subindex: int = 0) -> str:
    """``"0x6060:00 (modes of operation)"``: how error messages name an object."""
    if RPDO_COMM <= index < RPDO_COMM + 0x200:
        name = f"RPDO {index - RPDO_COMM + 1} communication parameter"
    elif RPDO_MAP <= index < RPDO_MAP + 0x200:
        name = f"RPDO {index - RPDO_MAP + 1} mapping"
    elif TPDO_COMM <= index < TPDO_COMM + 0x200:
        name = f"TPDO {index - TPDO_COMM + 1} communication parameter"
    elif TPDO_MAP <= index < TPDO_MAP + 0x200:
        name = f"TPDO {index - TPDO_MAP + 1} mapping"
    else:
        name = NAMES.get(index, "object")
    return f"0x{index:04X}:{subindex:02X} ({name})"
