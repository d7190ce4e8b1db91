import pytest

from planner.kinematics import straight_line_plan


@pytest.fixture(scope="session")
def paper2_line():
    """paper-2's kinematics (50 m north, 3.8 m/s, 0.8 m/s^2, 0.85 m/s^3) as a point-mass
    plan: the stand-in for the planner's paper-2 until a solved plan is at hand."""
    return straight_line_plan((0.0, 0.0, -5.0), (50.0, 0.0, -5.0), 3.8, 0.8, 0.85)
