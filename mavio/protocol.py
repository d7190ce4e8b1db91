"""The MAVLink vocabulary: every MAVLink number mintraj sends or reads, by its name.

Values come from pymavlink (the ``common`` and ``ardupilotmega`` dialects, generated from
the MAVLink XML), never typed in by hand: each class below is one of pymavlink's enums,
cut to the entries mintraj uses, and keeps pymavlink's entry names without the enum's
prefix (``MavResult.DENIED`` is ``MAV_RESULT_DENIED``; tests/mavio/test_protocol.py checks
every member against pymavlink's tables). Three things that are not MAVLink enums live
here too, because both ends of a link must agree on them: PX4's and ArduCopter's
``custom_mode`` numbers (packing and names), the SET_POSITION_TARGET ``type_mask`` masks
mintraj streams with, and the few fixed numbers of the FTP sub-protocol the SITL answers.
No other module of mintraj writes a MAVLink number (tests/mavio/test_protocol.py greps).
"""

from __future__ import annotations

import enum

from pymavlink import mavutil as _mavutil  # after mavio/__init__ set MAVLINK20
from pymavlink.dialects.v20 import ardupilotmega as _m


class MavCmd(enum.IntEnum):
    """MAV_CMD: the commands of COMMAND_LONG / COMMAND_INT and mission items."""
    NAV_WAYPOINT = _m.MAV_CMD_NAV_WAYPOINT
    NAV_LOITER_TIME = _m.MAV_CMD_NAV_LOITER_TIME
    NAV_RETURN_TO_LAUNCH = _m.MAV_CMD_NAV_RETURN_TO_LAUNCH
    NAV_LAND = _m.MAV_CMD_NAV_LAND
    NAV_TAKEOFF = _m.MAV_CMD_NAV_TAKEOFF
    DO_SET_MODE = _m.MAV_CMD_DO_SET_MODE
    DO_CHANGE_SPEED = _m.MAV_CMD_DO_CHANGE_SPEED
    DO_SET_HOME = _m.MAV_CMD_DO_SET_HOME
    DO_REPOSITION = _m.MAV_CMD_DO_REPOSITION
    MISSION_START = _m.MAV_CMD_MISSION_START
    COMPONENT_ARM_DISARM = _m.MAV_CMD_COMPONENT_ARM_DISARM
    GET_HOME_POSITION = _m.MAV_CMD_GET_HOME_POSITION
    SET_MESSAGE_INTERVAL = _m.MAV_CMD_SET_MESSAGE_INTERVAL
    REQUEST_MESSAGE = _m.MAV_CMD_REQUEST_MESSAGE
    REQUEST_AUTOPILOT_CAPABILITIES = _m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    USER_1 = _m.MAV_CMD_USER_1


#: COMPONENT_ARM_DISARM param2 that forces arming or disarming past the checks (PX4 and
#: ArduPilot both: MAVLink common.xml, MAV_CMD_COMPONENT_ARM_DISARM).
ARM_DISARM_FORCE = 21196


class MavResult(enum.IntEnum):
    """MAV_RESULT: a COMMAND_ACK's answer."""
    ACCEPTED = _m.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = _m.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = _m.MAV_RESULT_DENIED
    UNSUPPORTED = _m.MAV_RESULT_UNSUPPORTED
    FAILED = _m.MAV_RESULT_FAILED
    IN_PROGRESS = _m.MAV_RESULT_IN_PROGRESS
    COMMAND_LONG_ONLY = _m.MAV_RESULT_COMMAND_LONG_ONLY
    COMMAND_INT_ONLY = _m.MAV_RESULT_COMMAND_INT_ONLY


class MavFrame(enum.IntEnum):
    """MAV_FRAME: the coordinate frame of a setpoint, command or mission item."""
    GLOBAL = _m.MAV_FRAME_GLOBAL
    LOCAL_NED = _m.MAV_FRAME_LOCAL_NED
    MISSION = _m.MAV_FRAME_MISSION
    GLOBAL_RELATIVE_ALT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    LOCAL_ENU = _m.MAV_FRAME_LOCAL_ENU
    GLOBAL_INT = _m.MAV_FRAME_GLOBAL_INT
    GLOBAL_RELATIVE_ALT_INT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    LOCAL_OFFSET_NED = _m.MAV_FRAME_LOCAL_OFFSET_NED
    BODY_NED = _m.MAV_FRAME_BODY_NED
    BODY_OFFSET_NED = _m.MAV_FRAME_BODY_OFFSET_NED
    GLOBAL_TERRAIN_ALT = _m.MAV_FRAME_GLOBAL_TERRAIN_ALT
    GLOBAL_TERRAIN_ALT_INT = _m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT


#: Frames whose x, y are latitude and longitude (degrees, or degrees * 1e7 in *_INT).
GLOBAL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_INT,
                           MavFrame.GLOBAL_RELATIVE_ALT_INT, MavFrame.GLOBAL_TERRAIN_ALT,
                           MavFrame.GLOBAL_TERRAIN_ALT_INT})
#: Global frames whose z is the altitude above home.
RELATIVE_ALT_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})


class MavMissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT: a MISSION_ACK's answer."""
    ACCEPTED = _m.MAV_MISSION_ACCEPTED
    ERROR = _m.MAV_MISSION_ERROR
    UNSUPPORTED_FRAME = _m.MAV_MISSION_UNSUPPORTED_FRAME
    UNSUPPORTED = _m.MAV_MISSION_UNSUPPORTED
    NO_SPACE = _m.MAV_MISSION_NO_SPACE
    INVALID = _m.MAV_MISSION_INVALID
    INVALID_PARAM1 = _m.MAV_MISSION_INVALID_PARAM1
    INVALID_PARAM2 = _m.MAV_MISSION_INVALID_PARAM2
    INVALID_PARAM3 = _m.MAV_MISSION_INVALID_PARAM3
    INVALID_PARAM4 = _m.MAV_MISSION_INVALID_PARAM4
    INVALID_PARAM5_X = _m.MAV_MISSION_INVALID_PARAM5_X
    INVALID_PARAM6_Y = _m.MAV_MISSION_INVALID_PARAM6_Y
    INVALID_PARAM7 = _m.MAV_MISSION_INVALID_PARAM7
    INVALID_SEQUENCE = _m.MAV_MISSION_INVALID_SEQUENCE
    DENIED = _m.MAV_MISSION_DENIED
    OPERATION_CANCELLED = _m.MAV_MISSION_OPERATION_CANCELLED


class MavMissionType(enum.IntEnum):
    """MAV_MISSION_TYPE: which plan a mission message is about."""
    MISSION = _m.MAV_MISSION_TYPE_MISSION
    FENCE = _m.MAV_MISSION_TYPE_FENCE
    RALLY = _m.MAV_MISSION_TYPE_RALLY
    ALL = _m.MAV_MISSION_TYPE_ALL


class MissionState(enum.IntEnum):
    """MISSION_STATE: MISSION_CURRENT.mission_state."""
    UNKNOWN = _m.MISSION_STATE_UNKNOWN
    NO_MISSION = _m.MISSION_STATE_NO_MISSION
    NOT_STARTED = _m.MISSION_STATE_NOT_STARTED
    ACTIVE = _m.MISSION_STATE_ACTIVE
    PAUSED = _m.MISSION_STATE_PAUSED
    COMPLETE = _m.MISSION_STATE_COMPLETE


class MavAutopilot(enum.IntEnum):
    """MAV_AUTOPILOT: HEARTBEAT.autopilot."""
    GENERIC = _m.MAV_AUTOPILOT_GENERIC
    ARDUPILOTMEGA = _m.MAV_AUTOPILOT_ARDUPILOTMEGA
    INVALID = _m.MAV_AUTOPILOT_INVALID
    PX4 = _m.MAV_AUTOPILOT_PX4


class MavType(enum.IntEnum):
    """MAV_TYPE: HEARTBEAT.type."""
    GENERIC = _m.MAV_TYPE_GENERIC
    QUADROTOR = _m.MAV_TYPE_QUADROTOR
    HELICOPTER = _m.MAV_TYPE_HELICOPTER
    GCS = _m.MAV_TYPE_GCS
    GIMBAL = _m.MAV_TYPE_GIMBAL
    CAMERA = _m.MAV_TYPE_CAMERA
    ONBOARD_CONTROLLER = _m.MAV_TYPE_ONBOARD_CONTROLLER


class MavState(enum.IntEnum):
    """MAV_STATE: HEARTBEAT.system_status."""
    UNINIT = _m.MAV_STATE_UNINIT
    BOOT = _m.MAV_STATE_BOOT
    STANDBY = _m.MAV_STATE_STANDBY
    ACTIVE = _m.MAV_STATE_ACTIVE
    CRITICAL = _m.MAV_STATE_CRITICAL


class MavModeFlag(enum.IntFlag):
    """MAV_MODE_FLAG: the bits of HEARTBEAT.base_mode."""
    CUSTOM_MODE_ENABLED = _m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    TEST_ENABLED = _m.MAV_MODE_FLAG_TEST_ENABLED
    AUTO_ENABLED = _m.MAV_MODE_FLAG_AUTO_ENABLED
    GUIDED_ENABLED = _m.MAV_MODE_FLAG_GUIDED_ENABLED
    STABILIZE_ENABLED = _m.MAV_MODE_FLAG_STABILIZE_ENABLED
    HIL_ENABLED = _m.MAV_MODE_FLAG_HIL_ENABLED
    MANUAL_INPUT_ENABLED = _m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    SAFETY_ARMED = _m.MAV_MODE_FLAG_SAFETY_ARMED


#: base_mode of a heartbeat that names no mode (a ground station's, a companion's).
NO_MODE_FLAGS = MavModeFlag(0)
#: custom_mode of a heartbeat that names no mode.
NO_CUSTOM_MODE = 0


class MavLandedState(enum.IntEnum):
    """MAV_LANDED_STATE: EXTENDED_SYS_STATE.landed_state."""
    UNDEFINED = _m.MAV_LANDED_STATE_UNDEFINED
    ON_GROUND = _m.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = _m.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = _m.MAV_LANDED_STATE_TAKEOFF
    LANDING = _m.MAV_LANDED_STATE_LANDING


class MavVtolState(enum.IntEnum):
    """MAV_VTOL_STATE: EXTENDED_SYS_STATE.vtol_state."""
    UNDEFINED = _m.MAV_VTOL_STATE_UNDEFINED
    MC = _m.MAV_VTOL_STATE_MC


class MavSeverity(enum.IntEnum):
    """MAV_SEVERITY: STATUSTEXT.severity (0 most severe)."""
    EMERGENCY = _m.MAV_SEVERITY_EMERGENCY
    ALERT = _m.MAV_SEVERITY_ALERT
    CRITICAL = _m.MAV_SEVERITY_CRITICAL
    ERROR = _m.MAV_SEVERITY_ERROR
    WARNING = _m.MAV_SEVERITY_WARNING
    NOTICE = _m.MAV_SEVERITY_NOTICE
    INFO = _m.MAV_SEVERITY_INFO
    DEBUG = _m.MAV_SEVERITY_DEBUG


class MavParamType(enum.IntEnum):
    """MAV_PARAM_TYPE: PARAM_VALUE / PARAM_SET .param_type."""
    UINT8 = _m.MAV_PARAM_TYPE_UINT8
    INT8 = _m.MAV_PARAM_TYPE_INT8
    UINT16 = _m.MAV_PARAM_TYPE_UINT16
    INT16 = _m.MAV_PARAM_TYPE_INT16
    UINT32 = _m.MAV_PARAM_TYPE_UINT32
    INT32 = _m.MAV_PARAM_TYPE_INT32
    REAL32 = _m.MAV_PARAM_TYPE_REAL32


class MavProtocolCapability(enum.IntFlag):
    """MAV_PROTOCOL_CAPABILITY: AUTOPILOT_VERSION.capabilities."""
    MISSION_INT = _m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    COMMAND_INT = _m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    PARAM_ENCODE_BYTEWISE = _m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    SET_POSITION_TARGET_LOCAL_NED = _m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    MAVLINK2 = _m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    PARAM_ENCODE_C_CAST = _m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


class MavSysStatusSensor(enum.IntFlag):
    """MAV_SYS_STATUS_SENSOR: SYS_STATUS.onboard_control_sensors_*."""
    GYRO_3D = _m.MAV_SYS_STATUS_SENSOR_3D_GYRO
    ACCEL_3D = _m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    MAG_3D = _m.MAV_SYS_STATUS_SENSOR_3D_MAG
    ABSOLUTE_PRESSURE = _m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    GPS = _m.MAV_SYS_STATUS_SENSOR_GPS
    MOTOR_OUTPUTS = _m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    GEOFENCE = _m.MAV_SYS_STATUS_GEOFENCE
    AHRS = _m.MAV_SYS_STATUS_AHRS
    PREARM_CHECK = _m.MAV_SYS_STATUS_PREARM_CHECK


class GpsFixType(enum.IntEnum):
    """GPS_FIX_TYPE: GPS_RAW_INT.fix_type."""
    NO_GPS = _m.GPS_FIX_TYPE_NO_GPS
    NO_FIX = _m.GPS_FIX_TYPE_NO_FIX
    FIX_3D = _m.GPS_FIX_TYPE_3D_FIX


class MavComponent(enum.IntEnum):
    """MAV_COMPONENT: component ids mintraj sends from or listens to."""
    ALL = _m.MAV_COMP_ID_ALL
    AUTOPILOT1 = _m.MAV_COMP_ID_AUTOPILOT1
    MISSIONPLANNER = _m.MAV_COMP_ID_MISSIONPLANNER
    ONBOARD_COMPUTER = _m.MAV_COMP_ID_ONBOARD_COMPUTER
    CAMERA = _m.MAV_COMP_ID_CAMERA
    GIMBAL = _m.MAV_COMP_ID_GIMBAL


#: A message's target_system / target_component that means "everyone".
BROADCAST = 0


def enum_name(kind: type[enum.IntEnum], value: int, unknown_prefix: str = "") -> str:
    """The member's name, or ``unknown_prefix`` + the number for a value the enum lacks."""
    try:
        return kind(value).name
    except ValueError:
        return f"{unknown_prefix}{value}"


def entry_name(table: str, value: int | None) -> str:
    """pymavlink's name of ``value`` in its enum ``table`` (any entry, not only those
    above): ("MAV_TYPE", 18) -> "MAV_TYPE_ONBOARD_CONTROLLER"; "MAV_TYPE 99" if none."""
    entry = _m.enums[table].get(value) if value is not None else None
    return str(entry.name) if entry is not None else f"{table} {value}"


def message_id(name: str) -> int:
    """The message id of ``name`` ("LOCAL_POSITION_NED" -> 32), from pymavlink."""
    value = getattr(_m, "MAVLINK_MSG_ID_" + name, None)
    if value is None:
        raise KeyError(f"no MAVLink message named {name!r}")
    return int(value)


def message_name(msg_id: int) -> str | None:
    """The name of message ``msg_id``, None if the dialect has no such message."""
    cls = _m.mavlink_map.get(int(msg_id))
    return None if cls is None else str(cls.msgname)


# ---- SET_POSITION_TARGET_LOCAL_NED.type_mask -------------------------------------------

class PositionTargetIgnore(enum.IntFlag):
    """POSITION_TARGET_TYPEMASK: a set bit means *ignore* that field.

    ``FORCE_SET`` is not an ignore bit: set, it makes the vehicle read afx..afz as a force;
    mintraj never sets it.
    """

    X = _m.POSITION_TARGET_TYPEMASK_X_IGNORE
    Y = _m.POSITION_TARGET_TYPEMASK_Y_IGNORE
    Z = _m.POSITION_TARGET_TYPEMASK_Z_IGNORE
    VX = _m.POSITION_TARGET_TYPEMASK_VX_IGNORE
    VY = _m.POSITION_TARGET_TYPEMASK_VY_IGNORE
    VZ = _m.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    AX = _m.POSITION_TARGET_TYPEMASK_AX_IGNORE
    AY = _m.POSITION_TARGET_TYPEMASK_AY_IGNORE
    AZ = _m.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    FORCE_SET = _m.POSITION_TARGET_TYPEMASK_FORCE_SET
    YAW = _m.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    YAW_RATE = _m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


_I = PositionTargetIgnore
IGNORE_POSITION = _I.X | _I.Y | _I.Z
IGNORE_VELOCITY = _I.VX | _I.VY | _I.VZ
IGNORE_ACCELERATION = _I.AX | _I.AY | _I.AZ
#: Streaming a plan: position, velocity, acceleration feed-forward, yaw and yaw rate
#: all used, so nothing is ignored.
MASK_TRAJECTORY = PositionTargetIgnore(0)
#: Holding a point: position and yaw only (0x9F8, the mask MAVSDK's set_position_ned
#: sends: MAVSDK offboard_impl.cpp).
MASK_POSITION_YAW = IGNORE_VELOCITY | IGNORE_ACCELERATION | _I.YAW_RATE


# ---- PX4 custom modes ----------------------------------------------------------------
# custom_mode = (main << 16) | (sub << 24): PX4 px4_custom_mode.h; names and numbers are
# pymavlink's (mavutil.PX4_CUSTOM_*), and the packing is checked against pymavlink's own
# decoder, mavutil.interpret_px4_mode (tests/mavio/test_protocol.py).

class Px4MainMode(enum.IntEnum):
    MANUAL = _mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL
    ALTCTL = _mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL
    POSCTL = _mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
    AUTO = _mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
    ACRO = _mavutil.PX4_CUSTOM_MAIN_MODE_ACRO
    OFFBOARD = _mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
    STABILIZED = _mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED
    RATTITUDE = _mavutil.PX4_CUSTOM_MAIN_MODE_RATTITUDE


class Px4AutoMode(enum.IntEnum):
    """The sub modes of PX4's AUTO main mode."""
    READY = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY
    TAKEOFF = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF
    LOITER = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
    MISSION = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION
    RTL = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL
    LAND = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND
    RTGS = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTGS
    FOLLOW_TARGET = _mavutil.PX4_CUSTOM_SUB_MODE_AUTO_FOLLOW_TARGET
    PRECLAND = 9  # px4_custom_mode.h PX4_CUSTOM_SUB_MODE_AUTO_PRECLAND; not in pymavlink


#: The sub mode of a main mode that has none (every one but AUTO).
PX4_SUB_MODE_NONE = 0
_MAIN_SHIFT, _SUB_SHIFT, _BYTE = 16, 24, 0xFF


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode of a main mode and (for AUTO) its sub mode."""
    return (int(main) << _MAIN_SHIFT) | (int(sub) << _SUB_SHIFT)


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode."""
    return (int(custom_mode) >> _MAIN_SHIFT) & _BYTE, (int(custom_mode) >> _SUB_SHIFT) & _BYTE


class Px4Mode(enum.IntEnum):
    """The PX4 custom modes mintraj commands or meets, packed."""
    MANUAL = px4_custom_mode(Px4MainMode.MANUAL)
    ALTCTL = px4_custom_mode(Px4MainMode.ALTCTL)
    POSCTL = px4_custom_mode(Px4MainMode.POSCTL)
    OFFBOARD = px4_custom_mode(Px4MainMode.OFFBOARD)
    STABILIZED = px4_custom_mode(Px4MainMode.STABILIZED)
    TAKEOFF = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.TAKEOFF)
    HOLD = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.LOITER)  # AUTO.LOITER
    MISSION = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.MISSION)
    RTL = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.RTL)
    LAND = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.LAND)


def px4_mode_name(custom_mode: int) -> str:
    """"OFFBOARD", "AUTO.LOITER", ...; "MAIN9" / "AUTO.SUB12" for numbers PX4 lacks."""
    main, sub = px4_main_sub(custom_mode)
    name = enum_name(Px4MainMode, main, "MAIN")
    if main == Px4MainMode.AUTO:
        name += "." + enum_name(Px4AutoMode, sub, "SUB")
    return name


def px4_same_mode(a: int, b: int) -> bool:
    """PX4 modes compare by main mode and, for AUTO, sub mode; other bits are unused."""
    (ma, sa), (mb, sb) = px4_main_sub(a), px4_main_sub(b)
    return ma == mb and (ma != Px4MainMode.AUTO or sa == sb)


# ---- ArduCopter modes ----------------------------------------------------------------

class CopterMode(enum.IntEnum):
    """ArduCopter's custom_mode (ardupilotmega.xml COPTER_MODE; ArduCopter mode.h)."""
    STABILIZE = _m.COPTER_MODE_STABILIZE
    ACRO = _m.COPTER_MODE_ACRO
    ALT_HOLD = _m.COPTER_MODE_ALT_HOLD
    AUTO = _m.COPTER_MODE_AUTO
    GUIDED = _m.COPTER_MODE_GUIDED
    LOITER = _m.COPTER_MODE_LOITER
    RTL = _m.COPTER_MODE_RTL
    CIRCLE = _m.COPTER_MODE_CIRCLE
    LAND = _m.COPTER_MODE_LAND
    DRIFT = _m.COPTER_MODE_DRIFT
    SPORT = _m.COPTER_MODE_SPORT
    AUTOTUNE = _m.COPTER_MODE_AUTOTUNE
    POSHOLD = _m.COPTER_MODE_POSHOLD
    BRAKE = _m.COPTER_MODE_BRAKE
    THROW = _m.COPTER_MODE_THROW
    GUIDED_NOGPS = _m.COPTER_MODE_GUIDED_NOGPS
    SMART_RTL = _m.COPTER_MODE_SMART_RTL


#: base_mode bits ArduCopter sets in its heartbeat beside CUSTOM_MODE_ENABLED.
ARDUCOPTER_BASE_MODE = (MavModeFlag.AUTO_ENABLED | MavModeFlag.GUIDED_ENABLED
                        | MavModeFlag.STABILIZE_ENABLED)


def copter_mode_name(custom_mode: int) -> str:
    return enum_name(CopterMode, custom_mode, "MODE")


def set_mode_params(ardupilot: bool, custom_mode: int) -> tuple[float, ...]:
    """MAV_CMD_DO_SET_MODE's params for ``custom_mode``: PX4 takes (flags, main, sub),
    ArduPilot (flags, mode number), as MAVSDK and MAVProxy send them."""
    flags = float(MavModeFlag.CUSTOM_MODE_ENABLED)
    if ardupilot:
        return (flags, float(custom_mode))
    main, sub = px4_main_sub(custom_mode)
    return (flags, float(main), float(sub))


# ---- MAVLink FTP (FILE_TRANSFER_PROTOCOL payload; mavlink.io/en/services/ftp.html) ------

class FtpOpcode(enum.IntEnum):
    ACK = 128
    NAK = 129


class FtpError(enum.IntEnum):
    FAIL = 1
    UNKNOWN_COMMAND = 9


#: Payload header: seq_number u16, session u8, opcode u8, size u8, req_opcode u8,
#: burst_complete u8, padding u8, offset u32; then data from byte 12.
FTP_HEADER = "<HBBBBBB"
FTP_DATA_OFFSET = 12
FTP_PAYLOAD_LEN = 251
