"""Stereo perception without ROS: detect per image, pair by stamp, triangulate at that instant.

Pure Python (numpy, OpenCV), no rclpy: the node feeds it decoded messages and publishes what
comes out. The flow:

1. :meth:`StereoPerception.add_joint_state` stores head joint angles in a
   :class:`~head_kinematics.joint_buffer.JointBuffer`; a joint state may carry some of the
   head joints only (the neck and the eyes from different broadcasters): each joint is
   interpolated between its own samples.
2. :func:`image_header_problem` rules out, from an Image message's header alone, an image too
   large to decode (``max_image_pixels``) or one whose data does not match its header;
   :meth:`StereoPerception.add_image` checks one image against its camera's intrinsics
   (:meth:`StereoPerception.image_problem` first, on the message's size and encoding), runs the
   detector at once (so a camera's pixel is known even when the other camera's image never
   comes or does not show the target) and pairs it with the other camera's image of the same
   stamp.
3. A pair where both cameras see the target is triangulated with both camera poses computed
   by :class:`~head_kinematics.robot_model.HeadModel` at the joint angles interpolated at the
   images' stamp. A pair newer than the newest joint state waits for the joint state that
   brackets it, up to ``max_joint_lag`` seconds; beyond that it is dropped as stale.

Every dropped input has a reason code (the constants below) and a message with numbers.
"""

from collections import deque
from dataclasses import dataclass, field
import math

import cv2
import numpy as np

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.joint_buffer import EMPTY, GAP, JointBuffer, TOO_NEW, TOO_OLD
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import invert_transform, transform_point

from .detectors import check_rgb
from .triangulation import Intrinsics, project_point, triangulate

__all__ = [
    'SIDES',
    'OUTPUT_FRAMES',
    'ImageOutcome',
    'StereoOutcome',
    'StereoPairer',
    'StereoPerception',
    'annotate',
    'NO_CAMERA_INFO',
    'SIZE_MISMATCH',
    'ENCODING',
    'NO_JOINT_STATE',
    'IMAGE_TOO_OLD',
    'JOINT_STATE_STALE',
    'JOINT_STATE_GAP',
    'NOT_SEEN',
    'LEFT_ONLY',
    'RIGHT_ONLY',
    'AT_BORDER',
    'UNPAIRED',
    'WAITING_FULL',
    'MAX_WAITING',
    'IMAGE_TOO_LARGE',
    'BAD_IMAGE',
    'DEFAULT_MAX_IMAGE_PIXELS',
    'BYTES_PER_PIXEL',
    'image_header_problem',
]

SIDES = ('left', 'right')
#: Frames ``target/point`` can be expressed in: base_link and the head's links.
OUTPUT_FRAMES = ('base_link', 'neck_pan_link', 'neck_tilt_link', 'left_camera_optical_frame',
                 'right_camera_optical_frame')

NO_CAMERA_INFO = 'no_camera_info'
SIZE_MISMATCH = 'size_mismatch'
ENCODING = 'encoding'
NO_JOINT_STATE = 'no_joint_state'
IMAGE_TOO_OLD = 'image_older_than_joint_buffer'
JOINT_STATE_STALE = 'joint_state_stale'
JOINT_STATE_GAP = 'joint_state_gap'
NOT_SEEN = 'not_seen'
LEFT_ONLY = 'left_only'
RIGHT_ONLY = 'right_only'
AT_BORDER = 'at_image_border'
WAITING_FULL = 'too_many_pairs_waiting'
#: Most stereo pairs kept waiting for their joint state: a few camera frames' worth within
#: ``max_joint_lag``; more (images that repeat one stamp, a clock that stands still) drop the
#: oldest.
MAX_WAITING = 8
UNPAIRED = 'unpaired'
CLOCK_JUMP = 'clock_jump'
IMAGE_TOO_LARGE = 'image_too_large'
BAD_IMAGE = 'bad_image'
#: Default of the node's ``max_image_pixels``: 4096 x 3072 px (12.6 MP), above the sensors of
#: stereo cameras (1280 x 800 to 2208 x 1242 per eye; 12 MP machine-vision ones are 4096 x
#: 3000) and 105 times the simulator's 400 x 300. The colour-blob detector takes about 70 ms
#: of CPU on an image that large on the project's machine (5 ms per MP): a pair still fits in
#: a fraction of a second, where an unchecked 10000 x 10000 one takes seconds.
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 3072
#: Bytes per pixel of the encodings the detectors read (sensor_msgs/image_encodings).
BYTES_PER_PIXEL = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1}
_MAX_BYTES_PER_PIXEL = max(BYTES_PER_PIXEL.values())


def image_header_problem(side, width, height, step, encoding, data_length, max_pixels):
    """``(reason, message)`` when an Image message's header rules it out before it is decoded,
    else ``(None, '')``.

    From the header fields alone (``width``, ``height`` px, ``step`` bytes per row, the data's
    length in bytes): an empty image, more than ``max_pixels`` pixels or more bytes than
    ``max_pixels`` pixels of the widest encoding take (:data:`IMAGE_TOO_LARGE`), rows
    narrower than the encoding needs or data whose length is not ``step * height``
    (:data:`BAD_IMAGE`). An encoding the detectors do not read is left to
    :meth:`StereoPerception.image_problem`.
    """
    if width <= 0 or height <= 0:
        return BAD_IMAGE, f'{side} image is empty ({width} x {height} px)'
    if width * height > max_pixels:
        return IMAGE_TOO_LARGE, (f'{side} image is {width} x {height} px '
                                 f'({width * height / 1e6:.1f} MP), more than max_image_pixels '
                                 f'{max_pixels} px ({max_pixels / 1e6:.1f} MP)')
    if data_length > _MAX_BYTES_PER_PIXEL * max_pixels:
        return IMAGE_TOO_LARGE, (f'{side} image has {data_length} bytes of data, more than '
                                 f'{_MAX_BYTES_PER_PIXEL} bytes for each of max_image_pixels '
                                 f'{max_pixels} px')
    channels = BYTES_PER_PIXEL.get(encoding)
    if channels is not None and step < width * channels:
        return BAD_IMAGE, (f'{side} image step {step} bytes too small for {width} px of '
                           f'{encoding} ({channels} bytes each)')
    if data_length != step * height:
        return BAD_IMAGE, (f'{side} image data length {data_length} bytes != step {step} x '
                           f'height {height}')
    return None, ''


@dataclass(frozen=True)
class ImageOutcome:
    """One image after detection: its side, stamp (s) and ``detection`` (None: not seen)."""

    side: str
    stamp: float
    detection: object = None


@dataclass
class StereoOutcome:
    """One stereo pair's result.

    ``point``: the target (3,) in ``frame`` (m), or None with ``reason`` / ``message`` saying
    why. ``detections``: (left, right) detections or None. ``joints``: the six head angles
    (rad) used. ``triangulation``: the :class:`~stereo_perception.triangulation.Triangulation`
    when one was attempted. ``reprojected``: (left_uv, right_uv) px of the point.
    ``images``: the pair's RGB images when the perception keeps them (debug output).
    """

    stamp: float
    frame: str
    detections: tuple = (None, None)
    joints: np.ndarray | None = None
    point: np.ndarray | None = None
    triangulation: object = None
    reprojected: tuple = (None, None)
    reason: str | None = None
    message: str = ''
    joint_gap: float = 0.0
    images: tuple = field(default=(None, None), repr=False)

    @property
    def ok(self):
        """True when a 3D point was produced."""
        return self.point is not None


class StereoPairer:
    """Pairs left and right items whose stamps differ by at most ``tolerance`` seconds.

    Keeps the ``depth`` newest unpaired items per side; an item older than the one a pair is
    made with can no longer pair and is returned by :meth:`add` as discarded.
    """

    def __init__(self, tolerance=0.002, depth=4):
        if not (math.isfinite(tolerance) and tolerance >= 0.0):
            raise ValueError(f'tolerance must be a non-negative number of seconds, '
                             f'got {tolerance!r}')
        if int(depth) < 1:
            raise ValueError(f'depth must be at least 1, got {depth!r}')
        self.tolerance = float(tolerance)
        self.depth = int(depth)
        self._queues = {side: deque() for side in SIDES}

    def add(self, side, stamp, item):
        """Add an item; return ``(pair, discarded)``.

        ``pair`` is ``(stamp, left_item, right_item)`` (stamp of the left item) or None;
        ``discarded`` lists ``(side, stamp, item)`` that can never pair any more.
        """
        if side not in SIDES:
            raise ValueError(f'side must be one of {SIDES}, got {side!r}')
        other = 'right' if side == 'left' else 'left'
        queue, others = self._queues[side], self._queues[other]
        discarded = []
        best = None
        for i, (t, _) in enumerate(others):
            if abs(t - stamp) <= self.tolerance and (
                    best is None or abs(t - stamp) < abs(others[best][0] - stamp)):
                best = i
        if best is None:
            queue.append((stamp, item))
            while len(queue) > self.depth:
                t, old = queue.popleft()
                discarded.append((side, t, old))
            return None, discarded
        for _ in range(best):
            t, old = others.popleft()
            discarded.append((other, t, old))
        t_other, other_item = others.popleft()
        # Items of this side older than the pair can no longer find a partner either.
        while queue and queue[0][0] < stamp:
            t, old = queue.popleft()
            discarded.append((side, t, old))
        if side == 'left':
            return (stamp, item, other_item), discarded
        return (t_other, other_item, item), discarded

    def clear(self):
        """Forget every unpaired item."""
        for q in self._queues.values():
            q.clear()


@dataclass
class _Frame:
    stamp: float
    detection: object
    intrinsics: Intrinsics
    image: np.ndarray | None


class StereoPerception:
    """Target detection, stereo pairing, joint interpolation and triangulation.

    Parameters
    ----------
    detector : object
        A detector of :mod:`stereo_perception.detectors` (``detect(rgb) -> Detection | None``).
    model : HeadModel, optional
        Kinematics giving the camera poses; a model with ``joint_offsets`` is a deliberately
        wrong one. Defaults to the nominal model.
    output_frame : str
        Frame of the output point, one of :data:`OUTPUT_FRAMES`.
    pair_tolerance : float
        Largest stamp difference (s) between the two images of a pair.
    joint_buffer_duration : float
        Seconds of joint states kept; older images cannot be triangulated.
    max_joint_lag : float
        A pair may be newer than the newest joint state by at most this (s): it then waits for
        the joint state after it; newer pairs are dropped as stale.
    max_joint_gap : float
        Largest time (s) between the two joint states interpolated between; a pair whose
        stamp falls in a longer gap (lost joint states) is dropped.
    max_reprojection_error : float
        Reject a point whose reprojection error exceeds this in either image (px).
    min_depth : float
        Reject a point less than this far (m) in front of either camera.
    use_border_detections : bool
        Triangulate a target that touches the image border (its centroid is then biased).
    keep_images : bool
        Keep the pair's images in the outcome (for annotated debug images).
    """

    def __init__(self, detector, model=None, output_frame='base_link', pair_tolerance=0.002,
                 joint_buffer_duration=2.0, max_joint_lag=0.1, max_joint_gap=0.1,
                 max_reprojection_error=2.0, min_depth=0.05, use_border_detections=False,
                 keep_images=False):
        if output_frame not in OUTPUT_FRAMES:
            raise ValueError(f'output_frame must be one of {OUTPUT_FRAMES}, got {output_frame!r}')
        for name, value in (('max_joint_lag', max_joint_lag), ('max_joint_gap', max_joint_gap),
                            ('max_reprojection_error', max_reprojection_error),
                            ('min_depth', min_depth)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a non-negative number, got {value!r}')
        self.detector = detector
        self.model = model if model is not None else HeadModel()
        self.output_frame = output_frame
        self.max_joint_lag = float(max_joint_lag)
        self.max_reprojection_error = float(max_reprojection_error)
        self.min_depth = float(min_depth)
        self.use_border_detections = bool(use_border_detections)
        self.keep_images = bool(keep_images)
        self.buffer = JointBuffer(HEAD_JOINTS, duration=joint_buffer_duration,
                                  max_extrapolation=0.0, max_gap=max(max_joint_gap, 1e-9))
        self.pairer = StereoPairer(pair_tolerance)
        self.intrinsics = {side: None for side in SIDES}
        self.camera_frames = {side: self.model.camera[side].frame for side in SIDES}
        self._waiting = deque()
        self._dropped = []    # pairs pushed out of _waiting, reported by the next add_image

    # -- inputs ------------------------------------------------------------------------------

    def set_camera_info(self, side, k, d, width, height, distortion_model='plumb_bob'):
        """Store one camera's intrinsics (K row-major 9, D of ``distortion_model``, size px);
        ``ValueError`` if bad (an unsupported distortion model included)."""
        if side not in SIDES:
            raise ValueError(f'side must be one of {SIDES}, got {side!r}')
        self.intrinsics[side] = Intrinsics.from_values(k, d, width, height, distortion_model)

    def image_problem(self, side, width, height, encoding):
        """``(reason, message)`` if an image of this size and encoding cannot be used, else
        ``(None, '')``: no camera info yet, size unlike the camera info, unusable encoding."""
        cam = self.intrinsics[side]
        if cam is None:
            return NO_CAMERA_INFO, f'no valid {side} camera_info received yet'
        if (width, height) != (cam.width, cam.height):
            return SIZE_MISMATCH, (f'{side} image is {width} x {height} px but its camera_info '
                                   f'says {cam.width} x {cam.height}')
        if encoding not in self.detector.encodings:
            return ENCODING, (f'{side} image encoding {encoding!r} not usable by the '
                              f'{self.detector.name} detector (one of '
                              f'{", ".join(self.detector.encodings)})')
        return None, ''

    def add_joint_state(self, stamp, joints):
        """Store head joints at ``stamp`` (s) from ``{name: position}`` or ``{name: (position,
        velocity)}`` (rad, rad/s), all six head joints or some of them; return the waiting
        pairs it completes (StereoOutcome list): those every head joint now reaches.

        Raises ``ValueError`` when none of the head joints is given or a value is not finite.
        """
        self.buffer.add(stamp, joints)
        newest = self.buffer.newest
        done, still = [], deque()
        for stamp_w, left, right in self._waiting:
            if newest is not None and stamp_w <= newest:
                done.append(self._triangulate(stamp_w, left, right))
            else:
                still.append((stamp_w, left, right))
        self._waiting = still
        return done

    def add_image(self, side, stamp, image):
        """Detect the target in one RGB image stamped ``stamp`` (s) and pair it.

        Returns ``(image_outcome, stereo_outcomes)``: the detection of this image, and the
        results of the pairs it completed or made impossible (waiting pairs gone stale).
        Call :meth:`image_problem` first: an image with a problem raises ``ValueError`` here.
        """
        reason, message = self.image_problem(side, image.shape[1], image.shape[0], 'rgb8')
        if reason is not None:
            raise ValueError(message)
        image = check_rgb(image)
        detection = self.detector.detect(image)
        frame = _Frame(stamp, detection, self.intrinsics[side],
                       image if self.keep_images else None)
        outcomes = self._expire_waiting(stamp)
        pair, _ = self.pairer.add(side, stamp, frame)
        if pair is not None:
            result = self._pair(*pair)
            if result is not None:
                outcomes.append(result)
        outcomes += self._dropped
        self._dropped = []
        return ImageOutcome(side, stamp, detection), outcomes

    def on_clock_jump(self, delta):
        """The node clock jumped by ``delta`` s: everything kept by time belongs to the old
        timeline. The joint buffer, the unpaired images and the waiting pairs are emptied, so
        that no image pairs with, or is looked up in, readings of the other timeline. Returns
        the waiting pairs as dropped outcomes (``clock_jump``), with the pairs already dropped
        and not yet reported, so that every pair is still accounted for."""
        out = self._dropped + [
            self._outcome(stamp, left, right, reason=CLOCK_JUMP,
                          message=f'the clock jumped by {delta:+.3f} s while the pair of '
                                  f'{stamp:.3f} s waited for its joint state')
            for stamp, left, right in self._waiting]
        self._dropped = []
        self._waiting = deque()
        self.pairer.clear()
        self.buffer.clear()
        return out

    # -- processing --------------------------------------------------------------------------

    def _expire_waiting(self, stamp):
        # Images stamped far from a waiting pair, later or (after a clock reset) earlier,
        # mean its joint state is not coming.
        out, still = [], deque()
        for stamp_w, left, right in self._waiting:
            if abs(stamp - stamp_w) <= self.max_joint_lag:
                still.append((stamp_w, left, right))
                continue
            newest = self.buffer.newest
            lag = 'none received' if newest is None else f'newest {stamp_w - newest:.3f} s older'
            late = [n for n in self.buffer.names
                    if self.buffer.newest_of(n) is None or self.buffer.newest_of(n) < stamp_w]
            out.append(self._outcome(stamp_w, left, right, reason=JOINT_STATE_STALE,
                                     message=f'no joint state of {", ".join(late)} after the '
                                     f'images of {stamp_w:.3f} s arrived within '
                                     f'{self.max_joint_lag:.3f} s ({lag})'))
        self._waiting = still
        return out

    def _outcome(self, stamp, left, right, **kwargs):
        images = (left.image, right.image) if self.keep_images else (None, None)
        return StereoOutcome(stamp=stamp, frame=self.output_frame,
                             detections=(left.detection, right.detection), images=images,
                             **kwargs)

    def _pair(self, stamp, left, right):
        dl, dr = left.detection, right.detection
        if dl is None and dr is None:
            return self._outcome(stamp, left, right, reason=NOT_SEEN,
                                 message='target seen by neither camera')
        if dr is None:
            return self._outcome(stamp, left, right, reason=LEFT_ONLY,
                                 message='target seen by the left camera only')
        if dl is None:
            return self._outcome(stamp, left, right, reason=RIGHT_ONLY,
                                 message='target seen by the right camera only')
        if not self.use_border_detections and (dl.touches_border or dr.touches_border):
            sides = [s for s, d in zip(SIDES, (dl, dr)) if d.touches_border]
            return self._outcome(stamp, left, right, reason=AT_BORDER,
                                 message=f'target cut by the {" and ".join(sides)} image '
                                 'border')
        lookup = self.buffer.lookup(stamp)
        if lookup.reason == TOO_NEW:
            lag = stamp - self.buffer.newest
            if lag <= self.max_joint_lag:
                if len(self._waiting) >= MAX_WAITING:
                    old, left_w, right_w = self._waiting.popleft()
                    self._dropped.append(self._outcome(
                        old, left_w, right_w, reason=WAITING_FULL,
                        message=f'{MAX_WAITING} pairs already wait for their joint state: '
                                f'the oldest ({old:.3f} s) is dropped'))
                self._waiting.append((stamp, left, right))
                return None
            return self._outcome(stamp, left, right, reason=JOINT_STATE_STALE,
                                 message=f'images {lag:.3f} s newer than the last joint state '
                                 f'(at most {self.max_joint_lag:.3f} s allowed): '
                                 f'{lookup.message}')
        if lookup.reason == EMPTY:
            return self._outcome(stamp, left, right, reason=NO_JOINT_STATE,
                                 message=lookup.message)
        if lookup.reason == TOO_OLD:
            return self._outcome(stamp, left, right, reason=IMAGE_TOO_OLD,
                                 message=f'images older than the joint buffer: '
                                 f'{lookup.message}')
        return self._triangulate(stamp, left, right, lookup)

    def _triangulate(self, stamp, left, right, lookup=None):
        if lookup is None:
            lookup = self.buffer.lookup(stamp)
        if lookup.reason == GAP:
            return self._outcome(stamp, left, right, reason=JOINT_STATE_GAP,
                                 message=f'joint states lost around the images: '
                                 f'{lookup.message}', joint_gap=lookup.gap)
        if not lookup.ok:
            return self._outcome(stamp, left, right, reason=IMAGE_TOO_OLD,
                                 message=lookup.message)
        q = lookup.positions
        links = self.model.link_transforms(q)
        poses = [links[self.camera_frames[s]] for s in SIDES]
        tri = triangulate(left.detection.uv, right.detection.uv, left.intrinsics,
                          right.intrinsics, poses[0], poses[1],
                          max_reprojection_error=self.max_reprojection_error,
                          min_depth=self.min_depth)
        reference = tri.point if tri.ok else tri.point_linear
        reprojected = tuple(
            project_point(reference, pose, frame.intrinsics)[0]
            if np.all(np.isfinite(reference)) else None
            for pose, frame in zip(poses, (left, right)))
        point = None
        if tri.ok:
            point = tri.point
            if self.output_frame != 'base_link':
                point = transform_point(invert_transform(links[self.output_frame]), point)
        return self._outcome(stamp, left, right, joints=q, point=point, triangulation=tri,
                             reprojected=reprojected, reason=tri.reason, message=tri.message,
                             joint_gap=lookup.gap)


def annotate(image, detection=None, reprojected=None, text=''):
    """A copy of an RGB image with the detection (green cross), the reprojected 3D point
    (magenta circle) and a line of text drawn on it."""
    out = np.array(check_rgb(image), copy=True)
    if detection is not None:
        u, v = detection.u, detection.v
        if detection.corners is not None:
            for cu, cv in detection.corners:
                cv2.circle(out, (int(round(cu)), int(round(cv))), 2, (255, 255, 0), 1,
                           cv2.LINE_AA)
        r = max(4, int(round(detection.radius)) + 3)
        # Sub-pixel drawing: 4 fractional bits.
        s = 16
        cu, cv = int(round(u * s)), int(round(v * s))
        cv2.line(out, (cu - r * s, cv), (cu + r * s, cv), (0, 255, 0), 1, cv2.LINE_AA, 4)
        cv2.line(out, (cu, cv - r * s), (cu, cv + r * s), (0, 255, 0), 1, cv2.LINE_AA, 4)
    if reprojected is not None and np.all(np.isfinite(reprojected)):
        pu, pv = reprojected
        cv2.circle(out, (int(round(pu * 16)), int(round(pv * 16))), 6 * 16, (255, 0, 255), 1,
                   cv2.LINE_AA, 4)
    if text:
        cv2.putText(out, text, (4, out.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out
