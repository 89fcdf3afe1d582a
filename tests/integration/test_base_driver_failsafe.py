"""base_driver on the simulated robot when things go wrong: the driver dies at full speed, or the
wheels are blocked while a goal runs.

Each wheel command runs on to a stop (its last point at rest), so a dead driver leaves the base
at rest where its last command ends; its set-points are anchored to the measured wheels, so
wheels held back do not leap to where the plan ran meanwhile. Everything is measured on the
simulator's ground truth (sim/robot_pose) and its joint states. Waits are in simulated time.
"""

import math
import time

from geometry_msgs.msg import PoseStamped, TwistStamped
from head_kinematics.description import load_description, WHEEL_JOINTS
from head_kinematics.ros_utils import stamp_to_sec
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from support.rosgraph import (new_domain_id, NodeProcess, Probe, SENSOR_RECORD_QOS, wait_for,
                              wait_for_time)
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.integration

BASE = load_description().base
RIM = 0.5 * BASE.wheel_diameter


class Rig:
    def __init__(self):
        self.domain = new_domain_id()
        self.sim = NodeProcess('sim_bridge', 'sim_bridge', self.domain,
                               params={'camera_rate': 1.0})
        self.driver = NodeProcess('base_driver', 'base_driver', self.domain)
        p = self.probe = Probe(self.domain, name='base_failsafe_probe')
        self.truth = p.recorder(PoseStamped, 'sim/robot_pose', qos=SENSOR_RECORD_QOS)
        self.joints = p.recorder(JointState, 'joint_states', qos=SENSOR_RECORD_QOS)
        self.clock = p.recorder(Clock, '/clock', keep=10)
        self.cmd_pub = p.publisher(TwistStamped, 'cmd_vel')
        self.goal_pub = p.publisher(PoseStamped, 'base_driver/goal')
        self.hold = p.client(SetBool, 'sim_bridge/hold_wheels')
        self.commands = p.recorder(JointTrajectory, 'wheel_controller/joint_trajectory')
        for pub in (self.cmd_pub, self.goal_pub):
            p.wait_for_subscribers(pub, timeout=30.0)
        self.truth.wait(10, timeout=30.0)
        self.commands.wait(5, timeout=30.0)    # the driver hears the wheels and commands them

    def close(self):
        codes = []
        if self.driver.alive():
            codes.append(self.driver.stop())
        codes.append(self.sim.stop())
        self.probe.close()
        return codes

    def now(self):
        return stamp_to_sec(self.truth.last().header.stamp)

    def wait_sim(self, duration):
        end = self.now() + duration
        wait_for_time(self.now, end, f'{duration} s sim time')
        return self.now()

    def track(self, t0):
        """(t, xy, speed) of the ground truth since ``t0``."""
        msgs = [m for m in self.truth.snapshot() if stamp_to_sec(m.header.stamp) >= t0]
        t = np.array([stamp_to_sec(m.header.stamp) for m in msgs])
        xy = np.array([(m.pose.position.x, m.pose.position.y) for m in msgs])
        speed = np.hypot(*np.gradient(xy, t, axis=0).T)
        return t, xy, speed

    def wheel_accelerations(self, t0):
        """Largest wheel acceleration (rad/s^2) in the joint states since ``t0``, over 25 ms."""
        msgs = [m for m in self.joints.snapshot() if stamp_to_sec(m.header.stamp) >= t0]
        t = np.array([stamp_to_sec(m.header.stamp) for m in msgs])
        rates = np.array([[m.velocity[m.name.index(n)] for n in WHEEL_JOINTS] for m in msgs])
        k = 3
        return np.max(np.abs(rates[k:] - rates[:-k]) / (t[k:] - t[:-k])[:, None])

    def drive(self, speed, seconds):
        """Stream cmd_vel at 20 Hz for ``seconds`` of simulated time."""
        msg = TwistStamped()
        msg.twist.linear.x = speed
        end = self.now() + seconds
        while self.now() < end:
            msg.header.stamp = self.clock.last().clock
            self.cmd_pub.publish(msg)
            time.sleep(0.05)


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def test_held_wheels_are_reported_and_do_not_leap_when_let_go(rig):
    rig.wait_sim(0.5)
    start = rig.truth.last().pose.position
    msg = PoseStamped()
    msg.header.frame_id = 'base_link'
    msg.header.stamp = rig.truth.last().header.stamp
    msg.pose.position.x = 1.5
    msg.pose.orientation.w = 1.0
    rig.goal_pub.publish(msg)
    rig.wait_sim(0.5)
    assert rig.probe.call(rig.hold, SetBool.Request(data=True)).success
    t_hold = rig.now()
    rig.wait_sim(2.0)
    held_at = rig.truth.last().pose.position
    assert rig.probe.call(rig.hold, SetBool.Request(data=False)).success
    t_free = rig.now()
    wait_for(lambda: 'not following' in rig.driver.output(), 10.0, 'the fault report')
    # It goes on to the goal from where it was held, within the wheels' acceleration.
    deadline = time.monotonic() + 60.0
    while True:
        t_end = rig.wait_sim(0.5)
        t, xy, speed = rig.track(t_end - 0.5)
        if np.all(speed < 0.005):
            break
        assert time.monotonic() < deadline, 'the base did not come to rest'
    accel = rig.wheel_accelerations(t_free - 0.05)
    went = math.hypot(rig.truth.last().pose.position.x - start.x,
                      rig.truth.last().pose.position.y - start.y)
    held = math.hypot(held_at.x - start.x, held_at.y - start.y)
    print(f'held {t_free - t_hold:.1f} s at {held:.3f} m; after release: peak wheel '
          f'acceleration {accel:.1f} rad/s^2 (limit {BASE.wheel_max_acceleration:g}), went '
          f'{went:.3f} m of 1.5 m')
    log = rig.driver.output()
    assert accel <= 1.1 * BASE.wheel_max_acceleration, log
    assert went == pytest.approx(1.5, abs=0.02), log


def test_a_killed_driver_leaves_the_base_at_rest_within_a_second(rig):
    # Streamed until the base has driven at 1 m/s for 0.3 s (a late cmd_vel of this process,
    # when the machine is loaded, lets the base brake for a while), then killed mid-stream.
    rig.drive(1.0, 2.0)
    deadline = time.monotonic() + 60.0
    while True:
        rig.drive(1.0, 0.1)
        t, _, speed = rig.track(rig.now() - 0.3)
        if t.size > 5 and np.all(speed > 0.95):
            break
        assert time.monotonic() < deadline, f'never at 1 m/s for 0.3 s: {speed.min():.3f} m/s'
    rig.driver.kill()
    t_kill = rig.now()      # the probe hears sim time a little late: this errs late
    rig.wait_sim(2.5)
    t, xy, speed = rig.track(t_kill - 1.0)
    after = t >= t_kill
    moving = t[after & (speed > 0.01)]
    rest = (moving.max() if moving.size else t_kill) - t_kill
    i_kill = int(np.argmax(after))
    travelled = float(np.linalg.norm(xy[-1] - xy[i_kill]))
    accel = rig.wheel_accelerations(t_kill - 1.0)
    print(f'base_driver killed at 1 m/s: at rest {rest:.3f} s later, {travelled:.3f} m on; '
          f'peak wheel acceleration {accel:.1f} rad/s^2')
    assert rest <= 1.0
    assert travelled <= 0.5
    assert accel <= 1.1 * BASE.wheel_max_acceleration
