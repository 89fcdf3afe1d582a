"""The whole suite takes garbage on every subscribed topic: nothing moves, every node lives.

All five nodes run (static scenario) until the robot holds still on the target; then, for each
topic some node subscribes to, the test publishes malformed messages (NaN / infinite values,
wrong array sizes, unknown or duplicated names, wrong encodings or sizes, unknown frames,
implausible stamps) stamped with the current sim time. It then watches half a simulated second
of joint_states and ground truth: no head joint moves by more than two steps, the wheels and
the robot stay put, the target stays where it was, every process still runs and the pipeline
still produces target points and head commands.
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from support.rosgraph import (new_domain_id, NodeProcess, Probe, SENSOR_RECORD_QOS, wait_for,
                              wait_for_time)
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

pytestmark = pytest.mark.integration

HEAD = ['neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt', 'right_eye_pan',
        'right_eye_tilt']
WHEELS = ['left_wheel', 'right_wheel']
STEP = math.radians(0.072)          # one stepper step
HEAD_TOL = 2 * STEP                  # a settled stepper may dither by one step each way
WHEEL_TOL = 0.01                     # rad (0.75 mm at the rim)
POSE_TOL = 0.002                     # m
YAW_TOL = math.radians(0.2)
WATCH = 0.5                          # s of sim time watched after the garbage
NAN = float('nan')
INF = float('inf')

NODES = [('sim_bridge', 'sim_bridge', 'sim_bridge'),
         ('stereo_perception', 'stereo_perception', 'stereo_perception'),
         ('gaze_controller', 'gaze_controller', 'gaze_controller'),
         ('base_driver', 'base_driver', 'base_driver'),
         ('head_kinematics', 'head_state_publisher', 'head_state_publisher')]


def sec(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def time_msg(t):
    t = max(t, 0.0)
    return Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)) % 1_000_000_000)


class Suite:
    """The running suite and a probe watching it."""

    def __init__(self):
        self.domain = new_domain_id()
        self.probe = Probe(self.domain, name='garbage_probe')
        self.procs = {}
        for package, exe, name in NODES:
            params = {'scenario': 'static'} if name == 'sim_bridge' else None
            self.procs[name] = NodeProcess(package, exe, self.domain, params=params)
        p = self.probe
        self.clock = p.recorder(Clock, 'clock', keep=10)
        self.joints = p.recorder(JointState, 'joint_states', SENSOR_RECORD_QOS, keep=3000)
        self.robot = p.recorder(PoseStamped, 'sim/robot_pose', keep=100)
        self.target = p.recorder(PoseStamped, 'sim/target_pose', keep=100)
        self.points = p.recorder(PointStamped, 'target/point')
        self.commands = p.recorder(JointTrajectory, 'head_controller/joint_trajectory')

    def now(self):
        """Latest sim time (s)."""
        return sec(self.clock.last().clock)

    def alive(self):
        return {name: proc.alive() for name, proc in self.procs.items()}

    def head_positions(self, since=None):
        """(N, 8) positions of sim_bridge's joint_states stamped after ``since`` (sim s).

        The probe hears its own garbage too: messages that are not a plausible joint state
        (sizes, names, non-finite values, stamps ahead of the clock) are left out."""
        rows = []
        horizon = self.now() + 0.5
        for msg in reversed(self.joints.snapshot()):      # newest first: stop a second early
            if len(set(msg.name)) != 8 or len(msg.position) != 8:
                continue
            if not all(math.isfinite(v) for v in msg.position):
                continue
            stamp = sec(msg.header.stamp)
            if since is not None and stamp < since - 1.0:
                break
            if stamp > horizon or (since is not None and stamp <= since):
                continue
            index = {n: i for i, n in enumerate(msg.name)}
            if not all(n in index for n in HEAD + WHEELS):
                continue
            rows.append([msg.position[index[n]] for n in HEAD + WHEELS])
        return np.array(rows[::-1]).reshape(-1, 8)

    def stamps_since(self, t0):
        """Stamps (sim s, rounded) of every joint_states message heard after ``t0``."""
        return [round(sec(m.header.stamp), 3) for m in self.joints.snapshot()
                if sec(m.header.stamp) > t0]

    def wait_sim(self, seconds, timeout=30.0):
        """Until the clock and the joint states heard both run ``seconds`` past now.

        The probe takes one message per subscription in turn, so after a stall the 120 Hz
        joint states can trail the clock: waiting for the clock alone counted too few."""
        t_end = self.now() + seconds
        wait_for_time(self.now, t_end, f'{seconds} s of sim time')
        self.wait_heard(t_end, timeout)

    def wait_heard(self, t, timeout=30.0):
        """Until the joint states heard reach sim time ``t``."""
        wait_for(lambda: self.joints_heard_until() >= t, timeout,
                 f'joint_states stamped {t:.3f} s or later')

    def joints_heard_until(self):
        """Stamp (sim s) of the newest plausible joint state heard; looks at the last few."""
        horizon = self.now() + 0.5
        stamps = [sec(m.header.stamp) for m in self.joints.snapshot()[-20:]
                  if len(m.name) == 8 and sec(m.header.stamp) <= horizon]
        return max(stamps, default=-1.0)

    def wait_still(self, hold=1.0, timeout=40.0):
        """Until no joint moved more than a step over the last ``hold`` sim seconds, all of
        them after the gaze controller's first head command (a head at home that nothing
        commanded yet is not holding on the target)."""
        def still():
            commands = self.commands.snapshot()
            since = self.now() - hold
            if not commands or since < sec(commands[0].header.stamp):
                return False
            recent = self.head_positions(since=since)
            if len(recent) < 0.5 * hold * 120:
                return False
            span = recent.max(axis=0) - recent.min(axis=0)
            return np.all(span[:6] <= STEP + 1e-9) and np.all(span[6:] <= WHEEL_TOL)
        wait_for(still, timeout, 'the robot to hold still on the target')

    def close(self):
        codes = {name: proc.stop() for name, proc in self.procs.items()}
        self.probe.close()
        return codes


@pytest.fixture(scope='module')
def suite():
    s = Suite()
    try:
        for rec in (s.clock, s.joints, s.robot, s.target, s.points, s.commands):
            s.probe.wait_for_publishers(rec, timeout=40.0)
        s.clock.wait(1, timeout=40.0)
        s.points.wait(5, timeout=40.0)
        s.wait_still()
        yield s
    finally:
        s.close()


# -- garbage ------------------------------------------------------------------------------------

def trajectory(names, positions, stamp):
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = stamp
    msg.points = [JointTrajectoryPoint(positions=[float(p) for p in positions])]
    return msg


def joint_state(names, positions, stamp, velocities=None):
    msg = JointState(name=list(names), position=[float(p) for p in positions])
    msg.velocity = [float(v) for v in (velocities if velocities is not None
                                       else [0.0] * len(positions))]
    msg.header.stamp = stamp
    return msg


def point(xyz, stamp, frame='base_link'):
    msg = PointStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def pose(xyz, stamp, frame, yaw=0.0):
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
    msg.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.orientation.w = math.cos(yaw / 2)
    return msg


def image(width, height, encoding, stamp, fill=0, step=None, data_len=None, like=None):
    msg = Image(width=width, height=height, encoding=encoding)
    msg.header.stamp = stamp
    msg.header.frame_id = 'left_camera_optical_frame'
    channels = {'rgb8': 3, 'mono16': 2, 'bgr8': 3}.get(encoding, 3)
    msg.step = step if step is not None else width * channels
    n = data_len if data_len is not None else msg.step * height
    msg.data = bytes([fill]) * n
    return msg


def camera_info(stamp, width=400, height=300, k=None):
    msg = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
    msg.header.stamp = stamp
    msg.header.frame_id = 'left_camera_optical_frame'
    msg.k = k if k is not None else [350.0, 0.0, 199.5, 0.0, 350.0, 149.5, 0.0, 0.0, 1.0]
    msg.d = [0.0] * 5
    msg.p = [350.0, 0.0, 199.5, 0.0, 0.0, 350.0, 149.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def twist(vx, wz, stamp):
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x = float(vx)
    msg.twist.angular.z = float(wz)
    return msg


# (case, message type, topic, subscriptions of the suite on it, builder(stamp, now_s) -> msg).
# Each message would move something if it were taken at face value.
CASES = [
    # sim_bridge
    ('head_cmd_nan', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: trajectory(HEAD, [0.3, NAN, 0.3, 0.1, 0.3, 0.1], st)),
    ('head_cmd_inf', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: trajectory(HEAD, [INF] * 6, st)),
    ('head_cmd_wrong_size', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: trajectory(HEAD, [0.3, 0.3, 0.3], st)),
    ('head_cmd_unknown_name', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: trajectory(['neck_yaw', 'left_eye_pan'], [0.3, 0.3], st)),
    ('head_cmd_duplicated_name', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: trajectory(['left_eye_pan', 'left_eye_pan'], [0.3, -0.3], st)),
    ('head_cmd_no_points', JointTrajectory, 'head_controller/joint_trajectory', 1,
     lambda st, t: JointTrajectory(joint_names=HEAD)),
    ('wheel_cmd_nan', JointTrajectory, 'wheel_controller/joint_trajectory', 1,
     lambda st, t: trajectory(WHEELS, [NAN, 5.0], st)),
    ('wheel_cmd_wrong_size', JointTrajectory, 'wheel_controller/joint_trajectory', 1,
     lambda st, t: trajectory(WHEELS, [5.0], st)),
    ('wheel_cmd_unknown_name', JointTrajectory, 'wheel_controller/joint_trajectory', 1,
     lambda st, t: trajectory(['front_wheel', 'right_wheel'], [5.0, 5.0], st)),
    ('wheel_cmd_far_away', JointTrajectory, 'wheel_controller/joint_trajectory', 1,
     lambda st, t: trajectory(WHEELS, [1e6, 1e6], st)),
    ('set_target_nan', PoseStamped, 'sim/set_target_pose', 1,
     lambda st, t: pose([NAN, 0.5, 1.2], st, 'world')),
    ('set_target_unknown_frame', PoseStamped, 'sim/set_target_pose', 1,
     lambda st, t: pose([1.0, -0.8, 1.0], st, 'map')),
    # stereo_perception
    ('image_wrong_encoding', Image, 'stereo/left/image_raw', 1,
     lambda st, t: image(400, 300, 'mono16', st)),
    ('image_unknown_encoding', Image, 'stereo/left/image_raw', 1,
     lambda st, t: image(400, 300, 'yuv_strange', st)),
    ('image_wrong_size', Image, 'stereo/left/image_raw', 1,
     lambda st, t: image(200, 150, 'rgb8', st, fill=200)),
    ('image_short_data', Image, 'stereo/right/image_raw', 1,
     lambda st, t: image(400, 300, 'rgb8', st, data_len=1000)),
    ('image_bad_step', Image, 'stereo/right/image_raw', 1,
     lambda st, t: image(400, 300, 'rgb8', st, step=10)),
    ('camera_info_nan', CameraInfo, 'stereo/left/camera_info', 1,
     lambda st, t: camera_info(st, k=[NAN] * 9)),
    ('camera_info_wrong_size', CameraInfo, 'stereo/left/camera_info', 1,
     lambda st, t: camera_info(st, width=640, height=480)),
    # joint_states: all five nodes subscribe
    ('joints_nan', JointState, 'joint_states', 4,
     lambda st, t: joint_state(HEAD + WHEELS, [NAN] * 8, st)),
    ('joints_wrong_size', JointState, 'joint_states', 4,
     lambda st, t: joint_state(HEAD + WHEELS, [0.2] * 5, st, velocities=[0.0] * 5)),
    ('joints_unknown_names', JointState, 'joint_states', 4,
     lambda st, t: joint_state(['a', 'b', 'c'], [0.2, 0.2, 0.2], st)),
    ('joints_duplicated_names', JointState, 'joint_states', 4,
     lambda st, t: joint_state(['neck_pan'] * 2 + HEAD[2:] + WHEELS, [0.3] * 8, st)),
    ('joints_future_stamp', JointState, 'joint_states', 4,
     lambda st, t: joint_state(HEAD + WHEELS, [0.3] * 8, time_msg(t + 100.0))),
    # gaze_controller
    ('point_nan', PointStamped, 'target/point', 1,
     lambda st, t: point([NAN, 0.5, 1.2], st)),
    ('point_unknown_frame', PointStamped, 'target/point', 1,
     lambda st, t: point([1.0, -0.8, 1.0], st, frame='map')),
    ('point_future_stamp', PointStamped, 'target/point', 1,
     lambda st, t: point([1.0, -0.8, 1.0], time_msg(t + 100.0))),
    ('point_stale_stamp', PointStamped, 'target/point', 1,
     lambda st, t: point([1.0, -0.8, 1.0], time_msg(t - 100.0))),
    ('left_pixel_nan', PointStamped, 'target/left_pixel', 1,
     lambda st, t: point([NAN, 10.0, 0.0], st, frame='left_camera_optical_frame')),
    ('right_pixel_inf', PointStamped, 'target/right_pixel', 1,
     lambda st, t: point([INF, 10.0, 0.0], st, frame='right_camera_optical_frame')),
    # base_driver
    ('goal_nan', PoseStamped, 'base_driver/goal', 1,
     lambda st, t: pose([NAN, 0.0, 0.0], st, 'base_link', yaw=0.5)),
    ('goal_unknown_frame', PoseStamped, 'base_driver/goal', 1,
     lambda st, t: pose([0.5, 0.0, 0.0], st, 'map', yaw=0.5)),
    ('goal_too_far', PoseStamped, 'base_driver/goal', 1,
     lambda st, t: pose([1000.0, 0.0, 0.0], st, 'base_link')),
    ('goal_future_stamp', PoseStamped, 'base_driver/goal', 1,
     lambda st, t: pose([0.5, 0.0, 0.0], time_msg(t + 100.0), 'base_link', yaw=0.5)),
    ('cmd_vel_nan', TwistStamped, 'cmd_vel', 1, lambda st, t: twist(NAN, 0.5, st)),
    ('cmd_vel_inf', TwistStamped, 'cmd_vel', 1, lambda st, t: twist(0.5, INF, st)),
]


TOPICS = {}
for _case, _type, _topic, _subs, _build in CASES:
    TOPICS.setdefault(_topic, (_type, _subs, []))[2].append((_case, _build))


@pytest.fixture(scope='module')
def publishers(suite):
    """One publisher per topic, all matched to the nodes' subscriptions before any test."""
    pubs = {topic: suite.probe.publisher(msg_type, topic)
            for topic, (msg_type, _, _) in TOPICS.items()}
    for topic, (_, subscribers, _) in TOPICS.items():
        suite.probe.wait_for_subscribers(pubs[topic], subscribers, timeout=20.0)
    return pubs


@pytest.mark.parametrize('topic', sorted(TOPICS))
def test_garbage_moves_nothing_and_kills_nobody(suite, publishers, topic):
    """Every kind of garbage for ``topic`` (three of each), then half a sim second watched."""
    pub = publishers[topic]
    cases = TOPICS[topic][2]
    names = ', '.join(case for case, _ in cases)
    t0 = suite.now()
    suite.wait_heard(t0)          # under load the joint states heard can trail the clock
    before = suite.head_positions(since=t0 - 0.3)
    assert len(before), 'no joint_states before the garbage'
    robot0 = suite.robot.last().pose
    target0 = suite.target.last().pose.position
    points0, commands0 = len(suite.points), len(suite.commands)
    for _ in range(3):
        for _, build in cases:
            pub.publish(build(time_msg(suite.now()), suite.now()))
    suite.wait_sim(WATCH)

    after = suite.head_positions(since=t0)
    assert len(after) > 0.5 * WATCH * 120, (
        f'joint_states stopped: {len(after)} from t = {t0:.3f} to {suite.now():.3f} s; '
        f'stamps heard since: {suite.stamps_since(t0)}')
    reference = before.mean(axis=0)
    drift = np.abs(after - reference).max(axis=0)
    moved = {n: round(math.degrees(d), 3) for n, d in zip(HEAD, drift[:6]) if d > HEAD_TOL}
    assert not moved, f'{names}: head joints moved (deg): {moved}'
    assert np.all(drift[6:] <= WHEEL_TOL), f'{names}: wheels moved by {drift[6:]} rad'
    robot = suite.robot.last().pose
    assert math.dist((robot.position.x, robot.position.y),
                     (robot0.position.x, robot0.position.y)) <= POSE_TOL, f'{names}: base moved'
    yaw = 2 * math.atan2(robot.orientation.z, robot.orientation.w)
    yaw0 = 2 * math.atan2(robot0.orientation.z, robot0.orientation.w)
    assert abs(yaw - yaw0) <= YAW_TOL, f'{names}: base turned'
    target = suite.target.last().pose.position
    assert math.dist((target.x, target.y, target.z),
                     (target0.x, target0.y, target0.z)) <= 1e-6, f'{names}: target moved'

    dead = [name for name, ok in suite.alive().items() if not ok]
    assert not dead, f'{names}: {dead} died:\n' + '\n'.join(
        suite.procs[n].output()[-2000:] for n in dead)
    # still working: new target points and head commands keep coming
    wait_for(lambda: len(suite.points) > points0 + 2 and len(suite.commands) > commands0 + 2,
             20.0, 'target points and head commands after the garbage')


def test_every_node_exits_cleanly_after_the_garbage(suite):
    """Last: all five still run, and each stops with exit code 0 on SIGINT."""
    assert all(suite.alive().values()), suite.alive()
    codes = {name: proc.stop() for name, proc in suite.procs.items()}
    assert codes == {name: 0 for name in suite.procs}, codes
