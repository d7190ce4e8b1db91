"""JSON text for the recorder's channels, written by hand for speed: floats as their
shortest repr and NaN or infinities as null, vectors, quaternions, stamps."""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pymavlink import mavutil

from logs import topics as T
from mavio.protocol import MavModeFlag
from planner.plan import json_safe

_F32X11 = struct.Struct("<11f")
_F32X6 = struct.Struct("<6f")


def n(value: Any) -> str:
    """A float as JSON: shortest repr, or null for NaN and infinities."""
    v = float(value)
    return repr(v) if v - v == 0.0 else "null"


SETPOINT_FIELDS = '"x":%r,"y":%r,"z":%r,"vx":%r,"vy":%r,"vz":%r,"afx":%r,"afy":%r,' \
    '"afz":%r,"yaw":%r,"yaw_rate":%r'
LOCAL_FIELDS = '"position_ned_m":[%r,%r,%r],"velocity_ned_m_s":[%r,%r,%r]'
ATTITUDE_FIELDS = '"roll_rad":%r,"pitch_rad":%r,"yaw_rad":%r,"rollspeed_rad_s":%r,' \
    '"pitchspeed_rad_s":%r,"yawspeed_rad_s":%r'


def floats_json(template: str, values: tuple[float, ...]) -> str:
    """``template % values`` with NaN and infinities as null; values are Python floats.

    One formatting call for the whole message; the per-value check runs only when the sum
    says some value is not finite (float32 values cannot overflow a sum of a dozen).
    """
    total = sum(values)
    if total - total == 0.0:
        return template % values
    return template.replace("%r", "%s") % tuple(n(v) for v in values)


def v3(values: Sequence[float] | np.ndarray) -> str:
    a, b, c = values
    return f"[{n(a)},{n(b)},{n(c)}]"


def stamp(ns: int) -> str:
    sec, nsec = divmod(max(0, ns), 1_000_000_000)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


def quaternion_xyzw(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Body FRD orientation in NED from ZYX Euler angles (rad)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def q_json(q: Sequence[float]) -> str:
    x, y, z, w = (n(c) for c in q)
    return f'{{"x":{x},"y":{y},"z":{z},"w":{w}}}'


def metadata_strings(values: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata is str -> str: strings stay, everything else becomes JSON."""
    out = {}
    for key, value in values.items():
        out[str(key)] = value if isinstance(value, str) else json.dumps(
            json_safe(value), sort_keys=True)
    return out


# ---- the decoded MAVLink channels ---------------------------------------------------------
def setpoint(m: Any, stamp: str, direction: str) -> str:
    """/setpoint: SET_POSITION_TARGET_LOCAL_NED as sent (float32 on the wire: recorded as
    the values sent, not the sender's float64)."""
    values = _F32X11.unpack(_F32X11.pack(m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy,
                                         m.afz, m.yaw, m.yaw_rate))
    return (f'{{"timestamp":{stamp},"frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"direction":"{direction}","sequence":{m.get_seq()},'
            f'"system_id":{m.get_srcSystem()},'
            f'"component_id":{m.get_srcComponent()},"time_boot_ms":{int(m.time_boot_ms)},'
            f'"target_system":{int(m.target_system)},'
            f'"target_component":{int(m.target_component)},'
            f'"coordinate_frame":{int(m.coordinate_frame)},"type_mask":{int(m.type_mask)},'
            + floats_json(SETPOINT_FIELDS, values) + "}")


def local_position(m: Any, stamp: str) -> tuple[str, tuple[float, float, float] | None]:
    """/vehicle/local_position, and the float32 position (None when not a number)."""
    values = _F32X6.unpack(_F32X6.pack(m.x, m.y, m.z, m.vx, m.vy, m.vz))
    body = (f'{{"timestamp":{stamp},"frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"time_boot_ms":{int(m.time_boot_ms)},'
            + floats_json(LOCAL_FIELDS, values) + "}")
    total = sum(values[:3])
    return body, (values[0], values[1], values[2]) if total - total == 0.0 else None


def point(x: float, y: float, z: float) -> str:
    return f'{{"x":{x!r},"y":{y!r},"z":{z!r}}}'


def pose(stamp: str, position: str, orientation: str) -> str:
    """/vehicle/pose: foxglove.PoseInFrame in the local NED frame."""
    return (f'{{"timestamp":{stamp},"frame_id":"{T.FRAME_LOCAL_NED}","pose":{{"position":'
            f'{position},"orientation":{orientation}}}}}')


def body_transform(stamp: str, position: str, rotation: str) -> str:
    """/tf: local NED -> body FRD where the vehicle is."""
    return (f'{{"transforms":[{{"timestamp":{stamp},"parent_frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"child_frame_id":"{T.FRAME_BODY_FRD}","translation":{position},'
            f'"rotation":{rotation}}}]}}')


def attitude(m: Any, stamp: str) -> tuple[str, str | None]:
    """/vehicle/attitude, and the orientation as a quaternion (None when not a number)."""
    values = _F32X6.unpack(_F32X6.pack(m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed,
                                       m.yawspeed))
    r, p, y = values[:3]
    q = q_json(quaternion_xyzw(r, p, y)) if math.isfinite(r + p + y) else None
    return (f'{{"timestamp":{stamp},"frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"time_boot_ms":{int(m.time_boot_ms)},'
            + floats_json(ATTITUDE_FIELDS, values) + "}"), q


# ---- the plan, the frames, the truth ------------------------------------------------------
_IDENTITY_Q = '{"x":0.0,"y":0.0,"z":0.0,"w":1.0}'
TRUTH_KEYS = {"vehicle_time_s", "time_s", "position_ned_m", "velocity_ned_m_s",
              "attitude_rpy_rad", "euler_rad", "angular_rate_frd_rad_s", "body_rates_rad_s"}


def poses(positions_ned_m: np.ndarray, yaws_rad: np.ndarray) -> str:
    """The plan's path as foxglove poses, level, heading along yaw."""
    return ",".join(
        f'{{"position":{{"x":{n(p[0])},"y":{n(p[1])},"z":{n(p[2])}}},'
        f'"orientation":{q_json(quaternion_xyzw(0.0, 0.0, float(yaw)))}}}'
        for p, yaw in zip(positions_ned_m, yaws_rad, strict=True))


def static_frames(offset_ned_m: tuple[float, float, float] | None) -> str:
    """``/tf`` world -> local_ned, and local_ned -> plan_ned once the offset is known."""
    x, y, z, w = T.NED_IN_ENU_QUATERNION_XYZW
    zero = stamp(0)
    transforms = [
        f'{{"timestamp":{zero},"parent_frame_id":"{T.FRAME_WORLD_ENU}",'
        f'"child_frame_id":"{T.FRAME_LOCAL_NED}","translation":{{"x":0.0,"y":0.0,'
        f'"z":0.0}},"rotation":{{"x":{x!r},"y":{y!r},"z":{z!r},"w":{w!r}}}}}']
    if offset_ned_m is not None:
        dn, de, dd = offset_ned_m
        transforms.append(
            f'{{"timestamp":{zero},"parent_frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"child_frame_id":"{T.FRAME_PLAN_NED}","translation":{{"x":{n(dn)},'
            f'"y":{n(de)},"z":{n(dd)}}},"rotation":{_IDENTITY_Q}}}')
    return f'{{"transforms":[{",".join(transforms)}]}}'


def truth(at: str, position_ned_m: Sequence[float], velocity_ned_m_s: Sequence[float],
          attitude_rpy_rad: Sequence[float], angular_rate_frd_rad_s: Sequence[float] | None,
          extra: Mapping[str, float]) -> str:
    """/sitl/truth: the simulator's true state."""
    rate = "null" if angular_rate_frd_rad_s is None else v3(angular_rate_frd_rad_s)
    more = ",".join(f"{json.dumps(str(k))}:{n(v)}" for k, v in extra.items())
    return (f'{{"timestamp":{at},"frame_id":"{T.FRAME_LOCAL_NED}",'
            f'"position_ned_m":{v3(position_ned_m)},'
            f'"velocity_ned_m_s":{v3(velocity_ned_m_s)},'
            f'"attitude_rpy_rad":{v3(attitude_rpy_rad)},'
            f'"angular_rate_frd_rad_s":{rate},"extra":{{{more}}}}}')


def first_of(sample: Mapping[str, Any]) -> Any:
    """``first(*keys)``: the value of the first of ``keys`` the sample has (else KeyError)."""
    def first(*keys: str) -> Any:
        for key in keys:
            if key in sample:
                return sample[key]
        raise KeyError(f"truth sample lacks {' or '.join(keys)}; has {', '.join(sample)}")

    return first


def truth_extra(sample: Mapping[str, Any]) -> dict[str, float]:
    """Every number, flag or sequence of numbers of a truth sample beyond the state
    (sequences as ``name_0``, ``name_1`` ...); strings left out."""
    extra: dict[str, float] = {}
    for key, value in sample.items():
        if key in TRUTH_KEYS or isinstance(value, str):
            continue
        if isinstance(value, bool | int | float | np.generic):
            extra[key] = float(value)
        elif isinstance(value, list | tuple | np.ndarray):
            for i, v in enumerate(value):
                if isinstance(v, bool | int | float | np.generic):
                    extra[f"{key}_{i}"] = float(v)
    return extra


def mode_change(m: Any, at: str, key: tuple[int, int]) -> str:
    """/vehicle/mode: a heartbeat's mode (pymavlink's name for it) and arming, on change."""
    mode = mavutil.mode_string_v10(m)
    armed = bool(key[0] & MavModeFlag.SAFETY_ARMED)
    text = f"{mode} {'armed' if armed else 'disarmed'}"
    return (f'{{"timestamp":{at},"mode":{json.dumps(mode)},'
            f'"armed":{"true" if armed else "false"},"text":{json.dumps(text)},'
            f'"base_mode":{key[0]},"custom_mode":{key[1]},"autopilot":{int(m.autopilot)}}}')
