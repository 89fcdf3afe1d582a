"""The reference robot's kinematics (HeadModel): FK, gaze state, virtual mechanism, verge IK.

Tolerances: the steppers resolve 0.072 deg = 1.3e-3 rad, one pixel is 1 / 350 rad = 2.9e-3 rad,
so 1e-6 rad / 1e-6 m leave three orders of magnitude for the kinematics to be exact, and the
FK comparison with PyBullet is limited by PyBullet's single-precision link poses (~5e-7).
"""

import math
from pathlib import Path

import numpy as np
import pybullet
import pytest

from head_kinematics.description import HEAD_JOINTS, load_description, urdf_from_description
from head_kinematics.robot_model import (FIXATION_DIVERGING, FIXATION_PARALLEL,
                                         FIXATION_SKEW, FIXATION_TOO_FAR, HeadModel,
                                         head_joints_from_mapping, VM_COLUMNS,
                                         VM_COLUMNS_NO_BASE)
from head_kinematics.transforms import (invert_transform, matrix_from_quaternion_xyzw,
                                        quaternion_xyzw_from_matrix, transform_from)

REPO = Path(__file__).resolve().parents[2]
ANGLE_TOL = 1e-6   # rad
LENGTH_TOL = 1e-6  # m


@pytest.fixture(scope='module')
def model():
    return HeadModel(load_description(REPO / 'config' / 'robot.yaml'))


def random_configurations(model, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower, model.upper, (n, 6)), rng.uniform(-math.pi, math.pi, n)


def rotation_error(A, B):
    """Angle (rad) of the rotation taking A to B (accurate for small angles)."""
    q = quaternion_xyzw_from_matrix(A[:3, :3].T @ B[:3, :3])
    return 2.0 * math.atan2(np.linalg.norm(q[:3]), abs(q[3]))


def pointing_error(camera2base, point):
    """Angle (rad) between a camera's optical axis and the ray to ``point``."""
    d = np.asarray(point) - camera2base[:3, 3]
    z = camera2base[:3, 2]
    return math.atan2(np.linalg.norm(np.cross(z, d)), z @ d)


# -- forward kinematics -----------------------------------------------------------------------


def test_home_pose_matches_robot_md(model):
    left, right = model.camera_poses(np.zeros(6))
    np.testing.assert_allclose(left[:3, 3], [0.03, 0.15, 1.25], atol=1e-15)
    np.testing.assert_allclose(right[:3, 3], [0.03, -0.15, 1.25], atol=1e-15)
    for T in (left, right):
        np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-15)   # looks along base x
        np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-15)  # image x to the right
        np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-15)  # image y down


def test_joint_signs_follow_the_urdf(model):
    q = np.zeros(6)
    q[2] = 0.3   # left eye pan positive: looks left (+y)
    q[3] = 0.2   # left eye tilt positive: looks down (-z)
    left, _ = model.camera_poses(q)
    assert left[1, 2] > 0.0 and left[2, 2] < 0.0
    left_yawed, _ = model.camera_poses(np.zeros(6), base_yaw=0.5)
    assert left_yawed[1, 2] == pytest.approx(math.sin(0.5))


def test_closed_form_fk_equals_the_generic_chain(model):
    Q, yaw = random_configurations(model, 200, seed=10)
    for q, y in zip(Q, yaw):
        links = model.link_transforms(q, y)
        left, right = model.camera_poses(q, y)
        np.testing.assert_allclose(left, links['left_camera_optical_frame'], atol=1e-14)
        np.testing.assert_allclose(right, links['right_camera_optical_frame'], atol=1e-14)


def test_closed_form_fk_keeps_the_joint_offsets():
    offsets = np.array([0.01, -0.02, 0.03, -0.01, 0.02, 0.015])
    wrong = HeadModel(joint_offsets=offsets)
    true = HeadModel()
    q = np.array([0.1, -0.2, 0.3, 0.1, -0.2, 0.05])
    for a, b in zip(wrong.camera_poses(q, 0.2), true.camera_poses(q + offsets, 0.2)):
        np.testing.assert_allclose(a, b, atol=1e-15)
    batch = wrong.camera_poses_batch(q[None], 0.2)
    np.testing.assert_allclose(batch[0, 0], true.camera_poses(q + offsets, 0.2)[0], atol=1e-15)


def test_batch_fk_equals_single_calls(model):
    Q, yaw = random_configurations(model, 300, seed=11)
    batch = model.camera_poses_batch(Q, yaw)
    assert batch.shape == (300, 2, 4, 4)
    for k in (0, 17, 299):
        left, right = model.camera_poses(Q[k], yaw[k])
        np.testing.assert_allclose(batch[k, 0], left, atol=1e-15)
        np.testing.assert_allclose(batch[k, 1], right, atol=1e-15)
    no_yaw = model.camera_poses_batch(Q)
    np.testing.assert_allclose(no_yaw[5, 1], model.camera_poses(Q[5])[1], atol=1e-15)
    left, right = model.camera_poses(Q[:4], 0.3)
    np.testing.assert_allclose(left, model.camera_poses_batch(Q[:4], 0.3)[:, 0])


@pytest.mark.parametrize('bad', [np.zeros(5), np.zeros((2, 7)), [0, 0, np.nan, 0, 0, 0],
                                 np.zeros((2, 2, 6))])
def test_fk_rejects_bad_joint_vectors(model, bad):
    with pytest.raises(ValueError, match='q|Q'):
        model.camera_poses(bad) if np.ndim(bad) < 2 else model.camera_poses_batch(bad)


def test_fk_matches_pybullet_link_poses_over_1000_configurations(model, tmp_path):
    """Both optical frames agree with PyBullet's poses of the same URDF (1e-6 m, 1e-6 rad)."""
    client = pybullet.connect(pybullet.DIRECT)
    try:
        path = tmp_path / 'robot.urdf'
        path.write_text(urdf_from_description(model.description))
        body = pybullet.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        index = {}
        for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
            info = pybullet.getJointInfo(body, i, physicsClientId=client)
            index[info[1].decode()] = i
            index[info[12].decode()] = i
        # Link poses are reported in world; base_link's URDF frame is its inertial frame
        # moved back by the local inertial offset.
        pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
        local_pos, local_orn = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
        inertial2world = transform_from(matrix_from_quaternion_xyzw(orn), pos)
        inertial2base = transform_from(matrix_from_quaternion_xyzw(local_orn), local_pos)
        world2base = invert_transform(inertial2world @ invert_transform(inertial2base))
        Q, _ = random_configurations(model, 1000, seed=12)
        batch = model.camera_poses_batch(Q)
        worst_pos = worst_rot = 0.0
        for q, poses in zip(Q, batch):
            for name, angle in zip(HEAD_JOINTS, q):
                pybullet.resetJointState(body, index[name], angle, physicsClientId=client)
            for k, side in enumerate(('left', 'right')):
                state = pybullet.getLinkState(body, index[f'{side}_camera_optical_frame'],
                                              computeForwardKinematics=True,
                                              physicsClientId=client)
                T = world2base @ transform_from(matrix_from_quaternion_xyzw(state[5]), state[4])
                worst_pos = max(worst_pos, float(np.linalg.norm(T[:3, 3] - poses[k][:3, 3])))
                worst_rot = max(worst_rot, rotation_error(T, poses[k]))
    finally:
        pybullet.disconnect(client)
    print(f'PyBullet vs HeadModel: {worst_pos:.2e} m, {worst_rot:.2e} rad')
    assert worst_pos < LENGTH_TOL, f'position error {worst_pos:.2e} m'
    assert worst_rot < ANGLE_TOL, f'rotation error {worst_rot:.2e} rad'


def test_head_joints_from_mapping():
    joints = {n: (0.1 * i, 0.0) for i, n in enumerate(HEAD_JOINTS)}
    joints['left_wheel'] = (3.0, 0.0)
    np.testing.assert_allclose(head_joints_from_mapping(joints), 0.1 * np.arange(6))
    del joints['neck_tilt']
    with pytest.raises(ValueError, match='neck_tilt'):
        head_joints_from_mapping(joints)


# -- fixation IK ("verge") --------------------------------------------------------------------


def random_targets(rng, n):
    """Points 0.4-4 m ahead of the head, within +-40 deg azimuth and +-25 deg elevation."""
    r = rng.uniform(0.4, 4.0, n)
    az = rng.uniform(-0.7, 0.7, n)
    el = rng.uniform(-0.45, 0.45, n)
    return np.column_stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az),
                            1.25 + r * np.sin(el)])


def test_verge_then_fk_fixates_random_targets(model):
    rng = np.random.default_rng(20)
    targets = random_targets(rng, 400)
    necks = rng.uniform(model.lower[:2], model.upper[:2], (400, 2))
    yaws = rng.uniform(-0.5, 0.5, 400)
    reachable = 0
    for target, (pan, tilt), yaw in zip(targets, necks, yaws):
        sol = model.verge_eyes(target, pan, tilt, yaw)
        if not sol.reachable:
            assert sol.q is None and sol.limits and 'unreachable' in sol.reason
            continue
        reachable += 1
        assert model.within_limits(sol.q)
        assert sol.q[:2] == pytest.approx([pan, tilt], abs=0.0)
        for T in model.camera_poses(sol.q, yaw):
            assert pointing_error(T, target) < ANGLE_TOL
        # The user's view: the target sits on both principal points.
        for uv in model.project_both(sol.q, target, yaw):
            np.testing.assert_allclose(uv, [199.5, 149.5], atol=1e-3)
        dist = [np.linalg.norm(target - T[:3, 3]) for T in model.camera_poses(sol.q, yaw)]
        np.testing.assert_allclose(sol.distances, dist, atol=1e-9)
    assert reachable > 200


def test_verge_with_a_wrong_model_fixates_through_that_model():
    offsets = np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.01])
    wrong = HeadModel(joint_offsets=offsets)
    target = np.array([1.2, 0.3, 1.0])
    sol = wrong.verge_eyes(target, 0.1, 0.05)
    assert sol.reachable
    for T in wrong.camera_poses(sol.q):
        assert pointing_error(T, target) < ANGLE_TOL
    # ... and the true head, commanded with it, misses by about the offsets.
    true_errors = [pointing_error(T, target) for T in HeadModel().camera_poses(sol.q)]
    assert max(true_errors) > 5e-3


def test_verge_accounts_for_the_optical_offset(model):
    # A near target: aiming from where the optical centres sit at home (0.03 m ahead of the
    # eye axes) misses it, the solution centres it from where they end up.
    target = np.array([0.4, 0.2, 1.1])
    sol = model.verge_eyes(target)
    assert sol.reachable
    left, right = model.camera_poses(sol.q)
    assert pointing_error(left, target) < ANGLE_TOL
    assert pointing_error(right, target) < ANGLE_TOL
    naive = np.zeros(6)
    for k, y in ((2, 0.15), (4, -0.15)):
        d = target - np.array([0.03, y, 1.25])
        naive[k] = math.atan2(d[1], d[0])
        naive[k + 1] = math.atan2(-d[2], math.hypot(d[0], d[1]))
    assert max(pointing_error(T, target) for T in model.camera_poses(naive)) > 5e-3


def test_unreachable_target_names_the_eye_limit(model):
    sol = model.verge_eyes([1.0, 3.0, 1.25])   # 70 deg to the left
    assert not sol.reachable and sol.q is None
    assert 'left_eye_pan.upper' in sol.limits and 'right_eye_pan.upper' in sol.limits
    assert 'left_eye_pan' in sol.reason and 'upper limit' in sol.reason
    assert model.within_limits(sol.q_nearest)
    # Truly out of reach: the best in-range pose does not fixate it.
    assert pointing_error(model.camera_poses(sol.q_nearest)[0], [1.0, 3.0, 1.25]) > 0.1


def test_unreachable_below_names_the_tilt_limit(model):
    sol = model.verge_eyes([0.5, 0.0, 0.3], 0.0, -0.4)  # far below, neck looking up
    assert not sol.reachable
    assert 'left_eye_tilt.upper' in sol.limits


def test_unreachable_neck_angles_are_refused(model):
    sol = model.verge_eyes([1.5, 0.0, 1.25], neck_pan=0.7)
    assert not sol.reachable and sol.limit == 'neck_pan.upper'


@pytest.mark.parametrize('target, what', [
    ([0.0, 0.15, 1.5], 'pan axis'),             # straight above the left eye
    ([0.015, 0.15, 1.25], 'optical centre'),    # between the eye centre and its lens
])
def test_geometrically_impossible_targets(model, target, what):
    sol = model.verge_eyes(target)
    assert not sol.reachable and sol.q is None and sol.q_nearest is None
    assert 'left_eye.geometry' in sol.limits and what in sol.reason


@pytest.mark.parametrize('bad', [[1.0, 0.0], [np.nan, 0.0, 1.0], 'x'])
def test_verge_rejects_bad_points(model, bad):
    with pytest.raises(ValueError):
        model.verge_eyes(bad)


# -- gaze state -------------------------------------------------------------------------------


def test_fixation_point_is_the_verged_target(model):
    rng = np.random.default_rng(30)
    for target in random_targets(rng, 100):
        sol = model.verge_eyes(target, 0.05, -0.05)
        if not sol.reachable:
            continue
        state = model.gaze_state(sol.q)
        assert state.ok, state.reason
        np.testing.assert_allclose(state.fixation_point, target, atol=1e-9)
        assert state.gap < 1e-9
        assert state.vergence > 0.0
        point, reason = model.fixation_point(sol.q)
        np.testing.assert_allclose(point, target, atol=1e-9)
        assert reason == ''


def test_parallel_axes_have_no_fixation_point(model):
    state = model.gaze_state(np.zeros(6))
    assert not state.ok and state.status == FIXATION_PARALLEL
    assert 'parallel' in state.reason
    assert state.vergence == 0.0
    assert state.baseline == pytest.approx(0.3)
    # Both eyes panned by the same angle: still parallel.
    q = np.array([0.2, 0.1, 0.3, 0.1, 0.3, 0.1])
    assert model.gaze_state(q).status == FIXATION_PARALLEL


def test_diverging_axes_have_no_fixation_point(model):
    q = np.array([0.0, 0.0, 0.2, 0.0, -0.2, 0.0])   # left looks left, right looks right
    state = model.gaze_state(q)
    assert state.status == FIXATION_DIVERGING and state.fixation_point is None
    assert state.vergence < 0.0 and 'behind' in state.reason


def test_far_and_skew_fixations_can_be_refused(model):
    step = model.step[2]
    q = np.array([0.0, 0.0, -step, 0.0, step, 0.0])    # one step of vergence per eye
    state = model.gaze_state(q)
    assert state.ok and state.distances.min() > 100.0
    assert model.gaze_state(q, max_distance=50.0).status == FIXATION_TOO_FAR
    q = np.array([0.0, 0.0, -0.1, 0.2, 0.1, -0.2])     # one eye down, the other up
    state = model.gaze_state(q)
    assert state.gap > 0.1
    assert model.gaze_state(q, max_gap=0.05).status == FIXATION_SKEW


def test_version_and_baseline(model):
    # Equal tilts: version is the mean eye pan, measured in the head frame.
    q = np.array([0.2, 0.1, 0.1, 0.05, 0.3, 0.05])
    assert model.gaze_state(q, base_yaw=0.4).version == pytest.approx(0.2, abs=1e-12)
    # Verging by a each way brings the optical centres (0.03 m ahead) closer by 2 x 0.03 sin a.
    a = 0.3
    q = np.array([0.0, 0.0, -a, 0.0, a, 0.0])
    state = model.gaze_state(q)
    assert state.baseline == pytest.approx(0.3 - 0.06 * math.sin(a), abs=1e-12)
    assert state.vergence == pytest.approx(2 * a, abs=1e-12)
    assert state.version == pytest.approx(0.0, abs=1e-12)


# -- virtual mechanism ------------------------------------------------------------------------


def numeric_vm_jacobian(model, q, lengths, yaw, h=1e-6):
    x0 = np.concatenate([[yaw], q[:4], [lengths[0]], q[4:], [lengths[1]]])

    def tips(x):
        qq = np.array([x[1], x[2], x[3], x[4], x[6], x[7]])
        return model.vm_tips(qq, (x[5], x[8]), x[0]).reshape(6)

    J = np.zeros((6, 9))
    for k in range(9):
        e = np.zeros(9)
        e[k] = h
        J[:, k] = (tips(x0 + e) - tips(x0 - e)) / (2 * h)
    return J


def test_vm_jacobian_matches_central_differences():
    offsets = np.array([0.01, -0.02, 0.03, -0.01, 0.02, 0.015])
    rng = np.random.default_rng(40)
    for model in (HeadModel(), HeadModel(joint_offsets=offsets)):
        for _ in range(20):
            q = rng.uniform(model.lower, model.upper)
            lengths = rng.uniform(0.2, 5.0, 2)
            yaw = rng.uniform(-math.pi, math.pi)
            J = model.vm_jacobian(q, lengths, yaw)
            Jn = numeric_vm_jacobian(model, q, lengths, yaw)
            assert J.shape == (6, len(VM_COLUMNS))
            assert np.abs(J - Jn).max() <= 1e-6 * np.abs(J).max()
            J8 = model.vm_jacobian(q, lengths, yaw, include_base=False)
            assert J8.shape == (6, len(VM_COLUMNS_NO_BASE))
            np.testing.assert_array_equal(J8, J[:, 1:])
            tips, J2 = model.vm_tips_and_jacobian(q, lengths, yaw)
            np.testing.assert_array_equal(J2, J)
            np.testing.assert_allclose(tips, model.vm_tips(q, lengths, yaw), atol=1e-15)
            left = model.vm_eye_jacobian(q, lengths[0], 'left', yaw)
            np.testing.assert_allclose(left, J[:3, :6], atol=1e-15)


def test_vm_jacobian_is_a_branching_tree(model):
    J = model.vm_jacobian(np.array([0.1, 0.2, -0.3, 0.1, 0.2, -0.1]), (1.0, 1.5), 0.2)
    col = {n: J[:, k] for k, n in enumerate(VM_COLUMNS)}
    for name in ('left_eye_pan', 'left_eye_tilt', 'left_vm_length'):
        assert not np.any(col[name][3:]) and np.any(col[name][:3])
    for name in ('right_eye_pan', 'right_eye_tilt', 'right_vm_length'):
        assert not np.any(col[name][:3]) and np.any(col[name][3:])
    for name in ('base_yaw', 'neck_pan', 'neck_tilt'):
        assert np.any(col[name][:3]) and np.any(col[name][3:])


def test_vm_tips_reach_a_verged_target(model):
    target = np.array([1.3, -0.2, 1.1])
    sol = model.verge_eyes(target, -0.1, 0.1)
    lengths = model.vm_lengths(sol.q, target)
    np.testing.assert_allclose(lengths, sol.distances, atol=1e-12)
    np.testing.assert_allclose(model.vm_tips(sol.q, lengths), [target, target], atol=1e-9)


@pytest.mark.parametrize('lengths', [[1.0], [1.0, np.inf]])
def test_vm_rejects_bad_lengths(model, lengths):
    with pytest.raises(ValueError, match='lengths'):
        model.vm_jacobian(np.zeros(6), lengths)
