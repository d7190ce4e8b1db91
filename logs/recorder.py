"""FlightRecorder: one crash-safe MCAP file per flight (topics in logs/topics.py), and the
same messages to any live sinks (logs/live.py: a Foxglove WebSocket server).

Thread-safe (one lock); every MAVLink message sent and received goes to ``/mavlink/raw``
and, by its type, to the decoded topics; the plan, the frames, references, tracking error,
events and ground truth have their own calls. Times: log_time is the host's clock and
never decreases; publish_time is the vehicle's (docs/logs.md, "The recorder's contract",
has the whole contract: times, channels, frames, crash safety).
"""

from __future__ import annotations

import binascii
import contextlib
import json
import math
import os
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from logs import json_text as J
from logs import scene
from logs import topics as T
from logs.json_text import metadata_strings as _metadata_strings
from logs.json_text import n as _n
from logs.json_text import stamp as _stamp
from logs.json_text import v3 as _v3
from logs.mcap_file import McapFileWriter
from mavio.protocol import MavType
from mavio.vehicle_clock import VehicleClock
from planner.plan import Plan

__all__ = ["FlightRecorder", "MessageSink", "RecorderClosedError"]

LIBRARY = "mintraj-logs/1"
# Messages whose time_boot_ms is the sender's (ground station's) clock, not the vehicle's.
_SENDER_CLOCK = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                           "SET_ATTITUDE_TARGET"})
_IDENTITY_Q = '{"x":0.0,"y":0.0,"z":0.0,"w":1.0}'
_LATCH_STATIC_TF = "tf/static"


class MavlinkMessage(Protocol):
    """What the recorder uses of a pymavlink ``MAVLink_message``."""

    def get_type(self) -> str: ...
    def get_msgbuf(self) -> bytes | bytearray: ...
    def get_msgId(self) -> int: ...


class MessageSink(Protocol):
    """Where else the recorder's messages go (logs/live.py); ``write`` must not block."""

    def write(self, topic: T.Topic, log_time_ns: int, data: bytes, latch: str | None) -> None:
        ...


class RecorderClosedError(RuntimeError):
    """A call on a recorder after close()."""


class FlightRecorder:
    """Writes one flight to ``path`` (see the module docstring for topics and times)."""

    def __init__(self, path: str | Path | None,
                 metadata: Mapping[str, Mapping[str, Any]] | None = None,
                 *, chunk_size: int = 32 * 1024, flush_interval_s: float = 0.25,
                 compression: str = "zstd", vehicle_clock_rate: float = 1.0,
                 sinks: Sequence[MessageSink] = (), realtime: bool = False) -> None:
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression must be zstd, lz4 or none, got {compression!r}")
        if flush_interval_s <= 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        self.path = None if path is None else Path(path)
        self._sinks = tuple(sinks)
        self._realtime = realtime
        self._lock = threading.Lock()
        self._closed = False
        self._file: Any = None
        self._writer: McapFileWriter | None = None
        if self.path is not None:
            self._file = open(self.path, "wb")  # noqa: SIM115  (closed in close())
            self._writer = McapFileWriter(
                self._file, chunk_size=chunk_size,
                compression="" if compression == "none" else compression)
            self._writer.start(profile=T.PROFILE, library=LIBRARY)
        self._channels: dict[str, int] = {}

        self._flush_interval_ns = int(flush_interval_s * 1e9)
        self._wall0_ns = time.time_ns()
        self._mono0_ns = time.monotonic_ns()
        self._last_log_ns = 0
        self._last_flush_mono_ns = self._mono0_ns
        self._dirty = False
        # Vehicle seconds per host second: the SITL speed factor (1 for a real vehicle).
        self._vehicle_clock = VehicleClock(vehicle_clock_rate)
        self._attitude_q = _IDENTITY_Q
        self._modes: dict[int, tuple[int, int]] = {}
        self._packer = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
        self.message_count = 0
        self.origin_offset_ned_m: tuple[float, float, float] | None = None
        self._phase = ""
        self._trail = scene.Trail()

        self._add_metadata(T.METADATA_RECORDER, {
            "library": LIBRARY, "opened_unix_ns": str(self._wall0_ns),
            "frames": "world (ENU, Z up) > local_ned (vehicle local NED, m) > plan_ned "
                      "(the plan's NED, translated by the origin offset), body_frd",
            "times": "log_time: host wall clock ns; publish_time and timestamp: vehicle time",
        })
        for name, values in (metadata or {}).items():
            self._add_metadata(str(name), _metadata_strings(values))
        self._static_frames(self._log_time(None))
        if self._writer is not None:
            self._flush_locked(time.monotonic_ns())

        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        if self._writer is not None:
            self._flusher.start()

    # ---- context manager -----------------------------------------------------------
    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    # ---- clocks --------------------------------------------------------------------
    def _log_time(self, given_ns: int | None) -> int:
        now = self._wall0_ns + (time.monotonic_ns() - self._mono0_ns) if given_ns is None \
            else int(given_ns)
        if now < self._last_log_ns:
            now = self._last_log_ns
        self._last_log_ns = now
        return now

    def _vehicle_now(self, log_ns: int) -> int:
        if not self._vehicle_clock.known:
            return max(0, log_ns - self._wall0_ns)
        return self._vehicle_clock.now(log_ns)

    # ---- writing -------------------------------------------------------------------
    def _write(self, topic: T.Topic, log_ns: int, vehicle_ns: int, data: str,
               latch: str | None = None) -> None:
        if self._closed:
            raise RecorderClosedError(f"recorder for {self.path or 'the live view'} is closed")
        raw = data.encode()
        writer = self._writer
        if writer is not None:
            channel = self._channels.get(topic.name)
            if channel is None:
                schema_id = writer.register_schema(topic.schema_name, T.SCHEMA_ENCODING,
                                                   topic.schema_bytes)
                channel = self._channels[topic.name] = writer.register_channel(
                    topic.name, T.MESSAGE_ENCODING, schema_id)
            writer.add_message(channel, log_ns, raw, vehicle_ns)
            self._dirty = True
        for sink in self._sinks:
            sink.write(topic, log_ns, raw, latch)
        self.message_count += 1

    def _add_metadata(self, name: str, values: dict[str, str]) -> None:
        if self._writer is not None:
            self._writer.add_metadata(name, values)

    def _maybe_flush(self) -> None:
        if self._writer is None:
            return
        mono = time.monotonic_ns()
        if mono - self._last_flush_mono_ns >= self._flush_interval_ns:
            self._flush_locked(mono)

    def _flush_locked(self, mono_ns: int) -> None:
        if self._writer is None:
            return
        self._writer.flush()
        self._last_flush_mono_ns = mono_ns
        self._dirty = False

    def _flush_loop(self) -> None:
        if self._realtime:
            with contextlib.suppress(AttributeError, OSError):  # pid 0: this thread
                os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(4))
        period = self._flush_interval_ns / 1e9 / 2
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                if self._dirty:
                    self._maybe_flush()

    def flush(self) -> None:
        """Write the open chunk out now (the file then reads back up to here)."""
        with self._lock:
            if not self._closed:
                self._flush_locked(time.monotonic_ns())

    def close(self) -> None:
        """Write summary and footer and close the file. Safe to call twice."""
        self._stop.set()
        with self._lock:
            if self._closed:
                return
            self._write_scene(self._last_log_ns, self._trail.flush())
            self._closed = True
            try:
                if self._writer is not None:
                    self._writer.finish()
            finally:
                if self._file is not None:
                    self._file.close()
        if self._flusher.is_alive() and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=5)

    # ---- plan ----------------------------------------------------------------------
    def attach_plan(self, plan: Plan, *, path_step_s: float = 0.1,
                    log_time_ns: int | None = None) -> tuple[str, ...]:
        """Plan JSON as attachment, its path as ``/plan/path`` and its scene (path,
        start, goal, waypoints, obstacles) as ``/scene/plan``, both in ``plan_ned``; its
        settings as metadata. Returns notes on what the scene could not draw."""
        text = plan.to_json()
        times = np.unique(np.append(np.arange(0.0, plan.tf_s, path_step_s), plan.tf_s))
        poses = J.poses(plan.position_ned_m(times), plan.yaw_rad(times))
        settings = {
            "model": plan.model, "tf_s": plan.tf_s, "node_count": plan.node_count,
            "segment_count": len(plan.segments), "converged": plan.converged,
            "problem": plan.problem, "solver": plan.solver, "validation": plan.validation,
        }
        plan_scene, notes = scene.plan_scene(plan)
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            vehicle_ns = self._vehicle_now(log_ns)
            if self._writer is not None:
                self._writer.add_attachment(create_time=self._wall0_ns, log_time=log_ns,
                                            name=T.PLAN_ATTACHMENT_NAME,
                                            media_type=T.PLAN_MEDIA_TYPE, data=text.encode())
            self._add_metadata(T.METADATA_PLANNER, _metadata_strings(settings))
            self._write(T.PLAN_PATH, log_ns, vehicle_ns,
                        f'{{"timestamp":{_stamp(vehicle_ns)},"frame_id":"{T.FRAME_PLAN_NED}",'
                        f'"poses":[{poses}]}}', latch=T.PLAN_PATH.name)
            self._write(T.SCENE_PLAN, log_ns, vehicle_ns, plan_scene, latch=T.SCENE_PLAN.name)
            for note in notes:
                self._write_log(log_ns, vehicle_ns, T.LOG_LEVELS["warning"], f"scene: {note}",
                                "mintraj")
            self._flush_locked(time.monotonic_ns())
        return notes

    # ---- frames and phases ----------------------------------------------------------
    def _static_frames(self, log_ns: int) -> None:
        """``/tf`` world -> local_ned, and local_ned -> plan_ned once the offset is known."""
        self._write(T.TF, log_ns, 0, J.static_frames(self.origin_offset_ned_m),
                    latch=_LATCH_STATIC_TF)

    def origin_offset(self, offset_ned_m: Sequence[float],
                      log_time_ns: int | None = None) -> None:
        """The plan's place in the vehicle's frame, as the ground station measured it:
        local_ned = plan_ned + ``offset_ned_m`` (m), written to ``/tf`` (static)."""
        n, e, d = (float(v) for v in offset_ned_m)
        if not all(math.isfinite(v) for v in (n, e, d)):
            raise ValueError(f"origin offset must be three finite numbers, got {offset_ned_m}")
        with self._lock:
            self.origin_offset_ned_m = (n, e, d)
            self._static_frames(self._log_time(log_time_ns))
            self._maybe_flush()

    def phase(self, name: str, detail: str = "", vehicle_time_s: float | None = None,
              log_time_ns: int | None = None) -> None:
        """The flight procedure entering phase ``name`` (``/flight/phase``, once per change)."""
        with self._lock:
            if name == self._phase:
                return
            self._phase = name
            log_ns = self._log_time(log_time_ns)
            vns = self._vehicle_ns(vehicle_time_s, log_ns)
            self._write(T.PHASE, log_ns, vns, (
                f'{{"timestamp":{_stamp(vns)},"phase":{json.dumps(name)},'
                f'"detail":{json.dumps(detail)}}}'), latch=T.PHASE.name)
            self._maybe_flush()

    def _write_scene(self, log_ns: int, writes: list[scene.SceneWrite]) -> None:
        for topic, stamp_ns, data, latch in writes:
            self._write(topic, log_ns, stamp_ns, data, latch=latch)

    # ---- MAVLink -------------------------------------------------------------------
    def mavlink(self, msg: MavlinkMessage, direction: str, log_time_ns: int | None = None) -> None:
        """Record one MAVLink message sent ("tx") or received ("rx") by the recording side."""
        if direction != "tx" and direction != "rx":
            raise ValueError(f'direction must be "tx" or "rx", got {direction!r}')
        name = msg.get_type()
        buf = msg.get_msgbuf()
        if not buf and name != "BAD_DATA":
            buf = msg.pack(self._packer)  # type: ignore[attr-defined]
        b64 = binascii.b2a_base64(buf, newline=False).decode("ascii")
        boot_ms = None if name in _SENDER_CLOCK else getattr(msg, "time_boot_ms", None)
        msgid = msg.get_msgId()
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            if boot_ms is not None:
                vehicle_ns = int(boot_ms) * 1_000_000
                self._vehicle_clock.observe(log_ns, vehicle_ns)
            else:
                vehicle_ns = self._vehicle_now(log_ns)
            stamp = _stamp(vehicle_ns)
            self._write(T.MAVLINK_RAW, log_ns, vehicle_ns,
                        f'{{"timestamp":{stamp},"direction":"{direction}",'
                        f'"msgid":{msgid},"name":"{name}","data_base64":"{b64}"}}')
            if name == "SET_POSITION_TARGET_LOCAL_NED":
                self._setpoint(msg, log_ns, vehicle_ns, stamp, direction)
            elif name == "LOCAL_POSITION_NED":
                self._local_position(msg, log_ns, vehicle_ns, stamp)
            elif name == "ATTITUDE":
                self._attitude(msg, log_ns, vehicle_ns, stamp)
            elif name == "HEARTBEAT":
                self._heartbeat(msg, log_ns, vehicle_ns, stamp)
            elif name == "STATUSTEXT":
                self._statustext(msg, log_ns, vehicle_ns, stamp)
            self._maybe_flush()

    def _setpoint(self, m: Any, log_ns: int, vehicle_ns: int, stamp: str,
                  direction: str) -> None:
        self._write(T.SETPOINT, log_ns, vehicle_ns, J.setpoint(m, stamp, direction))

    def _local_position(self, m: Any, log_ns: int, vehicle_ns: int, stamp: str) -> None:
        body, position = J.local_position(m, stamp)
        self._write(T.LOCAL_POSITION, log_ns, vehicle_ns, body)
        if position is None:
            return  # no pose, body frame or trail point where the position is not a number
        self._write(T.VEHICLE_POSE, log_ns, vehicle_ns,
                    J.pose(stamp, J.point(*position), self._attitude_q))
        self._write(T.TF, log_ns, vehicle_ns,
                    J.body_transform(stamp, J.point(*position), self._attitude_q))
        self._write_scene(log_ns, self._trail.point(vehicle_ns, *position))

    def _attitude(self, m: Any, log_ns: int, vehicle_ns: int, stamp: str) -> None:
        body, q = J.attitude(m, stamp)
        if q is not None:
            self._attitude_q = q
        self._write(T.ATTITUDE, log_ns, vehicle_ns, body)

    def _heartbeat(self, m: Any, log_ns: int, vehicle_ns: int, stamp: str) -> None:
        if int(m.type) == MavType.GCS:
            return
        key = (int(m.base_mode), int(m.custom_mode))
        sysid = m.get_srcSystem()
        if self._modes.get(sysid) == key:
            return
        self._modes[sysid] = key
        self._write(T.MODE, log_ns, vehicle_ns, J.mode_change(m, stamp, key))

    def _statustext(self, m: Any, log_ns: int, vehicle_ns: int, stamp: str) -> None:
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
        level = T.SEVERITY_TO_LOG_LEVEL.get(int(m.severity), T.LOG_LEVELS["unknown"])
        self._write_log(log_ns, vehicle_ns, level, text.rstrip("\x00"),
                        f"vehicle {m.get_srcSystem()}")

    def _write_log(self, log_ns: int, vehicle_ns: int, level: int, text: str, name: str) -> None:
        self._write(T.EVENTS, log_ns, vehicle_ns, (
            f'{{"timestamp":{_stamp(vehicle_ns)},"level":{level},"message":{json.dumps(text)},'
            f'"name":{json.dumps(name)},"file":"","line":0}}'))

    # ---- other sources -------------------------------------------------------------
    def _vehicle_ns(self, vehicle_time_s: float | None, log_ns: int) -> int:
        if vehicle_time_s is None or not math.isfinite(vehicle_time_s):
            return self._vehicle_now(log_ns)
        return max(0, round(vehicle_time_s * 1e9))

    def reference(self, t_plan_s: float, position_ned_m: Sequence[float],
                  velocity_ned_m_s: Sequence[float], accel_ned_m_s2: Sequence[float],
                  yaw_rad: float, vehicle_time_s: float | None,
                  log_time_ns: int | None = None, lead_s: float = 0.0) -> None:
        """A plan sample as the ground station used it at ``vehicle_time_s`` (None: now).

        ``lead_s``: the sample is due that long after it: a ground station that leads
        its setpoints by the link delay sends each one early, and the log stamps it with
        the vehicle time it is meant for, so that replays align on the plan as flown.
        """
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            vns = self._vehicle_ns(vehicle_time_s, log_ns) + round(lead_s * 1e9)
            self._write(T.PLAN_REFERENCE, log_ns, vns, (
                f'{{"timestamp":{_stamp(vns)},"frame_id":"{T.FRAME_LOCAL_NED}",'
                f'"t_plan_s":{_n(t_plan_s)},'
                f'"position_ned_m":{_v3(position_ned_m)},'
                f'"velocity_ned_m_s":{_v3(velocity_ned_m_s)},'
                f'"accel_ned_m_s2":{_v3(accel_ned_m_s2)},"yaw_rad":{_n(yaw_rad)},'
                f'"lead_s":{_n(lead_s)}}}'))
            self._maybe_flush()

    def tracking_error(self, vehicle_time_s: float | None, error_ned_m: Sequence[float],
                       log_time_ns: int | None = None) -> None:
        """Vehicle position minus reference (NED, m) as computed live."""
        e = [float(v) for v in error_ned_m]
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            vns = self._vehicle_ns(vehicle_time_s, log_ns)
            self._write(T.TRACKING_ERROR, log_ns, vns, (
                f'{{"timestamp":{_stamp(vns)},"frame_id":"{T.FRAME_LOCAL_NED}",'
                f'"error_ned_m":{_v3(e)},'
                f'"error_norm_m":{_n(math.sqrt(e[0]**2 + e[1]**2 + e[2]**2))}}}'))
            self._maybe_flush()

    def event(self, level: str | int, text: str, vehicle_time_s: float | None = None,
              name: str = "mintraj", log_time_ns: int | None = None) -> None:
        """A ``foxglove.Log`` line on ``/events``; level is a LogLevel name or number."""
        if isinstance(level, str):
            if level.lower() not in T.LOG_LEVELS:
                raise ValueError(f"level must be one of {', '.join(T.LOG_LEVELS)}, got {level!r}")
            code = T.LOG_LEVELS[level.lower()]
        else:
            code = int(level)
            if not 0 <= code <= 5:
                raise ValueError(f"level must be 0..5, got {level}")
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            self._write_log(log_ns, self._vehicle_ns(vehicle_time_s, log_ns), code, text, name)
            self._maybe_flush()

    def truth(self, vehicle_time_s: float, position_ned_m: Sequence[float],
              velocity_ned_m_s: Sequence[float], attitude_rpy_rad: Sequence[float],
              angular_rate_frd_rad_s: Sequence[float] | None = None,
              extra: Mapping[str, float] | None = None, log_time_ns: int | None = None) -> None:
        """The simulator's true state at ``vehicle_time_s`` (also sets the vehicle clock)."""
        with self._lock:
            log_ns = self._log_time(log_time_ns)
            vns = self._vehicle_ns(vehicle_time_s, log_ns)
            self._vehicle_clock.observe(log_ns, vns)
            self._write(T.TRUTH, log_ns, vns, J.truth(
                _stamp(vns), position_ned_m, velocity_ned_m_s, attitude_rpy_rad,
                angular_rate_frd_rad_s, extra or {}))
            self._maybe_flush()

    def write_truth(self, sample: Mapping[str, Any], log_time_ns: int | None = None) -> None:
        """``truth()`` from a mapping (e.g. ``dataclasses.asdict`` of a SITL truth sample).

        Keys: ``vehicle_time_s`` or ``time_s``; ``position_ned_m``; ``velocity_ned_m_s``;
        ``attitude_rpy_rad`` or ``euler_rad``; optional ``angular_rate_frd_rad_s`` or
        ``body_rates_rad_s``. Every other number, flag or sequence of numbers goes into
        ``extra`` (sequences as ``name_0``, ``name_1`` ...); strings are left out.
        """
        first = J.first_of(sample)
        rates = next((sample[k] for k in ("angular_rate_frd_rad_s", "body_rates_rad_s")
                      if k in sample), None)
        extra = J.truth_extra(sample)
        self.truth(float(first("vehicle_time_s", "time_s")), first("position_ned_m"),
                   first("velocity_ned_m_s"), first("attitude_rpy_rad", "euler_rad"),
                   angular_rate_frd_rad_s=rates, extra=extra, log_time_ns=log_time_ns)
