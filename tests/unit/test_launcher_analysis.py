"""The demo's summary figures and plots, on synthetic runs with known answers."""

import math
from pathlib import Path
import sys

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped
import matplotlib.image
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'ros_ws'))

from tools.analysis import (build_run, format_summary, interp, settle_time,  # noqa: E402
                            stats, summarize, target_jumps)
from tools.plots import write_all  # noqa: E402

HEAD = ['neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt', 'right_eye_pan',
        'right_eye_tilt']
FX = 350.0
RATE = 30.0


def stamp(t):
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def pose(t, xyz, yaw=0.0):
    msg = PoseStamped()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = 'world'
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, xyz)
    msg.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.orientation.w = math.cos(yaw / 2)
    return msg


def synthetic_run(duration=4.0, target=lambda t: (1.5, 0.0, 1.25), robot=lambda t: (0, 0, 0),
                  yaw=lambda t: 0.0, joints=lambda t: [0.0] * 6, wheels=lambda t: [0.0, 0.0],
                  point_offset=(0.0, 0.0, 0.0)):
    """(topic, msg, log ns) of a run sampled at 30 Hz, everything in agreement."""
    msgs = []
    for i in range(int(duration * RATE) + 1):
        t = 10.0 + i / RATE
        ns = int(1e15 + i * 1e9 / RATE)
        clk = Clock()
        clk.clock = stamp(t)
        msgs.append(('/clock', clk, ns))
        js = JointState(name=HEAD + ['left_wheel', 'right_wheel'],
                        position=[float(x) for x in list(joints(t)) + list(wheels(t))],
                        velocity=[0.0] * 8)
        js.header.stamp = stamp(t)
        msgs.append(('/joint_states', js, ns))
        info = CameraInfo(width=400, height=300)
        info.header.stamp = stamp(t)
        msgs.append(('/stereo/left/camera_info', info, ns))
        msgs.append(('/sim/target_pose', pose(t, target(t)), ns))
        msgs.append(('/sim/robot_pose', pose(t, robot(t), yaw(t)), ns))
        # the perceived point in base_link: the truth plus a known offset
        p = np.array(target(t), float) - np.array(robot(t), float)
        c, s = math.cos(yaw(t)), math.sin(yaw(t))
        base = [c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2]]
        pt = PointStamped()
        pt.header.stamp = stamp(t)
        pt.header.frame_id = 'base_link'
        pt.point.x, pt.point.y, pt.point.z = [float(b + o) for b, o in zip(base, point_offset)]
        msgs.append(('/target/point', pt, ns + 1000))
        cmd = JointTrajectory(joint_names=HEAD)
        cmd.header.stamp = stamp(t)
        cmd.points = [JointTrajectoryPoint(positions=[float(x) for x in joints(t + 0.05)])]
        msgs.append(('/head_controller/joint_trajectory', cmd, ns + 2000))
        des = JointState(name=HEAD + ['base_yaw', 'base_forward'],
                         position=[float(x) for x in joints(t + 0.05)] + [0.0, 0.0])
        des.header.stamp = stamp(t)
        msgs.append(('/gaze/desired_pose', des, ns + 2000))
    return msgs


# Target straight ahead at eye height, eyes parallel: each camera sees it 0.15 m off axis.
DEPTH = 1.5 - 0.03
DU = FX * 0.15 / DEPTH


def test_symmetric_pose_of_a_centred_target_has_no_error_but_verge_does():
    msgs = synthetic_run()
    sym = summarize(build_run(msgs, scenario='static', policy='symmetric'))
    for key in ('left_u', 'left_v', 'right_u', 'right_v'):
        assert sym['pixel_error'][key]['max'] == pytest.approx(0.0, abs=1e-6)
    assert sym['settle_time_s'] == pytest.approx(0.0)
    assert sym['in_view_fraction'] == 1.0
    verge = summarize(build_run(msgs, scenario='static', policy='verge'))
    assert verge['pixel_error']['left_u']['median'] == pytest.approx(DU, rel=1e-6)
    assert verge['pixel_error']['right_u']['median'] == pytest.approx(DU, rel=1e-6)
    assert verge['pixel_error']['left_v']['max'] == pytest.approx(0.0, abs=1e-6)
    assert verge['settle_time_s'] is None        # 35.7 px off centre: never within 2 px
    assert verge['acquired_after_s'] is None
    assert verge['image_samples'] == 121


def test_travel_counts_each_joint_group():
    ramp = lambda t: min(max(t - 11.0, 0.0), 1.0)  # noqa: E731  0 -> 1 over one second
    joints = lambda t: [math.radians(10) * ramp(t), 0, math.radians(5) * ramp(t), 0,  # noqa
                        -math.radians(5) * ramp(t), math.radians(2) * ramp(t)]
    out = summarize(build_run(synthetic_run(joints=joints), scenario='orbit'))
    tr = out['travel']
    assert tr['head_pan_deg'] == pytest.approx(10.0, abs=1e-6)
    assert tr['head_tilt_deg'] == pytest.approx(0.0)
    assert tr['eyes_deg'] == pytest.approx(12.0, abs=1e-6)
    assert tr['base_rotation_deg'] == pytest.approx(0.0)


def test_base_rotation_and_approach_stop_distance():
    target = (2.2 * math.cos(math.radians(35)), 2.2 * math.sin(math.radians(35)), 1.25)
    heading = math.radians(35)
    drive = lambda t: 1.6 * min(max((t - 11.0) / 2.0, 0.0), 1.0)  # noqa: E731  1.6 m at 0.8 m/s
    yaw = lambda t: heading * min(max(t - 10.0, 0.0), 1.0)  # noqa: E731  turn in the first second
    robot = lambda t: (drive(t) * math.cos(heading), drive(t) * math.sin(heading), 0.0)  # noqa
    msgs = synthetic_run(duration=5.0, target=lambda t: target, robot=robot, yaw=yaw)
    out = summarize(build_run(msgs, scenario='approach'))
    ap = out['approach']
    assert ap['stop_forward_m'] == pytest.approx(0.6, abs=1e-6)
    assert ap['stop_lateral_m'] == pytest.approx(0.0, abs=1e-6)
    assert ap['max_speed_m_s'] == pytest.approx(0.8, rel=1e-3)
    assert ap['stopped_at_s'] == pytest.approx(3.0, abs=0.05)
    assert out['travel']['base_rotation_deg'] == pytest.approx(35.0, abs=1e-6)
    assert out['travel']['base_path_m'] == pytest.approx(1.6, abs=1e-6)
    assert 'pixel_error_driving' in out
    assert 'stopped with the target 0.600 m ahead' in format_summary(out)


def test_point_error_against_the_truth():
    out = summarize(build_run(synthetic_run(point_offset=(0.006, -0.008, 0.0))))
    assert out['point_error_mm']['median'] == pytest.approx(10.0, abs=1e-6)
    assert out['point_error_mm']['n'] == 121
    assert out['target_point_rate_hz'] == pytest.approx(30.25, abs=0.5)


def test_a_target_behind_the_robot_is_out_of_view():
    out = summarize(build_run(synthetic_run(target=lambda t: (-1.0, 0.0, 1.25))))
    assert out['in_view_fraction'] == 0.0
    assert out['pixel_error']['left_u']['n'] == 0
    assert 'target inside both images in 0.0 %' in format_summary(out)


def test_malformed_messages_are_skipped():
    msgs = synthetic_run(duration=1.0)
    bad = JointState(name=['neck_pan'], position=[])
    bad.header.stamp = stamp(10.5)
    msgs.append(('/joint_states', bad, int(1e15)))
    bad_cmd = JointTrajectory(joint_names=['neck_pan'])
    bad_cmd.points = [JointTrajectoryPoint(positions=[1.0, 2.0])]
    msgs.append(('/head_controller/joint_trajectory', bad_cmd, int(1e15)))
    run = build_run(msgs)
    assert len(run.t_js) == 31 and len(run.t_cmd) == 31


def test_settle_time_needs_the_error_to_stay_in_the_band():
    t = np.arange(0.0, 3.0, 1 / 30)
    err = np.where(t < 1.0, 20.0, 1.0)
    err[36] = 5.0                       # an excursion at 1.2 s, inside the hold, restarts it
    assert settle_time(t, err, 0.0, 2.0, 0.3) == pytest.approx(t[37])
    err[60] = 5.0                       # one after a completed hold does not count
    assert settle_time(t, err, 0.0, 2.0, 0.3) == pytest.approx(t[37])
    assert settle_time(t, err, 0.0, 2.0, 0.3, t_end=1.1) is None
    assert settle_time(t, np.full_like(t, np.nan), 0.0, 2.0, 0.3) is None


def test_target_jumps_and_helpers():
    t = np.arange(10) * 0.1
    p = np.zeros((10, 3))
    p[4:, 1] = 0.5
    assert target_jumps(t, p) == [pytest.approx(0.4)]
    assert stats([-3.0, 1.0, np.nan, 2.0])['median'] == 2.0
    assert np.isnan(stats([])['median'])
    out = interp([0.5, 2.0], [0.0, 1.0], [[0.0, 10.0], [1.0, 20.0]])
    assert out[0].tolist() == [0.5, 15.0] and np.all(np.isnan(out[1]))


def test_plots_are_written_and_labelled(tmp_path):
    angle = lambda t: math.radians(10.0) * (t - 10.0)  # noqa: E731
    target = lambda t: (1.2 * math.cos(angle(t)), 1.2 * math.sin(angle(t)), 1.25)  # noqa: E731
    yaw = lambda t: max(0.0, angle(t) - math.radians(20))  # noqa: E731
    joints = lambda t: [min(angle(t) - yaw(t), math.radians(30)), 0.0, 0.05, 0.0, -0.05, 0.0]  # noqa
    run = build_run(synthetic_run(duration=6.0, target=target, yaw=yaw, joints=joints))
    paths = write_all(run, tmp_path)
    assert [p.name for p in paths] == ['image_coordinates.png', 'motors.png', 'angles.png',
                                       'target.png']
    for p in paths:
        img = matplotlib.image.imread(p)
        assert img.shape[0] > 400 and img.shape[1] > 800
        assert img[..., :3].std() > 0.05    # not blank
