"""Eye policies of gaze_controller: the optimal observation pose (A.6) and verge.

Checked on the image: the target's pixel offsets computed through head_kinematics' own
HeadModel (not the solver's geometry), and against a generic numerical solver (scipy) on the
same conditions.
"""

import dataclasses
import math

from gaze_controller.eye_pose import (conic_quartic, solve_conic_on_circle, symmetric_eye_pose,
                                      verge_eye_pose)
from gaze_controller.geometry import HeadGeometry
from head_kinematics.description import load_description
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest
from scipy.optimize import least_squares

MODEL = HeadModel()
GEOM = HeadGeometry(MODEL)
CX = MODEL.camera['left'].cx
CY = MODEL.camera['left'].cy


def offsets_by_model(model, q, point_base):
    """((du_l, dv_l), (du_r, dv_r)) px through HeadModel's projection."""
    uv_l, uv_r = model.project_both(q, point_base)
    return ((uv_l[0] - model.camera['left'].cx, uv_l[1] - model.camera['left'].cy),
            (uv_r[0] - model.camera['right'].cx, uv_r[1] - model.camera['right'].cy))


def head_frame_target(geom, point_base, q_head=(0.0, 0.0)):
    """Target in the head frame H (camera style) for neck joints (URDF, rad)."""
    hp, ht, *_ = geom.paper_from_joints([q_head[0], q_head[1], 0, 0, 0, 0])
    return geom.head_from_robot(geom.robot_from_base(point_base), hp, ht)


def joints_of(geom, pose, q_head=(0.0, 0.0)):
    """URDF joint vector of an eye pose with the given neck joints."""
    hp, ht, *_ = geom.paper_from_joints([q_head[0], q_head[1], 0, 0, 0, 0])
    return geom.joints_from_paper(hp, ht, pose.l_pan, pose.l_tilt, pose.r_pan, pose.r_tilt)


def random_targets(rng, n):
    """Targets in base_link within reach of the eyes: 0.5-3 m ahead, +-25 deg, +-20 deg."""
    out = []
    for _ in range(n):
        r = rng.uniform(0.5, 3.0)
        az, el = rng.uniform(-0.45, 0.45), rng.uniform(-0.35, 0.35)
        out.append(np.array([r * math.cos(el) * math.cos(az), r * math.cos(el) * math.sin(az),
                             1.25 + r * math.sin(el)]))
    return out


def test_symmetric_pose_meets_both_conditions_on_the_nominal_model():
    rng = np.random.default_rng(7)
    for point in random_targets(rng, 200):
        q_head = rng.uniform(-0.3, 0.3, 2)
        pose = symmetric_eye_pose(GEOM, head_frame_target(GEOM, point, q_head))
        assert pose.ok, (point, pose.reason)
        assert pose.l_pan == pose.r_pan and pose.l_tilt == pose.r_tilt
        (du_l, dv_l), (du_r, dv_r) = offsets_by_model(MODEL, joints_of(GEOM, pose, q_head),
                                                      point)
        assert abs(du_l + du_r) <= 1e-6 and abs(dv_l + dv_r) <= 1e-6, (du_l, du_r, dv_l, dv_r)


def test_symmetric_pose_agrees_with_a_numerical_solver():
    rng = np.random.default_rng(11)
    lo, hi = GEOM.eye_pan_range

    def conditions(x, point):
        q = np.array([0.0, 0.0, x[0], x[1], x[0], x[1]])  # equal pans and tilts (URDF)
        (du_l, dv_l), (du_r, dv_r) = offsets_by_model(MODEL, q, point)
        return [du_l + du_r, dv_l + dv_r]

    for point in random_targets(rng, 40):
        pose = symmetric_eye_pose(GEOM, head_frame_target(GEOM, point))
        ref = least_squares(conditions, [0.0, 0.0], args=(point,), bounds=([lo, lo], [hi, hi]),
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        q = joints_of(GEOM, pose)
        assert np.allclose(q[2:4], ref.x, atol=1e-8), (q[2:4], ref.x)


def test_symmetric_pose_converges_with_hand_eye_offsets():
    # A rig whose cameras sit 25 mm off their eye axes (paper 002's six-pass case).
    desc = load_description()
    cams = {s: dataclasses.replace(c, xyz=(0.03, 0.025 if s == 'left' else -0.025, 0.02))
            for s, c in desc.cameras.items()}
    model = HeadModel(dataclasses.replace(desc, cameras=cams))
    geom = HeadGeometry(model)
    rng = np.random.default_rng(3)
    for point in random_targets(rng, 50):
        pose = symmetric_eye_pose(geom, head_frame_target(geom, point))
        assert pose.ok and pose.passes <= 8
        (du_l, dv_l), (du_r, dv_r) = offsets_by_model(model, joints_of(geom, pose), point)
        assert abs(du_l + du_r) <= 1e-6 and abs(dv_l + dv_r) <= 1e-6


def test_no_root_in_range_is_reported():
    # 70 deg to the left: beyond the eyes' +-45 deg pan.
    point = np.array([0.5, 1.4, 1.25])
    pose = symmetric_eye_pose(GEOM, head_frame_target(GEOM, point))
    assert not pose.ok and 'pan' in pose.reason
    assert GEOM.eye_pan_range[0] <= pose.l_pan <= GEOM.eye_pan_range[1]
    # Behind the robot: no pose at all.
    pose = symmetric_eye_pose(GEOM, head_frame_target(GEOM, np.array([-2.0, 0.0, 1.25])))
    assert not pose.ok


def test_conic_roots_satisfy_the_conic():
    rng = np.random.default_rng(5)
    for _ in range(300):
        A, B, C, D, E, F = rng.normal(size=6)
        for a in solve_conic_on_circle(A, B, C, D, E, F):
            c, s = math.cos(a), math.sin(a)
            assert abs(A * c * c + B * c * s + C * s * s + D * c + E * s + F) < 1e-8


def test_conic_quartic_has_the_sines_of_the_conic_roots():
    # A conic through two known angles: (cos - cos a1)(cos - cos a2) + (sin - sin a1) * 0 ...
    for a_true in (-0.6, -0.1, 0.0, 0.3, 0.7):
        # c sin(a) - s cos(a) = sin(a - x) vanishes at x = a; times (c + 2) keeps it a conic.
        A, B, C, D, E, F = math.sin(a_true), -math.cos(a_true), 0.0, 2 * math.sin(a_true), \
            -2 * math.cos(a_true), 0.0
        poly = conic_quartic(A, B, C, D, E, F)
        s = math.sin(a_true)
        assert abs(np.polyval(poly, s)) < 1e-12
        roots = solve_conic_on_circle(A, B, C, D, E, F, angle_range=(-1.0, 1.0))
        assert min(abs(r - a_true) for r in roots) < 1e-9


def test_verge_centres_both_images():
    rng = np.random.default_rng(13)
    for point in random_targets(rng, 100):
        q_head = rng.uniform(-0.3, 0.3, 2)
        hp, ht, *_ = GEOM.paper_from_joints([q_head[0], q_head[1], 0, 0, 0, 0])
        pose = verge_eye_pose(GEOM, head_frame_target(GEOM, point, q_head), hp, ht)
        assert pose.ok
        (du_l, dv_l), (du_r, dv_r) = offsets_by_model(MODEL, joints_of(GEOM, pose, q_head),
                                                      point)
        assert max(abs(du_l), abs(dv_l), abs(du_r), abs(dv_r)) <= 1e-6


def test_verge_unreachable_is_reported_and_clamped():
    pose = verge_eye_pose(GEOM, head_frame_target(GEOM, np.array([0.3, 1.5, 1.25])))
    assert not pose.ok and 'limit' in pose.reason
    assert max(abs(pose.l_pan), abs(pose.r_pan)) <= GEOM.eye_pan_range[1] + 1e-12


def test_verge_agrees_with_a_numerical_solver_with_hand_eye_offsets():
    desc = load_description()
    cams = {s: dataclasses.replace(c, xyz=(0.03, 0.02, -0.015)) for s, c in desc.cameras.items()}
    model = HeadModel(dataclasses.replace(desc, cameras=cams))
    geom = HeadGeometry(model)
    rng = np.random.default_rng(17)
    for point in random_targets(rng, 20):
        pose = verge_eye_pose(geom, head_frame_target(geom, point))
        q = joints_of(geom, pose)
        for k, side in ((2, 'left'), (4, 'right')):
            def centred(x):
                qq = q.copy()
                qq[k:k + 2] = x
                uv = model.project_both(qq, point)[0 if side == 'left' else 1]
                return [uv[0] - CX, uv[1] - CY]
            ref = least_squares(centred, [0.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
            assert np.allclose(q[k:k + 2], ref.x, atol=1e-8)


def test_geometry_refuses_another_joint_layout():
    desc = load_description()
    joints = dict(desc.joints)
    joints['left_eye_tilt'] = dataclasses.replace(joints['left_eye_tilt'], axis=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='left_eye_tilt'):
        HeadGeometry(HeadModel(dataclasses.replace(desc, joints=joints)))
