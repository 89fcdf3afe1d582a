"""Strategy ``virtual_mechanism`` (paper 001): weighted redundancy resolution, null-space tasks.

The closed-loop cases run a pure simulation of the kinematics: steppers that reach their
commanded position at their max speed within the cycle, a base that turns toward its goal with
a first-order lag, a perfect perception whose point is predicted to the end of the cycle (what
the controller's ``actuation_lead`` does); the pixel error is measured at the end of each cycle
by projecting the target through the true cameras. One step of the steppers (0.072 deg) is
0.44 px at f = 350 px, so "centred" means within 0.5 px.
"""

import numpy as np
import pytest

from gaze_controller.strategy import BaseState, make_strategy, STRATEGIES
from gaze_controller.virtual_mechanism import (damping_factor, DEFAULT_WEIGHTS,
                                               joint_limit_rates, nod_rates,
                                               null_space_projector, resolve_rates,
                                               VirtualMechanismController,
                                               VirtualMechanismStrategy, vm_joint_names,
                                               weighted_pinv)
from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel

RATE = 30.0
CENTRE = np.array([199.5, 149.5])
DEG = np.pi / 180.0


@pytest.fixture(scope='module')
def model():
    return HeadModel()


def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def random_configuration(model, rng):
    q = rng.uniform(0.8 * model.lower, 0.8 * model.upper)
    target = np.array([rng.uniform(0.6, 3.0), rng.uniform(-1.0, 1.0), rng.uniform(0.8, 1.6)])
    lengths = np.clip(model.vm_lengths(q, target), 0.2, None)
    return q, lengths


def simulate(model, target_fn, duration, controller=None, true_model=None, base_lag=0.3,
             feedforward=True, **options):
    """Closed loop; returns dict of arrays: t, error (px, worse eye), q (N, 6), heading."""
    true_model = true_model or model
    ctrl = controller or VirtualMechanismController(model, **options)
    q = np.zeros(6)
    heading, yaw_rate = 0.0, 0.0
    head_velocity = np.zeros(6)
    ctrl.reset(q)
    dt = 1.0 / RATE
    out = {'t': [], 'error': [], 'q': [], 'heading': [], 'steps': []}
    for k in range(int(duration * RATE)):
        t = k * dt
        # As the controller does: target and base predicted to the end of the cycle.
        target_base = rot_z(-(heading + yaw_rate * dt)) @ target_fn(t + dt)
        h = 1e-4
        velocity = rot_z(-(heading + yaw_rate * dt)) @ (
            target_fn(t + dt + h) - target_fn(t + dt - h)) / (2 * h)
        step = ctrl.step(target_base, q, 0.0 if k == 0 else dt, yaw_rate,
                         velocity if feedforward else None, dt, head_velocity)
        moved = np.clip(step.head - q, -true_model.max_velocity * dt,
                        true_model.max_velocity * dt)
        q = q + moved
        head_velocity = moved / dt
        yaw_rate = float(np.clip(step.base_yaw / base_lag, -1.0, 1.0))
        heading += yaw_rate * dt
        uv = true_model.project_both(q, rot_z(-heading) @ target_fn(t + dt))
        out['t'].append(t + dt)
        out['error'].append(max(np.linalg.norm(uv[0] - CENTRE), np.linalg.norm(uv[1] - CENTRE)))
        out['q'].append(q.copy())
        out['heading'].append(heading)
        out['steps'].append(step)
    return {k: (v if k == 'steps' else np.array(v)) for k, v in out.items()}


# -- linear algebra ---------------------------------------------------------------------------


@pytest.mark.parametrize('include_base', [True, False])
def test_weighted_inverse_is_a_right_inverse_and_n_projects_onto_the_null_space(
        model, include_base):
    rng = np.random.default_rng(1)
    weights = np.asarray(DEFAULT_WEIGHTS)[0 if include_base else 1:]
    for _ in range(50):
        q, lengths = random_configuration(model, rng)
        J = model.vm_jacobian(q, lengths, include_base=include_base)
        J_pinv, sigma = weighted_pinv(J, weights)
        N = null_space_projector(J, weights)
        assert np.abs(J @ J_pinv - np.eye(6)).max() < 1e-9
        assert np.abs(J @ N).max() < 1e-9
        # Same matrix as the paper's formula (9).
        W_inv = np.diag(1.0 / weights)
        formula = W_inv @ J.T @ np.linalg.inv(J @ W_inv @ J.T)
        assert np.abs(J_pinv - formula).max() < 1e-9 * max(1.0, np.abs(formula).max())
        assert sigma[-1] > 0.0


def test_weighted_solution_minimises_the_weighted_joint_velocity(model):
    rng = np.random.default_rng(2)
    weights = np.asarray(DEFAULT_WEIGHTS)
    for _ in range(30):
        q, lengths = random_configuration(model, rng)
        J = model.vm_jacobian(q, lengths)
        task = rng.normal(size=6)
        best = weighted_pinv(J, weights)[0] @ task
        N = null_space_projector(J, weights)
        cost = best @ (weights * best)
        for _ in range(20):
            other = best + N @ rng.normal(scale=rng.choice([1e-3, 0.1, 10.0]), size=9)
            assert np.abs(J @ other - task).max() < 1e-9   # still does the task
            assert other @ (weights * other) >= cost - 1e-12


def test_heavier_joints_move_less(model):
    q, lengths = np.zeros(6), np.array([1.5, 1.5])
    J = model.vm_jacobian(q, lengths)
    # Both tips sideways: a pure gaze turn, which every rotating joint can do.
    task = np.tile([0.0, 0.3, 0.0], 2)
    rates = weighted_pinv(J, DEFAULT_WEIGHTS)[0] @ task
    names = vm_joint_names(True)
    rate = dict(zip(names, np.abs(rates)))
    assert rate['left_eye_pan'] > rate['neck_pan'] > rate['base_yaw'] > 0.0
    assert rate['right_eye_pan'] > rate['neck_pan']


def test_damping_appears_only_near_a_singularity(model):
    assert damping_factor(1.0, 0.5, 0.2) == 0.0
    assert damping_factor(0.0, 0.5, 0.2) == pytest.approx(0.2)
    assert 0.0 < damping_factor(0.3, 0.5, 0.2) < 0.2
    # With the rotating joints of the right eye and the neck locked, the right tip can only
    # slide along its optical axis: rank 4 of 6, the damped inverse stays bounded.
    J = model.vm_jacobian(np.zeros(6), [1.5, 1.5])
    lo = np.full(9, -np.inf)
    hi = np.full(9, np.inf)
    for i in (0, 1, 2, 6, 7):
        lo[i] = hi[i] = 0.0
    task = np.tile([0.0, 0.3, 0.0], 2)
    sigma0 = weighted_pinv(J, DEFAULT_WEIGHTS)[1][-1]
    q_dot, damping, sigma_min, saturated = resolve_rates(
        J, DEFAULT_WEIGHTS, task, np.zeros(9), lo, hi, sigma_threshold=0.05 * sigma0,
        max_damping=0.05 * sigma0)
    assert sigma_min < 1e-9 and damping > 0.0
    assert np.all(np.isfinite(q_dot)) and np.abs(q_dot).max() < 10.0
    assert list(np.flatnonzero(saturated)) == [0, 1, 2, 6, 7]
    # The left tip, which still has its eye, does its part of the task.
    assert np.allclose(J[:3] @ q_dot, task[:3], atol=1e-3)


def test_a_joint_at_its_bound_is_fixed_and_the_others_keep_the_task(model):
    J = model.vm_jacobian(np.zeros(6), [1.5, 1.5])
    task = np.tile([0.0, 0.5, 0.0], 2)
    lo, hi = np.full(9, -10.0), np.full(9, 10.0)
    hi[3] = 0.0          # left eye pan may not turn further left
    q_dot, _, _, saturated = resolve_rates(J, DEFAULT_WEIGHTS, task, np.zeros(9), lo, hi)
    assert q_dot[3] == 0.0 and saturated[3]
    assert np.abs(J @ q_dot - task).max() < 1e-9


def test_a_prescribed_joint_rate_is_met_exactly_and_the_task_kept(model):
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, lengths = random_configuration(model, rng)
        J = model.vm_jacobian(q, lengths)
        task = rng.normal(size=6)
        wide = np.full(9, 1e3)
        tilt = vm_joint_names(True).index('neck_tilt')
        q_dot, *_ = resolve_rates(J, DEFAULT_WEIGHTS, task, np.zeros(9), -wide, wide,
                                  prescribed={tilt: 0.3})
        assert q_dot[tilt] == pytest.approx(0.3, abs=1e-9)
        assert np.abs(J @ q_dot - task).max() < 1e-9


# -- null-space tasks ---------------------------------------------------------------------------


def test_joint_limit_task_pushes_only_inside_the_end_zones():
    lower, upper = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    rates = joint_limit_rates([0.0, 0.9, -0.95], lower, upper, 0.2, 2.0)
    assert rates[0] == 0.0
    assert rates[1] == pytest.approx(-2.0 * 0.3)
    assert rates[2] == pytest.approx(2.0 * 0.35)


def test_nod_rate_is_the_sinusoid_velocity_on_the_sinusoid():
    t = np.linspace(0.0, 4.0, 9)
    amp, freq = 0.1, 0.25
    on = amp * np.sin(2 * np.pi * freq * t)
    assert np.allclose(nod_rates(on, t, amp, freq, 3.0),
                       amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t))


# -- closed loop ---------------------------------------------------------------------------------


def test_converges_on_a_static_target_with_the_eyes_doing_most(model):
    target = np.array([1.5, 0.2, 1.25])     # docs/robot.md's static scenario
    run = simulate(model, lambda t: target, 4.0)
    assert run['error'][-1] < 0.5 and run['error'][-30:].max() < 0.5
    q = run['q'][-1]
    # The target is 13 deg right of the right eye and 2 deg of the left one: the right eye
    # turns most, the neck (10 times heavier) takes a share, the base (20 times more) least.
    assert abs(q[4]) > 5.0 * abs(q[0]) > 0.0
    assert abs(run['heading'][-1]) < 0.5 * abs(q[0])
    assert run['steps'][-1].damping == 0.0


def test_no_base_option_keeps_the_base_still(model):
    weights = DEFAULT_WEIGHTS[1:]
    run = simulate(model, lambda t: np.array([1.5, -0.4, 1.0]), 3.0, include_base=False,
                   weights=weights)
    assert run['error'][-1] < 0.5
    assert all(s.base_yaw == 0.0 for s in run['steps'])


def test_moving_target_is_followed_without_steady_lag(model):
    def target(t):
        return np.array([1.5, -0.4 + 0.15 * t, 1.25 + 0.03 * t])
    run = simulate(model, target, 4.0, include_base=False, weights=DEFAULT_WEIGHTS[1:])
    assert run['error'][-30:].max() < 0.5
    # Without the velocity feedforward the same loop lags behind (K_p alone).
    lagging = simulate(model, target, 4.0, include_base=False, weights=DEFAULT_WEIGHTS[1:],
                       feedforward=False)
    assert lagging['error'][-30:].mean() > 2.0 * run['error'][-30:].mean() + 0.5


def test_orbit_shares_the_turn_between_base_head_and_eyes(model):
    def orbit(t):
        a = min(10.0 * t, 200.0) * DEG
        return np.array([1.2 * np.cos(a), 1.2 * np.sin(a), 1.25])
    run = simulate(model, orbit, 22.0)
    assert np.percentile(run['error'][30:], 95) < 6.0
    # At the end of the sweep the head still covers the dead zone of the base posture and the
    # lag of the base (the base turns less than the target); it keeps range to spare.
    turned = run['heading'][np.searchsorted(run['t'], 20.0)]
    assert 0.0 < turned < (200.0 - 15.0) * DEG
    margin = 5.0 * DEG
    assert np.all((run['q'] > model.lower + margin) & (run['q'] < model.upper - margin))


def test_joint_limit_task_moves_an_eye_out_of_its_end_zone_and_keeps_the_fixation(model):
    azimuth = 40.0 * DEG
    target = np.array([1.5 * np.cos(azimuth), 1.5 * np.sin(azimuth), 1.25])
    options = dict(include_base=False, weights=DEFAULT_WEIGHTS[1:], null_gain=2.0)
    free = simulate(model, lambda t: target, 6.0, null_space='none', **options)
    pushed = simulate(model, lambda t: target, 6.0, null_space='joint_limits', **options)
    right_pan = HEAD_JOINTS.index('right_eye_pan')
    zone = model.upper[right_pan] - 0.2 * (model.upper[right_pan] - model.lower[right_pan])
    assert free['q'][-1, right_pan] > zone + 5.0 * DEG      # deep in the end zone
    assert pushed['q'][-1, right_pan] < free['q'][-1, right_pan] - 4.0 * DEG
    assert pushed['error'][-1] < 0.5 and free['error'][-1] < 0.5


def test_nod_in_the_null_space_keeps_the_fixation(model):
    target = np.array([1.5, 0.2, 1.25])
    amp, freq = 0.1, 0.25
    options = dict(null_space='nod', nod_amplitude=amp, nod_frequency=freq, null_gain=3.0,
                   include_base=False, weights=DEFAULT_WEIGHTS[1:])
    run = simulate(model, lambda t: target, 10.0, **options)
    late = run['t'] > 2.0
    tilt = run['q'][late, 1]
    assert (tilt.max() - tilt.min()) / 2 == pytest.approx(amp, rel=0.1)
    assert np.abs(tilt - amp * np.sin(2 * np.pi * freq * (run['t'][late] - 1 / RATE))).max() \
        < 0.2 * amp
    with_n = run['error'][late].max()
    free = simulate(model, lambda t: target, 10.0, project_null_space=False, **options)
    without_n = free['error'][late].max()
    assert with_n < 1.0
    assert without_n > 5.0 * with_n


def test_a_wrong_control_model_alone_misses_the_target(model):
    # Perception is perfect here, so a wrong control model alone misses: the miss is what the
    # same error in perception cancels (tested at topic level with the real perception).
    offsets = np.array([2.0, -2.0, 1.5, 1.0, -1.0, 1.5]) * DEG
    wrong = HeadModel(joint_offsets=offsets)
    run = simulate(wrong, lambda t: np.array([1.5, 0.2, 1.25]), 3.0, true_model=model)
    assert run['error'][-1] > 5.0


# -- strategy interface ---------------------------------------------------------------------


def default_params():
    return {spec.name: spec.default for spec in VirtualMechanismStrategy.PARAMETERS}


def test_registered_and_parameters_nest_under_the_strategy_name(model):
    assert STRATEGIES['virtual_mechanism'] is VirtualMechanismStrategy
    assert all(s.name.startswith('virtual_mechanism.')
               for s in VirtualMechanismStrategy.PARAMETERS)
    strategy = make_strategy('virtual_mechanism', model, default_params())
    assert isinstance(strategy, VirtualMechanismStrategy)


def test_reset_continues_from_the_measured_pose_without_a_jump(model):
    strategy = make_strategy('virtual_mechanism', model, default_params())
    q = np.array([0.1, -0.05, 0.2, 0.1, 0.15, 0.1])
    strategy.reset(q)
    first = strategy.solve(np.array([1.5, 0.2, 1.25]), q, BaseState(), 0.0, 10.0)
    assert np.array_equal(first.head, q) and first.base_yaw == 0.0
    second = strategy.solve(np.array([1.5, 0.2, 1.25]), q, BaseState(), 1 / RATE, 10.0 + 1 / RATE)
    assert np.abs(second.head - q).max() <= model.max_velocity.max() / RATE
    assert 'vm_damping' in second.diagnostics and second.base_forward == 0.0


def test_controller_offsets_parameter_builds_a_wrong_model(model):
    params = default_params()
    params['virtual_mechanism.joint_offsets'] = [0.02, 0.0, 0.0, 0.0, 0.0, -0.01]
    strategy = make_strategy('virtual_mechanism', model, params)
    assert np.allclose(strategy.control_model.joint_offsets, [0.02, 0, 0, 0, 0, -0.01])
    assert np.all(model.joint_offsets == 0.0)


@pytest.mark.parametrize('key,value,match', [
    ('virtual_mechanism.weights', [1.0] * 8, 'weights must have 9'),
    ('virtual_mechanism.weights', [1.0, -1.0] + [1.0] * 7, 'positive'),
    ('virtual_mechanism.null_space', 'dance', 'null_space'),
    ('virtual_mechanism.joint_offsets', [0.0] * 5, 'joint_offsets'),
    ('virtual_mechanism.posture', [0.0] * 7, 'posture'),
])
def test_bad_parameters_are_refused_naming_them(model, key, value, match):
    params = default_params()
    params[key] = value
    with pytest.raises(ValueError, match=match):
        make_strategy('virtual_mechanism', model, params)


@pytest.mark.parametrize('target,q', [
    ([np.nan, 0.0, 1.2], np.zeros(6)),
    ([1.5, 0.0], np.zeros(6)),
    ([1.5, 0.0, 1.2], [0.0, np.inf, 0.0, 0.0, 0.0, 0.0]),
    ([1.5, 0.0, 1.2], np.zeros(5)),
])
def test_bad_input_is_refused_and_the_state_is_kept(model, target, q):
    strategy = make_strategy('virtual_mechanism', model, default_params())
    strategy.reset(np.zeros(6))
    with pytest.raises(ValueError):
        strategy.solve(np.asarray(target, dtype=float), np.asarray(q, dtype=float),
                       BaseState(), 1 / RATE, 1.0)
    assert np.array_equal(strategy.controller.q_c, np.zeros(6))


# -- approach mode ------------------------------------------------------------------------------


def approach(model, strategy, world, duration, base_lag=0.1, speed_lag=0.3, report_speed=True):
    """Closed loop of the strategy in approach mode on a world point (3,) m.

    The base turns toward its yaw goal with a first-order lag and drives toward its forward
    goal with another (at most 1 rad/s and 1 m/s); its forward speed reaches the strategy only
    with ``report_speed``. Steppers and perception as in :func:`simulate`. Returns dict of
    arrays: error (px, worse eye), distance (m, horizontal, from the neck axis), bearing (rad),
    yaw / forward goals, phase (str)."""
    q = np.zeros(6)
    x = y = heading = 0.0
    yaw_rate = speed = 0.0
    head_velocity = np.zeros(6)
    strategy.reset(q)
    dt = 1.0 / RATE
    out = {k: [] for k in ('error', 'distance', 'bearing', 'yaw', 'forward', 'phase')}

    def in_base(point, x, y, heading):
        return rot_z(-heading) @ (point - np.array([x, y, 0.0]))

    for k in range(int(duration * RATE)):
        # As the controller does: target and base predicted to the end of the cycle.
        h1 = heading + yaw_rate * dt
        x1, y1 = x + speed * dt * np.cos(heading), y + speed * dt * np.sin(heading)
        cmd = strategy.solve(in_base(world, x1, y1, h1), q, BaseState(
            mode='approach', yaw_rate=yaw_rate, forward_velocity=speed if report_speed else 0.0,
            head_velocity=tuple(head_velocity), target_velocity=(0.0, 0.0, 0.0), lead=dt),
            0.0 if k == 0 else dt, k * dt)
        moved = np.clip(cmd.head - q, -model.max_velocity * dt, model.max_velocity * dt)
        q = q + moved
        head_velocity = moved / dt
        yaw_rate = float(np.clip(cmd.base_yaw / base_lag, -1.0, 1.0))
        speed = float(np.clip(cmd.base_forward / speed_lag, 0.0, 1.0))
        heading += yaw_rate * dt
        x, y = x + speed * dt * np.cos(heading), y + speed * dt * np.sin(heading)
        p = in_base(world, x, y, heading)
        uv = model.project_both(q, p)
        out['error'].append(max(np.linalg.norm(uv[0] - CENTRE), np.linalg.norm(uv[1] - CENTRE)))
        out['distance'].append(np.hypot(p[0], p[1]))
        out['bearing'].append(np.arctan2(p[1], p[0]))
        out['yaw'].append(cmd.base_yaw)
        out['forward'].append(cmd.base_forward)
        out['phase'].append(cmd.diagnostics['approach_phase'])
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize('null_space', ['posture', 'nod', 'none'])
def test_approach_faces_the_target_then_drives_straight_and_stops_short(model, null_space):
    """docs/robot.md's approach scenario: 2.2 m away, 35 deg left; stop 0.6 m short of it."""
    params = default_params()
    params['virtual_mechanism.null_space'] = null_space
    params['approach_distance'] = 0.6
    strategy = make_strategy('virtual_mechanism', model, params)
    world = np.array([2.2 * np.cos(35 * DEG), 2.2 * np.sin(35 * DEG), 1.0])
    run = approach(model, strategy, world, 12.0)
    phases = [p for i, p in enumerate(run['phase']) if i == 0 or p != run['phase'][i - 1]]
    assert phases == ['turn', 'drive', 'arrived'], phases
    driving = run['phase'] == 'drive'
    first = int(np.argmax(driving))
    tolerance = params['virtual_mechanism.face_tolerance']
    assert abs(run['bearing'][first - 1]) <= tolerance + 1e-9
    assert np.all(run['yaw'][driving] == 0.0), 'the base turns while it drives'
    assert np.all(run['forward'][~driving] == 0.0), 'the base drives before it faces'
    assert np.all(np.abs(run['bearing'][driving]) <= 3 * tolerance)
    assert run['distance'][-1] == pytest.approx(0.6, abs=0.02)
    # the eyes stay on the target through the turn and the drive (after the first saccade)
    settled = np.arange(len(run['error'])) >= 1.5 * RATE
    assert run['error'][settled].max() <= 10.0, run['error'][settled].max()


def test_approach_drive_feeds_the_base_speed_forward_to_the_eyes(model):
    """The base's translation is not a joint: without its speed the eyes lag the drive."""
    world = np.array([2.5, 0.0, 1.0])
    errors = {}
    for report_speed in (True, False):
        strategy = make_strategy('virtual_mechanism', model, default_params())
        run = approach(model, strategy, world, 4.0, report_speed=report_speed)
        driving = (run['phase'] == 'drive') & (np.arange(len(run['error'])) >= 1.0 * RATE)
        assert driving.sum() > RATE, 'no drive after the first saccade'
        errors[report_speed] = run['error'][driving].max()
    assert errors[True] < 0.5 * errors[False], errors


def test_approach_needs_the_base_joint(model):
    params = default_params()
    params['virtual_mechanism.include_base'] = False
    strategy = make_strategy('virtual_mechanism', model, params)
    strategy.check_mode('track')
    with pytest.raises(ValueError, match='include_base'):
        strategy.check_mode('approach')
    make_strategy('virtual_mechanism', model, default_params()).check_mode('approach')
