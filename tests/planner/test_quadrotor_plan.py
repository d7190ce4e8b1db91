"""Quadrotor plans (issue 23): the 13-state quadrotor through the generic transcription,
inside its planning limits, checked by the same RK integration as HeLion's plans.

Real IPOPT solves, meshes pinned (the test is about the model, not the refinement). The
open-loop quadrotor is the stiff one: its motors lag the commands by 0.04 s, which five
nodes per element do not resolve under moving commands, so its plans take degree 8
(gates-4: 10 x 5 49 cm off in the RK check, 12 x 8 4.3 cm). The hop here, 8.6 m at
|V| <= 3 m/s: 4 x 8 valid, RK 1.3 cm, 13 s; the longer 15.8 m hop at 5 m/s took 182 s
on 12 x 5 (910 iterations) with today's limits and did not converge on 6 x 8
(2026-12-25, docs/planner-experiments.md).
"""

import json
import math

import numpy as np
import pytest

from mintraj.cli import main
from planner.models import MODEL_NAMES, model_named
from planner.models.base import VehicleModel
from planner.models.quadrotor_params import QUADROTOR
from planner.plan import load_plan
from planner.problem import PlanningInputError
from planner.problem_file import problem_from_dict
from planner.validate import model_for

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=12)]

HOP_TOML = """\
model = "quadrotor"
name = "quad-hop"
start_ned_m = [0.0, 0.0, -5.0]
goal_ned_m = [8.0, 3.0, -5.5]
speed_max_m_s = 3.0

[method]
segments = 4
degree = 8
"""


def test_every_model_name_gives_a_model_and_an_exact_check():
    for name in MODEL_NAMES:
        assert model_named(name).name == name
        # every attribute the planner reads of a model declared (planner.models.base)
        assert isinstance(model_named(name), VehicleModel)
        assert model_for(name) is not None
    with pytest.raises(KeyError, match="helion, quadrotor, point-mass"):
        model_named("quadcopter")
    with pytest.raises(PlanningInputError, match="model: expected one of helion, quadrotor"):
        problem_from_dict({"model": "quadcopter", "start_ned_m": [0, 0, -5],
                           "goal_ned_m": [5, 0, -5]})


def test_a_quadrotor_hop_is_planned_inside_its_limits_and_flies_as_planned(tmp_path):
    (tmp_path / "hop.toml").write_text(HOP_TOML)
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(tmp_path / "hop.toml"), "--out", str(out),
                 "--quiet"]) == 0
    plan = load_plan(out)
    verdict = plan.validation["verdict"]
    assert plan.model == "quadrotor" and verdict["valid"], verdict["line"]
    assert plan.validation["rk_max_position_deviation_m"] < 0.05
    # the straight line, 8.56 m, at 3 m/s is 2.85 s; starting and stopping take more; a
    # plan under it broke the speed limit (3.836 s on 2026-12-25)
    assert 2.85 < plan.tf_s < 5.0
    names = list(plan.state_names)
    x = np.vstack([s.states for s in plan.segments])
    u = np.vstack([s.controls for s in plan.segments])
    tilt = QUADROTOR.plan_tilt_max_rad + 1e-6
    assert np.abs(x[:, names.index("phi")]).max() <= tilt
    assert np.abs(x[:, names.index("theta")]).max() <= tilt
    lo, hi = QUADROTOR.plan_command_range
    assert u.min() >= lo - 1e-6 and u.max() <= hi + 1e-6
    data = json.loads(out.read_text())
    assert data["model"] == "quadrotor" and math.isclose(data["tf_s"], plan.tf_s)


def test_the_quadrotor_s_command_rates_are_default_bounds_a_file_may_replace():
    base = {"model": "quadrotor", "start_ned_m": [0, 0, -5], "goal_ned_m": [5, 0, -5]}
    problem, _ = problem_from_dict(base)
    rate = QUADROTOR.plan_command_rate_max_1_s
    assert dict(problem.control_rate_bounds) == {f"c{i}": (-rate, rate) for i in range(1, 5)}
    problem, _ = problem_from_dict(base | {"control_rate_bounds": {"c1": [-1.0, 1.0]}})
    assert problem.control_rate_bounds["c1"] == (-1.0, 1.0)
    assert problem.control_rate_bounds["c2"] == (-rate, rate)
