"""Ground truth for topic-level tests: where the target really is in each rendered image.

Combines ``sim/target_pose`` and ``sim/robot_pose`` (both in ``world``) with the head joints of
``joint_states`` through the project's kinematics, so a test measures the pixel error the
cameras see, not the controller's own estimate.
"""

import numpy as np

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import (invert_transform, matrix_from_quaternion_xyzw,
                                        transform_from, transform_point)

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


def head_joints(joint_state):
    """Head joint vector (6,) in HEAD_JOINTS order from a JointState."""
    index = {n: i for i, n in enumerate(joint_state.name)}
    return np.array([joint_state.position[index[n]] for n in HEAD_JOINTS])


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
