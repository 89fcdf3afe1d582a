"""A crash in the middle of an approach: stereo_perception is killed while the base drives.

The approach scenario puts the target 2.2 m away, 35 deg to the left: outside both cameras'
view (+-29.7 deg) at the home pose: the gaze controller's eye search finds it from there.
``target_timeout`` is set short (0.4 s) so the base stops well before its goal.

The base must begin to stop within ``target_timeout`` of the last target point, come to rest
in the braking time from the speed it had reached (at ``stop_deceleration``) and stay stopped
short of its goal; once stereo_perception
is started again the target is tracked again: target points and head commands flow and the
target sits near its desired pixel in both rendered images (ground truth).
"""

import math

from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from support.groundtruth import image_errors, true_pixels
from support.rosgraph import NodeProcess, new_domain_id, Probe, SENSOR_RECORD_QOS, wait_for

pytestmark = pytest.mark.integration

STILL = 0.02         # m/s: the base counts as stopped below this
MARGIN = 0.5         # s: the loss check period, late wheel set-points on a loaded machine
BRAKING_FRACTION = 0.8  # the wheel servos' ramp rounds the braking off below stop_deceleration
CENTRE = (199.5, 149.5)


def sec(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def parameter(probe, node, name):
    """A parameter value of another node, through its get_parameters service."""
    client = probe.client(GetParameters, f'/{node}/get_parameters')
    value = probe.call(client, GetParameters.Request(names=[name])).values[0]
    return value.double_value


def track(poses):
    """(t, x, y) arrays of PoseStamped messages."""
    t = np.array([sec(m.header.stamp) for m in poses])
    xy = np.array([[m.pose.position.x, m.pose.position.y] for m in poses])
    return t, xy


def speeds(t, xy):
    """Speed (m/s) between consecutive poses, at their later stamp."""
    dt = np.diff(t)
    keep = dt > 1e-6
    v = np.linalg.norm(np.diff(xy, axis=0), axis=1)[keep] / dt[keep]
    return t[1:][keep], v


def recent_errors(js, poses, targets):
    """|pixel errors| (u_l, v_l, u_r, v_r) of the target in both rendered images at each
    joint_states message of ``js``, from the robot and target poses nearest in time."""
    errors = []
    for msg in js:
        stamp = sec(msg.header.stamp)
        rp = min(poses, key=lambda m: abs(sec(m.header.stamp) - stamp))
        tp = min(targets, key=lambda m: abs(sec(m.header.stamp) - stamp))
        left, right = true_pixels(tp, rp, msg)
        err, _ = image_errors(np.array([left]), np.array([right]), 'symmetric', CENTRE)
        errors.append(err[0])
    return np.abs(np.array(errors))


def test_base_stops_when_perception_dies_and_tracking_resumes_after_restart():
    domain = new_domain_id()
    probe = Probe(domain, name='crash_probe')
    procs = {
        'sim_bridge': NodeProcess('sim_bridge', 'sim_bridge', domain,
                                  params={'scenario': 'approach'}),
        'stereo_perception': NodeProcess('stereo_perception', 'stereo_perception', domain),
        'gaze_controller': NodeProcess('gaze_controller', 'gaze_controller', domain,
                                       params={'eye_policy': 'symmetric',
                                               'target_timeout': 0.4}),
        'base_driver': NodeProcess('base_driver', 'base_driver', domain),
    }
    try:
        clock = probe.recorder(Clock, 'clock', keep=10)
        robot = probe.recorder(PoseStamped, 'sim/robot_pose')
        target = probe.recorder(PoseStamped, 'sim/target_pose', keep=200)
        joints = probe.recorder(JointState, 'joint_states', SENSOR_RECORD_QOS, keep=600)
        points = probe.recorder(PointStamped, 'target/point')
        # The head commands' poses, stamped with their images (the commands start at arrival).
        commands = probe.recorder(JointState, 'gaze/desired_pose')
        for rec in (clock, robot, target, joints, points, commands):
            probe.wait_for_publishers(rec, timeout=40.0)
        clock.wait(1, timeout=40.0)
        points.wait(3, timeout=40.0)
        timeout = parameter(probe, 'gaze_controller', 'target_timeout')
        decel = parameter(probe, 'base_driver', 'stop_deceleration')
        assert timeout > 0 and decel > 0

        reply = probe.call(probe.client(Trigger, 'gaze_controller/approach'), Trigger.Request())
        assert reply.success, reply.message
        start = np.array([robot.last().pose.position.x, robot.last().pose.position.y])

        def driving():
            p = robot.last().pose.position
            return np.hypot(p.x - start[0], p.y - start[1]) > 0.10
        wait_for(driving, 60.0, 'the base to drive toward the target')

        # -- the crash ------------------------------------------------------------------------
        procs['stereo_perception'].kill()
        t_kill = sec(clock.last().clock)
        wait_for(lambda: sec(clock.last().clock) > t_kill + timeout + 3.0, 60.0,
                 'sim time well past target_timeout')
        assert all(p.alive() for n, p in procs.items() if n != 'stereo_perception')
        # The loss counts from the last target point the controller got (its images' stamp).
        t_last = sec(points.last().header.stamp)
        t, xy = track(robot.snapshot())
        ts, v = speeds(t, xy)
        after_last = ts > t_last
        # The base may speed up until the loss is noticed, then it brakes: the peak speed marks
        # when the stop began.
        i_peak = np.flatnonzero(after_last)[np.argmax(v[after_last])]
        t_brake, v_peak = ts[i_peak], float(v[i_peak])
        assert t_brake <= t_last + timeout + MARGIN, (
            f'the base braked {t_brake - t_last:.2f} s after the last target point '
            f'(target_timeout {timeout:.2f} s)')
        braking = v_peak / (BRAKING_FRACTION * decel)
        stopped = ts > t_brake + braking + MARGIN
        assert stopped.any()
        assert v[stopped].max() < STILL, (
            f'the base still moved at {v[stopped].max():.3f} m/s {braking + MARGIN:.2f} s after '
            f'it began to brake from {v_peak:.2f} m/s')
        # it stopped because of the loss, not because it arrived
        p_t = target.last().pose.position
        gap = math.hypot(p_t.x - xy[-1, 0], p_t.y - xy[-1, 1])
        assert gap > 0.8, f'the base reached the target ({gap:.2f} m) before the crash counted'

        # -- the restart ----------------------------------------------------------------------
        n_points, t_restart = len(points), sec(clock.last().clock)
        procs['stereo_perception'] = NodeProcess('stereo_perception', 'stereo_perception',
                                                 domain)
        wait_for(lambda: len(points) >= n_points + 10, 60.0, 'target points after the restart')
        assert sec(points.last().header.stamp) > t_restart
        wait_for(lambda: any(sec(c.header.stamp) > t_restart + 0.5
                             for c in commands.snapshot()[-5:]), 30.0,
                 'head commands after the restart')
        # tracking: the target comes back near its desired pixel (symmetric pose) in both
        # images and stays there. The eyes may have searched far off meanwhile, so how long the
        # way back takes depends on where they were: wait for it (in sim time, bounded), then
        # check a half-second window.
        t_back = sec(clock.last().clock)
        state = {}

        def tracked():
            js = [m for m in joints.snapshot() if len(m.name) == 8][-60:]
            if len(js) < 60 or sec(js[0].header.stamp) <= t_back:
                return False
            state['errors'] = recent_errors(js, robot.snapshot()[-600:], target.snapshot())
            errors = state['errors']
            return (np.all(np.isfinite(errors)) and errors[:, [0, 2]].max() <= 25.0
                    and errors[:, [1, 3]].max() <= 10.0)
        wait_for(lambda: tracked() or sec(clock.last().clock) > t_back + 10.0, 120.0,
                 'the target fixated again, or 10 s of sim time')
        errors = state['errors']
        assert np.all(np.isfinite(errors)), 'target behind a camera after the restart'
        assert errors[:, [0, 2]].max() <= 25.0, (
            f'u error 10 s (sim) after the restart {errors.max(0)}')
        assert errors[:, [1, 3]].max() <= 10.0, (
            f'v error 10 s (sim) after the restart {errors.max(0)}')
        assert all(p.alive() for p in procs.values())
    finally:
        for p in procs.values():
            p.stop()
        probe.close()
