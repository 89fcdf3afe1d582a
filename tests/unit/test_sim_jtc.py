"""The simulator's joint_trajectory_controller: the messages a Jazzy JTC refuses (with its
reasons), and the commands it samples from the ones it takes.

Commands are checked against the motion they must describe: where the joints are at a
point's time, how fast they go, whether position and velocity agree (the velocity is the
derivative of the positions) and whether a segment starts from where the joints really are.
"""

import math
import re

import numpy as np
import pytest
from sim_bridge.jtc import JointTrajectoryController, JtcParams, TrajectoryMsg, TrajectoryPoint

JOINTS = ('j1', 'j2')
NAN = float('nan')


def msg(names, *points, stamp=0.0):
    return TrajectoryMsg(tuple(names), stamp, tuple(points))


def pt(t, p=(), v=(), a=(), effort=()):
    return TrajectoryPoint(t, tuple(p), tuple(v), tuple(a), tuple(effort))


def head(**params):
    """A position-only (stepper) controller over two joints."""
    return JointTrajectoryController(JOINTS, JtcParams(**params), has_velocity_state=False)


def wheels(**params):
    """A controller over two joints that report velocity (wheels)."""
    return JointTrajectoryController(JOINTS, JtcParams(**params), has_velocity_state=True)


# -- rejections ------------------------------------------------------------------------------

NOW = 10.0
REJECTED = [
    ({}, msg(['j1'], pt(1.0, [0.0])), 'joint_mismatch',
     r"^Joints on incoming trajectory don't match the controller joints\.$"),
    ({'allow_partial_joints_goal': True}, msg([], pt(1.0)), 'empty_names',
     r'Empty joint names'),
    ({}, msg(JOINTS), 'empty_trajectory', r'^Empty trajectory received\.$'),
    ({}, msg(['j1', 'x'], pt(1.0, [0.0, 0.0])), 'unknown_joint',
     r"^Incoming joint x doesn't match the controller's joints\.$"),
    ({}, msg(JOINTS, pt(1.0, [0.0, 0.0], [0.0, 0.01])), 'nonzero_end_velocity',
     r'^Velocity of last trajectory point of joint j2 is not zero: 0\.010000000000000$'),
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0]), stamp=9.0), 'ends_in_the_past',
     r'^Received trajectory with non-zero start time \(9\.000000\) that ends in the past '
     r'\(9\.500000\)$'),
    # The end is the stamp plus the last point's time (9.8), not the sum of all (10.3).
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0]), pt(0.8, [1.0, 1.0]), stamp=9.0), 'ends_in_the_past',
     r'ends in the past \(9\.800000\)'),
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0]), pt(0.5, [1.0, 1.0])), 'time_not_increasing',
     r'^Time between points 0 and 1 is not strictly increasing, it is 0\.500000 and 0\.500000 '
     r'respectively$'),
    ({}, msg(JOINTS, pt(1.0, [0.0])), 'size_mismatch',
     r'^Mismatch between joint_names size \(2\) and positions \(1\) at point #0\.$'),
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0]), pt(1.0, [], [0.0, 0.0])), 'size_mismatch',
     r'joint_names size \(2\) and positions \(0\) at point #1'),
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0], [1.0]), pt(1.0, [0.0, 0.0])), 'size_mismatch',
     r'velocities \(1\) at point #0'),
    ({}, msg(JOINTS, pt(1.0, [0.0, 0.0], a=[0.0, 0.0, 0.0])), 'size_mismatch',
     r'accelerations \(3\) at point #0'),
    ({}, msg(JOINTS, pt(1.0, [0.0, 0.0], effort=[0.0, 0.0])), 'effort',
     r"effort fields are only supported for controllers using the 'effort' command interface"),
    ({'allow_integration_in_goal_trajectories': True}, msg(JOINTS, pt(1.0)), 'empty_point',
     r'no position, velocity, or acceleration points'),
    ({}, msg(['j1', 'j1'], pt(1.0, [0.0, 0.0])), 'duplicate_joint', r'Duplicated joint.*j1'),
    ({}, msg(JOINTS, pt(1.0, [NAN, 0.0])), 'non_finite',
     r'Non-finite positions at point #0 \(joint j1'),
    ({}, msg(JOINTS, pt(0.5, [0.0, 0.0], [0.0, math.inf]), pt(1.0, [0.0, 0.0])), 'non_finite',
     r'Non-finite velocities at point #0 \(joint j2'),
    ({}, msg(JOINTS, pt(NAN, [0.0, 0.0])), 'non_finite', r'Non-finite time_from_start'),
    ({}, msg(JOINTS, pt(1.0, [0.0, 0.0]), stamp=math.inf), 'non_finite', r'header stamp'),
    ({}, msg(JOINTS, pt(-0.1, [0.0, 0.0])), 'negative_time',
     r'Negative time_from_start \(-0\.100000\) at point #0'),
]


@pytest.mark.parametrize('params, bad, kind, reason', REJECTED,
                         ids=[f'{i}-{r[2]}' for i, r in enumerate(REJECTED)])
def test_a_rejected_message_says_why_and_leaves_the_running_trajectory_alone(
        params, bad, kind, reason):
    good = msg(JOINTS, pt(1.0, [1.0, -1.0]), pt(2.0, [2.0, 0.0]))
    ctl, reference = head(**params), head(**params)
    for c in (ctl, reference):
        c.update(NOW - 0.5, [0.0, 0.0])
        assert c.receive(good, NOW - 0.5) is None
        c.update(NOW - 0.4, [0.0, 0.0])
    assert ctl.validate(bad, NOW) == ctl.receive(bad, NOW)
    assert re.search(reason, ctl.last_rejection), ctl.last_rejection
    assert (ctl.accepted, ctl.rejected, ctl.rejections) == (1, 1, {kind: 1})
    assert ctl.last_rejection_kind == kind
    for t in np.arange(NOW, NOW + 2.0, 0.1):
        a, b = ctl.update(t, [0.0, 0.0]), reference.update(t, [0.0, 0.0])
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
    assert ctl.update(NOW + 2.0, [0.0, 0.0]).positions.tolist() == [2.0, 0.0]


def test_an_end_velocity_within_float_epsilon_is_zero_and_an_end_now_is_not_past():
    ctl = head()
    assert ctl.validate(msg(JOINTS, pt(1.0, [0.0, 0.0], [1e-7, 0.0])), NOW) is None
    assert 'not zero' in ctl.validate(msg(JOINTS, pt(1.0, [0.0, 0.0], [2e-7, 0.0])), NOW)
    assert ctl.validate(msg(JOINTS, pt(0.5, [0.0, 0.0]), stamp=NOW - 0.5), NOW) is None
    assert ctl.validate(msg(JOINTS, pt(0.5, [0.0, 0.0]), stamp=NOW - 0.6), NOW) is not None
    # Without a stamp a message never ends in the past, whatever its times.
    assert ctl.validate(msg(JOINTS, pt(0.001, [0.0, 0.0])), NOW) is None


def test_allowed_nonzero_end_velocity_and_integration_make_such_messages_valid():
    moving = msg(JOINTS, pt(1.0, [0.0, 0.0], [1.0, 1.0]))
    assert head(allow_nonzero_velocity_at_trajectory_end=True).validate(moving, NOW) is None
    velocity_only = msg(JOINTS, pt(0.5, [], [1.0, 1.0]), pt(1.0, [], [0.0, 0.0]))
    assert 'positions (0)' in head().validate(velocity_only, NOW)
    assert head(allow_integration_in_goal_trajectories=True).validate(velocity_only, NOW) is None


# -- timing of a message ---------------------------------------------------------------------

def test_a_zero_stamp_starts_at_the_first_update_after_the_message():
    ctl = head()
    ctl.update(0.0, [0.0, 0.0])
    assert ctl.receive(msg(JOINTS, pt(1.0, [1.0, 2.0])), 0.2) is None
    assert ctl.last_time_left == pytest.approx(1.0)
    start = ctl.update(0.5, [0.0, 0.0])  # the message takes effect here, from the state here
    assert start.positions.tolist() == [0.0, 0.0] and start.active
    np.testing.assert_allclose(ctl.update(1.0, [0.0, 0.0]).positions, [0.5, 1.0])
    assert ctl.time_left(1.0) == pytest.approx(0.5)
    assert ctl.update(1.499, [0.0, 0.0]).positions[1] < 2.0
    assert ctl.update(1.5, [0.0, 0.0]).positions.tolist() == [1.0, 2.0]


def test_a_message_stamped_in_the_future_reaches_its_point_at_stamp_plus_time_from_start():
    # Upstream does not hold until the stamp: the first segment runs from the state at the
    # first update to the first point, due at stamp + time_from_start.
    ctl = head()
    ctl.update(0.0, [0.0, 0.0])
    assert ctl.receive(msg(JOINTS, pt(1.0, [2.5, 0.0]), stamp=2.0), 0.5) is None
    assert ctl.last_time_left == pytest.approx(2.5)
    log = {t: ctl.update(t, [0.0, 0.0]) for t in np.round(np.arange(0.5, 3.3, 0.1), 9)}
    assert log[0.5].positions[0] == 0.0
    np.testing.assert_allclose(log[2.0].positions[0], 1.5)  # moving since 0.5 at 1 rad/s
    np.testing.assert_allclose(log[2.9].positions[0], 2.4)
    assert log[3.0].positions[0] == 2.5 and log[3.2].positions[0] == 2.5
    assert log[3.0].velocities[0] == 0.0


def test_a_point_already_due_at_arrival_is_a_step():
    ctl = head()
    ctl.update(1.0, [0.0, 0.0])
    assert ctl.receive(msg(JOINTS, pt(0.5, [1.0, 1.0]), stamp=1.0), 1.5) is None
    out = ctl.update(1.5, [0.0, 0.0])
    assert out.positions.tolist() == [1.0, 1.0] and out.velocities.tolist() == [0.0, 0.0]


# -- interpolation ---------------------------------------------------------------------------

def test_position_only_points_are_linear_from_the_measured_state():
    ctl = wheels()
    ctl.update(0.0, [0.0, 0.0], [0.7, 0.7])
    ctl.receive(msg(JOINTS, pt(1.0, [1.0, -1.0])), 0.0)
    for t in np.arange(0.0, 1.0, 0.1):
        out = ctl.update(t, [0.0, 0.0], [0.7, 0.7])
        np.testing.assert_allclose(out.positions, [t, -t])
        np.testing.assert_allclose(out.velocities, [1.0, -1.0])  # the measured 0.7 unused


def test_without_a_velocity_state_the_first_segment_is_linear_even_with_velocities():
    point = msg(JOINTS, pt(1.0, [1.0, 1.0], [0.0, 0.0]))
    stepper, wheel = head(), wheels()
    stepper.update(0.0, [0.0, 0.0])
    wheel.update(0.0, [0.0, 0.0], [0.0, 0.0])
    stepper.receive(point, 0.0)
    wheel.receive(point, 0.0)
    stepper.update(0.0, [0.0, 0.0])
    wheel.update(0.0, [0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(stepper.update(0.25, [0.0, 0.0]).positions, 0.25)
    # With velocities at both ends the segment is the cubic that starts and ends at rest.
    np.testing.assert_allclose(wheel.update(0.25, [0.0, 0.0], [0.0, 0.0]).positions, 0.15625)


def test_cubic_segments_match_positions_and_velocities_at_both_ends_and_are_continuous():
    ctl = wheels()
    ctl.update(0.0, [0.0, 0.0], [2.0, -2.0])
    ctl.receive(msg(JOINTS, pt(0.5, [1.0, -1.0], [1.5, -1.5]), pt(1.0, [1.5, -1.5], [0.0, 0.0])),
                0.0)
    dt, log = 0.001, []
    for k in range(1201):
        out = ctl.update(k * dt, [0.0, 0.0], [2.0, -2.0])
        log.append((out.positions[0], out.velocities[0], out.accelerations[0]))
    p, v, a = np.array(log).T
    assert (p[0], v[0]) == (0.0, 2.0)  # from the measured state, its velocity included
    np.testing.assert_allclose([p[500], v[500]], [1.0, 1.5], atol=1e-12)
    np.testing.assert_allclose([p[1000], v[1000]], [1.5, 0.0], atol=1e-12)
    # Continuous: the velocity is the positions' derivative and never jumps.
    np.testing.assert_allclose(np.diff(p[:1001]) / dt, (v[:1000] + v[1:1001]) / 2, atol=2e-3)
    assert np.max(np.abs(np.diff(v[:1001]))) < 0.02
    # Ending at rest: at rest after the end, where the last point is.
    assert np.all(p[1000:] == 1.5) and np.all(v[1000:] == 0.0) and np.all(a[1000:] == 0.0)


def test_quintic_segments_match_the_accelerations_of_their_points():
    ctl = wheels()
    ctl.update(0.0, [0.0, 0.0], [0.0, 0.0])
    ctl.receive(msg(JOINTS, pt(0.5, [0.2, 0.2], [1.0, 1.0], [2.0, 2.0]),
                    pt(1.0, [0.6, 0.6], [0.0, 0.0], [-4.0, -4.0])), 0.0)
    out = {t: ctl.update(t, [0.0, 0.0], [0.0, 0.0]) for t in (0.0, 0.5, 0.75, 0.999999)}
    np.testing.assert_allclose(out[0.5].accelerations, 2.0)
    np.testing.assert_allclose(out[0.999999].accelerations, -4.0, atol=1e-3)
    np.testing.assert_allclose(out[0.999999].positions, 0.6, atol=1e-6)


def test_velocity_only_points_are_integrated_when_allowed():
    ctl = wheels(allow_integration_in_goal_trajectories=True)
    ctl.update(0.0, [0.0, 0.0], [0.0, 0.0])
    assert ctl.receive(msg(JOINTS, pt(0.5, [], [1.0, 2.0]), pt(1.0, [], [0.0, 0.0])), 0.0) is None
    ctl.update(0.0, [0.0, 0.0], [0.0, 0.0])
    # Up to 1 (2) rad/s and back to rest in 1 s: 0.5 (1.0) rad on.
    np.testing.assert_allclose(ctl.update(0.5, [0.0, 0.0], [0.0, 0.0]).positions, [0.25, 0.5])
    np.testing.assert_allclose(ctl.update(1.0, [0.0, 0.0], [0.0, 0.0]).positions, [0.5, 1.0])


def test_a_message_that_ends_moving_keeps_its_velocity_after_the_end_unless_timed_out():
    moving = msg(JOINTS, pt(0.2, [1.0, 1.0], [5.0, 5.0]))
    for timeout, expected in ((0.0, 5.0), (0.1, 0.0)):
        ctl = wheels(allow_nonzero_velocity_at_trajectory_end=True, cmd_timeout=timeout)
        ctl.update(0.0, [0.0, 0.0], [0.0, 0.0])
        ctl.receive(moving, 0.0)
        for k in range(100):
            out = ctl.update(k / 100, [0.5, 0.5], [5.0, 5.0])
        assert out.velocities.tolist() == [expected, expected]


# -- replacement, partial goals, holding -----------------------------------------------------

@pytest.mark.parametrize('from_desired', [False, True])
def test_a_new_message_replaces_the_old_one_at_the_next_update(from_desired):
    ctl = head(interpolate_from_desired_state=from_desired)
    ctl.update(0.0, [0.0, 0.0])
    ctl.receive(msg(JOINTS, pt(1.0, [1.0, 1.0])), 0.0)
    ctl.update(0.0, [0.0, 0.0])
    np.testing.assert_allclose(ctl.update(0.5, [0.2, 0.2]).positions, 0.5)  # hardware lags
    ctl.receive(msg(JOINTS, pt(1.0, [0.0, 0.0])), 0.55)
    out = ctl.update(0.6, [0.2, 0.2])
    if from_desired:  # from the last command (0.5 at 0.5 s) to 0 at 1.6 s
        np.testing.assert_allclose(out.positions, 0.5 - 0.5 * 0.1 / 1.1)
    else:  # from where the joints are (0.2 at 0.6 s) to 0 at 1.6 s
        np.testing.assert_allclose(out.positions, 0.2)
        np.testing.assert_allclose(out.velocities, -0.2)
    assert ctl.update(1.6, [0.0, 0.0]).positions.tolist() == [0.0, 0.0]


def test_a_partial_goal_brings_the_joints_it_leaves_out_to_their_last_command():
    joints = ('a', 'b', 'c')
    ctl = JointTrajectoryController(joints, JtcParams(allow_partial_joints_goal=True), False)
    ctl.update(0.0, [0.0, 0.0, 0.0])
    ctl.receive(msg(joints, pt(0.5, [1.0, 2.0, 3.0])), 0.0)
    ctl.update(0.0, [0.0, 0.0, 0.0])
    assert ctl.update(0.6, [1.0, 1.8, 3.0]).positions.tolist() == [1.0, 2.0, 3.0]
    assert ctl.receive(msg(['c', 'a'], pt(1.0, [30.0, 10.0], [0.0, 0.0])), 0.6) is None
    out = ctl.update(0.7, [1.0, 1.8, 3.0])  # b measured 1.8, last commanded 2.0
    np.testing.assert_allclose(out.positions, [1.0, 1.8, 3.0])
    np.testing.assert_allclose(ctl.update(1.7, [0.0] * 3).positions, [10.0, 2.0, 30.0])
    assert 'match the controller joints' in head().validate(msg(['j2'], pt(1.0, [0.0])), 0.0)


def test_without_a_message_the_controller_holds_where_the_joints_were_at_its_first_update():
    ctl = wheels()
    first = ctl.update(0.0, [0.3, -0.2], [1.0, 1.0])
    later = ctl.update(1.0, [0.5, 0.0], [1.0, 1.0])
    for out in (first, later):
        assert out.positions.tolist() == [0.3, -0.2] and out.velocities.tolist() == [0.0, 0.0]
        assert not out.active
    assert ctl.time_left(1.0) is None


def test_cmd_timeout_counts_from_the_last_point_and_then_holds_the_measured_position():
    ctl = head(cmd_timeout=0.1)
    ctl.update(0.0, [0.0, 0.0])
    ctl.receive(msg(JOINTS, pt(0.5, [1.0, 1.0])), 0.0)
    for k in range(61):  # 0.6 s: 0.1 s after the end, not more
        out = ctl.update(k / 100, [0.9, 0.9])
        assert out.active
    assert ctl.timed_out == 0 and out.positions.tolist() == [1.0, 1.0]
    out = ctl.update(0.61, [0.9, 0.9])  # the joints stopped short at 0.9
    assert (ctl.timed_out, ctl.last_timeout, out.active) == (1, pytest.approx(0.61), False)
    for t in (0.62, 2.0):
        out = ctl.update(t, [0.95, 0.95])
        assert out.positions.tolist() == [0.9, 0.9] and out.velocities.tolist() == [0.0, 0.0]
    assert ctl.timed_out == 1 and ctl.time_left(2.0) is None
    with pytest.raises(ValueError, match='cmd_timeout'):
        JtcParams(cmd_timeout=-0.1)
    for bad in (NAN, math.inf, True):
        with pytest.raises(ValueError, match='cmd_timeout'):
            JtcParams(cmd_timeout=bad)


def test_hold_and_reset_drop_the_trajectory():
    ctl = head(interpolate_from_desired_state=True)
    ctl.update(0.0, [0.0, 0.0])
    ctl.receive(msg(JOINTS, pt(1.0, [1.0, 1.0])), 0.0)
    ctl.update(0.5, [0.0, 0.0])
    ctl.hold([0.1, 0.2])
    out = ctl.update(0.6, [0.0, 0.0])
    assert out.positions.tolist() == [0.1, 0.2] and not out.active
    assert ctl.update(5.0, [0.0, 0.0]).positions.tolist() == [0.1, 0.2]
    # After a reset (sim time back to 0) a message starts from the reset position at once.
    ctl.reset([0.4, 0.4])
    ctl.receive(msg(JOINTS, pt(1.0, [1.4, 1.4])), 0.0)
    np.testing.assert_allclose(ctl.update(0.5, [0.4, 0.4]).positions, 0.4)
    np.testing.assert_allclose(ctl.update(1.0, [0.4, 0.4]).positions, 0.9)


# -- options of the update -------------------------------------------------------------------

def test_with_an_update_period_the_command_is_for_the_end_of_the_period():
    ctl = JointTrajectoryController(JOINTS, has_velocity_state=False, update_period=0.01)
    ctl.update(1.0, [0.0, 0.0])
    ctl.receive(msg(JOINTS, pt(1.0, [1.0, 1.0])), 1.0)
    np.testing.assert_allclose(ctl.update(1.0, [0.0, 0.0]).positions, 0.01)
    np.testing.assert_allclose(ctl.update(1.5, [0.0, 0.0]).positions, 0.51)
    assert ctl.update(1.99, [0.0, 0.0]).positions.tolist() == [1.0, 1.0]


def test_a_continuous_joint_starts_the_short_way_round():
    ctl = JointTrajectoryController(JOINTS, has_velocity_state=False,
                                    angle_wraparound=[True, False])
    ctl.update(0.0, [3.0, 3.0])
    ctl.receive(msg(JOINTS, pt(1.0, [-3.0, -3.0])), 0.0)
    out = ctl.update(0.0, [3.0, 3.0])
    np.testing.assert_allclose(out.velocities, [2.0 * math.pi - 6.0, -6.0])
    np.testing.assert_allclose(math.remainder(out.positions[0] - 3.0, 2.0 * math.pi), 0.0,
                               atol=1e-12)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match='distinct'):
        JointTrajectoryController(['a', 'a'])
    with pytest.raises(ValueError, match='measured_velocities'):
        wheels().update(0.0, [0.0, 0.0])
    with pytest.raises(ValueError, match='2 values'):
        head().update(0.0, [0.0])
    with pytest.raises(ValueError, match='now'):
        head().update(NAN, [0.0, 0.0])
