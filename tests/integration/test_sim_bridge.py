"""sim_bridge on the ROS graph: the installed executable, driven through its topics only.

One node process is shared by the tests of this module (each starts with a reset); another is
started only to see a bad parameter refused.
"""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, load_description, WHEEL_JOINTS
from head_kinematics.ros_utils import array_from_image, sec_to_stamp, stamp_to_sec
from support import groundtruth
from support.rosgraph import (new_domain_id, NodeProcess, Probe, wait_for, wait_for_time)
from rclpy.duration import Duration
from sim_bridge.stepper import move_duration

pytestmark = pytest.mark.integration

DESC = load_description()
STEP = DESC.joint('left_eye_pan').step
JOINT_PERIOD = 1.0 / 120.0  # the configured joint_states rate
PHYSICS_DT = 1.0 / 240.0


class Bridge:
    """The running node and the probe's endpoints."""

    def __init__(self, domain):
        self.node = NodeProcess('sim_bridge', 'sim_bridge', domain,
                                params={'stats_period': 1.0, 'orbit_lead_in': 0.5})
        self.probe = probe = Probe(domain)
        self.joints = probe.recorder(JointState, 'joint_states')
        self.clock = probe.recorder(Clock, 'clock')
        self.robot = probe.recorder(PoseStamped, 'sim/robot_pose')
        self.target = probe.recorder(PoseStamped, 'sim/target_pose')
        self.stats = probe.recorder(DiagnosticArray, 'sim/stats')
        self.head = probe.publisher(JointTrajectory, 'head_controller/joint_trajectory')
        self.wheels = probe.publisher(JointTrajectory, 'wheel_controller/joint_trajectory')
        self.set_target = probe.publisher(PoseStamped, 'sim/set_target_pose')
        self.reset_client = probe.client(Trigger, 'sim_bridge/reset')
        self.param_client = probe.client(SetParameters, 'sim_bridge/set_parameters')
        for rec in (self.joints, self.clock, self.robot, self.target, self.stats):
            probe.wait_for_publishers(rec, timeout=30.0)
        for pub in (self.head, self.wheels, self.set_target):
            probe.wait_for_subscribers(pub, timeout=30.0)

    def subscribe_images(self):
        """Record both cameras' images and infos (heavy: only while a test needs them)."""
        self.images = {s: self.probe.recorder(Image, f'stereo/{s}/image_raw', keep=30)
                       for s in ('left', 'right')}
        self.infos = {s: self.probe.recorder(CameraInfo, f'stereo/{s}/camera_info', keep=30)
                      for s in ('left', 'right')}
        for rec in (*self.images.values(), *self.infos.values()):
            self.probe.wait_for_publishers(rec, timeout=30.0)

    def unsubscribe_images(self):
        for rec in (*self.images.values(), *self.infos.values()):
            self.probe.destroy_subscription(rec.subscription)

    def close(self):
        self.probe.close()
        return self.node.stop()

    def reset(self):
        response = self.probe.call(self.reset_client, Trigger.Request())
        assert response.success, response.message
        # Only what was published after the reset counts.
        start = self.sim_time()
        for rec in (self.joints, self.robot, self.target):
            rec.clear()
        wait_for(lambda: len(self.joints) > 3 and self.sim_time() > start, 10.0,
                 'joint_states after the reset')

    def sim_time(self):
        msg = self.clock.last()
        return stamp_to_sec(msg.clock) if msg else 0.0

    def wait_sim(self, seconds):
        """Wait until ``seconds`` of simulated time have passed."""
        end = self.sim_time() + seconds
        wait_for_time(self.sim_time, end)

    def set_parameter(self, name, value):
        req = SetParameters.Request()
        req.parameters = [Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=value))]
        return self.probe.call(self.param_client, req).results[0]

    def joint_log(self):
        """(stamps (N,), positions (N, 8), velocities (N, 8)) of the recorded joint_states."""
        msgs = self.joints.snapshot()
        order = [list(msgs[0].name).index(n) for n in ALL_JOINTS]
        stamps = np.array([stamp_to_sec(m.header.stamp) for m in msgs])
        pos = np.array([np.asarray(m.position)[order] for m in msgs])
        vel = np.array([np.asarray(m.velocity)[order] for m in msgs])
        return stamps, pos, vel

    def last_positions(self):
        return self.joint_log()[1][-1]


def trajectory(names, positions, tfs=0.0, velocities=(), stamp=None):
    """A one-point trajectory (``tfs`` s from its start; ``stamp`` s, None: zero, start now)."""
    msg = JointTrajectory()
    msg.joint_names = list(names)
    msg.points = [JointTrajectoryPoint(positions=[float(p) for p in positions],
                                       velocities=[float(v) for v in velocities])]
    msg.points[0].time_from_start = Duration(seconds=tfs).to_msg()
    if stamp is not None:
        msg.header.stamp = sec_to_stamp(stamp)
    return msg


def head_trajectory(tfs=0.0, **joints):
    """A trajectory for all six head joints: the named ones there, the others home."""
    return trajectory(HEAD_JOINTS, [joints.get(n, 0.0) for n in HEAD_JOINTS], tfs=tfs)


def rejections(bridge, controller):
    """``{kind: count}`` of the controller's rejections in the newest sim/stats."""
    values = {kv.key: kv.value for kv in bridge.stats.last().status[0].values}
    prefix = f'{controller}.rejected.'
    return {k[len(prefix):]: int(v) for k, v in values.items() if k.startswith(prefix)}


def yaw_of(msg):
    return groundtruth.yaw_of(msg.pose)


def xy_of(msg):
    return np.array([msg.pose.position.x, msg.pose.position.y])


@pytest.fixture(scope='module')
def bridge():
    b = Bridge(new_domain_id())
    yield b
    assert b.close() == 0, b.node.log_path.read_text()


def test_topics_stamps_and_camera_geometry(bridge):
    bridge.reset()
    bridge.subscribe_images()
    try:
        check_topics(bridge)
    finally:
        bridge.unsubscribe_images()


def check_topics(bridge):
    wait_for(lambda: len(bridge.images['right']) >= 5 and len(bridge.stats) >= 1, 20.0,
             'images and stats')
    js = bridge.joints.last()
    assert list(js.name) == list(ALL_JOINTS)
    assert len(js.position) == len(js.velocity) == 8
    # Both images and both camera infos of a pair carry one stamp, the render instant.
    def common_stamps():
        sets = [{stamp_to_sec(m.header.stamp) for m in rec.snapshot()} for rec in (
            bridge.images['left'], bridge.images['right'], bridge.infos['left'],
            bridge.infos['right'])]
        return set.intersection(*sets)
    wait_for(lambda: len(common_stamps()) >= 3, 20.0, 'stereo pairs with their infos')
    for side in ('left', 'right'):
        info = bridge.infos[side].last()
        cam = DESC.cameras[side]
        assert (info.width, info.height) == (400, 300)
        assert info.header.frame_id == cam.frame
        np.testing.assert_allclose(np.reshape(info.k, (3, 3)), cam.K)
        np.testing.assert_allclose(np.reshape(info.p, (3, 4))[:, :3], cam.K)
        assert info.distortion_model == 'plumb_bob' and list(info.d) == [0.0] * 5
        np.testing.assert_allclose(np.reshape(info.r, (3, 3)), np.eye(3))
        img = bridge.images[side].last()
        assert (img.encoding, img.width, img.height) == ('rgb8', 400, 300)
        assert img.header.frame_id == cam.frame
    # The red sphere sits within 1 px of its true projection (the scene is still, so the
    # ground truth of the nearest recorded instant serves when a sample was not received).
    images = bridge.images['left'].snapshot()
    newest = stamp_to_sec(images[-1].header.stamp)
    for rec in (bridge.joints, bridge.robot, bridge.target):
        wait_for(lambda: stamp_to_sec(rec.last().header.stamp) >= newest, 10.0,
                 'ground truth of the image instants')
    joints = bridge.joints.snapshot()
    robots, targets = bridge.robot.snapshot(), bridge.target.snapshot()
    checked = same_instant = 0
    for img in images:
        t = stamp_to_sec(img.header.stamp)
        js = groundtruth.nearest(joints, t)
        gap = abs(stamp_to_sec(js.header.stamp) - t)
        if gap > 0.05:
            continue  # before the reset
        same_instant += gap < 1e-9  # a joint state at every image instant
        truth, _ = groundtruth.true_pixels(groundtruth.nearest(targets, t),
                                           groundtruth.nearest(robots, t), js)
        rgb = array_from_image(img).astype(int)
        mask = (rgb[:, :, 0] > 90) & (rgb[:, :, 1] < 0.3 * rgb[:, :, 0]) & (
            rgb[:, :, 2] < 0.3 * rgb[:, :, 0])
        ys, xs = np.nonzero(mask)
        assert len(xs) > 20
        assert np.hypot(xs.mean() - truth[0], ys.mean() - truth[1]) < 1.0
        checked += 1
    assert checked >= 3 and same_instant >= 1
    # The clock runs with the stamps; stats report what was achieved.
    assert bridge.sim_time() >= stamp_to_sec(joints[-1].header.stamp) - 0.05
    keys = {kv.key: kv.value for kv in bridge.stats.last().status[0].values}
    assert float(keys['real_time_factor']) > 0.0 and float(keys['stereo_pairs_per_s']) > 0.0


def test_eye_saccade_time_steps_and_speed(bridge):
    bridge.reset()
    target = math.radians(20.0)
    final = round(target / STEP) * STEP
    # time_from_start 0: the point is due at once, the stepper's own profile sets the pace.
    bridge.head.publish(head_trajectory(left_eye_pan=target))
    wait_for(lambda: abs(bridge.last_positions()[2] - final) < 1e-9, 10.0, 'the saccade')
    bridge.wait_sim(0.1)
    stamps, pos, _ = bridge.joint_log()
    eye = pos[:, 2]
    still = np.flatnonzero(eye == 0.0)
    arrived = np.flatnonzero(np.abs(eye - final) < 1e-9)
    duration = stamps[arrived[0]] - stamps[still[-1]]
    expected = move_duration(final, math.radians(200.0), math.radians(2000.0))
    # From the last sample at rest to the first on target: the profile's time plus at most
    # one sample period and one control (physics) period; never faster than the profile
    # (less the first and last half steps, which rounding hides / reports early). Should
    # the probe have missed samples around the start or the end, the bound grows by them.
    half_step = math.sqrt(STEP / math.radians(2000.0))
    missed = (stamps[still[-1] + 1] - stamps[still[-1]] - JOINT_PERIOD) + (
        stamps[arrived[0]] - stamps[arrived[0] - 1] - JOINT_PERIOD)
    assert expected - JOINT_PERIOD - half_step <= duration
    assert duration <= expected + JOINT_PERIOD + PHYSICS_DT + missed + 1e-6
    # Whole steps; never more than 200 deg/s between samples (one step of rounding allowed).
    np.testing.assert_allclose(pos[:, :6] / STEP, np.round(pos[:, :6] / STEP), atol=1e-6)
    dq, dt = np.abs(np.diff(eye)), np.diff(stamps)
    assert np.all(dq <= math.radians(200.0) * dt + STEP + 1e-9)
    assert np.all(np.abs(eye[arrived[0]:] - final) < 1e-9)  # no overshoot, it stays
    # Only the named joint moved.
    others = [i for i in range(8) if i != 2]
    assert np.all(np.abs(pos[:, others] - pos[0, others]) < 1e-4)


def test_neck_never_exceeds_its_speed(bridge):
    bridge.reset()
    bridge.head.publish(head_trajectory(neck_pan=math.radians(30.0),
                                        neck_tilt=math.radians(-20.0)))
    final = (416 * STEP, round(math.radians(-20.0) / STEP) * STEP)  # 30 deg: last whole step
    wait_for(lambda: np.allclose(bridge.last_positions()[:2], final, atol=1e-9), 10.0,
             'the neck move')
    stamps, pos, vel = bridge.joint_log()
    dt = np.diff(stamps)
    vmax = math.radians(43.2)
    for i in (0, 1):
        assert np.all(np.abs(np.diff(pos[:, i])) <= vmax * dt + STEP + 1e-9)
    # Steppers report position only (joint_state_broadcaster: NaN velocity).
    assert np.all(np.isnan(vel[:, :6])) and np.all(np.isfinite(vel[:, 6:]))
    # It did move at full speed for a while: the bound is not trivially met.
    k = int(round(0.1 / JOINT_PERIOD))
    speed = np.abs(pos[k:, 0] - pos[:-k, 0]) / (stamps[k:] - stamps[:-k])
    assert np.max(speed) == pytest.approx(vmax, abs=2 * STEP / 0.1)
    assert pos[-1, 0] <= DESC.joint('neck_pan').upper


def test_a_timed_trajectory_is_interpolated_from_the_measured_state(bridge):
    bridge.reset()
    target = math.radians(20.0)
    bridge.head.publish(head_trajectory(tfs=1.0, left_eye_pan=target))
    wait_for(lambda: abs(bridge.last_positions()[2] - round(target / STEP) * STEP) < 1e-9,
             10.0, 'the move')
    stamps, pos, _ = bridge.joint_log()
    moving = np.flatnonzero(np.abs(pos[:, 2]) > STEP / 2)
    start = stamps[moving[0]]
    # A linear ramp over 1 s (the controller's interpolation), not the stepper's 0.2 s: at
    # 0.25, 0.5 and 0.75 s it is a quarter, half and three quarters of the way.
    for frac in (0.25, 0.5, 0.75):
        i = np.searchsorted(stamps, start + frac)
        assert pos[i, 2] == pytest.approx(frac * target, abs=math.radians(1.0))


def wait_wheels_still(bridge, targets):
    wait_for(lambda: np.allclose(bridge.last_positions()[6:], targets, atol=2e-3) and
             np.all(np.abs(bridge.joint_log()[2][-1][6:]) < 0.01), 15.0, 'the wheels to stop')
    bridge.wait_sim(0.1)


def test_wheels_turn_in_place_and_drive_straight(bridge):
    bridge.reset()
    base = DESC.base
    start = bridge.last_positions()[6:]
    yaw0 = yaw_of(bridge.robot.last())
    turn = base.wheel_separation / base.wheel_diameter * math.radians(90.0)
    goal = start + np.array([-turn, turn])
    bridge.wheels.publish(trajectory(['left_wheel', 'right_wheel'], goal))
    wait_wheels_still(bridge, goal)
    pose = bridge.robot.last()
    turned = math.degrees(math.remainder(yaw_of(pose) - yaw0, 2 * math.pi))
    assert turned == pytest.approx(90.0, abs=1.0)
    xy0 = xy_of(pose)
    run = 2.0 * 1.0 / base.wheel_diameter
    goal = goal + run
    bridge.wheels.publish(trajectory(['left_wheel', 'right_wheel'], goal))
    wait_wheels_still(bridge, goal)
    pose = bridge.robot.last()
    assert np.linalg.norm(xy_of(pose) - xy0) == pytest.approx(1.0, abs=0.01)
    assert pose.header.frame_id == 'world'


def two_points(names, times, positions):
    msg = trajectory(names, positions[0], tfs=times[0])
    msg.points.append(JointTrajectoryPoint(positions=[float(p) for p in positions[1]]))
    msg.points[1].time_from_start = Duration(seconds=times[1]).to_msg()
    return msg


def test_invalid_trajectories_are_rejected_with_their_reason_and_move_nothing(bridge):
    bridge.reset()
    before = bridge.last_positions()
    robot0 = xy_of(bridge.robot.last())
    target0 = bridge.target.last().pose.position
    now = bridge.sim_time()
    home = [0.0] * 6
    bad_head = [
        # (kind counted in sim/stats, what the log says, the message)
        ('ends_in_the_past', 'ends in the past',
         trajectory(HEAD_JOINTS, [0.1] * 6, tfs=0.1, stamp=now - 1.0)),
        ('nonzero_end_velocity', 'is not zero',
         trajectory(HEAD_JOINTS, [0.1] * 6, tfs=0.5, velocities=[0.1] * 6)),
        ('joint_mismatch', "don't match the controller joints",
         trajectory(['left_eye_pan'], [0.3])),
        ('unknown_joint', "doesn't match the controller's joints",
         trajectory(['left_eye_yaw'] + list(HEAD_JOINTS[1:]), [0.3] * 6)),
        ('time_not_increasing', 'not strictly increasing',
         two_points(HEAD_JOINTS, (0.5, 0.5), ([0.1] * 6, [0.2] * 6))),
        ('size_mismatch', 'Mismatch between joint_names size',
         trajectory(HEAD_JOINTS, [0.3] * 5)),
        ('non_finite', 'Non-finite', trajectory(HEAD_JOINTS, [math.nan] + home[1:])),
        ('empty_trajectory', 'Empty trajectory', JointTrajectory(joint_names=HEAD_JOINTS)),
    ]
    for _, _, msg in bad_head:
        bridge.head.publish(msg)
    bad_wheels = [
        ('nonzero_end_velocity', 'is not zero',
         trajectory(WHEEL_JOINTS, before[6:] + 1.0, tfs=0.5, velocities=[1.0, 1.0])),
        # A set-point at 1e4 rad/s used to leave the servo running at full speed for ever.
        ('nonzero_end_velocity', 'is not zero',
         trajectory(WHEEL_JOINTS, before[6:], tfs=0.1, velocities=[1.0e4, 1.0e4])),
        ('non_finite', 'Non-finite', trajectory(WHEEL_JOINTS, [math.nan, 0.0])),
        ('joint_mismatch', "don't match the controller joints",
         trajectory(['left_wheel'], [1.0])),
        ('unknown_joint', "doesn't match the controller's joints",
         trajectory(['front_wheel', 'right_wheel'], [1.0, 1.0])),
        (None, 'from the wheel angle', trajectory(WHEEL_JOINTS, [1.0e4, 1.0e4])),
    ]
    for _, _, msg in bad_wheels:
        bridge.wheels.publish(msg)
    bad_target = PoseStamped()
    bad_target.header.frame_id = 'world'
    bad_target.pose.position.x = math.nan
    bridge.set_target.publish(bad_target)
    # A valid command after the bad ones on the same topic: once it acts, they were handled.
    bridge.head.publish(head_trajectory(right_eye_tilt=0.05))
    wait_for(lambda: bridge.last_positions()[5] > 0.0, 10.0, 'the valid command')
    count = len(bridge.joints)
    bridge.wait_sim(1.5)      # a stats period
    assert len(bridge.joints) >= count + 50  # still publishing
    assert bridge.node.alive()
    after = bridge.last_positions()
    assert np.all(after[:5] == before[:5])
    assert np.all(np.abs(after[6:] - before[6:]) < 1e-3)
    assert np.linalg.norm(xy_of(bridge.robot.last()) - robot0) < 1e-3
    assert bridge.target.last().pose.position == target0
    log = bridge.node.output()
    for controller, cases in (('head_controller', bad_head), ('wheel_controller', bad_wheels)):
        counted = rejections(bridge, controller)
        for kind, text, _ in cases:
            assert text in log, text
            if kind is not None:
                assert counted.get(kind, 0) >= 1, (controller, kind, counted)
    assert 'set_target_pose dropped' in log


def test_out_of_range_head_command_is_clamped_and_reported(bridge):
    bridge.reset()
    bridge.head.publish(head_trajectory(left_eye_tilt=2.0, right_eye_pan=-0.2))
    limit = DESC.joint('left_eye_tilt').upper
    wait_for(lambda: abs(bridge.last_positions()[3] - limit) < 1e-9, 10.0, 'the clamped move')
    bridge.wait_sim(0.2)
    _, pos, _ = bridge.joint_log()
    assert pos[:, 3].max() <= limit + 1e-12
    assert bridge.last_positions()[4] == pytest.approx(round(-0.2 / STEP) * STEP)
    wait_for(lambda: 'beyond the joint range, clamped' in bridge.node.output(), 5.0,
             'the warning')


def test_held_wheels_do_not_move_and_do_not_leap_when_let_go(bridge):
    bridge.reset()
    hold = bridge.probe.client(SetBool, 'sim_bridge/hold_wheels')
    assert bridge.probe.call(hold, SetBool.Request(data=True)).success
    start = bridge.last_positions()[6:]
    bridge.wheels.publish(trajectory(WHEEL_JOINTS, start + 5.0, tfs=1.0))
    bridge.wait_sim(1.5)
    assert np.all(np.abs(bridge.last_positions()[6:] - start) < 0.05)
    bridge.joints.clear()
    assert bridge.probe.call(hold, SetBool.Request(data=False)).success
    wait_wheels_still(bridge, start + 5.0)
    stamps, pos, vel = bridge.joint_log()
    # Let go, the wheels ramp up within the servo's acceleration (no jump to the plan).
    accel = np.abs(np.diff(vel[:, 6:], axis=0)) / np.diff(stamps)[:, None]
    assert np.max(accel) <= DESC.base.wheel_max_acceleration * 1.2


def test_scenario_switch_set_target_pose_and_reset(bridge):
    bridge.reset()
    p = bridge.target.last().pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.5, 0.2, 1.25))
    assert not bridge.set_parameter('scenario', 'dance').successful
    assert bridge.set_parameter('scenario', 'orbit').successful
    # Orbit: straight ahead at 1.2 m, then (after the 0.5 s lead-in) 10 deg/s to the left.
    wait_for(lambda: abs(bridge.target.last().pose.position.x - 1.2) < 1e-6, 5.0, 'orbit')
    bridge.wait_sim(1.5)
    msgs = bridge.target.snapshot()[-61:]
    az = [math.atan2(m.pose.position.y, m.pose.position.x) for m in msgs]
    rate = (az[-1] - az[0]) / (stamp_to_sec(msgs[-1].header.stamp) -
                               stamp_to_sec(msgs[0].header.stamp))
    assert math.degrees(rate) == pytest.approx(10.0, rel=0.02)
    assert math.hypot(msgs[-1].pose.position.x, msgs[-1].pose.position.y) == pytest.approx(1.2)
    # set_target_pose: there at once, and it stays (the orbit no longer moves it).
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 3.0, -1.0, 0.8
    bridge.set_target.publish(pose)
    wait_for(lambda: bridge.target.last().pose.position.x == 3.0, 5.0, 'the set target')
    bridge.wait_sim(0.3)
    p = bridge.target.last().pose.position
    assert (p.x, p.y, p.z) == (3.0, -1.0, 0.8)
    # Reset: robot home, the scenario restarts at its start point.
    bridge.wheels.publish(trajectory(['left_wheel', 'right_wheel'],
                                     bridge.last_positions()[6:] + 5.0))
    wait_for(lambda: bridge.robot.last().pose.position.x > 0.1, 10.0, 'the robot to drive')
    bridge.reset()
    wait_for(lambda: len(bridge.target) > 0 and len(bridge.robot) > 0, 5.0, 'poses')
    p = bridge.target.last().pose.position
    assert (p.x, p.y) == pytest.approx((1.2, 0.0), abs=1e-6)
    assert np.linalg.norm(xy_of(bridge.robot.last())) < 2e-3
    bridge.wait_sim(0.3)
    assert np.linalg.norm(xy_of(bridge.robot.last())) < 2e-3  # the old wheel target is gone
    assert bridge.set_parameter('scenario', 'static').successful
    wait_for(lambda: abs(bridge.target.last().pose.position.x - 1.5) < 1e-6, 5.0, 'static')


def test_bad_parameter_is_refused_at_start_up():
    node = NodeProcess('sim_bridge', 'sim_bridge', new_domain_id(),
                       params={'camera_rate': -5.0}, name='sim_bridge')
    node.proc.wait(timeout=20.0)
    out = node.output()
    code = node.stop()
    assert code == 2, out
    assert 'camera_rate' in out and '-5.0' in out
