import json

import numpy as np
import pytest

from planner import kinematics, lgl
from planner.plan import PlanFileError, load_plan

pytestmark = pytest.mark.offline


@pytest.fixture
def line_plan():
    return kinematics.straight_line_plan([0, 0, -5], [50, 0, -5], 3.8, 0.8, 0.85)


def test_straight_line_plan_reproduces_the_profile_between_nodes(line_plan):
    prof = kinematics.jerk_limited_profile(50.0, 3.8, 0.8, 0.85)
    assert line_plan.tf_s == pytest.approx(prof.duration_s)
    t = np.linspace(0, line_plan.tf_s, 3001)
    s, v, a, _ = prof.sample(t)
    np.testing.assert_allclose(line_plan.position_ned_m(t)[:, 0], s, atol=1e-9)
    np.testing.assert_allclose(line_plan.position_ned_m(t, 1)[:, 0], v, atol=1e-8)
    np.testing.assert_allclose(line_plan.position_ned_m(t, 2)[:, 0], a, atol=1e-7)
    np.testing.assert_allclose(line_plan.position_ned_m(t)[:, 2], -5.0, atol=1e-12)


def test_plan_round_trips_through_its_file(tmp_path, line_plan):
    path = line_plan.save(tmp_path / "p.json")
    data = json.loads(path.read_text())
    assert data["format"] == "mintraj-plan/1"
    assert data["segments"][0]["t_s"][0] == 0.0
    assert data["segments"][-1]["t_s"][-1] == pytest.approx(data["tf_s"])
    back = load_plan(path)
    t = np.linspace(-1, back.tf_s + 1, 500)
    np.testing.assert_array_equal(back.states_at(t), line_plan.states_at(t))


def test_file_is_readable_without_mintraj_by_barycentric_interpolation(tmp_path, line_plan):
    data = json.loads(line_plan.to_json())
    seg = data["segments"][3]  # the cruise
    tau = np.array(seg["tau"])
    lam = np.array([1 / np.prod([tj - tk for tk in tau if tk != tj]) for tj in tau])
    x = 0.3
    px = np.array(seg["states"])[:, 0]
    value = np.sum(lam / (x - tau) * px) / np.sum(lam / (x - tau))
    t = seg["t_s"][0] + (x + 1) * (seg["t_s"][-1] - seg["t_s"][0]) / 2
    assert value == pytest.approx(line_plan.position_ned_m(t)[0, 0], abs=1e-9)


def test_sampling_outside_the_plan_holds_its_ends(line_plan):
    before, after = line_plan.position_ned_m([-3.0]), line_plan.position_ned_m([99.0])
    np.testing.assert_allclose(before[0], [0, 0, -5], atol=1e-12)
    np.testing.assert_allclose(after[0], [50, 0, -5], atol=1e-9)
    assert np.all(line_plan.position_ned_m([-3.0, 99.0], 1) == 0.0)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d.pop("segments"), "segments"),
    (lambda d: d["segments"][0].update(states=[[1.0]]), "segment 0"),
    (lambda d: d.update(state_names=["a"] * len(d["state_names"])), "px"),
    (lambda d: d.update(tf_s=1.0), "tf_s"),
])
def test_malformed_plan_files_say_what_is_wrong(tmp_path, line_plan, mutate, message):
    data = json.loads(line_plan.to_json())
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(PlanFileError, match=message):
        load_plan(path)


def test_non_json_and_missing_files_are_one_line_errors(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(PlanFileError, match="not JSON"):
        load_plan(tmp_path / "x.json")
    with pytest.raises(PlanFileError, match="cannot read"):
        load_plan(tmp_path / "missing.json")


def test_segment_nodes_are_lgl(line_plan):
    for seg in line_plan.segments:
        np.testing.assert_array_equal(seg.tau, lgl.nodes(len(seg.tau) - 1))
