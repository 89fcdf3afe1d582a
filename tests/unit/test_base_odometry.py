"""Wheel odometry: exact arcs, closed paths close, covariance grows, history interpolates."""

import math

from base_driver.diff_drive import DiffDrive
from base_driver.odometry import (arc_step, Odometry, quaternion_from_yaw, wrap_angle,
                                  yaw_from_quaternion)
from head_kinematics.description import load_description
import numpy as np
import pytest

DRIVE = DiffDrive.from_base(load_description().base)


def drive_path(odom, segments, steps_per_segment, t0=0.0, dt=0.01):
    """Feed ideal wheel angles of ``[('turn', yaw) | ('straight', m)]`` segments."""
    left, right = odom.wheels if odom.initialized else (0.0, 0.0)
    t = t0
    if not odom.initialized:
        odom.update(t, left, right)
    for kind, amount in segments:
        if kind == 'turn':
            dl, dr = DRIVE.wheel_angles_for_rotation(amount)
        else:
            dl, dr = DRIVE.wheel_angles_for_straight(amount)
        for k in range(steps_per_segment):
            t += dt
            odom.update(t, left + dl * (k + 1) / steps_per_segment,
                        right + dr * (k + 1) / steps_per_segment)
        left, right = left + dl, right + dr
    return t


@pytest.mark.parametrize('steps', [1, 7, 100])
def test_closed_square_returns_to_the_start(steps):
    odom = Odometry(DRIVE)
    square = [('straight', 1.25), ('turn', math.pi / 2)] * 4
    drive_path(odom, square, steps)
    x, y, theta = odom.pose
    assert math.hypot(x, y) < 1e-9
    assert theta == pytest.approx(2 * math.pi, abs=1e-9)   # unwrapped: one full turn left
    assert wrap_angle(theta) == pytest.approx(0.0, abs=1e-9)


def test_square_corners_are_where_the_geometry_puts_them():
    odom = Odometry(DRIVE)
    drive_path(odom, [('straight', 1.0), ('turn', math.pi / 2), ('straight', 0.5)], 13)
    assert odom.pose == pytest.approx((1.0, 0.5, math.pi / 2), abs=1e-9)


@pytest.mark.parametrize('steps', [3, 50])
def test_constant_curvature_arc_is_exact(steps):
    # Both wheels at constant (different) speeds: a circle of radius R about (0, R).
    radius, sweep = 0.8, 1.3 * math.pi
    half = 0.5 * DRIVE.wheel_separation
    r = DRIVE.wheel_radius
    odom = Odometry(DRIVE)
    odom.update(0.0, 0.0, 0.0)
    for k in range(1, steps + 1):
        a = sweep * k / steps
        odom.update(0.1 * k, (radius - half) * a / r, (radius + half) * a / r)
    expected = (radius * math.sin(sweep), radius * (1.0 - math.cos(sweep)), sweep)
    assert odom.pose == pytest.approx(expected, abs=1e-12)


def test_arc_step_straight_limit():
    assert arc_step(1.0, 2.0, 0.5, 0.3, 0.0) == pytest.approx(
        (1.0 + 0.3 * math.cos(0.5), 2.0 + 0.3 * math.sin(0.5), 0.5))
    # Continuity between the straight branch and the arc formula.
    assert arc_step(0.0, 0.0, 0.2, 1.0, 2e-9) == pytest.approx(
        arc_step(0.0, 0.0, 0.2, 1.0, 1e-6), abs=1e-6)


def test_twist_from_rates_and_from_differences():
    odom = Odometry(DRIVE)
    odom.update(0.0, 0.0, 0.0)
    rate = 0.5 / DRIVE.wheel_radius       # 0.5 m/s straight
    odom.update(0.1, 0.1 * rate, 0.1 * rate, rate, rate)
    assert (odom.linear, odom.angular) == pytest.approx((0.5, 0.0))
    odom.update(0.3, 0.1 * rate, 0.1 * rate)    # stopped, no rates given
    assert (odom.linear, odom.angular) == pytest.approx((0.0, 0.0))


def test_old_or_repeated_stamp_is_refused():
    odom = Odometry(DRIVE)
    odom.update(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='not newer'):
        odom.update(1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match='not newer'):
        odom.update(0.5, 1.0, 1.0)
    assert odom.pose == (0.0, 0.0, 0.0)


def test_covariance_grows_with_the_path_and_stays_symmetric():
    odom = Odometry(DRIVE, wheel_variance_per_metre=1e-4)
    drive_path(odom, [('straight', 1.0)], 20)
    cov1 = odom.covariance.copy()
    # Straight along x: the two wheel errors add up along x (k d / 2 for each wheel's half)
    # and the heading error they cause spreads sideways.
    assert cov1[0, 0] == pytest.approx(0.5 * 1e-4 * 1.0, rel=1e-6)
    assert cov1[1, 1] > 0.0 and cov1[2, 2] > 0.0
    drive_path(odom, [('turn', math.pi), ('straight', 1.0)], 20, t0=odom.stamp)
    cov2 = odom.covariance
    assert np.allclose(cov2, cov2.T)
    assert np.all(np.linalg.eigvalsh(cov2) >= -1e-15)
    assert np.trace(cov2) > np.trace(cov1)
    pose6 = np.array(odom.pose_covariance_6x6()).reshape(6, 6)
    assert pose6[0, 0] == cov2[0, 0] and pose6[5, 5] == cov2[2, 2] and pose6[0, 5] == cov2[0, 2]
    assert pose6[2, 2] > 0.0   # planar dimensions filled, not zero
    twist6 = np.array(odom.twist_covariance_6x6()).reshape(6, 6)
    assert twist6[0, 0] > 0.0 and twist6[5, 5] > 0.0


def test_pose_at_interpolates_and_forgets_old_poses():
    odom = Odometry(DRIVE, history_duration=1.0)
    odom.update(10.0, 0.0, 0.0)
    step = DRIVE.wheel_angles_for_straight(0.1)[0]
    for k in range(1, 31):                 # 0.1 m every 0.1 s for 3 s
        odom.update(10.0 + 0.1 * k, step * k, step * k)
    assert odom.pose_at(12.55)[0] == pytest.approx(2.55)
    assert odom.pose_at(99.0) == odom.pose          # after the newest: the newest
    assert odom.pose_at(11.0) is None               # forgotten
    assert odom.oldest_stamp <= 13.0 - 1.0


def test_quaternion_helpers():
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        assert yaw_from_quaternion(*quaternion_from_yaw(yaw)) == pytest.approx(yaw)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
