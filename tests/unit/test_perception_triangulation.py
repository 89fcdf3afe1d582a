"""Triangulation with moving cameras: exact on exact pixels, refinement, rejections, intrinsics."""

import cv2
import numpy as np
import pytest

from head_kinematics.robot_model import HeadModel
from stereo_perception.scenes import random_scene
from stereo_perception.triangulation import (BEHIND_CAMERA, Intrinsics, linear_triangulation,
                                             normalized_from_pixel, pixel_from_normalized,
                                             project_point, REPROJECTION, reprojection_errors,
                                             triangulate)

MODEL = HeadModel()
CAM = {s: Intrinsics.from_values(MODEL.K[s].ravel(), [], 400, 300) for s in ('left', 'right')}


def scenes(n, seed):
    rng = np.random.default_rng(seed)
    return [random_scene(MODEL, rng) for _ in range(n)]


def test_exact_pixels_give_the_point_back_for_any_head_pose():
    for sc in scenes(40, 1):
        left, right = MODEL.camera_poses(sc.q)
        tri = triangulate(sc.uv[0], sc.uv[1], CAM['left'], CAM['right'], left, right)
        assert tri.ok
        np.testing.assert_allclose(tri.point, sc.point, atol=1e-9)
        np.testing.assert_allclose(tri.point_linear, sc.point, atol=1e-9)
        assert tri.max_error < 1e-6
        assert np.all(tri.depths > 0.5)


def test_refinement_lowers_reprojection_error_without_losing_3d_accuracy():
    # Isotropic pixel noise: the reprojection-error minimiser is the maximum-likelihood point.
    # It cannot have a larger reprojection error than the algebraic linear solution; in 3D the
    # two are statistically the same at these baselines.
    rng = np.random.default_rng(2)
    lin, ref, lin_rep, ref_rep = [], [], [], []
    for sc in scenes(300, 3):
        left, right = MODEL.camera_poses(sc.q)
        uv_l = sc.uv[0] + rng.normal(0.0, 0.3, 2)
        uv_r = sc.uv[1] + rng.normal(0.0, 0.3, 2)
        tri = triangulate(uv_l, uv_r, CAM['left'], CAM['right'], left, right)
        e_lin, _ = reprojection_errors(tri.point_linear, uv_l, uv_r, left, right, CAM['left'],
                                       CAM['right'])
        lin.append(np.linalg.norm(tri.point_linear - sc.point) / sc.range)
        ref.append(np.linalg.norm(tri.point - sc.point) / sc.range)
        lin_rep.append(np.sum(e_lin ** 2))
        ref_rep.append(np.sum(tri.errors ** 2))
        assert ref_rep[-1] <= lin_rep[-1] + 1e-9
    print(f'\nrelative 3D error, 0.3 px noise: linear {np.mean(lin) * 100:.3f} %, '
          f'refined {np.mean(ref) * 100:.3f} %')
    assert np.mean(ref_rep) < np.mean(lin_rep)
    assert np.mean(ref) == pytest.approx(np.mean(lin), rel=0.03)
    # Relative depth resolution Z dd / (f b), with dd = 0.3 sqrt(2) px of disparity noise,
    # f = 350 px, b = 0.3 m, is 0.4 % at 1 m and 1.2 % at 3 m: the median lies below 1 %.
    assert np.median(ref) < 0.01


def test_matches_paper_equations_in_the_eye_frame_too():
    # The linear system is frame-covariant: solving in a frame moved by T gives T * P.
    sc = scenes(1, 4)[0]
    left, right = MODEL.camera_poses(sc.q)
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.array([0.1, -0.2, 0.3]))[0]
    T[:3, 3] = [0.5, -1.0, 2.0]
    xy = [normalized_from_pixel(uv, CAM[s]) for uv, s in zip(sc.uv, ('left', 'right'))]
    moved = linear_triangulation(xy[0], xy[1], T @ left, T @ right)
    np.testing.assert_allclose(moved, T[:3, :3] @ sc.point + T[:3, 3], atol=1e-9)


def test_point_behind_a_camera_is_rejected():
    # Rays that diverge meet behind the cameras.
    left, right = MODEL.camera_poses(np.zeros(6))
    tri = triangulate((150.0, 149.5), (250.0, 149.5), CAM['left'], CAM['right'], left, right)
    assert not tri.ok and tri.reason == BEHIND_CAMERA
    assert np.min(tri.depths) < 0.0


def test_too_near_point_is_rejected_by_min_depth():
    sc = scenes(1, 5)[0]
    left, right = MODEL.camera_poses(sc.q)
    tri = triangulate(sc.uv[0], sc.uv[1], CAM['left'], CAM['right'], left, right,
                      min_depth=10.0)
    assert tri.reason == BEHIND_CAMERA and '10.000 m required' in tri.message


def test_inconsistent_pixels_are_rejected_by_reprojection_error():
    # A 12 px vertical mismatch cannot come from one point on parallel rows.
    sc = scenes(1, 6)[0]
    left, right = MODEL.camera_poses(sc.q)
    uv_r = sc.uv[1] + np.array([0.0, 12.0])
    tri = triangulate(sc.uv[0], uv_r, CAM['left'], CAM['right'], left, right,
                      max_reprojection_error=2.0)
    assert tri.reason == REPROJECTION and tri.max_error > 2.0 and tri.point is None
    loose = triangulate(sc.uv[0], uv_r, CAM['left'], CAM['right'], left, right,
                        max_reprojection_error=20.0)
    assert loose.ok and 2.0 < loose.max_error < 20.0


def test_distorted_camera_pixels_are_undistorted_first():
    D = np.array([-0.2, 0.05, 0.001, -0.002, 0.0])
    cam = Intrinsics.from_values(MODEL.K['left'].ravel(), D, 400, 300)
    assert cam.distorted and not CAM['left'].distorted
    xy_true = np.array([0.21, -0.13])
    uv, _ = cv2.projectPoints(np.array([[xy_true[0], xy_true[1], 1.0]]), np.zeros(3),
                              np.zeros(3), cam.K, D)
    np.testing.assert_allclose(normalized_from_pixel(uv.reshape(2), cam), xy_true, atol=1e-6)
    # The distorted pixel of a point triangulates to the point.
    sc = scenes(1, 8)[0]
    left, right = MODEL.camera_poses(sc.q)
    pix = []
    for pose in (left, right):
        pc = np.linalg.inv(pose) @ np.append(sc.point, 1.0)
        p, _ = cv2.projectPoints(pc[:3].reshape(1, 3), np.zeros(3), np.zeros(3), cam.K, D)
        pix.append(p.reshape(2))
    tri = triangulate(pix[0], pix[1], cam, cam, left, right)
    np.testing.assert_allclose(tri.point, sc.point, atol=1e-5)


def test_rational_polynomial_pixels_are_undistorted_too():
    D = np.array([-0.3, 0.1, 0.001, -0.002, 0.01, 0.05, -0.02, 0.01])
    cam = Intrinsics.from_values(MODEL.K['left'].ravel(), D, 400, 300, 'rational_polynomial')
    xy_true = np.array([-0.25, 0.18])
    uv, _ = cv2.projectPoints(np.array([[xy_true[0], xy_true[1], 1.0]]), np.zeros(3),
                              np.zeros(3), cam.K, D)
    np.testing.assert_allclose(normalized_from_pixel(uv.reshape(2), cam), xy_true, atol=1e-6)


@pytest.mark.parametrize('model, d, match', [
    ('equidistant', [0.1, 0.01, 0.0, 0.0], "'equidistant' is not supported"),
    ('fisheye', [0.1, 0.0, 0.0, 0.0], "'fisheye' is not supported"),
    ('plumb_bob', [0.1] * 8, '8 distortion coefficients for plumb_bob'),
    ('rational_polynomial', [0.1] * 5, '5 distortion coefficients for rational_polynomial'),
])
def test_other_distortion_models_are_refused_by_name(model, d, match):
    with pytest.raises(ValueError, match=match):
        Intrinsics.from_values(MODEL.K['left'].ravel(), d, 400, 300, model)
    # Without distortion the model does not matter: there is nothing to undistort.
    assert not Intrinsics.from_values(MODEL.K['left'].ravel(), [0.0] * 4, 400, 300,
                                      model).distorted


def test_projection_helpers_round_trip():
    uv = np.array([123.4, 56.7])
    np.testing.assert_allclose(pixel_from_normalized(normalized_from_pixel(uv, CAM['left']),
                                                     CAM['left']), uv)
    sc = scenes(1, 9)[0]
    left, _ = MODEL.camera_poses(sc.q)
    uv_p, depth = project_point(sc.point, left, CAM['left'])
    np.testing.assert_allclose(uv_p, sc.uv[0], atol=1e-9)
    assert depth > 0.0


@pytest.mark.parametrize('k, d, size, match', [
    ([np.nan] + [0.0] * 8, [], (400, 300), 'not finite'),
    ([0.0, 0, 199.5, 0, 350.0, 149.5, 0, 0, 1], [], (400, 300), 'focal lengths'),
    ([350.0, 0, 199.5, 0, -350.0, 149.5, 0, 0, 1], [], (400, 300), 'focal lengths'),
    ([350.0, 0, 199.5, 0, 350.0, 149.5, 0, 0, 2], [], (400, 300), 'pinhole'),
    ([350.0] * 4, [], (400, 300), '9 values'),
    (MODEL.K['left'].ravel(), [np.inf] * 5, (400, 300), 'distortion'),
    (MODEL.K['left'].ravel(), [0.1] * 3, (400, 300), 'distortion coefficients'),
    (MODEL.K['left'].ravel(), [], (0, 300), 'image size'),
])
def test_bad_intrinsics_are_refused(k, d, size, match):
    with pytest.raises(ValueError, match=match):
        Intrinsics.from_values(k, d, *size)
