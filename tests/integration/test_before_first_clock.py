"""Nodes on simulated time before the first ``/clock``: stamped input is dropped, not taken.

A node with ``use_sim_time`` reads zero until a ``/clock`` arrives, so it has no time to judge a
stamp against. ``stereo_perception`` and ``head_state_publisher`` drop what comes meanwhile with
a throttled warning, "no /clock yet" (``stereo_perception`` also reports each image's drop as
``no_clock`` on its status), publish nothing from it and keep nothing of it; once a ``/clock``
runs they work as usual. Each test starts its node fresh (it must never have had a clock) and
publishes everything itself; the images are drawn (``support.stereo_inputs``), not rendered.
"""

import time

from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for
from support.stereo_inputs import (joint_state, MODEL, outcomes, SIDES, stamped,
                                   stereo_images, StereoProbe, TARGET)

from head_kinematics.ros_utils import sec_to_stamp

pytestmark = pytest.mark.integration

TIMEOUT = 10.0


def start_node(executable, package, domain, params):
    node = NodeProcess(package, executable, domain, params=params)
    wait_for(lambda: '[INFO]' in node.output() or not node.alive(), 30.0,
             f'{executable} started')
    assert node.alive(), node.output()
    return node


def finish(node, probe):
    probe.close()
    code = node.stop()
    out = node.output()
    assert code == 0, out
    assert 'Traceback' not in out, out


def test_stereo_perception_drops_everything_until_the_first_clock_then_triangulates():
    domain = new_domain_id()
    node = start_node('stereo_perception', 'stereo_perception', domain,
                      {'use_sim_time': True, 'reliable_images': True, 'warning_period': 0.0})
    probe = Probe(domain, name='no_clock_stereo_probe')
    try:
        io = StereoProbe(probe)
        clock, joints, point, pixels, status = io.clock, io.joints, io.point, io.pixels, io.status

        # No /clock: joint states bracketing the images, then the images. Every image comes
        # back with its status (reliable transport: each one reaches the node). The
        # camera_info travels on topics of its own and may land after the first images
        # (dropped as no_camera_info then): pairs are sent until two were judged on their
        # stamps.
        t0 = 1000.0
        for k in range(-3, 10):
            joints.publish(joint_state(t0 + 0.01 * k))
        early, sent = [], []
        while len(early) < 2:
            assert len(sent) < 10, [outcomes(status, t) for t in sent]
            t = round(t0 + 0.02 * len(sent), 6)
            sent.append(t)
            io.camera_infos()
            io.publish_images(stereo_images(t))
            wait_for(lambda t=t: len(outcomes(status, t)) >= 2, TIMEOUT, f'status at {t}')
            if outcomes(status, t) == ['no_clock', 'no_clock']:
                early.append(t)
            else:
                assert set(outcomes(status, t)) <= {'no_camera_info', 'no_clock'}, (
                    outcomes(status, t))
        # The joint states' warning: they travel on their own topic, so it may come later.
        wait_for(lambda: 'joint_states: no /clock yet' in node.output(), TIMEOUT,
                 'the joint states dropped before the clock')
        out = node.output()
        assert 'image: no /clock yet' in out and 'stereo_perception.no_clock' in out, out
        for msg in stamped(status, early[0]):
            assert all('no /clock yet' in st.message for st in msg.status)
        assert point.snapshot() == [] and all(p.snapshot() == [] for p in pixels.values())

        # The clock starts; the same kind of input now gives a point. Repeated with newer
        # stamps until one goes through: the node may read the first /clock after the next
        # joint states (another topic, no order between them).
        t = sent[-1]
        deadline = time.monotonic() + 3 * TIMEOUT
        while not stamped(point, t):
            assert time.monotonic() < deadline, (
                f'no target/point after the clock started (status {outcomes(status, t)})')
            t = round(t + 0.1, 6)
            clock.publish(Clock(clock=sec_to_stamp(t)))
            for k in range(-3, 4):
                joints.publish(joint_state(round(t + 0.01 * k, 6)))
            clock.publish(Clock(clock=sec_to_stamp(t + 0.03)))
            io.publish_images(stereo_images(t))
            try:
                wait_for(lambda t=t: stamped(point, t), 2.0, f'target/point at {t}')
            except TimeoutError:
                continue
        (msg,) = stamped(point, t)
        got = np.array([msg.point.x, msg.point.y, msg.point.z])
        assert np.linalg.norm(got - TARGET) < 0.01, got
        # Nothing of before the clock was kept or published late.
        for t_early in early:
            assert io.outputs(t_early) == []
        assert node.alive()
    finally:
        finish(node, probe)


def test_head_state_publisher_drops_joint_states_until_the_first_clock():
    domain = new_domain_id()
    node = start_node('head_state_publisher', 'head_kinematics', domain, {'use_sim_time': True})
    probe = Probe(domain, name='no_clock_head_probe')
    try:
        clock = probe.publisher(Clock, '/clock')
        joints = probe.publisher(JointState, 'joint_states')
        poses = {s: probe.recorder(PoseStamped, f'stereo/{s}/pose') for s in SIDES}
        fixation = probe.recorder(PointStamped, 'gaze/fixation_point')
        for pub in (clock, joints):
            probe.wait_for_subscribers(pub)
        for rec in [*poses.values(), fixation]:
            probe.wait_for_publishers(rec)

        verged = MODEL.verge_eyes(TARGET, 0.05, -0.03)      # the eyes fixate: a fixation point
        assert verged.reachable
        # One reading before any /clock: the warning says it was taken (and dropped) then. More
        # of them could still wait in the node's queue when the clock starts: its executor
        # takes a message per topic in turn, and they would rightly count as fresh then.
        early = [1000.0]
        for t in early:
            joints.publish(joint_state(t, verged.q))
        wait_for(lambda: 'joint state dropped: no /clock yet' in node.output(), TIMEOUT,
                 'the no-clock warning')

        t = early[-1]
        deadline = time.monotonic() + 3 * TIMEOUT
        while not stamped(poses['left'], t):
            assert time.monotonic() < deadline, 'no pose after the clock started'
            t = round(t + 0.1, 6)
            clock.publish(Clock(clock=sec_to_stamp(t)))
            joints.publish(joint_state(t, verged.q))
            try:
                wait_for(lambda t=t: stamped(poses['left'], t), 1.0, f'a pose at {t}')
            except TimeoutError:
                continue
        for s in SIDES:
            wait_for(lambda s=s, t=t: stamped(poses[s], t), TIMEOUT, f'{s} pose at {t}')
        wait_for(lambda: stamped(fixation, t), TIMEOUT, f'fixation point at {t}')
        # One topic keeps its order: an answer to an early joint state would be in by now.
        for t_early in early:
            for rec in [*poses.values(), fixation]:
                assert stamped(rec, t_early) == [], f'joint state at {t_early} was used'
        assert node.alive()
    finally:
        finish(node, probe)
