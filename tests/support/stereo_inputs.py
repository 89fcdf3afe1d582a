"""Inputs for a ``stereo_perception`` node drawn without the simulator, and a probe for them.

The images are grey with a red disc where a 3D point projects at given head joints, which the
``color_blob`` detector finds to well under a pixel: enough for a node to triangulate that
point, at a fraction of the simulator's set-up cost.
"""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

from head_kinematics.description import ALL_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import image_from_array, sec_to_stamp, stamp_to_sec

MODEL = HeadModel()
SIDES = ('left', 'right')
#: Head joints (rad, HEAD_JOINTS order) and a point (m, base_link) both cameras see there.
Q = np.array([0.05, -0.03, 0.06, 0.02, -0.04, 0.02])
TARGET = np.array([1.8, 0.1, 1.2])
WIDTH, HEIGHT = 400, 300


def joint_state(stamp, q=Q):
    """All eight joints at ``stamp`` (s): the head at ``q``, the wheels at 0."""
    msg = JointState(name=list(ALL_JOINTS))
    msg.header.stamp = sec_to_stamp(stamp)
    msg.position = [float(v) for v in q] + [0.0, 0.0]
    msg.velocity = [0.0] * len(ALL_JOINTS)
    return msg


def stereo_images(stamp, q=Q, point=TARGET, radius=8.0):
    """``{side: rgb8 Image}`` stamped ``stamp`` (s): grey, a red disc of ``radius`` px where
    ``point`` projects at ``q``."""
    msgs = {}
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    for side, uv in zip(SIDES, MODEL.project_both(q, point)):
        img = np.full((HEIGHT, WIDTH, 3), 110, np.uint8)
        img[(u - uv[0]) ** 2 + (v - uv[1]) ** 2 <= radius ** 2] = (220, 20, 20)
        msgs[side] = image_from_array(img, sec_to_stamp(stamp), MODEL.camera[side].frame)
    return msgs


def camera_info(side, width=WIDTH, height=HEIGHT):
    """The model's intrinsics of ``side``, no distortion."""
    msg = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
    msg.header.frame_id = MODEL.camera[side].frame
    msg.k = [float(v) for v in MODEL.K[side].ravel()]
    msg.d = [0.0] * 5
    return msg


def stamped(recorder, t):
    """The recorded messages stamped ``t`` (s)."""
    return [m for m in recorder.snapshot() if abs(stamp_to_sec(m.header.stamp) - t) < 1e-6]


def outcomes(recorder, t):
    """The ``outcome`` values of the status messages stamped ``t`` (s)."""
    return [kv.value for msg in stamped(recorder, t) for st in msg.status for kv in st.values
            if kv.key == 'outcome']


class StereoProbe:
    """Publishers of a stereo_perception node's inputs (``/clock`` too with ``sim_time``) and
    recorders of its outputs, matched before use."""

    def __init__(self, probe, sim_time=True):
        self.clock = probe.publisher(Clock, '/clock') if sim_time else None
        self.joints = probe.publisher(JointState, 'joint_states')
        self.images = {s: probe.publisher(Image, f'stereo/{s}/image_raw') for s in SIDES}
        self.infos = {s: probe.publisher(CameraInfo, f'stereo/{s}/camera_info') for s in SIDES}
        self.point = probe.recorder(PointStamped, 'target/point')
        self.pixels = {s: probe.recorder(PointStamped, f'target/{s}_pixel') for s in SIDES}
        self.status = probe.recorder(DiagnosticArray, 'stereo_perception/status')
        for pub in [self.joints, *self.images.values(), *self.infos.values()]:
            probe.wait_for_subscribers(pub)
        if self.clock is not None:
            probe.wait_for_subscribers(self.clock)
        for rec in [self.point, *self.pixels.values(), self.status]:
            probe.wait_for_publishers(rec)

    def camera_infos(self, **size):
        for s in SIDES:
            self.infos[s].publish(camera_info(s, **size))

    def publish_images(self, msgs):
        for s in SIDES:
            self.images[s].publish(msgs[s])

    def outputs(self, t):
        """Everything but the status published for stamp ``t``: point and pixels."""
        return stamped(self.point, t) + [m for s in SIDES for m in stamped(self.pixels[s], t)]
