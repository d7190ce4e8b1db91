"""mavio.protocol is pymavlink's vocabulary, and the only place a MAVLink number is written.

The first tests hold every member of the vocabulary against pymavlink's own tables and
decoders (an independent oracle: pymavlink is generated from the MAVLink XML). The last
walks the source of every room and of the tests and fails on a MAVLink number written by
hand outside mavio/protocol.py, naming the file, the line and what it found.
"""

from __future__ import annotations

import ast
import enum
import inspect
import re
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as pymavlink

import mavio.protocol as P

pytestmark = pytest.mark.offline

ROOT = Path(__file__).resolve().parents[2]

# Each class of mavio.protocol -> (pymavlink's enum table, the prefix of its entries, entry
# names that do not follow the prefix rule). None: the table is mavutil's constants.
TABLES: dict[str, tuple[str | None, str, dict[str, str]]] = {
    "MavCmd": ("MAV_CMD", "MAV_CMD_", {}),
    "MavResult": ("MAV_RESULT", "MAV_RESULT_", {}),
    "MavFrame": ("MAV_FRAME", "MAV_FRAME_", {}),
    "MavMissionResult": ("MAV_MISSION_RESULT", "MAV_MISSION_", {}),
    "MavMissionType": ("MAV_MISSION_TYPE", "MAV_MISSION_TYPE_", {}),
    "MissionState": ("MISSION_STATE", "MISSION_STATE_", {}),
    "MavAutopilot": ("MAV_AUTOPILOT", "MAV_AUTOPILOT_", {}),
    "MavType": ("MAV_TYPE", "MAV_TYPE_", {}),
    "MavState": ("MAV_STATE", "MAV_STATE_", {}),
    "MavModeFlag": ("MAV_MODE_FLAG", "MAV_MODE_FLAG_", {}),
    "MavLandedState": ("MAV_LANDED_STATE", "MAV_LANDED_STATE_", {}),
    "MavVtolState": ("MAV_VTOL_STATE", "MAV_VTOL_STATE_", {}),
    "MavSeverity": ("MAV_SEVERITY", "MAV_SEVERITY_", {}),
    "MavParamType": ("MAV_PARAM_TYPE", "MAV_PARAM_TYPE_", {}),
    "MavProtocolCapability": ("MAV_PROTOCOL_CAPABILITY", "MAV_PROTOCOL_CAPABILITY_", {}),
    "MavSysStatusSensor": ("MAV_SYS_STATUS_SENSOR", "MAV_SYS_STATUS_SENSOR_", {
        "GYRO_3D": "MAV_SYS_STATUS_SENSOR_3D_GYRO", "ACCEL_3D": "MAV_SYS_STATUS_SENSOR_3D_ACCEL",
        "MAG_3D": "MAV_SYS_STATUS_SENSOR_3D_MAG", "GEOFENCE": "MAV_SYS_STATUS_GEOFENCE",
        "AHRS": "MAV_SYS_STATUS_AHRS", "PREARM_CHECK": "MAV_SYS_STATUS_PREARM_CHECK"}),
    "GpsFixType": ("GPS_FIX_TYPE", "GPS_FIX_TYPE_", {"FIX_3D": "GPS_FIX_TYPE_3D_FIX"}),
    "MavComponent": ("MAV_COMPONENT", "MAV_COMP_ID_", {}),
    "PositionTargetIgnore": ("POSITION_TARGET_TYPEMASK", "POSITION_TARGET_TYPEMASK_", {
        m: f"POSITION_TARGET_TYPEMASK_{m}_IGNORE" for m in (
            "X", "Y", "Z", "VX", "VY", "VZ", "AX", "AY", "AZ", "YAW", "YAW_RATE")}),
    "CopterMode": ("COPTER_MODE", "COPTER_MODE_", {}),
    "Px4MainMode": (None, "PX4_CUSTOM_MAIN_MODE_", {}),
    "Px4AutoMode": (None, "PX4_CUSTOM_SUB_MODE_AUTO_", {}),
}
# px4_custom_mode.h has it; pymavlink's mavutil does not (checked by value below).
NOT_IN_PYMAVLINK = {("Px4AutoMode", "PRECLAND")}


def _vocabulary() -> list[type[enum.IntEnum]]:
    return [obj for obj in vars(P).values() if inspect.isclass(obj)
            and issubclass(obj, enum.IntEnum | enum.IntFlag) and obj.__module__ == P.__name__
            and obj.__name__ not in ("FtpOpcode", "FtpError", "Px4Mode")]


def test_every_enum_of_the_vocabulary_is_described_here():
    assert {cls.__name__ for cls in _vocabulary()} == set(TABLES)


@pytest.mark.parametrize("name", sorted(TABLES))
def test_each_member_is_pymavlinks_entry_of_that_name(name):
    table, prefix, renamed = TABLES[name]
    for member in getattr(P, name):
        if (name, member.name) in NOT_IN_PYMAVLINK:
            continue
        full = renamed.get(member.name, prefix + member.name)
        if table is None:
            assert getattr(mavutil, full) == member.value, full
        else:
            entry = pymavlink.enums[table].get(member.value)
            assert entry is not None and entry.name == full, (member, full)


def test_px4_modes_pack_as_pymavlinks_decoder_reads_them():
    # mavutil.interpret_px4_mode is pymavlink's own reading of a PX4 heartbeat
    names = {"HOLD": "LOITER", "ALTCTL": "ALTCTL", "STABILIZED": "STABILIZED"}
    for mode in P.Px4Mode:
        decoded = mavutil.interpret_px4_mode(P.MavModeFlag.CUSTOM_MODE_ENABLED, mode)
        assert decoded == names.get(mode.name, mode.name), mode
        assert P.px4_mode_name(mode).split(".")[-1] in (mode.name, "LOITER")
    assert P.px4_main_sub(P.Px4Mode.MISSION) == (P.Px4MainMode.AUTO, P.Px4AutoMode.MISSION)
    assert P.set_mode_params(False, P.Px4Mode.HOLD) == (
        P.MavModeFlag.CUSTOM_MODE_ENABLED, P.Px4MainMode.AUTO, P.Px4AutoMode.LOITER)
    assert P.px4_same_mode(P.Px4Mode.OFFBOARD, P.Px4Mode.OFFBOARD | 0xFFFF)
    assert not P.px4_same_mode(P.Px4Mode.HOLD, P.Px4Mode.MISSION)


def test_copter_modes_are_mavutils_arducopter_names():
    for mode in P.CopterMode:
        assert mavutil.mode_mapping_acm[mode.value] == mode.name
    assert P.copter_mode_name(99) == "MODE99"


def test_type_masks_ignore_what_they_say():
    ignore = P.PositionTargetIgnore
    assert int(P.MASK_TRAJECTORY) == 0
    # 0x9F8: MAVSDK's set_position_ned (velocity, acceleration and yaw rate ignored)
    assert P.MASK_POSITION_YAW == (ignore.VX | ignore.VY | ignore.VZ | ignore.AX | ignore.AY
                                   | ignore.AZ | ignore.YAW_RATE)
    assert not P.MASK_POSITION_YAW & (P.IGNORE_POSITION | ignore.YAW | ignore.FORCE_SET)


def test_message_ids_are_pymavlinks():
    assert P.message_id("LOCAL_POSITION_NED") == pymavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert P.message_name(pymavlink.MAVLINK_MSG_ID_HOME_POSITION) == "HOME_POSITION"
    assert P.message_name(60000) is None
    with pytest.raises(KeyError, match="NO_SUCH"):
        P.message_id("NO_SUCH")
    assert P.entry_name("MAV_TYPE", P.MavType.ONBOARD_CONTROLLER) == "MAV_TYPE_ONBOARD_CONTROLLER"
    assert P.entry_name("MAV_TYPE", 250) == "MAV_TYPE 250"


# ---- no MAVLink number outside the vocabulary ---------------------------------------------

SCANNED = ("gcs", "sitl", "mavio", "logs", "mintraj", "tests", "bench")
# the planner's own files (another engineer's room) and this file, which names what it seeks
NOT_SCANNED = ("mavio/protocol.py", "tests/mavio/test_protocol.py", "bench/planner_",
               "bench/refine_bench.py", "bench/rockit_peer.py", "tests/planner/")

ENTRIES = {e.name: v for entries in pymavlink.enums.values() for v, e in entries.items()
           if not e.name.endswith("_ENUM_END")}
# a comment may name these by their last words: "# DENIED" beside a 2 is a hand-written enum
NAMED_BY_SUFFIX = ("MAV_RESULT", "MAV_MISSION_RESULT", "MAV_CMD", "MAV_FRAME", "MAV_PARAM_TYPE",
                   "MAV_LANDED_STATE", "MAV_MODE_FLAG", "MAV_AUTOPILOT", "MAV_TYPE",
                   "POSITION_TARGET_TYPEMASK", "COPTER_MODE", "MAV_SEVERITY")
MESSAGES = {cls.msgname for cls in pymavlink.mavlink_map.values()}
SUFFIXES = {e.name[len(t) + 1:] for t in NAMED_BY_SUFFIX for e in pymavlink.enums[t].values()}
CONSTANTS = re.compile(r"^(MAV_|MAVLINK_MSG_ID_|POSITION_TARGET_TYPEMASK_|COPTER_MODE_|"
                       r"PX4_CUSTOM_|MISSION_STATE_|GPS_FIX_TYPE_)")
# fields (and keyword arguments) whose value is a MAVLink enum
ENUM_FIELDS = {"command", "result", "frame", "coordinate_frame", "type_mask", "autopilot",
               "base_mode", "custom_mode", "system_status", "landed_state", "mission_type",
               "severity", "fix_type", "mission_state", "param_type", "vtol_state", "mav_type",
               "autopilot_component"}
SUSPECT_NAME = re.compile(r"^_?(MAV|PX4_|ARDU|COPTER_|TM_|CMD_|FRAME_|LANDED_|SEV_|MISSION_)|"
                          r"(IGNORE|TYPE_MASK|MSG_ID|MESSAGE_ID|_FRAMES?$|_MODES?$|RESULT)")
# functions of the vocabulary whose arguments are MAVLink numbers
PACKERS = {"px4_custom_mode", "set_mode_params", "requested_mode", "px4_main_sub",
           "px4_mode_name", "mode_name", "same_mode", "pilot_or_safety_mode", "custom_mode"}


def _encoders() -> dict[str, tuple[list[str], set[str]]]:
    out = {}
    for cls in pymavlink.mavlink_map.values():
        name = cls.msgname.lower()
        fn = getattr(pymavlink.MAVLink, name + "_encode", None)
        if fn is not None:
            out[name] = ([p for p in inspect.signature(fn).parameters][1:],
                         set(cls.fieldenums_by_name))
            out["MAVLink_" + name + "_message"] = (list(cls.fieldnames),
                                                   set(cls.fieldenums_by_name))
    return out


ENCODERS = _encoders()


def _is_number(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return type(node.value) is int
    if isinstance(node, ast.UnaryOp):
        return _is_number(node.operand)
    if isinstance(node, ast.BinOp):
        return _is_number(node.left) and _is_number(node.right)
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return bool(node.elts) and all(_is_number(e) for e in node.elts)
    return False


def _mode_like(node: ast.AST) -> bool:
    """A number, or a name of a mode or its parts: what PX4's mode packing shifts."""
    name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")
    return _is_number(node) or any(w in name.lower() for w in ("mode", "main", "sub")) or \
        (isinstance(node, ast.Call) and _mode_like(node.func)) or \
        (isinstance(node, ast.Call) and any(_mode_like(a) for a in node.args))


def _names_enum_field(node: ast.AST) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr in ENUM_FIELDS) or \
        (isinstance(node, ast.Name) and node.id in ENUM_FIELDS)


def _answers_a_command(node: ast.AST) -> bool:
    """A call whose value is a MAV_RESULT (the tests' ``command`` helper and its kin)."""
    return isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(
        node.func, "id", "")) in ("command", "_run_command", "_command", "_set_mode", "_arm")


def _call_findings(node: ast.Call) -> list[str]:
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
    found = []
    key = name.removesuffix("_encode").removesuffix("_send")
    if key in ENCODERS and (key != name or name.startswith("MAVLink_")):
        params, enums = ENCODERS[key]
        found += [f"{name}({params[k]}=<number>)" for k, a in enumerate(node.args)
                  if k < len(params) and params[k] in enums and _is_number(a)]
        found += [f"{name}({kw.arg}=<number>)" for kw in node.keywords
                  if kw.arg in enums and _is_number(kw.value)]
    if name in ("command_long", "command_int", "_ack", "_call", "_run_command", "arrivals") and \
            node.args and _is_number(node.args[0]):
        found.append(f"{name}(<number>, ...)")
    if name == "command" and len(node.args) > 1 and _is_number(node.args[1]):
        found.append("command(conn, <number>, ...)")  # the tests' COMMAND_LONG helper
    if name in PACKERS and any(_is_number(a) for a in node.args):
        found.append(f"{name}(<number>)")
    for kw in node.keywords:
        if (kw.arg in ENUM_FIELDS or kw.arg == "srcComponent") and _is_number(kw.value) and \
                not (isinstance(kw.value, ast.Constant) and kw.value.value == 0):
            found.append(f"{name}({kw.arg}=<number>)")
    return found


def _assigned(node: ast.Assign | ast.AnnAssign) -> list[tuple[str, ast.AST]]:
    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
    value = node.value
    out: list[tuple[str, ast.AST]] = []
    for t in targets:
        if isinstance(t, ast.Name) and value is not None:
            out.append((t.id, value))
        elif isinstance(t, ast.Tuple) and isinstance(value, ast.Tuple):
            out += [(e.id, v) for e, v in zip(t.elts, value.elts, strict=False)
                    if isinstance(e, ast.Name)]
    return out


def _number_table(value: ast.AST) -> bool:
    if isinstance(value, ast.Dict):
        return any(k is not None and _is_number(k) for k in value.keys) or \
            any(_is_number(v) for v in value.values)
    return _is_number(value)


def _node_findings(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Call):
        return _call_findings(node)
    if isinstance(node, ast.Compare):
        sides = [node.left, *node.comparators]
        if any(_names_enum_field(s) or _answers_a_command(s) for s in sides) and \
                any(_is_number(s) for s in sides):
            return [f"{ast.unparse(node)[:60]}: an enum field against a number"]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitAnd | ast.BitOr | ast.RShift
                                                  | ast.LShift):
        if any(_names_enum_field(s) for s in (node.left, node.right)) and \
                any(_is_number(s) for s in (node.left, node.right)):
            return [f"{ast.unparse(node)[:60]}: an enum field's bits by number"]
        if isinstance(node.op, ast.RShift | ast.LShift) and isinstance(node.right, ast.Constant) \
                and node.right.value in (16, 24) and _mode_like(node.left):
            return [f"{ast.unparse(node)[:60]}: PX4 custom-mode packing"]
    if isinstance(node, ast.Attribute) and CONSTANTS.match(node.attr) and \
            (node.attr in ENTRIES or node.attr.startswith(("MAVLINK_MSG_ID_", "PX4_CUSTOM_"))):
        return [f"{node.attr}: pymavlink's constant, not mavio.protocol's name"]
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
        args = node.args
        pairs = list(zip(args.args[len(args.args) - len(args.defaults):], args.defaults,
                         strict=True))
        pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d]
        return [f"{a.arg}=<number> by default" for a, d in pairs
                if a.arg in ENUM_FIELDS and _is_number(d)]
    if isinstance(node, ast.Assign | ast.AnnAssign):
        return [f"{name} = {ast.unparse(value)[:50]}" for name, value in _assigned(node)
                if name.lstrip("_").isupper() and _number_table(value)
                and (SUSPECT_NAME.search(name) or _enum_entry(name, value)
                     or name.lstrip("_") in MESSAGES)]
    return []


def _enum_entry(name: str, value: ast.AST) -> str | None:
    """The pymavlink entry a constant of this name and value repeats (DENIED = 2)."""
    try:
        number = ast.literal_eval(value)
    except ValueError:
        return None
    bare = name.lstrip("_")
    return next((full for full, v in ENTRIES.items() if v == number
                 and (full == bare or full.endswith("_" + bare))), None)


def _comment_findings(source: str) -> list[tuple[int, str]]:
    found = []
    for lineno, line in enumerate(source.splitlines(), 1):
        code, hashmark, comment = line.partition("#")
        if not hashmark or not re.search(r"(?<![\w.])\d+(?![\w.])", code):
            continue
        constant = re.match(r"\s*_?[A-Z][A-Z0-9_, ]*=", code) is not None
        for word in re.findall(r"\b[A-Z][A-Z0-9_]{2,}\b", comment):
            if word in ENTRIES or (word in SUFFIXES and ("_" in word or word in (
                    "DENIED", "ACCEPTED", "UNSUPPORTED", "FAILED"))) or \
                    (constant and word in MESSAGES):
                found.append((lineno, f"a number beside the comment {word}"))
                break
    return found


def mavlink_numbers(path: Path) -> list[str]:
    """Every MAVLink number written by hand in ``path``: "file:line: what"."""
    source = path.read_text()
    rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name
    found = [(n.lineno, what) for n in ast.walk(ast.parse(source))
             for what in _node_findings(n)]
    found += _comment_findings(source)
    return [f"{rel}:{line}: {what}" for line, what in sorted(set(found))]


def _scanned_files() -> list[Path]:
    return [p for d in SCANNED for p in sorted((ROOT / d).rglob("*.py"))
            if not p.relative_to(ROOT).as_posix().startswith(NOT_SCANNED)]


def test_the_scan_finds_what_it_looks_for(tmp_path):
    # each line holds one hand-written MAVLink number of a kind the scan must catch
    sample = tmp_path / "sample.py"
    lines = ["DENIED = 2", "MAV_CMD_NAV_TAKEOFF = 22", "PX4_HOLD = (4 << 16) | (3 << 24)",
             "ok = ack.result == 2", "mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)",
             "link.command_long(176, (1.0,))", "x = mavutil.mavlink.MAV_RESULT_DENIED",
             "mav.heartbeat_encode(6, 8, 0, 0, 4)", "armed = hb.base_mode & 128",
             "assert ack.type == 0  # MAV_MISSION_ACCEPTED", "spec = Spec(mav_type=2)",
             "GLOBAL_FRAMES = {0, 3, 5}", "msg = MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)",
             "assert command(gcs, 176, 1.0, 6.0) == 0", "def beat(autopilot=12): pass",
             "SYSTEM_TIME = 2", "STAMPED = (30, 32)  # ATTITUDE, LOCAL_POSITION_NED"]
    sample.write_text("\n".join(lines) + "\n")
    found = mavlink_numbers(sample)
    assert sorted({int(f.split(":")[1]) for f in found}) == list(range(1, len(lines) + 1)), found


def test_no_mavlink_number_is_written_outside_the_vocabulary():
    found = [f for p in _scanned_files() for f in mavlink_numbers(p)]
    assert not found, "MAVLink numbers written by hand (name them from mavio.protocol):\n" + \
        "\n".join(found)
