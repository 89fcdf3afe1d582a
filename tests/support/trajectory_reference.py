"""What a joint_trajectory_controller makes of one trajectory message, for tests that play the
wheels: Jazzy's sampling with positions and velocities (cubic from the measured state at the
message's arrival to its first point, unless that point is already due then; cubic between
points; the last point output as it is). No ROS."""

import numpy as np

__all__ = ['hermite', 'TrajectoryReference']


def hermite(t0, p0, v0, t1, p1, v1, t):
    """Position and velocity at ``t`` on the cubic through ``p0`` moving at ``v0`` at time
    ``t0`` and ``p1`` moving at ``v1`` at ``t1`` (values or arrays; s, rad, rad/s)."""
    h = t1 - t0
    u = (t - t0) / h
    u2, u3 = u * u, u * u * u
    pos = ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * h * v0 +
           (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * h * v1)
    vel = ((6 * u2 - 6 * u) * p0 / h + (3 * u2 - 4 * u + 1) * v0 +
           (-6 * u2 + 6 * u) * p1 / h + (3 * u2 - 2 * u) * v1)
    return pos, vel


class TrajectoryReference:
    """The reference of one message received at ``arrival`` (s) with the joints at ``p0``
    moving at ``v0``; ``points`` ``[(time_from_start s, positions, velocities), ...]`` are due
    at ``stamp`` + time_from_start (``stamp`` None: the arrival). When the first point is
    already due at the arrival the measured state plays no part: the reference runs between
    the points from the last one due on."""

    def __init__(self, arrival, p0, v0, points=(), stamp=None):
        start = arrival if stamp is None else stamp
        knots = [(start + t, np.array(p, float), np.array(v, float)) for t, p, v in points]
        if knots and knots[0][0] <= arrival:
            while len(knots) > 1 and knots[1][0] <= arrival:
                knots.pop(0)
            self.knots = knots
        else:
            self.knots = [(arrival, np.array(p0, float), np.array(v0, float))] + knots

    def sample(self, t):
        """``(positions, velocities)`` at ``t`` (s): the state at arrival before it, the last
        point from its time on."""
        if t <= self.knots[0][0]:
            return self.knots[0][1], self.knots[0][2]
        for a, b in zip(self.knots, self.knots[1:]):
            if t < b[0]:
                if b[0] <= a[0]:
                    return b[1], b[2]
                return hermite(*a, *b, t)
        return self.knots[-1][1], self.knots[-1][2]
