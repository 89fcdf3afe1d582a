"""The installed stereo_perception node over its topics: 3D point, one-camera cases, bad input.

One node process (the project's parameter file, simulated time) is fed by a probe that
publishes `clock`, `joint_states`, both `camera_info` and both images rendered by the
simulator's renderer; the probe records `target/point`, the pixel topics, the status and a
debug image. That node subscribes reliably (``reliable_images``) so that every image the probe
sends arrives and each case is decided by the node, not by the transport; a second, fresh
node with the default sensor-data profile shows the missing-camera_info case and that the
profile works too; a third is given the robot's joint names (``joint_names``).

The probe publishes joint states either as one message with all joints, or ``split`` as
ros2_control robots with several joint_state_broadcasters do: the neck, the eyes (4 ms later)
and the wheels in messages of their own, NaN velocities and efforts, extra joints the suite
does not know.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from support.rosgraph import NodeProcess, new_domain_id, Probe, set_parameters, wait_for

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, WHEEL_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import image_from_array, sec_to_stamp, stamp_to_sec
from head_kinematics.transforms import transform_point
from sim_bridge.world import SimWorld

pytestmark = pytest.mark.integration

MODEL = HeadModel()
SIDES = ('left', 'right')
Q = np.array([0.05, -0.03, 0.06, 0.02, -0.04, 0.02])
BOTH = np.array([1.8, 0.1, 1.2])  # base_link, seen by both cameras at Q
JOINT_PERIOD = 0.01  # s, joint_states at 100 Hz


def left_only_point(q):
    """A near point at the left image's left edge: out of the right camera's view."""
    left, right = MODEL.camera_poses(q)
    ray = left[:3, :3] @ np.linalg.solve(MODEL.K['left'], [60.0, 150.0, 1.0])
    point = left[:3, 3] + 0.8 * ray / np.linalg.norm(ray)
    uv_r = MODEL.project(right, point, 'right')
    assert not (np.all(np.isfinite(uv_r)) and 0 <= uv_r[0] < 400 and 0 <= uv_r[1] < 300)
    return point


class Rig:
    """The probe's side of the test: publishers, recorders, the renderer, a running clock."""

    def __init__(self, probe, node, debug=True, robot_names=ALL_JOINTS):
        self.probe, self.node = probe, node
        self.robot = dict(zip(ALL_JOINTS, robot_names))  # canonical -> the robot's name
        self.clock = probe.publisher(Clock, 'clock')
        self.joints = probe.publisher(JointState, 'joint_states')
        self.images = {s: probe.publisher(Image, f'stereo/{s}/image_raw') for s in SIDES}
        self.infos = {s: probe.publisher(CameraInfo, f'stereo/{s}/camera_info') for s in SIDES}
        self.point = probe.recorder(PointStamped, 'target/point')
        self.pixels = {s: probe.recorder(PointStamped, f'target/{s}_pixel') for s in SIDES}
        self.status = probe.recorder(DiagnosticArray, 'stereo_perception/status')
        recorders = [self.point, *self.pixels.values(), self.status]
        if debug:
            self.debug = probe.recorder(Image, 'stereo/left/debug_image')
            recorders.append(self.debug)
        for pub in [self.clock, self.joints, *self.images.values(), *self.infos.values()]:
            probe.wait_for_subscribers(pub)
        for rec in recorders:
            probe.wait_for_publishers(rec)
        self.world = SimWorld(target_type='sphere')
        self.t = 1000.0
        self.t_joint = 1000.0

    def advance(self, dt=0.05, q=Q, joints=True, split=False, silent=()):
        """Move time on by ``dt``: clock, and joint states at 100 Hz up to just after it
        (``split``: in separate messages, see the module docstring; ``silent``: joints not
        published).

        Like a robot's stream: paced (a burst would overflow the sensor-data queue of depth
        5) and with the clock running along, so that no joint state is ahead of the clock.
        """
        self.t = round(self.t + dt, 6)
        if joints:
            for k, s in enumerate(np.arange(self.t_joint + JOINT_PERIOD,
                                            self.t + 1.5 * JOINT_PERIOD, JOINT_PERIOD)):
                self.clock.publish(Clock(clock=sec_to_stamp(min(round(s, 6), self.t))))
                if split:
                    self.split_joint_states(round(s, 6), q, wheels=k % 2 == 0, silent=silent)
                else:
                    self.joint_state(round(s, 6), q)
                time.sleep(0.002)
            self.t_joint = round(self.t + JOINT_PERIOD, 6)
        self.clock.publish(Clock(clock=sec_to_stamp(self.t)))
        return self.t

    def joint_state(self, t, q, names=ALL_JOINTS, positions=None, velocities=None):
        msg = JointState(name=[self.robot.get(n, n) for n in names])
        msg.header.stamp = sec_to_stamp(t)
        msg.position = (list(positions) if positions is not None
                        else [float(v) for v in q] + [0.0, 0.0])
        msg.velocity = [0.0] * len(msg.position) if velocities is None else list(velocities)
        self.joints.publish(msg)

    def split_joint_states(self, t, q, wheels=True, silent=()):
        """The neck's broadcaster at ``t`` (with a torso joint), the eyes' at ``t`` + 4 ms
        (with a caster), the wheels' at ``t``: NaN velocities and efforts (open-loop)."""
        values = dict(zip(HEAD_JOINTS, (float(v) for v in q)), left_wheel=0.0, right_wheel=0.0)
        groups = [(t, HEAD_JOINTS[:2], ['torso_lift']), (round(t + 0.004, 6), HEAD_JOINTS[2:],
                                                        ['caster_wheel'])]
        if wheels:
            groups.append((t, WHEEL_JOINTS, []))
        for stamp, names, extra in groups:
            names = [n for n in names if n not in silent]
            if not names:
                continue
            msg = JointState(name=[self.robot[n] for n in names] + extra)
            msg.header.stamp = sec_to_stamp(stamp)
            msg.position = [values[n] for n in names] + [0.5] * len(extra)
            msg.velocity = [math.nan] * len(msg.name)
            msg.effort = [math.nan] * len(msg.name)
            self.joints.publish(msg)

    def camera_info(self, t, k=None, model='plumb_bob', d=(0.0,) * 5):
        for s in SIDES:
            msg = CameraInfo(width=400, height=300, distortion_model=model)
            msg.header.stamp = sec_to_stamp(t)
            msg.header.frame_id = MODEL.camera[s].frame
            msg.k = [float(v) for v in (MODEL.K[s].ravel() if k is None else k)]
            msg.d = [float(v) for v in d]
            self.infos[s].publish(msg)

    def render(self, q, point):
        self.world.set_head_joint_positions(q)
        self.world.set_target_position(transform_point(self.world.base2world(), point))
        return self.world.render_stereo()

    def publish_images(self, t, images, encoding='rgb8'):
        for s, img in zip(SIDES, images):
            msg = image_from_array(img, sec_to_stamp(t), MODEL.camera[s].frame)
            if encoding != 'rgb8':
                msg.encoding = encoding
            self.images[s].publish(msg)

    def statuses(self, t):
        """Outcomes reported for stamp ``t``."""
        out = []
        for msg in self.status.snapshot():
            if abs(stamp_to_sec(msg.header.stamp) - t) < 1e-6:
                out += [{kv.key: kv.value for kv in st.values} | {'message': st.message}
                        for st in msg.status]
        return out

    def wait_outcome(self, t, outcome, count=1, timeout=10.0):
        wait_for(lambda: sum(s['outcome'] == outcome for s in self.statuses(t)) >= count,
                 timeout, f'status {outcome!r} for stamp {t} (got {self.statuses(t)})')
        return [s for s in self.statuses(t) if s['outcome'] == outcome]

    @staticmethod
    def at(recorder, t):
        return [m for m in recorder.snapshot() if abs(stamp_to_sec(m.header.stamp) - t) < 1e-6]


@pytest.fixture(scope='module')
def rig():
    domain = new_domain_id()
    node = NodeProcess('stereo_perception', 'stereo_perception', domain,
                       params={'publish_debug_images': True, 'joint_buffer_duration': 0.5,
                               'warning_period': 0.0, 'reliable_images': True})
    probe = Probe(domain, name='stereo_perception_probe')
    r = None
    try:
        r = Rig(probe, node)
        # Warm-up: the first camera_info may land after the first images.
        triangulated(r, Q, BOTH, attempts=5)
        yield r
    finally:
        if r is not None:
            r.world.close()
        probe.close()
        code = node.stop()
        out = node.log_path.read_text()
        assert code == 0, out
        assert 'Traceback' not in out, out


def triangulated(rig, q, point, attempts=1, split=False):
    """Publish a good pair (camera_info, joint state, images); return ``(t, point msg)``.

    ``attempts`` > 1 retries with a new stamp: after a bad camera_info the good one travels on
    its own topic and may land after the next images. ``split``: see :meth:`Rig.advance`.
    """
    for attempt in range(attempts):
        t = rig.advance(q=q, split=split)
        rig.camera_info(t)
        rig.publish_images(t, rig.render(q, point))
        if attempt == attempts - 1:
            rig.wait_outcome(t, 'ok')
            break
        try:
            wait_for(lambda: rig.statuses(t), 3.0, f'a status for stamp {t}')
        except TimeoutError:
            continue  # a best-effort image lost on the way: send the next pair
        if any(st['outcome'] == 'ok' for st in rig.statuses(t)):
            break
    wait_for(lambda: rig.at(rig.point, t), 5.0, 'target/point')
    return t, rig.at(rig.point, t)[0]


def test_target_seen_by_both_cameras_is_published_in_base_link(rig):
    t, msg = triangulated(rig, Q, BOTH)
    assert msg.header.frame_id == 'base_link'
    got = np.array([msg.point.x, msg.point.y, msg.point.z])
    err = np.linalg.norm(got - BOTH)
    assert err <= 0.005 * np.linalg.norm(BOTH - MODEL.camera_poses(Q)[0][:3, 3]), err
    uv_true = MODEL.project_both(Q, BOTH)
    for s, uv in zip(SIDES, uv_true):
        wait_for(lambda s=s: rig.at(rig.pixels[s], t), 5.0, f'{s} pixel')
        px = rig.at(rig.pixels[s], t)[0]
        assert px.header.frame_id == MODEL.camera[s].frame and px.point.z == 0.0
        assert math.hypot(px.point.x - uv[0], px.point.y - uv[1]) < 0.5
    (status,) = rig.statuses(t)
    assert float(status['reprojection_error_left']) < 0.5
    wait_for(lambda: rig.at(rig.debug, t), 5.0, 'debug image')
    debug = rig.at(rig.debug, t)[0]
    assert (debug.width, debug.height, debug.encoding) == (400, 300, 'rgb8')


def test_target_seen_by_one_camera_gives_its_pixel_and_no_point(rig):
    point = left_only_point(Q)
    t = rig.advance()
    rig.camera_info(t)
    rig.publish_images(t, rig.render(Q, point))
    rig.wait_outcome(t, 'left_only')
    wait_for(lambda: rig.at(rig.pixels['left'], t), 5.0, 'left pixel')
    px = rig.at(rig.pixels['left'], t)[0]
    uv = MODEL.project(MODEL.camera_poses(Q)[0], point, 'left')
    assert math.hypot(px.point.x - uv[0], px.point.y - uv[1]) < 1.0
    # The status of this stamp is out, so anything the node would publish for it has been.
    t_after, _ = triangulated(rig, Q, BOTH)
    assert rig.at(rig.point, t) == []
    assert rig.at(rig.pixels['right'], t) == []


def bad_pair(rig, outcome, publish, count=1):
    """Publish bad input via ``publish(t)`` and check the stated drop; then the node still
    triangulates a good pair."""
    t = rig.advance()
    publish(t)
    (status, *_) = rig.wait_outcome(t, outcome, count=count)
    assert rig.at(rig.point, t) == []
    assert rig.node.alive()
    triangulated(rig, Q, BOTH, attempts=3)
    return status


def test_image_size_unlike_camera_info_is_dropped(rig):
    def publish(t):
        rig.camera_info(t)
        small = [img[::2, ::2].copy() for img in rig.render(Q, BOTH)]
        rig.publish_images(t, small)
    status = bad_pair(rig, 'size_mismatch', publish, count=2)
    assert '200 x 150' in status['message']


def test_unusable_encoding_is_dropped(rig):
    def publish(t):
        rig.camera_info(t)
        rig.publish_images(t, rig.render(Q, BOTH), encoding='mono8')
    assert 'mono8' in bad_pair(rig, 'encoding', publish, count=2)['message']


def test_image_data_not_matching_its_header_is_dropped(rig):
    def publish(t):
        rig.camera_info(t)
        rig.publish_images(t, rig.render(Q, BOTH), encoding='bgra8')  # 3 bytes, says 4
    bad_pair(rig, 'bad_image', publish, count=2)


def test_invalid_camera_info_is_dropped_and_the_last_valid_one_kept(rig):
    t = rig.advance()
    rig.camera_info(t, k=[0.0] * 9)
    # Let the bad camera_info land before the images (one topic each, no ordering).
    wait_for(lambda: 'focal lengths must be positive' in rig.node.output(), 5.0,
             'camera_info warning')
    rig.publish_images(t, rig.render(Q, BOTH))
    rig.wait_outcome(t, 'ok')
    wait_for(lambda: rig.at(rig.point, t), 5.0, 'target/point')
    msg = rig.at(rig.point, t)[0]
    assert np.linalg.norm(np.array([msg.point.x, msg.point.y, msg.point.z]) - BOTH) < 0.01


def test_an_unsupported_distortion_model_is_refused_by_name(rig):
    t = rig.advance()
    rig.camera_info(t, model='equidistant', d=(0.1, 0.01, 0.0, 0.0))
    wait_for(lambda: "distortion model 'equidistant' is not supported" in rig.node.output(),
             5.0, 'camera_info warning')
    # The last valid intrinsics stay in use.
    rig.publish_images(t, rig.render(Q, BOTH))
    rig.wait_outcome(t, 'ok')


def test_images_much_newer_than_the_joint_states_are_dropped_as_stale(rig):
    t = rig.advance(0.5, joints=False)  # the joint states stopped 0.5 s ago
    rig.camera_info(t)
    rig.publish_images(t, rig.render(Q, BOTH))
    (status, *_) = rig.wait_outcome(t, 'joint_state_stale')
    assert 'newer than the last joint state' in status['message']
    assert rig.at(rig.point, t) == []
    triangulated(rig, Q, BOTH)


def test_images_older_than_the_joint_buffer_are_dropped(rig):
    t = rig.advance(0.8)  # 0.8 s of joint states up to t; the node keeps 0.5 s
    # A good pair at t proves the joint states up to t arrived (one topic keeps its order).
    rig.camera_info(t)
    rig.publish_images(t, rig.render(Q, BOTH))
    rig.wait_outcome(t, 'ok')
    t_old = round(t - 0.7, 6)
    rig.publish_images(t_old, rig.render(Q, BOTH))
    (status,) = rig.wait_outcome(t_old, 'image_older_than_joint_buffer')
    assert 'older than the oldest joint state' in status['message']
    assert rig.at(rig.point, t_old) == []
    assert rig.node.alive()


def test_future_stamp_is_dropped(rig):
    t = rig.advance()
    rig.camera_info(t)
    rig.publish_images(t + 5.0, rig.render(Q, BOTH))
    status = rig.wait_outcome(t + 5.0, 'bad_stamp', count=2)
    assert 'in the future' in status[0]['message']
    assert rig.at(rig.point, t + 5.0) == []
    triangulated(rig, Q, BOTH)


@pytest.mark.parametrize('names, positions, velocities, why', [
    (ALL_JOINTS, [math.nan] + [0.3] * 7, None, 'non-finite position'),
    (ALL_JOINTS, [0.3] * 8, [0.0] * 3 + [-math.inf] + [0.0] * 4, 'infinite velocity'),
    (list(ALL_JOINTS[:-1]) + [ALL_JOINTS[0]], [0.3] * 8, None, 'duplicated joint names'),
    (ALL_JOINTS, [0.3] * 5, None, '5 positions for 8 names'),
])
def test_bad_joint_states_are_dropped_and_do_not_move_the_point(rig, names, positions,
                                                                velocities, why):
    t = rig.advance()
    rig.camera_info(t)
    # Same stamp as a good one, wrong angles: if it were taken it would replace the good sample.
    rig.joint_state(t, Q, names=names, positions=positions, velocities=velocities)
    wait_for(lambda: why in rig.node.output(), 5.0, f'warning {why!r}')
    rig.publish_images(t, rig.render(Q, BOTH))
    rig.wait_outcome(t, 'ok')
    wait_for(lambda: rig.at(rig.point, t), 5.0, 'target/point')
    msg = rig.at(rig.point, t)[0]
    got = np.array([msg.point.x, msg.point.y, msg.point.z])
    assert np.linalg.norm(got - BOTH) < 0.01
    assert rig.node.alive()


Q2 = Q + np.array([0.02, 0.01, -0.03, 0.01, 0.02, -0.01])


def test_split_joint_states_are_interpolated_per_joint_and_unknown_joints_reported(rig):
    rig.advance(0.1, q=Q2, split=True)   # the last single message had Q: now all at Q2
    t, msg = triangulated(rig, Q2, BOTH, split=True)
    got = np.array([msg.point.x, msg.point.y, msg.point.z])
    assert np.linalg.norm(got - BOTH) < 0.01
    (status,) = rig.wait_outcome(t, 'ok')
    assert status['unknown_joints'].startswith('torso_lift (')
    assert 'caster_wheel (' in status['unknown_joints']
    for name in ('torso_lift', 'caster_wheel'):
        assert rig.node.output().count(f"ignoring joint '{name}'") == 1


def test_a_head_joint_whose_broadcaster_stopped_makes_the_images_stale(rig):
    rig.advance(0.05, q=Q2, split=True)
    t = rig.advance(0.3, q=Q2, split=True, silent=HEAD_JOINTS[:2])  # the neck's stopped
    rig.camera_info(t)
    rig.publish_images(t, rig.render(Q2, BOTH))
    (status, *_) = rig.wait_outcome(t, 'joint_state_stale')
    assert status['message'].endswith('of neck_pan, neck_tilt'), status['message']
    assert rig.at(rig.point, t) == []
    triangulated(rig, Q, BOTH)


def test_a_parameter_change_at_run_time_is_refused_not_ignored(rig):
    results = set_parameters(rig.probe, 'stereo_perception', detector='foo',
                             max_joint_lag=0.2)
    assert [r.successful for r in results] == [False, False]
    assert all('read-only' in r.reason for r in results), [r.reason for r in results]
    triangulated(rig, Q, BOTH)      # still working with what it started with


def test_drop_warnings_name_their_reason(rig):
    out = rig.node.output()
    for reason in ('size_mismatch', 'encoding', 'bad_image', 'bad_camera_info',
                   'joint_state_stale', 'image_older_than_joint_buffer', 'bad_joint_state',
                   'bad_stamp'):
        assert f'stereo_perception.{reason}' in out, reason


def test_fresh_node_drops_images_without_camera_info_then_triangulates_with_default_qos():
    domain = new_domain_id()
    node = NodeProcess('stereo_perception', 'stereo_perception', domain)
    probe = Probe(domain, name='stereo_perception_default_qos')
    rig = None
    try:
        rig = Rig(probe, node, debug=False)
        # No camera_info yet. Best effort may lose an image of a burst: send a few pairs.
        status = None
        for _ in range(10):
            t = rig.advance()
            rig.publish_images(t, rig.render(Q, BOTH))
            try:
                (status, *_) = rig.wait_outcome(t, 'no_camera_info', timeout=3.0)
                break
            except TimeoutError:
                continue
        assert status is not None, 'no image reached the node'
        assert 'camera_info received yet' in status['message']
        assert rig.at(rig.point, t) == []
        t, msg = triangulated(rig, Q, BOTH, attempts=10)
        got = np.array([msg.point.x, msg.point.y, msg.point.z])
        assert np.linalg.norm(got - BOTH) < 0.01
    finally:
        if rig is not None:
            rig.world.close()
        probe.close()
        assert node.stop() == 0, node.log_path.read_text()


def test_the_robots_joint_names_by_parameter():
    domain = new_domain_id()
    names = [f'head_{n}' for n in HEAD_JOINTS] + [f'base_{n}' for n in WHEEL_JOINTS]
    node = NodeProcess('stereo_perception', 'stereo_perception', domain,
                       params={'reliable_images': True, 'joint_names': names})
    probe = Probe(domain, name='stereo_perception_joint_names')
    rig = None
    try:
        rig = Rig(probe, node, debug=False, robot_names=names)
        t, msg = triangulated(rig, Q2, BOTH, attempts=5, split=True)
        got = np.array([msg.point.x, msg.point.y, msg.point.z])
        assert np.linalg.norm(got - BOTH) < 0.01
        # The suite's own names are some other joints of this robot: ignored, never used.
        rig.robot = {n: n for n in ALL_JOINTS}
        t = rig.advance(0.2, q=Q)
        rig.camera_info(t)
        rig.publish_images(t, rig.render(Q, BOTH))
        (status, *_) = rig.wait_outcome(t, 'joint_state_stale')
        assert "ignoring joint 'neck_pan'" in node.output()
    finally:
        if rig is not None:
            rig.world.close()
        probe.close()
        assert node.stop() == 0, node.log_path.read_text()


@pytest.mark.parametrize('params, words', [
    ({'joint_offsets': [0.0] * 5}, ['joint_offsets', '6 entries']),
    ({'joint_names': ['a'] * 8}, ['joint_names', "duplicated names ['a']"]),
    ({'max_reprojection_error': -1.0}, ['max_reprojection_error', '-1.0']),
    ({'detector': 'sonar'}, ['detector', 'sonar']),
])
def test_invalid_parameters_are_refused_at_start(params, words):
    node = NodeProcess('stereo_perception', 'stereo_perception', new_domain_id(), params=params)
    try:
        node.proc.wait(timeout=20.0)
    finally:
        node.stop()
    out = node.log_path.read_text()
    assert node.proc.returncode == 2, out
    for w in words:
        assert w in out, out
