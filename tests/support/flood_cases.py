"""What each node is flooded with, what it needs beside, and what must not move.

One :class:`NodeCase` per node of the suite, shared by ``tests/integration/test_flood.py`` and
``bench/bench_flood.py``. Each lists the node's subscribed topics (as its ``*_node.py``
creates them and the README's topic table lists them) with the variants flooded on each:
invalid messages that would move something if taken (NaN or infinite values, wrong array
lengths, duplicated or unknown names, wrong frames, stamps far in the future or past, images
that disagree with their camera_info or their own header, unusable camera_info), and valid ones
where the node's answer to them is known (a head at rest, a blank image). Each case starts the
node on system time (``use_sim_time: false``: the flood stamps with the wall clock), starts
what the node needs to be doing its normal work (the base driver: wheels that follow its
commands), and says afterwards what moved.
"""

from dataclasses import dataclass, field
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, load_description, WHEEL_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.ros_utils import stamp_to_sec
import numpy as np
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .flood import TopicFlood, Variant
from .rosgraph import NodeProcess, SENSOR_RECORD_QOS, wait_for

NAN = float('nan')
INF = float('inf')
DESC = load_description()
MODEL = HeadModel()
#: rad: one stepper step of the head joints.
STEP = min(DESC.joints[n].step for n in HEAD_JOINTS)
WIDTH, HEIGHT = DESC.cameras['left'].width, DESC.cameras['left'].height
FRAMES = {side: MODEL.camera[side].frame for side in ('left', 'right')}
#: A head pose the valid joint states report (rad, HEAD_JOINTS order) and another one the
#: invalid messages carry, so that an invalid message taken shows in the outputs.
Q_VALID = (0.05, -0.03, 0.06, 0.02, -0.04, 0.02)
Q_OTHER = (0.4, 0.3, -0.3, 0.2, 0.3, -0.2)


# -- message builders ----------------------------------------------------------------------------

def joint_state(names, positions, velocities=None):
    msg = JointState(name=list(names), position=[float(v) for v in positions])
    msg.velocity = [float(v) for v in (velocities if velocities is not None
                                       else [0.0] * len(msg.position))]
    return msg


def trajectory(names, positions, velocities=(), seconds=0.5, stamp=None):
    msg = JointTrajectory(joint_names=list(names))
    if stamp is not None:
        msg.header.stamp = stamp
    point = JointTrajectoryPoint(positions=[float(v) for v in positions],
                                 velocities=[float(v) for v in velocities])
    point.time_from_start.sec = int(seconds)
    point.time_from_start.nanosec = int(round((seconds % 1.0) * 1e9))
    msg.points = [point]
    return msg


def point(xyz, frame):
    msg = PointStamped()
    msg.header.frame_id = frame
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def pose(xyz, frame, quaternion=(0.0, 0.0, 0.0, 1.0)):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    return msg


def yaw_quaternion(yaw):
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def twist(vx, wz, frame='base_link'):
    msg = TwistStamped()
    msg.header.frame_id = frame
    msg.twist.linear.x = float(vx)
    msg.twist.angular.z = float(wz)
    return msg


def image(side, width, height, encoding='rgb8', step=None, data_length=None, fill=110):
    msg = Image(width=width, height=height, encoding=encoding)
    msg.header.frame_id = FRAMES[side]
    channels = {'rgb8': 3, 'mono16': 2, 'mono8': 1}.get(encoding, 3)
    msg.step = step if step is not None else width * channels
    msg.data = bytes([fill]) * (data_length if data_length is not None else msg.step * height)
    return msg


def camera_info(side, k=None, d=None, model='plumb_bob'):
    msg = CameraInfo(width=WIDTH, height=HEIGHT, distortion_model=model)
    msg.header.frame_id = FRAMES[side]
    msg.k = list(k) if k is not None else [float(v) for v in MODEL.K[side].ravel()]
    msg.d = list(d) if d is not None else [0.0] * 5
    return msg


def joint_state_variants(q_valid=Q_VALID, wheels_valid=None):
    """joint_states: valid all-joint readings at ``q_valid`` (omitted when None) and invalid
    ones carrying :data:`Q_OTHER`; ``wheels_valid`` adds the wheels to the valid one."""
    other = list(Q_OTHER) + [3.0, -3.0]
    variants = [
        Variant('nan_position', joint_state(ALL_JOINTS, other[:5] + [NAN] + other[6:])),
        Variant('inf_position', joint_state(ALL_JOINTS, [INF] + other[1:])),
        Variant('nan_wheels', joint_state(ALL_JOINTS, other[:6] + [NAN, NAN])),
        Variant('short_positions', joint_state(ALL_JOINTS, other[:5], [0.0] * 5)),
        Variant('velocity_length', joint_state(ALL_JOINTS, other, [0.0] * 3)),
        Variant('duplicated_names', joint_state(
            ['neck_pan'] + list(ALL_JOINTS), [0.1] + other)),
        Variant('future_stamp', joint_state(ALL_JOINTS, other), 'future'),
        Variant('stale_stamp', joint_state(ALL_JOINTS, other), 'stale'),
        Variant('zero_stamp', joint_state(ALL_JOINTS, other), 'as_built'),
        # One name no node knows, alone: ignored (logged once), the joints not updated.
        Variant('unknown_name_only', joint_state(['caster_wheel'], [1.0]), valid=True),
    ]
    if q_valid is not None:
        wheels = list(wheels_valid) if wheels_valid is not None else [0.0, 0.0]
        variants.insert(0, Variant('valid', joint_state(ALL_JOINTS, list(q_valid) + wheels),
                                   valid=True))
    return variants


# -- the cases -----------------------------------------------------------------------------------

@dataclass
class NodeCase:
    """How to flood one node: its process, its topics and variants, and its watch."""

    name: str
    package: str
    executable: str
    params: dict = field(default_factory=dict)

    def floods(self):
        """:class:`~support.flood.TopicFlood` of every subscribed topic (each case lists
        its own)."""
        raise NotImplementedError(f'{type(self).__name__} lists no floods')

    def start(self, domain_id, env=None):
        """Start the node (``env`` added to its environment); returns its
        :class:`~support.rosgraph.NodeProcess`."""
        return NodeProcess(self.package, self.executable, domain_id,
                           params={'use_sim_time': False, **self.params}, env=env)

    def watch(self, probe):
        """Subscribe to the outputs (and start helpers) on ``probe``; wait until the node works
        normally."""

    def mark(self):
        """Just before a flood: note the state the outputs must keep and forget the outputs
        so far, so that :meth:`moved` and :meth:`figures` see the flood's and after."""

    def moved(self):
        """What moved since :meth:`mark`: a list of descriptions, empty when nothing did."""
        return []

    def figures(self):
        """Node-specific figures of the last flood (dict), for the benchmark's notes."""
        return {}


def _gap(times):
    """Longest interval (s) between successive ``times``, or inf for fewer than two."""
    times = sorted(times)
    return float(np.max(np.diff(times))) if len(times) > 1 else math.inf


class SimBridgeCase(NodeCase):
    """The simulator's controllers and its target override: every trajectory refused, the
    joints and the target stay where they are, the simulation keeps stepping."""

    def __init__(self):
        super().__init__('sim_bridge', 'sim_bridge', 'sim_bridge',
                         {'scenario': 'static', 'camera_rate': 1.0})

    def start(self, domain_id, env=None):
        # Its own clock is simulated time already: use_sim_time is false in its file.
        return NodeProcess(self.package, self.executable, domain_id, params=self.params,
                           env=env)

    def floods(self):
        head, wheels = list(HEAD_JOINTS), list(WHEEL_JOINTS)
        q = list(Q_OTHER)
        past = Time(sec=0, nanosec=1000)     # ends long before the sim's clock (it runs from 0)
        return [
            TopicFlood('head_controller/joint_trajectory', [
                Variant('nan', trajectory(head, q[:5] + [NAN]), 'as_built'),
                Variant('inf', trajectory(head, [INF] + q[1:]), 'as_built'),
                Variant('wrong_size', trajectory(head, q[:3]), 'as_built'),
                Variant('unknown_name', trajectory(['neck_yaw'] + head[1:], q), 'as_built'),
                Variant('duplicated_names', trajectory(head[:5] + ['neck_pan'], q),
                        'as_built'),
                Variant('partial_joints', trajectory(head[:2], q[:2]), 'as_built'),
                Variant('nonzero_end_velocity', trajectory(head, q, [0.5] * 6), 'as_built'),
                Variant('no_points', JointTrajectory(joint_names=head), 'as_built'),
                Variant('ended_in_the_past', trajectory(head, q, seconds=0.01, stamp=past),
                        'as_built'),
            ]),
            TopicFlood('wheel_controller/joint_trajectory', [
                Variant('nan', trajectory(wheels, [NAN, 5.0]), 'as_built'),
                Variant('wrong_size', trajectory(wheels, [5.0]), 'as_built'),
                Variant('unknown_name', trajectory(['front_wheel', 'right_wheel'], [5.0, 5.0]),
                        'as_built'),
                Variant('far_away', trajectory(wheels, [1e6, 1e6]), 'as_built'),
                Variant('partial_joints', trajectory(wheels[:1], [5.0]), 'as_built'),
            ]),
            TopicFlood('sim/set_target_pose', [
                Variant('nan', pose([NAN, 0.5, 1.2], 'world')),
                Variant('unknown_frame', pose([1.0, -0.8, 1.0], 'map')),
            ]),
        ]

    def watch(self, probe):
        self.joints = probe.recorder(JointState, 'joint_states', SENSOR_RECORD_QOS)
        self.target = probe.recorder(PoseStamped, 'sim/target_pose', SENSOR_RECORD_QOS)
        self.joints.wait(30, timeout=60.0)
        self.target.wait(1, timeout=60.0)

    def _positions(self, msgs):
        rows = []
        for msg in msgs:
            index = {n: i for i, n in enumerate(msg.name)}
            rows.append([msg.position[index[n]] for n in ALL_JOINTS])
        return np.array(rows).reshape(-1, len(ALL_JOINTS))

    def mark(self):
        self._q0 = self._positions([self.joints.last()])[0]
        self._target0 = self.target.last().pose.position
        self.joints.clear()

    def moved(self):
        msgs = self.joints.snapshot()
        found = []
        if msgs:
            drift = np.abs(self._positions(msgs) - self._q0).max(axis=0)
            found += [f'{n} moved by {math.degrees(d):.3f} deg'
                      for n, d in zip(HEAD_JOINTS, drift[:6]) if d > 2 * STEP]
            found += [f'{n} turned by {d:.4f} rad' for n, d in zip(WHEEL_JOINTS, drift[6:])
                      if d > 0.01]
        t = self.target.last().pose.position
        t0 = self._target0
        if math.dist((t.x, t.y, t.z), (t0.x, t0.y, t0.z)) > 1e-6:
            found.append(f'target moved from {(t0.x, t0.y, t0.z)} to {(t.x, t.y, t.z)}')
        return found

    def figures(self):
        """The longest gap (s, wall) between joint_states heard and the simulated seconds
        they span, over the flood and after it: the simulation must keep stepping."""
        times = list(self.joints.times)
        msgs = self.joints.snapshot()
        span = (stamp_to_sec(msgs[-1].header.stamp) - stamp_to_sec(msgs[0].header.stamp)
                if len(msgs) > 1 else 0.0)
        return {'joint_states_gap_s': _gap(times), 'sim_seconds': span,
                'joint_states_heard': len(msgs)}


class StereoCase(NodeCase):
    """Images, camera_info and joint states: valid blank images of the right size (nothing to
    see) and valid joint states among invalid ones; no target point or pixel may come out."""

    def __init__(self):
        super().__init__('stereo_perception', 'stereo_perception', 'stereo_perception')

    def floods(self):
        floods = [TopicFlood('joint_states', joint_state_variants())]
        for side in ('left', 'right'):
            floods.append(TopicFlood(f'stereo/{side}/image_raw', [
                Variant('valid_blank', image(side, WIDTH, HEIGHT), valid=True),
                Variant('size_mismatch', image(side, 200, 150, fill=200)),
                Variant('wrong_encoding', image(side, WIDTH, HEIGHT, 'mono16')),
                Variant('unknown_encoding', image(side, 20, 15, 'yuv_strange')),
                Variant('short_data', image(side, WIDTH, HEIGHT, data_length=1000)),
                Variant('step_too_small', image(side, WIDTH, HEIGHT, step=10,
                                                data_length=10 * HEIGHT)),
                Variant('huge_header', image(side, 100_000, 100_000, data_length=64)),
                Variant('empty', image(side, 0, 0)),
                Variant('future_stamp', image(side, WIDTH, HEIGHT), 'future'),
                Variant('stale_stamp', image(side, WIDTH, HEIGHT), 'stale'),
            ]))
            floods.append(TopicFlood(f'stereo/{side}/camera_info', [
                Variant('valid', camera_info(side), valid=True),
                Variant('nan_k', camera_info(side, k=[NAN] * 9)),
                Variant('zero_focal', camera_info(side, k=[0.0, 0, 199.5, 0, 0.0, 149.5, 0, 0,
                                                           1])),
                Variant('short_k', camera_info(side, k=[350.0, 0.0, 199.5])),
                Variant('unknown_model', camera_info(side, model='fisheye_of_doom')),
                Variant('short_d', camera_info(side, d=[0.0, 0.0])),
            ]))
        return floods

    def watch(self, probe):
        self.points = probe.recorder(PointStamped, 'target/point', SENSOR_RECORD_QOS)
        self.pixels = {side: probe.recorder(PointStamped, f'target/{side}_pixel',
                                            SENSOR_RECORD_QOS) for side in ('left', 'right')}
        for rec in (self.points, *self.pixels.values()):
            probe.wait_for_publishers(rec, timeout=60.0)

    def mark(self):
        for rec in (self.points, *self.pixels.values()):
            rec.clear()

    def moved(self):
        found = []
        if len(self.points):
            found.append(f'{len(self.points)} target/point published')
        for side, rec in self.pixels.items():
            if len(rec):
                found.append(f'{len(rec)} target/{side}_pixel published')
        return found


class GazeCase(NodeCase):
    """Target points and pixels all invalid, joint states valid (the head at rest) among
    invalid ones; the search is off (it would move the head on purpose without a target). No
    base goal may come, and no head command other than a hold where the head is."""

    def __init__(self):
        super().__init__('gaze_controller', 'gaze_controller', 'gaze_controller',
                         {'search': False})

    def floods(self):
        floods = [TopicFlood('joint_states', joint_state_variants())]
        target = (1.5, 0.4, 1.3)
        floods.append(TopicFlood('target/point', [
            Variant('nan', point((NAN, 0.4, 1.3), 'base_link')),
            Variant('inf', point((1.5, INF, 1.3), 'base_link')),
            Variant('wrong_frame', point(target, 'map')),
            Variant('future_stamp', point(target, 'base_link'), 'future'),
            Variant('stale_stamp', point(target, 'base_link'), 'stale'),
            Variant('zero_stamp', point(target, 'base_link'), 'as_built'),
        ]))
        for side in ('left', 'right'):
            floods.append(TopicFlood(f'target/{side}_pixel', [
                Variant('nan', point((NAN, 150.0, 0.0), FRAMES[side])),
                Variant('wrong_frame', point((300.0, 150.0, 0.0), 'base_link')),
                Variant('outside_image', point((1e4, 150.0, 0.0), FRAMES[side])),
                Variant('future_stamp', point((300.0, 150.0, 0.0), FRAMES[side]), 'future'),
                Variant('stale_stamp', point((300.0, 150.0, 0.0), FRAMES[side]), 'stale'),
            ]))
        return floods

    def watch(self, probe):
        self.goals = probe.recorder(PoseStamped, 'base_driver/goal', SENSOR_RECORD_QOS)
        self.head = probe.recorder(JointTrajectory, 'head_controller/joint_trajectory',
                                   SENSOR_RECORD_QOS)
        for rec in (self.goals, self.head):
            probe.wait_for_publishers(rec, timeout=60.0)

    def mark(self):
        self.goals.clear()
        self.head.clear()

    def moved(self):
        found = []
        if len(self.goals):
            found.append(f'{len(self.goals)} base_driver/goal published')
        for msg in self.head.snapshot():
            positions = msg.points[-1].positions if msg.points else []
            off = [abs(p - q) for p, q in zip(positions, Q_VALID)]
            if len(positions) != 6 or max(off, default=0.0) > STEP:
                commanded = [round(float(p), 4) for p in positions]
                found.append(f'head commanded to {commanded}, away from the head at '
                             f'{list(Q_VALID)}')
                break
        return found

    def figures(self):
        return {'head_commands': len(self.head)}


class BaseDriverCase(NodeCase):
    """Goals, cmd_vel and joint states all invalid, while ideal wheels (100 Hz joint states
    that follow the driver's set-points) keep the driver commanding: every set-point must stay
    where the wheels are, at rest."""

    START = (1.0, -2.0)

    def __init__(self):
        super().__init__('base_driver', 'base_driver', 'base_driver')

    def floods(self):
        turn = yaw_quaternion(0.5)
        return [
            TopicFlood('joint_states', joint_state_variants(q_valid=None)),
            TopicFlood('base_driver/goal', [
                Variant('nan', pose((NAN, 0.0, 0.0), 'base_link', turn)),
                Variant('wrong_frame', pose((0.5, 0.0, 0.0), 'map', turn)),
                Variant('too_far', pose((1000.0, 0.0, 0.0), 'base_link')),
                Variant('lateral', pose((0.5, 0.5, 0.0), 'base_link')),
                Variant('quaternion_norm', pose((0.5, 0.0, 0.0), 'base_link',
                                                (0.0, 0.0, 1.0, 1.0))),
                Variant('tilted', pose((0.5, 0.0, 0.0), 'base_link', (0.3, 0.0, 0.0, 0.954))),
                Variant('future_stamp', pose((0.5, 0.0, 0.0), 'base_link', turn), 'future'),
                Variant('stale_stamp', pose((0.5, 0.0, 0.0), 'base_link', turn), 'stale'),
            ]),
            TopicFlood('cmd_vel', [
                Variant('nan', twist(NAN, 0.5)),
                Variant('inf', twist(0.5, INF)),
                Variant('wrong_frame', twist(0.5, 0.5, 'odom')),
                Variant('future_stamp', twist(0.5, 0.5), 'future'),
                Variant('stale_stamp', twist(0.5, 0.5), 'stale'),
            ]),
        ]

    def watch(self, probe):
        from .fake_wheels import Wheels
        self.wheels = Wheels(probe, start=self.START)
        self.commands = self.wheels.commands
        wait_for(lambda: len(self.commands) >= 10, 60.0, 'wheel set-points')

    def mark(self):
        self.commands.clear()

    def moved(self):
        found = []
        for msg in self.commands.snapshot():
            for pt in msg.points:
                off = max(abs(p - s) for p, s in zip(pt.positions, self.START))
                if len(pt.positions) != 2 or off > 1e-6 or any(abs(v) > 1e-9
                                                               for v in pt.velocities):
                    return [f'wheel set-point {list(pt.positions)} rad, '
                            f'{list(pt.velocities)} rad/s, the wheels at rest at '
                            f'{list(self.START)}']
        return found

    def figures(self):
        """The longest gap (s) between wheel set-points over the flood and after it."""
        return {'setpoint_gap_s': _gap(list(self.commands.times))}


class HeadStateCase(NodeCase):
    """joint_states only: valid readings of one head pose among invalid ones carrying another;
    every camera pose and fixation point published must be those of the valid pose."""

    def __init__(self):
        super().__init__('head_state_publisher', 'head_kinematics', 'head_state_publisher')

    def floods(self):
        return [TopicFlood('joint_states', joint_state_variants())]

    def watch(self, probe):
        self.poses = {side: probe.recorder(PoseStamped, f'stereo/{side}/pose',
                                           SENSOR_RECORD_QOS) for side in ('left', 'right')}
        self.fixation = probe.recorder(PointStamped, 'gaze/fixation_point', SENSOR_RECORD_QOS)
        for rec in (*self.poses.values(), self.fixation):
            probe.wait_for_publishers(rec, timeout=60.0)
        state = MODEL.gaze_state(list(Q_VALID))
        self._expected = {side: pose[:3, 3] for side, pose in zip(('left', 'right'),
                                                                  state.camera_poses)}
        self._fixation = state.fixation_point

    def mark(self):
        for rec in (*self.poses.values(), self.fixation):
            rec.clear()

    def moved(self):
        found = []
        for side, rec in self.poses.items():
            for msg in rec.snapshot():
                p = msg.pose.position
                if np.linalg.norm(np.array([p.x, p.y, p.z]) - self._expected[side]) > 1e-6:
                    found.append(f'stereo/{side}/pose at {(p.x, p.y, p.z)}, not the pose of '
                                 'the valid joint states')
                    break
        if self._fixation is not None:
            for msg in self.fixation.snapshot():
                p = msg.point
                if np.linalg.norm(np.array([p.x, p.y, p.z]) - self._fixation) > 1e-6:
                    found.append(f'gaze/fixation_point at {(p.x, p.y, p.z)}')
                    break
        return found

    def figures(self):
        return {'poses_published': len(self.poses['left'])}


CASES = {case.name: case for case in (SimBridgeCase(), StereoCase(), GazeCase(),
                                      BaseDriverCase(), HeadStateCase())}


@dataclass
class Outcome:
    """One flood of a case: the :class:`~support.flood.FloodReport`, what moved, and the
    case's own figures."""

    report: object
    moved: list
    figures: dict


class CaseRig:
    """A case's node running in ``domain_id`` with its watch and a :class:`FloodRun`;
    :meth:`flood` floods some of its topics. ``env`` is added to the node's environment (e.g.
    ``ACTIVE_VISION_EXECUTOR``); ``prestart`` starts the flooder of all the topics (message
    objects, no rate cap) with the node, for the first :meth:`flood` of them all. Close it (or
    use it as a context manager)."""

    def __init__(self, case, domain_id, env=None, prestart=True):
        from .flood import Flooder, FloodRun
        from .rosgraph import Probe
        self.case = case
        self.domain_id = domain_id
        self.node = case.start(domain_id, env)
        self.probe = self.runner = self._flooder = None
        try:
            if prestart:
                # The flooder of every topic starts with the node: its start-up and discovery
                # overlap the node's instead of adding to the time of the first flood.
                self._flooder = Flooder(domain_id, case.floods())
            self.probe = Probe(domain_id, name='flood_watch')
            case.watch(self.probe)
            self.runner = FloodRun(self.node, domain_id)
        except Exception as exc:
            output = self.node.output()[-3000:]
            self.close()
            raise RuntimeError(f'{case.name} did not come up ({exc}); its output:\n'
                               f'{output}') from exc

    def flood(self, floods=None, **kwargs):
        """Flood ``floods`` (default: every topic of the case) at once; see
        :meth:`~support.flood.FloodRun.run` for the keywords. Returns an :class:`Outcome`."""
        flooder = None
        if (floods is None and self._flooder is not None and not kwargs.get('raw')
                and not kwargs.get('max_rate') and not kwargs.get('clock_offset')):
            flooder, self._flooder = self._flooder, None
        elif floods is None:
            floods = self.case.floods()
        self.case.mark()
        report = self.runner.run(floods, flooder=flooder, **kwargs)
        return Outcome(report, self.case.moved(), self.case.figures())

    def close(self):
        """Stop the measurement, the probe and the node; the node's exit code."""
        if self._flooder is not None:
            self._flooder.close()
            self._flooder = None
        if self.runner is not None:
            self.runner.close()
        if self.probe is not None:
            self.probe.close()
        return self.node.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
