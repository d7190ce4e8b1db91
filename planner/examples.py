"""The seed paper's two examples as named problems, and the mesh each is solved on.

The seed does not give the flight direction; both examples fly **north** (+px in NED)
at heading 0 (psi = 0, which Table 3 bounds to +-0.18 rad), at 10 m above the origin.
Ends: HeLion hover trim (states and controls, Table 4) at both points.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from planner.models import model_named
from planner.problem import (
    Mesh,
    PlanningInputError,
    Problem,
    VerticalCylinder,
    Waypoint,
    hover_to_hover,
)

ALTITUDE_M = 10.0
# HeLion's rigid-body states other than the velocities (whose derivative is always
# continuous at joints); the flapping and the yaw gyro's integrator stay C0
RIGID_BODY_C1 = ("px", "py", "pz", "phi", "theta", "psi", "p", "q", "r")


@dataclass(frozen=True)
class Example:
    name: str
    description: str
    build: Callable[[], Problem]
    mesh: Mesh               # the mesh tests and campaigns pin; `mintraj plan --example`
    #                          picks its own and refines it (planner/solve.py)
    paper_nodes: int | None  # the seed's polynomial order N (None: not a seed example)
    method: dict[str, Any] = field(default_factory=dict)  # Method overrides


def paper_1() -> Problem:
    """Seed example 1: 70 m hover to hover, Table 3 bounds only (seed: N = 80)."""
    return hover_to_hover(model_named("helion"), (0.0, 0.0, -ALTITUDE_M),
                          (70.0, 0.0, -ALTITUDE_M), name="paper-1",
                          description="seed example 1: 70 m north, hover to hover, Table 3 "
                                      "bounds only")


def paper_2() -> Problem:
    """Seed example 2: 50 m, plus control-rate, |V|, |a| and |J| limits (seed: N = 60)."""
    return hover_to_hover(
        model_named("helion"), (0.0, 0.0, -ALTITUDE_M), (50.0, 0.0, -ALTITUDE_M),
        # seed, example 2; "0.12 <= d(lat)/dt <= 0.12" read as +-0.12 (DESIGN.md errata)
        control_rate_bounds={"delta_col": (-0.1, 0.1), "delta_lat": (-0.12, 0.12),
                             "delta_lon": (-0.12, 0.12), "delta_ped": (-0.12, 0.12)},
        speed_max_m_s=3.8, accel_max_m_s2=0.8, jerk_max_m_s3=0.85,
        name="paper-2",
        description="seed example 2: 50 m north, hover to hover, Table 3 bounds, control "
                    "rates, |V| <= 3.8 m/s, |a| <= 0.8 m/s^2, |J| <= 0.85 m/s^3")


GATES_4_SIDE_M = 12.0
GATES_4_ALTITUDE_M = 5.0


def gates_4() -> Problem:
    """Four gates (radius 1 m, each crossed along its normal) at the middles of a 12 m
    square's sides, flown clockwise seen from above by the flight-test quadrotor
    from a hover at the square's south-west corner back to a hover there."""
    h, d = GATES_4_SIDE_M / 2.0, -GATES_4_ALTITUDE_M
    corner = (0.0, -h, d)
    gates = (((h, -h, d), (1.0, 0.0, 0.0)),        # west side, flying north
             ((2 * h, 0.0, d), (0.0, 1.0, 0.0)),   # north side, flying east
             ((h, h, d), (-1.0, 0.0, 0.0)),        # east side, flying south
             ((0.0, 0.0, d), (0.0, -1.0, 0.0)))    # south side, flying west
    return hover_to_hover(
        model_named("quadrotor"), corner, corner,
        waypoints=tuple(Waypoint(p, "gate", radius_m=1.0, normal_ned=n) for p, n in gates),
        name="gates-4",
        description="quadrotor: four gates of radius 1 m on a 12 m square, hover to hover")


SURVEY_POINT_RADIUS_M = 8.0
SURVEY_POINT_ALTITUDE_M = 5.0
# the point of interest: on the ground (down 0) at the origin, the circuit's centre
SURVEY_POINT_POI_NED_M = (0.0, 0.0, 0.0)


def survey_point() -> Problem:
    """The flight-test quadrotor round a point of interest on the ground, its nose on it
    all the way (``point_at_ned_m``): from a hover 8 m south of the point, 5 m up,
    through four pass-through waypoints at the corners of the square inscribed in the
    8 m circle (south-west, north-west, north-east, south-east: clockwise seen from
    above) back to a hover there, a full turn of heading on."""
    r, d = SURVEY_POINT_RADIUS_M, -SURVEY_POINT_ALTITUDE_M
    c = SURVEY_POINT_POI_NED_M
    home = (c[0] - r, c[1], d)
    corners = tuple((c[0] + r * math.cos(math.radians(a)), c[1] + r * math.sin(math.radians(a)),
                     d) for a in (225.0, 315.0, 45.0, 135.0))
    return hover_to_hover(
        model_named("quadrotor"), home, home,
        waypoints=tuple(Waypoint(p) for p in corners),
        point_at_ned_m=c,
        name="survey-point",
        description="quadrotor: nose on a point of interest on the ground, round four "
                    "pass-through corners on an 8 m circle at 5 m, hover to hover")


FOREST_LENGTH_M = 30.0
FOREST_CLEARANCE_M = 0.5
# (north, east, radius) of each trunk, m: hand-placed, staggered 4-26 m north and up to
# 4.5 m either side of the line; five stand on it or within their radius and the
# margin of it (5, 11, 18, 21.5 and 26 m north), so the path weaves. Vertical
# cylinders are of unbounded height: every trunk reaches above the 10 m flight level.
FOREST_TREES: tuple[tuple[float, float, float], ...] = (
    (5.0, 0.3, 0.6), (7.5, -3.0, 0.8), (8.0, 3.5, 0.7), (11.0, -0.6, 0.9),
    (13.0, 4.0, 0.6), (14.0, -4.5, 1.0), (15.5, 1.8, 0.5), (18.0, -1.0, 0.8),
    (19.5, 3.8, 0.9), (21.5, 0.8, 0.6), (23.0, -3.8, 0.7), (24.5, 3.0, 1.2),
    (26.0, -0.5, 0.5))


def forest() -> Problem:
    """HeLion 30 m north through a field of 13 trunks (vertical cylinders, radius 0.5 to
    1.2 m, :data:`FOREST_TREES`), each kept at 0.5 m; Table 3 bounds only, as paper-1."""
    return hover_to_hover(
        model_named("helion"), (0.0, 0.0, -ALTITUDE_M), (FOREST_LENGTH_M, 0.0, -ALTITUDE_M),
        obstacles=tuple(VerticalCylinder((n, e), r) for n, e, r in FOREST_TREES),
        clearance_m=FOREST_CLEARANCE_M,
        name="forest",
        description=f"HeLion: {FOREST_LENGTH_M:g} m north through {len(FOREST_TREES)} "
                    f"trunks (0.5-1.2 m radius, {FOREST_CLEARANCE_M:g} m clearance), "
                    f"hover to hover, Table 3 bounds only")


# paper-1's method (EXAMPLES below says why), which forest shares
PAPER_1_METHOD: dict[str, Any] = {
    "moving_mesh": False, "continuous_controls": True, "align_joints": False,
    "c1_states": RIGID_BODY_C1,
    # its bang-bang controls need rows between the nodes from the start: with the
    # nodes' alone the C0 and C1 passes on 16 x 5 ran 2796 iterations without
    # converging (2026-12-22)
    "dense_points": 5}


EXAMPLES: dict[str, Example] = {
    # paper-1's controls are bang-bang: its moving-joint solve does not converge; fixed
    # equal elements with continuous controls do (README, Planner)
    # and its position, attitude and body-rate derivatives are continuous at the joints
    # (c1_states): with only the velocities' so, IPOPT bought time with kinks there
    # (r' jumping 8 rad/s^2, pz' 1.5 m/s) that the exact model does not fly: 3.5 cm of
    # RK deviation on 20 x 5, 20 cm on 16 x 5 (README, Planner)
    "paper-1": Example("paper-1", "70 m north, Table 3 bounds only", paper_1, Mesh(16, 5), 80,
                       PAPER_1_METHOD),
    # paper-2 prices the joints' position-derivative jumps (README, Planner): 0.007 % of
    # t_f for a path that does not zig-zag; on paper-1's bang-bang controls IPOPT did not
    # converge with it
    "paper-2": Example("paper-2", "50 m north, rate/speed/accel/jerk limits", paper_2,
                       Mesh(12, 5), 60, {"kink_weight": 1e-3}),
    # the quadrotor's motors lag its commands by 0.04 s: degree 5 does not resolve the
    # thrusts between nodes, and the exact model flies off the path open loop (RK: 10 x 5
    # 49 cm, 15 x 5 62 cm, 20 x 5 97 cm); degree 8 does (12 x 8: 8.308 s, RK 4.3 cm;
    # 10 x 8 5.3 cm, INVALID; 2026-12-25, docs/planner-experiments.md)
    "gates-4": Example("gates-4", "quadrotor, four gates on a 12 m square", gates_4,
                       Mesh(12, 8, legs=(3, 2, 2, 2, 3)), None),
    # survey-point: the quadrotor's nose on the point all the way (pointing rows at the
    # nodes, a 1 deg band at the check points). Moving joints (the default) converge on
    # 5 x 8 (11.904 s, RK 124 cm) but not finer: 12 x 8 10.980 s (RK 3.9 cm) exceeds
    # d(c3)/dt by 71 % between the nodes (634 s), 15 x 8 and 16 x 8 stopped at 1000
    # iterations (10.944 s, 11.554 s; 7-10 min), 10 x 8 fell into a slow optimum
    # (31.006 s, RK 129 cm). Joints held where the guess puts them (its corner times and
    # jerk switches) converge, and degree 8 is then refused by RK on every mesh tried:
    # 12 x 8 11.868 s RK 6.5 cm (95 s), 14 x 8 11.866 s 7.6 cm (235 s), 15 x 8 11.864 s
    # 6.5 cm (363 s); degree 10 resolves it: 10 x 10 11.862 s, RK 2.6 cm, dense 0.47 %,
    # pointing 0.003 deg, VALID (131 s at nice 19, load 2-4; 2026-12-25). 12 x 10 fell
    # into a slow optimum (27.919 s, RK 146 cm). docs/planner.md, "survey-point"
    "survey-point": Example("survey-point", "quadrotor, nose on a point, round an 8 m circle",
                            survey_point, Mesh(10, 10, legs=(2, 2, 2, 2, 2)), None,
                            {"moving_mesh": False}),
    # forest: Table 3 only, so paper-1's method: valid on 8 x 5 (11.669 s), 12 x 5
    # (10.935 s) and 16 x 5 (10.622 s, RK 0.3 cm, dense 0.42 %, 67-125 s at nice 19,
    # load 2-5; 2026-12-25), t_f still falling with the mesh; 20 x 5 did not converge.
    # Moving joints (the default method, or paper-2's kink weight) converge on 12 x 5 to
    # 9.996 s and 9.937 s (16 x 5 with the kink weight: 9.882 s), which the exact model
    # flies 8-13 cm off the path (INVALID, rk). docs/planner.md, "The forest"
    "forest": Example("forest", "HeLion, 30 m through 13 trunks", forest, Mesh(16, 5), None,
                      PAPER_1_METHOD),
}


def example(name: str) -> Example:
    try:
        return EXAMPLES[name]
    except KeyError:
        raise PlanningInputError(f"unknown example {name!r}; expected one of "
                                 f"{', '.join(EXAMPLES)}") from None
