"""The strategy-independent gaze cycle (gaze_controller.controller), without ROS: bad input,
target loss, one camera only, modes, strategy switches, latency and base goals (sent only while
the base is needed). The search while the target is lost: test_gaze_search.py."""

import math

from gaze_controller.controller import (BaseOdometry, CycleOutput, GazeController,
                                        TargetPredictor)
from gaze_controller.geometry import HeadGeometry
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest

MODEL = HeadModel()
GEOM = HeadGeometry(MODEL)
BASE = MODEL.description.base
R, D = BASE.wheel_radius, BASE.wheel_separation


def joints(q=None, wheels=(0.0, 0.0), rates=(0.0, 0.0)):
    q = np.zeros(6) if q is None else q
    out = {n: (float(v), 0.0) for n, v in zip(HEAD_JOINTS, q)}
    out['left_wheel'] = (wheels[0], rates[0])
    out['right_wheel'] = (wheels[1], rates[1])
    return out


def controller(**params):
    c = GazeController(MODEL, {'mode': 'track', 'strategy': 'hierarchy',
                               'eye_policy': 'symmetric', 'actuation_lead': 0.0, **params})
    for k in range(13):
        c.on_joint_state(1.0 + k / 120.0, joints())
    return c


def feed(c, point, t, q=None):
    """Joint state at t, then the point stamped t; returns the cycle output."""
    c.on_joint_state(t, joints(q))
    return c.on_target(t, point, t + 0.02)


POINT = np.array([1.5, 0.2, 1.25])


def test_a_point_gives_one_named_cycle_within_the_ranges():
    c = controller()
    out = feed(c, POINT, 1.2)
    assert isinstance(out, CycleOutput)
    assert out.head.shape == (6,) and MODEL.within_limits(out.head)
    assert list(out.desired) == list(HEAD_JOINTS) + ['base_yaw', 'base_forward']
    assert out.goal is None  # track, eyes only: the base is not needed, no goal at all
    assert out.status['mode'] == 'track' and out.status['level'] == 'eyes'
    for key in ('target_age', 'error_u_px', 'error_v_px', 'error_rad'):
        assert math.isfinite(out.status[key])


@pytest.mark.parametrize('point, stamp, reason', [
    ((np.nan, 0.0, 1.0), 1.2, 'non-finite'),
    ((1.0, 0.0), 1.2, 'malformed'),
    ((1.5, 0.0, math.inf), 1.2, 'non-finite'),
    ((1.5, 0.0, 1.25), 0.0, 'zero stamp'),
    ((1.5, 0.0, 1.25), 5.0, 'future'),
    ((1.5, 0.0, 1.25), 0.1, 'old'),
])
def test_bad_points_are_dropped_with_a_reason(point, stamp, reason):
    c = controller()
    result = c.on_target(stamp, point, 1.2)
    assert result[0] is None and reason in result[1]


def test_no_joint_states_no_command():
    c = GazeController(MODEL, {'mode': 'track'})
    result = c.on_target(1.0, POINT, 1.0)
    assert result[0] is None and 'joint_states' in result[1]


def test_repeated_stamp_is_dropped():
    c = controller()
    feed(c, POINT, 1.2)
    result = c.on_target(1.2, POINT, 1.25)
    assert result[0] is None and 'not newer' in result[1]


def test_idle_mode_commands_nothing():
    c = controller(mode='idle')
    out = feed(c, POINT, 1.2)
    assert out.head is None and out.goal is None and out.status['mode'] == 'idle'


def test_target_loss_holds_the_head_and_leaves_a_base_it_did_not_move_alone():
    c = controller(target_timeout=0.5)
    q = np.array([0.1, 0.05, 0.2, 0.0, 0.2, 0.0])
    feed(c, POINT, 1.2, q)
    assert c.check_timeout(1.5) is None
    out = c.check_timeout(1.8)
    assert out is not None and out.goal is None  # the eyes sufficed: the base was never ours
    assert np.array_equal(out.head, q)  # holds the measured pose
    assert c.check_timeout(2.0) is None  # once
    assert c.base_status(2.0)['target_lost'] == 1.0
    out = feed(c, POINT, 2.1, q)
    assert isinstance(out, CycleOutput) and out.status['target_lost'] == 0.0


AHEAD = np.array([2.0, 0.0, 1.25])


def test_approach_goals_flow_while_driving_then_one_zero_goal_on_loss():
    c = controller(mode='approach', target_timeout=0.5)
    goals = [feed(c, AHEAD, 1.2 + k / 30.0).goal for k in range(10)]
    assert all(g is not None and g[2] > 1.0 for g in goals)  # facing it: drives
    out = c.check_timeout(1.2 + 9 / 30.0 + 0.6)
    assert out.goal is not None and out.goal[1:] == (0.0, 0.0)
    assert c.check_timeout(2.5) is None
    # Lost: a pixel of one camera steers the eyes but sends no second stop.
    c.on_joint_state(2.6, joints())
    assert c.on_pixel('left', 2.6, 250.0, 150.0, 2.61).goal is None


def test_one_zero_goal_when_the_base_should_stop_then_nothing():
    c = controller(mode='approach')
    for k in range(5):
        assert feed(c, AHEAD, 1.2 + k / 30.0).goal[2] > 1.0
    # The target now lies the approach distance ahead: arrived, the base should stop.
    outs = [feed(c, np.array([0.6, 0.0, 1.25]), 1.4 + k / 30.0) for k in range(5)]
    assert outs[0].goal is not None and outs[0].goal[1:] == (0.0, 0.0)
    assert all(o.goal is None for o in outs[1:])
    assert all(o.head is not None for o in outs)  # the eyes and head keep tracking


def test_stop_by_mode_idle_sends_a_zero_goal_even_for_a_still_base():
    c = controller()
    assert feed(c, POINT, 1.2).goal is None
    out = c.set_mode('idle', 1.25)
    assert out.goal is not None and out.goal[1:] == (0.0, 0.0)


def test_one_camera_only_turns_both_eyes_together_toward_its_pixel():
    c = controller(single_camera_delay=0.1)
    q = np.zeros(6)
    feed(c, POINT, 1.2, q)
    # Both cameras recently saw it: a lone pixel changes nothing.
    assert c.on_pixel('left', 1.21, 300.0, 150.0, 1.22) is None
    c.on_joint_state(1.4, joints(q))
    out = c.on_pixel('left', 1.4, 300.0, 100.0, 1.41)
    assert isinstance(out, CycleOutput)
    d = out.head - q
    assert d[2] == pytest.approx(d[4]) and d[3] == pytest.approx(d[5])  # conjugate
    assert d[2] < 0.0 and d[3] < 0.0  # u right of centre: pan right; v above: tilt up
    assert d[0] == 0.0 and d[1] == 0.0  # the neck stays


@pytest.mark.parametrize('side, u, v, reason', [
    ('middle', 10.0, 10.0, 'unknown camera'),
    ('left', math.nan, 10.0, 'non-finite'),
    ('left', 900.0, 10.0, 'outside'),
])
def test_bad_pixels_are_dropped(side, u, v, reason):
    c = controller()
    result = c.on_pixel(side, 1.1, u, v, 1.1)
    assert result[0] is None and reason in result[1]


def test_points_seen_before_the_head_was_re_homed_are_dropped():
    """A simulator reset puts the head home: a point from older images belongs to a base_link
    and head pose that no longer exist and must not turn the head."""
    c = controller()
    q = np.array([0.3, 0.0, 0.2, 0.0, 0.2, 0.0])
    feed(c, POINT, 1.2, q)
    c.on_joint_state(1.3, joints())  # home again, faster than the steppers could get there
    result = c.on_target(1.25, POINT, 1.31)
    assert result[0] is None and 're-homed' in result[1]
    assert isinstance(c.on_target(1.3, POINT, 1.32), CycleOutput)


def test_strategy_switch_restarts_from_the_measured_pose():
    c = controller()
    q = np.array([0.2, 0.0, 0.1, 0.0, 0.1, 0.0])
    feed(c, POINT, 1.2, q)
    c.set_params({'eye_policy': 'verge'})
    out = feed(c, POINT, 1.25, q)
    # The neck continues from where it is measured (no jump back to an older command).
    assert out.head[0] == pytest.approx(q[0]) and out.head[1] == pytest.approx(q[1])
    with pytest.raises(ValueError, match='strategy'):
        c.set_params({'strategy': 'no_such_thing'})


def test_mode_idle_holds_and_stops():
    c = controller()
    q = np.array([0.1, 0.0, 0.1, 0.0, 0.1, 0.0])
    feed(c, POINT, 1.2, q)
    out = c.set_mode('idle', 1.25)
    assert out.goal[1:] == (0.0, 0.0) and np.array_equal(out.head, q)
    with pytest.raises(ValueError):
        c.set_mode('dance', 1.3)


def test_a_mode_the_strategy_cannot_run_is_refused_and_nothing_changes():
    still = {'strategy': 'virtual_mechanism', 'virtual_mechanism.include_base': False}
    c = controller(**still)
    with pytest.raises(ValueError, match='include_base'):
        c.set_mode('approach', 1.2)
    assert c.mode == 'track'
    c = controller(strategy='virtual_mechanism')
    c.set_mode('approach', 1.2)
    with pytest.raises(ValueError, match='include_base'):
        c.set_params({'virtual_mechanism.include_base': False})
    assert c.params.get('virtual_mechanism.include_base', True) and c.mode == 'approach'
    with pytest.raises(ValueError, match='include_base'):
        controller(mode='approach', **still)


def test_base_goal_is_relative_to_the_stamp_of_a_turning_base():
    """Images 0.1 s old on a turning base: every resent goal names the same target heading."""
    c = controller(mode='approach', actuation_lead=0.05)
    q = np.zeros(6)
    rate = 0.5  # rad/s, to the left
    wl = -rate * D / (2 * R)
    headings = []
    for k in range(30):
        t = 1.2 + k / 30.0
        c.on_joint_state(t, joints(q, (wl * (t - 1.2), -wl * (t - 1.2)), (wl, -wl)))
        t_img = t - 0.1
        yaw_img = rate * max(t_img - 1.2, 0.0)
        # A still target 15 deg left of the start heading, seen from the base at the image.
        az = math.radians(15.0) - yaw_img
        out = c.on_target(t_img, np.array([2.0 * math.cos(az), 2.0 * math.sin(az), 1.25]), t)
        if k > 4 and isinstance(out, CycleOutput):
            assert out.goal[0] == t_img
            headings.append(yaw_img + out.goal[1])
    assert len(headings) > 10
    assert np.ptp(headings) < 1e-6 and headings[0] == pytest.approx(math.radians(15.0))


def test_odometry_and_predictor():
    odo = BaseOdometry(R, D)
    for k in range(61):
        t = k / 60.0
        odo.update(t, -k * 0.01, k * 0.01)  # turning left in place
    x, y, yaw = odo.pose
    assert yaw == pytest.approx(60 * 0.01 * 2 * R / D) and abs(x) < 1e-12
    assert odo.pose_at(0.5)[2] == pytest.approx(yaw / 2, rel=1e-6)
    odo.update(1.1, 50.0, 50.0)  # a wheel jump (a reset) restarts the frame
    assert odo.pose == (0.0, 0.0, 0.0)
    pred = TargetPredictor(window=0.3, deadband=0.03, max_speed=2.0, jump=0.15)
    for k in range(10):
        pred.update(k / 30.0, np.array([1.0 + 0.3 * k / 30.0, 0.0, 1.0]))
    assert pred.velocity[0] == pytest.approx(0.3)
    pred.update(10 / 30.0, np.array([3.0, 0.0, 1.0]))  # a jump restarts the estimate
    assert np.all(pred.velocity == 0.0)


def test_commands_never_leave_the_joint_ranges():
    rng = np.random.default_rng(9)
    c = controller()
    q = np.zeros(6)
    for k in range(200):
        t = 1.2 + k / 30.0
        point = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 3)])
        out = feed(c, point, t, q)
        if isinstance(out, CycleOutput):
            assert MODEL.within_limits(out.head)
            q = out.head
    assert set(ALL_JOINTS) >= set(HEAD_JOINTS)


# -- joint_states from several broadcasters (ros2_control) ------------------------------------

def head_only(q, velocity=math.nan):
    return {n: (float(v), velocity) for n, v in zip(HEAD_JOINTS, q)}


def test_head_only_and_wheels_only_messages_drive_the_cycle_and_the_odometry():
    c = GazeController(MODEL, {'mode': 'approach', 'strategy': 'hierarchy',
                               'actuation_lead': 0.0})
    rate = 0.5  # rad/s to the left, in place
    wl = -rate * D / (2 * R)
    for k in range(40):  # the head at 100 Hz, the wheels at 50 Hz, 3 ms later
        t = 1.0 + 0.01 * k
        assert c.on_joint_state(t, head_only(np.zeros(6))) is None
        if k % 2 == 0:
            tw = t + 0.003
            assert c.on_joint_state(tw, {'left_wheel': (wl * (tw - 1.0), math.nan),
                                         'right_wheel': (-wl * (tw - 1.0), math.nan)}) is None
    # The odometry starts at the first wheel reading (1.003 s).
    assert c.odometry.pose[2] == pytest.approx(rate * (1.383 - 1.003), abs=1e-9)
    assert c.odometry.twist[1] == pytest.approx(rate, abs=1e-6)  # wheel rates estimated
    out = c.on_target(1.39, AHEAD, 1.4)
    assert isinstance(out, CycleOutput) and out.goal is not None
    assert c.base_status(1.4)['joints_missing'] == 'none'


@pytest.mark.parametrize('mode', ['track', 'approach'])
def test_targets_before_any_wheel_reading_are_served_with_the_base_at_rest(mode):
    """The head's broadcaster can be heard before the wheels' (or a head without a base): the
    cycle runs with the base taken at rest at the origin, and odometry starts at the first
    wheel reading."""
    c = GazeController(MODEL, {'mode': mode, 'strategy': 'hierarchy', 'actuation_lead': 0.05})
    for k in range(13):
        c.on_joint_state(1.0 + k / 120.0, head_only(np.zeros(6)))
    assert c.odometry.stamp is None
    out = c.on_target(1.1, POINT, 1.11)
    assert isinstance(out, CycleOutput) and out.head is not None
    assert np.all(np.isfinite(out.head))


def test_a_target_after_a_head_re_home_that_reset_the_odometry_is_served():
    """A re-homed head (a simulator reset) restarts the odometry; with the wheels in a message
    of their own, the next target can come before their next reading."""
    c = controller()
    q = np.array([0.3, 0.0, 0.2, 0.0, 0.2, 0.0])
    feed(c, POINT, 1.2, q)
    c.on_joint_state(1.3, head_only(np.zeros(6)))  # home again, faster than the steppers can
    assert c.odometry.stamp is None
    out = c.on_target(1.31, POINT, 1.32)
    assert isinstance(out, CycleOutput) and out.head is not None


def test_wheels_in_separate_messages_are_paired_for_the_odometry():
    c = controller()
    speed = 2.0  # rad/s both wheels: straight ahead
    for k in range(30):
        t = 1.2 + 0.02 * k
        c.on_joint_state(t, {'left_wheel': (speed * (t - 1.2), math.nan)})
        c.on_joint_state(t + 0.005, {'right_wheel': (speed * (t + 0.005 - 1.2), math.nan)})
    # Paired at each right-wheel reading, the left one interpolated there: no turn at all.
    assert c.odometry.pose[2] == pytest.approx(0.0, abs=1e-12)
    assert c.odometry.pose[0] == pytest.approx(R * speed * (1.2 + 0.02 * 29 - 1.2), abs=1e-9)
    # A wheel whose readings are too far apart to pair: reported, the odometry waits.
    c.on_joint_state(2.0, {'left_wheel': (1.6, math.nan)})
    assert 'no odometry: left_wheel' in c.on_joint_state(1.9, {'right_wheel': (1.4, math.nan)})


def test_nan_head_velocities_are_estimated_from_the_stepper_positions():
    c = GazeController(MODEL, {'mode': 'track'})
    step = MODEL.description.joint('neck_pan').step
    speed = 0.4  # rad/s, neck pan only; the other joints still
    for k in range(30):
        t = 1.0 + k / 120.0
        q = np.zeros(6)
        q[0] = step * math.floor(speed * (t - 1.0) / step)
        c.on_joint_state(t, head_only(q))
    assert c.head_velocity is not None
    assert c.head_velocity[0] == pytest.approx(speed, abs=0.03)
    assert c.head_velocity[1:] == (0.0,) * 5


def test_a_head_joint_not_heard_for_max_stamp_age_stops_the_cycles_and_is_reported():
    c = controller(max_stamp_age=0.5)
    for k in range(60):  # the eyes' broadcaster goes on, the neck's stopped at 1.1 s
        t = 1.1 + 0.01 * k
        c.on_joint_state(t, {n: (0.0, math.nan) for n in HEAD_JOINTS[2:]})
    result = c.on_target(1.69, POINT, 1.7)
    assert result[0] is None
    assert 'neck_pan (not heard for 0.6' in result[1] and 'neck_tilt' in result[1]
    assert c.base_status(1.7)['joints_missing'].startswith('neck_pan (not heard for 0.6')
    c.on_joint_state(1.7, {n: (0.0, math.nan) for n in HEAD_JOINTS[:2]})
    assert isinstance(c.on_target(1.7, POINT, 1.71), CycleOutput)


def test_a_fresh_controller_with_part_of_the_head_reports_the_joints_never_heard():
    c = GazeController(MODEL, {'mode': 'track'})
    c.on_joint_state(1.0, {n: (0.0, math.nan) for n in HEAD_JOINTS[2:]})
    result = c.on_target(1.0, POINT, 1.0)
    assert result[0] is None and 'neck_pan (never heard), neck_tilt (never heard)' in result[1]
