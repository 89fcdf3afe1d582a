"""ROS 2 node ``sim_bridge``: the simulated robot on the ROS graph (topics of interfaces.md).

The node is the clock: it publishes ``clock`` and stamps everything with simulated time. A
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
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from head_kinematics.description import HEAD_JOINTS, WHEEL_JOINTS
from head_kinematics.ros_utils import (COMMAND_QOS, declare_parameter, image_from_array,
                                       ParameterValueError, parse_trajectory_point,
                                       parse_trajectory_setpoint, run_node,
                                       SENSOR_PUB_QOS, sec_to_stamp, stamp_to_sec,
                                       ThrottledWarnings)

from .scenarios import SCENARIOS
from .simulation import Pacer, RateMeter, Simulation
from .world import TARGET_TYPES

_THROTTLE = 2.0  # s between repeated warnings of one kind
_SIDES = ('left', 'right')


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

        self._pub_clock = self.create_publisher(
            Clock, 'clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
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
        self.add_on_set_parameters_callback(self._on_parameters)
        self._camera_info = {s: self._make_camera_info(s) for s in _SIDES}

        self._running = True
        self._thread = threading.Thread(target=self._loop, name='sim_loop', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'simulating at {p["physics_rate"]:g} Hz physics, cameras {p["camera_rate"]:g} Hz, '
            f'joint states {p["joint_state_rate"]:g} Hz, real-time factor '
            f'{p["real_time_factor"]:g}, scenario {p["scenario"]!r}, target {p["target_type"]!r}')

    @staticmethod
    def _make_simulation(p):
        """The simulation the parameters ``p`` describe (``ValueError`` if inconsistent)."""
        return Simulation(
            physics_rate=p['physics_rate'], camera_rate=p['camera_rate'],
            joint_state_rate=p['joint_state_rate'], clock_rate=p['clock_rate'],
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
            'scenario': d('scenario', 'static', 'What the target does (robot.md); settable at '
                          'run time, the scenario then restarts', choices=SCENARIOS),
            'target_type': d('target_type', 'sphere', 'The target: red sphere of radius 0.04 m '
                             'or a printed checkerboard', choices=TARGET_TYPES, read_only=True),
            'physics_rate': d('physics_rate', 240.0, 'Physics steps per simulated second; '
                              'too low makes wheel contact and servo loops inaccurate',
                              unit='Hz', min_value=60.0, max_value=2000.0, read_only=True),
            'camera_rate': d('camera_rate', 30.0, 'Stereo pairs per simulated second',
                             unit='Hz', min_value=1.0, max_value=120.0, read_only=True),
            'joint_state_rate': d('joint_state_rate', 120.0, 'joint_states per simulated '
                                  'second (a multiple of camera_rate gives a joint state at '
                                  'every image instant)', unit='Hz', min_value=100.0,
                                  max_value=1000.0, read_only=True),
            'clock_rate': d('clock_rate', 120.0, 'clock messages per simulated second; nodes on '
                            'simulated time see their timers quantised to this', unit='Hz',
                            min_value=10.0, max_value=1000.0, read_only=True),
            'real_time_factor': d('real_time_factor', 1.0, 'Simulated seconds per wall second '
                                  'wanted; if the machine is too slow the achieved factor is '
                                  'lower', min_value=0.01, max_value=20.0, read_only=True),
            'stats_period': d('stats_period', 5.0, 'Wall time between logs / sim/stats of the '
                              'achieved real-time factor and render rate', unit='s',
                              min_value=0.5, max_value=3600.0, read_only=True),
            'wheel_target_window': d('wheel_target_window', 100.0, 'Wheel targets further '
                                     'than this from the wheel angle are refused as bad '
                                     'input (100 rad is 7.5 m at the rim)', unit='rad',
                                     min_value=1.0, max_value=1.0e6, read_only=True),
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
        try:
            targets = parse_trajectory_point(msg, HEAD_JOINTS)
        except ValueError as exc:
            self._warn(f'head command dropped: {exc}')
            return
        self._inbox.append(lambda: self._apply_head(targets))

    def _apply_head(self, targets):
        clamped = self.sim.command_head(targets)
        if clamped:
            self._warn('head command clamped to the joint range: ' + ', '.join(
                f'{n} {targets[n]:.4f} rad' for n in clamped), key='clamped')

    def _on_wheel_command(self, msg):
        try:
            targets, velocities, lead = parse_trajectory_setpoint(msg, WHEEL_JOINTS)
        except ValueError as exc:
            self._warn(f'wheel command dropped: {exc}')
            return
        stamp = stamp_to_sec(msg.header.stamp)
        self._inbox.append(lambda: self._apply_wheels(targets, velocities, stamp, lead))

    def _apply_wheels(self, targets, velocities, stamp, lead):
        # A point is due at header.stamp + time_from_start; a zero stamp (or one off the sim
        # clock by more than a second) means "from now", as a trajectory controller takes it.
        now = self.sim.time
        start = stamp if stamp > 0.0 and abs(stamp - now) <= 1.0 else now
        try:
            self.sim.command_wheels(targets, max_jump=self.wheel_target_window,
                                    velocities=velocities, due=start + lead)
        except ValueError as exc:
            self._warn(f'wheel command dropped: {exc}', key='wheel window')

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
        done = threading.Event()

        def reset():
            self.sim.reset()
            done.set()
        self._inbox.append(reset)
        response.success = done.wait(5.0)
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
                if due.joint_state:
                    self._publish_joint_state(stamp)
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
            if self._running and self.context.ok():
                self.get_logger().fatal(f'simulation loop stopped: {exc!r}')
                raise

    def _publish_joint_state(self, stamp):
        names, positions, velocities = self.sim.joint_state()
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(names)
        msg.position = [float(v) for v in positions]
        msg.velocity = [float(v) for v in velocities]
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
