"""The corpus of user problems (bench/corpus.py): generated deterministically and varied
as issue 19 asks.

The slice through the real `mintraj plan` that was here (the first four point-mass
items and the shortest HeLion item, each exit 0 and valid by the re-check) is not in
the suite: on 2026-12-22 three of its four point-mass items ran out of 600 s (J near
zero speed, docs/planner-experiments.md), which make test cannot afford. It is a bench:
`python -m bench.corpus --items 0,3,5,7 --out DIR`.
"""

import math

import numpy as np
import pytest

from bench.corpus import HELION, POINT_MASS, item, line_distance_m, problems
from planner.problem_file import problem_from_dict

pytestmark = pytest.mark.offline

SEED, COUNT = 2026, 40
CORPUS = problems(SEED, COUNT)



def test_generation_is_deterministic_and_an_item_does_not_depend_on_the_count():
    assert problems(SEED, COUNT) == CORPUS
    assert problems(SEED, 7) == CORPUS[:7]
    assert item(SEED, 31) == CORPUS[31]
    assert [c.problem for c in problems(SEED + 1, 6)] != [c.problem for c in CORPUS[:6]]
    assert len({c.name for c in CORPUS}) == COUNT


def test_corpus_is_varied_as_issue_19_asks():
    models = [c.model for c in CORPUS]
    assert models.count(HELION) == models.count(POINT_MASS) == COUNT // 2
    horizontal = [float(np.linalg.norm((c.goal - c.start)[:2])) for c in CORPUS]
    assert max(horizontal) <= 60.0 + 0.1 and max(horizontal) > 45.0 and min(horizontal) < 10.0
    climbs = [c.climb_m for c in CORPUS]
    assert all(abs(x) <= 10.0 + 1e-9 for x in climbs)
    assert any(x > 3.0 for x in climbs) and any(x < -3.0 for x in climbs)
    bearings = [math.atan2(*(c.goal - c.start)[1::-1]) for c in CORPUS]
    assert {int((b % (2 * math.pi)) // (math.pi / 2)) for b in bearings} == {0, 1, 2, 3}
    obstacles = [(ob, c) for c in CORPUS for ob in c.obstacles]
    assert {len(c.obstacles) for c in CORPUS} == {0, 1, 2, 3}
    assert {ob["type"] for ob, _ in obstacles} == {"sphere", "vertical-cylinder"}
    assert all(1.0 <= ob["radius_m"] <= 4.0 for ob, _ in obstacles)
    off = [line_distance_m(ob, c.start, c.goal) for ob, c in obstacles]
    assert sum(d < 1e-9 for d in off) >= 10 and sum(d > 0.1 for d in off) >= 10
    helion = [c.problem for c in CORPUS if c.model == HELION]
    assert any("speed_max_m_s" not in p for p in helion)     # Table 3 only, as paper-1
    assert any("control_rate_bounds" in p for p in helion)   # as paper-2
    limited = [c.problem for c in CORPUS if "speed_max_m_s" in c.problem]
    assert all(2.0 <= p["speed_max_m_s"] <= 6.0 and 0.5 <= p["accel_max_m_s2"] <= 1.5
               and 0.5 <= p["jerk_max_m_s3"] <= 2.0 for p in limited)
    assert all("speed_max_m_s" in c.problem for c in CORPUS if c.model == POINT_MASS)


def test_no_obstacle_comes_within_its_radius_plus_2_m_of_an_end():
    for c, ob in [(it, ob) for it in CORPUS for ob in it.obstacles]:
        for end in (c.start, c.goal):
            if ob["type"] == "sphere":
                d = float(np.linalg.norm(end - np.asarray(ob["centre_ned_m"])))
            else:
                d = float(np.linalg.norm(end[:2] - np.asarray(ob["centre_ne_m"])))
            assert d >= ob["radius_m"] + 2.0, (c.name, ob)


def test_every_item_is_a_problem_file_the_planner_accepts():
    for c in CORPUS:
        problem, _ = problem_from_dict(c.problem)  # PlanningInputError: a generator bug
        assert problem.model.name == c.model and len(problem.obstacles) == len(c.obstacles)
