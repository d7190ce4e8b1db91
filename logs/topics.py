"""Every topic of a mintraj flight log and its schema, defined once.

The recorder writes these topics and the replay reads them; nothing else names a topic.
All channels use JSON message encoding with a JSON Schema (``jsonschema``), so a file
opens in Foxglove as is. Where a Foxglove well-known schema fits, the schema carries its
exact name (``foxglove.PoseInFrame`` ...) and its field names, so Foxglove's panels
recognise it; the field names follow the schema definitions published in
foxglove/foxglove-sdk ``schemas/jsonschema/*.json`` (fields we never fill, such as
``message_id`` and ``lineage``, are left out of our copies: they are optional there).

Frames: one tree on ``/tf`` (``foxglove.FrameTransforms``), and every message that
places something in space names its frame (``frame_id``)::

    world (ENU: x east, y north, z up; the Z-up frame Foxglove's 3-D panel expects)
    └── local_ned   the vehicle's local NED (x north, y east, z down, m): telemetry, setpoints
        ├── plan_ned    the plan's NED: local_ned = plan_ned + the origin offset the ground
        │               station measured (it flies the plan from where the vehicle stands)
        └── body_frd    the vehicle body (x forward, y right, z down), moving with each pose

world -> local_ned is a half turn (NED to ENU) and local_ned -> plan_ned a translation;
both are static (timestamp 0). local_ned -> body_frd follows LOCAL_POSITION_NED and
ATTITUDE.

Times: every message's own ``timestamp`` (``{sec, nsec}``) is the vehicle's time (its
``time_boot_ms`` clock), the same as the MCAP publish_time; the MCAP log_time is the
recording host's clock. Numbers that are NaN or infinite are written as ``null``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from mavio.protocol import MavSeverity

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

FRAME_WORLD_ENU = "world"
FRAME_LOCAL_NED = "local_ned"
FRAME_PLAN_NED = "plan_ned"
FRAME_BODY_FRD = "body_frd"
FRAMES = (FRAME_WORLD_ENU, FRAME_LOCAL_NED, FRAME_PLAN_NED, FRAME_BODY_FRD)

# MCAP metadata record names and the plan attachment.
METADATA_SETUP = "setup"
METADATA_PLANNER = "planner"
METADATA_RECORDER = "recorder"
PLAN_ATTACHMENT_NAME = "plan.json"
PLAN_MEDIA_TYPE = "application/json"
PROFILE = ""  # no MCAP profile: plain JSON channels


def _time(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
        },
    }


def _vector3(title: str = "foxglove.Vector3") -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {k: {"type": "number"} for k in "xyz"},
        "required": ["x", "y", "z"],
    }


def _quaternion() -> dict[str, Any]:
    return {
        "title": "foxglove.Quaternion",
        "type": "object",
        "properties": {k: {"type": "number"} for k in "xyzw"},
        "required": ["x", "y", "z", "w"],
    }


def _pose() -> dict[str, Any]:
    return {
        "title": "foxglove.Pose",
        "type": "object",
        "properties": {"position": _vector3(), "orientation": _quaternion()},
        "required": ["position", "orientation"],
    }


# One JSON type per field, no type lists such as ["number", "null"]: Foxglove's JSON
# Schema reader takes "type" as one of boolean, string, number, integer, object (with
# "properties") or array (with "items" of one of those) and refuses the channel otherwise
# (foxglove/studio packages/mcap-support/src/parseJsonSchema.ts). A number may still be
# null in a message (NaN written as null); the descriptions say so.
def _triple(unit: str, frame: str = "NED") -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": 3,
        "maxItems": 3,
        "description": f"{frame}, {unit}; null where not a number",
    }


def _num(description: str) -> dict[str, Any]:
    return {"type": "number", "description": f"{description}; null where not a number"}


def _int(description: str) -> dict[str, Any]:
    return {"type": "integer", "description": description}


def _object(title: str, description: str, properties: dict[str, Any],
            framed: bool = False) -> dict[str, Any]:
    """A mintraj message: vehicle ``timestamp``, and ``frame_id`` when ``framed``."""
    if framed:
        properties = {"frame_id": {"type": "string", "description": "the frame of its "
                                   "vectors (a frame on /tf)"}, **properties}
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {"timestamp": _time("vehicle time"), **properties},
        "required": ["timestamp", *properties],
    }


@dataclass(frozen=True)
class Topic:
    """One channel: its topic name, schema name and JSON Schema (as a dict)."""

    name: str
    schema_name: str
    schema: dict[str, Any]

    @property
    def schema_bytes(self) -> bytes:
        return json.dumps(self.schema, sort_keys=True).encode()


POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of pose"),
        "frame_id": {"type": "string"},
        "pose": _pose(),
    },
    "required": ["timestamp", "frame_id", "pose"],
}

POSES_IN_FRAME = {
    "title": "foxglove.PosesInFrame",
    "description": "An array of timestamped poses for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of pose"),
        "frame_id": {"type": "string"},
        "poses": {"type": "array", "items": _pose()},
    },
    "required": ["timestamp", "frame_id", "poses"],
}

FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of transform"),
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _vector3(),
        "rotation": _quaternion(),
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

# foxglove.LogLevel: UNKNOWN 0, DEBUG 1, INFO 2, WARNING 3, ERROR 4, FATAL 5.
LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
# STATUSTEXT's MAV_SEVERITY as a foxglove.Log level
SEVERITY_TO_LOG_LEVEL: dict[int, int] = {
    MavSeverity.EMERGENCY: LOG_LEVELS["fatal"], MavSeverity.ALERT: LOG_LEVELS["fatal"],
    MavSeverity.CRITICAL: LOG_LEVELS["fatal"], MavSeverity.ERROR: LOG_LEVELS["error"],
    MavSeverity.WARNING: LOG_LEVELS["warning"], MavSeverity.NOTICE: LOG_LEVELS["info"],
    MavSeverity.INFO: LOG_LEVELS["info"], MavSeverity.DEBUG: LOG_LEVELS["debug"]}

LOG = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of log message"),
        "level": {"title": "foxglove.LogLevel", "type": "integer", "minimum": 0, "maximum": 5},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

FRAME_TRANSFORMS = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM}},
    "required": ["transforms"],
}


def _color() -> dict[str, Any]:
    return {"title": "foxglove.Color", "type": "object",
            "properties": {k: {"type": "number"} for k in "rgba"}, "required": list("rgba")}


def _primitive(title: str, fields: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object",
            "properties": {"pose": _pose(), **fields, "color": _color()},
            "required": ["pose", *fields, "color"]}


_NUMBER = {"type": "number"}
_DURATION = {"type": "object", "title": "duration",
             "properties": {"sec": {"type": "integer"},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
# foxglove.SceneUpdate with the primitives mintraj draws (triangles and models left out:
# optional there). Enums (LinePrimitive.type, SceneEntityDeletion.type) as integers.
SCENE_ENTITY = {
    "title": "foxglove.SceneEntity",
    "description": "A visual element in a 3D scene",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of the entity"),
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": {
            "title": "foxglove.KeyValuePair", "type": "object",
            "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
        "arrows": {"type": "array", "items": _primitive("foxglove.ArrowPrimitive", {
            "shaft_length": _NUMBER, "shaft_diameter": _NUMBER, "head_length": _NUMBER,
            "head_diameter": _NUMBER})},
        "cubes": {"type": "array", "items": _primitive("foxglove.CubePrimitive", {
            "size": _vector3()})},
        "spheres": {"type": "array", "items": _primitive("foxglove.SpherePrimitive", {
            "size": _vector3()})},
        "cylinders": {"type": "array", "items": _primitive("foxglove.CylinderPrimitive", {
            "size": _vector3(), "bottom_scale": _NUMBER, "top_scale": _NUMBER})},
        "lines": {"type": "array", "items": _primitive("foxglove.LinePrimitive", {
            "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
            "thickness": _NUMBER, "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": {
                "title": "foxglove.Point3", "type": "object",
                "properties": {k: _NUMBER for k in "xyz"}, "required": list("xyz")}},
            "colors": {"type": "array", "items": _color()},
            "indices": {"type": "array", "items": {"type": "integer"}}})},
        "texts": {"type": "array", "items": _primitive("foxglove.TextPrimitive", {
            "billboard": {"type": "boolean"}, "font_size": _NUMBER,
            "scale_invariant": {"type": "boolean"}, "text": {"type": "string"}})},
    },
    "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata",
                 "arrows", "cubes", "spheres", "cylinders", "lines", "texts"],
}
SCENE_UPDATE = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {
            "title": "foxglove.SceneEntityDeletion", "type": "object",
            "properties": {"timestamp": _time("Only entities earlier than this are deleted"),
                           "type": {"type": "integer", "description": "0 MATCHING_ID, 1 ALL"},
                           "id": {"type": "string"}}}},
        "entities": {"type": "array", "items": SCENE_ENTITY},
    },
    "required": ["deletions", "entities"],
}

TF = Topic("/tf", "foxglove.FrameTransforms", FRAME_TRANSFORMS)
PLAN_PATH = Topic("/plan/path", "foxglove.PosesInFrame", POSES_IN_FRAME)
SCENE_PLAN = Topic("/scene/plan", "foxglove.SceneUpdate", SCENE_UPDATE)
SCENE_VEHICLE = Topic("/scene/vehicle", "foxglove.SceneUpdate", SCENE_UPDATE)
SCENE_TRAIL = Topic("/scene/trail", "foxglove.SceneUpdate", SCENE_UPDATE)
VEHICLE_POSE = Topic("/vehicle/pose", "foxglove.PoseInFrame", POSE_IN_FRAME)
EVENTS = Topic("/events", "foxglove.Log", LOG)

PLAN_REFERENCE = Topic("/plan/reference", "mintraj.PlanReference", _object(
    "mintraj.PlanReference",
    "A sample of the plan as the ground station used it: plan time and the reference",
    {
        "t_plan_s": _num("time since the start of the plan, s"),
        "position_ned_m": _triple("m"),
        "velocity_ned_m_s": _triple("m/s"),
        "accel_ned_m_s2": _triple("m/s^2"),
        "yaw_rad": _num("heading, rad, 0 = north"),
        "lead_s": _num("how early the setpoint carrying this sample was sent, s; the "
                       "record's timestamp is when it is due (gcs.latency)"),
    }, framed=True))

SETPOINT = Topic("/setpoint", "mintraj.SetPositionTargetLocalNed", _object(
    "mintraj.SetPositionTargetLocalNed",
    "SET_POSITION_TARGET_LOCAL_NED exactly as on the wire (MAVLink field names and units); "
    "sequence is the MAVLink packet sequence number",
    {
        "direction": {"type": "string", "enum": ["tx", "rx"],
                      "description": "tx: sent by the recording side; rx: received"},
        "sequence": _int("MAVLink packet sequence, 0-255"),
        "system_id": _int("sender system id"),
        "component_id": _int("sender component id"),
        "time_boot_ms": _int("sender's time_boot_ms field"),
        "target_system": _int("target system"),
        "target_component": _int("target component"),
        "coordinate_frame": _int("MAV_FRAME"),
        "type_mask": _int("POSITION_TARGET_TYPEMASK: a set bit means ignore that field"),
        **{k: _num(u) for k, u in (
            ("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
            ("afx", "m/s^2"), ("afy", "m/s^2"), ("afz", "m/s^2"), ("yaw", "rad"),
            ("yaw_rate", "rad/s"))},
    }, framed=True))

LOCAL_POSITION = Topic("/vehicle/local_position", "mintraj.LocalPositionNed", _object(
    "mintraj.LocalPositionNed",
    "LOCAL_POSITION_NED as received: vehicle position and velocity, local NED",
    {
        "time_boot_ms": _int("vehicle time_boot_ms"),
        "position_ned_m": _triple("m"),
        "velocity_ned_m_s": _triple("m/s"),
    }, framed=True))

ATTITUDE = Topic("/vehicle/attitude", "mintraj.Attitude", _object(
    "mintraj.Attitude",
    "ATTITUDE as received: body FRD relative to NED, Euler ZYX",
    {
        "time_boot_ms": _int("vehicle time_boot_ms"),
        "roll_rad": _num("rad"), "pitch_rad": _num("rad"), "yaw_rad": _num("rad"),
        "rollspeed_rad_s": _num("rad/s"), "pitchspeed_rad_s": _num("rad/s"),
        "yawspeed_rad_s": _num("rad/s"),
    }, framed=True))

MODE = Topic("/vehicle/mode", "mintraj.ModeChange", _object(
    "mintraj.ModeChange",
    "The vehicle's flight mode and arming state, written when either changes",
    {
        "mode": {"type": "string", "description": "mode name, e.g. OFFBOARD"},
        "armed": {"type": "boolean"},
        "text": {"type": "string", "description": "mode and arming state as one string"},
        "base_mode": _int("HEARTBEAT base_mode"),
        "custom_mode": _int("HEARTBEAT custom_mode"),
        "autopilot": _int("MAV_AUTOPILOT"),
    }))

TRACKING_ERROR = Topic("/tracking_error", "mintraj.TrackingError", _object(
    "mintraj.TrackingError",
    "Vehicle position minus plan reference, as the ground station computed it live",
    {"error_ned_m": _triple("m"), "error_norm_m": _num("m")}, framed=True))

TRUTH = Topic("/sitl/truth", "mintraj.GroundTruth", _object(
    "mintraj.GroundTruth",
    "The simulator's true vehicle state (only when the SITL records)",
    {
        "position_ned_m": _triple("m"),
        "velocity_ned_m_s": _triple("m/s"),
        "attitude_rpy_rad": _triple("rad", "roll, pitch, yaw"),
        "angular_rate_frd_rad_s": {"type": "array", "items": {"type": "number"},
                                   "description": "body FRD, rad/s; null when not given"},
        "extra": {"type": "object", "properties": {},
                  "additionalProperties": {"type": "number"},
                  "description": "further named values (numbers), SI units"},
    }, framed=True))

MAVLINK_RAW = Topic("/mavlink/raw", "mintraj.MavlinkFrame", _object(
    "mintraj.MavlinkFrame",
    "One MAVLink frame as it went over the link, both directions",
    {
        "direction": {"type": "string", "enum": ["tx", "rx"],
                      "description": "tx: sent by the recording side; rx: received"},
        "msgid": _int("MAVLink message id"),
        "name": {"type": "string", "description": "message name"},
        "data_base64": {"type": "string", "contentEncoding": "base64",
                        "description": "the frame's bytes, base64"},
    }))

PHASE = Topic("/flight/phase", "mintraj.FlightPhase", _object(
    "mintraj.FlightPhase",
    "The flight procedure entering a phase (connect, arm, climb, settle, stream, mission, "
    "hold, land, done, abort); written when it changes",
    {"phase": {"type": "string", "description": "phase name"},
     "detail": {"type": "string", "description": "what it waits for or does"}}))

ALL_TOPICS: tuple[Topic, ...] = (
    TF, PLAN_PATH, SCENE_PLAN, SCENE_VEHICLE, SCENE_TRAIL, PLAN_REFERENCE, SETPOINT,
    LOCAL_POSITION, VEHICLE_POSE, ATTITUDE, MODE, TRACKING_ERROR, PHASE, TRUTH, EVENTS,
    MAVLINK_RAW,
)
WELL_KNOWN_SCHEMAS = {t.name: t.schema_name for t in ALL_TOPICS
                      if t.schema_name.startswith("foxglove.")}

# NED -> ENU: (n, e, d) maps to (e, n, -d), a half turn about (1, 1, 0)/sqrt(2).
NED_IN_ENU_QUATERNION_XYZW = (0.7071067811865476, 0.7071067811865476, 0.0, 0.0)
