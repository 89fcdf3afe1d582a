"""Wheel position servo: the velocity a BLDC position loop asks of its motor. No rclpy.

The servo drives each wheel toward its absolute position target with a trapezoidal profile:
at most ``max_velocity`` (rad/s), velocity changes of at most ``max_acceleration`` (rad/s^2),
braking early enough to stop on the target, and a proportional tail for the last few
milliradians so it settles without chatter.

Following a stream of set-points it chases the newest one, so it trails a moving set-point by
v^2 / (2 a) (0.44 rad or 67 ms at 6.7 rad/s, a = 50 rad/s^2) and reaches the last set-point of
a braking stream about v / (2 a) after the stream does; it never runs past where the stream
stops. Following closer would need the stream's velocity as feed-forward, and the set-points
arrive here as positions only. Estimating it from their arrival times does not work: a driver
ticking on simulated time sends them unevenly (16.7 and 25 ms apart at 50 Hz on a 120 Hz
clock), the estimates jump by tens of percent, and a servo following them runs centimetres
past a stop and comes back.
"""

import math

import numpy as np

__all__ = ['WheelServo']


class WheelServo:
    """Velocity commands (rad/s) that bring wheels to position targets within speed limits.

    Parameters
    ----------
    max_velocity : float
        Wheel speed limit, rad/s.
    max_acceleration : float
        Wheel acceleration limit, rad/s^2.
    dt : float
        Control period, s (the physics step).
    gain : float
        Proportional gain near the target, 1/s.
    """

    def __init__(self, max_velocity, max_acceleration, dt, gain=25.0):
        for name, value in (('max_velocity', max_velocity),
                            ('max_acceleration', max_acceleration), ('dt', dt),
                            ('gain', gain)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        if gain * dt >= 1.0:
            raise ValueError(f'gain * dt must be < 1 for a stable loop, got {gain * dt!r}')
        self.max_velocity = float(max_velocity)
        self.max_acceleration = float(max_acceleration)
        self.dt = float(dt)
        self.gain = float(gain)
        self._velocity = np.zeros(2)

    def reset(self, velocity=None):
        """Forget the commanded velocity (rad/s); zero by default."""
        self._velocity = np.zeros(2) if velocity is None else np.asarray(velocity, float).copy()

    @property
    def velocity(self):
        """The last commanded velocities, rad/s."""
        return self._velocity.copy()

    def command(self, target, position):
        """Velocity commands (rad/s) for one period, from targets and positions (rad)."""
        error = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
        a = self.max_acceleration
        # Braking speed that stops on the target, capped by the speed limit and, close in, by
        # a proportional law.
        speed = np.minimum(np.sqrt(2.0 * a * np.abs(error)), self.gain * np.abs(error))
        wanted = np.sign(error) * np.minimum(speed, self.max_velocity)
        dv = np.clip(wanted - self._velocity, -a * self.dt, a * self.dt)
        self._velocity = self._velocity + dv
        return self._velocity.copy()
