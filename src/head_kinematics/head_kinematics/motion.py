"""Time-optimal rest-to-rest motion of a joint with speed and acceleration limits. No rclpy.

The stepper drivers of the head follow this profile (the simulator's :mod:`sim_bridge.stepper`
emulates them), and the gaze controller asks of each head command only a time the profile can
achieve (a ``time_from_start`` a trajectory controller can follow).
"""

import math

import numpy as np

__all__ = ['move_duration', 'plan_move', 'profile_duration']


def move_duration(distance, max_velocity, max_acceleration):
    """Time (s) of a rest-to-rest move of ``distance`` (rad) with the trapezoidal profile."""
    d = abs(float(distance))
    v, a = float(max_velocity), float(max_acceleration)
    if d >= v * v / a:
        return d / v + v / a
    return 2.0 * math.sqrt(d / a)


def plan_move(x0, v0, target, max_velocity, max_acceleration):
    """Segments ``[(duration s, acceleration rad/s^2), ...]`` from (x0, v0) to rest at target.

    The time-optimal bang-coast-bang profile with ``|v| <= max_velocity``; if the joint cannot
    stop before the target it brakes past it and comes back.
    """
    vmax, a = float(max_velocity), float(max_acceleration)
    v0 = float(np.clip(v0, -vmax, vmax))
    e = float(target) - float(x0)
    if e == 0.0 and v0 == 0.0:
        return []
    s = 1.0 if (e > 0.0 or (e == 0.0 and v0 < 0.0)) else -1.0
    e, w = s * e, s * v0  # in the frame where the target lies ahead (e >= 0)
    segments = []
    if w > 0.0 and w * w / (2.0 * a) > e:
        # Too fast to stop in time: brake to rest beyond the target, then come back.
        t_brake = w / a
        segments.append((t_brake, -s * a))
        overshoot = w * w / (2.0 * a) - e
        back = plan_move(0.0, 0.0, -s * overshoot, vmax, a)
        return segments + back
    # Accelerate to the peak speed, coast, brake: distance (2 vp^2 - w^2) / (2 a) = e.
    vp = math.sqrt(max(0.0, (2.0 * a * e + w * w) / 2.0))
    coast = 0.0
    if vp > vmax:
        vp = vmax
        coast = (e - (2.0 * vmax * vmax - w * w) / (2.0 * a)) / vmax
    if vp > w:
        segments.append(((vp - w) / a, s * a))
    if coast > 0.0:
        segments.append((coast, 0.0))
    segments.append((vp / a, -s * a))
    return [seg for seg in segments if seg[0] > 0.0]


def profile_duration(x0, v0, target, max_velocity, max_acceleration):
    """Time (s) the time-optimal profile from (``x0`` rad, ``v0`` rad/s) takes to rest at
    ``target`` (rad); see :func:`plan_move`."""
    return float(sum(d for d, _ in plan_move(x0, v0, target, max_velocity, max_acceleration)))
