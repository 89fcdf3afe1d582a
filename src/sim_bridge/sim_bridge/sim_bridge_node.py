"""ROS 2 node ``sim_bridge``: the simulated robot on the ROS graph (the README's topics).

The node is the clock: it publishes ``/clock`` (absolute: under a namespace the simulator's
clock stays the one every node on simulated time listens to) and stamps everything with
simulated time. Its command topics behave as Jazzy's joint_trajectory_controllers do
(:mod:`sim_bridge.jtc`) and its ``joint_states`` as joint_state_broadcasters publish them. A
dedicated thread steps the physics at a fixed rate, paces it to ``real_time_factor`` against
the wall clock (when it cannot keep up, simulated time runs slower; physics is never skipped)
and publishes at the configured rates of simulated time. Subscriptions and services run in the
executor; they validate their input and hand it to the loop thread through a queue.
"""

from collections import deque
import math
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from head_kinematics.description import ALL_JOINTS
from head_kinematics.ros_utils import (COMMAND_QOS, declare_parameter, image_from_array,
                                       ParameterValueError, run_node, SENSOR_PUB_QOS,
                                       sec_to_stamp, stamp_to_sec, ThrottledWarnings)

from .jtc import JtcParams, TrajectoryMsg, TrajectoryPoint
from .scenarios import SCENARIOS
from .simulation import JOINT_STATE_LAYOUTS, Pacer, RateMeter, Simulation
from .world import TARGET_TYPES

_THROTTLE = 2.0  # s between repeated warnings of one kind
_SIDES = ('left', 'right')
_CONTROLLERS = ('head_controller', 'wheel_controller')
_JTC_KEYS = ('allow_partial_joints_goal', 'allow_nonzero_velocity_at_trajectory_end',
             'interpolate_from_desired_state', 'cmd_timeout',
             'allow_integration_in_goal_trajectories')


class _AsErrors:
    """A logger whose warnings are errors: the controllers log rejections as errors."""

    def __init__(self, logger):
        self._logger = logger

    def warning(self, text):
        self._logger.error(text)


def trajectory_from_msg(msg):
    """The plain :class:`~sim_bridge.jtc.TrajectoryMsg` of a trajectory_msgs/JointTrajectory."""
    stamp = msg.header.stamp
    return TrajectoryMsg(
        joint_names=tuple(msg.joint_names),
        stamp=0.0 if stamp.sec == 0 and stamp.nanosec == 0 else stamp_to_sec(stamp),
        points=tuple(TrajectoryPoint(
            time_from_start=p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec,
            positions=tuple(p.positions), velocities=tuple(p.velocities),
            accelerations=tuple(p.accelerations), effort=tuple(p.effort))
            for p in msg.points))


class SimBridgeNode(Node):
    """PyBullet world, stepper head, wheel servos and stereo cameras behind ROS topics."""

    def __init__(self, **kwargs):
        super().__init__('sim_bridge', **kwargs)
        p = self._declare_parameters()
        try:
            self.sim = self._make_simulation(p)
        except ValueError as exc:  # parameters valid one by one but not together
            raise ParameterValueError(str(exc)) from None
        self.wheel_target_window = p['wheel_target_window']
        self.stats_period = p['stats_period']
        self._pacer = Pacer(p['real_time_factor'])
        self._meter = RateMeter(window=max(2.0, self.stats_period))
        self._inbox = deque()
        self._warnings = ThrottledWarnings(self.get_logger(), _THROTTLE)
        self._rejections = ThrottledWarnings(_AsErrors(self.get_logger()), _THROTTLE)
        self._time_left = {}   # controller -> smallest time left (s) since the last stats
        self._sim_rejections = {}   # kind -> count of wheel trajectories the sim refused

        self._pub_clock = self.create_publisher(
            Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._pub_joints = self.create_publisher(JointState, 'joint_states', SENSOR_PUB_QOS)
        self._pub_image = {s: self.create_publisher(Image, f'stereo/{s}/image_raw',
                                                    SENSOR_PUB_QOS) for s in _SIDES}
        self._pub_info = {s: self.create_publisher(CameraInfo, f'stereo/{s}/camera_info',
                                                   SENSOR_PUB_QOS) for s in _SIDES}
        self._pub_target = self.create_publisher(PoseStamped, 'sim/target_pose', COMMAND_QOS)
        self._pub_robot = self.create_publisher(PoseStamped, 'sim/robot_pose', COMMAND_QOS)
        self._pub_stats = self.create_publisher(DiagnosticArray, 'sim/stats', COMMAND_QOS)
        self.create_subscription(JointTrajectory, 'head_controller/joint_trajectory',
                                 self._on_head_command, COMMAND_QOS)
        self.create_subscription(JointTrajectory, 'wheel_controller/joint_trajectory',
                                 self._on_wheel_command, COMMAND_QOS)
        self.create_subscription(PoseStamped, 'sim/set_target_pose', self._on_set_target,
                                 COMMAND_QOS)
        self.create_service(Trigger, 'sim_bridge/reset', self._on_reset)
        self.create_service(SetBool, 'sim_bridge/hold_wheels', self._on_hold_wheels)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._camera_info = {s: self._make_camera_info(s) for s in _SIDES}

        self._running = True
        #: The exception that stopped the simulation loop (run_node then ends the process).
        self.fatal_error = None
        self._thread = threading.Thread(target=self._loop, name='sim_loop', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'simulating at {p["physics_rate"]:g} Hz physics, cameras {p["camera_rate"]:g} Hz, '
            f'joint states {self._layout_text(p)}, real-time factor '
            f'{p["real_time_factor"]:g}, scenario {p["scenario"]!r}, target {p["target_type"]!r}')

    @staticmethod
    def _layout_text(p):
        velocity = 'stepper velocity reported' if p['report_stepper_velocity'] else \
            'stepper velocity NaN'
        if p['joint_state_layout'] == 'single':
            rates = f'{p["joint_state_rate"]:g} Hz from one broadcaster'
        else:
            rates = (f'head {p["joint_state_rate"]:g} Hz and wheels '
                     f'{p["wheel_joint_state_rate"]:g} Hz from two broadcasters')
        extra = f', extra joints {p["extra_joints"]}' if p['extra_joints'] else ''
        return f'{rates} ({velocity}{extra})'

    @staticmethod
    def _make_simulation(p):
        """The simulation the parameters ``p`` describe (``ValueError`` if inconsistent)."""
        controllers = {name: JtcParams(**{key: p[f'{name}.{key}'] for key in _JTC_KEYS})
                       for name in _CONTROLLERS}
        return Simulation(
            physics_rate=p['physics_rate'], camera_rate=p['camera_rate'],
            joint_state_rate=p['joint_state_rate'], clock_rate=p['clock_rate'],
            joint_state_layout=p['joint_state_layout'],
            wheel_joint_state_rate=p['wheel_joint_state_rate'],
            joint_names=p['joint_names'], stepper_velocity=p['report_stepper_velocity'],
            extra_joints=p['extra_joints'], head_controller=controllers['head_controller'],
            wheel_controller=controllers['wheel_controller'],
            controller_rate=p['controller_rate'],
            target_type=p['target_type'], scenario=p['scenario'],
            scenario_params={
                'orbit': {'lead_in': p['orbit_lead_in']},
                'step': {'distance': p['step_distance'], 'jump_min': p['step_jump_min'],
                         'jump_max': p['step_jump_max'], 'period': p['step_period'],
                         'max_angle': p['step_max_angle'], 'seed': p['step_seed']}})

    # -- parameters --------------------------------------------------------------------------

    def _declare_parameters(self):
        def d(*args, **kwargs):
            return declare_parameter(self, *args, **kwargs)
        return {
            'scenario': d('scenario', 'static', 'What the target does (docs/robot.md); settable '
                          'at run time, the scenario then restarts', choices=SCENARIOS),
            'target_type': d('target_type', 'sphere', 'The target: red sphere of radius 0.04 m '
                             'or a printed checkerboard', choices=TARGET_TYPES, read_only=True),
            'physics_rate': d('physics_rate', 240.0, 'Physics steps per simulated second; '
                              'too low makes wheel contact and servo loops inaccurate',
                              unit='Hz', min_value=60.0, max_value=2000.0, read_only=True),
            'camera_rate': d('camera_rate', 30.0, 'Stereo pairs per simulated second',
                             unit='Hz', min_value=1.0, max_value=120.0, read_only=True),
            'joint_state_rate': d('joint_state_rate', 120.0, 'joint_states per simulated '
                                  "second of the broadcaster (single) or of the head's "
                                  '(split); a multiple of camera_rate gives a joint state at '
                                  'every image instant', unit='Hz', min_value=10.0,
                                  max_value=1000.0, read_only=True),
            'joint_state_layout': d('joint_state_layout', 'single', 'single: one '
                                    'joint_state_broadcaster publishes all joints (one '
                                    'controller manager); split: the head and the wheels each '
                                    'have their own, at joint_state_rate and '
                                    'wheel_joint_state_rate', choices=JOINT_STATE_LAYOUTS,
                                    read_only=True),
            'wheel_joint_state_rate': d('wheel_joint_state_rate', 50.0, 'split: joint_states '
                                        "per simulated second of the wheels' broadcaster",
                                        unit='Hz', min_value=10.0, max_value=1000.0,
                                        read_only=True),
            'controller_rate': d('controller_rate', 120.0, "The controller manager's update "
                                 'rate: the two joint_trajectory_controllers read the joints and '
                                 'command the drivers this often', unit='Hz', min_value=10.0,
                                 max_value=1000.0, read_only=True),
            'report_stepper_velocity': d('report_stepper_velocity', False, 'The steppers '
                                         'report a velocity; false: NaN, as open-loop steppers '
                                         'with a position state interface only', read_only=True),
            'joint_names': d('joint_names', list(ALL_JOINTS), "The robot's names of neck_pan, "
                             'neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, '
                             'right_eye_tilt, left_wheel, right_wheel, in that order (the '
                             "controllers' joints and the joint states use them)",
                             read_only=True),
            'extra_joints': self._declare_string_list(
                'extra_joints', 'Further joints the broadcaster reports with the wheels '
                '(casters, a torso): position 0, velocity and effort NaN'),
            'wheel_target_window': d('wheel_target_window', 100.0, 'Wheel trajectories with a '
                                     'point further than this from the wheel angle are refused '
                                     'as bad input (100 rad is 7.5 m at the rim)', unit='rad',
                                     min_value=1.0, max_value=1.0e6, read_only=True),
            **self._declare_controllers(d),
            'clock_rate': d('clock_rate', 120.0, 'clock messages per simulated second; nodes on '
                            'simulated time see their timers quantised to this', unit='Hz',
                            min_value=10.0, max_value=1000.0, read_only=True),
            'real_time_factor': d('real_time_factor', 1.0, 'Simulated seconds per wall second '
                                  'wanted; if the machine is too slow the achieved factor is '
                                  'lower', min_value=0.01, max_value=20.0, read_only=True),
            'stats_period': d('stats_period', 5.0, 'Wall time between logs / sim/stats of the '
                              'achieved real-time factor and render rate', unit='s',
                              min_value=0.5, max_value=3600.0, read_only=True),
            'orbit_lead_in': d('orbit_lead_in', 2.0, 'orbit: time the target holds at its '
                               'start point before sweeping', unit='s', min_value=0.0,
                               max_value=60.0, read_only=True),
            'step_distance': d('step_distance', 1.5, 'step: distance of the points from the '
                               'eye-height centre point', unit='m', min_value=0.3,
                               max_value=10.0, read_only=True),
            'step_jump_min': d('step_jump_min', math.radians(15.0), 'step: smallest jump '
                               'between consecutive points', unit='rad', min_value=0.001,
                               max_value=1.5, read_only=True),
            'step_jump_max': d('step_jump_max', math.radians(40.0), 'step: largest jump '
                               'between consecutive points (>= step_jump_min)', unit='rad',
                               min_value=0.001, max_value=1.5, read_only=True),
            'step_period': d('step_period', 3.0, 'step: time each point is held', unit='s',
                             min_value=0.1, max_value=600.0, read_only=True),
            'step_max_angle': d('step_max_angle', math.radians(40.0), 'step: every point lies '
                                'within this angle of straight ahead (>= step_jump_max / 2)',
                                unit='rad', min_value=0.01, max_value=1.5, read_only=True),
            'step_seed': d('step_seed', 0, 'step: seed of the point sequence',
                           min_value=0, max_value=2**31 - 1, read_only=True),
        }

    def _declare_string_list(self, name, description):
        # Declared by type, without a default: rclpy types an empty list as a byte array.
        descriptor = ParameterDescriptor(description=description + ' (default: none)',
                                         read_only=True)
        try:
            value = self.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
        except InvalidParameterTypeException as exc:
            raise ParameterValueError(f'parameter {name!r}: {exc}; expected a list of '
                                      'names') from None
        value = list(value or [])
        if not all(isinstance(v, str) and v for v in value):
            raise ParameterValueError(f'parameter {name!r}: value {value!r}: expected a list of '
                                      'non-empty names')
        return value

    @staticmethod
    def _declare_controllers(d):
        # The two joint_trajectory_controllers' parameters under their names, defaulting to
        # Jazzy's (ros2_controllers' joint_trajectory_controller_parameters.yaml).
        texts = {
            'allow_partial_joints_goal': 'a trajectory may name a subset of the joints',
            'allow_nonzero_velocity_at_trajectory_end': 'a trajectory may end moving (false: '
                                                        'its last point must be at rest)',
            'interpolate_from_desired_state': 'a new trajectory starts from the last desired '
                                              'state instead of the measured one',
            'allow_integration_in_goal_trajectories': 'points may give velocities or '
                                                      'accelerations without positions',
        }
        out = {}
        for name in _CONTROLLERS:
            for key, text in texts.items():
                out[f'{name}.{key}'] = d(f'{name}.{key}', False, f'{name}: {text} (Jazzy '
                                         'default false)', read_only=True)
            out[f'{name}.cmd_timeout'] = d(
                f'{name}.cmd_timeout', 0.0, f'{name}: hold where the joints are once a '
                'trajectory is this old (0: never, the Jazzy default)', unit='s',
                min_value=0.0, max_value=3600.0, read_only=True)
        return out

    def _on_parameters(self, params):
        for param in params:
            if param.name == 'scenario':
                if param.value not in SCENARIOS:
                    return SetParametersResult(
                        successful=False,
                        reason=f'scenario {param.value!r} not one of {list(SCENARIOS)}')
                self._inbox.append(lambda name=param.value: self._switch_scenario(name))
        return SetParametersResult(successful=True)

    def _switch_scenario(self, name):
        self.sim.set_scenario(name)
        self.get_logger().info(f'scenario {name!r} started at t = {self.sim.time:.3f} s')

    # -- inputs (executor thread) ------------------------------------------------------------

    def _warn(self, text, key=None):
        """A warning throttled per reason (``key``, the text by default), not per call site."""
        self._warnings.warn(text, kind=key)

    def _on_head_command(self, msg):
        traj = trajectory_from_msg(msg)
        self._inbox.append(lambda: self._apply_head(traj))

    def _apply_head(self, traj):
        reason, clamped = self.sim.command_head(traj)
        if reason is not None:
            self._rejected('head_controller', reason)
            return
        self._note_time_left('head_controller')
        if clamped:
            self._warn('head trajectory beyond the joint range, clamped: ' + ', '.join(clamped),
                       key='clamped')

    def _on_wheel_command(self, msg):
        traj = trajectory_from_msg(msg)
        self._inbox.append(lambda: self._apply_wheels(traj))

    def _apply_wheels(self, traj):
        counted = self.sim.wheel_controller.rejected
        reason = self.sim.command_wheels(traj, max_jump=self.wheel_target_window)
        if reason is not None:
            # The simulator's own check (wheel_target_window) comes before the controller's.
            self._rejected('wheel_controller', reason, None if
                           self.sim.wheel_controller.rejected > counted else 'wheel_window')
            return
        self._note_time_left('wheel_controller')

    def _rejected(self, controller, reason, kind=None):
        if kind is None:
            kind = getattr(self.sim, controller).last_rejection_kind
        else:
            self._sim_rejections[kind] = self._sim_rejections.get(kind, 0) + 1
        self._rejections.warn(f'{controller}: {reason}', kind=(controller, kind))

    def _note_time_left(self, controller):
        left = getattr(self.sim, controller).last_time_left
        if left is not None:
            self._time_left[controller] = min(self._time_left.get(controller, math.inf), left)

    def _in_loop(self, action, timeout=5.0):
        """Run ``action`` in the simulation loop's thread; True once it ran within ``timeout``
        seconds (the loop owns the physics: a service callback must not touch it)."""
        done = threading.Event()

        def run():
            action()
            done.set()
        self._inbox.append(run)
        return done.wait(timeout)

    def _on_hold_wheels(self, request, response):
        response.success = self._in_loop(lambda: self.sim.hold_wheels(request.data))
        response.message = (('wheels held' if request.data else 'wheels released')
                            if response.success else 'the simulation loop did not respond')
        if response.success:
            self.get_logger().info(f'{response.message} at t = {self.sim.time:.3f} s')
        return response

    def _on_set_target(self, msg):
        p = msg.pose.position
        xyz = (p.x, p.y, p.z)
        if msg.header.frame_id not in ('', 'world'):
            self._warn(f'sim/set_target_pose dropped: frame {msg.header.frame_id!r} is not '
                       'world', key='target frame')
            return
        if not all(math.isfinite(v) for v in xyz):
            self._warn(f'sim/set_target_pose dropped: non-finite position {xyz}',
                       key='target nan')
            return
        self._inbox.append(lambda: self.sim.set_target_override(xyz))

    def _on_reset(self, request, response):
        response.success = self._in_loop(self.sim.reset)
        response.message = ('world reset: robot at the origin, head home, scenario restarted'
                            if response.success else 'the simulation loop did not respond')
        if response.success:
            self.get_logger().info(f'reset at t = {self.sim.time:.3f} s')
        return response

    # -- the loop (its own thread) -----------------------------------------------------------

    def _loop(self):
        sim = self.sim
        last_stats = time.monotonic()
        self._pacer.reset(sim.time)
        try:
            while self._running and self.context.ok():
                while self._inbox:
                    self._inbox.popleft()()
                due = sim.step()
                stamp = sec_to_stamp(sim.time)
                if due.clock:
                    self._pub_clock.publish(Clock(clock=stamp))
                if due.joint_states:
                    self._publish_joint_states(stamp, due.joint_states)
                if due.camera:
                    t0 = time.perf_counter()
                    left, right = sim.render()
                    self._meter.event('render', time.perf_counter() - t0)
                    self._publish_images(stamp, left, right)
                self._meter.tick(sim.time)
                self._pacer.wait(sim.time)
                if time.monotonic() - last_stats >= self.stats_period:
                    last_stats = time.monotonic()
                    self._publish_stats(stamp)
        except Exception as exc:
            # Ctrl-C shuts the context down under the loop's feet: that is a normal exit.
            # Otherwise the process must not live on without its simulation (no clock, an
            # inbox that only grows): run_node ends it on fatal_error.
            if self._running and self.context.ok():
                self.get_logger().fatal(f'simulation loop stopped: {exc!r}')
                self.fatal_error = exc

    def _publish_joint_states(self, stamp, groups):
        for group in groups:
            names, positions, velocities, efforts = self.sim.joint_state(group)
            msg = JointState()
            msg.header.stamp = stamp
            msg.header.frame_id = 'base_link'   # as joint_state_broadcaster's frame_id
            msg.name = list(names)
            msg.position = [float(v) for v in positions]
            msg.velocity = [float(v) for v in velocities]
            msg.effort = [float(v) for v in efforts]
            self._pub_joints.publish(msg)
        for pub, (xyz, quat) in ((self._pub_robot, self.sim.world.robot_pose()),
                                 (self._pub_target, self.sim.world.target_pose())):
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = 'world'
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
                float(v) for v in xyz)
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in quat)
            pub.publish(pose)

    def _make_camera_info(self, side):
        K, width, height = self.sim.world.camera_info(side)
        msg = CameraInfo()
        msg.header.frame_id = self.sim.description.cameras[side].frame
        msg.width, msg.height = int(width), int(height)
        msg.distortion_model = 'plumb_bob'
        msg.d = [0.0] * 5
        msg.k = [float(v) for v in K.reshape(-1)]
        msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        msg.p = [float(K[0, 0]), 0.0, float(K[0, 2]), 0.0,
                 0.0, float(K[1, 1]), float(K[1, 2]), 0.0,
                 0.0, 0.0, 1.0, 0.0]
        return msg

    def _publish_images(self, stamp, left, right):
        for side, rgb in zip(_SIDES, (left, right)):
            frame = self._camera_info[side].header.frame_id
            self._pub_image[side].publish(image_from_array(rgb, stamp, frame))
            info = self._camera_info[side]
            info.header.stamp = stamp
            self._pub_info[side].publish(info)

    def _publish_stats(self, stamp):
        rtf = self._meter.real_time_factor()
        pairs = self._meter.rate('render')
        render_ms = 1e3 * self._meter.mean_duration('render') / 2.0
        self.get_logger().info(
            f'real-time factor {rtf:.3f}, {pairs:.1f} stereo pairs/s, '
            f'{render_ms:.1f} ms per image, sim time {self.sim.time:.1f} s')
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='sim_bridge',
                                  message='simulation running', hardware_id='pybullet')
        status.values = [KeyValue(key=k, value=f'{v:.6g}') for k, v in (
            ('real_time_factor', rtf), ('stereo_pairs_per_s', pairs),
            ('render_ms_per_image', render_ms), ('sim_time_s', self.sim.time),
            ('scenario_time_s', self.sim.scenario_time))]
        for name in _CONTROLLERS:
            jtc = getattr(self.sim, name)
            status.values.append(KeyValue(key=f'{name}.accepted', value=str(jtc.accepted)))
            counts = dict(jtc.rejections)
            if name == 'wheel_controller':
                counts.update(self._sim_rejections)
            status.values.append(KeyValue(key=f'{name}.rejected',
                                          value=str(sum(counts.values()))))
            for kind, count in sorted(counts.items()):
                status.values.append(KeyValue(key=f'{name}.rejected.{kind}', value=str(count)))
            left = self._time_left.pop(name, None)
            if left is not None:
                status.values.append(KeyValue(key=f'{name}.min_time_left_ms',
                                              value=f'{1e3 * left:.6g}'))
        status.values.append(KeyValue(key='scenario', value=self.sim.scenario.name))
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp
        self._pub_stats.publish(msg)

    def destroy_node(self):
        """Stop the loop thread, then the node and the physics server."""
        self._running = False
        if getattr(self, '_thread', None) is not None and self._thread.is_alive():
            self._thread.join(timeout=5.0)
        if getattr(self, 'sim', None) is not None:
            self.sim.close()
        return super().destroy_node()


def main(args=None):
    """Entry point of the ``sim_bridge`` executable."""
    # OpenCV's thread pool costs more than it gains on 400 x 300 floor warps when the
    # machine's cores are busy with the rest of the suite (measured 1.9 vs 2.4 ms).
    cv2.setNumThreads(1)
    run_node(SimBridgeNode, args=args)


if __name__ == '__main__':
    main()
