from types import SimpleNamespace

import pytest

from gcs.telemetry import (
    PX4_HOLD,
    PX4_OFFBOARD,
    VehicleStatus,
    mode_name,
    pilot_or_safety_mode,
    px4_custom_mode,
    same_mode,
)


def test_px4_custom_mode_packs_main_and_sub_as_px4_does():
    # px4_custom_mode.h: main mode in bits 16-23, sub mode in bits 24-31
    assert PX4_OFFBOARD == 0x00060000
    assert PX4_HOLD == 0x03040000
    assert mode_name("px4", px4_custom_mode(4, 4)) == "AUTO.MISSION"
    assert mode_name("px4", px4_custom_mode(3)) == "POSCTL"
    assert mode_name("ardupilot", 4) == "GUIDED"


def test_same_mode_ignores_px4_sub_mode_outside_auto_only():
    assert same_mode("px4", PX4_OFFBOARD, PX4_OFFBOARD | (1 << 24))
    assert not same_mode("px4", PX4_HOLD, px4_custom_mode(4, 4))
    assert not same_mode("ardupilot", 4, 5)


@pytest.mark.parametrize("base_mode, armed", [(1, False), (129, True), (128 | 1 | 64, True)])
def test_armed_comes_from_the_safety_armed_bit(base_mode, armed):
    hb = SimpleNamespace(autopilot=12, base_mode=base_mode, custom_mode=PX4_OFFBOARD,
                         system_status=4)
    status = VehicleStatus.from_heartbeat(hb)
    assert status.armed is armed and status.mode == "OFFBOARD"


def test_unknown_autopilot_is_named():
    with pytest.raises(ValueError, match=r"PX4 .12. or ArduPilot .3."):
        VehicleStatus.from_heartbeat(SimpleNamespace(autopilot=0, base_mode=0, custom_mode=0,
                                                     system_status=0))


def test_pilot_and_failsafe_modes_are_left_alone():
    assert pilot_or_safety_mode("px4", px4_custom_mode(3))        # POSCTL
    assert pilot_or_safety_mode("px4", PX4_HOLD)
    assert pilot_or_safety_mode("px4", px4_custom_mode(4, 6))     # LAND
    assert not pilot_or_safety_mode("px4", PX4_OFFBOARD)
    assert not pilot_or_safety_mode("px4", px4_custom_mode(4, 4))  # MISSION
    assert pilot_or_safety_mode("ardupilot", 5) and not pilot_or_safety_mode("ardupilot", 4)
