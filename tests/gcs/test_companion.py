"""A companion computer on the vehicle's system id: the ground station follows the
autopilot (component 1) and ignores the rest, with both backends, against the real SITL."""

from __future__ import annotations

import threading

import pytest

from mavio.connection import open_connection
from mavio.protocol import NO_CUSTOM_MODE, NO_MODE_FLAGS, MavAutopilot, MavState, MavType
from mintraj.cli import main
from mintraj.ports import free_udp_port
from planner.kinematics import straight_line_plan
from tests.gcs.rig import SitlProcess

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(150)]


class Companion:
    """Component 191 of system 1 (a companion computer, as MAVROS or a camera manager runs
    beside PX4): HEARTBEAT MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 5 Hz, sent
    to the ground station's port from its own socket."""

    def __init__(self, gcs_port: int, component: int = 191) -> None:
        self.conn = open_connection(f"udpout://127.0.0.1:{gcs_port}", 1, component)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.sent = 0

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            self.conn.mav.heartbeat_send(MavType.ONBOARD_CONTROLLER,
                                         MavAutopilot.INVALID, NO_MODE_FLAGS, NO_CUSTOM_MODE,
                                         MavState.ACTIVE)
            self.sent += 1

    def __enter__(self) -> Companion:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_companion_heartbeat_on_the_vehicles_system_does_not_stop_the_flight(
        backend, capsys, tmp_path):
    plan = tmp_path / "plan.json"
    straight_line_plan((0, 0, -3), (8, 0, -3), 3.0, 0.8, 0.85).save(plan)
    port = free_udp_port()
    with Companion(port) as companion, SitlProcess(port, clock_factor=4.0):
        code = main(["upload", str(plan), "--connect", f"udpin://127.0.0.1:{port}",
                     "--speed", "4", "--backend", backend, "--quiet"])
    out = capsys.readouterr()
    assert companion.sent > 5
    assert code == 0, out.err
    assert "completed" in out.out, out.out
    assert "Traceback" not in out.err, out.err


def test_a_component_other_than_the_autopilot_can_be_chosen_and_is_waited_for(capsys, tmp_path):
    plan = tmp_path / "plan.json"
    straight_line_plan((0, 0, -3), (8, 0, -3), 3.0, 0.8, 0.85).save(plan)
    port = free_udp_port()
    with Companion(port), SitlProcess(port, clock_factor=4.0):
        code = main(["upload", str(plan), "--connect", f"udpin://127.0.0.1:{port}",
                     "--speed", "4", "--autopilot-component", "7", "--connect-timeout-s",
                     "4", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("mintraj upload: no HEARTBEAT from an autopilot component 7"), err
