"""SET_POSITION_TARGET_LOCAL_NED's type_mask, bit by bit: real MAVLink bytes into the
autopilot, the tracker's reference out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavio.protocol import (
    IGNORE_ACCELERATION,
    IGNORE_POSITION,
    IGNORE_VELOCITY,
    MASK_POSITION_YAW,
    MavComponent,
    MavFrame,
)
from mavio.protocol import PositionTargetIgnore as _I
from sitl.autopilot import Autopilot, AutopilotConfig
from sitl.control import REF_LEN, Ref
from sitl.modes import Mode
from sitl.vehicles import make_quadrotor

pytestmark = pytest.mark.offline

IGNORE_POS, IGNORE_VEL, IGNORE_ACC = IGNORE_POSITION, IGNORE_VELOCITY, IGNORE_ACCELERATION
IGNORE_YAW, IGNORE_RATE, FORCE = _I.YAW, _I.YAW_RATE, _I.FORCE_SET


def _autopilot() -> tuple[Autopilot, list[bytes]]:
    sent: list[bytes] = []
    ap = Autopilot(make_quadrotor(), sent.append, AutopilotConfig())
    ap.vehicle.state[8] = 0.4  # heading 0.4 rad
    return ap, sent


def _setpoint(mask: int, frame: int = MavFrame.LOCAL_NED) -> bytes:
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    return bytes(gcs.set_position_target_local_ned_encode(
        1234, 1, 1, frame, mask, 1.0, 2.0, -3.0, 0.5, -0.5, 0.1, 0.2, 0.3, -0.4, 1.5, 0.25)
        .pack(gcs))


@pytest.mark.parametrize("mask, pos, vel, acc, yaw, rate", [
    (2552, True, False, False, True, False),                       # MAVSDK position
    (2503, False, True, False, True, False),                       # MAVSDK velocity
    (2496, True, True, False, True, False),                        # position + velocity
    (3135, False, False, True, False, False),                      # acceleration only
    (IGNORE_VEL | IGNORE_ACC | IGNORE_YAW, True, False, False, False, True),  # yaw rate
    (0, True, True, True, True, True),                             # everything
    (IGNORE_POS | IGNORE_VEL | FORCE | IGNORE_RATE, None, None, None, None, None),  # force
])
# type: ignore[no-untyped-def]
def test_each_type_mask_bit_selects_what_the_tracker_follows(mask, pos, vel, acc, yaw, rate):
    ap, _ = _autopilot()
    ap.mode = Mode.OFFBOARD
    ap.handle_datagram(_setpoint(mask))
    ref = ap.vehicle.ref
    assert ref.shape == (REF_LEN,)
    if pos is None:  # force instead of acceleration and nothing else: refused
        assert ap.setpoint is None and ap.counters["rejected_setpoints"] == 1
        return
    assert (ref[Ref.POSITION_VALID], ref[Ref.VELOCITY_VALID],
            ref[Ref.ACCELERATION_VALID]) == (float(pos), float(vel),
                                             float(acc))
    if pos:
        assert np.allclose(ref[Ref.POSITION], [1.0, 2.0, -3.0])
    if vel:
        assert np.allclose(ref[Ref.VELOCITY], [0.5, -0.5, 0.1], atol=1e-6)
    if acc:
        assert np.allclose(ref[Ref.ACCELERATION], [0.2, 0.3, -0.4], atol=1e-6)
    # Yaw given: held there. Neither yaw nor rate: the present heading is held (as PX4).
    # A rate alone: no heading is held, the vehicle turns at the rate.
    assert ref[Ref.YAW_VALID] == float(yaw or not rate)
    if ref[Ref.YAW_VALID]:
        assert ref[Ref.YAW] == pytest.approx(1.5 if yaw else 0.4)
    assert ref[Ref.YAW_RATE_VALID] == float(rate)
    if rate:
        assert ref[Ref.YAW_RATE] == pytest.approx(0.25)


def test_body_frames_rotate_by_the_heading_and_offset_frames_add_the_position() -> None:
    ap, _ = _autopilot()
    ap.mode = Mode.OFFBOARD
    ap.vehicle.state[0:3] = [10.0, 20.0, -5.0]
    # position and velocity, in the body frame, offset from where the vehicle is
    ap.handle_datagram(_setpoint(IGNORE_ACC | FORCE | IGNORE_YAW | IGNORE_RATE,
                                 frame=MavFrame.BODY_OFFSET_NED))
    c, s = math.cos(0.4), math.sin(0.4)
    assert np.allclose(ap.vehicle.ref[Ref.POSITION], [10 + c * 1 - s * 2, 20 + s * 1 + c * 2, -8.0])
    assert np.allclose(ap.vehicle.ref[Ref.VELOCITY], [c * 0.5 + s * 0.5, s * 0.5 - c * 0.5, 0.1],
                       atol=1e-6)
    ap.handle_datagram(_setpoint(IGNORE_VEL | IGNORE_ACC | FORCE | IGNORE_YAW | IGNORE_RATE,
                                 frame=MavFrame.LOCAL_OFFSET_NED))
    assert np.allclose(ap.vehicle.ref[Ref.POSITION], [11.0, 22.0, -8.0])


def test_an_unknown_frame_is_refused_with_a_statustext() -> None:
    ap, sent = _autopilot()
    ap.handle_datagram(_setpoint(MASK_POSITION_YAW, frame=MavFrame.GLOBAL_INT))
    assert ap.setpoint is None
    parser = mavlink.MAVLink(None)
    texts = [m.text for data in sent for m in (parser.parse_buffer(data) or [])
             if m.get_type() == "STATUSTEXT"]
    assert any("frame 5" in t for t in texts), texts
