"""Wheel formulas of the differential drive (paper 002 section 4, docs/gaze_math.md A.8)."""

import math

from base_driver.diff_drive import check_limits, DiffDrive, limits_from_base, MotionLimits
from head_kinematics.description import load_description
import numpy as np
import pytest

BASE = load_description().base
DRIVE = DiffDrive.from_base(BASE)


def test_geometry_comes_from_the_description():
    assert DRIVE.wheel_separation == BASE.wheel_separation
    assert DRIVE.wheel_diameter == BASE.wheel_diameter


@pytest.mark.parametrize('yaw', [math.pi / 2, -math.pi / 2, 0.3, -2.5, 2 * math.pi])
def test_rotation_in_place_turns_the_wheels_by_the_papers_formula(yaw):
    left, right = DRIVE.wheel_angles_for_rotation(yaw)
    k = BASE.wheel_separation / BASE.wheel_diameter
    # Paper 002 section 4: counter-clockwise positive, wheels in opposite directions.
    assert left == pytest.approx(-k * yaw)
    assert right == pytest.approx(k * yaw)
    # Rolling without slip: each contact point runs a circle of radius D_r / 2 about the
    # centre, so the rim travels (D_r / 2) |yaw|.
    rim = 0.5 * BASE.wheel_diameter
    assert abs(right) * rim == pytest.approx(0.5 * BASE.wheel_separation * abs(yaw))


def test_quarter_turn_numbers_of_the_reference_robot():
    # D_r = 0.40 m, d_w = 0.15 m: a 90 deg left turn is 4.18879 rad on each wheel.
    left, right = DRIVE.wheel_angles_for_rotation(math.radians(90.0))
    assert (left, right) == pytest.approx((-4.1887902, 4.1887902), abs=1e-6)


@pytest.mark.parametrize('distance', [1.0, -0.4, 2.2, 0.0])
def test_straight_run_turns_both_wheels_by_2l_over_dw(distance):
    left, right = DRIVE.wheel_angles_for_straight(distance)
    assert left == right == pytest.approx(2.0 * distance / BASE.wheel_diameter)
    # One metre is 1 / (pi d_w) revolutions.
    if distance == 1.0:
        assert left / (2 * math.pi) == pytest.approx(1.0 / (math.pi * BASE.wheel_diameter))


def test_body_increments_invert_wheel_increments():
    rng = np.random.default_rng(6)
    for ds, dtheta in rng.uniform(-2.0, 2.0, size=(50, 2)):
        left, right = DRIVE.wheel_increments(ds, dtheta)
        assert DRIVE.body_increments(left, right) == pytest.approx((ds, dtheta), abs=1e-12)


def test_twist_of_wheel_rates():
    r = 0.5 * BASE.wheel_diameter
    assert DRIVE.twist(10.0, 10.0) == pytest.approx((10.0 * r, 0.0))
    # Right wheel forward, left back: a left turn at 2 r w / D_r.
    assert DRIVE.twist(-4.0, 4.0) == pytest.approx((0.0, 2 * r * 4.0 / BASE.wheel_separation))
    assert DRIVE.wheel_rates(*DRIVE.twist(3.0, -1.0)) == pytest.approx((3.0, -1.0))


def test_scaling_to_the_wheel_limit_keeps_the_curvature():
    lin, ang, scale = DRIVE.scale_to_wheel_limit(2.0, 3.0, BASE.wheel_max_velocity)
    assert scale < 1.0
    assert DRIVE.max_wheel_rate(lin, ang) == pytest.approx(BASE.wheel_max_velocity)
    assert ang / lin == pytest.approx(3.0 / 2.0)
    assert DRIVE.scale_to_wheel_limit(0.1, 0.1, BASE.wheel_max_velocity) == (0.1, 0.1, 1.0)


def test_limits_follow_the_wheel_servo():
    bounds = limits_from_base(BASE)
    r = 0.5 * BASE.wheel_diameter
    assert bounds['linear_velocity'][0] <= 1.0
    assert bounds['linear_velocity'][0] == pytest.approx(
        min(BASE.wheel_max_velocity * r, BASE.max_linear_velocity))
    assert bounds['yaw_rate'][0] == pytest.approx(
        BASE.wheel_max_velocity * r / (0.5 * BASE.wheel_separation))
    assert bounds['stop_deceleration'][0] == pytest.approx(BASE.wheel_max_acceleration * r)


def test_check_limits_refuses_what_the_wheels_cannot_do():
    bounds = {k: v for k, (v, _) in limits_from_base(BASE).items()}
    ok = MotionLimits(bounds['linear_velocity'], 0.5 * bounds['linear_acceleration'], 1.0,
                      0.5 * bounds['yaw_acceleration'], bounds['stop_deceleration'])
    assert check_limits(ok, BASE) is ok
    with pytest.raises(ValueError, match='linear_velocity'):
        check_limits(MotionLimits(1.2, 0.5, 1.0, 1.0, 1.0), BASE)
    # Each acceleration alone fits, both together ask a wheel for more than it has.
    both = MotionLimits(0.5, 0.9 * bounds['linear_acceleration'], 1.0,
                        0.9 * bounds['yaw_acceleration'], 1.0)
    with pytest.raises(ValueError, match='wheel_max_acceleration'):
        check_limits(both, BASE)


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match='wheel_diameter'):
        DiffDrive(0.4, 0.0)
    with pytest.raises(ValueError, match='wheel_separation'):
        DiffDrive(float('nan'), 0.15)
    with pytest.raises(ValueError, match='yaw_rate'):
        MotionLimits(1.0, 1.0, -1.0, 1.0, 1.0)
