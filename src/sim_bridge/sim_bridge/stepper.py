"""Stepper motor emulation for the six head joints. No rclpy.

The head's stepper drivers sit below its joint_trajectory_controller: at every update the
controller commands a position (with the trajectory's velocity there) and each driver steps its
motor onto it within its limits, at most ``max_velocity`` and with speed changes of at most
``max_acceleration``: the law of :class:`~sim_bridge.servo.PositionServo`, the commanded speed
as feed-forward plus the braking speed that stops on the command. A command held still is
therefore reached on the time-optimal trapezoid (accelerate, coast, brake to rest on it) and a
moving one is followed without lag. Positions the driver reports are whole numbers of steps
(``step`` rad); a command is clamped to the range and rounded to the nearest whole step inside
it.

For the reference robot (``config/robot.yaml``): eyes 200 deg/s, 2000 deg/s^2; neck 43.2 deg/s,
200 deg/s^2; 0.072 deg per step. A 20 deg eye saccade takes 2 sqrt(20 / 2000) = 0.2 s (it just
reaches 200 deg/s at mid-way); a move of d >= v^2 / a takes d / v + v / a
(:func:`~head_kinematics.motion.move_duration`).
"""


import numpy as np

from head_kinematics.motion import move_duration, plan_move

from .servo import PositionServo

__all__ = ['move_duration', 'plan_move', 'StepperBank']  # the profiles are re-exported

#: Gain (1/s) of the drivers' last stretch onto a command: 100/s brings an eye within half a
#: step (0.036 deg) of a held command 25 ms after its braking curve meets the command.
STEPPER_GAIN = 100.0


class StepperBank:
    """Several stepper joints that follow position targets; positions and velocities by time.

    Parameters
    ----------
    lower, upper : array-like (N,)
        Joint ranges, rad.
    max_velocity, max_acceleration : array-like (N,)
        Speed (rad/s) and ramp (rad/s^2) limits.
    step : array-like (N,)
        Step angle, rad.
    names : sequence of str, optional
        Joint names, for :meth:`command` by name.
    """

    def __init__(self, lower, upper, max_velocity, max_acceleration, step, names=None,
                 dt=1.0 / 240.0):
        arrays = [np.asarray(v, dtype=float).reshape(-1)
                  for v in (lower, upper, max_velocity, max_acceleration, step)]
        n = arrays[0].size
        if any(arr.size != n for arr in arrays):
            raise ValueError('lower, upper, max_velocity, max_acceleration and step must have '
                             'the same length')
        self.lower, self.upper, self.max_velocity, self.max_acceleration, self.step = arrays
        if not np.all(np.isfinite(np.concatenate(arrays))):
            raise ValueError('stepper limits must be finite')
        if np.any(self.lower >= self.upper):
            raise ValueError('every lower limit must be below its upper limit')
        if np.any(self.max_velocity <= 0) or np.any(self.max_acceleration <= 0) or np.any(
                self.step <= 0):
            raise ValueError('max_velocity, max_acceleration and step must be positive')
        self.names = tuple(names) if names is not None else tuple(str(i) for i in range(n))
        if len(self.names) != n or len(set(self.names)) != n:
            raise ValueError(f'need {n} distinct joint names, got {self.names!r}')
        self._index = {name: i for i, name in enumerate(self.names)}
        # The extreme whole-step positions inside the range.
        self._lowest = np.ceil(self.lower / self.step - 1e-9) * self.step
        self._highest = np.floor(self.upper / self.step + 1e-9) * self.step
        self.dt = float(dt)
        self._servo = PositionServo(self.max_velocity, self.max_acceleration, self.dt,
                                    gain=STEPPER_GAIN, size=n)
        self.reset()

    @classmethod
    def from_description(cls, description, names, dt=1.0 / 240.0):
        """A bank for the named head joints of a ``RobotDescription``, stepped every ``dt`` s."""
        specs = [description.joint(n) for n in names]
        return cls([j.lower for j in specs], [j.upper for j in specs],
                   [j.max_velocity for j in specs], [j.max_acceleration for j in specs],
                   [j.step for j in specs], names=names, dt=dt)

    def __len__(self):
        return len(self.names)

    def reset(self, positions=None):
        """All joints at rest at ``positions`` (rad, rounded to steps; home by default),
        holding there."""
        n = len(self.names)
        start = np.zeros(n) if positions is None else self.quantize(positions)
        self._x = start.copy()
        self._v = np.zeros(n)
        self._targets = start.copy()
        self._servo.reset(start)

    def quantize(self, positions):
        """Positions (rad) rounded to whole steps and kept inside the range."""
        q = np.asarray(positions, dtype=float)
        return np.clip(np.round(q / self.step) * self.step, self._lowest, self._highest)

    def targets(self):
        """The current commands (rad, whole steps)."""
        return self._targets.copy()

    def command(self, targets, velocities=None):
        """Command positions (rad): a dict by name or a full array, moving at ``velocities``
        (rad/s, same form; none: held still). Joints not named keep their commands.

        Returns the names whose command lay outside the range and was clamped.
        """
        values, rate = self._targets.copy(), self._servo.rate
        if isinstance(targets, dict):
            for name, value in targets.items():
                values[self._index[name]] = float(value)
                rate[self._index[name]] = 0.0
            for name, value in (velocities or {}).items():
                rate[self._index[name]] = float(value)
        else:
            values = np.asarray(targets, dtype=float).reshape(-1)
            if values.size != len(self.names):
                raise ValueError(f'need {len(self.names)} targets, got {values.size}')
            rate = (np.zeros(values.size) if velocities is None
                    else np.asarray(velocities, dtype=float).reshape(-1))
        bad = ~(np.isfinite(values) & np.isfinite(rate))
        if np.any(bad):
            raise ValueError(f'command of {self.names[int(np.argmax(bad))]} is not finite')
        outside = (values < self.lower) | (values > self.upper)
        inside = np.minimum(np.maximum(values, self.lower), self.upper)
        self._targets = np.minimum(np.maximum(np.round(inside / self.step) * self.step,
                                              self._lowest), self._highest)
        # A command at a limit stops there: no speed carries past it.
        within = (self._lowest < self._targets) & (self._targets < self._highest)
        self._servo.set_reference(self._targets, np.where(within, rate, 0.0))
        return [n for n, o in zip(self.names, outside) if o]

    def advance(self):
        """Step the drivers through one period ``dt``; returns the new :meth:`state`."""
        # The driver steps at the commanded speed through the period.
        self._v = self._servo.command(self._x)
        self._x = np.clip(self._x + self._v * self.dt, self._lowest, self._highest)
        return self.state()

    def state(self):
        """``(positions, velocities)``: whole-step positions (rad), rad/s."""
        return self.quantize(self._x), self._v.copy()

    def moving(self):
        """True for each joint not yet at rest on its command."""
        return (np.abs(self.quantize(self._x) - self._targets) > 1e-12) | (
            np.abs(self._v) > 1e-6)
