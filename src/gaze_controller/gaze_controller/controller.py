"""The gaze controller's cycle, independent of the strategy and of ROS (no rclpy).

:class:`GazeController` turns inputs (joint states, 3D target points, single-camera pixels,
the clock) into :class:`CycleOutput` commands. Around the strategy's geometry it handles:

* latency: a target point is stamped with its images' instant ``t``; by the time commands act
  (``now + actuation_lead``) the target and the base have moved. The base's motion is known
  from the wheels in ``joint_states`` (odometry integrated here); the target's velocity is
  estimated in that odometry frame over ``velocity_window``. The strategy receives the target
  predicted in base_link at the instant its commands act; base goals are re-expressed relative
  to base_link at the target's stamp (``base_driver/goal`` semantics), so resending every cycle
  never counts motion twice;
* mode (``track``, ``approach``, ``idle``) and strategy switches without a jump (the new
  strategy starts from the measured pose);
* target loss: after ``target_timeout`` without a point the head holds where it is and, if
  this controller had the base moving, the base stops (one zero goal); a new point resumes
  tracking;
* search: while the target is lost (or was never seen) and neither a point nor a pixel came
  for ``search_delay``, :class:`~gaze_controller.search.Search` escalates from the eyes alone
  (the neck holds, the base is not commanded) to the head (neck and eyes) and then to the base
  turning on the spot in steps (base goals, one per step), up to ``search_max_stage``; the
  first pixel of either camera ends it (a stop goal if the base turns, one-camera
  look-and-move, then tracking);
* base goals only while the base is needed: goals flow while the strategy moves the base, then
  one zero (stop) goal when it should stop; nothing while the base is not needed, so a user's
  ``cmd_vel`` is never overridden by goals that ask for nothing. Switching to ``idle`` (the
  stop service) always sends one zero goal: the user asked the robot to stop;
* one camera only: while points are missing but one camera still reports the target's pixel,
  both eyes turn together (conjugately) toward it by look-and-move from the joint angles at
  that image's instant (``docs/gaze_math.md`` D), until both cameras see it again;
* clamping every command to the joint ranges (reported), and the status values.

Times are seconds of the node clock; angles rad; lengths m.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, WHEEL_JOINTS
from head_kinematics.joint_buffer import JointBuffer
from head_kinematics.joint_states import JointTracker, PAIR_MAX_GAP
from head_kinematics.stamps import stamp_problem

from .geometry import HeadGeometry
from .search import check_search_config, Search, SearchConfig, STAGES
from .strategy import BaseState, make_strategy, ParameterSpec

__all__ = [
    'MODES',
    'CONTROLLER_PARAMETERS',
    'ControllerConfig',
    'check_search',
    'search_config',
    'BaseOdometry',
    'TargetPredictor',
    'CycleOutput',
    'GazeController',
]

MODES = ('track', 'approach', 'idle')

#: Strategy-independent parameters of the controller (the node declares them).
CONTROLLER_PARAMETERS = (
    ParameterSpec('target_timeout', 1.0, 'time without a target point after which the base '
                  'stops and the head holds', 's', 0.05, 10.0),
    ParameterSpec('approach_distance', 0.6, 'approach: forward distance of the target at '
                  'which the robot stops (paper 002: D_T = 0.6 m)', 'm', 0.1, 5.0),
    ParameterSpec('actuation_lead', 0.05, 'commands are solved for the target predicted this '
                  "long after now (the steppers' and the base's reaction time)", 's',
                  0.0, 0.5),
    ParameterSpec('head_command_min_time', 0.02, "shortest time_from_start of a head command; "
                  'a longer move gets the time its slowest joint needs (its stepper profile), '
                  "so a joint_trajectory_controller's interpolation never asks more of a joint "
                  'than it can do', 's', 0.0, 1.0),
    ParameterSpec('velocity_window', 0.3, 'time span of target points the velocity estimate '
                  'is fitted over', 's', 0.05, 2.0),
    ParameterSpec('velocity_deadband', 0.03, 'target speeds below this count as zero (a still '
                  'target is not predicted from measurement noise)', 'm/s', 0.0, 1.0),
    ParameterSpec('max_target_speed', 2.0, 'the target velocity estimate is clamped to this '
                  'speed', 'm/s', 0.0, 20.0),
    ParameterSpec('jump_distance', 0.15, 'a point this far from its prediction is a jump: '
                  'the velocity estimate restarts', 'm', 0.01, 10.0),
    ParameterSpec('single_camera_delay', 0.2, 'a pixel from one camera steers the eyes only '
                  "when neither a target point nor the other camera's pixel arrived for this "
                  'long', 's', 0.0, 5.0),
    ParameterSpec('single_camera_gain', 0.8, 'fraction of the pixel offset one look-and-move '
                  'step of the eyes corrects (1: all at once)', '', 0.05, 1.0),
    ParameterSpec('prediction_gap', 0.06, 'when no target point arrived for this long, '
                  'cycles continue on the predicted target at this period (0 at start-up: '
                  "never; the node's timer period, half of it, is fixed at start-up)", 's',
                  0.0, 1.0),
    ParameterSpec('max_stamp_age', 1.0, 'target points and pixels older than this (node '
                  'clock) are dropped', 's', 0.01, 10.0),
    ParameterSpec('max_stamp_future', 0.1, 'target points and pixels stamped further ahead of '
                  'the node clock are dropped', 's', 0.0, 10.0),
    ParameterSpec('search', True, 'while the target is lost the search looks for it, escalating '
                  'from the eyes to the head to the base (search_max_stage); false: the head '
                  'and the base hold'),
    ParameterSpec('search_max_stage', 'base', 'highest stage of the search: eyes (the neck and '
                  'the base hold), head (the base holds) or base (turns on the spot); each '
                  'runs its pattern once, then the next; after the highest it starts over',
                  choices=STAGES),
    ParameterSpec('search_delay', 0.5, 'the search starts once the target is lost and neither a '
                  'target point nor a pixel arrived for this long (since start-up or since the '
                  'newest one); so after max(target_timeout, search_delay) of silence', 's',
                  0.0, 10.0),
    ParameterSpec('search_pan_amplitude', 0.6, 'eyes stage: eye pan of its corners (+-a); '
                  'within the eye pan range and below the horizontal view (59 deg) so that '
                  'the views overlap; the head and base stages turn the eyes by it too', 'rad',
                  0.0, 0.7854),
    ParameterSpec('search_tilt_amplitude', 0.35, 'eyes stage: eye tilt of its corners '
                  '(+-t; 0: one row); within the eye tilt range and below the vertical view '
                  '(46 deg); the head stage tilts the eyes by it too', 'rad', 0.0, 0.7854),
    ParameterSpec('search_dwell', 0.2, 'time the joints rest at each point of a pattern once '
                  'there, and the base after each turn step (a few camera frames and the '
                  'perception latency)', 's', 0.0, 5.0),
    ParameterSpec('search_speed', 2.5, "speed of the eyes' set-point between points (at most "
                  "the eye steppers' max speed; the cameras still see the target during a "
                  'move)', 'rad/s', 0.05, 3.4907),
    ParameterSpec('search_head_pan_amplitude', 0.5235987755982988, 'head stage: neck pan of '
                  'its side points (+-P, the eyes turned by +-a beside it); within the neck '
                  'pan range; 0: no side points', 'rad', 0.0, 0.7854),
    ParameterSpec('search_head_tilt_amplitude', 0.5235987755982988, 'head stage: neck tilt of '
                  'its upper and lower points (+-T, the eyes tilted by +-t beside it); within '
                  'the neck tilt range; 0: no upper and lower points', 'rad', 0.0, 0.7854),
    ParameterSpec('search_head_speed', 0.7, "speed of the neck's set-point between points (at "
                  "most the neck steppers' max speed)", 'rad/s', 0.05, 3.4907),
    ParameterSpec('search_base_step', 2.967, 'base stage: base turn per step, one base goal '
                  "each (turned at base_driver's max_yaw_rate and yaw_acceleration), toward "
                  'the side the target was last seen on, ceil(2 pi / step) steps for one full '
                  'turn', 'rad', 0.1, 3.0),
)


@dataclass(frozen=True)
class ControllerConfig:
    """Validated values of :data:`CONTROLLER_PARAMETERS` (see their descriptions)."""

    target_timeout: float = 1.0
    approach_distance: float = 0.6
    actuation_lead: float = 0.05
    head_command_min_time: float = 0.02
    velocity_window: float = 0.3
    velocity_deadband: float = 0.03
    max_target_speed: float = 2.0
    jump_distance: float = 0.15
    single_camera_delay: float = 0.2
    single_camera_gain: float = 0.8
    prediction_gap: float = 0.06
    max_stamp_age: float = 1.0
    max_stamp_future: float = 0.1
    search: bool = True
    search_max_stage: str = 'base'
    search_delay: float = 0.5
    search_pan_amplitude: float = 0.6
    search_tilt_amplitude: float = 0.35
    search_dwell: float = 0.2
    search_speed: float = 2.5
    search_head_pan_amplitude: float = 0.5235987755982988
    search_head_tilt_amplitude: float = 0.5235987755982988
    search_head_speed: float = 0.7
    search_base_step: float = 2.967

    @classmethod
    def from_params(cls, params):
        """Build from a ``{name: value}`` dict (missing names take the defaults)."""
        kinds = {spec.name: type(spec.default) for spec in CONTROLLER_PARAMETERS}
        return cls(**{k: kinds[k](v) for k, v in params.items() if k in kinds})


def search_config(cfg):
    """The :class:`~gaze_controller.search.SearchConfig` of a :class:`ControllerConfig`."""
    return SearchConfig(
        eye_pan_amplitude=cfg.search_pan_amplitude, eye_tilt_amplitude=cfg.search_tilt_amplitude,
        eye_speed=cfg.search_speed, head_pan_amplitude=cfg.search_head_pan_amplitude,
        head_tilt_amplitude=cfg.search_head_tilt_amplitude, head_speed=cfg.search_head_speed,
        dwell=cfg.search_dwell, base_step=cfg.search_base_step, max_stage=cfg.search_max_stage)


#: The search's fields and the controller parameters they come from (for the error messages).
_SEARCH_NAMES = {'eye_pan_amplitude': 'search_pan_amplitude',
                 'eye_tilt_amplitude': 'search_tilt_amplitude', 'eye_speed': 'search_speed',
                 'head_pan_amplitude': 'search_head_pan_amplitude',
                 'head_tilt_amplitude': 'search_head_tilt_amplitude',
                 'head_speed': 'search_head_speed', 'base_step': 'search_base_step',
                 'dwell': 'search_dwell', 'max_stage': 'search_max_stage'}


def check_search(cfg, model):
    """Raise ``ValueError`` naming the parameter if the search does not fit the robot
    (:func:`~gaze_controller.search.check_search_config`)."""
    try:
        check_search_config(search_config(cfg), model.description.joints)
    except ValueError as exc:
        field_name, _, rest = str(exc).partition(':')
        raise ValueError(f'parameter {_SEARCH_NAMES.get(field_name, field_name)!r}:{rest}') \
            from None


# -- odometry ----------------------------------------------------------------------------------

class BaseOdometry:
    """The base pose (x, y, yaw) in an odometry frame, integrated from wheel angles (rad).

    Poses are kept over ``duration`` s so that a stamped measurement can be put where the base
    was at its stamp. A wheel jump (a simulator reset or an encoder fault) restarts the frame.
    """

    def __init__(self, wheel_radius, wheel_separation, max_wheel_step=2.0, duration=3.0):
        self.r = float(wheel_radius)
        self.d = float(wheel_separation)
        self.max_wheel_step = float(max_wheel_step)
        self.buffer = JointBuffer(('x', 'y', 'yaw'), duration=duration, max_extrapolation=0.0)
        self.pose = (0.0, 0.0, 0.0)
        self.twist = (0.0, 0.0)
        self.stamp = None
        self._wheels = None

    def reset(self):
        """Forget the history; the next reading starts a new frame at the origin."""
        self.buffer.clear()
        self.pose = (0.0, 0.0, 0.0)
        self.twist = (0.0, 0.0)
        self.stamp = None
        self._wheels = None

    def update(self, stamp, left, right, rate_left=math.nan, rate_right=math.nan):
        """Integrate a wheel reading (angles rad, rates rad/s) measured at ``stamp`` (s)."""
        if self._wheels is not None and stamp <= self.stamp:
            if stamp < self.stamp - 1.0:
                self.reset()  # the clock went back: a restart
            else:
                return
        if self._wheels is not None:
            dl, dr = left - self._wheels[0], right - self._wheels[1]
            if max(abs(dl), abs(dr)) > self.max_wheel_step:
                self.reset()
        if self._wheels is None:
            self._wheels = (left, right)
            self.stamp = stamp
            self.buffer.add(stamp, self.pose)
            return
        dl, dr = left - self._wheels[0], right - self._wheels[1]
        ds = 0.5 * self.r * (dl + dr)
        dyaw = self.r * (dr - dl) / self.d
        x, y, yaw = self.pose
        mid = yaw + 0.5 * dyaw
        self.pose = (x + ds * math.cos(mid), y + ds * math.sin(mid), yaw + dyaw)
        dt = stamp - self.stamp
        if math.isfinite(rate_left) and math.isfinite(rate_right):
            self.twist = (0.5 * self.r * (rate_left + rate_right),
                          self.r * (rate_right - rate_left) / self.d)
        elif dt > 0.0:
            self.twist = (ds / dt, dyaw / dt)
        self._wheels = (left, right)
        self.stamp = stamp
        self.buffer.add(stamp, self.pose)

    def pose_at(self, stamp):
        """Pose (x, y, yaw) at ``stamp`` (s): interpolated, or predicted past the newest."""
        if self.stamp is None:
            return (0.0, 0.0, 0.0)
        if stamp >= self.stamp:
            return self.predict(stamp)
        found = self.buffer.lookup(stamp)
        if not found.ok:
            return tuple(self.buffer.latest()[1]) if found.reason != 'too_old' else tuple(
                self.buffer.lookup(self.buffer.oldest).positions)
        return tuple(float(v) for v in found.positions)

    def predict(self, stamp):
        """Pose at a later ``stamp`` (s), continuing the measured twist (a short arc)."""
        if self.stamp is None:
            return (0.0, 0.0, 0.0)
        dt = max(0.0, stamp - self.stamp)
        v, w = self.twist
        x, y, yaw = self.pose
        mid = yaw + 0.5 * w * dt
        return (x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), yaw + w * dt)


def to_frame(pose, point):
    """A point given in the odometry frame, expressed in the base frame at ``pose`` (x, y, yaw)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = point[0] - x, point[1] - y
    return np.array([c * dx + s * dy, -s * dx + c * dy, point[2]])


def from_frame(pose, point):
    """A point given in the base frame at ``pose`` (x, y, yaw), expressed in odometry."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * point[0] - s * point[1], y + s * point[0] + c * point[1],
                     point[2]])


# -- target prediction -------------------------------------------------------------------------

class TargetPredictor:
    """Velocity of the target (odometry frame) by a least-squares line over recent points."""

    def __init__(self, window=0.3, deadband=0.03, max_speed=2.0, jump=0.15):
        self.window = float(window)
        self.deadband = float(deadband)
        self.max_speed = float(max_speed)
        self.jump = float(jump)
        self.samples = []
        self.velocity = np.zeros(3)

    def reset(self):
        """Forget every point."""
        self.samples = []
        self.velocity = np.zeros(3)

    def update(self, stamp, point):
        """Add a point (3,) (m, odometry frame) seen at ``stamp`` (s); returns the velocity."""
        point = np.asarray(point, dtype=float)
        if self.samples:
            t_last = self.samples[-1][0]
            if stamp <= t_last - 1.0:
                self.reset()
            elif np.linalg.norm(self.predict(stamp) - point) > self.jump:
                self.reset()
        self.samples.append((stamp, point))
        self.samples = [(t, p) for t, p in self.samples if t >= stamp - self.window]
        self.velocity = self._fit()
        return self.velocity

    def _fit(self):
        if len(self.samples) < 3:
            return np.zeros(3)
        t = np.array([s[0] for s in self.samples])
        P = np.array([s[1] for s in self.samples])
        t = t - t.mean()
        denom = float(t @ t)
        if denom <= 1e-9:
            return np.zeros(3)
        v = (t @ (P - P.mean(axis=0))) / denom
        speed = float(np.linalg.norm(v))
        if speed < self.deadband:
            return np.zeros(3)
        if speed > self.max_speed:
            v *= self.max_speed / speed
        return v

    def predict(self, stamp):
        """The target (3,) at ``stamp`` (s) from the newest point and the velocity."""
        t_last, p_last = self.samples[-1]
        return p_last + self.velocity * (stamp - t_last)


# -- outputs -----------------------------------------------------------------------------------

@dataclass
class CycleOutput:
    """What one cycle commands. None fields publish nothing.

    ``head``: six head joint positions (rad, HEAD_JOINTS order) inside the joint ranges;
    ``goal``: (stamp s, yaw rad, forward m) for ``base_driver/goal`` (zero yaw and forward:
    stop); ``desired``: {name: value} of ``gaze/desired_pose`` (six head joints, ``base_yaw``,
    ``base_forward``); ``status``: {key: value} for ``gaze/status``; ``warnings``: texts to log.
    """

    head: np.ndarray = None
    goal: tuple = None
    desired: dict = None
    status: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


class GazeController:
    """One gaze cycle per target point (see the module docstring).

    Parameters
    ----------
    model : HeadModel
    params : dict
        Every node parameter by name (``mode``, ``strategy``, ``eye_policy``, the controller's
        and the strategies' parameters).
    """

    def __init__(self, model, params):
        self.model = model
        self.geom = HeadGeometry(model)
        base = model.description.base
        self.params = dict(params)
        self.cfg = ControllerConfig.from_params(self.params)
        check_search(self.cfg, model)
        self.mode = str(self.params.get('mode', 'track'))
        if self.mode not in MODES:
            raise ValueError(f"parameter 'mode': {self.mode!r} not one of {list(MODES)}")
        self.strategy_name = str(self.params.get('strategy', 'hierarchy'))
        self.strategy = make_strategy(self.strategy_name, model, self.params)
        self.strategy.check_mode(self.mode)
        self.joints = JointBuffer(HEAD_JOINTS, duration=3.0, max_extrapolation=0.1)
        #: Each joint's newest readings (velocities estimated where not reported; the wheels
        #: paired at one instant for the odometry).
        self.tracker = JointTracker(ALL_JOINTS)
        self.odometry = BaseOdometry(base.wheel_radius, base.wheel_separation,
                                     max_wheel_step=2.0 * base.wheel_max_velocity * 0.5)
        self.predictor = TargetPredictor(self.cfg.velocity_window, self.cfg.velocity_deadband,
                                         self.cfg.max_target_speed, self.cfg.jump_distance)
        self.last_point_stamp = None     # stamp of the newest target point
        self.last_point_time = None      # node clock when it arrived
        self.last_pixel_stamp = {}       # side -> stamp of that camera's newest pixel
        self.desired_offsets = {}        # side -> image offset (px) of the last desired pose
        self.last_cycle_time = None      # node clock of the last solved cycle
        self.lost = True
        self.level = 'idle' if self.mode == 'idle' else 'lost'
        self.last_head = None
        self.last_errors = (math.nan, math.nan, math.nan)
        self._heading_lock = None
        self._needs_reset = True
        self.head_velocity = None
        self.last_input_time = None      # node clock of the newest accepted point or pixel
        self._started = None             # node clock of the first search check (start-up)
        self._search = None              # the running Search, None when not searching
        self._neck_hold = None           # neck joints the last hold commanded
        self._target_side = (1.0, 1.0)   # the target last seen left (+1) / below (+1)
        self._restart_stamp = None       # stamp of the joint state the head jumped at
        self._base_moving = False        # a non-zero goal went out and no stop since

    # -- configuration -----------------------------------------------------------------------

    def measured_head(self):
        """Newest measured head joints (6,) (rad), each joint's newest reading, or None while
        a head joint was never heard."""
        latest = self.joints.latest()
        return None if latest is None else latest[1][:6].copy()

    def joints_missing(self, now, names=ALL_JOINTS):
        """``{name: why}`` of the joints among ``names`` never heard or not heard for
        ``max_stamp_age`` (s) at node time ``now`` (s)."""
        return self.tracker.missing(now, names, timeout=self.cfg.max_stamp_age)

    def _head_problem(self, now):
        """Why the measured head cannot be used at ``now`` (a head joint missing), or None."""
        missing = self.joints_missing(now, HEAD_JOINTS)
        if not missing:
            return None
        if self.joints.latest() is None and len(missing) == len(HEAD_JOINTS) and all(
                why == 'never heard' for why in missing.values()):
            return 'no joint_states yet'
        return 'joint_states: head joints missing: ' + ', '.join(
            f'{name} ({why})' for name, why in missing.items())

    def set_mode(self, mode, now):
        """Switch mode; leaving for ``idle`` stops the base and holds the head."""
        if mode not in MODES:
            raise ValueError(f'mode {mode!r} not one of {list(MODES)}')
        if mode == self.mode:
            return None
        self.strategy.check_mode(mode)
        self.mode = mode
        self._needs_reset = True
        self._heading_lock = None
        self._search = None
        self._neck_hold = None  # the head may have been moved meanwhile: hold where it is
        if mode == 'idle':
            self.level = 'idle'
            return self._hold(now, 'mode idle', always_stop=True)
        return None

    def set_params(self, params, mode=None):
        """Apply changed parameters: rebuilds the strategy (``ValueError`` if refused, also
        when it cannot run ``mode``, the current mode by default)."""
        merged = dict(self.params)
        merged.update(params)
        name = str(merged.get('strategy', 'hierarchy'))
        strategy = make_strategy(name, self.model, merged)
        strategy.check_mode(self.mode if mode is None else mode)
        cfg = ControllerConfig.from_params(merged)
        check_search(cfg, self.model)
        self.params, self.cfg, self.strategy, self.strategy_name = merged, cfg, strategy, name
        self.predictor = TargetPredictor(cfg.velocity_window, cfg.velocity_deadband,
                                         cfg.max_target_speed, cfg.jump_distance)
        self._needs_reset = True
        self._search = None  # a changed pattern starts afresh

    # -- inputs ------------------------------------------------------------------------------

    def on_joint_state(self, stamp, joints):
        """A joint reading ``{name: (position, velocity)}`` at ``stamp`` (s) of some or all of
        the 8 joints (one broadcaster's message: the head only, the wheels only, ...); NaN
        velocity: not reported. Other names are ignored.

        Each joint keeps its newest reading. The head's velocities (for the strategies) are
        the reported ones, else estimated from each joint's positions
        (:class:`~head_kinematics.joint_states.JointTracker`). The odometry takes both wheels
        at one instant: from one message, or from separate ones with one wheel interpolated
        at the other's stamp (readings at most ``PAIR_MAX_GAP`` apart). A head joint that moved
        further than its max speed allows (a simulator reset, a re-homed driver) restarts the
        strategy from the new pose and forgets the history.

        Returns None, or why the wheels could not be put at one instant (their readings too
        far apart: a warning).
        """
        head = [n for n in HEAD_JOINTS if n in joints]
        for name in head:
            previous = self.tracker.reading(name)
            if previous is None:
                continue
            gap = max(stamp - previous.stamp, 0.0)
            limit = self.model.max_velocity[HEAD_JOINTS.index(name)] * gap * 1.5 + 0.02
            if abs(joints[name][0] - previous.position) > limit:
                self.joints.clear()
                self.tracker.clear()
                self.odometry.reset()
                self.predictor.reset()
                self._needs_reset = True
                self._search = None      # restart the sweep from the new pose
                self._neck_hold = None
                self._restart_stamp = stamp
                break
        if head:
            self.joints.add(stamp, {n: joints[n] for n in head})
        self.tracker.update(stamp, {n: joints[n] for n in ALL_JOINTS if n in joints})
        if head:
            vel = self.tracker.velocities(HEAD_JOINTS)
            self.head_velocity = (tuple(float(v) for v in vel) if np.all(np.isfinite(vel))
                                  else None)
        if not any(n in joints for n in WHEEL_JOINTS):
            return None
        sample = self.tracker.sample(WHEEL_JOINTS, PAIR_MAX_GAP)
        if not sample.ok:
            # A wheel never heard, or whose first readings are still to come, is no fault
            # (``joints_missing`` in the status tells the first).
            return f'no odometry: {sample.reason}' if sample.cause == sample.GAP else None
        (wl, wr), (vl, vr) = sample.positions, sample.velocities
        self.odometry.update(sample.stamp, float(wl), float(wr), float(vl), float(vr))
        return None

    def stamp_problem(self, stamp, now):
        """Why a stamp (s) is unusable at node time ``now`` (s), or None."""
        return stamp_problem(stamp, now, self.cfg.max_stamp_age, self.cfg.max_stamp_future)

    def on_target(self, stamp, point_base, now):
        """A target point (3,) in base_link (m) seen at ``stamp``: one gaze cycle.

        Returns a :class:`CycleOutput`, or ``(None, reason)`` when the point is dropped.
        """
        point_base = np.asarray(point_base, dtype=float)
        if point_base.shape != (3,) or not np.all(np.isfinite(point_base)):
            return None, 'non-finite or malformed point'
        problem = self.stamp_problem(stamp, now)
        if problem:
            return None, problem
        problem = self._head_problem(now)
        if problem:
            return None, problem
        q = self.measured_head()
        if self._restart_stamp is not None and stamp < self._restart_stamp:
            # Its base_link and head pose no longer exist (a simulator reset, a re-homed head).
            return None, 'seen before the head was re-homed'
        if self.last_point_stamp is not None and stamp <= self.last_point_stamp:
            if stamp < self.last_point_stamp - 1.0:
                self.last_point_stamp = None  # the clock went back: a restart
                self.predictor.reset()
            else:
                return None, 'stamp not newer than the previous point'
        pose_t = self.odometry.pose_at(stamp)
        self.predictor.update(stamp, from_frame(pose_t, point_base))
        resumed = self.lost
        self.lost = False
        self.last_point_time = now
        self.last_input_time = now
        self._search = None
        self._neck_hold = None
        self.last_point_stamp = stamp
        if self.mode == 'idle':
            self.level = 'idle'
            return CycleOutput(status=self._status(now, point_base, q))
        if self._needs_reset or resumed:
            self.strategy.reset(q)
            self._needs_reset = False
            self._heading_lock = None
            self.last_cycle_time = None
        return self._cycle(now, stamp, pose_t, q, point_base)

    def predict_cycle(self, now):
        """Called periodically: a cycle on the predicted target while points are late.

        The perception may skip frames (a busy machine); meanwhile the base keeps turning and
        the target keeps moving, both known (odometry, velocity estimate), so the eyes keep
        compensating instead of freezing. Returns a :class:`CycleOutput` or None.
        """
        if self.lost or self.mode == 'idle' or self.last_point_time is None:
            return None
        if self._needs_reset or self.odometry.stamp is None:
            return None
        gap = self.cfg.prediction_gap
        if gap <= 0.0 or now - self.last_point_time < gap:
            return None
        if self.last_cycle_time is not None and now - self.last_cycle_time < gap:
            return None
        if self._head_problem(now):
            return None
        q = self.measured_head()
        stamp = self.odometry.stamp
        pose = self.odometry.pose_at(stamp)
        point_base = to_frame(pose, self.predictor.predict(stamp))
        out = self._cycle(now, stamp, pose, q, point_base)
        if isinstance(out, CycleOutput):
            out.status['predicted'] = 1.0
        return out

    def _cycle(self, now, stamp, pose_t, q, point_base):
        """Solve and command for the target predicted at ``now + actuation_lead``.

        ``stamp`` / ``pose_t``: the instant (and base pose there) base goals are relative to;
        ``point_base``: the target in base_link at ``stamp`` (for the status errors).
        """
        t_exec = now + self.cfg.actuation_lead
        pose_exec = self.odometry.predict(t_exec)
        target_exec = to_frame(pose_exec, self.predictor.predict(t_exec))
        dt = 0.0 if self.last_cycle_time is None else now - self.last_cycle_time
        self.last_cycle_time = now
        v, w = self.odometry.twist
        c, s = math.cos(pose_exec[2]), math.sin(pose_exec[2])
        vo = self.predictor.velocity
        target_velocity = (c * vo[0] + s * vo[1], -s * vo[0] + c * vo[1], float(vo[2]))
        # Before the first wheel reading (the head's broadcaster heard first, a head without a
        # base, the odometry restarted by a re-homed head) the base is at rest at the origin.
        odometry_age = (0.0 if self.odometry.stamp is None
                        else max(0.0, t_exec - self.odometry.stamp))
        cmd = self.strategy.solve(target_exec, q, BaseState(
            self.mode, w, v, self.head_velocity, target_velocity, odometry_age,
            self.odometry.pose[2]), dt, self.last_point_stamp)
        out = CycleOutput()
        head = np.asarray(cmd.head, dtype=float)
        if head.shape != (6,) or not np.all(np.isfinite(head)):
            self._needs_reset = True
            return None, f'strategy {self.strategy_name!r} returned an invalid head command'
        clamped = self.model.clamp(head)
        if np.any(np.abs(clamped - head) > 1e-9):
            names = [n for n, a, b in zip(HEAD_JOINTS, head, clamped) if abs(a - b) > 1e-9]
            out.warnings.append(f'head command clamped to the joint ranges: {names}')
        out.head = clamped
        out.goal = self._gate(self._goal(stamp, pose_t, pose_exec, cmd.base_yaw,
                                         cmd.base_forward))
        self.level = cmd.level
        # Where the target was relative to the head: the search looks there first.
        bearing = math.atan2(target_exec[1], target_exec[0]) - float(q[0])
        below = 0.5 * (clamped[3] + clamped[5])
        self._target_side = (1.0 if bearing >= 0.0 else -1.0, 1.0 if below >= 0.0 else -1.0)
        self.last_head = clamped
        offsets = self.geom.offsets_from_joints(clamped, target_exec)
        if all(math.isfinite(v) for pair in offsets for v in pair):
            self.desired_offsets = {'left': offsets[0], 'right': offsets[1]}
        out.desired = dict(zip(HEAD_JOINTS, clamped))
        out.desired['base_yaw'] = float(cmd.base_yaw)
        out.desired['base_forward'] = float(cmd.base_forward)
        out.status = self._status(now, point_base, q, cmd)
        return out

    def _gate(self, goal, always_stop=False):
        """The goal to publish, or None: motion goals always; a zero (stop) goal once, when the
        base this controller moved should stop (or always with ``always_stop``).

        No repeats: goals are reliable (depth 10) and a zero goal resent after the stop would
        cancel a user's ``cmd_vel`` issued since (base_driver: the newest source wins).
        """
        if goal is None:
            return None
        if goal[1] != 0.0 or goal[2] != 0.0:
            self._base_moving = True
            return goal
        if self._base_moving or always_stop:
            self._base_moving = False
            return goal
        return None

    def _goal(self, stamp, pose_t, pose_exec, yaw, forward):
        """(stamp, yaw, forward) relative to base_link at ``stamp`` for the command's motion."""
        if yaw == 0.0 and forward == 0.0:
            self._heading_lock = None
            return (stamp, 0.0, 0.0)
        x0, y0, yaw0 = pose_t
        x1, y1, yaw1 = pose_exec
        c, s = math.cos(yaw0), math.sin(yaw0)
        ahead = c * (x1 - x0) + s * (y1 - y0)
        goal_yaw = (yaw1 - yaw0) + yaw
        goal_forward = ahead + forward if forward != 0.0 else 0.0
        if forward != 0.0:
            # While driving keep one heading in the odometry frame: a heading that wobbles
            # with the measurement would make the base brake and turn again.
            if self._heading_lock is None:
                self._heading_lock = yaw0 + goal_yaw
            goal_yaw = self._heading_lock - yaw0
        else:
            self._heading_lock = None
        return (stamp, goal_yaw, goal_forward)

    def on_pixel(self, side, stamp, u, v, now):
        """A target pixel (u, v) (px) of one camera at ``stamp``: look-and-move of both eyes.

        Acts only while target points are missing (``single_camera_delay``); returns a
        :class:`CycleOutput` when the eyes are commanded, None when the pixel is not needed,
        or ``(None, reason)`` when it is dropped.
        """
        if side not in ('left', 'right'):
            return None, f'unknown camera {side!r}'
        if not (math.isfinite(u) and math.isfinite(v)):
            return None, 'non-finite pixel'
        w, h = self.geom.size[side]
        if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
            return None, f'pixel ({u:.1f}, {v:.1f}) outside the {w} x {h} image'
        problem = self.stamp_problem(stamp, now)
        if problem:
            return None, problem
        other = 'right' if side == 'left' else 'left'
        self.last_pixel_stamp[side] = max(stamp, self.last_pixel_stamp.get(side, -math.inf))
        self.last_input_time = now
        self._search = None  # a camera sees the target: look-and-move takes over
        if self.mode == 'idle':
            return None
        # Only one camera sees the target: no point and no pixel of the other camera for a
        # while (a frame the perception skipped has no pixel from either camera).
        delay = self.cfg.single_camera_delay
        if (self.last_point_stamp is not None and stamp - self.last_point_stamp < delay
                or stamp - self.last_pixel_stamp.get(other, -math.inf) < delay):
            return None
        found = self.joints.lookup(stamp)
        if not found.ok:
            return None, f"no joint angles at the pixel's stamp: {found.message}"
        q_t = found.positions[:6]
        q_now = self.measured_head()
        (fx, fy), (ox, oy) = self.geom.f[side], self.geom.offset[side]
        cx = 0.5 * (w - 1) + ox
        cy = 0.5 * (h - 1) + oy
        gain = self.cfg.single_camera_gain
        # Steer the pixel to where the eye policy wants it (for the last known depth), not to
        # the centre: a symmetric pose keeps the target off-centre in each image.
        du0, dv0 = self.desired_offsets.get(side, (0.0, 0.0))
        # Paper angles: pan positive right (u grows), tilt positive down (v grows).
        d_pan = gain * (math.atan2(u - cx, fx) - math.atan2(du0 - ox, fx))
        d_tilt = gain * (math.atan2(v - cy, fy) - math.atan2(dv0 - oy, fy))
        hp, ht, lp, lt, rp, rt = self.geom.paper_from_joints(q_t)
        nhp, nht, *_ = self.geom.paper_from_joints(q_now)
        q_cmd = self.geom.joints_from_paper(nhp, nht, lp + d_pan, lt + d_tilt, rp + d_pan,
                                            rt + d_tilt)
        out = CycleOutput()
        out.head = self.model.clamp(q_cmd)
        self.last_head = out.head
        self.level = 'eyes'
        out.desired = dict(zip(HEAD_JOINTS, out.head))
        out.desired['base_yaw'] = 0.0
        out.desired['base_forward'] = 0.0
        if self.lost:
            out.goal = self._gate((stamp, 0.0, 0.0))
        self._needs_reset = True
        err = (abs(u - cx - du0 + ox), abs(v - cy - dv0 + oy), math.hypot(d_pan, d_tilt) / gain)
        self.last_errors = err
        out.status = self.base_status(now)
        out.status.update({'single_camera': side, 'error_u_px': err[0], 'error_v_px': err[1],
                           'error_rad': err[2]})
        return out

    def on_clock_jump(self, now, delta):
        """The node clock jumped by ``delta`` s (negative: back) to ``now`` (s).

        Everything kept by time belongs to the old timeline: the head's and wheels' readings,
        the odometry, the target's track and the newest stamps that later inputs must exceed
        (after a jump back they would drop every input until the clock passed them again). They
        start afresh. The watchdogs are re-armed on the new timeline: a target that was being
        tracked counts as seen now, so it is lost ``target_timeout`` after the jump unless
        points come; a search starts its quiet time again. The head holds where it is and a
        base this controller moved is stopped (its goals were relative to the old timeline's
        poses); returns that output, or None in ``idle``.
        """
        self.joints.clear()
        self.tracker = JointTracker(ALL_JOINTS)
        self.odometry.reset()
        self.predictor.reset()
        self.last_point_stamp = None
        self.last_pixel_stamp = {}
        self._restart_stamp = None
        self.last_cycle_time = None
        self._heading_lock = None
        self._needs_reset = True
        self._search = None
        self._started, self.last_input_time = now, None
        if not self.lost:
            self.last_point_time = now
        if self.mode == 'idle':
            return None
        out = CycleOutput(status=self.base_status(now))
        out.goal = self._gate((now, 0.0, 0.0))
        return out

    def check_timeout(self, now):
        """Called periodically: after ``target_timeout`` the base stops and the head holds."""
        if self.lost or self.mode == 'idle':
            return None
        if self.last_point_time is None or now - self.last_point_time < self.cfg.target_timeout:
            return None
        self.lost = True
        self.level = 'lost'
        self._needs_reset = True
        return self._hold(now, 'target lost')

    def _hold(self, now, why, always_stop=False):
        """Head held at the measured pose; a zero goal if the base should stop (``_gate``)."""
        out = CycleOutput(status=self.base_status(now))
        q = self.measured_head()
        if q is not None:
            out.head = self.model.clamp(q)
            self.last_head = out.head
            self._neck_hold = out.head[:2].copy()
        stamp = self.odometry.stamp if self.odometry.stamp is not None else now
        out.goal = self._gate((stamp, 0.0, 0.0), always_stop)
        self._heading_lock = None
        out.warnings.append(f'{why}: head holding' + (', base stopped' if out.goal else ''))
        return out

    def search_cycle(self, now):
        """Called periodically: while the target is lost, the search's commands.

        Starts once the target is lost (``target_timeout`` without a point, or none yet) and
        neither a point nor a pixel arrived for ``search_delay`` (counted from start-up: the
        first call with joint states). :class:`~gaze_controller.search.Search` then escalates
        from the eyes (the neck held where the loss left it) to the head and to the base (base
        goals, one per turn step), up to ``search_max_stage``, each stage first toward the side
        (left / right, then down / up) the target was last seen on relative to the head (left,
        then down, at start-up); the eyes always move conjugately (equal pans, equal tilts).
        Returns a :class:`CycleOutput` when a set-point moved or a goal is due, else None.
        """
        cfg = self.cfg
        if not cfg.search or self.mode == 'idle' or not self.lost:
            self._search = None
            return self._stop_search_turn(now)
        q = self.measured_head()
        if q is None:
            return None
        quiet_from = self._started
        if self.last_input_time is not None and quiet_from is not None:
            quiet_from = max(quiet_from, self.last_input_time)
        if quiet_from is None or now < quiet_from - 1.0:
            # Start-up, or the clock went back (a restart): the quiet time starts now.
            self._started, self.last_input_time = now, None
            self._search = None
            return None
        if now - quiet_from < cfg.search_delay:
            # A pixel ended the search (it stops a turning base unless it was dropped).
            return self._stop_search_turn(now)
        eyes = (0.5 * (q[2] + q[4]), 0.5 * (q[3] + q[5]))
        out = CycleOutput()
        if self._search is None:
            # A search restarted while the base still turns for the previous one: stop it.
            out = self._stop_search_turn(now) or out
            neck = self._neck_hold if self._neck_hold is not None else q[:2]
            self._search = Search(search_config(cfg), neck, eyes, self._target_side, now)
        heading = None if self.odometry.stamp is None else self.odometry.pose[2]
        cmd = self._search.update(now, (q[0], q[1], *eyes), heading, self.odometry.twist[1])
        neck_pan, neck_tilt, pan, tilt = cmd.head
        head = self.model.clamp(np.array([neck_pan, neck_tilt, pan, tilt, pan, tilt]))
        yaw = 0.0
        if cmd.base_heading is not None:
            yaw = cmd.base_heading - heading
            out.goal = self._gate((self.odometry.stamp, yaw, 0.0))
        if (not cmd.started and out.goal is None and self.last_head is not None
                and np.array_equal(head, self.last_head)):
            return None  # resting at a point: the command stands
        self.last_head = head
        self._needs_reset = True
        out.head = head
        out.desired = dict(zip(HEAD_JOINTS, head))
        out.desired['base_yaw'] = float(yaw)
        out.desired['base_forward'] = 0.0
        if cmd.started:
            out.warnings.append(self._stage_text(cmd.stage, now - quiet_from))
        return out

    def _stage_text(self, stage, quiet):
        """What a search stage that starts does (a log line)."""
        side = 'left' if self._search.side[0] > 0.0 else 'right'
        what = {'eyes': 'the eyes sweep, head and base hold',
                'head': 'the neck and the eyes sweep, the base holds',
                'base': f'the base turns on the spot toward the {side} in '
                        f'{math.degrees(self.cfg.search_base_step):.0f} deg steps'}[stage]
        return f'search {stage}: no target for {quiet:.1f} s, {what}'

    def _stop_search_turn(self, now):
        """A stop goal when the base still turns for a search that is no longer running
        (disabled, restarted, ended by a pixel that was then dropped), else None. While the
        target is lost nothing but the search moves the base, so a base this controller moved
        is turning for the search."""
        if not self.lost or self.mode == 'idle' or not self._base_moving:
            return None
        stamp = self.odometry.stamp if self.odometry.stamp is not None else now
        return CycleOutput(goal=self._gate((stamp, 0.0, 0.0)),
                           warnings=['search ended: base stopped'])

    # -- status ------------------------------------------------------------------------------

    def target_age(self, now):
        """Seconds since the newest target point's stamp (inf before the first)."""
        return math.inf if self.last_point_stamp is None else now - self.last_point_stamp

    def base_status(self, now):
        """Status values that do not need a target: mode, strategy, level (``search:<stage>``
        while searching), target age, ``target_lost``, ``searching``, ``search_stage`` (eyes,
        head, base or none), the joints missing (never heard or not heard for
        ``max_stamp_age``; "none")."""
        missing = self.joints_missing(now)
        stage = 'none' if self._search is None else self._search.stage
        return {'mode': self.mode, 'strategy': self.strategy_name,
                'eye_policy': str(self.params.get('eye_policy', 'symmetric')),
                'level': self.level if self._search is None else f'search:{stage}',
                'target_age': self.target_age(now),
                'target_lost': float(self.lost), 'searching': float(self._search is not None),
                'search_stage': stage,
                'joints_missing': ', '.join(f'{n} ({why})' for n, why in missing.items())
                or 'none'}

    def _status(self, now, point_base, q, cmd=None):
        """Errors of the target as the cameras see it now (model), and the command's state."""
        status = self.base_status(now)
        (dul, dvl), (dur, dvr) = self.geom.offsets_from_joints(q, point_base)
        if str(self.params.get('eye_policy', 'symmetric')) == 'symmetric':
            eu, ev = abs(dul + dur) / 2.0, abs(dvl + dvr) / 2.0
        else:
            eu, ev = max(abs(dul), abs(dur)), max(abs(dvl), abs(dvr))
        status['error_u_px'] = eu
        status['error_v_px'] = ev
        if cmd is not None:
            status['error_rad'] = float(np.max(np.abs(np.asarray(cmd.head) - q)))
            for key, value in cmd.diagnostics.items():
                status[key] = value
        self.last_errors = (eu, ev, status.get('error_rad', math.nan))
        return status
