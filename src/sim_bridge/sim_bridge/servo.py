"""Wheel position servo: the velocity a BLDC position loop asks of its motor. No rclpy.

The servo drives each wheel toward a set-point within its limits: at most ``max_velocity``
(rad/s), velocity changes of at most ``max_acceleration`` (rad/s^2).

Two kinds of set-point (per wheel):

* **Streamed**: a position with a velocity, due at a time at most ``max_lead`` s ahead (what a
  driver streams: where the wheel should be one period on, and how fast it should turn then).
  As a trajectory controller does, the servo's reference runs from where it was when the
  set-point came to the set-point by its due time, on the cubic that matches the positions
  and velocities at both ends, and on along the set-point's velocity after that; the servo
  follows it with the reference's velocity as feed-forward and a proportional correction, so
  it tracks a moving stream without lag (a ramp, as when braking, is a cubic too: it is
  followed exactly). A set-point that comes late finds the reference past the previous one's
  due time, where it runs on at that point's velocity and at the acceleration between the last
  two set-points (so a braking stream stays a braking reference, which stops rather than
  turning back). If no newer set-point comes within ``hold_after`` s after the due time, the
  reference stops there and the servo brakes to hold it (a stream that stops while moving
  never runs on).
* **Position target**: a position alone (or one due further ahead than ``max_lead``). The
  servo goes there on a trapezoidal profile: braking early enough to stop on the target, with
  a proportional tail for the last few milliradians so it settles without chatter.
"""

import math

import numpy as np

__all__ = ['WheelServo']


def _positive(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value!r}')
    return float(value)


class WheelServo:
    """Velocity commands (rad/s) that bring two wheels to their set-points within limits.

    Parameters
    ----------
    max_velocity : float
        Wheel speed limit, rad/s.
    max_acceleration : float
        Wheel acceleration limit, rad/s^2.
    dt : float
        Control period, s (the physics step).
    gain : float
        Proportional gain, 1/s.
    hold_after : float
        s a streamed set-point is followed past its due time before the servo holds.
    max_lead : float
        s; a set-point due further ahead than this is a position target (no feed-forward).
    """

    def __init__(self, max_velocity, max_acceleration, dt, gain=25.0, hold_after=0.05,
                 max_lead=0.2):
        self.max_velocity = _positive('max_velocity', max_velocity)
        self.max_acceleration = _positive('max_acceleration', max_acceleration)
        self.dt = _positive('dt', dt)
        self.gain = _positive('gain', gain)
        self.hold_after = _positive('hold_after', hold_after)
        self.max_lead = _positive('max_lead', max_lead)
        if gain * dt >= 1.0:
            raise ValueError(f'gain * dt must be < 1 for a stable loop, got {gain * dt!r}')
        self.reset()

    def reset(self, positions=(0.0, 0.0)):
        """At rest, holding ``positions`` (rad)."""
        self._velocity = np.zeros(2)
        self._target = np.asarray(positions, dtype=float).copy()
        self._rate = np.zeros(2)
        self._due = np.zeros(2)
        self._streamed = np.zeros(2, dtype=bool)
        # Acceleration (rad/s^2) of the stream between its last two set-points.
        self._accel = np.zeros(2)
        # The reference's start: position, velocity and time where the current segment began.
        self._start = self._target.copy()
        self._start_rate = np.zeros(2)
        self._start_time = np.zeros(2)

    @property
    def velocity(self):
        """The last commanded velocities, rad/s."""
        return self._velocity.copy()

    @property
    def target(self):
        """The set-point positions (rad)."""
        return self._target.copy()

    def set_points(self, positions, velocities=None, due=None, now=0.0, mask=(True, True)):
        """New set-points for the wheels where ``mask`` is true (the others keep theirs).

        ``positions`` rad; ``velocities`` rad/s and ``due`` (s, the clock of :meth:`command`)
        make them streamed set-points, see the module docstring; ``now`` is that clock's time.
        """
        p = np.asarray(positions, dtype=float)
        v = np.zeros(2) if velocities is None else np.asarray(velocities, dtype=float)
        if p.shape != (2,) or v.shape != (2,) or not (np.all(np.isfinite(p)) and
                                                      np.all(np.isfinite(v))):
            raise ValueError(f'set-points must be 2 finite positions and velocities, got '
                             f'{positions!r}, {velocities!r}')
        streamed = due is not None and math.isfinite(due) and due - now <= self.max_lead
        m = np.asarray(mask, dtype=bool)
        start, start_rate = self.reference(now)
        self._start[m] = start[m]
        self._start_rate[m] = start_rate[m]
        self._start_time[m] = now
        if streamed:
            span = due - self._due
            known = m & self._streamed & (span > 1e-6)
            accel = (v - self._rate) / np.where(known, span, 1.0)
            self._accel[m] = np.where(known, np.clip(accel, -self.max_acceleration,
                                                     self.max_acceleration), 0.0)[m]
        else:
            self._accel[m] = 0.0
        self._target[m] = p[m]
        self._rate[m] = v[m] if streamed else 0.0
        self._due[m] = due if streamed else now
        self._streamed[m] = streamed

    def reference(self, now):
        """``(position, feed_forward)`` the servo follows at ``now`` (s): rad, rad/s."""
        since = now - self._due
        v, acc = self._rate, self._accel
        # Past the due time: on along the velocity and acceleration, until the hold time or
        # until a braking reference comes to rest.
        braking = v * acc < 0.0
        end = np.where(braking, np.minimum(self.hold_after, -v / np.where(braking, acc, 1.0)),
                       self.hold_after)
        along = np.clip(since, 0.0, end)
        position = self._target + v * along + 0.5 * acc * along * along
        rate = np.where(since <= end, v + acc * along, 0.0)
        h = self._due - self._start_time
        ahead = (since < 0.0) & (h > 1e-9)
        if np.any(ahead):
            # Cubic Hermite from the segment's start to the set-point.
            hs = np.where(ahead, h, 1.0)
            u = np.clip((now - self._start_time) / hs, 0.0, 1.0)
            p0, v0, p1, v1 = self._start, self._start_rate * hs, self._target, self._rate * hs
            u2, u3 = u * u, u * u * u
            cubic = ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * v0 +
                     (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * v1)
            slope = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * v0 +
                     (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * v1) / hs
            position = np.where(ahead, cubic, position)
            rate = np.where(ahead, slope, rate)
        return position, rate

    def command(self, position, now):
        """Velocity commands (rad/s) for the period from ``now`` (s), from the wheel angles
        at ``now``."""
        ref = self.reference(now)[0]
        # The command holds for the coming period: feed forward the reference's mean speed
        # over it (its speed at the start would trail a ramp by a dt^2 / 2 a period).
        feed_forward = self.reference(now + 0.5 * self.dt)[1]
        error = ref - np.asarray(position, dtype=float)
        a = self.max_acceleration
        # Correction: the braking speed that stops on the reference, and close in a
        # proportional law; on top of the reference's own speed.
        speed = np.minimum(np.sqrt(2.0 * a * np.abs(error)), self.gain * np.abs(error))
        wanted = np.clip(feed_forward + np.sign(error) * speed, -self.max_velocity,
                         self.max_velocity)
        dv = np.clip(wanted - self._velocity, -a * self.dt, a * self.dt)
        self._velocity = self._velocity + dv
        return self._velocity.copy()
