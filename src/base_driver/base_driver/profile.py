"""Motion profiles of the base: rotate-then-drive toward a goal, cmd_vel ramps, stops. No rclpy.

Every function here advances the commanded base motion by one control period and returns a
:class:`Step`: the arc length ``ds`` (m) and heading change ``dtheta`` (rad) to add to the
wheel set-points (through :meth:`DiffDrive.wheel_increments`) and the twist at the end of the
period.

The goal profile is replanned every period from the *current* commanded velocity: a
time-optimal trapezoid (:func:`plan_trapezoid`) from (remaining distance, current speed) to rest
at the target, sampled one period ahead. Replanning from a state that lies on the previous plan
gives the same plan, so an unchanged goal runs exactly as planned, and a newer goal bends the
motion without a velocity jump: the speed changes by at most ``acceleration * dt`` per period.
"""

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    'Step',
    'Trapezoid',
    'plan_trapezoid',
    'ramp',
    'rotate_then_drive_step',
    'RateEstimator',
    'MAX_RATE_SAMPLES',
    'velocity_step',
    'stop_step',
    'stop_time',
    'clamp_twist',
]

#: Below this speed (m/s or rad/s) a channel counts as at rest.
REST_SPEED = 1e-9
#: Heading errors (rad) below this count as reached.
HEADING_TOLERANCE = 1e-9
# Distances (in the plan's unit) by which a braking curve may miss its target through
# rounding: the plan then brakes at the nominal deceleration and ends on the target.
_ROUNDING = 1e-9


@dataclass(frozen=True)
class Step:
    """One control period of commanded motion.

    ``ds`` arc length (m), ``dtheta`` heading change (rad), ``linear`` (m/s) and ``angular``
    (rad/s) the twist at the end of the period, ``done`` when the motion has come to rest on
    its target.
    """

    ds: float
    dtheta: float
    linear: float
    angular: float
    done: bool = False


class Trapezoid:
    """A 1-D motion of piecewise-constant acceleration from (0, v0) to rest at ``distance``.

    Built by :func:`plan_trapezoid`; :meth:`sample` gives position and velocity at a time.
    """

    def __init__(self, distance, v0, segments):
        self.distance = float(distance)
        self.v0 = float(v0)
        #: ``[(duration s, acceleration), ...]``.
        self.segments = list(segments)
        self.duration = float(sum(t for t, _ in self.segments))

    def sample(self, t):
        """``(position, velocity)`` at time ``t`` (s) after the start; the exact target and
        zero speed from :attr:`duration` on."""
        if t >= self.duration:
            return self.distance, 0.0
        x, v = 0.0, self.v0
        for duration, a in self.segments:
            if t <= duration:
                return x + v * t + 0.5 * a * t * t, v + a * t
            x += v * duration + 0.5 * a * duration * duration
            v += a * duration
            t -= duration
        return self.distance, 0.0

    def peak_speed(self):
        """Largest speed magnitude along the plan (at segment ends), same unit as v0."""
        v, peak = self.v0, abs(self.v0)
        for duration, a in self.segments:
            v += a * duration
            peak = max(peak, abs(v))
        return peak


def _check_limit(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value!r}')


def plan_trapezoid(distance, v0, max_velocity, max_acceleration):
    """The time-optimal :class:`Trapezoid` from speed ``v0`` to rest at ``distance``.

    Speeds stay within ``max_velocity`` (once ``v0`` is brought within it) and accelerations
    within ``max_acceleration``. When ``v0`` is too high to stop in time (or points away), the
    plan brakes to rest first and comes back. Units are any consistent pair (m, m/s, m/s^2 or
    rad, rad/s, rad/s^2).
    """
    _check_limit('max_velocity', max_velocity)
    _check_limit('max_acceleration', max_acceleration)
    if not (math.isfinite(distance) and math.isfinite(v0)):
        raise ValueError(f'distance and v0 must be finite, got {distance!r}, {v0!r}')
    segments = []
    _plan(float(distance), float(v0), float(max_velocity), float(max_acceleration), segments, 0)
    return Trapezoid(distance, v0, segments)


def _plan(d, v, vmax, a, segments, depth):
    # Work in the direction of the target: d >= 0 afterwards, v may point either way.
    sign = -1.0 if d < 0.0 else 1.0
    d, v = sign * d, sign * v
    if depth > 3:  # each branch below ends in a simpler case; this cannot recur further
        raise RuntimeError('trapezoid planning did not converge')
    if v < 0.0:
        # Moving away: brake to rest (that adds to the way back), then plan from rest.
        segments.append((-v / a, sign * a))
        _plan(sign * (d + v * v / (2.0 * a)), 0.0, vmax, a, segments, depth + 1)
        return
    if v > vmax:
        # Faster than allowed (a limit lowered in flight): brake to the limit first.
        t = (v - vmax) / a
        segments.append((t, -sign * a))
        _plan(sign * (d - (v * v - vmax * vmax) / (2.0 * a)), sign * vmax, vmax, a, segments,
              depth + 1)
        return
    braking = v * v / (2.0 * a)
    if braking > d + _ROUNDING:
        # Cannot stop in time: stop beyond the target, then come back from rest.
        segments.append((v / a, -sign * a))
        _plan(sign * (d - braking), 0.0, vmax, a, segments, depth + 1)
        return
    if braking >= d:
        if v > 0.0:
            segments.append((v / a, -sign * a))
        return
    peak = math.sqrt(a * d + 0.5 * v * v)
    if peak <= vmax:
        segments.append(((peak - v) / a, sign * a))
        segments.append((peak / a, -sign * a))
        return
    cruise = d - (vmax * vmax - v * v) / (2.0 * a) - vmax * vmax / (2.0 * a)
    segments.append(((vmax - v) / a, sign * a))
    segments.append((max(cruise, 0.0) / vmax, 0.0))
    segments.append((vmax / a, -sign * a))


def ramp(v, target, acceleration, dt):
    """``(v_new, dx)``: speed ``v`` moved toward ``target`` at ``acceleration`` for ``dt`` s,
    and the exact distance covered meanwhile (units as :func:`plan_trapezoid`)."""
    dv = target - v
    t_reach = abs(dv) / acceleration
    # Reaching the target within rounding of a full period counts as reaching it, so a
    # braking speed ends at exactly zero.
    if t_reach > dt * (1.0 + 1e-9):
        v_new = v + math.copysign(acceleration * dt, dv)
        return v_new, 0.5 * (v + v_new) * dt
    return target, 0.5 * (v + target) * t_reach + target * (dt - t_reach)


def rotate_then_drive_step(yaw_error, distance_error, linear, angular, limits, dt,
                           heading_rate=0.0):
    """One period of the goal profile: turn in place to the goal heading, then drive straight.

    Parameters
    ----------
    yaw_error : float
        Goal heading minus commanded heading, rad (unwrapped: the way to turn).
    distance_error : float
        Remaining distance to the goal along the goal heading, m (negative: behind).
    linear, angular : float
        Commanded twist now, m/s and rad/s.
    limits : MotionLimits
    dt : float
        Control period, s.
    heading_rate : float
        How fast the goal heading itself moves, rad/s (a tracked target, see
        :class:`RateEstimator`); the turn is planned in the frame that moves with it, so the
        base settles on the moving heading at its rate instead of landing and restarting
        every time the goal is resent. Must be below ``limits.yaw_rate``.

    Following a moving heading the base never turns against its direction: ahead of it, it
    slows down (to rest at most) and lets it come.

    A translation in progress when the heading must change is braked to rest first (at
    ``linear_acceleration``, a rotation left from cmd_vel at ``yaw_acceleration``), so the base
    only ever turns in place or drives straight.
    """
    turning = (abs(yaw_error) > HEADING_TOLERANCE or abs(angular) > REST_SPEED or
               heading_rate != 0.0)
    if turning and abs(linear) > REST_SPEED:
        lin, ds = ramp(linear, 0.0, limits.linear_acceleration, dt)
        ang, dtheta = ramp(angular, 0.0, limits.yaw_acceleration, dt)
        return Step(ds, dtheta, lin, ang)
    if turning:
        # Relative to the moving heading: x = turned - heading_rate * t, speed angular - rate.
        room = limits.yaw_rate - abs(heading_rate)
        if room <= 0.0:
            raise ValueError(f'heading_rate {heading_rate!r} rad/s not below the yaw rate '
                             f'limit {limits.yaw_rate!r} rad/s')
        plan = plan_trapezoid(yaw_error, angular - heading_rate, room, limits.yaw_acceleration)
        dx, du = plan.sample(dt)
        if (du + heading_rate) * heading_rate < 0.0:
            # Never turn back against a moving heading: a base ahead of it waits (brakes to
            # rest) and lets the heading come to it.
            ang, dtheta = ramp(angular, 0.0, limits.yaw_acceleration, dt)
            return Step(0.0, dtheta, 0.0, ang)
        return Step(0.0, dx + heading_rate * dt, 0.0, du + heading_rate)
    plan = plan_trapezoid(distance_error, linear, limits.linear_velocity,
                          limits.linear_acceleration)
    ds, lin = plan.sample(dt)
    return Step(ds, 0.0, lin, 0.0, done=plan.duration <= dt)


#: Most samples a :class:`RateEstimator` keeps. Far above any real goal stream's share of a
#: window (a 100 Hz sender fills 500 in the longest 5 s window), it bounds what a flood of
#: goals with close stamps (a burst, a sim clock standing still) can cost per goal.
MAX_RATE_SAMPLES = 1024


class RateEstimator:
    """How fast a resent goal value moves: a least-squares line through its recent samples.

    A controller tracking a moving target resends goals whose resolved heading advances
    steadily; the line gives that rate and a denoised value. It reports nothing (None) unless
    the samples make a clean line: at least ``min_samples`` stamped within ``window`` s,
    spanning half of it, residuals (RMS) within ``tolerance``, a rate of at least ``min_rate``
    and at most ``max_rate``, and the newest sample received at most ``timeout`` s ago (receive
    time, not stamp: the stamps lag by the sender's latency). A single goal, a jump, or a target
    at rest thus never looks like motion.

    The samples are kept in stamp order, at most ``max_samples`` of them (the oldest go first
    when more arrive within the window). Adding one in stamp order costs amortized O(1) plus a
    binary search for the window's start; a late one finds its place by binary search and
    moves the newer ones up (a copy of at most ``max_samples`` floats). The line is fitted once
    per change of the samples, so :meth:`line` costs O(1) between goals and at most
    O(``max_samples``) after one: nothing grows with the number of goals received.

    Parameters
    ----------
    window, timeout : float
        s.
    tolerance : float
        RMS residual allowed, in the value's unit (rad).
    min_rate, max_rate : float
        Unit per second.
    min_samples : int
    max_samples : int
        Cap on the samples kept, ``min_samples`` to 1,000,000.
    """

    def __init__(self, window, timeout, tolerance, min_rate, max_rate, min_samples=5,
                 max_samples=MAX_RATE_SAMPLES):
        for name, value in (('window', window), ('timeout', timeout),
                            ('tolerance', tolerance), ('max_rate', max_rate)):
            _check_limit(name, value)
        if not (min_rate >= 0.0 and min_samples >= 3):
            raise ValueError('min_rate must be >= 0 and min_samples >= 3')
        if not min_samples <= max_samples <= 1_000_000:
            raise ValueError(f'max_samples must be from min_samples ({min_samples}) to '
                             f'1000000, got {max_samples!r}')
        self.window = float(window)
        self.timeout = float(timeout)
        self.tolerance = float(tolerance)
        self.min_rate = float(min_rate)
        self.max_rate = float(max_rate)
        self.min_samples = int(min_samples)
        self.max_samples = int(max_samples)
        # The samples are ``_stamps[_first:_end]`` (s) and ``_values[_first:_end]``, in
        # ascending order (stamp first, value on equal stamps), in buffers twice the cap: new
        # ones are written after the last, and the live part moves back to the front only
        # when the end is reached, at most once per ``max_samples`` goals.
        self._stamps = np.empty(2 * self.max_samples)
        self._values = np.empty(2 * self.max_samples)
        self.clear()

    def clear(self):
        """Forget all samples."""
        self._first = self._end = 0
        self._received = None
        self._fit = None

    def __len__(self):
        """Number of samples kept (at most ``max_samples``)."""
        return self._end - self._first

    def add(self, stamp, value, received):
        """A sample ``value`` valid at ``stamp`` (s) that arrived at ``received`` (s)."""
        stamp, value = float(stamp), float(value)
        self._received = float(received)
        self._fit = None
        if self._end == len(self._stamps):
            n = len(self)
            self._stamps[:n] = self._stamps[self._first:self._end]
            self._values[:n] = self._values[self._first:self._end]
            self._first, self._end = 0, n
        first, end = self._first, self._end
        stamps, values = self._stamps, self._values
        if first == end or (stamp, value) >= (stamps[end - 1], values[end - 1]):
            index = end
        else:
            # A late stamp: its place by binary search, the newer samples move up by one.
            low = first + int(np.searchsorted(stamps[first:end], stamp, 'left'))
            high = first + int(np.searchsorted(stamps[first:end], stamp, 'right'))
            index = low + int(np.searchsorted(values[low:high], value, 'right'))
            stamps[index + 1:end + 1] = stamps[index:end].copy()
            values[index + 1:end + 1] = values[index:end].copy()
        stamps[index], values[index] = stamp, value
        end += 1
        oldest = stamps[end - 1] - self.window
        if stamps[first] < oldest:
            first += int(np.searchsorted(stamps[first:end], oldest, 'left'))
        self._first, self._end = max(first, end - self.max_samples), end

    def ended(self, now):
        """True when no sample arrived in the last ``timeout`` s."""
        return self._received is None or now - self._received > self.timeout

    def _stamps_and_values(self):
        return (self._stamps[self._first:self._end], self._values[self._first:self._end])

    def _residual(self, rate, value, at):
        """RMS distance of the samples from the line through ``value`` at ``at`` (s) with
        slope ``rate``."""
        t, v = self._stamps_and_values()
        return math.sqrt(float(np.mean((v - (value + rate * (t - at))) ** 2)))

    def agrees(self, rate, value, at):
        """True when the samples lie on the line through ``value`` at ``at`` (s) with slope
        ``rate`` (RMS within ``tolerance``). After a gap in the stream the samples of the
        window may be too few for a line of their own but still confirm the one found before
        it."""
        return len(self) > 0 and self._residual(rate, value, at) <= self.tolerance

    def _fitted(self):
        # ``(rate, value at the newest stamp, newest stamp)`` of a clean line, else None; once
        # per change of the samples.
        if self._fit is None:
            self._fit = (self._fit_line(),)
        return self._fit[0]

    def _fit_line(self):
        t, v = self._stamps_and_values()
        newest = t[-1]
        if newest - t[0] < 0.5 * self.window:
            return None
        (rate, offset), *_ = np.linalg.lstsq(np.stack([t - newest, np.ones_like(t)], axis=1),
                                             v, rcond=None)
        rate, offset = float(rate), float(offset)
        if (self._residual(rate, offset, newest) > self.tolerance
                or not self.min_rate <= abs(rate) <= self.max_rate):
            return None
        return rate, offset, float(newest)

    def line(self, now):
        """``(rate, value at now)`` of the samples' line, or None when they make none."""
        if len(self) < self.min_samples or self.ended(now):
            return None
        fit = self._fitted()
        if fit is None:
            return None
        rate, offset, newest = fit
        return rate, offset + rate * (now - newest)


def velocity_step(linear, angular, target_linear, target_angular, limits, dt):
    """One period of velocity mode: each channel ramps toward its target twist (m/s, rad/s)
    within ``linear_acceleration`` / ``yaw_acceleration``."""
    lin, ds = ramp(linear, target_linear, limits.linear_acceleration, dt)
    ang, dtheta = ramp(angular, target_angular, limits.yaw_acceleration, dt)
    done = lin == 0.0 and ang == 0.0 and target_linear == 0.0 and target_angular == 0.0
    return Step(ds, dtheta, lin, ang, done=done)


def stop_time(linear, angular, drive, deceleration):
    """s a stop from the twist (m/s, rad/s) takes when the faster wheel's rim brakes at
    ``deceleration`` (m/s^2)."""
    return drive.max_wheel_rate(linear, angular) * drive.wheel_radius / deceleration


def stop_step(linear, angular, drive, deceleration, dt):
    """One period of a stop: both wheels brake in proportion, the faster one at
    ``deceleration`` (m/s^2 at its rim), so the base stays on its current arc."""
    if drive.max_wheel_rate(linear, angular) * drive.wheel_radius <= REST_SPEED:
        return Step(0.0, 0.0, 0.0, 0.0, done=True)
    t_stop = stop_time(linear, angular, drive, deceleration)
    if t_stop <= dt:
        return Step(0.5 * linear * t_stop, 0.5 * angular * t_stop, 0.0, 0.0, done=True)
    k = 1.0 - dt / t_stop
    return Step(0.5 * linear * (1.0 + k) * dt, 0.5 * angular * (1.0 + k) * dt,
                linear * k, angular * k)


def clamp_twist(linear, angular, limits, drive, wheel_max_velocity):
    """``(linear, angular, clamped)``: a requested twist (m/s, rad/s) within the speed limits
    and the wheels' ``wheel_max_velocity`` (rad/s, same curvature); ``clamped`` if changed."""
    lin = min(max(linear, -limits.linear_velocity), limits.linear_velocity)
    ang = min(max(angular, -limits.yaw_rate), limits.yaw_rate)
    if lin != linear or ang != angular:
        # Keep the curvature the user asked for: scale both by the tighter limit.
        scale = min(lin / linear if linear else 1.0, ang / angular if angular else 1.0)
        lin, ang = linear * scale, angular * scale
    lin, ang, scale = drive.scale_to_wheel_limit(lin, ang, wheel_max_velocity)
    clamped = lin != linear or ang != angular
    return lin, ang, clamped
