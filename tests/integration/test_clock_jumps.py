"""Every node on simulated time through a ``/clock`` that jumps back and forward (a simulator
reset, a bag replayed from its start or from later on): the node says so once, its watchdogs
fire on the new timeline, and it goes on working there.

The ``/clock`` comes from the test (``support.fake_clock``), so the jumps are the test's to
make; times below are simulated seconds unless they say otherwise.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS
from head_kinematics.ros_utils import sec_to_stamp, stamp_to_sec
import numpy as np
import pytest
from rclpy.clock import Clock as RclpyClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support.fake_clock import FakeClock
from support.fake_wheels import Wheels
from support.rosgraph import new_domain_id, node_parameters, NodeProcess, Probe, wait_for
from support.stereo_inputs import joint_state, Q, stamped, stereo_images, StereoProbe, TARGET

pytestmark = pytest.mark.integration

TIMEOUT = 10.0


def setpoint_changes(wheels, since):
    """Receive-ordered (stamp s, left rad) of the wheel commands stamped after ``since`` whose
    first set-point differs from the previous command's."""
    out, previous = [], None
    for msg in wheels.commands.snapshot():
        first = tuple(msg.points[0].positions)
        stamp = stamp_to_sec(msg.header.stamp)
        if first != previous and stamp > since:
            out.append((stamp, first[0]))
        previous = first
    return out


class CmdVel:
    """A cmd_vel stream stamped on the fake clock, sent from the probe's thread."""

    def __init__(self, probe, clock):
        self.clock = clock
        self.pub = probe.publisher(TwistStamped, 'cmd_vel')
        self.speed = None
        probe.node.create_timer(0.05, self._send)

    def _send(self):
        if self.speed is None:
            return
        msg = TwistStamped()
        msg.header.frame_id = 'base_link'
        msg.header.stamp = sec_to_stamp(self.clock.now())
        msg.twist.linear.x = self.speed
        self.pub.publish(msg)


def _base_driver_on_fake_clock(name):
    """A base_driver on the test's clock, with ideal wheels at 0: (driver, probe, clock,
    wheels)."""
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain, params={'use_sim_time': True})
    probe = Probe(domain, name=name)
    return driver, probe, FakeClock(probe, start=1000.0), Wheels(probe, start=(0.0, 0.0))


def test_base_driver_on_a_clock_that_jumps_back_and_forward():
    driver, probe, clock, wheels = _base_driver_on_fake_clock('clock_jump_base_probe')
    try:
        cmd = CmdVel(probe, clock)
        probe.wait_for_subscribers(cmd.pub, timeout=30.0)
        wheels.commands.wait(5, timeout=30.0)
        timeout = 0.5       # base_driver's cmd_vel_timeout (config/base_driver.yaml)

        # Rolling on cmd_vel, then the clock jumps back by less than the cmd_vel timeout
        # (which alone would hide it) just as the stream stops: the last cmd_vel now lies in
        # the future, and without the jump handled it would keep the base rolling.
        cmd.speed = 0.3
        wait_for(lambda: wheels.setpoints()[0] > 2.0, 20.0, 'the base rolling')
        cmd.speed = None
        t_jump = clock.now() - 0.9
        clock.jump(-0.9)
        wait_for(lambda: 'clock jumped back' in driver.output(), 30.0, 'the jump logged')
        # At rest on the new timeline within the timeout and a braking's time.
        wait_for(lambda: clock.now() > t_jump + 3.0, 20.0, '3 s after the jump')
        moving = [t for t, _ in setpoint_changes(wheels, t_jump)]
        assert moving and max(moving) < t_jump + timeout + 1.0, (
            f'the wheels were still commanded to move {max(moving) - t_jump:.2f} s after the '
            f'clock jumped back (cmd_vel_timeout {timeout} s)')

        # Handled as a jump: not read as stale readings (their age negative) nor as wheels that
        # stopped following the commands.
        log = driver.output()
        assert log.count('clock jumped back') == 1, log
        assert 'stale' not in log and 'not following' not in log, log

        # Commands stamped on the new timeline drive it again.
        rest = wheels.setpoints()[0]
        cmd.speed = 0.3
        wait_for(lambda: wheels.setpoints()[0] > rest + 1.0, 20.0, 'rolling again')

        # Forward by 5 s while the stream goes on: the watchdogs see the old readings and
        # cmd_vel as old, then fresh ones on the new timeline: the base goes on.
        clock.jump(5.0)
        wait_for(lambda: 'clock jumped forward' in driver.output(), 30.0,
                 'the forward jump logged')
        here = wheels.setpoints()[0]
        wait_for(lambda: wheels.setpoints()[0] > here + 1.0, 20.0, 'rolling after the jump')
        # Silence: at rest within the timeout on the new timeline.
        cmd.speed = None
        t_stop = clock.now()
        wait_for(lambda: clock.now() > t_stop + 3.0, 20.0, '3 s of silence')
        moving = [t for t, _ in setpoint_changes(wheels, t_stop)]
        assert not moving or max(moving) < t_stop + timeout + 1.0
        assert driver.output().count('clock jumped') == 2, driver.output()
        assert driver.alive()
    finally:
        probe.close()
        driver.stop()


def test_base_driver_goal_on_a_clock_that_jumps_back_and_forward():
    """Goal mode: a jump back mid-goal restarts the driver (the goal's plan lies in the new
    timeline's future) and the base holds; a jump forward stops the goal (too old on the new
    timeline); in both cases a goal stamped on the new timeline drives it again."""
    driver, probe, clock, wheels = _base_driver_on_fake_clock('clock_jump_goal_probe')
    try:
        goals = probe.publisher(PoseStamped, 'base_driver/goal')
        probe.wait_for_subscribers(goals, timeout=30.0)
        wheels.commands.wait(5, timeout=30.0)

        def goal(distance):
            msg = PoseStamped()
            msg.header.frame_id = 'base_link'
            msg.header.stamp = sec_to_stamp(clock.now())
            msg.pose.position.x = distance
            msg.pose.orientation.w = 1.0
            goals.publish(msg)

        for jump, word in ((-0.9, 'back'), (5.0, 'forward')):
            start = wheels.setpoints()[0]
            goal(3.0)       # 40 rad of wheel: still rolling when the clock jumps
            wait_for(lambda: wheels.setpoints()[0] > start + 2.0, 20.0, 'the base rolling')
            clock.jump(jump)
            t_jump = clock.now()
            wait_for(lambda: f'clock jumped {word}' in driver.output(), 30.0,
                     f'the {word} jump logged')
            wait_for(lambda: clock.now() > t_jump + 3.0, 20.0, '3 s after the jump')
            moving = [t for t, _ in setpoint_changes(wheels, t_jump)]
            assert not moving or max(moving) < t_jump + 1.0, (
                f'the wheels were still commanded to move {max(moving) - t_jump:.2f} s after '
                f'the clock jumped {word}: {driver.output()}')
            assert wheels.setpoints()[0] < start + 40.0       # the old goal did not go on
            rest = wheels.setpoints()[0]
            goal(0.5)
            wait_for(lambda: wheels.setpoints()[0] > rest + 1.0, 20.0,
                     f'a goal driving after the {word} jump')
            wait_for(lambda: not setpoint_changes(wheels, clock.now() - 0.5), 20.0,
                     'at rest after that goal')
        log = driver.output()
        assert log.count('clock jumped') == 2, log
        assert driver.alive()
    finally:
        probe.close()
        driver.stop()


def _point_at(io, t, q, clock, deadline_s=2.0):
    """Publish /clock ``t``, joint states at ``q`` 10 ms either side of ``t`` (none at ``t``
    itself) and the images of ``t``; the target/point stamped ``t`` (m), or None."""
    clock.publish(Clock(clock=sec_to_stamp(t)))
    for dt in (-0.02, -0.01, 0.01, 0.02):
        io.joints.publish(joint_state(round(t + dt, 6), q))
    io.publish_images(stereo_images(t, q))
    try:
        wait_for(lambda: stamped(io.point, t), deadline_s, f'target/point at {t}')
    except TimeoutError:
        return None
    (msg,) = stamped(io.point, t)
    return np.array([msg.point.x, msg.point.y, msg.point.z])


def test_stereo_perception_never_mixes_the_joint_states_of_two_timelines():
    """A jump back by 0.3 s, well within the joint buffer's 2 s: the head's readings of the old
    timeline still cover the new one's first instants. Images of the new timeline must be
    triangulated with the new readings only, not interpolated between old ones. Then a jump
    forward by 5 s: points come again, on the new time."""
    domain = new_domain_id()
    node = NodeProcess('stereo_perception', 'stereo_perception', domain,
                       params={'use_sim_time': True, 'reliable_images': True})
    probe = Probe(domain, name='clock_jump_stereo_probe')
    try:
        io = StereoProbe(probe)
        io.camera_infos()
        # The old timeline: points come.
        t = 1000.0
        for _ in range(30):
            t = round(t + 0.1, 6)
            io.camera_infos()
            if _point_at(io, t, Q, io.clock) is not None:
                break
        else:
            raise AssertionError(f'no target/point on the first timeline: {node.output()}')
        t1 = t
        # Readings of the old timeline 5 ms off every 10 ms for the next 0.4 s, the head at Q,
        # all in the node's buffer before the jump: a pair at t1 + 0.4 waits for the last of
        # them. The node's executor takes a message per topic in turn, so it may take readings
        # before the /clock sent ahead of them and refuse them as future: they are sent again
        # (the ones it has are older than its newest then, and dropped) until the point comes.
        t_last = round(t1 + 0.4, 6)
        for _ in range(10):
            io.clock.publish(Clock(clock=sec_to_stamp(t_last)))
            for k in range(41):
                io.joints.publish(joint_state(round(t1 + 0.005 + 0.01 * k, 6), Q))
            io.publish_images(stereo_images(t_last, Q))
            try:
                wait_for(lambda: stamped(io.point, t_last), 1.5, "the old timeline's last point")
                break
            except TimeoutError:
                continue
        assert stamped(io.point, t_last), node.output()
        # A burst resent while that point was on its way may still wait in the node's queue:
        # one reading more and a pair before it, triangulated only once every reading sent
        # earlier on the topic has been taken.
        t_mark = round(t1 + 0.41, 6)
        io.joints.publish(joint_state(round(t1 + 0.415, 6), Q))
        io.publish_images(stereo_images(t_mark, Q))
        wait_for(lambda: stamped(io.point, t_mark), 10.0, 'every old reading taken')
        # Back by 0.3 s; on the new timeline the neck has panned 0.05 rad. The node's /clock
        # subscription keeps the newest message only: the pair is sent until the jump is seen.
        for _ in range(20):
            io.clock.publish(Clock(clock=sec_to_stamp(t1 + 0.4)))
            wait_for(lambda: True, 0.2)
            io.clock.publish(Clock(clock=sec_to_stamp(t1 + 0.1)))
            try:
                wait_for(lambda: 'clock jumped back' in node.output(), 1.5, 'the jump logged')
                break
            except TimeoutError:
                continue
        assert 'clock jumped back' in node.output(), node.output()
        q2 = Q.copy()
        q2[0] += 0.05
        got = None
        t2 = t1 + 0.15
        while got is None and t2 < t1 + 0.35:
            got = _point_at(io, round(t2, 6), q2, io.clock)
            t2 += 0.03
        assert got is not None, f'no target/point on the new timeline: {node.output()}'
        assert np.linalg.norm(got - TARGET) < 0.01, (
            f'triangulated at {got}, {np.linalg.norm(got - TARGET):.3f} m from the target: '
            "the old timeline's joint states were used")
        assert node.output().count('clock jumped') == 1, node.output()

        # Forward by 5 s (a bag played from later on): logged, and points come on the new time
        # with the readings of the new time (the neck panned back to Q).
        t3 = round(t2 + 5.0, 6)
        got = None
        for k in range(10):
            got = _point_at(io, round(t3 + 0.03 * k, 6), Q, io.clock)
            if got is not None:
                break
        assert 'clock jumped forward' in node.output(), node.output()
        assert got is not None, f'no target/point after the forward jump: {node.output()}'
        assert np.linalg.norm(got - TARGET) < 0.01, got
        assert node.output().count('clock jumped') == 2, node.output()
        assert node.alive()
    finally:
        probe.close()
        node.stop()


def test_head_state_publisher_forgets_the_readings_of_the_old_timeline():
    """After a jump back, a message with some of the joints must not be completed with the
    other joints' readings of the old timeline (which lie in the new timeline's future)."""
    domain = new_domain_id()
    node = NodeProcess('head_kinematics', 'head_state_publisher', domain,
                       params={'use_sim_time': True})
    probe = Probe(domain, name='clock_jump_head_probe')
    try:
        clock = probe.publisher(Clock, '/clock')
        joints = probe.publisher(JointState, 'joint_states')
        poses = probe.recorder(PoseStamped, 'stereo/left/pose')
        probe.wait_for_subscribers(clock)
        probe.wait_for_subscribers(joints)
        probe.wait_for_publishers(poses)
        t = 1000.0
        while not poses.snapshot():
            assert t < 1003.0, node.output()
            t = round(t + 0.1, 6)
            clock.publish(Clock(clock=sec_to_stamp(t)))
            joints.publish(joint_state(t))
            try:
                wait_for(lambda: poses.snapshot(), 1.0, 'a pose')
            except TimeoutError:
                pass
        t_back = round(t - 5.0, 6)
        clock.publish(Clock(clock=sec_to_stamp(t_back)))
        wait_for(lambda: 'clock jumped back' in node.output(), 30.0, 'the jump logged')
        # The eyes only: the neck's readings are of the old timeline.
        eyes = JointState(name=list(HEAD_JOINTS[2:]))
        eyes.position = [float(v) for v in Q[2:]]
        for k in range(5):
            eyes.header.stamp = sec_to_stamp(round(t_back + 0.01 * k, 6))
            joints.publish(eyes)
        wait_for(lambda: 'neck' in node.output().split('clock jumped back')[-1], TIMEOUT,
                 'the missing neck joints warned')
        assert [m for m in poses.snapshot()
                if stamp_to_sec(m.header.stamp) < t_back + 1.0] == [], (
            'a pose was completed with readings of the old timeline')
        # The whole head on the new timeline: poses again.
        t_new = round(t_back + 0.1, 6)
        clock.publish(Clock(clock=sec_to_stamp(t_new)))
        joints.publish(joint_state(t_new))
        wait_for(lambda: stamped(poses, t_new), TIMEOUT, 'a pose on the new timeline')
        clock.publish(Clock(clock=sec_to_stamp(t_new + 10.0)))
        wait_for(lambda: 'clock jumped forward' in node.output(), TIMEOUT,
                 'the forward jump logged')
        assert node.alive()
    finally:
        probe.close()
        node.stop()


class FakeHead:
    """joint_states of a still robot (every joint at zero) at 100 Hz and, while ``target`` is
    set, target points there (base_link, m) at 30 Hz, both stamped on the fake clock."""

    def __init__(self, probe, clock):
        self.clock = clock
        self.target = None
        self.joints = probe.publisher(JointState, 'joint_states')
        self.points = probe.publisher(PointStamped, 'target/point')
        wall = RclpyClock(clock_type=ClockType.STEADY_TIME)
        probe.node.create_timer(0.01, self._joints, clock=wall)
        probe.node.create_timer(1.0 / 30.0, self._point, clock=wall)

    def _joints(self):
        msg = JointState(name=list(ALL_JOINTS))
        msg.header.stamp = sec_to_stamp(self.clock.now())
        msg.position = [0.0] * len(ALL_JOINTS)
        self.joints.publish(msg)

    def _point(self):
        if self.target is None:
            return
        msg = PointStamped()
        msg.header.stamp = sec_to_stamp(self.clock.now() - 0.05)
        msg.header.frame_id = 'base_link'
        msg.point.x, msg.point.y, msg.point.z = self.target
        self.points.publish(msg)


def status_since(status, t, received=None):
    """gaze/status key-value dicts stamped at or after ``t`` (s) and, with ``received`` (a
    monotonic time), received after it: after a jump back the old timeline's last messages are
    stamped later than the new one's first."""
    return [{kv.key: kv.value for kv in m.status[0].values}
            for m, r in zip(status.snapshot(), list(status.times))
            if stamp_to_sec(m.header.stamp) >= t and (received is None or r >= received)]


def stamps_where(status, key, value, received):
    """Stamps (s) of the gaze/status messages received after ``received`` (monotonic s) whose
    ``key`` is ``value``."""
    return [stamp_to_sec(m.header.stamp)
            for m, r in zip(status.snapshot(), list(status.times))
            if r >= received and {kv.key: kv.value for kv in m.status[0].values}.get(key) == value]


@pytest.mark.parametrize('mode', ['track', 'approach'])
def test_gaze_controller_watchdog_and_search_fire_on_the_new_timeline(mode):
    cfg = node_parameters('gaze_controller')
    timeout, delay = cfg['target_timeout'], cfg['search_delay']
    domain = new_domain_id()
    node = NodeProcess('gaze_controller', 'gaze_controller', domain,
                       params={'use_sim_time': True, 'mode': mode})
    probe = Probe(domain, name='clock_jump_gaze_probe')
    try:
        clock = FakeClock(probe, start=1000.0)
        head = FakeHead(probe, clock)
        status = probe.recorder(DiagnosticArray, 'gaze/status')
        probe.wait_for_subscribers(head.points, timeout=30.0)
        probe.wait_for_publishers(status, timeout=30.0)
        # Tracked: a target 2 m ahead, a little to the left and above the eyes.
        head.target = (2.0, 0.2, 1.4)
        t0 = clock.now()
        wait_for(lambda: any(v.get('target_lost') == '0' for v in status_since(status, t0)),
                 30.0, 'the target tracked')

        # Back by 20 s as the target goes: the loss must count on the new timeline.
        head.target = None
        jumped = time.monotonic()
        clock.jump(-20.0)
        t_jump = clock.now()
        wait_for(lambda: 'clock jumped back' in node.output(), 30.0, 'the jump logged')
        wait_for(lambda: any(v.get('searching') == '1'
                             for v in status_since(status, t_jump, jumped)), 30.0,
                 'the search on the new timeline')
        lost = [t for t in stamps_where(status, 'target_lost', '1', jumped) if t < t_jump + 5.0]
        assert lost, 'the target was not counted lost within 5 s of the jump'
        assert min(lost) <= t_jump + timeout + 0.5, (
            f'the target counted lost {min(lost) - t_jump:.2f} s after the jump '
            f'(target_timeout {timeout} s)')
        searching = [t for t in stamps_where(status, 'searching', '1', jumped)
                     if t < t_jump + 5.0]
        assert searching and min(searching) <= t_jump + timeout + delay + 1.0

        # Points of the new timeline are taken at once: nothing of the old one holds them off.
        head.target = (2.0, -0.1, 1.3)
        resumed = time.monotonic()
        t_back = clock.now()
        wait_for(lambda: any(v.get('target_lost') == '0'
                             for v in status_since(status, t_back, resumed)), 30.0,
                 'the target tracked on the new timeline')
        found = min(t for t in stamps_where(status, 'target_lost', '0', resumed) if t >= t_back)
        assert found <= t_back + 1.0, (
            f'the points of the new timeline were taken only {found - t_back:.2f} s after they '
            f'began: {node.output()}')

        # Forward by 20 s: tracking goes on with the points stamped on the new time.
        clock.jump(20.0)
        t_fwd = clock.now()
        wait_for(lambda: 'clock jumped forward' in node.output(), 30.0,
                 'the forward jump logged')
        wait_for(lambda: any(v.get('target_lost') == '0'
                             for v in status_since(status, t_fwd + 0.5)), 10.0,
                 'the target tracked after the forward jump')
        assert node.alive()
    finally:
        probe.close()
        node.stop()
