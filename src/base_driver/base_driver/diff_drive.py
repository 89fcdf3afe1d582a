"""Differential-drive kinematics: wheel angles from base motions and back. No rclpy.

Conventions (REP-103): ``base_link`` x forward, y left, z up; yaw counter-clockwise (turning
left) positive. Wheel angles are positive when that wheel rolls the base forward. With wheel
separation D_r (between the contact points) and wheel diameter d_w (radius r = d_w / 2):

* rotation in place by ``yaw``: left wheel -(D_r / d_w) * yaw, right wheel +(D_r / d_w) * yaw
  (paper 002, section 4: each wheel travels (D_r / 2) * yaw along its circle);
* straight run of ``L`` metres: both wheels 2 L / d_w;
* in general the base's arc length ``s`` and heading ``theta`` are linear in the wheel angles:
  s = r (phi_l + phi_r) / 2, theta = r (phi_r - phi_l) / D_r.
"""

from dataclasses import dataclass
import math

__all__ = [
    'DiffDrive',
    'MotionLimits',
    'STOP_DECELERATION_SHARE',
    'check_limits',
    'default_stop_deceleration',
    'limits_from_base',
]


def _check_positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class DiffDrive:
    """The wheel geometry of a differential drive.

    Parameters
    ----------
    wheel_separation : float
        D_r, distance between the wheel contact points, m.
    wheel_diameter : float
        d_w, m.
    """

    wheel_separation: float
    wheel_diameter: float

    def __post_init__(self):
        _check_positive('wheel_separation', self.wheel_separation)
        _check_positive('wheel_diameter', self.wheel_diameter)

    @classmethod
    def from_base(cls, base):
        """The geometry of a :class:`head_kinematics.description.BaseSpec`."""
        return cls(float(base.wheel_separation), float(base.wheel_diameter))

    @property
    def wheel_radius(self):
        """r = d_w / 2, m."""
        return 0.5 * self.wheel_diameter

    def wheel_angles_for_rotation(self, yaw):
        """``(left, right)`` wheel angle changes (rad) that turn the base in place by ``yaw``
        (rad, counter-clockwise positive): ``(-(D_r / d_w) yaw, +(D_r / d_w) yaw)``."""
        k = self.wheel_separation / self.wheel_diameter
        return -k * yaw, k * yaw

    def wheel_angles_for_straight(self, distance):
        """``(left, right)`` wheel angle changes (rad) of a straight run of ``distance`` (m):
        both ``2 L / d_w``."""
        angle = 2.0 * distance / self.wheel_diameter
        return angle, angle

    def wheel_increments(self, ds, dtheta):
        """``(dphi_left, dphi_right)`` (rad) of an arc of length ``ds`` (m) turning by
        ``dtheta`` (rad): the sum of the straight and the in-place parts."""
        left_rot, right_rot = self.wheel_angles_for_rotation(dtheta)
        straight, _ = self.wheel_angles_for_straight(ds)
        return straight + left_rot, straight + right_rot

    def body_increments(self, dphi_left, dphi_right):
        """``(ds, dtheta)``: arc length (m) and heading change (rad) of wheel angle changes
        (rad); the inverse of :meth:`wheel_increments`."""
        r = self.wheel_radius
        return (0.5 * r * (dphi_left + dphi_right),
                r * (dphi_right - dphi_left) / self.wheel_separation)

    def wheel_rates(self, linear, angular):
        """``(left, right)`` wheel rates (rad/s) of a base twist: ``linear`` (m/s) along x,
        ``angular`` (rad/s) about z."""
        return self.wheel_increments(linear, angular)

    def twist(self, rate_left, rate_right):
        """``(linear, angular)`` base twist (m/s, rad/s) of wheel rates (rad/s)."""
        return self.body_increments(rate_left, rate_right)

    def max_wheel_rate(self, linear, angular):
        """Largest wheel speed magnitude (rad/s) of a base twist (m/s, rad/s)."""
        left, right = self.wheel_rates(linear, angular)
        return max(abs(left), abs(right))

    def scale_to_wheel_limit(self, linear, angular, wheel_max_velocity):
        """``(linear, angular, scale)``: the twist scaled down (same curvature) so that no
        wheel exceeds ``wheel_max_velocity`` (rad/s); ``scale`` is 1 when it already fits."""
        peak = self.max_wheel_rate(linear, angular)
        if peak <= wheel_max_velocity:
            return linear, angular, 1.0
        scale = wheel_max_velocity / peak
        return linear * scale, angular * scale, scale


@dataclass(frozen=True)
class MotionLimits:
    """Speed and acceleration limits of the base's motion profiles.

    Attributes (all > 0): ``linear_velocity`` m/s, ``linear_acceleration`` m/s^2,
    ``yaw_rate`` rad/s, ``yaw_acceleration`` rad/s^2 (the rotate-then-drive profile and the
    cmd_vel integrator), ``stop_deceleration`` m/s^2 at the rim of the faster wheel (stops
    after a timeout, a stop goal or the watchdog).
    """

    linear_velocity: float
    linear_acceleration: float
    yaw_rate: float
    yaw_acceleration: float
    stop_deceleration: float

    def __post_init__(self):
        for name in ('linear_velocity', 'linear_acceleration', 'yaw_rate', 'yaw_acceleration',
                     'stop_deceleration'):
            _check_positive(name, getattr(self, name))


#: Share of the wheels' acceleration limit a stop uses by default: a servo following a stream
#: that brakes at its very limit has nothing left to correct its tracking error with, and runs
#: past the stop and back (by about 1 mm on the reference robot); 10 % keeps it within 0.1 mm.
STOP_DECELERATION_SHARE = 0.9


def default_stop_deceleration(base):
    """The default ``stop_deceleration`` (m/s^2): :data:`STOP_DECELERATION_SHARE` of the rim
    acceleration the wheels allow."""
    return STOP_DECELERATION_SHARE * limits_from_base(base)['stop_deceleration'][0]


def limits_from_base(base):
    """The largest limits the wheels allow: ``{name: (max, unit)}`` for each field of
    :class:`MotionLimits`, from a BaseSpec (wheel speed and acceleration limits, rim speed).

    ``linear_velocity`` is also capped by ``base.max_linear_velocity``.
    """
    drive = DiffDrive.from_base(base)
    r = drive.wheel_radius
    half = 0.5 * drive.wheel_separation
    rim_speed = base.wheel_max_velocity * r
    rim_accel = base.wheel_max_acceleration * r
    return {
        'linear_velocity': (min(rim_speed, base.max_linear_velocity), 'm/s'),
        'linear_acceleration': (rim_accel, 'm/s^2'),
        'yaw_rate': (rim_speed / half, 'rad/s'),
        'yaw_acceleration': (rim_accel / half, 'rad/s^2'),
        'stop_deceleration': (rim_accel, 'm/s^2'),
    }


def check_limits(limits, base, tolerance=1e-9):
    """Raise ``ValueError`` unless ``limits`` (MotionLimits) fit the wheels of ``base``.

    Each limit must be within :func:`limits_from_base`, and the linear and yaw accelerations
    together must not ask a wheel for more than ``wheel_max_acceleration`` (rad/s^2): the
    cmd_vel integrator may change both at once.
    """
    bounds = limits_from_base(base)
    for name, (bound, unit) in bounds.items():
        value = getattr(limits, name)
        if value > bound * (1.0 + tolerance):
            raise ValueError(f'{name} = {value!r} {unit} exceeds what the wheels allow '
                             f'({bound:.6g} {unit})')
    drive = DiffDrive.from_base(base)
    combined = drive.max_wheel_rate(limits.linear_acceleration, limits.yaw_acceleration)
    if combined > base.wheel_max_acceleration * (1.0 + tolerance):
        raise ValueError(
            f'linear_acceleration {limits.linear_acceleration!r} m/s^2 with yaw_acceleration '
            f'{limits.yaw_acceleration!r} rad/s^2 ask a wheel for {combined:.4g} rad/s^2, more '
            f'than wheel_max_acceleration {base.wheel_max_acceleration!r} rad/s^2')
    return limits
