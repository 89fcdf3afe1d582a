"""Stereo triangulation with cameras that move: linear least squares, then reprojection refinement.

Pure numpy (OpenCV only to undistort pixels), no rclpy. Each camera is given by its intrinsics
and its optical frame pose ``camera2base`` (4 x 4, the frame the result is expressed in) at
the instant the images were taken, i.e. from the joint angles of that instant.

* :func:`linear_triangulation`: paper 002 section 3.2.1 (``docs/gaze_math.md`` A.1). With the
  transform base -> camera written as rows ``[r_i^T | p_i]`` and the normalised image point
  (x, y) = K^-1 (u, v, 1), each camera gives two linear equations
  ``(r_1 - x r_3) . P = x p_3 - p_1`` and ``(r_2 - y r_3) . P = y p_3 - p_2``; the four
  equations of both cameras are solved for the three unknowns of P by least squares.
* :func:`refine_point`: the point that minimises the sum of squared reprojection errors in
  pixels (Gauss-Newton with Levenberg-Marquardt damping, started from the linear solution).
  The linear solution minimises an algebraic residual that weights each camera by its depth;
  the refined one is the maximum-likelihood point for isotropic pixel noise.
* :func:`triangulate` does both and checks the result: in front of both cameras, reprojection
  error below a limit.
"""

from dataclasses import dataclass
import math

import cv2
import numpy as np

__all__ = [
    'Intrinsics',
    'Triangulation',
    'normalized_from_pixel',
    'pixel_from_normalized',
    'linear_triangulation',
    'refine_point',
    'project_point',
    'reprojection_errors',
    'triangulate',
    'DISTORTION_MODELS',
    'BEHIND_CAMERA',
    'REPROJECTION',
    'DEGENERATE',
]

#: Distortion models of sensor_msgs/CameraInfo this module undistorts, with their numbers of
#: coefficients (plumb_bob: k1 k2 p1 p2 [k3]; rational_polynomial: k1 k2 p1 p2 k3 k4 k5 k6), as
#: OpenCV's undistortPoints takes them.
DISTORTION_MODELS = {'plumb_bob': (4, 5), 'rational_polynomial': (8,)}

BEHIND_CAMERA = 'behind_camera'
REPROJECTION = 'reprojection_error'
DEGENERATE = 'degenerate'


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera: ``K`` (3 x 3, px), distortion ``D`` (OpenCV's order: plumb_bob
    k1 k2 p1 p2 k3, rational_polynomial k1 k2 p1 p2 k3 k4 k5 k6; or empty), image ``width`` and
    ``height`` (px)."""

    K: np.ndarray
    D: np.ndarray
    width: int
    height: int

    @classmethod
    def from_values(cls, k, d, width, height, distortion_model='plumb_bob'):
        """Checked intrinsics from a row-major 9-vector ``k``, distortion ``d`` of
        ``distortion_model`` and size (px).

        Raises ``ValueError`` saying what is wrong: K not finite, focal lengths not positive,
        K not a pinhole matrix, distortion not finite, a distortion model other than those of
        :data:`DISTORTION_MODELS` (named), a coefficient count unlike the model's, size not
        positive. No coefficients, or all zero, is a camera without distortion whatever the
        model says.
        """
        K = np.asarray(k, dtype=float).reshape(-1)
        if K.shape != (9,):
            raise ValueError(f'K must have 9 values, got {K.shape[0]}')
        K = K.reshape(3, 3)
        if not np.all(np.isfinite(K)):
            raise ValueError('K is not finite')
        if not (K[0, 0] > 0.0 and K[1, 1] > 0.0):
            raise ValueError(f'focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}')
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
            raise ValueError(f'K is not a pinhole matrix: last row {K[2].tolist()}')
        D = np.asarray(d, dtype=float).reshape(-1)
        if not np.all(np.isfinite(D)):
            raise ValueError('distortion coefficients are not finite')
        if D.size and np.any(D != 0.0):
            sizes = DISTORTION_MODELS.get(distortion_model)
            if sizes is None:
                raise ValueError(f'distortion model {distortion_model!r} is not supported '
                                 f'(one of {", ".join(DISTORTION_MODELS)})')
            if D.size not in sizes:
                raise ValueError(f'{D.size} distortion coefficients for {distortion_model}; '
                                 f'expected {" or ".join(str(n) for n in sizes)}')
        if not (int(width) > 0 and int(height) > 0):
            raise ValueError(f'image size must be positive, got {width} x {height}')
        return cls(K=K, D=D, width=int(width), height=int(height))

    @property
    def distorted(self):
        """True when the distortion coefficients are not all zero."""
        return bool(self.D.size and np.any(self.D != 0.0))


@dataclass(frozen=True)
class Triangulation:
    """Result of :func:`triangulate`.

    ``point``: the refined point (3,) in the frame of the camera poses, None when rejected;
    ``point_linear``: the linear least-squares point (3,) (NaN if degenerate); ``errors``:
    reprojection error (px) of ``point`` (or of the linear point when refinement failed) in
    the left and right image; ``depths``: its depth (m) along each optical axis;
    ``reason`` / ``message``: why the point was rejected (None / '' when accepted).
    """

    point: np.ndarray | None
    point_linear: np.ndarray
    errors: np.ndarray
    depths: np.ndarray
    reason: str | None = None
    message: str = ''

    @property
    def ok(self):
        """True when the point was accepted."""
        return self.point is not None

    @property
    def max_error(self):
        """The larger of the two reprojection errors (px)."""
        return float(np.max(self.errors))


def normalized_from_pixel(uv, intrinsics):
    """Normalised image coordinates (x, y) = K^-1 (u, v, 1) of a pixel (px), undistorted."""
    uv = np.asarray(uv, dtype=float).reshape(2)
    if intrinsics.distorted:
        out = cv2.undistortPoints(uv.reshape(1, 1, 2), intrinsics.K, intrinsics.D)
        return out.reshape(2).astype(float)
    K = intrinsics.K
    y = (uv[1] - K[1, 2]) / K[1, 1]
    x = (uv[0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return np.array([x, y])


def pixel_from_normalized(xy, intrinsics):
    """Pixel (u, v) of normalised coordinates through the ideal (undistorted) pinhole K."""
    K = intrinsics.K
    x, y = np.asarray(xy, dtype=float).reshape(2)
    return np.array([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]])


def _base2camera(camera2base):
    T = np.asarray(camera2base, dtype=float)
    R = T[:3, :3].T
    return R, -R @ T[:3, 3]


def linear_triangulation(xy_left, xy_right, camera2base_left, camera2base_right):
    """The linear least-squares 3D point (3,) of paper 002 from normalised image points.

    Four equations (two per camera), three unknowns; NaN when the system is degenerate.
    """
    rows, rhs = [], []
    for xy, pose in ((xy_left, camera2base_left), (xy_right, camera2base_right)):
        x, y = np.asarray(xy, dtype=float).reshape(2)
        R, p = _base2camera(pose)
        rows.append(R[0] - x * R[2])
        rhs.append(x * p[2] - p[0])
        rows.append(R[1] - y * R[2])
        rhs.append(y * p[2] - p[1])
    A = np.array(rows)
    b = np.array(rhs)
    point, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    if rank < 3:
        return np.full(3, np.nan)
    return point


def project_point(point, camera2base, intrinsics):
    """``(uv, depth)``: ideal pixel (2,) of a point and its depth (m) in front of the camera."""
    R, p = _base2camera(camera2base)
    pc = R @ np.asarray(point, dtype=float) + p
    if pc[2] <= 0.0:
        return np.full(2, np.nan), float(pc[2])
    return pixel_from_normalized(pc[:2] / pc[2], intrinsics), float(pc[2])


def _residuals_and_jacobian(point, xys, poses, scales):
    res = np.empty(4)
    J = np.empty((4, 3))
    depths = np.empty(2)
    for i, (xy, pose, (fx, fy)) in enumerate(zip(xys, poses, scales)):
        R, p = _base2camera(pose)
        pc = R @ point + p
        z = pc[2]
        depths[i] = z
        if z <= 1e-9:
            return None, None, depths
        u, v = pc[0] / z, pc[1] / z
        res[2 * i] = fx * (u - xy[0])
        res[2 * i + 1] = fy * (v - xy[1])
        J[2 * i] = fx * (R[0] - u * R[2]) / z
        J[2 * i + 1] = fy * (R[1] - v * R[2]) / z
    return res, J, depths


def refine_point(point, xy_left, xy_right, camera2base_left, camera2base_right,
                 scales=((1.0, 1.0), (1.0, 1.0)), iterations=10, tolerance=1e-10):
    """The point (3,) minimising the squared reprojection error, started from ``point``.

    ``scales`` are each camera's (fx, fy) in px, so the minimised residual is in pixels.
    Levenberg-Marquardt: a step that does not lower the cost is retried with more damping.
    Returns ``point`` unchanged when it lies behind a camera.
    """
    xys = (np.asarray(xy_left, dtype=float), np.asarray(xy_right, dtype=float))
    poses = (camera2base_left, camera2base_right)
    x = np.asarray(point, dtype=float).copy()
    res, J, _ = _residuals_and_jacobian(x, xys, poses, scales)
    if res is None:
        return x
    cost = res @ res
    damping = 1e-3
    for _ in range(iterations):
        JtJ = J.T @ J
        g = J.T @ res
        try:
            step = -np.linalg.solve(JtJ + damping * np.diag(np.diag(JtJ)), g)
        except np.linalg.LinAlgError:
            break
        trial = x + step
        res_t, J_t, _ = _residuals_and_jacobian(trial, xys, poses, scales)
        if res_t is not None and res_t @ res_t <= cost:
            x, res, J, cost = trial, res_t, J_t, res_t @ res_t
            damping = max(damping / 10.0, 1e-9)
            if np.linalg.norm(step) <= tolerance * (1.0 + np.linalg.norm(x)):
                break
        else:
            damping *= 10.0
            if damping > 1e6:
                break
    return x


def reprojection_errors(point, uv_left, uv_right, camera2base_left, camera2base_right,
                        intrinsics_left, intrinsics_right):
    """``(errors, depths)``: pixel distance (px) between each measured point and the point's
    projection, in the undistorted image, and the point's depth (m) in each camera."""
    errors, depths = np.empty(2), np.empty(2)
    for i, (uv, pose, cam) in enumerate(((uv_left, camera2base_left, intrinsics_left),
                                         (uv_right, camera2base_right, intrinsics_right))):
        ideal = pixel_from_normalized(normalized_from_pixel(uv, cam), cam)
        proj, depths[i] = project_point(point, pose, cam)
        errors[i] = np.linalg.norm(proj - ideal) if depths[i] > 0.0 else np.inf
    return errors, depths


def triangulate(uv_left, uv_right, intrinsics_left, intrinsics_right, camera2base_left,
                camera2base_right, max_reprojection_error=2.0, min_depth=0.05, refine=True,
                iterations=10):
    """Triangulate one target seen at pixels ``uv_left``, ``uv_right`` (px) by two cameras.

    The point is expressed in the frame of the camera poses. It is rejected (``reason`` set,
    ``point`` None) when it lies less than ``min_depth`` (m) in front of either camera, or
    when its reprojection error exceeds ``max_reprojection_error`` (px) in either image.
    """
    if not (math.isfinite(max_reprojection_error) and max_reprojection_error > 0.0):
        raise ValueError('max_reprojection_error must be positive, got '
                         f'{max_reprojection_error!r}')
    xy_l = normalized_from_pixel(uv_left, intrinsics_left)
    xy_r = normalized_from_pixel(uv_right, intrinsics_right)
    linear = linear_triangulation(xy_l, xy_r, camera2base_left, camera2base_right)
    if not np.all(np.isfinite(linear)):
        return Triangulation(None, linear, np.full(2, np.inf), np.full(2, np.nan), DEGENERATE,
                             'the two viewing rays do not determine a point')
    point = linear
    if refine:
        scales = ((intrinsics_left.K[0, 0], intrinsics_left.K[1, 1]),
                  (intrinsics_right.K[0, 0], intrinsics_right.K[1, 1]))
        point = refine_point(linear, xy_l, xy_r, camera2base_left, camera2base_right,
                             scales=scales, iterations=iterations)
    errors, depths = reprojection_errors(point, uv_left, uv_right, camera2base_left,
                                         camera2base_right, intrinsics_left, intrinsics_right)
    if np.min(depths) < min_depth:
        side = 'left' if depths[0] < depths[1] else 'right'
        return Triangulation(None, linear, errors, depths, BEHIND_CAMERA,
                             f'point {float(np.min(depths)):.3f} m in front of the {side} '
                             f'camera (at least {min_depth:.3f} m required)')
    if np.max(errors) > max_reprojection_error:
        return Triangulation(None, linear, errors, depths, REPROJECTION,
                             f'reprojection error {float(np.max(errors)):.2f} px above '
                             f'{max_reprojection_error:.2f} px')
    return Triangulation(point, linear, errors, depths)
