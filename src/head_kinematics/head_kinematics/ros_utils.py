"""rclpy helpers every node of the suite shares: validated parameters, message checks, main().

This is the one module of ``head_kinematics`` that imports rclpy; the kinematics modules do
not, so they stay usable from plain Python.
"""

import array
import math
import os
import re
import signal
import sys
import time

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import ClockChange, JumpThreshold
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image

from .description import ALL_JOINTS
from .joint_states import check_joint_names, JointStateReader
from .stamps import stamp_problem  # noqa: F401  (re-exported: the nodes' stamp check)

__all__ = [
    'ParameterValueError',
    'declare_parameter',
    'COMMAND_QOS',
    'SENSOR_PUB_QOS',
    'SENSOR_SUB_QOS',
    'JOINT_STATES_SUB_QOS',
    'stamp_to_sec',
    'sec_to_stamp',
    'image_from_array',
    'array_from_image',
    'parse_joint_state',
    'JOINT_NAMES_PARAMETER',
    'declare_joint_names',
    'parse_trajectory_point',
    'parse_trajectory_setpoint',
    'stamp_problem',
    'pose_stamped_from_transform',
    'point_stamped',
    'ThrottledWarnings',
    'warning_kind',
    'CLOCK_JUMP_FORWARD',
    'CLOCK_JUMP_BACKWARD',
    'ClockJumps',
    'EXECUTOR_ENV_VAR',
    'make_executor',
    'run_node',
]

#: Commands, goals and states: reliable, depth 10 (README, "Topics, services and parameters").
COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: Sensor publishers use the default reliable profile (README, "Topics, services and parameters").
SENSOR_PUB_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: Sensor subscribers use the sensor-data profile (REP-2003).
SENSOR_SUB_QOS = qos_profile_sensor_data
#: ``joint_states`` subscribers: the sensor-data profile (best effort, volatile: it matches
#: the same publishers) keeping the last 100 readings instead of 5. Every reading counts (the
#: odometry integrates each one; the joint buffers that images are matched against interpolate
#: between them), and a node kept busy for more than five readings (42 ms at 120 Hz) would
#: otherwise lose those that came meanwhile. 100 readings cover the 0.5 s after which the
#: readings are stale anyway at 120 Hz.
JOINT_STATES_SUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=qos_profile_sensor_data.reliability,
    durability=qos_profile_sensor_data.durability)


class ParameterValueError(ValueError):
    """A parameter value outside its documented range: the node refuses to start."""


def declare_parameter(node, name, default, description, *, unit='', min_value=None,
                      max_value=None, choices=None, read_only=False):
    """Declare a parameter with a descriptor (unit, range) and return its validated value.

    ``min_value`` / ``max_value`` bound numbers (inclusive) and are published in the descriptor
    as the parameter's range; ``choices`` restricts strings. An invalid value (from a params file
    or ``-p``) raises :class:`ParameterValueError` naming the parameter, the value and the range.
    """
    text = description
    if unit:
        text += f' [{unit}]'
    if choices is not None:
        text += f' (one of: {", ".join(choices)})'
    elif min_value is not None or max_value is not None:
        lo = '-inf' if min_value is None else repr(min_value)
        hi = 'inf' if max_value is None else repr(max_value)
        text += f' (range [{lo}, {hi}])'
    descriptor = ParameterDescriptor(description=text, read_only=read_only)
    # Publish the range in the descriptor only when both ends exist (ROS ranges are closed).
    if min_value is not None and max_value is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(min_value), to_value=int(max_value), step=0)]
        elif isinstance(default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(min_value), to_value=float(max_value), step=0.0)]
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except Exception as exc:  # rclpy's own range or type check refused the given value
        given = getattr(node, '_parameter_overrides', {}).get(name)
        given = repr(given.value) if given is not None else '(unreadable)'
        raise ParameterValueError(
            f'parameter {name!r}: value {given} refused ({_reason(exc)}); expected {text}'
        ) from None
    check_parameter_value(name, value, min_value=min_value, max_value=max_value,
                          choices=choices, expected_type=type(default))
    return value


def _reason(exc):
    text = str(exc)
    return text.split('Reason: ', 1)[-1].rstrip(': ' + text.rsplit(': ', 1)[-1]) \
        if 'Reason: ' in text else text


def check_parameter_value(name, value, *, min_value=None, max_value=None, choices=None,
                          expected_type=None):
    """Raise :class:`ParameterValueError` unless ``value`` fits the parameter's rules."""
    if expected_type is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if expected_type is not None and expected_type is not list and value is not None:
        if not isinstance(value, expected_type) and not (
                expected_type is float and isinstance(value, (int, float))):
            raise ParameterValueError(
                f'parameter {name!r}: value {value!r} has type {type(value).__name__}, '
                f'expected {expected_type.__name__}')
    values = value if isinstance(value, (list, tuple, np.ndarray)) else [value]
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if not math.isfinite(v):
                raise ParameterValueError(f'parameter {name!r}: value {value!r} is not finite')
            if min_value is not None and v < min_value or max_value is not None and v > max_value:
                lo = '-inf' if min_value is None else min_value
                hi = 'inf' if max_value is None else max_value
                raise ParameterValueError(
                    f'parameter {name!r}: value {value!r} outside the allowed range [{lo}, {hi}]')
    if choices is not None and value not in choices:
        raise ParameterValueError(
            f'parameter {name!r}: value {value!r} not allowed; choose one of {list(choices)}')
    return value


def stamp_to_sec(stamp):
    """Seconds (float) of a builtin_interfaces/Time."""
    return stamp.sec + 1e-9 * stamp.nanosec


def sec_to_stamp(seconds, msg_type=None):
    """A builtin_interfaces/Time of ``seconds`` (float)."""
    from builtin_interfaces.msg import Time
    sec = math.floor(seconds)
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nanosec)


def image_from_array(rgb, stamp, frame_id):
    """A ``rgb8`` sensor_msgs/Image from an (H, W, 3) uint8 array."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f'image must have shape (H, W, 3), got {rgb.shape}')
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = rgb.shape[:2]
    msg.encoding = 'rgb8'
    msg.is_bigendian = 0
    msg.step = 3 * msg.width
    msg.data = array.array('B', rgb.tobytes())
    return msg


_CHANNELS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1, 'rgba8': 4, 'bgra8': 4}


def array_from_image(msg):
    """(H, W, 3) uint8 RGB array of an ``rgb8``/``bgr8``/``rgba8``/``bgra8``/``mono8`` Image.

    Raises ``ValueError`` naming what is wrong (encoding, sizes, data length).
    """
    channels = _CHANNELS.get(msg.encoding)
    if channels is None:
        raise ValueError(f'unsupported encoding {msg.encoding!r}; expected one of '
                         f'{sorted(_CHANNELS)}')
    if msg.height == 0 or msg.width == 0:
        raise ValueError(f'empty image {msg.width} x {msg.height}')
    if msg.step < msg.width * channels:
        raise ValueError(f'step {msg.step} too small for width {msg.width} x {channels}')
    if len(msg.data) != msg.step * msg.height:
        raise ValueError(f'data length {len(msg.data)} != step {msg.step} x height {msg.height}')
    buf = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    img = buf[:, :msg.width * channels].reshape(msg.height, msg.width, channels)
    if msg.encoding == 'mono8':
        return np.repeat(img, 3, axis=2)
    if msg.encoding.startswith('bgr'):
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, :3])


def parse_joint_state(msg, known_names=None, require_velocity=False):
    """``{name: (position, velocity)}`` of a JointState; ``ValueError`` says why it is bad.

    Rejects duplicated names, position/velocity arrays whose length differs from the names,
    NaN or infinite values, and (if ``known_names`` is given) names outside it. Velocity is NaN
    where the message carries none. Strict: for ``joint_states`` as a ros2_control robot
    publishes it (NaN interfaces, subsets, extra joints, the robot's names) the nodes use
    :func:`declare_joint_names` and :mod:`head_kinematics.joint_states` instead.
    """
    names = list(msg.name)
    if not names:
        raise ValueError('no joint names')
    if len(set(names)) != len(names):
        raise ValueError(f'duplicated joint names {names}')
    if len(msg.position) != len(names):
        raise ValueError(f'{len(msg.position)} positions for {len(names)} names')
    if len(msg.velocity) not in (0, len(names)):
        raise ValueError(f'{len(msg.velocity)} velocities for {len(names)} names')
    if require_velocity and len(msg.velocity) != len(names):
        raise ValueError('velocities missing')
    if known_names is not None:
        unknown = [n for n in names if n not in known_names]
        if unknown:
            raise ValueError(f'unknown joint names {unknown}')
    pos = np.asarray(msg.position, dtype=float)
    vel = np.asarray(msg.velocity, dtype=float) if len(msg.velocity) else np.full(len(names),
                                                                                   np.nan)
    if not np.all(np.isfinite(pos)):
        raise ValueError('non-finite position')
    if len(msg.velocity) and not np.all(np.isfinite(vel)):
        raise ValueError('non-finite velocity')
    return {n: (float(p), float(v)) for n, p, v in zip(names, pos, vel)}


#: The parameter of every ``joint_states`` consumer naming the robot's joints.
JOINT_NAMES_PARAMETER = 'joint_names'


def declare_joint_names(node, on_new_unknown=None):
    """Declare the read-only ``joint_names`` parameter; return a
    :class:`~head_kinematics.joint_states.JointStateReader` for those names.

    ``joint_names`` gives the robot's name (as in its URDF and ``joint_states``) of each of the
    suite's joints, in the order of :data:`~head_kinematics.description.ALL_JOINTS`; the default
    is those names. Eight distinct non-empty names, else :class:`ParameterValueError`. Joints
    of ``joint_states`` not named there are ignored: ``on_new_unknown(name)`` (default: an info
    line in the node's log) is called the first time each appears.
    """
    names = declare_parameter(
        node, JOINT_NAMES_PARAMETER, list(ALL_JOINTS),
        "the robot's name of each joint in joint_states, in the order "
        f'{", ".join(ALL_JOINTS)}; other joints are ignored', read_only=True)
    try:
        check_joint_names(names)
    except ValueError as exc:
        raise ParameterValueError(
            f'parameter {JOINT_NAMES_PARAMETER!r}: value {list(names)!r} refused: {exc}'
        ) from None
    if on_new_unknown is None:
        logger = node.get_logger()

        def on_new_unknown(name):
            logger.info(f'joint_states: ignoring joint {name!r} (not in joint_names)')
    return JointStateReader(names, on_new_unknown=on_new_unknown)


def parse_trajectory_point(msg, known_names):
    """``{name: position}`` of a one-point JointTrajectory; ``ValueError`` says why it is bad.

    Only the last point is used (a position target). Names must be known and unique, the
    position array must match them, values must be finite.
    """
    return parse_trajectory_setpoint(msg, known_names)[0]


def parse_trajectory_setpoint(msg, known_names):
    """``(positions, velocities, time_from_start)`` of a JointTrajectory's last point:
    ``{name: rad}``, ``{name: rad/s}`` or None when the point has none, and s.

    ``ValueError`` says why the message is bad (see :func:`parse_trajectory_point`; a negative
    or non-finite ``time_from_start`` too).
    """
    names = list(msg.joint_names)
    if not names:
        raise ValueError('no joint names')
    if len(set(names)) != len(names):
        raise ValueError(f'duplicated joint names {names}')
    unknown = [n for n in names if n not in known_names]
    if unknown:
        raise ValueError(f'unknown joint names {unknown}; expected a subset of '
                         f'{list(known_names)}')
    if not msg.points:
        raise ValueError('no trajectory points')
    point = msg.points[-1]
    if len(point.positions) != len(names):
        raise ValueError(f'{len(point.positions)} positions for {len(names)} joint names')
    pos = np.asarray(point.positions, dtype=float)
    if not np.all(np.isfinite(pos)):
        raise ValueError('non-finite position')
    for field in ('velocities', 'accelerations'):
        values = getattr(point, field)
        if len(values) and (len(values) != len(names) or
                            not np.all(np.isfinite(np.asarray(values, dtype=float)))):
            raise ValueError(f'bad {field}')
    lead = point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
    if lead < 0.0:
        raise ValueError(f'negative time_from_start {lead:.4g} s')
    velocities = ({n: float(v) for n, v in zip(names, point.velocities)}
                  if len(point.velocities) else None)
    return {n: float(p) for n, p in zip(names, pos)}, velocities, lead


def pose_stamped_from_transform(A2B, stamp, frame_id):
    """A geometry_msgs/PoseStamped of a 4 x 4 transform (frame A's pose in ``frame_id``)."""
    from geometry_msgs.msg import PoseStamped

    from .transforms import xyz_quaternion_xyzw_from_transform
    xyz, quat = xyz_quaternion_xyzw_from_transform(A2B)
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
    (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
     msg.pose.orientation.w) = (float(v) for v in quat)
    return msg


def point_stamped(point, stamp, frame_id):
    """A geometry_msgs/PointStamped of a point (3,) in m."""
    from geometry_msgs.msg import PointStamped
    msg = PointStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
    return msg


def warning_kind(text):
    """The kind of a warning text: its subject before the first colon ('goal dropped' of
    'goal dropped: frame_id 'map' ...'), with quoted names and numbers made alike, so that a
    flood whose names, frames or values vary is still one kind."""
    head = text.split(':', 1)[0]
    return re.sub(r"'[^']*'|\"[^\"]*\"|[-+]?[0-9][0-9.e+-]*", '#', head)


class ThrottledWarnings:
    """Warnings throttled per kind of problem rather than per call site (as rclpy's
    ``throttle_duration_sec`` is), so that one flood of bad input does not hide another.

    ``kind_of(text)`` names the kind of a warning (:func:`warning_kind` by default); ``warn``
    may also be given the kind and the period (s) explicitly. At most ``max_kinds`` kinds are
    told apart; further ones share one throttle.
    """

    #: The kind that kinds beyond ``max_kinds`` share.
    OVERFLOW = object()

    def __init__(self, logger, period=2.0, kind_of=None, max_kinds=256):
        self._logger = logger
        self._period = period
        self._kind_of = kind_of or warning_kind
        self._max_kinds = max_kinds
        self._last = {}

    def warn(self, text, kind=None, period=None):
        """Log ``text`` as a warning unless its kind was logged less than ``period`` s ago."""
        if self._due(text, kind, period):
            self._logger.warning(text)

    def info(self, text, kind=None, period=None):
        """As :meth:`warn`, at info level (the news that a problem went away, which comes as
        often as the problem when it flaps)."""
        if self._due(text, kind, period):
            self._logger.info(text)

    def _due(self, text, kind, period):
        kind = self._kind_of(text) if kind is None else kind
        if kind not in self._last and len(self._last) >= self._max_kinds:
            kind = self.OVERFLOW
        period = self._period if period is None else period
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) >= period:
            self._last[kind] = now
            return True
        return False


#: s: the node's clock moving on by more than this at once counts as a jump forward (a bag
#: played from a later point, a simulator fast-forwarded). Simulated time advances by a physics
#: step (a few ms) per ``/clock``; a simulator that stalls publishes no ``/clock`` rather than
#: one far ahead, so a 1 s step is not ordinary motion of the clock.
CLOCK_JUMP_FORWARD = 1.0
#: s: the clock stepping back by more than this counts as a jump back (a simulator reset, a
#: bag replayed from its start). One ``/clock`` publisher never steps back; the margin only
#: ignores rounding.
CLOCK_JUMP_BACKWARD = 1e-3


class ClockJumps:
    """Calls ``on_jump(delta)`` (s, negative: back) when ``node``'s clock jumps, through rclpy's
    time-jump callbacks, and logs each jump once with ``what`` (what the node did about it).

    A jump is a step of more than :data:`CLOCK_JUMP_FORWARD` forward or
    :data:`CLOCK_JUMP_BACKWARD` back, or the clock switching between system and simulated time.
    The first ``/clock`` of a node on simulated time (its clock leaves zero) starts time rather
    than jumping it, and calls nothing. ``on_jump`` runs in the thread that updated the clock:
    the executor's, as every callback of the suite's single-threaded nodes.
    """

    def __init__(self, node, on_jump, what, forward=CLOCK_JUMP_FORWARD,
                 backward=CLOCK_JUMP_BACKWARD):
        self._node = node
        self._on_jump = on_jump
        self._what = what
        self._before = None
        #: Jumps handled so far.
        self.count = 0
        self._warnings = ThrottledWarnings(node.get_logger(), period=1.0)
        # Kept: the callback is unregistered when the handle is destroyed.
        self._handle = node.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=int(forward * 1e9)),
                          min_backward=Duration(nanoseconds=-int(backward * 1e9)),
                          on_clock_change=True),
            pre_callback=self._pre, post_callback=self._post)

    def _pre(self):
        self._before = self._node.get_clock().now().nanoseconds

    def _post(self, jump):
        before, self._before = self._before, None
        delta = jump.delta.nanoseconds * 1e-9
        if jump.clock_change in (ClockChange.ROS_TIME_ACTIVATED,
                                 ClockChange.ROS_TIME_DEACTIVATED):
            source = ('simulated time (/clock)'
                      if jump.clock_change == ClockChange.ROS_TIME_ACTIVATED else 'system time')
            text = f'clock switched to {source}: {self._what}'
        elif before == 0:
            return          # the first /clock: time starts
        else:
            after = self._node.get_clock().now().nanoseconds * 1e-9
            text = (f"clock jumped {'back' if delta < 0 else 'forward'} by {abs(delta):.3f} s "
                    f'(to {after:.3f} s): {self._what}')
        self.count += 1
        # Throttled per direction (a clock publisher that flips between two timelines would
        # otherwise log every flip): one back and one forward a second at most.
        self._warnings.warn(text, kind=('clock jump', delta < 0.0, jump.clock_change))
        self._on_jump(delta)


#: Environment variable naming the executor of :func:`run_node`: ``events`` (the default) or
#: ``single``.
EXECUTOR_ENV_VAR = 'ACTIVE_VISION_EXECUTOR'


def make_executor(kind=None):
    """The executor the suite's nodes spin in (after ``rclpy.init``).

    ``single`` (the default): the SingleThreadedExecutor that ``rclpy.spin`` uses. It takes
    one message per subscription and wait, so a flood is bounded by the subscriptions' QoS
    depth: measured under a 20 kHz ``joint_states`` flood, gaze_controller answered
    ``get_parameters`` within 110 ms and its memory stayed flat. ``events``: rclpy's
    EventsExecutor (``rclpy.experimental``), which dispatches from C++ and halves
    base_driver's CPU at 120 Hz joint states, but queues every event it is told of: under the
    same flood it fell seconds behind (get_parameters in up to 4 s) and grew by 20 MB and
    more. Where this rclpy has no EventsExecutor, ``single`` is used. ``kind`` defaults to
    ``$ACTIVE_VISION_EXECUTOR``, else ``single``; ``ValueError`` for anything else.
    """
    kind = kind or os.environ.get(EXECUTOR_ENV_VAR) or 'single'
    if kind not in ('events', 'single'):
        raise ValueError(f'{EXECUTOR_ENV_VAR}={kind!r}: expected events or single')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


class _StopRequest:
    """SIGINT / SIGTERM handler of :func:`run_node`. The first signal asks the spin loop to
    stop (it looks at least every 0.1 s), so the callback running then finishes instead of
    being cut off by a KeyboardInterrupt halfway (which the EventsExecutor would also log as
    FATAL); a second one interrupts at once."""

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def _fatal(node):
    return getattr(node, 'fatal_error', None)


def run_node(node_factory, args=None):
    """Entry point body shared by every executable: init, spin, clean shutdown.

    Spins in :func:`make_executor`'s executor until SIGINT or SIGTERM (see
    :class:`_StopRequest`) or an external shutdown. Exits with status 2 (and a fatal log
    naming the parameter) if the node refuses its parameters, 0 on Ctrl-C or an external
    shutdown, and 1 once the node's ``fatal_error`` is set (a worker thread that died sets
    it to its exception).
    """
    stop = _StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    code = 0
    try:
        executor = make_executor()
        if isinstance(node_factory, type):
            # Hold the instance before __init__ runs: an exception while it builds the node
            # (its name is in the graph from the start) must still destroy what was built.
            # Left to the interpreter's exit, DDS participants and running threads abort the
            # process.
            node = node_factory.__new__(node_factory)
            node.__init__()
        else:
            node = node_factory()
        executor.add_node(node)
        while rclpy.ok() and not stop.requested and _fatal(node) is None:
            executor.spin_once(timeout_sec=0.1)
        if _fatal(node) is not None:
            # A worker thread of the node died (sim_bridge's simulation loop): without it the
            # node is a shell that answers nothing, so the process ends and says why.
            node.get_logger().fatal(f'stopping: {_fatal(node)!r}')
            code = 1
    except ParameterValueError as exc:
        # The executable's name is what the user typed after `ros2 run <package>`.
        name = os.path.basename(sys.argv[0]) or getattr(node_factory, '__name__', 'node')
        rclpy.logging.get_logger(name).fatal(f'refusing to start: {exc}')
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A shutdown from elsewhere (rclpy.shutdown in another thread) takes the context down
        # under the executor's feet: a callback still publishing fails with "context is
        # invalid" (RCLError), a take in progress with a RuntimeError from the bindings. Once
        # the context is down that is the shutdown, not an error; while it is up, everything
        # is raised.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            try:
                if executor is not None:
                    executor.remove_node(node)
                node.destroy_node()
            except Exception:   # a node whose __init__ was cut short may lack handles
                if code == 0 and rclpy.ok():
                    raise
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if code:
        sys.exit(code)

