"""base_driver on the simulated robot: where the base really goes (sim/robot_pose) for goals,
cmd_vel and bad input, and how well odom follows the ground truth.

One sim_bridge + base_driver pair serves every case (module-scoped); the cases run in file
order and each starts from wherever the previous one left the robot. The sim renders its
cameras at 1 Hz only: nothing here looks at images. Waits are in simulated time.
"""

import math
import time

from base_driver.diff_drive import default_stop_deceleration
from geometry_msgs.msg import PoseStamped, TwistStamped
from head_kinematics.description import ALL_JOINTS, load_description, WHEEL_JOINTS
from head_kinematics.ros_utils import sec_to_stamp, stamp_to_sec
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support.groundtruth import pose_to_matrix, yaw_of
from support.rosgraph import (new_domain_id, node_parameters, NodeProcess, Probe, wait_for,
                              wait_for_time)
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.integration

BASE = load_description().base
PARAMS = node_parameters('base_driver')
# Parameters the checks below depend on, as the node runs them (file, else node default).
CMD_VEL_TIMEOUT = PARAMS.get('cmd_vel_timeout', 0.5)
STOP_DECELERATION = PARAMS.get('stop_deceleration', default_stop_deceleration(BASE))
MAX_GOAL_DISTANCE = PARAMS.get('max_goal_distance', 5.0)
STREAM_TIMEOUT = PARAMS.get('goal_stream_timeout', 0.3)
COMMAND_RATE = PARAMS.get('command_rate', 50.0)
YAW_ACCELERATION = PARAMS.get('yaw_acceleration', 2.5)
# "Still": the base moved less than this in 0.3 s (a tenth of the 1 cm / 1 deg the goal
# checks ask for; what the driver commands is checked exactly, on the set-points). The
# simulated chassis can creep by up to ~1 mm/s on held wheels at some headings.
STILL_M = 1e-3
STILL_RAD = math.radians(0.05)
# s: two steps of the simulated clock (120 Hz; the probe and base_driver each see it one step
# late at worst) and up to 30 ms of message delivery between the processes on a loaded machine.
DELIVERY = 0.05
# m: more than this between where the base went and what its wheels rolled is a skid.
SKID_M = 2e-3


def relative(a, b):
    """Pose b in the frame of pose a (4 x 4), both geometry_msgs/Pose."""
    return np.linalg.inv(pose_to_matrix(a)) @ pose_to_matrix(b)


class Rig:
    def __init__(self):
        self.domain = new_domain_id()
        self.sim = NodeProcess('sim_bridge', 'sim_bridge', self.domain,
                               params={'camera_rate': 1.0})
        self.driver = NodeProcess('base_driver', 'base_driver', self.domain)
        self.probe = Probe(self.domain, name='base_driver_probe')
        p = self.probe
        self.truth = p.recorder(PoseStamped, 'sim/robot_pose')
        self.odom = p.recorder(Odometry, 'odom')
        self.commands = p.recorder(JointTrajectory, 'wheel_controller/joint_trajectory')
        self.joints = p.recorder(JointState, 'joint_states', keep=3000)
        self.clock = p.recorder(Clock, 'clock', keep=10)
        self.goal_pub = p.publisher(PoseStamped, 'base_driver/goal')
        self.cmd_pub = p.publisher(TwistStamped, 'cmd_vel')
        self.joint_pub = p.publisher(JointState, 'joint_states')
        for rec in (self.truth, self.odom, self.commands):
            p.wait_for_publishers(rec, timeout=30.0)
        for pub in (self.goal_pub, self.cmd_pub):
            p.wait_for_subscribers(pub, timeout=30.0)
        self.odom.wait(10, timeout=30.0)
        self.commands.wait(10, timeout=30.0)
        self.truth.wait(10, timeout=30.0)

    def close(self):
        self.probe.close()
        self.driver.stop()
        self.sim.stop()

    def now(self):
        """Simulated time (s) of the newest ground-truth pose."""
        return stamp_to_sec(self.truth.last().header.stamp)

    def wait_sim(self, duration):
        end = self.now() + duration
        wait_for_time(self.now, end, f'{duration} s sim time')

    def seen(self, latency):
        """The ground-truth pose ``latency`` s (sim) before the newest one."""
        msgs = self.truth.snapshot()[-100:]
        t_seen = stamp_to_sec(msgs[-1].header.stamp) - latency
        past = [m for m in msgs if stamp_to_sec(m.header.stamp) <= t_seen]
        return past[-1] if past else msgs[0]

    def wait_still(self, window=0.3, timeout=20.0):
        """Wait until the wheel set-points have held and the base has not moved for
        ``window`` s of sim time; its pose then."""
        def still():
            msgs = self.truth.snapshot()[-200:]
            t_end = stamp_to_sec(msgs[-1].header.stamp)
            old = [m for m in msgs if stamp_to_sec(m.header.stamp) <= t_end - window]
            if not old or moved(old[-1].pose, msgs[-1].pose) != (0, 0):
                return False
            commands = [m for m in self.commands.snapshot()[-50:]
                        if stamp_to_sec(m.header.stamp) >= t_end - window]
            return len(commands) >= 3 and all(
                m.points[0].positions == commands[-1].points[0].positions for m in commands)
        wait_for(still, timeout, 'the base to come to rest')
        return self.truth.last()

    def goal(self, yaw=0.0, distance=0.0, stamp=None, frame='base_link', position=None,
             orientation=None):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.truth.last().header.stamp if stamp is None else stamp
        msg.pose.position.x = distance
        if position is not None:
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
        q = msg.pose.orientation
        q.x, q.y, q.z, q.w = orientation or (0.0, 0.0, math.sin(0.5 * yaw),
                                             math.cos(0.5 * yaw))
        self.goal_pub.publish(msg)

    def run_goal(self, yaw, distance):
        """Send a goal, wait until the base has done it; (pose before, pose after)."""
        before = self.wait_still()
        self.goal(yaw, distance)
        self.wait_sim(0.2)
        return before, self.wait_still()


def at_stamp(recorder, stamp, timeout=5.0, tolerance=0.0):
    """The message of ``recorder`` with exactly this header stamp (odom and sim/robot_pose
    are both stamped with the joint-state instants).

    With ``tolerance`` > 0 s, once the recorder has heard past ``stamp``, the nearest message
    within ``tolerance`` will do: joint_states reach base_driver best effort, so on a loaded
    machine the reading of that instant may never arrive. Only for a base at rest around
    ``stamp``, where every message near it tells the same pose."""
    t = stamp_to_sec(stamp)
    found = []

    def look():
        msgs = recorder.snapshot()[-500:]
        found[:] = [m for m in msgs if m.header.stamp == stamp][:1]
        if found or tolerance <= 0.0 or not msgs or stamp_to_sec(msgs[-1].header.stamp) < t:
            return bool(found)
        nearest = min(msgs, key=lambda m: abs(stamp_to_sec(m.header.stamp) - t))
        if abs(stamp_to_sec(nearest.header.stamp) - t) <= tolerance:
            found[:] = [nearest]
        return bool(found)
    what = f'a message stamped {t:.4f} s' + (f' (+- {tolerance:g} s)' if tolerance else '')
    wait_for(look, timeout, what)
    return found[0]


def moved(a, b):
    """(metres, radians) the base moved between two poses, each zeroed below 'still'."""
    rel = relative(a, b)
    dist = float(np.hypot(rel[0, 3], rel[1, 3]))
    turn = abs(math.atan2(rel[1, 0], rel[0, 0]))
    return (dist if dist > STILL_M else 0, turn if turn > STILL_RAD else 0)


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def test_quarter_turn_goal_turns_the_robot_90_degrees(rig):
    before, after = rig.run_goal(math.radians(90.0), 0.0)
    turn = math.degrees(yaw_of(after.pose) - yaw_of(before.pose))
    print(f'90 deg goal: turned {turn:.4f} deg')
    assert turn == pytest.approx(90.0, abs=1.0)
    rel = relative(before.pose, after.pose)
    assert math.hypot(rel[0, 3], rel[1, 3]) < 0.01     # in place


def test_one_metre_goal_moves_the_robot_one_metre_ahead(rig):
    before, after = rig.run_goal(0.0, 1.0)
    rel = relative(before.pose, after.pose)
    print(f'1 m goal: {rel[0, 3]:.5f} m ahead, {rel[1, 3]:+.5f} m sideways')
    assert rel[0, 3] == pytest.approx(1.0, abs=0.01)
    assert abs(rel[1, 3]) < 0.01
    assert abs(math.degrees(yaw_of(after.pose) - yaw_of(before.pose))) < 1.0


def bad_goals():
    yaw = 0.5
    q = (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
    return {
        'nan distance': dict(distance=math.nan, yaw=yaw),
        'inf quaternion': dict(distance=0.5, orientation=(0.0, 0.0, math.inf, 1.0)),
        'beyond max_goal_distance': dict(distance=MAX_GOAL_DISTANCE + 0.5),
        'frame odom': dict(distance=0.5, yaw=yaw, frame='odom'),
        'empty frame': dict(distance=0.5, yaw=yaw, frame=''),
        'stamp in the future': dict(distance=0.5, yaw=yaw, future=2.0),
        'stamp too old': dict(distance=0.5, yaw=yaw, future=-5.0),
        'zero stamp': dict(distance=0.5, yaw=yaw, stamp=sec_to_stamp(0.0)),
        'quaternion norm 0.8': dict(distance=0.5, orientation=tuple(0.8 * v for v in q)),
        'tilted quaternion': dict(distance=0.5, orientation=(math.sin(0.2), 0.0, 0.0,
                                                             math.cos(0.2))),
        'sideways offset': dict(position=(0.5, 0.3, 0.0), yaw=yaw),
    }


REASONS = {
    'nan distance': 'non-finite', 'inf quaternion': 'non-finite',
    'beyond max_goal_distance': 'max_goal_distance', 'frame odom': "frame_id 'odom'",
    'empty frame': "frame_id ''", 'stamp in the future': 'in the future',
    'stamp too old': 'old', 'zero stamp': 'zero stamp', 'quaternion norm 0.8': 'norm',
    'tilted quaternion': 'tilts', 'sideways offset': 'moves only along x',
}


def assert_nothing_moves(rig, send, reason):
    rest = rig.wait_still()
    held = rig.commands.last().points[0].positions
    mark = len(rig.commands)
    send()
    rig.wait_sim(0.3)
    after = rig.commands.snapshot()[mark:]
    assert len(after) >= 5, 'the driver stopped streaming set-points'
    assert all(list(m.points[0].positions) == list(held) for m in after)
    assert moved(rest.pose, rig.truth.last().pose) == (0, 0)
    assert rig.driver.alive()
    wait_for(lambda: reason in rig.driver.output(), 5.0, f'a warning naming {reason!r}')


@pytest.mark.parametrize('kind', list(bad_goals()))
def test_bad_goal_leaves_the_robot_still(rig, kind):
    args = dict(bad_goals()[kind])
    future = args.pop('future', None)

    if future is not None and future < 0.0:
        rig.wait_sim(max(0.0, 0.5 - future - rig.now()))   # a past stamp needs a past

    def send():
        if future is not None:
            args['stamp'] = sec_to_stamp(rig.now() + future)
        rig.goal(**args)
    assert_nothing_moves(rig, send, REASONS[kind])


@pytest.mark.parametrize('value', [math.nan, math.inf])
def test_bad_cmd_vel_leaves_the_robot_still(rig, value):
    msg = TwistStamped()            # zero stamp: now
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x = 0.3
    msg.twist.angular.z = value
    assert_nothing_moves(rig, lambda: rig.cmd_pub.publish(msg), 'cmd_vel dropped: non-finite')


@pytest.mark.parametrize('kind', ['nan wheel', 'unknown joint', 'short position array'])
def test_bad_joint_states_leave_the_robot_still(rig, kind):
    msg = JointState()
    msg.header.stamp = sec_to_stamp(rig.now() + 0.002)
    msg.name = list(ALL_JOINTS)
    msg.position = [0.0] * 8
    msg.velocity = [0.0] * 8
    if kind == 'nan wheel':
        msg.position[6] = math.nan
        reason = 'non-finite position'
    elif kind == 'unknown joint':
        # Joints of some other robot part: ignored (logged once), whatever their values.
        msg.name, msg.position, msg.velocity = ['third_wheel', 'caster'], [5.0, 5.0], []
        reason = "ignoring joint 'third_wheel'"
    else:
        msg.position = [0.0] * 7
        reason = '7 positions for 8 names'
    assert_nothing_moves(rig, lambda: rig.joint_pub.publish(msg), reason)


def test_goal_resent_every_cycle_is_not_counted_twice(rig):
    # A controller steering to a fixed spot resends, at 30 Hz, the remaining motion relative to
    # the base pose at its stamp (which it knows 50 ms late); the base must end on the spot.
    start = rig.wait_still()
    start2world = pose_to_matrix(start.pose)
    heading = math.radians(-45.0)
    spot = start2world @ np.array([0.6 * math.cos(heading), 0.6 * math.sin(heading), 0.0, 1.0])
    spot_heading = yaw_of(start.pose) + heading
    deadline = rig.now() + 4.0
    while rig.now() < deadline:
        seen = rig.seen(0.05)
        base2world = pose_to_matrix(seen.pose)
        yaw = math.remainder(spot_heading - yaw_of(seen.pose), 2 * math.pi)
        local = np.linalg.inv(base2world) @ spot
        # Rotate first, then the distance along the new heading.
        distance = local[0] * math.cos(yaw) + local[1] * math.sin(yaw)
        rig.goal(yaw, distance, stamp=seen.header.stamp)
        time.sleep(1.0 / 30.0)
    end = rig.wait_still()
    p = end.pose.position
    assert math.hypot(p.x - spot[0], p.y - spot[1]) < 0.01
    assert math.degrees(abs(math.remainder(yaw_of(end.pose) - spot_heading, 2 * math.pi))) < 1.0


def _stream_moving_heading(rig, rate, seconds):
    """Resend the turn toward a heading moving at ``rate`` (rad/s) at 30 Hz for ``seconds`` of
    simulated time, each relative to the pose seen 50 ms before; (t0, heading0, times sent,
    t_end, pose at rest after)."""
    start = rig.wait_still()
    t0 = stamp_to_sec(start.header.stamp)
    heading0 = yaw_of(start.pose) + math.radians(5.0)
    sent = []
    while rig.now() < t0 + seconds:
        seen = rig.seen(0.05)
        stamp = stamp_to_sec(seen.header.stamp)
        rig.goal(math.remainder(heading0 + rate * (stamp - t0) - yaw_of(seen.pose),
                                2 * math.pi), 0.0, stamp=seen.header.stamp)
        sent.append(rig.now())
        time.sleep(1.0 / 30.0)
    t_end = rig.now()
    return t0, heading0, sent, t_end, rig.wait_still()


def test_goal_stream_of_a_moving_heading_turns_the_robot_steadily(rig):
    # In-situ tracking: the heading to hold moves at 10 deg/s; the controller resends the turn
    # toward it at 30 Hz, relative to the pose it saw 50 ms before. This process stands in for
    # the controller: when the machine held it up for most of goal_stream_timeout (the driver
    # would rightly brake), the stream is not the one meant and is run again.
    rate = math.radians(10.0)
    for _ in range(3):
        t0, heading0, sent, t_end, end = _stream_moving_heading(rig, rate, 3.0)
        gap = np.diff(sent).max()
        print(f'longest gap between goals {gap:.3f} s (sim)')
        if gap < 0.6 * STREAM_TIMEOUT:
            break
    else:
        raise AssertionError(f'this process never streamed the goals without a gap of '
                             f'{0.6 * STREAM_TIMEOUT:.2f} s or more (sim time)')
    poses = [m for m in rig.truth.snapshot()[-2000:]
             if t0 + 1.5 <= stamp_to_sec(m.header.stamp) <= t_end - 0.1]
    t = np.array([stamp_to_sec(m.header.stamp) for m in poses])
    yaw = np.unwrap([yaw_of(m.pose) for m in poses])
    # Yaw rate over 0.1 s windows: steady at the heading's rate, never stopping or reversing.
    k = 12
    w = (yaw[k:] - yaw[:-k]) / (t[k:] - t[:-k])
    print(f'yaw rate {math.degrees(w.mean()):.2f} deg/s, from {math.degrees(w.min()):.2f} to '
          f'{math.degrees(w.max()):.2f} deg/s')
    assert abs(w.mean() - rate) < math.radians(1.0)
    assert np.all(np.abs(w - rate) < 0.5 * rate)
    lag = heading0 + rate * (t - t0) - yaw
    assert np.all(np.abs(lag) < math.radians(2.0))
    # When the goals stop the robot brakes and stays, past the last goal by no more than it
    # turns until it notices (goal_stream_timeout) and brakes.
    overrun = math.remainder(yaw_of(end.pose) - (heading0 + rate * (t_end - t0)), 2 * math.pi)
    bound = rate * (STREAM_TIMEOUT + 0.05) + rate ** 2 / (2 * YAW_ACCELERATION)
    print(f'overrun after the stream {math.degrees(overrun):.2f} deg (bound '
          f'{math.degrees(bound):.2f} deg)')
    assert -math.radians(0.5) < overrun < bound + math.radians(0.5)


def test_odometry_follows_the_ground_truth_over_5m_with_turns(rig):
    legs = [(0.0, 1.2), (90.0, 1.0), (120.0, 1.3), (-75.0, 0.8), (-150.0, 0.7)]
    assert sum(d for _, d in legs) == pytest.approx(5.0)
    start = rig.wait_still()
    # wait_still: at rest for 0.3 s up to the stamp, and nothing moves it until the next goal.
    odom0 = at_stamp(rig.odom, start.header.stamp, tolerance=0.1)
    path = 0.0
    checked = 0
    for yaw, distance in legs:
        _, end = rig.run_goal(math.radians(yaw), distance)
        path += distance
        odom = at_stamp(rig.odom, end.header.stamp, tolerance=0.1)
        est = relative(odom0.pose.pose, odom.pose.pose)
        true = relative(start.pose, end.pose)
        error = math.hypot(est[0, 3] - true[0, 3], est[1, 3] - true[1, 3])
        print(f'after {path:.1f} m: odom off the ground truth by {error * 1e3:.2f} mm')
        assert error <= 0.02 * path
        heading_error = math.atan2(est[1, 0], est[0, 0]) - math.atan2(true[1, 0], true[0, 0])
        assert abs(math.degrees(math.remainder(heading_error, 2 * math.pi))) < 1.0
        checked += 1
    assert checked == len(legs)
    # The odometry message itself: frames and a filled covariance.
    msg = rig.odom.last()
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    cov = np.array(msg.pose.covariance).reshape(6, 6)
    assert np.all(np.diag(cov) > 0.0) and np.allclose(cov, cov.T)


def test_cmd_vel_then_silence_stops_the_robot(rig):
    """cmd_vel at 0.5 m/s, then silence: the base holds the speed until it must brake to be at
    rest when the command expires (cmd_vel_timeout), brakes on its wheels and is at rest
    (ground truth) within 0.6 s of the last cmd_vel.

    The wheel servo follows the streamed set-points (positions with rates, due at stamp +
    time_from_start), so what is left after the commanded rest at cmd_vel_timeout is message
    delivery and the clock's steps.
    """
    speed = 0.5
    rim_acceleration = BASE.wheel_max_acceleration * 0.5 * BASE.wheel_diameter
    stop_time = speed / STOP_DECELERATION
    rig.wait_still()
    msg = TwistStamped()
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x = speed
    end = rig.now() + 1.5      # sim time: long enough to reach the speed
    while rig.now() < end:
        msg.header.stamp = rig.clock.last().clock
        rig.cmd_pub.publish(msg)
        last = stamp_to_sec(msg.header.stamp)
        time.sleep(0.05)
    rig.wait_sim(2.0)
    poses = rig.truth.snapshot()[-1500:]
    t = np.array([stamp_to_sec(m.header.stamp) for m in poses])
    xy = np.array([(m.pose.position.x, m.pose.position.y) for m in poses])
    v = np.hypot(*np.gradient(xy, t, axis=0).T)
    assert np.interp(last, t, v) == pytest.approx(speed, abs=0.02)   # it did run at 0.5 m/s
    # The command holds until the stop must begin (counted from its stamp, `last`).
    brake_at = last + CMD_VEL_TIMEOUT - stop_time
    assert np.interp(brake_at - 0.02, t, v) == pytest.approx(speed, abs=0.02)
    moving = t[(t > last) & (v > 0.01)]
    stopped_at = moving.max() - last
    bound = CMD_VEL_TIMEOUT + 0.1     # 0.6 s with the reference parameters
    print(f'cmd_vel {speed} m/s: at rest {stopped_at:.3f} s after the last command (bound '
          f'{bound:.3f} s; braking {stop_time:.3f} s)')
    assert stopped_at <= bound
    # It stopped on its wheels: over the stop the ground truth went as far as the wheels rolled
    # (no skid), and it never braked harder than the wheels can.
    t_brake = brake_at - 0.05
    joints = [m for m in rig.joints.snapshot()[-1500:] if stamp_to_sec(m.header.stamp) > t_brake]
    first = at_stamp(rig.truth, joints[0].header.stamp)
    wheels = [[m.position[m.name.index(n)] for n in WHEEL_JOINTS] for m in (joints[0], joints[-1])]
    rolled = np.mean(np.subtract(wheels[1], wheels[0])) * 0.5 * BASE.wheel_diameter
    went = float(np.hypot(*(xy[-1] - (first.pose.position.x, first.pose.position.y))))
    print(f'from {t_brake - last:.2f} s on: base {went * 1e3:.1f} mm, wheels rolled '
          f'{rolled * 1e3:.1f} mm')
    assert went == pytest.approx(rolled, abs=SKID_M)
    after = t > last
    k = 6      # 50 ms of ground truth at 120 Hz
    deceleration = np.max(-(v[after][k:] - v[after][:-k]) / (t[after][k:] - t[after][:-k]))
    print(f'braking at up to {deceleration:.2f} m/s^2 (wheel ramp {rim_acceleration:.2f} m/s^2)')
    assert deceleration < 1.05 * rim_acceleration
    # And it stays there.
    rest = poses[int(np.searchsorted(t, last + stopped_at))]
    assert moved(rest.pose, poses[-1].pose) == (0, 0)


def test_after_a_sim_reset_the_robot_stays_at_the_origin_and_takes_goals(rig):
    from std_srvs.srv import Trigger
    rig.wait_still()
    response = rig.probe.call(rig.probe.client(Trigger, 'sim_bridge/reset'), Trigger.Request())
    assert response.success
    rig.wait_sim(0.5)
    # Not driven back to the wheel angles of before the reset.
    home = rig.wait_still()
    assert math.hypot(home.pose.position.x, home.pose.position.y) < 0.01
    assert abs(math.degrees(yaw_of(home.pose))) < 1.0
    wait_for(lambda: 'wheel angles jumped' in rig.driver.output(), 5.0, 'the reset warning')
    before, after = rig.run_goal(math.radians(-90.0), 0.0)
    assert math.degrees(yaw_of(after.pose) - yaw_of(before.pose)) == pytest.approx(-90.0, abs=1.0)
