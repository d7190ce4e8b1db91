"""Synthesized flights: real pymavlink messages of a vehicle that follows a plan with a lag.

For tests, benchmarks and demonstrations while no SITL is at hand. The flight goes
through the same recorder API a ground station uses: setpoints (tx) sampled from the plan
at the stream rate, and the vehicle's LOCAL_POSITION_NED / ATTITUDE (rx) at the same rate,
HEARTBEAT at 1 Hz (POSCTL before the stream, OFFBOARD during, LOITER after).

The vehicle's position is the plan delayed by ``lag_s`` plus a constant ``offset_ned_m``
(a tracking error) and seeded Gaussian noise (``noise_m``); its velocity the delayed plan
velocity plus noise. ``origin_ned_m`` shifts setpoints and vehicle alike (where a ground
station put the plan).
Vehicle time (``time_boot_ms``) of plan start is ``boot_at_start_s``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from logs.recorder import FlightRecorder
from mavio.protocol import (
    MavAutopilot,
    MavComponent,
    MavFrame,
    MavModeFlag,
    MavState,
    MavType,
    PositionTargetIgnore,
    Px4Mode,
)
from planner.plan import Plan

# SET_POSITION_TARGET_LOCAL_NED type_mask: position + velocity + acceleration + yaw used,
# yaw rate ignored (and the force bit set, which an older ground station did: 2560).
TYPE_MASK_PVA_YAW = PositionTargetIgnore.YAW_RATE | PositionTargetIgnore.FORCE_SET
_ARMED = MavModeFlag.CUSTOM_MODE_ENABLED | MavModeFlag.SAFETY_ARMED


@dataclass(frozen=True)
class SyntheticFlight:
    """How the synthesized vehicle flies (times in s, NED metres)."""

    rate_hz: float = 50.0
    lag_s: float = 0.2
    offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_m: float = 0.0
    pre_roll_s: float = 1.0
    post_roll_s: float = 1.0
    boot_at_start_s: float = 20.0
    seed: int = 1
    # Where the ground station put the plan: setpoints and vehicle in local NED are the
    # plan shifted by this (gcs.setpoints.sample_plan's origin offset).
    origin_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TimedMessage:
    """One message of the flight: vehicle time of sending, direction and the message."""

    vehicle_time_s: float
    direction: str
    message: mavlink2.MAVLink_message


def messages(plan: Plan, flight: SyntheticFlight) -> Iterator[TimedMessage]:
    """The flight's messages in time order, packed (real MAVLink 2 bytes)."""
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    veh = mavlink2.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    rng = np.random.default_rng(flight.seed)
    dt = 1.0 / flight.rate_hz
    n_pre = round(flight.pre_roll_s / dt)
    n_plan = math.floor(plan.tf_s / dt + 1e-9) + 1
    n_post = round(flight.post_roll_s / dt)
    t_plan = np.arange(-n_pre, n_plan + n_post) * dt
    delayed = t_plan - flight.lag_s
    origin = np.asarray(flight.origin_ned_m, dtype=float)
    pos = plan.position_ned_m(delayed) + np.asarray(flight.offset_ned_m) + origin
    vel = plan.position_ned_m(delayed, 1)
    yaw = plan.yaw_rad(delayed)
    if flight.noise_m > 0:
        pos = pos + rng.normal(0.0, flight.noise_m, pos.shape)
        vel = vel + rng.normal(0.0, flight.noise_m, vel.shape)
    ref_p = plan.position_ned_m(t_plan) + origin
    ref_v = plan.position_ned_m(t_plan, 1)
    ref_a = plan.position_ned_m(t_plan, 2)
    ref_yaw = plan.yaw_rad(t_plan)
    next_heartbeat = -math.inf
    for k, tp in enumerate(t_plan):
        tv = flight.boot_at_start_s + float(tp)
        boot_ms = round(tv * 1000)
        if tv >= next_heartbeat:
            next_heartbeat = tv + 1.0
            mode = Px4Mode.POSCTL if tp < 0 else Px4Mode.OFFBOARD if tp <= plan.tf_s else \
                Px4Mode.HOLD
            hb = mavlink2.MAVLink_heartbeat_message(MavType.QUADROTOR, MavAutopilot.PX4, _ARMED,
                                                    mode, MavState.ACTIVE, 3)
            hb.pack(veh)
            yield TimedMessage(tv, "rx", hb)
        if 0.0 <= tp <= plan.tf_s:
            sp = mavlink2.MAVLink_set_position_target_local_ned_message(
                boot_ms, 1, MavComponent.AUTOPILOT1, MavFrame.LOCAL_NED, TYPE_MASK_PVA_YAW,
                *ref_p[k], *ref_v[k], *ref_a[k], float(ref_yaw[k]), 0.0)
            sp.pack(gcs)
            yield TimedMessage(tv, "tx", sp)
        lp = mavlink2.MAVLink_local_position_ned_message(boot_ms, *pos[k], *vel[k])
        lp.pack(veh)
        yield TimedMessage(tv, "rx", lp)
        att = mavlink2.MAVLink_attitude_message(boot_ms, 0.0, 0.0, float(yaw[k]), 0.0, 0.0, 0.0)
        att.pack(veh)
        yield TimedMessage(tv, "rx", att)


def record(recorder: FlightRecorder, plan: Plan, flight: SyntheticFlight,
           host_start_ns: int | None = None,
           pace: Callable[[float], None] | None = None) -> int:
    """Send the flight's messages through ``recorder`` (a logs.recorder.FlightRecorder).

    log_time is synthesized (``host_start_ns`` + vehicle time since the first message)
    unless ``pace`` is given: then ``pace(vehicle_time_s)`` is called before each message
    (to run at wall-clock speed) and the recorder stamps log_time itself. Returns the
    number of MAVLink messages recorded.
    """
    start = time.time_ns() if host_start_ns is None else host_start_ns
    t_first: float | None = None
    count = 0
    recorder.attach_plan(plan)
    for item in messages(plan, flight):
        if t_first is None:
            t_first = item.vehicle_time_s
        if pace is not None:
            pace(item.vehicle_time_s)
            recorder.mavlink(item.message, item.direction)
        else:
            log_ns = start + round((item.vehicle_time_s - t_first) * 1e9)
            recorder.mavlink(item.message, item.direction, log_time_ns=log_ns)
        count += 1
    return count

