"""The gaze_controller process on its own, fed by a probe: topics, parameters, services and bad
input (the README's topic contract), base goals only while the base is needed, the eyes' search. No
simulator: the probe publishes joint_states and target points on wall time (``use_sim_time``
false) and plays the robot by echoing the head commands (the base never moves). The search is
off unless a case turns it on, so that a lost target leaves the eyes where they are."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import sec_to_stamp
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.integration

MODEL = HeadModel()


class Feeder:
    """A probe that plays the robot: joint states at 100 Hz following the head commands."""

    def __init__(self, params=None):
        self.domain = new_domain_id()
        self.proc = NodeProcess('gaze_controller', 'gaze_controller', self.domain,
                                params={'use_sim_time': False, 'target_timeout': 0.5,
                                        'search': False, **(params or {})})
        p = self.probe = Probe(self.domain, name='gaze_node_probe')
        self.head = p.recorder(JointTrajectory, 'head_controller/joint_trajectory')
        self.goals = p.recorder(PoseStamped, 'base_driver/goal')
        self.desired = p.recorder(JointState, 'gaze/desired_pose')
        self.status = p.recorder(DiagnosticArray, 'gaze/status')
        self.joint_pub = p.publisher(JointState, 'joint_states')
        self.point_pub = p.publisher(PointStamped, 'target/point')
        self.pixel_pub = {s: p.publisher(PointStamped, f'target/{s}_pixel')
                          for s in ('left', 'right')}
        self.params = p.client(SetParameters, 'gaze_controller/set_parameters')
        self.q = np.zeros(6)
        self.echo = True
        self.timer = p.node.create_timer(0.01, self._tick)
        p.wait_for_subscribers(self.point_pub)
        p.wait_for_subscribers(self.joint_pub)
        p.wait_for_publishers(self.head)

    def _tick(self):
        last = self.head.last()
        if self.echo and last is not None:
            order = [list(last.joint_names).index(n) for n in HEAD_JOINTS]
            self.q = np.array(last.points[0].positions)[order]
        self.joint_pub.publish(self.joint_state(self.q))

    def now(self):
        return time.time()

    def joint_state(self, q, names=ALL_JOINTS, stamp=None):
        msg = JointState()
        msg.header.stamp = sec_to_stamp(self.now() if stamp is None else stamp)
        msg.name = list(names)
        msg.position = [float(v) for v in q] + [0.0] * (len(names) - 6)
        msg.velocity = [0.0] * len(names)
        return msg

    def point(self, xyz, frame='base_link', stamp=None):
        msg = PointStamped()
        msg.header.stamp = sec_to_stamp(self.now() if stamp is None else stamp)
        msg.header.frame_id = frame
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
        self.point_pub.publish(msg)

    def stream(self, xyz, duration, rate=30.0, **kwargs):
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            self.point(xyz, **kwargs)
            time.sleep(1.0 / rate)

    def set_param(self, name, value):
        kinds = {str: ('PARAMETER_STRING', 'string_value'),
                 float: ('PARAMETER_DOUBLE', 'double_value'),
                 bool: ('PARAMETER_BOOL', 'bool_value')}
        kind, field = kinds[type(value)]
        pv = ParameterValue(type=getattr(ParameterType, kind), **{field: value})
        req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        return self.probe.call(self.params, req).results[0]

    def close(self):
        self.probe.node.destroy_timer(self.timer)
        code = self.proc.stop()
        self.probe.close()
        return code


@pytest.fixture(scope='module')
def feeder():
    f = Feeder()
    try:
        yield f
    finally:
        code = f.close()
    assert code == 0


def latest_status(f):
    return {kv.key: kv.value for kv in f.status.last().status[0].values}


def is_zero(goal):
    return goal.pose.position.x == 0.0 and goal.pose.orientation.z == 0.0


def test_tracks_a_point_with_named_head_commands_in_range(feeder):
    n_goals = len(feeder.goals)
    feeder.stream((1.5, 0.2, 1.25), 1.0)
    msg = feeder.head.last()
    assert list(msg.joint_names) == list(HEAD_JOINTS) and len(msg.points) == 1
    q = np.array(msg.points[0].positions)
    assert MODEL.within_limits(q) and q[2] > math.radians(5.0)
    uv_l, uv_r = MODEL.project_both(q, np.array([1.5, 0.2, 1.25]))
    cx = MODEL.camera['left'].cx
    assert abs((uv_l[0] - cx) + (uv_r[0] - cx)) / 2 < 0.5  # symmetric observation pose
    desired = feeder.desired.last()
    assert list(desired.name) == list(HEAD_JOINTS) + ['base_yaw', 'base_forward']
    # The eyes alone suffice: no base goal at all (a user's cmd_vel is not overridden).
    assert len(feeder.goals) == n_goals
    st = latest_status(feeder)
    assert st['mode'] == 'track' and st['level'] == 'eyes' and st['strategy'] == 'hierarchy'


@pytest.mark.parametrize('kind', ['nan', 'frame', 'future', 'old', 'joints_unknown',
                                  'joints_duplicated', 'joints_short', 'joints_nan'])
def test_bad_input_moves_nothing_and_the_node_keeps_running(feeder, kind):
    feeder.stream((1.5, -0.1, 1.25), 0.5)
    before = feeder.head.last().points[0].positions
    n = len(feeder.head)
    if kind.startswith('joints'):
        feeder.echo = False
        q = feeder.q.copy()
        q[0] = 0.3  # a neck that jumped: would restart the strategy if accepted
        names = list(ALL_JOINTS)
        msg = feeder.joint_state(q)
        if kind == 'joints_unknown':
            msg.name[0] = 'tail'  # not a joint of this robot: ignored, the message used
        elif kind == 'joints_duplicated':
            msg.name[1] = msg.name[0]
        elif kind == 'joints_short':
            msg.position = msg.position[:5]
        else:
            msg.position[3] = math.nan
        del names
        for _ in range(20):
            feeder.joint_pub.publish(msg)
            time.sleep(0.01)
        feeder.echo = True
        feeder.stream((1.5, -0.1, 1.25), 0.3)
        assert np.allclose(feeder.head.last().points[0].positions, before, atol=1e-9)
    else:
        xyz, frame, stamp = (1.0, -0.8, 1.25), 'base_link', None
        if kind == 'nan':
            xyz = (math.nan, 0.0, 1.0)
        elif kind == 'frame':
            frame = 'odom'
        elif kind == 'future':
            stamp = feeder.now() + 5.0
        else:
            stamp = feeder.now() - 5.0
        for _ in range(10):
            feeder.point(xyz, frame=frame, stamp=stamp)
            time.sleep(0.02)
        time.sleep(0.2)
        # Cycles on the predicted (still) target may continue; none moves toward the bad one.
        for msg in feeder.head.snapshot()[n:]:
            assert np.allclose(msg.points[0].positions, before, atol=1e-6), kind
    assert feeder.proc.alive()
    if kind == 'joints_unknown':
        assert feeder.proc.output().count("ignoring joint 'tail'") == 1
        wait_for(lambda: 'tail (' in latest_status(feeder).get('unknown_joints', ''), 5.0,
                 'unknown_joints in gaze/status')
    else:
        assert 'dropped' in feeder.proc.output()


def test_target_loss_holds_the_head(feeder):
    n_goals = len(feeder.goals)
    feeder.stream((1.5, 0.3, 1.25), 0.5)
    wait_for(lambda: latest_status(feeder)['target_lost'] == '1', 3.0, 'target loss')
    assert len(feeder.goals) == n_goals  # the eyes sufficed: the base is not this node's
    hold = np.array(feeder.head.last().points[0].positions)
    assert np.allclose(hold, feeder.q, atol=1e-9)
    assert 'target lost' in feeder.proc.output()
    feeder.stream((1.5, 0.3, 1.25), 0.3)
    assert latest_status(feeder)['target_lost'] == '0'


def test_base_goals_only_while_the_base_is_needed(feeder):
    """Turning in track mode, driving in approach mode: goals flow; when the base level drops,
    and on target loss, one zero goal, then none."""
    # 80 deg left: the head turns to its limit, the base turns by the excess.
    n0 = len(feeder.goals)
    feeder.stream((0.26, 1.48, 1.25), 1.0)
    turning = feeder.goals.snapshot()[n0:]
    assert len(turning) >= 10 and all(g.pose.orientation.z > 0.0 for g in turning[-5:])
    # Back inside the head's range: the base level drops, one stop goal, then nothing.
    n1 = len(feeder.goals)
    feeder.stream((1.5, 0.2, 1.25), 1.0)
    after = feeder.goals.snapshot()[n1:]
    assert len(after) == 1 and is_zero(after[0]), [g.pose for g in after]
    # Approach: drive goals flow; stop the target, and a zero goal comes once it is lost.
    assert feeder.set_param('mode', 'approach').successful
    try:
        n2 = len(feeder.goals)
        feeder.stream((2.0, 0.0, 1.25), 0.5)
        t_last = time.monotonic()
        driving = feeder.goals.snapshot()[n2:]
        assert len(driving) >= 5 and all(g.pose.position.x > 1.0 for g in driving)
        n3 = len(feeder.goals)
        timeout = 0.5  # the feeder's target_timeout

        def first_zero():
            return next((i for i, g in enumerate(feeder.goals.snapshot()[n3:], n3)
                         if is_zero(g)), None)
        # Until the loss, cycles on the predicted target may resend the drive goal.
        wait_for(lambda: first_zero() is not None, timeout + 1.0, 'the stop goal')
        i_stop = first_zero()
        assert all(g.pose.position.x > 1.0 for g in feeder.goals.snapshot()[n3:i_stop])
        print(f'zero goal {feeder.goals.times[i_stop] - t_last:.3f} s after the last point '
              f'(target_timeout {timeout} s, loss check at 10 Hz)')
        time.sleep(0.5)
        assert len(feeder.goals) == i_stop + 1, 'goals after the stop goal'
    finally:
        assert feeder.set_param('mode', 'track').successful


def test_search_sweeps_the_eyes_alone_and_a_pixel_ends_it(feeder):
    feeder.stream((1.5, -0.1, 1.25), 0.3)
    n_goals = len(feeder.goals)
    # The feeder's head reaches each command at once: a slow sweep keeps its steps (1/30 s
    # apart) physical, below what the controller takes for a re-homed head.
    assert feeder.set_param('search_speed', 1.0).successful
    assert feeder.set_param('search', True).successful
    try:
        wait_for(lambda: latest_status(feeder).get('searching') == '1', 3.0, 'the search')
        n = len(feeder.head)
        time.sleep(0.6)
        sweep = np.array([m.points[0].positions for m in feeder.head.snapshot()[n:]])
        assert len(sweep) > 5
        assert np.ptp(sweep[:, 0:2], axis=0).max() == 0.0  # the neck holds
        assert np.array_equal(sweep[:, 2], sweep[:, 4]) and np.array_equal(sweep[:, 3],
                                                                            sweep[:, 5])
        assert np.ptp(sweep[:, 2]) > math.radians(10.0)  # the eyes sweep
        assert len(feeder.goals) == n_goals
        assert 'target lost, searching' in feeder.status.last().status[0].message
        pixel = PointStamped()
        pixel.header.stamp = sec_to_stamp(feeder.now())
        pixel.header.frame_id = MODEL.camera['left'].frame
        pixel.point.x, pixel.point.y = 150.0, 149.5
        feeder.probe.wait_for_subscribers(feeder.pixel_pub['left'])
        feeder.pixel_pub['left'].publish(pixel)
        wait_for(lambda: latest_status(feeder).get('searching') == '0', 2.0, 'the search end')
    finally:
        assert feeder.set_param('search', False).successful
        assert feeder.set_param('search_speed', 2.5).successful


def test_mode_switch_at_run_time_and_services(feeder):
    assert feeder.set_param('mode', 'idle').successful
    feeder.stream((1.5, 0.0, 1.25), 0.3)
    n = len(feeder.head)
    feeder.stream((1.5, 0.25, 1.25), 0.3)
    assert len(feeder.head) == n, 'idle must not command the head'
    assert latest_status(feeder)['mode'] == 'idle'
    stop = feeder.probe.client(Trigger, 'gaze_controller/stop')
    approach = feeder.probe.client(Trigger, 'gaze_controller/approach')
    assert feeder.probe.call(approach, Trigger.Request()).success
    feeder.stream((2.0, 0.0, 1.25), 0.5)
    assert latest_status(feeder)['mode'] == 'approach'
    goal = feeder.goals.last()
    assert goal.pose.position.x > 1.0  # facing the target: drives toward it
    assert feeder.probe.call(stop, Trigger.Request()).success
    assert wait_for(lambda: feeder.goals.last().pose.position.x == 0.0, 2.0, 'stop') is None
    assert feeder.set_param('mode', 'dance').successful is False
    assert feeder.set_param('mode', 'track').successful


def test_run_time_parameters_are_validated(feeder):
    result = feeder.set_param('hierarchy.eye_pan_working_limit', 0.6)  # above gamma_p_max
    assert not result.successful and 'away from the target' in result.reason
    result = feeder.set_param('hierarchy.gamma_p_max', 2.0)  # outside its range
    assert not result.successful
    assert feeder.set_param('eye_policy', 'verge').successful
    feeder.stream((1.5, 0.1, 1.25), 0.5)
    q = np.array(feeder.head.last().points[0].positions)
    uv_l, uv_r = MODEL.project_both(q, np.array([1.5, 0.1, 1.25]))
    assert abs(uv_l[0] - MODEL.camera['left'].cx) < 0.5  # both centred
    assert abs(uv_r[0] - MODEL.camera['right'].cx) < 0.5
    assert feeder.set_param('eye_policy', 'symmetric').successful


def test_strategy_switch_at_run_time_continues_without_a_jump(feeder):
    from gaze_controller.strategy import load_strategies
    others = sorted(set(load_strategies()) - {'hierarchy'})
    if not others:
        pytest.skip('only the hierarchy strategy is registered')
    feeder.stream((1.5, 0.6, 1.25), 1.0)  # 22 deg left: the eyes turn, maybe the head
    q_before = feeder.q.copy()
    n = len(feeder.head)
    assert feeder.set_param('strategy', others[0]).successful
    feeder.stream((1.5, 0.6, 1.25), 0.2)
    first = np.array(feeder.head.snapshot()[n].points[0].positions)
    # Started from the measured pose: the first command is a small step, not a jump.
    assert np.abs(first - q_before).max() < math.radians(5.0)
    assert latest_status(feeder)['strategy'] == others[0]
    assert feeder.set_param('strategy', 'hierarchy').successful
    feeder.stream((1.5, 0.6, 1.25), 0.5)
    assert latest_status(feeder)['strategy'] == 'hierarchy'
    assert MODEL.within_limits(np.array(feeder.head.last().points[0].positions))


@pytest.mark.parametrize('params, name', [
    ({'hierarchy.eye_pan_working_limit': 0.6}, 'eye_pan_working_limit'),
    ({'mode': 'dance'}, 'mode'),
    ({'target_timeout': -1.0}, 'target_timeout'),
])
def test_refuses_invalid_parameters_at_start_up(params, name):
    proc = NodeProcess('gaze_controller', 'gaze_controller', new_domain_id(), params=params)
    try:
        proc.proc.wait(30.0)
    finally:
        proc.stop()
    assert proc.proc.returncode == 2
    assert name in proc.output()
