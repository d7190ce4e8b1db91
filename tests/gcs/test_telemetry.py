from types import SimpleNamespace

import pytest

from gcs.telemetry import VehicleStatus, mode_name, pilot_or_safety_mode, same_mode
from mavio.protocol import CopterMode as Copter
from mavio.protocol import MavAutopilot, MavModeFlag, MavState, Px4Mode

pytestmark = pytest.mark.offline


def test_modes_are_named_as_px4_and_ardupilot_name_them():
    # the packing itself is checked against pymavlink's decoder in tests/mavio
    assert mode_name("px4", Px4Mode.MISSION) == "AUTO.MISSION"
    assert mode_name("px4", Px4Mode.POSCTL) == "POSCTL"
    assert mode_name("ardupilot", Copter.GUIDED) == "GUIDED"


def test_same_mode_ignores_px4_sub_mode_outside_auto_only():
    assert same_mode("px4", Px4Mode.OFFBOARD, Px4Mode.OFFBOARD | (Px4Mode.MISSION
                                                                  - Px4Mode.HOLD))
    assert not same_mode("px4", Px4Mode.HOLD, Px4Mode.MISSION)
    assert not same_mode("ardupilot", Copter.GUIDED, Copter.LOITER)


_F = MavModeFlag


@pytest.mark.parametrize("base_mode, armed", [
    (_F.CUSTOM_MODE_ENABLED, False), (_F.CUSTOM_MODE_ENABLED | _F.SAFETY_ARMED, True),
    (_F.SAFETY_ARMED | _F.CUSTOM_MODE_ENABLED | _F.MANUAL_INPUT_ENABLED, True)])
def test_armed_comes_from_the_safety_armed_bit(base_mode, armed):
    hb = SimpleNamespace(autopilot=MavAutopilot.PX4, base_mode=base_mode,
                         custom_mode=Px4Mode.OFFBOARD, system_status=MavState.ACTIVE)
    status = VehicleStatus.from_heartbeat(hb)
    assert status.armed is armed and status.mode == "OFFBOARD"


def test_unknown_autopilot_is_named():
    with pytest.raises(ValueError, match=r"PX4 .12. or ArduPilot .3."):
        VehicleStatus.from_heartbeat(SimpleNamespace(
            autopilot=MavAutopilot.GENERIC, base_mode=_F(0), custom_mode=Px4Mode.POSCTL,
            system_status=MavState.UNINIT))


def test_pilot_and_failsafe_modes_are_left_alone():
    assert pilot_or_safety_mode("px4", Px4Mode.POSCTL)
    assert pilot_or_safety_mode("px4", Px4Mode.HOLD)
    assert pilot_or_safety_mode("px4", Px4Mode.LAND)
    assert not pilot_or_safety_mode("px4", Px4Mode.OFFBOARD)
    assert not pilot_or_safety_mode("px4", Px4Mode.MISSION)
    assert pilot_or_safety_mode("ardupilot", Copter.LOITER)
    assert not pilot_or_safety_mode("ardupilot", Copter.GUIDED)
