"""head_state_publisher on the ROS graph: poses and fixation point from published joint states.

One node process (wall time, so that stamp checks are deterministic) serves most cases; the
robot's joint names (``joint_names``) and a refused parameter take a node of their own.
"""

import math
import time

from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from support.rosgraph import NodeProcess, new_domain_id, Probe, set_parameters, wait_for

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import sec_to_stamp, stamp_to_sec
from head_kinematics.transforms import matrix_from_quaternion_xyzw

pytestmark = pytest.mark.integration

TIMEOUT = 10.0


@pytest.fixture(scope='module')
def graph():
    domain = new_domain_id()
    node = NodeProcess('head_kinematics', 'head_state_publisher', domain,
                       params={'use_sim_time': False})
    probe = Probe(domain, name='head_state_probe')
    joints = probe.publisher(JointState, 'joint_states')
    rec = {
        'left': probe.recorder(PoseStamped, 'stereo/left/pose'),
        'right': probe.recorder(PoseStamped, 'stereo/right/pose'),
        'fixation': probe.recorder(PointStamped, 'gaze/fixation_point'),
    }
    try:
        probe.wait_for_subscribers(joints, timeout=TIMEOUT)
        for r in rec.values():
            probe.wait_for_publishers(r, timeout=TIMEOUT)
        # Until every topic answered once, a message may still find no reader on one of them.
        publish_until_seen(joints, joint_state([0.0, 0.0, -0.1, 0.0, 0.1, 0.0], now(probe)),
                           rec.values())
        yield probe, node, joints, rec
    finally:
        probe.close()
        code = node.stop()
        out = node.log_path.read_text(errors='replace')
        assert code == 0, out
        assert 'Traceback' not in out, out


def now(probe):
    return probe.node.get_clock().now().nanoseconds * 1e-9


def joint_state(q, stamp, names=ALL_JOINTS, extra=None):
    msg = JointState()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.name = list(names)
    positions = dict(zip(HEAD_JOINTS, q), left_wheel=0.0, right_wheel=0.0)
    msg.position = [float(positions.get(n, 0.0)) for n in names]
    msg.velocity = [0.0] * len(names)
    if extra:
        extra(msg)
    return msg


def with_stamp(recorder, stamp):
    return [m for m in recorder.snapshot() if abs(stamp_to_sec(m.header.stamp) - stamp) < 1e-9]


def wait_stamp(recorder, stamp):
    wait_for(lambda: with_stamp(recorder, stamp), TIMEOUT, f'a message stamped {stamp}')
    return with_stamp(recorder, stamp)[0]


def publish_until_seen(publisher, msg, recorders):
    """Publish ``msg`` until every recorder got its answer (stamped alike).

    Matching is complete on the probe's side before the node's side knows of it, so the first
    messages may find no reader; a joint state may be repeated without changing the answer.
    """
    stamp = stamp_to_sec(msg.header.stamp)
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        publisher.publish(msg)
        try:
            wait_for(lambda: all(with_stamp(r, stamp) for r in recorders), 0.2, 'answers')
            return
        except TimeoutError:
            continue
    raise TimeoutError(f'no answer on every topic to the joint state stamped {stamp}')


def test_published_poses_agree_with_the_library(graph):
    probe, _, joints, rec = graph
    model = HeadModel()
    target = np.array([1.5, 0.2, 1.25])
    sol = model.verge_eyes(target, 0.1, -0.05)
    assert sol.reachable
    stamp = now(probe)
    joints.publish(joint_state(sol.q, stamp))
    for side, T in zip(('left', 'right'), model.camera_poses(sol.q)):
        msg = wait_stamp(rec[side], stamp)
        assert msg.header.frame_id == 'base_link'
        p, o = msg.pose.position, msg.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-9)
        R = matrix_from_quaternion_xyzw([o.x, o.y, o.z, o.w])
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)
    fix = wait_stamp(rec['fixation'], stamp)
    assert fix.header.frame_id == 'base_link'
    np.testing.assert_allclose([fix.point.x, fix.point.y, fix.point.z], target, atol=1e-6)


def test_parallel_axes_give_poses_but_no_fixation_point(graph):
    probe, node, joints, rec = graph
    t_parallel = now(probe)
    joints.publish(joint_state(np.zeros(6), t_parallel))
    wait_stamp(rec['left'], t_parallel)
    wait_stamp(rec['right'], t_parallel)
    # A verging state afterwards: its fixation point arrives after any the first one had.
    t_verged = t_parallel + 1e-3
    joints.publish(joint_state([0.0, 0.0, -0.1, 0.0, 0.1, 0.0], t_verged))
    fix = wait_stamp(rec['fixation'], t_verged)
    # The optical axes pass through the eyes' rotation centres, 0.15 m either side.
    assert fix.point.x == pytest.approx(0.15 / math.tan(0.1), abs=1e-9)
    assert not with_stamp(rec['fixation'], t_parallel)
    assert node.alive()


def test_bad_joint_states_are_dropped_and_the_node_keeps_running(graph):
    probe, node, joints, rec = graph
    good = [0.05, 0.0, -0.05, 0.0, 0.05, 0.0]
    t0 = now(probe)

    def set_position(k, value):
        def change(msg):
            msg.position[k] = value
        return change

    def truncate(msg):
        msg.position = msg.position[:-1]

    def duplicate(msg):
        msg.name[1] = msg.name[0]

    def infinite_velocity(msg):
        msg.velocity[3] = float('inf')

    def short_efforts(msg):
        msg.effort = [0.0] * 3

    bad = {
        t0 + 0.001: joint_state(good, t0 + 0.001, extra=set_position(2, float('nan'))),
        t0 + 0.002: joint_state(good, t0 + 0.002, extra=set_position(0, float('inf'))),
        t0 + 0.003: joint_state(good, t0 + 0.003, extra=infinite_velocity),
        t0 + 0.004: joint_state(good, t0 + 0.004, extra=short_efforts),
        t0 + 0.005: joint_state(good, t0 + 0.005, extra=truncate),
        t0 + 0.006: joint_state(good, t0 + 0.006, extra=duplicate),
        t0 - 60.0: joint_state(good, t0 - 60.0),                           # stale
        t0 + 60.0: joint_state(good, t0 + 60.0),                           # future
    }
    # Each bad state is followed by a good one, and the next pair goes out only when the good
    # one came back: the bad one reached the node (no queue overflow) and was not used.
    for k, (stamp, msg) in enumerate(bad.items()):
        joints.publish(msg)
        t_good = t0 + 0.1 + 0.001 * k
        joints.publish(joint_state(good, t_good))
        wait_stamp(rec['left'], t_good)
        wait_stamp(rec['fixation'], t_good)
    for stamp in bad:
        for r in rec.values():
            assert not with_stamp(r, stamp), f'bad joint state stamped {stamp} was used'
    assert node.alive()
    wait_for(lambda: 'joint state dropped: non-finite position' in node.output(), TIMEOUT,
             'the drop warning')


def partial_state(positions, stamp, velocity=float('nan')):
    """A broadcaster's message with some joints (``{name: position}``), NaN velocities."""
    msg = JointState()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.name = list(positions)
    msg.position = [float(v) for v in positions.values()]
    msg.velocity = [velocity] * len(positions)
    msg.effort = [float('nan')] * len(positions)
    return msg


def assert_poses(rec, stamp, q):
    for side, T in zip(('left', 'right'), HeadModel().camera_poses(q)):
        msg = wait_stamp(rec[side], stamp)
        p = msg.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-9)
        o = msg.pose.orientation
        np.testing.assert_allclose(matrix_from_quaternion_xyzw([o.x, o.y, o.z, o.w]), T[:3, :3],
                                   atol=1e-9)


def test_neck_and_eyes_from_separate_broadcasters_with_nan_velocities_and_extra_joints(graph):
    probe, node, joints, rec = graph
    neck, eyes = [0.1, -0.05], [-0.08, 0.03, 0.09, 0.02]
    t1 = now(probe)
    # The neck's broadcaster (with a torso joint this suite does not know), then the eyes'.
    joints.publish(partial_state(dict(zip(HEAD_JOINTS[:2], neck), torso_lift=0.3), t1))
    t2 = t1 + 0.004
    joints.publish(partial_state(dict(zip(HEAD_JOINTS[2:], eyes), caster_wheel=7.0), t2))
    # The eyes' message: the neck's newest reading with the eyes' own, stamped like it.
    assert_poses(rec, t2, neck + eyes)
    fix = wait_stamp(rec['fixation'], t2)
    assert np.allclose([fix.point.x, fix.point.y, fix.point.z],
                       HeadModel().gaze_state(neck + eyes).fixation_point, atol=1e-9)
    # The neck's next message moves the neck and keeps the eyes.
    t3 = t2 + 0.004
    joints.publish(partial_state(dict(zip(HEAD_JOINTS[:2], [0.0, 0.0])), t3))
    assert_poses(rec, t3, [0.0, 0.0] + eyes)
    # The wheels' broadcaster: nothing for the head, nothing published.
    t4 = t3 + 0.004
    joints.publish(partial_state({'left_wheel': 1.0, 'right_wheel': 2.0}, t4))
    t5 = t4 + 0.004
    joints.publish(partial_state(dict(zip(HEAD_JOINTS[2:], eyes)), t5))
    wait_stamp(rec['left'], t5)
    assert not with_stamp(rec['left'], t4)
    for name in ('torso_lift', 'caster_wheel'):
        wait_for(lambda: f"ignoring joint '{name}'" in node.output(), TIMEOUT,
                 f'the log line of {name}')
        assert node.output().count(f"ignoring joint '{name}'") == 1
    assert node.alive()


def test_the_robots_joint_names_by_parameter_and_a_head_joint_never_heard():
    domain = new_domain_id()
    names = [f'head_{n}' for n in HEAD_JOINTS] + ['base_left_wheel', 'base_right_wheel']
    node = NodeProcess('head_kinematics', 'head_state_publisher', domain,
                       params={'use_sim_time': False, 'joint_names': names},
                       name='head_state_publisher')
    probe = Probe(domain, name='head_state_names_probe')
    try:
        joints = probe.publisher(JointState, 'joint_states')
        rec = {side: probe.recorder(PoseStamped, f'stereo/{side}/pose')
               for side in ('left', 'right')}
        probe.wait_for_subscribers(joints, timeout=TIMEOUT)
        for r in rec.values():
            probe.wait_for_publishers(r, timeout=TIMEOUT)
        q = [0.05, 0.1, -0.1, 0.0, 0.1, 0.0]
        # The eyes alone: the neck was never heard, nothing can be published.
        eyes = dict(zip(names[2:6], q[2:]))
        deadline = time.monotonic() + TIMEOUT
        while 'head joints missing: neck_pan (never heard), neck_tilt (never heard)' not in \
                node.output():
            assert time.monotonic() < deadline, node.output()
            joints.publish(partial_state(eyes, now(probe)))
            time.sleep(0.1)
        assert not rec['left'].snapshot()
        # The suite's own names are another robot's joints here: ignored.
        joints.publish(joint_state(q, now(probe)))
        # The robot's names: the whole head.
        stamp = now(probe)
        publish_until_seen(joints, partial_state(dict(zip(names, q + [0.0, 0.0])), stamp),
                           rec.values())
        assert_poses(rec, stamp, q)
        wait_for(lambda: "ignoring joint 'neck_pan'" in node.output(), TIMEOUT, 'the log line')
        assert {stamp_to_sec(m.header.stamp) for m in rec['left'].snapshot()} == {stamp}
    finally:
        probe.close()
        code = node.stop()
    out = node.log_path.read_text(errors='replace')
    assert code == 0 and 'Traceback' not in out, out


@pytest.mark.parametrize('names, why', [
    (list(ALL_JOINTS[:7]), '7 names given, expected 8'),
    (list(ALL_JOINTS[:7]) + ['neck_pan'], 'duplicated names'),
])
def test_invalid_joint_names_are_refused_at_start_up(names, why):
    proc = NodeProcess('head_kinematics', 'head_state_publisher', new_domain_id(),
                       params={'joint_names': names}, name='head_state_publisher')
    wait_for(lambda: not proc.alive(), TIMEOUT, 'the node to refuse its parameter')
    code = proc.stop()
    out = proc.log_path.read_text(errors='replace')
    assert code == 2, out
    assert "parameter 'joint_names'" in out and why in out, out


def test_a_parameter_change_at_run_time_is_refused_not_ignored(graph):
    probe, node, _, _ = graph
    results = set_parameters(probe, 'head_state_publisher', frame_id='odom',
                             max_axis_gap=0.5)
    assert [r.successful for r in results] == [False, False]
    assert all('read-only' in r.reason for r in results), [r.reason for r in results]


def test_an_invalid_parameter_is_refused_at_start_up():
    proc = NodeProcess('head_kinematics', 'head_state_publisher', new_domain_id(),
                       params={'max_fixation_distance': -1.0}, name='head_state_publisher')
    wait_for(lambda: not proc.alive(), TIMEOUT, 'the node to refuse its parameter')
    code = proc.stop()
    out = proc.log_path.read_text(errors='replace')
    assert code == 2, out
    assert 'max_fixation_distance' in out and '-1.0' in out
