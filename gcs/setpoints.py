"""Plan -> setpoints: sampling a plan at a fixed rate, origin mapping, type_mask.

Frames: every position here is local NED (north, east, down) in metres; velocity in
m/s, acceleration in m/s^2, yaw in rad (0 = north, positive clockwise seen from above,
as MAVLink's LOCAL_NED) and yaw rate in rad/s. Times are seconds from the plan's start.

Sampling goes through planner.reference, never a linear interpolation between nodes:
the position is the barycentric interpolation of the plan's own LGL polynomials; the
velocity and acceleration feed-forward of the same instant come from the plan's states
and controls through its model's dynamics (HeLion, the quadrotor), or are the
polynomial's derivatives (the point mass). A Galerkin plan's position polynomials meet
the dynamics only weakly: their derivatives jump at joints (gates-4 on 10 x 5: 2200
m/s^2 against 6 m/s^2 flown), which a tracker must not be fed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavio.protocol import MASK_POSITION_YAW, MASK_TRAJECTORY, MavFrame
from planner.plan import Plan
from planner.reference import plan_reference

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class PositionNedYaw:
    """Where, in the vehicle's local NED frame (m), and the heading there (rad)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float

    @property
    def ned_m(self) -> tuple[float, float, float]:
        return (self.north_m, self.east_m, self.down_m)


@dataclass(frozen=True, kw_only=True)
class VelocityNedYawRate:
    """How fast, local NED (m/s), and the turn rate (rad/s)."""

    north_m_s: float
    east_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float

    @property
    def ned_m_s(self) -> tuple[float, float, float]:
        return (self.north_m_s, self.east_m_s, self.down_m_s)


@dataclass(frozen=True, kw_only=True)
class AccelerationNed:
    """The acceleration feed-forward, local NED (m/s^2)."""

    north_m_s2: float
    east_m_s2: float
    down_m_s2: float

    @property
    def ned_m_s2(self) -> tuple[float, float, float]:
        return (self.north_m_s2, self.east_m_s2, self.down_m_s2)


AT_REST = VelocityNedYawRate(north_m_s=0.0, east_m_s=0.0, down_m_s=0.0, yaw_rate_rad_s=0.0)
NO_ACCELERATION = AccelerationNed(north_m_s2=0.0, east_m_s2=0.0, down_m_s2=0.0)


@dataclass(frozen=True, kw_only=True)
class Setpoint:
    """One setpoint at plan time ``t_s``: position and yaw, velocity and yaw rate,
    acceleration, and which of them the vehicle is to follow (``type_mask``)."""

    t_s: float
    position: PositionNedYaw
    velocity: VelocityNedYawRate = AT_REST
    acceleration: AccelerationNed = NO_ACCELERATION
    type_mask: int = int(MASK_TRAJECTORY)

    def holding(self) -> Setpoint:
        """This point as a hold: same position and yaw, no motion, position+yaw mask."""
        return hold_at(self.position, t_s=self.t_s)

    def is_finite(self) -> bool:
        p, v, a = self.position, self.velocity, self.acceleration
        return all(math.isfinite(x) for x in (*p.ned_m, p.yaw_rad, *v.ned_m_s,
                                              v.yaw_rate_rad_s, *a.ned_m_s2))


def hold_at(position: PositionNedYaw, t_s: float = 0.0) -> Setpoint:
    """Hold ``position``: no motion, the position+yaw mask."""
    return Setpoint(t_s=t_s, position=position, type_mask=int(MASK_POSITION_YAW))


@dataclass(frozen=True, eq=False)
class SetpointStream:
    """A plan sampled at ``rate_hz``, already mapped into the vehicle's local frame.

    Arrays (n = number of samples): ``t_s`` (n,) plan time of each sample's content;
    ``position_ned_m``, ``velocity_ned_m_s``, ``acceleration_ned_m_s2`` (n, 3);
    ``yaw_rad``, ``yaw_rate_rad_s`` (n,). Sample k is sent at stream time
    ``t_s[k] - lead_s``: with a lead it leaves early by the link's one-way delay and is
    current when it arrives. The last sample is the plan's end (t = tf) even when tf is
    not a multiple of the period, and after it the stream holds ``final_hold``. Before
    it, ``start_hold`` holds the plan's start (t = 0).
    """

    rate_hz: float
    offset_ned_m: tuple[float, float, float]
    t_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    acceleration_ned_m_s2: FloatArray
    yaw_rad: FloatArray
    yaw_rate_rad_s: FloatArray
    lead_s: float = 0.0
    start: Setpoint | None = None  # the plan at t = 0; None: sample 0 (no lead)

    def __len__(self) -> int:
        return int(self.t_s.size)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def duration_s(self) -> float:
        """Stream time from the first sample sent to the last (tf - lead)."""
        return float(self.t_s[-1]) - self.lead_s

    def __getitem__(self, k: int) -> Setpoint:
        p, v, a = self.position_ned_m[k], self.velocity_ned_m_s[k], self.acceleration_ned_m_s2[k]
        return Setpoint(
            t_s=float(self.t_s[k]),
            position=PositionNedYaw(north_m=float(p[0]), east_m=float(p[1]), down_m=float(p[2]),
                                    yaw_rad=float(self.yaw_rad[k])),
            velocity=VelocityNedYawRate(north_m_s=float(v[0]), east_m_s=float(v[1]),
                                        down_m_s=float(v[2]),
                                        yaw_rate_rad_s=float(self.yaw_rate_rad_s[k])),
            acceleration=AccelerationNed(north_m_s2=float(a[0]), east_m_s2=float(a[1]),
                                         down_m_s2=float(a[2])))

    def __iter__(self) -> Iterator[Setpoint]:
        return (self[k] for k in range(len(self)))

    @property
    def start_hold(self) -> Setpoint:
        return (self.start if self.start is not None else self[0]).holding()

    @property
    def final_hold(self) -> Setpoint:
        return self[len(self) - 1].holding()

    def at(self, t_s: float) -> Setpoint:
        """The sample due at stream time ``t_s`` (the last one at or before it); past the
        end, the final hold."""
        if t_s >= self.duration_s:
            return self.final_hold
        k = int(np.searchsorted(self.t_s - self.lead_s, t_s, side="right")) - 1
        return self[max(k, 0)]


def sample_times_s(tf_s: float, rate_hz: float) -> FloatArray:
    """0, dt, 2 dt, ... up to tf, and tf itself as the last sample."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"setpoint rate must be a positive number of Hz, got {rate_hz}")
    n = math.floor(tf_s * rate_hz + 1e-9)
    t = np.arange(n + 1, dtype=float) / rate_hz
    if tf_s - t[-1] > 1e-9:
        t = np.append(t, tf_s)
    else:
        t[-1] = tf_s
    return t


def plan_start_ned_m(plan: Plan) -> FloatArray:
    return np.asarray(plan.position_ned_m(0.0)[0], dtype=float)


def sample_plan(plan: Plan, rate_hz: float = 50.0,
                offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                lead_s: float = 0.0) -> SetpointStream:
    """Sample ``plan`` at ``rate_hz``; vehicle local NED = plan NED + ``offset_ned_m``.

    With ``lead_s`` > 0 the sample sent at stream time t holds the plan at t + lead_s, so
    that it is current when it reaches a vehicle ``lead_s`` away (gcs.latency); the
    stream is then ``lead_s`` shorter and still ends on the plan's end point.
    """
    if not (math.isfinite(lead_s) and 0.0 <= lead_s < plan.tf_s):
        raise ValueError(f"setpoint lead must be in [0, tf = {plan.tf_s:g}) s, got {lead_s}")
    offset = np.asarray(offset_ned_m, dtype=float).reshape(3)
    if not np.all(np.isfinite(offset)):
        raise ValueError(f"origin offset must be finite, got {offset_ned_m}")
    t = sample_times_s(plan.tf_s - lead_s, rate_hz) + lead_s
    t[-1] = plan.tf_s
    ref = plan_reference(plan, t)
    position = ref.position_ned_m + offset[None, :]
    velocity, acceleration = ref.velocity_ned_m_s, ref.acceleration_ned_m_s2
    yaw, yaw_rate = ref.yaw_rad, ref.yaw_rate_rad_s
    # The plan ends at rest: its last setpoint is its end point, with the end's own
    # derivatives (zero for a hover-to-hover plan), evaluated from the plan as well.
    off = (float(offset[0]), float(offset[1]), float(offset[2]))
    start = None
    if lead_s > 0.0:
        p0 = plan.position_ned_m(0.0, 0)[0] + offset
        start = hold_at(PositionNedYaw(north_m=float(p0[0]), east_m=float(p0[1]),
                                       down_m=float(p0[2]), yaw_rad=float(plan.yaw_rad(0.0, 0)[0])))
    return SetpointStream(float(rate_hz), off, t, position, velocity, acceleration, yaw,
                          yaw_rate, float(lead_s), start)


def origin_offset_ned_m(plan: Plan, anchor_ned_m: tuple[float, float, float]
                        ) -> tuple[float, float, float]:
    """The offset that puts the plan's start point at ``anchor_ned_m`` (vehicle local)."""
    start = plan_start_ned_m(plan)
    return (float(anchor_ned_m[0] - start[0]), float(anchor_ned_m[1] - start[1]),
            float(anchor_ned_m[2] - start[2]))


def set_position_target_args(sp: Setpoint, time_boot_ms: int, target_system: int,
                             target_component: int) -> tuple[int | float, ...]:
    """Arguments of pymavlink's ``set_position_target_local_ned_encode``/``_send``, in
    the message's field order (common.xml)."""
    p, v = sp.position, sp.velocity
    return (int(time_boot_ms) & 0xFFFFFFFF, target_system, target_component, MavFrame.LOCAL_NED,
            int(sp.type_mask), *p.ned_m, *v.ned_m_s, *sp.acceleration.ned_m_s2, p.yaw_rad,
            v.yaw_rate_rad_s)
