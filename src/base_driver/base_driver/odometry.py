"""Wheel odometry of the differential drive, with covariance and a pose history. No rclpy.

Model
-----
Between two wheel readings the base is taken to move on an arc of constant curvature (both
wheels at constant speed), which is exact for the arc the wheel increments describe: with
arc length ds = r (dphi_l + dphi_r) / 2 and heading change dtheta = r (dphi_r - dphi_l) / D_r,

    x' = x + ds / dtheta * (sin(theta + dtheta) - sin(theta))
    y' = y - ds / dtheta * (cos(theta + dtheta) - cos(theta))

(the straight-line limit when dtheta -> 0). The heading is kept unwrapped (it is a linear
function of the wheel angles), so a goal can say which way to turn past +-pi.

Covariance (the model of Siegwart & Nourbakhsh, "Introduction to Autonomous Mobile Robots",
section 5.2.4): each wheel's rolled distance carries an independent error of variance
``wheel_variance_per_metre * |distance rolled by that wheel|`` (slip, tyre wear, an uncertain
diameter); it is propagated through the Jacobians of the arc step, so the pose covariance grows
with the path and with turning. The twist covariance comes from independent wheel speed errors
of standard deviation ``wheel_velocity_stddev`` (rad/s). The odometry is planar: z, roll and
pitch are exactly zero in the model and carry the small variance :data:`PLANAR_VARIANCE`.
"""

import bisect
from collections import deque
import math

import numpy as np

__all__ = [
    'PLANAR_VARIANCE',
    'arc_step',
    'wrap_angle',
    'quaternion_from_yaw',
    'yaw_from_quaternion',
    'Odometry',
]

#: Variance (m^2, rad^2) reported for z, roll and pitch, which the planar model fixes.
PLANAR_VARIANCE = 1e-9

# Heading changes (rad) below which an arc is integrated as a straight line (the arc formula
# loses precision there; the straight step is exact to second order).
_STRAIGHT = 1e-9


def wrap_angle(angle):
    """``angle`` (rad) wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_yaw(yaw):
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` (rad) about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def yaw_from_quaternion(x, y, z, w):
    """Rotation about z (rad, in [-pi, pi]) of a unit quaternion (x, y, z, w): the heading its
    x axis takes in the plane."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def arc_step(x, y, theta, ds, dtheta):
    """Pose ``(x, y, theta)`` (m, m, rad) after an arc of length ``ds`` (m) turning by
    ``dtheta`` (rad), starting at pose ``(x, y, theta)``."""
    if abs(dtheta) < _STRAIGHT:
        mid = theta + 0.5 * dtheta
        return x + ds * math.cos(mid), y + ds * math.sin(mid), theta + dtheta
    radius = ds / dtheta
    end = theta + dtheta
    return (x + radius * (math.sin(end) - math.sin(theta)),
            y - radius * (math.cos(end) - math.cos(theta)), end)


class Odometry:
    """Pose and twist of ``base_link`` in ``odom`` from absolute wheel angles.

    Parameters
    ----------
    drive : DiffDrive
        Wheel geometry.
    wheel_variance_per_metre : float
        Variance (m^2) of a wheel's rolled distance per metre it rolls, m^2/m.
    wheel_velocity_stddev : float
        Standard deviation of a measured wheel speed, rad/s.
    history_duration : float
        How far back (s) :meth:`pose_at` can look.

    The first reading defines the origin of ``odom`` (REP-105: where the base started).
    """

    def __init__(self, drive, wheel_variance_per_metre=1e-4, wheel_velocity_stddev=0.05,
                 history_duration=2.0):
        for name, value in (('wheel_variance_per_metre', wheel_variance_per_metre),
                            ('wheel_velocity_stddev', wheel_velocity_stddev)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a number >= 0, got {value!r}')
        if not (math.isfinite(history_duration) and history_duration > 0.0):
            raise ValueError(f'history_duration must be > 0 s, got {history_duration!r}')
        self.drive = drive
        self.wheel_variance_per_metre = float(wheel_variance_per_metre)
        self.wheel_velocity_stddev = float(wheel_velocity_stddev)
        self.history_duration = float(history_duration)
        self.reset()

    def reset(self, x=0.0, y=0.0, theta=0.0):
        """Forget everything; the next reading starts at pose ``(x, y, theta)``."""
        self._start = (float(x), float(y), float(theta))
        self.x, self.y, self.theta = self._start
        self.linear = 0.0
        self.angular = 0.0
        self.covariance = np.zeros((3, 3))
        self.wheels = None
        self.stamp = None
        self._times = deque()
        self._poses = deque()

    @property
    def initialized(self):
        """True once a reading has arrived."""
        return self.wheels is not None

    @property
    def pose(self):
        """``(x, y, theta)``: m, m, rad (theta unwrapped)."""
        return self.x, self.y, self.theta

    def update(self, stamp, left, right, rate_left=math.nan, rate_right=math.nan):
        """Integrate a reading: wheel angles (rad) measured at ``stamp`` (s), with the wheel
        speeds (rad/s) if known (NaN: the twist comes from the angle differences).

        Raises ``ValueError`` if ``stamp`` is not newer than the previous reading.
        """
        if self.wheels is None:
            self.wheels = (float(left), float(right))
            self.stamp = float(stamp)
            self._twist_from(rate_left, rate_right, None, 0.0, 0.0)
            self._remember()
            return
        if stamp <= self.stamp:
            raise ValueError(f'stamp {stamp:.6f} s not newer than the last ({self.stamp:.6f} s)')
        dl = left - self.wheels[0]
        dr = right - self.wheels[1]
        ds, dtheta = self.drive.body_increments(dl, dr)
        self._propagate(ds, dtheta, dl, dr)
        self.x, self.y, self.theta = arc_step(self.x, self.y, self.theta, ds, dtheta)
        dt = stamp - self.stamp
        self.wheels = (float(left), float(right))
        self.stamp = float(stamp)
        self._twist_from(rate_left, rate_right, dt, ds, dtheta)
        self._remember()

    def rebase(self, stamp, left, right):
        """Take wheel angles (rad) at ``stamp`` (s) as the new reference without moving the
        pose: the encoders were reset. The twist becomes zero."""
        self.wheels = (float(left), float(right))
        self.stamp = float(stamp)
        self.linear = self.angular = 0.0
        self._remember()

    def _twist_from(self, rate_left, rate_right, dt, ds, dtheta):
        if math.isfinite(rate_left) and math.isfinite(rate_right):
            self.linear, self.angular = self.drive.twist(rate_left, rate_right)
        elif dt:
            self.linear, self.angular = ds / dt, dtheta / dt
        else:
            self.linear, self.angular = 0.0, 0.0

    def _propagate(self, ds, dtheta, dl, dr):
        r = self.drive.wheel_radius
        b = self.drive.wheel_separation
        mid = self.theta + 0.5 * dtheta
        c, s = math.cos(mid), math.sin(mid)
        f_pose = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
        # d(x, y, theta) / d(rolled distance of the right wheel, of the left wheel)
        k = ds / (2.0 * b)
        f_wheels = np.array([[0.5 * c - k * s, 0.5 * c + k * s],
                             [0.5 * s + k * c, 0.5 * s - k * c],
                             [1.0 / b, -1.0 / b]])
        q = self.wheel_variance_per_metre * np.diag([abs(dr) * r, abs(dl) * r])
        self.covariance = f_pose @ self.covariance @ f_pose.T + f_wheels @ q @ f_wheels.T

    def _remember(self):
        self._times.append(self.stamp)
        self._poses.append(self.pose)
        # Keep one reading older than the window so the window's start can be interpolated.
        while len(self._times) > 2 and self._times[1] < self.stamp - self.history_duration:
            self._times.popleft()
            self._poses.popleft()

    def twist_covariance(self):
        """2 x 2 covariance of (linear m/s, angular rad/s) from the wheel speed errors."""
        r = self.drive.wheel_radius
        b = self.drive.wheel_separation
        var = self.wheel_velocity_stddev ** 2
        return np.diag([0.5 * r * r * var, 2.0 * r * r * var / (b * b)])

    def pose_covariance_6x6(self):
        """Row-major 36 values: covariance of (x, y, z, roll, pitch, yaw) as nav_msgs wants."""
        out = np.diag([0.0, 0.0, PLANAR_VARIANCE, PLANAR_VARIANCE, PLANAR_VARIANCE, 0.0])
        idx = [0, 1, 5]
        out[np.ix_(idx, idx)] = self.covariance
        return out.ravel().tolist()

    def twist_covariance_6x6(self):
        """Row-major 36 values: covariance of (vx, vy, vz, wx, wy, wz) in ``base_link``."""
        out = np.diag([0.0, PLANAR_VARIANCE, PLANAR_VARIANCE, PLANAR_VARIANCE,
                       PLANAR_VARIANCE, 0.0])
        idx = [0, 5]
        out[np.ix_(idx, idx)] = self.twist_covariance()
        return out.ravel().tolist()

    @property
    def oldest_stamp(self):
        """Stamp (s) of the oldest pose in the history, or None."""
        return self._times[0] if self._times else None

    def pose_at(self, stamp):
        """``(x, y, theta)`` at ``stamp`` (s), interpolated in the history; the newest pose for
        a stamp after the newest reading; None before the history starts."""
        if not self._times or stamp < self._times[0]:
            return None
        if stamp >= self._times[-1]:
            return self._poses[-1]
        i = bisect.bisect_right(self._times, stamp)
        t0, t1 = self._times[i - 1], self._times[i]
        p0, p1 = self._poses[i - 1], self._poses[i]
        w = (stamp - t0) / (t1 - t0)
        return tuple(a + w * (b - a) for a, b in zip(p0, p1))
