import numpy as np
import pytest

from gcs.setpoints import (
    origin_offset_ned_m,
    sample_plan,
    sample_times_s,
    set_position_target_args,
)
from mavio.protocol import (
    MASK_POSITION_YAW,
    MASK_TRAJECTORY,
    MavComponent,
    MavFrame,
    PositionTargetIgnore,
)
from planner import lgl
from planner.kinematics import straight_line_plan

pytestmark = pytest.mark.offline


def _independent_position(plan, t_s):
    """Evaluate the plan's position straight from its node values, with the textbook
    barycentric formula (docs/plan-format.md), not through Plan or planner.lgl."""
    out = []
    for t in np.atleast_1d(t_s):
        seg = next(s for s in plan.segments if s.t0_s - 1e-12 <= t <= s.t1_s + 1e-12)
        x = 2 * (t - seg.t0_s) / (seg.t1_s - seg.t0_s) - 1
        tau = seg.tau
        lam = np.array([1 / np.prod([tau[j] - tau[k] for k in range(len(tau)) if k != j])
                        for j in range(len(tau))])
        values = seg.states[:, :3]
        hit = np.isclose(x, tau, atol=1e-14, rtol=0)
        if hit.any():
            out.append(values[np.argmax(hit)])
            continue
        w = lam / (x - tau)
        out.append(w @ values / w.sum())
    return np.array(out)


def _curved_plan():
    """A plan whose position is a genuine degree-7 polynomial in all three axes."""
    tau = lgl.nodes(7)
    from planner.plan import Plan, Segment
    t = (tau + 1) * 4.0
    states = np.column_stack([t**3 / 10 - t, np.sin(t), -5 - t**2 / 20, 0.1 * t])
    return Plan("point-mass", ("px", "py", "pz", "psi"), (), (
        Segment(tau, t, states, np.zeros((8, 0))),), solver={"success": True})


@pytest.mark.parametrize("rate_hz", [50.0, 33.0])
def test_samples_equal_the_plan_polynomial_to_a_micrometre(paper2_line, rate_hz):
    stream = sample_plan(paper2_line, rate_hz)
    expected = _independent_position(paper2_line, stream.t_s)
    assert np.max(np.abs(stream.position_ned_m - expected)) < 1e-6


def test_a_solved_multi_segment_plan_samples_to_a_micrometre(paper2):
    stream = sample_plan(paper2, 50.0)
    assert len(paper2.segments) > 1
    expected = _independent_position(paper2, stream.t_s)
    assert np.max(np.abs(stream.position_ned_m - expected)) < 1e-6
    yaw = paper2.states_at(stream.t_s, ("psi",))[:, 0]
    assert np.allclose(stream.yaw_rad, yaw, atol=1e-12)


def test_samples_between_nodes_are_not_linear_interpolation():
    plan = _curved_plan()
    stream = sample_plan(plan, 50.0)
    expected = _independent_position(plan, stream.t_s)
    assert np.max(np.abs(stream.position_ned_m - expected)) < 1e-6
    nodes_t = plan.segments[0].t_s
    linear = np.column_stack([np.interp(stream.t_s, nodes_t, plan.segments[0].states[:, i])
                              for i in range(3)])
    assert np.max(np.abs(stream.position_ned_m - linear)) > 1e-2


def test_velocity_and_acceleration_are_derivatives_of_position():
    plan = _curved_plan()
    stream = sample_plan(plan, 200.0)
    t, p = stream.t_s, stream.position_ned_m
    h = 1e-4
    dp = (plan.position_ned_m(t[1:-1] + h) - plan.position_ned_m(t[1:-1] - h)) / (2 * h)
    ddp = (plan.position_ned_m(t[1:-1] + h) - 2 * plan.position_ned_m(t[1:-1])
           + plan.position_ned_m(t[1:-1] - h)) / h**2
    assert np.max(np.abs(stream.velocity_ned_m_s[1:-1] - dp)) < 1e-5
    assert np.max(np.abs(stream.acceleration_ned_m_s2[1:-1] - ddp)) < 1e-3
    # and, coarser but independent of the plan object: finite differences of the samples
    fd = np.gradient(p[:, 0], t)
    assert np.max(np.abs(fd[5:-5] - stream.velocity_ned_m_s[5:-5, 0])) < 1e-3
    yaw_fd = np.gradient(stream.yaw_rad, t)
    assert np.allclose(yaw_fd[5:-5], stream.yaw_rate_rad_s[5:-5], atol=1e-6)
    assert np.allclose(stream.yaw_rate_rad_s, 0.1)


def test_stream_ends_holding_the_final_point(paper2_line):
    stream = sample_plan(paper2_line, 50.0)
    assert stream.t_s[-1] == pytest.approx(paper2_line.tf_s)
    hold = stream.final_hold
    assert np.allclose(hold.position.ned_m, paper2_line.position_ned_m(paper2_line.tf_s)[0],
                       atol=1e-9)
    assert hold.velocity.ned_m_s == (0.0, 0.0, 0.0)
    assert hold.acceleration.ned_m_s2 == (0.0, 0.0, 0.0)
    assert hold.type_mask == int(MASK_POSITION_YAW)
    assert stream.at(paper2_line.tf_s + 100.0) == hold
    assert np.allclose(stream.velocity_ned_m_s[-1], 0.0, atol=1e-9)


def test_sample_times_are_on_the_rate_grid_and_end_at_tf():
    t = sample_times_s(1.234, 50.0)
    assert np.allclose(np.diff(t[:-1]), 0.02)
    assert t[-1] == 1.234 and t[-2] == pytest.approx(1.22)
    t2 = sample_times_s(1.0, 50.0)
    assert len(t2) == 51 and t2[-1] == 1.0


def test_origin_mapping_moves_the_start_onto_the_anchor(paper2_line):
    anchor = (3.0, -4.0, -7.5)
    offset = origin_offset_ned_m(paper2_line, anchor)
    stream = sample_plan(paper2_line, 50.0, offset)
    assert np.allclose(stream.position_ned_m[0], anchor)
    assert np.allclose(stream.position_ned_m[-1], np.add(anchor, (50.0, 0.0, 0.0)))
    # velocities do not move with the origin
    assert np.allclose(stream.velocity_ned_m_s, sample_plan(paper2_line, 50.0).velocity_ned_m_s)


def test_bad_rate_is_refused(paper2_line):
    with pytest.raises(ValueError, match="positive"):
        sample_plan(paper2_line, 0.0)


# ---- type_mask, bit by bit ------------------------------------------------------------

def _bits(mask):
    return {b for b in range(16) if mask & (1 << b)}


def test_ignore_bits_have_the_mavlink_values():
    # POSITION_TARGET_TYPEMASK, MAVLink common.xml
    assert [int(f) for f in PositionTargetIgnore] == [1 << b for b in range(12)]


def test_trajectory_mask_uses_every_field():
    # position x, y, z (bits 0-2), velocity (3-5), acceleration (6-8), force flag (9),
    # yaw (10), yaw rate (11): all clear, i.e. nothing ignored and accel is accel.
    assert int(MASK_TRAJECTORY) == 0
    assert _bits(MASK_TRAJECTORY) == set()


def test_position_yaw_mask_ignores_velocity_acceleration_and_yaw_rate():
    mask = int(MASK_POSITION_YAW)
    assert mask == 0x9F8 == 2552  # what MAVSDK's set_position_ned sends
    for bit, ignored in [(0, False), (1, False), (2, False),  # x y z used
                         (3, True), (4, True), (5, True),       # vx vy vz ignored
                         (6, True), (7, True), (8, True),       # ax ay az ignored
                         (9, False),                            # not force
                         (10, False),                           # yaw used
                         (11, True)]:                           # yaw rate ignored
        assert bool(mask & (1 << bit)) is ignored, f"bit {bit}"


def test_setpoint_encodes_to_mavlink_bytes_that_decode_back(paper2_line):
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    stream = sample_plan(paper2_line, 50.0)
    sp = stream[300]
    for setpoint in (sp, stream.final_hold):
        msg = mav.set_position_target_local_ned_encode(
            *set_position_target_args(setpoint, 1234, 1, 1))
        buf = msg.pack(mav)
        decoded = common.MAVLink(None).decode(bytearray(buf))
        assert decoded.type_mask == setpoint.type_mask
        assert decoded.coordinate_frame == MavFrame.LOCAL_NED
        assert decoded.x == pytest.approx(setpoint.position.north_m, abs=1e-5)
        assert decoded.vx == pytest.approx(setpoint.velocity.north_m_s, abs=1e-6)
        assert decoded.afx == pytest.approx(setpoint.acceleration.north_m_s2, abs=1e-6)


def test_straight_line_mid_stream_moves_at_the_planned_speed():
    plan = straight_line_plan((0, 0, -5), (50, 0, -5), 3.8, 0.8, 0.85)
    stream = sample_plan(plan, 50.0)
    assert np.max(stream.velocity_ned_m_s[:, 0]) == pytest.approx(3.8, abs=1e-6)


# ---- a stream led by the link delay (gcs.latency) ----------------------------------------

def test_a_led_stream_sends_each_sample_early_and_still_starts_and_ends_on_the_plan(paper2_line):
    lead_s, tf = 0.045, paper2_line.tf_s
    plain, led = sample_plan(paper2_line, 50.0), sample_plan(paper2_line, 50.0, lead_s=lead_s)
    # sample k leaves at stream time k / 50 s and holds the plan lead_s later
    sent_s = led.t_s[:-1] - lead_s
    assert np.allclose(sent_s, np.arange(len(led) - 1) / 50.0, atol=1e-12)
    assert np.allclose(led.position_ned_m, _independent_position(paper2_line, led.t_s),
                       atol=1e-6)
    assert np.allclose(led.velocity_ned_m_s[:-1], paper2_line.position_ned_m(led.t_s[:-1], 1))
    assert led.at(5.0).t_s == pytest.approx(5.0 + lead_s, abs=1e-9)
    # the stream is lead_s shorter, ends on the plan's end, and holds the plan's start
    assert led.duration_s == pytest.approx(tf - lead_s)
    assert led.t_s[-1] == tf
    assert np.allclose(led.final_hold.position.ned_m, plain.final_hold.position.ned_m)
    assert led.start_hold == plain.start_hold
    assert led.start_hold.type_mask == int(MASK_POSITION_YAW)
    assert led.lead_s == lead_s and plain.lead_s == 0.0


@pytest.mark.parametrize("lead_s", [-0.01, float("nan"), 1e9])
def test_a_lead_outside_the_plan_is_refused(paper2_line, lead_s):
    with pytest.raises(ValueError, match="lead"):
        sample_plan(paper2_line, 50.0, lead_s=lead_s)


def test_a_setpoint_is_built_from_named_parts_only():
    from gcs.setpoints import PositionNedYaw, Setpoint, hold_at

    here = PositionNedYaw(north_m=1.0, east_m=2.0, down_m=-3.0, yaw_rad=0.5)
    with pytest.raises(TypeError):
        PositionNedYaw(1.0, 2.0, -3.0, 0.5)  # type: ignore[misc]
    with pytest.raises(TypeError):
        Setpoint(0.0, here)  # type: ignore[misc]
    hold = hold_at(here, t_s=4.0)
    assert hold.position is here and hold.t_s == 4.0 and hold.is_finite()
    assert hold.type_mask == int(MASK_POSITION_YAW)


def _r_nb(phi, theta, psi):
    """Body to NED, ZYX Euler angles (written out here, not taken from the model)."""
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    return np.array([[ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                     [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                     [-st, sf * ct, cf * ct]])


def test_a_rigid_body_plan_streams_its_own_velocity_and_acceleration_not_the_polynomials():
    """The stored gates-4 plan (the quadrotor, 12 x 8): the stream's velocity is the plan's
    body velocity turned to NED, its acceleration integrates to that velocity and stays
    within what the rotors can do, where the position polynomials' second derivative
    jumps at the joints by far more than that."""
    from planner.models.quadrotor_params import QUADROTOR
    from planner.plan import load_plan
    from tests.conftest import GATES4_PLAN

    plan = load_plan(GATES4_PLAN)
    stream = sample_plan(plan, 200.0)
    x = plan.states_at(stream.t_s)
    want = np.array([_r_nb(*xi[6:9]) @ xi[3:6] for xi in x])
    assert np.max(np.abs(stream.velocity_ned_m_s - want)) < 1e-9
    # trapezoidal integral of the acceleration against the velocity's change
    dv = np.cumsum(0.5 * (stream.acceleration_ned_m_s2[1:] + stream.acceleration_ned_m_s2[:-1])
                   * np.diff(stream.t_s)[:, None], axis=0)
    drift = dv - (stream.velocity_ned_m_s[1:] - stream.velocity_ned_m_s[0])
    # m/s over the whole 8.3 s plan (measured 0.037: the plan meets f weakly, as RK says)
    assert np.max(np.abs(drift)) < 0.1
    most = 4 * QUADROTOR.rotor_thrust_max_n / QUADROTOR.mass_kg + QUADROTOR.gravity_m_s2
    assert np.max(np.linalg.norm(stream.acceleration_ned_m_s2, axis=1)) < most
    assert np.max(np.linalg.norm(plan.position_ned_m(stream.t_s, 2), axis=1)) > most
