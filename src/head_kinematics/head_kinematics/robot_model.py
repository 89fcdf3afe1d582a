"""The reference robot of ``docs/robot.md`` as a kinematic model built from the robot description.

Chain (REP-103): base_link -> neck_pan -> neck_tilt -> {left,right}_eye_pan -> _eye_tilt ->
camera optical frame (the hand-eye transform). Joint vectors are in
:data:`~head_kinematics.description.HEAD_JOINTS` order:
``[neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt]`` (rad).
An optional base yaw (rad) rotates the whole head about the neck's vertical axis, i.e. about
base_link's z axis.

Two implementations of the same chain live here. :meth:`HeadModel.link_transforms` composes
4 x 4 matrices joint by joint (the readable reference); the hot paths
(:meth:`HeadModel.camera_poses`, :meth:`HeadModel.camera_poses_batch`, the Jacobians) use a
closed-form product precompiled from the description: a joint about a coordinate axis only
mixes two columns of the running rotation, fixed rotations keep only their non-zero entries, and
the same code runs on Python floats (one configuration) and on numpy arrays (a batch). Tests
hold the two implementations equal to rounding.

On top of the forward kinematics: the gaze state at a configuration (fixation point, vergence,
version, baseline), the virtual-mechanism tips and their analytic branching Jacobian (paper 001,
``docs/gaze_math.md`` B), and the closed-form "verge" inverse kinematics that centres a point in
both cameras for given neck angles.
"""

from dataclasses import dataclass
import math

import numpy as np

from .description import HEAD_JOINTS, load_description
from .transforms import (closest_points_on_lines, rotation_about_axis, transform_from,
                         transform_from_xyz_rpy)

__all__ = [
    'HeadModel',
    'check_head_joints',
    'head_joints_from_mapping',
    'GazeState',
    'VergeSolution',
    'VM_COLUMNS',
    'VM_COLUMNS_NO_BASE',
    'VM_EYE_COLUMNS',
    'FIXATION_OK',
    'FIXATION_PARALLEL',
    'FIXATION_DIVERGING',
    'FIXATION_TOO_FAR',
    'FIXATION_SKEW',
]

SIDES = ('left', 'right')

#: Columns of :meth:`HeadModel.vm_jacobian` (``include_base=True``): the branching tree of paper
#: 001 with the common joints first, then each eye's pan, tilt and virtual length.
VM_COLUMNS = ('base_yaw', 'neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt',
              'left_vm_length', 'right_eye_pan', 'right_eye_tilt', 'right_vm_length')
#: Columns of :meth:`HeadModel.vm_jacobian` with ``include_base=False``.
VM_COLUMNS_NO_BASE = VM_COLUMNS[1:]
#: Columns of :meth:`HeadModel.vm_eye_jacobian` (``include_base=True``), for one eye.
VM_EYE_COLUMNS = ('base_yaw', 'neck_pan', 'neck_tilt', 'eye_pan', 'eye_tilt', 'vm_length')

#: :attr:`GazeState.status` values.
FIXATION_OK = 'ok'
FIXATION_PARALLEL = 'parallel'
FIXATION_DIVERGING = 'diverging'
FIXATION_TOO_FAR = 'too_far'
FIXATION_SKEW = 'skew'

_BOTTOM = [0.0, 0.0, 0.0, 1.0]

# Rotation about coordinate axis k mixes these two columns (i, j): i' = c i + s j, j' = c j - s i.
_AXIS_PAIRS = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


def check_head_joints(q, name='q'):
    """Return ``q`` as a float array of shape (6,) or (N, 6), checking shape and finiteness."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,) or q.ndim > 2:
        raise ValueError(f'{name} must have shape (6,) or (N, 6) in HEAD_JOINTS order, '
                         f'got {q.shape}')
    if not np.all(np.isfinite(q)):
        raise ValueError(f'{name} must be finite')
    return q


def head_joints_from_mapping(joints):
    """Head joint vector (6,) (rad, HEAD_JOINTS order) from ``{name: position}``.

    Values may also be ``(position, velocity)`` pairs, as
    :func:`head_kinematics.ros_utils.parse_joint_state` returns them. Raises ``ValueError``
    naming the missing head joints.
    """
    missing = [n for n in HEAD_JOINTS if n not in joints]
    if missing:
        raise ValueError(f'head joints missing: {missing}')
    values = [joints[n] for n in HEAD_JOINTS]
    q = np.array([v[0] if isinstance(v, (tuple, list)) else v for v in values], dtype=float)
    return check_head_joints(q)


def _check_point(point, name='point'):
    point = np.asarray(point, dtype=float)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f'{name} must be 3 finite numbers (m), got {point!r}')
    return point


# -- the precompiled chain: works on floats and on numpy arrays alike ------------------------


class _Link:
    """One joint (or fixed transform) of the chain, prepared for the closed-form product."""

    def __init__(self, xyz, R_origin, axis=None):
        self.t = tuple((k, float(v)) for k, v in enumerate(xyz) if v != 0.0)
        R_origin = np.asarray(R_origin, dtype=float)
        self.fixed = None if np.array_equal(R_origin, np.eye(3)) else _sparse_columns(R_origin)
        # A signed permutation (the usual optical-frame rotation) only picks and negates.
        self.permutation = None
        if self.fixed is not None and all(len(c) == 1 and abs(c[0][1]) == 1.0
                                          for c in self.fixed):
            self.permutation = tuple((c[0][0], c[0][1] > 0.0) for c in self.fixed)
        self.pair = None
        self.general = None
        self.axis = None
        if axis is None:
            return
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        self.axis = axis
        nonzero = np.flatnonzero(np.abs(axis) > 0.0)
        if len(nonzero) == 1:
            k = int(nonzero[0])
            self.pair = _AXIS_PAIRS[k]
            self.sign = float(np.sign(axis[k]))
        else:
            # R(a) = I + sin(a) K + (1 - cos(a)) K^2 = A + sin(a) B + cos(a) C.
            K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                          [-axis[1], axis[0], 0.0]])
            self.general = (np.eye(3) + K @ K, K, -K @ K)


def _sparse_columns(M):
    """Per output column, the (row index, value) pairs of the non-zero entries of ``M``."""
    return tuple(tuple((k, float(M[k, c])) for k in range(3) if M[k, c] != 0.0)
                 for c in range(3))


def _translate(R, p, t):
    r0, r1, r2 = R
    if len(t) == 1:
        ((k, v),) = t
        p[0] = p[0] + r0[k] * v
        p[1] = p[1] + r1[k] * v
        p[2] = p[2] + r2[k] * v
        return
    for r, row in enumerate(R):
        acc = p[r]
        for k, v in t:
            acc = acc + row[k] * v
        p[r] = acc


def _multiply_fixed(R, link):
    if link.permutation is not None:
        for r, row in enumerate(R):
            R[r] = [row[k] if positive else -row[k] for k, positive in link.permutation]
        return
    for r, row in enumerate(R):
        new = []
        for terms in link.fixed:
            acc = None
            for k, v in terms:
                term = row[k] * v
                acc = term if acc is None else acc + term
            new.append(0.0 if acc is None else acc)
        R[r] = new


def _advance_origin(link, R, p):
    """Move the frame (R, p) through the fixed origin of ``link`` (in place)."""
    if link.t:
        _translate(R, p, link.t)
    if link.fixed is not None:
        _multiply_fixed(R, link)


def _rotate(link, R, angle, trig):
    """Turn the rotation R about the joint axis of ``link`` by ``angle`` rad (in place)."""
    if link.pair is not None:
        c, s = trig.cos(angle), trig.sin(angle)
        if link.sign < 0.0:
            s = -s
        i, j = link.pair
        r0, r1, r2 = R
        a, b = r0[i], r0[j]
        r0[i] = c * a + s * b
        r0[j] = c * b - s * a
        a, b = r1[i], r1[j]
        r1[i] = c * a + s * b
        r1[j] = c * b - s * a
        a, b = r2[i], r2[j]
        r2[i] = c * a + s * b
        r2[j] = c * b - s * a
    elif link.general is not None:
        A, B, C = link.general
        c, s = trig.cos(angle), trig.sin(angle)
        M = [[A[k, m] + s * B[k, m] + c * C[k, m] for m in range(3)] for k in range(3)]
        for r in range(3):
            row = R[r]
            R[r] = [row[0] * M[0][m] + row[1] * M[1][m] + row[2] * M[2][m] for m in range(3)]


def _axis_world(link, R):
    """The joint axis (3 entries) of ``link`` in base_link, R being the frame after its origin."""
    a = link.axis
    return [R[r][0] * a[0] + R[r][1] * a[1] + R[r][2] * a[2] for r in range(3)]


@dataclass(frozen=True)
class GazeState:
    """Where the two optical axes look at one configuration (:meth:`HeadModel.gaze_state`).

    Attributes
    ----------
    camera_poses : tuple of ndarray, shape (4, 4) each
        ``(left_camera2base, right_camera2base)``, the optical frames in base_link.
    fixation_point : ndarray, shape (3,), or None
        The closest point between the two optical axes (midpoint of their common perpendicular)
        in base_link (m); None unless :attr:`status` is :data:`FIXATION_OK`.
    status : str
        :data:`FIXATION_OK`, :data:`FIXATION_PARALLEL` (no closest point),
        :data:`FIXATION_DIVERGING` (the axes come closest behind a camera),
        :data:`FIXATION_TOO_FAR` (beyond ``max_distance``) or :data:`FIXATION_SKEW` (the axes miss
        each other by more than ``max_gap``).
    reason : str
        Why there is no fixation point, with numbers; empty when there is one.
    distances : ndarray, shape (2,)
        Distance (m) from each optical centre along its axis to its closest point (negative:
        behind the camera); NaN for parallel axes.
    gap : float
        Distance (m) between the axes at their closest approach; NaN for parallel axes.
    vergence : float
        Angle (rad) between the optical axes: positive when they converge in front of both
        cameras, negative otherwise (0 when parallel).
    version : float
        Azimuth (rad, positive to the left) of the cyclopean gaze direction (the bisector of the
        two optical axes) in the head frame ``neck_tilt_link``; the mean eye pan when both eyes
        share one tilt.
    baseline : float
        Distance (m) between the two optical centres (it changes with the eye angles because
        each optical centre sits in front of its eye's rotation centre).
    """

    camera_poses: tuple
    fixation_point: np.ndarray | None
    status: str
    reason: str
    distances: np.ndarray
    gap: float
    vergence: float
    version: float
    baseline: float

    @property
    def ok(self):
        """True when :attr:`fixation_point` is available."""
        return self.fixation_point is not None


@dataclass(frozen=True)
class VergeSolution:
    """Result of :meth:`HeadModel.verge_eyes`.

    Attributes
    ----------
    reachable : bool
        True when both eyes can centre the point within their joint ranges.
    q : ndarray, shape (6,), or None
        Head joints (rad, HEAD_JOINTS order: the given neck angles, the solved eye angles) that
        centre the point in both cameras; always inside the limits; None when unreachable.
    reason : str
        Empty when reachable; otherwise what stops it, naming the joint, the limit and the
        angle needed.
    limits : tuple of str
        The violated limits as ``'<joint>.lower'`` / ``'<joint>.upper'``, or the geometric
        obstacle (``'<side>_eye.geometry'``); empty when reachable.
    q_nearest : ndarray, shape (6,), or None
        The needed angles clamped into the ranges (a best effort to command when unreachable);
        None when there is no geometric solution at all.
    distances : ndarray, shape (2,)
        Distance (m) from each optical centre to the point along its optical axis (NaN where
        there is no geometric solution).
    """

    reachable: bool
    q: np.ndarray | None
    reason: str
    limits: tuple
    q_nearest: np.ndarray | None
    distances: np.ndarray

    @property
    def limit(self):
        """The first violated limit (see :attr:`limits`), or ''."""
        return self.limits[0] if self.limits else ''


class HeadModel:
    """Kinematics of both cameras of the reference robot, from one description.

    Forward kinematics (:meth:`camera_poses`, :meth:`camera_poses_batch`,
    :meth:`link_transforms`), the gaze state (:meth:`gaze_state`, :meth:`fixation_point`), the
    virtual mechanism of paper 001 (:meth:`vm_tips`, :meth:`vm_jacobian`,
    :meth:`vm_eye_jacobian`, :meth:`vm_lengths`) and the fixation IK (:meth:`verge_eyes`).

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
        self._compile()

    def _compile(self):
        """Prepare the closed-form chain and check what the closed-form verge IK needs."""
        d = self.description
        j = d.joints
        self._links = {n: _Link(j[n].xyz, self._origin[n][:3, :3], j[n].axis)
                       for n in HEAD_JOINTS}
        self._camera_links = {s: _Link(d.cameras[s].xyz, self._hand_eye[s][:3, :3])
                              for s in SIDES}
        self._verge_problem = ''
        for side in SIDES:
            pan, tilt = self._links[f'{side}_eye_pan'], self._links[f'{side}_eye_tilt']
            optical_axis = self._hand_eye[side][:3, 2]
            if pan.pair != _AXIS_PAIRS[2]:
                self._verge_problem = f'{side}_eye_pan axis is not the link z axis'
            elif tilt.pair != _AXIS_PAIRS[1] or tilt.fixed is not None or tilt.t:
                self._verge_problem = (f'{side}_eye_tilt is not a y-axis joint at the pan '
                                       'joint origin')
            elif not np.allclose(optical_axis, (1.0, 0.0, 0.0), atol=1e-12):
                self._verge_problem = (f'{side} camera optical axis is not the x axis '
                                       'of the tilt link')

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

    def _angles(self, q):
        """Checked joint angles with the model's offsets, as floats (6,) or arrays (N,)."""
        # Offsets are read on every call: callers may change them on a live model.
        q = np.asarray(q, dtype=float)
        if q.shape == (6,):
            a = (q + self.joint_offsets).tolist()
            if all(map(math.isfinite, a)):
                return a
        q = check_head_joints(q) + self.joint_offsets
        return q.tolist() if q.ndim == 1 else list(q.T)

    def _chain(self, a, base_yaw, trig, joints=False):
        """Closed-form chain at angles ``a`` (6 floats or 6 arrays) and ``base_yaw``.

        Returns ``(head, {side: (R, p)})`` with ``head = (R, p)`` of neck_tilt_link, rotations
        as 3 row lists and positions as 3 entries, all in base_link. With ``joints`` also
        ``{side: [(origin, axis)] * 4}`` for neck pan, neck tilt, eye pan, eye tilt.
        """
        if base_yaw is None or (trig is math and base_yaw == 0.0):
            R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        else:
            c, s = trig.cos(base_yaw), trig.sin(base_yaw)
            R = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        p = [0.0, 0.0, 0.0]
        links = self._links
        common = []
        for name, angle in (('neck_pan', a[0]), ('neck_tilt', a[1])):
            link = links[name]
            _advance_origin(link, R, p)
            if joints:
                common.append((list(p), _axis_world(link, R)))
            _rotate(link, R, angle, trig)
        head = ([row[:] for row in R], list(p))
        cams = {}
        axes = {}
        for i, side in enumerate(SIDES):
            Rs = [row[:] for row in R]
            ps = list(p)
            eye = list(common)
            for name, angle in ((f'{side}_eye_pan', a[2 + 2 * i]),
                                (f'{side}_eye_tilt', a[3 + 2 * i])):
                link = links[name]
                _advance_origin(link, Rs, ps)
                if joints:
                    eye.append((list(ps), _axis_world(link, Rs)))
                _rotate(link, Rs, angle, trig)
            _advance_origin(self._camera_links[side], Rs, ps)
            cams[side] = (Rs, ps)
            axes[side] = eye
        if joints:
            return head, cams, axes
        return head, cams

    def camera_poses(self, q, base_yaw=0.0):
        """``(left_camera2base, right_camera2base)``: optical frames in base_link (4 x 4).

        Closed-form product (see the module docstring), equal to :meth:`link_transforms` to
        rounding. ``q`` of shape (N, 6) gives two (N, 4, 4) stacks (see
        :meth:`camera_poses_batch`).
        """
        a = self._angles(q)
        if not isinstance(a[0], float):
            both = self.camera_poses_batch(q, base_yaw)
            return both[:, 0], both[:, 1]
        _, cams = self._chain(a, float(base_yaw), math)
        (Rl, pl), (Rr, pr) = cams['left'], cams['right']
        both = np.array([[Rl[0] + [pl[0]], Rl[1] + [pl[1]], Rl[2] + [pl[2]], _BOTTOM],
                         [Rr[0] + [pr[0]], Rr[1] + [pr[1]], Rr[2] + [pr[2]], _BOTTOM]])
        return both[0], both[1]

    def camera_poses_batch(self, Q, base_yaw=None):
        """Optical frames of both cameras for many configurations at once.

        Parameters
        ----------
        Q : array-like, shape (N, 6)
            Head joints (rad) in HEAD_JOINTS order, one configuration per row.
        base_yaw : float or array-like of shape (N,), optional
            Base yaw (rad) of each configuration; None (the default) means 0.

        Returns
        -------
        ndarray, shape (N, 2, 4, 4)
            ``[:, 0]`` the left, ``[:, 1]`` the right camera-to-base_link transforms.
        """
        Q = check_head_joints(np.atleast_2d(Q), 'Q')
        n = Q.shape[0]
        a = self._angles(Q)
        if base_yaw is not None:
            base_yaw = np.broadcast_to(np.asarray(base_yaw, dtype=float), (n,))
            if not np.all(np.isfinite(base_yaw)):
                raise ValueError('base_yaw must be finite')
        _, cams = self._chain(a, base_yaw, np)
        out = np.zeros((n, 2, 4, 4))
        for k, side in enumerate(SIDES):
            R, p = cams[side]
            for r in range(3):
                for c in range(3):
                    out[:, k, r, c] = R[r][c]
                out[:, k, r, 3] = p[r]
        out[:, :, 3, 3] = 1.0
        return out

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

    # -- gaze state ---------------------------------------------------------------------------

    def gaze_state(self, q, base_yaw=0.0, parallel_tol=1e-9, max_distance=None, max_gap=None):
        """Fixation point, vergence, version and baseline at one configuration.

        Parameters
        ----------
        q : array-like, shape (6,)
            Head joints (rad), HEAD_JOINTS order.
        base_yaw : float
            Base yaw (rad).
        parallel_tol : float
            Axes closer than this angle (rad) to parallel have no fixation point.
        max_distance : float, optional
            If given, a fixation point farther (m) than this from both optical centres is
            refused as :data:`FIXATION_TOO_FAR` (nearly parallel axes: a depth that one
            0.072 deg step changes by metres is not a fixation point).
        max_gap : float, optional
            If given, skew axes that miss each other by more than this (m) are refused as
            :data:`FIXATION_SKEW`.

        Returns
        -------
        GazeState
        """
        left, right = self.camera_poses(q, base_yaw)
        pl, zl = left[:3, 3], left[:3, 2]
        pr, zr = right[:3, 3], right[:3, 2]
        baseline = float(np.linalg.norm(pl - pr))
        angle = float(np.arctan2(np.linalg.norm(np.cross(zl, zr)), zl @ zr))
        head_R = self._head_rotation(q, base_yaw)
        g = head_R.T @ (zl + zr)
        version = float(np.arctan2(g[1], g[0]))
        ts = closest_points_on_lines(pl, zl, pr, zr, parallel_tol)
        poses = (left, right)
        if ts is None:
            return GazeState(poses, None, FIXATION_PARALLEL,
                             f'parallel optical axes (angle {angle:.3g} rad < {parallel_tol:g}'
                             ' rad): no fixation point', np.full(2, np.nan), float('nan'),
                             0.0, version, baseline)
        tl, tr = ts
        cl, cr = pl + tl * zl, pr + tr * zr
        gap = float(np.linalg.norm(cl - cr))
        distances = np.array([tl, tr])
        if tl <= 0.0 or tr <= 0.0:
            behind = ' and '.join(f'{t:.3g} m along the {s} axis' for s, t in
                                  zip(SIDES, (tl, tr)) if t <= 0.0)
            return GazeState(poses, None, FIXATION_DIVERGING,
                             f'diverging optical axes: closest approach behind the camera '
                             f'({behind})', distances, gap, -angle, version, baseline)
        point = 0.5 * (cl + cr)
        if max_distance is not None and min(tl, tr) > max_distance:
            return GazeState(poses, None, FIXATION_TOO_FAR,
                             f'nearly parallel optical axes (angle {angle:.3g} rad): fixation '
                             f'{min(tl, tr):.1f} m away, beyond {max_distance:g} m',
                             distances, gap, angle, version, baseline)
        if max_gap is not None and gap > max_gap:
            return GazeState(poses, None, FIXATION_SKEW,
                             f'skew optical axes miss each other by {gap:.3g} m '
                             f'(more than {max_gap:g} m)', distances, gap, angle, version,
                             baseline)
        return GazeState(poses, point, FIXATION_OK, '', distances, gap, angle, version,
                         baseline)

    def fixation_point(self, q, base_yaw=0.0, parallel_tol=1e-9):
        """``(point (3,) m in base_link, '')`` where the optical axes meet, or ``(None, reason)``.

        The point is the midpoint of the axes' common perpendicular; parallel axes and axes
        that come closest behind a camera give None and the reason.
        """
        state = self.gaze_state(q, base_yaw, parallel_tol)
        return state.fixation_point, state.reason

    def _head_rotation(self, q, base_yaw):
        head, _ = self._chain(self._angles(q), float(base_yaw), math)
        return np.array(head[0])

    # -- virtual mechanism (paper 001) ---------------------------------------------------------

    def _check_lengths(self, lengths):
        lengths = np.asarray(lengths, dtype=float)
        if lengths.shape != (2,) or not np.all(np.isfinite(lengths)):
            raise ValueError(f'lengths must be 2 finite numbers (m: left, right), got {lengths!r}')
        return lengths

    def vm_tips(self, q, lengths, base_yaw=0.0):
        """Tips of the two virtual mechanisms ``x_vm = p_cam + l z_cam`` in base_link.

        Parameters
        ----------
        q : array-like, shape (6,)
            Head joints (rad), HEAD_JOINTS order.
        lengths : array-like, shape (2,)
            Virtual lengths ``(l_L, l_R)`` (m) along each optical axis.
        base_yaw : float
            Base yaw (rad).

        Returns
        -------
        ndarray, shape (2, 3)
            Row 0 the left, row 1 the right tip (m).
        """
        lengths = self._check_lengths(lengths)
        left, right = self.camera_poses(q, base_yaw)
        return np.array([left[:3, 3] + lengths[0] * left[:3, 2],
                         right[:3, 3] + lengths[1] * right[:3, 2]])

    def vm_lengths(self, q, point, base_yaw=0.0):
        """Virtual lengths (2,) (m) that bring each tip nearest a base_link ``point`` (3,)."""
        point = _check_point(point)
        left, right = self.camera_poses(q, base_yaw)
        return np.array([(point - T[:3, 3]) @ T[:3, 2] for T in (left, right)])

    def _vm_parts(self, q, lengths, base_yaw):
        """Tips (2, 3) and the per-eye Jacobians (2, 3, 6) in :data:`VM_EYE_COLUMNS` order."""
        lengths = self._check_lengths(lengths)
        _, cams, axes = self._chain(self._angles(q), float(base_yaw), math, joints=True)
        tips = np.empty((2, 3))
        J = np.empty((2, 3, 6))
        for k, side in enumerate(SIDES):
            R, p = cams[side]
            z = np.array([R[0][2], R[1][2], R[2][2]])
            x = np.array(p) + lengths[k] * z
            tips[k] = x
            origins = np.array([[0.0, 0.0, 0.0]] + [o for o, _ in axes[side]])
            ws = np.array([[0.0, 0.0, 1.0]] + [w for _, w in axes[side]])
            # A revolute joint moves the tip by w x (x - o); the virtual prismatic joint along z.
            J[k, :, :5] = np.cross(ws, x - origins).T
            J[k, :, 5] = z
        return tips, J

    def vm_eye_jacobian(self, q, length, side, base_yaw=0.0, include_base=True):
        """Analytic Jacobian (3 x 6, or 3 x 5 without base) of one eye's virtual-mechanism tip.

        Columns in :data:`VM_EYE_COLUMNS` order: base_yaw (dropped when ``include_base`` is
        False), neck_pan, neck_tilt, that eye's pan and tilt (m/rad), its virtual length
        (m/m). ``length`` is that eye's virtual length (m); ``side`` 'left' or 'right'.
        """
        if side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        lengths = (length, length)
        _, J = self._vm_parts(q, lengths, base_yaw)
        J = J[SIDES.index(side)]
        return J if include_base else J[:, 1:]

    def vm_jacobian(self, q, lengths, base_yaw=0.0, include_base=True):
        """Stacked branching Jacobian ``[J_L; J_R]`` of the two virtual-mechanism tips.

        Parameters
        ----------
        q : array-like, shape (6,)
            Head joints (rad), HEAD_JOINTS order.
        lengths : array-like, shape (2,)
            Virtual lengths ``(l_L, l_R)`` (m).
        base_yaw : float
            Base yaw (rad), about base_link's z axis.
        include_base : bool
            Include the base-yaw column.

        Returns
        -------
        ndarray, shape (6, 9), or (6, 8) without the base
            Rows 0-2: d(left tip)/dq, rows 3-5: d(right tip)/dq, in m per rad (m per m for the
            lengths). Columns in :data:`VM_COLUMNS` order (:data:`VM_COLUMNS_NO_BASE` without
            the base): ``base_yaw, neck_pan, neck_tilt, left_eye_pan, left_eye_tilt,
            left_vm_length, right_eye_pan, right_eye_tilt, right_vm_length``; each branch has
            zeros in the other branch's columns.
        """
        _, J = self._vm_parts(q, lengths, base_yaw)
        out = np.zeros((6, 9))
        out[:3, :6] = J[0]
        out[3:, :3] = J[1][:, :3]
        out[3:, 6:] = J[1][:, 3:]
        return out if include_base else out[:, 1:]

    def vm_tips_and_jacobian(self, q, lengths, base_yaw=0.0, include_base=True):
        """``(vm_tips (2, 3), vm_jacobian (6, 9) or (6, 8))`` in one pass of the chain."""
        tips, J = self._vm_parts(q, lengths, base_yaw)
        out = np.zeros((6, 9))
        out[:3, :6] = J[0]
        out[3:, :3] = J[1][:, :3]
        out[3:, 6:] = J[1][:, 3:]
        return tips, (out if include_base else out[:, 1:])

    # -- fixation inverse kinematics -------------------------------------------------------------

    def verge_eyes(self, point, neck_pan=0.0, neck_tilt=0.0, base_yaw=0.0):
        """Closed-form eye angles that centre a base_link point in both cameras.

        Each eye turns so that its optical axis passes through the point (a fixation: the
        axes meet there). The optical centre's offset from the eye's rotation centre (0.03 m
        forward on the reference robot, any offset in general) is part of the solution: the
        point must lie in front of the optical centre.

        Parameters
        ----------
        point : array-like, shape (3,)
            Target in base_link (m).
        neck_pan, neck_tilt : float
            Neck joint angles (rad) to solve the eyes for; they must lie inside their ranges.
        base_yaw : float
            Base yaw (rad).

        Returns
        -------
        VergeSolution
            ``q`` (6,) inside the limits when reachable; otherwise ``reachable`` False, ``q``
            None and ``reason`` / ``limits`` naming the limit.
        """
        if self._verge_problem:
            raise NotImplementedError(f'closed-form verge needs pan-then-tilt eyes with the '
                                      f'optical axis along the tilt link x: {self._verge_problem}')
        point = _check_point(point)
        neck = [float(neck_pan), float(neck_tilt)]
        if not all(math.isfinite(v) for v in neck + [float(base_yaw)]):
            raise ValueError('neck angles and base_yaw must be finite')
        problems = []
        for k, name in enumerate(HEAD_JOINTS[:2]):
            if neck[k] < self.lower[k] or neck[k] > self.upper[k]:
                end = 'lower' if neck[k] < self.lower[k] else 'upper'
                problems.append((f'{name}.{end}', f'{name} {neck[k]:.4f} rad is outside its '
                                 f'range [{self.lower[k]:.4f}, {self.upper[k]:.4f}] rad'))
        offs = self.joint_offsets
        a_neck = [neck[0] + float(offs[0]), neck[1] + float(offs[1])]
        head, _ = self._chain(a_neck + [0.0] * 4, float(base_yaw), math)
        R_head, p_head = head
        q = np.array(neck + [0.0] * 4)
        distances = np.full(2, np.nan)
        geometric = True
        for i, side in enumerate(SIDES):
            pan = self._links[f'{side}_eye_pan']
            R = [row[:] for row in R_head]
            p = list(p_head)
            _advance_origin(pan, R, p)
            d = point - np.array(p)
            v = [R[0][k] * d[0] + R[1][k] * d[1] + R[2][k] * d[2] for k in range(3)]
            c = self.description.cameras[side].xyz
            solved = _aim_pan_tilt(v, c)
            if isinstance(solved, str):
                geometric = False
                problems.append((f'{side}_eye.geometry', f'{side} eye: {solved}'))
                continue
            a, b, rng = solved
            distances[i] = rng
            tilt = self._links[f'{side}_eye_tilt']
            qp = pan.sign * a - float(offs[2 + 2 * i])
            qt = tilt.sign * b - float(offs[3 + 2 * i])
            for k, value in ((2 + 2 * i, qp), (3 + 2 * i, qt)):
                q[k] = value
                name = HEAD_JOINTS[k]
                if value < self.lower[k] - 1e-12 or value > self.upper[k] + 1e-12:
                    end = 'lower' if value < self.lower[k] else 'upper'
                    bound = self.lower[k] if end == 'lower' else self.upper[k]
                    problems.append((f'{name}.{end}', f'{name} would need {value:.4f} rad, '
                                     f'beyond its {end} limit {bound:.4f} rad'))
        if problems:
            return VergeSolution(False, None, 'unreachable: ' + '; '.join(t for _, t in problems),
                                 tuple(n for n, _ in problems),
                                 np.clip(q, self.lower, self.upper) if geometric else None,
                                 distances)
        return VergeSolution(True, np.clip(q, self.lower, self.upper), '', (), None, distances)


def _aim_pan_tilt(v, c):
    """Pan a, tilt b (rad) with Rz(a) Ry(b) (c + r x) = v for r > 0, or a reason string.

    ``v`` (3,) is the target in the eye pan joint's frame at zero angle and ``c`` (3,) the
    optical centre in the tilt link, whose x axis is the optical axis; ``r`` (m) is then the
    target's distance from the optical centre along the axis.
    """
    rho = math.hypot(v[0], v[1])
    if rho <= abs(c[1]) or rho < 1e-12:
        return 'target on (or too near) the pan axis: no pan centres it'
    a = math.atan2(v[1], v[0]) - math.asin(c[1] / rho)
    m0 = math.cos(a) * v[0] + math.sin(a) * v[1]
    m2 = v[2]
    sigma = math.hypot(m0, m2)
    if sigma <= abs(c[2]):
        return 'target too near the tilt axis: no tilt centres it'
    b = math.asin(c[2] / sigma) - math.atan2(m2, m0)
    r = math.sqrt(sigma * sigma - c[2] * c[2]) - c[0]
    if r <= 0.0:
        return (f'target {r + c[0]:.3f} m from the eye centre, not in front of the optical '
                f'centre {c[0]:.3f} m ahead of it')
    a = math.remainder(a, math.tau)
    b = math.remainder(b, math.tau)
    return a, b, r
