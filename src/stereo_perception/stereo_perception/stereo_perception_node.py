"""ROS node: the target in both camera images, triangulated with the joint angles of their instant.

Thin wrapper around :class:`stereo_perception.pipeline.StereoPerception`: parameters, topics,
message conversion and throttled warnings. Topics (the README's topic table):

* subscribes ``stereo/{left,right}/image_raw``, ``stereo/{left,right}/camera_info`` and
  ``joint_states`` (sensor-data QoS; images and camera_info reliable with
  ``reliable_images``);
* publishes ``target/point`` (PointStamped in ``output_frame``, stamp = the images' stamp),
  ``target/{left,right}_pixel`` (PointStamped x = u, y = v px, z = 0, in that camera's optical
  frame; whenever that camera sees the target), ``stereo_perception/status`` and, with
  ``publish_debug_images``, ``stereo/{left,right}/debug_image`` (annotated rgb8).

``stereo_perception/status`` is a DiagnosticArray stamped with the images' stamp, one per
stereo pair and one per dropped image. Its values: ``outcome`` (``ok`` or the drop reason:
``left_only``, ``right_only``, ``not_seen``, ``at_image_border``, ``no_joint_state``,
``joint_state_stale``, ``joint_state_gap``, ``image_older_than_joint_buffer``,
``too_many_pairs_waiting``, ``behind_camera``, ``reprojection_error``, ``degenerate``,
``no_camera_info``, ``size_mismatch``, ``encoding``, ``bad_image``, ``image_too_large``,
``bad_stamp``, ``no_clock``) and, when a triangulation was tried, ``reprojection_error_left``
/ ``_right`` (px), ``depth_left`` / ``_right`` (m) and ``joint_sample_gap`` (s between the
joint states interpolated). Once ``joint_states`` carried
joints other than the eight of ``joint_names``, ``unknown_joints`` lists them with the number
of messages each came in.

``joint_states`` may come from several publishers, each with some of the joints: each head
joint is interpolated between its own readings (``max_joint_lag``, ``max_joint_gap`` apply per
joint, and a drop names the joints concerned). Velocities are not used (NaN is fine); joints not
in ``joint_names`` are ignored (logged once per name).

An image is judged on its header before anything is decoded: more than ``max_image_pixels``
pixels (or more data than that many pixels take) is ``image_too_large``, data whose length is
not ``step * height`` or rows too short for the encoding ``bad_image``; then its size and
encoding against its camera_info, then its stamp.

On simulated time (``use_sim_time``) the node's clock reads zero until the first ``/clock``:
until then images and joint states are dropped as ``no_clock`` (a throttled warning "no /clock
yet"), since there is no time to judge their stamps against; nothing is published for them but
the images' status, and nothing is kept.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import (array_from_image, ClockJumps, COMMAND_QOS,
                                       declare_joint_names, declare_parameter,
                                       image_from_array, JOINT_STATES_SUB_QOS,
                                       ParameterValueError, run_node, SENSOR_PUB_QOS,
                                       SENSOR_SUB_QOS, sec_to_stamp, stamp_problem,
                                       stamp_to_sec)
from head_kinematics.stamps import clock_problem

from .detectors import DETECTORS, make_detector
from .pipeline import (annotate, BAD_IMAGE, DEFAULT_MAX_IMAGE_PIXELS, image_header_problem,
                       LEFT_ONLY, NOT_SEEN, OUTPUT_FRAMES, RIGHT_ONLY, SIDES, StereoPerception)

#: Drop reason (status outcome, warning logger) of an input that came before the first /clock.
NO_CLOCK = 'no_clock'

__all__ = ['StereoPerceptionNode', 'main']


class StereoPerceptionNode(Node):
    """Detects the target per image, pairs images by stamp and publishes its 3D position."""

    def __init__(self, **kwargs):
        super().__init__('stereo_perception', **kwargs)
        p = self._declare_parameters()
        detector_params = ({'hue_min': p['hue_min'], 'hue_max': p['hue_max'],
                            'saturation_min': p['saturation_min'],
                            'value_min': p['value_min'], 'min_area': p['min_area']}
                           if p['detector'] == 'color_blob' else
                           {'cols': p['checkerboard_cols'], 'rows': p['checkerboard_rows'],
                            'subpix_window': p['checkerboard_subpix_window'],
                            'upscale': p['checkerboard_upscale']})
        try:
            detector = make_detector(p['detector'], **detector_params)
        except ValueError as exc:
            raise ParameterValueError(f'detector {p["detector"]!r}: {exc}') from None
        self._perception = StereoPerception(
            detector, model=HeadModel(joint_offsets=p['joint_offsets']),
            output_frame=p['output_frame'], pair_tolerance=p['pair_tolerance'],
            joint_buffer_duration=p['joint_buffer_duration'], max_joint_lag=p['max_joint_lag'],
            max_joint_gap=p['max_joint_gap'],
            max_reprojection_error=p['max_reprojection_error'], min_depth=p['min_depth'],
            use_border_detections=p['use_border_detections'],
            keep_images=p['publish_debug_images'])
        self._params = p
        self._loggers = {}
        self._point_pub = self.create_publisher(PointStamped, 'target/point', COMMAND_QOS)
        self._pixel_pubs = {s: self.create_publisher(PointStamped, f'target/{s}_pixel',
                                                     COMMAND_QOS) for s in SIDES}
        self._status_pub = self.create_publisher(DiagnosticArray, 'stereo_perception/status',
                                                 COMMAND_QOS)
        self._debug_pubs = ({s: self.create_publisher(Image, f'stereo/{s}/debug_image',
                                                      SENSOR_PUB_QOS) for s in SIDES}
                            if p['publish_debug_images'] else {})
        self._subs = [
            self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                     JOINT_STATES_SUB_QOS)]
        camera_qos = COMMAND_QOS if p['reliable_images'] else SENSOR_SUB_QOS
        for side in SIDES:
            self._subs.append(self.create_subscription(
                Image, f'stereo/{side}/image_raw',
                lambda msg, s=side: self._on_image(s, msg), camera_qos))
            self._subs.append(self.create_subscription(
                CameraInfo, f'stereo/{side}/camera_info',
                lambda msg, s=side: self._on_camera_info(s, msg), camera_qos))
        self._clock_jumps = ClockJumps(
            self, self._on_clock_jump, 'joint history, unpaired images and waiting pairs '
            'cleared (the waiting pairs reported as clock_jump)')
        self.get_logger().info(
            f'detector {p["detector"]}, output frame {p["output_frame"]}, joint offsets '
            f'{list(p["joint_offsets"])} rad')

    def _declare_parameters(self):
        # Read once at start-up: a change at run time is refused as read-only, not accepted
        # and ignored.
        d = lambda *a, **k: declare_parameter(self, *a, read_only=True, **k)  # noqa: E731
        p = {}
        p['detector'] = d('detector', 'color_blob', 'Target detector', choices=tuple(DETECTORS))
        p['hue_min'] = d('hue_min', 340.0, 'color_blob: lower hue bound; above hue_max the '
                         'range wraps through 0 (red)', unit='deg', min_value=0.0,
                         max_value=360.0)
        p['hue_max'] = d('hue_max', 20.0, 'color_blob: upper hue bound', unit='deg',
                         min_value=0.0, max_value=360.0)
        p['saturation_min'] = d('saturation_min', 0.5, 'color_blob: minimum saturation; lower '
                                'admits grey floor pixels', unit='1', min_value=0.0,
                                max_value=1.0)
        p['value_min'] = d('value_min', 0.15, 'color_blob: minimum brightness; higher loses '
                           'the shaded rim and biases the centroid', unit='1', min_value=0.0,
                           max_value=1.0)
        p['min_area'] = d('min_area', 6.0, 'color_blob: smallest blob taken as the target',
                          unit='px', min_value=1.0, max_value=120000.0)
        p['checkerboard_cols'] = d('checkerboard_cols', 6, 'checkerboard: inner corners per '
                                   'row (squares - 1)', unit='1', min_value=2, max_value=50)
        p['checkerboard_rows'] = d('checkerboard_rows', 4, 'checkerboard: inner corners per '
                                   'column (squares - 1)', unit='1', min_value=2, max_value=50)
        p['checkerboard_subpix_window'] = d(
            'checkerboard_subpix_window', 3, 'checkerboard: largest cornerSubPix half window '
            '(shrunk to 0.4 of the image square size)', unit='px', min_value=1, max_value=20)
        p['checkerboard_upscale'] = d(
            'checkerboard_upscale', 2, 'checkerboard: image enlargement before the corner '
            'search (small boards need it; 1 = off, faster)', unit='1', min_value=1,
            max_value=4)
        p['output_frame'] = d('output_frame', 'base_link', 'Frame of target/point',
                              choices=OUTPUT_FRAMES)
        p['pair_tolerance'] = d('pair_tolerance', 0.002, 'Largest stamp difference between the '
                                'left and right image of a pair', unit='s', min_value=0.0,
                                max_value=0.1)
        p['joint_buffer_duration'] = d('joint_buffer_duration', 2.0, 'Joint-state history '
                                       'kept; older images are dropped', unit='s',
                                       min_value=0.1, max_value=60.0)
        p['max_joint_lag'] = d('max_joint_lag', 0.1, 'How far the newest joint state may lag '
                               'behind the images (they wait for it); more is dropped as stale',
                               unit='s', min_value=0.0, max_value=2.0)
        p['max_joint_gap'] = d('max_joint_gap', 0.1, 'Largest interval between the two joint '
                               'states interpolated at the stamp of the images; a longer one '
                               '(lost joint states) is dropped', unit='s', min_value=0.001,
                               max_value=2.0)
        p['max_reprojection_error'] = d('max_reprojection_error', 2.0, 'Reject a 3D point '
                                        'whose reprojection error exceeds this in either image',
                                        unit='px', min_value=0.01, max_value=1000.0)
        p['min_depth'] = d('min_depth', 0.05, 'Reject a 3D point closer than this in front of '
                           'either camera (or behind it)', unit='m', min_value=0.0,
                           max_value=100.0)
        p['use_border_detections'] = d('use_border_detections', False, 'Triangulate a target '
                                       'cut by the image border (its centre is then biased)')
        p['joint_offsets'] = d('joint_offsets', [0.0] * 6, 'Added to the measured head joints '
                               'before the kinematics (a deliberately wrong model), '
                               'HEAD_JOINTS order', unit='rad', min_value=-0.5, max_value=0.5)
        if len(p['joint_offsets']) != 6:
            raise ParameterValueError('parameter joint_offsets: value '
                                      f'{list(p["joint_offsets"])} must have 6 entries '
                                      f'({", ".join(HEAD_JOINTS)})')
        p['publish_debug_images'] = d('publish_debug_images', False, 'Publish annotated images '
                                      'on stereo/<side>/debug_image')
        p['reliable_images'] = d('reliable_images', False, 'Subscribe to images and camera_info '
                                 'with reliable QoS instead of the sensor-data profile: no '
                                 'image lost to a best-effort transport, but only reliable '
                                 'publishers match')
        p['max_stamp_age'] = d('max_stamp_age', 1.0, 'Drop inputs stamped longer ago than this '
                               '(node clock)', unit='s', min_value=0.01, max_value=60.0)
        p['max_stamp_lead'] = d('max_stamp_lead', 0.5, 'Drop inputs stamped further in the '
                                'future than this (node clock)', unit='s', min_value=0.0,
                                max_value=60.0)
        p['max_image_pixels'] = d(
            'max_image_pixels', DEFAULT_MAX_IMAGE_PIXELS, 'Largest image (width x height) '
            'decoded; a larger one, or one with more data than that many pixels take, is '
            'dropped from its header before decoding (the default is 4096 x 3072)', unit='px',
            min_value=1, max_value=100_000_000)
        p['warning_period'] = d('warning_period', 2.0, 'Throttle period of the warning of each '
                                'drop reason', unit='s', min_value=0.0, max_value=600.0)
        self._joint_reader = declare_joint_names(self)
        return p

    # -- helpers -----------------------------------------------------------------------------

    def _warn(self, reason, message):
        # One logger per reason: rclpy throttles per call site, and one reason's flood must not
        # hide another.
        logger = self._loggers.get(reason)
        if logger is None:
            logger = self._loggers[reason] = self.get_logger().get_child(reason)
        logger.warning(f'dropped: {message}',
                       throttle_duration_sec=self._params['warning_period'])

    def _stamp_problem(self, stamp, bad_reason):
        """``(reason, text)`` when an input stamped ``stamp`` (s) is dropped, else ``(None,
        None)``: :data:`NO_CLOCK` before the first /clock (simulated time: nothing to judge
        the stamp against, and nothing is kept meanwhile), ``bad_reason`` for a stamp too old
        or too far ahead of the node clock."""
        now = self.get_clock().now().nanoseconds * 1e-9
        problem = clock_problem(now)
        if problem:
            return NO_CLOCK, problem
        problem = stamp_problem(stamp, now, self._params['max_stamp_age'],
                                self._params['max_stamp_lead'])
        return (bad_reason, problem) if problem else (None, None)

    # -- callbacks ---------------------------------------------------------------------------

    def _on_camera_info(self, side, msg):
        try:
            self._perception.set_camera_info(side, msg.k, msg.d, msg.width, msg.height,
                                             msg.distortion_model)
        except ValueError as exc:
            # The last valid intrinsics stay: a garbled message says nothing about the lens.
            self._warn('bad_camera_info', f'{side} camera_info: {exc}')

    def _on_joint_state(self, msg):
        try:
            joints = self._joint_reader.parse_message(msg).pairs(HEAD_JOINTS)
        except ValueError as exc:
            self._warn('bad_joint_state', f'joint_states: {exc}')
            return
        if not joints:
            return  # a wheels-only message: nothing for the cameras
        stamp = stamp_to_sec(msg.header.stamp)
        reason, problem = self._stamp_problem(stamp, 'bad_joint_state')
        if problem:
            self._warn(reason, f'joint_states: {problem}')
            return
        try:
            outcomes = self._perception.add_joint_state(stamp, joints)
        except ValueError as exc:
            self._warn('bad_joint_state', f'joint_states: {exc}')
            return
        for outcome in outcomes:
            self._publish_stereo(outcome)

    def _on_clock_jump(self, delta):
        for outcome in self._perception.on_clock_jump(delta):
            self._publish_stereo(outcome)

    def _on_image(self, side, msg):
        stamp = stamp_to_sec(msg.header.stamp)
        # The header first: nothing is decoded (or compared) of an image too large to decode
        # quickly or whose data does not match its header.
        reason, message = image_header_problem(side, msg.width, msg.height, msg.step,
                                               msg.encoding, len(msg.data),
                                               self._params['max_image_pixels'])
        if reason is None:
            reason, message = self._perception.image_problem(side, msg.width, msg.height,
                                                             msg.encoding)
        if reason is None:
            reason, problem = self._stamp_problem(stamp, 'bad_stamp')
            if problem:
                message = f'{side} image: {problem}'
        if reason is None:
            try:
                rgb = array_from_image(msg)
            except ValueError as exc:
                reason, message = BAD_IMAGE, f'{side} image: {exc}'
        if reason is not None:
            self._warn(reason, message)
            self._publish_status(msg.header.stamp, DiagnosticStatus.WARN, reason, message, [])
            return
        image_outcome, outcomes = self._perception.add_image(side, stamp, rgb)
        det = image_outcome.detection
        if det is not None:
            pixel = PointStamped()
            pixel.header.stamp = msg.header.stamp
            pixel.header.frame_id = self._perception.camera_frames[side]
            pixel.point.x, pixel.point.y = det.u, det.v
            self._pixel_pubs[side].publish(pixel)
        for outcome in outcomes:
            self._publish_stereo(outcome)

    # -- outputs -----------------------------------------------------------------------------

    def _publish_stereo(self, outcome):
        stamp = sec_to_stamp(outcome.stamp)
        tri = outcome.triangulation
        values = []
        if tri is not None:
            values = [('reprojection_error_left', f'{tri.errors[0]:.4f}'),
                      ('reprojection_error_right', f'{tri.errors[1]:.4f}'),
                      ('depth_left', f'{tri.depths[0]:.4f}'),
                      ('depth_right', f'{tri.depths[1]:.4f}'),
                      ('joint_sample_gap', f'{outcome.joint_gap:.4f}')]
        if outcome.ok:
            msg = PointStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = outcome.frame
            msg.point.x, msg.point.y, msg.point.z = (float(c) for c in outcome.point)
            self._point_pub.publish(msg)
            self._publish_status(stamp, DiagnosticStatus.OK, 'ok', 'target triangulated', values)
        else:
            seen_once = outcome.reason in (LEFT_ONLY, RIGHT_ONLY, NOT_SEEN)
            if not seen_once:
                self._warn(outcome.reason, outcome.message)
            self._publish_status(stamp, DiagnosticStatus.OK if seen_once else
                                 DiagnosticStatus.WARN, outcome.reason, outcome.message, values)
        if self._debug_pubs and outcome.images[0] is not None:
            self._publish_debug(outcome, stamp)

    def _publish_status(self, stamp, level, reason, message, values):
        status = DiagnosticStatus(level=level, name='stereo_perception', message=message,
                                  hardware_id='stereo')
        status.values = [KeyValue(key='outcome', value=reason)] + [
            KeyValue(key=k, value=v) for k, v in values]
        if self._joint_reader.unknown:
            status.values.append(KeyValue(key='unknown_joints',
                                          value=self._joint_reader.unknown.summary()))
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp
        self._status_pub.publish(array)

    def _publish_debug(self, outcome, stamp):
        tri = outcome.triangulation
        for i, side in enumerate(SIDES):
            text = outcome.reason or 'ok'
            if tri is not None:
                text = (f'{text} z={tri.depths[i]:.2f}m e={tri.errors[i]:.2f}px'
                        if tri.ok else text)
            img = annotate(outcome.images[i], outcome.detections[i], outcome.reprojected[i],
                           text)
            self._debug_pubs[side].publish(image_from_array(
                img, stamp, self._perception.camera_frames[side]))


def main(args=None):
    """Entry point of the ``stereo_perception`` executable."""
    run_node(StereoPerceptionNode, args=args)


if __name__ == '__main__':
    main()
