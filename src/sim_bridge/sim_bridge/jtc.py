"""ROS 2 Jazzy's joint_trajectory_controller (ros2_controllers 4.x) behind its topic interface,
for a position command interface. No rclpy, no message types.

Reproduced: the validation of each ``~/joint_trajectory`` message (upstream's checks, order and
log text), the replacement of the running trajectory at the next update, the point before the
trajectory (the measured state, or the last command with ``interpolate_from_desired_state``),
zero stamps resolved at the first sample, the spline sampling (linear, cubic, quintic; the last
point output as it is), partial goals, the short way round for continuous joints, the hold at
activation and ``cmd_timeout``. Not emulated: the action interface, path and goal tolerances,
speed scaling, ruckig, the PID and ``open_loop_control`` of velocity and effort interfaces.
Times are seconds at the API and integer nanoseconds inside, as rclcpp compares them.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['JointTrajectoryController', 'JtcParams', 'Sample', 'TrajectoryMsg',
           'TrajectoryPoint']

_FLOAT_EPS = float(np.finfo(np.float32).eps)  # upstream's std::numeric_limits<float>::epsilon()
_FIELDS = ('positions', 'velocities', 'accelerations')


def _ns(seconds):
    """Seconds to integer nanoseconds; what cannot be one stays a float (nan, inf)."""
    value = float(seconds) * 1e9
    return round(value) if math.isfinite(value) else value


def _time(name, value, minimum=-math.inf):
    if not (math.isfinite(float(value)) and float(value) >= minimum):
        raise ValueError(f'{name} must be a finite time >= {minimum} (s), got {value!r}')
    return float(value)


@dataclass(frozen=True)
class JtcParams:
    """The JTC parameters that shape its topic interface, with Jazzy's defaults."""

    allow_partial_joints_goal: bool = False
    allow_nonzero_velocity_at_trajectory_end: bool = False
    interpolate_from_desired_state: bool = False
    cmd_timeout: float = 0.0  # s past the last point's time; 0 = off
    allow_integration_in_goal_trajectories: bool = False

    def __post_init__(self):
        if isinstance(self.cmd_timeout, bool) or not isinstance(self.cmd_timeout, (int, float)):
            raise ValueError(f'cmd_timeout must be a number (s), got {self.cmd_timeout!r}')
        _time('cmd_timeout', self.cmd_timeout, 0.0)


@dataclass(frozen=True)
class TrajectoryPoint:
    """trajectory_msgs/JointTrajectoryPoint (s, rad, rad/s, rad/s^2); () = field absent."""

    time_from_start: float
    positions: tuple = ()
    velocities: tuple = ()
    accelerations: tuple = ()
    effort: tuple = ()


@dataclass(frozen=True)
class TrajectoryMsg:
    """trajectory_msgs/JointTrajectory; ``stamp`` (s) 0.0 = start at the next update."""

    joint_names: tuple
    stamp: float = 0.0
    points: tuple = ()


@dataclass
class Sample:
    """One update's command in the controller's joint order (rad, rad/s, rad/s^2)."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    active: bool  # a received trajectory is being followed (False while holding)


class _State:
    """A point in controller order; ``None`` is an absent field."""

    __slots__ = ('p', 'v', 'a')

    def __init__(self, p, v=None, a=None):
        self.p, self.v, self.a = p, v, a

    def copy(self):
        return _State(*(None if x is None else x.copy() for x in (self.p, self.v, self.a)))


class _Trajectory:
    def __init__(self, start_ns, times_ns, points, is_hold=False):
        self.start_ns, self.times, self.points, self.is_hold = start_ns, times_ns, points, is_hold
        self.sampled, self.before_ns, self.before, self.last_idx = False, 0, None, 0

    def at(self, i):
        return self.start_ns + self.times[i]


def _deduce(traj, k):
    """Trajectory::deduce_from_derivatives for points 0..k in turn: positions (and velocities)
    integrated where a point has none (allow_integration_in_goal_trajectories)."""
    prev_ns, first = traj.before_ns, traj.before
    for i in range(k + 1):
        second, dt = traj.points[i], (traj.at(i) - prev_ns) * 1e-9
        if second.p is None:
            zero = np.zeros_like(first.p)
            first.v = zero.copy() if first.v is None else first.v
            if second.v is None:
                first.a = zero.copy() if first.a is None else first.a
                second.v = first.v + (first.a + second.a) * 0.5 * dt
            second.p = first.p + (first.v + second.v) * 0.5 * dt
        prev_ns, first = traj.at(i), second


def _interpolate(ta, a, tb, b, t):
    """Trajectory::interpolate_between_points, vectorised over joints (times in ns). The
    segment is never empty: times strictly increase, and the first segment is sampled only
    between the point before it and its end."""
    T, s = (tb - ta) * 1e-9, (t - ta) * 1e-9
    has_v, has_a = a.v is not None and b.v is not None, a.a is not None and b.a is not None
    if not 0.0 <= s <= T:  # clamped to the segment, and linear there
        s, has_v, has_a = min(max(s, 0.0), T), False, False
    zero = np.zeros_like(a.p)
    if not has_v and not has_a:
        c = [a.p, (b.p - a.p) / T]
    elif not has_a:
        c = [a.p, a.v, (-3.0 * a.p + 3.0 * b.p - 2.0 * a.v * T - b.v * T) / T**2,
             (2.0 * a.p - 2.0 * b.p + a.v * T + b.v * T) / T**3]
    elif has_v:
        dp, aa, ba = b.p - a.p, a.a * T**2, b.a * T**2
        c = [a.p, a.v, 0.5 * a.a,
             (20.0 * dp - 3.0 * aa + ba - 12.0 * a.v * T - 8.0 * b.v * T) / (2.0 * T**3),
             (-30.0 * dp + 3.0 * aa - 2.0 * ba + 16.0 * a.v * T + 14.0 * b.v * T) / (2.0 * T**4),
             (12.0 * dp - aa + ba - 6.0 * a.v * T - 6.0 * b.v * T) / (2.0 * T**5)]
    else:  # accelerations without velocities: upstream has no branch for it, outputs zeros
        return _State(zero, zero.copy(), zero.copy())
    return _State(sum(ck * s**k for k, ck in enumerate(c)) + zero,
                  sum(k * ck * s**(k - 1) for k, ck in enumerate(c) if k) + zero,
                  sum(k * (k - 1) * ck * s**(k - 2) for k, ck in enumerate(c) if k > 1) + zero)


def _sample(traj, t, monotonic=True):
    """Trajectory::sample at ``t`` (ns): (state, past the last point), or None before the point
    before the trajectory."""
    if t < traj.before_ns:
        return None
    pts = traj.points
    if t < traj.at(0):
        _deduce(traj, 0)
        return _interpolate(traj.before_ns, traj.before, traj.at(0), pts[0], t), False
    for i in range(traj.last_idx, len(pts) - 1):
        if traj.at(i) <= t < traj.at(i + 1):
            _deduce(traj, i + 1)
            traj.last_idx = i if monotonic else traj.last_idx
            return _interpolate(traj.at(i), pts[i], traj.at(i + 1), pts[i + 1], t), False
    traj.last_idx = len(pts) - 1
    _deduce(traj, traj.last_idx)
    last, zero = pts[-1], np.zeros_like(pts[-1].p)
    return _State(last.p.copy(), zero if last.v is None else last.v.copy(),
                  zero.copy() if last.a is None else last.a.copy()), True


class JointTrajectoryController:
    """One JTC with a position command interface, updated from the caller's loop.

    Parameters
    ----------
    joints : sequence of str
        The controller's joints, in its order (the order of every array here).
    params : JtcParams
    has_velocity_state : bool
        Whether the hardware has a velocity state interface. Without one the measured state
        has no velocities, so the segment from it to the first point is linear.
    name : str
        For the caller's logs.
    update_period : float
        The controller manager's period (s). Jazzy (since 4.17.0) writes the sample at
        ``now + update_period``, the instant the command is for; 0 samples at ``now``.
    angle_wraparound : sequence of bool, optional
        Joints the URDF declares continuous: the first segment takes the short way round.
    """

    def __init__(self, joints, params=JtcParams(), has_velocity_state=True,
                 name='joint_trajectory_controller', update_period=0.0, angle_wraparound=None):
        self.joints = tuple(str(j) for j in joints)
        self._n, self._index = len(self.joints), {j: i for i, j in enumerate(self.joints)}
        if not self._n or len(self._index) != self._n:
            raise ValueError(f'joints must be distinct names, got {joints!r}')
        if not isinstance(params, JtcParams):
            raise ValueError(f'params must be a JtcParams, got {params!r}')
        wrap = [False] * self._n if angle_wraparound is None else list(angle_wraparound)
        if len(wrap) != self._n:
            raise ValueError(f'angle_wraparound needs one flag per joint, got {wrap!r}')
        self.params, self.name, self.has_velocity_state = params, str(name), has_velocity_state
        self._period_ns = _ns(_time('update_period', update_period, 0.0))
        self._wrap = np.asarray(wrap, dtype=bool)
        self.accepted, self.rejected, self.rejections = 0, 0, {}
        self.last_rejection = self.last_rejection_kind = self.last_time_left = None
        self.timed_out, self.last_timeout = 0, None  # cmd_timeout aborts: count, time (s)
        self._traj = self._pending = self._last_cmd = self._output = None
        self._last_cmd_ns, self._holding = 0, True

    def validate(self, msg, now):
        """None if ``msg`` is valid at controller time ``now`` (s), else the reason."""
        found = self._check(msg, _time('now', now))
        return None if found is None else found[1]

    def receive(self, msg, now):
        """The topic callback at ``now`` (s): if valid, ``msg`` becomes pending and replaces
        the running trajectory at the next ``update``. Returns the rejection reason or None."""
        found = self._check(msg, _time('now', now))
        if found is not None:
            self.last_rejection_kind, self.last_rejection = found
            self.rejected += 1
            self.rejections[found[0]] = self.rejections.get(found[0], 0) + 1
            return found[1]
        self._pending, self._holding = msg, False
        self.accepted += 1
        end = (_ns(msg.stamp) or _ns(now)) + _ns(msg.points[-1].time_from_start)
        self.last_time_left = (end - _ns(now)) * 1e-9
        return None

    def _check(self, msg, now):
        """(kind, reason) of the first failed check; upstream's validate_trajectory_msg first,
        with its wording."""
        names, points, p = tuple(msg.joint_names), tuple(msg.points), self.params
        if not p.allow_partial_joints_goal and len(names) != self._n:
            return 'joint_mismatch', "Joints on incoming trajectory don't match the controller " \
                'joints.'
        if not names:
            return 'empty_names', 'Empty joint names on incoming trajectory.'
        if not points:
            return 'empty_trajectory', 'Empty trajectory received.'
        for name in names:
            if name not in self._index:
                return 'unknown_joint', f"Incoming joint {name} doesn't match the controller's " \
                    'joints.'
        if not p.allow_nonzero_velocity_at_trajectory_end:
            for name, v in zip(names, points[-1].velocities):  # extra values: size check below
                if abs(v) > _FLOAT_EPS:
                    return 'nonzero_end_velocity', 'Velocity of last trajectory point of joint ' \
                        '%s is not zero: %.15f' % (name, v)
        # Since 4.9.0 (#1090) the end is the stamp plus the LAST point's time_from_start
        # (before, every point's was summed); an end equal to now is still accepted.
        stamp = _ns(msg.stamp)
        end = stamp + _ns(points[-1].time_from_start)
        if stamp != 0 and end < _ns(now):
            return 'ends_in_the_past', 'Received trajectory with non-zero start time (%f) that ' \
                'ends in the past (%f)' % (stamp * 1e-9, end * 1e-9)
        n, previous = len(names), 0
        for i, pt in enumerate(points):
            t = _ns(pt.time_from_start)
            if i > 0 and t <= previous:
                return 'time_not_increasing', 'Time between points %d and %d is not strictly ' \
                    'increasing, it is %f and %f respectively' % (i - 1, i, previous * 1e-9,
                                                                  t * 1e-9)
            previous, values = t, [getattr(pt, f) for f in _FIELDS]
            if p.allow_integration_in_goal_trajectories and not any(values):
                return 'empty_point', 'The given trajectory has no position, velocity, or ' \
                    'acceleration points.'
            for k, (field, v) in enumerate(zip(_FIELDS, values)):
                optional = k > 0 or p.allow_integration_in_goal_trajectories
                if len(v) != n and not (optional and not v):
                    return 'size_mismatch', 'Mismatch between joint_names size (%d) and %s ' \
                        '(%d) at point #%d.' % (n, field, len(v), i)
            if pt.effort:
                return 'effort', 'Trajectories with effort fields are only supported for ' \
                    "controllers using the 'effort' command interface."
        # Beyond upstream: this suite drops duplicated names and non-finite commands.
        if len(set(names)) != n:
            twice = ', '.join(sorted({j for j in names if names.count(j) > 1}))
            return 'duplicate_joint', f'Duplicated joint names on incoming trajectory: {twice}.'
        if not math.isfinite(msg.stamp):
            return 'non_finite', f'Non-finite header stamp ({msg.stamp}).'
        for i, pt in enumerate(points):
            if not math.isfinite(pt.time_from_start):
                return 'non_finite', f'Non-finite time_from_start at point #{i}.'
            if pt.time_from_start < 0.0:
                return 'negative_time', f'Negative time_from_start ' \
                    f'({pt.time_from_start:f}) at point #{i}.'
            for field in _FIELDS:
                v = np.asarray(getattr(pt, field), dtype=float)
                bad = np.flatnonzero(~np.isfinite(v))
                if bad.size:
                    return 'non_finite', f'Non-finite {field} at point #{i} (joint ' \
                        f'{names[bad[0]]}: {v[bad[0]]}).'
        return None

    def update(self, now, measured_positions, measured_velocities=None):
        """The controller's update at ``now`` (s) with the measured state (controller order;
        velocities are needed, and used, only with a velocity state interface)."""
        t = _ns(_time('now', now))
        measured = _State(self._vector(measured_positions))
        if self.has_velocity_state:
            if measured_velocities is None:
                raise ValueError(f'{self.name} has a velocity state: measured_velocities needed')
            measured.v = self._vector(measured_velocities)
        if self._last_cmd is None:  # on_activate: hold the measured position
            self._last_cmd, self._traj = measured.copy(), self._hold_trajectory(measured.p)
        if self._pending is not None:
            pending, self._pending = self._pending, None
            self._traj = pending if isinstance(pending, _Trajectory) else self._prepare(pending)
        traj = self._traj
        if not traj.sampled:
            traj.sampled, traj.start_ns = True, traj.start_ns or t
            traj.before_ns, traj.before = t, measured.copy()
            if self.params.interpolate_from_desired_state:  # last command, at its time if any
                traj.before = self._last_cmd.copy()
                if abs(self._last_cmd_ns) * 1e-9 >= _FLOAT_EPS:
                    traj.before_ns = self._last_cmd_ns
            self._wraparound(traj.before, traj.points[0])
        if self._period_ns:  # the desired state at now moves the segment search on
            _sample(traj, t)
        found = _sample(traj, t + self._period_ns, monotonic=not self._period_ns)
        if found is None:  # nothing written: the command interfaces keep the last command
            return self._output
        state, past_end = found
        # cmd_timeout counts from the last point's time (upstream), not from the reception.
        if (past_end and not self._holding and self.params.cmd_timeout > 0.0
                and t - traj.at(-1) > _ns(self.params.cmd_timeout)):
            self._pending, self._holding = self._hold_trajectory(measured.p), True
            self.timed_out, self.last_timeout = self.timed_out + 1, t * 1e-9
        self._last_cmd, self._last_cmd_ns = state, t
        self._output = Sample(state.p.copy(), state.v.copy(), state.a.copy(), not self._holding)
        return self._output

    def hold(self, positions):
        """Drop any running or pending trajectory; hold ``positions`` (rad) from the next
        update on."""
        self._pending, self._holding = None, True
        self._traj = self._hold_trajectory(self._vector(positions))

    def reset(self, positions):
        """A re-activation holding ``positions`` (rad): ``hold``, and the last command
        forgotten (a simulator reset)."""
        p = self._vector(positions)
        self._last_cmd = _State(p.copy(), np.zeros(self._n) if self.has_velocity_state else None)
        self._last_cmd_ns = 0
        self.hold(p)

    def time_left(self, now):
        """Seconds from ``now`` to the running trajectory's last point (negative once past
        it); None while holding or before the running trajectory's first update."""
        traj = self._traj
        if traj is None or self._holding or traj.is_hold or not traj.sampled:
            return None
        return (traj.at(-1) - _ns(_time('now', now))) * 1e-9

    def _vector(self, values):
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (self._n,):
            raise ValueError(f'{self.name} needs {self._n} values {self.joints}, got {values!r}')
        return v.copy()

    def _hold_trajectory(self, positions):
        """set_hold_position: one point, positions only, due at once."""
        return _Trajectory(0, [0], [_State(positions.copy())], is_hold=True)

    def _prepare(self, msg):
        """fill_partial_goal and sort_to_local_joint_order: arrays in controller order, a joint
        a partial goal leaves out at its last commanded position, at rest."""
        idx, zeros = [self._index[j] for j in msg.joint_names], np.zeros(self._n)

        def field(values, fill):
            if not values:
                return None
            out = np.array(fill, dtype=float)
            out[idx] = np.asarray(values, dtype=float)
            return out

        points = [_State(field(pt.positions, self._last_cmd.p), field(pt.velocities, zeros),
                         field(pt.accelerations, zeros)) for pt in msg.points]
        return _Trajectory(_ns(msg.stamp), [_ns(pt.time_from_start) for pt in msg.points],
                           points)

    def _wraparound(self, before, first):
        """wraparound_joint: a continuous joint's start moved by whole turns to the short way."""
        if not self._wrap.any() or first.p is None:
            return
        d = np.fmod(first.p - before.p + math.pi, 2.0 * math.pi)
        d = np.where(d <= 0.0, d + math.pi, d - math.pi)  # angles::shortest_angular_distance
        tie = np.abs(np.abs(d) - math.pi) < 1e-9
        d = np.where(tie, np.where(first.p > before.p, np.abs(d), -np.abs(d)), d)
        before.p = np.where(self._wrap, first.p - d, before.p)
