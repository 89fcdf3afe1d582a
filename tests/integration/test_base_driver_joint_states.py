"""base_driver's odometry from joint_states as ros2_control robots publish them, on wall time
without the simulator: the head's broadcaster and each wheel's in messages of their own (the
wheels 5 ms apart, 50 Hz), NaN velocities and efforts, extra joints; and the robot's joint
names by parameter. The wheels are pushed (turning in place at a constant rate) whatever the
driver commands."""

import math

from head_kinematics.description import HEAD_JOINTS, load_description, WHEEL_JOINTS
from head_kinematics.ros_utils import sec_to_stamp, stamp_to_sec
from nav_msgs.msg import Odometry
import pytest
from sensor_msgs.msg import JointState
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for

pytestmark = pytest.mark.integration

BASE = load_description().base
RATE = 1.5       # rad/s, left wheel backward, right forward
NAN = math.nan


class Broadcasters:
    """Publishes, every 10 ms: the head (with a caster) and, every other tick, the left wheel
    at the tick and the right wheel 5 ms later (with a torso joint); or both wheels in one
    message (``split`` false). ``names``: the robot's names (canonical -> robot)."""

    def __init__(self, probe, names=None, split=True):
        self.node = probe.node
        self.names = names or {}
        self.split = split
        self.right_wheel = True
        self.pub = probe.publisher(JointState, 'joint_states')
        self.t0 = self._now()
        self.k = 0
        self.timer = self.node.create_timer(0.01, self._tick)

    def _now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def wheels_at(t, t0):
        return -RATE * (t - t0), RATE * (t - t0)

    def _msg(self, stamp, joints, extra=()):
        msg = JointState()
        msg.header.stamp = sec_to_stamp(stamp)
        msg.name = [self.names.get(n, n) for n, _ in joints] + [n for n, _ in extra]
        msg.position = [float(v) for _, v in joints] + [float(v) for _, v in extra]
        msg.velocity = [NAN] * len(msg.name)
        msg.effort = [NAN] * len(msg.name)
        return msg

    def _tick(self):
        t = self._now()
        self.k += 1
        self.pub.publish(self._msg(t, [(n, 0.0) for n in HEAD_JOINTS], [('caster', 0.3)]))
        if self.k % 2:
            return
        left, _ = self.wheels_at(t, self.t0)
        if not self.split:
            _, right = self.wheels_at(t, self.t0)
            self.pub.publish(self._msg(t, [('left_wheel', left), ('right_wheel', right)]))
            return
        self.pub.publish(self._msg(t, [('left_wheel', left)]))
        if self.right_wheel:
            t_r = t + 0.005
            _, right = self.wheels_at(t_r, self.t0)
            self.pub.publish(self._msg(t_r, [('right_wheel', right)], [('torso', 1.0)]))

    def close(self):
        self.node.destroy_timer(self.timer)


def run(params, split=True, names=None):
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain,
                         params={'use_sim_time': False, **params})
    probe = Probe(domain, name='base_joint_states_probe')
    odom = probe.recorder(Odometry, 'odom')
    probe.wait_for_publishers(odom, timeout=30.0)
    return driver, probe, odom, Broadcasters(probe, names, split)


def yaw_of(msg):
    q = msg.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def check_turning(odom):
    """The odometry turns in place at the wheels' rate, from the first odom message on."""
    omega = BASE.wheel_radius * 2.0 * RATE / BASE.wheel_separation
    wait_for(lambda: len(odom) > 60, 20.0, 'odometry')
    msgs = odom.snapshot()[-40:]
    first, last = msgs[0], msgs[-1]
    dt = stamp_to_sec(last.header.stamp) - stamp_to_sec(first.header.stamp)
    assert dt > 0.15
    assert yaw_of(last) - yaw_of(first) == pytest.approx(omega * dt, abs=1e-6)
    assert last.twist.twist.angular.z == pytest.approx(omega, abs=1e-6)  # rates estimated
    assert abs(last.twist.twist.linear.x) < 1e-6
    assert abs(last.pose.pose.position.x) < 1e-6 and abs(last.pose.pose.position.y) < 1e-6


def test_wheels_from_separate_broadcasters_with_nan_rates_give_the_odometry():
    driver, probe, odom, feed = run({})
    try:
        check_turning(odom)
        # Odometry steps at the instants of both wheels' readings, as they come.
        stamps = [stamp_to_sec(m.header.stamp) for m in odom.snapshot()[-20:]]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert min(b - a for a, b in zip(stamps, stamps[1:])) < 0.01
        # The right wheel's broadcaster stops: no more odometry, a warning naming it.
        feed.right_wheel = False
        wait_for(lambda: 'wheel joints missing: right_wheel (not heard for' in driver.output(),
                 10.0, 'the missing-wheel warning')
        out = driver.output()
        for name in ('caster', 'torso'):
            assert out.count(f"ignoring joint '{name}'") == 1, out
        assert 'joint_states dropped' not in out, out
    finally:
        feed.close()
        probe.close()
        assert driver.stop() == 0
    assert 'Traceback' not in driver.log_path.read_text(errors='replace')


def test_the_robots_joint_names_by_parameter():
    robot = {n: f'head_{n}' for n in HEAD_JOINTS}
    robot.update({n: f'base_{n}' for n in WHEEL_JOINTS})
    names = [robot[n] for n in HEAD_JOINTS + WHEEL_JOINTS]
    driver, probe, odom, feed = run({'joint_names': names}, split=False, names=robot)
    try:
        check_turning(odom)
    finally:
        feed.close()
        probe.close()
        assert driver.stop() == 0
    assert "ignoring joint 'caster'" in driver.log_path.read_text(errors='replace')


def test_invalid_joint_names_are_refused_at_start_up():
    node = NodeProcess('base_driver', 'base_driver', new_domain_id(),
                       params={'joint_names': [f'joint{k}' for k in range(9)]})
    try:
        node.proc.wait(timeout=30.0)
    finally:
        node.stop()
    out = node.log_path.read_text()
    assert node.proc.returncode == 2, out
    assert "parameter 'joint_names'" in out and '9 names given, expected 8' in out
