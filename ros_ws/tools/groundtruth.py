"""Ground truth: where the target really is, in the robot frame and in each rendered image.

Combines ``sim/target_pose`` and ``sim/robot_pose`` (both in ``world``) with the head joints of
``joint_states`` through the project's kinematics, so the demo and the topic-level tests
measure the pixel error the cameras see, not the controller's own estimate.
(``tests/support/groundtruth.py`` re-exports this module.)
"""

import numpy as np

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import (invert_transform, matrix_from_quaternion_xyzw,
                                        transform_from, transform_point)

__all__ = ['model', 'pose_to_matrix', 'yaw_of', 'head_joints', 'target_in_base', 'true_pixels',
           'nearest', 'base_from_world', 'pixels_of_point', 'image_errors', 'in_image']

_MODEL = None


def model():
    """The nominal HeadModel (loaded once)."""
    global _MODEL
    if _MODEL is None:
        _MODEL = HeadModel()
    return _MODEL


def pose_to_matrix(pose):
    """4 x 4 transform of a geometry_msgs/Pose."""
    q = pose.orientation
    R = matrix_from_quaternion_xyzw([q.x, q.y, q.z, q.w])
    return transform_from(R, [pose.position.x, pose.position.y, pose.position.z])


def yaw_of(pose):
    """Heading (rad) of a geometry_msgs/Pose about z."""
    R = pose_to_matrix(pose)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def head_joints(joint_state, names=HEAD_JOINTS):
    """Head joint vector (6,) in HEAD_JOINTS order from a JointState; ``names`` are the
    robot's names of those joints (its ``joint_names``)."""
    index = {n: i for i, n in enumerate(joint_state.name)}
    return np.array([joint_state.position[index[n]] for n in names])


def target_in_base(target_pose, robot_pose):
    """Target position (3,) in base_link from the two ground-truth poses (PoseStamped)."""
    base2world = pose_to_matrix(robot_pose.pose)
    p = target_pose.pose.position
    return transform_point(invert_transform(base2world), [p.x, p.y, p.z])


def true_pixels(target_pose, robot_pose, joint_state):
    """``(uv_left, uv_right)``: the target's true pixel in each camera (NaN if behind)."""
    return model().project_both(head_joints(joint_state),
                                target_in_base(target_pose, robot_pose))


def nearest(messages, stamp_sec):
    """The message of ``messages`` whose header stamp is closest to ``stamp_sec``."""
    best, best_dt = None, np.inf
    for msg in messages:
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if abs(t - stamp_sec) < best_dt:
            best, best_dt = msg, abs(t - stamp_sec)
    return best


def base_from_world(points_world, robot_xyz, robot_yaw):
    """Points (N, 3) in world -> base_link, for a planar robot at ``robot_xyz`` (N, 3) with
    heading ``robot_yaw`` (N,) rad (the base only turns about z)."""
    p = np.asarray(points_world, dtype=float) - np.asarray(robot_xyz, dtype=float)
    c, s = np.cos(robot_yaw), np.sin(robot_yaw)
    return np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1], p[:, 2]], axis=1)


def pixels_of_point(q_head, points_base):
    """True pixels ``(uv_left, uv_right)``, each (N, 2), of base_link points (N, 3) seen with
    head joints ``q_head`` (N, 6) (NaN where the point is behind a camera)."""
    m = model()
    left = np.full((len(points_base), 2), np.nan)
    right = np.full((len(points_base), 2), np.nan)
    for i, (q, p) in enumerate(zip(q_head, points_base)):
        left[i], right[i] = m.project_both(q, p)
    return left, right


def image_errors(uv_left, uv_right, policy, centre):
    """Pixel errors (N, 4) ``[u_left, v_left, u_right, v_right]`` against the desired pixels,
    and the desired pixels ``(desired_left, desired_right)`` (N, 2 each).

    ``verge``: desired = the image centre ``centre`` (cx, cy) in both images. ``symmetric``
    (paper 002's optimal observation pose): desired = the symmetric pair with the same disparity,
    ``cx +- (du_l - du_r) / 2``, so both images' errors are ``(du_l + du_r) / 2`` (and the same
    for v).
    """
    c = np.asarray(centre, dtype=float)
    dl = np.asarray(uv_left, dtype=float) - c
    dr = np.asarray(uv_right, dtype=float) - c
    if policy == 'verge':
        desired_l = np.broadcast_to(c, dl.shape).copy()
        desired_r = desired_l.copy()
    elif policy == 'symmetric':
        half = (dl - dr) / 2.0
        desired_l = c + half
        desired_r = c - half
    else:
        raise ValueError(f'policy must be symmetric or verge, got {policy!r}')
    errors = np.concatenate([np.asarray(uv_left) - desired_l,
                             np.asarray(uv_right) - desired_r], axis=1)
    return errors, (desired_l, desired_r)


def in_image(uv, width, height):
    """Boolean (N,): the pixel lies inside a ``width`` x ``height`` image."""
    uv = np.asarray(uv, dtype=float)
    with np.errstate(invalid='ignore'):
        return ((uv[:, 0] >= -0.5) & (uv[:, 0] <= width - 0.5) &
                (uv[:, 1] >= -0.5) & (uv[:, 1] <= height - 0.5))
