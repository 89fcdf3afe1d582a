"""The reference robot of ``robot.md`` as a kinematic model built from the robot description.

Chain (REP-103): base_link -> neck_pan -> neck_tilt -> {left,right}_eye_pan -> _eye_tilt ->
camera optical frame (the hand-eye transform). Joint vectors are in
:data:`~head_kinematics.description.HEAD_JOINTS` order:
``[neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt]`` (rad).
An optional base yaw (rad) rotates the whole head about the neck's vertical axis, i.e. about
base_link's z axis.
"""

import numpy as np

from .description import HEAD_JOINTS, load_description
from .transforms import rotation_about_axis, transform_from, transform_from_xyz_rpy

__all__ = ['HeadModel', 'check_head_joints']

SIDES = ('left', 'right')


def check_head_joints(q, name='q'):
    """Return ``q`` as a float array of shape (6,) or (N, 6), checking shape and finiteness."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,) or q.ndim > 2:
        raise ValueError(f'{name} must have shape (6,) or (N, 6) in HEAD_JOINTS order, '
                         f'got {q.shape}')
    if not np.all(np.isfinite(q)):
        raise ValueError(f'{name} must be finite')
    return q


class HeadModel:
    """Forward kinematics of both cameras of the reference robot, from one description.

    Parameters
    ----------
    description : RobotDescription, optional
        Defaults to :func:`~head_kinematics.description.load_description`.
    joint_offsets : array-like, shape (6,), optional
        Angles (rad) added to every joint before the kinematics: a deliberately wrong model, as
        in paper 001's robustness experiment. Zero by default.
    """

    def __init__(self, description=None, joint_offsets=None):
        self.description = description if description is not None else load_description()
        d = self.description
        self.joint_names = HEAD_JOINTS
        self.lower = d.lower_limits
        self.upper = d.upper_limits
        self.max_velocity = d.max_velocities
        self.joint_offsets = (np.zeros(6) if joint_offsets is None
                              else check_head_joints(joint_offsets, 'joint_offsets').copy())
        j = d.joints
        self._origin = {n: transform_from_xyz_rpy(j[n].xyz, j[n].rpy) for n in HEAD_JOINTS}
        self._axis = {n: np.asarray(j[n].axis, dtype=float) / np.linalg.norm(j[n].axis)
                      for n in HEAD_JOINTS}
        self._hand_eye = {s: transform_from_xyz_rpy(d.cameras[s].xyz, d.cameras[s].rpy)
                          for s in SIDES}
        self.K = {s: d.cameras[s].K for s in SIDES}
        self.camera = dict(d.cameras)
        self.step = np.array([j[n].step for n in HEAD_JOINTS])

    # -- forward kinematics ------------------------------------------------------------------

    def _joint(self, name, angle):
        return self._origin[name] @ transform_from(
            rotation_about_axis(self._axis[name], angle), np.zeros(3))

    def link_transforms(self, q, base_yaw=0.0):
        """Every link of the head in base_link (4 x 4 each), as a dict by child link name."""
        q = check_head_joints(q) + self.joint_offsets
        yaw = transform_from(rotation_about_axis((0.0, 0.0, 1.0), base_yaw), np.zeros(3))
        out = {}
        T = yaw @ self._joint('neck_pan', q[0])
        out['neck_pan_link'] = T
        head = T @ self._joint('neck_tilt', q[1])
        out['neck_tilt_link'] = head
        for i, side in enumerate(SIDES):
            pan = head @ self._joint(f'{side}_eye_pan', q[2 + 2 * i])
            tilt = pan @ self._joint(f'{side}_eye_tilt', q[3 + 2 * i])
            out[f'{side}_eye_pan_link'] = pan
            out[f'{side}_eye_tilt_link'] = tilt
            out[self.camera[side].frame] = tilt @ self._hand_eye[side]
        return out

    def camera_poses(self, q, base_yaw=0.0):
        """``(left_camera2base, right_camera2base)``: optical frames in base_link (4 x 4)."""
        links = self.link_transforms(q, base_yaw)
        return links[self.camera['left'].frame], links[self.camera['right'].frame]

    def head_pose(self, q, base_yaw=0.0):
        """``neck_tilt_link`` (the head frame H) in base_link (4 x 4)."""
        return self.link_transforms(q, base_yaw)['neck_tilt_link']

    # -- projection --------------------------------------------------------------------------

    def project(self, camera2base, point, side='left'):
        """Pixel (u, v) of a base_link point (3,) through a camera pose; NaN if behind it."""
        R = camera2base[:3, :3]
        p_cam = R.T @ (np.asarray(point, dtype=float) - camera2base[:3, 3])
        if p_cam[2] <= 1e-9:
            return np.array([np.nan, np.nan])
        uvw = self.K[side] @ p_cam
        return uvw[:2] / uvw[2]

    def project_both(self, q, point, base_yaw=0.0):
        """Pixels ``(uv_left, uv_right)`` of a base_link point at head joints ``q``."""
        left, right = self.camera_poses(q, base_yaw)
        return self.project(left, point, 'left'), self.project(right, point, 'right')

    def clamp(self, q):
        """Clamp head joints (6,) or (N, 6) to their ranges (rad)."""
        return np.clip(check_head_joints(q), self.lower, self.upper)

    def within_limits(self, q, tol=1e-12):
        """True where every joint of ``q`` lies inside its range (with tolerance ``tol``)."""
        q = check_head_joints(q)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)
