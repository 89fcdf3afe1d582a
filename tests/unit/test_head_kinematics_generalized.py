"""Generalized head kinematics of paper 000: FK, fixation IK, Jacobians, singularities, and the
reference robot as one configuration of it."""

import math

import numpy as np
import pytest

from head_kinematics.generalized import (CONSTRAINED_JACOBIAN_COLUMNS, FICK,
                                         GeneralizedHead, HEAD_JACOBIAN_COLUMNS, HeadState,
                                         HELMHOLTZ, JOINTS, optical_offset, reference_head)
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import closest_points_on_lines

ANGLE_TOL = 1e-6   # rad
WIDE = (-1.2, 1.2)


def limits(*names, baseline=None):
    out = {n: WIDE for n in names}
    if baseline:
        out['baseline'] = baseline
    return out


EYES = ('pan', 'vergence_left', 'vergence_right')
MODELS = {
    'helmholtz_common': GeneralizedHead(
        HELMHOLTZ, 'common', 0.12, y_cso=0.03, z_cso=0.02, y_vo=0.05, z_vo=-0.02,
        optical_offsets={'left': optical_offset(w=0.02), 'right': optical_offset(w=0.02)},
        limits=limits(*EYES, 'elevation_left', 'elevation_right', 'roll',
                      baseline=(0.05, 0.2))),
    'helmholtz_independent': GeneralizedHead(
        HELMHOLTZ, 'independent', 0.1, y_cso=-0.02, z_cso=0.04, y_vo=0.03, z_vo=0.01,
        limits=limits(*EYES, 'elevation_left', 'elevation_right', 'neck_elevation')),
    'fick_neck': GeneralizedHead(
        FICK, 'independent', 0.14, y_cso=0.01, z_cso=0.0, y_vo=0.12, z_vo=0.02,
        optical_offsets={'left': optical_offset(w=0.03), 'right': optical_offset(w=0.03)},
        limits=limits(*EYES, 'neck_elevation', 'elevation_left', 'elevation_right')),
    'fick_eyes_only': GeneralizedHead(
        FICK, 'independent', 0.1, y_cso=0.0, z_cso=0.05, y_vo=0.02, z_vo=0.0,
        limits=limits(*EYES, 'elevation_left', 'elevation_right')),
    'fick_common': GeneralizedHead(
        FICK, 'common', 0.1, y_vo=0.02, limits=limits(*EYES, 'elevation_left',
                                                       'elevation_right')),
    'reference': reference_head().head,
}


def random_state(head, rng, scale=0.6):
    values = head.home().as_array()
    values += rng.uniform(-scale, scale, len(JOINTS)) * np.array(
        [1, 1, 0.1, 1, 1, 1, 1, 1, 1, 1])
    return HeadState.from_array(values)


def pointing_error(optical2B, point):
    d = np.asarray(point) - optical2B[:3, 3]
    z = optical2B[:3, 2]
    return math.atan2(np.linalg.norm(np.cross(z, d)), z @ d)


def random_targets(rng, n):
    r = rng.uniform(0.5, 3.0, n)
    az = rng.uniform(-0.6, 0.6, n)
    el = rng.uniform(-0.4, 0.4, n)
    # Paper style: x left, y up, z forward.
    return np.column_stack([r * np.cos(el) * np.sin(az), r * np.sin(el),
                            r * np.cos(el) * np.cos(az)])


# -- forward kinematics -----------------------------------------------------------------------


def test_home_pose_looks_at_the_horizon():
    head = MODELS['helmholtz_independent']
    OL, OR = head.optical_frames(head.home())
    b = head.half_baseline
    np.testing.assert_allclose(OL[:3, 3], [b, head.y_cso + head.y_vo, head.z_cso + head.z_vo])
    np.testing.assert_allclose(OR[:3, 3], [-b, head.y_cso + head.y_vo, head.z_cso + head.z_vo])
    for T in (OL, OR):
        np.testing.assert_allclose(T[:3, :3], np.eye(3))
    frames = head.frames(head.home(), 'left', d_T=2.0)
    # G sits between the vergence frames, U the same at HOME.
    np.testing.assert_allclose(frames['G'][:3, 3], [0.0, head.y_cso + head.y_vo,
                                                   head.z_cso + head.z_vo])
    np.testing.assert_allclose(frames['U'], frames['G'])
    np.testing.assert_allclose(frames['T'][:3, 3], OL[:3, 3] + [0, 0, 2.0])


def test_target_point_is_equation_9_of_the_paper():
    """Helmholtz, common elevation, no roll: the closed form the paper prints (eq. 5, 9)."""
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.11, y_cso=0.03, z_cso=0.05, y_vo=0.04,
                           z_vo=-0.02)
    rng = np.random.default_rng(50)
    for _ in range(50):
        P, E, VL, VR = rng.uniform(-1.0, 1.0, 4)
        d_t = rng.uniform(0.2, 3.0)
        state = head.home().replace(pan=P, elevation_left=E, elevation_right=E,
                                    vergence_left=VL, vergence_right=VR)
        b, y_cs, z_cs, y_v, z_v = (head.half_baseline, head.y_cso, head.z_cso, head.y_vo,
                                   head.z_vo)
        for side, s, V in (('left', 1.0, VL), ('right', -1.0, VR)):
            depth = math.cos(E) * (d_t * math.cos(V) + z_v) - y_v * math.sin(E) + z_cs
            lateral = d_t * math.sin(V) + s * b
            expected = [math.cos(P) * lateral + math.sin(P) * depth,
                        math.sin(E) * (d_t * math.cos(V) + z_v) + y_v * math.cos(E) + y_cs,
                        -math.sin(P) * lateral + math.cos(P) * depth]
            np.testing.assert_allclose(head.target_point(state, side, d_t), expected,
                                       atol=1e-14)


def test_fixation_distances_obey_equation_8():
    """Common elevation: d_TR = 2b cos V_L / sin(V_R - V_L), d_TL = 2b cos V_R / sin(...)."""
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.1, y_vo=0.03, z_vo=0.0)
    state = head.home().replace(pan=0.2, elevation_left=0.3, elevation_right=0.3,
                                vergence_left=-0.25, vergence_right=0.1)
    point, reason = head.fixation(state)
    assert reason == ''
    OL, OR = head.optical_frames(state)
    two_b = 2 * head.half_baseline
    s = math.sin(state.vergence_right - state.vergence_left)
    assert np.linalg.norm(point - OR[:3, 3]) == pytest.approx(
        two_b * math.cos(state.vergence_left) / s, rel=1e-12)
    assert np.linalg.norm(point - OL[:3, 3]) == pytest.approx(
        two_b * math.cos(state.vergence_right) / s, rel=1e-12)


def test_fick_and_helmholtz_differ_only_when_elevated_and_verged():
    kw = dict(half_baseline=0.1, elevation='independent')  # vergence and elevation axes meet
    helm, fick = GeneralizedHead(HELMHOLTZ, **kw), GeneralizedHead(FICK, **kw)
    verged = helm.home().replace(vergence_left=-0.3, vergence_right=0.2)
    elevated = helm.home().replace(elevation_left=0.2, elevation_right=0.2)
    both = verged.replace(elevation_left=0.2, elevation_right=0.2)
    for state in (verged, elevated):
        np.testing.assert_allclose(helm.optical_frames(state)[0], fick.optical_frames(state)[0],
                                   atol=1e-15)
    assert not np.allclose(helm.optical_frames(both)[0], fick.optical_frames(both)[0])
    # Helmholtz keeps both optical axes in one elevated plane, so they meet; Fick tilts each
    # axis about its own rotated x axis and, verged unequally, they pass each other.
    gaps = []
    for head in (helm, fick):
        OL, OR = head.optical_frames(both)
        tl, tr = closest_points_on_lines(OL[:3, 3], OL[:3, 2], OR[:3, 3], OR[:3, 2])
        gaps.append(np.linalg.norm(OL[:3, 3] + tl * OL[:3, 2] - OR[:3, 3] - tr * OR[:3, 2]))
    assert gaps[0] < 1e-12 and gaps[1] > 1e-3


def test_cyclotorsion_does_not_move_a_point_target():
    head = MODELS['fick_neck']
    state = head.ik_version(np.array([0.2, 0.1, 1.0]), head.home().replace(pan=0.1)).state
    turned = state.replace(cyclotorsion_left=0.4, cyclotorsion_right=-0.3)
    np.testing.assert_allclose(head.fixation(turned)[0], head.fixation(state)[0], atol=1e-15)


# -- the reference robot ----------------------------------------------------------------------


def test_reference_robot_is_a_configuration_of_the_generalized_head():
    model = HeadModel()
    ref = reference_head(model.description)
    assert ref.head.configuration == FICK
    assert ref.head.half_baseline == pytest.approx(0.15)
    assert ref.head.y_vo == pytest.approx(0.2)
    np.testing.assert_allclose(ref.head.optical_offsets['left'], optical_offset(w=0.03),
                               atol=1e-15)
    rng = np.random.default_rng(52)
    for _ in range(200):
        q = rng.uniform(model.lower, model.upper)
        yaw = rng.uniform(-math.pi, math.pi)
        for a, b in zip(ref.camera_poses(q, yaw), model.camera_poses(q, yaw)):
            np.testing.assert_allclose(a, b, atol=1e-14)
        state = ref.state_from_head_joints(q, yaw)
        np.testing.assert_allclose(ref.head_joints_from_state(state, yaw), q, atol=1e-15)
        assert ref.head.within_limits(ref.state_from_head_joints(q)) == bool(
            model.within_limits(q))


def test_reference_fixation_and_verge_agree_with_the_head_model():
    model = HeadModel()
    ref = reference_head(model.description)
    rng = np.random.default_rng(53)
    checked = 0
    for _ in range(100):
        target_base = np.array([rng.uniform(0.5, 3.0), rng.uniform(-1.0, 1.0),
                                rng.uniform(0.8, 1.6)])
        neck = rng.uniform(-0.3, 0.3, 2)
        sol = model.verge_eyes(target_base, *neck)
        state = ref.state_from_head_joints(np.concatenate([neck, np.zeros(4)]))
        ik = ref.head.ik_version(ref.to_B(target_base), state)
        assert ik.reachable == sol.reachable
        if not sol.reachable:
            continue
        checked += 1
        np.testing.assert_allclose(ref.head_joints_from_state(ik.state), sol.q, atol=1e-12)
        point, _ = ref.head.fixation(ik.state)
        np.testing.assert_allclose(ref.to_base(point), model.gaze_state(sol.q).fixation_point,
                                   atol=1e-9)
    assert checked > 50


def test_a_description_that_is_not_a_generalized_head_is_refused():
    model = HeadModel()
    d = model.description
    joints = dict(d.joints)
    spec = joints['right_eye_pan']
    joints['right_eye_pan'] = type(spec)(**{**spec.__dict__, 'xyz': (0.0, -0.2, 0.2)})
    bad = type(d)(name=d.name, base=d.base, joints=joints, cameras=d.cameras)
    with pytest.raises(ValueError, match='symmetrically'):
        reference_head(bad)


# -- fixation inverse kinematics --------------------------------------------------------------


@pytest.mark.parametrize('name', sorted(MODELS))
def test_vergence_on_gaze_round_trip(name):
    head = MODELS[name]
    rng = np.random.default_rng(60)
    reachable = 0
    for target in random_targets(rng, 150):
        ik = head.ik_vergence_on_gaze(target)
        if not ik.reachable:
            assert ik.state is None and ik.limits
            continue
        reachable += 1
        st = ik.state
        assert head.within_limits(st)
        assert st.vergence_right == pytest.approx(-st.vergence_left, abs=1e-15)
        for T in head.optical_frames(st):
            assert pointing_error(T, target) < ANGLE_TOL
        # On the gaze line: equidistant from both vergence centres.
        fl, fr = head.frames(st, 'left'), head.frames(st, 'right')
        assert (np.linalg.norm(target - fl['V'][:3, 3])
                == pytest.approx(np.linalg.norm(target - fr['V'][:3, 3]), abs=1e-12))
    assert reachable > 50, reachable


@pytest.mark.parametrize('name', sorted(set(MODELS) - {'fick_common'}))
def test_version_round_trip_keeps_the_pan(name):
    head = MODELS[name]
    rng = np.random.default_rng(61)
    reachable = 0
    for target in random_targets(rng, 150):
        pan = float(np.clip(math.atan2(target[0], target[2]) + rng.uniform(-0.2, 0.2),
                            *head.limits['pan']))
        state = head.home().replace(pan=pan)
        ik = head.ik_version(target, state)
        if not ik.reachable:
            assert ik.state is None and ik.limits
            continue
        reachable += 1
        assert ik.state.pan == pan
        assert head.within_limits(ik.state)
        for T in head.optical_frames(ik.state):
            assert pointing_error(T, target) < ANGLE_TOL
    assert reachable > 50, reachable


def test_unreachable_pan_is_named():
    head = MODELS['reference']
    target = np.array([3.0, 0.0, 0.5])   # far to the left of a +-30 deg neck pan
    ik = head.ik_vergence_on_gaze(target)
    assert not ik.reachable and ik.state is None
    assert ik.limit == 'pan.upper' and 'pan would need' in ik.reason


def test_unreachable_vergence_is_named():
    head = MODELS['reference']
    ik = head.ik_version(np.array([-2.0, 0.0, 0.5]), head.home())   # 76 deg to the right
    assert not ik.reachable
    assert 'vergence_left.lower' in ik.limits and 'vergence_right.lower' in ik.limits


def test_fick_common_elevation_cannot_fixate_off_its_plane():
    head = MODELS['fick_common']
    # Off to one side and below: the two eyes would need different Fick elevations.
    ik = head.ik_version(np.array([0.3, -0.3, 0.6]), head.home())
    assert not ik.reachable and 'elevation.common' in ik.limits
    # On the mirror plane both eyes need the same elevation: reachable.
    ok = head.ik_version(np.array([0.0, -0.3, 0.6]), head.home())
    assert ok.reachable


def test_a_missing_joint_is_named():
    head = MODELS['fick_eyes_only']
    ik = head.ik_version(np.array([0.1, 0.2, 1.0]), head.home().replace(roll=0.1))
    assert not ik.reachable and 'roll.fixed' in ik.limits


def test_targets_behind_or_inside_are_unreachable():
    head = MODELS['helmholtz_common']
    assert not head.ik_vergence_on_gaze(np.array([0.0, 0.08, 0.0])).reachable
    behind = head.ik_version(np.array([0.0, 0.0, -1.0]), head.home())
    # Elevating over the top would look behind: beyond the elevation range.
    assert not behind.reachable and behind.limit == 'elevation_left.upper'


def test_ik_needs_on_axis_optical_offsets():
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.1,
                           optical_offsets={'left': optical_offset(u=0.01),
                                            'right': optical_offset()})
    with pytest.raises(NotImplementedError, match='optical offsets'):
        head.ik_vergence_on_gaze(np.array([0.0, 0.0, 1.0]))


# -- Jacobians --------------------------------------------------------------------------------


def numeric_jacobian(f, x0, h=1e-6):
    cols = []
    for k in range(len(x0)):
        e = np.zeros(len(x0))
        e[k] = h
        cols.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.column_stack(cols)


def assert_jacobian(J, Jn):
    assert np.abs(J - Jn).max() <= 1e-6 * np.abs(J).max(), np.abs(J - Jn).max()


@pytest.mark.parametrize('name', sorted(MODELS))
def test_fixation_jacobians_match_central_differences(name):
    head = MODELS[name]
    rng = np.random.default_rng(70)
    tested = 0
    while tested < 4:
        state = random_state(head, rng)
        if head.fixation(state)[0] is None:
            continue
        tested += 1
        x0 = state.as_array()

        def fix(x):
            return head.fixation(HeadState.from_array(x))[0]

        Jn = numeric_jacobian(fix, x0)
        J = head.fixation_jacobian(state)
        assert_jacobian(J, Jn)
        cols = [JOINTS.index(n) for n in HEAD_JACOBIAN_COLUMNS]
        assert head.head_jacobian(state).shape == (3, 7)
        assert_jacobian(head.head_jacobian(state), Jn[:, cols])

        def constrained(y):
            pan, e, vl, vr, b = y
            return fix(x0 + np.array([0, pan, b, 0, e, e, vl, vr, 0, 0]))

        Jc = head.constrained_jacobian(state)
        assert Jc.shape == (3, len(CONSTRAINED_JACOBIAN_COLUMNS))
        assert_jacobian(Jc, numeric_jacobian(constrained, np.zeros(5)))


@pytest.mark.parametrize('name', sorted(MODELS))
def test_target_jacobian_matches_central_differences(name):
    head = MODELS[name]
    rng = np.random.default_rng(71)
    for _ in range(5):
        state = random_state(head, rng)
        d_t = rng.uniform(0.3, 3.0)
        for side in ('left', 'right'):
            J = head.target_jacobian(state, side, d_t)

            def tip(x):
                return head.target_point(HeadState.from_array(x[:-1]), side, x[-1])

            assert_jacobian(J, numeric_jacobian(tip, np.append(state.as_array(), d_t)))


def test_jacobian_without_fixation_point_raises():
    head = MODELS['helmholtz_common']
    with pytest.raises(ValueError, match='parallel'):
        head.head_jacobian(head.home())


# -- singularities ----------------------------------------------------------------------------


def smallest_ratio(J):
    sv = np.linalg.svd(J, compute_uv=False)
    return sv[-1] / sv[0]


def cases(found):
    return {s.case for s in found}


def test_well_conditioned_configuration_is_not_flagged():
    head = MODELS['helmholtz_common']
    state = head.ik_vergence_on_gaze(np.array([0.2, 0.1, 1.2])).state
    for mode in ('vergence_on_gaze', 'version', 'constrained'):
        assert head.singularities(state, mode) == []
    assert smallest_ratio(head.vergence_on_gaze_jacobian(state)) > 1e-2


def test_parallel_axes_are_named():
    head = MODELS['helmholtz_common']
    found = head.singularities(head.home())
    assert cases(found) == {'parallel_axes'}


def test_cameras_pointing_at_the_gaze_origin_are_named_and_singular():
    # Delta = 0 of eq. 15: b cot(V_R) + z_Vo = 0, with z_Vo < 0 so that it lies ahead.
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.1, y_cso=0.03, z_cso=0.02, y_vo=0.03,
                           z_vo=-0.05)
    v = math.atan2(0.1, 0.05)
    state = head.home().replace(pan=0.1, elevation_left=0.2, elevation_right=0.2,
                                vergence_left=-v, vergence_right=v)
    assert 'gaze_origin' in cases(head.singularities(state))
    assert 'gaze_origin' in cases(head.singularities(state, 'version'))
    assert smallest_ratio(head.vergence_on_gaze_jacobian(state)) < 1e-12
    assert smallest_ratio(head.version_jacobian(state)) < 1e-12
    # With intersecting vergence and elevation axes (z_Vo = 0) it happens at V = 90 deg.
    head0 = GeneralizedHead(HELMHOLTZ, 'common', 0.1, y_vo=0.03, z_vo=0.0)
    near = math.pi / 2 - 1e-6
    state0 = head0.home().replace(vergence_left=-near, vergence_right=near)
    assert {'gaze_origin', 'vergence_90'} <= cases(head0.singularities(state0))


def test_fixation_on_the_pan_axis_is_named_and_singular():
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.1, z_cso=-0.3)   # eyes 0.3 m ahead of it
    v = math.atan2(0.1, 0.3)
    state = head.home().replace(pan=0.2, vergence_left=-v, vergence_right=v)
    assert 'fixation_on_pan_axis' in cases(head.singularities(state))
    assert smallest_ratio(head.vergence_on_gaze_jacobian(state)) < 1e-12


def test_elevation_near_90_degrees_is_named():
    # With no vertical offsets, looking straight up puts the fixation point on the pan axis:
    # the vergence-on-gaze Jacobian loses rank there.
    head = GeneralizedHead(HELMHOLTZ, 'common', 0.1, y_vo=0.0, z_vo=0.0)
    e = math.pi / 2
    state = head.home().replace(elevation_left=e, elevation_right=e, vergence_left=-0.3,
                                vergence_right=0.3)
    found = cases(head.singularities(state))
    assert {'elevation_90', 'fixation_on_pan_axis'} <= found
    assert smallest_ratio(head.vergence_on_gaze_jacobian(state)) < 1e-12
    tilted = state.replace(elevation_left=0.5, elevation_right=0.5)
    assert head.singularities(tilted) == []


def test_singularity_mode_is_checked():
    head = MODELS['helmholtz_common']
    with pytest.raises(ValueError, match='mode'):
        head.singularities(head.home(), 'sideways')


def test_invalid_configurations_are_refused():
    with pytest.raises(ValueError, match='configuration'):
        GeneralizedHead('gimbal')
    with pytest.raises(ValueError, match='elevation'):
        GeneralizedHead(HELMHOLTZ, 'shared')
    with pytest.raises(ValueError, match='half_baseline'):
        GeneralizedHead(HELMHOLTZ, 'common', -0.1)
    with pytest.raises(ValueError, match='unknown joint'):
        GeneralizedHead(limits={'tilt': (0.0, 1.0)})
    with pytest.raises(ValueError, match='unknown joints'):
        HeadState().replace(tilt=0.1)
