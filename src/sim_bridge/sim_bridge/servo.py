"""Position servo: the velocity a drive's position loop asks of its motor. No rclpy.

The servo sits below a joint_trajectory_controller (:mod:`sim_bridge.jtc`): at every update the
controller hands it a reference, a position with the velocity the trajectory has there, and the
servo drives each joint onto it within its limits, at most ``max_velocity`` (rad/s) and with
velocity changes of at most ``max_acceleration`` (rad/s^2). The wheels' BLDC drives are such
servos; so are the head's stepper drivers (:mod:`sim_bridge.stepper`), which step their motor
along the same law. Its command is the
reference's velocity as feed-forward plus a correction of the position error: the braking speed
that stops on the reference (``sqrt(2 a |e|)``), closing in a proportional law (``gain``) over
the last few milliradians so it settles without chatter. A reference held still (velocity 0)
is therefore reached on a trapezoidal profile, and a moving one is followed without lag.

A wheel can be held (``hold``): something blocks it, and the motor stalls. The servo's command
then starts again from the wheel's measured velocity when it is let go, as a real drive's
velocity loop does, so the wheel does not leap.
"""

import math

import numpy as np

__all__ = ['PositionServo', 'WheelServo']


def _positive(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value!r}')
    return float(value)


def _limits(name, value, size):
    v = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
    if not (np.all(np.isfinite(v)) and np.all(v > 0.0)):
        raise ValueError(f'{name} must be positive numbers, got {value!r}')
    return v


class PositionServo:
    """Velocity commands (rad/s) that bring ``size`` joints onto a reference within limits.

    Parameters
    ----------
    max_velocity, max_acceleration : float or array-like (size,)
        Speed limit (rad/s) and acceleration limit (rad/s^2) of each joint.
    dt : float
        Control period, s (the physics step).
    gain : float
        Proportional gain of the last stretch, 1/s (``gain * dt < 1``).
    size : int
        Number of joints.
    """

    def __init__(self, max_velocity, max_acceleration, dt, gain=25.0, size=2):
        self.size = int(size)
        self.max_velocity = _limits('max_velocity', max_velocity, self.size)
        self.max_acceleration = _limits('max_acceleration', max_acceleration, self.size)
        self.dt = _positive('dt', dt)
        self.gain = _positive('gain', gain)
        if gain * dt >= 1.0:
            raise ValueError(f'gain * dt must be < 1 for a stable loop, got {gain * dt!r}')
        self.reset()

    def reset(self, positions=None):
        """At rest, holding ``positions`` (rad; zeros by default)."""
        self._velocity = np.zeros(self.size)
        self._position = (np.zeros(self.size) if positions is None
                          else np.asarray(positions, dtype=float).reshape(-1).copy())
        self._rate = np.zeros(self.size)

    @property
    def velocity(self):
        """The last commanded velocities, rad/s."""
        return self._velocity.copy()

    @property
    def rate(self):
        """The reference velocities (rad/s)."""
        return self._rate.copy()

    @property
    def target(self):
        """The reference positions (rad)."""
        return self._position.copy()

    def set_reference(self, positions, velocities=None):
        """The reference from now on: ``positions`` (rad) moving at ``velocities`` (rad/s,
        none: at rest).

        ``ValueError`` (and nothing changes) unless both are ``size`` finite numbers.
        """
        n = self.size
        p = np.asarray(positions, dtype=float).reshape(-1)
        v = np.zeros(n) if velocities is None else np.asarray(velocities, dtype=float).reshape(-1)
        if p.shape != (n,) or v.shape != (n,) or not (np.all(np.isfinite(p)) and
                                                      np.all(np.isfinite(v))):
            raise ValueError(f'a reference is 2 finite positions and velocities, got '
                             f'{positions!r}, {velocities!r}')
        self._position = p.copy()
        self._rate = v.copy()

    def command(self, position, velocity=None):
        """Velocity commands (rad/s) for the coming period from the measured wheel angles
        ``position`` (rad); ``velocity``, the measured rates, restarts the ramp from them (a
        wheel that was held)."""
        if velocity is not None:
            self._velocity = np.asarray(velocity, dtype=float).copy()
        # The reference moves on during the period: aim at its middle.
        ref = self._position + 0.5 * self.dt * self._rate
        error = ref - np.asarray(position, dtype=float)
        a = self.max_acceleration
        # The fastest speed from which braking at ``a``, one period at a time, still stops on
        # the reference (the discrete-time form of sqrt(2 a |e|)).
        step = a * self.dt
        brake = step * (np.sqrt(0.25 + 2.0 * np.abs(error) / (step * self.dt)) - 0.5)
        speed = np.minimum(brake, self.gain * np.abs(error))
        wanted = np.clip(self._rate + np.sign(error) * speed, -self.max_velocity,
                         self.max_velocity)
        dv = np.clip(wanted - self._velocity, -a * self.dt, a * self.dt)
        self._velocity = self._velocity + dv
        # Until the controller's next update the reference moves on at its velocity.
        self._position = self._position + self._rate * self.dt
        return self._velocity.copy()


class WheelServo(PositionServo):
    """The two wheels' servo (one speed and one acceleration limit for both)."""

    def __init__(self, max_velocity, max_acceleration, dt, gain=25.0):
        super().__init__(max_velocity, max_acceleration, dt, gain, size=2)
