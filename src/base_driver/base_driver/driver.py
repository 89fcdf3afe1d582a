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

Set-points: each tick's set-points are where the commanded motion puts the wheels one
``command_period`` later (the trajectory point's ``time_from_start``), with the wheel rates of
that instant, so a servo that reaches each point by its time follows the motion without a
period's delay. What happens within that period is foreseen as far as it is known: the motion
of the current mode, and a cmd_vel timeout falling in it. An input that changes the mode takes
effect at its arrival (the old mode runs until then). A stop that nothing foresaw (a stop goal,
stale joint_states) may come to rest short of the set-points already sent; the wheels then rest
at those instead, so a servo that follows the stream never turns back.

Watchdog: when the newest ``joint_states`` stamp is older than ``joint_state_timeout`` the
set-points brake to rest and hold, goals and cmd_vel are refused until readings are fresh.
"""

from dataclasses import dataclass, field
import math

from head_kinematics.stamps import stamp_problem

from .odometry import arc_step, Odometry, yaw_from_quaternion
from .profile import (clamp_twist, RateEstimator, rotate_then_drive_step, Step, stop_step,
                      stop_time,
                      velocity_step)

__all__ = [
    'ZERO_GOAL',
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
    #: How far ahead (s) the published set-points are: the control period.
    command_period: float = 0.02


@dataclass
class TickOutput:
    """What one control tick commands: absolute wheel set-points (rad) and wheel rates (rad/s)
    for ``command_period`` after the tick, and ``events``: ``(level, text)`` pairs worth
    logging (level 'info' or 'warn')."""

    setpoints: tuple
    rates: tuple
    events: list = field(default_factory=list)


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

    # -- inputs ------------------------------------------------------------------------------

    def _clock(self, now):
        if self._latest_now is not None and now < self._latest_now - _CLOCK_RESTART:
            self._restart()
            self._latest_now = now
            return True
        self._latest_now = now if self._latest_now is None else max(self._latest_now, now)
        return False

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
                self._published = self._stop_floor = None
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
        self._integrate(now, events)
        if self.mode == IDLE and not stale:
            self._align_reference()
        setpoints, rates = self._ahead(now)
        setpoints = self._above_stop_floor(setpoints)
        self._published = setpoints
        self._published_due = now + self.settings.command_period
        return TickOutput(setpoints, rates, events)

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
            # Foreseen in the published set-points (see _ahead): no coasting, no floor.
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

    def _above_stop_floor(self, setpoints):
        # A stop that nothing foresaw (a stop goal, stale joint_states) begins after the last
        # set-points went out, which assumed the motion would go on for a period. Braking from
        # the stop's instant may come to rest short of them; the wheel servos, already on their
        # way there, would then turn back. Instead each wheel rests no earlier than there.
        if self._stop_floor is None:
            return setpoints
        floor, directions = self._stop_floor
        held = tuple(max(p * d, f * d) * d if d else p
                     for p, f, d in zip(setpoints, floor, directions))
        if self.mode == IDLE:
            # At rest: hold where the floor put the wheels; the commanded pose follows.
            self._stop_floor = None
            if held != tuple(setpoints):
                self.setpoints = held
                if not self.stale:
                    self._align_reference()
        return held

    def _stop_time(self, *twists):
        # s a stop at stop_deceleration takes from the fastest of the twists (m/s, rad/s).
        return max(stop_time(lin, ang, self.drive, self.limits.stop_deceleration)
                   for lin, ang in zip(twists[::2], twists[1::2]))

    def _cmd_vel_brake_time(self):
        # When velocity mode ends: at the timeout, or, to be at rest by then, as long before it
        # as a stop from the faster of the current and the commanded twist takes.
        deadline = self.last_cmd_time + self.settings.cmd_vel_timeout
        if not self.settings.stop_by_cmd_vel_timeout:
            return deadline
        return deadline - self._stop_time(self.linear, self.angular, *self.velocity_target)

    def _ahead(self, now):
        # Where the motion of the current mode puts the wheels one command period on, and their
        # rates then; a cmd_vel timeout due meanwhile brakes from its instant.
        period = self.settings.command_period
        linear, angular = self.linear, self.angular
        ds = dtheta = 0.0
        if self.mode == VELOCITY:
            held = min(max(self._cmd_vel_brake_time() - now, 0.0), period)
            step = velocity_step(linear, angular, *self.velocity_target, self.limits, held)
            ds, dtheta, linear, angular = step.ds, step.dtheta, step.linear, step.angular
            if held < period:
                step = stop_step(linear, angular, self.drive, self.limits.stop_deceleration,
                                 period - held)
                ds, dtheta = ds + step.ds, dtheta + step.dtheta
                linear, angular = step.linear, step.angular
        elif self.mode == STOP:
            step = self._stop_motion(now, period)
            ds, dtheta, linear, angular = step.ds, step.dtheta, step.linear, step.angular
        elif self.mode == GOAL:
            heading, gx, gy = self.target
            x, y, theta = self.reference
            along = (gx - x) * math.cos(heading) + (gy - y) * math.sin(heading)
            rate = self.tracking[0] if self.tracking is not None else 0.0
            step = rotate_then_drive_step(heading - theta, along, linear, angular, self.limits,
                                          period, heading_rate=rate)
            ds, dtheta, linear, angular = step.ds, step.dtheta, step.linear, step.angular
        dl, dr = self.drive.wheel_increments(ds, dtheta)
        return ((self.setpoints[0] + dl, self.setpoints[1] + dr),
                self.drive.wheel_rates(linear, angular))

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
            return self._stop_motion(now - dt, dt)
        return Step(0.0, 0.0, 0.0, 0.0, done=True)

    def _stop_motion(self, start, dt):
        # A stop over [start, start + dt] from the commanded twist. One that nothing foresaw
        # goes on at that twist until the set-points already sent are due (the servos follow
        # them until newer ones come) and brakes from there, so what it asks of the wheels
        # begins when they can hear of it.
        coast = 0.0
        if self._coast_until is not None:
            coast = min(max(self._coast_until - start, 0.0), dt)
        linear, angular = self.linear, self.angular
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
