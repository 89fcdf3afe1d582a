"""head_state_publisher: camera poses and the fixation point from joint states.

Subscribes ``joint_states`` (sensor QoS) and publishes, stamped like the joint state they come
from, ``stereo/left/pose`` and ``stereo/right/pose`` (geometry_msgs/PoseStamped, each optical
frame in ``frame_id``) and ``gaze/fixation_point`` (geometry_msgs/PointStamped, where the optical
axes meet). No fixation point is published for parallel, diverging, too distant or clearly skew
axes; the reason goes to the debug log. All geometry is in :mod:`head_kinematics.robot_model`.

``joint_states`` may come from several publishers, each with some of the joints (the neck and
the eyes on different broadcasters): every message that carries a head joint is answered,
stamped like it, with that message's joints and every other head joint's newest reading (held,
not extrapolated). A head joint never heard, or whose newest reading is older than
``max_stamp_age``, is missing: nothing is published until it comes (warned). Joints other than
the eight of ``joint_names`` are ignored (logged once per name); NaN velocities are ignored.

On simulated time (``use_sim_time``) the node's clock reads zero until the first ``/clock``:
joint states are dropped until then (warned, "no /clock yet"), since no stamp can be judged
without a time to hold it against; nothing is published and nothing is kept.
"""

from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from .description import HEAD_JOINTS
from .joint_states import JointTracker
from .robot_model import HeadModel
from .ros_utils import (ClockJumps, declare_joint_names, declare_parameter, JOINT_STATES_SUB_QOS,
                        point_stamped, pose_stamped_from_transform, run_node, SENSOR_PUB_QOS,
                        stamp_problem, stamp_to_sec, ThrottledWarnings, warning_kind)
from .stamps import clock_problem

THROTTLE_S = 2.0


class HeadStatePublisher(Node):
    """Republishes the head's geometry for every valid joint state."""

    def __init__(self):
        super().__init__('head_state_publisher')
        self.frame_id = declare_parameter(
            self, 'frame_id', 'base_link',
            'frame of the published poses and fixation point: the robot base frame',
            read_only=True)
        self.max_distance = declare_parameter(
            self, 'max_fixation_distance', 100.0,
            'farthest fixation point published; nearly parallel axes meet farther than this '
            'and get none', unit='m', min_value=0.1, max_value=1.0e6, read_only=True)
        self.max_gap = declare_parameter(
            self, 'max_axis_gap', 0.1,
            'largest distance between skew optical axes for which their closest point still '
            'counts as the fixation point', unit='m', min_value=1e-6, max_value=10.0,
            read_only=True)
        self.max_age = declare_parameter(
            self, 'max_stamp_age', 5.0,
            'joint states older than this (node clock) are dropped; 0 disables the check',
            unit='s', min_value=0.0, max_value=3600.0, read_only=True)
        self.max_future = declare_parameter(
            self, 'max_stamp_future', 0.5,
            'joint states stamped further ahead of the node clock are dropped', unit='s',
            min_value=0.0, max_value=3600.0, read_only=True)
        self.max_past = self.max_age if self.max_age > 0.0 else float('inf')
        self.joint_reader = declare_joint_names(self)
        self.joints = JointTracker(HEAD_JOINTS, timeout=self.max_past)
        self.model = HeadModel()
        self._warnings = ThrottledWarnings(self.get_logger(), period=THROTTLE_S)
        self.pub_left = self.create_publisher(PoseStamped, 'stereo/left/pose', SENSOR_PUB_QOS)
        self.pub_right = self.create_publisher(PoseStamped, 'stereo/right/pose',
                                               SENSOR_PUB_QOS)
        self.pub_fixation = self.create_publisher(PointStamped, 'gaze/fixation_point',
                                                  SENSOR_PUB_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_joint_state,
                                 JOINT_STATES_SUB_QOS)
        self._clock_jumps = ClockJumps(self, self._on_clock_jump,
                                       "every joint's readings forgotten")
        self.get_logger().info(f'publishing camera poses and fixation point in {self.frame_id}')

    def _on_clock_jump(self, delta):
        # Readings of the old timeline would be held as the newest ones (a jump back) or
        # complete a pose with joints read long ago (forward).
        self.joints = JointTracker(HEAD_JOINTS, timeout=self.max_past)

    def _drop(self, why):
        # Throttled per kind of problem: the "no /clock yet" flood before the clock starts
        # must not hide the first other problem after it.
        self._warnings.warn(f'joint state dropped: {why}', kind=warning_kind(why))

    def on_joint_state(self, msg):
        """Publish both camera poses and, when the axes meet, the fixation point."""
        try:
            readings = self.joint_reader.parse_message(msg)
        except ValueError as exc:
            self._drop(str(exc))
            return
        if not any(name in readings for name in HEAD_JOINTS):
            return  # the wheels' or another robot part's message: nothing for the head
        stamp = stamp_to_sec(msg.header.stamp)
        now = self.get_clock().now().nanoseconds * 1e-9
        # Before the first /clock (simulated time) nothing can be judged: dropped, not held.
        problem = (clock_problem(now) or
                   stamp_problem(stamp, now, self.max_past, self.max_future))
        if problem:
            self._drop(problem)
            return
        self.joints.update(stamp, readings)
        missing = self.joints.missing(max(now, stamp))
        if missing:
            self._drop('head joints missing: ' + ', '.join(
                f'{name} ({why})' for name, why in missing.items()))
            return
        # The message's own joints as it says (even if another message was newer), the others'
        # newest readings.
        q = [readings.positions.get(name, held)
             for name, held in zip(HEAD_JOINTS, self.joints.positions())]
        state = self.model.gaze_state(q, max_distance=self.max_distance, max_gap=self.max_gap)
        for pub, camera2base in zip((self.pub_left, self.pub_right), state.camera_poses):
            pub.publish(pose_stamped_from_transform(camera2base, msg.header.stamp,
                                                    self.frame_id))
        if state.ok:
            self.pub_fixation.publish(point_stamped(state.fixation_point, msg.header.stamp,
                                                    self.frame_id))
        else:
            self.get_logger().debug(f'no fixation point: {state.reason}',
                                    throttle_duration_sec=THROTTLE_S)


def main(args=None):
    """Run the head_state_publisher node."""
    run_node(HeadStatePublisher, args)


if __name__ == '__main__':
    main()
