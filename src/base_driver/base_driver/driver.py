"""The base driver's logic: goals and cmd_vel in, wheel set-points and odometry out. No rclpy.

:class:`BaseDriverCore` holds everything the node does between its topics, with times as
plain seconds of the node's clock, so it runs (and is tested) without ROS.

Goal semantics (``base_driver/goal``, geometry_msgs/PoseStamped)
---------------------------------------------------------------
* The pose is the desired motion of the base relative to where ``base_link`` was at the
  message's stamp: ``yaw`` = rotation about z taken from the quaternion, ``distance`` =
  ``pose.position.x`` (m, negative drives backward). Rotate first, then drive.
* ``header.frame_id`` must be the ``base_frame`` parameter (``base_link``); an empty frame is
  rejected like any other (a goal in an unstated frame cannot be trusted).
* It is resolved against the odometry *at the stamp* (interpolated in a short history) into an
  absolute target in ``odom``: heading theta_s + yaw (unwrapped, so the sign of ``yaw`` says
  which way to turn, also beyond +-pi) and position p_s + distance * (cos, sin)(heading). A
  controller that resends an updated goal every cycle therefore names the same target each
  time: nothing is counted twice.
* A target within ``goal_yaw_deadband`` and ``goal_distance_deadband`` of the running target
  (or, when idle, of where the base holds) is ignored, so resent goals and measurement noise
  neither replan nor make the base chatter. A larger change replaces the running goal; the
  profile continues from the current velocity (no jump, no stop in between unless the heading
  must change while driving: then the base brakes, turns and drives on).
* Tracking: turn-only goals (``|distance|`` within ``goal_distance_deadband``) resent as a
  stream whose resolved headings advance steadily (a line within ``goal_rate_tolerance`` over
  ``goal_rate_window``, at least 0.01 rad/s and at most half of ``max_yaw_rate``) are a moving
  heading: the base turns at that rate onto the line instead of landing on each goal and
  starting again, which would make it chatter. A gap shorter than ``goal_stream_timeout``
  (a sender that stalled) keeps the line as long as the goals around it lie on it, though they
  are too few for a line of their own. When the stream stops for
  ``goal_stream_timeout`` the base brakes at ``yaw_acceleration`` and stays where it stops
  (beyond the last goal by up to rate x (timeout + latency), never turning back). A goal with
  a distance, a jump, or a heading at rest ends tracking at once.
* Yaw and distance both zero (within :data:`ZERO_GOAL`) means stop: brake at
  ``stop_deceleration`` along the current path and hold where the base comes to rest.
* Rejected with a reason, changing nothing: non-finite values, ``|distance|`` above
  ``max_goal_distance``, a lateral or vertical offset (``|y|`` or ``|z|``) above
  ``goal_lateral_tolerance`` (a differential drive cannot move sideways), a quaternion whose
  norm differs from 1 by more than ``quaternion_norm_tolerance`` or which tilts the z axis by
  more than ``goal_tilt_tolerance``, a zero stamp, a stamp more than ``goal_max_age`` in the past
  or ``max_future_stamp`` in the future, a stamp before the odometry history, and any goal while
  there is no fresh ``joint_states``.

cmd_vel: the newest source wins. A valid cmd_vel cancels a goal and the base ramps to the
commanded twist within the acceleration limits; a goal cancels velocity mode. A command is
obeyed for ``cmd_vel_timeout`` at most, counted from when it arrived (or from its stamp, for
TwistStamped). With ``stop_by_cmd_vel_timeout`` (the default) the base is at rest by then: it
brakes at ``stop_deceleration`` from the instant that leaves just the time the stop takes
(speed / deceleration; 0.13 s from 0.5 m/s on the reference robot), so a stream of commands
must come faster than ``cmd_vel_timeout`` minus that (a later one is obeyed, with a warning, from
wherever the braking got). Without it the braking starts at ``cmd_vel_timeout``, as ros2_control's
diff_drive_controller does, and the base rolls on for the stop's time and distance.

Wheel trajectories: each tick sends one message that runs on to a stop, stamped with the tick's
instant. Its points are the commanded motion (positions and rates of the motion profile): the
commanded state at the tick (time_from_start 0), then every ``command_period`` for
``trajectory_horizon``, then the stop that would follow if no newer message came: both wheels
braking in proportion, the faster rim at ``stop_deceleration``, sampled every
:data:`BRAKE_SAMPLE` s at most, down to a last point at rest (rates exactly 0). A
joint_trajectory_controller takes it under Jazzy's defaults (the last point at rest) and,
should the driver die, the base comes to rest where the last message ends (0.25 m after it at
1 m/s with the reference limits). The message reaches the controller after its stamp, so the
point at 0 is already due then: the controller follows the points from there instead of
interpolating from the measured state to a point a period away, which turns the noise of the
measured state into a ripple of the wheel speed. A motion that comes to rest within the horizon
holds there to a last point :data:`REST_HOLD` s after the stamp, so that the message is still
taken when it comes late (a controller rejects one that ends in the past). The point one
``command_period`` on (the set-points) is where the motion puts the wheels then, with the rates
of that instant. What happens within the horizon is foreseen as far as it is known: the motion
of the current mode, and a cmd_vel timeout falling in it (the base then brakes inside the
horizon already). An input that changes the mode takes effect at its arrival (the old mode runs
until then). A stop that nothing foresaw (a stop goal, stale joint_states) may come to rest
short of the set-points already sent; the wheels then rest there instead, so a controller that
follows the stream never turns back.

Following: every tick compares the newest wheel reading with what the trajectories sent had
the wheels do at its instant (so the reading's age does not matter). When they differ by more
than ``max_following_error`` (wheels blocked, a controller that stalled or dropped messages)
the plan is re-anchored at the measured wheels (the reading extrapolated to the tick with its
rates) and their measured speed, with a warning: it never runs on ahead of the wheels to a
position they would later lurch to. A goal continues from there within the acceleration
limits. Once the error has stayed within half the tolerance for :data:`FOLLOWING_RECOVERY` s,
an info says that the wheels follow again. A tick that comes after the last trajectory's
planned motion has run out (the driver was held up) goes on from where that trajectory's
braking tail has the wheels then, with a warning.

Watchdog: when the newest ``joint_states`` stamp is older than ``joint_state_timeout`` the
set-points brake to rest and hold, goals and cmd_vel are refused until readings are fresh.
"""

from collections import deque
from dataclasses import dataclass, field
import math

from head_kinematics.stamps import stamp_problem

from .odometry import arc_step, Odometry, yaw_from_quaternion
from .profile import (clamp_twist, RateEstimator, rotate_then_drive_step, Step, stop_step,
                      stop_time,
                      velocity_step)

__all__ = [
    'ZERO_GOAL',
    'BRAKE_SAMPLE',
    'REST_HOLD',
    'FOLLOWING_RECOVERY',
    'IDLE',
    'GOAL',
    'VELOCITY',
    'STOP',
    'DriverSettings',
    'TickOutput',
    'parse_goal',
    'BaseDriverCore',
]

#: |yaw| (rad) and |distance| (m) at or below which a goal means "stop here".
ZERO_GOAL = 1e-6
#: Modes of the commanded motion.
IDLE, GOAL, VELOCITY, STOP = 'idle', 'goal', 'velocity', 'stop'
# Slower heading changes (rad/s) are not tracked as motion: the deadband handles them.
_MIN_TRACKED_RATE = 0.01
# A wheel reading this far (rad) beyond what the wheels can turn since the last one is a
# reset of the encoders, not motion.
_WHEEL_JUMP = 0.2
# The node clock jumping back by more than this (s) means the clock restarted (a simulator
# reset): odometry and set-points start over from the next joint_states.
_CLOCK_RESTART = 1.0
#: Longest interval (s) between the points of a trajectory's braking tail. Braking at a
#: constant deceleration is a parabola, which a controller's cubic between points with
#: velocities reproduces exactly: the points only bound what an interpolator without
#: velocities would cut short.
BRAKE_SAMPLE = 0.1
#: s after its stamp to which a trajectory at rest by then holds its last point: however late
#: it comes until then, a controller takes it (one that ends in the past is rejected), and at
#: rest there is nothing a late message could get wrong.
REST_HOLD = 0.5
# Shortest braking tail (s): a stop from a creeping speed still takes a time that survives the
# message's nanosecond durations, braking more gently than stop_deceleration.
_MIN_BRAKE_TIME = 1e-3
#: s the following error must stay within half of ``max_following_error`` before the wheels
#: count as following again.
FOLLOWING_RECOVERY = 0.5


@dataclass(frozen=True)
class DriverSettings:
    """Everything but the geometry and the speed limits; times in s, distances in m."""

    base_frame: str = 'base_link'
    cmd_vel_timeout: float = 0.5
    #: True: at rest ``cmd_vel_timeout`` after the last cmd_vel; False: braking starts then.
    stop_by_cmd_vel_timeout: bool = True
    joint_state_timeout: float = 0.5
    max_goal_distance: float = 5.0
    goal_max_age: float = 1.0
    max_future_stamp: float = 0.1
    goal_yaw_deadband: float = 0.002
    goal_distance_deadband: float = 0.002
    goal_lateral_tolerance: float = 0.01
    goal_tilt_tolerance: float = 0.01
    quaternion_norm_tolerance: float = 1e-3
    #: Tracking a moving heading (turn-only goals resent as a stream): the samples of the
    #: last ``goal_rate_window`` s must lie on a line within ``goal_rate_tolerance`` (rad RMS),
    #: and the stream counts as ended after ``goal_stream_timeout`` s without a goal.
    goal_rate_window: float = 0.3
    goal_rate_tolerance: float = 0.005
    goal_stream_timeout: float = 0.3
    #: Longest gap (s) between control ticks integrated at once (a stalled process must not
    #: make the set-points leap).
    max_tick: float = 0.1
    #: The control period (s): the first point of each trajectory is this far ahead, the
    #: points of the planned motion this far apart.
    command_period: float = 0.02
    #: s of planned motion in each trajectory before its braking tail.
    trajectory_horizon: float = 0.1
    #: rad between the commanded and the measured wheel angles above which the plan is
    #: re-anchored at the measured wheels. Under a trajectory controller that starts each
    #: message from the measured state, wheels at their acceleration limit and up to 60 ms of
    #: delivery latency, the error stays within 0.005 rad, 0.05 rad in a stop that nothing
    #: foresaw (the controller hears of it a delivery later); a wheel reading 0.2 rad beyond
    #: what the wheels can turn is an encoder reset.
    max_following_error: float = 0.15


@dataclass
class TickOutput:
    """What one control tick commands.

    ``points``: the wheel trajectory, ``[(time_from_start s, (left, right) rad, (left, right)
    rad/s), ...]``, absolute wheel angles due at the tick's instant + time_from_start, times
    strictly increasing from 0 (the commanded state at the tick) and ``command_period`` (the
    next point), the last point at rest (both rates 0.0). ``setpoints`` and ``rates`` are the
    point ``command_period`` after the tick. ``events``: ``(level, text)`` pairs worth logging
    (level 'info' or 'warn')."""

    setpoints: tuple
    rates: tuple
    events: list = field(default_factory=list)
    points: list = field(default_factory=list)


def _sample(knots, t):
    """``(positions, velocities)`` at ``t`` (s) of ``knots`` ``[(time s, positions,
    velocities), ...]`` as a trajectory controller samples points with velocities: the cubic
    between the knots around ``t``, the first before them, the last after them."""
    if t <= knots[0][0]:
        return knots[0][1], knots[0][2]
    for (t0, p0, v0), (t1, p1, v1) in zip(knots, knots[1:]):
        if t < t1:
            h = t1 - t0
            u = (t - t0) / h
            u2, u3 = u * u, u * u * u
            pos = tuple((2 * u3 - 3 * u2 + 1) * a + (u3 - 2 * u2 + u) * h * va +
                        (-2 * u3 + 3 * u2) * b + (u3 - u2) * h * vb
                        for a, va, b, vb in zip(p0, v0, p1, v1))
            vel = tuple(((6 * u2 - 6 * u) * a + (-6 * u2 + 6 * u) * b) / h +
                        (3 * u2 - 4 * u + 1) * va + (3 * u2 - 2 * u) * vb
                        for a, va, b, vb in zip(p0, v0, p1, v1))
            return pos, vel
    return knots[-1][1], knots[-1][2]


def parse_goal(frame_id, position, orientation, settings):
    """``(yaw, distance)`` (rad, m) of a base goal; ``ValueError`` says why it is refused.

    ``position`` is (x, y, z) m, ``orientation`` the quaternion (x, y, z, w); see the module
    docstring for the rules.
    """
    values = [float(v) for v in position] + [float(v) for v in orientation]
    if not all(math.isfinite(v) for v in values):
        raise ValueError('non-finite value in the goal pose')
    if frame_id != settings.base_frame:
        raise ValueError(f'frame_id {frame_id!r} is not {settings.base_frame!r}')
    x, y, z, qx, qy, qz, qw = values
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > settings.quaternion_norm_tolerance:
        raise ValueError(f'quaternion norm {norm:.6g} is not 1')
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    # Angle between the goal's z axis and the floor normal: a base turns about z only.
    tilt = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
    if tilt > settings.goal_tilt_tolerance:
        raise ValueError(f'orientation tilts {tilt:.4g} rad off the z axis (limit '
                         f'{settings.goal_tilt_tolerance:.4g} rad)')
    if max(abs(y), abs(z)) > settings.goal_lateral_tolerance:
        raise ValueError(f'offset y = {y:.4g} m, z = {z:.4g} m: the base moves only along x '
                         f'(limit {settings.goal_lateral_tolerance:.4g} m)')
    if abs(x) > settings.max_goal_distance:
        raise ValueError(f'distance {x:.4g} m beyond max_goal_distance '
                         f'{settings.max_goal_distance:.4g} m')
    return yaw_from_quaternion(qx, qy, qz, qw), x


class BaseDriverCore:
    """Goals and cmd_vel to absolute wheel set-points; wheel readings to odometry.

    Parameters
    ----------
    drive : DiffDrive
    limits : MotionLimits
        Checked against the wheels by the caller (:func:`diff_drive.check_limits`).
    wheel_max_velocity : float
        rad/s; cmd_vel is scaled down (same curvature) to stay within it.
    settings : DriverSettings
    wheel_variance_per_metre, wheel_velocity_stddev : float
        The odometry's noise model (see :mod:`base_driver.odometry`).

    All methods take ``now``: the node clock, s.
    """

    def __init__(self, drive, limits, wheel_max_velocity, settings=DriverSettings(),
                 wheel_variance_per_metre=1e-4, wheel_velocity_stddev=0.05):
        self.drive = drive
        self.limits = limits
        self.wheel_max_velocity = float(wheel_max_velocity)
        self.settings = settings
        self.odometry = Odometry(drive, wheel_variance_per_metre, wheel_velocity_stddev,
                                 history_duration=settings.goal_max_age + 0.5)
        self.heading_tracker = RateEstimator(
            settings.goal_rate_window, settings.goal_stream_timeout,
            settings.goal_rate_tolerance, min_rate=_MIN_TRACKED_RATE,
            max_rate=0.5 * limits.yaw_rate)
        self._latest_now = None
        self._restart()

    def _restart(self):
        self.odometry.reset()
        #: Absolute wheel set-points (rad), None until the first joint_states.
        self.setpoints = None
        self.linear = 0.0
        self.angular = 0.0
        #: Commanded pose (x, y, theta) in odom: where the set-points lead.
        self.reference = None
        self.mode = IDLE
        #: Goal target (theta, x, y) in odom while mode is GOAL.
        self.target = None
        self.velocity_target = (0.0, 0.0)
        self.last_cmd_time = None
        #: Deadline (s) of the cmd_vel whose silence the base is braking for, else None.
        self._silence_deadline = None
        self.stale = False
        self._last_tick = None
        #: The set-points of the last tick (where the wheels are to be a period later).
        self._published = None
        #: Time (s) the last published set-points are due at.
        self._published_due = None
        #: Time (s) the last published trajectory's planned motion ends and its braking tail
        #: begins, None if it had none (it came to rest within the horizon).
        self._published_tail = None
        #: The trajectories sent lately, ``(tick time s, knots)``, the knots ``[(s after the
        #: tick, wheel angles, wheel rates), ...]`` from the commanded state at the tick: what
        #: they had the wheels do at any instant since.
        self._sent = deque()
        #: While a stop that came unforeseen brakes: ``(set-points, directions)``, the wheels'
        #: last published set-points and their directions of motion then; the stop's
        #: set-points never go back past them.
        self._stop_floor = None
        #: Until when (s) an unforeseen stop coasts before it brakes, or None.
        self._coast_until = None
        #: (rate rad/s, heading rad, at time s) of the moving goal heading being followed,
        #: None if not tracking.
        self.tracking = None
        self.heading_tracker.clear()
        #: ``(level, text)`` worth logging, collected between ticks and returned by the next.
        self.events = []
        #: (left, right) rad: commanded minus measured wheel angles at the instant of the
        #: newest reading, as the last check found them (before any re-anchoring); None until
        #: checked.
        self.following_error = None
        #: True from a re-anchoring until the wheels follow again.
        self.following_fault = False
        # Since when (s) the error has stayed within half the tolerance during a fault.
        self._following_since = None

    # -- inputs ------------------------------------------------------------------------------

    def _clock(self, now):
        if self._latest_now is not None and now < self._latest_now - _CLOCK_RESTART:
            self._restart()
            self._latest_now = now
            return True
        self._latest_now = now if self._latest_now is None else max(self._latest_now, now)
        return False

    def on_clock_jump(self, now, delta):
        """The node clock jumped by ``delta`` s (negative: back) to ``now`` (s).

        Back: every time the core holds (the readings', the last cmd_vel's, the trajectories
        sent) lies in the new timeline's future, where no watchdog would ever fire. Odometry
        and the set-points start over from the next joint_states, with the base held, as at
        start-up. Forward: the goal or cmd_vel being obeyed is older than ``goal_max_age`` /
        its timeout on the new timeline, and would be refused if it came now: the motion stops
        as an unforeseen stop (whether fresh readings or the next tick come first), and a new
        goal or cmd_vel drives again. Odometry goes on.
        """
        if delta < 0.0:
            self._restart()
        elif self.mode in (GOAL, VELOCITY):
            self._stop_unforeseen()
        self._latest_now = now

    def on_joint_state(self, now, stamp, left, right, rate_left=math.nan, rate_right=math.nan):
        """Feed a wheel reading (angles rad, rates rad/s, measured at ``stamp`` s).

        Returns None when used, else the reason it was dropped.
        """
        self._clock(now)
        s = self.settings
        problem = stamp_problem(stamp, now, s.joint_state_timeout, s.max_future_stamp,
                                'joint_state_timeout')
        if problem:
            return problem
        if not all(math.isfinite(v) for v in (left, right)):
            return 'non-finite wheel position'
        if self.odometry.initialized and stamp > self.odometry.stamp:
            jump = max(abs(left - self.odometry.wheels[0]), abs(right - self.odometry.wheels[1]))
            possible = 2.0 * self.wheel_max_velocity * (stamp - self.odometry.stamp)
            if jump > possible + _WHEEL_JUMP:
                # No wheel turns that fast: the encoders were reset (or the robot put
                # elsewhere, as a simulator reset does). Odometry keeps its pose; the wheels are
                # held where they now are instead of being driven back to the old angles.
                self.odometry.rebase(stamp, left, right)
                self.setpoints = self.odometry.wheels
                self._published = self._stop_floor = self._published_tail = None
                self._sent.clear()
                self.linear = self.angular = 0.0
                self._cancel(IDLE)
                self.events.append(('warn', f'wheel angles jumped by {jump:.3f} rad: holding '
                                            'the wheels where they are now'))
                return None
        try:
            self.odometry.update(stamp, left, right, rate_left, rate_right)
        except ValueError as exc:
            return str(exc)
        if self.setpoints is None:
            # Hold the wheels where they are: the first command must not move the base.
            self.setpoints = self.odometry.wheels
            self.reference = self.odometry.pose
        return None

    def _refusal(self, now):
        if self.setpoints is None:
            return 'no joint_states yet'
        if self._is_stale(now):
            return 'joint_states stale'
        return None

    def _is_stale(self, now):
        age = now - self.odometry.stamp
        return age > self.settings.joint_state_timeout or age < -self.settings.max_future_stamp

    def on_goal(self, now, stamp, yaw, distance):
        """A parsed goal (see :func:`parse_goal`) stamped ``stamp`` (s).

        Returns ``(accepted, text)``: the reason when refused, else 'stop', 'unchanged' (within
        the deadband of the running target) or 'new'.
        """
        self._clock(now)
        s = self.settings
        refusal = self._refusal(now)
        if refusal:
            return False, refusal
        problem = stamp_problem(stamp, now, s.goal_max_age, s.max_future_stamp, 'goal_max_age')
        if problem:
            return False, problem
        at_stamp = self.odometry.pose_at(stamp)
        if at_stamp is None:
            return False, 'stamp before the odometry history'
        if abs(yaw) <= ZERO_GOAL and abs(distance) <= ZERO_GOAL:
            self._integrate(now)
            self._stop_unforeseen()
            return True, 'stop'
        x, y, theta = at_stamp
        heading = theta + yaw
        target = (heading, x + distance * math.cos(heading), y + distance * math.sin(heading))
        turn_only = abs(distance) <= s.goal_distance_deadband
        if self.mode == GOAL:
            current = self.target
        elif self.mode == IDLE:
            current = (self.reference[2], self.reference[0], self.reference[1])
        else:
            current = None
        if current is None or not turn_only:
            self.heading_tracker.clear()
            self.tracking = None
        if turn_only:
            self.heading_tracker.add(stamp, heading, now)
        if current is not None and self._within_deadband(target, current):
            return True, 'unchanged'
        self._integrate(now)
        self._cancel(GOAL)
        self.target = target
        return True, 'new'

    def _within_deadband(self, a, b):
        return (abs(a[0] - b[0]) <= self.settings.goal_yaw_deadband and
                math.hypot(a[1] - b[1], a[2] - b[2]) <= self.settings.goal_distance_deadband)

    def _cancel(self, mode):
        self._silence_deadline = None
        self._coast_until = None
        if mode != IDLE:      # a stop's floor lasts until the tick that comes to rest on it
            self._stop_floor = None
        if mode != GOAL:
            self.heading_tracker.clear()
            self.tracking = None
        self.mode = mode
        self.target = None
        self.velocity_target = (0.0, 0.0)

    def on_cmd_vel(self, now, linear, angular, stamp=None):
        """A velocity command: ``linear`` (vx, vy, vz) m/s and ``angular`` (wx, wy, wz) rad/s
        in ``base_link``; ``stamp`` (s) for TwistStamped (0: taken as now), None for Twist.

        Only vx and wz act (a differential drive); the rest is ignored. Returns
        ``(accepted, text)``: the reason when refused, else '' or a note that it was clamped.
        """
        self._clock(now)
        s = self.settings
        values = [float(v) for v in linear] + [float(v) for v in angular]
        if not all(math.isfinite(v) for v in values):
            return False, 'non-finite value'
        refusal = self._refusal(now)
        if refusal:
            return False, refusal
        if stamp is None or stamp == 0.0:
            stamp = now
        problem = stamp_problem(stamp, now, s.cmd_vel_timeout, s.max_future_stamp,
                                'cmd_vel_timeout')
        if problem:
            return False, problem
        vx, wz = values[0], values[5]
        lin, ang, clamped = clamp_twist(vx, wz, self.limits, self.drive, self.wheel_max_velocity)
        self._integrate(now)
        if self.mode == STOP and self._silence_deadline is not None and \
                stamp <= self._silence_deadline:
            gap = stamp - self.last_cmd_time
            self.events.append((
                'warn', f'cmd_vel came {gap:.3f} s after the previous one, when the base had '
                        f'begun braking to be at rest within cmd_vel_timeout '
                        f'({s.cmd_vel_timeout:g} s): publish cmd_vel more often (at '
                        f'{abs(lin):.2f} m/s, every '
                        f'{s.cmd_vel_timeout - self._stop_time(lin, ang):.2f} s at least)'))
        self._cancel(VELOCITY)
        self.velocity_target = (lin, ang)
        self.last_cmd_time = stamp
        note = (f'clamped ({vx:.4g} m/s, {wz:.4g} rad/s) to ({lin:.4g} m/s, {ang:.4g} rad/s)'
                if clamped else '')
        return True, note

    # -- control tick ------------------------------------------------------------------------

    def tick(self, now):
        """Advance the commanded motion to ``now`` (s); None until the first joint_states."""
        if self._clock(now) or self.setpoints is None:
            return None
        events, self.events = self.events, []
        stale = self._is_stale(now)
        if stale and not self.stale:
            events.append(('warn', f'joint_states stale ({now - self.odometry.stamp:.3f} s): '
                                   'stopping the base'))
            if self.mode != IDLE:
                self._integrate(now, events)     # the motion went on until now
                self._stop_unforeseen()
        elif self.stale and not stale:
            events.append(('info', 'joint_states fresh again'))
        self.stale = stale
        tail = self._published_tail
        last = None if self._published_due is None else \
            self._published_due - self.settings.command_period
        self._integrate(now, events)
        if not stale and tail is not None and now > min(tail, last + self.settings.max_tick):
            # No tick for longer than the last trajectory planned (the plan integrated
            # max_tick at most): the wheels have been braking along its tail.
            events.append(('warn', f'no control tick for {now - last:.3f} s, beyond the last '
                                   "trajectory's planned motion: going on from where its "
                                   'braking left the wheels'))
            wheels, rates = self._commanded_at(now)
            self._reanchor(wheels, *self.drive.twist(*rates))
        if not stale:
            self._check_following(now, events)
        if self.mode == IDLE and not stale:
            self._align_reference()
        points = self._above_stop_floor(self._trajectory(now))
        _, first, rates = points[1]
        self._published = first
        self._published_due = now + self.settings.command_period
        end = points[min(len(points), self._horizon_steps() + 1) - 1]
        self._published_tail = now + end[0] if end[2] != (0.0, 0.0) else None
        self._sent.append((now, points))
        while len(self._sent) > 1 and self._sent[1][0] <= now - self.settings.joint_state_timeout:
            self._sent.popleft()
        return TickOutput(first, rates, events, points)

    def _horizon_steps(self):
        # Command periods of planned motion in a trajectory.
        return max(1, int(round(self.settings.trajectory_horizon / self.settings.command_period)))

    def _commanded_at(self, t):
        # (wheel angles rad, rates rad/s) the trajectories sent had the wheels at ``t`` (s): the
        # newest one sent by then, as a trajectory controller samples it; None before them.
        for start, knots in reversed(self._sent):
            if start <= t + 1e-9:
                return _sample(knots, t - start)
        return None

    def _measured_wheels(self, now):
        # The newest wheel reading extrapolated to now with its rates: (angles rad, rates rad/s).
        # A reading stamped after now (this node's clock lags the one that stamps it, as a
        # /clock subscriber's does under load) is taken back to now.
        odo = self.odometry
        s = self.settings
        rates = self.drive.wheel_rates(odo.linear, odo.angular)
        age = min(max(now - odo.stamp, -s.max_future_stamp), s.joint_state_timeout)
        return tuple(w + r * age for w, r in zip(odo.wheels, rates)), rates

    def _check_following(self, now, events):
        # Commanded against measured wheels at the newest reading's instant; beyond the
        # tolerance the plan restarts from the measured wheels and speed, so it never runs on
        # to where the wheels would lurch.
        commanded = self._commanded_at(self.odometry.stamp)
        if commanded is None:
            return
        error = tuple(c - m for c, m in zip(commanded[0], self.odometry.wheels))
        self.following_error = error
        tolerance = self.settings.max_following_error
        worst = max(abs(e) for e in error)
        if worst > tolerance:
            events.append((
                'warn', f'wheels not following the commands: left wheel {error[0]:+.3f} rad, '
                        f'right wheel {error[1]:+.3f} rad from the commanded angles (more than '
                        f'max_following_error {tolerance:g} rad): re-planning from the measured '
                        'wheels'))
            measured, rates = self._measured_wheels(now)
            self._reanchor(measured, *self.drive.twist(*rates))
            # Readings before now are of the plan given up.
            self._sent.clear()
            self.following_fault = True
            self._following_since = None
        elif self.following_fault:
            if worst > 0.5 * tolerance:
                self._following_since = None
            elif self._following_since is None:
                self._following_since = now
            elif now - self._following_since >= FOLLOWING_RECOVERY:
                events.append(('info', f'wheels following the commands again (within '
                                       f'{worst:.3f} rad)'))
                self.following_fault = False
                self._following_since = None

    def _reanchor(self, wheels, linear, angular):
        # The commanded state becomes the measured one: wheel angles (rad) and twist (m/s,
        # rad/s); the commanded pose is where odometry puts the base at those angles. What the
        # wheels did not follow (a stop's floor, its coasting) no longer applies.
        wl, wr = self.odometry.wheels
        ds, dtheta = self.drive.body_increments(wheels[0] - wl, wheels[1] - wr)
        self.setpoints = tuple(wheels)
        self.reference = arc_step(*self.odometry.pose, ds, dtheta)
        self.linear, self.angular = linear, angular
        self._stop_floor = None
        self._coast_until = None

    def _integrate(self, now, events=None):
        # The commanded motion from the last tick (or input that changed the mode) to now, in
        # the current mode; an input that changes the mode calls this first, so the old mode
        # runs until the input's instant and the new one from there.
        if self._last_tick is None or self.setpoints is None:
            self._last_tick = now
            return
        events = self.events if events is None else events
        dt = min(max(now - self._last_tick, 0.0), self.settings.max_tick)
        self._last_tick = max(self._last_tick, now)
        if self.mode == VELOCITY and now > self._cmd_vel_brake_time():
            brake = self._cmd_vel_brake_time()
            timeout = self.settings.cmd_vel_timeout
            events.append(('info', f'no cmd_vel for {brake - self.last_cmd_time:.3f} s: '
                                   + (f'braking to be at rest at cmd_vel_timeout ({timeout:g} s)'
                                      if self.settings.stop_by_cmd_vel_timeout else
                                      f'cmd_vel_timeout ({timeout:g} s), braking')))
            # The command held until the brake instant, within this step: brake from there on.
            held = min(max(brake - (now - dt), 0.0), dt)
            self._apply(velocity_step(self.linear, self.angular, *self.velocity_target,
                                      self.limits, held))
            # Foreseen in the published trajectory (see _trajectory): no coasting, no floor.
            self._cancel(STOP)
            self._silence_deadline = self.last_cmd_time + timeout
            dt -= held
        step = self._step(now, dt)
        self._apply(step)
        if step.done and self.mode in (GOAL, STOP):
            self._cancel(IDLE)

    def _stop_unforeseen(self):
        # A stop that the set-points already sent did not foresee: it coasts until they are
        # due and its set-points never go back past them (see _stop_motion, _above_stop_floor).
        moving = self.mode in (GOAL, VELOCITY) and self._published is not None
        rates = self.drive.wheel_rates(self.linear, self.angular)
        self._cancel(STOP)
        if moving:
            self._stop_floor = (self._published, tuple(math.copysign(1.0, r) if r else 0.0
                                                       for r in rates))
            self._coast_until = self._published_due

    def _clamp_to_floor(self, setpoints):
        # Each wheel no earlier than the stop's floor (see _above_stop_floor).
        if self._stop_floor is None:
            return tuple(setpoints)
        floor, directions = self._stop_floor
        return tuple(max(p * d, f * d) * d if d else p
                     for p, f, d in zip(setpoints, floor, directions))

    def _above_stop_floor(self, points):
        # A stop that nothing foresaw (a stop goal, stale joint_states) begins after the last
        # set-points went out, which assumed the motion would go on for a period. Braking from
        # the stop's instant may come to rest short of them; the wheel servos, already on their
        # way there, would then turn back. Instead each wheel rests no earlier than there:
        # every point of the trajectory is kept above the floor.
        if self._stop_floor is None:
            return points
        held = [(t, self._clamp_to_floor(p), v) for t, p, v in points]
        if self.mode == IDLE:
            # At rest: hold where the floor put the wheels; the commanded pose follows.
            self._stop_floor = None
            rest = held[-1][1]
            if rest != tuple(self.setpoints):
                self.setpoints = rest
                if not self.stale:
                    self._align_reference()
        return held

    def _stop_time(self, *twists):
        # s a stop at stop_deceleration takes from the fastest of the twists (m/s, rad/s).
        return max(stop_time(lin, ang, self.drive, self.limits.stop_deceleration)
                   for lin, ang in zip(twists[::2], twists[1::2]))

    def _cmd_vel_brake_time(self, linear=None, angular=None):
        # When velocity mode ends: at the timeout, or, to be at rest by then, as long before it
        # as a stop from the faster of the current (or the given) and the commanded twist takes.
        deadline = self.last_cmd_time + self.settings.cmd_vel_timeout
        if not self.settings.stop_by_cmd_vel_timeout:
            return deadline
        if linear is None:
            linear, angular = self.linear, self.angular
        return deadline - self._stop_time(linear, angular, *self.velocity_target)

    def _trajectory(self, now):
        # The motion of the current mode from now on, sampled now and every command period over
        # the horizon (a cmd_vel timeout due meanwhile brakes from its instant), then the
        # braking tail to rest: [(time_from_start, wheel angles, wheel rates), ...]. Nothing of
        # the core's state changes.
        s = self.settings
        period = s.command_period
        wheels, reference = tuple(self.setpoints), self.reference
        linear, angular = self.linear, self.angular
        mode = self.mode
        points = [(0.0, wheels, tuple(v + 0.0 for v in self.drive.wheel_rates(linear, angular)))]
        for k in range(self._horizon_steps()):
            start = now + k * period
            if mode == VELOCITY:
                held = min(max(self._cmd_vel_brake_time(linear, angular) - start, 0.0), period)
                step = velocity_step(linear, angular, *self.velocity_target, self.limits, held)
                if held < period:
                    rest = stop_step(step.linear, step.angular, self.drive,
                                     self.limits.stop_deceleration, period - held)
                    step = Step(step.ds + rest.ds, step.dtheta + rest.dtheta, rest.linear,
                                rest.angular)
                    mode = STOP
            elif mode == STOP:
                step = self._stop_motion(start, period, linear, angular)
            elif mode == GOAL:
                heading, gx, gy = self.target
                rate = self.tracking[0] if self.tracking is not None else 0.0
                # The tracked heading moves on at its rate (the first step as the next tick's).
                heading += rate * k * period
                x, y, theta = reference
                along = (gx - x) * math.cos(heading) + (gy - y) * math.sin(heading)
                step = rotate_then_drive_step(heading - theta, along, linear, angular,
                                              self.limits, period, heading_rate=rate)
                if step.done:
                    mode = IDLE
            else:
                step = Step(0.0, 0.0, 0.0, 0.0)
            dl, dr = self.drive.wheel_increments(step.ds, step.dtheta)
            wheels = (wheels[0] + dl, wheels[1] + dr)
            reference = arc_step(*reference, step.ds, step.dtheta)
            linear, angular = step.linear, step.angular
            rates = tuple(v + 0.0 for v in self.drive.wheel_rates(linear, angular))  # no -0.0
            points.append(((k + 1) * period, wheels, rates))
        # At rest and staying there: one point at the end says the rest (and the point a
        # period on, the set-points, stays).
        rest = len(points) - 1
        while (rest > 1 and points[-1][2] == (0.0, 0.0) and points[rest - 1][2] == (0.0, 0.0)
               and points[rest - 1][1] == points[-1][1]):
            rest -= 1
        if rest < len(points) - 1:
            points = points[:rest + 1] + points[-1:]
        if points[-1][2] != (0.0, 0.0):
            points += self._braking_tail(*points[-1])
        elif points[-1][0] < REST_HOLD:
            hold = (REST_HOLD,) + points[-1][1:]
            if points[-2][1:] == points[-1][1:]:
                points[-1] = hold
            else:
                points.append(hold)
        return points

    def _braking_tail(self, start, wheels, rates):
        # Both wheels braking in proportion from ``rates`` (rad/s) at ``wheels`` (rad), the
        # faster rim at stop_deceleration, to rest: points after ``start`` (s).
        r = self.drive.wheel_radius
        duration = max(max(abs(w) for w in rates) * r / self.limits.stop_deceleration,
                       _MIN_BRAKE_TIME)
        count = max(1, math.ceil(duration / BRAKE_SAMPLE - 1e-9))
        tail = []
        for j in range(1, count + 1):
            t = duration * j / count
            if j == count:
                tail.append((start + duration,
                             tuple(p + 0.5 * w * duration for p, w in zip(wheels, rates)),
                             (0.0, 0.0)))
            else:
                tail.append((start + t,
                             tuple(p + w * t * (1.0 - 0.5 * t / duration)
                                   for p, w in zip(wheels, rates)),
                             tuple(w * (1.0 - t / duration) for w in rates)))
        return tail

    def _step(self, now, dt):
        if self.mode == GOAL:
            # The step takes the commanded state from the previous tick (now - dt) to now, so
            # a moving heading enters the plan as it was at the step's start.
            rate = self._track(now - dt)
            heading, gx, gy = self.target
            x, y, theta = self.reference
            along = (gx - x) * math.cos(heading) + (gy - y) * math.sin(heading)
            return rotate_then_drive_step(heading - theta, along, self.linear, self.angular,
                                          self.limits, dt, heading_rate=rate)
        if self.mode == VELOCITY:
            return velocity_step(self.linear, self.angular, *self.velocity_target, self.limits,
                                 dt)
        if self.mode == STOP:
            return self._stop_motion(now - dt, dt, self.linear, self.angular)
        return Step(0.0, 0.0, 0.0, 0.0, done=True)

    def _stop_motion(self, start, dt, linear, angular):
        # A stop over [start, start + dt] from the twist (linear, angular) at ``start``. One
        # that nothing foresaw goes on at that twist until the set-points already sent are due
        # (the servos follow them until newer ones come) and brakes from there, so what it asks
        # of the wheels begins when they can hear of it.
        coast = 0.0
        if self._coast_until is not None:
            coast = min(max(self._coast_until - start, 0.0), dt)
        brake = stop_step(linear, angular, self.drive, self.limits.stop_deceleration,
                          dt - coast)
        return Step(linear * coast + brake.ds, angular * coast + brake.dtheta, brake.linear,
                    brake.angular, done=brake.done and coast < dt)

    def _track(self, now):
        # A turn-only goal resent as a steady stream is a moving heading: the base follows the
        # line through the samples (rate and heading) at its rate. The line is re-committed
        # only when it leaves the deadband of the committed one, so noise in the resent goals
        # does not make the base twitch. When the stream ends, the base brakes where it can
        # and stays (it does not turn back by what it tracked ahead).
        line = self.heading_tracker.line(now)
        if line is None and self.tracking is not None and not self.heading_tracker.ended(now):
            c_rate, c_heading, c_time = self.tracking
            if self.heading_tracker.agrees(c_rate, c_heading, c_time):
                # A gap in the stream (a sender that stalled for less than the stream timeout)
                # leaves too few samples for a line, but those there lie on the committed one.
                self.target = (c_heading + c_rate * (now - c_time),) + self.target[1:]
                return c_rate
        if line is None:
            if self.tracking is not None:
                if self.heading_tracker.ended(now):
                    stop = self.angular * abs(self.angular) / (2.0 * self.limits.yaw_acceleration)
                    self.target = (self.reference[2] + stop,) + self.target[1:]
                    self.heading_tracker.clear()
                self.tracking = None
            return 0.0
        rate, heading = line
        if self.tracking is not None:
            c_rate, c_heading, c_time = self.tracking
            predicted = c_heading + c_rate * (now - c_time)
            if (abs(heading - predicted) <= self.settings.goal_yaw_deadband and
                    abs(rate - c_rate) * self.settings.goal_rate_window <=
                    self.settings.goal_yaw_deadband):
                self.target = (predicted,) + self.target[1:]
                return c_rate
        self.tracking = (rate, heading, now)
        self.target = (heading,) + self.target[1:]
        return rate

    def _apply(self, step):
        dl, dr = self.drive.wheel_increments(step.ds, step.dtheta)
        self.setpoints = (self.setpoints[0] + dl, self.setpoints[1] + dr)
        self.reference = arc_step(*self.reference, step.ds, step.dtheta)
        self.linear, self.angular = step.linear, step.angular

    def _align_reference(self):
        # At rest the commanded pose is where the measured base ends up once the servos close
        # their remaining error; re-deriving it keeps goal targets and odometry in one frame.
        wl, wr = self.odometry.wheels
        ds, dtheta = self.drive.body_increments(self.setpoints[0] - wl, self.setpoints[1] - wr)
        self.reference = arc_step(*self.odometry.pose, ds, dtheta)
