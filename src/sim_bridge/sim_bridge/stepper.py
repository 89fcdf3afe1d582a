"""Stepper motor emulation for the six head joints. No rclpy.

Each joint follows the time-optimal profile of a stepper driver with a trapezoidal ramp: it
accelerates at its ``max_acceleration`` up to at most its ``max_velocity``, coasts, and brakes
at ``max_acceleration`` so that it stops exactly on the target; a new target replans from the
current position and velocity (so a reversal first brakes). Positions the driver reports are
whole numbers of steps (``step`` rad): the target is rounded to the nearest step inside the
range, and the continuous profile position is rounded to the nearest step.

For the reference robot (``config/robot.yaml``): eyes 200 deg/s, 2000 deg/s^2; neck 43.2 deg/s,
200 deg/s^2; 0.072 deg per step. A 20 deg eye saccade takes 2 sqrt(20 / 2000) = 0.2 s (it just
reaches 200 deg/s at mid-way); a move of d >= v^2 / a takes d / v + v / a.
"""

import math

import numpy as np

from head_kinematics.motion import move_duration, plan_move

__all__ = ['move_duration', 'plan_move', 'StepperBank']  # the profiles are re-exported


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

    def __init__(self, lower, upper, max_velocity, max_acceleration, step, names=None):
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
        self.reset()

    @classmethod
    def from_description(cls, description, names):
        """A bank for the named head joints of a ``RobotDescription``."""
        specs = [description.joint(n) for n in names]
        return cls([j.lower for j in specs], [j.upper for j in specs],
                   [j.max_velocity for j in specs], [j.max_acceleration for j in specs],
                   [j.step for j in specs], names=names)

    def __len__(self):
        return len(self.names)

    def reset(self, positions=None, time=0.0):
        """All joints at rest at ``positions`` (rad, rounded to steps; home by default)."""
        n = len(self.names)
        start = np.zeros(n) if positions is None else self.quantize(positions)
        self._x0 = start.copy()
        self._v0 = np.zeros(n)
        self._t0 = np.full(n, float(time))
        self._segments = [[] for _ in range(n)]
        self._targets = start.copy()

    def quantize(self, positions):
        """Positions (rad) rounded to whole steps and kept inside the range."""
        q = np.asarray(positions, dtype=float)
        return np.clip(np.round(q / self.step) * self.step, self._lowest, self._highest)

    def targets(self):
        """The current targets (rad, whole steps)."""
        return self._targets.copy()

    def command(self, targets, time):
        """Send position targets (rad) at ``time`` (s): a dict by name or a full array.

        Joints not named keep their targets. Returns the names whose target lay outside the
        range and was clamped.
        """
        if isinstance(targets, dict):
            items = [(self._index[name], float(value)) for name, value in targets.items()]
        else:
            values = np.asarray(targets, dtype=float).reshape(-1)
            if values.size != len(self.names):
                raise ValueError(f'need {len(self.names)} targets, got {values.size}')
            items = list(enumerate(values))
        clamped = []
        for i, value in items:
            if not math.isfinite(value):
                raise ValueError(f'target of {self.names[i]} is not finite')
            if value < self.lower[i] or value > self.upper[i]:
                clamped.append(self.names[i])
            inside = min(max(value, self.lower[i]), self.upper[i])
            target = float(np.clip(np.round(inside / self.step[i]) * self.step[i],
                                   self._lowest[i], self._highest[i]))
            x, v = self._state(i, time)
            self._x0[i], self._v0[i], self._t0[i] = x, v, float(time)
            self._segments[i] = plan_move(x, v, target, self.max_velocity[i],
                                          self.max_acceleration[i])
            self._targets[i] = target
        return clamped

    def _state(self, i, time):
        """Continuous profile position (rad) and velocity (rad/s) of joint ``i`` at ``time``."""
        x, v = self._x0[i], self._v0[i]
        t = max(0.0, float(time) - self._t0[i])
        for duration, acc in self._segments[i]:
            dt = min(t, duration)
            x += v * dt + 0.5 * acc * dt * dt
            v += acc * dt
            t -= dt
            if t <= 0.0:
                break
        else:
            # Profile complete: at rest exactly on the target.
            if self._segments[i]:
                return float(self._targets[i]), 0.0
        return float(x), float(v)

    def state(self, time):
        """``(positions, velocities)`` at ``time``: whole-step positions (rad), rad/s."""
        xs = np.empty(len(self.names))
        vs = np.empty(len(self.names))
        for i in range(len(self.names)):
            xs[i], vs[i] = self._state(i, time)
        return self.quantize(xs), vs

    def moving(self, time):
        """True for each joint whose profile has not finished at ``time``."""
        out = np.zeros(len(self.names), bool)
        for i in range(len(self.names)):
            total = sum(d for d, _ in self._segments[i])
            out[i] = float(time) - self._t0[i] < total
        return out
