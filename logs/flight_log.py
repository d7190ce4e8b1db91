"""A flight as read back from its log: the vehicle's track, the setpoints sent, modes,
events, phases and the plan references, in vehicle time (s) and local NED (m, m/s)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from logs.mcap_recover import Skipped
from planner.plan import Plan

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class LogReadError(ValueError):
    """A file that is neither a readable MCAP nor a tlog, or holds nothing to replay."""

    exit_code = 2


@dataclass(frozen=True, eq=False)
class Track:
    """Vehicle states: ``t_s`` (n,) increasing; ``position_ned_m``, ``velocity_ned_m_s`` (n, 3)."""

    t_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True, eq=False)
class Setpoints:
    """Setpoints as sent: (n,) times, (n, 3) NED vectors; NaN where ``type_mask`` ignores."""

    t_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    accel_ned_m_s2: FloatArray
    yaw_rad: FloatArray
    type_mask: IntArray
    sequence: IntArray

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class ModeChange:
    t_s: float
    mode: str
    armed: bool


@dataclass(frozen=True)
class Event:
    t_s: float
    level: int
    text: str


@dataclass(frozen=True)
class Phase:
    """The flight procedure entering ``name`` at vehicle time ``t_s`` (/flight/phase)."""

    t_s: float
    name: str
    detail: str


@dataclass(frozen=True, eq=False)
class FlightLog:
    """What a flight file holds, in vehicle time (s) and local NED."""

    source: Path
    format: str  # "mcap" or "tlog"
    complete: bool  # False: no footer (cut short or still being written)
    track: Track
    setpoints: Setpoints
    modes: tuple[ModeChange, ...]
    events: tuple[Event, ...]
    reference_t_s: FloatArray  # vehicle time of each /plan/reference sample
    reference_t_plan_s: FloatArray  # its plan time
    plan: Plan | None
    message_count: int
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    # (n, 3) local NED of each /plan/reference sample: the plan at its plan time plus the
    # origin offset the ground station flew it with
    reference_position_ned_m: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    # (n,) how early the setpoint carrying each reference sample was sent (0 in logs
    # written before the ground station led its stream)
    reference_lead_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    # local_ned = plan_ned + this, as the ground station measured it (/tf); None: not said
    frame_offset_ned_m: tuple[float, float, float] | None = None
    phases: tuple[Phase, ...] = ()
    # stretches of a damaged file that were not read (byte range, why, messages held)
    skipped: tuple[Skipped, ...] = ()
    # the vehicle's heading as received (ATTITUDE's yaw, rad, NED): (n,) times and values
    heading_t_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    heading_yaw_rad: FloatArray = field(default_factory=lambda: np.zeros(0))
