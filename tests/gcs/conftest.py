from pathlib import Path

import pytest

from mavio.protocol import NO_CUSTOM_MODE, MavAutopilot, MavModeFlag, MavState, MavType
from planner.kinematics import straight_line_plan
from planner.plan import load_plan
from tests.conftest import PAPER2_PLAN

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def paper2_line():
    """paper-2's kinematics (50 m north, 3.8 m/s, 0.8 m/s^2, 0.85 m/s^3) as a point-mass
    plan: the stand-in for the planner's paper-2 until a solved plan is at hand."""
    return straight_line_plan((0.0, 0.0, -5.0), (50.0, 0.0, -5.0), 3.8, 0.8, 0.85)


@pytest.fixture(scope="session")
def paper2():
    """The planner's paper-2 plan, the stored one the end-to-end flights fly too
    (tests/conftest.py's PAPER2_PLAN; not through paper2_plan_path, which would make
    these ground-station tests plan flights)."""
    return load_plan(PAPER2_PLAN)


class Peer:
    """The far end of a link in a test: a raw pymavlink UDP endpoint playing a vehicle
    (autopilot PX4 heartbeat from component 1). Not a model of any autopilot: it only
    emits what a test asks for and records what arrives, with arrival times."""

    def __init__(self, connect, key=None):
        import time

        from mavio.connection import open_connection
        from mavio.signing import enable_signing

        self.conn = open_connection(connect, 1, 1)
        if key is not None:
            enable_signing(self.conn, key)
        self.received = []  # (monotonic arrival s, message)
        self._time = time

    def heartbeat(self, autopilot=MavAutopilot.PX4, custom_mode=NO_CUSTOM_MODE,
                  base_mode=MavModeFlag.CUSTOM_MODE_ENABLED):
        self.conn.mav.heartbeat_send(MavType.QUADROTOR, autopilot, base_mode, custom_mode,
                                     MavState.ACTIVE)

    def pump(self, duration_s, until=None):
        end = self._time.monotonic() + duration_s
        while self._time.monotonic() < end:
            m = self.conn.recv_match(blocking=True, timeout=0.01)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            self.received.append((self._time.monotonic(), m))
            if until is not None and until(m):
                return m
        return None

    def of(self, kind):
        return [(t, m) for t, m in self.received if m.get_type() == kind]

    def close(self):
        self.conn.close()
