"""base_driver without the simulator, on wall time: the test plays ideal wheels (joint_states
report the commanded trajectory as a joint_trajectory_controller samples it), so it can stop
them, which the simulator never does.

Checks the wheel formulas on the commands themselves, the joint_states watchdog, odometry
over readings that came while the driver was held up, and the refusal of bad parameters at
start-up.
"""

import math
import os
import signal

from base_driver.diff_drive import DiffDrive
from base_driver.odometry import Odometry as WheelOdometry
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from head_kinematics.description import load_description
from head_kinematics.ros_utils import stamp_to_sec
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from support.fake_wheels import wait_idle, Wheels
from support.groundtruth import pose_to_matrix
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for

pytestmark = pytest.mark.integration

BASE = load_description().base
# s: long enough that a pause of this test process (a full garbage collection late in a long
# pytest session) does not starve the driver of the readings it plays
JOINT_STATE_TIMEOUT = 1.5


@pytest.fixture(scope='module')
def rig():
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain,
                         params={'use_sim_time': False,
                                 'joint_state_timeout': JOINT_STATE_TIMEOUT})
    probe = Probe(domain, name='base_watchdog_probe')
    wheels = Wheels(probe)
    goal = probe.publisher(PoseStamped, 'base_driver/goal')
    probe.wait_for_subscribers(goal, timeout=30.0)
    probe.wait_for_publishers(wheels.commands, timeout=30.0)
    wheels.commands.wait(5, timeout=30.0)
    yield driver, probe, wheels, goal
    probe.close()
    driver.stop()


def send_goal(probe, pub, yaw, distance):
    msg = PoseStamped()
    msg.header.frame_id = 'base_link'
    msg.header.stamp = probe.node.get_clock().now().to_msg()
    msg.pose.position.x = distance
    msg.pose.orientation.z = math.sin(0.5 * yaw)
    msg.pose.orientation.w = math.cos(0.5 * yaw)
    pub.publish(msg)


def test_holds_the_wheels_where_they_are_at_start(rig):
    _, _, wheels, _ = rig
    assert wheels.setpoints() == pytest.approx((1.0, -2.0))


def test_commanded_wheel_angles_follow_the_papers_formulas(rig):
    driver, probe, wheels, goal = rig
    k = BASE.wheel_separation / BASE.wheel_diameter
    start = wait_idle(wheels)
    send_goal(probe, goal, math.radians(90.0), 0.0)
    wait_for(lambda: wheels.setpoints() != start, 5.0, 'the wheels to start')
    turned = wait_idle(wheels)
    assert 'stale' not in driver.output(), driver.output()
    assert turned[0] - start[0] == pytest.approx(-k * math.pi / 2, abs=1e-9), driver.output()
    assert turned[1] - start[1] == pytest.approx(k * math.pi / 2, abs=1e-9)
    send_goal(probe, goal, 0.0, 0.5)
    wait_for(lambda: wheels.setpoints() != turned, 5.0, 'the wheels to start')
    driven = wait_idle(wheels)
    straight = 2.0 * 0.5 / BASE.wheel_diameter
    assert driven[0] - turned[0] == pytest.approx(straight, abs=1e-9), driver.output()
    assert driven[1] - turned[1] == pytest.approx(straight, abs=1e-9)
    # Wheels that follow the trajectories raise no following alarm.
    assert 'wheels not following' not in driver.output()


def test_watchdog_stops_the_wheels_when_joint_states_stop(rig):
    driver, probe, wheels, goal = rig
    start = wait_idle(wheels)
    send_goal(probe, goal, 0.0, 3.0)
    wait_for(lambda: wheels.setpoints()[0] > start[0] + 2.0, 10.0, 'the base to get going')
    wheels.feeding = False
    held = wait_idle(wheels, timeout=10.0)
    straight = 2.0 * 3.0 / BASE.wheel_diameter
    assert held[0] - start[0] < straight - 1.0      # stopped well short of the goal
    wait_for(lambda: 'joint_states stale' in driver.output(), 5.0, 'the stale warning')
    # While stale, goals are refused and nothing moves.
    send_goal(probe, goal, 1.0, 0.0)
    wait_for(lambda: 'goal dropped: joint_states stale' in driver.output(), 5.0,
             'the refusal')
    assert wait_idle(wheels) == held
    # Readings again: the driver takes goals again, from where the wheels are.
    wheels.feeding = True
    wait_for(lambda: 'joint_states fresh again' in driver.output(), 5.0, 'the recovery')
    # (resent: on a loaded machine the test's own 100 Hz readings may lapse again briefly)
    for _ in range(10):
        send_goal(probe, goal, 0.0, 0.2)
        try:
            wait_for(lambda: wheels.setpoints() != held, 1.0, 'the wheels to start again')
            break
        except TimeoutError:
            pass
    assert wheels.setpoints() != held
    resumed = wait_idle(wheels)
    assert resumed[0] - held[0] == pytest.approx(2.0 * 0.2 / BASE.wheel_diameter, abs=1e-6)
    assert driver.alive()


def test_odometry_is_published_from_the_joint_states(rig):
    _, probe, wheels, _ = rig
    rec = probe.recorder(Odometry, 'odom')
    msg = rec.wait(3, timeout=10.0)
    assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
    assert stamp_to_sec(msg.header.stamp) > 0.0


def test_a_driver_held_up_integrates_every_reading_that_came_meanwhile():
    """A node kept from running (here: SIGSTOP, as a starved process) finds the joint_states
    of that time queued: odometry integrates all of them, not only the newest few."""
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain, params={'use_sim_time': False})
    probe = Probe(domain, name='base_held_up_probe')
    drive = DiffDrive.from_base(BASE)
    try:
        wheels = Wheels(probe, start=(0.0, 0.0))
        odom = probe.recorder(Odometry, 'odom')
        probe.wait_for_publishers(odom, timeout=30.0)
        wait_idle(wheels)
        wait_for(lambda: odom.last() is not None and stamp_to_sec(odom.last().header.stamp) >=
                 wheels.sent[-1][0], 10.0, 'odom of the wheels at rest')
        before = odom.last()
        # Pushed along an S while the driver cannot run: 0.2 s at 0.4 m/s, turning at 2.5
        # rad/s one way, then the other; 20 readings, far more than the sensor-data profile's
        # history of 5.
        duration, speed, rate = 0.2, 0.4, 2.5
        assert max(map(abs, drive.wheel_rates(speed, rate))) < BASE.wheel_max_velocity

        def s_curve(t):
            t = min(max(t - t0, 0.0), duration)
            turn = rate * t if t < duration / 2 else rate * (duration - t)
            return drive.wheel_increments(speed * t, turn)
        first = len(wheels.sent)
        os.kill(driver.proc.pid, signal.SIGSTOP)
        try:
            t0 = probe.node.get_clock().now().nanoseconds * 1e-9 + 0.02
            wheels.script = s_curve
            wait_for(lambda: wheels.sent[-1][0] > t0 + duration + 0.03, 5.0, 'the push')
        finally:
            os.kill(driver.proc.pid, signal.SIGCONT)
        end = wheels.sent[-1][0]
        wait_for(lambda: stamp_to_sec(odom.last().header.stamp) >= end, 10.0,
                 'odom of the readings after the push')
        readings = wheels.sent[first - 1:]
        readings = [r for r in readings if r[0] <= end]

        def integrated(rs):
            o = WheelOdometry(drive)
            for stamp, left, right in rs:
                o.update(stamp, left, right)
            return o.pose
        x, y, theta = integrated(readings)
        moved = np.linalg.inv(pose_to_matrix(before.pose.pose)) @ pose_to_matrix(
            odom.last().pose.pose)
        print(f'{len(readings)} readings; odom moved ({moved[0, 3]:.5f}, {moved[1, 3]:.5f}) m, '
              f'every reading integrated ({x:.5f}, {y:.5f}) m')
        assert (moved[0, 3], moved[1, 3]) == pytest.approx((x, y), abs=1e-4)
        assert math.atan2(moved[1, 0], moved[0, 0]) == pytest.approx(theta, abs=1e-4)
        # What losing all but the newest five of them would have given: far off.
        lost = integrated(readings[:1] + readings[-5:])
        assert math.hypot(lost[0] - x, lost[1] - y) > 5e-3
        assert driver.alive()
    finally:
        probe.close()
        driver.stop()


# More turn acceleration than the wheels' ramp allows (rim ramp / half the wheel separation).
TOO_MUCH_YAW_ACCELERATION = 1.5 * BASE.wheel_max_acceleration * BASE.wheel_diameter / \
    BASE.wheel_separation


@pytest.mark.parametrize('name, value', [('max_linear_velocity', 3.0),
                                         ('cmd_vel_timeout', -1.0),
                                         ('yaw_acceleration', TOO_MUCH_YAW_ACCELERATION)])
def test_bad_parameter_is_refused_at_start(name, value):
    proc = NodeProcess('base_driver', 'base_driver', new_domain_id(), params={name: value})
    try:
        proc.proc.wait(30.0)
        out = proc.output()
    finally:
        code = proc.stop()
    assert code == 2, out
    assert name in out, out


def test_cmd_vel_is_twist_stamped_by_default():
    # As Jazzy's diff_drive_controller: geometry_msgs/TwistStamped, its stamp counted.
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain, params={'use_sim_time': False})
    probe = Probe(domain, name='base_stamped_probe')
    try:
        wheels = Wheels(probe, start=(0.0, 0.0))
        cmd = probe.publisher(TwistStamped, 'cmd_vel')
        probe.wait_for_subscribers(cmd, timeout=30.0)
        wheels.commands.wait(5, timeout=30.0)
        msg = TwistStamped()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x = 0.2

        def send(age=0.0):
            stamp = probe.node.get_clock().now().nanoseconds * 1e-9 - age
            msg.header.stamp.sec = int(stamp)
            msg.header.stamp.nanosec = int((stamp % 1.0) * 1e9)
            cmd.publish(msg)
        # Too old to act on: nothing moves.
        send(age=2.0)
        wait_for(lambda: 'cmd_vel dropped' in driver.output(), 5.0, 'the refusal')
        assert wheels.setpoints() == (0.0, 0.0)
        for _ in range(10):
            send()
            wait_for(lambda: True, 0.05)
        wait_for(lambda: wheels.setpoints()[0] > 0.05, 5.0, 'the wheels to roll forward')
        left, right = wheels.setpoints()
        assert left == pytest.approx(right)        # straight: linear.x only
        assert 'cmd_vel as TwistStamped' in driver.output()
    finally:
        probe.close()
        driver.stop()


def test_plain_twist_cmd_vel_by_parameter():
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain,
                         params={'use_sim_time': False, 'use_stamped_cmd_vel': False})
    probe = Probe(domain, name='base_twist_probe')
    try:
        wheels = Wheels(probe, start=(0.0, 0.0))
        cmd = probe.publisher(Twist, 'cmd_vel')
        probe.wait_for_subscribers(cmd, timeout=30.0)
        wheels.commands.wait(5, timeout=30.0)
        msg = Twist()
        msg.angular.z = 0.5
        for _ in range(10):
            cmd.publish(msg)
            wait_for(lambda: True, 0.05)
        wait_for(lambda: wheels.setpoints()[1] > 0.05, 5.0, 'the wheels to turn left')
        left, right = wheels.setpoints()
        assert left == pytest.approx(-right)       # in place: angular.z only
        assert 'cmd_vel as Twist,' in driver.output()
    finally:
        probe.close()
        driver.stop()
