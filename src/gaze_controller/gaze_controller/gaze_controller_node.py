"""ROS node ``gaze_controller``: target points in, stepper and base commands out.

Thin wrapper around :class:`gaze_controller.controller.GazeController` (topics of
the README's topic table):

* subscribes ``target/point`` (PointStamped in ``base_frame``), ``target/left_pixel``,
  ``target/right_pixel`` (PointStamped, x = u, y = v px) and ``joint_states`` (sensor QoS;
  from one publisher or several, each with some of the joints under the robot's names,
  ``joint_names``; NaN velocities are estimated from the positions; other joints are ignored,
  logged once per name and listed in ``gaze/status`` as ``unknown_joints``; a joint not heard
  for ``max_stamp_age`` is missing: ``joints_missing`` in ``gaze/status``, and no cycle runs
  while a head joint is);
* publishes ``head_controller/joint_trajectory`` (six named head joints, one point),
  ``base_driver/goal`` (PoseStamped in base_link: yaw and forward distance relative to
  base_link at the stamp; resent every cycle while the base moves, then one zero goal to stop
  it, nothing while the base is not needed), ``gaze/desired_pose`` (JointState: six head
  joints, ``base_yaw`` rad, ``base_forward`` m) and ``gaze/status`` (DiagnosticArray: mode,
  acting level, target age, ``target_lost``, ``searching``, ``search_stage``, errors; while
  searching the level is ``search:eyes``, ``search:head`` or ``search:base`` and the message
  ``<mode>: target lost, searching (search:<stage>)``);
* while the target is lost the search escalates from the eyes to the head to the base turning
  on the spot (``search*`` parameters) on a ``search_rate`` timer;
* services ``gaze_controller/approach`` and ``gaze_controller/stop`` (std_srvs/Trigger) set
  ``mode`` to ``approach`` / ``idle``; ``mode``, ``strategy``, ``eye_policy`` and the
  thresholds can be changed at run time (``ros2 param set``).
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import (check_parameter_value, ClockJumps, COMMAND_QOS,
                                       declare_joint_names, declare_parameter,
                                       JOINT_STATES_SUB_QOS, ParameterValueError, run_node,
                                       SENSOR_SUB_QOS, sec_to_stamp, stamp_to_sec,
                                       ThrottledWarnings)
from head_kinematics.transforms import quaternion_xyzw_from_matrix, rot_z

from .controller import CONTROLLER_PARAMETERS, GazeController, MODES
from .eye_pose import EYE_POLICIES
from .head_command import head_command_time
from .strategy import load_strategies

__all__ = ['GazeControllerNode', 'main']

_THROTTLE = 2.0  # s between repeated warnings of one kind


class GazeControllerNode(Node):
    """Desired eye / head / base pose per target point and the commands that realise it."""

    def __init__(self, **kwargs):
        super().__init__('gaze_controller', **kwargs)
        strategies = load_strategies()
        self._specs = {}
        self._rules = {}
        self._warnings = ThrottledWarnings(self.get_logger(), _THROTTLE)
        params = {
            'mode': self._declare('mode', 'track', 'track: in-situ tracking (the base only '
                                  'rotates); approach: face the target, drive, stop '
                                  'approach_distance short; idle: no commands', choices=MODES),
            'strategy': self._declare('strategy', 'hierarchy', 'desired-pose strategy: '
                                      'hierarchy (paper 002) or virtual_mechanism (paper 001)',
                                      choices=tuple(sorted(strategies))),
            'eye_policy': self._declare('eye_policy', 'symmetric', 'symmetric: optimal '
                                        'observation pose (equal pans and tilts, symmetric '
                                        'image offsets); verge: both eyes centred',
                                        choices=EYE_POLICIES),
        }
        self.base_frame = self._declare('base_frame', 'base_link',
                                        'frame target/point must be in', read_only=True)
        self._joint_reader = declare_joint_names(self)
        #: The robot's joint names (``joint_names``), in ALL_JOINTS order.
        self.joint_names = self._joint_reader.name_map.robot_names
        status_rate = self._declare('status_rate', 10.0, 'rate of the target-loss check and '
                                    'of gaze/status while no target arrives', unit='Hz',
                                    min_value=1.0, max_value=100.0, read_only=True)
        search_rate = self._declare('search_rate', 30.0, "rate of the search's head set-points "
                                    'and turn steps while the target is lost', unit='Hz',
                                    min_value=5.0, max_value=200.0, read_only=True)
        specs = list(CONTROLLER_PARAMETERS)
        for name in sorted(strategies):
            specs += list(strategies[name].PARAMETERS)
        for spec in specs:
            if spec.name in self._specs:
                continue
            params[spec.name] = self._declare(
                spec.name, spec.default, spec.description, unit=spec.unit,
                min_value=spec.min_value, max_value=spec.max_value, choices=spec.choices)
            self._specs[spec.name] = spec
        try:
            self.core = GazeController(HeadModel(), params)
        except ValueError as exc:
            raise ParameterValueError(str(exc)) from None
        self._camera_frames = {s: self.core.model.camera[s].frame for s in ('left', 'right')}
        joints = [self.core.model.description.joint(n) for n in HEAD_JOINTS]
        self._head_max_velocity = [j.max_velocity for j in joints]
        self._head_max_acceleration = [j.max_acceleration for j in joints]
        # The robot's names of the head joints (the joint_names parameter, when declared).
        self._head_joint_names = list(getattr(self, 'joint_names', ALL_JOINTS)[:6])

        self._head_pub = self.create_publisher(JointTrajectory,
                                               'head_controller/joint_trajectory', COMMAND_QOS)
        self._goal_pub = self.create_publisher(PoseStamped, 'base_driver/goal', COMMAND_QOS)
        self._desired_pub = self.create_publisher(JointState, 'gaze/desired_pose', COMMAND_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, 'gaze/status', COMMAND_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 JOINT_STATES_SUB_QOS)
        self.create_subscription(PointStamped, 'target/point', self._on_point, SENSOR_SUB_QOS)
        for side in ('left', 'right'):
            self.create_subscription(PointStamped, f'target/{side}_pixel',
                                     lambda msg, s=side: self._on_pixel(s, msg), SENSOR_SUB_QOS)
        self.create_service(Trigger, 'gaze_controller/approach', self._on_approach)
        self.create_service(Trigger, 'gaze_controller/stop', self._on_stop)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.create_timer(1.0 / status_rate, self._on_timer)
        self.create_timer(1.0 / search_rate, self._on_search_timer)
        gap = params['prediction_gap']
        if gap > 0.0:
            self.create_timer(gap / 2.0, self._on_prediction_timer)
        self._clock_jumps = ClockJumps(
            self, self._on_clock_jump, 'joint readings, odometry and the target track restart; '
            'the target watchdog and the search count from now; a base this node moved is '
            'stopped')
        self.get_logger().info(f'gaze_controller: mode {params["mode"]}, strategy '
                               f'{params["strategy"]}, eye policy {params["eye_policy"]}')

    # -- parameters --------------------------------------------------------------------------

    def _declare(self, name, default, description, **kwargs):
        value = declare_parameter(self, name, default, description, **kwargs)
        if isinstance(default, float) and isinstance(value, int):
            value = float(value)
        self._rules[name] = (kwargs.get('min_value'), kwargs.get('max_value'),
                             kwargs.get('choices'), type(default))
        return value

    def _on_parameters(self, params):
        changes = {}
        for param in params:
            rules = self._rules.get(param.name)
            value = param.value
            if rules is not None:
                lo, hi, choices, kind = rules
                try:
                    value = check_parameter_value(param.name, value, min_value=lo,
                                                  max_value=hi, choices=choices,
                                                  expected_type=kind)
                except ParameterValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                if kind is float and isinstance(value, int):
                    value = float(value)
            changes[param.name] = value
        mode = changes.pop('mode', None)
        others = {k: v for k, v in changes.items() if k in self.core.params}
        try:
            if others:
                self.core.set_params(others, mode=mode)
            elif mode is not None:
                self.core.strategy.check_mode(mode)
        except ValueError as exc:
            self.get_logger().warning(f'parameters refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        if others:
            self.get_logger().info('parameters changed: ' + ', '.join(
                f'{k} = {v!r}' for k, v in others.items()))
        if mode is not None:
            self._publish(self.core.set_mode(mode, self._now()))
            self.get_logger().info(f'mode {mode}')
        return SetParametersResult(successful=True)

    def _set_mode(self, mode):
        result = self.set_parameters([Parameter('mode', Parameter.Type.STRING, mode)])[0]
        return result.successful, result.reason

    def _on_approach(self, request, response):
        ok, reason = self._set_mode('approach')
        response.success = ok
        response.message = 'approaching the target' if ok else reason
        return response

    def _on_stop(self, request, response):
        ok, reason = self._set_mode('idle')
        response.success = ok
        response.message = 'stopped: base holding, head holding, mode idle' if ok else reason
        return response

    # -- inputs ------------------------------------------------------------------------------

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_clock_jump(self, delta):
        self._publish(self.core.on_clock_jump(self._now(), delta))

    def _warn(self, text):
        self._warnings.warn(text)

    def _on_joint_state(self, msg):
        # Any subset of the joints (one broadcaster's); others than joint_names are ignored.
        try:
            joints = self._joint_reader.parse_message(msg).pairs()
        except ValueError as exc:
            self._warn(f'joint_states dropped: {exc}')
            return
        if not joints:
            return
        stamp = stamp_to_sec(msg.header.stamp)
        problem = self.core.stamp_problem(stamp, self._now())
        if problem:
            self._warn(f'joint_states dropped: {problem}')
            return
        problem = self.core.on_joint_state(stamp, joints)
        if problem:
            self._warn(f'joint_states wheels: {problem}')

    def _on_point(self, msg):
        if msg.header.frame_id != self.base_frame:
            self._warn(f'target/point dropped: frame {msg.header.frame_id!r} is not '
                       f'{self.base_frame!r}')
            return
        p = msg.point
        result = self.core.on_target(stamp_to_sec(msg.header.stamp), (p.x, p.y, p.z),
                                     self._now())
        if isinstance(result, tuple):
            self._warn(f'target/point dropped: {result[1]}')
            return
        self._publish(result, msg.header.stamp)

    def _on_pixel(self, side, msg):
        if msg.header.frame_id != self._camera_frames[side]:
            self._warn(f'target/{side}_pixel dropped: frame {msg.header.frame_id!r} is not '
                       f'{self._camera_frames[side]!r}')
            return
        result = self.core.on_pixel(side, stamp_to_sec(msg.header.stamp), msg.point.x,
                                    msg.point.y, self._now())
        if isinstance(result, tuple):
            self._warn(f'target/{side}_pixel dropped: {result[1]}')
            return
        self._publish(result, msg.header.stamp)

    def _on_timer(self):
        now = self._now()
        out = self.core.check_timeout(now)
        if out is not None:
            self._publish(out)
        elif self.core.lost or self.core.mode == 'idle':
            self._publish_status(self.core.base_status(now), now)

    def _on_search_timer(self):
        self._publish(self.core.search_cycle(self._now()))

    def _on_prediction_timer(self):
        self._publish(self.core.predict_cycle(self._now()))

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, out, stamp=None):
        if out is None:
            return
        for text in out.warnings:
            self._warn(text)
        if stamp is None:
            stamp = sec_to_stamp(self._now())
        if out.head is not None:
            self._publish_head(out.head)
        if out.goal is not None:
            goal_stamp, yaw, forward = out.goal
            goal = PoseStamped()
            goal.header.stamp = sec_to_stamp(goal_stamp)
            goal.header.frame_id = self.base_frame
            goal.pose.position.x = float(forward)
            q = quaternion_xyzw_from_matrix(rot_z(yaw))
            goal.pose.orientation.x, goal.pose.orientation.y = float(q[0]), float(q[1])
            goal.pose.orientation.z, goal.pose.orientation.w = float(q[2]), float(q[3])
            self._goal_pub.publish(goal)
        if out.desired is not None:
            js = JointState()
            js.header.stamp = stamp
            js.name = list(out.desired)
            js.position = [float(v) for v in out.desired.values()]
            self._desired_pub.publish(js)
        if out.status:
            self._publish_status(out.status, stamp_to_sec(stamp))

    def _publish_head(self, head):
        # Stamp zero: a joint_trajectory_controller starts the point at its arrival, from the
        # joints' measured angles then; the images' stamp stays on gaze/desired_pose.
        q = self.core.measured_head()
        shortest = self.core.cfg.head_command_min_time
        duration = shortest if q is None else head_command_time(
            q, self.core.head_velocity, head, self._head_max_velocity,
            self._head_max_acceleration, shortest)
        traj = JointTrajectory()
        traj.joint_names = list(self._head_joint_names)
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in head]
        point.time_from_start = Duration(seconds=duration).to_msg()
        traj.points = [point]
        self._head_pub.publish(traj)

    def _publish_status(self, status, stamp_sec):
        msg = DiagnosticArray()
        msg.header.stamp = sec_to_stamp(stamp_sec)
        st = DiagnosticStatus()
        st.name = 'gaze_controller'
        st.hardware_id = 'active_vision_head'
        lost = bool(status.get('target_lost', 0.0))
        st.level = DiagnosticStatus.WARN if lost else DiagnosticStatus.OK
        searching = (f', searching ({status.get("level")})'
                     if bool(status.get('searching', 0.0)) else '')
        st.message = (f'{status.get("mode")}: target lost{searching}' if lost and
                      status.get('mode') != 'idle' else
                      f'{status.get("mode")}: level {status.get("level")}')
        st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in status.items()]
        if self._joint_reader.unknown:  # joints of joint_states not in joint_names: ignored
            st.values.append(KeyValue(key='unknown_joints',
                                      value=self._joint_reader.unknown.summary()))
        msg.status = [st]
        self._status_pub.publish(msg)


def _fmt(value):
    if isinstance(value, float):
        return 'inf' if math.isinf(value) else f'{value:.6g}'
    return str(value)


def main(args=None):
    """Entry point of ``ros2 run gaze_controller gaze_controller``."""
    run_node(GazeControllerNode, args=args)


if __name__ == '__main__':
    main()
