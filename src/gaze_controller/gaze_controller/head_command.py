"""The head command's timing: a ``time_from_start`` the head joints can achieve. No rclpy.

A head command is one trajectory point for the six head joints with a zero start stamp, so a
joint_trajectory_controller starts it at its arrival and interpolates from the measured joint
angles then. Its ``time_from_start`` says when the point is to be reached: as soon as the
joints can, since the pose is already solved for the target predicted at the instant the
commands act. A joint cannot be made faster than its stepper, so each needs at least the time of
its time-optimal profile (speed and acceleration limits) from where it is, at the speed it has,
to rest on its target; the command asks that of its slowest joint, and never less than a
floor (``head_command_min_time``), so the controller never asks a joint to move faster than it
can and the interpolated reference stays one the steppers follow.
"""

import math

import numpy as np

from head_kinematics.motion import profile_duration

__all__ = ['head_command_time']


def head_command_time(measured, velocity, target, max_velocity, max_acceleration, shortest):
    """``time_from_start`` (s) of a head command from ``measured`` to ``target``.

    Parameters
    ----------
    measured, target : array-like (6,)
        Joint angles now and commanded, rad.
    velocity : array-like (6,) or None
        The joints' speeds (rad/s); None or NaN entries count as at rest.
    max_velocity, max_acceleration : array-like (6,)
        The joints' limits, rad/s and rad/s^2 (positive).
    shortest : float
        The shortest time (s) given.
    """
    q = np.asarray(measured, dtype=float).reshape(-1)
    goal = np.asarray(target, dtype=float).reshape(-1)
    v = np.zeros(q.size) if velocity is None else np.nan_to_num(
        np.asarray(velocity, dtype=float).reshape(-1), nan=0.0)
    vmax = np.asarray(max_velocity, dtype=float).reshape(-1)
    amax = np.asarray(max_acceleration, dtype=float).reshape(-1)
    if not (q.size == goal.size == v.size == vmax.size == amax.size):
        raise ValueError(f'measured, velocity, target and limits must have one size each, got '
                         f'{q.size}, {v.size}, {goal.size}, {vmax.size}, {amax.size}')
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(goal))):
        raise ValueError('measured and target joint angles must be finite')
    if not (np.all(vmax > 0.0) and np.all(amax > 0.0)):
        raise ValueError('max_velocity and max_acceleration must be positive')
    if not (math.isfinite(shortest) and shortest >= 0.0):
        raise ValueError(f'shortest must be a non-negative number of seconds, got '
                         f'{shortest!r}')
    need = max((profile_duration(x, w, g, vm, am)
                for x, w, g, vm, am in zip(q, np.clip(v, -vmax, vmax), goal, vmax, amax)),
               default=0.0)
    return max(float(shortest), need)
