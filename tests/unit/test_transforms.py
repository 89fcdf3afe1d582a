"""Frame helpers: rotations, ROS-order quaternions, and the paper <-> REP-103 conversions."""

import math

import numpy as np
import pybullet
import pytest

from head_kinematics.transforms import (
    angle_between, camstyle_from_rep103, check_transform, closest_points_on_lines,
    HEADSTYLE_OPTICAL_TO_ROS_OPTICAL, headstyle_from_rep103, invert_transform,
    matrix_from_quaternion_xyzw, matrix_from_rpy, paper_angles_from_ros, paper_pan_matrix,
    paper_tilt_matrix, quaternion_xyzw_from_matrix, REP103_TO_CAMSTYLE, REP103_TO_HEADSTYLE,
    rep103_from_camstyle, rep103_from_headstyle, ros_angles_from_paper, rot_x, rot_y, rot_z,
    rotation_about_axis, rpy_from_matrix, transform_from, transform_from_xyz_quaternion_xyzw,
    transform_from_xyz_rpy, transform_point, xyz_quaternion_xyzw_from_transform)


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return [matrix_from_quaternion_xyzw(v) for v in q]


def rotation_error(A, B):
    """Angle (rad) of the rotation taking A to B."""
    q = quaternion_xyzw_from_matrix(A.T @ B)
    return 2.0 * math.atan2(np.linalg.norm(q[:3]), abs(q[3]))


# -- elementary rotations ---------------------------------------------------------------------


def test_elementary_rotations_are_right_handed():
    x, y, z = np.eye(3)
    quarter = math.pi / 2
    np.testing.assert_allclose(rot_z(quarter) @ x, y, atol=1e-15)
    np.testing.assert_allclose(rot_x(quarter) @ y, z, atol=1e-15)
    np.testing.assert_allclose(rot_y(quarter) @ z, x, atol=1e-15)


def test_rotation_about_axis_matches_elementary_rotations_and_fixes_its_axis():
    rng = np.random.default_rng(1)
    for angle in rng.uniform(-math.pi, math.pi, 20):
        np.testing.assert_allclose(rotation_about_axis((1, 0, 0), angle), rot_x(angle),
                                   atol=1e-15)
        np.testing.assert_allclose(rotation_about_axis((0, 2, 0), angle), rot_y(angle),
                                   atol=1e-15)
        np.testing.assert_allclose(rotation_about_axis((0, 0, -1), angle), rot_z(-angle),
                                   atol=1e-15)
        axis = rng.normal(size=3)
        R = rotation_about_axis(axis, angle)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(R @ axis, axis, atol=1e-14)
        assert rotation_error(np.eye(3), R) == pytest.approx(abs(angle), abs=1e-12)


@pytest.mark.parametrize('axis', [(0, 0, 0), (1, 0), (np.nan, 0, 1)])
def test_rotation_about_axis_rejects_bad_axes(axis):
    with pytest.raises(ValueError, match='axis'):
        rotation_about_axis(axis, 0.1)


# -- roll, pitch, yaw -------------------------------------------------------------------------


def test_rpy_is_the_urdf_convention_of_pybullet():
    rng = np.random.default_rng(2)
    for rpy in rng.uniform(-3.0, 3.0, (50, 3)):
        R_bullet = np.array(pybullet.getMatrixFromQuaternion(
            pybullet.getQuaternionFromEuler(rpy))).reshape(3, 3)
        np.testing.assert_allclose(matrix_from_rpy(rpy), R_bullet, atol=1e-6)


def test_rpy_round_trip_including_gimbal_lock():
    rng = np.random.default_rng(3)
    cases = list(rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (100, 3)))
    cases += [(0.3, math.pi / 2, -0.4), (-1.0, -math.pi / 2, 2.0)]
    for rpy in cases:
        R = matrix_from_rpy(rpy)
        back = rpy_from_matrix(R)
        assert -math.pi / 2 <= back[1] <= math.pi / 2
        np.testing.assert_allclose(matrix_from_rpy(back), R, atol=1e-12)


# -- quaternions (x, y, z, w) -----------------------------------------------------------------


def test_quaternion_is_in_ros_order_like_pybullet():
    rng = np.random.default_rng(4)
    for rpy in rng.uniform(-3.0, 3.0, (50, 3)):
        q_bullet = np.array(pybullet.getQuaternionFromEuler(rpy))
        q = quaternion_xyzw_from_matrix(matrix_from_rpy(rpy))
        # Same rotation; q and -q are the same, ours keeps w >= 0.
        sign = 1.0 if q_bullet[3] >= 0.0 else -1.0
        np.testing.assert_allclose(q, sign * q_bullet, atol=1e-7)


def test_quaternion_of_a_known_rotation():
    # A quarter turn about z: (0, 0, sin 45, cos 45) in (x, y, z, w).
    q = quaternion_xyzw_from_matrix(rot_z(math.pi / 2))
    np.testing.assert_allclose(q, [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)


def test_quaternion_round_trips_cover_every_branch():
    rng = np.random.default_rng(5)
    rotations = random_rotations(rng, 300)
    # Half turns and near half turns: trace <= 0, each diagonal element the largest once.
    for axis in np.eye(3):
        for angle in (math.pi, math.pi - 1e-7, -math.pi + 0.3):
            rotations.append(rotation_about_axis(axis, angle))
    rotations.append(rotation_about_axis((1, 1, 1), math.pi))
    for R in rotations:
        q = quaternion_xyzw_from_matrix(R)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        assert q[3] >= 0.0
        np.testing.assert_allclose(matrix_from_quaternion_xyzw(q), R, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quaternion_xyzw(-q), R, atol=1e-12)


def test_matrix_from_quaternion_normalises_and_rejects_bad_input():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    np.testing.assert_allclose(matrix_from_quaternion_xyzw(5.0 * q),
                               matrix_from_quaternion_xyzw(q), atol=1e-15)
    with pytest.raises(ValueError, match='non-zero'):
        matrix_from_quaternion_xyzw([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='x, y, z, w'):
        matrix_from_quaternion_xyzw([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='finite'):
        matrix_from_quaternion_xyzw([np.nan, 0.0, 0.0, 1.0])


def test_pose_round_trip_through_position_and_quaternion():
    rng = np.random.default_rng(6)
    for R in random_rotations(rng, 20):
        T = transform_from(R, rng.normal(size=3))
        xyz, q = xyz_quaternion_xyzw_from_transform(T)
        np.testing.assert_allclose(transform_from_xyz_quaternion_xyzw(xyz, q), T, atol=1e-12)


# -- homogeneous transforms -------------------------------------------------------------------


def test_invert_and_map_points():
    rng = np.random.default_rng(7)
    Ts = np.array([transform_from(R, rng.normal(size=3)) for R in random_rotations(rng, 10)])
    inv = invert_transform(Ts)
    for T, T_inv in zip(Ts, inv):
        np.testing.assert_allclose(T @ T_inv, np.eye(4), atol=1e-12)
        points = rng.normal(size=(5, 3))
        np.testing.assert_allclose(transform_point(T_inv, transform_point(T, points)), points,
                                   atol=1e-12)
    # Plain nested lists of integers are transforms too (the inverse once indexed them as
    # arrays and failed).
    shift = np.eye(4, dtype=int)
    shift[:3, 3] = (1, 2, 3)
    np.testing.assert_allclose(invert_transform(shift.tolist())[:3, 3], [-1.0, -2.0, -3.0])


def test_urdf_origin_transform():
    T = transform_from_xyz_rpy((0.03, 0.0, 0.0), (-math.pi / 2, 0.0, -math.pi / 2))
    # The camera optical frame of robot.yaml: z forward (link x), x right (-y), y down (-z).
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [0.03, 0, 0])


@pytest.mark.parametrize('bad, match', [
    (np.eye(3), 'shape'),
    (np.full((4, 4), np.nan), 'finite'),
    (np.diag([2.0, 1.0, 1.0, 1.0]), 'rigid'),
])
def test_check_transform_rejects_non_rigid_input(bad, match):
    with pytest.raises(ValueError, match=match):
        check_transform(bad)


# -- the papers' frame conventions ------------------------------------------------------------


def test_camera_style_axes():
    # X right, Y down, Z forward.
    np.testing.assert_allclose(camstyle_from_rep103([1, 0, 0]), [0, 0, 1])
    np.testing.assert_allclose(camstyle_from_rep103([0, 1, 0]), [-1, 0, 0])
    np.testing.assert_allclose(camstyle_from_rep103([0, 0, 1]), [0, -1, 0])
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(rep103_from_camstyle(camstyle_from_rep103(v)), v)
    assert np.linalg.det(REP103_TO_CAMSTYLE) == pytest.approx(1.0)


def test_paper_pan_and_tilt_are_the_urdf_joints_in_camera_style():
    M = REP103_TO_CAMSTYLE
    rng = np.random.default_rng(8)
    for pan, tilt in rng.uniform(-0.8, 0.8, (20, 2)):
        paper_pan, paper_tilt = paper_angles_from_ros(pan, tilt)
        # URDF: pan about +z (left), tilt about +y (down), pan carries tilt.
        urdf = rot_z(pan) @ rot_y(tilt)
        paper = paper_pan_matrix(paper_pan) @ paper_tilt_matrix(paper_tilt)
        np.testing.assert_allclose(M @ urdf @ M.T, paper, atol=1e-15)
        np.testing.assert_allclose(ros_angles_from_paper(paper_pan, paper_tilt), (pan, tilt))
    # Positive paper pan turns +Z toward +X (right); positive tilt turns +Z toward +Y (down).
    assert (paper_pan_matrix(0.1) @ [0, 0, 1])[0] > 0.0
    assert (paper_tilt_matrix(0.1) @ [0, 0, 1])[1] > 0.0


def test_head_style_of_paper_000():
    # x left, y up, z forward; pan Rot(y, a) turns left like the URDF pan, elevation
    # Rot(x, -E) looks up for E > 0, so E = -URDF tilt.
    np.testing.assert_allclose(headstyle_from_rep103([1, 0, 0]), [0, 0, 1])
    np.testing.assert_allclose(headstyle_from_rep103([0, 1, 0]), [1, 0, 0])
    np.testing.assert_allclose(headstyle_from_rep103([0, 0, 1]), [0, 1, 0])
    M = REP103_TO_HEADSTYLE
    assert np.linalg.det(M) == pytest.approx(1.0)
    for angle in (-0.7, 0.2, 1.1):
        np.testing.assert_allclose(M @ rot_z(angle) @ M.T, rot_y(angle), atol=1e-15)
        np.testing.assert_allclose(M @ rot_y(angle) @ M.T, rot_x(angle), atol=1e-15)
    E = 0.3
    assert (rot_x(-E) @ [0, 0, 1])[1] > 0.0  # looks up
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(rep103_from_headstyle(headstyle_from_rep103(v)), v)
    # Paper optical frame (x left, y up) -> ROS optical (x right, y down), same z.
    flip = HEADSTYLE_OPTICAL_TO_ROS_OPTICAL[:3, :3]
    np.testing.assert_allclose(flip @ [1, 0, 0], [-1, 0, 0])
    np.testing.assert_allclose(flip @ [0, 1, 0], [0, -1, 0])
    np.testing.assert_allclose(flip @ [0, 0, 1], [0, 0, 1])


# -- geometry ---------------------------------------------------------------------------------


def test_angle_between_is_accurate_near_zero_and_pi():
    u = np.array([1.0, 0.0, 0.0])
    for angle in (1e-9, 1e-4, 1.0, math.pi - 1e-9):
        v = np.array([math.cos(angle), math.sin(angle), 0.0])
        assert angle_between(u, v) == pytest.approx(angle, rel=1e-9)


def test_closest_points_on_lines():
    # Two skew lines: x axis, and a line along y through (0.5, 0, 1).
    ts = closest_points_on_lines([0, 0, 0], [1, 0, 0], [0.5, -2.0, 1.0], [0, 1, 0])
    assert ts == pytest.approx((0.5, 2.0))
    rng = np.random.default_rng(9)
    for _ in range(50):
        p1, p2 = rng.normal(size=(2, 3))
        d1, d2 = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        t1, t2 = closest_points_on_lines(p1, d1, p2, d2)
        gap = (p1 + t1 * d1) - (p2 + t2 * d2)
        # The common perpendicular is perpendicular to both lines.
        assert abs(gap @ d1) < 1e-12 and abs(gap @ d2) < 1e-12
    assert closest_points_on_lines([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]) is None
    assert closest_points_on_lines([0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0]) is None
