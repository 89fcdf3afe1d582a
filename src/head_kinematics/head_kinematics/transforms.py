"""Homogeneous transforms, ROS-order quaternions and the REP-103 <-> camera-style conversion.

Transforms are 4 x 4 numpy arrays named ``A2B``-style in the callers (``camera2base`` maps a
point given in the camera frame into the base frame). Quaternions are always in ROS and Bullet
order, ``(x, y, z, w)``, and the functions that take or return them say so in their names.

Two frame conventions meet in this project:

* REP-103 (every ROS message, the URDF): x forward, y left, z up; for optical frames z
  forward, x right, y down.
* The papers' camera style (``docs/gaze_math.md``, paper 002): X right, Y down, Z forward for the
  head and the eyes too; pan R_p(a) turns +Z toward +X (to the right), tilt R_t(a) turns +Z
  toward +Y (down).
* Paper 000's head style (Sharkey, Murray, Heuring): x left, y up, z forward for every frame
  of the head, its optical frames included; pan is Rot(y, a) (positive turns left, like the
  URDF), elevation Rot(x, -a) (positive looks up, the opposite of the URDF tilt).

The conversions between them happen here, once (:func:`camstyle_from_rep103`,
:func:`paper_angles_from_ros`, :func:`headstyle_from_rep103`).
"""

import numpy as np

__all__ = [
    'check_transform',
    'rot_x',
    'rot_y',
    'rot_z',
    'rotation_about_axis',
    'matrix_from_rpy',
    'rpy_from_matrix',
    'transform_from',
    'transform_from_xyz_rpy',
    'invert_transform',
    'transform_point',
    'quaternion_xyzw_from_matrix',
    'matrix_from_quaternion_xyzw',
    'REP103_TO_CAMSTYLE',
    'camstyle_from_rep103',
    'rep103_from_camstyle',
    'paper_angles_from_ros',
    'ros_angles_from_paper',
    'paper_pan_matrix',
    'paper_tilt_matrix',
    'REP103_TO_HEADSTYLE',
    'headstyle_from_rep103',
    'rep103_from_headstyle',
    'HEADSTYLE_OPTICAL_TO_ROS_OPTICAL',
    'angle_between',
    'closest_points_on_lines',
    'xyz_quaternion_xyzw_from_transform',
    'transform_from_xyz_quaternion_xyzw',
]


def check_transform(A2B, name='transform'):
    """Return ``A2B`` as a float array after checking it is a 4 x 4 rigid transform."""
    A2B = np.asarray(A2B, dtype=float)
    if A2B.shape != (4, 4):
        raise ValueError(f'{name} must have shape (4, 4), got {A2B.shape}')
    if not np.all(np.isfinite(A2B)):
        raise ValueError(f'{name} must be finite')
    R = A2B[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or not np.allclose(
            A2B[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f'{name} is not a rigid transform')
    return A2B


def rot_x(angle):
    """Rotation matrix (3 x 3) about x by ``angle`` rad, right-handed."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle):
    """Rotation matrix (3 x 3) about y by ``angle`` rad, right-handed."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle):
    """Rotation matrix (3 x 3) about z by ``angle`` rad, right-handed."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_about_axis(axis, angle):
    """Rotation matrix (3 x 3) about the unit vector ``axis`` by ``angle`` rad (Rodrigues)."""
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis)
    if axis.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'axis must be a non-zero 3-vector, got {axis!r}')
    x, y, z = axis / norm
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ])


def matrix_from_rpy(rpy):
    """Rotation matrix of URDF roll-pitch-yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = rpy
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def rpy_from_matrix(R):
    """URDF roll, pitch, yaw (rad) of a rotation matrix; pitch in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put the whole rotation into yaw
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def transform_from(R, p):
    """Homogeneous transform (4 x 4) from a rotation (3 x 3) and a translation (3,) in m."""
    A2B = np.eye(4)
    A2B[:3, :3] = R
    A2B[:3, 3] = p
    return A2B


def transform_from_xyz_rpy(xyz, rpy):
    """Homogeneous transform of a URDF origin: translation ``xyz`` (m), rotation ``rpy`` (rad)."""
    return transform_from(matrix_from_rpy(rpy), xyz)


def invert_transform(A2B):
    """Inverse of a rigid transform (4 x 4, or a stack (..., 4, 4)), without a general inverse."""
    A2B = np.asarray(A2B, dtype=float)
    R = A2B[..., :3, :3]
    p = A2B[..., :3, 3]
    B2A = np.zeros_like(A2B)
    Rt = np.swapaxes(R, -1, -2)
    B2A[..., :3, :3] = Rt
    B2A[..., :3, 3] = -np.einsum('...ij,...j->...i', Rt, p)
    B2A[..., 3, 3] = 1.0
    return B2A


def transform_point(A2B, point):
    """Map a point (3,) or points (N, 3) given in frame A (m) into frame B (m)."""
    A2B = np.asarray(A2B, dtype=float)
    point = np.asarray(point, dtype=float)
    return point @ A2B[:3, :3].T + A2B[:3, 3]


def quaternion_xyzw_from_matrix(R):
    """Unit quaternion in ROS order (x, y, z, w), w >= 0, of a rotation matrix (3 x 3)."""
    R = np.asarray(R, dtype=float)[:3, :3]
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s,
             0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s,
             (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s,
             (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s,
             (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def matrix_from_quaternion_xyzw(q_xyzw):
    """Rotation matrix (3 x 3) of a quaternion in ROS order (x, y, z, w); normalises it."""
    q = np.asarray(q_xyzw, dtype=float)
    if q.shape != (4,):
        raise ValueError(f'quaternion must have shape (4,) in (x, y, z, w) order, got {q.shape}')
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError('quaternion must be finite and non-zero')
    x, y, z, w = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


# Rows are the camera-style axes (X right, Y down, Z forward) written in REP-103 body axes
# (x forward, y left, z up): X = -y, Y = -z, Z = x.
REP103_TO_CAMSTYLE = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def camstyle_from_rep103(vec):
    """Express a REP-103 body-frame vector (x fwd, y left, z up) in camera style (X, Y, Z)."""
    return np.asarray(vec, dtype=float) @ REP103_TO_CAMSTYLE.T


def rep103_from_camstyle(vec):
    """Express a camera-style vector (X right, Y down, Z forward) in REP-103 body axes."""
    return np.asarray(vec, dtype=float) @ REP103_TO_CAMSTYLE


def paper_angles_from_ros(pan, tilt):
    """Paper pan/tilt (rad, pan positive to the right) from URDF joint angles (pan left)."""
    return -np.asarray(pan, dtype=float), np.asarray(tilt, dtype=float)


def ros_angles_from_paper(pan, tilt):
    """URDF joint angles (rad, pan positive to the left) from the paper's pan/tilt."""
    return -np.asarray(pan, dtype=float), np.asarray(tilt, dtype=float)


def paper_pan_matrix(angle):
    """The paper's pan R_p(a) (camera style): positive turns +Z toward +X."""
    return rot_y(angle)


def paper_tilt_matrix(angle):
    """The paper's tilt R_t(a) (camera style): positive turns +Z toward +Y (down)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


# Rows are paper 000's head-style axes (x left, y up, z forward) written in REP-103 body axes:
# x = y_rep, y = z_rep, z = x_rep.
REP103_TO_HEADSTYLE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

#: Paper 000's optical frame (x left, y up, z forward) -> the ROS optical frame (x right,
#: y down, z forward): a half turn about the common z axis. ``ros_optical2base =
#: headstyle_optical2base @ HEADSTYLE_OPTICAL_TO_ROS_OPTICAL``.
HEADSTYLE_OPTICAL_TO_ROS_OPTICAL = np.diag([-1.0, -1.0, 1.0, 1.0])


def headstyle_from_rep103(vec):
    """Express a REP-103 vector (x fwd, y left, z up) in paper 000's axes (x left, y up, z fwd)."""
    return np.asarray(vec, dtype=float) @ REP103_TO_HEADSTYLE.T


def rep103_from_headstyle(vec):
    """Express a paper-000 head-style vector (x left, y up, z forward) in REP-103 axes."""
    return np.asarray(vec, dtype=float) @ REP103_TO_HEADSTYLE


def angle_between(u, v):
    """Angle (rad, in [0, pi]) between two vectors (3,); accurate near 0 and pi (atan2 form)."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), np.dot(u, v)))


def closest_points_on_lines(p1, d1, p2, d2, parallel_tol=1e-9):
    """Parameters of the closest points of two lines ``p_i + t_i d_i``.

    Parameters
    ----------
    p1, p2 : array-like, shape (3,)
        A point of each line (m).
    d1, d2 : array-like, shape (3,)
        Unit directions of the lines.
    parallel_tol : float
        Lines whose directions differ by less than this angle (rad) count as parallel.

    Returns
    -------
    tuple or None
        ``(t1, t2)`` (m along each direction) of the two closest points, or None for parallel
        lines (every point is then equally close and the closest points are undefined).
    """
    p1, d1, p2, d2 = (np.asarray(a, dtype=float) for a in (p1, d1, p2, d2))
    b = float(d1 @ d2)
    # 1 - cos^2 loses precision near parallel; the cross product keeps the true sine.
    sine = float(np.linalg.norm(np.cross(d1, d2)))
    if sine < parallel_tol:
        return None
    den = sine * sine
    w = p1 - p2
    d = float(d1 @ w)
    e = float(d2 @ w)
    return (b * e - d) / den, (e - b * d) / den


def xyz_quaternion_xyzw_from_transform(A2B):
    """``(xyz (3,) m, quaternion (4,) in ROS order x, y, z, w)`` of a 4 x 4 transform."""
    A2B = np.asarray(A2B, dtype=float)
    return A2B[:3, 3].copy(), quaternion_xyzw_from_matrix(A2B[:3, :3])


def transform_from_xyz_quaternion_xyzw(xyz, q_xyzw):
    """4 x 4 transform from a translation (3,) in m and a quaternion in ROS order (x, y, z, w)."""
    return transform_from(matrix_from_quaternion_xyzw(q_xyzw), np.asarray(xyz, dtype=float))
