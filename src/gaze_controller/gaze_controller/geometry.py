"""The head's geometry in paper 002's camera-style frames, built once from the robot description.

``docs/gaze_math.md`` section A works in camera style (X right, Y down, Z forward) with the paper's
pan (positive to the right) and tilt (positive down). This module is where the ROS side (REP-103
base_link, URDF joint signs) meets it, and it converts only through
``head_kinematics.transforms`` (``REP103_TO_CAMSTYLE``, ``paper_angles_from_ros``,
``ros_angles_from_paper``). Frames:

* robot frame R: camera style, origin at the neck centre, axes of base_link (head at zero);
* head frame H: R rotated by the head, ``R_p(head_pan) R_t(head_tilt)``;
* eye frame of a side: H rotated about that eye module's centre by ``R_p(pan) R_t(tilt)``;
  the camera (optical frame) is fixed to it by the hand-eye transform.

Every offset (eye modules, 0.03 m optical offset, intrinsics) comes from the description. The
closed forms of ``eye_pose`` and ``hierarchy`` assume the joint layout of ``docs/robot.md``
(pan about the vertical, tilt about the pan link's lateral axis, each pair of axes
intersecting); the constructor checks it and refuses another layout. Hot paths use plain
floats (a few microseconds per call matter at 30 Hz and in the benchmark).
"""

import math

import numpy as np

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.transforms import (invert_transform, paper_angles_from_ros,
                                        REP103_TO_CAMSTYLE, ros_angles_from_paper)

__all__ = ['SIDES', 'HeadGeometry', 'pan_tilt_matrix']

SIDES = ('left', 'right')

_PAN_AXIS = (0.0, 0.0, 1.0)
_TILT_AXIS = (0.0, 1.0, 0.0)


def pan_tilt_matrix(pan, tilt):
    """Camera-style rotation ``R_p(pan) R_t(tilt)`` (3 x 3) of paper angles (rad)."""
    cp, sp = math.cos(pan), math.sin(pan)
    ct, st = math.cos(tilt), math.sin(tilt)
    # R_p = [[cp,0,sp],[0,1,0],[-sp,0,cp]], R_t = [[1,0,0],[0,ct,st],[0,-st,ct]]
    return np.array([[cp, -sp * st, sp * ct],
                     [0.0, ct, st],
                     [-sp, -cp * st, cp * ct]])


def _rotate_t(pan, tilt, v):
    """``(R_p(pan) R_t(tilt))^T v`` for a 3-tuple ``v`` (floats)."""
    cp, sp = math.cos(pan), math.sin(pan)
    ct, st = math.cos(tilt), math.sin(tilt)
    x = cp * v[0] - sp * v[2]
    z = sp * v[0] + cp * v[2]
    return (x, ct * v[1] - st * z, st * v[1] + ct * z)


class HeadGeometry:
    """Camera-style geometry of the two eyes, the neck and the cameras.

    Parameters
    ----------
    model : head_kinematics.robot_model.HeadModel
        The kinematic model (its description and joint offsets are used).

    Attributes
    ----------
    neck_origin : ndarray (3,)
        Neck centre in base_link (m, REP-103).
    module : dict side -> tuple (3,)
        Eye module rotation centre in the head frame H (m, camera style).
    hand_eye_R, hand_eye_p : dict side -> ndarray (3 x 3), tuple (3,)
        Camera (optical) frame in the eye frame: rotation and origin (m).
    f, offset : dict side -> (fx, fy), (ox, oy)
        Focal lengths (px) and principal point minus image centre (px).
    eye_pan_range, eye_tilt_range, head_pan_range, head_tilt_range : (lo, hi)
        Joint ranges in paper angles (rad); pan ranges of both eyes intersected.
    """

    def __init__(self, model):
        self.model = model
        d = model.description
        for name in HEAD_JOINTS:
            j = d.joints[name]
            axis = _PAN_AXIS if name.endswith('pan') else _TILT_AXIS
            if not (np.allclose(j.axis, axis) and np.allclose(j.rpy, 0.0)):
                raise ValueError(f'joint {name}: axis {j.axis} rpy {j.rpy}; the closed-form '
                                 f'gaze solution needs axis {axis} and zero rpy')
        offsets = np.asarray(model.joint_offsets, dtype=float)
        self.joint_offsets = offsets
        links = model.link_transforms(-offsets)
        pan0, head0 = links['neck_pan_link'], links['neck_tilt_link']
        if not np.allclose(pan0[:3, 3], head0[:3, 3], atol=1e-9):
            raise ValueError('neck pan and tilt axes must intersect (docs/robot.md)')
        if not np.allclose(pan0[:2, 3], 0.0, atol=1e-9):
            raise ValueError("the neck pan axis must pass through base_link's z axis")
        self.neck_origin = head0[:3, 3].copy()
        head2base_inv = invert_transform(head0)
        M = REP103_TO_CAMSTYLE
        self.module, self.hand_eye_R, self.hand_eye_p, self.hand_eye_G = {}, {}, {}, {}
        self.f, self.offset, self.size = {}, {}, {}
        for side in SIDES:
            eye_pan0 = links[f'{side}_eye_pan_link']
            tilt0 = links[f'{side}_eye_tilt_link']
            if not np.allclose(eye_pan0[:3, 3], tilt0[:3, 3], atol=1e-9):
                raise ValueError(f'{side} eye: pan and tilt axes must intersect (docs/robot.md)')
            self.module[side] = tuple(float(v) for v in M @ (head2base_inv @ eye_pan0)[:3, 3])
            cam = links[model.camera[side].frame]
            cam2tilt = invert_transform(tilt0) @ cam
            R = M @ cam2tilt[:3, :3]
            self.hand_eye_R[side] = R
            self.hand_eye_p[side] = tuple(float(v) for v in M @ cam2tilt[:3, 3])
            # G maps eye coordinates to optical ones: rows of R^T, as nested tuples for speed.
            self.hand_eye_G[side] = tuple(tuple(float(v) for v in row) for row in R.T)
            spec = model.camera[side]
            self.f[side] = (float(spec.fx), float(spec.fy))
            self.offset[side] = (float(spec.cx) - 0.5 * (spec.width - 1),
                                 float(spec.cy) - 0.5 * (spec.height - 1))
            self.size[side] = (int(spec.width), int(spec.height))
        lo, hi = model.lower, model.upper
        self.head_pan_range = self._paper_pan_range(lo[0], hi[0])
        self.head_tilt_range = (float(lo[1]), float(hi[1]))
        left_pan = self._paper_pan_range(lo[2], hi[2])
        right_pan = self._paper_pan_range(lo[4], hi[4])
        self.eye_pan_range = (max(left_pan[0], right_pan[0]), min(left_pan[1], right_pan[1]))
        self.eye_tilt_range = (float(max(lo[3], lo[5])), float(min(hi[3], hi[5])))
        self.eye_pan_range_side = {'left': left_pan, 'right': right_pan}
        self.eye_tilt_range_side = {'left': (float(lo[3]), float(hi[3])),
                                    'right': (float(lo[5]), float(hi[5]))}

    @staticmethod
    def _paper_pan_range(lower, upper):
        a, _ = paper_angles_from_ros(np.array([lower, upper]), 0.0)
        return (float(min(a)), float(max(a)))

    # -- angle conventions -------------------------------------------------------------------

    def paper_from_joints(self, q):
        """Paper angles (head_pan, head_tilt, l_pan, l_tilt, r_pan, r_tilt) (rad) of joints q (6,).

        Joint offsets of the model (a deliberately wrong model) are added first, as
        ``HeadModel`` does.
        """
        q = np.asarray(q, dtype=float) + self.joint_offsets
        pans, tilts = paper_angles_from_ros(q[0::2], q[1::2])
        return (float(pans[0]), float(tilts[0]), float(pans[1]), float(tilts[1]),
                float(pans[2]), float(tilts[2]))

    def joints_from_paper(self, head_pan, head_tilt, l_pan, l_tilt, r_pan, r_tilt):
        """Joint vector (6,) in HEAD_JOINTS order (URDF signs, rad) from paper angles."""
        pans, tilts = ros_angles_from_paper(np.array([head_pan, l_pan, r_pan]),
                                            np.array([head_tilt, l_tilt, r_tilt]))
        q = np.empty(6)
        q[0::2] = pans
        q[1::2] = tilts
        return q - self.joint_offsets

    # -- frames ------------------------------------------------------------------------------

    def robot_from_base(self, point):
        """Target (3,) in base_link (m, REP-103) -> robot frame R (camera style), as a tuple."""
        p = REP103_TO_CAMSTYLE @ (np.asarray(point, dtype=float) - self.neck_origin)
        return (float(p[0]), float(p[1]), float(p[2]))

    def base_from_robot(self, point):
        """Robot-frame point (camera style) -> base_link (3,) (m, REP-103)."""
        return REP103_TO_CAMSTYLE.T @ np.asarray(point, dtype=float) + self.neck_origin

    @staticmethod
    def head_from_robot(p_robot, head_pan, head_tilt):
        """Robot-frame point -> head frame H at the given paper head angles (tuple, m)."""
        return _rotate_t(head_pan, head_tilt, p_robot)

    def camera_point(self, side, p_head, pan, tilt):
        """Head-frame point -> that camera's optical frame, eye at paper angles (tuple, m)."""
        m = self.module[side]
        e = _rotate_t(pan, tilt, (p_head[0] - m[0], p_head[1] - m[1], p_head[2] - m[2]))
        ph = self.hand_eye_p[side]
        v = (e[0] - ph[0], e[1] - ph[1], e[2] - ph[2])
        G = self.hand_eye_G[side]
        return (G[0][0] * v[0] + G[0][1] * v[1] + G[0][2] * v[2],
                G[1][0] * v[0] + G[1][1] * v[1] + G[1][2] * v[2],
                G[2][0] * v[0] + G[2][1] * v[1] + G[2][2] * v[2])

    def pixel_offset(self, side, p_cam):
        """Image offset (du, dv) (px) of an optical-frame point from the image centre."""
        (fx, fy), (ox, oy) = self.f[side], self.offset[side]
        z = p_cam[2]
        if z <= 1e-9:
            return (math.nan, math.nan)
        return (fx * p_cam[0] / z + ox, fy * p_cam[1] / z + oy)

    def offsets(self, p_head, l_pan, l_tilt, r_pan, r_tilt):
        """``((du_l, dv_l), (du_r, dv_r))`` (px) of a head-frame point, eyes at paper angles."""
        return (self.pixel_offset('left', self.camera_point('left', p_head, l_pan, l_tilt)),
                self.pixel_offset('right', self.camera_point('right', p_head, r_pan, r_tilt)))

    def offsets_from_joints(self, q, point_base):
        """Image offsets (px) of a base_link point at joints q (6,), through this geometry."""
        hp, ht, lp, lt, rp, rt = self.paper_from_joints(q)
        p_head = self.head_from_robot(self.robot_from_base(point_base), hp, ht)
        return self.offsets(p_head, lp, lt, rp, rt)
