"""ROS node: ``base_driver/goal`` and ``cmd_vel`` to ``wheel_controller/joint_trajectory``;
``joint_states`` to ``odom``. The logic is :class:`base_driver.driver.BaseDriverCore`.

``joint_states`` may come from several publishers, each with some of the joints, under the
robot's names (``joint_names``); joints other than those are ignored (logged once per name).
The odometry needs both wheels at one instant: a message with both wheels gives it as it is;
with the wheels in separate messages, the wheel read later is interpolated (linearly, between
two of its readings at most ``PAIR_MAX_GAP`` = 0.1 s apart) at the stamp of the other wheel's
newest reading, so each wheel reading makes one odometry step at the older of the two wheels'
newest stamps (readings too far apart make none: a throttled warning; the next step covers the
motion). A wheel not heard for ``joint_state_timeout`` (or never heard, once the other has been
for that long) gives no odometry (warned) and the watchdog stops the base. A NaN wheel rate is
estimated from that wheel's positions over the last 0.05 s.
"""

import re

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from head_kinematics.description import load_description, WHEEL_JOINTS
from head_kinematics.joint_states import JointTracker, PAIR_MAX_GAP
from head_kinematics.ros_utils import (ClockJumps, COMMAND_QOS, declare_joint_names,
                                       declare_parameter, JOINT_STATES_SUB_QOS,
                                       ParameterValueError, run_node, sec_to_stamp,
                                       SENSOR_PUB_QOS, stamp_problem, stamp_to_sec,
                                       ThrottledWarnings)
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .diff_drive import (check_limits, default_stop_deceleration, DiffDrive, limits_from_base,
                         MotionLimits)
from .driver import BaseDriverCore, DriverSettings, parse_goal
from .odometry import quaternion_from_yaw


class BaseDriverNode(Node):
    """Differential-drive base driver (see the package's driver module for the semantics)."""

    def __init__(self):
        super().__init__('base_driver')
        base = load_description().base
        bounds = limits_from_base(base)

        def param(name, default, description, **kwargs):
            # Read at start-up only: refuse run-time changes rather than ignore them.
            return declare_parameter(self, name, default, description, read_only=True,
                                     **kwargs)

        def limit(name, key, default, description):
            bound, unit = bounds[key]
            return param(name, default, description + ' (upper bound from the wheels)',
                         unit=unit, min_value=1e-6, max_value=bound)

        self.base_frame = param('base_frame', 'base_link',
                                'Frame of the base; goals must be stamped in it')
        self.odom_frame = param('odom_frame', 'odom', 'Frame odometry is published in')
        self._joint_reader = declare_joint_names(self)
        #: The robot's joint names (``joint_names``), in ALL_JOINTS order.
        self.joint_names = self._joint_reader.name_map.robot_names
        #: Each wheel's newest readings, to pair wheels from separate messages.
        self._wheels = JointTracker(WHEEL_JOINTS)
        #: Stamp (s) of the wheel reading last given to the odometry.
        self._wheel_stamp = None
        #: Node clock (s) of the first wheel reading: the other wheel's may follow shortly.
        self._first_wheel_time = None
        stamped = param('use_stamped_cmd_vel', True,
                        'cmd_vel is geometry_msgs/TwistStamped (as diff_drive_controller); '
                        'false: geometry_msgs/Twist')
        rate = param('command_rate', 50.0, 'Rate of the wheel set-point stream', unit='Hz',
                     min_value=1.0, max_value=500.0)
        limits = MotionLimits(
            linear_velocity=limit('max_linear_velocity', 'linear_velocity',
                                  bounds['linear_velocity'][0],
                                  'Speed limit of goals and cmd_vel'),
            linear_acceleration=limit('linear_acceleration', 'linear_acceleration', 1.0,
                                      'Acceleration and braking of goals and cmd_vel'),
            yaw_rate=limit('max_yaw_rate', 'yaw_rate', 1.5,
                           'Turn rate limit of goals and cmd_vel'),
            yaw_acceleration=limit('yaw_acceleration', 'yaw_acceleration', 2.5,
                                   'Turn acceleration of goals and cmd_vel'),
            stop_deceleration=limit(
                'stop_deceleration', 'stop_deceleration', default_stop_deceleration(base),
                'Braking of the faster wheel rim on a stop goal, a cmd_vel timeout or stale '
                'joint_states'))
        try:
            check_limits(limits, base)
        except ValueError as exc:
            raise ParameterValueError(f'motion limits: {exc}') from None
        settings = DriverSettings(
            base_frame=self.base_frame,
            command_period=1.0 / rate,
            cmd_vel_timeout=param('cmd_vel_timeout', 0.5,
                                  'Longest a cmd_vel is obeyed: the base stops this long '
                                  'after the last one', unit='s',
                                  min_value=0.01, max_value=10.0),
            stop_by_cmd_vel_timeout=param(
                'stop_by_cmd_vel_timeout', True,
                'true: at rest cmd_vel_timeout after the last cmd_vel (braking begins just '
                'early enough); false: braking begins then (as diff_drive_controller)'),
            joint_state_timeout=param(
                'joint_state_timeout', 0.5,
                'Age of the newest joint_states after which the base stops (watchdog)',
                unit='s', min_value=0.01, max_value=10.0),
            max_goal_distance=param('max_goal_distance', 5.0,
                                    'Longest forward distance a goal may ask for', unit='m',
                                    min_value=0.0, max_value=100.0),
            goal_max_age=param('goal_max_age', 1.0,
                               'Oldest goal stamp accepted (the odometry history covers it)',
                               unit='s', min_value=0.01, max_value=10.0),
            max_future_stamp=param('max_future_stamp', 0.1,
                                   'How far in the future a stamp may lie', unit='s',
                                   min_value=0.0, max_value=10.0),
            goal_yaw_deadband=param('goal_yaw_deadband', 0.002,
                                    'Goal heading change ignored (no replan, no chatter)',
                                    unit='rad', min_value=0.0, max_value=0.2),
            goal_distance_deadband=param('goal_distance_deadband', 0.002,
                                         'Goal position change ignored', unit='m',
                                         min_value=0.0, max_value=0.2),
            goal_lateral_tolerance=param('goal_lateral_tolerance', 0.01,
                                         'Largest |y| and |z| of a goal position', unit='m',
                                         min_value=0.0, max_value=1.0),
            goal_tilt_tolerance=param('goal_tilt_tolerance', 0.01,
                                      'Largest tilt of a goal orientation off the z axis',
                                      unit='rad', min_value=0.0, max_value=0.5),
            quaternion_norm_tolerance=param('quaternion_norm_tolerance', 1e-3,
                                            'Largest deviation of a goal quaternion norm from 1',
                                            min_value=1e-9, max_value=0.5),
            goal_rate_window=param('goal_rate_window', 0.3,
                                   'Span of resent turn goals fitted to find a moving heading',
                                   unit='s', min_value=0.05, max_value=5.0),
            goal_rate_tolerance=param('goal_rate_tolerance', 0.005,
                                      'RMS scatter of resent turn goals about their line for '
                                      'them to count as a moving heading', unit='rad',
                                      min_value=1e-6, max_value=0.2),
            goal_stream_timeout=param('goal_stream_timeout', 0.3,
                                      'Gap in resent turn goals after which tracking ends and '
                                      'the base brakes', unit='s', min_value=0.01,
                                      max_value=5.0),
            max_following_error=param(
                'max_following_error', 0.15,
                'Commanded minus measured wheel angle beyond which the wheels count as not '
                'following: warned, and the plan re-starts from the measured wheels',
                unit='rad', min_value=0.001, max_value=100.0))
        self.core = BaseDriverCore(
            DiffDrive.from_base(base), limits, base.wheel_max_velocity, settings,
            wheel_variance_per_metre=param(
                'odom_wheel_variance', 1e-4,
                'Variance of the distance a wheel rolls, per metre rolled (odometry covariance)',
                unit='m^2/m', min_value=0.0, max_value=1.0),
            wheel_velocity_stddev=param(
                'odom_wheel_velocity_stddev', 0.05,
                'Standard deviation of a measured wheel speed (twist covariance)',
                unit='rad/s', min_value=0.0, max_value=10.0))

        self.wheel_pub = self.create_publisher(
            JointTrajectory, 'wheel_controller/joint_trajectory', COMMAND_QOS)
        self.odom_pub = self.create_publisher(OdometryMsg, 'odom', SENSOR_PUB_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 JOINT_STATES_SUB_QOS)
        self.create_subscription(PoseStamped, 'base_driver/goal', self._on_goal, COMMAND_QOS)
        if stamped:
            self.create_subscription(TwistStamped, 'cmd_vel', self._on_twist_stamped,
                                     COMMAND_QOS)
        else:
            self.create_subscription(Twist, 'cmd_vel', self._on_twist, COMMAND_QOS)
        self.create_timer(1.0 / rate, self._on_timer)
        # One kind of problem is the text without its numbers.
        self._warnings = ThrottledWarnings(
            self.get_logger(), kind_of=lambda text: re.sub(r'[-+]?[0-9][0-9.e+-]*', '#', text))
        self._clock_jumps = ClockJumps(
            self, self._on_clock_jump,
            'odometry and wheel set-points restart from the next joint_states (back), or '
            'the joint_states watchdog holds the base until fresh readings come (forward)')
        self.get_logger().info(
            f'base_driver ready: {rate:g} Hz set-points, cmd_vel as '
            f'{"TwistStamped" if stamped else "Twist"}, frames {self.odom_frame} -> '
            f'{self.base_frame}')

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, text, period=1.0):
        self._warnings.warn(text, period=period)

    def _on_clock_jump(self, delta):
        self.core.on_clock_jump(self._now(), delta)
        if delta < 0.0:
            # Readings of the old timeline would pair with, or shadow, the new ones.
            self._wheels = JointTracker(WHEEL_JOINTS)
            self._wheel_stamp = None
            self._first_wheel_time = None

    # -- inputs ------------------------------------------------------------------------------

    def _on_joint_state(self, msg):
        # Any subset of the joints; see the module docstring for the wheels' pairing.
        try:
            readings = self._joint_reader.parse_message(msg)
        except ValueError as exc:
            self._warn(f'joint_states dropped: {exc}', 2.0)
            return
        if not any(n in readings for n in WHEEL_JOINTS):
            return
        stamp = stamp_to_sec(msg.header.stamp)
        now = self._now()
        s = self.core.settings
        problem = stamp_problem(stamp, now, s.joint_state_timeout, s.max_future_stamp,
                                'joint_state_timeout')
        if problem:
            self._warn(f'joint_states dropped: {problem}', 2.0)
            return
        self._wheels.update(stamp, readings)
        if self._first_wheel_time is None or now < self._first_wheel_time:
            self._first_wheel_time = now
        missing = self._wheels.missing(now, timeout=s.joint_state_timeout)
        if missing:
            if now - self._first_wheel_time > s.joint_state_timeout or any(
                    why != 'never heard' for why in missing.values()):
                self._warn('joint_states: no odometry, wheel joints missing: ' + ', '.join(
                    f'{n} ({why})' for n, why in missing.items()), 2.0)
            return
        sample = self._wheels.sample(WHEEL_JOINTS, PAIR_MAX_GAP)
        if not sample.ok:
            if sample.cause == sample.GAP:  # else the other wheel's first readings to come
                self._warn(f'joint_states: no odometry, wheels not paired: {sample.reason}',
                           2.0)
            return
        if sample.stamp == self._wheel_stamp:
            return  # the other wheel's reading of that instant has not come yet
        (left, right), (rate_left, rate_right) = sample.positions, sample.velocities
        reason = self.core.on_joint_state(now, sample.stamp, float(left), float(right),
                                          float(rate_left), float(rate_right))
        if reason:
            self._warn(f'joint_states dropped: {reason}', 2.0)
            return
        self._wheel_stamp = sample.stamp
        self._publish_odometry(msg.header.stamp if sample.stamp == stamp
                               else sec_to_stamp(sample.stamp))

    def _on_goal(self, msg):
        p, q = msg.pose.position, msg.pose.orientation
        try:
            yaw, distance = parse_goal(msg.header.frame_id, (p.x, p.y, p.z),
                                       (q.x, q.y, q.z, q.w), self.core.settings)
        except ValueError as exc:
            self._warn(f'goal dropped: {exc}')
            return
        accepted, text = self.core.on_goal(self._now(), stamp_to_sec(msg.header.stamp), yaw,
                                           distance)
        if not accepted:
            self._warn(f'goal dropped: {text}')
        elif text != 'unchanged':
            self.get_logger().debug(f'goal {text}: yaw {yaw:.4f} rad, distance {distance:.4f} m')

    def _on_twist(self, msg):
        self._cmd_vel(msg, None)

    def _on_twist_stamped(self, msg):
        if msg.header.frame_id not in ('', self.base_frame):
            self._warn(f'cmd_vel dropped: frame_id {msg.header.frame_id!r} is not '
                       f'{self.base_frame!r}')
            return
        self._cmd_vel(msg.twist, stamp_to_sec(msg.header.stamp))

    def _cmd_vel(self, twist, stamp):
        lin, ang = twist.linear, twist.angular
        accepted, text = self.core.on_cmd_vel(self._now(), (lin.x, lin.y, lin.z),
                                              (ang.x, ang.y, ang.z), stamp)
        if not accepted:
            self._warn(f'cmd_vel dropped: {text}')
        elif text:
            self._warn(f'cmd_vel {text}', 2.0)

    # -- outputs -----------------------------------------------------------------------------

    def _on_timer(self):
        # The trajectory runs on from the tick's instant to a stop: stamped with it.
        tick = self.get_clock().now()
        out = self.core.tick(tick.nanoseconds * 1e-9)
        if out is None:
            self._warn('no joint_states yet: not commanding the wheels', 5.0)
            return
        for level, text in out.events:
            if level == 'warn':
                self._warn(text)
            else:
                # Throttled too: "joint_states fresh again" comes as often as the stale
                # warning when the readings flap.
                self._warnings.info(text, period=1.0)
        msg = JointTrajectory()
        msg.header.stamp = tick.to_msg()
        msg.joint_names = list(self.joint_names[6:])   # the robot's names of the wheels
        msg.points = [JointTrajectoryPoint(positions=list(positions), velocities=list(rates),
                                           time_from_start=Duration(seconds=t).to_msg())
                      for t, positions, rates in out.points]
        self.wheel_pub.publish(msg)

    def _publish_odometry(self, stamp):
        odom = self.core.odometry
        msg = OdometryMsg()
        msg.header.stamp = stamp
        msg.header.frame_id = self.odom_frame
        msg.child_frame_id = self.base_frame
        x, y, theta = odom.pose
        msg.pose.pose.position.x = x
        msg.pose.pose.position.y = y
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion_from_yaw(theta)
        msg.pose.covariance = odom.pose_covariance_6x6()
        msg.twist.twist.linear.x = odom.linear
        msg.twist.twist.angular.z = odom.angular
        msg.twist.covariance = odom.twist_covariance_6x6()
        self.odom_pub.publish(msg)


def main(args=None):
    """Entry point of ``ros2 run base_driver base_driver``."""
    run_node(BaseDriverNode, args=args)


if __name__ == '__main__':
    main()
