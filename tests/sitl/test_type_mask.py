"""SET_POSITION_TARGET_LOCAL_NED's type_mask, bit by bit: real MAVLink bytes into the
autopilot, the tracker's reference out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import Autopilot, AutopilotConfig
from sitl.control import REF_LEN
from sitl.modes import Mode
from sitl.vehicles import make_quadrotor

IGNORE_POS, IGNORE_VEL, IGNORE_ACC = 0b111, 0b111_000, 0b111_000_000
IGNORE_YAW, IGNORE_RATE, FORCE = 1024, 2048, 512


def _autopilot() -> tuple[Autopilot, list[bytes]]:
    sent: list[bytes] = []
    ap = Autopilot(make_quadrotor(), sent.append, AutopilotConfig())
    ap.vehicle.state[8] = 0.4  # heading 0.4 rad
    return ap, sent


def _setpoint(mask: int, frame: int = 1) -> bytes:
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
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
def test_each_type_mask_bit_selects_what_the_tracker_follows(mask, pos, vel, acc, yaw, rate):  # type: ignore[no-untyped-def]
    ap, _ = _autopilot()
    ap.mode = Mode.OFFBOARD
    ap.handle_datagram(_setpoint(mask))
    ref = ap.vehicle.ref
    assert ref.shape == (REF_LEN,)
    if pos is None:  # force instead of acceleration and nothing else: refused
        assert ap.setpoint is None and ap.counters["rejected_setpoints"] == 1
        return
    assert (ref[11], ref[12], ref[13]) == (float(pos), float(vel), float(acc))
    if pos:
        assert np.allclose(ref[0:3], [1.0, 2.0, -3.0])
    if vel:
        assert np.allclose(ref[3:6], [0.5, -0.5, 0.1], atol=1e-6)
    if acc:
        assert np.allclose(ref[6:9], [0.2, 0.3, -0.4], atol=1e-6)
    # Yaw given: held there. Neither yaw nor rate: the present heading is held (as PX4).
    # A rate alone: no heading is held, the vehicle turns at the rate.
    assert ref[14] == float(yaw or not rate)
    if ref[14]:
        assert ref[9] == pytest.approx(1.5 if yaw else 0.4)
    assert ref[15] == float(rate)
    if rate:
        assert ref[10] == pytest.approx(0.25)


def test_body_frames_rotate_by_the_heading_and_offset_frames_add_the_position() -> None:
    ap, _ = _autopilot()
    ap.mode = Mode.OFFBOARD
    ap.vehicle.state[0:3] = [10.0, 20.0, -5.0]
    ap.handle_datagram(_setpoint(0b1111_1100_0000, frame=9))  # BODY_OFFSET_NED, pos + vel
    c, s = math.cos(0.4), math.sin(0.4)
    assert np.allclose(ap.vehicle.ref[0:3], [10 + c * 1 - s * 2, 20 + s * 1 + c * 2, -8.0])
    assert np.allclose(ap.vehicle.ref[3:6], [c * 0.5 + s * 0.5, s * 0.5 - c * 0.5, 0.1],
                       atol=1e-6)
    ap.handle_datagram(_setpoint(0b1111_1111_1000, frame=7))  # LOCAL_OFFSET_NED
    assert np.allclose(ap.vehicle.ref[0:3], [11.0, 22.0, -8.0])


def test_an_unknown_frame_is_refused_with_a_statustext() -> None:
    ap, sent = _autopilot()
    ap.handle_datagram(_setpoint(2552, frame=5))
    assert ap.setpoint is None
    parser = mavlink.MAVLink(None)
    texts = [m.text for data in sent for m in (parser.parse_buffer(data) or [])
             if m.get_type() == "STATUSTEXT"]
    assert any("frame 5" in t for t in texts), texts
